"""The interface and parameter tables of the components' docs, made from the models themselves.

``python -m fmus.doc_tables [--write]``: print the tables of every component, or (``--write``) replace the
tables in ``docs/<component>.md`` and ``fmus/<component>/README.md`` (interface) in place. The tests check
that the docs carry exactly these tables, so a parameter or port changed in code without its docs fails.
"""
from __future__ import annotations

import argparse
import dataclasses
import importlib
import re
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
MODELS = {"plant": "FishPlantModel", "controller": "FishControllerModel", "flowfield": "FlowFieldModel"}
INTERFACE_HEADER = "| name | causality | unit | description |"
PARAMETER_HEADER = "| name | default | unit | description |"


def model_class(component: str) -> type:
    """The pure model class of one of our components."""
    return getattr(importlib.import_module(f"fmus.{component}.model"), MODELS[component])


def _cell(text: str) -> str:
    return text.replace("|", "\\|")  # a bare | would end the table cell


def _default(value: object) -> str:
    if isinstance(value, bool):
        return f"`{str(value).lower()}`"
    if isinstance(value, str):
        return f"`{value}`" if value else '`""`'
    return f"{value:.6g}"


def interface_table(model: type) -> str:
    """Markdown table of the model's inputs and outputs."""
    rows = [INTERFACE_HEADER, "|---|---|---|---|"]
    for causality, ports in (("input", model.INPUTS), ("output", model.OUTPUTS)):
        rows += [f"| `{p.name}` | {causality} | {p.unit} | {_cell(p.description)} |" for p in ports]
    return "\n".join(rows) + "\n"


def parameter_table(model: type) -> str:
    """Markdown table of the model's parameters with their defaults and units."""
    rows = [PARAMETER_HEADER, "|---|---|---|---|"]
    for f in dataclasses.fields(model.Parameters):
        unit = f.metadata.get("unit") or "-"
        rows.append(f"| `{f.name}` | {_default(f.default)} | {unit} | {_cell(f.metadata.get('description', ''))} |")
    return "\n".join(rows) + "\n"


def _replace_table(text: str, header: str, table: str, where: Path) -> str:
    pattern = re.compile(rf"^{re.escape(header)}\n(?:\|.*\n)*", re.M)
    if not pattern.search(text):
        raise SystemExit(f"{where}: no table starting with {header!r} to replace")
    return pattern.sub(lambda _: table, text, count=1)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m fmus.doc_tables", description=__doc__.split("\n\n")[0])
    parser.add_argument("--write", action="store_true", help="update the tables in the docs in place")
    args = parser.parse_args(argv)
    for component in MODELS:
        model = model_class(component)
        if not args.write:
            print(f"## {component}\n\n{interface_table(model)}\n{parameter_table(model)}")
            continue
        doc = REPO / "docs" / f"{component}.md"
        text = _replace_table(doc.read_text(), INTERFACE_HEADER, interface_table(model), doc)
        doc.write_text(_replace_table(text, PARAMETER_HEADER, parameter_table(model), doc))
        readme = REPO / "fmus" / component / "README.md"
        readme.write_text(_replace_table(readme.read_text(), INTERFACE_HEADER, interface_table(model), readme))
    return 0


if __name__ == "__main__":
    sys.exit(main())
