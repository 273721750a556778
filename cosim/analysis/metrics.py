"""Metrics of a recorded run, per set-point segment: speed tracking, joint-1 phase lag, torques, efficiency.

Everything is computed from a result table (``{"time": t, "<component>.<variable>": values, ...}``, as
recorded by the master or read back with :func:`read_csv`) and a list of set-point segments
(``[{"start": 0.0, "stop": 15.0, "v_ref": 0.4}, ...]``). The exact definitions are in ``docs/metrics.md``;
in short:

- **Tail-beat periods** run between the instants where the reference phase ``phi = 2 pi int f dt`` crosses
  a multiple of 2 pi (crossing instants interpolated linearly between samples). All integrals are taken
  over whole periods, with the trapezoid rule on the piecewise-linear interpolant of the samples.
- **Steady window** of a segment: the whole periods from the instant the speed loop has settled (the first
  of 5 consecutive beats whose mean speeds are within 2 % of the set speed; no earlier than a tenth of the
  segment) to the segment's end; the latter half if it never settles. Mean speed, its error, phase lags,
  amplitudes, torques, the efficiencies and the power budget come from that window.
- **Period-averaged speed** ``vbar(t)``: the mean of the speed over one tail-beat period centred on ``t``
  (from phase ``phi(t) - pi`` to ``phi(t) + pi``). It removes the tail-beat ripple of the surge speed exactly
  for a periodic ripple; rise time, overshoot and settling time are read from it.
- **Efficiency** per period, in two definitions: as printed (Eq. 9-11, net joint work in the denominator)
  and with input work counted as positive joint power only (motors do not regenerate). The works are
  differences of the plant's cumulative integrals (``work1``, ``work1_positive``, ..., ``useful_work``),
  linearly interpolated at the period boundaries (a period's work to about 4e-4 at a 5 ms step, and
  unbiased over many periods); a plant without them falls back to the trapezoid rule on the sampled powers
  and thrust x speed.

Values that cannot be computed (no whole period, a missing column, no step) are ``None`` and the
segment's ``"reasons"`` says why; the output holds no NaN and is JSON-serialisable.
"""

from __future__ import annotations

import functools
import itertools
import math
from typing import Any, Iterator

import numpy as np

from ..stepping.recorder import Table, read_csv  # noqa: F401 - part of this module's API
from .report import jsonable

TWO_PI = 2.0 * math.pi

#: Role -> recorded column name. Override any of them with the ``columns`` argument.
DEFAULT_COLUMNS: dict[str, str] = {
    "time": "time",
    "speed": "plant.speed",
    "v_ref": "controller.v_ref",
    "theta10": "plant.theta10",
    "theta10_ref": "controller.theta10_ref",
    "theta21": "plant.theta21",
    "theta21_ref": "controller.theta21_ref",
    "omega10": "plant.omega10",
    "omega21": "plant.omega21",
    "M1": "plant.torque1",
    "M2": "plant.torque2",
    "thrust": "plant.thrust",
    "power1": "plant.power1",
    "power2": "plant.power2",
    "work1": "plant.work1",
    "work2": "plant.work2",
    "work1_positive": "plant.work1_positive",
    "work2_positive": "plant.work2_positive",
    "useful_work": "plant.useful_work",
    "head_drag_loss": "plant.head_drag_loss",
    "body_plate_loss": "plant.body_plate_loss",
    "tail_plate_loss": "plant.tail_plate_loss",
    "flow_work": "plant.flow_work",
    "kinetic_energy": "plant.kinetic_energy",
    "wake_loss": "plant.wake_loss",
    "head_lateral_loss": "plant.head_lateral_loss",
    "water_kinetic_energy": "plant.water_kinetic_energy",
    "phase": "controller.phase",
    "frequency": "controller.frequency",
    "e1": "controller.e1",
    "e2": "controller.e2",
    "k1": "controller.k1",
    "k2": "controller.k2",
}

#: Settling of the speed loop: the steady window starts with the first run of SETTLE_PERIODS consecutive whole
#: tail beats whose mean speeds are all within SETTLE_TOLERANCE (a fraction) of the segment's set speed.
SETTLE_TOLERANCE = 0.02
SETTLE_PERIODS = 5
#: Floor of the window's start, as a fraction of the segment from its start (a set point the speed is already
#: near still leaves the first beats of the new gait out).
STEADY_FLOOR_FRACTION = 0.1
#: Without settling (or without a set speed) the window is the segment's latter half.
STEADY_START_FRACTION = 0.5
#: Rise time: from 10 % to 90 % of the step.
RISE_LOW, RISE_HIGH = 0.10, 0.90
#: Settling band: +-5 % of the step around the final value.
SETTLING_BAND = 0.05

#: Relative slack when comparing time instants (period boundaries interpolated in floating point) [1].
TIME_EPS = 1e-9


# --------------------------------------------------------------------------------------------------
# Building blocks (public: the plots use them)
# --------------------------------------------------------------------------------------------------


def resolve_columns(columns: dict[str, str] | None = None) -> dict[str, str]:
    """The role -> column mapping: :data:`DEFAULT_COLUMNS` updated with ``columns`` (unknown roles raise)."""
    merged = dict(DEFAULT_COLUMNS)
    if columns:
        unknown = sorted(set(columns) - set(DEFAULT_COLUMNS))
        if unknown:
            raise ValueError(f"columns: unknown roles {unknown}; known: {sorted(DEFAULT_COLUMNS)}")
        merged.update(columns)
    return merged


def _get(table: dict, cols: dict[str, str], role: str) -> np.ndarray | None:
    name = cols[role]
    if name not in table:
        return None
    return np.asarray(table[name], dtype=float)


def _cumtrapz(t: np.ndarray, y: np.ndarray) -> np.ndarray:
    out = np.zeros_like(t)
    np.cumsum(0.5 * (y[1:] + y[:-1]) * np.diff(t), out=out[1:])
    return out


def reference_phase(table: dict, columns: dict[str, str] | None = None) -> tuple[np.ndarray | None, str]:
    """The reference phase phi(t) [rad], made non-decreasing, and where it came from.

    Sources, in order: the ``phase`` column (unwrapped, so a phase wrapped to [0, 2 pi) also works); the
    ``frequency`` column integrated, phi = 2 pi int f dt (trapezoid, phi(t0) = 0); the upward zero crossings
    of ``theta10_ref`` about its mid-range (phi = 2 pi k at the k-th crossing, linear in between and, at the
    first / last period's rate, outside).

    Returns
    -------
    phase : ndarray or None
        Phase at the sample times [rad], or None when no source column is present.
    source : str
        ``"phase"``, ``"frequency"``, ``"theta10_ref"`` or the reason no phase is available.
    """
    cols = resolve_columns(columns)
    t = _get(table, cols, "time")
    if t is None or t.size < 2:
        return None, f"column {cols['time']!r} missing or shorter than 2 samples"
    ph = _get(table, cols, "phase")
    if ph is not None:
        return np.maximum.accumulate(np.unwrap(ph)), "phase"
    f = _get(table, cols, "frequency")
    if f is not None:
        return np.maximum.accumulate(TWO_PI * _cumtrapz(t, f)), "frequency"
    ref = _get(table, cols, "theta10_ref")
    if ref is not None:
        centred = ref - 0.5 * (ref.max() + ref.min())
        i = np.nonzero((centred[:-1] < 0.0) & (centred[1:] >= 0.0))[0]
        if i.size >= 2:
            tc = t[i] - centred[i] * (t[i + 1] - t[i]) / (centred[i + 1] - centred[i])
            k = TWO_PI * np.arange(tc.size)
            phase = np.interp(t, tc, k)
            # linear extrapolation at the first / last period's rate, so the phase keeps rising at the ends
            phase = np.where(t < tc[0], (t - tc[0]) * TWO_PI / (tc[1] - tc[0]), phase)
            phase = np.where(t > tc[-1], k[-1] + (t - tc[-1]) * TWO_PI / (tc[-1] - tc[-2]), phase)
            return phase, "theta10_ref"
    return None, (
        f"no reference phase: none of the columns {cols['phase']!r}, {cols['frequency']!r}, "
        f"{cols['theta10_ref']!r} (with two upward zero crossings) is present"
    )


def time_at_phase(t: np.ndarray, phase: np.ndarray, targets) -> np.ndarray:
    """Instants [s] at which the non-decreasing ``phase`` reaches ``targets`` (NaN outside its range).

    Linear interpolation between samples; where the phase rests at a target value, the instant it
    leaves that value is returned (a flat start of the phase does not shorten the first period).
    """
    x = np.atleast_1d(np.asarray(targets, dtype=float))
    n = t.size
    out = np.full(x.shape, np.nan)
    i = np.searchsorted(phase, x, side="right")
    inner = (i >= 1) & (i <= n - 1)
    ii = i[inner]
    p0, p1 = phase[ii - 1], phase[ii]
    out[inner] = t[ii - 1] + (x[inner] - p0) / (p1 - p0) * (t[ii] - t[ii - 1])
    at_end = (i == n) & (x == phase[-1])
    if np.any(at_end):
        out[at_end] = t[np.searchsorted(phase, x[at_end], side="left")]
    return out


def period_boundaries(t: np.ndarray, phase: np.ndarray) -> np.ndarray:
    """Instants [s] where the phase crosses 2 pi k, for every k inside the record (ascending)."""
    k0 = math.ceil(phase[0] / TWO_PI - 1e-12)
    k1 = math.floor(phase[-1] / TWO_PI + 1e-12)
    if k1 < k0:
        return np.empty(0)
    tb = time_at_phase(t, phase, TWO_PI * np.arange(k0, k1 + 1))
    tb = tb[np.isfinite(tb)]
    # A phase resting exactly on 2 pi k at both ends of the record can yield equal instants: keep distinct ones.
    return tb[np.concatenate(([True], np.diff(tb) > 0))] if tb.size else tb


def _window(t: np.ndarray, ys: list[np.ndarray], ta: float, tb: float):
    """Samples strictly inside (ta, tb) plus linearly interpolated end points, for each signal in ys."""
    i0 = np.searchsorted(t, ta, side="right")
    i1 = np.searchsorted(t, tb, side="left")
    tw = np.concatenate(([ta], t[i0:i1], [tb]))
    return tw, [np.concatenate(([np.interp(ta, t, y)], y[i0:i1], [np.interp(tb, t, y)])) for y in ys]


def _trapz(t: np.ndarray, y: np.ndarray) -> float:
    return float(np.sum(0.5 * (y[1:] + y[:-1]) * np.diff(t)))


def _trapz_positive(t: np.ndarray, y: np.ndarray) -> float:
    """Integral of max(y, 0) for the piecewise-linear interpolant of y (exact at sign changes)."""
    a, b, dt = y[:-1], y[1:], np.diff(t)
    both = 0.5 * (a + b) * dt
    hi, lo = np.maximum(a, b), np.minimum(a, b)
    with np.errstate(divide="ignore", invalid="ignore"):
        mixed = dt * hi * hi / (2.0 * (hi - lo))  # triangle up to the zero crossing
    area = np.where(lo >= 0.0, both, np.where(hi <= 0.0, 0.0, mixed))
    return float(np.sum(area))


def period_averaged_speed(
    table: dict, columns: dict[str, str] | None = None, phase: np.ndarray | None = None
) -> np.ndarray | None:
    """Speed averaged over one tail-beat period centred on each sample [m/s].

    vbar(t) = int_{t-}^{t+} v dt / (t+ - t-), with t-/t+ the instants where the reference phase equals
    phi(t) - pi / phi(t) + pi; exact for the piecewise-linear interpolant of the samples. Within half a
    period of the record's start, t- = 2 t - t+ and the speed before the record is its initial value;
    within half a period of the record's end vbar is NaN.
    """
    cols = resolve_columns(columns)
    t, v = _get(table, cols, "time"), _get(table, cols, "speed")
    if t is None or v is None:
        return None
    if phase is None:
        phase, _ = reference_phase(table, cols)
        if phase is None:
            return None
    return vbar_at(t, v, phase, _cumtrapz(t, v), np.arange(t.size), float(t[0]), float(v[0]))


def vbar_at(
    t: np.ndarray, v: np.ndarray, phase: np.ndarray, cum: np.ndarray, idx: np.ndarray, t0: float, v0: float
) -> np.ndarray:
    """:func:`period_averaged_speed` at the samples idx of (t, v, phase), cum the cumulative integral of v.

    The arrays may be a stretch of a longer record: ``t0, v0`` are the record's first time and speed, and the
    stretch must reach half a period beyond idx on both sides (or to the record's ends).
    """
    tm = time_at_phase(t, phase, phase[idx] - math.pi)
    tp = time_at_phase(t, phase, phase[idx] + math.pi)
    ti = t[idx]
    # Within half a period of the record's start the window reaches back before t0: take the speed there as
    # its initial value v(t0) (the run starts from a steady initial state) and make the window symmetric in time.
    early = ~np.isfinite(tm) & np.isfinite(tp)
    tm[early] = 2.0 * ti[early] - tp[early]
    dt = np.diff(t)
    slope = np.divide(np.diff(v), dt, out=np.zeros_like(dt), where=dt > 0)

    def cum_at(x):
        ok = np.isfinite(x)
        xs = np.where(ok, x, t0)
        i = np.clip(np.searchsorted(t, xs, side="right") - 1, 0, t.size - 2)
        tau = xs - t[i]
        inside = cum[i] + tau * (v[i] + 0.5 * slope[i] * tau)
        before = (xs - t0) * v0  # constant initial speed before the record
        return np.where(ok, np.where(xs < t0, before, inside), np.nan)

    with np.errstate(invalid="ignore", divide="ignore"):
        width = tp - tm
        vbar = (cum_at(tp) - cum_at(tm)) / width
    vbar[~(width > 0)] = np.nan
    return vbar


def _joint_powers(table: dict, cols: dict[str, str]) -> tuple[list[np.ndarray] | None, str]:
    powers = []
    for j, (p, m, w) in enumerate((("power1", "M1", "omega10"), ("power2", "M2", "omega21")), start=1):
        pj = _get(table, cols, p)
        if pj is None:
            mj, wj = _get(table, cols, m), _get(table, cols, w)
            if mj is None or wj is None:
                return None, (f"joint {j} power: neither {cols[p]!r} nor both {cols[m]!r} and {cols[w]!r} are recorded")
            pj = mj * wj
        powers.append(pj)
    return powers, ""


def period_row(
    res: dict,
    k: int,
    t: np.ndarray,
    v: np.ndarray | None,
    thrust: np.ndarray | None,
    powers: list[np.ndarray] | None,
    ta: float,
    tz: float,
    integ: tuple | None,
) -> None:
    """Fill period k of :func:`efficiency_per_period`'s arrays from the samples around [ta, tz].

    integ: the period's (useful, net, positive) works from the plant's integrals, or None (trapezoid rule).
    """
    T = tz - ta
    if v is not None:
        tw, (vw,) = _window(t, [v], ta, tz)
        res["mean_speed"][k] = _trapz(tw, vw) / T
    if v is None or thrust is None or (powers is None and integ is None):
        return
    if integ is not None:
        tw, (vw, fw) = _window(t, [v, thrust], ta, tz)
        useful, net, pos = integ
    else:
        # thrust x speed is formed at the samples, then cut at the period boundaries like the powers
        tw, (vw, fw, fv, p1, p2) = _window(t, [v, thrust, thrust * v, powers[0], powers[1]], ta, tz)
        useful = _trapz(tw, fv)  # Eq. 11
        net = _trapz(tw, p1) + _trapz(tw, p2)  # Eq. 10
        pos = _trapz_positive(tw, p1) + _trapz_positive(tw, p2)
    product = _trapz(tw, fw) * _trapz(tw, vw) / T
    res["mean_thrust"][k] = _trapz(tw, fw) / T
    res["useful_work"][k], res["net_joint_work"][k], res["positive_joint_work"][k] = (useful, net, pos)
    res["useful_work_mean_product"][k] = product
    if net != 0.0:
        res["efficiency_printed"][k] = useful / net  # Eq. 9
        res["efficiency_mean_product_printed"][k] = product / net
    if pos > 0.0:
        res["efficiency_positive"][k] = useful / pos
        res["efficiency_mean_product_positive"][k] = product / pos


#: What :func:`efficiency_per_period` gives per period.
PERIOD_KEYS = (
    "start",
    "stop",
    "time",
    "frequency",
    "mean_speed",
    "useful_work",
    "net_joint_work",
    "positive_joint_work",
    "useful_work_mean_product",
    "efficiency_printed",
    "efficiency_positive",
    "efficiency_mean_product_printed",
    "efficiency_mean_product_positive",
    "mean_thrust",
)
#: The plant's cumulative energy terms of the power budget (``kinetic_energy`` is a level, not an integral: its
#: difference over a period is the change of kinetic energy) and the per-period keys they give.
BUDGET_ROLES = ("tail_plate_loss", "body_plate_loss", "head_drag_loss", "kinetic_energy", "flow_work")
BUDGET_KEYS = ("tail_plate_loss", "body_plate_loss", "head_drag_loss", "kinetic_energy_change", "flow_work")


def budget_per_period(tb: np.ndarray, t: np.ndarray, table: dict, cols: dict[str, str]) -> dict | None:
    """Per-period differences of the plant's budget integrals between the boundaries ``tb`` [J], or None.

    The boundaries are interpolated linearly between samples, as for the works (the integrals are smooth).
    """
    levels = [_get(table, cols, r) for r in BUDGET_ROLES]
    if any(y is None for y in levels):
        return None
    return {k: np.diff(np.interp(tb, t, y)) for k, y in zip(BUDGET_KEYS, levels, strict=True)}


#: The reactive plant's further sinks (docs/plant.md): in the budget only where they are recorded and not all zero
#: (the drag plant's are zero, and its budget stays as it was).
REACTIVE_BUDGET_ROLES = ("wake_loss", "head_lateral_loss", "water_kinetic_energy")
REACTIVE_BUDGET_KEYS = ("wake_loss", "head_lateral_loss", "water_kinetic_energy_change")


def reactive_budget_per_period(tb: np.ndarray, t: np.ndarray, table: dict, cols: dict[str, str]) -> dict | None:
    """Per-period differences of the reactive plant's wake and lateral-drag losses and water kinetic energy [J];
    None if one is not recorded or all three are zero throughout."""
    levels = [_get(table, cols, r) for r in REACTIVE_BUDGET_ROLES]
    if any(y is None for y in levels) or not any(np.any(y != 0.0) for y in levels):
        return None
    return {k: np.diff(np.interp(tb, t, y)) for k, y in zip(REACTIVE_BUDGET_KEYS, levels, strict=True)}


def efficiency_per_period(table: dict, columns: dict[str, str] | None = None) -> dict[str, Any]:
    """Work and efficiency of every whole tail-beat period in the record.

    Returns
    -------
    dict
        Arrays (one entry per period): ``start``, ``stop``, ``time`` (mid-time) [s], ``frequency`` [Hz],
        ``mean_speed`` [m/s], ``useful_work`` = int thrust*speed dt [J] (Eq. 11), ``net_joint_work`` =
        int (P1 + P2) dt [J] (Eq. 10), ``positive_joint_work`` = int (max(P1, 0) + max(P2, 0)) dt [J],
        ``useful_work_mean_product`` = T * mean(thrust) * mean(speed) [J], ``efficiency_printed`` =
        useful / net, ``efficiency_positive`` = useful / positive (NaN where a denominator is 0 or an input
        is missing); and ``reason`` (str): empty, or why the efficiencies are unavailable.
    """
    cols = resolve_columns(columns)
    t = _get(table, cols, "time")
    phase, source = reference_phase(table, cols)
    keys = PERIOD_KEYS
    out: dict[str, Any] = {k: np.empty(0) for k in keys}
    if phase is None:
        out["reason"] = out["budget_reason"] = source
        for k in BUDGET_KEYS:
            out[k] = np.empty(0)
        return out
    tb = period_boundaries(t, phase)
    n = max(tb.size - 1, 0)
    res = {k: np.full(n, np.nan) for k in keys}
    res["start"], res["stop"] = tb[:-1].copy(), tb[1:].copy()
    res["time"] = 0.5 * (res["start"] + res["stop"])
    res["frequency"] = 1.0 / (res["stop"] - res["start"]) if n else np.empty(0)
    v, thrust = _get(table, cols, "speed"), _get(table, cols, "thrust")
    integrals = [_get(table, cols, r) for r in ("useful_work", "work1", "work2", "work1_positive", "work2_positive")]
    if all(w is not None for w in integrals):
        # the plant's own integrals, cut at the period boundaries (linear between samples)
        at = [np.interp(tb, t, w) for w in integrals]
        useful_k, net_k, pos_k = (np.diff(at[0]), np.diff(at[1] + at[2]), np.diff(at[3] + at[4]))
        powers, why = [], ""
    else:
        useful_k = None
        powers, why = _joint_powers(table, cols)
    budget = budget_per_period(tb, t, table, cols)
    for k in BUDGET_KEYS:
        res[k] = budget[k] if budget is not None else np.full(n, np.nan)
    extra = reactive_budget_per_period(tb, t, table, cols) if budget is not None else None
    if extra is not None:
        res.update(extra)
    res["budget_reason"] = (
        ""
        if budget is not None
        else (
            "the plant's energy integrals " + ", ".join(repr(cols[r]) for r in BUDGET_ROLES) + " are not all recorded"
        )
    )
    reasons = []
    if v is None:
        reasons.append(f"column {cols['speed']!r} missing")
    if thrust is None:
        reasons.append(f"column {cols['thrust']!r} missing")
    if powers is None:
        reasons.append(why)
    for k in range(n):
        integ = (useful_k[k], net_k[k], pos_k[k]) if useful_k is not None else None
        period_row(res, k, t, v, thrust, powers, res["start"][k], res["stop"][k], integ)
    res["reason"] = "; ".join(reasons)
    return res


def fundamental(phw: np.ndarray, y: np.ndarray) -> complex:
    """Fundamental of ``y`` against the reference phase ``phw`` [rad] spanning N whole cycles (trapezoid rule).

    c = int y exp(-i phi) dphi; y = A sin(phi + d) + ... gives c = N pi A exp(i(d - pi/2)), so abs(c) / (N pi)
    is the amplitude and angle(c) + pi/2 the phase of the first harmonic.
    """
    return complex(np.sum(0.5 * (y[1:] * np.exp(-1j * phw[1:]) + y[:-1] * np.exp(-1j * phw[:-1])) * np.diff(phw)))


_fundamental = fundamental


def _wrap_deg(x: float) -> float:
    """Wrap an angle to (-180, 180] degrees."""
    w = (x + 180.0) % 360.0 - 180.0
    return 180.0 if w == -180.0 else w


# --------------------------------------------------------------------------------------------------
# Per-segment metrics
# --------------------------------------------------------------------------------------------------

_SEGMENT_KEYS = (
    "mean_speed",
    "speed_error",
    "mean_frequency",
    "rise_time",
    "overshoot",
    "settling_time",
    "peak_speed",
    "step_from",
    "step_to",
    "phase_lag_joint1_deg",
    "phase_lag_joint2_deg",
    "amplitude_ratio_joint1",
    "amplitude_ratio_joint2",
    "theta10_amplitude",
    "theta10_ref_amplitude",
    "theta10_offset",
    "theta21_amplitude",
    "theta21_ref_amplitude",
    "M1_amplitude",
    "M1_rms",
    "M2_amplitude",
    "M2_rms",
    "useful_work",
    "net_joint_work",
    "positive_joint_work",
    "useful_work_mean_product",
    "efficiency_printed",
    "efficiency_positive",
    "efficiency_mean_product_printed",
    "efficiency_mean_product_positive",
    "settled_at",
    "positive_joint_power",
    "net_joint_power",
    "mean_thrust",
    "mean_thrust_x_mean_speed",
    "eta_tow",
)


def _first_crossing(t: np.ndarray, s: np.ndarray) -> float | None:
    """First instant where s (finite, sampled at t) goes from < 0 to >= 0, interpolated; None if s >= 0 at t[0]."""
    if s.size == 0 or s[0] >= 0.0:
        return None
    i = np.nonzero(s >= 0.0)[0]
    if i.size == 0:
        return None
    i = int(i[0])
    return float(t[i - 1] + (0.0 - s[i - 1]) / (s[i] - s[i - 1]) * (t[i] - t[i - 1]))


def step_setup(
    seg: dict, vbar_available: bool, step_from: float | None, reasons: dict[str, str], final: float | None
) -> float | None:
    """The step size final - initial of a segment's speed response, or None (reasons set) if there is none."""
    why = None
    if not vbar_available:
        why = "no period-averaged speed (speed or reference phase missing)"
    elif final is None:
        why = "no final value: " + reasons.get("mean_speed", "mean speed unavailable")
    elif step_from is None:
        why = "no initial value for the step"
    delta = None
    if why is None:
        seg["step_from"], seg["step_to"] = step_from, final
        delta = final - step_from
        if delta == 0.0 or abs(delta) < 1e-12 * max(abs(final), abs(step_from), 1.0):
            why = "no step: the final value equals the initial value"
    if why is not None:
        for k in _STEP_KEYS:
            reasons.setdefault(k, why)
        return None
    return delta


_STEP_KEYS = ("rise_time", "overshoot", "settling_time", "peak_speed")


def step_result(
    seg: dict,
    start: float,
    reasons: dict[str, str],
    n: int,
    y0: float | None,
    t10: float | None,
    t90: float | None,
    peak_y: float,
    peak_v: float,
    last_outside: bool,
    any_outside: bool,
    settle: float | None,
) -> None:
    """Write the step-response metrics of a normalised response y (0 at the initial value, 1 at the final).

    n samples, y0 the first; t10/t90 the first upward crossings of 10 / 90 %; peak_y, peak_v the first
    maximum of y and its speed; settle the last instant y enters the settling band.
    """
    if n < 2:
        for k in _STEP_KEYS:
            reasons[k] = "period-averaged speed undefined in the segment (shorter than one period)"
        return
    if t10 is None or t90 is None:
        reasons["rise_time"] = (
            "period-averaged speed already beyond 10 % of the step where it becomes defined"
            if y0 >= RISE_LOW
            else "90 % of the step not reached in the segment"
        )
    else:
        seg["rise_time"] = t90 - t10
    seg["peak_speed"] = peak_v
    seg["overshoot"] = max(0.0, peak_y - 1.0)  # a fraction of the step, as every dimensionless metric
    if last_outside:
        reasons["settling_time"] = (
            f"period-averaged speed not within +-{100 * SETTLING_BAND:g} % of the step at the segment's end"
        )
    elif not any_outside:
        reasons["settling_time"] = "already within the band where the period-averaged speed becomes defined"
    else:
        seg["settling_time"] = settle - start


def _step_metrics(
    seg: dict,
    t: np.ndarray,
    vbar: np.ndarray | None,
    phase: np.ndarray | None,
    start: float,
    stop: float,
    step_from: float | None,
    reasons: dict[str, str],
    final: float | None,
) -> None:
    delta = step_setup(seg, vbar is not None, step_from, reasons, final)
    if delta is None:
        return
    sign = 1.0 if delta > 0 else -1.0
    # Period-averaged speed whose averaging window lies before the segment's stop (not across the next step).
    phase_stop = float(np.interp(stop, t, phase))
    sel = (t >= start - TIME_EPS) & (phase + math.pi <= phase_stop + 1e-9) & np.isfinite(vbar)
    tt, vv = t[sel], vbar[sel]
    if tt.size < 2:
        step_result(seg, start, reasons, int(tt.size), None, None, None, 0.0, 0.0, False, False, None)
        return
    y = sign * (vv - step_from) / abs(delta)  # normalised response: 0 at the initial value, 1 at the final
    t10, t90 = _first_crossing(tt, y - RISE_LOW), _first_crossing(tt, y - RISE_HIGH)
    peak = int(np.argmax(y))
    outside = np.abs(y - 1.0) > SETTLING_BAND
    settle = None
    if outside.any() and not outside[-1]:
        j = int(np.nonzero(outside)[0][-1])
        e0, e1 = abs(y[j] - 1.0) - SETTLING_BAND, abs(y[j + 1] - 1.0) - SETTLING_BAND
        settle = float(tt[j] + e0 / (e0 - e1) * (tt[j + 1] - tt[j]))
    step_result(
        seg,
        start,
        reasons,
        int(tt.size),
        float(y[0]),
        t10,
        t90,
        float(y[peak]),
        float(vv[peak]),
        bool(outside[-1]),
        bool(outside.any()),
        settle,
    )


def window_stats(tw: np.ndarray, ws: dict[str, np.ndarray], phw: np.ndarray, vw: np.ndarray | None) -> dict:
    """What a segment's steady window contributes, from the window's samples (see :func:`_window`).

    Integrals are trapezoid sums (``*_int``), ``c_<role>`` the fundamentals of the joint angles, and per torque
    its extremes and the integral of its square; :func:`assemble` turns them into metrics.
    """
    st: dict[str, Any] = {"phase_span": float(phw[-1] - phw[0])}
    if vw is not None:
        st["speed_int"] = _trapz(tw, vw)
    for r in ("theta10", "theta10_ref", "theta21", "theta21_ref"):
        if r in ws:
            st[f"c_{r}"] = _fundamental(phw, ws[r])
    if "theta10" in ws:
        st["theta10_int"] = _trapz(tw, ws["theta10"])
    for r in ("M1", "M2"):
        if r in ws:
            st[f"{r}_max"], st[f"{r}_min"] = float(np.max(ws[r])), float(np.min(ws[r]))
            st[f"{r}_sq_int"] = _trapz(tw, ws[r] ** 2)
    return st


def settling_start(periods: dict, inside: np.ndarray, v_ref: float | None) -> tuple[float | None, str]:
    """Start [s] of the first run of SETTLE_PERIODS consecutive periods (indices ``inside``) whose mean speeds are
    all within SETTLE_TOLERANCE of ``v_ref`` [m/s]; or None and why not."""
    if not v_ref:
        return None, "no non-zero set speed for the segment"
    ok = np.abs(periods["mean_speed"][inside] - v_ref) <= SETTLE_TOLERANCE * abs(v_ref)  # NaN: not settled
    n = SETTLE_PERIODS
    if ok.size >= n:
        runs = np.convolve(ok.astype(int), np.ones(n, dtype=int), mode="valid") == n
        if runs.any():
            return float(periods["start"][inside[int(np.argmax(runs))]]), ""
    return None, (
        f"the mean speed of {n} consecutive whole tail beats is never within "
        f"+-{100 * SETTLE_TOLERANCE:g} % of v_ref in the segment"
    )


def steady_window(
    periods: dict, start: float, stop: float, stop_eff: float, v_ref: float | None = None
) -> tuple[np.ndarray, dict]:
    """The steady window of the segment [start, stop] (record up to stop_eff) [s], set speed ``v_ref`` [m/s].

    Returns the indices of its whole periods and ``{"settled_at", "window_from", "rule", "why"}``: the window
    holds the periods that start at or after ``window_from`` = max(settled_at, floor) (rule ``"settled"`` or
    ``"floor"``), or, if the speed never settles, after the segment's middle (rule ``"latter half"``); the
    periods end by stop_eff. ``settled_at`` comes from :func:`settling_start`; ``why`` says why it is None.
    """
    slack = TIME_EPS * max(1.0, abs(stop))
    inside = np.nonzero((periods["start"] >= start - slack) & (periods["stop"] <= stop_eff + slack))[0]
    settled, why = settling_start(periods, inside, v_ref)
    floor = start + STEADY_FLOOR_FRACTION * (stop - start)
    if settled is not None:
        w0, rule = max(settled, floor), ("settled" if settled >= floor else "floor")
    else:
        w0, rule = start + STEADY_START_FRACTION * (stop - start), "latter half"
    sel = inside[periods["start"][inside] >= w0 - slack]
    return sel, {"settled_at": settled, "window_from": w0, "rule": rule, "why": why}


def compute_metrics(
    table: dict[str, np.ndarray],
    segments: list[dict],
    columns: dict[str, str] | None = None,
    head_drag: dict | None = None,
) -> dict:
    """Metrics of one run, per set-point segment, and the efficiency per tail-beat period.

    Parameters
    ----------
    table : dict of str to ndarray
        Recorded columns of equal length: ``"time"`` [s] and ``"<component>.<variable>"`` (see
        :data:`DEFAULT_COLUMNS` for the roles used and their default names).
    segments : list of dict
        ``{"start": t0, "stop": t1, "v_ref": v}`` [s, s, m/s], in time order.
    columns : dict of str to str, optional
        Role -> column name overrides (roles are the keys of :data:`DEFAULT_COLUMNS`).
    head_drag : dict, optional
        The plant's head-drag parameters ``{"rho": [kg/m3], "C0": [1], "A0": [m2]}``, for ``eta_tow``
        (without them it is None, with a reason).

    Returns
    -------
    dict
        ``{"segments": [...], "efficiency_series": {...}, "phase_source": str}``; every value is a float,
        int, str, list or None (never NaN). Definitions: ``docs/metrics.md``. The same metrics of a run
        too long to hold in memory come from its CSV with :func:`cosim.analysis.streamed.metrics_from_csv`.
    """
    cols = resolve_columns(columns)
    t = _get(table, cols, "time")
    if t is None:
        raise ValueError(f"table: no {cols['time']!r} column")
    lengths = {name: np.shape(col)[0] for name, col in table.items()}
    if len(set(lengths.values())) > 1:
        raise ValueError(f"table: columns differ in length: {lengths}")
    if t.size >= 2 and np.any(np.diff(t) < 0):
        raise ValueError("table: time is not non-decreasing")
    phase, phase_source = reference_phase(table, cols) if t.size >= 2 else (None, "fewer than 2 samples")
    periods = efficiency_per_period(table, cols) if phase is not None else None
    vbar = period_averaged_speed(table, cols, phase) if phase is not None else None
    v = _get(table, cols, "speed")
    signals = {r: _get(table, cols, r) for r in ("theta10", "theta10_ref", "theta21", "theta21_ref", "M1", "M2")}
    names = [r for r, y in signals.items() if y is not None]

    def window(ta: float, tz: float) -> dict:
        tw, ys = _window(t, [signals[r] for r in names] + [phase] + ([v] if v is not None else []), ta, tz)
        return window_stats(tw, dict(zip(names, ys, strict=False)), ys[len(names)], ys[-1] if v is not None else None)

    def first_speed(start: float) -> float | None:
        if v is None or not t.size:
            return None
        return float(v[np.searchsorted(t, start, side="left").clip(0, t.size - 1)])

    def steps(requests: list) -> None:
        for seg, start, stop_eff, step_from, reasons, final in requests:
            _step_metrics(seg, t, vbar, phase, start, stop_eff, step_from, reasons, final)

    t_end = float(t[-1]) if t.size else -math.inf
    return assemble(
        segments,
        cols,
        int(t.size),
        t_end,
        phase is not None,
        phase_source,
        periods,
        set(names) | ({"speed"} if v is not None else set()),
        window,
        first_speed,
        steps,
        head_drag,
    )


def _final_speed(periods: dict, sel: np.ndarray, start: float, stop: float) -> float | None:
    """Final value of a segment's step response [m/s]: the mean speed over the window's periods that start in
    the segment's latter half (all of them if the window starts later). The settling band is 2 % of the set
    speed, 10-20 % of a 0.1 m/s step; a window that starts there would bias the final value by its tail."""
    w0 = start + STEADY_START_FRACTION * (stop - start)
    slack = TIME_EPS * max(1.0, abs(stop))
    late = sel[periods["start"][sel] >= w0 - slack]
    late = late if late.size else sel
    T = periods["stop"][late] - periods["start"][late]
    v = periods["mean_speed"][late]
    return float(np.sum(v * T) / np.sum(T)) if np.all(np.isfinite(v)) else None


def _tow_power_factor(head_drag: dict | None) -> tuple[float | None, str]:
    """1/2 rho C0 A0 [kg/m] of the head drag, from the plant's parameters, or None and why."""
    if head_drag is None:
        return None, "the plant's head-drag parameters rho, C0, A0 are not known"
    try:
        k = 0.5 * float(head_drag["rho"]) * float(head_drag["C0"]) * float(head_drag["A0"])
    except (KeyError, TypeError, ValueError):
        return (None, f"head-drag parameters: expected numbers rho, C0, A0, got {head_drag!r}")
    return k, ""


def _budget(seg: dict, periods: dict, sel: np.ndarray, reasons: dict[str, str]) -> None:
    """The power budget of a steady window: shares of the net joint work (see docs/metrics.md)."""
    if periods["budget_reason"] or periods["reason"]:
        reasons["power_budget"] = periods["budget_reason"] or periods["reason"]
        return
    net = float(np.sum(periods["net_joint_work"][sel]))
    if net == 0.0:
        reasons["power_budget"] = "net joint work is zero over the window"
        return
    e = {k: float(np.sum(periods[k][sel])) for k in BUDGET_KEYS}
    # work1 + work2 + flow_work = losses + change of kinetic energy (the plant's energy balance)
    shares = {
        "tail_plate_loss": e["tail_plate_loss"] / net,
        "body_plate_loss": e["body_plate_loss"] / net,
        "head_drag_loss": e["head_drag_loss"] / net,
        "kinetic_energy_change": e["kinetic_energy_change"] / net,
        "flow_work": -e["flow_work"] / net,
    }
    if REACTIVE_BUDGET_KEYS[0] in periods:  # the reactive plant's sinks, beside the drag's
        for k in REACTIVE_BUDGET_KEYS:
            shares[k] = float(np.sum(periods[k][sel])) / net
    shares["residual"] = 1.0 - sum(shares.values())
    shares["useful_work"] = float(np.sum(periods["useful_work"][sel])) / net  # not a sink of its own
    seg["power_budget"] = shares


def _new_segment(start: float, stop: float, v_ref: float | None) -> tuple[dict[str, Any], dict[str, str]]:
    """A segment's metrics, all None until computed, and its reasons (the same dict as its ``"reasons"``)."""
    seg: dict[str, Any] = {"start": start, "stop": stop, "v_ref": v_ref}
    seg.update({k: None for k in _SEGMENT_KEYS})
    seg["periods_used"] = 0
    seg["window"] = None
    seg["window_rule"] = None
    seg["power_budget"] = None
    reasons: dict[str, str] = {}
    seg["reasons"] = reasons
    return seg, reasons


def _window_metrics(seg: dict, st: dict, present: set[str], cols: dict[str, str], reasons: dict, duration: float):
    """The steady window's mean speed, joint amplitudes, ratios, phase lags, offset and torques from its
    :func:`window_stats` ``st``; ``duration`` [s]."""
    if "speed" in present:
        seg["mean_speed"] = st["speed_int"] / duration
        if seg["v_ref"]:
            seg["speed_error"] = (seg["mean_speed"] - seg["v_ref"]) / seg["v_ref"]
        else:
            reasons["speed_error"] = "no non-zero v_ref given for the segment"
    else:
        reasons["mean_speed"] = reasons["speed_error"] = f"column {cols['speed']!r} missing"
    cycles = st["phase_span"] / TWO_PI
    for joint, (act, ref) in ((1, ("theta10", "theta10_ref")), (2, ("theta21", "theta21_ref"))):
        c = {r: st[f"c_{r}"] for r in (act, ref) if r in present}
        for r in (act, ref):
            if r in c:
                seg[f"{r}_amplitude"] = abs(c[r]) / (math.pi * cycles)
            else:
                reasons[f"{r}_amplitude"] = f"column {cols[r]!r} missing"
        ratio = f"amplitude_ratio_joint{joint}"
        if len(c) == 2 and abs(c[ref]) > 0.0:
            seg[ratio] = abs(c[act]) / abs(c[ref])  # fundamental amplitudes, joint over its reference
        else:
            reasons[ratio] = f"columns {cols[act]!r} and {cols[ref]!r} needed, with a non-zero reference"
        key = f"phase_lag_joint{joint}_deg"
        if len(c) < 2:
            reasons[key] = f"columns {cols[act]!r} and {cols[ref]!r} needed"
        elif abs(c[act]) == 0.0 or abs(c[ref]) == 0.0:
            reasons[key] = "no fundamental component at the tail-beat frequency"
        else:
            seg[key] = _wrap_deg(math.degrees(np.angle(c[ref]) - np.angle(c[act])))
    if "theta10" in present:
        seg["theta10_offset"] = st["theta10_int"] / duration
    else:
        reasons["theta10_offset"] = f"column {cols['theta10']!r} missing"
    for r in ("M1", "M2"):
        if r in present:
            seg[f"{r}_amplitude"] = 0.5 * (st[f"{r}_max"] - st[f"{r}_min"])
            seg[f"{r}_rms"] = math.sqrt(st[f"{r}_sq_int"] / duration)
        else:
            reasons[f"{r}_amplitude"] = reasons[f"{r}_rms"] = f"column {cols[r]!r} missing"


def _work_metrics(seg: dict, periods: dict, sel: np.ndarray, reasons: dict, head_drag: dict | None, duration: float):
    """The steady window's works, efficiencies, joint powers, thrust and eta_tow from its periods ``sel``."""
    if periods["reason"]:
        for k in (
            "useful_work",
            "net_joint_work",
            "positive_joint_work",
            "useful_work_mean_product",
            "efficiency_printed",
            "efficiency_positive",
            "efficiency_mean_product_printed",
            "efficiency_mean_product_positive",
            "positive_joint_power",
            "net_joint_power",
            "mean_thrust",
            "mean_thrust_x_mean_speed",
            "eta_tow",
        ):
            reasons[k] = periods["reason"]
    else:
        sums = {
            k: float(np.sum(periods[k][sel]))
            for k in ("useful_work", "net_joint_work", "positive_joint_work", "useful_work_mean_product")
        }
        seg.update(sums)
        for key, num, den in (
            ("efficiency_printed", "useful_work", "net_joint_work"),
            ("efficiency_positive", "useful_work", "positive_joint_work"),
            ("efficiency_mean_product_printed", "useful_work_mean_product", "net_joint_work"),
            ("efficiency_mean_product_positive", "useful_work_mean_product", "positive_joint_work"),
        ):
            if sums[den] != 0.0:
                seg[key] = sums[num] / sums[den]
            else:
                reasons[key] = f"{den.replace('_', ' ')} is zero over the window"
        seg["positive_joint_power"] = sums["positive_joint_work"] / duration
        seg["net_joint_power"] = sums["net_joint_work"] / duration
        seg["mean_thrust"] = (
            float(np.sum(periods["mean_thrust"][sel] * (periods["stop"][sel] - periods["start"][sel]))) / duration
        )
        if seg["mean_speed"] is not None:
            seg["mean_thrust_x_mean_speed"] = seg["mean_thrust"] * seg["mean_speed"]
            k_tow, why_tow = _tow_power_factor(head_drag)
            if k_tow is None:
                reasons["eta_tow"] = why_tow
            elif seg["positive_joint_power"] > 0.0:
                # the power to tow the head at the mean speed over the power the joints put in
                seg["eta_tow"] = k_tow * abs(seg["mean_speed"]) ** 3 / seg["positive_joint_power"]
            else:
                reasons["eta_tow"] = "positive joint work is zero over the window"
        else:
            reasons["mean_thrust_x_mean_speed"] = reasons["eta_tow"] = "no mean speed"


def _efficiency_series(periods: dict | None, phase_source: str) -> dict[str, Any]:
    """The per-period efficiency series (empty, with the reason, without a phase)."""
    series: dict[str, Any] = {"reason": "" if periods is not None else phase_source}
    for k in (
        "start",
        "stop",
        "time",
        "frequency",
        "mean_speed",
        "efficiency_printed",
        "efficiency_positive",
        "useful_work",
        "net_joint_work",
        "positive_joint_work",
    ):
        series[k] = [] if periods is None else periods[k]
    if periods is not None and periods["reason"]:
        series["reason"] = periods["reason"]
    return series


def assemble(
    segments: list[dict],
    cols: dict[str, str],
    size: int,
    t_end: float,
    has_phase: bool,
    phase_source: str,
    periods: dict | None,
    present: set[str],
    window,
    first_speed,
    steps,
    head_drag: dict | None = None,
) -> dict:
    """The metrics of :func:`compute_metrics` from what a record provides, however it is read.

    size, t_end: number of samples and last time [s]; has_phase, phase_source: the reference phase's
    availability and source; periods: :func:`efficiency_per_period` (None without a phase); present: the
    roles recorded among speed, theta10, theta10_ref, theta21, theta21_ref, M1, M2. ``window(ta, tz)``
    gives :func:`window_stats` of a steady window, ``first_speed(t)`` the first recorded speed at or after
    t, and ``steps(requests)`` computes the step responses of ``(seg, start, stop_eff, step_from, reasons, final)``
    in one go (after every segment's mean speed is known).
    """
    out_segments = []
    requests = []
    previous_mean: float | None = None
    for idx, spec in enumerate(segments):
        start, stop = float(spec["start"]), float(spec["stop"])
        seg, reasons = _new_segment(start, stop, spec.get("v_ref"))
        out_segments.append(seg)
        if stop <= start:
            reasons["segment"] = f"empty segment: stop {stop} <= start {start}"
            for k in _SEGMENT_KEYS:
                reasons.setdefault(k, reasons["segment"])
            previous_mean = None
            continue
        stop_eff = min(stop, t_end)
        # ---- steady window: whole periods from where the speed settled (docs/metrics.md)
        why = None
        if size < 2 or t_end <= start:
            why = f"no data in the segment (record ends at {t_end:g} s)"
        elif not has_phase:
            why = phase_source
        sel = np.empty(0, dtype=int)
        if why is None:
            sel, info = steady_window(periods, start, stop, stop_eff, seg["v_ref"])
            seg["settled_at"], seg["window_rule"] = info["settled_at"], info["rule"]
            if info["settled_at"] is None:
                reasons["settled_at"] = info["why"]
            if sel.size == 0:
                why = f"no whole tail-beat period in the steady window [{info['window_from']:g}, {stop_eff:g}] s"
        if why is not None:
            for k in _SEGMENT_KEYS:
                if k not in ("rise_time", "overshoot", "settling_time", "peak_speed", "step_from", "step_to"):
                    reasons.setdefault(k, why)
            reasons.setdefault("power_budget", why)
        else:
            ta, tz = float(periods["start"][sel[0]]), float(periods["stop"][sel[-1]])
            seg["periods_used"] = int(sel.size)
            seg["window"] = [ta, tz]
            seg["mean_frequency"] = sel.size / (tz - ta)
            _window_metrics(seg, window(ta, tz), present, cols, reasons, tz - ta)
            _work_metrics(seg, periods, sel, reasons, head_drag, tz - ta)
            _budget(seg, periods, sel, reasons)
        # ---- step response on the period-averaged speed
        if idx == 0:
            step_from = first_speed(start)
        else:
            step_from = previous_mean
            if step_from is None:
                reasons.setdefault("rise_time", "previous segment has no mean speed")
        final = _final_speed(periods, sel, start, stop) if sel.size and seg["mean_speed"] is not None else None
        requests.append((seg, start, stop_eff, step_from, reasons, final))
        previous_mean = final
    steps(requests)

    series = _efficiency_series(periods, phase_source)
    return _clean(
        {
            "segments": out_segments,
            "efficiency_series": series,
            "phase_source": phase_source,
            "definitions": "docs/metrics.md",
        }
    )


def _clean(obj):
    """JSON-ready (:func:`cosim.analysis.report.jsonable`: non-finite floats become None), after saying in each dict's
    ``reasons`` which of its values were not finite."""
    _note_non_finite(obj)
    return jsonable(obj)


def _note_non_finite(obj) -> None:
    if isinstance(obj, dict):
        reasons = obj.get("reasons")
        if isinstance(reasons, dict):
            for k, v in obj.items():
                if isinstance(v, (float, np.floating)) and not math.isfinite(v):
                    reasons.setdefault(k, "not finite")
        for v in obj.values():
            _note_non_finite(v)
    elif isinstance(obj, (list, tuple)):
        for v in obj:
            _note_non_finite(v)


# == the same metrics from a record read in chunks (:class:`cosim.analysis.streamed.Columns`) =========================
# metrics_from_columns makes its passes over the chunks, keeping memory flat:
# 1. time and phase: the reference phase (unwrapped and made non-decreasing with the state carried from one
#    chunk to the next) and the tail-beat period boundaries;
# 2. the per-period works, energy-budget terms and mean speeds (from a buffer that holds the periods not yet
#    complete);
# 3. the steady windows' integrals, fundamentals and extremes (accumulated chunk by chunk; the windows start
#    where the per-period mean speeds show the speed loop settled, so they are known only after pass 2);
# 4. time, speed and phase: the period-averaged speed (from a buffer reaching half a period either side, with
#    the cumulative integral of the speed carried) and the step responses.
# Every per-sample and per-period value is computed by the same code on the same samples as in memory, so it
# is the same double. The integrals over a steady window are sums of per-chunk sums instead of one pairwise
# sum over the window: the metrics made from them (mean speed, amplitudes, phase lags, offsets, RMS torques)
# may differ from the in-memory ones in the last bits (relative 1e-12 at most; tests/metrics/test_streamed.py).
# Memory stays flat as long as the reference phase advances (a buffer holds about a period); a reference phase
# taken from theta10_ref crossings (neither a phase nor a frequency recorded) reads the needed columns whole.
# -- pass 1: the reference phase and the period boundaries -----------------------------------------------
class _Phase:
    """The reference phase of :func:`cosim.analysis.metrics.reference_phase`, chunk by chunk (source phase or
    frequency)."""

    def __init__(self, kind: str):
        self.kind = kind
        self.role = kind  # "phase" or "frequency"
        self.prev_raw = self.prev_t = None
        self.carry = 0.0  # the cumulative correction (phase) or integral (frequency) at the previous sample
        self.top = -math.inf

    def __call__(self, t: np.ndarray, y: np.ndarray) -> np.ndarray:
        first = self.prev_raw is None
        if self.kind == "phase":  # np.unwrap, with its cumulative sum carried over
            ext = y if first else np.concatenate((self.prev_raw, y))
            dd = np.diff(ext)
            ddmod = np.mod(dd + math.pi, TWO_PI) - math.pi
            np.copyto(ddmod, math.pi, where=(ddmod == -math.pi) & (dd > 0))
            corr = ddmod - dd
            np.copyto(corr, 0, where=np.abs(dd) < math.pi)
            acc = np.cumsum(np.concatenate(([self.carry], corr)))
            out = y.copy()
            if first:
                out[1:] = y[1:] + acc[1:]
            else:
                out = y + acc[1:]
            self.carry = float(acc[-1])
        else:  # 2 pi int f dt, trapezoid, phi(t0) = 0
            et = t if first else np.concatenate((self.prev_t, t))
            ef = y if first else np.concatenate((self.prev_raw, y))
            inc = 0.5 * (ef[1:] + ef[:-1]) * np.diff(et)
            acc = np.cumsum(np.concatenate(([self.carry], inc)))
            cum = acc if first else acc[1:]
            self.carry = float(acc[-1])
            out = TWO_PI * cum
        self.prev_raw, self.prev_t = y[-1:], t[-1:]
        out = np.maximum.accumulate(np.concatenate(([self.top], out)))[1:]
        self.top = float(out[-1]) if out.size else self.top
        return out


def phase_kind(present: set[str]) -> str | None:
    """Where the reference phase comes from, given the roles a record has: ``"phase"``, else ``"frequency"``
    (integrated), else None (then only ``theta10_ref`` crossings, which need the whole column)."""
    return "phase" if "phase" in present else "frequency" if "frequency" in present else None


def _with_phase(src: Any, cols: dict[str, str], kind: str, roles: list[str]) -> Iterator[dict[str, np.ndarray]]:
    """Chunks ``{role: array}`` of time, ``roles`` and ``"phi"`` (the reference phase), in order."""
    ph = _Phase(kind)
    want = list(dict.fromkeys(["time", kind] + roles))
    for c in src.chunks([cols[r] for r in want]):
        chunk = {r: c[cols[r]] for r in want}
        chunk["phi"] = ph(chunk["time"], chunk[kind])
        yield chunk


def boundaries(src: Any, cols: dict[str, str], kind: str) -> tuple[np.ndarray, float]:
    """:func:`cosim.analysis.metrics.period_boundaries` of the whole record, and its last time [s]."""
    found: list[np.ndarray] = []
    next_k = None
    prev_t = prev_p = None
    last_value, t_reached = None, math.nan
    for c in _with_phase(src, cols, kind, []):
        t, p = c["time"], c["phi"]
        et = t if prev_t is None else np.concatenate((prev_t, t))
        ep = p if prev_p is None else np.concatenate((prev_p, p))
        if np.any(np.diff(et) < 0):
            raise ValueError(f"{src.label}: time is not non-decreasing")
        if next_k is None:
            next_k = math.ceil(p[0] / TWO_PI - 1e-12)
        hi = ep[-1]
        # the targets 2 pi k below this chunk's last phase; the first sample above each is in the chunk
        ks = np.arange(next_k, max(next_k, math.ceil(hi / TWO_PI) + 1))
        ks = ks[TWO_PI * ks < hi]
        if ks.size:
            tb = time_at_phase(et, ep, TWO_PI * ks)
            found.append(tb[np.isfinite(tb)])
            next_k = int(ks[-1]) + 1
        j = int(np.searchsorted(ep, hi, side="left"))
        if not (j == 0 and last_value == hi):
            t_reached = float(et[j])  # the first instant the phase reached its current last value
        last_value = hi
        prev_t, prev_p = t[-1:], p[-1:]
    if prev_t is None:
        return np.empty(0), -math.inf
    k1 = math.floor(last_value / TWO_PI + 1e-12)
    if next_k <= k1 and TWO_PI * np.arange(next_k, k1 + 1)[0] <= last_value:
        rest = TWO_PI * np.arange(next_k, k1 + 1)
        found.append(np.array([t_reached] * int(np.count_nonzero(rest == last_value))))
    tb = np.concatenate(found) if found else np.empty(0)
    tb = tb[np.concatenate(([True], np.diff(tb) > 0))] if tb.size else tb
    return tb, float(prev_t[0])


# -- the period-averaged speed, half a period of buffer either side ------------------------------------------
def vbar_chunks(src: Any, cols: dict[str, str], kind: str, roles: list[str]) -> Iterator[dict[str, np.ndarray]]:
    """Blocks ``{role: array, "phi", "vbar", "index"}`` of consecutive samples, with the period-averaged speed."""
    buf: dict[str, np.ndarray] | None = None
    done = 0  # samples of the buffer already handed out
    offset = 0  # record index of the buffer's first sample
    carry = 0.0  # cumulative integral of the speed at the last sample read
    t0 = v0 = None
    chunks = _with_phase(src, cols, kind, ["speed"] + roles)
    for c in itertools.chain(chunks, [None]):
        if c is not None:
            t, v = c["time"], c["speed"]
            if buf is None:
                inc = 0.5 * (v[1:] + v[:-1]) * np.diff(t)
                c["cum"] = np.cumsum(np.concatenate(([0.0], inc)))  # = cosim.analysis.metrics._cumtrapz
                t0, v0 = float(t[0]), float(v[0])
                buf = c
            else:
                ev, et = (np.concatenate((buf["speed"][-1:], v)), np.concatenate((buf["time"][-1:], t)))
                inc = 0.5 * (ev[1:] + ev[:-1]) * np.diff(et)
                c["cum"] = np.cumsum(np.concatenate(([carry], inc)))[1:]
                buf = {k: np.concatenate((buf[k], c[k])) for k in buf}
            carry = float(buf["cum"][-1])
            phi = buf["phi"]
            if phi.size < 3:
                continue
            # hand out the samples whose window ends well inside the buffer (two samples of margin)
            ready = int(np.count_nonzero(phi + math.pi < phi[-2]))
        else:
            if buf is None:
                return
            ready = buf["time"].size
        if ready > done:
            idx = np.arange(done, ready)
            if buf["time"].size >= 2:
                vbar = vbar_at(buf["time"], buf["speed"], buf["phi"], buf["cum"], idx, t0, v0)
            else:
                vbar = np.full(idx.size, np.nan)
            block = {k: buf[k][done:ready] for k in buf}
            block["vbar"], block["index"] = vbar, idx + offset
            yield block
            done = ready
        if c is None:
            return
        # keep half a period before the next sample to hand out (and at least one sample)
        nxt = min(done, buf["time"].size - 1)
        keep = max(0, min(int(np.searchsorted(buf["phi"], buf["phi"][nxt] - math.pi, side="right")) - 1, nxt))
        if keep:
            buf = {k: a[keep:] for k, a in buf.items()}
            done -= keep
            offset += keep


# -- pass 2: the per-period works and the steady windows ---------------------------------------------------
class _WindowAcc:
    """A steady window's :func:`cosim.analysis.metrics.window_stats`, accumulated over the chunks that cover it."""

    def __init__(self, ta: float, tz: float, names: list[str], speed: bool):
        self.ta, self.tz, self.names, self.speed = ta, tz, names, speed
        self.carry: tuple | None = None
        self.done = False
        self.st: dict[str, Any] = {}
        self.phi0 = None

    def feed(self, et: np.ndarray, e: dict[str, np.ndarray], own: slice) -> None:
        """et, e: the chunk with the previous chunk's last sample in front; own: the chunk's own samples."""
        if self.done or et[-1] < self.ta:
            return
        roles = self.names + ["phi"] + (["speed"] if self.speed else [])
        if self.carry is None:
            self.carry = (self.ta, [np.interp(self.ta, et, e[r]) for r in roles])
            self.phi0 = self.carry[1][len(self.names)]
        t = et[own]
        inner = (t > self.ta) & (t < self.tz)
        tw = [np.array([self.carry[0]]), t[inner]]
        ys = [[np.array([y0]), e[r][own][inner]] for y0, r in zip(self.carry[1], roles, strict=False)]
        if et[-1] >= self.tz:
            tw.append(np.array([self.tz]))
            for y, r in zip(ys, roles, strict=False):
                y.append(np.array([np.interp(self.tz, et, e[r])]))
            self.done = True
        tw = np.concatenate(tw)
        ys = [np.concatenate(y) for y in ys]
        part = window_stats(
            tw, dict(zip(self.names, ys, strict=False)), ys[len(self.names)], ys[-1] if self.speed else None
        )
        for k, x in part.items():
            if k.endswith("_max"):
                self.st[k] = max(self.st.get(k, -math.inf), x)
            elif k.endswith("_min"):
                self.st[k] = min(self.st.get(k, math.inf), x)
            elif k != "phase_span":
                self.st[k] = self.st.get(k, 0.0) + x
        self.carry = (float(tw[-1]), [float(y[-1]) for y in ys])
        if self.done:
            self.st["phase_span"] = float(ys[len(self.names)][-1] - self.phi0)


_WINDOW_ROLES = ("theta10", "theta10_ref", "theta21", "theta21_ref", "M1", "M2")
_INTEGRALS = ("useful_work", "work1", "work2", "work1_positive", "work2_positive")


def _power_sources(present: set[str], cols: dict[str, str]) -> tuple[list[tuple[str, ...]] | None, str]:
    """Where each joint's power comes from without the plant's work integrals: its power column, else its
    torque times its angular velocity; None and why if neither is recorded."""
    power_roles: list[tuple[str, ...]] = []
    for j, (p, mm, w) in enumerate((("power1", "M1", "omega10"), ("power2", "M2", "omega21")), start=1):
        if p in present:
            power_roles.append((p,))
        elif mm in present and w in present:
            power_roles.append((mm, w))
        else:
            return None, f"joint {j} power: neither {cols[p]!r} nor both {cols[mm]!r} and {cols[w]!r} are recorded"
    return power_roles, ""


def _period_values(periods, k, buf, bt, integrals, power_roles, budget, reactive, levels_seen) -> None:
    """Period ``k``'s works, mean speed and thrust and energy-budget terms from the buffered samples ``buf``
    (times ``bt``) that cover it; notes in ``levels_seen`` which reactive integrals moved."""
    ta, tz = periods["start"][k], periods["stop"][k]
    v = buf.get("speed")
    thrust = buf.get("thrust")
    integ = None
    powers = None
    if integrals:
        at = [np.interp([ta, tz], bt, buf[r]) for r in _INTEGRALS]
        integ = (
            at[0][1] - at[0][0],
            (at[1][1] + at[2][1]) - (at[1][0] + at[2][0]),
            (at[3][1] + at[4][1]) - (at[3][0] + at[4][0]),
        )
    elif power_roles is not None:
        powers = [buf[pr[0]] if len(pr) == 1 else buf[pr[0]] * buf[pr[1]] for pr in power_roles]
    period_row(periods, k, bt, v, thrust, powers, ta, tz, integ)
    if budget:
        for key, r in zip(BUDGET_KEYS, BUDGET_ROLES, strict=True):
            a0, a1 = np.interp([ta, tz], bt, buf[r])
            periods[key][k] = a1 - a0
    if reactive:
        for key, r in zip(REACTIVE_BUDGET_KEYS, REACTIVE_BUDGET_ROLES, strict=True):
            a0, a1 = np.interp([ta, tz], bt, buf[r])
            levels_seen[r] = levels_seen[r] or bool(np.any(buf[r] != 0.0))
            periods[key][k] = a1 - a0


def _window_pass(src: Any, cols, kind, segments, periods, stop_effs, names, present, t_end) -> dict[int, Any]:
    """Pass 3: the steady windows' :func:`window_stats`, by segment; the windows start where the speed has
    settled (from the per-period mean speeds of pass 2)."""
    accs: dict[int, _WindowAcc] = {}
    for idx, spec in enumerate(segments):
        start, stop = float(spec["start"]), float(spec["stop"])
        if stop > start and src.rows >= 2 and t_end > start:
            sel, _ = steady_window(periods, start, stop, stop_effs[idx], spec.get("v_ref"))
            if sel.size:
                accs[idx] = _WindowAcc(
                    float(periods["start"][sel[0]]), float(periods["stop"][sel[-1]]), names, "speed" in present
                )
    if accs:
        prev = None
        for c in _with_phase(src, cols, kind, [r for r in ["speed"] + names if r in present]):
            e = c if prev is None else {r: np.concatenate((prev[r], c[r])) for r in c}
            own = slice(0, None) if prev is None else slice(1, None)
            for acc in accs.values():
                acc.feed(e["time"], e, own)
            if all(a.done for a in accs.values()):
                break
            prev = {r: a[-1:] for r, a in c.items()}

    return accs


def _period_frame(tb: np.ndarray, present: set[str], cols: dict[str, str]) -> tuple[dict, bool, Any, bool, bool]:
    """The per-period table to fill between the boundaries ``tb`` [s] (NaN until computed, with the reasons
    of what cannot be), and what the record gives: work integrals, the joints' powers, budget, reactive budget."""
    n = max(tb.size - 1, 0)
    keys = PERIOD_KEYS + BUDGET_KEYS
    periods: dict[str, Any] = {k: np.full(n, np.nan) for k in keys}
    periods["start"], periods["stop"] = tb[:-1].copy(), tb[1:].copy()
    periods["time"] = 0.5 * (periods["start"] + periods["stop"])
    periods["frequency"] = 1.0 / (periods["stop"] - periods["start"]) if n else np.empty(0)
    integrals = all(r in present for r in _INTEGRALS)
    power_roles, why = ([], "") if integrals else _power_sources(present, cols)
    reasons = []
    if "speed" not in present:
        reasons.append(f"column {cols['speed']!r} missing")
    if "thrust" not in present:
        reasons.append(f"column {cols['thrust']!r} missing")
    if power_roles is None:
        reasons.append(why)
    periods["reason"] = "; ".join(reasons)
    budget = all(r in present for r in BUDGET_ROLES)
    periods["budget_reason"] = (
        ""
        if budget
        else (
            "the plant's energy integrals " + ", ".join(repr(cols[r]) for r in BUDGET_ROLES) + " are not all recorded"
        )
    )
    reactive = budget and all(r in present for r in REACTIVE_BUDGET_ROLES)
    if reactive:
        for key in REACTIVE_BUDGET_KEYS:
            periods[key] = np.full(n, np.nan)
    return periods, integrals, power_roles, budget, reactive


def _pass2_roles(present: set[str], integrals: bool, budget: bool, reactive: bool, power_roles) -> list[str]:
    """The roles pass 2 reads (besides time and phase), each once."""
    need = [
        r
        for r in ["speed", "thrust"]
        + list(_INTEGRALS if integrals else ())
        + list(BUDGET_ROLES if budget else ())
        + list(REACTIVE_BUDGET_ROLES if reactive else ())
        + [r for pr in (power_roles or []) for r in pr]
        if r in present
    ]
    return list(dict.fromkeys(need))


def _chunked_steps(src: Any, cols, kind: str, has_speed: bool, phase_stop: dict, requests: list) -> None:
    """Pass 4: the step responses of ``requests`` (see :func:`assemble`) on the period-averaged speed, in one
    pass over the chunks; ``phase_stop``: the reference phase at each segment's effective stop."""
    trackers = []
    for seg, start, stop_eff, step_from, reasons_, final in requests:
        delta = step_setup(seg, has_speed, step_from, reasons_, final)
        if delta is not None:
            trackers.append(_StepTracker(seg, start, reasons_, step_from, delta, phase_stop[stop_eff]))
    if not trackers:
        return
    for b in vbar_chunks(src, cols, kind, []):
        for tr in trackers:
            tr.feed(b["time"], b["phi"], b["vbar"])
    for tr in trackers:
        tr.finish()


def metrics_from_columns(
    src: Any, segments: list[dict], columns: dict[str, str] | None = None, head_drag: dict | None = None
) -> dict:
    """:func:`cosim.analysis.metrics.compute_metrics` of the record held by ``src``, pass by pass over its chunks."""
    cols = resolve_columns(columns)
    present = {r for r, n in cols.items() if n in src.names}
    if "time" not in present:
        raise ValueError(f"{src.label}: no {cols['time']!r} column")
    kind = phase_kind(present)
    if kind is None or src.rows < 2:  # theta10_ref crossings need the whole column; or too short to matter
        return compute_metrics(src.whole(list(src.names)), segments, columns, head_drag)
    tb, t_end = boundaries(src, cols, kind)
    periods, integrals, power_roles, budget, reactive = _period_frame(tb, present, cols)
    n = periods["start"].size
    names = [r for r in _WINDOW_ROLES if r in present]
    stop_effs = {idx: min(float(spec["stop"]), t_end) for idx, spec in enumerate(segments)}
    first_speed: dict[float, float] = {}
    phase_stop: dict[float, float] = {}  # by the segment's effective stop
    need = _pass2_roles(present, integrals, budget, reactive, power_roles)
    levels_seen = dict.fromkeys(REACTIVE_BUDGET_ROLES, False)
    buf: dict[str, np.ndarray] | None = None
    k = 0
    prev: dict[str, np.ndarray] | None = None
    starts0 = float(segments[0]["start"]) if segments else None
    for c in itertools.chain(_with_phase(src, cols, kind, need), [None]):
        if c is not None:
            e = c if prev is None else {r: np.concatenate((prev[r], c[r])) for r in c}
            et = e["time"]
            for se in stop_effs.values():
                if se not in phase_stop and et[-1] >= se:
                    phase_stop[se] = float(np.interp(se, et, e["phi"]))
            if starts0 is not None and "speed" in present and starts0 not in first_speed:
                hit = np.nonzero(c["time"] >= starts0)[0]
                if hit.size:
                    first_speed[starts0] = float(c["speed"][hit[0]])
            prev = {r: a[-1:] for r, a in c.items()}
            buf = c if buf is None else {r: np.concatenate((buf[r], c[r])) for r in buf}
        # the periods that end inside the buffer (all of them at the end)
        bt = buf["time"] if buf is not None else np.empty(0)
        while k < n and (c is None or periods["stop"][k] < bt[-1]):
            _period_values(periods, k, buf, bt, integrals, power_roles, budget, reactive, levels_seen)
            k += 1
        if c is None:
            break
        # keep the samples from the one at or before the next period's start
        cut = int(np.searchsorted(bt, periods["start"][k], side="right")) - 1 if k < n else bt.size - 1
        cut = max(0, min(cut, bt.size - 1))
        if cut:
            buf = {r: a[cut:] for r, a in buf.items()}
    if starts0 is not None and "speed" in present and starts0 not in first_speed and prev is not None:
        first_speed[starts0] = float(prev["speed"][-1])
    if reactive and not any(levels_seen.values()):  # the drag plant's: zero throughout, its budget as before
        for key in REACTIVE_BUDGET_KEYS:
            del periods[key]

    # the steady windows start where the speed has settled (from the per-period mean speeds): one more pass
    accs = _window_pass(src, cols, kind, segments, periods, stop_effs, names, present, t_end)

    def window(ta: float, tz: float) -> dict:
        return next(a.st for a in accs.values() if a.ta == ta and a.tz == tz)

    return assemble(
        segments,
        cols,
        src.rows,
        t_end,
        True,
        kind,
        periods,
        set(names) | ({"speed"} if "speed" in present else set()),
        window,
        lambda start: first_speed.get(start),
        functools.partial(_chunked_steps, src, cols, kind, "speed" in present, phase_stop),
        head_drag,
    )


class _StepTracker:
    """:func:`cosim.analysis.metrics._step_metrics` on the period-averaged speed, sample block by sample block."""

    def __init__(self, seg, start, reasons, step_from, delta, phase_stop):
        self.seg, self.start, self.reasons = seg, start, reasons
        self.step_from, self.delta = step_from, delta
        self.sign = 1.0 if delta > 0 else -1.0
        self.phase_stop = phase_stop
        self.n = 0
        self.y0 = None
        self.prev: tuple[float, float] | None = None
        self.cross: dict[float, float | None] = {}
        self.never: set[float] = set()
        self.peak_y, self.peak_v = -math.inf, math.nan
        self.any_out = self.last_out = False
        self.settle = None

    def feed(self, t: np.ndarray, phi: np.ndarray, vbar: np.ndarray) -> None:
        sel = (t >= self.start - TIME_EPS) & (phi + math.pi <= self.phase_stop + 1e-9) & np.isfinite(vbar)
        tt, vv = t[sel], vbar[sel]
        if not tt.size:
            return
        y = self.sign * (vv - self.step_from) / abs(self.delta)
        if self.n == 0:
            self.y0 = float(y[0])
        et = tt if self.prev is None else np.concatenate(([self.prev[0]], tt))
        ey = y if self.prev is None else np.concatenate(([self.prev[1]], y))
        for level in (RISE_LOW, RISE_HIGH):
            if level in self.cross or level in self.never:
                continue
            s = ey - level
            if self.prev is None and s[0] >= 0.0:
                self.never.add(level)
                continue
            i = np.nonzero(s >= 0.0)[0]
            if i.size:
                i = int(i[0])
                self.cross[level] = float(et[i - 1] + (0.0 - s[i - 1]) / (s[i] - s[i - 1]) * (et[i] - et[i - 1]))
        p = int(np.argmax(y))
        if y[p] > self.peak_y:
            self.peak_y, self.peak_v = float(y[p]), float(vv[p])
        out = np.abs(ey - 1.0) > SETTLING_BAND
        self.any_out = self.any_out or bool(out.any())
        j = np.nonzero(out[:-1] & ~out[1:])[0]
        if j.size:
            j = int(j[-1])
            e0, e1 = (abs(ey[j] - 1.0) - SETTLING_BAND, abs(ey[j + 1] - 1.0) - SETTLING_BAND)
            self.settle = float(et[j] + e0 / (e0 - e1) * (et[j + 1] - et[j]))
        self.last_out = bool(out[-1])
        self.n += int(tt.size)
        self.prev = (float(tt[-1]), float(y[-1]))

    def finish(self) -> None:
        step_result(
            self.seg,
            self.start,
            self.reasons,
            self.n,
            self.y0,
            self.cross.get(RISE_LOW),
            self.cross.get(RISE_HIGH),
            self.peak_y,
            self.peak_v,
            self.last_out,
            self.any_out,
            self.settle if not self.last_out else None,
        )
