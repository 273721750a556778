"""The ``FishPlant`` FMU: the shared wrapper around :class:`~.model.FishPlantModel`."""

from ..common.slave import ComponentSlave
from .model import FishPlantModel


class FishPlant(ComponentSlave):
    model = FishPlantModel
