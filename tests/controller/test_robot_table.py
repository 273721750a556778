"""The table-measuring command on a tiny sweep, and the closed loop on the plant model."""

from __future__ import annotations

import numpy as np
import pytest

from cosim.robot_table import build_table, main, open_loop_run
from fmus.controller.table import read_table_file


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


@pytest.mark.slow
@pytest.mark.parametrize("mode", ["PM", "VMM"])
def test_closed_loop_reaches_the_set_speed_on_the_plant(mode):
    from fmus.controller.model import FishControllerModel, FishControllerParameters
    from fmus.plant.model import FishPlantModel

    h = 1e-3
    ctl, fish = FishControllerModel(FishControllerParameters(mode=mode)), FishPlantModel()
    from cosim.robot_table import _CMD_IN, _CMD_OUT, _MEASURED, _PHASE, _SPEED

    up = fish.default_inputs()
    fish.initialize(0.0, up)
    yp = fish.outputs(up)
    uc = np.array([0.4, *yp[_MEASURED]])
    ctl.initialize(0.0, uc)
    n = 8000
    speed, phase = np.empty(n), np.empty(n)
    for k in range(n):
        uc[1:] = yp[_MEASURED]
        yc = ctl.outputs(uc)
        up[_CMD_IN] = yc[_CMD_OUT]
        speed[k], phase[k] = yp[_SPEED], yc[_PHASE]
        ctl.step(k * h, h, uc)
        fish.step(k * h, h, up)
        yp = fish.outputs(up)
    # mean over the whole tail beats of the last 3 s
    last = phase >= phase[n - 3000]
    k0, k1 = np.ceil(phase[last][0] / (2 * np.pi)), np.floor(phase[-1] / (2 * np.pi))
    m = (phase >= 2 * np.pi * k0) & (phase < 2 * np.pi * k1)
    assert speed[m].mean() == pytest.approx(0.4, abs=0.01), f"{mode}: mean speed {speed[m].mean():.4f} m/s"
