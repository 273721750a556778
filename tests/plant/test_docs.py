"""docs/plant.md carries the interface and parameter tables of the model as it is."""
from __future__ import annotations

import dataclasses
from pathlib import Path

from fmus.plant.model import FishPlantModel, FishPlantParameters

DOC = (Path(__file__).resolve().parents[2] / "docs" / "plant.md").read_text()
README = (Path(__file__).resolve().parents[2] / "fmus" / "plant" / "README.md").read_text()


def test_every_port_is_in_both_interface_tables():
    for causality, ports in (("input", FishPlantModel.INPUTS), ("output", FishPlantModel.OUTPUTS)):
        for p in ports:
            row = f"| `{p.name}` | {causality} | {p.unit} | {p.description} |"
            assert row in DOC, f"docs/plant.md lacks {row}"
            assert row in README, f"fmus/plant/README.md lacks {row}"


def test_every_parameter_is_in_the_parameter_table_with_its_default_and_unit():
    for f in dataclasses.fields(FishPlantParameters):
        row = f"| `{f.name}` | {f.default:.6g} | {f.metadata['unit']} | {f.metadata['description']} |"
        assert row in DOC, f"docs/plant.md lacks {row}"
