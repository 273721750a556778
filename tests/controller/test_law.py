"""The joint law, the filter, the references, the speed loop and the model state."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from fmus.controller.model import FishControllerModel, FishControllerParameters
from fmus.controller.table import write_table_file

from .helpers import run_model, synthetic_inputs

H = 1e-3


@pytest.mark.parametrize(
    "extra",
    [
        {},
        {"spindle": "hasan"},
        {"filter_placement": "torque"},
        {"filter_placement": "none", "table": "bio"},
    ],
)
def test_vmm_with_zero_H_and_Kv_equals_pm_bit_for_bit(extra):
    u = synthetic_inputs(3000, H)
    pm = run_model(FishControllerParameters(mode="PM", **extra), u, H)
    vmm = run_model(FishControllerParameters(mode="VMM", H1=0.0, H2=0.0, Kv1=0.0, Kv2=0.0, **extra), u, H)
    assert np.array_equal(pm, vmm), "VMM with H = Kv = 0 must be PM exactly"
    # and the spindle does change the VMM torque (so the comparison is not vacuous)
    vmm_full = run_model(FishControllerParameters(mode="VMM", **extra), u, H)
    assert np.max(np.abs(vmm_full[:, :2] - pm[:, :2])) > 1e-3


def _filter_response(freq: float, h: float, periods: int = 12) -> tuple[float, float]:
    """Amplitude ratio and phase lag [rad] of the torque filter d(s), measured through the model.

    With A1 = 0 the joint-1 reference is zero and M1 = d(s)[M_max1 K1 (0 - theta10)]; theta10 = -sin(w t)
    makes the filter input sin(w t).
    """
    p = FishControllerParameters(
        mode="PM", filter_placement="torque", M_max1=1.0, K1=1.0, A1=0.0, predict_fraction=0.0, open_loop_frequency=1.0
    )
    m = FishControllerModel(p)
    w = 2 * math.pi * freq
    n = int(round(periods / freq / h))
    t = np.arange(n) * h
    u = np.zeros(6)
    m.initialize(0.0, u)
    y = np.empty(n)
    for k in range(n):
        u[2] = -math.sin(w * t[k])
        y[k] = m.outputs(u)[0]
        m.step(t[k], h, u)
    keep = t >= (periods // 2) / freq  # after the transient (e^-6 at 6 periods of 1.6 Hz with tau = 0.1)
    c = np.mean(y[keep] * np.exp(-1j * w * t[keep])) * 2
    return abs(c), -np.angle(c / -1j)  # input sin = Im(e^{iwt}): coefficient -1j


def test_filter_unit_dc_gain_and_minus_3_db_at_corner():
    p = FishControllerParameters()
    fc = 1 / (2 * math.pi * p.tau_ed)
    h = 1e-4
    gain, lag = _filter_response(fc, h)
    # exact ZOH discretisation: |G| = 1/sqrt(2) up to O((w h)^2); the hold adds h/2 of delay to the phase
    assert gain == pytest.approx(1 / math.sqrt(2), rel=5e-3), f"gain at the corner {gain}"
    assert lag == pytest.approx(math.pi / 4 + 2 * math.pi * fc * h / 2, abs=2e-3), f"phase lag at the corner {lag}"
    assert 20 * math.log10(gain) == pytest.approx(-3.0103, abs=0.05)
    # DC: a constant input settles to itself exactly (fixed point of the recursion)
    m = FishControllerModel(
        dataclasses.replace(
            p,
            mode="PM",
            filter_placement="torque",
            M_max1=1.0,
            K1=1.0,
            A1=0.0,
            predict_fraction=0.0,
            open_loop_frequency=1.0,
        )
    )
    u = np.array([0, 0, -1.0, 0, 0, 0])
    m.initialize(0.0, u)
    for k in range(3000):  # 30 tau
        m.step(k * H, H, u)
    assert m.outputs(u)[0] == pytest.approx(1.0, abs=1e-12)


def test_filter_one_step_is_exact_for_a_held_input():
    p = FishControllerParameters(
        mode="PM", filter_placement="torque", M_max1=1.0, K1=1.0, A1=0.0, predict_fraction=0.0, open_loop_frequency=1.0
    )
    m = FishControllerModel(p)
    u = np.array([0, 0, -2.0, 0, 0, 0])
    m.initialize(0.0, u)
    m.step(0.0, 0.037, u)
    assert m.outputs(u)[0] == pytest.approx(2.0 * (1 - math.exp(-0.037 / p.tau_ed)), rel=1e-14)


def test_reference_is_continuous_through_a_frequency_step(tmp_path):
    table = write_table_file(tmp_path / "t.csv", [0.0, 1.0], [1.0, 3.0], [1.0, 1.0], ["constant amplitude"])
    p = FishControllerParameters(
        table=str(table), Kp=0.0, Ki=0.0, v_cmd_max=1.0, v_cmd_rate=0.0, gait_update="step"
    )  # a sudden step in f
    n = 2000
    u = np.zeros((n, 6))
    u[:, 0] = np.where(np.arange(n) < n // 2, 0.2, 0.9)  # f: 1.4 Hz -> 2.8 Hz at t = 1 s
    y = run_model(p, u, H)
    f = y[:, 6]
    assert f[n // 2 - 1] == pytest.approx(1.4) and f[n // 2] == pytest.approx(2.8)
    phase = y[:, 9]
    np.testing.assert_allclose(np.diff(phase), 2 * math.pi * f[:-1] * H, rtol=1e-12, err_msg="phase = 2 pi int f dt")
    for col, amp in ((2, p.A1), (3, p.A2)):
        jumps = np.abs(np.diff(y[:, col]))
        bound = amp * 2 * math.pi * f[:-1] * H * (1 + 1e-9)  # |d theta*/dt| <= a A 2 pi f over a step
        assert np.all(jumps <= bound), f"reference {col} jumps by {jumps.max():.3g} rad at the frequency step"


def test_gait_changes_once_per_tail_beat_on_the_step_boundary_after_the_beat(tmp_path):
    """gait_update = 'beat': a new (f, a) takes effect from the end of the step in which a tail beat ended."""
    table = write_table_file(tmp_path / "t.csv", [0.0, 1.0], [1.0, 3.0], [0.5, 1.5], ["steep"])
    p = FishControllerParameters(table=str(table), Kp=0.0, Ki=0.0, v_cmd_max=1.0, v_cmd_rate=0.0)
    h = 7e-3  # not a divisor of any beat: every beat ends inside a step
    n = 1000
    u = np.zeros((n, 6))
    u[:, 0] = np.where(np.arange(n) < n // 3, 0.2, 0.9)  # the table's gait jumps at t = 2.331 s
    y = run_model(p, u, h)
    f, a, phase = y[:, 6], y[:, 7], y[:, 9]
    np.testing.assert_allclose(np.diff(phase), 2 * math.pi * f[:-1] * h, rtol=1e-12, err_msg="one gait per step")
    changes = np.nonzero(np.diff(f))[0]
    # the gait starts at the table's for the speed at t0 (0 m/s); it takes the command's after the first beat,
    # and the new command's after the first beat that ends after the command changed
    assert len(changes) == 2, changes
    for k in changes:
        beat = 2 * math.pi * math.floor(phase[k + 1] / (2 * math.pi))
        assert phase[k] < beat <= phase[k + 1], "the switch follows the step in which the beat ended"
    k = changes[1]
    assert f[k + 1] == pytest.approx(2.8) and a[k + 1] == pytest.approx(1.4)
    assert k >= n // 3 - 1
    # and no switch anywhere else: between beats the gait is constant
    beats = np.nonzero(np.floor(phase[1:] / (2 * math.pi)) > np.floor(phase[:-1] / (2 * math.pi)))[0]
    assert set(changes) <= set(beats)


def test_rest_angle_is_the_exact_filter_response_whatever_the_step():
    """The reference filter sees the Eq. 2 sinusoid itself: its rest angle does not depend on the step."""
    p = FishControllerParameters(mode="PM", open_loop_frequency=2.3, open_loop_amplitude=1.0)
    rest = FishControllerModel.output_index("theta21_rest")
    ends = []
    for h in (1e-4, 5e-3, 20e-3):
        m = FishControllerModel(p)
        u = np.zeros(6)
        m.initialize(0.0, u)
        for k in range(int(round(1.0 / h))):
            m.step(k * h, h, u)
        ends.append(m.outputs(u)[rest])
    # closed form at t = 1 s from rest at 0: g = g_ss(t) - e^(-t/tau) g_ss(0), g_ss the steady response
    w, tau = 2 * math.pi * 2.3, p.tau_ed
    gss = lambda t: p.A2 * (math.sin(w * t + p.phi) - w * tau * math.cos(w * t + p.phi)) / (1 + (w * tau) ** 2)  # noqa: E731
    exact = gss(1.0) - math.exp(-1.0 / tau) * gss(0.0)
    np.testing.assert_allclose(ends, exact, rtol=0, atol=1e-12)


def test_rest_angle_derivatives_are_those_of_the_filter_response():
    """rate, acc and jerk are the derivatives of the rest angle: a Taylor step predicts the next value."""
    p = FishControllerParameters(mode="PM", open_loop_frequency=2.0, open_loop_amplitude=1.2)
    m = FishControllerModel(p)
    u = np.zeros(6)
    m.initialize(0.0, u)
    for k in range(300):
        m.step(k * 1e-3, 1e-3, u)
    names = ["theta10_rest", "theta10_rest_rate", "theta10_rest_acc", "theta10_rest_jerk"]
    g0, g1, g2, g3 = (m.outputs(u)[FishControllerModel.output_index(n)] for n in names)
    for h in (1e-3, 4e-3):
        m2 = FishControllerModel(p)
        m2.set_state(m.get_state())
        m2.step(0.3, h, u)
        got = m2.outputs(u)[FishControllerModel.output_index("theta10_rest")]
        taylor = g0 + h * g1 + h * h / 2 * g2 + h**3 / 6 * g3
        # the Taylor remainder: the 4th derivative, about (w^4 + ...) A h^4 / 24
        assert abs(got - taylor) < 2.0 * (2 * math.pi * 2.0) ** 4 * 0.38 * h**4 / 24 + 1e-15


def test_reference_is_eq2():
    u = synthetic_inputs(500, H)
    y = run_model(FishControllerParameters(), u, H)
    a, ph = y[:, 7], y[:, 9]
    p = FishControllerParameters()
    np.testing.assert_allclose(y[:, 2], a * p.A1 * np.sin(ph), atol=1e-15)
    np.testing.assert_allclose(y[:, 3], a * p.A2 * np.sin(ph + p.phi), atol=1e-15)


def test_pm_torque_is_the_scaled_proportional_law():
    u = synthetic_inputs(200, H)
    p = FishControllerParameters(mode="PM", filter_placement="none", predict_fraction=0.0)
    y = run_model(p, u, H)
    np.testing.assert_allclose(y[:, 0], p.M_max1 * p.K1 * (y[:, 2] - u[:, 2]), rtol=1e-13)
    np.testing.assert_allclose(y[:, 1], p.M_max2 * p.K2 * (y[:, 3] - u[:, 3]), rtol=1e-13)


def test_bracket_is_clamped_at_zero():
    # a huge spindle gain drives K + H e negative on half the cycle: the clamp keeps the torque's sign
    u = synthetic_inputs(1000, H)
    p = FishControllerParameters(mode="VMM", filter_placement="none", predict_fraction=0.0, H2=100.0, Kv2=0.0)
    y = run_model(p, u, H)
    bracket = y[:, 1] / (p.M_max2 * (y[:, 3] - u[:, 3]))
    assert bracket.min() >= -1e-12
    assert np.mean(bracket < 1e-12) > 0.05, "the clamp should be active part of the time"


def test_speed_loop_drives_a_first_order_plant_to_v_ref():
    # stand-in plant: T dv/dt = k f - v (speed proportional to tail-beat frequency, lag T)
    p = FishControllerParameters(Kp=0.5, Ki=1.0)
    m = FishControllerModel(p)
    k_plant, T = 0.11, 0.5  # the robot table would overshoot or undershoot this plant: the loop must correct
    v, v_ref = 0.0, 0.35
    u = np.array([v_ref, v, 0, 0, 0, 0])
    m.initialize(0.0, u)
    n = 40000
    for k in range(n):
        u[1] = v
        f = m.outputs(u)[6]
        m.step(k * H, H, u)
        v += H / T * (k_plant * f - v) if T > H else 0.0
    assert v == pytest.approx(v_ref, abs=1e-3), f"speed {v} after {n * H} s"


def test_speed_loop_anti_windup():
    p = FishControllerParameters(Kp=0.5, Ki=1.0, v_cmd_rate=0.0)
    m = FishControllerModel(p)
    u = np.array([5.0, 0.0, 0, 0, 0, 0])  # unreachable: v_cmd saturates at v_cmd_max
    m.initialize(0.0, u)
    for k in range(5000):
        m.step(k * H, H, u)
    assert m.outputs(u)[8] == p.v_cmd_max
    # integral frozen at the value where the output saturated, not 5 s of error
    assert m._integral * p.Ki < p.v_cmd_max
    u[0], u[1] = 0.2, 0.2  # back to a reachable set speed: leaves saturation at once
    assert m.outputs(u)[8] < p.v_cmd_max


@pytest.mark.parametrize("spindle", ["fuzzy", "hasan"])
def test_state_round_trip_restores_a_run_bit_for_bit(spindle):
    u = synthetic_inputs(1500, H)
    p = FishControllerParameters(spindle=spindle, filter_placement="torque" if spindle == "hasan" else "reference")
    m = FishControllerModel(p)
    m.initialize(0.0, u[0])
    run_model(p, u[:500], H, model=m)
    snap = m.get_state()
    first = run_model(p, u[500:], H, model=m, k0=500)
    m.set_state(snap)
    again = run_model(p, u[500:], H, model=m, k0=500)
    assert np.array_equal(first, again)


@pytest.mark.parametrize(
    "field, value, message",
    [
        ("mode", "XYZ", "mode: expected one of PM, VMM, got 'XYZ'"),
        ("tau_ed", -0.1, "tau_ed: expected > 0 s, got -0.1"),
        ("Kp", -0.5, "Kp: expected >= 0, got -0.5"),
        (
            "table",
            "no/such/table.csv",
            "table: expected 'bio', 'robot', 'best_shape', 'robot_reactive' or the path of an existing table file",
        ),
        ("filter_placement", "after", "filter_placement: expected one of"),
        ("spindle", "golgi", "spindle: expected one of fuzzy, hasan"),
        ("v_cmd_max", -1.0, "v_cmd_max: expected more than v_cmd_min"),
        ("hasan_c", 1.0, "hasan_c: expected > 1, got 1.0"),
        ("hasan_g", 1.5, "hasan_g: expected 0 < g < hasan_x0 = 1.0, got 1.5"),
    ],
)
def test_invalid_parameters_give_a_clear_error(field, value, message):
    # the values are checked by the parameters, the table file when the model reads it
    with pytest.raises(ValueError, match=message.replace("(", r"\(").replace(")", r"\)")):
        FishControllerModel(FishControllerParameters(**{field: value}))


def test_commanded_speed_slews_at_the_rate_limit_without_winding_up():
    rate = 0.25
    p = FishControllerParameters(Kp=0.5, Ki=1.0, v_cmd_rate=rate)
    m = FishControllerModel(p)
    u = np.array([0.4, 0.0, 0, 0, 0, 0])  # at rest, asked for 0.4 m/s: the PI wants 0.6 at once
    m.initialize(0.0, u)
    assert m.outputs(u)[8] == 0.0  # starts at the gait of the present speed
    v_cmd = []
    for k in range(800):
        m.step(k * H, H, u)
        v_cmd.append(m.outputs(u)[8])
    v_cmd = np.array(v_cmd)
    ramp = v_cmd[v_cmd < 0.5]
    np.testing.assert_allclose(np.diff(ramp), rate * H, rtol=1e-9, err_msg="the command moves at the rate limit")
    # the integrator only ran while the command was not limited by the slew
    limited = int(np.sum(v_cmd < v_cmd[-1]))
    assert m._integral == pytest.approx(0.4 * (800 - limited) * H, rel=0.05, abs=2e-3)


def test_spindle_low_pass_is_the_exact_first_order_response():
    # a joint held still at a fixed offset gives a constant raw spindle signal; the used one approaches it
    # as 1 - exp(-t / spindle_tau) from zero
    tau = 0.01
    base = dict(mode="VMM", open_loop_frequency=1e-9, open_loop_amplitude=0.0, fuzzy_min_amplitude=1.0)
    raw = FishControllerModel(FishControllerParameters(spindle_tau=0.0, **base))
    low = FishControllerModel(FishControllerParameters(spindle_tau=tau, **base))
    u = np.array([0.0, 0.0, 0.1, -0.2, 0.0, 0.0])
    raw.initialize(0.0, u)
    low.initialize(0.0, u)
    e_raw = raw.outputs(u)[4:6]
    assert np.all(np.abs(e_raw) > 0.01)
    for k in range(25):
        low.step(k * H, H, u)
        raw.step(k * H, H, u)
        np.testing.assert_allclose(low.outputs(u)[4:6], e_raw * -math.expm1(-(k + 1) * H / tau), rtol=1e-12)
    np.testing.assert_array_equal(raw.outputs(u)[4:6], e_raw)


def test_the_command_held_over_a_step_ends_where_the_next_command_starts():
    """What the plant holds over a step (k + k_rate h, the rest angle's Taylor series) meets the next command:
    the stiffness exactly (the rate is the secant of the filters), the rest angle to the Taylor remainder, in
    every step, including those in which a tail beat ended."""
    h = 5e-3
    u = synthetic_inputs(1200, h)
    y = run_model(FishControllerParameters(mode="VMM"), u, h)
    col = {p.name: k for k, p in enumerate(FishControllerModel.OUTPUTS)}
    f = y[:, col["frequency"]]
    assert np.ptp(f) > 0.1, "the gait must change (per beat), or the beat steps are not tested"
    for j, ang in ((1, "theta10"), (2, "theta21")):
        k, rate = y[:, col[f"k{j}"]], y[:, col[f"k{j}_rate"]]
        assert np.ptp(k) > 1.0, "the stiffness must move"
        # from the second step on (before the first, the rate is the filters' tangent), except where the set
        # point itself steps (Kv (v* - v) jumps with it)
        same = np.r_[False, u[1:-1, 0] == u[2:, 0]]
        np.testing.assert_allclose(
            (k[:-1] + rate[:-1] * h)[same], k[1:][same], rtol=1e-12, atol=1e-9, err_msg=f"k{j} hold vs the next command"
        )
        assert same.sum() == len(same) - 2
        g = [y[:, col[f"{ang}_rest{d}"]] for d in ("", "_rate", "_acc", "_jerk")]
        taylor = g[0][:-1] + h * (g[1][:-1] + h * (g[2][:-1] / 2 + h * g[3][:-1] / 6))
        # remainder of the third-order series: |g''''| h^4 / 24 with |g''''| <= (2 pi f)^4 a A (1 + 1/(w tau)...)
        # bounded here generously by 2 (2 pi f_max)^4 a_max A h^4 / 24
        w = 2 * math.pi * f.max()
        bound = 2 * w**4 * y[:, col["amplitude"]].max() * 1.0123 * h**4 / 24
        assert np.max(np.abs(taylor - g[0][1:])) < bound, f"{ang} rest angle hold vs the next command"
