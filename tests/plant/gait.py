"""Shared helpers of the plant tests: a prescribed gait by stiff PD tracking, and a run loop.

The PD law is the tests' stand-in for prescribed kinematics (Eq. 2): the torque is the nominal 2x2 joint
inertia (D at theta = 0) times a second-order tracking law, sampled at each communication step and held,
as a co-simulation controller would. Its natural frequency ``wn`` is a parameter so that a frequency sweep
can scale it with the gait frequency.
"""

from __future__ import annotations

import math

import numpy as np

from fmus.plant.model import FishPlantModel, FishPlantParameters

A1, A2 = 0.3144, 1.0123  # theta10A, theta21A (Section 4) [rad]
WN, ZETA = 300.0, 0.7  # tracking law natural frequency [rad/s] and damping ratio
_M0 = FishPlantModel().mass_matrix(0.0, 0.0)[:2, :2]
_X, _SPEED, _TH1, _TH2, _OM1, _OM2 = (
    FishPlantModel.output_index(n) for n in ("x", "speed", "theta10", "theta21", "omega10", "omega21")
)


def torque_parameters(**kw) -> FishPlantParameters:
    """Plant parameters in torque mode (the joint torques M1, M2 are inputs), as the PD gait needs."""
    return FishPlantParameters(actuation="torque", **kw)


def torque_inputs(M1: float = 0.0, M2: float = 0.0, flow=(0.0,) * 6) -> np.ndarray:
    """The plant's full input vector with joint torques and flow velocities set, the muscle command zero."""
    u = FishPlantModel.default_inputs()
    u[:8] = (M1, M2, *flow)
    return u


def gait_parameters(f: float, phi: float, a1: float = A1, a2: float = A2, **kw) -> FishPlantParameters:
    """Torque-mode plant parameters starting on the reference trajectory of Eq. 2 at t = 0 (no start-up kick)."""
    w = 2 * math.pi * f
    return torque_parameters(
        theta10_0=0.0, theta21_0=a2 * math.sin(phi), omega10_0=a1 * w, omega21_0=a2 * w * math.cos(phi), **kw
    )


def pd_torques(
    t: float, y: np.ndarray, f: float, phi: float, a1: float = A1, a2: float = A2, wn: float = WN, zeta: float = ZETA
) -> tuple[float, float]:
    """(M1, M2) [N.m] tracking theta10* = a1 sin(2 pi f t), theta21* = a2 sin(2 pi f t + phi) from outputs y."""
    w = 2 * math.pi * f
    e1 = a1 * math.sin(w * t) - y[_TH1]
    e2 = a2 * math.sin(w * t + phi) - y[_TH2]
    de1 = a1 * w * math.cos(w * t) - y[_OM1]
    de2 = a2 * w * math.cos(w * t + phi) - y[_OM2]
    q1 = wn * wn * e1 + 2 * zeta * wn * de1
    q2 = wn * wn * e2 + 2 * zeta * wn * de2
    return _M0[0, 0] * q1 + _M0[0, 1] * q2, _M0[1, 0] * q1 + _M0[1, 1] * q2


def run_gait(
    params: FishPlantParameters,
    f: float,
    phi: float,
    t_end: float,
    h: float = 1e-3,
    flow: tuple[float, ...] = (0.0,) * 6,
    **pd,
) -> np.ndarray:
    """Outputs at t = 0, h, ..., t_end (rows) of the plant driven by :func:`pd_torques` with a constant flow."""
    model = FishPlantModel(params)
    model.initialize(0.0, model.default_inputs())
    u = torque_inputs(flow=flow)
    n = int(round(t_end / h))
    rows = np.empty((n + 1, len(FishPlantModel.OUTPUTS)))
    y = rows[0] = model.outputs(u)
    for k in range(n):
        t = k * h
        u[0], u[1] = pd_torques(t, y, f, phi, **pd)
        model.step(t, h, u)
        y = rows[k + 1] = model.outputs(u)
    return rows


def mean_speed(rows: np.ndarray, h: float, f: float, periods: int) -> float:
    """Mean forward speed [m/s] over the last ``periods`` whole gait periods of a run (rows every h)."""
    n = int(round(periods / f / h))
    assert abs(n * h * f - periods) < 1e-9, "choose h so that the window is a whole number of steps"
    return (rows[-1, _X] - rows[-1 - n, _X]) / (n * h)
