"""The table-measuring command on a tiny sweep, its coupling against a hand-written loop, and the closed loop."""

from __future__ import annotations

import math
import zipfile

import numpy as np
import pytest

from cosim.tools.robot_table import COMMAND, MEASURED, build_table, coupled_run, main, open_loop_run
from fmus.controller.model import FishControllerModel, FishControllerParameters
from fmus.controller.table import read_table_file
from fmus.plant.model import FishPlantModel


def test_robot_table_command_on_a_tiny_sweep(tmp_path):
    out = tmp_path / "table.csv"
    rc = main(
        [
            "--out",
            str(out),
            "--frequencies",
            "1.0",
            "2.0",
            "--amplitudes",
            "0.5",
            "1.0",
            "--duration",
            "3.0",
            "--transient",
            "1.0",
            "--speeds",
            "6",
        ]
    )
    assert rc == 0
    table = read_table_file(out)
    text = out.read_text()
    assert "Frequencies [Hz]: 1 2" in text and "Amplitude scales: 0.5 1" in text
    assert np.all(np.diff(table.v) > 0) and np.all(np.diff(table.f) >= 0) and np.all(np.diff(table.a) >= 0)
    assert table.v[0] > 0 and 1.0 <= table.f[0] and table.f[-1] <= 2.0


def test_open_loop_speed_rises_with_frequency():
    slow = open_loop_run(1.0, 1.0, duration=3.0, transient=1.0)
    fast = open_loop_run(2.0, 1.0, duration=3.0, transient=1.0)
    assert 0 < slow.speed < fast.speed, (slow, fast)
    assert fast.periods >= 3 and fast.power_pos >= fast.power


def test_build_table_rows_lie_on_the_measured_surface():
    fr, am = [1.0, 2.0, 3.0], [0.5, 1.0]
    v = np.array([[0.1, 0.2, 0.25], [0.12, 0.3, 0.4]])
    pw = np.array([[1.0, 2.0, 3.0], [3.0, 6.0, 9.0]])
    t = build_table(fr, am, v, pw, n_speeds=9)
    for vi, fi, ai in zip(t.v, t.f, t.a, strict=False):
        col = [np.interp(ai, am, v[:, j]) for j in range(3)]
        assert np.interp(fi, fr, col) == pytest.approx(vi, abs=1e-12)
    assert t.a[0] == 0.5  # the cheap small amplitude at low speed
    assert t.v[-1] == pytest.approx(0.4)


def _hand_coupled(frequency: float, amplitude: float, n: int, h: float = 1e-3) -> dict[str, np.ndarray]:
    """The plant and controller stepped by hand over the same Jacobi coupling: the independent reference."""
    ctl = FishControllerModel(
        FishControllerParameters(mode="PM", open_loop_frequency=frequency, open_loop_amplitude=amplitude)
    )
    fish = FishPlantModel()
    cin = {p.name: k for k, p in enumerate(FishControllerModel.INPUTS)}
    cout = {p.name: k for k, p in enumerate(FishControllerModel.OUTPUTS)}
    pin = {p.name: k for k, p in enumerate(FishPlantModel.INPUTS)}
    pout = {p.name: k for k, p in enumerate(FishPlantModel.OUTPUTS)}
    up, uc = np.zeros(len(pin)), np.zeros(len(cin))
    fish.initialize(0.0, up)
    yp = fish.outputs(up)
    for v in MEASURED:
        uc[cin[v]] = yp[pout[v]]
    ctl.initialize(0.0, uc)
    out = {k: np.empty(n) for k in ("speed", "power1", "power2", "phase")}
    for k in range(n):
        yc = ctl.outputs(uc)
        for v in COMMAND:
            up[pin[v]] = yc[cout[v]]
        yp = fish.outputs(up)
        for v in ("speed", "power1", "power2"):
            out[v][k] = yp[pout[v]]
        out["phase"][k] = yc[cout["phase"]]
        ctl.step(k * h, h, uc.copy())
        fish.step(k * h, h, up.copy())
        yp = fish.outputs(up)
        for v in MEASURED:
            uc[cin[v]] = yp[pout[v]]
    return out


def test_the_master_couples_the_models_as_the_hand_written_loop_does():
    n = 400
    ref = _hand_coupled(2.0, 1.0, n)
    cols = coupled_run((n - 1) * 1e-3, controller={"v_ref": 0.0, "open_loop_frequency": 2.0, "mode": "PM"})
    assert cols["time"].size == n
    for name, col in (("speed", "plant.speed"), ("phase", "controller.phase")):
        np.testing.assert_array_equal(cols[col], ref[name], err_msg=name)
    # the torques (and powers) before the first step are those of the command at its start (a sample in the
    # transient, which the table leaves out); after it, those at the end of the step, in both
    for name in ("power1", "power2"):
        np.testing.assert_array_equal(cols[f"plant.{name}"][1:], ref[name][1:], err_msg=name)
    assert np.ptp(ref["speed"]) > 0.01 and math.isfinite(ref["power1"].sum())


@pytest.mark.fmu
def test_the_table_tool_is_not_shipped_in_the_controller_fmu(build_fmu):
    names = zipfile.ZipFile(build_fmu("controller")).namelist()
    assert any(n.endswith("controller/table.py") for n in names) and any(n.endswith("robot_table.csv") for n in names)
    assert not [n for n in names if n.endswith("robot_table.py")], names


@pytest.mark.slow
@pytest.mark.parametrize("mode", ["PM", "VMM"])
def test_closed_loop_reaches_the_set_speed_on_the_plant(mode):
    cols = coupled_run(8.0, controller={"mode": mode, "v_ref": 0.4})
    speed, phase = cols["plant.speed"], cols["controller.phase"]
    # mean over the whole tail beats of the last 3 s
    last = phase >= phase[-3000]
    k0, k1 = np.ceil(phase[last][0] / (2 * np.pi)), np.floor(phase[-1] / (2 * np.pi))
    m = (phase >= 2 * np.pi * k0) & (phase < 2 * np.pi * k1)
    assert speed[m].mean() == pytest.approx(0.4, abs=0.01), f"{mode}: mean speed {speed[m].mean():.4f} m/s"


def test_update_committed_replaces_the_shipped_table_of_the_plant_measured(capsys):
    """--update-committed on a plant configuration without a shipped table is refused before any run (it
    replaced the drag plant's table whatever --plant said); each shipped table names the plant it is measured on."""
    from cosim.tools.robot_table import SHIPPED_TABLES
    from fmus.controller.table import ROBOT_REACTIVE_TABLE, ROBOT_TABLE

    assert dict((path, dict(plant)) for path, plant in SHIPPED_TABLES) == {
        ROBOT_TABLE: {},
        ROBOT_REACTIVE_TABLE: {"hydrodynamics": "reactive", "head_motion": "free"},
    }
    for path, plant in SHIPPED_TABLES:  # its header records the configuration it was measured on
        header = "".join(line for line in path.read_text().splitlines(keepends=True) if line.startswith("#"))
        assert all(f"{name} = {value!r}" in header for name, value in plant), path
    before = ROBOT_TABLE.read_bytes()
    assert main(["--update-committed", "--plant", "hydrodynamics=reactive"]) == 2
    assert "no shipped table is measured on --plant hydrodynamics=reactive" in capsys.readouterr().err
    assert ROBOT_TABLE.read_bytes() == before


def _rest_scale(f: float, a: float) -> float:
    """a |d(j 2 pi f)| with d(s) = 1 / (0.1 s + 1) (Eq. 25, tau_ed = 0.1 s): written here from the equation."""
    return a / math.sqrt(1.0 + (2 * math.pi * f * 0.1) ** 2)


def _header_surface(text: str, title: str) -> np.ndarray:
    """The rows ``  a = ...: x x - x`` under a header line starting with ``title`` ('-' -> NaN)."""
    lines = [line.lstrip("# ") for line in text.splitlines() if line.startswith("#")]
    k = next(i for i, line in enumerate(lines) if line.startswith(title))
    rows = []
    for line in lines[k + 1 :]:
        if not line.startswith("a = "):
            break
        rows.append([math.nan if c == "-" else float(c) for c in line.split(":", 1)[1].split()])
    return np.array(rows)


def test_shipped_tables_drive_joint_2_within_the_rest_angle_bound():
    """Every row of each shipped table keeps the rest-angle amplitude scale a |d(j 2 pi f)| within 1.5 (joint 2
    driven within 1.5 A2 = 87 deg); where the header records the realised joint-2 amplitude, every row's
    (bilinear on the measured nodes, all of them run) is below 90 deg."""
    from cosim.tools.robot_table import SHIPPED_TABLES, TAIL_SURFACE
    from fmus.controller.table import ROBOT_REACTIVE_TABLE

    assert FishControllerParameters().tau_ed == 0.1 and FishControllerParameters().filter_placement == "reference"
    for path, _ in SHIPPED_TABLES:
        table = read_table_file(path)
        scale = [_rest_scale(f, a) for f, a in zip(table.f, table.a, strict=True)]
        assert max(scale) <= 1.5 + 1e-9, (path, max(scale))
        text = path.read_text()
        if TAIL_SURFACE not in text:
            continue
        fr = [float(x) for x in text.split("Frequencies [Hz]:")[1].splitlines()[0].split()]
        am = [float(x) for x in text.split("Amplitude scales:")[1].splitlines()[0].split()]
        tail = _header_surface(text, TAIL_SURFACE)
        assert tail.shape == (len(am), len(fr)) and np.nanmax(tail) < 90.0
        for f, a in zip(table.f, table.a, strict=True):
            i = min(np.searchsorted(am, a, side="right") - 1, len(am) - 2)
            j = min(np.searchsorted(fr, f, side="right") - 1, len(fr) - 2)
            corners = tail[i : i + 2, j : j + 2]
            assert not np.isnan(corners).any(), (path, f, a)  # the row rests on nodes that were run
            assert corners.max() < 90.0, (path, f, a, corners)
    assert TAIL_SURFACE in ROBOT_REACTIVE_TABLE.read_text()  # measured with the bound: its rows were checked
    # the bound lets the reactive table past the old cap a <= 1.5 where d(s) lowers the rest angle
    assert read_table_file(ROBOT_REACTIVE_TABLE).a.max() > 1.5


def test_the_sweep_does_not_run_gaits_beyond_the_rest_angle_bound(tmp_path):
    out = tmp_path / "table.csv"
    args = ["--out", str(out), "--frequencies", "1.0", "2.0", "3.0", "--amplitudes", "1.0", "2.0"]
    assert main([*args, "--duration", "3.0", "--transient", "1.0", "--speeds", "6"]) == 0
    text = out.read_text()
    assert _rest_scale(1.0, 2.0) > 1.5 > _rest_scale(2.0, 2.0)
    speed = _header_surface(text, "Measured mean speed")
    assert np.isnan(speed[1, 0]) and not np.isnan(np.delete(speed.ravel(), 3)).any()
    table = read_table_file(out)
    assert all(_rest_scale(f, a) <= 1.5 + 1e-9 for f, a in zip(table.f, table.a, strict=True))
    assert table.a.max() > 1.5  # the gait past the old cap, at the frequency where its rest angle keeps the bound
