"""A scenario that extends a base scenario ("extends"): the merge rule, chains and cycles, the file named in
each problem, and the shipped karman.json, which extends steady.json and loads as it did when written out whole."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from cosim.inputs.scenario import ScenarioError, load_scenario, validate
from tests.master.test_validation import BASE

REPO = Path(__file__).resolve().parents[2]


def write(path: Path, doc: dict) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(doc))
    return path


def lines_of(path: Path, **kw) -> list[str]:
    with pytest.raises(ScenarioError) as info:
        load_scenario(path, **kw)
    return info.value.lines()


def test_karman_loads_as_the_whole_file_it_replaces():
    whole = json.loads((REPO / "tests/master/data/karman_whole.json").read_text())
    assert "extends" in json.loads((REPO / "karman.json").read_text())
    assert load_scenario(REPO / "karman.json") == load_scenario(REPO / "karman.json", data=whole)


def test_steady_loads_as_before_its_schema_key():
    doc = json.loads((REPO / "steady.json").read_text())
    assert doc.pop("$schema") == "./cosim/data/scenario.schema.json"
    assert load_scenario(REPO / "steady.json") == load_scenario(REPO / "steady.json", data=doc)


def test_objects_merge_by_key_lists_and_values_replace_null_deletes(tmp_path):
    write(tmp_path / "base.json", BASE)
    over = {
        "extends": "base.json",
        "components": {"g": {"start": {"k": 5.0}}, "g2": {"start": {"k": 4.0}}},  # merged into the base's
        "connections": [["c.ramp", "g.u"]],  # replaces the base's list
        "time": {"stop": 0.02},  # merged: start and step stay
        "variants": {"A": None, "C": {"g2.k": 1.0}},  # A deleted, B kept, C added
        "events": None,  # deleted: no events
        "description": "over",
    }
    scn = load_scenario(write(tmp_path / "over.json", over))
    assert scn.description == "over"
    assert scn.components["g"].start == {"k": 5.0} and scn.components["g2"].start == {"k": 4.0}
    assert scn.components["c"].model == BASE["components"]["c"]["model"]
    assert [str(c) for c in scn.connections] == ["c.ramp -> g.u"]
    assert (scn.start_time, scn.stop_time, scn.step_size, scn.n_steps) == (0.0, 0.02, 0.001, 20)
    assert list(scn.variants) == ["B", "C"] and scn.events == []
    assert scn.set_point == "c.u" and scn.record == ["all outputs", "c.u"]


def test_a_chain_of_bases_each_relative_to_the_file_that_names_it(tmp_path):
    write(tmp_path / "a" / "base.json", BASE)
    write(tmp_path / "b" / "mid.json", {"extends": "../a/base.json", "time": {"stop": 0.005}})
    top = write(tmp_path / "top.json", {"extends": "b/mid.json", "description": "top"})
    scn = load_scenario(top)
    assert (scn.description, scn.stop_time, scn.n_steps) == ("top", 0.005, 5)
    assert scn.path == top and scn.name == "top"


def test_a_relative_fmu_path_in_a_base_is_relative_to_the_base(gain_fmu, tmp_path):
    base = json.loads(json.dumps(BASE))
    base["components"]["g2"] = {"fmu": "fmus/Gain.fmu"}
    base["variants"] = {}
    (tmp_path / "lib" / "fmus").mkdir(parents=True)
    (tmp_path / "lib" / "fmus" / "Gain.fmu").write_bytes(gain_fmu.read_bytes())
    write(tmp_path / "lib" / "base.json", base)
    top = write(tmp_path / "runs" / "top.json", {"extends": "../lib/base.json"})
    scn, interfaces = validate(top, build=False, out=tmp_path / "out")
    assert (top.parent / scn.components["g2"].fmu).resolve() == (tmp_path / "lib/fmus/Gain.fmu").resolve()
    assert interfaces["g2"].fmu_path.resolve() == (tmp_path / "lib/fmus/Gain.fmu").resolve()


def test_a_problem_in_a_base_names_the_base_and_one_in_the_scenario_names_the_scenario(tmp_path):
    base_doc = json.loads(json.dumps(BASE))
    base_doc["time"]["stpo"] = 1.0
    base = write(tmp_path / "base.json", base_doc)
    top = write(tmp_path / "top.json", {"extends": "base.json", "metrics": {"setpoint": "c.u"}})
    assert lines_of(top) == [
        f"{base}: time.stpo: unknown key 'stpo'; allowed: start, step, stop; did you mean 'stop' or 'step'?",
        f"{top}: metrics.setpoint: unknown key 'setpoint'; allowed: set_point; did you mean 'set_point'?",
    ]


def test_a_meaning_problem_in_a_base_names_the_base(tmp_path):
    base_doc = json.loads(json.dumps(BASE))
    base_doc["components"]["g"]["start"] = {"gian": 2.0}
    base = write(tmp_path / "base.json", base_doc)
    top = write(tmp_path / "top.json", {"extends": "base.json"})
    with pytest.raises(ScenarioError) as info:
        validate(top, build=False, out=tmp_path / "out")
    assert info.value.lines() == [f"{base}: components.g.start.gian: component 'g' has no variable 'gian'"]


def test_a_broken_base_file_is_named(tmp_path):
    (tmp_path / "base.json").write_text('{"time": {"stop": 1,, }}')
    top = write(tmp_path / "top.json", {"extends": "base.json"})
    assert lines_of(top) == [
        f"{tmp_path / 'base.json'}: line 1 column 21: invalid JSON: Expecting property name enclosed in double quotes"
    ]
    (tmp_path / "base.json").write_text("[1]")
    assert lines_of(top) == [f"{tmp_path / 'base.json'}: expected an object, got a list"]
    (tmp_path / "base.json").write_text('{"description": "a", "description": "b"}')
    assert lines_of(top)[0].startswith(f"{tmp_path / 'base.json'}: description: key 'description' given more than")


@pytest.mark.parametrize(
    "files,expected",
    [
        (
            {"top.json": {"extends": "top.json"}},
            "{top}: extends: the scenarios extend each other in a cycle: {top} -> {top}",
        ),
        (
            {"top.json": {"extends": "a.json"}, "a.json": {"extends": "top.json"}},
            "{a}: extends: the scenarios extend each other in a cycle: {top} -> {a} -> {top}",
        ),
        ({"top.json": {"extends": "missing.json"}}, "{top}: extends: base scenario not found: {tmp}/missing.json"),
        ({"top.json": {"extends": 3}}, "{top}: extends: expected the path of a base scenario (a string), got a number"),
        ({"top.json": {"extends": ""}}, "{top}: extends: expected the path of a base scenario (a string), got ''"),
    ],
    ids=["itself", "a cycle of two", "missing", "not a string", "empty"],
)
def test_bad_extends_is_one_line_naming_the_file(files, expected, tmp_path):
    for name, doc in files.items():
        write(tmp_path / name, doc)
    names = {"top": tmp_path / "top.json", "a": tmp_path / "a.json", "tmp": tmp_path}
    assert lines_of(tmp_path / "top.json") == [expected.format(**names)]


def test_the_cli_checks_a_scenario_that_extends_another(tmp_path, capsys):
    from cosim.simulation.master import main

    write(tmp_path / "base.json", json.loads(json.dumps(BASE)) | {"recording": {"output": str(tmp_path / "o")}})
    top = write(tmp_path / "top.json", {"extends": "base.json", "components": {"g": {"start": {"k": "x"}}}})
    assert main([str(top), "--check"]) == 2
    err = capsys.readouterr().err.splitlines()
    assert err == [f"error: {top}: components.g.start.k: g.k is Real, got a string 'x'"]


def test_a_chain_is_bounded(tmp_path):
    for i in range(20):
        write(tmp_path / f"s{i}.json", {"extends": f"s{i + 1}.json"})
    write(tmp_path / "s20.json", BASE)
    lines = lines_of(tmp_path / "s0.json")
    assert len(lines) == 1 and lines[0].endswith("extends: more than 16 base scenarios in a chain"), lines
