"""Fish controller: speed loop, gait table, Eq. 2 references and the VMM / PM joint torques.

The pure model is :class:`~.model.FishControllerModel`; ``fmu.py`` wraps it as the ``FishController`` FMU.
Equations and interface: ``README.md`` here and ``docs/controller.md``.
"""

from .model import FishControllerModel, FishControllerParameters

__all__ = ["FishControllerModel", "FishControllerParameters"]
