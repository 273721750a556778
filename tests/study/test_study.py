"""The study (python -m cosim.study): docs/results.md quotes the committed results, and the command reproduces them.

The committed results under results/study/ are the oracle for both: the doc's tables must be the ones the
analysis makes from them (to the doc's rounding), and a reduced run of the command (one value of every axis)
must give, point for point, the numbers the full run committed.
"""

from __future__ import annotations

import csv
import json
import math
import re
from pathlib import Path

import pytest

from cosim.studies import study

REPO = Path(__file__).resolve().parents[2]
RESULTS = REPO / "results" / "study"
DOC = REPO / "docs" / "results.md"
MARKER = re.compile(r"<!-- table: (.+?) -->")


def parse_tables(text: str) -> dict[str, list[list[str]]]:
    """The markdown tables that follow each ``<!-- table: NAME -->`` marker: rows of cells (header included,
    the separator row left out)."""
    tables: dict[str, list[list[str]]] = {}
    lines = text.splitlines()
    for i, line in enumerate(lines):
        m = MARKER.search(line)
        if not m:
            continue
        rows = []
        for row in lines[i + 1 :]:
            if not row.strip() and not rows:
                continue
            if not row.startswith("|"):
                break
            cells = [c.strip() for c in row.strip().strip("|").split("|")]
            if not all(set(c) <= set("-") for c in cells):
                rows.append(cells)
        tables[m.group(1)] = rows
    return tables


NUMBER = re.compile(r"^[+-]?\d+(\.\d+)?\*?$")


def same_cell(doc: str, made: str) -> bool:
    """Equal text, or numbers equal to the doc's rounding (half a unit of its last digit)."""
    if NUMBER.match(doc) and NUMBER.match(made):
        if doc.endswith("*") != made.endswith("*"):
            return False
        a, b = float(doc.rstrip("*")), float(made.rstrip("*"))
        decimals = len(doc.rstrip("*").partition(".")[2])
        return abs(a - b) <= 0.5 * 10.0**-decimals + 1e-12
    return doc == made


def test_results_doc_quotes_the_committed_results():
    tables = study.analyse(RESULTS)
    made = parse_tables(study.render_markdown(tables))
    doc = parse_tables(DOC.read_text(encoding="utf-8"))
    wanted = {"verdict", "street 0.4", "street 0.5", "equal stiffness", "mean stiffness", "convergence", "budget"}
    wanted |= {"paper vs model", "study peaks"}
    wanted |= {f"shipped {flow} {v}" for flow in ("steady", "karman") for v in (0.4, 0.5)}
    wanted |= {"tuned steady 0.4", "tuned steady 0.5", "tuned karman 0.4"}  # no run holds 0.5 m/s in the street
    wanted |= {f"study {name}" for name in study.PARAMETER_STUDIES}
    assert wanted <= set(doc), f"docs/results.md lacks the tables {sorted(wanted - set(doc))}"
    for name, rows in doc.items():
        assert name in made, f"docs/results.md quotes a table {name!r} the committed results do not give"
        assert len(rows) == len(made[name]), f"table {name!r}: {len(rows)} rows in the doc, {len(made[name])} made"
        for r, (doc_row, made_row) in enumerate(zip(rows, made[name], strict=True)):
            assert len(doc_row) == len(made_row), f"table {name!r}, row {r}: {doc_row} vs {made_row}"
            for c, (a, b) in enumerate(zip(doc_row, made_row, strict=True)):
                assert same_cell(a, b), f"table {name!r}, row {r}, column {c}: the doc says {a!r}, the results {b!r}"


def test_committed_tables_json_is_the_analysis_of_the_committed_results():
    committed = json.loads((RESULTS / "tables.json").read_text())
    again = json.loads(json.dumps(study._clean(study.analyse(RESULTS)), allow_nan=False))
    assert committed == again, "results/study/tables.json is stale: rerun python -m cosim.study --analyse"


def test_P_plus_from_the_window_equals_the_metric():
    """P+ two ways: the metric's positive_joint_power, and the window's positive work over its duration
    periods_used / mean_frequency (the definition of the mean frequency)."""
    n = 0
    for path in sorted(RESULTS.glob("*/results.csv")):
        for row in study.read_results(path):
            if not study._ok(row) or not isinstance(row.get("positive_joint_power"), float):
                continue
            from_window = row["positive_joint_work"] * row["mean_frequency"] / row["periods_used"]
            assert math.isclose(from_window, row["positive_joint_power"], rel_tol=1e-9), (path, row["point"])
            n += 1
    assert n > 100


def _rows(path: Path) -> dict[tuple[str, ...], dict[str, str]]:
    """results.csv by the point's axis values and the variant (a point's id hashes the whole scenario, which
    changes with edits that do not change results, e.g. a "$schema" key)."""
    with open(path, newline="", encoding="utf-8") as f:
        rows = list(csv.DictReader(f))
    out = {}
    for r in rows:
        axes = list(r)[1 : list(r).index("variant")]
        out[tuple(r[k] for k in axes) + (r["variant"],)] = r
    return out


@pytest.mark.slow
def test_reduced_run_reproduces_the_committed_points(tmp_path):
    stale = study.stale_sweeps(RESULTS)
    assert not stale, (
        f"results/study holds points of other code than this checkout's ({sum(a for a, _ in stale.values())} in "
        f"{len(stale)} sweeps): rerun python -m cosim.study --update-committed (about 30 min of CPU)"
    )
    assert study.main(["--reduced", "--serial", "--no-reuse", "--out", str(tmp_path)]) == 0
    assert "<!-- table: verdict -->" in (tmp_path / "tables.md").read_text()
    compared = 0
    for name in study.STAGE1:
        new, old = _rows(tmp_path / name / "results.csv"), _rows(RESULTS / name / "results.csv")
        assert new, f"{name}: the reduced run gave no rows"
        for key, row in new.items():
            assert key in old, f"{name}: point {key} of the reduced run is not in the committed results"
            for col, value in row.items():
                if col == "point":
                    continue
                ref = old[key][col]
                try:
                    a, b = float(value), float(ref)
                except ValueError:
                    assert value == ref, (name, key, col)
                    continue
                assert math.isclose(a, b, rel_tol=1e-9, abs_tol=1e-12), f"{name} {key} {col}: {a} vs committed {b}"
            compared += 1
    assert compared >= 10


def test_every_compared_run_is_checked_at_half_its_step_and_converged():
    """The rule's convergence bar: each run the verdict compares in still water and at the shipped street point
    has a rerun at half its step, and every reported number changes by less than 1 % between them."""
    tables = study.analyse(RESULTS)
    checked = {
        (c["variant"], c["flow"], c["v_star"], json.dumps(c["gains"], sort_keys=True), c["step"]): c
        for c in tables["convergence"]
    }
    n = 0
    for kind in ("shipped", "tuned"):
        for key, cell in tables[kind].items():
            if not cell.get("judge"):
                continue
            flow, v = key.split()
            for variant in ("PM", "VMM"):
                run = cell[variant]
                c = checked.get((variant, flow, float(v), json.dumps(run["gains"], sort_keys=True), run["step"]))
                assert c is not None, f"{kind} {key} {variant}: no half-step rerun at {run['step']} s"
                assert math.isclose(c["half_step"], run["step"] / 2), (kind, key, variant, c["half_step"])
                assert c["largest"] < study.CONVERGENCE_BAR, f"{kind} {key} {variant}: {c['change']}"
                n += 1
    assert n == 14
