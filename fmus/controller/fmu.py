"""The ``FishController`` FMU: the shared wrapper around :class:`~.model.FishControllerModel`."""

from ..common.slave import ComponentSlave
from .model import FishControllerModel


class FishController(ComponentSlave):
    model = FishControllerModel
