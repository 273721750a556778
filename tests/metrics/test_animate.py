"""The animation: a GIF of a short synthetic record, the fish drawn from its points, one-line errors."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from PIL import Image

from cosim.stepping.recorder import CsvRecorder
from cosim.tools.animate import fish_outline, load_run, main, vortex_positions
from fmus.flowfield.model import FlowFieldModel, FlowFieldParameters
from fmus.plant.model import FishPlantParameters


def write_run(folder, n=41, speed=0.4):
    """A straight fish (body and tail along -x from joint 1) moving at ``speed`` for (n - 1) 10 ms steps."""
    t = np.arange(n) * 0.01
    x0 = speed * t
    p = FishPlantParameters()
    cols = {
        "time": t,
        "plant.p0x": x0,
        "plant.p0y": 0.0 * t,
        "plant.p1x": x0 - p.Ld1,
        "plant.p1y": 0.0 * t,
        "plant.p2x": x0 - p.L1 - p.Ld2,
        "plant.p2y": 0.0 * t,
    }
    rec = CsvRecorder(folder / "VMM.csv")
    rec.start(list(cols), ["s"] + ["m"] * 6)
    rec.write(np.column_stack(list(cols.values())))
    rec.close()
    scenario = {"components": {"flowfield": {"fmu": "flowfield", "start": {"kind": "karman", "y_centre": -0.15}}}}
    (folder / "karman.json").write_text(json.dumps(scenario))
    summary = {"scenario": "karman.json", "variants": {"VMM": {"overrides": {"controller.mode": "VMM"}}}}
    (folder / "summary.json").write_text(json.dumps(summary))
    return folder / "VMM.csv"


def test_gif_is_written_with_one_frame_per_step_of_the_frame_rate(tmp_path):
    csv = write_run(tmp_path)
    out = tmp_path / "fish.gif"
    assert main([str(csv), "-o", str(out), "--fps", "10", "--speedup", "0.5", "--background"]) == 0
    with Image.open(out) as im:
        assert im.format == "GIF"
        assert im.n_frames == 9  # 0.4 s of record, a frame every 0.05 s of simulated time
    # the run's flow field came from the scenario named in summary.json (a street, not still water)
    assert load_run(csv).flow == {"kind": "karman", "y_centre": -0.15}


def test_fish_outline_reaches_the_tail_tip_at_the_links_lengths():
    p = FishPlantParameters()
    theta10, theta21 = 0.3, -0.5  # body and tail angles; the links point backwards (-x) at zero angle
    j2 = np.array([-p.L1 * math.cos(theta10), -p.L1 * math.sin(theta10)])
    d2 = np.array([-math.cos(theta10 + theta21), -math.sin(theta10 + theta21)])
    pts = {
        "plant.p0x": 0.0,
        "plant.p0y": 0.0,
        "plant.p1x": j2[0] * p.Ld1 / p.L1,
        "plant.p1y": j2[1] * p.Ld1 / p.L1,
        "plant.p2x": j2[0] + p.Ld2 * d2[0],
        "plant.p2y": j2[1] + p.Ld2 * d2[1],
    }
    head, joint1, joint2, tip = fish_outline(pts, p)
    np.testing.assert_allclose(joint1, [0.0, 0.0])
    np.testing.assert_allclose(joint2, j2, atol=1e-15)
    np.testing.assert_allclose(tip, j2 + p.L2 * d2, atol=1e-15)
    assert head[0] > 0.0 and head[1] == 0.0  # the head points forward along its rail


def test_vortices_are_where_the_field_turns_around_them():
    # a small circle around each drawn vortex centre sees the circulation of its core, of the drawn sign
    flow = FlowFieldModel(FlowFieldParameters(kind="karman", y_centre=-0.15))
    t = 3.7
    vortices = vortex_positions(flow, t, -1.0, 1.0)
    assert len(vortices) >= 6
    r = 0.5 * flow.params.rc
    for xv, yv, sign in vortices:
        angles = np.linspace(0.0, 2 * math.pi, 64, endpoint=False)
        circ = 0.0
        for a in angles:
            u, v = flow.velocity(xv + r * math.cos(a), yv + r * math.sin(a), t)
            circ += (-u * math.sin(a) + v * math.cos(a)) * r * (2 * math.pi / angles.size)
        assert math.copysign(1.0, circ) == sign, (xv, yv, circ)
        # a Lamb-Oseen core holds Gamma (1 - exp(-r^2 / rc^2)) within r; the other vortices add no circulation
        assert abs(circ) == pytest.approx(flow.street.Gamma * -math.expm1(-0.25), rel=0.01)


@pytest.mark.parametrize(
    "argv, message",
    [
        (["missing.csv"], "missing.csv: no such file"),
        (["{csv}", "--fps", "0"], "--fps: expected a positive number"),
        (["{csv}", "--start", "0.3", "--stop", "0.2"], "--start/--stop: expected"),
        (["{csv}", "--bogus"], "unrecognized arguments: --bogus"),
        (["{bad}"], "expected the columns plant.p0x"),
    ],
)
def test_bad_input_is_one_line_and_exit_status_2(tmp_path, capsys, argv, message):
    csv = write_run(tmp_path)
    (tmp_path / "bad.csv").write_text("time [s],plant.x [m]\n0,0\n0.1,0.04\n")
    argv = [a.format(csv=csv, bad=tmp_path / "bad.csv") for a in argv]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("error: ") and message in err, err
    assert "Traceback" not in err
