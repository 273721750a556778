"""Helpers of the sweep tests: small sweeps of steady.json (PM, a second or two each)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture
def write_sweep(tmp_path: Path):
    """``write_sweep(content, name="s.json")`` -> a sweep file in tmp_path (the scenario: steady.json unless given)."""

    def _write(content: dict, name: str = "s.json") -> Path:
        content = {"scenario": str(REPO / "steady.json"), **content}
        path = tmp_path / name
        path.write_text(json.dumps(content), encoding="utf-8")
        return path

    return _write
