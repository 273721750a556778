"""The integrator inside step() against scipy's DOP853, the runaway guard, parameter checks and FMU state."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from fmus.plant.model import FishPlantModel

from .gait import gait_parameters, pd_torques, torque_inputs, torque_parameters

H = 1e-3
X0 = 2  # index of X0 in the (paper-frame) state; x = -X0


def _open_loop(t, y):
    w = 2 * math.pi * 2.2
    return 3.0 * math.sin(w * t), 1.0 * math.sin(w * t - math.pi / 2)


def _pd_gait(t, y):
    return pd_torques(t, y, 2.2, -math.pi / 2)


def _reference_and_model(torques, params, t_end):
    """The same ODE with the torques held per 1 ms step: DOP853 (rtol 1e-10) per step vs the model."""
    ref, model = FishPlantModel(params), FishPlantModel(params)
    ref.initialize(0.0, ref.default_inputs())
    model.initialize(0.0, model.default_inputs())
    u_ref, u = torque_inputs(), torque_inputs()
    s = ref.state
    for k in range(int(round(t_end / H))):
        t = k * H
        ref.set_state((t, *s, *ref.get_state()[7:]))  # ref.outputs() from the reference state feeds its own torques
        u_ref[:2] = torques(t, ref.outputs(u_ref))
        sol = solve_ivp(lambda _, z: ref.derivatives(z, u_ref), (t, t + H), s, method="DOP853", rtol=1e-10, atol=1e-12)
        s = sol.y[:, -1]
        u[:2] = torques(t, model.outputs(u))
        model.step(t, H, u)
    return s, model.state


@pytest.mark.slow
@pytest.mark.parametrize("torques", [_open_loop, _pd_gait], ids=["open-loop", "pd-gait"])
def test_ten_seconds_at_1ms_match_dop853(torques):
    params = gait_parameters(2.2, -math.pi / 2) if torques is _pd_gait else torque_parameters()
    ref, got = _reference_and_model(torques, params, 10.0)
    err = np.abs(got - ref)
    # the bar: 1e-6 m in x and 1e-6 rad in the angles (measured: a few 1e-8 m, 1e-9 rad)
    assert err[X0] < 1e-6, f"x error {err[X0]:.3g} m"
    assert err[0] < 1e-6 and err[1] < 1e-6, f"angle errors {err[:2]} rad"
    assert abs(ref[X0]) > 0.02, "the fish must really swim"


def test_substeps_follow_max_substep():
    # a 1 ms step with max_substep 0.5 ms is exactly two 0.5 ms steps, and ten 0.1 ms steps with 0.1 ms
    u = np.array([0.7, -0.3, 0.05, 0.0, 0.1, -0.1, 0.0, 0.2])
    p = torque_parameters(omega10_0=2.0, speed_0=0.3)
    a, b = FishPlantModel(p), FishPlantModel(p)
    a.initialize(0.0, a.default_inputs())
    b.initialize(0.0, b.default_inputs())
    a.step(0.0, 1e-3, u)
    b.step(0.0, 5e-4, u)
    b.step(5e-4, 5e-4, u)
    np.testing.assert_array_equal(a.state, b.state)
    assert a.t == 1e-3


def test_state_round_trip_reproduces_the_run():
    model = FishPlantModel(gait_parameters(2.2, -math.pi / 2))
    model.initialize(0.0, model.default_inputs())
    u = torque_inputs()
    for k in range(100):
        u[:2] = _pd_gait(k * H, model.outputs(u))
        model.step(k * H, H, u)
    snap = model.get_state()
    first = []
    for k in range(100, 200):
        model.step(k * H, H, u)
        first.append(model.outputs(u))
    model.set_state(snap)
    again = []
    for k in range(100, 200):
        model.step(k * H, H, u)
        again.append(model.outputs(u))
    np.testing.assert_array_equal(first, again)


def test_runaway_is_an_error_with_a_message():
    model = FishPlantModel(torque_parameters())
    model.initialize(0.0, model.default_inputs())
    with pytest.raises(FloatingPointError, match="runaway.*max_omega"):
        for k in range(1000):
            model.step(k * H, H, np.array([1e4, 0, 0, 0, 0, 0, 0, 0]))
    model = FishPlantModel(torque_parameters(max_speed=0.5))
    model.initialize(0.0, model.default_inputs())
    with pytest.raises(FloatingPointError, match=r"speed = 0\.5.*max_speed 0\.5"):
        for k in range(10000):
            model.step(k * H, H, np.array([0, 0, 2.0, 0, 2.0, 0, 2.0, 0]))  # a 2 m/s tail current pushes it


def test_nan_input_is_an_error_not_garbage():
    model = FishPlantModel(torque_parameters())
    model.initialize(0.0, model.default_inputs())
    with pytest.raises(FloatingPointError, match="non-finite"):
        model.step(0.0, H, np.array([math.nan, 0, 0, 0, 0, 0, 0, 0]))


@pytest.mark.parametrize(
    "name, value, expected",
    [
        ("m0", -0.8, r"^m0: expected > 0 kg, got -0\.8$"),
        ("Jc1", -1e-3, r"^Jc1: expected >= 0 kg\.m2, got -0\.001$"),
        ("Lc1", -0.1, r"^Lc1: expected >= 0 m, got -0\.1$"),
        ("rho", math.nan, "rho: expected a finite number"),
        ("Ld2", 0.2, "Ld2: expected a point on the link"),
        ("max_substep", 0.0, r"^max_substep: expected > 0 s, got 0\.0$"),
    ],
)
def test_invalid_parameters_name_the_field(name, value, expected):
    with pytest.raises(ValueError, match=expected):
        torque_parameters(**{name: value})
