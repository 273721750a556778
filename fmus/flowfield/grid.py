"""Flow-field kind ``recorded``: a gridded field (a CFD export) replayed by trilinear interpolation.

A recording is x[nx], y[ny], t[nt] and u, v[nt, ny, nx] in SI units, from ``.npz`` or a long-format ``.csv``;
it may repeat in time and sit in a window that moves in the world frame. Outside the grid is an error.
See docs/flowfield.md.
"""

from __future__ import annotations

import bisect
import json
import math
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from .model import FlowFieldParameters

#: Where relative ``data_file`` paths are looked up first in-process (an FMU instance looks in its resources).
DATA_DIR = Path(__file__).resolve().parent / "data"

#: SI units a recorded file must use if it declares units.
RECORDED_UNITS = {"x": "m", "y": "m", "t": "s", "u": "m/s", "v": "m/s"}

_POINTS = ("p0", "p1", "p2")


def check_parameters(p: FlowFieldParameters) -> None:
    """The recording's checks that need no file and are no plain interval.

    Raises
    ------
    ValueError
        For an empty ``data_file``, or a uniform current (the recording is the total velocity).
    """
    if not p.data_file:
        raise ValueError("data_file: expected a file path for kind 'recorded', got ''")
    for name in ("current_u", "current_v"):
        if getattr(p, name) != 0.0:
            raise ValueError(
                f"{name}: expected 0 for kind 'recorded' (the recording is the total velocity), got {getattr(p, name)}"
            )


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
        #: The grid axes x, y [m] and the frame times t [s] as Python lists, for the kind's scalar lookups.
        self.x_list, self.y_list, self.t_list = self.x.tolist(), self.y.tolist(), self.t.tolist()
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
        xs, ys = self.x_list, self.y_list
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


class RecordedGridField:
    """A recording replayed in its moving window, repeating in time if ``periodic``.

    Parameters
    ----------
    p : FlowFieldParameters
        The flow field's parameters (kind ``recorded``).
    data_dir : Path
        Folder where a relative ``data_file`` is looked up first (then the working directory).

    Raises
    ------
    ValueError
        If the file is missing or malformed, or ``period`` is shorter than the recording.
    """

    def __init__(self, p: FlowFieldParameters, data_dir: Path = DATA_DIR) -> None:
        self.params = p
        self.grid = rec = RecordedField.load(resolve_data_file(p.data_file, data_dir))
        span = rec.t[-1] - rec.t[0]
        #: Time period of the replay [s] (inf: no repetition).
        self.period = (p.period or span) if p.periodic and rec.nt > 1 else math.inf
        if p.periodic and rec.nt > 1 and self.period < span:
            raise ValueError(f"period: expected >= the recording's span t[-1] - t[0] = {span:.6g} s, got {p.period}")

    def _frames(self, t: float) -> tuple[int, int, float]:
        """Frames k0, k1 and weight of frame k1 at simulation time t [s]."""
        rec = self.grid
        ts = rec.t_list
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

    def velocities(self, t: float, u: Any) -> list[float]:
        """(u0, v0, u1, v1, u2, v2) [m/s] at time ``t`` [s] at the points ``u`` = (p0x, p0y, ..., p2y) [m].

        Raises
        ------
        ValueError
            If a point, or the time of a recording that does not repeat, is outside the grid.
        """
        p, rec = self.params, self.grid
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
