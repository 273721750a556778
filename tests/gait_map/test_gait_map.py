"""The prescribed-kinematics efficiency (cosim.gait_map) against independent oracles.

- The inverse-dynamics torques, fed to the plant's own right-hand side, give back the prescribed accelerations.
- The plant's own integrator, driven by those torques (plus a stiff PD correction) from the periodic state,
  reproduces the mean speed and the positive joint power, and its loss integrals close the energy balance
  with the module's net joint work.
- Frequency independence from the quadratic-drag scaling argument.
- The realised-gait measure on synthetic signals with known shape.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from cosim.studies import gait_map
from cosim.studies.gait_map import EQ2_PHI, TABLE_A1, TABLE_A2, PrescribedGait, prescribed_gait, realised_gait
from fmus.plant.model import FishPlantModel, FishPlantParameters

BEST_SHAPE = (TABLE_A1, 2.0 * TABLE_A1, math.radians(-130.0))
EQ2_SHAPE = (TABLE_A1, TABLE_A2, EQ2_PHI)


@pytest.mark.parametrize("shape", [EQ2_SHAPE, BEST_SHAPE])
def test_torques_impose_the_kinematics(shape):
    """Torques into the plant's derivatives() give the prescribed joint accelerations (to rounding)."""
    g = PrescribedGait(*shape, frequency=2.0)
    plant = FishPlantModel(FishPlantParameters(actuation="torque"))
    u = plant.default_inputs()
    rng = np.random.default_rng(1)
    for t, x0dot in zip(rng.uniform(0, 0.5, 20), rng.uniform(-0.8, 0.2, 20), strict=True):
        th1, th2, om1, om2, acc1, acc2 = g.kinematics(t)
        u[0], u[1] = g.torques(t, x0dot)
        d = plant.derivatives((th1, th2, 0.0, om1, om2, x0dot), u)
        scale = g.omega**2 * max(shape[0], shape[1])
        np.testing.assert_allclose(d[3:5], (acc1, acc2), atol=1e-11 * scale, err_msg=f"t = {t}")
        assert d[5] == pytest.approx(g.surge(t, x0dot)[0], abs=1e-11 * scale)


def _plant_period(shape, f, h=2e-4, wn=300.0, zeta=0.7):
    """One period of the plant's own integrator from the module's periodic state, torque mode, held per step h.

    Torque = the module's inverse-dynamics torque at the step's midpoint (for the measured speed) plus a stiff
    PD law on the tracking error, so the joints follow the prescribed motion closely.
    """
    g = PrescribedGait(*shape, frequency=f)
    r = g.periodic_state()
    a1, a2, phi = shape
    w = g.omega
    p = FishPlantParameters(
        actuation="torque",
        theta21_0=a2 * math.sin(phi),
        omega10_0=a1 * w,
        omega21_0=a2 * w * math.cos(phi),
        speed_0=r.speed_start,
        max_substep=h,
    )
    plant = FishPlantModel(p)
    u = plant.default_inputs()
    plant.initialize(0.0, u)
    m0 = plant.mass_matrix(0.0, 0.0)[:2, :2]
    ix = {n.name: k for k, n in enumerate(FishPlantModel.OUTPUTS)}
    y = y0 = plant.outputs(u)
    n = int(round(1.0 / (f * h)))
    err = 0.0
    for k in range(n):
        t = k * h
        th1, th2, om1, om2, _, _ = g.kinematics(t)
        e = np.array([th1 - y[ix["theta10"]], th2 - y[ix["theta21"]]])
        de = np.array([om1 - y[ix["omega10"]], om2 - y[ix["omega21"]]])
        err = max(err, float(np.max(np.abs(e))))
        u[0:2] = np.array(g.torques(t + 0.5 * h, -y[ix["speed"]])) + m0 @ (wn * wn * e + 2 * zeta * wn * de)
        plant.step(t, h, u)
        y = plant.outputs(u)
    return r, {k: (y[i] - y0[i]) * f for k, i in ix.items()}, err


@pytest.mark.parametrize("shape", [EQ2_SHAPE, BEST_SHAPE])
def test_speed_and_power_against_the_plant_integrator(shape):
    """The plant, stepped by its own RK4 along the prescribed motion, gives the same vbar, P+ and net power.

    Tracking error under 2e-5 rad (asserted); the differences measured are 2e-6 (speed) and 2e-5 (powers)
    relative, so 2e-4 is a tolerance with margin, while a torque off by a term (e.g. H or a drag lever) changes
    the powers by per cent.
    """
    r, d, err = _plant_period(shape, f=2.0)
    assert err < 2e-5
    assert d["x"] == pytest.approx(r.speed, rel=2e-5)
    assert d["work1_positive"] + d["work2_positive"] == pytest.approx(r.power_pos, rel=2e-4)
    assert d["work1_positive"] == pytest.approx(r.power_pos1, rel=2e-4)
    assert d["work1"] + d["work2"] == pytest.approx(r.power_net, rel=2e-4)
    # energy balance over the period with the plant's own loss integrals: net joint work = losses + dKE
    losses = d["head_drag_loss"] + d["body_plate_loss"] + d["tail_plate_loss"]
    assert r.power_net == pytest.approx(losses + d["kinetic_energy"], rel=2e-4)
    assert abs(d["kinetic_energy"]) < 1e-3 * losses  # back where it started: a periodic state
    assert r.residual < 1e-10


def test_efficiency_does_not_depend_on_frequency():
    """eta_tow at f and 2f: equal; vbar doubles, P+ grows eightfold.

    In the phase s = w t the surge equation D33 X0ddot = Q3 - H3 - D31 a1 - D32 a2 has every term
    proportional to w^2 (drag to the square of velocities that scale with w, inertia to accelerations that
    scale with w^2), so X0dot = w U(s) with U independent of w, the torques scale with w^2 and the powers
    with w^3, as does vbar^3. RK4 with a fixed number of steps per period is the same map in s, so the
    discrete results scale exactly too; only rounding and the secant tolerance (1e-12) differ: 1e-9 relative.
    A term with a time scale of its own (linear damping, a spring, a held torque) breaks it at per cent.
    """
    g1 = prescribed_gait(*BEST_SHAPE, frequency=1.3)
    g2 = prescribed_gait(*BEST_SHAPE, frequency=2.6)
    assert g2.eta_tow == pytest.approx(g1.eta_tow, rel=1e-9)
    assert g2.speed == pytest.approx(2.0 * g1.speed, rel=1e-9)
    assert g2.power_pos == pytest.approx(8.0 * g1.power_pos, rel=1e-9)


def test_steps_per_period_converge():
    """The default 128 steps per period are within 1e-5 of 512 (the max(P, 0) kink limits the order)."""
    a = prescribed_gait(*EQ2_SHAPE, steps=gait_map.DEFAULT_STEPS)
    b = prescribed_gait(*EQ2_SHAPE, steps=512)
    assert a.eta_tow == pytest.approx(b.eta_tow, rel=1e-5)
    assert a.speed == pytest.approx(b.speed, rel=1e-6)


def test_tail_lead_swims_backwards():
    """phi > 0 (the tail leads) swims tail-first: negative speed and eta_tow (check 7 of the model notes)."""
    g = prescribed_gait(TABLE_A1, TABLE_A2, +math.pi / 2)
    assert g.speed < 0 and g.eta_tow < 0


def test_realised_gait_recovers_a_known_shape():
    """A1, A2/A1 and phi at the fundamental, with harmonics, an offset and an uneven phase ramp added."""
    s = np.linspace(0.0, 6 * math.pi, 6001)
    phase = s + 0.2 * np.sin(s)  # non-uniform in time, still whole cycles
    th1 = 0.15 * np.sin(phase - 0.3) + 0.02 * np.sin(3 * phase) + 0.01
    th2 = 0.45 * np.sin(phase - 0.3 - 2.2) + 0.05 * np.sin(2 * phase)
    a1, ratio, phi = realised_gait(phase, th1, th2)
    assert a1 == pytest.approx(0.15, rel=1e-5)
    assert ratio == pytest.approx(3.0, rel=1e-5)
    assert phi == pytest.approx(-2.2, abs=1e-5)


def test_realised_gaits_from_a_recorded_csv(tmp_path):
    """Per set-point segment, the steady window's shape, speed and positive power from a recorded CSV."""
    f, h = 2.0, 1e-3
    t = np.arange(0.0, 6.0 + 0.5 * h, h)
    phase = 2 * math.pi * f * t
    v = np.where(t < 3.0, 0.4, 0.5)
    cols = {
        "time [s]": t,
        "plant.theta10 [rad]": 0.2 * np.sin(phase),
        "plant.theta21 [rad]": 0.5 * np.sin(phase - 2.0),
        "controller.phase [rad]": phase,
        "controller.v_ref [m/s]": v,
        "plant.speed [m/s]": v + 0.05 * np.sin(2 * phase),
        "plant.work1_positive [J]": 3.0 * t,
        "plant.work2_positive [J]": 1.0 * t,
    }
    path = tmp_path / "steady" / "PM.csv"
    path.parent.mkdir()
    np.savetxt(path, np.column_stack(list(cols.values())), delimiter=",", header=",".join(cols), comments="")
    rows = gait_map.realised_gaits([path])
    assert [r["v_ref"] for r in rows] == [0.4, 0.5]
    for r in rows:
        assert r["run"] == "steady/PM"
        assert r["ratio"] == pytest.approx(2.5, rel=1e-6) and r["phi_deg"] == pytest.approx(math.degrees(-2.0))
        assert r["power_pos"] == pytest.approx(4.0)
        assert r["speed"] == pytest.approx(r["v_ref"], rel=1e-6)
        assert r["t_start"] >= (1.5 if r["v_ref"] == 0.4 else 4.5) - 1e-9


def test_cli_writes_the_map(tmp_path, capsys):
    """A small map: the CSVs and the PNG are written, the grid's rows all present."""
    out = tmp_path / "map"
    code = gait_map.main(
        [
            "--out",
            str(out),
            "--runs",
            str(tmp_path / "none"),
            "--a1",
            "0.3144",
            "--ratios",
            "1",
            "2",
            "--phis",
            "-130",
            "-90",
            "--steps",
            "32",
        ]
    )
    assert code == 0
    lines = [x for x in (out / "gait_map.csv").read_text().splitlines() if not x.startswith("#")]
    assert len(lines) == 1 + 4
    assert (out / "gait_map.png").stat().st_size > 10_000
    assert "best A2/A1" in capsys.readouterr().out


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--a1", "-1"], "error: --a1: expected positive numbers, got -1.0"),
        (["--phis", "nan"], "error: --phis: expected finite phases [deg], got nan"),
        (["--steps", "4"], "error: --steps: expected at least 8 steps per period, got 4"),
        (["--frequency", "0"], "error: --frequency: expected a positive number [Hz], got 0.0"),
    ],
)
def test_cli_bad_input_is_one_line(tmp_path, capsys, args, message):
    """Bad values: exit 2 and a one-line error naming the option, before any computation."""
    assert gait_map.main(["--out", str(tmp_path), *args]) == 2
    assert capsys.readouterr().err.strip() == message


def test_cli_bad_recorded_run_is_one_line(tmp_path, capsys):
    """A recorded CSV without the needed columns: exit 2, one line naming the file and the columns."""
    bad = tmp_path / "runs" / "steady" / "PM.csv"
    bad.parent.mkdir(parents=True)
    bad.write_text("time [s],plant.speed [m/s]\n0,0\n")
    assert gait_map.main(["--out", str(tmp_path / "out"), "--runs", str(tmp_path / "runs")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"error: {bad}: expected the columns plant.theta10, ") and "\n" not in err
