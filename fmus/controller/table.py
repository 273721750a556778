"""The gait lookup table of Fig. 4: commanded speed -> tail-beat frequency and amplitude scale.

The amplitude scale ``a`` multiplies both joint amplitudes of Eq. 2 (theta10* = a A1 sin(phase),
theta21* = a A2 sin(phase + phi)); a = 1 is the paper's gait.

Two sources:

- ``bio``: live-fish data, as the paper's table is said to be. Bainbridge (1958): U = L (3 f - 4) / 4
  (U in cm/s, L in cm, f in Hz), i.e. f = (4 U / L + 4) / 3, and the tail-tip peak-to-peak excursion from a
  Strouhal number St = f A_pp / U. The amplitude scale is the ``a`` whose Eq. 2 kinematics give that
  A_pp at the tail tip (lateral excursion of L1 sin(theta10) + L2 sin(theta10 + theta21) relative to the
  head axis over a period), found by inverting the monotone map a -> A_pp(a) on a fine grid.
- a table file (CSV, ``#`` comment lines, columns ``v_cmd [m/s], frequency [Hz], amplitude [1]``), such as
  ``data/robot_table.csv`` measured on the plant by ``python -m cosim.robot_table``, or
  ``data/best_shape_table.csv`` measured the same way for the most efficient Eq. 2 shape of the gait map
  (docs/gait_map.md). A table measured for a shape other than the controller's defaults says so in a comment
  line ``# gait shape: A1 = <rad>, A2 = <rad>, phi = <rad>`` (:attr:`LookupTable.shape`); the controller then
  requires its ``A1``, ``A2``, ``phi`` to match.

Between nodes the table is linear; outside it is clamped to the end values.
"""

from __future__ import annotations

import bisect
import math
import re
from pathlib import Path

import numpy as np

DATA_DIR = Path(__file__).resolve().parent / "data"
ROBOT_TABLE = DATA_DIR / "robot_table.csv"
#: The same, measured on the reactive plant with the head free (hydrodynamics "reactive", head_motion "free").
ROBOT_REACTIVE_TABLE = DATA_DIR / "robot_reactive_table.csv"
BEST_SHAPE_TABLE = DATA_DIR / "best_shape_table.csv"
_SHAPE_LINE = re.compile(
    r"^#\s*gait shape:\s*A1\s*=\s*(\S+)\s*rad,\s*A2\s*=\s*(\S+)\s*rad,\s*phi\s*=\s*(\S+)\s*rad\s*$"
)


class LookupTable:
    """Piecewise-linear table v_cmd -> (frequency, amplitude), clamped at the ends.

    Parameters
    ----------
    v : array_like
        Strictly increasing commanded speeds [m/s].
    frequency : array_like
        Tail-beat frequency at each node [Hz], positive and non-decreasing.
    amplitude : array_like
        Amplitude scale at each node [1], non-negative and non-decreasing.
    source : str
        Where the values come from (for messages).
    shape : tuple of float, optional
        The Eq. 2 shape (A1 [rad], A2 [rad], phi [rad]) the table was measured for, if it says so.
    """

    def __init__(self, v, frequency, amplitude, source: str = "table", shape: tuple | None = None) -> None:
        v, f, a = (np.asarray(z, dtype=float).ravel() for z in (v, frequency, amplitude))
        if not (len(v) == len(f) == len(a)) or len(v) < 2:
            raise ValueError(f"table {source}: expected at least two rows of v_cmd, frequency, amplitude, got {len(v)}")
        if not (np.all(np.isfinite(v)) and np.all(np.isfinite(f)) and np.all(np.isfinite(a))):
            raise ValueError(f"table {source}: expected finite values")
        if np.any(np.diff(v) <= 0):
            raise ValueError(f"table {source}: expected strictly increasing v_cmd")
        if np.any(f <= 0) or np.any(np.diff(f) < 0):
            raise ValueError(f"table {source}: expected positive, non-decreasing frequencies")
        if np.any(a < 0) or np.any(np.diff(a) < 0):
            raise ValueError(f"table {source}: expected non-negative, non-decreasing amplitudes")
        self.source = source
        self.shape = None if shape is None else tuple(float(x) for x in shape)
        self.v, self.f, self.a = v, f, a
        self._v, self._f, self._a = v.tolist(), f.tolist(), a.tolist()  # scalar lookups in plain Python

    @property
    def v_min(self) -> float:
        return self._v[0]

    @property
    def v_max(self) -> float:
        return self._v[-1]

    def __call__(self, v_cmd: float) -> tuple[float, float]:
        """(frequency [Hz], amplitude [1]) at the commanded speed ``v_cmd`` [m/s]."""
        vs = self._v
        if v_cmd <= vs[0]:
            return self._f[0], self._a[0]
        if v_cmd >= vs[-1]:
            return self._f[-1], self._a[-1]
        i = bisect.bisect_right(vs, v_cmd) - 1
        w = (v_cmd - vs[i]) / (vs[i + 1] - vs[i])
        f, a = self._f, self._a
        return f[i] + w * (f[i + 1] - f[i]), a[i] + w * (a[i + 1] - a[i])


def tail_tip_excursion(a: float, A1: float, A2: float, phi: float, L1: float, L2: float, n: int = 720) -> float:
    """Peak-to-peak lateral excursion of the tail tip [m] for the Eq. 2 kinematics with amplitude scale a.

    The tip is at L1 sin(theta10) + L2 sin(theta10 + theta21) from the head axis (the head does not sway).
    """
    ph = np.linspace(0.0, 2.0 * math.pi, n, endpoint=False)
    t1 = a * A1 * np.sin(ph)
    y = L1 * np.sin(t1) + L2 * np.sin(t1 + a * A2 * np.sin(ph + phi))
    return float(y.max() - y.min())


def bainbridge_frequency(U: float, body_length: float) -> float:
    """Tail-beat frequency [Hz] of Bainbridge (1958), U = L (3 f - 4) / 4, for speed U [m/s], length L [m]."""
    return (4.0 * U / body_length + 4.0) / 3.0


def bio_table(
    body_length: float,
    strouhal: float,
    A1: float,
    A2: float,
    phi: float,
    L1: float,
    L2: float,
    v_max: float,
    n: int = 201,
) -> LookupTable:
    """The biological table: Bainbridge frequency and Strouhal amplitude for speeds 0..v_max [m/s]."""
    v = np.linspace(0.0, v_max, n)
    f = np.array([bainbridge_frequency(U, body_length) for U in v])
    app = strouhal * v / f  # St = f A_pp / U
    grid = np.linspace(0.0, 4.0, 801)
    excursion = np.array([tail_tip_excursion(s, A1, A2, phi, L1, L2) for s in grid])
    # the map is increasing while the links stay below a half turn; keep its increasing part
    top = int(np.argmax(excursion))
    if app.max() > excursion[top]:
        raise ValueError(
            f"table bio: a tail-tip excursion of {app.max():.4g} m (St = {strouhal:g} at {v_max:g} m/s) "
            f"is beyond the reach of the Eq. 2 kinematics ({excursion[top]:.4g} m)"
        )
    a = np.interp(app, excursion[: top + 1], grid[: top + 1])
    return LookupTable(v, f, a, source=f"bio (Bainbridge, St = {strouhal:g}, L = {body_length:g} m)")


def read_table_file(path: str | Path) -> LookupTable:
    """Read a table file: ``#`` comment lines, then rows ``v_cmd, frequency, amplitude`` (CSV, SI units).

    The first non-comment line may be a header with column names.
    """
    path = Path(path)
    if not path.is_file():
        raise ValueError(
            f"table: expected 'bio', 'robot' or the path of a table file, got {str(path)!r} (no such file)"
        )
    rows = []
    shape = None
    for number, line in enumerate(path.read_text().splitlines(), start=1):
        match = _SHAPE_LINE.match(line.strip())
        if match:
            try:
                shape = tuple(float(g) for g in match.groups())
            except ValueError:
                raise ValueError(f"table {path}: line {number}: expected three numbers in the gait shape") from None
        text = line.split("#", 1)[0].strip()
        if not text:
            continue
        cells = [c.strip() for c in text.split(",")]
        try:
            values = [float(c) for c in cells]
        except ValueError:
            if not rows:  # a header line
                continue
            raise ValueError(f"table {path}: line {number}: expected three numbers, got {line!r}") from None
        if len(values) != 3:
            raise ValueError(f"table {path}: line {number}: expected three numbers, got {line!r}")
        rows.append(values)
    if not rows:
        raise ValueError(f"table {path}: no rows")
    data = np.array(rows)
    return LookupTable(data[:, 0], data[:, 1], data[:, 2], source=str(path), shape=shape)


def write_table_file(
    path: str | Path, v, frequency, amplitude, header_lines: list[str], shape: tuple | None = None
) -> Path:
    """Write a table file readable by :func:`read_table_file` with ``header_lines`` as ``#`` comments.

    ``shape`` (A1, A2, phi) [rad], if given, is written as the ``# gait shape:`` line the controller checks.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    lines = [f"# {h}" if h else "#" for h in header_lines]
    if shape is not None:
        lines.append("# gait shape: A1 = {!r} rad, A2 = {!r} rad, phi = {!r} rad".format(*(float(x) for x in shape)))
    lines.append("v_cmd_m_per_s,frequency_Hz,amplitude_1")
    lines += [f"{vi:.6g},{fi:.6g},{ai:.6g}" for vi, fi, ai in zip(v, frequency, amplitude, strict=False)]
    path.write_text("\n".join(lines) + "\n")
    return path
