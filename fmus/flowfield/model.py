"""The water velocity the fish swims in: still water or a uniform current, a von Karman street, or a recorded field.

The model has no state but time: ``outputs(u)`` evaluates the field at the model's current time ``self.t``
(advanced by :meth:`FlowFieldModel.step`) at the three query points in ``u``, so the outputs feed through
directly from the inputs. Coordinates are the project's world frame: x points where the fish's head points
(the fish swims toward +x), y to the fish's left; velocities are world-frame components [m/s].

The parameters of every kind are declared here; each kind's math and its own checks are in its module:
:mod:`.uniform`, :mod:`.street` (``karman``) and :mod:`.grid` (``recorded``). Full derivations, the choice of
defaults and the error bounds are in docs/flowfield.md.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..common import geometry
from ..common.component import Component, Port, check_declared_ranges, parameter
from . import grid, street, uniform
from .grid import RecordedField
from .street import H_OVER_A_STABLE, Street

#: Per kind, from its module: the checks that are no plain interval, and the field class the model evaluates.
_KINDS = {
    "uniform": (uniform.check_parameters, uniform.UniformField),
    "karman": (street.check_parameters, street.KarmanStreetField),
    "recorded": (grid.check_parameters, grid.RecordedGridField),
}
KINDS = tuple(_KINDS)

#: The pressure points of the fish at rest (the plant's defaults) are where the field is queried before the
#: first connection (world frame, on the swimming axis behind the head).


@dataclass(frozen=True)
class FlowFieldParameters:
    """Constants of the flow field; which ones matter depends on ``kind`` (see docs/flowfield.md)."""

    kind: str = parameter(
        "uniform",
        "",
        "Field kind: 'uniform' (still water if the current is zero), 'karman' or 'recorded'.",
        choices=KINDS,
    )
    current_u: float = parameter(
        0.0, "m/s", "Uniform current, x component (kinds uniform and karman: the street rides on it)."
    )
    current_v: float = parameter(0.0, "m/s", "Uniform current, y component (kinds uniform and karman).")
    # -- Karman street ---------------------------------------------------------------------------------
    Gamma: float = parameter(
        0.25, "m2/s", "Karman: circulation magnitude of each vortex (ignored if cylinder_D > 0).", min=0.0
    )
    a: float = parameter(
        0.6,
        "m",
        "Karman: vortex spacing along each row, the street's wavelength (ignored if cylinder_D > 0).",
        min=0.0,
        min_exclusive=True,
    )
    h_over_a: float = parameter(
        H_OVER_A_STABLE,
        "1",
        "Karman: row spacing over vortex spacing, h / a (von Karman's stable 0.28055).",
        min=0.0,
        min_exclusive=True,
    )
    rc: float = parameter(
        0.05,
        "m",
        "Karman: Lamb-Oseen core radius, v = Gamma/(2 pi r) (1 - exp(-r^2/rc^2)); 0 = point vortices.",
        min=0.0,
    )
    x_vortex: float = parameter(
        0.0, "m", "Karman: x of one vortex of the row at y_centre + h/2 at t = 0 (the street's phase)."
    )
    y_centre: float = parameter(0.0, "m", "Karman: y of the street's centreline at t = 0.")
    stream_sign: int = parameter(
        -1,
        "",
        "Karman: direction (+1: +x, -1: -x) of the stream that shed the street; -1 = wake of a body ahead of the fish.",
    )
    drift: bool = parameter(
        True,
        "",
        "Karman: the street moves at its self-induced speed (Gamma/2a) tanh(pi h/a) relative to the water, against "
        "the shedding stream.",
    )
    cylinder_D: float = parameter(
        0.0,
        "m",
        "Karman: if > 0, derive Gamma and a from a cylinder of this diameter (Roshko's Strouhal relation).",
        min=0.0,
    )
    cylinder_U: float = parameter(
        1.0, "m/s", "Karman: speed of the stream past the cylinder (with cylinder_D > 0).", min=0.0, min_exclusive=True
    )
    street_speed_ratio: float = parameter(
        0.85,
        "1",
        "Karman: speed of the street relative to the cylinder over cylinder_U (with cylinder_D > 0).",
        min=0.0,
        max=1.0,
        min_exclusive=True,
        max_exclusive=True,
    )
    nu: float = parameter(
        1.0e-6,
        "m2/s",
        "Karman: kinematic viscosity of the water, for the cylinder Reynolds number.",
        min=0.0,
        min_exclusive=True,
    )
    # -- recorded field -------------------------------------------------------------------------------
    data_file: str = parameter(
        "",
        "",
        "Recorded: .npz or .csv grid file; relative paths look in the component's data/ folder, then the working "
        "directory.",
    )
    periodic: bool = parameter(True, "", "Recorded: repeat the recording in time with period `period`.")
    period: float = parameter(
        0.0, "s", "Recorded: time period; 0 = t[-1] - t[0] (the last frame closes the cycle).", min=0.0
    )
    t_offset: float = parameter(0.0, "s", "Recorded: recording time at simulation time 0 (t_grid = t + t_offset).")
    x_offset: float = parameter(
        0.0, "m", "Recorded: world x of the grid origin at t = 0 (x_grid = x - x_offset - frame_u t)."
    )
    y_offset: float = parameter(
        0.0, "m", "Recorded: world y of the grid origin at t = 0 (y_grid = y - y_offset - frame_v t)."
    )
    frame_u: float = parameter(0.0, "m/s", "Recorded: x velocity of the grid window in the world frame.")
    frame_v: float = parameter(0.0, "m/s", "Recorded: y velocity of the grid window in the world frame.")
    # -- the water's acceleration (for the reactive plant's added mass) --------------------------------------
    accelerations: bool = parameter(
        False,
        "",
        "Compute the water's acceleration outputs ax0..ay2 (material derivative Du/Dt by central differences); "
        "off they are 0 (the drag plant does not use them).",
    )
    acceleration_dx: float = parameter(
        1e-4, "m", "Spatial step of the central differences of the acceleration.", min=0.0, min_exclusive=True
    )
    acceleration_dt: float = parameter(
        1e-4, "s", "Time step of the central differences of the acceleration.", min=0.0, min_exclusive=True
    )

    def __post_init__(self) -> None:
        check_declared_ranges(self)
        _KINDS[self.kind][0](self)


class FlowFieldModel(Component):
    """Water velocity at three query points: still water, uniform current, von Karman street or recorded field.

    The outputs are the world-frame water velocity at the current time at the input positions (direct
    feedthrough); the only state is time.
    """

    Parameters = FlowFieldParameters
    INPUTS = (
        Port("p0x", "m", "Head point, x (world frame)."),
        Port("p0y", "m", "Head point, y (world frame)."),
        Port("p1x", "m", "Body pressure point, x (world frame).", geometry.X_0 - geometry.LD1),
        Port("p1y", "m", "Body pressure point, y (world frame)."),
        Port("p2x", "m", "Tail pressure point, x (world frame).", geometry.X_0 - geometry.L1 - geometry.LD2),
        Port("p2y", "m", "Tail pressure point, y (world frame)."),
    )
    OUTPUTS = (
        Port("u0", "m/s", "Water velocity at the head point, x component.", depends_on=("p0x", "p0y")),
        Port("v0", "m/s", "Water velocity at the head point, y component.", depends_on=("p0x", "p0y")),
        Port("u1", "m/s", "Water velocity at the body pressure point, x component.", depends_on=("p1x", "p1y")),
        Port("v1", "m/s", "Water velocity at the body pressure point, y component.", depends_on=("p1x", "p1y")),
        Port("u2", "m/s", "Water velocity at the tail pressure point, x component.", depends_on=("p2x", "p2y")),
        Port("v2", "m/s", "Water velocity at the tail pressure point, y component.", depends_on=("p2x", "p2y")),
        *(
            Port(
                f"a{axis}{i}",
                "m/s2",
                f"Water acceleration Du/Dt at the {where} point, {axis} component (0 unless accelerations).",
                depends_on=(f"p{i}x", f"p{i}y"),
            )
            for i, where in enumerate(("head", "body pressure", "tail pressure"))
            for axis in ("x", "y")
        ),
    )

    def __init__(self, params: FlowFieldParameters | None = None, data_dir: Path | None = None) -> None:
        super().__init__(params, data_dir)

    def _setup(self) -> None:
        #: The field of the parameters' kind (:mod:`.uniform`, :mod:`.street` or :mod:`.grid`).
        self.field = _KINDS[self.params.kind][1](self.params, self.data_dir)
        self._velocities = self.field.velocities
        self._accelerations = self.params.accelerations and self.params.kind != "uniform"

    @property
    def street(self) -> Street | None:
        """The street's constants (kind ``karman``), else None."""
        return getattr(self.field, "street", None)

    @property
    def recorded(self) -> RecordedField | None:
        """The recording (kind ``recorded``), else None."""
        return getattr(self.field, "grid", None)

    # -- Component interface ----------------------------------------------------------------------------
    def initialize(self, t0: float, u: np.ndarray) -> None:
        """Set the time to ``t0`` [s]; the field at the start positions ``u`` is evaluated once (fails early)."""
        self.t = float(t0)
        self._velocities(self.t, u)

    def outputs(self, u: np.ndarray) -> np.ndarray:
        """Water velocity (u0, v0, u1, v1, u2, v2) [m/s] and acceleration (ax0, ay0, ..., ay2) [m/s2] at time
        ``self.t`` at the positions ``u`` [m]."""
        q = u.tolist() if isinstance(u, np.ndarray) else list(u)
        vel = self._velocities(self.t, q)
        if not self._accelerations:  # a uniform current does not accelerate
            return np.array([*vel, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
        return np.array([*vel, *self.accelerations(self.t, q, vel)])

    def accelerations(self, t: float, q: list, vel: list | None = None) -> list[float]:
        """The water's acceleration Du/Dt = du/dt + (u . grad) u [m/s2] at the three points ``q`` at time ``t``,
        by central differences in time (``acceleration_dt``) and space (``acceleration_dx``) of the field:
        error O(d^2) of the field's third derivatives (docs/flowfield.md)."""
        p = self.params
        f = self._velocities
        vel = f(t, q) if vel is None else vel
        d, dt = p.acceleration_dx, p.acceleration_dt
        ft = [(a - b) / (2.0 * dt) for a, b in zip(f(t + dt, q), f(t - dt, q), strict=True)]
        qx_p, qx_m, qy_p, qy_m = list(q), list(q), list(q), list(q)
        for i in (0, 2, 4):
            qx_p[i] += d
            qx_m[i] -= d
            qy_p[i + 1] += d
            qy_m[i + 1] -= d
        fx = [(a - b) / (2.0 * d) for a, b in zip(f(t, qx_p), f(t, qx_m), strict=True)]
        fy = [(a - b) / (2.0 * d) for a, b in zip(f(t, qy_p), f(t, qy_m), strict=True)]
        out = []
        for i in (0, 2, 4):
            uu, vv = vel[i], vel[i + 1]
            out.append(ft[i] + uu * fx[i] + vv * fy[i])
            out.append(ft[i + 1] + uu * fx[i + 1] + vv * fy[i + 1])
        return out

    def step(self, t: float, h: float, u: np.ndarray) -> None:
        """Advance the time to ``t + h`` [s] (the field has no other state)."""
        self.t = t + h

    def velocity(self, x: float, y: float, t: float) -> tuple[float, float]:
        """Water velocity (u, v) [m/s] at one point (x, y) [m] at time t [s], for tests and scripts."""
        out = self._velocities(t, [x, y, x, y, x, y])
        return out[0], out[1]

    def get_state(self) -> Any:
        return self.t

    def set_state(self, state: Any) -> None:
        self.t = float(state)
