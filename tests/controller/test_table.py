"""The gait tables: the biological default against its formulas, the robot file against its rows."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fmus.controller.model import FishControllerParameters, make_table
from fmus.controller.table import ROBOT_TABLE, LookupTable, read_table_file


def _tip_excursion(a, p, n=20000):
    ph = np.linspace(0, 2 * math.pi, n)
    t1 = a * p.A1 * np.sin(ph)
    t2 = a * p.A2 * np.sin(ph + p.phi)
    y = p.L1 * np.sin(t1) + p.L2 * np.sin(t1 + t2)
    return y.max() - y.min()


def test_bio_table_is_bainbridge_with_strouhal_amplitude():
    p = FishControllerParameters(table="bio")
    table = make_table(p)
    for U, f_expected in ((0.4, 2.2222222), (0.5, 2.4444444)):  # the note's 60 cm fish
        f, a = table(U)
        assert f == pytest.approx(f_expected, rel=1e-6)
        assert 100 * U == pytest.approx(100 * p.body_length * (3 * f - 4) / 4, rel=1e-9)
        # amplitude scale: the tail tip sweeps A_pp = St U / f (independent sampling of Eq. 2)
        assert _tip_excursion(a, p) == pytest.approx(p.strouhal * U / f, rel=2e-3)


def test_tables_are_monotone():
    for name in ("bio", "robot"):
        t = make_table(FishControllerParameters(table=name))
        assert np.all(np.diff(t.v) > 0) and np.all(np.diff(t.f) >= 0) and np.all(np.diff(t.a) >= 0), name
        vs = np.linspace(t.v_min - 0.1, t.v_max + 0.1, 500)
        fa = np.array([t(v) for v in vs])
        assert np.all(np.diff(fa[:, 0]) >= 0) and np.all(np.diff(fa[:, 1]) >= 0), name


def test_robot_table_reproduces_its_file_rows():
    lines = [ln for ln in ROBOT_TABLE.read_text().splitlines() if ln and not ln.startswith("#")]
    assert lines[0] == "v_cmd_m_per_s,frequency_Hz,amplitude_1"
    data = np.array([[float(c) for c in ln.split(",")] for ln in lines[1:]])
    t = read_table_file(ROBOT_TABLE)
    for v, f, a in data:
        assert t(v) == (pytest.approx(f, abs=0), pytest.approx(a, abs=0))
    # linear between rows, clamped outside
    v0, v1 = data[0, 0], data[1, 0]
    f_mid, a_mid = t(0.5 * (v0 + v1))
    assert f_mid == pytest.approx(0.5 * (data[0, 1] + data[1, 1]))
    assert t(v0 - 1.0) == (data[0, 1], data[0, 2]) and t(data[-1, 0] + 1.0) == (data[-1, 1], data[-1, 2])
    header = ROBOT_TABLE.read_text()
    assert "python -m cosim.robot_table" in header and "Measured mean speed" in header


def test_table_rejects_bad_rows(tmp_path):
    bad = tmp_path / "bad.csv"
    bad.write_text("# decreasing frequency\n0.1,2.0,1.0\n0.2,1.5,1.0\n")
    with pytest.raises(ValueError, match="non-decreasing frequencies"):
        read_table_file(bad)
    with pytest.raises(ValueError, match="strictly increasing v_cmd"):
        LookupTable([0.1, 0.1], [1, 2], [1, 1])
