"""Flow-field component: the water velocity at the fish's query points.

Kinds: still water / uniform current, a von Karman street of Lamb-Oseen vortices (given directly or derived
from a cylinder wake), and a recorded gridded field (a CFD export) replayed by trilinear interpolation.
See ``README.md`` here and ``docs/flowfield.md``.
"""

from .model import FlowFieldModel, FlowFieldParameters

__all__ = ["FlowFieldModel", "FlowFieldParameters"]
