"""summary.json's provenance and the one JSON sanitiser, against independent sources (hashlib, git, tomllib)."""

from __future__ import annotations

import hashlib
import json
import math
import subprocess
import tomllib
from importlib import metadata
from pathlib import Path

import numpy as np
import pytest

from cosim.analysis import report
from cosim.analysis.report import SCHEMA_VERSION, git_commit, jsonable, write_json
from cosim.simulation.run import run_scenario

REPO = Path(__file__).resolve().parents[2]
GAIN = "tests.fakes.gain.model:GainModel"
CLOCK = "tests.fakes.clock.model:ClockModel"
SCENARIO = {
    "components": {"c": {"model": CLOCK}, "g": {"model": GAIN}},
    "connections": [["c.ramp", "g.u"]],
    "time": {"stop": 0.01, "step": 0.001},
    "recording": {"variables": ["g.y"]},
}


def _summary(tmp_path: Path, data: dict) -> dict:
    path = tmp_path / "s.json"
    path.write_text(json.dumps(data, indent=1))
    out = run_scenario(path, out=tmp_path / "o", plots=False)
    assert out.ok
    on_disk = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert on_disk == json.loads(json.dumps(jsonable(out.summary)))
    return on_disk


def test_provenance_names_the_scenario_file_the_package_and_the_libraries(tmp_path):
    s = _summary(tmp_path, SCENARIO)
    assert s["schema_version"] == SCHEMA_VERSION == 1
    p = s["provenance"]
    path = tmp_path / "s.json"
    assert p["scenario"] == {
        "path": "../s.json",  # relative to the output folder: no absolute path of the machine
        "sha256": hashlib.sha256(path.read_bytes()).hexdigest(),
        "content": "file",
    }
    assert p["package"]["name"] == "robofish-cosim"
    assert p["package"]["version"] == tomllib.loads((REPO / "pyproject.toml").read_text())["project"]["version"]
    assert p["libraries"] == {
        "python": p["libraries"]["python"],
        "numpy": np.__version__,
        "fmpy": metadata.version("fmpy"),
        "pythonfmu": metadata.version("pythonfmu"),
    }
    assert p["components"] == {
        "c": {"model": "tests.fakes.clock.model:ClockModel"},
        "g": {"model": "tests.fakes.gain.model:GainModel"},
    }


def test_provenance_of_content_given_in_memory_is_the_digest_of_its_canonical_json(tmp_path):
    data = dict(SCENARIO, description="in memory")
    out = run_scenario(tmp_path / "nowhere.json", out=tmp_path / "o", plots=False, data=data)
    canonical = json.dumps(data, sort_keys=True, separators=(",", ":")).encode()
    assert out.summary["provenance"]["scenario"]["sha256"] == hashlib.sha256(canonical).hexdigest()
    assert out.summary["provenance"]["scenario"]["content"] == "data"


def test_git_commit_is_that_of_the_checkout_and_null_outside_one(tmp_path):
    assert git_commit(tmp_path) is None
    if not (REPO / ".git").exists():
        pytest.skip("not a git checkout: the source distribution has no commit to name")
    head = subprocess.run(["git", "-C", str(REPO), "rev-parse", "HEAD"], capture_output=True, text=True, check=True)
    info = git_commit(REPO)
    assert info["commit"] == head.stdout.strip() and len(info["commit"]) == 40
    assert isinstance(info["dirty"], bool)


@pytest.mark.fmu
def test_provenance_gives_each_fmu_the_sha256_of_its_file(tmp_path, gain_fmu):
    data = dict(SCENARIO, components={"c": {"model": CLOCK}, "g": {"fmu": str(gain_fmu)}})
    s = _summary(tmp_path, data)
    assert s["provenance"]["components"]["g"] == {
        "fmu": report.portable(gain_fmu, tmp_path / "o"),  # relative, or the name alone: no machine's folders
        "sha256": hashlib.sha256(Path(gain_fmu).read_bytes()).hexdigest(),
    }


def test_jsonable_gives_plain_types_and_null_for_what_json_cannot_hold(tmp_path):
    obj = {
        1: (np.float64(0.5), np.int32(3), np.bool_(True)),
        "a": np.array([1.0, np.nan, np.inf]),
        "x": -math.inf,
        "s": "text",
        "n": None,
    }
    plain = jsonable(obj)
    assert plain == {"1": [0.5, 3, True], "a": [1.0, None, None], "x": None, "s": "text", "n": None}
    assert [type(v) for v in plain["1"]] == [float, int, bool]
    write_json(tmp_path / "x.json", obj)
    assert json.loads((tmp_path / "x.json").read_text()) == plain
    assert not list(tmp_path.glob("*.partial"))
