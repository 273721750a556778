"""A bad sweep file: one line per problem naming the file and the JSON path, exit status 2, nothing run."""

from __future__ import annotations

import json

import pytest

from cosim.inputs.scenario import ScenarioError
from cosim.studies.sweep import check, load_sweep, main

from .conftest import REPO

GOOD = {"axes": {"controller.K2": [8.0, 16.0]}, "variants": ["PM"], "time": {"stop": 1.0}, "metrics": ["mean_speed"]}


def problems(write_sweep, content: dict) -> list[str]:
    path = write_sweep(content)
    with pytest.raises(ScenarioError) as info:
        check(load_sweep(path))
    return info.value.lines()


@pytest.mark.parametrize(
    "change, expected",
    [
        ({"metric": ["mean_speed"]}, "s.json: metric: unknown key; did you mean 'metrics'?"),
        ({"metrics": ["efficiency"]}, "s.json: metrics[0]: unknown metric 'efficiency'; did you mean"),
        ({"metrics": []}, "s.json: metrics: expected a non-empty list of metric names"),
        (
            {"axes": {"controller.K": [1.0]}},
            "s.json: axes[\"controller.K\"]: component 'controller' has no variable 'K'; did you mean",
        ),
        (
            {"axes": {"control.K1": [1.0]}},
            "s.json: axes[\"control.K1\"]: no component 'control' in steady.json; did you mean 'controller'?",
        ),
        ({"axes": {"K1": [1.0]}}, "s.json: axes.K1: expected <component>.<variable>"),
        ({"axes": {"controller.K1": []}}, 's.json: axes["controller.K1"]: expected at least one value'),
        ({"axes": {"controller.K1": {"start": 1, "stop": 2}}}, "a grid needs start, stop and num; missing num"),
        (
            {"axes": {"controller.K1": {"start": 1, "stop": 2, "num": 0}}},
            'axes["controller.K1"].num: expected a whole number',
        ),
        (
            {"axes": {"controller.K1": ["stiff"]}},
            "s.json: axes[\"controller.K1\"][0]: controller.K1 is Real, got a string 'stiff'",
        ),
        (
            {"axes": {"controller.spindle": ["fuzzy", "golgi"]}},
            "s.json: axes[\"controller.spindle\"][1]: controller.spindle: expected one of fuzzy, hasan, got 'golgi'",
        ),
        ({"axes": {"plant.speed": [0.1]}}, "plant.speed cannot be given a start value (causality output"),
        ({"axes": {"controller.speed": [0.1]}}, "controller.speed is a connected input: its connection sets it"),
        (
            {"axes": {"zip": {"controller.v_ref": [0.3, 0.4], "flowfield.y_centre": [0.1]}}},
            "s.json: axes.zip: the axes of a zip group need the same number of values, "
            "got controller.v_ref: 2, flowfield.y_centre: 1",
        ),
        ({"variants": ["VM"]}, "s.json: variants: steady.json has no variant 'VM'; did you mean 'VMM'?"),
        ({"time": {"stop": -1}}, "s.json: time.stop: expected a positive stop time [s], got -1"),
        ({"time": {"step": 0.001}}, "s.json: time.step: unknown key"),
        ({"events": [{"time": 0.5, "set": {"controller.v_ref": "fast"}}]}, "steady.json: events[0].set"),
        ({"scenario": "nowhere.json"}, "s.json: scenario: no such scenario file"),
    ],
)
def test_each_problem_is_one_line_at_its_place(write_sweep, change, expected):
    lines = problems(write_sweep, {**GOOD, **change})
    assert any(expected in line for line in lines), lines
    assert all("\n" not in line for line in lines)


def test_every_problem_at_once(write_sweep):
    lines = problems(write_sweep, {"axes": {"controller.K1": []}, "metrics": ["speed"], "colour": 1})
    assert len(lines) == 3, lines


def test_cli_exit_2_no_traceback(write_sweep, tmp_path, capsys):
    path = write_sweep({**GOOD, "metrics": ["efficency_positive"]})
    assert main([str(path), "--out", str(tmp_path / "o"), "--serial"]) == 2
    err = capsys.readouterr().err
    assert err.startswith(
        f"error: {path}: metrics[0]: unknown metric 'efficency_positive'; did you mean 'efficiency_positive'"
    )
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "o").exists()


def test_cli_bad_json_and_missing_file(tmp_path, capsys):
    bad = tmp_path / "bad.json"
    bad.write_text('{"axes": ', encoding="utf-8")
    assert main([str(bad)]) == 2
    assert main([str(tmp_path / "absent.json")]) == 2
    err = capsys.readouterr().err.splitlines()
    assert (
        err[0] == f"error: {bad}: line 1 column 10: invalid JSON: Expecting value"
        and err[1] == f"error: sweep file not found: {tmp_path / 'absent.json'}"
    )


def test_check_counts_points(write_sweep, capsys):
    path = write_sweep(
        {
            **GOOD,
            "axes": {
                "controller.K2": {"start": 8, "stop": 16, "num": 3},
                "zip": {"controller.v_ref": [0.3, 0.4], "flowfield.current_u": [0.0, 0.1]},
                "controller.spindle": ["fuzzy", "hasan"],  # a switch, by its items' names
            },
        }
    )
    assert main([str(path), "--check"]) == 0
    assert capsys.readouterr().err.strip() == f"{path}: valid, 12 points"


def test_grid_values_and_ids_are_stable(write_sweep):
    from cosim.studies.sweep import expand

    spec = load_sweep(write_sweep({**GOOD, "axes": {"controller.K2": {"start": 0.1, "stop": 0.3, "num": 3}}}))
    bases, _ = check(spec)
    points = expand(spec, bases)
    assert [p.values["controller.K2"] for p in points] == [0.1, 0.1 + 0.1, 0.3]
    assert len({p.id for p in points}) == 3
    again = expand(load_sweep(write_sweep({**GOOD, "axes": {"controller.K2": [0.1, 0.2, 0.3]}}, "t.json")), bases)
    assert [p.id for p in again][::2] == [p.id for p in points][::2]  # the same content, the same id
    data = points[0].data
    assert data["components"]["controller"]["start"]["K2"] == 0.1 and data["time"]["stop"] == 1.0
    assert json.loads(json.dumps(data)) == data


def test_the_shipped_example_is_valid(capsys):
    example = REPO / "sweeps" / "example_steady_K2.json"
    assert main([str(example), "--check"]) == 0
    assert capsys.readouterr().err.strip() == f"{example}: valid, 5 points"


def test_the_base_scenario_as_an_axis(tmp_path, capsys):
    # steady vs karman flow, a zip group of set speed and gain, and a third axis: 2 x 2 x 2 points
    sweep = {
        "axes": {
            "scenario": [str(REPO / "steady.json"), str(REPO / "karman.json")],
            "zip": {"controller.v_ref": [0.3, 0.4], "controller.Kv1": [0.1, 0.2]},
            "controller.H1": [1.0, 2.0],
        },
        "events": [],
        "time": {"stop": 2.0},
        "variants": ["VMM"],
        "metrics": ["mean_speed"],
    }
    path = tmp_path / "k.json"
    path.write_text(json.dumps(sweep), encoding="utf-8")
    assert main([str(path), "--check"]) == 0
    assert capsys.readouterr().err.strip() == f"{path}: valid, 8 points"
    path.write_text(json.dumps({**sweep, "variants": ["PM_open_loop_bio"]}), encoding="utf-8")
    assert main([str(path), "--check"]) == 2  # steady.json has it, karman.json does not
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"error: {path}: variants: karman.json has no variant 'PM_open_loop_bio' (it has PM, VMM)"]


def test_a_key_given_twice_is_rejected(tmp_path, capsys):
    path = tmp_path / "twice.json"
    path.write_text(
        f'{{"scenario": "{REPO / "steady.json"}", "axes": {{"controller.K1": [1.0], "controller.K1": [2.0]}}, '
        '"metrics": ["mean_speed"]}',
        encoding="utf-8",
    )
    assert main([str(path), "--check"]) == 2
    assert capsys.readouterr().err.strip() == (
        f"error: {path}: axes[\"controller.K1\"]: key 'controller.K1' given more than once; "
        "each key at most once (JSON readers disagree on which value counts)"
    )


def test_whole_numbers_of_a_real_are_floats(write_sweep):
    from cosim.studies.sweep import expand

    ints = load_sweep(write_sweep({**GOOD, "axes": {"controller.K2": [8, 16]}}))
    bases, _ = check(ints)
    floats = load_sweep(write_sweep(GOOD, "f.json"))
    check(floats)
    assert [p.id for p in expand(ints, bases)] == [p.id for p in expand(floats, bases)]
    assert [p.values["controller.K2"] for p in expand(ints, bases)] == [8.0, 16.0]


def test_a_base_that_extends_another_is_merged(write_sweep):
    # karman.json extends steady.json: a point holds the whole merged scenario, so its id covers steady.json too
    from cosim.inputs.scenario import scenario_document
    from cosim.studies.sweep import expand

    spec = load_sweep(write_sweep({**GOOD, "scenario": str(REPO / "karman.json"), "variants": ["VMM"]}))
    bases, variants = check(spec)
    assert variants[REPO / "karman.json"] == ["PM", "VMM"]
    (point, _) = expand(spec, bases)
    merged = scenario_document(REPO / "karman.json")
    assert "extends" not in point.data and point.data["connections"] == merged["connections"]
    assert point.data["time"]["step"] == 0.001 and point.data["components"]["controller"]["start"]["K2"] == 8.0
