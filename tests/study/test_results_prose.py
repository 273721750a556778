"""docs/results.md's sentences about the data (and docs/metrics.md's energy residual) follow from the committed
tables: the page is what the generators make of results/study/tables.json, every claim they make holds there,
and a changed number breaks the check with a message that quotes the sentence that no longer holds."""

from __future__ import annotations

import copy
import shutil
from pathlib import Path

import pytest

from cosim.studies import claims, study, study_prose

REPO = Path(__file__).resolve().parents[2]
DOCS = [REPO / "docs" / "results.md", REPO / "docs" / "metrics.md", REPO / "docs" / "results_reactive.md"]


@pytest.fixture(scope="module")
def models() -> dict[str, dict]:
    return study_prose.load_models()


@pytest.fixture(scope="module")
def made(models) -> list[claims.Claim]:
    return study_prose.all_claims(models["paper"], {k: v for k, v in models.items() if k != "paper"})


@pytest.mark.parametrize("doc", DOCS, ids=lambda p: p.name)
def test_the_committed_page_is_regenerated_from_the_committed_tables(doc, models, tmp_path):
    others = {k: v for k, v in models.items() if k != "paper"}
    copy_ = tmp_path / doc.name
    shutil.copy(doc, copy_)
    names = study.update_doc(copy_, study.render_markdown(models["paper"], others))
    assert names, f"{doc.name}: no generated block"
    assert copy_.read_text(encoding="utf-8") == doc.read_text(encoding="utf-8"), (
        f"{doc.name} is not what the committed tables give: python -m cosim.study --analyse --update-committed "
        "--write-doc docs/results.md --write-doc docs/metrics.md --write-doc docs/results_reactive.md"
    )


def test_every_claim_of_the_page_holds_on_the_committed_tables(models, made):
    assert len(made) > 300
    assert {c.kind for c in made} >= {"quote", "argmax", "trend", "sign", "exceeds", "within", "tally", "agrees"}
    assert claims.check(made, models) == []
    pages = " ".join(" ".join(doc.read_text(encoding="utf-8").split()) for doc in DOCS)
    missing = {c.sentence for c in made if " ".join(c.sentence.split()) not in pages}
    assert not missing, f"claims whose sentence is on no page: {sorted(missing)[:3]}"


def _swap(tables: dict, name: str, curve: str, i: int, j: int) -> None:
    eta = tables["parameter_studies"][name]["curves"][curve]["efficiency_positive"]
    eta[i], eta[j] = eta[j], eta[i]


def test_swapping_two_values_of_a_parameter_study_breaks_the_sentence_about_its_peak(models, made):
    changed = copy.deepcopy(models)
    _swap(changed["paper"], "H2", "steady 0.4 VMM", 5, 6)  # eta+ at H2 = 15 and 18 in still water, 0.4 m/s
    failures = claims.check(made, changed)
    print("\n".join(failures))
    assert failures
    assert any("steady 0.4 VMM" in f and "argmax: at H2 = 18, the tables' is at 15" in f for f in failures)
    assert all("at H2 = " in f for f in failures), "only the sentences about the H2 study rest on these values"


def test_a_phase_spread_above_the_difference_breaks_the_street_sentences(models, made):
    changed = copy.deepcopy(models)
    cell = next(c for c in changed["paper"]["street"]["0.5"] if abs(c["y_centre"] + 0.18) < 1e-9)
    cell["spread"] = 4.0  # the case: 3.57 W against a spread of 1.67 W at -0.18 m, 0.5 m/s
    failures = claims.check(made, changed)
    assert any("PM - VMM exceeds the larger phase spread" in f and "exceeds" in f for f in failures), failures


def test_the_energy_residual_sentence_follows_the_segments(models, made):
    changed = copy.deepcopy(models)
    changed["paper"]["energy_residual"]["karman clamping"]["largest"] = 2e-4
    failures = claims.check(made, changed)
    assert len(failures) == 1 and "extreme: max" in failures[0] and "the tables give 2.0e-04" in failures[0]


def test_the_energy_residual_is_what_the_segments_hold(models):
    """An oracle apart from the analysis: the residuals of every results.csv segment, read directly."""
    res = [
        (row["variant"], study._gains(row), abs(row["power_budget"]["residual"]))
        for path in sorted((REPO / "results" / "study").glob("*/results.csv"))
        for row in study.read_results(path)
        if isinstance(row.get("power_budget"), dict)
    ]
    clamps = [r for v, g, r in res if v == "VMM" and (g["H1"] >= g["K1"] or g["H2"] >= g["K2"])]
    cells = models["paper"]["energy_residual"]
    assert sum(c["segments"] for c in cells.values()) == len(res)
    assert max(c["largest"] for k, c in cells.items() if k.endswith("clamping")) == max(clamps)
    assert max(c["largest"] for k, c in cells.items() if k.endswith("unclamped")) < 1e-5 < max(clamps)


def test_a_second_model_plugs_into_the_side_by_side_table_and_the_verdicts(models):
    """The reactive plant's tables (results/study_reactive/tables.json, the same shape) add columns and a verdict;
    their claims are checked against their own tables. Stand-in: the paper model's tables, one number changed."""
    reactive = copy.deepcopy(models["paper"])
    reactive["shipped"]["steady 0.5"]["VMM"]["efficiency_printed_pct"] = 30.0  # within 1.5 of the paper's 32
    reactive["shipped"]["steady 0.4"]["judge"]["verdict"] = "VMM better"
    blocks = study_prose.prose(models["paper"], {"reactive": reactive})
    table = blocks["side by side"].text.splitlines()
    assert table[0].count("|") == 10 and "the reactive plant" in table[0]
    row = next(r for r in table if r.startswith("| efficiency, VMM [%] | steady 0.5 |"))
    assert " | 4.062 | no | " in row and " | 30.000 | yes | " in row
    assert "- The reactive plant: VMM better in 1," in blocks["verdicts per model"].text
    both = {"paper": models["paper"], "reactive": reactive}
    made = [c for p in blocks.values() for c in p.claims]
    assert claims.check(made, both) == []
    reactive["shipped"]["steady 0.5"]["VMM"]["efficiency_printed_pct"] = 3.0
    failures = claims.check(made, both)
    assert len(failures) == 2 and all("| efficiency, VMM [%] | steady 0.5 |" in f for f in failures), failures
