"""Reactive hydrodynamics of the fish: rigid plus added mass, Lighthill's trailing-edge force, a free head.

Pure functions (``math`` and numpy, no FMI) used by :class:`~.model.FishPlantModel` whenever
``hydrodynamics = "reactive"`` or ``head_motion = "free"``; the derivation is in docs/plant.md.

Convention (world frame, counter-clockwise angles positive). Generalized coordinates
``q = (x, y, psi, theta10, theta21)``: ``(x, y)`` is joint 1 (the head point P0), ``psi`` the heading of the
head's forward axis from world +x; the body's forward axis has the absolute angle ``phi1 = psi + theta10``,
the tail's ``phi2 = psi + theta10 + theta21`` (``phi0 = psi``). With ``e_k = (cos phi_k, sin phi_k)`` (forward
axis) and ``n_k = (-sin phi_k, cos phi_k)`` (left normal) the points are::

    head centre of mass  C0 = P0 + Lc0 e0          (ahead of joint 1)
    body point at s      P0 - s e1                  (Lc1: centre of mass, Ld1: pressure point P1)
    joint 2              P0 - L1 e1
    tail point at s      P0 - L1 e1 - s e2          (Lc2, Ld2: P2, L2: the trailing edge)

so every point's velocity is ``V0 + sum_j c_j phid_j n_j`` with constant coefficients ``c_j``. The
computation runs in the rates ``z = (xd, yd, phid0, phid1, phid2) = B qdot`` (B constant) and is transformed
back: ``M_q = B^T M_z B``, ``h_q = B^T h_z``. The rail (head_motion "rail") keeps ``y = psi = 0``: its
coordinates are ``(x, theta10, theta21)``, the sub-block (0, 3, 4).

Kinetic energy: the rigid parts (masses m0, m1, m2 at C0 and the centres of mass, yaw inertias J0, Jc1, Jc2)
and the water's, ``T_w = 1/2 sum_k [mt_k (w_k.e_k)^2 + mn_k (w_k.n_k)^2 + Ia_k phid_k^2]`` over the head
(centre C0, axial and lateral added mass), the body plate (centre P1) and the tail plate (centre P2; the
plates' axial added mass is zero), ``w_k`` the centre's velocity relative to the water there. The equations
of motion ``M(q) qddot + h(q, qdot) = Q`` follow from Lagrange's equations with the water's velocity ``U_k``
held (exact in still water and a uniform current); in an accelerating flow the added-mass force uses the
acceleration relative to the water, ``vdot_k - A_k`` (``A_k`` the water's acceleration at the centre: the
Morison-type approximation for thin bodies; the head's Froude-Krylov force, its displaced mass times
``A_k``, is left out with the plates'). For one centre with tensor ``K = mt e e^T + mn n n^T``::

    h += G^T [K (a_b - A) + phid_k (mt - mn) (n (e.w) + e (n.w))],   h_phi_k -= (mt - mn) (e.w) (n.w)

with ``G`` the centre's velocity Jacobian in z and ``a_b = -sum_j c_j phid_j^2 e_j`` its velocity-product
acceleration; the last term is the Munk moment.
"""

from __future__ import annotations

import ctypes
import math
from pathlib import Path
from types import SimpleNamespace
from typing import Any, Sequence

import numpy as np

from ..common import native


class ReactiveConstants:
    """Constants of the reactive dynamics derived once from the plant's parameters.

    ``elements``: per mass element ``(k, c0, c1, c2, mt, mn, mta, mna, point)``: the part whose axis it
    follows, the point's coefficients, the total (rigid plus added) axial and normal mass that enters the
    mass matrix, the added part alone (for the relative-velocity and Munk terms), and the flow sample (0, 1,
    2 for P0, P1, P2; -1: rigid only). ``inertia``: the yaw inertia of each part, rigid plus added.
    """

    def __init__(self, p: Any) -> None:
        mha, mhl, mb, mt = p.added_mass_head_axial, p.added_mass_head_lateral, p.added_mass_body, p.added_mass_tail
        rows = [
            (0, p.Lc0, 0.0, 0.0, p.m0 + mha, p.m0 + mhl, mha, mhl, 0),
            (1, 0.0, -p.Lc1, 0.0, p.m1, p.m1, 0.0, 0.0, -1),
            (1, 0.0, -p.Ld1, 0.0, 0.0, mb, 0.0, mb, 1),
            (2, 0.0, -p.L1, -p.Lc2, p.m2, p.m2, 0.0, 0.0, -1),
            (2, 0.0, -p.L1, -p.Ld2, 0.0, mt, 0.0, mt, 2),
        ]
        # an element without mass contributes exact zeros: leave it out (also the head's added mass when 0)
        self.elements = tuple(r for r in rows if r[4] != 0.0 or r[5] != 0.0)
        self.added = tuple((r[0], r[1], r[2], r[3], r[6], r[7], r[8]) for r in rows if r[6] != 0.0 or r[7] != 0.0)
        self.inertia = (p.J0 + p.added_inertia_head, p.Jc1 + p.added_inertia_body, p.Jc2 + p.added_inertia_tail)
        self.added_inertia = (p.added_inertia_head, p.added_inertia_body, p.added_inertia_tail)
        self.rigid = tuple(
            (k, c0, c1, c2, m)
            for k, c0, c1, c2, m in (
                (0, p.Lc0, 0.0, 0.0, p.m0),
                (1, 0.0, -p.Lc1, 0.0, p.m1),
                (2, 0.0, -p.L1, -p.Lc2, p.m2),
            )
        )
        self.rigid_inertia = (p.J0, p.Jc1, p.Jc2)
        self.m_te = p.beta_te * p.rho * math.pi * (0.5 * p.h_te) ** 2
        self.L1, self.L2, self.Ld1, self.Ld2, self.Lc0 = p.L1, p.L2, p.Ld1, p.Ld2, p.Lc0
        self.k0 = 0.5 * p.rho * p.C0 * p.A0
        self.k_lat = 0.5 * p.rho * p.C_head_lateral * p.A_head_lateral
        self.k1 = 0.5 * p.rho * p.C1 * p.A1
        self.k2 = 0.5 * p.rho * p.C2 * p.A2


_ZERO6 = (0.0,) * 6


def _trig(psi: float, th1: float, th2: float) -> tuple[tuple[float, float], ...]:
    p1 = psi + th1
    p2 = p1 + th2
    return ((math.cos(psi), math.sin(psi)), (math.cos(p1), math.sin(p1)), (math.cos(p2), math.sin(p2)))


def _to_q(v: list[float]) -> list[float]:
    """B^T v for a vector in the z rates: (v0, v1, v2 + v3 + v4, v3 + v4, v4)."""
    return [v[0], v[1], v[2] + v[3] + v[4], v[3] + v[4], v[4]]


def system_z(
    c: ReactiveConstants,
    cs: tuple,
    z: Sequence[float],
    flow: Sequence[float] = _ZERO6,
    flow_acc: Sequence[float] = _ZERO6,
) -> tuple[list[list[float]], list[float], list]:
    """Mass matrix ``M_z`` (5 x 5 lists) and velocity terms ``h_z`` in the rates z, and per added-mass centre
    ``(k, mta, mna, e, n, w, v, a_b, cols, U, A)`` for the post-solve forces.

    ``cs``: ``(cos, sin)`` of the three absolute angles; ``flow``, ``flow_acc``: the water's velocity and
    acceleration (x, y) at P0, P1, P2 [m/s, m/s2].
    """
    M = [[0.0] * 5 for _ in range(5)]
    h = [0.0] * 5
    xd, yd = z[0], z[1]
    rates = z[2:5]
    added = []
    for k, c0, c1, c2, mt, mn, mta, mna, point in c.elements:
        ck, sk = cs[k]
        vx, vy, abx, aby = xd, yd, 0.0, 0.0
        cols = [(0, 1.0, 0.0), (1, 0.0, 1.0)]
        for j, cj in ((0, c0), (1, c1), (2, c2)):
            if cj != 0.0:
                cj_, sj = cs[j]
                r = rates[j]
                vx -= cj * r * sj
                vy += cj * r * cj_
                abx -= cj * r * r * cj_
                aby -= cj * r * r * sj
                cols.append((2 + j, -cj * sj, cj * cj_))
        kxx = mt * ck * ck + mn * sk * sk
        kxy = (mt - mn) * ck * sk
        kyy = mt * sk * sk + mn * ck * ck
        for ia, gax, gay in cols:
            kgx = kxx * gax + kxy * gay
            kgy = kxy * gax + kyy * gay
            row = M[ia]
            for ib, gbx, gby in cols:
                row[ib] += gbx * kgx + gby * kgy
        fx = kxx * abx + kxy * aby
        fy = kxy * abx + kyy * aby
        if point >= 0:
            ux, uy = flow[2 * point], flow[2 * point + 1]
            ax, ay = flow_acc[2 * point], flow_acc[2 * point + 1]
            wx, wy = vx - ux, vy - uy
            wt = wx * ck + wy * sk
            wn = -wx * sk + wy * ck
            axx = mta * ck * ck + mna * sk * sk
            axy = (mta - mna) * ck * sk
            ayy = mta * sk * sk + mna * ck * ck
            dm = mta - mna
            om = rates[k]
            # -K_a A, and Kdot_a w = phid_k (mt - mn) (n (e.w) + e (n.w))
            fx += -(axx * ax + axy * ay) + om * dm * (-sk * wt + ck * wn)
            fy += -(axy * ax + ayy * ay) + om * dm * (ck * wt + sk * wn)
            h[2 + k] -= dm * wt * wn
            added.append((k, axx, axy, ayy, dm, ck, sk, wx, wy, wt, wn, vx, vy, abx, aby, cols, ux, uy, ax, ay))
        for ia, gax, gay in cols:
            h[ia] += gax * fx + gay * fy
    for k in range(3):
        M[2 + k][2 + k] += c.inertia[k]
    return M, h, added


def to_q_matrix(Mz: list[list[float]]) -> list[list[float]]:
    """B^T M_z B (5 x 5 lists)."""
    rows = [_to_q(r) for r in Mz]  # M_z B: columns combined
    cols = list(zip(*rows, strict=True))
    out_t = [_to_q(list(col)) for col in cols]  # B^T (M_z B): rows combined, transposed
    return [list(r) for r in zip(*out_t, strict=True)]


def rates(psid: float, th1d: float, th2d: float) -> tuple[float, float, float]:
    """Absolute angular rates (phid0, phid1, phid2) [rad/s] from (psid, theta10d, theta21d)."""
    p1 = psid + th1d
    return psid, p1, p1 + th2d


def _constants(params: Any) -> ReactiveConstants:
    return params if isinstance(params, ReactiveConstants) else ReactiveConstants(params)


def mass_matrix(params: Any, q: Sequence[float]) -> np.ndarray:
    """Mass matrix M(q) [kg, kg.m, kg.m2], rigid plus added, in ``q = (x, y, psi, theta10, theta21)``.

    ``params``: the plant's parameters (:class:`~.model.FishPlantParameters`) or a :class:`ReactiveConstants`.
    The rail's matrix is the (x, theta10, theta21) sub-block, ``M[np.ix_([0, 3, 4], [0, 3, 4])]``.
    """
    c = _constants(params)
    Mz, _, _ = system_z(c, _trig(q[2], q[3], q[4]), (0.0,) * 5)
    return np.array(to_q_matrix(Mz))


def velocity_terms(
    params: Any,
    q: Sequence[float],
    qdot: Sequence[float],
    flow: Sequence[float] = _ZERO6,
    flow_acc: Sequence[float] = _ZERO6,
) -> np.ndarray:
    """Velocity terms h(q, qdot) [N, N, N.m, N.m, N.m] of ``M qddot + h = Q``: Coriolis, centrifugal and Munk.

    Still water by default (no drag, no trailing-edge force); ``flow`` and ``flow_acc`` (x, y at P0, P1,
    P2) give the relative-velocity form and the Morison-type acceleration term.
    """
    c = _constants(params)
    z = (qdot[0], qdot[1], *rates(qdot[2], qdot[3], qdot[4]))
    _, hz, _ = system_z(c, _trig(q[2], q[3], q[4]), z, flow, flow_acc)
    return np.array(_to_q(hz))


def trailing_edge_force(
    params: Any, q: Sequence[float], qdot: Sequence[float], flow_velocity_at_edge: Sequence[float]
) -> tuple[float, float, float]:
    """Lighthill's large-amplitude force at the tail's trailing edge (world frame) and the wake's power.

    With the edge's velocity relative to the water written ``u t + w n`` (``t = e2`` the tail's forward axis,
    ``n = n2`` its left normal), ``F = -m_te w u n + 1/2 m_te w^2 t``, ``m_te = beta_te rho pi (h_te/2)^2``
    [kg/m]; the power shed into the wake is ``1/2 m_te w^2 u`` (so ``F.(u t + w n)`` is its negative).

    Returns
    -------
    Fx, Fy : float
        Force [N].
    wake_power : float
        [W].
    """
    c = _constants(params)
    cs = _trig(q[2], q[3], q[4])
    _, ph1, ph2 = rates(qdot[2], qdot[3], qdot[4])
    return _edge(c, cs, qdot[0], qdot[1], ph1, ph2, flow_velocity_at_edge[0], flow_velocity_at_edge[1])[:3]


def _edge(c, cs, xd, yd, ph1, ph2, ux, uy):
    (c1, s1), (c2, s2) = cs[1], cs[2]
    L1, L2 = c.L1, c.L2
    wx = xd + L1 * ph1 * s1 + L2 * ph2 * s2 - ux
    wy = yd - L1 * ph1 * c1 - L2 * ph2 * c2 - uy
    u = wx * c2 + wy * s2
    w = -wx * s2 + wy * c2
    m = c.m_te
    ft = 0.5 * m * w * w
    fn = -m * w * u
    return ft * c2 - fn * s2, ft * s2 + fn * c2, ft * u, ux, uy


def kinetic_energies(c: ReactiveConstants, cs: tuple, z: Sequence[float], flow: Sequence[float]) -> tuple[float, float]:
    """Kinetic energy of the fish's rigid parts and of the water (relative to the water's velocity ``flow`` at P0,
    P1, P2) [J]."""
    xd, yd = z[0], z[1]
    r = z[2:5]
    body = 0.0
    for _k, c0, c1, c2, m in c.rigid:
        vx, vy = _point_velocity(cs, xd, yd, r, c0, c1, c2)
        body += 0.5 * m * (vx * vx + vy * vy)
    water = 0.0
    for k, c0, c1, c2, mta, mna, point in c.added:
        vx, vy = _point_velocity(cs, xd, yd, r, c0, c1, c2)
        wx, wy = vx - flow[2 * point], vy - flow[2 * point + 1]
        ck, sk = cs[k]
        wt = wx * ck + wy * sk
        wn = -wx * sk + wy * ck
        water += 0.5 * (mta * wt * wt + mna * wn * wn)
    for k in range(3):
        body += 0.5 * c.rigid_inertia[k] * r[k] * r[k]
        water += 0.5 * c.added_inertia[k] * r[k] * r[k]
    return body, water


def _point_velocity(cs, xd, yd, r, c0, c1, c2):
    vx, vy = xd, yd
    for j, cj in ((0, c0), (1, c1), (2, c2)):
        if cj != 0.0:
            vx -= cj * r[j] * cs[j][1]
            vy += cj * r[j] * cs[j][0]
    return vx, vy


def solve(M: list[list[float]], b: list[float], idx: Sequence[int]) -> list[float]:
    """Solve the sub-system ``M[idx, idx] x = b[idx]`` (symmetric positive definite) by Gaussian elimination
    without pivoting; the result is zero outside ``idx`` (5 values)."""
    n = len(idx)
    A = [[M[i][j] for j in idx] + [b[i]] for i in idx]
    for i in range(n):
        ri = A[i]
        piv = ri[i]
        for r in range(i + 1, n):
            rr = A[r]
            f = rr[i] / piv
            if f != 0.0:
                for j in range(i + 1, n + 1):
                    rr[j] -= f * ri[j]
    x = [0.0] * n
    for i in range(n - 1, -1, -1):
        ri = A[i]
        s = ri[n]
        for j in range(i + 1, n):
            s -= ri[j] * x[j]
        x[i] = s / ri[i]
    out = [0.0] * 5
    for i, v in zip(idx, x, strict=True):
        out[i] = v
    return out


RAIL = (0, 3, 4)
FREE = (0, 1, 2, 3, 4)


def _generalized_forces(c: ReactiveConstants, free: bool, cs: tuple, z: Sequence[float], flow: Sequence[float]):
    """The drag on the head and the plates and Lighthill's trailing-edge force as generalized forces in z.

    Returns ``(q, head_force, plates_force, flow_power, losses)``: ``q`` (5) [N, N, N.m, N.m, N.m]; the head's
    drag (axial, and lateral with the head free) and the plates' plus the edge's force, world (x, y) [N];
    the forces' power on the water's velocity [W]; ``losses = (head, body, tail, wake, head_lateral)`` [W].
    """
    k0, kl, k1, k2 = c.k0, c.k_lat, c.k1, c.k2
    L1, Ld1, Ld2, Lc0 = c.L1, c.Ld1, c.Ld2, c.Lc0
    xd, yd, ph0, ph1, ph2 = z
    (c0, s0), (c1, s1), (c2, s2) = cs
    u0, v0, u1, v1, u2, v2 = flow
    q = [0.0] * 5
    # head axial drag at P0, along e0
    w0t = (xd - u0) * c0 + (yd - v0) * s0
    f0 = -k0 * abs(w0t) * w0t
    F0x, F0y = f0 * c0, f0 * s0
    head_loss = -f0 * w0t
    lat_loss = 0.0
    if free:  # lateral drag at the head's centre C0 (on the rail the rail takes it and it does no work)
        wln = -(xd - Lc0 * ph0 * s0 - u0) * s0 + (yd + Lc0 * ph0 * c0 - v0) * c0
        fl = -kl * abs(wln) * wln
        F0x, F0y = F0x - fl * s0, F0y + fl * c0
        q[2] += Lc0 * fl  # c0 n0 . F
        lat_loss = -fl * wln
    q[0] += F0x
    q[1] += F0y
    # body plate at P1 (normal n1), tail plate at P2 (normal n2)
    wn1 = -xd * s1 + yd * c1 - Ld1 * ph1 + u1 * s1 - v1 * c1
    fn1 = -k1 * abs(wn1) * wn1
    n12 = c1 * c2 + s1 * s2
    wn2 = -xd * s2 + yd * c2 - L1 * ph1 * n12 - Ld2 * ph2 + u2 * s2 - v2 * c2
    fn2 = -k2 * abs(wn2) * wn2
    F1x, F1y = -fn1 * s1, fn1 * c1
    F2x, F2y = -fn2 * s2, fn2 * c2
    q[3] += -Ld1 * fn1 - L1 * n12 * fn2
    q[4] += -Ld2 * fn2
    Tx, Ty = F1x + F2x, F1y + F2y
    flow_power = F0x * u0 + F0y * v0 + F1x * u1 + F1y * v1 + F2x * u2 + F2y * v2
    wake = 0.0
    if c.m_te != 0.0:
        Fex, Fey, wake, _, _ = _edge(c, cs, xd, yd, ph1, ph2, u2, v2)
        q[3] += -L1 * (-s1 * Fex + c1 * Fey)
        q[4] += -c.L2 * (-s2 * Fex + c2 * Fey)
        flow_power += Fex * u2 + Fey * v2
        Tx += Fex
        Ty += Fey
    q[0] += Tx
    q[1] += Ty
    return q, (F0x, F0y), (Tx, Ty), flow_power, (head_loss, -fn1 * wn1, -fn2 * wn2, wake, lat_loss)


def _added_mass_powers(c: ReactiveConstants, added: list, z: Sequence[float], zd: Sequence[float]):
    """The added-mass forces ``F_a = -(K_a (vdot - A) + Kdot_a w)`` on the fish after the solve: their power
    on the water's velocity plus ``w.K_a A`` (the moving water's work), and their power on the fish with the
    Munk moment's and the added inertia's (docs/plant.md) [W, W]."""
    flow_power = hydro = 0.0
    for k, axx, axy, ayy, dm, ck, sk, wx, wy, wt, wn, vx, vy, abx, aby, cols, ux, uy, ax, ay in added:
        vdx, vdy = abx, aby
        for ia, gax, gay in cols:
            vdx += gax * zd[ia]
            vdy += gay * zd[ia]
        rx, ry = vdx - ax, vdy - ay
        om = z[2 + k]
        fax = -(axx * rx + axy * ry) - om * dm * (-sk * wt + ck * wn)
        fay = -(axy * rx + ayy * ry) - om * dm * (ck * wt + sk * wn)
        flow_power += ux * fax + uy * fay + wx * (axx * ax + axy * ay) + wy * (axy * ax + ayy * ay)
        hydro += vx * fax + vy * fay + om * dm * wt * wn
    for k in range(3):
        hydro -= c.added_inertia[k] * z[2 + k] * zd[2 + k]
    return flow_power, hydro


def make_rhs(c: ReactiveConstants, free: bool, direction: tuple[float, float]):
    """The general right-hand side as a closure: the element-by-element assembly (:func:`system_z`), the
    reference that :func:`make_fast_rhs` is tested against.

    ``rhs(g, M1, M2, flow, flow_acc) -> (qddot (5), powers)`` for the state ``g = (x, y, psi, theta10,
    theta21, xd, yd, psid, theta10d, theta21d)``; ``powers = (flow_power, useful_power, head_loss, body_loss,
    tail_loss, wake_loss, head_lateral_loss, thrust, head_force, hydro_power)`` [W, W, W, W, W, W, W, N, N, W].
    ``direction``: the swimming direction (unit vector) that thrust, head force and useful power project on.
    """
    idx = FREE if free else RAIL
    dx, dy = direction

    def rhs(g, M1, M2, flow, flow_acc):
        cs = _trig(g[2], g[3], g[4])
        z = (g[5], g[6], *rates(g[7], g[8], g[9]))
        Mz, hz, added = system_z(c, cs, z, flow, flow_acc)
        q, (F0x, F0y), (Tx, Ty), flow_power, losses = _generalized_forces(c, free, cs, z, flow)
        Qq = _to_q(q)
        Qq[3] += M1
        Qq[4] += M2
        hq = _to_q(hz)
        acc = solve(to_q_matrix(Mz), [Qq[i] - hq[i] for i in range(5)], idx)
        zd = (acc[0], acc[1], *rates(acc[2], acc[3], acc[4]))
        am_flow, am_hydro = _added_mass_powers(c, added, z, zd)
        head_loss, body_loss, tail_loss, wake, lat_loss = losses
        hydro = flow_power - head_loss - lat_loss - body_loss - tail_loss - wake + am_hydro
        speed = z[0] * dx + z[1] * dy
        thrust = Tx * dx + Ty * dy
        return acc, (
            flow_power + am_flow,
            thrust * speed,
            head_loss,
            body_loss,
            tail_loss,
            wake,
            lat_loss,
            thrust,
            F0x * dx + F0y * dy,
            hydro,
        )

    return rhs


#: The constants of the written-out right-hand side, in the order of the compiled twin's (reactive_native.c).
RHS_CONSTANTS = (
    "m_r",
    "mha",
    "mhl",
    "mb",
    "mt",
    "m_te",
    "half_m_te",
    "L1",
    "L2",
    "Ld1",
    "Ld2",
    "Lc0",
    "a0c",
    "a1c",
    "a2c",
    "d00",
    "d11c",
    "mtL1s",
    "d22",
    "d12c",
    "r0c",
    "r1c",
    "r2c",
    "r12",
    "mtL1",
    "dmh",
    "k0",
    "kl",
    "k1",
    "k2",
)


def rhs_constants(p: Any, reactive: bool) -> dict[str, float]:
    """The constants :func:`make_fast_rhs` and its compiled twin share, derived once from the parameters: the
    masses, the mass matrix's coefficients, the drag coefficients [kg, kg.m, kg.m2, kg/m] (:data:`RHS_CONSTANTS`
    and the added inertias ``iah, iab, iat``). With ``reactive`` false the added masses and the trailing-edge
    mass are zeros."""
    m0, m1, m2 = p.m0, p.m1, p.m2
    if reactive:
        mha, mhl, mb, mt = p.added_mass_head_axial, p.added_mass_head_lateral, p.added_mass_body, p.added_mass_tail
        iah, iab, iat = p.added_inertia_head, p.added_inertia_body, p.added_inertia_tail
        m_te = p.beta_te * p.rho * math.pi * (0.5 * p.h_te) ** 2
    else:
        mha = mhl = mb = mt = iah = iab = iat = m_te = 0.0
    L1, L2, Lc0, Lc1, Lc2, Ld1, Ld2 = p.L1, p.L2, p.Lc0, p.Lc1, p.Lc2, p.Ld1, p.Ld2
    m_r = m0 + m1 + m2
    a0c = (m0 + mhl) * Lc0  # M_v0 = a0c n0
    a1c = m1 * Lc1 + m2 * L1 + mb * Ld1  # M_v1 = -a1c n1 - mt L1 cos(theta21) n2
    a2c = m2 * Lc2 + mt * Ld2  # M_v2 = -a2c n2
    d00 = (m0 + mhl) * Lc0 * Lc0 + p.J0 + iah
    d11c = m1 * Lc1 * Lc1 + m2 * L1 * L1 + mb * Ld1 * Ld1 + p.Jc1 + iab  # + mt L1^2 cos^2(theta21)
    mtL1s = mt * L1 * L1
    d22 = m2 * Lc2 * Lc2 + mt * Ld2 * Ld2 + p.Jc2 + iat
    d12c = a2c * L1  # times cos(theta21)
    r0c = m0 * Lc0  # rigid velocity products
    r1c = m1 * Lc1 + m2 * L1
    r2c = m2 * Lc2
    r12 = m2 * L1 * Lc2
    mtL1 = mt * L1
    dmh = mha - mhl
    k0 = 0.5 * p.rho * p.C0 * p.A0
    kl = 0.5 * p.rho * p.C_head_lateral * p.A_head_lateral
    k1 = 0.5 * p.rho * p.C1 * p.A1
    k2 = 0.5 * p.rho * p.C2 * p.A2
    half_m_te = 0.5 * m_te
    return dict(
        m_r=m_r,
        mha=mha,
        mhl=mhl,
        mb=mb,
        mt=mt,
        m_te=m_te,
        half_m_te=half_m_te,
        L1=L1,
        L2=L2,
        Ld1=Ld1,
        Ld2=Ld2,
        Lc0=Lc0,
        a0c=a0c,
        a1c=a1c,
        a2c=a2c,
        d00=d00,
        d11c=d11c,
        mtL1s=mtL1s,
        d22=d22,
        d12c=d12c,
        r0c=r0c,
        r1c=r1c,
        r2c=r2c,
        r12=r12,
        mtL1=mtL1,
        dmh=dmh,
        k0=k0,
        kl=kl,
        k1=k1,
        k2=k2,
        iah=iah,
        iab=iab,
        iat=iat,
    )


def make_fast_rhs(p: Any, free: bool, reactive: bool):
    """The right-hand side of :func:`make_rhs` written out for the three parts (the same equations; the
    tests hold the two to rounding), with only what the integrator needs.

    ``rhs(g, M1, M2, flow, flow_acc, full=False) -> (qddot (5), flow_power, thrust_x, thrust_y, head_loss,
    body_loss, tail_loss, wake_loss, head_lateral_loss)`` [m/s2, rad/s2, W, N, N, W, W, W, W, W]; see
    :func:`make_rhs`. ``full`` (the outputs) appends the head's drag force (x, y) [N] and the water forces'
    power on the fish F.V [W]. With ``reactive`` false the added masses and the trailing-edge force are left
    out (the drag plant's water). Where the water's velocity (acceleration) at P0, P1, P2 is zero, the flow's
    power (the Morison terms) are skipped: zeros.

    In the free case the 5 x 5 system is solved in the rates z by a Schur complement on the head's velocity
    (2 x 2) and Cramer's rule on the three angular rates; on the rail the 3 x 3 system in (x, theta10,
    theta21) by Cramer's rule.

    Hot path: 40 calls per macro step of steady_reactive.json, 1241 bytecode instructions each (the drag
    plant's whole right-hand side: 323), 83 % of the reactive plant's instructions per macro step. Its 225
    lines share some 60 local values (trigonometry, relative velocities, forces) between the mass matrix, the
    forces and the solve; three pieces of at most 80 lines add two calls passing and returning about 15
    values each: measured 0.17 us per call pair on an idle core (4 % of the 4.9 us right-hand side, 7 us per
    macro step) and about 90 more instructions (7 %).
    """
    # by name: the order of RHS_CONSTANTS is the compiled twin's, not this function's
    k = SimpleNamespace(**rhs_constants(p, reactive))
    m_r, mha, mhl, mb, mt, m_te, half_m_te = k.m_r, k.mha, k.mhl, k.mb, k.mt, k.m_te, k.half_m_te
    L1, L2, Ld1, Ld2, Lc0 = k.L1, k.L2, k.Ld1, k.Ld2, k.Lc0
    a0c, a1c, a2c, d00, d11c, mtL1s, d22, d12c = k.a0c, k.a1c, k.a2c, k.d00, k.d11c, k.mtL1s, k.d22, k.d12c
    r0c, r1c, r2c, r12, mtL1, dmh = k.r0c, k.r1c, k.r2c, k.r12, k.mtL1, k.dmh
    k0, kl, k1, k2, iah, iab, iat = k.k0, k.kl, k.k1, k.k2, k.iah, k.iab, k.iat
    edge = m_te != 0.0
    sin, cos = math.sin, math.cos

    def rhs(g, M1, M2, flow, flow_acc, full=False):
        _, _, psi, th1, th2, xd, yd, psid, th1d, th2d = g
        u0, v0, u1, v1, u2, v2 = flow
        # in still water the flow's power and the Morison terms are zeros: skip them
        moving = flow != _ZERO6
        accelerating = flow_acc != _ZERO6
        ph1a = psi + th1
        ph2a = ph1a + th2
        c0, s0 = cos(psi), sin(psi)
        c1, s1 = cos(ph1a), sin(ph1a)
        c2, s2 = cos(ph2a), sin(ph2a)
        c21, s21 = cos(th2), sin(th2)
        ph0 = psid
        ph1 = psid + th1d
        ph2 = ph1 + th2d
        # -- mass matrix in z = (xd, yd, ph0, ph1, ph2)
        axx = m_r + mha * c0 * c0 + mhl * s0 * s0 + mb * s1 * s1 + mt * s2 * s2
        axy = dmh * c0 * s0 - mb * s1 * c1 - mt * s2 * c2
        ayy = m_r + mha * s0 * s0 + mhl * c0 * c0 + mb * c1 * c1 + mt * c2 * c2
        # columns of the velocity-angle block: C0 = a0c n0, C1 = -a1c n1 - mt L1 c21 n2, C2 = -a2c n2
        C0x, C0y = -a0c * s0, a0c * c0
        t = mtL1 * c21
        C1x, C1y = a1c * s1 + t * s2, -a1c * c1 - t * c2
        C2x, C2y = a2c * s2, -a2c * c2
        d11 = d11c + mtL1s * c21 * c21
        d12 = d12c * c21
        # -- velocity terms h_z (rigid, then the added masses relative to the water)
        p0s, p1s, p2s = ph0 * ph0, ph1 * ph1, ph2 * ph2
        hx = -r0c * p0s * c0 + r1c * p1s * c1 + r2c * p2s * c2
        hy = -r0c * p0s * s0 + r1c * p1s * s1 + r2c * p2s * s2
        h0 = 0.0
        h1 = -r12 * p2s * s21
        h2 = r12 * p1s * s21
        # drag and edge forces: Q_z
        w0x = xd - u0
        w0y = yd - v0
        w0t = w0x * c0 + w0y * s0
        f0 = -k0 * abs(w0t) * w0t
        qx, qy = f0 * c0, f0 * s0
        flow_power = qx * u0 + qy * v0 if moving else 0.0
        head_loss = -f0 * w0t
        q0 = q1 = 0.0
        Tx = Ty = 0.0
        lat_loss = 0.0
        # the velocity at the head's centre C0, relative to the water at P0
        whx = w0x - Lc0 * ph0 * s0
        why = w0y + Lc0 * ph0 * c0
        wht = whx * c0 + why * s0
        whn = -whx * s0 + why * c0
        if free:
            fl = -kl * abs(whn) * whn
            qx -= fl * s0
            qy += fl * c0
            q0 += Lc0 * fl
            if moving:
                flow_power += fl * (-u0 * s0 + v0 * c0)
            lat_loss = -fl * whn
        # body plate at P1, tail plate at P2
        w1x = xd + Ld1 * ph1 * s1 - u1
        w1y = yd - Ld1 * ph1 * c1 - v1
        wt1 = w1x * c1 + w1y * s1
        wn1 = -w1x * s1 + w1y * c1
        fn1 = -k1 * abs(wn1) * wn1
        w2x = xd + L1 * ph1 * s1 + Ld2 * ph2 * s2 - u2
        w2y = yd - L1 * ph1 * c1 - Ld2 * ph2 * c2 - v2
        wt2 = w2x * c2 + w2y * s2
        wn2 = -w2x * s2 + w2y * c2
        fn2 = -k2 * abs(wn2) * wn2
        F1x, F1y = -fn1 * s1, fn1 * c1
        F2x, F2y = -fn2 * s2, fn2 * c2
        qx += F1x + F2x
        qy += F1y + F2y
        q1 += -Ld1 * fn1 - L1 * c21 * fn2
        q2 = -Ld2 * fn2
        if moving:
            flow_power += F1x * u1 + F1y * v1 + F2x * u2 + F2y * v2
        Tx, Ty = F1x + F2x, F1y + F2y
        body_loss = -fn1 * wn1
        tail_loss = -fn2 * wn2
        wake = 0.0
        if reactive:
            # head at C0 (e0, n0 components of f), body plate at P1, tail plate at P2
            if accelerating:
                ax0, ay0, ax1, ay1, ax2, ay2 = flow_acc
                at0 = ax0 * c0 + ay0 * s0
                an0 = -ax0 * s0 + ay0 * c0
                an1 = -ax1 * s1 + ay1 * c1
                an2 = -ax2 * s2 + ay2 * c2
            else:
                at0 = an0 = an1 = an2 = 0.0
            fe = -mha * (Lc0 * p0s + at0) + ph0 * dmh * whn
            fn = -mhl * an0 + ph0 * dmh * wht
            hx += fe * c0 - fn * s0
            hy += fe * s0 + fn * c0
            h0 += Lc0 * fn - dmh * wht * whn
            fbn = -mb * (an1 + ph1 * wt1)
            fbe = -mb * ph1 * wn1
            hx += fbe * c1 - fbn * s1
            hy += fbe * s1 + fbn * c1
            h1 += -Ld1 * fbn + mb * wt1 * wn1
            ftn = -mt * (L1 * p1s * s21 + an2 + ph2 * wt2)
            fte = -mt * ph2 * wn2
            hx += fte * c2 - ftn * s2
            hy += fte * s2 + ftn * c2
            h1 += -L1 * (ftn * c21 + fte * s21)
            h2 += -Ld2 * ftn + mt * wt2 * wn2
            if edge:
                ex = w2x + (L2 - Ld2) * ph2 * s2  # the trailing edge, L2 behind joint 2
                ey = w2y - (L2 - Ld2) * ph2 * c2
                eu = ex * c2 + ey * s2
                ew = -ex * s2 + ey * c2
                ft = half_m_te * ew * ew
                fn_e = -m_te * ew * eu
                Fex, Fey = ft * c2 - fn_e * s2, ft * s2 + fn_e * c2
                qx += Fex
                qy += Fey
                q1 += -L1 * (-s1 * Fex + c1 * Fey)
                q2 += -L2 * fn_e
                if moving:
                    flow_power += Fex * u2 + Fey * v2
                wake = ft * eu
                Tx += Fex
                Ty += Fey
        # r = Q_z - h_z, the joint torques as (-M1, M1 - M2, M2) on the absolute rates
        rx = qx - hx
        ry = qy - hy
        rp0 = q0 - h0 - M1
        rp1 = q1 - h1 + M1 - M2
        rp2 = q2 - h2 + M2
        if free:
            det = axx * ayy - axy * axy
            ia, ib, ic = ayy / det, -axy / det, axx / det  # A^-1 = [[ia, ib], [ib, ic]]
            y0x, y0y = ia * C0x + ib * C0y, ib * C0x + ic * C0y
            y1x, y1y = ia * C1x + ib * C1y, ib * C1x + ic * C1y
            y2x, y2y = ia * C2x + ib * C2y, ib * C2x + ic * C2y
            s00 = d00 - (C0x * y0x + C0y * y0y)
            s01 = -(C0x * y1x + C0y * y1y)
            s02 = -(C0x * y2x + C0y * y2y)
            s11 = d11 - (C1x * y1x + C1y * y1y)
            s12 = d12 - (C1x * y2x + C1y * y2y)
            s22 = d22 - (C2x * y2x + C2y * y2y)
            b0 = rp0 - (y0x * rx + y0y * ry)
            b1 = rp1 - (y1x * rx + y1y * ry)
            b2 = rp2 - (y2x * rx + y2y * ry)
            k00 = s11 * s22 - s12 * s12
            k01 = s02 * s12 - s01 * s22
            k02 = s01 * s12 - s02 * s11
            k11 = s00 * s22 - s02 * s02
            k12 = s01 * s02 - s00 * s12
            k22 = s00 * s11 - s01 * s01
            dets = s00 * k00 + s01 * k01 + s02 * k02
            p0dd = (k00 * b0 + k01 * b1 + k02 * b2) / dets
            p1dd = (k01 * b0 + k11 * b1 + k12 * b2) / dets
            p2dd = (k02 * b0 + k12 * b1 + k22 * b2) / dets
            vxd = ia * rx + ib * ry - (y0x * p0dd + y1x * p1dd + y2x * p2dd)
            vyd = ib * rx + ic * ry - (y0y * p0dd + y1y * p1dd + y2y * p2dd)
        else:
            # q = (x, theta10, theta21): M_r = B_r^T M_z B_r, r_r = (rx, rp1 + rp2, rp2)
            e00 = axx
            e01 = C1x + C2x
            e02 = C2x
            e11 = d11 + 2.0 * d12 + d22
            e12 = d12 + d22
            e22 = d22
            b0, b1, b2 = rx, rp1 + rp2, rp2
            k00 = e11 * e22 - e12 * e12
            k01 = e02 * e12 - e01 * e22
            k02 = e01 * e12 - e02 * e11
            k11 = e00 * e22 - e02 * e02
            k12 = e01 * e02 - e00 * e12
            k22 = e00 * e11 - e01 * e01
            dete = e00 * k00 + e01 * k01 + e02 * k02
            vxd = (k00 * b0 + k01 * b1 + k02 * b2) / dete
            a1 = (k01 * b0 + k11 * b1 + k12 * b2) / dete
            a2 = (k02 * b0 + k12 * b1 + k22 * b2) / dete
            vyd = p0dd = 0.0
            p1dd = a1
            p2dd = a1 + a2
        if reactive and (moving or accelerating or full):
            # the moving water's work on the added masses: U.F_a + w.K_a A (docs/plant.md)
            fp = flow_power
            vt0 = vxd * c0 + vyd * s0
            vn0 = -vxd * s0 + vyd * c0
            ut, un = u0 * c0 + v0 * s0, -u0 * s0 + v0 * c0
            Ft = -(mha * (vt0 - Lc0 * p0s - at0) + ph0 * dmh * whn)
            Fn = -(mhl * (vn0 + Lc0 * p0dd - an0) + ph0 * dmh * wht)
            flow_power += ut * Ft + un * Fn + mha * wht * at0 + mhl * whn * an0
            if full:  # F_a.V plus the Munk moment's and the added inertia's power
                am = (wht + ut) * Ft + (whn + un) * Fn + ph0 * dmh * wht * whn - iah * ph0 * p0dd
            rn = -vxd * s1 + vyd * c1 - Ld1 * p1dd - an1
            ut, un = u1 * c1 + v1 * s1, -u1 * s1 + v1 * c1
            Fn = -mb * rn + mb * ph1 * wt1
            Ft = mb * ph1 * wn1
            flow_power += ut * Ft + un * Fn + mb * wn1 * an1
            if full:
                am += (wt1 + ut) * Ft + (wn1 + un) * Fn - ph1 * mb * wt1 * wn1 - iab * ph1 * p1dd
            rn = -vxd * s2 + vyd * c2 - L1 * p1dd * c21 - L1 * p1s * s21 - Ld2 * p2dd - an2
            ut, un = u2 * c2 + v2 * s2, -u2 * s2 + v2 * c2
            Fn = -mt * rn + mt * ph2 * wt2
            Ft = mt * ph2 * wn2
            flow_power += ut * Ft + un * Fn + mt * wn2 * an2
            if full:
                am += (wt2 + ut) * Ft + (wn2 + un) * Fn - ph2 * mt * wt2 * wn2 - iat * ph2 * p2dd
        else:
            fp = flow_power
            am = 0.0
        if full:
            hfx, hfy = f0 * c0, f0 * s0  # the head's drag, axial and lateral
            if free:
                hfx -= fl * s0
                hfy += fl * c0
            hydro = fp - head_loss - lat_loss - body_loss - tail_loss - wake + am
            return (
                (vxd, vyd, p0dd, p1dd - p0dd, p2dd - p1dd),
                flow_power,
                Tx,
                Ty,
                head_loss,
                body_loss,
                tail_loss,
                wake,
                lat_loss,
                hfx,
                hfy,
                hydro,
            )
        return (
            (vxd, vyd, p0dd, p1dd - p0dd, p2dd - p1dd),
            flow_power,
            Tx,
            Ty,
            head_loss,
            body_loss,
            tail_loss,
            wake,
            lat_loss,
        )

    return rhs


def make_stepper(p: Any, free: bool, reactive: bool, muscle: bool, direction: tuple[float, float]):
    """The hot path of the general plant: ``n`` RK4 substeps of the state and its eleven energy integrals.

    ``advance(g, w, n, dt, M1, M2, cmd1, cmd2, flow, flow_acc) -> (g, w)`` with ``g = (x, y, psi, theta10,
    theta21, xd, yd, psid, theta10d, theta21d)`` [m, rad, m/s, rad/s], ``w`` the integrals ``(W1, W2, W1+, W2+,
    useful, flow, head, body, tail, wake, head_lateral)`` [J], ``dt`` the substep [s], the torques ``M1, M2``
    [N.m] held (torque actuation) or the muscle commands ``cmd1, cmd2`` ``(k, k_rate, rest, rest_rate,
    rest_acc, rest_jerk)`` evaluated at each stage's time and angle, ``flow``, ``flow_acc`` the water's
    velocity and acceleration at P0, P1, P2 held over the step. The stages call :func:`make_fast_rhs`'s
    right-hand side; the integrals advance with the same weights on the stage powers, the useful power being
    thrust times speed along ``direction``.

    Hot path: the four stages are written out on scalars. Measured with steady_reactive.json's muscle
    command, 10 substeps (bytecode instructions, repeatable on a shared machine): the former loop over lists
    (a stage function, list comprehensions for the stage states and the weighted sums) cost 17.0 k
    instructions per macro step beside the 40 right-hand sides' 49.6 k (still water), this one 10.4 k.
    Divided into a stage function called four times per substep (the weighted sums over its returned
    tuples) it costs 5.7 k instructions more per macro step, +9.5 % of the plant's step (in wall time within
    this machine's noise, 0-15 us of 270-330 us).
    """
    rhs = make_fast_rhs(p, free, reactive)
    dx, dy = direction

    def advance(g, w, n, dt, M1, M2, cmd1, cmd2, flow, flow_acc):
        x, y, psi, th1, th2, xd, yd, psid, om1, om2 = g
        w1, w2, w1p, w2p, wu, wf, dh, db, dtl, dw, dl = w
        half = 0.5 * dt
        sixth = dt / 6.0
        if muscle:
            ka, kra, ga0, ga1, ga2, ga3 = cmd1
            kb, krb, gb0, gb1, gb2, gb3 = cmd2
            ga2, gb2 = 0.5 * ga2, 0.5 * gb2
        for i in range(n):
            if muscle:
                # the muscle's stiffness and rest angle at the stage times tau0, tau0 + dt/2 and tau0 + dt
                ta, tb, tc = i * dt, i * dt + half, i * dt + dt
                ka_a, ka_b, ka_c = ka + kra * ta, ka + kra * tb, ka + kra * tc
                kb_a, kb_b, kb_c = kb + krb * ta, kb + krb * tb, kb + krb * tc
                ka_a = ka_a if ka_a > 0.0 else 0.0
                ka_b = ka_b if ka_b > 0.0 else 0.0
                ka_c = ka_c if ka_c > 0.0 else 0.0
                kb_a = kb_a if kb_a > 0.0 else 0.0
                kb_b = kb_b if kb_b > 0.0 else 0.0
                kb_c = kb_c if kb_c > 0.0 else 0.0
                ra_a = ga0 + ta * (ga1 + ta * (ga2 + ta * ga3 / 6.0))
                ra_b = ga0 + tb * (ga1 + tb * (ga2 + tb * ga3 / 6.0))
                ra_c = ga0 + tc * (ga1 + tc * (ga2 + tc * ga3 / 6.0))
                rb_a = gb0 + ta * (gb1 + ta * (gb2 + ta * gb3 / 6.0))
                rb_b = gb0 + tb * (gb1 + tb * (gb2 + tb * gb3 / 6.0))
                rb_c = gb0 + tc * (gb1 + tc * (gb2 + tc * gb3 / 6.0))
                M1, M2 = ka_a * (ra_a - th1), kb_a * (rb_a - th2)
            (a5, a6, a7, a8, a9), fa, txa, tya, ha, ba, la, ea, lla = rhs(
                (x, y, psi, th1, th2, xd, yd, psid, om1, om2), M1, M2, flow, flow_acc
            )
            P1a, P2a = M1 * om1, M2 * om2
            Ua = (txa * dx + tya * dy) * (xd * dx + yd * dy)
            s0, s1, s2, s3, s4 = x + half * xd, y + half * yd, psi + half * psid, th1 + half * om1, th2 + half * om2
            s5, s6, s7, s8, s9 = xd + half * a5, yd + half * a6, psid + half * a7, om1 + half * a8, om2 + half * a9
            if muscle:
                M1, M2 = ka_b * (ra_b - s3), kb_b * (rb_b - s4)
            (b5, b6, b7, b8, b9), fb, txb, tyb, hb, bb, lb, eb, llb = rhs(
                (s0, s1, s2, s3, s4, s5, s6, s7, s8, s9), M1, M2, flow, flow_acc
            )
            P1b, P2b = M1 * s8, M2 * s9
            Ub = (txb * dx + tyb * dy) * (s5 * dx + s6 * dy)
            b0, b1, b2, b3, b4 = s5, s6, s7, s8, s9
            s0, s1, s2, s3, s4 = x + half * b0, y + half * b1, psi + half * b2, th1 + half * b3, th2 + half * b4
            s5, s6, s7, s8, s9 = xd + half * b5, yd + half * b6, psid + half * b7, om1 + half * b8, om2 + half * b9
            if muscle:
                M1, M2 = ka_b * (ra_b - s3), kb_b * (rb_b - s4)
            (c5, c6, c7, c8, c9), fc, txc, tyc, hc, bc, lc, ec, llc = rhs(
                (s0, s1, s2, s3, s4, s5, s6, s7, s8, s9), M1, M2, flow, flow_acc
            )
            P1c, P2c = M1 * s8, M2 * s9
            Uc = (txc * dx + tyc * dy) * (s5 * dx + s6 * dy)
            c0, c1, c2, c3, c4 = s5, s6, s7, s8, s9
            s0, s1, s2, s3, s4 = x + dt * c0, y + dt * c1, psi + dt * c2, th1 + dt * c3, th2 + dt * c4
            s5, s6, s7, s8, s9 = xd + dt * c5, yd + dt * c6, psid + dt * c7, om1 + dt * c8, om2 + dt * c9
            if muscle:
                M1, M2 = ka_c * (ra_c - s3), kb_c * (rb_c - s4)
            (d5, d6, d7, d8, d9), fd, txd, tyd, hd, bd, ld, ed, lld = rhs(
                (s0, s1, s2, s3, s4, s5, s6, s7, s8, s9), M1, M2, flow, flow_acc
            )
            P1d, P2d = M1 * s8, M2 * s9
            Ud = (txd * dx + tyd * dy) * (s5 * dx + s6 * dy)
            x += sixth * (xd + 2.0 * (b0 + c0) + s5)
            y += sixth * (yd + 2.0 * (b1 + c1) + s6)
            psi += sixth * (psid + 2.0 * (b2 + c2) + s7)
            th1 += sixth * (om1 + 2.0 * (b3 + c3) + s8)
            th2 += sixth * (om2 + 2.0 * (b4 + c4) + s9)
            xd += sixth * (a5 + 2.0 * (b5 + c5) + d5)
            yd += sixth * (a6 + 2.0 * (b6 + c6) + d6)
            psid += sixth * (a7 + 2.0 * (b7 + c7) + d7)
            om1 += sixth * (a8 + 2.0 * (b8 + c8) + d8)
            om2 += sixth * (a9 + 2.0 * (b9 + c9) + d9)
            w1 += sixth * (P1a + 2.0 * (P1b + P1c) + P1d)
            w2 += sixth * (P2a + 2.0 * (P2b + P2c) + P2d)
            w1p += sixth * (
                (P1a if P1a > 0.0 else 0.0)
                + 2.0 * ((P1b if P1b > 0.0 else 0.0) + (P1c if P1c > 0.0 else 0.0))
                + (P1d if P1d > 0.0 else 0.0)
            )
            w2p += sixth * (
                (P2a if P2a > 0.0 else 0.0)
                + 2.0 * ((P2b if P2b > 0.0 else 0.0) + (P2c if P2c > 0.0 else 0.0))
                + (P2d if P2d > 0.0 else 0.0)
            )
            wu += sixth * (Ua + 2.0 * (Ub + Uc) + Ud)
            wf += sixth * (fa + 2.0 * (fb + fc) + fd)
            dh += sixth * (ha + 2.0 * (hb + hc) + hd)
            db += sixth * (ba + 2.0 * (bb + bc) + bd)
            dtl += sixth * (la + 2.0 * (lb + lc) + ld)
            dw += sixth * (ea + 2.0 * (eb + ec) + ed)
            dl += sixth * (lla + 2.0 * (llb + llc) + lld)
        return (x, y, psi, th1, th2, xd, yd, psid, om1, om2), (w1, w2, w1p, w2p, wu, wf, dh, db, dtl, dw, dl)

    return advance


#: The compiled twin of :func:`make_stepper` (fmus/common/native.py): the C source beside this module.
NATIVE_SOURCE = Path(__file__).with_name("reactive_native.c")
#: The per-call buffer of the twin: g (10), w (11), M1, M2, cmd1 (6), cmd2 (6), flow (6), flow_acc (6), direction.
_NATIVE_BUFFER = 49


def native_library() -> tuple[Any, str]:
    """The compiled twin of :func:`make_stepper` and how the general plant runs: ``(library, "compiled (<path>)")``
    or ``(None, "Python (<why>)")``. A source checkout compiles it on first use; an FMU only loads the one its
    build put beside this module (:mod:`fmus.common.native`)."""
    library, how = native.load(NATIVE_SOURCE, compile_missing=__package__ == "fmus.plant")
    if library is not None and library.robofish_layout() != len(RHS_CONSTANTS) * 1000 + _NATIVE_BUFFER:
        return None, f"Python ({how[10:-1]} has another layout than this module)"
    return library, how


if __package__ != "fmus.plant":
    # inside an FMU: load the twin while this extraction folder exists; pythonfmu keeps the package imported from the
    # first instance's folder, which a host may delete before a later instance runs (docs/fmi.md)
    native_library()


def make_native_stepper(p: Any, free: bool, reactive: bool, muscle: bool, direction: tuple[float, float]):
    """:func:`make_stepper`'s ``advance`` on its compiled twin (reactive_native.c: the same operations in the
    same order, so the same doubles; tests/plant/test_native.py), or None where no library can be had: the
    caller then runs :func:`make_stepper`.

    One call per macro step: the state, the integrals and the step's inputs are copied into one buffer of
    doubles, the ``n`` substeps run in C and the state and integrals are read back.
    """
    library, _ = native_library()
    if library is None:
        return None
    k = rhs_constants(p, reactive)
    constants = (ctypes.c_double * len(RHS_CONSTANTS))(*(k[name] for name in RHS_CONSTANTS))
    flags = (1 if free else 0) | (2 if reactive else 0) | (4 if muscle else 0)
    buf = (ctypes.c_double * _NATIVE_BUFFER)()
    buf[47], buf[48] = direction
    run = library.robofish_advance
    run.argtypes = (
        ctypes.POINTER(ctypes.c_double),
        ctypes.c_int,
        ctypes.POINTER(ctypes.c_double),
        ctypes.c_int,
        ctypes.c_double,
    )
    run.restype = None

    def advance(g, w, n, dt, M1, M2, cmd1, cmd2, flow, flow_acc):
        buf[0:10] = g
        buf[10:21] = w
        buf[21] = M1
        buf[22] = M2
        if muscle:
            buf[23:29] = cmd1
            buf[29:35] = cmd2
        buf[35:41] = flow
        buf[41:47] = flow_acc
        run(constants, flags, buf, n, dt)
        return tuple(buf[0:10]), tuple(buf[10:21])

    return advance
