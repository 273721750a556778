"""The flat module paths of the previous release still work: as the same module objects, and under ``python -m``."""

from __future__ import annotations

import importlib
import subprocess
import sys
from pathlib import Path

import pytest

from cosim.old_paths import OLD_PATHS

REPO = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize("old", sorted(OLD_PATHS))
def test_an_old_path_is_the_module_at_its_new_path(old):
    new = OLD_PATHS[old]
    module = importlib.import_module(old)
    assert module is importlib.import_module(new) is sys.modules[old] is sys.modules[new]
    assert module.__name__ == module.__spec__.name == new  # the module keeps its own name and spec
    assert module.__file__ == str(REPO / (new.replace(".", "/") + ".py"))
    assert not (REPO / (old.replace(".", "/") + ".py")).exists()  # no file at the old path: git sees renames


def test_a_monkeypatch_through_an_old_path_is_seen_through_the_new(monkeypatch):
    import cosim.stepping.algorithm

    monkeypatch.setattr("cosim.algorithm.derive_order", "patched")
    assert cosim.stepping.algorithm.derive_order == "patched"
    monkeypatch.setattr(importlib.import_module("cosim.algorithm"), "simulate", "patched too")
    assert cosim.stepping.algorithm.simulate == "patched too"


def test_an_old_path_that_is_no_module_of_ours_is_not_found():
    with pytest.raises(ModuleNotFoundError):
        importlib.import_module("cosim.no_such_module")


@pytest.mark.parametrize("old", ["cosim.master", "cosim.sweep"])
def test_python_m_an_old_path_runs_the_new_main(old):
    done = subprocess.run([sys.executable, "-m", old, "--help"], cwd=REPO, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stdout.startswith(f"usage: python -m {old} ")
