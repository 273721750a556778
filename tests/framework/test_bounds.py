"""Declared parameter bounds: one declaration gives the check, the FMI min / max and the docs' range column."""

from __future__ import annotations

import dataclasses
import math
import re
import zipfile
from dataclasses import dataclass
from xml.etree import ElementTree as ET

import pytest
from fmpy import read_model_description

from cosim.tools.doc_tables import parameter_table
from fmus.common.component import Bounds, bounds_of, check_declared_ranges, choices_of, fmi_type, parameter
from fmus.controller.model import FishControllerModel, FishControllerParameters
from fmus.flowfield.model import FlowFieldModel, FlowFieldParameters
from fmus.plant.model import FishPlantModel, FishPlantParameters

PARAMETER_CLASSES = {
    "plant": FishPlantParameters,
    "controller": FishControllerParameters,
    "flowfield": FlowFieldParameters,
}


def _declared(params_cls):
    return [(f, bounds_of(f)) for f in dataclasses.fields(params_cls) if bounds_of(f) != Bounds()]


@dataclass(frozen=True)
class _Example:
    tau: float = parameter(0.1, "s", "A time constant.", min=0.0, min_exclusive=True)
    gain: float = parameter(0.5, "1", "A gain.", min=0.0, max=1.0)
    count: int = parameter(3, "", "A count.", min=1, max=9, max_exclusive=True)
    free: float = parameter(-2.0, "m", "Unbounded.")

    def __post_init__(self) -> None:
        check_declared_ranges(self)


@pytest.mark.parametrize(
    "values, message",
    [
        ({"tau": 0.0}, "tau: expected > 0 s, got 0.0"),
        ({"tau": -1e-300}, "tau: expected > 0 s, got -1e-300"),
        ({"gain": 1.0 + 2**-52}, "gain: expected <= 1, got 1.0000000000000002"),
        ({"gain": -0.25}, "gain: expected >= 0, got -0.25"),
        ({"count": 9}, "count: expected < 9, got 9"),
        ({"count": 0}, "count: expected >= 1, got 0"),
        ({"gain": math.nan}, "gain: expected a finite number, got nan"),
        ({"free": math.inf}, "free: expected a finite number, got inf"),
    ],
)
def test_a_value_outside_its_declared_interval_is_one_line_naming_the_parameter_bound_and_value(values, message):
    with pytest.raises(ValueError, match="^" + re.escape(message) + "$"):
        _Example(**values)


def test_inclusive_bounds_admit_the_bound_itself():
    assert _Example(gain=0.0).gain == 0.0 and _Example(gain=1.0).gain == 1.0
    assert _Example(count=1).count == 1 and _Example(count=8).count == 8
    assert _Example(tau=5e-324).tau == 5e-324  # exclusive: anything above the bound
    assert _Example(free=-1e300).free == -1e300


@pytest.mark.parametrize(
    "args, kwargs, error, text",
    [
        ((0.0, "s", "d"), {"min": 0.0, "min_exclusive": True}, ValueError, "default 0.0: expected > 0"),
        ((2.0, "1", "d"), {"max": 1.0}, ValueError, "default 2.0: expected <= 1"),
        (("x", "", "d"), {"min": 0.0}, TypeError, "bounds on a String parameter"),
        ((True, "", "d"), {"max": 1}, TypeError, "bounds on a Boolean parameter"),
        ((1.0, "s", "d"), {"min_exclusive": True}, TypeError, "an exclusive bound needs its value"),
        (([1.0], "s", "d"), {}, TypeError, "no FMI type for a list value"),
    ],
)
def test_an_inconsistent_declaration_fails_at_import(args, kwargs, error, text):
    with pytest.raises(error, match=re.escape(text)):
        parameter(*args, **kwargs)


def test_bounds_text_for_the_docs():
    assert Bounds().text() == "-"
    assert Bounds(0.0, None, True).text() == "> 0"
    assert Bounds(0.0).text() == ">= 0"
    assert Bounds(None, 2.5, False, True).text() == "< 2.5"
    assert Bounds(0.0, 1.0, True, True).text() == "(0, 1)"
    assert Bounds(0.0, 1.0, False, True).text() == "[0, 1)"
    assert Bounds(1e-6, 0.1).text() == "[1e-06, 0.1]"
    assert Bounds(0.1 + 0.2).text() == ">= 0.30000000000000004"  # never rounded into another number


def test_one_fmi_type_map():
    assert [fmi_type(v) for v in (1.0, 1, True, "a")] == ["Real", "Integer", "Boolean", "String"]


@pytest.mark.parametrize("component", list(PARAMETER_CLASSES))
def test_every_declared_bound_is_enforced_exactly_at_the_bound(component):
    """Just outside each declared bound is rejected with the bound named; at an inclusive bound is accepted."""
    params_cls = PARAMETER_CLASSES[component]
    declared = _declared(params_cls)
    assert declared, f"{component}: no declared bounds"
    for f, b in declared:
        for bound, exclusive, outward in ((b.min, b.min_exclusive, -math.inf), (b.max, b.max_exclusive, math.inf)):
            if bound is None:
                continue
            outside = math.nextafter(float(bound), outward)
            with pytest.raises(ValueError, match=f"^{f.name}: expected [<>]=? "):
                params_cls(**{f.name: outside})
            if exclusive:
                with pytest.raises(ValueError, match=f"^{f.name}: expected [<>] "):
                    params_cls(**{f.name: float(bound)})
            else:
                assert getattr(params_cls(**{f.name: float(bound)}), f.name) == bound


def test_the_hand_written_checks_that_are_no_interval_remain():
    with pytest.raises(ValueError, match=r"^Ld2: expected a point on the link, 0 <= Ld2 <= L2 = 0.16, got 0.2$"):
        FishPlantParameters(Ld2=0.2)
    with pytest.raises(ValueError, match=r"^v_cmd_max: expected more than v_cmd_min = 1.0, got 1.0$"):
        FishControllerParameters(v_cmd_min=1.0, v_cmd_max=1.0)
    with pytest.raises(ValueError, match=r"^stream_sign: expected \+1 or -1, got 2$"):
        FlowFieldParameters(kind="karman", stream_sign=2)


@pytest.mark.fmu
@pytest.mark.parametrize("component", list(PARAMETER_CLASSES))
def test_the_model_description_carries_the_declared_bounds(build_fmu, component):
    path = build_fmu(component)
    with zipfile.ZipFile(path) as z:
        root = ET.fromstring(z.read("modelDescription.xml"))
    declared = {f.name: b for f, b in _declared(PARAMETER_CLASSES[component])}
    # a switch is bounded by its items, 1 .. n (fmus.build._write_switches)
    switches = {f.name: Bounds(1, len(choices_of(f))) for f in dataclasses.fields(PARAMETER_CLASSES[component])}
    declared |= {n: b for n, b in switches.items() if b.max}
    seen = set()
    for sv in root.iter("ScalarVariable"):
        element = sv.find("Real") if sv.find("Real") is not None else sv[0]
        b = declared.get(sv.get("name"), Bounds())
        for attribute, value in (("min", b.min), ("max", b.max)):
            text = element.get(attribute)
            if value is None:
                assert text is None, f"{sv.get('name')}: {attribute} = {text} without a declaration"
            else:
                assert float(text) == value, sv.get("name")  # an exclusive bound: its closure
                seen.add(sv.get("name"))
    assert seen == set(declared)
    md = {v.name: v for v in read_model_description(str(path)).modelVariables}  # what an FMI tool reads
    for name, b in declared.items():
        assert (md[name].min is None) == (b.min is None) and (md[name].max is None) == (b.max is None), name


@pytest.mark.parametrize("component", list(PARAMETER_CLASSES))
def test_the_docs_range_column_shows_each_declaration(component):
    model = {"plant": FishPlantModel, "controller": FishControllerModel, "flowfield": FlowFieldModel}[component]
    rows = {
        r.split("|")[1].strip(" `"): [c.strip() for c in r.split("|")[1:-1]]
        for r in parameter_table(model).splitlines()[2:]
    }
    for f in dataclasses.fields(model.Parameters):
        items = ", ".join(f"{c} = {k}" for k, c in enumerate(choices_of(f), start=1))  # a switch: its items
        assert rows[f.name][3] == (items or bounds_of(f).text()), f.name
    expected = {"plant": ("m0", "> 0"), "controller": ("hasan_c", "> 1"), "flowfield": ("street_speed_ratio", "(0, 1)")}
    name, text = expected[component]
    assert rows[name][3] == text


def test_plant_derived_defaults_follow_the_plant():
    plant = FishPlantModel(FishPlantParameters())
    u = plant.default_inputs()
    plant.initialize(0.0, u)
    y = plant.outputs(u)
    # the flow field is first queried where the plant's pressure points are at rest (the plant's kinematics)
    for port in FlowFieldModel.INPUTS:
        assert port.start == y[FishPlantModel.output_index(port.name)], port.name
    assert (FishControllerParameters().L1, FishControllerParameters().L2) == (
        FishPlantParameters().L1,
        FishPlantParameters().L2,
    )
