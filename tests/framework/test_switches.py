"""Switches: a parameter that selects a mode, kind or option is declared once with ``choices`` and is an FMI
Integer valued by its items, so that a host that applies only numeric start values selects the variant."""

from __future__ import annotations

import dataclasses
import re
import zipfile
from dataclasses import dataclass
from pathlib import Path

import pytest
from fmpy import read_model_description

from cosim.inputs.scenario import our_model_class
from fmus import COMPONENTS
from fmus.build import switch_items
from fmus.common.adapter import ModelAdapter
from fmus.common.component import check_declared_ranges, choice_name, choice_value, choices_of, parameter

#: The String parameters that are free text, not switches: file paths (docs/fmi.md, "Switches").
FREE_TEXT = {"controller": {"table_file"}, "flowfield": {"data_file"}, "plant": set()}
#: Every switch of ours, with its items in FMI value order.
SWITCHES = {
    "controller": {
        "mode": ("PM", "VMM"),
        "filter_placement": ("reference", "torque", "none"),
        "gait_update": ("beat", "step"),
        "table": ("robot", "best_shape", "bio", "file", "robot_reactive"),
        "spindle": ("fuzzy", "hasan"),
        "spindle_normalisation": ("followed", "given"),
    },
    "flowfield": {"kind": ("uniform", "karman", "recorded")},
    "plant": {
        "actuation": ("muscle", "torque"),
        "hydrodynamics": ("drag", "reactive"),
        "head_motion": ("rail", "free"),
    },
}


@pytest.mark.parametrize("component", list(COMPONENTS))
def test_every_string_parameter_is_a_switch_or_a_file_path(component):
    """A new String switch declared without choices (a host dropping Strings would run the default) fails here:
    add ``choices=(...)`` to its ``parameter(...)``."""
    fields = dataclasses.fields(our_model_class(component).Parameters)
    strings = {f.name for f in fields if isinstance(f.default, str) and not choices_of(f)}
    assert strings == FREE_TEXT[component], f"declare {sorted(strings - FREE_TEXT[component])} with choices=(...)"
    switches = {f.name: choices_of(f) for f in fields if choices_of(f)}
    assert {n: c for n, c in switches.items() if n in SWITCHES[component]} == SWITCHES[component]


@pytest.mark.fmu
@pytest.mark.parametrize("component", list(COMPONENTS))
def test_the_built_fmu_declares_each_switch_as_an_integer_with_its_items(component, build_fmu):
    path = build_fmu(component)
    md = {v.name: v for v in read_model_description(str(path)).modelVariables}
    with zipfile.ZipFile(path) as z:
        items = switch_items(z.read("modelDescription.xml"))
    cls = our_model_class(component).Parameters
    declared = {f.name: f for f in dataclasses.fields(cls) if choices_of(f)}
    assert set(items) == set(declared)
    for name, f in declared.items():
        names = choices_of(f)
        assert items[name] == tuple((n, k) for k, n in enumerate(names, start=1))
        v = md[name]
        assert (v.type, v.causality, v.variability) == ("Integer", "parameter", "fixed")
        assert (int(v.min), int(v.max), int(v.start)) == (1, len(names), names.index(f.default) + 1)
        assert v.description.endswith("[" + ", ".join(f"{k} = {n}" for k, n in enumerate(names, start=1)) + "]")


@dataclass(frozen=True)
class _Lamp:
    colour: str = parameter("red", "", "Lamp colour.", choices=("red", "green"))
    label: str = parameter("", "", "Free text.")

    def __post_init__(self) -> None:
        check_declared_ranges(self)


def test_a_switch_is_one_line_and_checked_by_name():
    f = dataclasses.fields(_Lamp)[0]
    assert (choice_value(f, "green"), choice_name(f, 2), choice_name(f, 3), choice_name(f, "red")) == (
        2,
        "green",
        3,
        "red",
    )
    assert _Lamp(colour="green").colour == "green"
    with pytest.raises(ValueError, match=r"^colour: expected one of red, green, got 'blue'$"):
        _Lamp(colour="blue")
    with pytest.raises(ValueError, match=r"^colour: expected one of 1 \(red\), 2 \(green\), got 3$"):
        _Lamp(colour=3)
    with pytest.raises(ValueError, match="including the default 'amber'"):
        parameter("amber", "", "Bad.", choices=("red", "green"))
    with pytest.raises(TypeError, match="choices: expected a tuple of names and a String default"):
        parameter(1, "1", "Bad.", choices=("red", "green"))
    with pytest.raises(TypeError, match="choices: expected a tuple of names"):
        parameter("red", "", "Bad.", choices="red")


def test_the_adapter_takes_a_switch_by_name_or_by_its_integer():
    cls = our_model_class("controller")
    a = ModelAdapter(cls)
    assert a.switch_value("mode") == 2 and a.params["mode"] == "VMM"
    a.set_parameter("mode", 1)  # as FMI sets it
    assert a.params["mode"] == "PM" and a.switch_value("mode") == 1
    a.set_parameter("mode", "VMM")  # as the in-process slave gets it from a scenario
    assert a.params["mode"] == "VMM"
    failures = []
    b = ModelAdapter(cls, failures.append)
    b.set_parameter("mode", 7)
    assert b.switch_value("mode") == 0 and b.ensure_model() is None
    assert failures == ["invalid parameters: mode: expected one of 1 (PM), 2 (VMM), got 7"]
    assert a.configuration().startswith("configuration: mode = VMM, filter_placement = reference, gait_update = beat")


def test_docs_fmi_lists_every_switch_with_its_items():
    """docs/fmi.md's table of switches names every switch of every model, with its items and default."""
    text = (Path(__file__).resolve().parents[2] / "docs" / "fmi.md").read_text()
    rows = set(re.findall(r"^  \| (\w+) \| `(\w+)` \| ([^|]+) \| (\w+) \|$", text, re.M))
    want = set()
    for component, fmu in COMPONENTS.items():
        for f in dataclasses.fields(our_model_class(component).Parameters):
            if choices_of(f):
                items = ", ".join(f"{k} = {n}" for k, n in enumerate(choices_of(f), start=1))
                want.add((fmu, f.name, items, f.default))
    assert {(a, b, c.strip(), d) for a, b, c, d in rows} == want
