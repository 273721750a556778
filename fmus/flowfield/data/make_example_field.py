"""Write ``karman_window.npz``: the default von Karman street sampled on a window that moves with the fish.

The file is an example of the recorded-field format (see docs/flowfield.md, "Recorded field"):

- arrays ``x[nx]``, ``y[ny]`` [m] (grid axes), ``t[nt]`` [s] (frame times), ``u[nt, ny, nx]``, ``v[nt, ny, nx]`` [m/s];
- ``meta``: a JSON string with ``units``, a description, the street it was sampled from and the replay
  parameters that reproduce that street (``kind = "recorded"``, ``frame_u``, ``periodic``...).

The street is the flow-field component's default one (Gamma = 0.25 m2/s, a = 0.6 m, h = 0.28055 a,
rc = 0.05 m, drifting toward +x at (Gamma / 2a) tanh(pi h / a) in still water). The window moves toward +x at
``FRAME_U`` = 0.45 m/s (the fish's nominal speed), so the street moves through it at V - FRAME_U and the
recording is periodic with T = a / |V - FRAME_U|; frames cover one period and the last one closes the cycle
(it equals the first). Velocities are stored as float32, as CFD exports often are.

The field is computed here independently of the component's code (numpy's complex tan for the closed-form
row sum, the Lamb-Oseen core correction on the nearest 2 * IMAGES + 1 images of each row), so replaying this
file against the analytic street also checks one implementation against the other.

Run ``python make_example_field.py [OUT]`` (numpy only; deterministic, byte for byte).
"""

from __future__ import annotations

import io
import json
import math
import sys
import zipfile
from pathlib import Path

import numpy as np

# The street (the component's defaults).
GAMMA = 0.25  # circulation magnitude [m2/s]
A = 0.6  # vortex spacing [m]
H = math.asinh(1.0) / math.pi * A  # row spacing [m], von Karman's stable ratio
RC = 0.05  # Lamb-Oseen core radius [m]
X_VORTEX, Y_CENTRE = 0.0, 0.0  # a vortex of the row at y = Y_CENTRE + H/2 is at x = X_VORTEX at t = 0 [m]
GAMMA_UPPER = GAMMA  # the wake of a body ahead of the fish (stream toward -x): the row at y > 0 turns counter-clockwise
DRIFT = GAMMA / (2.0 * A) * math.tanh(math.pi * H / A)  # self-induced street speed toward +x [m/s]
IMAGES = 3  # core correction on images -3..3: the next one is >= 3.5 a = 42 rc away, exp(-42^2) = 0

# The window: x_grid = x - FRAME_U t, y_grid = y.
FRAME_U = 0.45  # [m/s]
X_AXIS = np.round(np.linspace(-0.8, 0.4, 61), 12)  # dx = 0.02 m (a = 30 dx)
Y_AXIS = np.round(np.linspace(-0.3, 0.3, 31), 12)  # dy = 0.02 m
PERIOD = A / abs(DRIFT - FRAME_U)  # [s]
N_FRAMES = 65  # closed cycle: 64 intervals


def street_velocity(x: np.ndarray, y: np.ndarray, t: float) -> tuple[np.ndarray, np.ndarray]:
    """World-frame (u, v) [m/s] of the street at world points (x, y) [m] and time t [s]."""
    xu, yu = X_VORTEX + DRIFT * t, Y_CENTRE + 0.5 * H
    w = np.zeros(np.broadcast(x, y).shape, dtype=complex)
    for sign, x_row, y_row in ((1.0, xu, yu), (-1.0, xu + 0.5 * A, yu - H)):
        dx = x - x_row
        dx = dx - A * np.round(dx / A)  # nearest vortex of the row
        zeta = dx + 1j * (y - y_row)
        if np.min(np.abs(zeta)) < 1e-9:
            raise ValueError("a grid node falls on a vortex centre; shift the grid")
        w_row = np.cos(np.pi * zeta / A) / np.sin(np.pi * zeta / A) / (2j * A)  # point vortices, closed form
        for n in range(-IMAGES, IMAGES + 1):
            zn = zeta - n * A
            w_row -= np.exp(-(np.abs(zn) ** 2) / RC**2) / (2j * np.pi * zn)  # Lamb-Oseen cores
        w += sign * GAMMA_UPPER * w_row
    return w.real, -w.imag


def sample() -> dict[str, np.ndarray]:
    """The recording: the street seen from the moving window, frames over one period."""
    t_axis = np.linspace(0.0, PERIOD, N_FRAMES)
    xg, yg = np.meshgrid(X_AXIS, Y_AXIS)  # shape (ny, nx)
    u = np.empty((N_FRAMES, Y_AXIS.size, X_AXIS.size))
    v = np.empty_like(u)
    for k, t in enumerate(t_axis):
        u[k], v[k] = street_velocity(xg + FRAME_U * t, yg, t)
    u[-1], v[-1] = u[0], v[0]  # exactly periodic (equal to rounding already)
    return {"x": X_AXIS, "y": Y_AXIS, "t": t_axis, "u": u.astype(np.float32), "v": v.astype(np.float32)}


def metadata() -> dict:
    return {
        "units": {"x": "m", "y": "m", "t": "s", "u": "m/s", "v": "m/s"},
        "description": "Default von Karman street (Lamb-Oseen cores) sampled on a window moving at 0.45 m/s along +x; "
        "one period, the last frame closes the cycle.",
        "street": {
            "Gamma": GAMMA,
            "a": A,
            "h": H,
            "rc": RC,
            "x_vortex": X_VORTEX,
            "y_centre": Y_CENTRE,
            "stream_sign": -1,
            "drift_speed": DRIFT,
        },
        "replay": {
            "kind": "recorded",
            "data_file": "karman_window.npz",
            "frame_u": FRAME_U,
            "frame_v": 0.0,
            "x_offset": 0.0,
            "y_offset": 0.0,
            "t_offset": 0.0,
            "periodic": True,
            "period": 0.0,
        },
        "generator": "fmus/flowfield/data/make_example_field.py",
    }


def write_npz(path: Path, arrays: dict[str, np.ndarray], meta: dict) -> None:
    """An .npz readable by numpy.load, with fixed zip timestamps so the bytes are reproducible."""
    entries = {**arrays, "meta": np.array(json.dumps(meta, sort_keys=True))}
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as z:
        for name, arr in entries.items():
            buf = io.BytesIO()
            np.lib.format.write_array(buf, np.asarray(arr), allow_pickle=False)
            info = zipfile.ZipInfo(f"{name}.npy", date_time=(1980, 1, 1, 0, 0, 0))
            info.compress_type = zipfile.ZIP_DEFLATED
            z.writestr(info, buf.getvalue())


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    out = Path(argv[0]) if argv else Path(__file__).resolve().parent / "karman_window.npz"
    write_npz(out, sample(), metadata())
    print(f"wrote {out} ({out.stat().st_size / 1024:.0f} kB)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
