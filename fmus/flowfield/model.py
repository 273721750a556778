"""The water velocity the fish swims in: still water or a uniform current, a von Karman street, or a recorded field.

The model has no state but time: ``outputs(u)`` evaluates the field at the model's current time ``self.t``
(advanced by :meth:`FlowFieldModel.step`) at the three query points in ``u``, so the outputs feed through
directly from the inputs. Coordinates are the project's world frame: x points where the fish's head points
(the fish swims toward +x), y to the fish's left; velocities are world-frame components [m/s].

Sign conventions (complex velocity w = u - i v, circulation positive counter-clockwise):

- one point vortex of circulation Gamma at z0: w = Gamma / (2 pi i (z - z0));
- a row of them, spacing a: w = (Gamma / (2 i a)) cot(pi (z - z0) / a);
- a Lamb-Oseen vortex multiplies the point-vortex velocity by 1 - exp(-r^2 / rc^2).

Full derivations, the choice of defaults and the error bounds are in docs/flowfield.md.
"""

from __future__ import annotations

import bisect
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..common.component import Component, Port, parameter

KINDS = ("uniform", "karman", "recorded")

#: von Karman's stable street: sinh(pi h / a) = 1, h / a = asinh(1) / pi = 0.28055.
H_OVER_A_STABLE = math.asinh(1.0) / math.pi

#: Where relative ``data_file`` paths are looked up first in-process (an FMU instance looks in its resources).
DATA_DIR = Path(__file__).resolve().parent / "data"

#: Relative bound on the truncated Lamb-Oseen image correction, in units of the street scale Gamma / a.
IMAGE_TOLERANCE = 1e-13

#: SI units a recorded file must use if it declares units.
RECORDED_UNITS = {"x": "m", "y": "m", "t": "s", "u": "m/s", "v": "m/s"}


def _finite(name: str, value: float) -> None:
    if not math.isfinite(value):
        raise ValueError(f"{name}: expected a finite number, got {value}")


@dataclass(frozen=True)
class FlowFieldParameters:
    """Constants of the flow field; which ones matter depends on ``kind`` (see docs/flowfield.md)."""

    kind: str = parameter(
        "uniform", "", "Field kind: 'uniform' (still water if the current is zero), 'karman' or 'recorded'."
    )
    current_u: float = parameter(
        0.0, "m/s", "Uniform current, x component (kinds uniform and karman: the street rides on it)."
    )
    current_v: float = parameter(0.0, "m/s", "Uniform current, y component (kinds uniform and karman).")
    # -- Karman street ---------------------------------------------------------------------------------
    Gamma: float = parameter(0.25, "m2/s", "Karman: circulation magnitude of each vortex (ignored if cylinder_D > 0).")
    a: float = parameter(
        0.6, "m", "Karman: vortex spacing along each row, the street's wavelength (ignored if cylinder_D > 0)."
    )
    h_over_a: float = parameter(
        H_OVER_A_STABLE, "1", "Karman: row spacing over vortex spacing, h / a (von Karman's stable 0.28055)."
    )
    rc: float = parameter(
        0.05, "m", "Karman: Lamb-Oseen core radius, v = Gamma/(2 pi r) (1 - exp(-r^2/rc^2)); 0 = point vortices."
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
        0.0, "m", "Karman: if > 0, derive Gamma and a from a cylinder of this diameter (Roshko's Strouhal relation)."
    )
    cylinder_U: float = parameter(1.0, "m/s", "Karman: speed of the stream past the cylinder (with cylinder_D > 0).")
    street_speed_ratio: float = parameter(
        0.85, "1", "Karman: speed of the street relative to the cylinder over cylinder_U (with cylinder_D > 0)."
    )
    nu: float = parameter(1.0e-6, "m2/s", "Karman: kinematic viscosity of the water, for the cylinder Reynolds number.")
    # -- recorded field -------------------------------------------------------------------------------
    data_file: str = parameter(
        "",
        "",
        "Recorded: .npz or .csv grid file; relative paths look in the component's data/ folder, then the working "
        "directory.",
    )
    periodic: bool = parameter(True, "", "Recorded: repeat the recording in time with period `period`.")
    period: float = parameter(0.0, "s", "Recorded: time period; 0 = t[-1] - t[0] (the last frame closes the cycle).")
    t_offset: float = parameter(0.0, "s", "Recorded: recording time at simulation time 0 (t_grid = t + t_offset).")
    x_offset: float = parameter(
        0.0, "m", "Recorded: world x of the grid origin at t = 0 (x_grid = x - x_offset - frame_u t)."
    )
    y_offset: float = parameter(
        0.0, "m", "Recorded: world y of the grid origin at t = 0 (y_grid = y - y_offset - frame_v t)."
    )
    frame_u: float = parameter(0.0, "m/s", "Recorded: x velocity of the grid window in the world frame.")
    frame_v: float = parameter(0.0, "m/s", "Recorded: y velocity of the grid window in the world frame.")

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"kind: expected one of {', '.join(KINDS)}, got {self.kind!r}")
        for name in (
            "current_u",
            "current_v",
            "Gamma",
            "a",
            "h_over_a",
            "rc",
            "x_vortex",
            "y_centre",
            "cylinder_D",
            "cylinder_U",
            "street_speed_ratio",
            "nu",
            "period",
            "t_offset",
            "x_offset",
            "y_offset",
            "frame_u",
            "frame_v",
        ):
            _finite(name, getattr(self, name))
        if self.kind == "karman":
            if self.rc < 0:
                raise ValueError(f"rc: expected a core radius >= 0 m, got {self.rc}")
            if self.h_over_a <= 0:
                raise ValueError(f"h_over_a: expected > 0, got {self.h_over_a}")
            if self.stream_sign not in (-1, 1):
                raise ValueError(f"stream_sign: expected +1 or -1, got {self.stream_sign}")
            if self.cylinder_D < 0:
                raise ValueError(f"cylinder_D: expected >= 0 m (0 = give Gamma and a directly), got {self.cylinder_D}")
            if self.cylinder_D > 0:
                if self.cylinder_U <= 0:
                    raise ValueError(f"cylinder_U: expected > 0 m/s, got {self.cylinder_U}")
                if self.nu <= 0:
                    raise ValueError(f"nu: expected > 0 m2/s, got {self.nu}")
                if not 0 < self.street_speed_ratio < 1:
                    raise ValueError(f"street_speed_ratio: expected in (0, 1), got {self.street_speed_ratio}")
                reynolds = self.cylinder_U * self.cylinder_D / self.nu
                if reynolds <= 19.7:
                    raise ValueError(
                        f"cylinder_D: Reynolds number U D / nu = {reynolds:.4g} gives no shedding "
                        "(Roshko's relation needs Re > 19.7; it is fitted for 250 < Re < 2e5)"
                    )
            else:
                if self.Gamma < 0:
                    raise ValueError(f"Gamma: expected a circulation magnitude >= 0 m2/s, got {self.Gamma}")
                if self.a <= 0:
                    raise ValueError(f"a: expected a vortex spacing > 0 m, got {self.a}")
        if self.kind == "recorded":
            if not self.data_file:
                raise ValueError("data_file: expected a file path for kind 'recorded', got ''")
            for name in ("current_u", "current_v"):
                if getattr(self, name) != 0.0:
                    raise ValueError(
                        f"{name}: expected 0 for kind 'recorded' (the recording is the total velocity), "
                        f"got {getattr(self, name)}"
                    )
            if self.period < 0:
                raise ValueError(f"period: expected >= 0 s, got {self.period}")


@dataclass(frozen=True)
class Street:
    """The von Karman street actually used (given directly or derived from a cylinder).

    Attributes
    ----------
    Gamma : float
        Circulation magnitude [m2/s].
    a : float
        Vortex spacing [m].
    h : float
        Row spacing [m].
    drift_speed : float
        Self-induced speed relative to the water, (Gamma / 2a) tanh(pi h / a) [m/s].
    shedding_frequency : float
        Cylinder shedding frequency [Hz] (nan if not derived from a cylinder).
    """

    Gamma: float
    a: float
    h: float
    drift_speed: float
    shedding_frequency: float = math.nan


def karman_street(p: FlowFieldParameters) -> Street:
    """Street constants from the parameters.

    With ``cylinder_D > 0``: Roshko's (1954) fit f_s = 0.198 (U / D)(1 - 19.7 / Re); the street travels at
    k U relative to the cylinder (k = ``street_speed_ratio``), so a = k U / f_s; its speed relative to the
    water is then (1 - k) U, and equating that to the self-induced speed (Gamma / 2a) tanh(pi h / a) closes
    Gamma = 2 a (1 - k) U / tanh(pi h / a).
    """
    if p.cylinder_D > 0:
        U, D = p.cylinder_U, p.cylinder_D
        reynolds = U * D / p.nu
        f_s = 0.198 * (U / D) * (1.0 - 19.7 / reynolds)
        a = p.street_speed_ratio * U / f_s
        h = p.h_over_a * a
        gamma = 2.0 * a * (1.0 - p.street_speed_ratio) * U / math.tanh(math.pi * h / a)
        return Street(gamma, a, h, (1.0 - p.street_speed_ratio) * U, f_s)
    h = p.h_over_a * p.a
    return Street(p.Gamma, p.a, h, p.Gamma / (2.0 * p.a) * math.tanh(math.pi * h / p.a))


#: Most images a row corrects (each costs every evaluation a term; the defaults need none): more means vortex
#: cores that overlap hundreds of vortex spacings, which is no street.
MAX_IMAGES = 1000


def image_bound(a: float, rc: float, n_images: int) -> float:
    """Bound B(N) [1/m] on the core corrections a row leaves out when it corrects images -N..N only.

    The correction of image n of a unit-circulation row, with zeta reduced so that |Re(zeta)| <= a/2, is
    exp(-|zeta - n a|^2 / rc^2) / (2 pi |zeta - n a|), and |zeta - n a| >= (|n| - 1/2) a. The images |n| > N
    therefore sum, over both sides, to at most

        B(N) = exp(-((N + 1/2) a / rc)^2) / (pi (N + 1/2) a) / (1 - exp(-2 (N + 1) a^2 / rc^2)),

    a geometric series (successive terms shrink at least by exp(-2 (N + 1) a^2 / rc^2)). Times Gamma, B(N)
    bounds one row's velocity error [m/s]; the street's error is at most 2 Gamma B(N).
    """
    s = (n_images + 0.5) * a / rc
    return math.exp(-s * s) / (math.pi * (n_images + 0.5) * a) / -math.expm1(-2.0 * (n_images + 1) * (a / rc) ** 2)


def image_count(a: float, rc: float, tol: float = IMAGE_TOLERANCE) -> tuple[int, float]:
    """Smallest N with B(N) <= tol / a (see :func:`image_bound`), and B(N).

    Parameters
    ----------
    a, rc : float
        Vortex spacing and core radius [m].
    tol : float
        Tolerance in units of the street's velocity scale Gamma / a.

    Returns
    -------
    N : int
        Images on each side of the nearest one that get the core correction (-1 for point vortices, rc = 0).
    bound : float
        B(N) [1/m].
    """
    if rc == 0.0:
        return -1, 0.0
    n = 0
    too_many = (
        f"a: a vortex spacing of {a!r} m with a core radius of {rc!r} m needs more than {MAX_IMAGES} image "
        f"corrections per row; expected rc / a below about {MAX_IMAGES // 5}"
    )
    if not a / rc >= 1e-6:  # far beyond the limit (and B(N) would divide by zero)
        raise ValueError(too_many)
    while image_bound(a, rc, n) > tol / a:
        n += 1
        if n > MAX_IMAGES:  # N grows as about 5 rc / a: a typo such as a = 1e-9 m would never finish
            raise ValueError(too_many)
    return n, image_bound(a, rc, n)


class RecordedField:
    """A gridded u(x, y, t), v(x, y, t) replayed by trilinear interpolation.

    Parameters
    ----------
    x, y : array of float
        Strictly increasing grid axes [m], at least 2 points each.
    t : array of float
        Strictly increasing sample times [s], at least 1 (one frame = a steady field).
    u, v : array of float, shape (nt, ny, nx)
        Velocity components [m/s].
    source : str
        Name used in error messages.
    """

    def __init__(self, x: Any, y: Any, t: Any, u: Any, v: Any, source: str = "data_file") -> None:
        axes = {}
        for name, arr, minimum in (("x", x, 2), ("y", y, 2), ("t", t, 1)):
            arr = np.asarray(arr, dtype=float)
            if arr.ndim != 1 or arr.size < minimum:
                raise ValueError(
                    f"{source}: axis {name}: expected a 1-D array of at least {minimum} values, got shape {arr.shape}"
                )
            if not np.all(np.isfinite(arr)):
                raise ValueError(f"{source}: axis {name}: non-finite values")
            if np.any(np.diff(arr) <= 0):
                k = int(np.argmax(np.diff(arr) <= 0))
                raise ValueError(
                    f"{source}: axis {name}: expected strictly increasing values, "
                    f"got {name}[{k}] = {arr[k]:.6g} then {name}[{k + 1}] = {arr[k + 1]:.6g}"
                )
            axes[name] = arr
        shape = (axes["t"].size, axes["y"].size, axes["x"].size)
        fields = {}
        for name, arr in (("u", u), ("v", v)):
            arr = np.asarray(arr, dtype=float)
            if arr.shape != shape:
                raise ValueError(f"{source}: {name}: expected shape (nt, ny, nx) = {shape}, got {arr.shape}")
            if not np.all(np.isfinite(arr)):
                raise ValueError(f"{source}: {name}: non-finite values")
            fields[name] = arr
        self.x, self.y, self.t = axes["x"], axes["y"], axes["t"]
        self.u, self.v = fields["u"], fields["v"]
        self.source = source
        self.nx, self.ny, self.nt = shape[2], shape[1], shape[0]
        # Python lists and a memoryview: scalar indexing ~10x faster than numpy element access, no copy of u, v.
        self._xs, self._ys, self._ts = self.x.tolist(), self.y.tolist(), self.t.tolist()
        self._uv = memoryview(np.ascontiguousarray(np.stack([self.u, self.v], axis=-1)).reshape(-1))

    @classmethod
    def load(cls, path: Path, source: str = "data_file") -> "RecordedField":
        """Read ``.npz`` (arrays x, y, t, u, v; optional JSON string ``meta`` with ``units``) or ``.csv``."""
        label = f"{source}: {path}"
        try:
            if path.suffix.lower() == ".npz":
                with np.load(path, allow_pickle=False) as z:
                    missing = [k for k in ("x", "y", "t", "u", "v") if k not in z.files]
                    if missing:
                        raise ValueError(f"{label}: missing array(s) {', '.join(missing)} (expected x, y, t, u, v)")
                    data = {k: z[k] for k in ("x", "y", "t", "u", "v")}
                    meta = json.loads(str(z["meta"].reshape(-1)[0])) if "meta" in z.files else {}
                    if not isinstance(meta, dict):
                        raise ValueError(f"{label}: meta: expected a JSON object")
            elif path.suffix.lower() == ".csv":
                data, meta = _read_long_csv(path, label), {}
            else:
                raise ValueError(f"{label}: expected a .npz or .csv file")
        except json.JSONDecodeError as exc:
            raise ValueError(f"{label}: meta: not valid JSON ({exc})") from None
        except ValueError:
            raise
        except Exception as exc:  # unreadable archive, missing columns...
            raise ValueError(f"{label}: cannot read ({exc})") from None
        units = meta.get("units", {})
        for name, unit in units.items():
            if name in RECORDED_UNITS and unit != RECORDED_UNITS[name]:
                raise ValueError(f"{label}: {name} in {unit!r}, expected SI {RECORDED_UNITS[name]!r}")
        return cls(**data, source=label)

    def locate(self, axis: list[float], value: float) -> tuple[int, float] | None:
        """Cell index i and weight w of ``value`` (axis[i] <= value <= axis[i+1]), None outside."""
        if not axis[0] <= value <= axis[-1]:
            return None
        i = min(bisect.bisect_right(axis, value) - 1, len(axis) - 2)
        return i, (value - axis[i]) / (axis[i + 1] - axis[i])

    def sample(self, xg: float, yg: float, k0: int, k1: int, wt: float) -> tuple[float, float] | None:
        """Trilinear (u, v) at grid point (xg, yg) between frames k0 and k1 with time weight wt; None outside."""
        xs, ys = self._xs, self._ys
        if not (xs[0] <= xg <= xs[-1] and ys[0] <= yg <= ys[-1]):
            return None
        i = min(bisect.bisect_right(xs, xg) - 1, self.nx - 2)
        j = min(bisect.bisect_right(ys, yg) - 1, self.ny - 2)
        wx = (xg - xs[i]) / (xs[i + 1] - xs[i])
        wy = (yg - ys[j]) / (ys[j + 1] - ys[j])
        ua, va = self._bilinear(((k0 * self.ny + j) * self.nx + i) * 2, wx, wy)
        if wt == 0.0:
            return ua, va
        ub, vb = self._bilinear(((k1 * self.ny + j) * self.nx + i) * 2, wx, wy)
        return ua + wt * (ub - ua), va + wt * (vb - va)

    def _bilinear(self, b: int, wx: float, wy: float) -> tuple[float, float]:
        """Bilinear (u, v) in one frame; ``b`` indexes u at corner (i, j) in the flat (t, y, x, u|v) array."""
        uv, row = self._uv, 2 * self.nx  # b + 1: v there; + 2: the x neighbour; + row: the y neighbour
        u00, u10, u01, u11 = uv[b], uv[b + 2], uv[b + row], uv[b + row + 2]
        v00, v10, v01, v11 = uv[b + 1], uv[b + 3], uv[b + row + 1], uv[b + row + 3]
        u = u00 + wx * (u10 - u00)
        u += wy * (u01 + wx * (u11 - u01) - u)
        v = v00 + wx * (v10 - v00)
        v += wy * (v01 + wx * (v11 - v01) - v)
        return u, v


def _read_long_csv(path: Path, label: str) -> dict[str, np.ndarray]:
    """A long-format table (header naming columns x, y, t, u, v in any order; t optional) -> grid arrays."""
    with open(path, encoding="utf-8") as f:
        header = ""
        for line in f:
            if line.strip() and not line.lstrip().startswith("#"):
                header = line
                break
        names = [c.strip().lower() for c in header.split(",")]
        required = {"x", "y", "u", "v"}
        if not required <= set(names) or len(set(names)) != len(names):
            raise ValueError(f"{label}: header must name columns x, y, [t,] u, v once each, got {header.strip()!r}")
        try:
            table = np.loadtxt(f, delimiter=",", comments="#", ndmin=2)
        except ValueError as exc:
            raise ValueError(f"{label}: {exc}") from None
    if table.shape[1] != len(names):
        raise ValueError(f"{label}: {table.shape[1]} columns in the data, {len(names)} in the header")
    col = {n: table[:, names.index(n)] for n in names}
    if "t" not in col:
        col["t"] = np.zeros(table.shape[0])
    axes = {n: np.unique(col[n]) for n in ("x", "y", "t")}
    nx, ny, nt = axes["x"].size, axes["y"].size, axes["t"].size
    if table.shape[0] != nx * ny * nt:
        raise ValueError(
            f"{label}: {table.shape[0]} rows do not form a full grid of {nt} x {ny} x {nx} (t, y, x) points"
        )
    idx = [np.searchsorted(axes[n], col[n]) for n in ("t", "y", "x")]
    flat = (idx[0] * ny + idx[1]) * nx + idx[2]
    if np.unique(flat).size != flat.size:
        raise ValueError(f"{label}: repeated (x, y, t) rows; expected each grid point once")
    u = np.empty(nx * ny * nt)
    v = np.empty(nx * ny * nt)
    u[flat], v[flat] = col["u"], col["v"]
    return {**axes, "u": u.reshape(nt, ny, nx), "v": v.reshape(nt, ny, nx)}


def resolve_data_file(name: str, data_dir: Path = DATA_DIR) -> Path:
    """A relative path is looked up in the component's data folder ``data_dir`` first, then in the working directory."""
    path = Path(name).expanduser()
    if path.is_absolute():
        candidates = [path]
    else:
        candidates = [Path(data_dir) / path, Path.cwd() / path]
    for c in candidates:
        if c.is_file():
            return c
    raise ValueError(f"data_file: no such file {name!r} (looked in {', '.join(str(c.parent) for c in candidates)})")


_POINTS = ("p0", "p1", "p2")


class FlowFieldModel(Component):
    """Water velocity at three query points: still water, uniform current, von Karman street or recorded field.

    The outputs are the world-frame water velocity at the current time at the input positions (direct
    feedthrough); the only state is time.
    """

    Parameters = FlowFieldParameters
    INPUTS = (
        Port("p0x", "m", "Head point, x (world frame)."),
        Port("p0y", "m", "Head point, y (world frame)."),
        Port("p1x", "m", "Body pressure point, x (world frame).", -0.12),
        Port("p1y", "m", "Body pressure point, y (world frame)."),
        Port("p2x", "m", "Tail pressure point, x (world frame).", -0.36),
        Port("p2y", "m", "Tail pressure point, y (world frame)."),
    )
    OUTPUTS = (
        Port("u0", "m/s", "Water velocity at the head point, x component.", depends_on=("p0x", "p0y")),
        Port("v0", "m/s", "Water velocity at the head point, y component.", depends_on=("p0x", "p0y")),
        Port("u1", "m/s", "Water velocity at the body pressure point, x component.", depends_on=("p1x", "p1y")),
        Port("v1", "m/s", "Water velocity at the body pressure point, y component.", depends_on=("p1x", "p1y")),
        Port("u2", "m/s", "Water velocity at the tail pressure point, x component.", depends_on=("p2x", "p2y")),
        Port("v2", "m/s", "Water velocity at the tail pressure point, y component.", depends_on=("p2x", "p2y")),
    )

    def __init__(self, params: FlowFieldParameters | None = None, data_dir: Path | None = None) -> None:
        super().__init__(params, data_dir)
        p = self.params
        self.t = 0.0
        self.street: Street | None = None
        self.recorded: RecordedField | None = None
        if p.kind == "uniform":
            self._velocity = self._uniform
        elif p.kind == "karman":
            self._setup_karman(p)
            self._velocity = self._karman
        else:
            self.recorded = RecordedField.load(resolve_data_file(p.data_file, self.data_dir))
            rec = self.recorded
            span = rec.t[-1] - rec.t[0]
            self.period = (p.period or span) if p.periodic and rec.nt > 1 else math.inf
            if p.periodic and rec.nt > 1 and self.period < span:
                raise ValueError(
                    f"period: expected >= the recording's span t[-1] - t[0] = {span:.6g} s, got {p.period}"
                )
            self._velocity = self._recorded

    # -- Karman street -------------------------------------------------------------------------------
    def _setup_karman(self, p: FlowFieldParameters) -> None:
        s = self.street = karman_street(p)
        self.n_images, self.image_bound = image_count(s.a, p.rc)
        #: Bound on the truncation error of the velocity [m/s] (both rows).
        self.truncation_bound = 2.0 * s.Gamma * self.image_bound
        # Circulation of the row at y_centre + h/2: clockwise (negative) for a stream toward +x (docs, section 2).
        self._gamma_upper = -p.stream_sign * s.Gamma
        drift_u = -p.stream_sign * s.drift_speed if p.drift else 0.0
        #: Velocity of the street's vortices in the world frame [m/s].
        self.street_velocity = (p.current_u + drift_u, p.current_v)
        self._inv_rc2 = 1.0 / p.rc**2 if p.rc > 0 else 0.0
        self._k = math.pi / s.a
        self._w = self._make_evaluator()

    def _make_evaluator(self) -> Any:
        """A closure (x, y, t) -> (u, v) [m/s] of the street and its current, constants bound locally (speed)."""
        p, s = self.params, self.street
        a, h, k, inv_rc2, n_images = s.a, s.h, self._k, self._inv_rc2, self.n_images
        half_a = 0.5 * a
        c_cot = self._gamma_upper / (2j * a)  # row of point vortices: (Gamma / (2 i a)) cot(pi zeta / a)
        c_pt = self._gamma_upper / (2j * math.pi)  # one vortex: (Gamma / (2 pi i)) / zeta
        x0, y0 = p.x_vortex, p.y_centre + 0.5 * h
        cu, cv = self.street_velocity
        cur_u, cur_v = p.current_u, p.current_v
        floor, expm1, exp = math.floor, math.expm1, math.exp
        sin, cos, sinh, cosh = math.sin, math.cos, math.sinh, math.cosh
        images = [n * a for n in range(1, n_images + 1)]

        g_cot = self._gamma_upper / (4.0 * a)
        g_pt = self._gamma_upper / (2.0 * math.pi)

        def row(dx: float, dy: float) -> tuple[float, float]:
            # (u, v) of one row (circulation Gamma_upper each) at offset (dx, dy) from one of its vortices
            dx -= a * floor(dx / a + 0.5)  # nearest image: |dx| <= a/2
            al, be = k * dx, k * dy
            r2 = dx * dx + dy * dy
            if al * al + be * be < 1e-6:  # (near) a centre: complex Laurent series of the regular part
                X = complex(al, be)
                w = c_cot * (-X * (1.0 / 3.0 + X * X / 45.0))  # cot(X) - 1/X, truncation < 1e-18
                if inv_rc2 == 0.0:  # point vortex: the singular part itself
                    if r2 == 0.0:
                        raise FloatingPointError("query point at a point-vortex centre (rc = 0)")
                    w += c_pt / complex(dx, dy)
                else:
                    q = r2 * inv_rc2
                    g = -expm1(-q) / r2 if q > 1e-8 else inv_rc2 * (1.0 - 0.5 * q)
                    w += c_pt * complex(dx, -dy) * g  # (1 - exp(-r^2/rc^2)) / zeta = conj(zeta) g
                uu, vv = w.real, -w.imag
            else:
                # (Gamma / (2 i a)) cot(al + i be) in real form, with cosh 2be - cos 2al = 2 (sinh^2 be + sin^2 al)
                sa, ca = sin(al), cos(al)
                if -20.0 < be < 20.0:
                    sb, cb = sinh(be), cosh(be)
                    den = g_cot / (sb * sb + sa * sa)
                    uu, vv = -2.0 * sb * cb * den, 2.0 * sa * ca * den
                else:  # far from the row: coth(be) = sign(be) to 1e-17
                    uu, vv = (-2.0 * g_cot if be > 0 else 2.0 * g_cot), 0.0
                if inv_rc2 != 0.0:  # Lamb-Oseen core: remove exp(-r^2/rc^2) of the nearest point vortex
                    e = exp(-r2 * inv_rc2) * g_pt / r2
                    uu += dy * e
                    vv -= dx * e
            for na in images:  # core correction of images +-1..N (see image_count for the bound)
                for d in (dx - na, dx + na):
                    rn2 = d * d + dy * dy
                    e = exp(-rn2 * inv_rc2) * g_pt / rn2
                    uu += dy * e
                    vv -= d * e
            return uu, vv

        def evaluate(x: float, y: float, t: float) -> tuple[float, float]:
            dx = x - x0 - cu * t  # from one vortex of the row at y_centre + h/2
            dy = y - y0 - cv * t
            # the lower row: staggered by a/2, h below, opposite circulation
            u1, v1 = row(dx, dy)
            u2, v2 = row(dx - half_a, dy + h)
            return u1 - u2 + cur_u, v1 - v2 + cur_v

        return evaluate

    def _karman(self, u: Any) -> list[float]:
        t, w = self.t, self._w
        return [*w(u[0], u[1], t), *w(u[2], u[3], t), *w(u[4], u[5], t)]

    # -- uniform --------------------------------------------------------------------------------------
    def _uniform(self, u: Any) -> list[float]:
        cu, cv = self.params.current_u, self.params.current_v
        return [cu, cv, cu, cv, cu, cv]

    # -- recorded -------------------------------------------------------------------------------------
    def _frames(self, t: float) -> tuple[int, int, float]:
        """Frames k0, k1 and weight of frame k1 at simulation time t [s]."""
        rec = self.recorded
        ts = rec._ts
        if rec.nt == 1:
            return 0, 0, 0.0
        tau = t + self.params.t_offset
        if math.isfinite(self.period):
            tau = ts[0] + (tau - ts[0]) % self.period
            if tau > ts[-1]:  # between the last frame and the first one of the next period
                gap = self.period - (ts[-1] - ts[0])
                return rec.nt - 1, 0, (tau - ts[-1]) / gap
        located = rec.locate(ts, tau)
        if located is None:
            raise ValueError(
                f"recorded field {rec.source}: time t = {t:.6g} s maps to recording time {tau:.6g} s, "
                f"outside [{ts[0]:.6g}, {ts[-1]:.6g}] s (set periodic = true or t_offset)"
            )
        k, w = located
        return k, k + 1, w

    def _recorded(self, u: Any) -> list[float]:
        p, rec, t = self.params, self.recorded, self.t
        k0, k1, wt = self._frames(t)
        out = []
        for n, i in enumerate((0, 2, 4)):
            xg = u[i] - p.x_offset - p.frame_u * t
            yg = u[i + 1] - p.y_offset - p.frame_v * t
            uv = rec.sample(xg, yg, k0, k1, wt)
            if uv is None:
                raise ValueError(
                    f"recorded field {rec.source}: point {_POINTS[n]} = ({u[i]:.6g}, {u[i + 1]:.6g}) m at t = {t:.6g} "
                    "s "
                    f"is grid point ({xg:.6g}, {yg:.6g}) m, outside x in [{rec.x[0]:.6g}, {rec.x[-1]:.6g}], "
                    f"y in [{rec.y[0]:.6g}, {rec.y[-1]:.6g}] m"
                )
            out += uv
        return out

    # -- Component interface ----------------------------------------------------------------------------
    def initialize(self, t0: float, u: np.ndarray) -> None:
        """Set the time to ``t0`` [s]; the field at the start positions ``u`` is evaluated once (fails early)."""
        self.t = float(t0)
        self._velocity(u)

    def outputs(self, u: np.ndarray) -> np.ndarray:
        """Water velocity (u0, v0, u1, v1, u2, v2) [m/s] at time ``self.t`` at the positions ``u`` [m]."""
        return np.array(self._velocity(u.tolist() if isinstance(u, np.ndarray) else u))

    def step(self, t: float, h: float, u: np.ndarray) -> None:
        """Advance the time to ``t + h`` [s] (the field has no other state)."""
        self.t = t + h

    def velocity(self, x: float, y: float, t: float) -> tuple[float, float]:
        """Water velocity (u, v) [m/s] at one point (x, y) [m] at time t [s], for tests and scripts."""
        saved, self.t = self.t, t
        try:
            out = self._velocity([x, y, x, y, x, y])
        finally:
            self.t = saved
        return out[0], out[1]

    def get_state(self) -> Any:
        return self.t

    def set_state(self, state: Any) -> None:
        self.t = float(state)
