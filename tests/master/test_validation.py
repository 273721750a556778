"""Every validation rule of a scenario (docs/master.md), each with a failing example and its message."""

from __future__ import annotations

import copy
import json

import pytest

from cosim.inputs.scenario import Connection, ScenarioError, load_scenario, validate
from cosim.simulation.master import main, run_scenario
from cosim.stepping.algorithm import derive_order

CLOCK = "tests.fakes.clock.model:ClockModel"
GAIN = "tests.fakes.gain.model:GainModel"


BASE = {
    "description": "clock -> gain -> gain",
    "components": {
        "c": {"model": CLOCK},
        "g": {"model": GAIN, "start": {"k": 2.0}},
        "g2": {"model": GAIN},
    },
    "connections": [["c.ramp", "g.u"], {"from": "g.y", "to": "g2.u"}],
    "time": {"start": 0.0, "stop": 0.01, "step": 0.001},
    "algorithm": {"kind": "jacobi"},
    "events": [{"time": 0.005, "set": {"c.u": 3.0}}],
    "variants": {"A": {"g2.k": 3.0}, "B": {"g2.label": "b"}},
    "recording": {"variables": ["all outputs", "c.u"], "output": "out"},
    "metrics": {"set_point": "c.u"},
}


def problems_of(data: dict, tmp_path) -> list[str]:
    path = tmp_path / "case.json"
    path.write_text(json.dumps(data))
    with pytest.raises(ScenarioError) as info:
        validate(path, build=False)
    return info.value.lines()


def mutate(**changes):
    """A copy of BASE with ``path.to.key`` -> value (``DELETE`` removes the key)."""

    def apply(d):
        for dotted, value in changes.items():
            keys = dotted.split("/")
            node = d
            for k in keys[:-1]:
                node = node[int(k)] if isinstance(node, list) else node[k]
            last = int(keys[-1]) if isinstance(node, list) else keys[-1]
            if value is DELETE:
                del node[last]
            else:
                node[last] = value
        return d

    return apply


DELETE = object()

# (case id, mutation, expected text of one problem line after "case.json: ")
CASES = [
    # -- pass 1: structure
    ("top-level unknown key", mutate(conections=[]), "conections: unknown key 'conections'"),
    ("missing required key", mutate(time=DELETE), "(top level): missing required key 'time'"),
    ("description type", mutate(description=3), "description: expected a string, got a number"),
    ("components not an object", mutate(components=[1]), "components: expected an object, got a list"),
    (
        "no components",
        mutate(components={}, connections=[], events=[], variants={}, metrics={}, recording={}),
        "components: expected at least one component",
    ),
    (
        "component name with a dot",
        mutate(**{"components/a.b": {"model": GAIN}}),
        "components[\"a.b\"]: component name 'a.b' must be an identifier",
    ),
    (
        "component unknown key",
        mutate(**{"components/g/step_multiples": 2}),
        "components.g.step_multiples: unknown key 'step_multiples'; allowed: fmu, model, start, step_multiple",
    ),
    (
        "component both fmu and model",
        mutate(**{"components/g/fmu": "plant"}),
        "components.g: expected exactly one of 'fmu'",
    ),
    (
        "component neither fmu nor model",
        mutate(**{"components/g": {"start": {}}}),
        "components.g: expected exactly one of 'fmu'",
    ),
    (
        "fmu neither ours nor a path",
        mutate(**{"components/g": {"fmu": "plantt"}}),
        "components.g.fmu: expected one of plant, controller, flowfield or a path ending in .fmu, got 'plantt'",
    ),
    (
        "model not module:Class",
        mutate(**{"components/g/model": "tests.fakes.gain.model.GainModel"}),
        'components.g.model: expected "package.module:Class"',
    ),
    (
        "start value not a scalar",
        mutate(**{"components/g/start/k": [1]}),
        "components.g.start.k: expected a number, true/false or a string, got a list",
    ),
    (
        "step_multiple not a positive integer",
        mutate(**{"components/g/step_multiple": 0}),
        "components.g.step_multiple: expected an integer >= 1, got 0",
    ),
    (
        "step_multiple does not divide the run",
        mutate(**{"components/g/step_multiple": 3}),
        "components.g.step_multiple: the run's 10 steps are not a whole number of this component's steps of 3",
    ),
    ("time unknown key", mutate(**{"time/stpo": 1.0}), "time.stpo: unknown key 'stpo'"),
    ("time not a number", mutate(**{"time/step": "1 ms"}), "time.step: expected a finite number, got a string '1 ms'"),
    ("time step not positive", mutate(**{"time/step": -0.001}), "time.step: expected a positive step, got -0.001"),
    ("time stop before start", mutate(**{"time/start": 1.0}), "time.stop: expected stop > start = 1.0, got 0.01"),
    (
        "time stop off the grid",
        mutate(**{"time/stop": 0.0105}),
        "time.stop: stop - start = 0.0105 s is not a whole number of steps of 0.001 s",
    ),
    ("connections not a list", mutate(connections={}), "connections: expected a list, got an object"),
    (
        "connection list of three",
        mutate(**{"connections/0": ["c.ramp", "g.u", "g2.u"]}),
        'connections[0]: expected ["from.output", "to.input"], got a list of 3',
    ),
    (
        "connection object unknown key",
        mutate(**{"connections/1": {"from": "g.y", "to": "g2.u", "gain": 2}}),
        "connections[1].gain: unknown key 'gain'",
    ),
    (
        "connection without a dot",
        mutate(**{"connections/0": ["c", "g.u"]}),
        "connections[0][0]: expected \"component.variable\", got 'c'",
    ),
    (
        "connection not a string",
        mutate(**{"connections/0": [1, "g.u"]}),
        'connections[0][0]: expected "component.variable" (a string), got a number',
    ),
    (
        "connection unknown component",
        mutate(**{"connections/0": ["clock.ramp", "g.u"]}),
        "connections[0][0]: unknown component 'clock' in 'clock.ramp'; components are c, g, g2",
    ),
    (
        "connection neither list nor object",
        mutate(**{"connections/0": "c.ramp -> g.u"}),
        'connections[0]: expected ["from.output", "to.input"] or {"from": ..., "to": ...}, got a string',
    ),
    (
        "algorithm unknown kind",
        mutate(**{"algorithm/kind": "gauss_seidel"}),
        "algorithm.kind: expected one of jacobi, gauss-seidel, got 'gauss_seidel'",
    ),
    ("algorithm unknown key", mutate(**{"algorithm/oder": ["c", "g", "g2"]}), "algorithm.oder: unknown key 'oder'"),
    (
        "order with an unknown component",
        mutate(**{"algorithm/order": ["c", "g", "g2", "x"]}),
        "algorithm.order: unknown component(s) 'x'",
    ),
    (
        "order with a duplicate",
        mutate(**{"algorithm/order": ["c", "g", "g2", "g"]}),
        "algorithm.order: component(s) listed more than once: 'g'",
    ),
    (
        "order missing a component",
        mutate(**{"algorithm/order": ["c", "g"]}),
        "algorithm.order: missing component(s) 'g2': the order must list every component once",
    ),
    (
        "init_sweeps not positive",
        mutate(**{"algorithm/init_sweeps": 0}),
        "algorithm.init_sweeps: expected an integer >= 1, got 0",
    ),
    ("event missing set", mutate(**{"events/0": {"time": 0.005}}), "events[0]: missing required key 'set'"),
    ("event unknown key", mutate(**{"events/0/value": 1}), "events[0].value: unknown key 'value'"),
    (
        "event off the step grid",
        mutate(**{"events/0/time": 0.0055}),
        "events[0].time: 0.0055 s is not on the step grid start + n * 0.001 s",
    ),
    (
        "event outside the run",
        mutate(**{"events/0/time": 0.02}),
        "events[0].time: 0.02 s is outside the run [0.0, 0.01] s",
    ),
    ("event sets nothing", mutate(**{"events/0/set": {}}), "events[0].set: expected at least one variable to set"),
    (
        "event unknown component",
        mutate(**{"events/0/set": {"x.u": 1.0}}),
        "events[0].set[\"x.u\"]: unknown component 'x'",
    ),
    ("variants not an object", mutate(variants=["A"]), "variants: expected an object of name"),
    (
        "variant name not a file name",
        mutate(variants={"P M": {}}),
        "variants[\"P M\"]: variant name 'P M' must be usable as a file name",
    ),
    (
        "variant value not a scalar",
        mutate(**{"variants/A/g2.k": None}),
        'variants.A["g2.k"]: expected a number, true/false or a string, got null',
    ),
    ("recording unknown key", mutate(**{"recording/folder": "x"}), "recording.folder: unknown key 'folder'"),
    (
        "recording variables wrong type",
        mutate(**{"recording/variables": "everything"}),
        'recording.variables: expected "all outputs" or a list of "component.variable", got a string',
    ),
    (
        "recording output empty",
        mutate(**{"recording/output": ""}),
        "recording.output: expected a folder path (a string), got a string",
    ),
    ("metrics unknown key", mutate(**{"metrics/setpoint": "c.u"}), "metrics.setpoint: unknown key 'setpoint'"),
    (
        "metrics set point not a reference",
        mutate(**{"metrics/set_point": "v_ref"}),
        "metrics.set_point: expected \"component.variable\", got 'v_ref'",
    ),
    # -- pass 2: meaning, against the interfaces
    (
        "FMU file not found",
        mutate(**{"components/g2": {"fmu": "nowhere/Gain.fmu"}}),
        "components.g2.fmu: FMU file not found: ",
    ),
    (
        "model cannot be imported",
        mutate(**{"components/g2/model": "tests.fakes.nothing:Gain"}),
        "components.g2.model: cannot import 'tests.fakes.nothing:Gain'",
    ),
    (
        "unknown variable, with a hint",
        mutate(**{"connections/0": ["c.Ramp", "g.u"]}),
        "connections[0].from: component 'c' has no variable 'Ramp'; did you mean 'ramp'?",
    ),
    (
        "connection from an input",
        mutate(**{"connections/0": ["c.u", "g.u"]}),
        "connections[0]: c.u is not an output (causality input); a connection goes from an output",
    ),
    (
        "connection to an output",
        mutate(**{"connections/1": ["g.y", "g2.y"]}),
        "connections[1]: g2.y is not an input (causality output); a connection goes to an input",
    ),
    (
        "connection of a non-Real",
        mutate(**{"connections/1": ["g.label", "g2.u"]}),
        "connections[1]: only Real variables can be connected: g.label is String, g2.u is Real",
    ),
    (
        "connection between different units",
        mutate(**{"connections/0": ["c.t", "g.u"]}),
        "connections[0]: units differ: c.t [s] -> g.u [m] (connections do not convert units)",
    ),
    (
        "input connected twice",
        mutate(connections=[["c.ramp", "g.u"], ["g.y", "g2.u"], ["c.u_held", "g2.u"]]),
        "connections[2]: input g2.u is already connected by connections[1]",
    ),
    (
        "component connected to itself",
        mutate(connections=[["c.ramp", "g.u"], ["g2.y", "g2.u"]]),
        "connections[1]: connects component 'g2' to itself",
    ),
    (
        "start value of an output",
        mutate(**{"components/g/start": {"y": 1.0}}),
        "components.g.start.y: g.y cannot be given a start value (causality output, variability continuous); only "
        "parameters and inputs can",
    ),
    (
        "start value of a connected input",
        mutate(**{"components/g/start": {"u": 1.0}}),
        "components.g.start.u: g.u is a connected input: its connection sets it, a start value would be overwritten",
    ),
    (
        "start value of the wrong type",
        mutate(**{"components/g/start": {"k": "two"}}),
        "components.g.start.k: g.k is Real, got a string 'two'",
    ),
    (
        "start value of an unknown variable",
        mutate(**{"components/g/start": {"gain": 2.0}}),
        "components.g.start.gain: component 'g' has no variable 'gain'",
    ),
    (
        "variant of a non-settable variable",
        mutate(**{"variants/A": {"g2.n": 1.0}}),
        'variants.A["g2.n"]: g2.n cannot be given a start value (causality output',
    ),
    (
        "variant value of the wrong type",
        mutate(**{"variants/B": {"g2.label": 1}}),
        'variants.B["g2.label"]: g2.label is String, got a number 1',
    ),
    (
        "event on a fixed parameter",
        mutate(**{"events/0/set": {"g.k": 3.0}}),
        'events[0].set["g.k"]: g.k cannot be set during the run (causality parameter, variability fixed); only inputs '
        "and tunable parameters can",
    ),
    (
        "event on a connected input",
        mutate(**{"events/0/set": {"g.u": 3.0}}),
        'events[0].set["g.u"]: g.u is a connected input: its connection would overwrite the event\'s value at the '
        "next step",
    ),
    (
        "event value of the wrong type",
        mutate(**{"events/0/set": {"c.u": True}}),
        'events[0].set["c.u"]: c.u is Real, got true/false True',
    ),
    (
        "parameter value of an in-process model, in a start value",
        mutate(**{"components/g/start/k": 2e6}),
        "components.g.start.k: g.k: expected at most 1e6, got 2000000.0",
    ),
    (
        "parameter value of an in-process model, in a variant",
        mutate(**{"variants/A/g2.k": 2e6}),
        'variants.A["g2.k"]: g2.k: expected at most 1e6, got 2000000.0',
    ),
    (
        "parameter value of an in-process model, in an event at the start time",
        mutate(**{"events/0": {"time": 0.0, "set": {"c.scale": -1.0}}}),
        'events[0].set["c.scale"]: c.scale: expected a positive number, got -1.0',
    ),
    (
        "recording an unknown variable",
        mutate(**{"recording/variables": ["c.tt"]}),
        "recording.variables[0]: component 'c' has no variable 'tt'",
    ),
    (
        "recording a String",
        mutate(**{"recording/variables": ["g.label"]}),
        "recording.variables[0]: g.label is String; only Real, Integer, Enumeration and Boolean variables are recorded",
    ),
    (
        "set point not an input or parameter",
        mutate(**{"metrics/set_point": "c.t"}),
        "metrics.set_point: c.t must be a Real input or parameter (it is Real output)",
    ),
]


def test_the_base_scenario_is_valid(tmp_path):
    path = tmp_path / "case.json"
    path.write_text(json.dumps(BASE))
    scn, interfaces = validate(path, build=False)
    assert list(scn.components) == ["c", "g", "g2"] and scn.n_steps == 10
    assert [e.step_index for e in scn.events] == [5]
    assert set(interfaces) == {"c", "g", "g2"}


@pytest.mark.parametrize("case,change,expected", CASES, ids=[c[0] for c in CASES])
def test_rule(case, change, expected, tmp_path):
    lines = problems_of(change(copy.deepcopy(BASE)), tmp_path)
    hits = [ln for ln in lines if ln.startswith(f"{tmp_path / 'case.json'}: {expected}")]
    assert hits, f"{case}: expected a line starting with {expected!r}, got {lines}"


def test_every_problem_is_reported_at_once_with_its_location(tmp_path):
    data = copy.deepcopy(BASE)
    data["components"]["g"]["step_multiples"] = 2  # structure
    data["time"]["stop"] = 0.0105  # structure
    data["connections"][1] = ["g.y", "g2.y"]  # meaning
    data["events"][0]["set"] = {"g.k": 3.0}  # meaning
    lines = problems_of(data, tmp_path)
    assert len(lines) == 4, lines
    assert all(ln.startswith(str(tmp_path / "case.json") + ": ") for ln in lines)


def test_invalid_json_names_line_and_column(tmp_path):
    path = tmp_path / "bad.json"
    path.write_text('{"components": {\n  "g": {"model": "x:y"},,\n}}')
    with pytest.raises(ScenarioError, match=r"bad.json: line 2 column \d+: invalid JSON"):
        load_scenario(path)


def test_top_level_must_be_an_object(tmp_path):
    path = tmp_path / "list.json"
    path.write_text("[1, 2]")
    with pytest.raises(ScenarioError, match="list.json: expected an object, got a list"):
        load_scenario(path)


def test_unreadable_fmu_is_a_scenario_problem(tmp_path):
    (tmp_path / "broken.fmu").write_text("not a zip")
    data = copy.deepcopy(BASE)
    data["components"]["g2"] = {"fmu": "broken.fmu"}  # relative to the scenario file
    lines = problems_of(data, tmp_path)
    assert any("components.g2.fmu: cannot read the model description of" in ln for ln in lines), lines


@pytest.mark.fmu
def test_meaning_pass_reads_fmu_model_descriptions(gain_fmu, tmp_path):
    data = copy.deepcopy(BASE)
    data["components"]["g2"] = {"fmu": str(gain_fmu)}
    data["connections"][1] = ["g.y", "g2.n"]
    data["variants"] = {"A": {"g2.k": "x"}}
    lines = problems_of(data, tmp_path)
    assert any("connections[1]: g2.n is not an input (causality output)" in ln for ln in lines), lines
    assert any('variants.A["g2.k"]: g2.k is Real, got a string' in ln for ln in lines), lines


def test_cli_bad_scenario_exit_2_one_line_per_problem_no_traceback(tmp_path, capsys):
    data = copy.deepcopy(BASE)
    data["time"]["step"] = 0
    data["algorithm"]["kind"] = "euler"
    path = tmp_path / "case.json"
    path.write_text(json.dumps(data))
    assert main([str(path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [
        f"error: {path}: time.step: expected a positive step, got 0",
        f"error: {path}: algorithm.kind: expected one of jacobi, gauss-seidel, got 'euler'",
    ]
    assert not (tmp_path / "out").exists()


def test_cli_missing_file_exit_2_one_line(tmp_path, capsys):
    assert main([str(tmp_path / "nope.json")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"error: scenario file not found: {tmp_path / 'nope.json'}"]


def test_cli_overrides_are_checked(tmp_path, capsys):
    path = tmp_path / "case.json"
    path.write_text(json.dumps(BASE))
    assert main([str(path), "--stop", "0.0042", "--variant", "C", "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "--stop: 0.0042 s is not on the step grid" in err
    assert "--variant: no variant 'C'; the scenario has A, B" in err
    with pytest.raises(ScenarioError):
        run_scenario(path, out=tmp_path / "o", stop=-1.0)


def test_check_only(tmp_path, capsys):
    path = tmp_path / "case.json"
    path.write_text(json.dumps(BASE))
    assert main([str(path), "--check"]) == 0
    assert "valid" in capsys.readouterr().err


def test_derived_order_is_topological_and_breaks_cycles_deterministically():
    c = lambda a, b: Connection(a, "y", b, "u")  # noqa: E731
    # a chain listed backwards: the order follows the links, nothing lags
    order, lagging = derive_order(["z", "y", "x"], [c("x", "y"), c("y", "z")])
    assert order == ["x", "y", "z"] and lagging == []
    # the fish: plant <-> controller, plant <-> flowfield. controller and flowfield each wait for one
    # component, the plant for two: the controller (first in the scenario of the two) is placed first.
    fish = [c("plant", "controller"), c("controller", "plant"), c("plant", "flowfield"), c("flowfield", "plant")]
    order, lagging = derive_order(["plant", "controller", "flowfield"], fish)
    assert order == ["controller", "plant", "flowfield"]
    assert [(x.src_comp, x.dst_comp) for x in lagging] == [("plant", "controller"), ("flowfield", "plant")]
    assert derive_order(["plant", "controller", "flowfield"], fish) == (order, lagging)


# -- parameter values of our components: the models' own checks, for every variant, before anything runs
OURS = {
    "components": {
        "plant": {"fmu": "plant", "start": {"m0": 1}},  # a JSON integer for a Real parameter is fine
        "controller": {"fmu": "controller", "start": {"v_ref": 0.4}},  # an input: not a parameter
        "flowfield": {"fmu": "flowfield", "start": {"kind": "uniform"}},
    },
    "connections": [["controller.M1", "plant.M1"], ["controller.M2", "plant.M2"]],
    "time": {"stop": 0.01, "step": 0.001},
    "variants": {"PM": {"controller.mode": "PM"}, "VMM": {"controller.mode": "VMM"}},
}

# (case id, mutation, the expected problem lines after "case.json: " (each line a prefix), all of them)
PARAMETER_CASES = [
    (
        "bad value in a start value",
        mutate(**{"components/plant/start/m0": -0.8}),
        ["components.plant.start.m0: plant.m0: expected > 0 kg, got -0.8"],
    ),
    (
        "bad value in one variant only: the message names the variant",
        mutate(**{"variants/VMM/controller.mode": "PMX"}),
        ["variants.VMM[\"controller.mode\"]: controller.mode: expected one of PM, VMM, got 'PMX'"],
    ),
    (
        "unknown flow field kind",
        mutate(**{"components/flowfield/start/kind": "bogus"}),
        ["components.flowfield.start.kind: flowfield.kind: expected one of uniform, karman, recorded, got 'bogus'"],
    ),
    (
        "missing gait table file",
        mutate(**{"components/controller/start/table": "file", "components/controller/start/table_file": "no.csv"}),
        [
            "components.controller.start.table_file: controller.table_file: expected the path of an existing table "
            "file, got 'no.csv' (no such file)"
        ],
    ),
    (
        "a gait table by an unknown name",
        mutate(**{"components/controller/start/table": "no_such_table.csv"}),
        [
            "components.controller.start.table: controller.table: expected one of robot, best_shape, bio, file, "
            "robot_reactive, got 'no_such_table.csv'"
        ],
    ),
    (
        "missing flow field data file (loaded by the model)",
        mutate(**{"components/flowfield/start": {"kind": "recorded", "data_file": "no_such_field.npz"}}),
        ["components.flowfield.start.data_file: flowfield.data_file: no such file 'no_such_field.npz' (looked in "],
    ),
    (
        "a start value that breaks one variant names it",
        mutate(
            **{
                "components/flowfield/start/data_file": "no_such_field.npz",
                "variants/REC": {"flowfield.kind": "recorded"},
            }
        ),
        [
            "components.flowfield.start.data_file: flowfield.data_file: no such file 'no_such_field.npz' (looked in ",
            " (in variant REC)",
        ],
    ),
    (
        "a variant value that conflicts with a start value",
        mutate(**{"components/controller/start/v_cmd_min": 1.0, "variants/PM/controller.v_cmd_max": 0.8}),
        ['variants.PM["controller.v_cmd_max"]: controller.v_cmd_max: expected more than v_cmd_min = 1.0, got 0.8'],
    ),
    (
        "bad value in an event at the start time",
        mutate(events=[{"time": 0.0, "set": {"controller.spindle": "x"}}]),
        ["events[0].set[\"controller.spindle\"]: controller.spindle: expected one of fuzzy, hasan, got 'x'"],
    ),
]


@pytest.fixture(scope="module")
def our_fmu_dir(build_fmu, fmu_dir):
    for component in ("plant", "controller", "flowfield"):
        build_fmu(component)
    return fmu_dir


def our_problems(data: dict, tmp_path, fmu_dir) -> list[str]:
    path = tmp_path / "case.json"
    path.write_text(json.dumps(data))
    with pytest.raises(ScenarioError) as info:
        validate(path, fmu_dir=fmu_dir, build=False)
    prefix = f"{path}: "
    assert all(ln.startswith(prefix) for ln in info.value.lines()), info.value.lines()
    return [ln[len(prefix) :] for ln in info.value.lines()]


@pytest.mark.fmu
def test_our_base_scenario_is_valid(our_fmu_dir, tmp_path):
    path = tmp_path / "case.json"
    path.write_text(json.dumps(OURS))
    validate(path, fmu_dir=our_fmu_dir, build=False)


@pytest.mark.fmu
@pytest.mark.parametrize("case,change,expected", PARAMETER_CASES, ids=[c[0] for c in PARAMETER_CASES])
def test_parameter_rule(case, change, expected, our_fmu_dir, tmp_path):
    lines = our_problems(change(copy.deepcopy(OURS)), tmp_path, our_fmu_dir)
    assert len(lines) == 1, f"{case}: expected one problem, got {lines}"
    assert lines[0].startswith(expected[0]), f"{case}: expected {expected[0]!r}, got {lines[0]!r}"
    for more in expected[1:]:
        assert more in lines[0], f"{case}: expected {more!r} in {lines[0]!r}"


@pytest.mark.fmu
def test_parameter_problems_are_reported_together_by_check_exit_2(our_fmu_dir, tmp_path, capsys):
    data = copy.deepcopy(OURS)
    data["components"]["plant"]["start"]["m0"] = -0.8
    data["components"]["flowfield"]["start"]["kind"] = "bogus"
    data["variants"]["VMM"]["controller.mode"] = "PMX"
    data["variants"]["PM"].update({"controller.table": "file", "controller.table_file": "no_such_table.csv"})
    path = tmp_path / "case.json"
    path.write_text(json.dumps(data))
    assert main([str(path), "--check", "--fmu-dir", str(our_fmu_dir)]) == 2
    err = capsys.readouterr().err.splitlines()
    # a switch's name is checked against the interface's Enumeration items, before the models are built
    assert err == [
        f"error: {path}: components.flowfield.start.kind: flowfield.kind: expected one of uniform, karman, recorded, "
        "got 'bogus'",
        f"error: {path}: variants.VMM[\"controller.mode\"]: controller.mode: expected one of PM, VMM, got 'PMX'",
        f"error: {path}: components.plant.start.m0: plant.m0: expected > 0 kg, got -0.8",
        f'error: {path}: variants.PM["controller.table_file"]: controller.table_file: expected the path of an '
        "existing table file, got 'no_such_table.csv' (no such file)",
    ], err
    assert not any("Traceback" in ln for ln in err)


@pytest.mark.fmu
def test_relative_table_file_is_found_in_the_working_directory(our_fmu_dir, tmp_path, monkeypatch):
    table = tmp_path / "gait.csv"
    table.write_text("v_cmd, frequency, amplitude\n0.0, 0.5, 0.5\n1.0, 2.0, 1.0\n")
    data = copy.deepcopy(OURS)
    data["components"]["controller"]["start"].update(table="file", table_file="gait.csv")
    path = tmp_path / "case.json"
    path.write_text(json.dumps(data))
    monkeypatch.chdir(tmp_path)
    validate(path, fmu_dir=our_fmu_dir, build=False)
    monkeypatch.chdir(tmp_path.parent)
    with pytest.raises(ScenarioError, match="controller.table_file: expected .* got 'gait.csv' \\(no such file\\)"):
        validate(path, fmu_dir=our_fmu_dir, build=False)


@pytest.mark.fmu
def test_a_third_party_fmu_checks_its_parameters_at_initialization(gain_fmu, tmp_path, capsys):
    data = copy.deepcopy(BASE)
    data["components"]["g2"] = {"fmu": str(gain_fmu)}
    data["variants"] = {"A": {"g2.k": 2e6}}
    path = tmp_path / "case.json"
    path.write_text(json.dumps(data))
    validate(path, build=False)  # not checked before the run: the FMU is not one of ours
    assert main([str(path), "--out", str(tmp_path / "out"), "--quiet", "--no-plots"]) == 1
    assert "invalid parameters: k: expected at most 1e6" in capsys.readouterr().err
