"""benchmarks/reactive_verdict_step.py: its runs are the study's points at another step, and the committed CSV's
verdicts are what the rule's judge gives on its numbers."""

from __future__ import annotations

import csv
import importlib.util
import json
import math
from pathlib import Path

import pytest

from cosim.inputs.scenario import scenario_document
from cosim.studies import study
from cosim.studies.study import REACTIVE, judge
from cosim.studies.sweep import check, expand, load_sweep

REPO = Path(__file__).resolve().parents[2]
CSV_PATH = REPO / "results" / "study_reactive_step" / "verdict_step.csv"


def _script():
    spec = importlib.util.spec_from_file_location(
        "reactive_verdict_step", REPO / "benchmarks" / "reactive_verdict_step.py"
    )
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def script():
    return _script()


@pytest.fixture(scope="module")
def runs(script):
    return script.committed_runs(REACTIVE.committed)


def _points(spec_path: Path):
    sweep = load_sweep(spec_path)
    bases, _ = check(sweep)
    return expand(sweep, bases)


def test_the_runs_are_the_verdicts_still_water_comparisons(runs):
    tables = json.loads((REACTIVE.committed / "tables.json").read_text())
    judged = {(k, v) for k in ("shipped", "tuned") for v in study.SPEEDS if "judge" in tables[k][f"steady {v:g}"]}
    assert {(r["kind"], r["v_star"]) for r in runs} == judged
    assert len(runs) == 2 * len(judged)
    for r in runs:
        cell = tables[r["kind"]][f"steady {r['v_star']:g}"][r["variant"]]
        assert r["gains"] == cell["gains"]
        assert r["committed"][r["compared_at"]]["P_plus_star"] == cell["P_plus_star"]


def test_the_verdict_on_the_committed_rows_is_the_studys(script):
    """The script's threshold and verdicts, applied to the committed rows at the study's steps, are tables.json's."""
    runs = script.committed_runs(REACTIVE.committed, rows=True)
    rows_at: dict[float, list[dict]] = {}
    for r in runs:
        for h, row in r["rows"].items():
            rows_at.setdefault(h, []).append(row)
    tables = json.loads((REACTIVE.committed / "tables.json").read_text())
    limits = script.thresholds(rows_at)
    assert limits[1e-3]["threshold_rel"] == tables["steady_threshold_rel"]
    found = script.study_verdicts(runs, rows_at, limits, tables)
    assert len(found) == len(runs) // 2
    for s in found:
        assert s["verdict"] == s["committed_verdict"] and s["criteria_equal"], s


def test_the_built_run_at_the_study_step_is_the_committed_point(script, runs, tmp_path):
    run = next(r for r in runs if r["kind"] == "tuned" and r["variant"] == "VMM")
    built = _points(script.build(run, REACTIVE.committed, 1e-3, tmp_path))
    assert len(built) == 1
    committed = {p.id: p for p in _points(REACTIVE.committed / run["sweep"] / study.SPEC_NAME)}
    record = json.loads((REACTIVE.committed / run["sweep"] / "points" / f"{run['point']}.json").read_text())
    same = [p for p in committed.values() if p.values == record["values"]]
    assert len(same) == 1
    # the same scenario content (so the same id: it hashes the content and the code)
    assert built[0].data == same[0].data
    assert built[0].id == same[0].id


def test_another_step_changes_only_the_step(script, runs, tmp_path):
    run = runs[0]
    (one,) = _points(script.build(run, REACTIVE.committed, 1e-3, tmp_path / "a"))
    (fine,) = _points(script.build(run, REACTIVE.committed, 1.25e-4, tmp_path / "b"))
    assert fine.data["time"]["step"] == 1.25e-4 and one.data["time"]["step"] == 1e-3
    strip = {"description", "$schema"}
    a = {k: v for k, v in one.data.items() if k not in strip} | {"time": dict(one.data["time"], step=None)}
    b = {k: v for k, v in fine.data.items() if k not in strip} | {"time": dict(fine.data["time"], step=None)}
    assert a == b


def test_the_half_step_scenario_is_the_studys(script, tmp_path):
    source = REACTIVE.scenarios["steady"]
    ours = script.scenario_at_step(source, tmp_path / "a", study._base_step(source) / 2)
    (tmp_path / "b").mkdir()
    study._half_step_scenarios(tmp_path / "b", REACTIVE)
    assert ours.read_text() == (tmp_path / "b" / f"{source.stem}_half.json").read_text()
    assert scenario_document(ours)["time"]["step"] == 5e-4


def _read_csv() -> list[dict]:
    with open(CSV_PATH, newline="", encoding="utf-8") as f:
        return list(csv.DictReader(f))


def _flag(text: str) -> bool:
    assert text in ("True", "False")
    return text == "True"


def test_the_committed_verdicts_follow_from_the_committed_numbers():
    rows = _read_csv()
    judged = [r for r in rows if r["verdict"]]
    assert {(r["comparison"], float(r["step_ms"])) for r in judged} >= {("shipped", 0.125), ("tuned", 0.125)}
    for r in judged:
        pm, vmm = float(r["PM_P_plus_star"]), float(r["VMM_P_plus_star"])
        threshold = float(r["threshold_rel"]) * pm
        assert math.isclose(float(r["threshold_W"]), threshold, rel_tol=1e-12)
        got = judge(
            pm - vmm,
            threshold,
            float(r["VMM_eta_plus"]) - float(r["PM_eta_plus"]),
            _flag(r["PM_speed_held"]) and _flag(r["VMM_speed_held"]),
            None,
            _flag(r["PM_course_held"]) and _flag(r["VMM_course_held"]),
        )
        assert got["verdict"] == r["verdict"], r
        for k in ("a", "b", "a_pm", "b_pm"):
            assert str(got[k]) == r[k], (k, r)


def test_the_committed_csv_belongs_to_the_committed_study():
    """At the study's own steps the CSV holds the committed tables' numbers and verdicts (to round-off)."""
    tables = json.loads((REACTIVE.committed / "tables.json").read_text())
    rows = _read_csv()
    for kind, at in (("shipped", 1.0), ("tuned", 0.5)):
        for v in study.SPEEDS:
            (row,) = [
                r for r in rows if r["comparison"] == kind and float(r["v_star"]) == v and float(r["step_ms"]) == at
            ]
            cell = tables[kind][f"steady {v:g}"]
            for variant in ("PM", "VMM"):
                for key, col in (("P_plus_star", "P_plus_star"), ("efficiency_positive", "eta_plus")):
                    assert math.isclose(float(row[f"{variant}_{col}"]), cell[variant][key], rel_tol=1e-9)
            assert row["verdict"] == cell["judge"]["verdict"]
