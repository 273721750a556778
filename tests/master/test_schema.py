"""The scenario format as a published JSON Schema (cosim/data/scenario.schema.json): a valid draft 2020-12
schema, in step with the loader's limits and names, accepted by a plain validator for the shipped scenarios, and
the loader's structure pass reports what it finds with the project's messages and JSON paths."""

from __future__ import annotations

import copy
import json
from pathlib import Path

import jsonschema
import pytest

from cosim.components.watchdog import MAX_STEP_TIMEOUT
from cosim.inputs.scenario import (
    _NAME,
    ALGORITHMS,
    MAX_INIT_SWEEPS,
    MAX_VARIANT_NAME,
    OUR_COMPONENTS,
    SCHEMA_PATH,
    SECTIONS,
    ScenarioError,
    load_scenario,
    validate,
)
from tests.master.test_validation import BASE, CLOCK

REPO = Path(__file__).resolve().parents[2]
SCHEMA = json.loads(SCHEMA_PATH.read_text())
DEFS = SCHEMA["$defs"]


def test_the_schema_is_a_valid_draft_2020_12_schema_with_an_id():
    assert SCHEMA["$schema"] == "https://json-schema.org/draft/2020-12/schema"
    assert SCHEMA["$id"]
    jsonschema.Draft202012Validator.check_schema(SCHEMA)


def test_the_schema_has_the_loaders_limits_and_names():
    assert DEFS["algorithm"]["properties"]["init_sweeps"]["maximum"] == MAX_INIT_SWEEPS
    assert DEFS["algorithm"]["properties"]["step_timeout"]["maximum"] == MAX_STEP_TIMEOUT
    assert DEFS["algorithm"]["properties"]["kind"]["enum"] == list(ALGORITHMS)
    assert DEFS["variants"]["propertyNames"]["maxLength"] == MAX_VARIANT_NAME
    assert list(DEFS["components"]["patternProperties"]) == [_NAME.pattern] == [DEFS["identifier"]["pattern"]]
    assert DEFS["component"]["properties"]["fmu"]["anyOf"][0]["enum"] == list(OUR_COMPONENTS)
    assert set(SCHEMA["properties"]) == set(SECTIONS) | {"$schema", "extends"}
    assert set(SCHEMA["else"]["properties"]) == set(SECTIONS)


def plain_errors(doc: dict) -> list[str]:
    """What a validator without the loader's reading of numbers (an editor, check-jsonschema) reports."""
    return [e.message for e in jsonschema.Draft202012Validator(SCHEMA).iter_errors(doc)]


@pytest.mark.parametrize("name", ["steady.json", "karman.json", "tests/master/data/karman_whole.json"])
def test_a_plain_validator_accepts_the_shipped_scenarios(name):
    assert plain_errors(json.loads((REPO / name).read_text())) == []


def test_a_plain_validator_rejects_what_the_loader_rejects_for_structure():
    doc = copy.deepcopy(BASE)
    doc["time"]["stpo"] = 1.0
    doc["components"]["g"]["worker"] = "yes"
    doc["variants"]["P M"] = {}
    assert len(plain_errors(doc)) == 3


def problems(data: dict, tmp_path) -> list[str]:
    path = tmp_path / "case.json"
    path.write_text(json.dumps(data))
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    return [ln.removeprefix(f"{path}: ") for ln in info.value.lines()]


def test_an_unknown_key_gets_the_closest_allowed_key_as_a_suggestion(tmp_path):
    doc = copy.deepcopy(BASE)
    doc["algorithm"]["kidn"] = "jacobi"
    doc["conections"] = []
    doc["metrics"]["colour"] = "red"  # nothing close: no suggestion
    assert problems(doc, tmp_path) == [
        "conections: unknown key 'conections'; allowed: $schema, algorithm, components, connections, description, "
        "events, extends, metrics, recording, time, variants; did you mean 'connections' or 'components'?",
        "algorithm.kidn: unknown key 'kidn'; allowed: init_sweeps, kind, order, step_timeout; did you mean 'kind'?",
        "metrics.colour: unknown key 'colour'; allowed: set_point",
    ]


def test_an_unknown_variable_gets_the_closest_name_as_a_suggestion(tmp_path):
    doc = copy.deepcopy(BASE)
    doc["components"]["c"]["start"] = {"scael": 2.0}  # a swap: no case slip, still a suggestion
    doc["components"]["g"]["start"] = {"colour": 1.0}
    path = tmp_path / "case.json"
    path.write_text(json.dumps(doc))
    with pytest.raises(ScenarioError) as info:
        validate(path, build=False)
    assert info.value.lines() == [
        f"{path}: components.c.start.scael: component 'c' has no variable 'scael'; did you mean 'scale'?",
        f"{path}: components.g.start.colour: component 'g' has no variable 'colour'",
    ]


@pytest.mark.fmu
def test_mdoe_for_mode_gets_a_suggestion(build_fmu, fmu_dir, tmp_path):
    for component in ("plant", "controller", "flowfield"):
        build_fmu(component)
    doc = json.loads((REPO / "steady.json").read_text())
    doc["variants"]["VMM"] = {"controller.mdoe": "VMM"}
    path = tmp_path / "case.json"
    path.write_text(json.dumps(doc))
    with pytest.raises(ScenarioError) as info:
        validate(path, fmu_dir=fmu_dir, build=False, out=tmp_path / "out")
    assert info.value.lines() == [
        f"{path}: variants.VMM[\"controller.mdoe\"]: component 'controller' has no variable 'mdoe'; "
        "did you mean 'mode'?"
    ]


# (mutation of BASE, the problem lines after "case.json: "): the schema's keywords in the project's words
CASES = [
    (
        {"time": {"stop": list(range(100)), "step": 0.001}},
        ["time.stop: expected a finite number, got a list [0, 1, 2, 3, ...]"],
    ),
    (
        {"time": {"stop": 0.01, "step": 0.001, "start": True}},
        ["time.start: expected a finite number, got true/false True"],
    ),
    (
        {"components": dict(BASE["components"], c={"model": CLOCK, "step_multiple": 2.0})},
        ["components.c.step_multiple: expected an integer >= 1, got 2.0"],  # an integer has no fraction part
    ),
    (
        {"components": dict(BASE["components"], c={"model": CLOCK, "worker": True})},
        ["components.c.worker: only an FMU runs in a worker"],
    ),
    (
        {"components": dict(BASE["components"], c=3)},
        ["components.c: expected an object, got a number"],
    ),  # not also "exactly one of"
    (
        {"components": dict(BASE["components"], c={"fmu": ""})},
        ["components.c.fmu: expected one of plant, controller, flowfield or a path"],
    ),
    (
        {"connections": [["c.ramp", "g.u"], ["g.y", 5]]},
        ['connections[1][1]: expected "component.variable" (a string), got a number'],
    ),
    ({"connections": [{"from": "c.ramp"}]}, ["connections[0]: missing required key 'to'"]),
    (
        {"algorithm": {"order": ["c", 1, "g2"]}},
        ["algorithm.order[1]: expected a component name (a string), got a number"],
    ),
    ({"algorithm": {"step_timeout": 1e6}}, ["algorithm.step_timeout: expected at most 86400 s (a day), got 1000000.0"]),
    (
        {"algorithm": {"step_timeout": 0}},
        ["algorithm.step_timeout: expected a positive number of seconds, got a number 0"],
    ),
    (
        {"events": [{"time": 0.005, "set": {"c.u": 1.0}, "at": 1}]},
        ["events[0].at: unknown key 'at'; allowed: set, time"],
    ),
    (
        {"variants": {"A": {"g2": 1.0}}},
        ["variants.A.g2: expected \"component.variable\", got 'g2'"],  # a key checked as a reference
    ),
    (
        {"recording": {"variables": ["all outputs", 7, "c.u"]}},
        ['recording.variables[1]: expected "component.variable" (a string), got a number'],
    ),
    ({"recording": {"variables": "all output"}}, ['recording.variables: expected "all outputs" or a list']),
    ({"recording": {"output": 1}}, ["recording.output: expected a folder path (a string), got a number"]),
]


@pytest.mark.parametrize("change,expected", CASES, ids=[c[1][0].split(":")[0] for c in CASES])
def test_schema_keywords_in_the_projects_words(change, expected, tmp_path):
    doc = copy.deepcopy(BASE)
    doc.update(change)
    lines = problems(doc, tmp_path)
    assert len(lines) == len(expected) and all(ln.startswith(e) for ln, e in zip(lines, expected, strict=True)), lines


def test_problems_are_listed_by_section_then_in_document_order(tmp_path):
    doc = copy.deepcopy(BASE)
    doc["metrics"] = {"set_point": 1}
    doc["events"][0]["time"] = "soon"
    doc["components"]["g2"]["start"] = {"b": [1], "a": None}
    doc["time"]["stop"] = 0.0105
    doc["description"] = 1
    assert [ln.split(":")[0] for ln in problems(doc, tmp_path)] == [
        "description",
        "components.g2.start.b",
        "components.g2.start.a",
        "time.stop",
        "events[0].time",
        "metrics.set_point",
    ]
