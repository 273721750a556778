"""The best-shape gait table: its declared shape, the controller's check of it, the command that measures it."""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np
import pytest

from cosim.tools.robot_table import main as robot_table_main
from fmus.controller.model import FishControllerParameters, make_table
from fmus.controller.table import BEST_SHAPE_TABLE, ROBOT_TABLE, read_table_file, write_table_file

REPO = Path(__file__).resolve().parents[2]
#: The shape the shipped best_shape table was measured for (A1 [rad], A2 [rad], phi [rad]).
BEST = {"A1": 0.3144, "A2": 0.6681, "phi": -2.2471}


def test_shipped_table_declares_the_gait_maps_best_shape():
    """The table's shape is the map's best at the table's A1 (results/gait_map/best.csv), to its rounding."""
    table = read_table_file(BEST_SHAPE_TABLE)
    assert table.shape == (BEST["A1"], BEST["A2"], BEST["phi"])
    with open(REPO / "results" / "gait_map" / "best.csv") as fh:
        rows = list(csv.DictReader(line for line in fh if not line.startswith("#")))
    best = rows[1]  # per A1: the Eq. 2 shape, then the best; the table's A1 first
    assert float(best["a1_rad"]) == BEST["A1"]
    assert float(best["a2_rad"]) == pytest.approx(BEST["A2"], abs=5e-5)
    assert math.radians(float(best["phi_deg"])) == pytest.approx(BEST["phi"], abs=5e-5)
    assert np.all(np.diff(table.v) > 0) and np.all(np.diff(table.f) >= 0) and np.all(np.diff(table.a) >= 0)
    assert table.v[0] <= 0.4 and table.v[-1] >= 0.5  # the set speeds of steady.json are inside it


def test_controller_takes_the_table_with_its_shape_only():
    table = make_table(FishControllerParameters(table="best_shape", **BEST))
    assert table.shape == (BEST["A1"], BEST["A2"], BEST["phi"])
    with pytest.raises(
        ValueError,
        match=r"table 'best_shape': measured for A1 = 0.3144, A2 = 0.6681, phi = -2.2471 "
        r"rad; expected the controller's A1, A2, phi to match \(got 0.3144, 1.0123, -1.5707",
    ):
        make_table(FishControllerParameters(table="best_shape"))


def test_tables_without_a_shape_line_are_not_checked():
    """The robot table declares no shape: any A2, phi may use it (as before)."""
    assert read_table_file(ROBOT_TABLE).shape is None
    assert make_table(FishControllerParameters(table="robot", A2=0.5, phi=-2.0)).shape is None


def test_shape_line_round_trip(tmp_path):
    path = write_table_file(tmp_path / "t.csv", [0.1, 0.2], [1.0, 2.0], [0.5, 1.0], ["a table"], shape=(0.1, 0.3, -2.0))
    t = read_table_file(path)
    assert t.shape == (0.1, 0.3, -2.0) and t(0.15) == (1.5, 0.75)
    bad = tmp_path / "bad.csv"
    bad.write_text(path.read_text().replace("A2 = 0.3 rad", "A2 = x rad"))
    with pytest.raises(ValueError, match="expected three numbers in the gait shape"):
        read_table_file(bad)


def test_robot_table_command_measures_a_given_shape(tmp_path):
    """``--shape`` sweeps with that shape (other speeds than the default shape's) and writes the shape line."""
    args = ["--frequencies", "1.0", "2.0", "--amplitudes", "0.5", "1.0", "--duration", "2.5", "--transient", "0.5"]
    assert robot_table_main([*args, "--out", str(tmp_path / "best.csv"), "--shape", "0.3144", "0.6681", "-2.2471"]) == 0
    assert robot_table_main([*args, "--out", str(tmp_path / "eq2.csv")]) == 0
    best, eq2 = read_table_file(tmp_path / "best.csv"), read_table_file(tmp_path / "eq2.csv")
    assert best.shape == (0.3144, 0.6681, -2.2471) and eq2.shape is None
    assert "A2 = 0.6681 rad, phi = -2.2471 rad" in (tmp_path / "best.csv").read_text()
    assert not np.allclose(best.v[-1], eq2.v[-1], rtol=1e-3)


def test_robot_table_command_rejects_a_bad_shape(tmp_path, capsys):
    assert robot_table_main(["--out", str(tmp_path / "t.csv"), "--shape", "0.3", "-1", "0"]) == 2
    err = capsys.readouterr().err.strip()
    assert err == "error: --shape: A2: expected >= 0 rad, got -1.0"


@pytest.mark.fmu
def test_best_shape_scenario_validates(build_fmu, fmu_dir, capsys):
    """steady_best_shape.json passes both validation passes with our FMUs (the shape check included)."""
    from cosim.simulation.master import main as master_main

    for component in ("plant", "controller", "flowfield"):
        build_fmu(component)
    assert master_main([str(REPO / "steady_best_shape.json"), "--check", "--fmu-dir", str(fmu_dir)]) == 0, (
        capsys.readouterr().err
    )
