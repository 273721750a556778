"""The command line and the output folder, with in-process fakes (fast) and the shipped scenarios' shape."""
from __future__ import annotations

import io
import json
import math
from pathlib import Path

import numpy as np
import pytest

from cosim.master import Progress, main, run_scenario, segments_of
from cosim.recorder import read_csv
from cosim.scenario import load_scenario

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
    assert sorted(p.name for p in out.iterdir()) == ["high.csv", "high.log", "low.csv", "low.log", "summary.json"]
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
    assert summary["segments"] == [{"start": 0.0, "stop": 0.02, "v_ref": 0.0}, {"start": 0.02, "stop": 0.05, "v_ref": 0.5}]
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
    import cosim.algorithm as algorithm

    calls = {"n": 0}
    real = algorithm.np.take

    def interrupting_take(*args, **kw):  # Ctrl-C arrives in the middle of the loop
        calls["n"] += 1
        if calls["n"] == 3000:
            raise KeyboardInterrupt
        return real(*args, **kw)

    data = dict(SCENARIO, time={"stop": 5.0, "step": 0.001}, variants={"low": {"g.k": 1.0}})
    path = write(tmp_path, data)
    monkeypatch.setattr(algorithm.np, "take", interrupting_take)
    assert main([str(path), "--out", str(tmp_path / "o"), "--quiet", "--no-plots"]) == 130
    monkeypatch.undo()
    tab = read_csv(tmp_path / "o" / "low.csv")
    assert 500 < tab["time"].size < 5001
    np.testing.assert_array_equal(tab["time"], np.arange(tab["time"].size) * 0.001)
    assert json.loads((tmp_path / "o" / "summary.json").read_text())["variants"]["low"]["status"] == "interrupted"


@pytest.mark.parametrize("name", ["steady", "karman"])
def test_shipped_scenarios_have_the_same_shape(name):
    scn = load_scenario(REPO / f"{name}.json")
    assert list(scn.components) == ["plant", "controller", "flowfield"]
    assert (scn.start_time, scn.stop_time, scn.step, scn.n_steps) == (0.0, 30.0, 0.001, 30000)
    assert {"PM", "VMM"} <= set(scn.variants)
    assert [(e.time, e.sets) for e in scn.events] == [(15.0, (("controller", "v_ref", 0.5),))]
    assert scn.output == Path("results") / name
    kinds = {"steady": "uniform", "karman": "karman"}
    assert scn.components["flowfield"].start["kind"] == kinds[name]
    assert len(scn.connections) == 5 + 2 + 6 + 6


def test_segments_follow_the_set_point_events(tmp_path):
    scn = load_scenario(REPO / "steady.json")

    class V:
        start = 0.0

    class I:  # noqa: E742 - a minimal interface: only the set point's start value is read
        variables = {"v_ref": V}

    segs = segments_of(scn, {"controller": I})
    assert segs == [{"start": 0.0, "stop": 15.0, "v_ref": 0.4}, {"start": 15.0, "stop": 30.0, "v_ref": 0.5}]
    assert all(math.isfinite(s["v_ref"]) for s in segs)
