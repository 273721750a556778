"""FMU wrapper of the flow field: the shared :class:`ComponentSlave` naming :class:`FlowFieldModel`."""

from ..common.slave import ComponentSlave
from .model import FlowFieldModel


class FlowField(ComponentSlave):
    model = FlowFieldModel
