"""steady.json through the real FMUs: both set speeds reached, and the summary agrees with the CSV."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from cosim.master import run_scenario
from cosim.metrics import compute_metrics
from cosim.recorder import read_csv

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
            assert abs(mean - v_ref) <= SPEED_TOLERANCE * v_ref, \
                f"{variant}: mean speed {mean:.4f} m/s over [{t_end - LAST_PART}, {t_end}] s, set {v_ref} m/s"


def test_summary_metrics_agree_with_the_csv(steady):
    summary = json.loads((steady.out_dir / "summary.json").read_text())
    segments = summary["segments"]
    assert segments == [{"start": 0.0, "stop": 15.0, "v_ref": 0.4}, {"start": 15.0, "stop": 30.0, "v_ref": 0.5}]
    for variant in ("PM", "VMM"):
        tab = read_csv(steady.out_dir / f"{variant}.csv")
        # the CSV round trip is bit-exact, so the metrics recomputed from it are identical
        assert compute_metrics(tab, segments) == summary["variants"][variant]["metrics"]
        # and independently of cosim.metrics: the mean speed over the summary's steady window
        for seg in summary["variants"][variant]["metrics"]["segments"]:
            ta, tz = seg["window"]
            t, v = tab["time"], tab["plant.speed"]
            inside = (t > ta) & (t < tz)
            tw = np.r_[ta, t[inside], tz]
            vw = np.r_[np.interp(ta, t, v), v[inside], np.interp(tz, t, v)]
            mean = np.trapezoid(vw, tw) / (tz - ta)
            assert mean == pytest.approx(seg["mean_speed"], rel=1e-9), variant
    pngs = {p.name for p in steady.out_dir.glob("*.png")}
    assert "speed.png" in pngs, pngs


def test_karman_follows_both_set_speeds_in_closed_loop(tmp_path, fmu_dir):
    outcome = run_scenario(REPO / "karman.json", out=tmp_path, fmu_dir=fmu_dir / "e2e", plots=False)
    assert outcome.ok, {v: r.error for v, r in outcome.results.items()}
    summary = json.loads((tmp_path / "summary.json").read_text())
    for variant in ("PM", "VMM"):
        for seg in summary["variants"][variant]["metrics"]["segments"]:
            # the street's vortices pass every 2-3 s, so the tail-beat mean of the steady window is the measure
            assert abs(seg["mean_speed"] - seg["v_ref"]) <= SPEED_TOLERANCE * seg["v_ref"], (variant, seg["v_ref"], seg["mean_speed"])
