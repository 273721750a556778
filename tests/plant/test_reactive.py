"""The reactive plant and the free head (hydrodynamics "reactive", head_motion "free"): reductions, balances,
symmetries and the FMU round trip. The independent oracles of the mass matrix and velocity terms (a symbolic
Lagrangian, a multibody engine), impulse conservation and Lighthill's heaving plate are separate tests."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from cosim.components.slaves import FmuSlave
from fmus.plant import reactive
from fmus.plant.model import FishPlantModel, FishPlantParameters

NAMES = [p.name for p in FishPlantModel.OUTPUTS]
IDX = {n: k for k, n in enumerate(NAMES)}
INPUTS = [p.name for p in FishPlantModel.INPUTS]
H = 1e-3
NO_WATER_INERTIA = {
    "added_mass_head_axial": 0.0,
    "added_mass_head_lateral": 0.0,
    "added_inertia_head": 0.0,
    "added_mass_body": 0.0,
    "added_inertia_body": 0.0,
    "added_mass_tail": 0.0,
    "added_inertia_tail": 0.0,
    "beta_te": 0.0,
}
LOSSES = ("head_drag_loss", "body_plate_loss", "tail_plate_loss", "wake_loss", "head_lateral_loss")


def _gait_inputs(t: float, flow=(0.0,) * 6, acc=(0.0,) * 6, sign: float = 1.0) -> np.ndarray:
    """Muscle command of a 2 Hz gait (rest angles with consistent Taylor derivatives), stiffness 80 and 60 N.m/rad."""
    u = FishPlantModel.default_inputs()
    w = 2 * math.pi * 2.0
    u[2:8] = flow
    u[8], u[14] = 80.0, 60.0
    for base, amp, phase in ((10, 0.3, 0.0), (16, 0.9, -math.pi / 2)):
        a = sign * amp
        u[base : base + 4] = (
            a * math.sin(w * t + phase),
            a * w * math.cos(w * t + phase),
            -a * w * w * math.sin(w * t + phase),
            -a * w**3 * math.cos(w * t + phase),
        )
    u[20:26] = acc
    return u


def _run(params: FishPlantParameters, t_end: float, inputs=_gait_inputs) -> np.ndarray:
    model = FishPlantModel(params)
    model.initialize(0.0, inputs(0.0))
    rows = [model.outputs(inputs(0.0))]
    for k in range(int(round(t_end / H))):
        u = inputs(k * H)
        model.step(k * H, H, u)
        rows.append(model.outputs(u))
    return np.array(rows)


def test_the_default_is_drag_on_the_rail_and_its_new_outputs_are_the_rails():
    """The defaults take the paper's path (never the general one); the new outputs on it: y = psi = 0, vx = speed."""
    p = FishPlantParameters()
    assert (p.hydrodynamics, p.head_motion) == ("drag", "rail")
    assert not FishPlantModel(p)._general
    y = _run(p, 0.3)
    explicit = _run(FishPlantParameters(hydrodynamics="drag", head_motion="rail"), 0.3)
    np.testing.assert_array_equal(y, explicit)
    np.testing.assert_array_equal(y[:, IDX["vx"]], y[:, IDX["speed"]])
    for name in ("y", "psi", "vy", "yaw_rate", "water_kinetic_energy", "wake_loss", "head_lateral_loss"):
        assert not y[:, IDX[name]].any(), name


@pytest.mark.parametrize("flow", [(0.0,) * 6, (0.1, 0.05, 0.12, -0.04, 0.08, 0.06)], ids=["still", "current"])
def test_reactive_without_water_inertia_is_the_drag_plant_on_the_rail(flow):
    """Added masses 0 and beta_te 0: the general path equals the paper's unrolled one to rounding (1e-12).
    A wrong sign or lever in the general path's drag, torques or rail block fails it."""

    def inputs(t):
        return _gait_inputs(t, flow)

    drag = _run(FishPlantParameters(speed_0=0.3, theta10_0=0.1), 1.0, inputs)
    general = _run(
        FishPlantParameters(speed_0=0.3, theta10_0=0.1, hydrodynamics="reactive", **NO_WATER_INERTIA), 1.0, inputs
    )
    assert np.ptp(drag[:, IDX["theta21"]]) > 0.5
    np.testing.assert_allclose(general, drag, rtol=0, atol=1e-12 * (1 + np.abs(drag).max()))


@pytest.mark.parametrize("free", [True, False], ids=["free", "rail"])
@pytest.mark.parametrize("hydrodynamics", ["reactive", "drag"])
def test_the_written_out_right_hand_side_is_the_generic_one(free, hydrodynamics):
    """The hot path (make_fast_rhs) and the element-by-element assembly (make_rhs) at random states and flows:
    a dropped term or a typo in either differs by far more than rounding."""
    p = FishPlantParameters(hydrodynamics=hydrodynamics, head_motion="free" if free else "rail")
    pc = p if hydrodynamics == "reactive" else dataclasses.replace(p, **NO_WATER_INERTIA)
    slow = reactive.make_rhs(reactive.ReactiveConstants(pc), free, (1.0, 0.0))
    fast = reactive.make_fast_rhs(p, free, hydrodynamics == "reactive")
    rng = np.random.default_rng(7)
    for _ in range(40):
        g = list(rng.normal(size=10))
        if not free:
            g[1] = g[2] = g[6] = g[7] = 0.0
        flow, acc = tuple(rng.normal(size=6) * 0.3), tuple(rng.normal(size=6))
        m1, m2 = rng.normal(size=2)
        a, pw = slow(g, m1, m2, flow, acc)
        b = fast(g, m1, m2, flow, acc)
        scale = 1 + max(abs(v) for v in a)
        np.testing.assert_allclose(b[0], a, rtol=0, atol=1e-12 * scale)
        np.testing.assert_allclose(
            [b[1], *b[4:9]], [pw[0], pw[2], pw[3], pw[4], pw[5], pw[6]], rtol=0, atol=1e-11 * (1 + abs(pw[0]))
        )


@pytest.mark.parametrize("free", [True, False], ids=["free", "rail"])
@pytest.mark.parametrize("hydrodynamics", ["reactive", "drag"])
def test_the_outputs_extras_of_the_written_out_right_hand_side_are_the_generic_ones(free, hydrodynamics):
    """make_fast_rhs(..., full=True), which the outputs use: the head's drag force and the water forces' power on
    the fish F.V (added-mass forces, Munk moment and added inertia included) against make_rhs's thrust, head
    force and hydro power; a wrong sign or a dropped added-mass term differs by far more than rounding."""
    p = FishPlantParameters(hydrodynamics=hydrodynamics, head_motion="free" if free else "rail")
    pc = p if hydrodynamics == "reactive" else dataclasses.replace(p, **NO_WATER_INERTIA)
    rng = np.random.default_rng(11)
    for _ in range(40):
        d = rng.normal(size=2)
        d /= np.hypot(*d)
        slow = reactive.make_rhs(reactive.ReactiveConstants(pc), free, tuple(d))
        fast = reactive.make_fast_rhs(p, free, hydrodynamics == "reactive")
        g = list(rng.normal(size=10))
        if not free:
            g[1] = g[2] = g[6] = g[7] = 0.0
        flow, acc = tuple(rng.normal(size=6) * 0.3), tuple(rng.normal(size=6))
        m1, m2 = rng.normal(size=2)
        a, pw = slow(g, m1, m2, flow, acc)
        b = fast(g, m1, m2, flow, acc, True)
        assert b[:9] == fast(g, m1, m2, flow, acc)
        got = [b[2] * d[0] + b[3] * d[1], b[9] * d[0] + b[10] * d[1], b[11]]
        np.testing.assert_allclose(got, [pw[7], pw[8], pw[9]], rtol=0, atol=1e-11 * (1 + max(map(abs, pw))))


@pytest.mark.parametrize("free", [True, False], ids=["free", "rail"])
@pytest.mark.parametrize("water", ["still", "accelerating"])
def test_the_written_out_right_hand_side_skips_only_zeros_in_still_water(free, water):
    """make_fast_rhs leaves out the flow's power and the Morison terms when the water's velocity (and its
    acceleration) are zero: against make_rhs in still water, and in water at rest that accelerates (its
    Morison terms kept, the flow's power w.K_a A with them)."""
    p = FishPlantParameters(hydrodynamics="reactive", head_motion="free" if free else "rail")
    slow = reactive.make_rhs(reactive.ReactiveConstants(p), free, (1.0, 0.0))
    fast = reactive.make_fast_rhs(p, free, True)
    rng = np.random.default_rng(5)
    for _ in range(20):
        g = list(rng.normal(size=10))
        if not free:
            g[1] = g[2] = g[6] = g[7] = 0.0
        acc = (0.0,) * 6 if water == "still" else tuple(rng.normal(size=6))
        m1, m2 = rng.normal(size=2)
        a, pw = slow(g, m1, m2, (0.0,) * 6, acc)
        for full in (False, True):
            b = fast(g, m1, m2, (0.0,) * 6, acc, full)
            np.testing.assert_allclose(b[0], a, rtol=0, atol=1e-12 * (1 + max(abs(v) for v in a)))
            scale = 1 + max(map(abs, pw))
            np.testing.assert_allclose([b[1], *b[4:9]], [pw[0], *pw[2:7]], rtol=0, atol=1e-11 * scale)
        assert (b[1] == 0.0) == (water == "still")
        np.testing.assert_allclose(b[11], pw[9], rtol=0, atol=1e-11 * scale)


def test_mass_matrix_is_symmetric_positive_definite_and_the_rail_is_its_sub_block():
    p = FishPlantParameters(hydrodynamics="reactive", head_motion="free")
    rng = np.random.default_rng(3)
    for _ in range(20):
        q = rng.normal(size=5)
        M = reactive.mass_matrix(p, q)
        np.testing.assert_allclose(M, M.T, rtol=0, atol=1e-14)
        assert np.all(np.linalg.eigvalsh(M) > 0)
    # on the rail with the water's inertia off the sub-block is the paper's D (its own frame: X0 = -x)
    model = FishPlantModel(FishPlantParameters())
    q = [0.3, 0.0, 0.0, 0.4, -0.7]
    sub = reactive.mass_matrix(dataclasses.replace(p, **NO_WATER_INERTIA), q)[np.ix_([3, 4, 0], [3, 4, 0])]
    D = model.mass_matrix(0.4, -0.7)
    flip = np.diag([1.0, 1.0, -1.0])
    np.testing.assert_allclose(sub, flip @ D @ flip, rtol=1e-14, atol=1e-15)


@pytest.mark.parametrize(
    "flow, acc",
    [((0.0,) * 6, (0.0,) * 6), ((0.1, 0.05, 0.12, 0.03, 0.1, 0.07), (0.3, 0.1, -0.2, 0.4, 0.5, -0.1))],
    ids=["still", "accelerating"],
)
def test_energy_balance_closes_with_the_water_kinetic_energy(flow, acc):
    """joint work + flow work - all losses = change of body + water kinetic energy, with the head free and the
    water's velocity changing between steps (its jumps are the flow's work). A missing loss, a wrong Munk or
    Morison term or a water energy taken at another velocity leaves it by orders of magnitude."""

    def inputs(t):
        s = 1 + 0.3 * math.sin(3 * t)
        return _gait_inputs(t, tuple(s * v for v in flow), acc)

    y = _run(FishPlantParameters(hydrodynamics="reactive", head_motion="free"), 2.0, inputs)
    last, first = y[-1], y[0]
    losses = sum(last[IDX[n]] for n in LOSSES)
    work = last[IDX["work1"]] + last[IDX["work2"]] + last[IDX["flow_work"]] - losses
    dke = sum(last[IDX[n]] - first[IDX[n]] for n in ("kinetic_energy", "water_kinetic_energy"))
    throughput = abs(last[IDX["work1"]]) + abs(last[IDX["work2"]]) + abs(last[IDX["flow_work"]]) + losses
    assert last[IDX["wake_loss"]] > 0.01 * throughput and last[IDX["head_lateral_loss"]] > 0.0
    assert abs(work - dke) < 3e-6 * throughput, (work, dke, throughput)


def test_a_uniform_current_only_adds_its_drift_with_the_head_free():
    """The relative-velocity Lagrangian is exact in a uniform current: the path in the water is the still-water
    path (Galilean invariance, positions drift by U t)."""
    U = (0.15, -0.06)
    p = FishPlantParameters(hydrodynamics="reactive", head_motion="free", speed_0=0.2)
    still = _run(p, 1.0)
    moving = _run(dataclasses.replace(p, speed_0=0.2 + U[0], vy_0=U[1]), 1.0, lambda t: _gait_inputs(t, U * 3))
    t = np.arange(len(still)) * H
    for name, drift in (("x", U[0]), ("y", U[1]), ("p1x", U[0]), ("p2y", U[1])):
        np.testing.assert_allclose(moving[:, IDX[name]], still[:, IDX[name]] + drift * t, rtol=0, atol=1e-10)
    for name in ("psi", "theta10", "theta21", "water_kinetic_energy", "wake_loss", "tail_plate_loss"):
        np.testing.assert_allclose(moving[:, IDX[name]], still[:, IDX[name]], rtol=0, atol=1e-9, err_msg=name)


def test_mirrored_gait_mirrors_the_free_fish():
    """Negating the rest angles (and nothing else) mirrors the path: y, psi and the angles change sign."""
    p = FishPlantModel(FishPlantParameters(hydrodynamics="reactive", head_motion="free")).params
    a = _run(p, 1.0)
    b = _run(p, 1.0, lambda t: _gait_inputs(t, sign=-1.0))
    for name in ("x", "speed", "water_kinetic_energy", "wake_loss", "work1"):
        np.testing.assert_allclose(b[:, IDX[name]], a[:, IDX[name]], rtol=0, atol=1e-11, err_msg=name)
    for name in ("y", "psi", "theta10", "theta21", "vy", "yaw_rate"):
        np.testing.assert_allclose(b[:, IDX[name]], -a[:, IDX[name]], rtol=0, atol=1e-11, err_msg=name)
    assert np.ptp(a[:, IDX["psi"]]) > 0.01


def test_generalized_state_in_every_mode():
    rail = FishPlantModel(FishPlantParameters(x_0=0.2, speed_0=0.3, theta10_0=0.1))
    rail.initialize(0.0, rail.default_inputs())
    q, qd = rail.generalized_state()
    np.testing.assert_array_equal(q, [0.2, 0.0, 0.0, 0.1, 0.0])
    np.testing.assert_array_equal(qd, [0.3, 0.0, 0.0, 0.0, 0.0])
    free = FishPlantModel(
        FishPlantParameters(head_motion="free", psi_0=0.5, speed_0=0.3, vy_0=0.1, yaw_rate_0=0.2, y_0=0.4)
    )
    free.initialize(0.0, free.default_inputs())
    q, qd = free.generalized_state()
    np.testing.assert_array_equal(q, [0.0, 0.4, 0.5, 0.0, 0.0])
    np.testing.assert_allclose(
        qd[:2], [0.3 * math.cos(0.5) - 0.1 * math.sin(0.5), 0.3 * math.sin(0.5) + 0.1 * math.cos(0.5)]
    )
    assert qd[2] == 0.2


def test_bad_switch_values_and_a_rail_with_a_heading_are_one_line_errors():
    with pytest.raises(ValueError, match="hydrodynamics: expected one of drag, reactive, got 'potential'"):
        FishPlantParameters(hydrodynamics="potential")
    with pytest.raises(ValueError, match="head_motion: expected one of rail, free, got 'loose'"):
        FishPlantParameters(head_motion="loose")
    with pytest.raises(ValueError, match="psi_0: expected 0 with head_motion 'rail'"):
        FishPlantParameters(psi_0=0.1)


def test_state_rollback_repeats_the_steps_on_the_general_path():
    m = FishPlantModel(FishPlantParameters(hydrodynamics="reactive", head_motion="free"))
    m.initialize(0.0, _gait_inputs(0.0))
    for k in range(100):
        m.step(k * H, H, _gait_inputs(k * H))
    state = m.get_state()
    runs = []
    for _ in range(2):
        m.set_state(state)
        for k in range(100, 150):
            m.step(k * H, H, _gait_inputs(k * H, (0.01 * k,) * 6))
        runs.append(m.outputs(_gait_inputs(0.15)))
    np.testing.assert_array_equal(runs[0], runs[1])


@pytest.mark.fmu
def test_the_fmu_runs_the_reactive_free_plant_as_the_pure_model(build_fmu):
    start = {"hydrodynamics": "reactive", "head_motion": "free", "speed_0": 0.2}
    s = FmuSlave(build_fmu("plant"), "reactive").start_up(0.0, 10.0, start)
    try:
        vin, bin_ = s.real_buffer(INPUTS)
        vout, bout = s.real_buffer(NAMES)
        rows = []
        for k in range(300):
            bin_[:] = _gait_inputs(k * H, (0.02,) * 6, (0.1,) * 6)
            s.set_real(vin, bin_)
            s.do_step(k * H, H)
            rows.append(list(s.get_real(vout, bout)))
    finally:
        s.free()
    model = FishPlantModel(FishPlantParameters(**start))
    model.initialize(0.0, _gait_inputs(0.0))
    expected = []
    for k in range(300):
        u = _gait_inputs(k * H, (0.02,) * 6, (0.1,) * 6)
        model.step(k * H, H, u)
        expected.append(model.outputs(u))
    np.testing.assert_array_equal(np.array(rows), np.array(expected))
    assert np.ptp(np.array(rows)[:, IDX["psi"]]) > 1e-3
