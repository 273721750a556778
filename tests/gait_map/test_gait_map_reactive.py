"""The prescribed-kinematics map on the general plant (cosim.gait_map's FreeHeadGait) against independent oracles.

- The drag plant's map (PrescribedGait, the paper's rail-mounted plant and its own equations): the general
  path with the water's inertia off and the head on the rail must reproduce it to round-off.
- The plant's own forward integration (torque actuation, head free), driven by the torques the inverse
  dynamics computes, must follow the prescribed angles to the torque hold's second-order error.
- Energy: the net joint work per period equals the plant's loss integrands (head, lateral, plates, wake)
  integrated over it, at a periodic state whose body-plus-water kinetic energy returns to its start.
- The scaling argument (no time scale in quadratic drag, added mass or the trailing-edge force).

Mutations tried on a copy of the code, and what fails:
- the head rows' coupling M_HJ dropped (head accelerations = the zero-torque ones) or its sign flipped: the
  rail equivalence, the forward check (the plant runs away within 2 ms), the energy balance and the rest;
- the Munk moment dropped from the plant's velocity terms: the energy balance alone (8.57 W of net joint
  power against 4.55 W of losses: the forward check cannot see it, both sides use the same equations);
- the trailing-edge force vector flipped alone (its generalized force on the tail and the wake loss kept):
  the energy balance and the forward check;
- the edge force's sign flipped consistently (force and wake loss together, energy-consistent): the balance
  holds, and the Eq. 2 gait swims backwards at -0.19 m/s: caught by the forward-speed assertion only (the
  plant's own tests check the sign against Lighthill's heaving plate).
"""

from __future__ import annotations

import dataclasses
import math

import pytest

from cosim.studies import gait_map
from cosim.studies.gait_map import (
    EQ2_PHI,
    TABLE_A1,
    TABLE_A2,
    FreeHeadGait,
    PrescribedGait,
    prescribed_gait,
)
from fmus.plant.model import FishPlantModel, FishPlantParameters

BEST_SHAPE = (TABLE_A1, 2.0 * TABLE_A1, math.radians(-130.0))
EQ2_SHAPE = (TABLE_A1, TABLE_A2, EQ2_PHI)
REACTIVE_FREE = FishPlantParameters(hydrodynamics="reactive", head_motion="free")
#: The general path on the rail with the water's inertia off: the drag plant's equations by another route.
RAIL_NO_WATER_INERTIA = dataclasses.replace(
    FishPlantParameters(hydrodynamics="reactive"), **dict.fromkeys(gait_map._WATER_INERTIA, 0.0)
)


@pytest.fixture(scope="module")
def eq2_free():
    """The Eq. 2 shape at 2 Hz on the reactive plant with the head free, at its periodic state."""
    g = FreeHeadGait(*EQ2_SHAPE, 2.0, REACTIVE_FREE)
    return g, g.periodic_state()


@pytest.mark.parametrize("shape", [EQ2_SHAPE, BEST_SHAPE])
def test_rail_without_water_inertia_is_the_drag_map(shape):
    """Added masses 0, beta_te 0, head on the rail: the drag plant's map to round-off (1e-13 measured).

    Also the torques at random phases and surge speeds, against the drag path's inverse dynamics.
    """
    drag = prescribed_gait(*shape)
    general = prescribed_gait(*shape, plant=RAIL_NO_WATER_INERTIA)
    assert general.speed == pytest.approx(drag.speed, rel=1e-10)
    assert general.power_pos == pytest.approx(drag.power_pos, rel=1e-10)
    assert general.power_pos1 == pytest.approx(drag.power_pos1, rel=1e-10)
    assert general.power_net == pytest.approx(drag.power_net, rel=1e-10)
    assert general.eta_tow == pytest.approx(drag.eta_tow, rel=1e-10)
    assert general.start[0] == pytest.approx(drag.speed_start, rel=1e-10)
    assert general.turn_rate == 0.0 and general.drift == 0.0
    a, b = PrescribedGait(*shape, 2.0), FreeHeadGait(*shape, 2.0, RAIL_NO_WATER_INERTIA)
    for t, v in ((0.03, 0.45), (0.17, 0.2), (0.31, -0.1), (0.44, 0.6)):
        m_drag = a.torques(t, -v)  # paper frame: forward is -X0
        m_general = b.joint_torques(t, (0.0, 0.0, 0.0, v, 0.0, 0.0))
        scale = a.omega**2 * shape[1]
        assert m_general == pytest.approx(m_drag, abs=1e-12 * scale)


def _plant_follows(g: FreeHeadGait, start, steps: int):
    """The plant (torque mode, head free) over one period from the periodic state, its inputs the inverse
    dynamics' torques held over each step (their mean at the step's two midpoint stages): the largest angle
    error against the prescribed motion [rad], and the plant's and the module's head pose and net work."""
    s_end, q, _, held = g.head_period(start, steps, record=True)
    h = 1.0 / (g.frequency * steps)
    p = dataclasses.replace(
        g.params,
        theta21_0=g.a2 * math.sin(g.phi),
        omega10_0=g.a1 * g.omega,
        omega21_0=g.a2 * g.omega * math.cos(g.phi),
        speed_0=start[0],
        vy_0=start[1],
        yaw_rate_0=start[2],
        max_substep=h,
    )
    plant = FishPlantModel(p)
    u = plant.default_inputs()
    plant.initialize(0.0, u)
    err = 0.0
    for k in range(steps):
        u[0], u[1] = held[k]
        plant.step(k * h, h, u)
        q_plant, _ = plant.generalized_state()
        th1, th2 = g.kinematics((k + 1) * h)[:2]
        err = max(err, abs(q_plant[3] - th1), abs(q_plant[4] - th2))
    ix = {n.name: k for k, n in enumerate(FishPlantModel.OUTPUTS)}
    y = plant.outputs(u)
    return err, q_plant[:3], s_end[:3], y[ix["work1"]] + y[ix["work2"]], q[0] + q[1]


def test_torques_drive_the_plant_along_the_prescribed_motion(eq2_free):
    """The plant's own integrator, fed the inverse dynamics' torques, follows the prescribed angles.

    The plant holds its torque inputs over a step, so the error is the hold's, second order in the step:
    measured 1.3e-4 rad at 256 steps per period and 3.3e-5 rad at 512 (a factor 4). A term missing from the
    torques (the head rows' coupling, a velocity term) leaves errors of 1e-2 rad at any step.
    """
    g, r = eq2_free
    err_a, pose_a, pose_m, work_a, work_m = _plant_follows(g, r.start, 256)
    err_b, pose_b, _, work_b, _ = _plant_follows(g, r.start, 512)
    assert err_b < 5e-5
    assert 3.5 < err_a / err_b < 4.5  # second order: the hold, not a wrong torque
    assert max(abs(pose_b[i] - pose_m[i]) for i in range(3)) < 2e-5  # head x, y [m], psi [rad] after one period
    assert work_b == pytest.approx(work_m, rel=1e-4)


def test_energy_balance_at_the_periodic_state(eq2_free):
    """Net joint work per period = head, lateral, plate and wake losses per period (+ the kinetic energy's
    change, zero at the periodic state): the torques (from the mass matrix) against the loss integrands (from
    the forces), 5e-7 relative measured at 128 steps per period."""
    _, r = eq2_free
    assert r.power_net == pytest.approx(sum(r.losses) + r.kinetic_energy_change, rel=2e-6)
    assert abs(r.kinetic_energy_change) < 1e-9 * r.power_net
    assert min(r.losses) > 0.0 and r.losses[4] > 0.1 * r.power_net  # the wake carries a real share
    assert r.speed > 0.0  # Eq. 2's tail lag swims forward on the reactive plant as on the drag plant
    assert r.residual < 1e-10
    # the symmetric gait's mirror symmetry: no turn and no drift at its periodic state
    assert abs(r.turn_rate) < 1e-9 and abs(r.drift) < 1e-9 * abs(r.speed)


def test_reactive_map_is_scale_free():
    """Quadratic drag, added mass and the trailing-edge force have no time scale: at f and 2f the speed
    doubles, P+ grows eightfold and both efficiencies agree to rounding and the fixed point's tolerance."""
    g1 = prescribed_gait(*BEST_SHAPE, frequency=1.3, plant=REACTIVE_FREE, steps=64)  # exact at any steps
    g2 = prescribed_gait(*BEST_SHAPE, frequency=2.6, plant=REACTIVE_FREE, steps=64)
    assert g2.eta_tow == pytest.approx(g1.eta_tow, rel=1e-9)
    assert g2.eta_pos == pytest.approx(g1.eta_pos, rel=1e-9)
    assert g2.speed == pytest.approx(2.0 * g1.speed, rel=1e-9)
    assert g2.power_pos == pytest.approx(8.0 * g1.power_pos, rel=1e-9)


def test_steps_per_period_converge(eq2_free):
    """128 steps per period against 256: eta_tow and eta+ within 5e-5 (3.0e-5 measured; the max(P, 0) kink
    makes the convergence irregular: 128 steps are within 1.3e-5 of 1024), the speed within 1e-6 (3.8e-7)."""
    _, a = eq2_free
    b = prescribed_gait(*EQ2_SHAPE, frequency=2.0, plant=REACTIVE_FREE, steps=256)
    assert a.eta_tow == pytest.approx(b.eta_tow, rel=5e-5)
    assert a.eta_pos == pytest.approx(b.eta_pos, rel=5e-5)
    assert a.speed == pytest.approx(b.speed, rel=1e-6)


def test_cli_writes_the_reactive_map(tmp_path, capsys):
    """--plant: a one-point map on the reactive plant, its CSVs and PNG in the output folder."""
    out = tmp_path / "map"
    argv = ["--out", str(out), "--runs", str(tmp_path / "none"), "--a1", "0.3144", "--ratios", "2"]
    argv += ["--phis", "-90", "--steps", "32", "--rounds", "0", "--plant", "hydrodynamics=reactive", "head_motion=free"]
    assert gait_map.main(argv) == 0
    lines = [x for x in (out / "gait_map.csv").read_text().splitlines() if not x.startswith("#")]
    assert len(lines) == 2 and lines[0].startswith("a1_rad,") and "eta_pos" in lines[0]
    best = [x for x in (out / "best.csv").read_text().splitlines() if not x.startswith("#")]
    assert [x.split(",")[0] for x in best] == ["shape", "eq2", "best_eta_tow", "best_eta_pos", "drag_best"]
    assert (out / "gait_map.png").stat().st_size > 10_000
    assert "best eta+" in capsys.readouterr().out


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--plant", "beta=1"], "error: --plant: expected NAME=VALUE with a plant parameter's name, got 'beta=1'"),
        (["--plant", "beta_te=x"], "error: --plant: beta_te: expected a float, got 'x'"),
        (["--plant", "hydrodynamics=wet"], "error: --plant: hydrodynamics: expected one of"),
        (
            ["--plant", "head_motion=free", "--update-committed"],
            "error: --update-committed: the committed general map is the reactive plant's with the head free",
        ),
    ],
)
def test_cli_bad_plant_is_one_line(tmp_path, capsys, args, message):
    """A bad --plant: exit 2 and one line naming the option or the parameter, before any computation."""
    assert gait_map.main(["--runs", str(tmp_path), *args]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith(message) and "\n" not in err
