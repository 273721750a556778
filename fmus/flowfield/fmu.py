"""FMU wrapper of the flow field: the shared :class:`ComponentSlave` naming :class:`FlowFieldModel`."""
from pathlib import Path

from ..common.slave import ComponentSlave
from . import model as _model
from .model import FlowFieldModel


class FlowField(ComponentSlave):
    model = FlowFieldModel

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        # This instance's own copy of data/: the model module may have been imported from another instance's
        # extracted FMU, which the host can delete when it frees that instance.
        if self.resources:
            _model.EXTRA_DATA_DIRS.append(Path(self.resources, *__package__.split("."), "data"))
