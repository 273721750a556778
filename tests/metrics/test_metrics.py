"""Metrics against synthetic signals with closed-form answers."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from cosim.analysis.metrics import (
    compute_metrics,
    efficiency_per_period,
    period_averaged_speed,
    period_boundaries,
    reference_phase,
)

DT = 1e-3


def run(t_stop: float, f, dt: float = DT, t0: float = 0.0, phase0: float = 0.0):
    """Time grid and the reference phase 2 pi int f dt (exact for constant or linear f)."""
    t = t0 + dt * np.arange(int(round((t_stop - t0) / dt)) + 1)
    if callable(f):
        fv = f(t)
        ph = phase0 + 2 * np.pi * np.concatenate(([0.0], np.cumsum(0.5 * (fv[1:] + fv[:-1]) * np.diff(t))))
    else:
        fv = np.full_like(t, float(f))
        ph = phase0 + 2 * np.pi * f * (t - t0)
    return t, fv, ph


def base_table(t, fv, ph, **cols):
    table = {"time": t, "controller.phase": ph, "controller.frequency": fv}
    table.update(cols)
    return table


def dumps(result):
    return json.dumps(result, allow_nan=False)  # raises on NaN/inf: the output must be NaN-free


# ---------------------------------------------------------------- periods


def test_linear_phase_ramp_gives_exact_period_boundaries():
    f, offset = 2.5, 0.3
    t, fv, ph = run(10.0, f, phase0=offset)
    tb = period_boundaries(t, ph)
    # phi = offset + 2 pi f t crosses 2 pi k at t_k = (k - offset / 2 pi) / f, k = 1 .. 25 inside [0, 10]
    k = np.arange(1, 26)
    exact = (k - offset / (2 * np.pi)) / f
    assert tb.size == exact.size, f"{tb.size} boundaries, expected {exact.size}"
    np.testing.assert_allclose(tb, exact, atol=1e-9, err_msg="linear interpolation of a linear phase is exact")
    # a phase wrapped to [0, 2 pi) gives the same boundaries after unwrapping
    wrapped = {"time": t, "controller.phase": np.mod(ph, 2 * np.pi)}
    ph2, source = reference_phase(wrapped)
    assert source == "phase"
    np.testing.assert_allclose(period_boundaries(t, ph2), exact, atol=1e-9)


def test_chirp_boundaries_within_interpolation_error():
    f0, c = 2.0, 0.05  # f(t) = f0 + c t
    t, fv, ph = run(20.0, lambda t: f0 + c * t)
    tb = period_boundaries(t, ph)
    k = np.arange(0, int(ph[-1] / (2 * np.pi)) + 1)
    exact = (-f0 + np.sqrt(f0**2 + 2 * c * k)) / c  # f0 t + c t^2 / 2 = k
    # linear interpolation of phi between samples: time error <= phi'' dt^2 / (8 phi') = c dt^2 / (8 f)
    assert tb.size == exact.size
    np.testing.assert_allclose(tb, exact, atol=c * DT**2 / (8 * f0) + 1e-12, err_msg="chirp period boundaries")


def test_phase_from_frequency_and_from_reference_zero_crossings():
    f = 2.2
    t, fv, ph = run(6.0, f)
    exact = np.arange(0, 14) / f  # 6 s x 2.2 Hz = 13.2 cycles
    ph_f, src_f = reference_phase({"time": t, "controller.frequency": fv})
    assert src_f == "frequency"
    np.testing.assert_allclose(period_boundaries(t, ph_f), exact, atol=1e-9)
    ph_r, src_r = reference_phase({"time": t, "controller.theta10_ref": 0.3 * np.sin(ph)})
    assert src_r == "theta10_ref"
    tb = period_boundaries(t, ph_r)
    # upward zero crossings of the sampled sinusoid, located by linear interpolation: error ~ dt^3 curvature terms
    np.testing.assert_allclose(tb, exact[1:], atol=1e-8, err_msg="zero-crossing period boundaries")


# ---------------------------------------------------------------- phase lag, amplitudes, torques


@pytest.mark.parametrize("lag_deg", [30.0, 38.0, -20.0, 170.0])
def test_phase_lag_recovered(lag_deg):
    f, A, B = 2.2, 0.3144, 0.25
    t, fv, ph = run(10.0, f)
    lag = math.radians(lag_deg)
    ref = A * np.sin(ph)
    act = B * np.sin(ph - lag) + 0.05 + 0.04 * np.sin(3 * ph + 1.0)  # offset and a harmonic must not matter
    table = base_table(t, fv, ph, **{"controller.theta10_ref": ref, "plant.theta10": act})
    seg = compute_metrics(table, [{"start": 0.0, "stop": 10.0, "v_ref": 0.4}])["segments"][0]
    # trapezoid in phi with dphi = 2 pi f dt: relative error O(dphi^2)
    tol_deg = math.degrees((2 * np.pi * f * DT) ** 2)
    assert seg["phase_lag_joint1_deg"] == pytest.approx(lag_deg, abs=tol_deg), seg["phase_lag_joint1_deg"]
    assert seg["theta10_amplitude"] == pytest.approx(B, rel=(2 * np.pi * f * DT) ** 2)
    assert seg["theta10_ref_amplitude"] == pytest.approx(A, rel=(2 * np.pi * f * DT) ** 2)
    assert seg["theta10_offset"] == pytest.approx(0.05, abs=1e-9)


def test_phase_lag_with_varying_frequency_and_without_phase_column():
    t, fv, ph = run(12.0, lambda t: 2.0 + 0.04 * t)
    ref, act = np.sin(ph), 0.8 * np.sin(ph - math.radians(33.0))
    for drop in (None, "controller.phase"):
        table = base_table(t, fv, ph, **{"controller.theta10_ref": ref, "plant.theta10": act})
        if drop:
            del table[drop]  # falls back to 2 pi int f dt
        seg = compute_metrics(table, [{"start": 0.0, "stop": 12.0, "v_ref": 0.4}])["segments"][0]
        assert seg["phase_lag_joint1_deg"] == pytest.approx(33.0, abs=0.01), (drop, seg["phase_lag_joint1_deg"])


def test_torque_amplitude_and_rms():
    f, c, A = 2.0, 0.2, 1.3
    t, fv, ph = run(8.0, f)
    table = base_table(t, fv, ph, **{"plant.torque1": c + A * np.sin(ph), "plant.torque2": A * np.cos(ph)})
    seg = compute_metrics(table, [{"start": 0.0, "stop": 8.0, "v_ref": 0.4}])["segments"][0]
    peak_err = A * (1 - math.cos(np.pi * f * DT))  # a sample may miss the crest by dt / 2
    assert seg["M1_amplitude"] == pytest.approx(A, abs=peak_err + 1e-12)
    assert seg["M2_amplitude"] == pytest.approx(A, abs=peak_err + 1e-12)
    assert seg["M1_rms"] == pytest.approx(math.sqrt(c**2 + A**2 / 2), rel=1e-5)
    assert seg["M2_rms"] == pytest.approx(A / math.sqrt(2), rel=1e-5)
    assert seg["periods_used"] == 8  # whole periods in [4, 8]: boundaries at 4.0, 4.5, ..., 8.0


# ---------------------------------------------------------------- speed: mean, step response


def ripple(ph):
    return 0.08 * np.sin(ph) + 0.05 * np.sin(2 * ph + 0.4)  # a periodic tail-beat ripple [m/s]


def ripple_residual_bound(f, dt):
    # error of the period average of a piecewise-linear interpolant of the ripple: <= max|r''| dt^2 / 8
    w = 2 * np.pi * f
    return (0.08 * w**2 + 0.05 * (2 * w) ** 2) * dt**2 / 8


def test_mean_speed_over_whole_periods_ignores_ripple():
    f, v0 = 2.3, 0.38
    t, fv, ph = run(15.0, f)
    table = base_table(t, fv, ph, **{"plant.speed": v0 + 3 * ripple(ph)})
    seg = compute_metrics(table, [{"start": 0.0, "stop": 15.0, "v_ref": 0.4}])["segments"][0]
    assert seg["mean_speed"] == pytest.approx(v0, abs=1e-9)
    assert seg["speed_error"] == pytest.approx((v0 - 0.4) / 0.4, abs=1e-8)
    assert seg["window"][0] >= 7.5 and seg["window"][1] <= 15.0
    assert seg["mean_frequency"] == pytest.approx(f, rel=1e-9)


@pytest.mark.parametrize("dv", [0.1, -0.1])
def test_first_order_step_response(dv):
    f, T, v0, t_step = 10.0, 1.0, 0.4, 10.0
    t, fv, ph = run(30.0, f)
    s = np.clip(t - t_step, 0.0, None)
    v = v0 + dv * (1 - np.exp(-s / T)) + ripple(ph)
    table = base_table(t, fv, ph, **{"plant.speed": v})
    segs = [{"start": 0.0, "stop": t_step, "v_ref": v0}, {"start": t_step, "stop": 30.0, "v_ref": v0 + dv}]
    seg = compute_metrics(table, segs)["segments"][1]
    # The centred one-period average of exp(-s/T) is exp(-s/T) sinh(x)/x, x = P / (2T): every level crossing
    # shifts by T ln(sinh(x)/x); the rise time (a difference of two crossings) is unchanged.
    x = 1 / (2 * f * T)
    shift = T * math.log(math.sinh(x) / x)
    res = ripple_residual_bound(f, DT) / abs(dv)  # ripple left in the average, as a fraction of the step
    assert seg["step_from"] == pytest.approx(v0, abs=1e-9)
    assert seg["rise_time"] == pytest.approx(T * math.log(9.0), abs=2 * res * T / 0.1 + 1e-6), seg["rise_time"]
    assert seg["rise_time"] == pytest.approx(2.197 * T, abs=1e-3)
    assert seg["settling_time"] == pytest.approx(T * math.log(20.0), abs=shift + res * T / 0.05 + 1e-6)
    assert seg["overshoot"] == pytest.approx(0.0, abs=res + 1e-8)
    assert seg["step_to"] == pytest.approx(v0 + dv, abs=1e-6)


def test_first_order_rise_from_rest_in_first_segment():
    f, T, dv = 10.0, 2.0, 0.4
    t, fv, ph = run(20.0, f)
    table = base_table(t, fv, ph, **{"plant.speed": dv * (1 - np.exp(-t / T)) + ripple(ph) * (t > 0)})
    seg = compute_metrics(table, [{"start": 0.0, "stop": 20.0, "v_ref": dv}])["segments"][0]
    res = ripple_residual_bound(f, DT) / dv
    assert seg["step_from"] == 0.0
    # final value = mean over [10, 20]: dv (1 - T (e^-5 - e^-10) / 10); use it as the oracle's 100 %
    final = dv * (1 - T * (math.exp(-10 / T) - math.exp(-20 / T)) / 10)
    assert seg["step_to"] == pytest.approx(final, rel=1e-7)
    # the steady window starts where the speed settled: its mean is that of the closed form over it
    ta, tz = seg["window"]
    assert seg["mean_speed"] == pytest.approx(
        dv * (1 - T * (math.exp(-ta / T) - math.exp(-tz / T)) / (tz - ta)), rel=1e-7
    )
    a = final / dv
    exact = T * math.log((1 - 0.1 * a) / (1 - 0.9 * a))
    assert seg["rise_time"] == pytest.approx(exact, abs=2 * res * T / 0.1 + 1e-6), seg["rise_time"]


def test_second_order_overshoot():
    f, zeta, wn, v0, dv, t_step = 10.0, 0.3, 2.0, 0.4, 0.1, 5.0
    t, fv, ph = run(25.0, f)
    s = np.clip(t - t_step, 0.0, None)
    wd = wn * math.sqrt(1 - zeta**2)
    y = 1 - np.exp(-zeta * wn * s) * (np.cos(wd * s) + zeta / math.sqrt(1 - zeta**2) * np.sin(wd * s))
    table = base_table(t, fv, ph, **{"plant.speed": v0 + dv * y + ripple(ph)})
    segs = [{"start": 0.0, "stop": t_step, "v_ref": v0}, {"start": t_step, "stop": 25.0, "v_ref": v0 + dv}]
    seg = compute_metrics(table, segs)["segments"][1]
    os_exact = math.exp(-zeta * math.pi / math.sqrt(1 - zeta**2))  # a fraction of the step
    # averaging over P = 1/f attenuates the peak by about wn^2 P^2 / 24; allow twice that plus the ripple residual
    tol = os_exact * wn**2 / f**2 / 12 + ripple_residual_bound(f, DT) / dv
    assert seg["overshoot"] == pytest.approx(os_exact, abs=tol), (seg["overshoot"], os_exact)
    assert seg["peak_speed"] == pytest.approx(v0 + dv * (1 + os_exact), abs=tol * dv + 1e-9)
    # settling oracle: last exit from the +-5 % band of the raw closed form, found by brute force on a fine grid
    ss = np.linspace(0.0, 20.0, 2_000_001)
    yy = 1 - np.exp(-zeta * wn * ss) * (np.cos(wd * ss) + zeta / math.sqrt(1 - zeta**2) * np.sin(wd * ss))
    ts = ss[np.nonzero(np.abs(yy - 1) > 0.05)[0][-1]]
    # the average attenuates the oscillation by ~ wn^2 P^2 / 24 (x2 margin); the crossing moves by that / |y'(ts)|
    slope = wn / math.sqrt(1 - zeta**2) * math.exp(-zeta * wn * ts) * abs(math.sin(wd * ts))
    tol_ts = 0.05 * wn**2 / f**2 / 12 / slope + 1e-5 + DT
    assert seg["settling_time"] == pytest.approx(ts, abs=tol_ts), (seg["settling_time"], ts, tol_ts)


# ---------------------------------------------------------------- efficiency


def test_constant_signals_give_exact_efficiency():
    f, F, v, P1, P2 = 2.0, 1.5, 0.4, 2.0, -0.5
    t, fv, ph = run(10.0, f)
    one = np.ones_like(t)
    table = base_table(
        t,
        fv,
        ph,
        **{"plant.thrust": F * one, "plant.speed": v * one, "plant.power1": P1 * one, "plant.power2": P2 * one},
    )
    res = compute_metrics(table, [{"start": 0.0, "stop": 10.0, "v_ref": 0.4}])
    seg = res["segments"][0]
    assert seg["efficiency_printed"] == pytest.approx(F * v / (P1 + P2), rel=1e-12)
    assert seg["efficiency_positive"] == pytest.approx(F * v / P1, rel=1e-12)
    # the speed is on its set point from the start: the window starts at the floor, a tenth of the segment
    assert seg["window"] == pytest.approx([1.0, 10.0], abs=1e-9)
    assert seg["window_rule"] == "floor"
    assert seg["useful_work"] == pytest.approx(F * v * 9.0, rel=1e-9)  # 18 whole periods in [1, 10]
    assert seg["positive_joint_power"] == pytest.approx(P1, rel=1e-12)
    assert seg["net_joint_power"] == pytest.approx(P1 + P2, rel=1e-12)
    assert seg["mean_thrust"] == pytest.approx(F, rel=1e-12)
    assert seg["mean_thrust_x_mean_speed"] == pytest.approx(F * v, rel=1e-12)
    series = res["efficiency_series"]
    assert len(series["time"]) == 20  # boundaries at k / 2 s, k = 0 .. 20 (the last one ends the record)
    np.testing.assert_allclose(series["efficiency_printed"], F * v / (P1 + P2), rtol=1e-12)
    np.testing.assert_allclose(series["time"], (np.arange(20) + 0.5) / f, atol=1e-9)
    # without power columns the joint powers are M * omega
    del table["plant.power1"], table["plant.power2"]
    table.update(
        {
            "plant.torque1": 4.0 * one,
            "plant.omega10": 0.5 * one,
            "plant.torque2": -1.0 * one,
            "plant.omega21": 0.5 * one,
        }
    )
    seg = compute_metrics(table, [{"start": 0.0, "stop": 10.0, "v_ref": 0.4}])["segments"][0]
    assert seg["efficiency_printed"] == pytest.approx(F * v / (P1 + P2), rel=1e-12)
    assert seg["efficiency_positive"] == pytest.approx(F * v / P1, rel=1e-12)


def test_positive_only_differs_from_printed_as_by_hand():
    f, a, b, c, F, v = 2.0, 0.5, 1.5, 0.8, 1.0, 0.4
    t, fv, ph = run(10.0, f)
    p1 = a + b * np.sin(ph)  # negative over part of each period (b > a)
    p2 = c * np.cos(ph)  # zero net work, positive half
    table = base_table(
        t,
        fv,
        ph,
        **{
            "plant.thrust": F * (1 + np.sin(ph)),
            "plant.speed": v * (1 + np.sin(ph)),
            "plant.power1": p1,
            "plant.power2": p2,
        },
    )
    per = efficiency_per_period(table)
    T = 1 / f
    # by hand, per period: int max(a + b sin, 0) dphi = a (pi + 2 asin(a/b)) + 2 sqrt(b^2 - a^2); int max(c cos, 0) = 2c
    positive = T / (2 * np.pi) * (a * (np.pi + 2 * math.asin(a / b)) + 2 * math.sqrt(b * b - a * a) + 2 * c)
    net = a * T
    useful = F * v * T * 1.5  # int (1 + sin)^2 = 3/2 per unit period
    product = F * v * T  # mean thrust x mean speed x T
    rtol = (2 * np.pi * f * DT) ** 2  # trapezoid on sampled sinusoids
    np.testing.assert_allclose(per["positive_joint_work"], positive, rtol=rtol, err_msg="positive joint work")
    np.testing.assert_allclose(per["net_joint_work"], net, rtol=rtol, err_msg="net joint work")
    np.testing.assert_allclose(per["useful_work"], useful, rtol=rtol)
    np.testing.assert_allclose(per["useful_work_mean_product"], product, rtol=rtol)
    np.testing.assert_allclose(per["efficiency_printed"], useful / net, rtol=3 * rtol)
    np.testing.assert_allclose(per["efficiency_positive"], useful / positive, rtol=3 * rtol)
    assert np.all(per["efficiency_positive"] < per["efficiency_printed"])


def test_negative_net_work_gives_negative_printed_efficiency():
    f = 2.0
    t, fv, ph = run(6.0, f)
    one = np.ones_like(t)
    table = base_table(
        t,
        fv,
        ph,
        **{
            "plant.thrust": 0.5 * one,
            "plant.speed": 0.4 * one,
            "plant.power1": 0.3 * np.sin(ph) - 0.1,
            "plant.power2": 0.0 * one,
        },
    )
    seg = compute_metrics(table, [{"start": 0.0, "stop": 6.0, "v_ref": 0.4}])["segments"][0]
    assert seg["efficiency_printed"] == pytest.approx(0.2 / -0.1, rel=1e-4)
    assert seg["efficiency_positive"] > 0


# ---------------------------------------------------------------- robustness


def test_too_little_data_gives_none_with_reason():
    f = 2.0
    t, fv, ph = run(0.3, f)
    one = np.ones_like(t)
    table = base_table(
        t, fv, ph, **{"plant.speed": 0.1 * one, "plant.thrust": one, "plant.power1": one, "plant.power2": one}
    )
    res = compute_metrics(table, [{"start": 0.0, "stop": 0.3, "v_ref": 0.4}, {"start": 0.3, "stop": 1.0, "v_ref": 0.5}])
    dumps(res)
    for seg in res["segments"]:
        for key in ("mean_speed", "phase_lag_joint1_deg", "efficiency_printed", "efficiency_positive", "rise_time"):
            assert seg[key] is None, (key, seg[key])
            assert seg["reasons"][key], key
        assert seg["periods_used"] == 0
    assert "no whole tail-beat period" in res["segments"][0]["reasons"]["mean_speed"]
    assert "no data" in res["segments"][1]["reasons"]["mean_speed"]


def test_missing_columns_give_none_with_reason():
    f = 2.0
    t, fv, ph = run(8.0, f)
    table = {"time": t, "plant.speed": 0.4 + ripple(ph)}  # no phase source at all
    res = compute_metrics(table, [{"start": 0.0, "stop": 8.0, "v_ref": 0.4}])
    dumps(res)
    seg = res["segments"][0]
    assert seg["mean_speed"] is None and "no reference phase" in seg["reasons"]["mean_speed"]
    assert res["efficiency_series"]["time"] == []
    table["controller.frequency"] = fv  # now periods exist but thrust is missing
    res = compute_metrics(table, [{"start": 0.0, "stop": 8.0, "v_ref": 0.4}])
    dumps(res)
    seg = res["segments"][0]
    assert seg["mean_speed"] == pytest.approx(0.4, abs=1e-9)
    assert seg["efficiency_printed"] is None and "plant.thrust" in seg["reasons"]["efficiency_printed"]
    assert seg["M2_rms"] is None and "plant.torque2" in seg["reasons"]["M2_rms"]
    assert res["efficiency_series"]["efficiency_positive"] == [None] * len(res["efficiency_series"]["time"])


def test_columns_override_and_realistic_run_is_json_clean():
    t, fv, ph = run(30.0, lambda t: np.where(t < 15, 2.22, 2.44))
    vm = np.where(t < 15, 0.4 * (1 - np.exp(-t / 1.5)), 0.4 + 0.1 * (1 - np.exp(-(t - 15) / 1.5)))
    table = {
        "t": t,
        "ref_phase": ph,
        "v": vm * (1 + 0.3 * np.sin(2 * ph)),
        "thrust": 2 * vm * (1 + np.sin(2 * ph)),
        "P1": 0.5 + np.sin(ph),
        "P2": 0.2 + np.cos(ph),
    }
    columns = {"time": "t", "phase": "ref_phase", "speed": "v", "thrust": "thrust", "power1": "P1", "power2": "P2"}
    segs = [{"start": 0.0, "stop": 15.0, "v_ref": 0.4}, {"start": 15.0, "stop": 30.0, "v_ref": 0.5}]
    res = compute_metrics(table, segs, columns)
    dumps(res)
    s0, s1 = res["segments"]
    assert s0["mean_speed"] == pytest.approx(0.4, rel=0.01) and s1["mean_speed"] == pytest.approx(0.5, rel=0.01)
    assert s1["rise_time"] == pytest.approx(1.5 * math.log(9), rel=0.01)
    assert s0["rise_time"] == pytest.approx(1.5 * math.log(9), rel=0.02)
    with pytest.raises(ValueError, match="unknown roles"):
        compute_metrics(table, segs, {"sped": "v"})


def test_period_averaged_speed_removes_periodic_ripple_exactly():
    f = 2.5
    t, fv, ph = run(6.0, f)
    table = base_table(t, fv, ph, **{"plant.speed": 0.3 + ripple(ph)})
    vbar = period_averaged_speed(table)
    assert np.all(np.isfinite(vbar[t <= 6.0 - 0.5 / f - DT])) and not np.any(np.isfinite(vbar[t > 6.0 - 0.5 / f]))
    inner = (t >= 0.5 / f) & np.isfinite(vbar)  # (before, the window reaches back to the initial speed)
    np.testing.assert_allclose(vbar[inner], 0.3, atol=ripple_residual_bound(f, DT), err_msg="ripple residual")
