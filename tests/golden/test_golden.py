"""Golden results: each variant of steady.json and karman.json, rerun for 3 s, stays inside a tolerance tube
around the stored result (tests/golden/README.md). A changed model, a missing signal or file, or a file no
scenario makes fails; ``python -m tests.golden.make_golden`` regenerates them after an intended change."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from cosim.stepping.recorder import Table, read_csv
from tests.golden.make_golden import GOLDEN, SCENARIOS, run, signals, variants_of

#: The tube: |y - y_gold| <= ATOL + RTOL * max|y_gold| at every kept row, per signal. RTOL admits the rounding
#: differences of another libm or numpy build, amplified over 3 s of closed loop; a real change of the model
#: (a parameter changed by 0.1 %) leaves it by orders of magnitude. ATOL covers signals that are zero throughout.
RTOL = 1e-6
ATOL = 1e-12
#: The kept rows' times must agree to this [s]: the runs share the step grid, no time shift is allowed.
TIME_TOL = 1e-9

CASES = [(scenario, variant) for scenario in SCENARIOS for variant in variants_of(scenario)]


def golden_file(scenario: str, variant: str) -> Path:
    return GOLDEN / Path(scenario).stem / f"{variant}.csv"


def outside_tube(result: Table, gold: Table) -> list[str]:
    """What does not match: missing signals (either side), other times, each signal out of the tube."""
    problems = [f"{s}: in the golden file, not in the result" for s in gold if s not in result]
    problems += [f"{s}: not in the golden file" for s in signals() if s not in gold]
    if len(result["time"]) != len(gold["time"]) or not np.allclose(result["time"], gold["time"], rtol=0, atol=TIME_TOL):
        return problems + [
            f"time: {len(result['time'])} rows, the golden file has {len(gold['time'])} (or other times)"
        ]
    for s in gold:
        if s == "time" or s not in result:
            continue
        y, g = np.asarray(result[s]), np.asarray(gold[s])
        bound = ATOL + RTOL * np.max(np.abs(g))
        err = np.abs(y - g)
        if not np.all(err <= bound):  # also fails on NaN
            k = int(np.nanargmax(np.where(np.isnan(err), np.inf, err)))
            problems.append(f"{s}: |y - y_gold| = {err[k]:.3g} at t = {gold['time'][k]:.3f} s > {bound:.3g}")
    return problems


def test_the_golden_files_are_exactly_those_the_scenarios_make():
    expected = {golden_file(s, v) for s, v in CASES}
    found = set(GOLDEN.glob("*/*.csv"))
    assert found == expected, (
        f"missing: {sorted(map(str, expected - found))}, extra: {sorted(map(str, found - expected))}"
    )


def test_the_tube_fails_a_missing_signal_another_grid_and_a_small_change():
    gold = Table({"time": np.arange(5) * 0.01, "plant.speed": np.linspace(0, 0.4, 5)}, {"plant.speed": "m/s"})
    same = Table({k: v.copy() for k, v in gold.items()})
    assert [p for p in outside_tube(same, gold) if "not in the golden file" not in p] == []
    assert "plant.speed: in the golden file, not in the result" in outside_tube(Table({"time": gold["time"]}), gold)
    shifted = Table({**same, "time": gold["time"] + 0.005})
    assert any(p.startswith("time:") for p in outside_tube(shifted, gold))
    nudged = Table({**same, "plant.speed": gold["plant.speed"] * (1 + 2 * RTOL)})
    assert any(p.startswith("plant.speed: |y - y_gold|") for p in outside_tube(nudged, gold))
    nan = Table({**same, "plant.speed": np.where(np.arange(5) == 3, np.nan, gold["plant.speed"])})
    assert any(p.startswith("plant.speed: |y - y_gold|") for p in outside_tube(nan, gold))


@pytest.mark.slow
@pytest.mark.fmu
@pytest.mark.parametrize("scenario, variant", CASES, ids=[f"{Path(s).stem}-{v}" for s, v in CASES])
def test_the_rerun_stays_in_the_tube(scenario, variant, fmu_dir, tmp_path):
    path = golden_file(scenario, variant)
    assert path.is_file(), f"{path} is missing: python -m tests.golden.make_golden"
    result = run(scenario, variant, tmp_path, fmu_dir=fmu_dir)
    problems = outside_tube(result, read_csv(path))
    assert not problems, f"{scenario} {variant} left the tube:\n" + "\n".join(problems[:20])
