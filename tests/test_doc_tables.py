"""Each component's docs carry its interface and parameter tables exactly as the model defines them."""
from __future__ import annotations

from pathlib import Path

import pytest

from fmus.doc_tables import MODELS, interface_table, model_class, parameter_table

REPO = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("component", list(MODELS))
def test_docs_carry_the_models_tables(component):
    model = model_class(component)
    doc = (REPO / "docs" / f"{component}.md").read_text()
    readme = (REPO / "fmus" / component / "README.md").read_text()
    hint = "regenerate with: python -m fmus.doc_tables --write"
    assert interface_table(model) in doc, f"docs/{component}.md: interface table out of date; {hint}"
    assert parameter_table(model) in doc, f"docs/{component}.md: parameter table out of date; {hint}"
    assert interface_table(model) in readme, f"fmus/{component}/README.md: interface table out of date; {hint}"


def test_a_pipe_in_a_description_does_not_break_the_table():
    from fmus.plant.model import FishPlantModel

    rows = parameter_table(FishPlantModel).splitlines()
    assert all(row.replace("\\|", "").count("|") == 5 for row in rows)
