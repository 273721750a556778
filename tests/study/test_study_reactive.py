"""The study on the reactive, free-swimming fish (python -m cosim.study --model reactive).

Oracles: the joint modes of the linearised plant against closed forms (one joint with the others locked, whose
inertia about the joint is summed by hand from the parameters) and against the paper model's modes measured
outside the project; the course measures against a synthetic run whose chord, direction and heading drift are
known; the committed reactive points against a reduced rerun of the command.
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest

from cosim.studies import study, study_reactive
from fmus.plant.model import FishPlantParameters

from .test_study import _rows

RESULTS = study.REACTIVE.committed


def _hz(k: float, inertia: float) -> float:
    return math.sqrt(k / inertia) / (2.0 * math.pi)


def test_joint_2_alone_has_the_tail_s_frequency_about_joint_2():
    """Head and joint 1 locked: the tail swings about joint 2 with its rigid inertia (Jc2 + m2 Lc2^2) and the
    water's (the added yaw inertia and the normal added mass at the pressure point P2, Ld2 behind joint 2)."""
    p = FishPlantParameters()
    inertia = p.Jc2 + p.m2 * p.Lc2**2 + p.added_inertia_tail + p.added_mass_tail * p.Ld2**2
    (f,) = study_reactive.joint_mode_frequencies(0.0, 960.0, p, locked=(0, 1, 2, 3))
    assert f == pytest.approx(_hz(960.0, inertia), rel=1e-12)


def test_joint_1_alone_has_the_body_and_rigid_tail_s_frequency_about_joint_1():
    """Head and joint 2 locked: body and tail turn as one about joint 1."""
    p = FishPlantParameters()
    body = p.Jc1 + p.m1 * p.Lc1**2 + p.added_inertia_body + p.added_mass_body * p.Ld1**2
    tail = p.Jc2 + p.m2 * (p.L1 + p.Lc2) ** 2 + p.added_inertia_tail + p.added_mass_tail * (p.L1 + p.Ld2) ** 2
    (f,) = study_reactive.joint_mode_frequencies(1000.0, 0.0, p, locked=(0, 1, 2, 4))
    assert f == pytest.approx(_hz(1000.0, body + tail), rel=1e-12)


def test_paper_model_on_the_rail_has_the_modes_measured_outside_the_project():
    """No added mass, the head on the rail (y, psi locked): 17.7 and 144 Hz at Table 2's 1000 and 960 N.m/rad
    (issue 20, a separate model of the fish); the frequency goes as the square root of the stiffness."""
    p = FishPlantParameters()
    dry = dataclasses.replace(p, **{f.name: 0.0 for f in dataclasses.fields(p) if f.name.startswith("added_")})
    low, high = study_reactive.joint_mode_frequencies(1000.0, 960.0, dry, locked=(1, 2))
    assert low == pytest.approx(17.7, abs=0.05) and high == pytest.approx(144.0, rel=0.01)
    scaled = study_reactive.joint_mode_frequencies(10.0, 9.6, dry, locked=(1, 2))
    assert scaled == pytest.approx([0.1 * low, 0.1 * high], rel=1e-9)


def test_free_head_leaves_two_joint_modes_and_drops_the_rigid_ones():
    assert len(study_reactive.joint_mode_frequencies(1000.0, 960.0)) == 2


def _synthetic_run(path: Path, direction: float, drift_rate: float) -> dict:
    """A run at 0.4 m/s along ``direction`` [rad] with a lateral sway and a yaw ripple of the beat (zero over
    whole beats), the heading drifting at ``drift_rate`` [rad/s]; 2 Hz beats, 1 ms samples."""
    t = np.arange(0.0, 10.0 + 1e-9, 1e-3)
    f, v = 2.0, 0.4
    sway = 0.02 * np.sin(2 * np.pi * f * t)
    x = v * t * math.cos(direction) - sway * math.sin(direction)
    y = v * t * math.sin(direction) + sway * math.cos(direction)
    psi = direction + drift_rate * t + 0.3 * np.sin(2 * np.pi * f * t)
    cols = {
        "time [s]": t,
        "plant.x [m]": x,
        "plant.y [m]": y,
        "plant.psi [rad]": psi,
        "controller.phase [rad]": 2 * np.pi * f * t,
        "controller.k1 [N.m/rad]": np.full_like(t, 3.0),
        "controller.k2 [N.m/rad]": 2.0 + np.sin(2 * np.pi * f * t),
    }
    path.write_text(
        ",".join(cols) + "\n" + "\n".join(",".join(repr(float(c[i])) for c in cols.values()) for i in range(t.size))
    )
    return {"v": v, "f": f}


def test_course_of_a_synthetic_run(tmp_path):
    run = _synthetic_run(tmp_path / "PM.csv", math.radians(7.0), drift_rate=0.01)
    c = study_reactive.course_of_run(tmp_path / "PM.csv", (2.0, 10.0))
    assert c["beats"] == 16
    assert c["chord_speed"] == pytest.approx(run["v"], rel=1e-9)
    assert c["direction_deg"] == pytest.approx(7.0, abs=1e-9)
    # beat-mean heading: the ramp's mean over a beat, from the first beat to the last: 15 beats of 0.5 s
    assert c["heading_drift_deg"] == pytest.approx(math.degrees(0.01 * 7.5), rel=1e-6)
    assert c["mean_k1"] == pytest.approx(3.0) and c["mean_k2"] == pytest.approx(2.0, abs=1e-3)
    assert study_reactive.holds_course(c)
    assert not study_reactive.holds_course(c | {"direction_deg": 10.5})
    assert not study_reactive.holds_course(c | {"heading_drift_deg": -5.1})


def test_a_row_counts_on_its_chord_speed_and_its_course():
    row = {
        "status": "ok",
        "controller.v_ref": 0.4,
        "periods_used": 10.0,
        "mean_frequency": 2.0,
        "positive_joint_work": 50.0,
        "positive_joint_power": 10.0,
        "mean_speed": 0.38,
        "speed_error": -0.05,
    }
    study.derive(row)
    assert not row["held"]
    course = {"chord_speed": 0.401, "direction_deg": 3.0, "heading_drift_deg": 1.0, "mean_k1": 1.0, "mean_k2": 1.0}
    study.apply_course(row, course)
    assert row["mean_speed_x"] == 0.38 and row["mean_speed"] == 0.401
    assert row["held"] and row["P_plus_star"] == pytest.approx(10.0 * (0.4 / 0.401) ** 3)
    study.apply_course(row, course | {"heading_drift_deg": 6.0})
    assert row["speed_held"] and not row["course_held"] and not row["held"]
    assert not study.apply_course(dict(row), None)["held"]


def test_a_phase_mean_holds_only_if_every_phase_holds_the_course():
    rows = [
        {"speed_error": 0.0, "P_plus_star": 10.0, "efficiency_positive": 0.1, "efficiency_printed": 0.3}
        | {"eta_tow": 0.05, "course_held": held}
        for held in (True, True, False, True)
    ]
    cell = study._phase_mean(rows)
    assert cell["speed_held"] and not cell["course_held"] and not cell["held"]


def test_judge_names_the_course_after_the_speed():
    assert study.judge(5.0, 1.0, 0.01, True, None, course_held=False)["verdict"] == "course not held"
    assert study.judge(5.0, 1.0, 0.01, False, None, course_held=False)["verdict"] == "speed not held"
    assert study.judge(5.0, 1.0, 0.01, True, None)["verdict"] == "VMM better"


def test_half_step_scenarios_keep_the_paper_model_s_names():
    assert study.PAPER.half_scenario("steady", tuned=True) == "steady_stiff_half.json"
    assert study.PAPER.half_scenario("karman", tuned=True) == "karman_half.json"
    assert study.REACTIVE.half_scenario("steady", tuned=True) == "steady_reactive_stiff_half.json"
    assert study.flow_of("steady_reactive_stiff_half.json") == "steady"
    assert study.flow_of("karman_reactive_half.json") == "karman"


@pytest.mark.skipif(not (RESULTS / "tables.json").is_file(), reason="the reactive study is not committed")
def test_committed_reactive_tables_json_is_the_analysis_of_the_committed_results():
    committed = json.loads((RESULTS / "tables.json").read_text())
    again = json.loads(json.dumps(study._clean(study.analyse(RESULTS, study.REACTIVE)), allow_nan=False))
    assert committed == again, "results/study_reactive/tables.json is stale: rerun with --model reactive --analyse"


@pytest.mark.slow
@pytest.mark.skipif(not (RESULTS / "tables.json").is_file(), reason="the reactive study is not committed")
def test_reduced_reactive_run_reproduces_the_committed_points(tmp_path):
    stale = study.stale_sweeps(RESULTS)
    assert not stale, (
        f"results/study_reactive holds points of other code than this checkout's "
        f"({sum(a for a, _ in stale.values())} in {len(stale)} sweeps): rerun "
        "python -m cosim.study --model reactive --update-committed"
    )
    args = ["--model", "reactive", "--reduced", "--serial", "--no-reuse", "--out", str(tmp_path)]
    assert study.main(args) == 0
    compared = 0
    for name in study.REACTIVE.stage1:
        new, old = _rows(tmp_path / name / "results.csv"), _rows(RESULTS / name / "results.csv")
        new_course = json.loads((tmp_path / name / study.COURSE_FILE).read_text())
        old_course = json.loads((RESULTS / name / study.COURSE_FILE).read_text())
        assert new, f"{name}: the reduced run gave no rows"
        for key, row in new.items():
            assert key in old, f"{name}: point {key} of the reduced run is not in the committed results"
            for col, value in row.items():
                if col == "point":
                    continue
                try:
                    a, b = float(value), float(old[key][col])
                except ValueError:
                    assert value == old[key][col], (name, key, col)
                    continue
                assert math.isclose(a, b, rel_tol=1e-9, abs_tol=1e-12), f"{name} {key} {col}: {a} vs committed {b}"
            assert new_course[row["point"]] == old_course[old[key]["point"]], (name, key)
            compared += 1
    assert compared >= 10


@pytest.mark.skipif(not (RESULTS / "tables.json").is_file(), reason="the reactive study is not committed")
def test_every_compared_reactive_run_is_rerun_at_half_its_step():
    """Each run the reactive verdict compares (shipped and tuned, still water and the street's shipped point) has
    its rerun at half the step; docs/results_reactive.md gives the changes (the rule's bar is 1 %)."""
    tables = study.analyse(RESULTS, study.REACTIVE)
    checked = {
        (c["variant"], c["flow"], c["v_star"], json.dumps(c["gains"], sort_keys=True)): c for c in tables["convergence"]
    }
    n = 0
    for kind in ("shipped", "tuned"):
        for key, cell in tables[kind].items():
            flow, v = key.split()
            for variant in ("PM", "VMM"):
                run = cell.get(variant)
                if not run:
                    continue
                c = checked.get((variant, flow, float(v), json.dumps(run["gains"], sort_keys=True)))
                assert c is not None, f"{kind} {key} {variant}: no half-step rerun"
                assert math.isclose(c["half_step"], c["step"] / 2), (kind, key, variant)
                assert study_reactive.verdict_change(c) is not None
                n += 1
    assert n >= 8
