"""One command line for every tool: the ``robofish`` dispatcher, the shared parser, signal handler and exit statuses."""

from __future__ import annotations

import ast
import importlib
import re
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

from cosim.console import cli
from cosim.console.cli import COMMANDS, Exit
from cosim.old_paths import OLD_PATHS

REPO = Path(__file__).resolve().parents[2]


def test_the_console_script_is_the_dispatcher():
    scripts = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]["scripts"]
    assert scripts == {"robofish": "cosim.console.cli:main"}
    for name, (module, _what) in COMMANDS.items():
        assert callable(importlib.import_module(module).main), name


@pytest.mark.parametrize("name", list(COMMANDS))
def test_every_command_refuses_a_bad_option_in_one_line_naming_itself(name, capsys):
    assert cli.main([name, "--no-such-option"]) == Exit.BAD_INPUT
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("error: "), err
    # argparse names the missing positional argument first where there is one, else the unknown option
    assert re.search(rf"(--no-such-option|are required: [\w, ]+) \(see robofish {name} --help\)$", err), err


def test_the_python_m_form_names_itself_and_robofish_master_is_run(capsys):
    from cosim.simulation import master

    assert master.main(["--stop", "x", "steady.json"]) == Exit.BAD_INPUT
    assert "(see python -m cosim.master --help)" in capsys.readouterr().err
    assert cli.main(["master", "steady.json", "--check"]) == Exit.OK
    assert "steady.json: valid" in capsys.readouterr().err


def test_no_command_an_unknown_one_and_help(capsys):
    assert cli.main([]) == Exit.BAD_INPUT
    assert "usage: robofish COMMAND" in capsys.readouterr().err
    assert cli.main(["nope"]) == Exit.BAD_INPUT
    assert capsys.readouterr().err.startswith("error: unknown command 'nope'; expected one of run, sweep")
    assert cli.main(["--help"]) == Exit.OK
    out = capsys.readouterr().out
    assert all(f"  {name} " in out for name in COMMANDS) and "143 terminated" in out


def test_robofish_runs_as_a_module_with_the_tools_prog():
    done = subprocess.run(
        [sys.executable, "-m", "cosim.cli", "ssp", "export"], cwd=REPO, capture_output=True, text=True, timeout=120
    )
    assert done.returncode == 2
    assert done.stderr.strip() == (
        "error: the following arguments are required: scenario (see robofish ssp export --help)"
    )


def _tool_modules() -> list[Path]:
    # a command's documented module path may be an old flat one (cosim.old_paths): the file is at the new path
    return [REPO / (OLD_PATHS.get(m, m).replace(".", "/") + ".py") for m, _ in COMMANDS.values()]


def _main_returns(path: Path) -> set[int]:
    tree = ast.parse(path.read_text())
    found = set()
    for fn in (n for n in tree.body if isinstance(n, ast.FunctionDef) and n.name in ("main", "_main")):
        for node in ast.walk(fn):
            if isinstance(node, ast.Return) and isinstance(node.value, ast.Constant):
                found.add(node.value.value)
    return found


def test_every_tool_exits_with_a_status_of_the_one_table():
    for path in _tool_modules():
        assert _main_returns(path) <= {int(e) for e in Exit}, path.name


def test_one_parser_and_one_signal_handler_in_the_master():
    """No other ArgumentParser (subclass or instance) and no other handler than ignoring a signal."""
    offending = []
    for path in sorted((REPO / "cosim").rglob("*.py")):
        if path.name == "cli.py":
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            text = ast.unparse(node)
            if isinstance(node, ast.ClassDef) and any("ArgumentParser" in ast.unparse(b) for b in node.bases):
                offending.append(f"{path.name}:{node.lineno}: class {node.name}")
            elif isinstance(node, ast.Call) and re.fullmatch(r"(argparse\.)?ArgumentParser", ast.unparse(node.func)):
                offending.append(f"{path.name}:{node.lineno}: {text}")
            elif isinstance(node, ast.Call) and ast.unparse(node.func) == "signal.signal":
                if ast.unparse(node.args[1]) not in ("signal.SIG_IGN", "previous", "old"):
                    offending.append(f"{path.name}:{node.lineno}: {text}")
    assert offending == []


def test_the_exit_statuses_are_documented_as_the_table_says():
    doc = (REPO / "docs" / "cli.md").read_text()
    rows = dict(re.findall(r"^\| (\d+) \| `(\w+)` \|", doc, re.M))
    assert rows == {str(int(e)): e.name for e in Exit}
    for name, (module, _) in COMMANDS.items():
        assert f"| `robofish {name}` | `python -m {module}` |" in doc, name
