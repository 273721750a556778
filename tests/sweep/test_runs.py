"""Running sweeps serially: the table, resuming, failed points, a zip group and an events axis."""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from cosim.simulation.master import run_scenario
from cosim.studies.sweep import main, run_sweep

from .conftest import REPO

SMALL = {
    "variants": ["PM"],
    "time": {"stop": 3.0},
    "events": [],
    "metrics": ["mean_frequency", "M2_amplitude", "steps"],
}


def read_rows(path: Path) -> list[dict]:
    with open(path, newline="", encoding="utf-8") as f:
        return list(csv.DictReader(f))


def test_a_point_is_the_base_scenario_with_its_value(write_sweep, tmp_path):
    # the oracle: the master run directly on the scenario with the value written in by hand
    res = run_sweep(
        write_sweep({**SMALL, "axes": {"controller.K2": [12.0]}}), out=tmp_path / "o", serial=True, plots=False
    )
    data = json.loads((REPO / "steady.json").read_text())
    data["components"]["controller"]["start"]["K2"] = 12.0
    data["time"]["stop"] = 3.0
    data["events"] = []
    direct = run_scenario(REPO / "steady.json", out=tmp_path / "direct", variants=["PM"], data=data, plots=False)
    seg = direct.summary["variants"]["PM"]["metrics"]["segments"][0]
    (row,) = res.rows
    assert row["controller.K2"] == 12.0 and row["variant"] == "PM" and row["segment"] == 1 and row["v_ref"] == 0.4
    assert row["mean_frequency"] == seg["mean_frequency"] and row["M2_amplitude"] == seg["M2_amplitude"]
    assert row["steps"] == 600 and row["M2_amplitude"] is not None and row["status"] == "ok" and row["error"] is None
    assert res.total == res.ran == 1 and res.failed == 0 and res.ok


def test_resume_runs_only_missing_points(write_sweep, tmp_path):
    path = write_sweep({**SMALL, "axes": {"controller.K2": [8.0, 12.0, 16.0]}})
    out = tmp_path / "o"
    first = run_sweep(path, out=out, serial=True, plots=False)
    assert (first.ran, first.skipped, first.total) == (3, 0, 3)
    table = (out / "results.csv").read_text()
    again = run_sweep(path, out=out, serial=True, plots=False)
    assert (again.ran, again.skipped) == (0, 3)
    points = sorted((out / "points").glob("*.json"))
    assert len(points) == 3
    points[1].unlink()
    resumed = run_sweep(path, out=out, serial=True, plots=False)
    assert (resumed.ran, resumed.skipped) == (1, 2)
    assert points[1].exists() and (out / "results.csv").read_text() == table  # the same numbers, the same order
    assert not list((out / "points").glob(".*partial"))
    # a longer run is a different scenario content: every point runs again
    longer = run_sweep(
        write_sweep({**SMALL, "time": {"stop": 3.5}, "axes": {"controller.K2": [8.0, 12.0, 16.0]}}, "l.json"),
        out=out,
        serial=True,
        plots=False,
    )
    assert longer.ran == 3


def test_failed_points_are_reported_and_the_others_land(write_sweep, tmp_path, capsys):
    # K1 = 1e5 makes the plant's state run away in the first step; tau_ed < 0 is a value the controller rejects
    path = write_sweep(
        {**SMALL, "axes": {"zip": {"controller.K1": [5.0, 1e5, 5.0], "controller.tau_ed": [0.1, 0.1, -1.0]}}}
    )
    out = tmp_path / "o"
    assert main([str(path), "--out", str(out), "--serial", "--quiet"]) == 1
    err = capsys.readouterr().err
    assert err.strip() == f"error: 2 of 3 points failed (status and error in {out / 'results.csv'})"
    rows = read_rows(out / "results.csv")
    assert [r["status"] for r in rows] == ["ok", "failed", "invalid"]
    assert rows[0]["error"] == "" and float(rows[0]["M2_amplitude"]) > 0
    assert rows[1]["error"].startswith("component 'plant' failed at t = 0 s: ") and "runaway" in rows[1]["error"]
    assert rows[1]["M2_amplitude"] == ""  # a failed run's metrics are not reported
    assert "tau_ed" in rows[2]["error"] and "\n" not in rows[2]["error"]
    rec = json.loads((out / "points" / f"{rows[1]['point']}.json").read_text())
    assert rec["status"] == "failed" and rec["variants"]["PM"]["status"] == "failed"
    # a failed point is finished: a rerun skips it, unless asked to retry
    assert run_sweep(path, out=out, serial=True, plots=False).ran == 0
    assert run_sweep(path, out=out, serial=True, plots=False, retry_failed=True).ran == 2


def test_events_axis_and_two_segments(write_sweep, tmp_path):
    step = [{"time": 1.0, "set": {"controller.v_ref": 0.5}}]
    path = write_sweep(
        {
            "variants": ["PM"],
            "time": {"stop": 2.0},
            "metrics": ["mean_speed"],
            "axes": {"events": [[], step], "controller.v_ref": [0.3]},
        }
    )
    res = run_sweep(path, out=tmp_path / "o", serial=True, plots=False)
    assert [(r["events"], r["segment"], r["v_ref"]) for r in res.rows] == [([], 1, 0.3), (step, 1, 0.3), (step, 2, 0.5)]
    rows = read_rows(res.results_csv)
    assert rows[0]["events"] == "[]" and json.loads(rows[1]["events"]) == step


@pytest.mark.slow
def test_plots_of_one_and_two_axes(write_sweep, tmp_path):
    path = write_sweep(
        {
            **SMALL,
            "time": {"stop": 1.0},  # the figures' code, not the numbers: the run's own step count will do
            "variants": ["PM", "VMM"],
            "metrics": ["steps"],
            "axes": {"controller.K2": [8.0, 16.0], "controller.H2": [4.0, 9.0]},
        }
    )
    res = run_sweep(path, out=tmp_path / "o", serial=True)
    names = sorted(p.name for p in res.plots)
    assert names == ["steps_map.png", "steps_vs_controller.H2.png", "steps_vs_controller.K2.png"]
    assert all(p.stat().st_size > 10_000 for p in res.plots)


def test_a_variant_added_later_runs_alone(write_sweep, tmp_path):
    out = tmp_path / "o"
    first = run_sweep(write_sweep({**SMALL, "axes": {"controller.K2": [12.0]}}), out=out, serial=True, plots=False)
    (point,) = (out / "points").glob("*.json")
    before = json.loads(point.read_text())["variants"]["PM"]
    both = run_sweep(
        write_sweep({**SMALL, "variants": ["PM", "VMM"], "axes": {"controller.K2": [12.0]}}, "b.json"),
        out=out,
        serial=True,
        plots=False,
    )
    assert both.ran == 1 and [r["variant"] for r in both.rows] == ["PM", "VMM"]
    assert both.rows[0] == first.rows[0]
    after = json.loads(point.read_text())["variants"]
    assert after["PM"]["wall_time_s"] == before["wall_time_s"]  # kept, not run again
    assert after["VMM"]["status"] == "ok" and both.rows[1]["M2_amplitude"] != both.rows[0]["M2_amplitude"]


@pytest.mark.slow
def test_terminated_sweep_keeps_its_points_and_resumes(write_sweep, tmp_path):
    path = write_sweep({**SMALL, "time": {"stop": 6.0}, "axes": {"controller.K2": [8.0, 12.0, 16.0]}})
    out = tmp_path / "o"
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(REPO), os.environ.get("PYTHONPATH", "")]).rstrip(os.pathsep))
    proc = subprocess.Popen(
        [sys.executable, "-m", "cosim.sweep", str(path), "--out", str(out), "--serial", "--no-plots"],
        cwd=tmp_path,
        env=env,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        deadline = time.monotonic() + 120
        while not list((out / "points").glob("*.json")) and time.monotonic() < deadline:
            time.sleep(0.05)
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 143, err
    assert "sweep [" in err and err.strip().endswith("run the same command to resume")
    done = len(list((out / "points").glob("*.json")))
    assert 1 <= done < 3 and len(read_rows(out / "results.csv")) == done
    resumed = run_sweep(path, out=out, serial=True, plots=False)
    assert (resumed.ran, resumed.skipped) == (3 - done, done) and resumed.ok
