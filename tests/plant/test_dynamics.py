"""D(q), H(q, qdot), the generalized forces and the outputs against independent symbolic derivations.

Two derivations written here from scratch with sympy, not from the model's code:

- in the paper's frame, D and H from the kinetic energy by Lagrange's equations (Eq. 3, 8);
- in the world frame (x forward, the paper's frame turned by 180 degrees), the complete accelerations:
  Lagrange's equations of the kinetic energy with generalized forces by virtual work of the drag at the
  pressure points (world-frame flow), the head drag and the joint torques; plus the world positions,
  forces and powers the model outputs.
"""

from __future__ import annotations

import numpy as np
import pytest

sp = pytest.importorskip("sympy")

from fmus.plant.model import FishPlantModel  # noqa: E402

from .gait import torque_inputs, torque_parameters  # noqa: E402

P = torque_parameters()
RNG = np.random.default_rng(20210908)
N_STATES = 25


def _lagrange(T, q, qd, qdd):
    """Lagrange's left-hand sides E_i = d/dt dT/dqd_i - dT/dq_i, with d/dt by the chain rule."""
    rows = []
    for i in range(len(q)):
        p_i = sp.diff(T, qd[i])
        ddt = sum(sp.diff(p_i, q[j]) * qd[j] + sp.diff(p_i, qd[j]) * qdd[j] for j in range(len(q)))
        rows.append(sp.expand(ddt - sp.diff(T, q[i])))
    return sp.Matrix(rows)


def _velocity(r, q, qd):
    return sp.Matrix([sum(sp.diff(r[k], q[j]) * qd[j] for j in range(len(q))) for k in range(2)])


@pytest.fixture(scope="module")
def paper_frame():
    """D(q) and H(q, qdot) in the paper's frame, q = (theta10, theta21, X0), body toward +x of the head."""
    th1, th2, X = sp.symbols("theta10 theta21 X0")
    w1, w2, Xd = sp.symbols("omega10 omega21 X0dot")
    a1, a2, Xdd = sp.symbols("alpha1 alpha2 X0ddot")
    q, qd, qdd = [th1, th2, X], [w1, w2, Xd], [a1, a2, Xdd]
    p = {k: sp.Float(getattr(P, k)) for k in ("m0", "m1", "m2", "L1", "Lc1", "Lc2", "Jc1", "Jc2")}
    rc1 = sp.Matrix([X + p["Lc1"] * sp.cos(th1), p["Lc1"] * sp.sin(th1)])
    j2 = sp.Matrix([X + p["L1"] * sp.cos(th1), p["L1"] * sp.sin(th1)])
    rc2 = j2 + p["Lc2"] * sp.Matrix([sp.cos(th1 + th2), sp.sin(th1 + th2)])
    vc1, vc2 = _velocity(rc1, q, qd), _velocity(rc2, q, qd)
    T = (
        p["m0"] * Xd**2 + p["m1"] * vc1.dot(vc1) + p["Jc1"] * w1**2 + p["m2"] * vc2.dot(vc2) + p["Jc2"] * (w1 + w2) ** 2
    ) / 2
    E = _lagrange(T, q, qd, qdd)
    D = E.jacobian(qdd)
    H = sp.expand(E - D * sp.Matrix(qdd))
    return (
        sp.lambdify([th1, th2], D.tolist(), "math"),
        sp.lambdify([th1, th2, w1, w2, Xd], list(H), "math"),
        sp.lambdify([th1, th2, w1, w2, Xd], T, "math"),
    )


def test_mass_matrix_and_bias_forces_match_the_lagrangian(paper_frame):
    D_ref, H_ref, _ = paper_frame
    model = FishPlantModel(torque_parameters())
    for _ in range(N_STATES):
        th1, th2 = RNG.uniform(-np.pi, np.pi, 2)
        w1, w2, xd = RNG.uniform(-15, 15), RNG.uniform(-25, 25), RNG.uniform(-1, 1)
        D = model.mass_matrix(th1, th2)
        np.testing.assert_allclose(
            D, np.array(D_ref(th1, th2), float), rtol=1e-13, atol=1e-15, err_msg=f"D at theta = ({th1}, {th2})"
        )
        np.testing.assert_array_equal(D, D.T, err_msg="D must be symmetric")
        assert np.all(np.linalg.eigvalsh(D) > 0), "D must be positive definite"
        H = model.bias_forces(th1, th2, w1, w2)
        np.testing.assert_allclose(
            H,
            np.array(H_ref(th1, th2, w1, w2, xd), float).ravel(),
            rtol=1e-12,
            atol=1e-12 * (1 + np.abs(H).max()),
            err_msg=f"H at state ({th1}, {th2}, {w1}, {w2}, {xd})",
        )


def test_appendix_D_as_printed_agrees(paper_frame):
    """The Appendix's D(Q) entries (which the misprints do not touch) against the derivation."""
    D_ref = paper_frame[0]
    p = P
    for th1, th2 in RNG.uniform(-np.pi, np.pi, (5, 2)):
        th20 = th1 + th2
        D = np.array(
            [
                [
                    p.Jc1 + p.Jc2 + p.m1 * p.Lc1**2 + p.m2 * (p.L1**2 + p.Lc2**2 + 2 * p.L1 * p.Lc2 * np.cos(th2)),
                    p.Jc2 + p.m2 * (p.Lc2**2 + p.L1 * p.Lc2 * np.cos(th2)),
                    -p.m1 * p.Lc1 * np.sin(th1) - p.m2 * (p.L1 * np.sin(th1) + p.Lc2 * np.sin(th20)),
                ],
                [0, p.m2 * p.Lc2**2 + p.Jc2, -p.m2 * p.Lc2 * np.sin(th20)],
                [0, 0, p.m0 + p.m1 + p.m2],
            ]
        )
        D = np.triu(D) + np.triu(D, 1).T
        np.testing.assert_allclose(D, np.array(D_ref(th1, th2), float), rtol=1e-13)


@pytest.fixture(scope="module")
def world_frame():
    """Accelerations and outputs in the world frame, q = (theta10, theta21, x), x where the head points."""
    th1, th2, x = sp.symbols("theta10 theta21 x")
    w1, w2, xd = sp.symbols("omega10 omega21 xdot")
    a1, a2, xdd = sp.symbols("alpha1 alpha2 xddot")
    M1, M2, u0, u1, v1, u2, v2 = sp.symbols("M1 M2 u0 u1 v1 u2 v2")
    q, qd, qdd = [th1, th2, x], [w1, w2, xd], [a1, a2, xdd]
    p = {
        k: sp.Float(getattr(P, k))
        for k in (
            "m0",
            "m1",
            "m2",
            "L1",
            "Lc1",
            "Ld1",
            "Lc2",
            "Ld2",
            "Jc1",
            "Jc2",
            "A0",
            "A1",
            "A2",
            "C0",
            "C1",
            "C2",
            "rho",
        )
    }
    th20 = th1 + th2
    e1 = sp.Matrix([-sp.cos(th1), -sp.sin(th1)])  # along the body, from joint 1 toward the tail
    e2 = sp.Matrix([-sp.cos(th20), -sp.sin(th20)])  # along the tail, from joint 2
    head = sp.Matrix([x, 0])
    j2 = head + p["L1"] * e1
    rc1, rc2 = head + p["Lc1"] * e1, j2 + p["Lc2"] * e2
    p1, p2 = head + p["Ld1"] * e1, j2 + p["Ld2"] * e2
    vc1, vc2 = _velocity(rc1, q, qd), _velocity(rc2, q, qd)
    T = (
        p["m0"] * xd**2 + p["m1"] * vc1.dot(vc1) + p["Jc1"] * w1**2 + p["m2"] * vc2.dot(vc2) + p["Jc2"] * (w1 + w2) ** 2
    ) / 2

    def drag(r, e, rho_c_a, flow):
        n = sp.Matrix([-e[1], e[0]])  # a unit normal of the plate (its sign cancels in the drag law)
        wn = (_velocity(r, q, qd) - flow).dot(n)
        return -rho_c_a / 2 * sp.Abs(wn) * wn * n

    F1 = drag(p1, e1, p["rho"] * p["C1"] * p["A1"], sp.Matrix([u1, v1]))
    F2 = drag(p2, e2, p["rho"] * p["C2"] * p["A2"], sp.Matrix([u2, v2]))
    F0 = -p["rho"] * p["C0"] * p["A0"] / 2 * sp.Abs(xd - u0) * (xd - u0)
    Q = sp.Matrix([F1.dot(p1.diff(qi)) + F2.dot(p2.diff(qi)) + F0 * sp.diff(x, qi) for qi in q])
    Q += sp.Matrix([M1, M2, 0])
    E = _lagrange(T, q, qd, qdd)
    D = E.jacobian(qdd)
    rest = E.subs({a1: 0, a2: 0, xdd: 0})
    args = [th1, th2, x, w1, w2, xd, M1, M2, u0, u1, v1, u2, v2]
    out = sp.Matrix(
        [
            x,
            xd,
            th1,
            th2,
            w1,
            w2,
            head[0],
            head[1],
            p1[0],
            p1[1],
            p2[0],
            p2[1],
            F1[0] + F2[0],
            F0,
            M1,
            M2,
            M1 * w1,
            M2 * w2,
            T,
            F0 * xd + F1.dot(_velocity(p1, q, qd)) + F2.dot(_velocity(p2, q, qd)),
        ]
    )
    return (
        sp.lambdify(args, D.tolist(), "math"),
        sp.lambdify(args, list(Q - rest), "math"),
        sp.lambdify(args, list(out), "math"),
    )


def _random_world_case():
    state = [
        *RNG.uniform(-1.2, 1.2, 2),
        RNG.uniform(-5, 5),
        RNG.uniform(-12, 12),
        RNG.uniform(-20, 20),
        RNG.uniform(-1, 1),
    ]
    inputs = [*RNG.uniform(-5, 5, 2), *RNG.uniform(-0.6, 0.6, 6)]  # M1, M2, u0, v0, u1, v1, u2, v2
    return state, inputs


def test_accelerations_match_the_world_frame_derivation(world_frame):
    D_ref, b_ref, _ = world_frame
    for _ in range(N_STATES):
        (th1, th2, x, w1, w2, xd), (M1, M2, u0, v0, u1, v1, u2, v2) = _random_world_case()
        args = (th1, th2, x, w1, w2, xd, M1, M2, u0, u1, v1, u2, v2)
        acc_ref = np.linalg.solve(np.array(D_ref(*args), float), np.array(b_ref(*args), float).ravel())
        model = FishPlantModel(torque_parameters())
        # the model's state is in the paper frame: X0 = -x, X0dot = -xdot
        d = model.derivatives([th1, th2, -x, w1, w2, -xd], torque_inputs(M1, M2, (u0, v0, u1, v1, u2, v2)))
        np.testing.assert_allclose(d[:3], [w1, w2, -xd], rtol=0, atol=0)
        np.testing.assert_allclose(
            [d[3], d[4], -d[5]],
            acc_ref,
            rtol=1e-10,
            atol=1e-10 * np.abs(acc_ref).max(),
            err_msg=f"accelerations at state {args[:6]}, inputs {args[6:]}",
        )


def test_outputs_match_the_world_frame_derivation(world_frame):
    out_ref = world_frame[2]
    for _ in range(N_STATES):
        (th1, th2, x, w1, w2, xd), u = _random_world_case()
        params = torque_parameters(theta10_0=th1, theta21_0=th2, x_0=x, omega10_0=w1, omega21_0=w2, speed_0=xd)
        model = FishPlantModel(params)
        model.initialize(0.0, model.default_inputs())
        M1, M2, u0, v0, u1, v1, u2, v2 = u
        expected = np.array(out_ref(th1, th2, x, w1, w2, xd, M1, M2, u0, u1, v1, u2, v2), float).ravel()
        got = model.outputs(np.array(u))
        names = [p.name for p in FishPlantModel.OUTPUTS]
        assert names.index("hydro_power") == len(expected) - 1  # the integrals follow; test_physics checks them
        for name, g, e in zip(names, got, expected, strict=False):
            np.testing.assert_allclose(g, e, rtol=1e-11, atol=1e-12, err_msg=f"output {name}")
