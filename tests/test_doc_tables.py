"""Each component's docs carry its interface and parameter tables exactly as the model defines them."""

from __future__ import annotations

from pathlib import Path

import pytest

from cosim.tools.doc_tables import interface_table, model_class, parameter_table, replacement_marker, replacement_table
from fmus import COMPONENTS

REPO = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("component", list(COMPONENTS))
def test_docs_carry_the_models_tables(component):
    model = model_class(component)
    doc = (REPO / "docs" / f"{component}.md").read_text()
    readme = (REPO / "fmus" / component / "README.md").read_text()
    hint = "regenerate with: python -m cosim.doc_tables --write"
    assert interface_table(model) in doc, f"docs/{component}.md: interface table out of date; {hint}"
    assert parameter_table(model) in doc, f"docs/{component}.md: parameter table out of date; {hint}"
    assert interface_table(model) in readme, f"fmus/{component}/README.md: interface table out of date; {hint}"


def test_a_pipe_in_a_description_does_not_break_the_table():
    from fmus.plant.model import FishPlantModel

    rows = parameter_table(FishPlantModel).splitlines()
    assert all(row.replace("\\|", "").count("|") == 6 for row in rows)


@pytest.mark.parametrize("component", list(COMPONENTS))
def test_interop_doc_carries_the_replacement_interface(component):
    doc = (REPO / "docs" / "interop.md").read_text()
    table = replacement_table(component)
    assert f"{replacement_marker(component)}\n\n{table}" in doc, (
        "docs/interop.md: replacement interface table out of date; regenerate with: python -m cosim.doc_tables --write"
    )


def test_replacement_table_lists_what_the_scenarios_set():
    # independent of the generator's parsing: the values as written in the scenario files
    rows = {r.split("|")[1].strip(" `"): r for r in replacement_table("controller").splitlines()[2:]}
    assert "steady.json: 0.4, 0.5 at 15 s" in rows["v_ref"] and "`plant.speed`" in rows["speed"]
    assert "| parameter | Integer |" in rows["mode"] and "`PM` (PM)" in rows["mode"]
    flow = {r.split("|")[1].strip(" `"): r for r in replacement_table("flowfield").splitlines()[2:]}
    assert "karman.json: -0.15" in flow["y_centre"] and "| m |" in flow["y_centre"]
    assert all(r.split("|")[2].strip() in ("input", "output", "parameter") for r in rows.values())
