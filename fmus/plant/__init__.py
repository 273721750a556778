"""Fish plant: the two-joint robotic fish (rail-mounted head, body and tail) with quasi-steady drag.

The pure model is :class:`~.model.FishPlantModel`; ``fmu.py`` wraps it as the ``FishPlant`` FMU.
Equations and interface: ``README.md`` here and ``docs/plant.md``.
"""

from .model import FishPlantModel, FishPlantParameters

__all__ = ["FishPlantModel", "FishPlantParameters"]
