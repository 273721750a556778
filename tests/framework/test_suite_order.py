"""The suite's longest tests, run first (tests/conftest.py LONGEST_FIRST), are tests that exist: a renamed one
would silently fall back into the collection order."""

from __future__ import annotations

import ast
from pathlib import Path

from tests.conftest import LONGEST_FIRST

REPO = Path(__file__).resolve().parents[2]


def test_every_test_named_to_run_first_exists():
    for nodeid in LONGEST_FIRST:
        path, name = nodeid.split("::")
        tree = ast.parse((REPO / path).read_text())
        names = {n.name for n in ast.walk(tree) if isinstance(n, ast.FunctionDef)}
        assert name in names, nodeid
