"""An independent reference for the reactive, free-head fish: written from first principles for the tests.

Nothing here is taken from the plant's code. The fish is three rigid parts in the horizontal plane with
generalized coordinates ``q = (x, y, psi, theta10, theta21)`` (world frame, counter-clockwise angles positive):
``(x, y)`` is joint 1 (the head point P0), ``psi`` the heading of the head's forward axis, the body's forward axis
has the absolute angle ``psi + theta10`` and the tail's ``psi + theta10 + theta21``. The head's centre of mass lies
``Lc0`` ahead of joint 1; the body lies behind joint 1 (centre of mass ``Lc1``, pressure point P1 ``Ld1``, joint 2
``L1`` behind it), the tail behind joint 2 (``Lc2``, P2 ``Ld2``, trailing edge ``L2``).

Kinetic energy of the structure plus Kirchhoff's kinetic energy of the water for parts without hydrodynamic
interaction, with ``w_k`` the velocity of part k's added-mass centre relative to the water, ``t_k`` its forward
axis, ``n_k`` its normal and ``Omega_k`` its angular velocity::

    T = sum_k 1/2 m_k |v_ck|^2 + 1/2 J_k Omega_k^2                                (structure)
      + sum_k 1/2 [ mt_k (w_k . t_k)^2 + mn_k (w_k . n_k)^2 + Ia_k Omega_k^2 ]     (water)

with the added-mass centres at the head's centre of mass, P1 and P2, and no axial added mass on the plates.
Lagrange's equations in still water, ``d/dt dT/dqdot - dT/dq = Q``, give ``M(q) qddot + h(q, qdot) = Q``; sympy
does the differentiation (:func:`lagrangian`). The numeric helpers beside it (kinematics of the trailing edge,
impulse, computed torques) use only numpy and the lambdified matrices.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, fields

import numpy as np
import sympy as sp


@dataclass(frozen=True)
class Fish:
    """The parameters the reference needs [kg, m, kg.m^2]; :meth:`of` reads them off a plant parameter object."""

    m0: float
    m1: float
    m2: float
    Lc0: float
    J0: float
    L1: float
    Lc1: float
    Ld1: float
    Jc1: float
    L2: float
    Lc2: float
    Ld2: float
    Jc2: float
    added_mass_head_axial: float
    added_mass_head_lateral: float
    added_inertia_head: float
    added_mass_body: float
    added_inertia_body: float
    added_mass_tail: float
    added_inertia_tail: float

    @classmethod
    def of(cls, params) -> Fish:
        """The reference parameters of a plant parameter object (attributes of the same names)."""
        return cls(**{f.name: float(getattr(params, f.name)) for f in fields(cls)})

    def values(self) -> tuple[float, ...]:
        return tuple(getattr(self, f.name) for f in fields(self))

    def rigid(self) -> Fish:
        """The same fish without water (every added mass and inertia zero)."""
        return Fish(**{**self.__dict__, **{f.name: 0.0 for f in fields(self) if f.name.startswith("added_")}})


_NAMES = tuple(f.name for f in fields(Fish))


def _unit(a):
    return sp.Matrix([sp.cos(a), sp.sin(a)]), sp.Matrix([-sp.sin(a), sp.cos(a)])


@functools.cache
def _derivation():
    """Symbolic T_structure, T_water, M and h of the 5-DOF fish in a uniform current (ux, uy), lambdified in
    (q, qdot, parameters, current)."""
    q = sp.symbols("x y psi theta10 theta21")
    qd = sp.symbols("xd yd psid omega10 omega21")
    P = dict(zip(_NAMES, sp.symbols(_NAMES), strict=True))
    current = sp.symbols("ux uy")
    x, y, psi, th1, th2 = q
    p0 = sp.Matrix([x, y])
    a0, a1, a2 = psi, psi + th1, psi + th1 + th2
    (t0, n0), (t1, n1), (t2, n2) = _unit(a0), _unit(a1), _unit(a2)
    j2 = p0 - P["L1"] * t1

    def vel(r):
        return sp.Matrix([sum(sp.diff(r[i], q[j]) * qd[j] for j in range(5)) for i in range(2)])

    def rate(a):
        return sum(sp.diff(a, q[j]) * qd[j] for j in range(5))

    rc = (p0 + P["Lc0"] * t0, p0 - P["Lc1"] * t1, j2 - P["Lc2"] * t2)  # centres of mass
    ra = (p0 + P["Lc0"] * t0, p0 - P["Ld1"] * t1, j2 - P["Ld2"] * t2)  # added-mass centres
    om = (rate(a0), rate(a1), rate(a2))
    mass, inertia = (P["m0"], P["m1"], P["m2"]), (P["J0"], P["Jc1"], P["Jc2"])
    axial = (P["added_mass_head_axial"], 0, 0)
    normal = (P["added_mass_head_lateral"], P["added_mass_body"], P["added_mass_tail"])
    ia = (P["added_inertia_head"], P["added_inertia_body"], P["added_inertia_tail"])
    axes = ((t0, n0), (t1, n1), (t2, n2))
    T_s = sum(mass[k] * vel(rc[k]).dot(vel(rc[k])) + inertia[k] * om[k] ** 2 for k in range(3)) / 2
    T_w = 0
    for k in range(3):
        w = vel(ra[k]) - sp.Matrix(current)  # relative to the water
        t, n = axes[k]
        T_w += (axial[k] * w.dot(t) ** 2 + normal[k] * w.dot(n) ** 2 + ia[k] * om[k] ** 2) / 2
    T = T_s + T_w
    # Lagrange: M = d2T/dqdot2; with qddot = 0, d/dt dT/dqdot_i = sum_j d(dT/dqdot_i)/dq_j qdot_j
    dT = [sp.diff(T, v) for v in qd]
    M = sp.Matrix(5, 5, lambda i, j: sp.diff(dT[i], qd[j]))
    h = sp.Matrix([sum(sp.diff(dT[i], q[j]) * qd[j] for j in range(5)) - sp.diff(T, q[i]) for i in range(5)])
    args = (q, qd, tuple(P.values()), current)
    edge = j2 - P["L2"] * t2
    return (
        sp.lambdify(args, M, "numpy", cse=True),
        sp.lambdify(args, h, "numpy", cse=True),
        sp.lambdify(args, T_s, "math"),
        sp.lambdify(args, T_w, "math"),
        sp.lambdify(args, [*edge, *vel(edge), a2], "math"),
    )


def mass_matrix(fish: Fish, q) -> np.ndarray:
    """M(q) (5x5) [kg, kg.m, kg.m^2] of structure plus water."""
    return np.array(_derivation()[0](tuple(q), (0.0,) * 5, fish.values(), (0.0, 0.0)), float)


def velocity_terms(fish: Fish, q, qd, current=(0.0, 0.0)) -> np.ndarray:
    """h(q, qdot) (5,) of M qddot + h = Q [N, N, N.m, N.m, N.m] in still water or a uniform, steady current
    (ux, uy) [m/s], where the Lagrangian of the velocities relative to the water is exact."""
    return np.array(_derivation()[1](tuple(q), tuple(qd), fish.values(), tuple(current)), float).ravel()


def energies(fish: Fish, q, qd, current=(0.0, 0.0)) -> tuple[float, float]:
    """(structure, water) kinetic energy [J], the water's relative to a uniform current (ux, uy) [m/s]."""
    d, args = _derivation(), (tuple(q), tuple(qd), fish.values(), tuple(current))
    return d[2](*args), d[3](*args)


def impulse(fish: Fish, q, qd) -> np.ndarray:
    """Total impulse of fish and water in still water: (Px, Py) [N.s] and the angular impulse about the origin
    [N.m.s], the Noether charges of translation and of a rotation of everything about the world origin
    (``dx = -y, dy = x, dpsi = 1``) of p = dT/dqdot = M qdot."""
    p = mass_matrix(fish, q) @ np.asarray(qd, float)
    x, y = q[0], q[1]
    return np.array([p[0], p[1], p[2] + x * p[1] - y * p[0]])


def trailing_edge(fish: Fish, q, qd) -> tuple[np.ndarray, np.ndarray, float]:
    """World position and velocity of the tail's trailing edge and the tail's absolute angle [m, m/s, rad]."""
    ex, ey, vx, vy, a2 = _derivation()[4](tuple(q), tuple(qd), fish.values(), (0.0, 0.0))
    return np.array([ex, ey]), np.array([vx, vy]), a2


def lighthill_force(m_te: float, velocity_rel, tail_angle: float) -> tuple[np.ndarray, float]:
    """Lighthill's large-amplitude trailing-edge force [N] and wake power [W] from the edge velocity relative to
    the water: with it written u t + w n, F = -m w u n + 1/2 m w^2 t, wake power 1/2 m w^2 u."""
    t = np.array([math.cos(tail_angle), math.sin(tail_angle)])
    n = np.array([-t[1], t[0]])
    u, w = float(velocity_rel @ t), float(velocity_rel @ n)
    return -m_te * w * u * n + 0.5 * m_te * w * w * t, 0.5 * m_te * w * w * u


def shape_torques(fish: Fish, q, qd, shape_acc) -> np.ndarray:
    """Joint torques (M1, M2) [N.m] that give the shape accelerations ``shape_acc`` to the free fish in still water
    (no force on x, y, psi): solve M qddot + h = (0, 0, 0, M1, M2) with qddot[3:] given."""
    M, h = mass_matrix(fish, q), velocity_terms(fish, q, qd)
    r = np.asarray(shape_acc, float)
    g = np.linalg.solve(M[:3, :3], -(M[:3, 3:] @ r + h[:3]))
    return M[3:, :3] @ g + M[3:, 3:] @ r + h[3:]


def group_velocity(fish: Fish, q, shape_rate) -> np.ndarray:
    """(xdot, ydot, psidot) of a free fish of zero impulse for the shape velocity (Kanso's reconstruction)."""
    M = mass_matrix(fish, q)
    return np.linalg.solve(M[:3, :3], -M[:3, 3:] @ np.asarray(shape_rate, float))
