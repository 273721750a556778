"""The reactive, free-head plant against independent oracles (tests/plant/reactive_reference.py and DART).

- M(q) and h(q, qdot) against a sympy Lagrangian written here from first principles, and against DART, a
  multibody engine given each part's rigid plus added spatial inertia;
- conservation in still water without drag and trailing-edge force: body + water kinetic energy, and with the
  head free the total impulse of fish and water (computed by the reference from the model's state), through
  the model's integrator and through the built FMU; from rest, whatever the joints do, the impulse stays zero
  and a shape cycle moves the fish by Kanso's reconstruction (Kanso et al. 2005, J. Nonlinear Sci. 15:255);
- Lighthill's trailing-edge force: pointwise against the reference's edge kinematics, the towed heaving plate's
  mean thrust 1/4 m w^2 h0^2 and Froude efficiency 1/2, a travelling wave's (1 + U/V)/2, and the energy it takes
  matching the wake loss in a driven run.

The parameters below move every centre off the others (Lc != Ld, a head centre ahead of joint 1) and give every
added mass and inertia its own value, so that a term attached to the wrong point or part shows.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from fmus.plant import reactive
from fmus.plant.model import FishPlantModel, FishPlantParameters

from . import reactive_reference as ref

GEOMETRY = dict(
    m0=0.8,
    m1=0.4,
    m2=0.5,
    L1=0.24,
    L2=0.16,
    Lc0=0.05,
    J0=0.006,
    Lc1=0.10,
    Ld1=0.13,
    Lc2=0.07,
    Ld2=0.09,
    Jc1=0.0019,
    Jc2=0.0011,
    added_mass_head_axial=1.8,
    added_mass_head_lateral=4.2,
    added_inertia_head=0.011,
    added_mass_body=5.3,
    added_inertia_body=0.017,
    added_mass_tail=4.9,
    added_inertia_tail=0.013,
)
IDEAL = dict(C0=0.0, C1=0.0, C2=0.0, C_head_lateral=0.0, beta_te=0.0)  # no drag, no trailing-edge force
SEED = 17  # each test draws its own states from it, so that it sees the same ones run alone or in the file
N_STATES = 20
OUT = {p.name: k for k, p in enumerate(FishPlantModel.OUTPUTS)}


def _params(**kw) -> FishPlantParameters:
    return FishPlantParameters(
        **{"hydrodynamics": "reactive", "head_motion": "free", "actuation": "torque", **GEOMETRY, **kw}
    )


P = _params()
FISH = ref.Fish.of(P)


def _random_states(n: int, rng=None):
    """n random (q, qdot): anywhere, any heading and joint angle, joint rates up to 15 rad/s."""
    rng = np.random.default_rng(SEED) if rng is None else rng
    for _ in range(n):
        q = np.concatenate([rng.uniform(-2, 2, 2), rng.uniform(-math.pi, math.pi, 3)])
        qd = np.concatenate([rng.uniform(-1, 1, 2), rng.uniform(-4, 4, 1), rng.uniform(-15, 15, 2)])
        yield q, qd


def _rel(a, b) -> float:
    """Largest difference relative to the largest entry of the reference ``b``."""
    return float(np.max(np.abs(np.asarray(a) - np.asarray(b))) / np.max(np.abs(b)))


# -- 1. the Lagrangian -----------------------------------------------------------------------------------------
@pytest.mark.parametrize("defaults", [False, True], ids=["distinct-points", "plant-defaults"])
def test_mass_matrix_and_velocity_terms_match_the_sympy_lagrangian(defaults):
    """M and h at random states against the reference's Lagrangian to 1e-12 relative, with the parameters above
    and with the plant's own reactive defaults.

    Catches any wrong sign, lever or missing term of the added mass (a Munk moment left out of h, an added mass at
    the centre of mass instead of the pressure point, the head's added mass about joint 1, a lost 1/2).
    """
    params = FishPlantParameters(hydrodynamics="reactive", head_motion="free") if defaults else P
    fish = ref.Fish.of(params)
    worst_m = worst_h = 0.0
    for q, qd in _random_states(N_STATES):
        M, h = reactive.mass_matrix(params, q), reactive.velocity_terms(params, q, qd)
        M_ref, h_ref = ref.mass_matrix(fish, q), ref.velocity_terms(fish, q, qd)
        worst_m, worst_h = max(worst_m, _rel(M, M_ref)), max(worst_h, _rel(h, h_ref))
        np.testing.assert_allclose(M, M.T, rtol=0, atol=1e-14 * np.max(np.abs(M)))
    assert worst_m < 1e-12 and worst_h < 1e-12, f"M {worst_m:.2e}, h {worst_h:.2e}"


def test_velocity_terms_in_a_uniform_current_match_the_relative_velocity_lagrangian():
    """h with a uniform current at P0, P1, P2 against the reference's Lagrangian of the velocities relative to
    the water, to 1e-12. Catches a Munk moment or K-dot term computed from the velocity over ground instead of
    the relative one (the current would then turn the fish)."""
    worst = 0.0
    rng = np.random.default_rng(SEED + 1)
    for q, qd in _random_states(N_STATES, rng):
        current = rng.uniform(-0.6, 0.6, 2)
        h = reactive.velocity_terms(P, q, qd, (*current, *current, *current))
        h_ref = ref.velocity_terms(FISH, q, qd, current)
        assert _rel(h_ref, ref.velocity_terms(FISH, q, qd)) > 1e-3  # the current matters
        worst = max(worst, _rel(h, h_ref))
    assert worst < 1e-12, f"h in a current {worst:.2e}"


def test_the_reference_has_the_plate_geometry_it_claims():
    """The reference's own sanity: a plate moving along its axis carries no water, normal to it mn; the head's
    added mass acts about its centre of mass. Guards the oracle against an error shared by both of its uses."""
    f = FISH
    # straight fish along +x at rest, translating in x: only the head's axial added mass joins the structure
    M = ref.mass_matrix(f, (0, 0, 0, 0, 0))
    assert M[0, 0] == pytest.approx(f.m0 + f.m1 + f.m2 + f.added_mass_head_axial, rel=1e-15)
    assert M[1, 1] == pytest.approx(
        f.m0 + f.m1 + f.m2 + f.added_mass_head_lateral + f.added_mass_body + f.added_mass_tail, rel=1e-15
    )
    # turning the tail alone about joint 2: rigid Jc2 + m2 Lc2^2, plus added Ia2 + mn2 Ld2^2
    assert M[4, 4] == pytest.approx(
        f.Jc2 + f.m2 * f.Lc2**2 + f.added_inertia_tail + f.added_mass_tail * f.Ld2**2, rel=1e-15
    )


# -- 2. DART ---------------------------------------------------------------------------------------------------
def _skew(r):
    return np.array([[0.0, -r[2], r[1]], [r[2], 0.0, -r[0]], [-r[1], r[0], 0.0]])


def _spatial_inertia(mass, inertia, com, axial, normal, added_inertia, centre):
    """6x6 spatial inertia [angular; linear] about a part's frame origin: the structure (mass at ``com``, yaw
    inertia about it) plus the water (added mass diag(axial, normal) along the frame's x, y at ``centre`` and the
    added yaw inertia). The out-of-plane entries are arbitrary positive values: planar motion never sees them."""
    G = np.zeros((6, 6))
    pad = 1e-3
    for lin, rot, r in (
        (np.diag([mass, mass, mass]), np.diag([inertia + pad, inertia + pad, inertia]), com),
        (np.diag([axial, normal, pad]), np.diag([pad, pad, added_inertia]), centre),
    ):
        B = np.hstack([-_skew(np.asarray(r, float)), np.eye(3)])  # the velocity at r: v_o + omega x r
        G += B.T @ lin @ B
        G[:3, :3] += rot
    return G


@pytest.fixture(scope="module")
def dart_fish():
    """The fish in DART: a planar joint (x, y, psi) to the head (frame at joint 1, x forward), revolute joints
    about z at joint 1 and joint 2 (L1 behind joint 1 in the body frame). DART's coordinates are then q itself."""
    import dartpy as dart  # a test extra (pyproject): CI installs it, so it is not skipped

    f = FISH
    sk = dart.dynamics.Skeleton("fish")
    planar, head = sk.createPlanarJointAndBodyNodePair()
    planar.setXYPlane()
    j1, body = sk.createRevoluteJointAndBodyNodePair(head)
    j2, tail = sk.createRevoluteJointAndBodyNodePair(body)
    for j in (j1, j2):
        j.setAxis(np.array([0.0, 0.0, 1.0]))
    offset = dart.math.Isometry3()
    offset.set_translation(np.array([-f.L1, 0.0, 0.0]))
    j2.setTransformFromParentBodyNode(offset)
    for node, G in (
        (
            head,
            _spatial_inertia(
                f.m0,
                f.J0,
                [f.Lc0, 0, 0],
                f.added_mass_head_axial,
                f.added_mass_head_lateral,
                f.added_inertia_head,
                [f.Lc0, 0, 0],
            ),
        ),
        (
            body,
            _spatial_inertia(f.m1, f.Jc1, [-f.Lc1, 0, 0], 0.0, f.added_mass_body, f.added_inertia_body, [-f.Ld1, 0, 0]),
        ),
        (
            tail,
            _spatial_inertia(f.m2, f.Jc2, [-f.Lc2, 0, 0], 0.0, f.added_mass_tail, f.added_inertia_tail, [-f.Ld2, 0, 0]),
        ),
    ):
        inertia = dart.dynamics.Inertia()
        inertia.setSpatialTensor(G)  # warns that added mass is no rigid body's inertia; the tensor is kept as given
        node.setInertia(inertia)
        np.testing.assert_array_equal(node.getInertia().getSpatialTensor(), G)
    return sk, tail


def _dart_terms(sk, q, qd):
    sk.setPositions(np.asarray(q, float))
    sk.setVelocities(np.asarray(qd, float))
    return sk.getMassMatrix(), sk.getCoriolisForces()


def test_dart_agrees_with_the_sympy_reference(dart_fish):
    """Two independent formulations of the reference (Lagrange in sympy, Newton-Euler in DART) agree: the
    oracle itself is right. Also checks the coordinate map (the tail's origin is joint 2)."""
    sk, tail = dart_fish
    for q, qd in _random_states(5):
        M, C = _dart_terms(sk, q, qd)
        assert _rel(M, ref.mass_matrix(FISH, q)) < 1e-13
        assert _rel(C, ref.velocity_terms(FISH, q, qd)) < 1e-13
        a1 = q[2] + q[3]
        np.testing.assert_allclose(
            tail.getWorldTransform().translation()[:2], q[:2] - FISH.L1 * np.array([math.cos(a1), math.sin(a1)])
        )


def test_mass_matrix_and_velocity_terms_match_dart(dart_fish):
    """M against DART's getMassMatrix() and h against getCoriolisForces() to 1e-12 relative.

    Catches the same mutations as the sympy oracle, from a Newton-Euler engine: DART's Coriolis forces come from
    the spatial momentum (ad*_V G V), so a Munk moment missing from h or of the wrong sign fails here too.
    """
    sk, _ = dart_fish
    worst_m = worst_h = 0.0
    for q, qd in _random_states(N_STATES):
        M_d, C_d = _dart_terms(sk, q, qd)
        worst_m = max(worst_m, _rel(reactive.mass_matrix(P, q), M_d))
        worst_h = max(worst_h, _rel(reactive.velocity_terms(P, q, qd), C_d))
    assert worst_m < 1e-12 and worst_h < 1e-12, f"M {worst_m:.2e}, h {worst_h:.2e}"


# -- 3. conservation -------------------------------------------------------------------------------------------
def _run(params, t_end, h, torques=None):
    """(times, q rows, qdot rows, output rows) of the pure model; ``torques(t, q, qd) -> (M1, M2)`` held per step."""
    model = FishPlantModel(params)
    model.initialize(0.0, model.default_inputs())
    u = model.default_inputs()
    n = int(round(t_end / h))
    qs, qds, ys = [], [], []
    for k in range(n + 1):
        q, qd = (np.array(v, float) for v in model.generalized_state())
        if torques is not None and k < n:
            u[0], u[1] = torques(k * h, q, qd)
        qs.append(q)
        qds.append(qd)
        ys.append(model.outputs(u))
        if k < n:
            model.step(k * h, h, u)
    return np.arange(n + 1) * h, np.array(qs), np.array(qds), np.array(ys)


MOVING = dict(speed_0=0.4, vy_0=-0.15, yaw_rate_0=0.9, omega10_0=3.0, omega21_0=-5.0, theta21_0=0.4, psi_0=0.3)


@pytest.mark.slow
def test_free_fish_in_ideal_water_conserves_energy_and_impulse():
    """No drag, no trailing-edge force, no torque, initial velocities: body + water kinetic energy and the total
    impulse (the reference's M qdot: linear, and angular about the origin) conserved to 1e-9 over 10 s.

    The impulse uses the reference's M, so any error in the model's M or h (a wrong sign in a velocity term, a
    Munk moment dropped) makes the integrated motion drift from it; the energy check catches an h that is not
    the Lagrangian's (non-conservative velocity terms). The outputs kinetic_energy and water_kinetic_energy are
    checked against the reference's split.
    """
    t, qs, qds, ys = _run(_params(**IDEAL, **MOVING), 10.0, 0.01)
    e = np.array([ref.energies(FISH, q, qd) for q, qd in zip(qs, qds, strict=True)])
    np.testing.assert_allclose(ys[:, OUT["kinetic_energy"]], e[:, 0], rtol=1e-12)
    np.testing.assert_allclose(ys[:, OUT["water_kinetic_energy"]], e[:, 1], rtol=1e-12)
    total = e.sum(axis=1)
    assert np.ptp(total) / total[0] < 1e-9, f"energy drift {np.ptp(total) / total[0]:.2e}"
    imp = np.array([ref.impulse(FISH, q, qd) for q, qd in zip(qs, qds, strict=True)])
    drift_lin = np.max(np.linalg.norm(imp[:, :2] - imp[0, :2], axis=1)) / np.linalg.norm(imp[0, :2])
    # about the origin, the angular impulse of a fish that has swum r away holds r x P: its scale
    ang_scale = abs(imp[0, 2]) + np.max(np.linalg.norm(qs[:, :2], axis=1)) * np.linalg.norm(imp[0, :2])
    drift_ang = np.max(np.abs(imp[:, 2] - imp[0, 2])) / ang_scale
    assert drift_lin < 1e-9 and drift_ang < 1e-9, f"impulse drift {drift_lin:.2e}, {drift_ang:.2e}"
    print(f"energy drift {np.ptp(total) / total[0]:.1e}, impulse drift {drift_lin:.1e}, {drift_ang:.1e}")
    assert np.ptp(qs[:, 2]) > 0.5 and np.ptp(qs[:, 4]) > 0.5  # it did turn and flex


@pytest.mark.slow
def test_fish_on_the_rail_in_ideal_water_conserves_energy_and_x_impulse():
    """On the rail the constraint forces do no work and have no x component: body + water energy and the
    x impulse conserved to 1e-9 over 10 s, y and psi stay zero."""
    moving = {k: v for k, v in MOVING.items() if k not in ("vy_0", "yaw_rate_0", "psi_0")}
    t, qs, qds, ys = _run(_params(**IDEAL, **moving, head_motion="rail"), 10.0, 0.01)
    assert np.all(qs[:, 1:3] == 0.0) and np.all(qds[:, 1:3] == 0.0)
    total = np.array([sum(ref.energies(FISH, q, qd)) for q, qd in zip(qs, qds, strict=True)])
    assert np.ptp(total) / total[0] < 1e-9
    px = np.array([ref.impulse(FISH, q, qd)[0] for q, qd in zip(qs, qds, strict=True)])
    assert np.ptp(px) / abs(px[0]) < 1e-9


# A shape cycle from rest: theta(s) = (A1 sin s, A2 sin(s + phi)) with s = w t - sin(w t), so that the joints
# start and end each cycle at rest; reversed, s -> -s (the same loop run backwards from the same shape).
A1, A2, PHI = 0.3, 0.7, -math.pi / 2


def _shape(t, f, sign):
    w = 2 * math.pi * f
    s, sd, sdd = sign * (w * t - math.sin(w * t)), sign * w * (1 - math.cos(w * t)), sign * w * w * math.sin(w * t)
    r = np.array([A1 * math.sin(s), A2 * math.sin(s + PHI)])
    c = np.array([A1 * math.cos(s), A2 * math.cos(s + PHI)])
    return r, c * sd, c * sdd - r * sd * sd


def _computed_torques(f, sign, h, wn=150.0):
    """Joint torques that drive the free fish along the shape cycle: the reference's inverse dynamics (no force
    on x, y, psi) for the desired shape acceleration at the middle of the step, where the held torque acts on
    average, plus critically damped feedback on the tracking error at its start."""

    def torques(t, q, qd):
        r, rd, _ = _shape(t, f, sign)
        acc = _shape(t + h / 2, f, sign)[2] + 2 * wn * (rd - qd[3:]) + wn * wn * (r - q[3:])
        return ref.shape_torques(FISH, q, qd, acc)

    return torques


def _gait_run(f, sign, h=1e-3):
    # a 2 Hz cycle drives the joints at up to 17 rad/s: RK4 substeps of 0.25 ms keep the impulse to 3e-11
    params = _params(**IDEAL, theta21_0=A2 * math.sin(PHI), max_substep=2.5e-4)
    return _run(params, 1.0 / f, h, _computed_torques(f, sign, h))


def _cycle_displacement(sign):
    """(x, y, psi) after one shape cycle from rest by Kanso's reconstruction, from the reference alone: the
    group velocity of zero impulse integrated along the shape loop in its own parameter s (no time, so no
    frequency), DOP853 to 1e-12."""
    from scipy.integrate import solve_ivp

    def rhs(s, g):
        r = np.array([A1 * math.sin(s), A2 * math.sin(s + PHI)])
        dr = np.array([A1 * math.cos(s), A2 * math.cos(s + PHI)])
        return ref.group_velocity(FISH, (*g, *r), dr)

    sol = solve_ivp(rhs, (0.0, sign * 2 * math.pi), np.zeros(3), method="DOP853", rtol=1e-12, atol=1e-14)
    return sol.y[:, -1]


@pytest.fixture(scope="module")
def gaits():
    return {(f, sign): _gait_run(f, sign) for f, sign in ((1.0, 1), (2.0, 1), (1.0, -1))}


@pytest.mark.slow
def test_a_gait_from_rest_keeps_the_impulse_zero(gaits):
    """Kanso: from rest, whatever the joints do, the impulse of fish and water stays zero (1e-9 of the
    structure's own momentum scale). Catches an added mass missing from the model's x, y or psi rows (the
    water's impulse would not cancel the body's) and wrong velocity terms."""
    for (f, sign), (_, qs, qds, _) in gaits.items():
        imp = np.array([ref.impulse(FISH, q, qd) for q, qd in zip(qs, qds, strict=True)])
        body = np.array([ref.mass_matrix(FISH.rigid(), q) @ qd for q, qd in zip(qs, qds, strict=True)])
        lin_scale, ang_scale = np.max(np.linalg.norm(body[:, :2], axis=1)), np.max(np.abs(body[:, 2]))
        assert np.max(np.linalg.norm(imp[:, :2], axis=1)) < 1e-9 * lin_scale, (f, sign)
        assert np.max(np.abs(imp[:, 2])) < 1e-9 * ang_scale, (f, sign)


@pytest.mark.slow
def test_a_gait_moves_the_fish_by_the_geometry_of_its_shape_cycle(gaits):
    """A shape cycle from rest moves the fish (about 2 cm here) by the displacement that Kanso's reconstruction
    gives for the loop alone, at 1 Hz and at 2 Hz alike, and the reversed loop moves it back (the reference's
    inverse group element: (-R(-psi) d, -psi)).

    The tolerance, 1e-4 of the displacement, follows from the tracking: the joints stay within 1e-4 rad of
    the loop (asserted). The net motion is the water's doing: without the head's lateral added mass the same
    loop moves the reference fish 0.45 mm instead of 19 mm. A model whose dynamics differ from the reference's
    fails here first through the tracking (the torques are the reference's inverse dynamics): a flipped Munk
    moment, a dropped K-dot term or the head's axial and lateral added mass swapped all do.
    """
    forward, backward = _cycle_displacement(1), _cycle_displacement(-1)
    scale = np.linalg.norm(forward[:2])
    assert scale > 5e-3, f"a shape cycle from rest should move the fish, got {forward}"
    c, s = math.cos(forward[2]), math.sin(forward[2])
    inverse = np.array([-(c * forward[0] + s * forward[1]), -(-s * forward[0] + c * forward[1]), -forward[2]])
    np.testing.assert_allclose(backward, inverse, atol=1e-9 * scale)  # the reference is a connection
    for (f, sign), (t, qs, _, _) in gaits.items():
        r = np.array([_shape(tk, f, sign)[0] for tk in t])
        assert np.max(np.abs(qs[:, 3:] - r)) < 1e-4, f"the joints left the loop at {f} Hz"
        moved = qs[-1, :3] - qs[0, :3]
        expected = forward if sign > 0 else backward
        np.testing.assert_allclose(moved[:2], expected[:2], atol=1e-4 * scale, err_msg=f"{f} Hz, sign {sign}")
        assert abs(moved[2] - expected[2]) < 1e-4 * scale / FISH.L1, f"{f} Hz, sign {sign}: heading"


# -- 4. Lighthill's trailing-edge force ------------------------------------------------------------------------
LIGHTHILL = dict(beta_te=0.8, h_te=0.3)


def _m_te(params) -> float:
    return params.beta_te * params.rho * math.pi * (params.h_te / 2) ** 2


def _edge_force(params, q, qd, flow=(0.0, 0.0)):
    fx, fy, wake = reactive.trailing_edge_force(params, np.asarray(q, float), np.asarray(qd, float), np.array(flow))
    return np.array([fx, fy]), wake


def test_trailing_edge_force_is_lighthills_at_the_edge():
    """F_te and the wake power at random states and currents against the reference's edge kinematics (the
    edge L2 behind joint 2, the water's velocity subtracted) and F = -m w u n + 1/2 m w^2 t, to 1e-12.

    Catches the force evaluated at P2 instead of the edge, the flow added instead of subtracted, a sign of the
    w u term, the n and t swapped, m_te with h_te instead of h_te / 2.
    """
    params = _params(**LIGHTHILL)
    m = _m_te(params)
    rng = np.random.default_rng(SEED + 2)
    for q, qd in _random_states(N_STATES, rng):
        flow = rng.uniform(-0.5, 0.5, 2)
        _, v_edge, angle = ref.trailing_edge(FISH, q, qd)
        f_ref, wake_ref = ref.lighthill_force(m, v_edge - flow, angle)
        f, wake = _edge_force(params, q, qd, flow)
        np.testing.assert_allclose(f, f_ref, rtol=1e-12, atol=1e-12 * np.max(np.abs(f_ref)))
        assert wake == pytest.approx(wake_ref, rel=1e-12, abs=1e-12 * abs(m) * np.sum((v_edge - flow) ** 2))
        # the power the water takes from the edge is the wake's (large-amplitude theory, exact)
        assert -(f @ (v_edge - flow)) == pytest.approx(wake, rel=1e-12)


def _towed_cycle(U, h0, w, k, n=64):
    """States of a straight rigid fish whose trailing edge is towed at U along x in heave h0 sin(w t), the tail
    along the slope k h0 cos(w t) of a wave h0 sin(w t + k xi) travelling tailward at V = w / k (k = 0: pure
    heave), at n instants of one period; the edge velocity is then (U, h0 w cos w t)."""
    ell = FISH.L1 + FISH.L2
    for j in range(n):
        t = 2 * math.pi * j / (n * w)
        slope = k * h0 * math.cos(w * t)
        a, ad = math.atan(slope), -k * h0 * w * math.sin(w * t) / (1 + slope**2)
        q = (U * t + ell * math.cos(a), h0 * math.sin(w * t) + ell * math.sin(a), a, 0.0, 0.0)
        qd = (U - ell * math.sin(a) * ad, h0 * w * math.cos(w * t) + ell * math.cos(a) * ad, ad, 0.0, 0.0)
        yield q, qd


def _towed_means(params, U, h0, w, k):
    """Mean thrust <Fx> [N], mean lateral power <-Fy ydot_edge> [W] and mean wake power [W] over one period."""
    thrust, power, wake = [], [], []
    for q, qd in _towed_cycle(U, h0, w, k):
        _, v_edge, _ = ref.trailing_edge(FISH, q, qd)
        np.testing.assert_allclose(v_edge[0], U, rtol=1e-12)  # the towing is what the cycle says it is
        f, pw = _edge_force(params, q, qd)
        thrust.append(f[0])
        power.append(-f[1] * v_edge[1])
        wake.append(pw)
    return np.mean(thrust), np.mean(power), np.mean(wake)


def test_towed_heaving_plate_has_lighthills_thrust_and_half_froude_efficiency():
    """A rigid tail towed at U in pure heave h0 sin(w t): mean thrust 1/4 m_te w^2 h0^2 and Froude efficiency
    U <T> / <P> = 1/2, the other half in the wake, to 1e-12 (64 instants integrate these trigonometric
    polynomials exactly). Catches a missing 1/2 in the t term (efficiency 2/3), a wrong sign of the w u term
    (negative power) and an axial term that is not w^2."""
    params = _params(**LIGHTHILL)
    U, h0, w = 0.6, 0.05, 2 * math.pi * 2.0
    thrust, power, wake = _towed_means(params, U, h0, w, 0.0)
    assert thrust == pytest.approx(0.25 * _m_te(params) * w**2 * h0**2, rel=1e-12)
    assert U * thrust / power == pytest.approx(0.5, rel=1e-12)
    assert wake == pytest.approx(power - U * thrust, rel=1e-12)


@pytest.mark.parametrize("U_over_V", [0.3, 0.7])
def test_towed_travelling_wave_has_froude_efficiency_one_plus_u_over_v_over_two(U_over_V):
    """Heave plus the slope of a wave travelling tailward at V: Froude efficiency (1 + U/V) / 2 and thrust
    1/4 m w^2 h0^2 (1 - U^2/V^2) (Lighthill's small-amplitude limit; slope amplitude 1e-3, so 1e-5 covers the
    O(slope^2) of the large-amplitude force). Catches a normal velocity that ignores the tail's angle (the
    efficiency would stay 1/2) or takes it with the wrong sign ((1 - U/V) / 2)."""
    params = _params(**LIGHTHILL)
    U, w = 0.5, 2 * math.pi * 2.0
    V = U / U_over_V
    k = w / V
    h0 = 1e-3 / k
    thrust, power, _ = _towed_means(params, U, h0, w, k)
    assert U * thrust / power == pytest.approx((1 + U_over_V) / 2, rel=1e-5)
    assert thrust == pytest.approx(0.25 * _m_te(params) * w**2 * h0**2 * (1 - U_over_V**2), rel=1e-5)


@pytest.mark.slow
def test_the_trailing_edge_takes_what_the_wake_carries_away():
    """Drag off, trailing-edge force on, joints driven from rest: joint work - wake_loss = change of body and
    water kinetic energy to 1e-9 of the joint work over 2 s (the reference's energies from the model's state).
    Catches a trailing-edge force applied at P2 or the tail's centre instead of the edge, a wake power without
    its 1/2, a force of the wrong sign."""

    def torques(t, q, qd):
        w = 2 * math.pi * 1.5
        return 0.8 * math.sin(w * t), 0.3 * math.sin(w * t - math.pi / 2)

    params = _params(**{**IDEAL, **LIGHTHILL})
    _, qs, qds, ys = _run(params, 2.0, 1e-3, torques)
    e0, e1 = (sum(ref.energies(FISH, qs[i], qds[i])) for i in (0, -1))
    work = ys[-1, OUT["work1"]] + ys[-1, OUT["work2"]]
    wake = ys[-1, OUT["wake_loss"]]
    assert wake > 0.01 * work > 0, f"the wake should take a share of the work: {wake} of {work} J"
    print(f"wake {wake:.4g} J of {work:.4g} J, balance {(work - wake - (e1 - e0)) / work:.1e}")
    assert abs(work - wake - (e1 - e0)) < 1e-9 * abs(work), f"{work} - {wake} != {e1 - e0}"


def test_generalized_state_matches_the_outputs():
    """The outputs p0x, p0y, psi, vx, vy, yaw_rate are q and qdot of the generalized state (the FMU test reads q
    from them); x is the head's position along the swimming direction psi_0 (from x_0 = y_0 = 0 here)."""
    model = FishPlantModel(_params(**MOVING))
    model.initialize(0.0, model.default_inputs())
    u = model.default_inputs()
    model.step(0.0, 0.01, u)
    q, qd = model.generalized_state()
    y = model.outputs(u)
    np.testing.assert_array_equal([y[OUT[n]] for n in ("p0x", "p0y", "psi", "theta10", "theta21")], q)
    np.testing.assert_array_equal([y[OUT[n]] for n in ("vx", "vy", "yaw_rate", "omega10", "omega21")], qd)
    psi0 = MOVING["psi_0"]
    assert y[OUT["x"]] == pytest.approx(q[0] * math.cos(psi0) + q[1] * math.sin(psi0), rel=1e-14)


# -- through the built FMU -------------------------------------------------------------------------------------
@pytest.mark.fmu
def test_fmu_in_ideal_water_conserves_energy_and_impulse(build_fmu):
    """The built FMU run through fmpy, head free, no drag, no trailing-edge force, no torque: body + water energy
    (its outputs) and the reference's impulse from its outputs conserved to 1e-9 over 10 s."""
    from cosim.components.slaves import FmuSlave

    names = ["p0x", "p0y", "psi", "theta10", "theta21", "vx", "vy", "yaw_rate", "omega10", "omega21"]
    names += ["kinetic_energy", "water_kinetic_energy"]
    start = {"hydrodynamics": "reactive", "head_motion": "free", "actuation": "torque", **GEOMETRY, **IDEAL, **MOVING}
    s = FmuSlave(build_fmu("plant"), "ideal").start_up(0.0, 10.0, start)
    rows = []
    try:
        vout, bout = s.real_buffer(names)
        h = 0.01
        for k in range(1001):
            rows.append(list(s.get_real(vout, bout)))
            if k < 1000:
                s.do_step(k * h, h)
    finally:
        s.free()
    rows = np.array(rows)
    energy = rows[:, 10] + rows[:, 11]
    assert np.ptp(energy) / energy[0] < 1e-9
    imp = np.array([ref.impulse(FISH, r[:5], r[5:10]) for r in rows])
    assert np.max(np.linalg.norm(imp[:, :2] - imp[0, :2], axis=1)) < 1e-9 * np.linalg.norm(imp[0, :2])
    ang_scale = abs(imp[0, 2]) + np.max(np.linalg.norm(rows[:, :2], axis=1)) * np.linalg.norm(imp[0, :2])
    assert np.max(np.abs(imp[:, 2] - imp[0, 2])) < 1e-9 * ang_scale
    np.testing.assert_allclose(rows[:, 10:12], [ref.energies(FISH, r[:5], r[5:10]) for r in rows], rtol=1e-12)


# -- 5. the reactive plant without water is the drag plant -----------------------------------------------------
def test_reactive_plant_without_added_mass_or_wake_is_the_drag_plant_on_the_rail():
    """hydrodynamics 'reactive' with every added mass and inertia zero and beta_te = 0, on the rail, against the
    paper's drag plant: every output of the drag plant equal to 1e-12 of its range over 1 s of torques in a
    non-uniform current. Catches a reactive path whose rigid part, drag or bookkeeping departs from the
    paper's model (the two paths share no code: the drag plant keeps its own unrolled RK4)."""
    rigid = {k: v for k, v in GEOMETRY.items() if not k.startswith("added_")}
    no_water = {k: 0.0 for k in GEOMETRY if k.startswith("added_")}
    drag = FishPlantParameters(actuation="torque", theta21_0=0.3, speed_0=0.2, **rigid)
    reactive_ = _params(head_motion="rail", beta_te=0.0, theta21_0=0.3, speed_0=0.2, **rigid, **no_water)
    runs = []
    for params in (drag, reactive_):
        model = FishPlantModel(params)
        model.initialize(0.0, model.default_inputs())
        u = model.default_inputs()
        rows = []
        for k in range(500):
            t = k * 2e-3
            w = 2 * math.pi * 2.0 * t
            u[:8] = (1.5 * math.sin(w), 0.6 * math.sin(w - 1.2), 0.1, 0.02, 0.05 * math.sin(t), -0.04, 0.12, 0.03)
            model.step(t, 2e-3, u)
            rows.append(model.outputs(u))
        runs.append(np.array(rows))
    for name, j in OUT.items():
        a, b = runs[0][:, j], runs[1][:, j]
        assert np.max(np.abs(a - b)) <= 1e-12 * max(np.max(np.abs(a)), 1e-300), name
    assert np.ptp(runs[0][:, OUT["x"]]) > 0.01
