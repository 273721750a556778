"""steady.json through the real FMUs: both set speeds reached, and the summary agrees with the CSV."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from cosim.analysis.metrics import compute_metrics
from cosim.simulation.master import run_scenario
from cosim.stepping.recorder import read_csv
from fmus.plant.model import FishPlantParameters

from ..metrics.test_streamed import floats_close

REPO = Path(__file__).resolve().parents[2]

pytestmark = [pytest.mark.fmu, pytest.mark.slow]

#: Closed-loop tolerance on the mean speed of each segment's last part (issue 5).
SPEED_TOLERANCE = 0.05
#: The last part of a segment averaged over [s]: long against the tail-beat period (about 0.5 s).
LAST_PART = 5.0


@pytest.fixture(scope="module")
def steady(tmp_path_factory, fmu_dir):
    out = tmp_path_factory.mktemp("steady")
    return run_scenario(REPO / "steady.json", out=out, fmu_dir=fmu_dir / "e2e", plots=True)


def test_steady_reaches_both_set_speeds(steady):
    assert steady.ok, {v: r.error for v, r in steady.results.items()}
    for variant in ("PM", "VMM"):
        csv = steady.out_dir / f"{variant}.csv"
        tab = read_csv(csv)
        units = tab.units
        assert units["plant.speed"] == "m/s"
        t, v = tab["time"], tab["plant.speed"]
        for t_end, v_ref in ((15.0, 0.4), (30.0, 0.5)):
            sel = (t > t_end - LAST_PART) & (t <= t_end)
            mean = np.trapezoid(v[sel], t[sel]) / (t[sel][-1] - t[sel][0])
            assert abs(mean - v_ref) <= SPEED_TOLERANCE * v_ref, (
                f"{variant}: mean speed {mean:.4f} m/s over [{t_end - LAST_PART}, {t_end}] s, set {v_ref} m/s"
            )


def test_summary_metrics_agree_with_the_csv(steady):
    summary = json.loads((steady.out_dir / "summary.json").read_text())
    segments = summary["segments"]
    assert segments == [{"start": 0.0, "stop": 15.0, "v_ref": 0.4}, {"start": 15.0, "stop": 30.0, "v_ref": 0.5}]
    for variant in ("PM", "VMM"):
        tab = read_csv(steady.out_dir / f"{variant}.csv")
        # the summary's metrics come from the CSV in chunks: the per-period values are the same doubles as on
        # the whole table, the steady windows' integrals sums of per-chunk sums (docs/metrics.md)
        p = FishPlantParameters()  # the master gives the metrics the plant's head-drag parameters
        drag = {"rho": p.rho, "C0": p.C0, "A0": p.A0}
        whole, streamed = compute_metrics(tab, segments, head_drag=drag), summary["variants"][variant]["metrics"]
        assert streamed["efficiency_series"] == whole["efficiency_series"]
        floats_close(streamed, whole, variant)
        # and independently of cosim.metrics: the mean speed over the summary's steady window
        for seg in summary["variants"][variant]["metrics"]["segments"]:
            ta, tz = seg["window"]
            t, v = tab["time"], tab["plant.speed"]
            inside = (t > ta) & (t < tz)
            tw = np.r_[ta, t[inside], tz]
            vw = np.r_[np.interp(ta, t, v), v[inside], np.interp(tz, t, v)]
            mean = np.trapezoid(vw, tw) / (tz - ta)
            assert mean == pytest.approx(seg["mean_speed"], rel=1e-9), variant
            _check_window_efficiency_and_lag(tab, seg, variant)
    pngs = {p.name for p in steady.out_dir.glob("*.png")}
    assert "speed.png" in pngs, pngs


#: The joint-1 lag recomputed here agrees with the summary's within [deg].
LAG_TOLERANCE_DEG = 0.5
#: Sampled powers integrated by the trapezoid rule at the shipped 5 ms step agree with the plant's integrals
#: within (the rule's error on a ~2.5 Hz power with harmonics: (w h)^2 / 12 of the 4th harmonic, about 1 %).
SAMPLED_TOLERANCE = 0.03


def _window(t, ta, tz, *ys):
    """Samples strictly inside (ta, tz) plus the end points, each signal linearly interpolated there."""
    inside = (t > ta) & (t < tz)
    return np.r_[ta, t[inside], tz], [np.r_[np.interp(ta, t, y), y[inside], np.interp(tz, t, y)] for y in ys]


def _check_window_efficiency_and_lag(tab, seg, variant):
    """Efficiencies and the joint-1 lag of one segment from the CSV with plain numpy, not cosim.metrics."""
    t = tab["time"]
    where = f"{variant}, segment from {seg['start']} s"
    # period boundaries: the phase crosses 2 pi k, linearly interpolated between the two samples around it
    phi = np.unwrap(tab["controller.phase"])
    assert np.all(np.diff(phi) > 0), where
    k = np.arange(np.ceil(phi[0] / (2 * np.pi)), np.floor(phi[-1] / (2 * np.pi)) + 1)
    target = 2 * np.pi * k
    i = np.clip(np.searchsorted(phi, target) - 1, 0, len(t) - 2)
    bounds = t[i] + (target - phi[i]) / (phi[i + 1] - phi[i]) * (t[i + 1] - t[i])
    # the steady window (docs/metrics.md): from the first of 5 consecutive whole periods whose mean speeds are
    # within 2 % of v_ref (no earlier than a tenth of the segment), else from the segment's middle
    start, stop = seg["start"], min(seg["stop"], t[-1])
    inside = np.flatnonzero((bounds >= start - 1e-9) & (bounds <= stop + 1e-9))
    v = tab["plant.speed"]
    means = []
    for a, b in zip(bounds[inside[:-1]], bounds[inside[1:]], strict=True):
        tw, (vw,) = _window(t, a, b, v)
        means.append(np.trapezoid(vw, tw) / (b - a))
    ok = np.abs(np.array(means) - seg["v_ref"]) <= 0.02 * seg["v_ref"]
    runs = [j for j in range(len(ok) - 4) if ok[j : j + 5].all()]
    if runs:
        w0 = max(bounds[inside[runs[0]]], start + 0.1 * (seg["stop"] - seg["start"]))
        assert seg["settled_at"] == pytest.approx(bounds[inside[runs[0]]], abs=1e-9), where
    else:
        w0 = start + 0.5 * (seg["stop"] - seg["start"])
        assert seg["settled_at"] is None, where
    first = np.flatnonzero(bounds >= w0 - 1e-9)[0]
    last = np.flatnonzero(bounds <= stop + 1e-9)[-1]
    ta, tz = bounds[first], bounds[last]
    np.testing.assert_allclose(seg["window"], [ta, tz], rtol=0, atol=1e-9, err_msg=where)
    assert seg["periods_used"] == last - first, where

    # the works are differences of the plant's cumulative integrals, interpolated at the period boundaries
    at = {
        n: np.interp([ta, tz], t, tab[f"plant.{n}"])
        for n in ("useful_work", "work1", "work2", "work1_positive", "work2_positive")
    }
    d = {n: float(v[1] - v[0]) for n, v in at.items()}
    useful, net, positive = d["useful_work"], d["work1"] + d["work2"], d["work1_positive"] + d["work2_positive"]
    assert useful > 0 and positive >= net > useful, (where, useful, net, positive)
    assert useful / net == pytest.approx(seg["efficiency_printed"], rel=1e-9), where
    assert useful / positive == pytest.approx(seg["efficiency_positive"], rel=1e-9), where
    # and they agree with the trapezoid rule on the sampled powers, to its error at the recording step
    tw, (useful_power, p1, p2, th, th_ref, ph) = _window(
        t,
        ta,
        tz,
        tab["plant.thrust"] * tab["plant.speed"],
        tab["plant.power1"],
        tab["plant.power2"],
        tab["plant.theta10"],
        tab["controller.theta10_ref"],
        phi,
    )
    dt = np.diff(tw)
    trap = lambda y: float(np.sum(0.5 * (y[1:] + y[:-1]) * dt))  # noqa: E731
    assert trap(useful_power) == pytest.approx(useful, rel=SAMPLED_TOLERANCE), where
    assert trap(p1 + p2) == pytest.approx(net, rel=SAMPLED_TOLERANCE), where
    # the joint-1 lag: the fundamental in the reference phase, c = int x exp(-i phi) dphi over whole periods
    dphi = np.diff(ph)
    proj = lambda x: complex(np.sum(0.5 * (x[1:] * np.exp(-1j * ph[1:]) + x[:-1] * np.exp(-1j * ph[:-1])) * dphi))  # noqa: E731
    lag = np.degrees(np.angle(proj(th_ref)) - np.angle(proj(th)))
    lag = (lag + 180.0) % 360.0 - 180.0  # positive: theta10 lags theta10_ref
    assert abs(lag - seg["phase_lag_joint1_deg"]) <= LAG_TOLERANCE_DEG, (where, lag, seg["phase_lag_joint1_deg"])


def test_karman_follows_both_set_speeds_in_closed_loop(tmp_path, fmu_dir):
    outcome = run_scenario(REPO / "karman.json", out=tmp_path, fmu_dir=fmu_dir / "e2e", plots=False)
    assert outcome.ok, {v: r.error for v, r in outcome.results.items()}
    summary = json.loads((tmp_path / "summary.json").read_text())
    for variant in ("PM", "VMM"):
        for seg in summary["variants"][variant]["metrics"]["segments"]:
            # the street's vortices pass every 2-3 s, so the tail-beat mean of the steady window is the measure
            assert abs(seg["mean_speed"] - seg["v_ref"]) <= SPEED_TOLERANCE * seg["v_ref"], (
                variant,
                seg["v_ref"],
                seg["mean_speed"],
            )
