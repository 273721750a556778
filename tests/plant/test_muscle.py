"""The plant's muscle mode and its energy integrals, against independent references.

- Muscle mode: the torque M = max(k + k' tau, 0) (rest(tau) - theta), evaluated at every stage, is checked
  against scipy's DOP853 on the torque-mode equations with the same torque written out by the test.
- Energy integrals: the joint work, the useful work of Eq. 11, the losses and the flow work close the energy
  balance at any communication step, and agree with quadratures of a fine reference solution.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from fmus.plant.model import FishPlantModel, FishPlantParameters

from .gait import torque_inputs, torque_parameters

NAMES = [p.name for p in FishPlantModel.OUTPUTS]
IDX = {n: k for k, n in enumerate(NAMES)}
IN = {p.name: k for k, p in enumerate(FishPlantModel.INPUTS)}
FLOW = (0.05, 0.0, 0.04, 0.1, -0.02, 0.15)  # a uniform-ish current with shear: the flow does work


def _command(t: float, f: float = 2.2) -> dict[str, float]:
    """A muscle command with stiffness ripple and a sinusoidal rest angle, as its Taylor data at t."""
    w = 2 * math.pi * f
    cmd = {}
    for j, ang, k0, amp, ph in ((1, "theta10", 400.0, 0.3, 0.0), (2, "theta21", 150.0, 0.8, -math.pi / 2)):
        cmd[f"k{j}"] = k0 * (1 + 0.3 * math.sin(3 * t))
        cmd[f"k{j}_rate"] = k0 * 0.9 * math.cos(3 * t)
        cmd[f"{ang}_rest"] = amp * math.sin(w * t + ph)
        cmd[f"{ang}_rest_rate"] = amp * w * math.cos(w * t + ph)
        cmd[f"{ang}_rest_acc"] = -amp * w * w * math.sin(w * t + ph)
        cmd[f"{ang}_rest_jerk"] = -amp * w**3 * math.cos(w * t + ph)
    return cmd


def _muscle_inputs(t: float) -> np.ndarray:
    u = FishPlantModel.default_inputs()
    u[2:8] = FLOW
    for name, value in _command(t).items():
        u[IN[name]] = value
    return u


def _hold_torque(cmd: dict, tau: float, th1: float, th2: float) -> tuple[float, float]:
    """The muscle torque of the held command, written out independently of the model."""
    out = []
    for j, ang, th in ((1, "theta10", th1), (2, "theta21", th2)):
        k = max(cmd[f"k{j}"] + cmd[f"k{j}_rate"] * tau, 0.0)
        rest = (
            cmd[f"{ang}_rest"]
            + cmd[f"{ang}_rest_rate"] * tau
            + cmd[f"{ang}_rest_acc"] * tau**2 / 2
            + cmd[f"{ang}_rest_jerk"] * tau**3 / 6
        )
        out.append(k * (rest - th))
    return out[0], out[1]


def _on_the_rest_trajectory() -> FishPlantParameters:
    """Muscle-mode parameters starting where the command's rest angles are at t = 0 (no start-up kick)."""
    c = _command(0.0)
    return FishPlantParameters(
        theta10_0=c["theta10_rest"],
        theta21_0=c["theta21_rest"],
        omega10_0=c["theta10_rest_rate"],
        omega21_0=c["theta21_rest_rate"],
    )


def _run_muscle(h: float, t_end: float) -> np.ndarray:
    model = FishPlantModel(_on_the_rest_trajectory())
    model.initialize(0.0, model.default_inputs())
    rows = [model.outputs(_muscle_inputs(0.0))]
    for n in range(int(round(t_end / h))):
        t = n * h
        u = _muscle_inputs(t)
        model.step(t, h, u)
        rows.append(model.outputs(u))
    return np.array(rows)


def test_muscle_mode_matches_a_reference_solution_of_the_held_command():
    """Per step of h the command is held from the step start; DOP853 integrates the same torque law."""
    h, t_end = 5e-3, 1.0
    got = _run_muscle(h, t_end)
    p = _on_the_rest_trajectory()
    torque = FishPlantModel(
        torque_parameters(**{k: getattr(p, k) for k in ("theta10_0", "theta21_0", "omega10_0", "omega21_0")})
    )
    torque.initialize(0.0, torque.default_inputs())
    y = torque.state
    for n in range(int(round(t_end / h))):
        t = n * h
        cmd = _command(t)

        def rhs(tt, s, cmd=cmd, t=t):
            m1, m2 = _hold_torque(cmd, tt - t, s[0], s[1])
            return torque.derivatives(s, torque_inputs(m1, m2, FLOW))

        y = solve_ivp(rhs, (t, t + h), y, method="DOP853", rtol=1e-11, atol=1e-12).y[:, -1]
    assert np.ptp(got[:, IDX["theta21"]]) > 0.5, "the muscle must really move the tail"
    # RK4 at the 0.5 ms substep against DOP853 after 1 s: measured 4e-9 rad, x 6e-9 m, speed 6e-8 m/s
    np.testing.assert_allclose(got[-1, [IDX["theta10"], IDX["theta21"]]], y[:2], rtol=0, atol=3e-8)
    assert abs(got[-1, IDX["x"]] - (-y[2])) < 3e-8
    assert abs(got[-1, IDX["speed"]] - (-y[5])) < 3e-7


def test_torque_output_is_the_muscle_torque_at_the_end_of_the_step():
    model = FishPlantModel(FishPlantParameters())
    model.initialize(0.0, model.default_inputs())
    u = _muscle_inputs(0.0)
    y0 = model.outputs(u)
    s = model.state
    assert (y0[IDX["torque1"]], y0[IDX["torque2"]]) == _hold_torque(_command(0.0), 0.0, s[0], s[1])
    h = 4e-3
    model.step(0.0, h, u)
    y1 = model.outputs(u)  # the same inputs: the torque at the end of the step, from the held command
    s = model.state
    assert y1[IDX["torque1"]] == pytest.approx(_hold_torque(_command(0.0), h, s[0], s[1])[0], rel=1e-12)
    assert y1[IDX["power2"]] == pytest.approx(y1[IDX["torque2"]] * y1[IDX["omega21"]], rel=1e-12)
    y2 = model.outputs(_muscle_inputs(h))  # a new command does not change what acted at the end of the step
    assert np.array_equal(y2[[IDX["torque1"], IDX["torque2"]]], y1[[IDX["torque1"], IDX["torque2"]]])


@pytest.mark.parametrize("h", [1e-3, 10e-3])
def test_energy_integrals_close_the_balance_at_any_step(h):
    """work1 + work2 + flow_work - losses = change of kinetic energy, to rounding, whatever the step."""
    rows = _run_muscle(h, 2.0)
    ke = rows[:, IDX["kinetic_energy"]]
    joint = rows[:, IDX["work1"]] + rows[:, IDX["work2"]]
    losses = rows[:, IDX["head_drag_loss"]] + rows[:, IDX["body_plate_loss"]] + rows[:, IDX["tail_plate_loss"]]
    balance = joint + rows[:, IDX["flow_work"]] - losses - (ke - ke[0])
    throughput = rows[-1, IDX["work1_positive"]] + rows[-1, IDX["work2_positive"]] + losses[-1]
    assert abs(rows[-1, IDX["flow_work"]]) > 1e-3, "the flow must do work"
    assert throughput > 10.0
    # RK4's local error on the quadrature states, O(dt^5) per substep: measured 1.0e-9 of the throughput at both steps
    assert np.abs(balance).max() < 1e-8 * throughput


def test_energy_integrals_against_quadratures_of_a_fine_run():
    """At a coarse step the integrals equal the trapezoid quadrature of a 0.1 ms run's sampled powers."""
    coarse = _run_muscle(5e-3, 1.0)
    fine = _run_muscle(1e-4, 1.0)
    t = np.linspace(0.0, 1.0, fine.shape[0])
    P1, P2 = fine[:, IDX["power1"]], fine[:, IDX["power2"]]
    thrust_speed = fine[:, IDX["thrust"]] * fine[:, IDX["speed"]]
    quad = {
        "work1": np.trapezoid(P1, t),
        "work2": np.trapezoid(P2, t),
        "work1_positive": np.trapezoid(np.maximum(P1, 0.0), t),
        "work2_positive": np.trapezoid(np.maximum(P2, 0.0), t),
        "useful_work": np.trapezoid(thrust_speed, t),
    }
    for name, value in quad.items():
        # the trapezoid rule at 0.1 ms on a ~40 Hz-rich power: about 1e-5 relative
        assert coarse[-1, IDX[name]] == pytest.approx(value, rel=2e-4, abs=1e-4), name
    assert coarse[-1, IDX["work1_positive"]] >= coarse[-1, IDX["work1"]]
    # the same command held per 5 ms or 0.1 ms differs only by the hold: the integrals agree closely
    assert coarse[-1, IDX["useful_work"]] == pytest.approx(fine[-1, IDX["useful_work"]], rel=2e-3)


def test_still_water_has_no_flow_work_and_losses_are_the_dissipation():
    model = FishPlantModel(FishPlantParameters())
    model.initialize(0.0, model.default_inputs())
    u = _muscle_inputs(0.0)
    u[2:8] = 0.0
    for n in range(400):
        cmd_u = _muscle_inputs(n * 5e-3)
        cmd_u[2:8] = 0.0
        model.step(n * 5e-3, 5e-3, cmd_u)
    y = model.outputs(cmd_u)
    assert abs(y[IDX["flow_work"]]) < 1e-10 * y[IDX["tail_plate_loss"]]
    assert min(y[IDX["head_drag_loss"]], y[IDX["body_plate_loss"]], y[IDX["tail_plate_loss"]]) > 0.0


def test_negative_stiffness_is_clamped_to_a_slack_muscle():
    model = FishPlantModel(FishPlantParameters(theta21_0=0.3))
    model.initialize(0.0, model.default_inputs())
    u = FishPlantModel.default_inputs()
    u[IN["k2"]], u[IN["k2_rate"]] = -50.0, -10.0  # a slack muscle: no torque at all
    u[IN["theta21_rest"]] = -1.0
    model.step(0.0, 0.01, u)
    y = model.outputs(u)
    assert y[IDX["torque2"]] == 0.0 and y[IDX["work2"]] == 0.0


def test_torque_mode_ignores_the_muscle_command_and_muscle_mode_the_torques():
    u = _muscle_inputs(0.0)
    u[IN["M1"]], u[IN["M2"]] = 3.0, -1.0
    a = FishPlantModel(torque_parameters())
    a.initialize(0.0, a.default_inputs())
    b = FishPlantModel(torque_parameters())
    b.initialize(0.0, b.default_inputs())
    a.step(0.0, 0.01, u)
    b.step(0.0, 0.01, torque_inputs(3.0, -1.0, FLOW))
    assert np.array_equal(a.state, b.state)
    c = FishPlantModel(FishPlantParameters())
    c.initialize(0.0, c.default_inputs())
    d = FishPlantModel(FishPlantParameters())
    d.initialize(0.0, d.default_inputs())
    c.step(0.0, 0.01, u)
    u[IN["M1"]] = u[IN["M2"]] = 0.0
    d.step(0.0, 0.01, u)
    assert np.array_equal(c.state, d.state)


def test_invalid_actuation_names_the_parameter():
    with pytest.raises(ValueError, match="actuation: expected one of muscle, torque, got 'spring'"):
        FishPlantParameters(actuation="spring")
