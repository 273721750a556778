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


def _runnable(command: str) -> bool:
    return command.startswith("python -m") and (
        "--check" in command or "--stop" in command or "fmus.build" in command or "cosim.ssp export" in command
    )


@pytest.mark.fmu
@pytest.mark.slow
@pytest.mark.parametrize("command", [c for c in _console_lines() if _runnable(c)])
def test_readme_command_runs(command, tmp_path, fmu_dir):
    # run where a user would, with the scenarios beside it; FMUs go to the test session's folder
    for scenario in ("steady.json", "karman.json"):
        shutil.copy(REPO / scenario, tmp_path / scenario)
    # this checkout's code, also where the installed package is another checkout's (PYTHONPATH first)
    path = os.pathsep.join([str(REPO), os.environ.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    env = {**os.environ, "ROBOFISH_FMU_DIR": str(fmu_dir / "readme"), "PYTHONPATH": path}

    def run(command: str) -> subprocess.CompletedProcess:
        argv = [sys.executable if a == "python" else a for a in shlex.split(command)]
        done = subprocess.run(argv, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300)
        assert done.returncode == 0, f"{command}\n{done.stdout[-2000:]}\n{done.stderr[-2000:]}"
        return done

    args = shlex.split(command)
    archive = next((a for i, a in enumerate(args) if a.endswith(".ssp") and args[i - 1] != "-m"), None)
    if archive and "cosim.ssp export" not in command:  # the archive the README's export command writes
        run(next(c for c in _console_lines() if "cosim.ssp export" in c and f" {archive}" in c))
    if "cosim.animate" in command:  # the recorded run it draws, up to the command's --stop
        run(f"python -m cosim.master karman.json --variant VMM --stop {args[args.index('--stop') + 1]}")
    done = run(command)
    if "cosim.animate" in command:
        assert (tmp_path / "results" / "karman" / "VMM.gif").is_file()
    elif "--stop" in command and archive:
        assert (tmp_path / "results" / Path(archive).stem / "PM.csv").is_file()
        assert "mean speed [m/s]" in done.stdout
    elif "--stop" in command:
        assert (tmp_path / "results" / "steady" / "VMM.csv").is_file()
        assert "mean speed [m/s]" in done.stdout
    if "cosim.ssp export" in command:
        assert (tmp_path / archive).is_file()


def _what_is_where() -> str:
    return README.split("## What is where", 1)[1].split("\n## ", 1)[0]


def test_what_is_where_names_every_module_of_the_master_and_every_folder():
    table = _what_is_where()
    modules = sorted(p.name for p in (REPO / "cosim").glob("*.py") if p.name not in ("__init__.py", "__main__.py"))
    assert [m for m in modules if f"`{m}`" not in table] == []
    folders = sorted(
        p.name for p in REPO.iterdir() if p.is_dir() and not p.name.startswith(".") and p.name not in ("build",)
    )
    assert [f for f in folders if f"`{f}/" not in table and f"`{f}`" not in table] == []
    components = [p.name for p in (REPO / "fmus").iterdir() if (p / "fmu.py").is_file()]
    assert all(f"`fmus/{c}`" in table for c in components), components
