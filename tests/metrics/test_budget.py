"""Settled steady windows, the new per-segment measures and the power budget."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from cosim.analysis.metrics import SETTLE_PERIODS, SETTLE_TOLERANCE, compute_metrics, read_csv
from cosim.inputs.scenario import scenario_document
from cosim.simulation.master import run_scenario
from fmus.plant.model import FishPlantParameters

from .test_metrics import base_table, ripple, run

REPO = Path(__file__).resolve().parents[2]


def test_window_starts_where_the_speed_settles():
    # v = v_ref (1 - d e^(-t/T)): the mean over the period [t_k, t_k + P] falls short of v_ref by
    # d e^(-t_k/T) (T/P)(1 - e^(-P/T)); the first period within 2 % is the settling instant (monotone approach)
    f, T, d, v_ref, stop = 2.0, 2.0, 0.5, 0.4, 20.0
    t, fv, ph = run(stop, f)
    table = base_table(t, fv, ph, **{"plant.speed": v_ref * (1 - d * np.exp(-t / T)) + 0.01 * ripple(ph)})
    seg = compute_metrics(table, [{"start": 0.0, "stop": stop, "v_ref": v_ref}])["segments"][0]
    P = 1 / f
    starts = np.arange(0.0, stop - P + 1e-9, P)
    short = d * np.exp(-starts / T) * (T / P) * (1 - np.exp(-P / T))
    expected = starts[np.nonzero(short <= SETTLE_TOLERANCE)[0][0]]
    assert expected > 0.1 * stop, "the oracle must lie past the floor for this test"
    assert seg["settled_at"] == pytest.approx(expected, abs=1e-9)
    assert seg["window_rule"] == "settled"
    assert seg["window"][0] == pytest.approx(expected, abs=1e-9)
    assert seg["window"][1] == pytest.approx(stop, abs=1e-9)
    assert seg["periods_used"] == round((stop - expected) * f)


def test_a_speed_that_never_settles_keeps_the_latter_half_and_says_why():
    # the beat-mean speed swings by +-10 % (vortex encounters every 2.4 s): never 5 beats within 2 %
    f, v_ref, stop = 2.0, 0.4, 15.0
    t, fv, ph = run(stop, f)
    table = base_table(t, fv, ph, **{"plant.speed": v_ref * (1 + 0.1 * np.sin(2 * math.pi * t / 2.4))})
    seg = compute_metrics(table, [{"start": 0.0, "stop": stop, "v_ref": v_ref}])["segments"][0]
    assert seg["settled_at"] is None and seg["window_rule"] == "latter half"
    assert f"{SETTLE_PERIODS} consecutive" in seg["reasons"]["settled_at"]
    assert seg["window"][0] == pytest.approx(7.5, abs=1e-9)


def test_a_short_excursion_inside_the_band_does_not_count_as_settled():
    # the speed passes through the band for 3 beats (overshoot), leaves it, and settles for good from 10 s
    f, v_ref, stop = 2.0, 0.5, 20.0
    t, fv, ph = run(stop, f)
    v = np.where(t < 4.0, 0.3, np.where(t < 5.5, v_ref, np.where(t < 10.0, 0.6, v_ref)))
    seg = compute_metrics(base_table(t, fv, ph, **{"plant.speed": v}), [{"start": 0.0, "stop": stop, "v_ref": v_ref}])[
        "segments"
    ][0]
    assert seg["settled_at"] == pytest.approx(10.0, abs=1e-9)


@pytest.mark.slow
def test_power_budget_closes_on_a_real_run_in_the_street(tmp_path):
    data = scenario_document(REPO / "karman.json")  # with the base scenario it extends merged in
    data["time"]["stop"] = 4.0
    data["events"] = []
    for comp, spec in data["components"].items():
        spec.pop("fmu")
        spec["model"] = {
            "plant": "fmus.plant.model:FishPlantModel",
            "controller": "fmus.controller.model:FishControllerModel",
            "flowfield": "fmus.flowfield.model:FlowFieldModel",
        }[comp]
    out = run_scenario(REPO / "karman.json", out=tmp_path, data=data, variants=["VMM"], plots=False)
    assert out.ok
    seg = out.summary["variants"]["VMM"]["metrics"]["segments"][0]
    b = seg["power_budget"]
    parts = ("tail_plate_loss", "body_plate_loss", "head_drag_loss", "kinetic_energy_change", "flow_work")
    # the plant's energy balance: joint work + flow work = losses + change of kinetic energy
    assert sum(b[k] for k in parts) == pytest.approx(1.0, abs=1e-5)
    assert abs(b["residual"]) < 1e-5
    assert abs(b["flow_work"]) > 1e-3, "in the street the flow does work: the test must see it"
    assert b["tail_plate_loss"] > 0.5  # the tail plate takes most of it
    # the same from the CSV, independently: the integrals' differences over the recorded window
    table = read_csv(tmp_path / "VMM.csv")
    ta, tz = seg["window"]

    def over(name):
        return float(np.diff(np.interp([ta, tz], table["time"], table[f"plant.{name}"]))[0])

    net = over("work1") + over("work2")
    assert b["tail_plate_loss"] == pytest.approx(over("tail_plate_loss") / net, rel=1e-9)
    assert b["flow_work"] == pytest.approx(-over("flow_work") / net, rel=1e-9)
    assert b["useful_work"] == pytest.approx(seg["efficiency_printed"], rel=1e-12)
    # tow-power efficiency with the plant's own head-drag parameters
    p = FishPlantParameters()
    positive = (over("work1_positive") + over("work2_positive")) / (tz - ta)
    assert seg["positive_joint_power"] == pytest.approx(positive, rel=1e-9)
    assert seg["eta_tow"] == pytest.approx(0.5 * p.rho * p.C0 * p.A0 * seg["mean_speed"] ** 3 / positive, rel=1e-9)
