"""A point's id covers what computes it: a changed model or table reruns the point, an unchanged one resumes.

Run in a copy of the repository's tracked files (the copy's code is what runs: the current folder comes first
on ``sys.path``), so the model file can be changed without touching the checkout.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

from fmus import model_reference

from .conftest import REPO


def _copy_tracked(dest: Path, folders: tuple[str, ...]) -> None:
    files = subprocess.run(
        ["git", "-C", str(REPO), "ls-files", "--", *folders], capture_output=True, text=True, check=True
    ).stdout.split()
    for name in files:
        (dest / name).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(REPO / name, dest / name)


def _sweep(cwd: Path) -> tuple[int, int, list[str]]:
    done = subprocess.run(
        [sys.executable, "-m", "cosim.sweep", "s.json", "--serial", "--no-plots", "--out", "results/s"],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=300,
        env={k: v for k, v in os.environ.items() if k != "PYTHONPATH"},
    )
    assert done.returncode == 0, done.stderr[-2000:]
    ran, earlier = map(int, re.search(r"\((\d+) run now, (\d+) from an earlier run\)", done.stderr).groups())
    return ran, earlier, sorted(p.stem for p in (cwd / "results" / "s" / "points").glob("*.json"))


def test_a_changed_gait_table_reruns_the_point_and_an_unchanged_code_resumes(tmp_path):
    _copy_tracked(tmp_path, ("fmus", "cosim", "pyproject.toml", "steady.json"))
    scenario = json.loads((tmp_path / "steady.json").read_text())
    for name in scenario["components"]:  # the pure models in this process: no FMU build
        spec = scenario["components"][name]
        spec.pop("fmu")
        spec["model"] = model_reference(name)
    (tmp_path / "steady.json").write_text(json.dumps(scenario))
    sweep = {"scenario": "steady.json", "variants": ["PM"], "time": {"stop": 0.2}, "events": [], "metrics": ["steps"]}
    (tmp_path / "s.json").write_text(json.dumps(sweep))

    ran, earlier, first = _sweep(tmp_path)
    assert (ran, earlier, len(first)) == (1, 0, 1)
    assert _sweep(tmp_path)[:2] == (0, 1)  # nothing changed: it resumes

    # a file that does not compute (a figure module) changes nothing either
    with open(tmp_path / "cosim" / "analysis" / "plots.py", "a", encoding="utf-8") as f:
        f.write("\n# a comment\n")
    assert _sweep(tmp_path)[:2] == (0, 1)

    # the gait table the controller reads: one frequency of it changed
    table = tmp_path / "fmus" / "controller" / "data" / "robot_table.csv"
    lines = table.read_text().splitlines()
    row = next(i for i, line in enumerate(lines) if line and not line.startswith("#") and line[0].isdigit())
    v, f, a = lines[row].split(",")
    lines[row] = f"{v},{float(f) * 1.01:g},{a}"
    table.write_text("\n".join(lines) + "\n")
    ran, earlier, second = _sweep(tmp_path)
    assert (ran, earlier) == (1, 0)
    assert len(second) == 2 and set(first) < set(second)  # a new id; the old point's file is left alone

    # the metrics' code
    with open(tmp_path / "cosim" / "analysis" / "metrics.py", "a", encoding="utf-8") as f:
        f.write("\n# a comment\n")
    assert _sweep(tmp_path)[:2] == (1, 0)

    new = json.loads((tmp_path / "results" / "s" / "points" / f"{(set(second) - set(first)).pop()}.json").read_text())
    assert re.fullmatch(r"[0-9a-f]{16}", new["code"]["key"]) and new["code"]["version"]
    assert new["code"]["parts"]["components"]["controller"].startswith("source:")
    # nothing written for sharing names this machine's folders
    for path in (tmp_path / "results" / "s").rglob("*"):
        if path.is_file():
            assert str(tmp_path) not in path.read_text(encoding="utf-8"), path
