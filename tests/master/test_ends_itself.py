"""A vendor FMU that ends the simulation itself inside a step (tests/fakes/staircase_c, in C).

As the Modelica Reference-FMUs' Stair does at t = 9 s: doStep returns fmi2Discard with fmi2Terminated, and
fmi2LastSuccessfulTime says where it got to. The master records that time's row (the outputs are valid
there), reports the status ``terminated`` and exits 0. The oracle is the staircase itself: level 1 + floor(t),
ending at level 10, t = 9 s; its ``clock`` output is the time the FMU reached, so it shows the communication
points the master passed (t0 + n h, counted, never accumulated).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from cosim.simulation.master import main
from cosim.stepping.recorder import read_csv

pytestmark = pytest.mark.fmu

END = 9.0  # [s] where the staircase reaches level 10 and ends the simulation


@pytest.fixture(scope="module")
def staircase(fmu_dir: Path) -> Path:
    from tests.fakes.staircase_c.build import build

    return build(fmu_dir / "fakes")


def _run(tmp_path: Path, fmu: Path, step: float, stop: float = 14.0, worker: bool = False) -> tuple[int, Path]:
    out = tmp_path / f"out_{step!r}"
    data = {
        "components": {"stair": {"fmu": str(fmu), **({"worker": True} if worker else {})}},
        "connections": [],
        "time": {"stop": stop, "step": step},
        "variants": {"one": {}},
        "recording": {"variables": ["stair.level", "stair.clock"], "output": str(out)},
    }
    path = tmp_path / f"stair_{step!r}.json"
    path.write_text(json.dumps(data))
    return main([str(path), "--no-plots", "--quiet"]), out


@pytest.mark.parametrize(
    "step, steps_done, worker",
    [
        (0.5, 17, False),  # the end is the end of the step from 8.5 s
        (0.4, 22, False),  # the end is inside the step from 8.8 s to 9.2 s
        (0.7, 12, False),  # inside the step from 8.4 s to 9.1 s
        (0.4, 22, True),  # the FMU in a worker process
    ],
)
def test_the_last_row_is_at_the_last_successful_time(tmp_path, staircase, step, steps_done, worker, capsys):
    status, out = _run(tmp_path, staircase, step, worker=worker)
    assert status == 0, capsys.readouterr().err
    summary = json.loads((out / "summary.json").read_text())["variants"]["one"]
    assert summary["status"] == "terminated" and summary["error"] is None
    assert summary["note"] == "component 'stair' ended the simulation at t = 9 s"
    assert summary["steps"] == steps_done and summary["end_time"] == END
    csv = read_csv(out / "one.csv")
    grid = np.arange(steps_done + 1) * step
    np.testing.assert_array_equal(csv["time"], np.r_[grid, END])  # every grid row, then the end's
    np.testing.assert_array_equal(csv["stair.level"], 1.0 + np.floor(csv["time"] + 1e-9))  # the staircase
    assert csv["stair.level"][-1] == 10.0 and csv["stair.clock"][-1] == END
    # before the end, the clock is each step's end as the master passed it: t + h with t = t0 + n h
    np.testing.assert_array_equal(csv["stair.clock"][:-1], np.r_[0.0, [n * step + step for n in range(steps_done)]])


def test_the_master_steps_by_count_not_by_accumulated_time(tmp_path, staircase, capsys):
    """The FMU's clock is each t + h the master passed: t0 + n h, computed from n (0.1 s: a sum of 0.1 drifts)."""
    h = 0.1
    status, out = _run(tmp_path, staircase, h, stop=3.0)
    assert status == 0, capsys.readouterr().err
    csv = read_csv(out / "one.csv")
    counted = np.array([n * h for n in range(31)])
    assert csv["stair.clock"].size == 31 and json.loads((out / "summary.json").read_text())["variants"]["one"][
        "status"
    ] == ("ok")
    np.testing.assert_array_equal(csv["time"], counted)
    # the FMU ends a step at the t + h it was given, with t = t0 + n h: (n - 1) h + h
    np.testing.assert_array_equal(csv["stair.clock"][1:], [(n - 1) * h + h for n in range(1, 31)])
    accumulated = np.cumsum(np.r_[0.0, np.full(30, h)])
    assert not np.array_equal(accumulated, counted), "the check would not see accumulation"
    assert all(math.isclose(a, b, rel_tol=1e-12) for a, b in zip(accumulated, counted, strict=True))
