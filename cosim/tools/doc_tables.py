"""The interface and parameter tables of the components' docs, made from the models themselves.

``python -m cosim.doc_tables [--write]``: print the tables of every component, or (``--write``) replace the
tables in ``docs/<component>.md`` and ``fmus/<component>/README.md`` (interface) in place, and the
replacement-interface tables of ``docs/interop.md`` (FMI types and causalities, plus the values the shipped
scenarios set). The tests check that the docs carry exactly these tables, so a parameter or port changed in
code without its docs fails.
"""

from __future__ import annotations

import dataclasses
import importlib
import re
import sys
from pathlib import Path

from fmus import COMPONENTS, model_reference
from fmus.common.component import bounds_of, choices_of, field_fmi_type

from ..console.cli import Parser, command
from ..inputs.scenario import scenario_document

REPO = Path(__file__).resolve().parents[2]
INTERFACE_HEADER = "| name | causality | unit | description |"
PARAMETER_HEADER = "| name | default | unit | range | description |"
REPLACEMENT_HEADER = "| name | causality | FMI type | unit | start | connected to | the scenarios set |"
#: The shipped scenarios whose settings the replacement tables list.
SCENARIOS = ("steady.json", "karman.json")


def model_class(component: str) -> type:
    """The pure model class of one of our components."""
    module, _, name = model_reference(component).partition(":")
    return getattr(importlib.import_module(module), name)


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
    """Markdown table of the model's parameters with their defaults, units and declared ranges (a switch's
    range: its items with the integers an FMU takes, ``PM = 1, VMM = 2``)."""
    rows = [PARAMETER_HEADER, "|---|---|---|---|---|"]
    for f in dataclasses.fields(model.Parameters):
        unit = f.metadata.get("unit") or "-"
        choices = choices_of(f)
        span = ", ".join(f"{c} = {k}" for k, c in enumerate(choices, start=1)) if choices else bounds_of(f).text()
        rows.append(
            f"| `{f.name}` | {_default(f.default)} | {unit} | {_cell(span)} | "
            f"{_cell(f.metadata.get('description', ''))} |"
        )
    return "\n".join(rows) + "\n"


def scenario_settings(component: str, scenarios: tuple[str, ...] = SCENARIOS) -> dict[str, list[str]]:
    """``variable -> ["steady.json: 0.4; 0.5 at 15 s", ...]``: what each shipped scenario sets on ``component``
    (its start values, each variant's overrides, and events), read from the scenario files."""
    out: dict[str, list[str]] = {}
    for name in scenarios:
        data = scenario_document(REPO / name)  # the merged document: karman.json extends steady.json
        values: dict[str, list[str]] = {}
        comp = data.get("components", {}).get(component, {})
        for var, v in comp.get("start", {}).items():
            values.setdefault(var, []).append(_default(v))
        for variant, sets in (data.get("variants") or {}).items():
            for ref, v in sets.items():
                c, _, var = ref.partition(".")
                if c == component:
                    values.setdefault(var, []).append(f"{_default(v)} ({variant})")
        for ev in data.get("events") or []:
            for ref, v in ev["set"].items():
                c, _, var = ref.partition(".")
                if c == component:
                    values.setdefault(var, []).append(f"{_default(v)} at {ev['time']:g} s")
        for var, vs in values.items():
            out.setdefault(var, []).append(f"{name}: {', '.join(vs)}")
    return out


def scenario_connections(component: str, scenarios: tuple[str, ...] = SCENARIOS) -> dict[str, list[str]]:
    """``variable -> ["plant.theta10", ...]``: the other ends of ``component``'s connections in the scenarios."""
    out: dict[str, list[str]] = {}
    for name in scenarios:
        for src, dst in scenario_document(REPO / name).get("connections", []):
            for mine, other in ((src, dst), (dst, src)):
                c, _, var = mine.partition(".")
                if c == component and other not in out.setdefault(var, []):
                    out[var].append(other)
    return out


def replacement_table(component: str) -> str:
    """Markdown table of what a replacement FMU of ``component`` implements: every input and output, and the
    parameters the shipped scenarios set, with FMI type, unit, causality and start value."""
    model = model_class(component)
    settings = scenario_settings(component)
    links = scenario_connections(component)
    rows = [REPLACEMENT_HEADER, "|---|---|---|---|---|---|---|"]

    def row(name: str, causality: str, ftype: str, unit: str, start: str) -> str:
        return (
            f"| `{name}` | {causality} | {ftype} | {unit or '-'} | {start} | "
            f"{', '.join(f'`{x}`' for x in links.get(name, [])) or '-'} | "
            f"{_cell('; '.join(settings.get(name, []))) or '-'} |"
        )

    rows += [row(p.name, "input", "Real", p.unit, _default(float(p.start))) for p in model.INPUTS]
    rows += [row(p.name, "output", "Real", p.unit, "-") for p in model.OUTPUTS]
    fields = {f.name: f for f in dataclasses.fields(model.Parameters)}
    for name in settings:
        if name in fields:
            f = fields[name]
            rows.append(row(name, "parameter", field_fmi_type(f), f.metadata.get("unit") or "", _default(f.default)))
        elif name not in {p.name for p in model.INPUTS}:
            raise ValueError(f"{component}: the scenarios set {name!r}, which is no input or parameter of the model")
    return "\n".join(rows) + "\n"


def _replace_marked_table(text: str, marker: str, table: str, where: Path) -> str:
    """Replace the table right after the line ``marker`` (an HTML comment naming it)."""
    pattern = re.compile(rf"^{re.escape(marker)}\n\n?(?:\|.*\n)*\n?", re.M)
    if not pattern.search(text):
        raise SystemExit(f"{where}: no line {marker!r} to put the table after")
    return pattern.sub(lambda _: f"{marker}\n\n{table}\n", text, count=1)


def replacement_marker(component: str) -> str:
    return f"<!-- replacement interface: {component} (python -m cosim.doc_tables --write) -->"


def _replace_table(text: str, header: str, table: str, where: Path) -> str:
    pattern = re.compile(rf"^{re.escape(header)}\n(?:\|.*\n)*", re.M)
    if not pattern.search(text):
        raise SystemExit(f"{where}: no table starting with {header!r} to replace")
    return pattern.sub(lambda _: table, text, count=1)


@command
def main(argv: list[str] | None = None) -> int:
    parser = Parser(prog="python -m cosim.doc_tables", description=__doc__.split("\n\n")[0])
    parser.add_argument("--write", action="store_true", help="update the tables in the docs in place")
    args = parser.parse_args(argv)
    for component in COMPONENTS:
        model = model_class(component)
        if not args.write:
            print(
                f"## {component}\n\n{interface_table(model)}\n{parameter_table(model)}\n{replacement_table(component)}"
            )
            continue
        doc = REPO / "docs" / f"{component}.md"
        text = _replace_table(doc.read_text(), INTERFACE_HEADER, interface_table(model), doc)
        doc.write_text(_replace_table(text, PARAMETER_HEADER, parameter_table(model), doc))
        readme = REPO / "fmus" / component / "README.md"
        readme.write_text(_replace_table(readme.read_text(), INTERFACE_HEADER, interface_table(model), readme))
    if args.write:
        interop = REPO / "docs" / "interop.md"
        text = interop.read_text()
        for component in COMPONENTS:
            text = _replace_marked_table(text, replacement_marker(component), replacement_table(component), interop)
        interop.write_text(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
