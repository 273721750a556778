"""The README's commands work as written, and CI runs the README's test command."""

from __future__ import annotations

import os
import re
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
README = (REPO / "README.md").read_text()


def _console_lines() -> list[str]:
    blocks = re.findall(r"```console\n(.*?)```", README, flags=re.S)
    return [line.split("#")[0].strip() for block in blocks for line in block.splitlines() if line.strip()]


def test_the_two_commands_are_there_and_ci_runs_the_test_command():
    lines = _console_lines()
    assert "pip install -e . && python -m cosim.master steady.json" in lines
    test_command = "pip install -e '.[test]' && python -m pytest"
    assert test_command in lines
    assert test_command in (REPO / ".ci" / "run").read_text().splitlines()


#: The quick form each long README command runs in, in the test (the same command, on less work).
QUICK = (
    ("--stop 5", "--stop 1"),
    ("--start 12 --stop 18", "--start 0.2 --stop 0.6 --fps 5"),
    (
        "python -m cosim.robot_table",
        "python -m cosim.robot_table --frequencies 1 2 --amplitudes 0.5 1 --duration 3 --transient 1 --speeds 6",
    ),
    ("python -m cosim.gait_map", "python -m cosim.gait_map --a1 0.3144 --ratios 2 3.22 --phis -120 -90 --steps 16"),
    ("python -m cosim.study", "python -m cosim.study --reduced"),
    # in this process: the local cluster's start and its numbers are tests/sweep/test_cluster.py's
    (
        "python -m cosim.sweep sweeps/example_steady_K2.json",
        "python -m cosim.sweep sweeps/example_steady_K2.json --serial",
    ),
)


def _quick(command: str) -> str | None:
    """The form the test runs a README command in, or None for those it does not run (pip, the test suite)."""
    command = command.split("&&")[-1].strip()
    if not command.startswith("python -m") or command.startswith("python -m pytest"):
        return None
    for long, short in QUICK:
        found = command.startswith(long) if long.startswith("python") else f" {long}" in command
        if found and short not in command:
            command = command.replace(long, short, 1)
    if command.startswith("python -m cosim.master") and "--stop" not in command and "--check" not in command:
        scenario = Path(shlex.split(command)[3]).stem  # a whole run: its first second, where the whole run goes
        command += f" --stop 1 --out results/{scenario}"
    return command


def _copy_tracked_files(dest: Path) -> None:
    """A fresh copy of the repository as a clone has it: the tracked files (as they are now), in a new git
    repository with one commit, so that what a command writes shows in ``git status``."""
    names = (
        subprocess.run(["git", "-C", str(REPO), "ls-files", "-z"], capture_output=True, check=True)
        .stdout.decode()
        .split("\0")
    )
    for name in filter(None, names):
        if (REPO / name).is_file():
            (dest / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(REPO / name, dest / name)
    git = ["git", "-C", str(dest), "-c", "user.name=t", "-c", "user.email=t@t"]
    for args in (["init", "-q"], ["add", "-A"], ["commit", "-q", "-m", "copy"]):
        subprocess.run(git + args, check=True, capture_output=True)


@pytest.mark.fmu
@pytest.mark.slow
def test_every_readme_command_runs_in_a_fresh_copy_and_leaves_git_status_clean(tmp_path, fmu_dir):
    commands = list(dict.fromkeys(q for q in map(_quick, _console_lines()) if q))
    assert len(commands) >= 12, commands
    clone = tmp_path / "clone"
    _copy_tracked_files(clone)
    # the FMUs are those of the test session (the copy's sources are the same: no rebuild)
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    env["ROBOFISH_FMU_DIR"] = str(fmu_dir)
    for command in commands:
        argv = [sys.executable if a == "python" else a for a in shlex.split(command)]
        done = subprocess.run(argv, cwd=clone, env=env, capture_output=True, text=True, timeout=600)
        assert done.returncode == 0, f"{command}\n{done.stdout[-2000:]}\n{done.stderr[-2000:]}"
        assert "Traceback" not in done.stderr, f"{command}\n{done.stderr[-2000:]}"
        status = subprocess.run(["git", "-C", str(clone), "status", "--porcelain"], capture_output=True, text=True)
        assert status.stdout == "", f"{command} changed the tracked tree:\n{status.stdout}"
    results = clone / "results"
    # a shortened or one-variant run in a folder of its own, named by what was run
    assert (results / "steady_VMM_to1s" / "VMM.csv").is_file() and (results / "steady" / "PM.csv").is_file()
    assert (results / "karman" / "VMM_animation.gif").is_file()
    assert (results / "study_reduced" / "tables.md").is_file()
    # a log holds what the FMUs said (each logs its configuration once): never an empty file beside the CSVs
    assert [p for p in results.rglob("*.log") if p.stat().st_size == 0] == [], "no empty log files beside the CSVs"


@pytest.mark.parametrize(
    "module",
    sorted({shlex.split(q)[2] for q in map(_quick, _console_lines()) if q}),
)
def test_help_texts_have_no_markup(module):
    done = subprocess.run([sys.executable, "-m", module, "--help"], capture_output=True, text=True, cwd=REPO)
    assert done.returncode == 0, done.stderr
    for mark in ("``", ":func:", ":mod:", ":class:", ":data:", ":meth:"):
        assert mark not in done.stdout, f"python -m {module} --help shows {mark!r}"


def _what_is_where() -> str:
    return README.split("## What is where", 1)[1].split("\n## ", 1)[0]


def test_what_is_where_names_every_module_of_the_master_and_every_folder():
    table = _what_is_where()
    rows = table.splitlines()
    cosim = REPO / "cosim"
    for package in sorted(p for p in cosim.iterdir() if (p / "__init__.py").is_file()):  # each in its own row
        row = next((r for r in rows if r.startswith(f"| `cosim/{package.name}/`")), "")
        modules = sorted(p.name for p in package.glob("*.py") if p.name != "__init__.py")
        assert row and [m for m in modules if f"`{m}`" not in row] == [], package.name
    modules = sorted(p.name for p in cosim.glob("*.py") if p.name not in ("__init__.py", "__main__.py"))
    assert [m for m in modules if f"`{m}`" not in table] == []
    folders = sorted(
        p.name
        for p in REPO.iterdir()
        if p.is_dir() and not p.name.startswith(".") and p.name != "build" and not p.name.endswith(".egg-info")
    )
    assert [f for f in folders if f"`{f}/" not in table and f"`{f}`" not in table] == []
    components = [p.name for p in (REPO / "fmus").iterdir() if (p / "fmu.py").is_file()]
    assert all(f"`fmus/{c}`" in table for c in components), components
