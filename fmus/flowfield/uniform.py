"""Flow-field kind ``uniform``: still water, or a current that is the same everywhere and at all times."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from .model import FlowFieldParameters


def check_parameters(p: FlowFieldParameters) -> None:
    """None beyond the declared intervals: any finite current is a uniform field."""


class UniformField:
    """The current (current_u, current_v) [m/s] at every point; zero is still water.

    Parameters
    ----------
    p : FlowFieldParameters
        The flow field's parameters (kind ``uniform``).
    data_dir : Path, optional
        Unused (the field reads no file); the same signature as the other kinds.
    """

    def __init__(self, p: FlowFieldParameters, data_dir: Path | None = None) -> None:
        self.params = p
        self._uv = [p.current_u, p.current_v] * 3

    def velocities(self, t: float, q: Any) -> list[float]:
        """(u0, v0, u1, v1, u2, v2) [m/s]: the current at each of the three points, at any time ``t`` [s]."""
        return list(self._uv)
