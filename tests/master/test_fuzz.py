"""Property-based fuzzing of the scenario loader: whatever the document, validation ends with a valid scenario
or a :class:`ScenarioError` of one-line problems, and the CLI with exit status 0 or 2; never another exception,
never a hang (each example runs under a time limit).

``ROBOFISH_FUZZ_SCALE=20 python -m pytest tests/master/test_fuzz.py`` runs 20 times the examples of the suite.
"""

from __future__ import annotations

import copy
import json
import math
import os
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from cosim.inputs.scenario import MAX_STEPS, ScenarioError, validate
from cosim.simulation.master import main
from tests.master.test_hostile import time_limit

REPO = Path(__file__).resolve().parents[2]
STEADY = json.loads((REPO / "steady.json").read_text())
CLOCK = "tests.fakes.clock.model:ClockModel"
GAIN = "tests.fakes.gain.model:GainModel"

# no database: nothing is written into the source tree; an example slower than the deadline fails (a typical
# one takes milliseconds), a hang is ended by LIMIT; the suite's share stays at about 20 s on two cores
FUZZ = dict(
    database=None,
    deadline=5000,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large, HealthCheck.function_scoped_fixture],
)
SCALE = int(os.environ.get("ROBOFISH_FUZZ_SCALE", "1"))
LIMIT = 10  # [s] per example: a hang fails the test instead of stalling the suite

# keys of the format (so that random documents reach the deeper checks) and random text; never "model",
# whose value a scenario imports: a fuzzer must not import arbitrary modules
VOCABULARY = [
    "description",
    "components",
    "connections",
    "time",
    "algorithm",
    "events",
    "variants",
    "recording",
    "metrics",
    "fmu",
    "start",
    "step_multiple",
    "stop",
    "step",
    "kind",
    "order",
    "init_sweeps",
    "set",
    "variables",
    "output",
    "set_point",
    "from",
    "to",
    "plant",
    "controller",
    "flowfield",
    "v_ref",
    "controller.v_ref",
    "plant.m0",
    "max_substep",
    "c",
    "g",
]
keys = st.one_of(st.sampled_from(VOCABULARY), st.text(max_size=12)).filter(lambda k: k != "model")
numbers = st.one_of(
    st.integers(),
    st.integers(min_value=-(10**400), max_value=10**400),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0, 1, -1, 0.001, 1e-300, 1e308, 10**9]),
)
scalars = st.one_of(
    st.none(),
    st.booleans(),
    numbers,
    st.text(max_size=20),
    st.sampled_from(
        [
            "plant",
            "controller",
            "flowfield",
            "x.fmu",
            "all outputs",
            "jacobi",
            "gauss-seidel",
            "plant.speed",
            "controller.M1",
            "/dev/null",
            "out\0put",
            "a\nb",
        ]
    ),
)
documents = st.recursive(
    scalars,
    lambda inner: st.one_of(st.lists(inner, max_size=5), st.dictionaries(keys, inner, max_size=6)),
    max_leaves=40,
)


def checked(source: Path, **kw: Any) -> None:
    """validate() ends normally or with a ScenarioError whose lines are single lines naming the source."""
    with time_limit(LIMIT):
        try:
            validate(source, **kw)
        except ScenarioError as exc:
            lines = exc.lines()
            assert lines, "a ScenarioError lists at least one problem"
            for line in lines:
                assert "\n" not in line and "\r" not in line, line
                assert line.startswith(f"{exc.source}: "), line
        except FileNotFoundError:
            pytest.fail("the file exists")


@settings(max_examples=250 * SCALE, **FUZZ)
@given(doc=documents)
def test_random_documents_in_process(doc, tmp_path):
    assume(doc is not None)  # data=None means: read the file
    checked(tmp_path / "fuzz.json", build=False, data=doc)


@settings(max_examples=150 * SCALE, **FUZZ)
@given(doc=documents, dup=st.booleans(), trail=st.sampled_from(["", "}", "]", ",", "[" * 50, "\0"]))
def test_random_documents_as_files(doc, dup, trail, tmp_path):
    text = json.dumps(doc, allow_nan=True)
    if dup and text.startswith("{") and len(text) > 2:
        text = "{" + text[1:-1] + ", " + text[1:-1] + "}"  # every key of the top level twice
    path = tmp_path / "fuzz.json"
    path.write_text(text + trail)
    checked(path, build=False)


# -- mutations of steady.json, against our FMUs ------------------------------------------------------------
def _paths(node: Any, trail: tuple = ()) -> list[tuple]:
    out = [trail]
    if isinstance(node, dict):
        for k, v in node.items():
            out += _paths(v, trail + (k,))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            out += _paths(v, trail + (i,))
    return out


STEADY_PATHS = _paths(STEADY)[1:]


@st.composite
def steady_mutations(draw) -> dict:
    doc = copy.deepcopy(STEADY)
    for _ in range(draw(st.integers(1, 4))):
        trail = draw(st.sampled_from(STEADY_PATHS))
        parent = doc
        try:
            for k in trail[:-1]:
                parent = parent[k]
            parent[trail[-1]]
        except (KeyError, IndexError, TypeError):
            continue  # an earlier mutation removed or replaced it
        action = draw(st.sampled_from(["replace", "delete", "add"]))
        if action == "replace":
            parent[trail[-1]] = draw(documents)
        elif action == "delete":
            del parent[trail[-1]]
        elif isinstance(parent, dict):
            parent[draw(keys)] = draw(documents)
        else:
            parent.append(draw(documents))
    return doc


@pytest.fixture(scope="module")
def our_fmus(build_fmu, fmu_dir) -> Path:
    for component in ("plant", "controller", "flowfield"):
        build_fmu(component)
    return fmu_dir


@pytest.mark.fmu
@settings(max_examples=80 * SCALE, **FUZZ)
@given(doc=steady_mutations())
def test_mutations_of_steady_json(doc, our_fmus, tmp_path):
    path = tmp_path / "steady.json"
    path.write_text(json.dumps(doc, allow_nan=True))
    checked(path, fmu_dir=our_fmus, build=False)


@pytest.mark.fmu
@settings(max_examples=30 * SCALE, **FUZZ)
@given(
    doc=steady_mutations(),
    options=st.lists(
        st.sampled_from(
            [
                ["--stop", "5"],
                ["--stop", "1e300"],
                ["--stop", "nan"],
                ["--stop", "-0"],
                ["--stop", "x"],
                ["--variant", "PM"],
                ["--variant", "nope"],
                ["--algorithm", "jacobi"],
                ["--algorithm", "x"],
                ["--out", "/dev/null"],
                ["--out", "o"],
                ["--out", "steady.json/o"],
                ["--quiet"],
                ["--bogus"],
            ]
        ),
        max_size=3,
    ),
)
def test_check_on_mutations_of_steady_json_exits_0_or_2_with_one_line_each(
    doc, options, our_fmus, tmp_path, capsys, monkeypatch
):
    monkeypatch.chdir(tmp_path)
    path = tmp_path / "steady.json"
    path.write_text(json.dumps(doc, allow_nan=True))
    capsys.readouterr()
    with time_limit(LIMIT):
        rc = main([str(path), "--check", "--fmu-dir", str(our_fmus)] + [o for opt in options for o in opt])
    err = capsys.readouterr().err.splitlines()
    assert rc in (0, 2), err
    if rc == 0:
        assert err in ([], [f"{path}: valid"]), err
    else:
        assert err and all(line.startswith("error: ") for line in err), err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["steady.json"], "--check writes nothing"


# -- the time grid: an accepted run has distinct time stamps (the oracle: the stamps themselves) --------------
@settings(max_examples=300 * SCALE, **FUZZ)
@given(
    t0=st.one_of(st.floats(-1e12, 1e12), st.sampled_from([0.0, 1.7e9, -1e6, 2.0**40])),
    h=st.floats(1e-15, 1e3),
    n=st.integers(1, 2000),
)
def test_an_accepted_time_grid_has_distinct_time_stamps(t0, h, n, tmp_path):
    stop = t0 + n * h
    assume(math.isfinite(stop) and stop > t0)
    data = {
        "components": {"c": {"model": CLOCK}, "g": {"model": GAIN}},
        "connections": [["c.ramp", "g.u"]],
        "time": {"start": t0, "stop": stop, "step": h},
        "recording": {"output": str(tmp_path)},
    }
    with time_limit(LIMIT):
        try:
            scn, _ = validate(tmp_path / "grid.json", build=False, data=data)
        except ScenarioError as exc:
            assert all(p.where.startswith("time.") for p in exc.problems), exc.lines()
            return
    assert 1 <= scn.n_steps <= MAX_STEPS
    stamps = np.array([scn.time_of(k) for k in range(scn.n_steps + 1)])  # as the master computes them
    assert np.all(np.diff(stamps) > 0), (t0, h, scn.n_steps)
