"""Property-based fuzzing of sweep files: whatever the document, ``python -m cosim.sweep --check`` ends with exit
status 0 or 2 and nothing but ``error:`` lines (one per problem), never a traceback, never a hang (each example
runs under a time limit), and nothing is written. ``ROBOFISH_FUZZ_SCALE`` multiplies the examples."""

from __future__ import annotations

import copy
import json
from pathlib import Path
from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cosim.studies.sweep import main
from tests.master.test_fuzz import FUZZ, LIMIT, SCALE, _paths, documents
from tests.master.test_hostile import time_limit

from .conftest import REPO

VALID = {
    "scenario": str(REPO / "steady.json"),
    "axes": {
        "controller.K2": {"start": 8.0, "stop": 16.0, "num": 3},
        "zip": {"controller.v_ref": [0.3, 0.4], "flowfield.current_u": [0.0, 0.1]},
        "events": [[], [{"time": 0.5, "set": {"controller.v_ref": 0.5}}]],
    },
    "variants": ["PM"],
    "time": {"stop": 1.0},
    "events": [],
    "metrics": ["mean_speed", "steps"],
    "output": "out",
    "description": "fuzz",
}
VALID.pop("events")  # an events axis and events exclude each other
PATHS = _paths(VALID)[1:]
# the sweep's own words, so that random documents reach the deeper checks; "scenario" stays a JSON file
words = st.sampled_from(
    ["axes", "zip", "start", "stop", "num", "variants", "time", "events", "metrics", "output", "controller.K2"]
    + ["controller.v_ref", "plant.speed", "mean_speed", "PM", "VMM", "description", "set", "scenario"]
)


@st.composite
def mutations(draw) -> dict:
    doc = copy.deepcopy(VALID)
    for _ in range(draw(st.integers(1, 3))):
        trail = draw(st.sampled_from(PATHS))
        parent: Any = doc
        try:
            for k in trail[:-1]:
                parent = parent[k]
            parent[trail[-1]]
        except (KeyError, IndexError, TypeError):
            continue
        if not isinstance(parent, (dict, list)):  # a string, after an earlier mutation
            continue
        action = draw(st.sampled_from(["replace", "delete", "add", "grid"]))
        if action == "replace":
            parent[trail[-1]] = draw(st.one_of(documents, words))
        elif action == "delete":
            del parent[trail[-1]]
        elif action == "grid":  # a grid of any size: refused by its count, never built
            parent[trail[-1]] = {"start": 0.0, "stop": 1.0, "num": draw(st.integers(-2, 10**12))}
        elif isinstance(parent, dict):
            parent[draw(st.one_of(words, st.text(max_size=8)))] = draw(documents)
        else:
            parent.append(draw(documents))
    if isinstance(doc.get("scenario"), str) and not doc["scenario"].endswith("steady.json"):
        doc["scenario"] = str(REPO / "steady.json")  # never a random path: a FIFO would be a test of the OS
    return doc


def clean(path: Path, tmp_path: Path, capsys, extra: list[str]) -> None:
    before = sorted(p.name for p in tmp_path.iterdir())
    with time_limit(LIMIT):
        rc = main([str(path), "--check", *extra])
    err = capsys.readouterr().err
    assert rc in (0, 2), (rc, err)
    assert "Traceback" not in err
    lines = err.splitlines()
    if rc == 2:
        assert lines and all(line.startswith("error: ") for line in lines), err
    else:
        assert lines == [] or (len(lines) == 1 and lines[0].startswith(f"{path}: valid, ")), err
    assert sorted(p.name for p in tmp_path.iterdir()) == before  # --check writes nothing


@pytest.fixture(scope="module")
def our_fmus(build_fmu, fmu_dir) -> Path:
    for component in ("plant", "controller", "flowfield"):
        build_fmu(component)
    return fmu_dir


@settings(max_examples=120 * SCALE, **FUZZ)
@given(doc=documents, as_text=st.sampled_from(["", "}", "[" * 40, "\0", ',"axes":{}']))
def test_random_documents(doc, as_text, tmp_path_factory, capsys):
    tmp = tmp_path_factory.mktemp("f")
    path = tmp / "fuzz.json"
    path.write_text(json.dumps(doc, allow_nan=True) + as_text)
    clean(path, tmp, capsys, ["--fmu-dir", str(tmp / "no-fmus")])


@pytest.mark.fmu
@settings(max_examples=40 * SCALE, **FUZZ)
@given(doc=mutations())
def test_mutations_of_a_valid_sweep(doc, our_fmus, tmp_path_factory, capsys):
    tmp = tmp_path_factory.mktemp("f")
    path = tmp / "sweep.json"
    path.write_text(json.dumps(doc, allow_nan=True))
    clean(path, tmp, capsys, ["--fmu-dir", str(our_fmus)])
