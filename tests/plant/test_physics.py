"""The pure plant against physical oracles: conservation laws, energy balance, closed forms, symmetries.

Checks 1-8 of the model notes that concern the plant. Prescribed kinematics (Eq. 2) are imposed by a stiff
PD law sampled per step (tests/plant/gait.py). The tolerances follow from the integrator (RK4, substep
``max_substep`` = 0.5 ms: a local error O(dt^5)) or from floating-point rounding where a symmetry is exact.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from fmus.plant.model import FishPlantModel

from .gait import gait_parameters, mean_speed, pd_torques, run_gait, torque_inputs, torque_parameters

NAMES = [p.name for p in FishPlantModel.OUTPUTS]
IDX = {n: k for k, n in enumerate(NAMES)}
H = 1e-3  # communication step [s]
P = torque_parameters()


def _free_run(params, t_end, u=None, h=H):
    model = FishPlantModel(params)
    model.initialize(0.0, model.default_inputs())
    u = torque_inputs() if u is None else np.asarray(u, float)
    rows = [model.outputs(u)]
    for k in range(int(round(t_end / h))):
        model.step(k * h, h, u)
        rows.append(model.outputs(u))
    return np.array(rows)


def _com_momentum_and_energy(y, p=P):
    """x-momentum [kg.m/s] and kinetic energy [J] from the link geometry, written independently of D."""
    th1, th2, w1, w2, v = (
        y[:, IDX["theta10"]],
        y[:, IDX["theta21"]],
        y[:, IDX["omega10"]],
        y[:, IDX["omega21"]],
        y[:, IDX["speed"]],
    )
    th20, w20 = th1 + th2, w1 + w2
    # world frame: body CoM at x - Lc1 (cos th10, sin th10), tail CoM at x - L1 (...) - Lc2 (cos th20, sin th20)
    vc1 = (v + p.Lc1 * np.sin(th1) * w1, -p.Lc1 * np.cos(th1) * w1)
    vc2 = (
        v + p.L1 * np.sin(th1) * w1 + p.Lc2 * np.sin(th20) * w20,
        -p.L1 * np.cos(th1) * w1 - p.Lc2 * np.cos(th20) * w20,
    )
    px = p.m0 * v + p.m1 * vc1[0] + p.m2 * vc2[0]
    ke = 0.5 * (
        p.m0 * v**2
        + p.m1 * (vc1[0] ** 2 + vc1[1] ** 2)
        + p.Jc1 * w1**2
        + p.m2 * (vc2[0] ** 2 + vc2[1] ** 2)
        + p.Jc2 * w20**2
    )
    return px, ke


def test_energy_and_x_momentum_are_conserved_without_forces():
    params = torque_parameters(rho=0.0, theta10_0=0.3, theta21_0=-0.4, omega10_0=3.0, omega21_0=-5.0, speed_0=0.2)
    y = _free_run(params, 5.0)
    px, ke = _com_momentum_and_energy(y, params)
    assert np.ptp(y[:, IDX["theta10"]]) > 3.0, "the links must really move"
    np.testing.assert_allclose(y[:, IDX["kinetic_energy"]], ke, rtol=1e-12, err_msg="kinetic_energy output vs geometry")
    # RK4 at dt = 0.5 ms: measured relative drift 7e-12 (1.2e-10 at 1 ms, order 4); bound 1e-10
    np.testing.assert_allclose(ke, ke[0], rtol=1e-10, err_msg="kinetic energy drifts")
    np.testing.assert_allclose(px, px[0], rtol=0, atol=1e-10 * abs(px[0]) + 1e-13, err_msg="x-momentum drifts")


def _simpson_work(model, u, h):
    """Advance one step h with u held in four quarter steps; composite Simpson for joint and water work [J].

    The joint powers are formed here from the held torque inputs and the angular velocities.
    """
    samples = [model.outputs(u)]
    for j in range(4):
        model.step(j * h / 4, h / 4, u)
        samples.append(model.outputs(u))
    y = np.array(samples)
    p = np.column_stack([u[0] * y[:, IDX["omega10"]], u[1] * y[:, IDX["omega21"]], y[:, IDX["hydro_power"]]])
    return h / 12 * (p[0] + 4 * p[1] + 2 * p[2] + 4 * p[3] + p[4]), samples[-1]


@pytest.mark.parametrize("flow", [(0.0,) * 6, (0.1, 0.05, -0.08, 0.2, 0.15, -0.3)], ids=["still", "sheared"])
def test_energy_balance_joint_work_plus_water_work_equals_kinetic_energy_change(flow):
    f, phi = 2.2, -math.pi / 2
    # max_substep = h/4: the quarter steps integrate exactly as one communication step would
    model = FishPlantModel(gait_parameters(f, phi, max_substep=H / 4))
    model.initialize(0.0, model.default_inputs())
    u = torque_inputs(flow=flow)
    y = model.outputs(u)
    ke0 = y[IDX["kinetic_energy"]]
    work = np.zeros(3)
    throughput = 0.0
    for k in range(3000):
        u[0], u[1] = pd_torques(k * H, y, f, phi)
        dw, y = _simpson_work(model, u, H)
        work += dw
        throughput += np.abs(dw).sum()
    dke = y[IDX["kinetic_energy"]] - ke0
    assert work[2] < -1.0, "the water must take a real share of the joint work"
    # The imbalance is the quadrature's: it falls 16-fold per halving of the panels (measured 4.8e-8 of the
    # throughput with h/2 panels, 3e-9 with h/4), while RK4 contributes ~2e-10 of it
    assert abs(work.sum() - dke) < 3e-8 * throughput, (
        f"joint work {work[:2]} + water work {work[2]} J != delta KE {dke} J (throughput {throughput} J)"
    )


def test_coast_down_with_straight_joints_follows_the_closed_form():
    v0 = 0.5
    params = torque_parameters(speed_0=v0)
    y = _free_run(params, 5.0)
    t = np.arange(len(y)) * H
    k = 0.5 * P.rho * P.C0 * P.A0
    m = P.m0 + P.m1 + P.m2
    v = v0 / (1 + k * v0 * t / m)
    x = m / k * np.log1p(k * v0 * t / m)
    # straight joints, no velocity normal to the plates: no torque, no coupling, they stay exactly straight
    for name in ("theta10", "theta21", "omega10", "omega21", "p1y", "p2y", "thrust"):
        np.testing.assert_array_equal(y[:, IDX[name]], 0.0, err_msg=name)
    # RK4 on v' = -k v^2 / m with k v0 dt / m = 4e-6 per substep: relative error ~1e-20 per step
    np.testing.assert_allclose(y[:, IDX["speed"]], v, rtol=1e-12, err_msg="coast-down speed")
    np.testing.assert_allclose(y[:, IDX["x"]], x, rtol=1e-12, atol=1e-15, err_msg="coast-down distance")
    np.testing.assert_allclose(y[:, IDX["head_force"]], -k * v**2, rtol=1e-11, err_msg="head drag")


@pytest.mark.parametrize("angles", [(0.0, 0.0), (0.4, -0.7)], ids=["straight", "bent"])
def test_no_flapping_from_rest_stays_at_rest(angles):
    y = _free_run(torque_parameters(theta10_0=angles[0], theta21_0=angles[1]), 2.0)
    np.testing.assert_array_equal(y, np.repeat(y[:1], len(y), axis=0), err_msg="a fish at rest moved")
    assert y[0, IDX["x"]] == 0.0 and y[0, IDX["kinetic_energy"]] == 0.0


def test_mirror_symmetry_negated_gait_gives_the_same_x():
    f, phi = 2.2, -math.pi / 2
    a = run_gait(gait_parameters(f, phi), f, phi, 3.0)
    b = run_gait(gait_parameters(f, phi, a1=-0.3144, a2=-1.0123), f, phi, 3.0, a1=-0.3144, a2=-1.0123)
    # sin, cos, abs and the arithmetic are exactly odd/even in IEEE floats: the mirror is exact
    for name in ("x", "speed", "p0x", "p1x", "p2x", "thrust", "head_force", "kinetic_energy", "power1", "power2"):
        np.testing.assert_allclose(b[:, IDX[name]], a[:, IDX[name]], rtol=0, atol=1e-12, err_msg=name)
    for name in ("theta10", "theta21", "omega10", "omega21", "p1y", "p2y"):
        np.testing.assert_allclose(b[:, IDX[name]], -a[:, IDX[name]], rtol=0, atol=1e-12, err_msg=name)
    assert a[-1, IDX["x"]] > 0.5


def test_uniform_current_drifts_the_still_water_trajectory():
    f, phi, U = 2.2, -math.pi / 2, -0.3  # a head-on current of 0.3 m/s along the swimming axis
    still = run_gait(gait_parameters(f, phi), f, phi, 3.0)
    moving = run_gait(gait_parameters(f, phi, speed_0=U), f, phi, 3.0, flow=(U, 0.0, U, 0.0, U, 0.0))
    t = np.arange(len(still)) * H
    for name in ("x", "p0x", "p1x", "p2x"):
        np.testing.assert_allclose(moving[:, IDX[name]], still[:, IDX[name]] + U * t, rtol=0, atol=1e-11, err_msg=name)
    np.testing.assert_allclose(moving[:, IDX["speed"]], still[:, IDX["speed"]] + U, rtol=0, atol=1e-11)
    for name in ("theta10", "theta21", "omega10", "omega21", "thrust", "head_force", "power1", "power2"):
        np.testing.assert_allclose(moving[:, IDX[name]], still[:, IDX[name]], rtol=0, atol=1e-9, err_msg=name)


@pytest.mark.parametrize("phi, sign", [(-math.pi / 2, 1.0), (math.pi / 2, -1.0)], ids=["lagging-tail", "leading-tail"])
def test_phase_sign_decides_head_first_or_tail_first(phi, sign):
    f = 2.2
    rows = run_gait(gait_parameters(f, phi), f, phi, 7.0)
    v = mean_speed(rows, H, f, periods=11)  # the last 5 s, after a 2 s start
    assert sign * v > 0.1, f"phi = {phi:+.3f}: mean speed {v:.4f} m/s, expected sign {sign:+.0f}"
    # the joints really follow the prescribed kinematics (tracking error a few % of the amplitudes)
    t = np.arange(len(rows)) * H
    assert np.max(np.abs(rows[2000:, IDX["theta21"]] - 1.0123 * np.sin(2 * np.pi * f * t[2000:] + phi))) < 0.03


def _efficiency(rows, h, f, periods):
    n = int(round(periods / f / h))
    seg = rows[-n - 1 :]
    joint = np.trapezoid(np.maximum(seg[:, IDX["power1"]], 0) + np.maximum(seg[:, IDX["power2"]], 0), dx=h)
    useful = np.trapezoid(seg[:, IDX["thrust"]] * seg[:, IDX["speed"]], dx=h)
    return useful / joint


def test_speed_scales_exactly_with_frequency_under_similar_prescribed_kinematics():
    # Quadratic drag and inertia have no time scale of their own: with the tracking law, the communication
    # step and the substep all scaled with 1/f, the run at 2f is the run at f played twice as fast.
    phi = -math.pi / 2
    results = []
    for f, h in ((1.25, 1e-3), (2.5, 5e-4)):
        rows = run_gait(gait_parameters(f, phi, max_substep=h / 2), f, phi, 8 / f, h=h, wn=75.0 * f)
        results.append((mean_speed(rows, h, f, periods=4) / f, _efficiency(rows, h, f, periods=4)))
    (r1, e1), (r2, e2) = results
    assert r1 > 0.1
    np.testing.assert_allclose(r2, r1, rtol=1e-9, err_msg="mean speed / f")
    np.testing.assert_allclose(e2, e1, rtol=1e-9, err_msg="efficiency")


def test_speed_is_proportional_to_frequency_at_a_fixed_communication_step():
    phi = -math.pi / 2
    ratios = []
    for f in (1.0, 2.0, 4.0):
        rows = run_gait(gait_parameters(f, phi), f, phi, 8 / f, wn=75.0 * f)
        ratios.append(mean_speed(rows, H, f, periods=4) / f)
    # what breaks the similarity here is the 1 ms sample-and-hold of the torques, a lag of pi f h
    # (1.3 % of a period at 4 Hz)
    np.testing.assert_allclose(ratios, ratios[0], rtol=0.01, err_msg=f"mean speed / f [m] = {ratios}")
