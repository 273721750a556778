"""The command line and the output folder, with in-process fakes (fast) and the shipped scenarios' shape."""

from __future__ import annotations

import io
import json
import math
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from cosim.analysis.report import Progress
from cosim.inputs.scenario import load_scenario
from cosim.simulation.master import main
from cosim.simulation.system import segments_of
from cosim.stepping.recorder import read_csv

REPO = Path(__file__).resolve().parents[2]
CLOCK = "tests.fakes.clock.model:ClockModel"
GAIN = "tests.fakes.gain.model:GainModel"

SCENARIO = {
    "description": "two variants of a gain fed by a clock",
    "components": {"c": {"model": CLOCK}, "g": {"model": GAIN}},
    "connections": [["c.ramp", "g.u"]],
    "time": {"stop": 0.05, "step": 0.001},
    "algorithm": {"kind": "gauss-seidel"},
    "events": [{"time": 0.02, "set": {"c.u": 0.5}}],
    "variants": {"low": {"g.k": 1.0}, "high": {"g.k": 3.0}},
    "recording": {"variables": ["g.y", "c.u"]},
    "metrics": {"set_point": "c.u"},
}


def write(tmp_path: Path, data: dict, name: str = "demo") -> Path:
    path = tmp_path / f"{name}.json"
    path.write_text(json.dumps(data))
    return path


def test_cli_runs_every_variant_and_writes_the_output_folder(tmp_path, capsys, monkeypatch):
    path = write(tmp_path, SCENARIO)
    monkeypatch.chdir(tmp_path)  # the default output folder is relative to the current directory
    assert main([str(path), "--no-plots"]) == 0
    out = tmp_path / "results" / "demo"
    assert sorted(p.name for p in out.iterdir()) == [
        "high.csv",
        "low.csv",
        "summary.json",
    ]  # no FMU message: no log file
    captured = capsys.readouterr()
    assert "\r" not in captured.err, "no progress bar when stderr is not a terminal"
    table = captured.out
    assert "low" in table and "high" in table and "us per macro step" in table
    assert "segment 1: 0-0.02 s" in table and "segment 2: 0.02-0.05 s" in table
    low = read_csv(out / "low.csv")
    units = low.units
    high = read_csv(out / "high.csv")
    assert list(low) == ["time", "g.y", "c.u"] and units == {"time": "s", "g.y": "m", "c.u": "m"}
    np.testing.assert_array_equal(high["g.y"], 3 * low["g.y"])
    summary = json.loads((out / "summary.json").read_text())
    assert list(summary["variants"]) == ["low", "high"]
    assert summary["segments"] == [
        {"start": 0.0, "stop": 0.02, "v_ref": 0.0},
        {"start": 0.02, "stop": 0.05, "v_ref": 0.5},
    ]
    for v in ("low", "high"):
        entry = summary["variants"][v]
        assert entry["status"] == "ok" and entry["steps"] == 50 and entry["csv"] == f"{v}.csv"
        assert entry["metrics"] is not None and len(entry["metrics"]["segments"]) == 2


def test_cli_variant_stop_out_and_quiet(tmp_path, capsys):
    path = write(tmp_path, SCENARIO)
    out = tmp_path / "o"
    assert main([str(path), "--variant", "high", "--stop", "0.01", "--out", str(out), "--quiet", "--no-plots"]) == 0
    assert capsys.readouterr().out == ""
    tab = read_csv(out / "high.csv")
    assert tab["time"][-1] == 0.01 and tab["time"].size == 11
    assert not (out / "low.csv").exists()


def test_progress_bar_draws_on_a_stream():
    s = io.StringIO()
    bar = Progress("PM", s)
    bar(50, 100)
    bar(100, 100)
    bar.done()
    text = s.getvalue()
    assert text.count("\r") == 2 and " 50.0 %" in text and "100.0 %" in text and text.endswith("\n")


def test_interrupted_run_keeps_its_rows(tmp_path, monkeypatch):
    import cosim.stepping.algorithm as algorithm

    calls = {"n": 0}

    class InterruptingMath:  # the stepping loop's finite check, once per macro step
        def __getattr__(self, name):
            return getattr(math, name)

        @staticmethod
        def isfinite(x):  # Ctrl-C arrives in the middle of the loop
            calls["n"] += 1
            if calls["n"] == 3000:
                raise KeyboardInterrupt
            return math.isfinite(x)

    data = dict(SCENARIO, time={"stop": 5.0, "step": 0.001}, variants={"low": {"g.k": 1.0}})
    path = write(tmp_path, data)
    monkeypatch.setattr(algorithm, "math", InterruptingMath())
    assert main([str(path), "--out", str(tmp_path / "o"), "--quiet", "--no-plots"]) == 130
    monkeypatch.undo()
    tab = read_csv(tmp_path / "o" / "low.csv")
    assert 500 < tab["time"].size < 5001
    np.testing.assert_array_equal(tab["time"], np.arange(tab["time"].size) * 0.001)
    assert json.loads((tmp_path / "o" / "summary.json").read_text())["variants"]["low"]["status"] == "interrupted"


def _run_until_rows_then_signal(tmp_path: Path, data: dict, signum: int, min_rows: int = 1500):
    """Run the CLI on ``data`` in a subprocess, send ``signum`` once the CSV has ``min_rows`` rows; (rc, stderr)."""
    path = write(tmp_path, data)
    out = tmp_path / "o"
    proc = subprocess.Popen(
        [sys.executable, "-m", "cosim.master", str(path), "--out", str(out), "--quiet", "--no-plots"],
        cwd=REPO,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    csv = out / "long.csv"
    deadline = time.monotonic() + 120
    try:
        while not (csv.is_file() and csv.read_bytes().count(b"\n") > min_rows):
            assert proc.poll() is None, f"the run ended early: {proc.communicate()}"
            assert time.monotonic() < deadline, "no rows written within 120 s"
            time.sleep(0.05)
        proc.send_signal(signum)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    return proc.returncode, err, out


@pytest.mark.parametrize("where", ["in-process", pytest.param("fmu", marks=pytest.mark.fmu)])
def test_sigterm_keeps_the_rows_and_the_summary(where, tmp_path, request):
    # long enough never to finish (1e6 steps); the gain as an FMU puts most of the step inside pythonfmu,
    # where a KeyboardInterrupt raised at once would be reported by pythonfmu as a fatal doStep error
    gain = {"model": GAIN} if where == "in-process" else {"fmu": str(request.getfixturevalue("gain_fmu"))}
    data = dict(
        SCENARIO,
        components={"c": {"model": CLOCK}, "g": gain},
        time={"stop": 1000.0, "step": 0.001},
        events=[],
        variants={"long": {"g.k": 3.0}},
        recording={"variables": ["c.ramp", "g.y"]},
    )
    rc, err, out = _run_until_rows_then_signal(tmp_path, data, signal.SIGTERM)
    assert rc == 143, err
    assert err.strip().splitlines() == ["error: terminated (SIGTERM); the rows computed so far are in the CSV files"], (
        err
    )
    text = (out / "long.csv").read_text()
    assert text.endswith("\n"), "the run stops between macro steps: no half-written row"
    tab = read_csv(out / "long.csv")
    n = tab["time"].size
    assert 1500 < n < 1_000_001
    np.testing.assert_array_equal(tab["time"], np.arange(n) * 0.001)
    np.testing.assert_array_equal(tab["c.ramp"], np.arange(n, dtype=float))
    np.testing.assert_array_equal(tab["g.y"], 3.0 * tab["c.ramp"])
    entry = json.loads((out / "summary.json").read_text())["variants"]["long"]
    assert entry["status"] == "interrupted" and entry["steps"] == n - 1, (entry, n)


def test_main_restores_the_signal_handlers(tmp_path):
    path = write(tmp_path, SCENARIO)
    before = signal.getsignal(signal.SIGTERM), signal.getsignal(signal.SIGINT)
    assert main([str(path), "--check", "--quiet"]) == 0
    assert main([str(path), "--out", str(tmp_path / "o"), "--quiet", "--no-plots"]) == 0
    assert (signal.getsignal(signal.SIGTERM), signal.getsignal(signal.SIGINT)) == before


@pytest.mark.parametrize("name", ["steady", "karman"])
def test_shipped_scenarios_have_the_same_shape(name):
    scn = load_scenario(REPO / f"{name}.json")
    assert list(scn.components) == ["plant", "controller", "flowfield"]
    steps = {"steady": 0.005, "karman": 0.001}  # the largest within 1 % of a 0.1 ms reference (docs/master.md)
    assert (scn.start_time, scn.stop_time, scn.step_size, scn.n_steps) == (
        0.0,
        30.0,
        steps[name],
        round(30.0 / steps[name]),
    )
    assert {"PM", "VMM"} <= set(scn.variants)
    assert [(e.time, e.sets) for e in scn.events] == [(15.0, (("controller", "v_ref", 0.5),))]
    assert scn.output == Path("results") / name
    kinds = {"steady": "uniform", "karman": "karman"}
    assert scn.components["flowfield"].start["kind"] == kinds[name]
    # measured, the free head's heading and lateral position (course keeping), muscle command (6 per joint),
    # positions, flow, the water's accelerations (the reactive plant's added mass)
    assert len(scn.connections) == 5 + 2 + 12 + 6 + 6 + 6


def test_segments_follow_the_set_point_events(tmp_path):
    scn = load_scenario(REPO / "steady.json")

    class V:
        start = 0.0

    class I:  # noqa: E742 - a minimal interface: only the set point's start value is read
        variables = {"v_ref": V}

    segs = segments_of(scn, {"controller": I})
    assert segs == [{"start": 0.0, "stop": 15.0, "v_ref": 0.4}, {"start": 15.0, "stop": 30.0, "v_ref": 0.5}]
    assert all(math.isfinite(s["v_ref"]) for s in segs)
