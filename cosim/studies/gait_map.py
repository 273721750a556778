"""What the gait shape allows: efficiency of prescribed Eq. 2 kinematics on the plant, over (A2/A1, phi).

``python -m cosim.gait_map [--out DIR | --update-committed] [--runs results] [--plant NAME=VALUE ...]``

The joint angles are imposed exactly, theta10 = A1 sin(w t), theta21 = A2 sin(w t + phi), on the pure plant
model (:class:`fmus.plant.model.FishPlantModel`: its mass matrix, bias forces and drag). The head's surge is
the one free coordinate: it follows from the third row of D qddot + H = Q with the joint accelerations given,
and the joint torques that impose the motion follow from the first two rows (inverse dynamics). Writing
``qddot0`` for the plant's accelerations with zero joint torques (``D qddot0 = Q_hydro - H``), the motion
needs ``D (qddot - qddot0) = (M1, M2, 0)``, so::

    X0ddot = X0ddot0 - (D31 (a1 - a1_0) + D32 (a2 - a2_0)) / D33
    (M1, M2) = rows 1, 2 of D (qddot - qddot0)

The surge speed is integrated by classical Runge-Kutta over one period (the joint powers, the distance and
the works as quadrature states with the same stages), and its periodic steady state is the fixed point of the
period map X0dot(0) -> X0dot(T), found by the secant method. From that period:

- ``speed``: the mean forward speed vbar = distance / T [m/s];
- ``power_pos``: the mean positive joint power P+ = (int max(M1 omega10, 0) + int max(M2 omega21, 0)) / T [W]
  (motors do not regenerate; the plant's ``work1_positive + work2_positive`` per period);
- ``eta_tow = (1/2 rho C0 A0 vbar^3) / P+``: the power to tow the straight fish at its mean speed over the
  positive joint power (signed: negative when the gait swims tail-first).

With quadratic drag and inertia only, the problem has no time scale: in the phase s = w t the surge speed is
w times a function of s alone, the torques scale as w^2 and the powers as w^3, so vbar is proportional to f and
eta_tow does not depend on f (docs/gait_map.md).

The command line maps eta_tow over a grid of (A2/A1, phi) at the table's A1 and at one other A1, refines the
best shape, measures the gaits the closed loops realise in recorded runs (``<runs>/<folder>/*.csv`` for the folders of
:data:`RUN_FOLDERS`), and writes ``gait_map.csv``, ``best.csv``, ``realised.csv`` and ``gait_map.png``.

**The general plant** (``--plant hydrodynamics=reactive head_motion=free``, any configuration but drag + rail;
:class:`FreeHeadGait`): the same kinematics on :mod:`fmus.plant.reactive`'s equations. The head's coordinates
(x, y, psi; x alone on the rail) follow from the head rows of the plant's 5 x 5 mass matrix with the joint
accelerations given, the torques from the joint rows; the periodic state is the fixed point of the period map
of the head's body-frame velocities and yaw rate (Broyden's method); speed, thrust and the useful power
project on the head's mean heading over the period, and the heading's change per period is reported as a
turn rate. It maps eta_tow and eta+ = useful / P+ (the plant's ``efficiency_positive``), the speed per Hz and
P+, at the table's A1 and at :data:`REACTIVE_A1`; the recorded runs are those of :data:`REACTIVE_RUN_FOLDERS`;
the committed map is ``results/gait_map/reactive/``.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
from pathlib import Path

import numpy as np

from fmus.plant import reactive
from fmus.plant.model import FishPlantModel, FishPlantParameters

from ..console.cli import Parser, add_output_options, command, output_path, plant_settings

TWO_PI = 2.0 * math.pi
#: Eq. 2's amplitudes (Section 4) and the phase with which the tail lags (docs/deviations.md).
TABLE_A1 = 0.3144
TABLE_A2 = 1.0123
EQ2_RATIO = TABLE_A2 / TABLE_A1
EQ2_PHI = -math.pi / 2
#: The map's grid: amplitude ratios A2/A1 and phases phi [deg]; phi > 0 swims tail-first (docs/plant.md).
DEFAULT_RATIOS = tuple(np.round(np.arange(0.25, 5.001, 0.25), 6))
DEFAULT_PHIS_DEG = tuple(np.round(np.arange(-180.0, 0.001, 7.5), 6))
#: The second joint-1 amplitude mapped [rad]: about what the closed loops realise (0.11-0.15 rad).
OTHER_A1 = 0.15
#: Runge-Kutta steps per period: eta_tow changes by < 1e-6 (relative) from 128 to 256 (docs/gait_map.md).
DEFAULT_STEPS = 128
#: Recorded runs whose realised gaits are measured: ``<runs>/<folder>/*.csv`` (scenario outputs).
#: The committed map (written only with ``--update-committed``) and where a run goes otherwise (not tracked).
COMMITTED_OUT = Path(__file__).resolve().parents[2] / "results" / "gait_map"
DEFAULT_OUT = Path("results") / "gait_map_run"
RUN_FOLDERS = ("steady", "karman", "steady_best_shape")
#: Their markers on the map.
_MARKERS = {"steady": "^", "karman": "s", "steady_best_shape": "D", "steady_reactive": "^", "karman_reactive": "s"}
#: Frequency of the map's runs [Hz]; any other gives the same eta_tow (the scaling argument).
DEFAULT_FREQUENCY = 2.0


@dataclasses.dataclass(frozen=True)
class GaitResult:
    """One gait at its periodic steady state (means over one period, SI units)."""

    a1: float  #: joint-1 amplitude A1 [rad]
    a2: float  #: joint-2 amplitude A2 [rad]
    phi: float  #: phase of theta21 relative to theta10 [rad]
    frequency: float  #: tail-beat frequency [Hz]
    speed: float  #: mean forward speed vbar [m/s]
    speed_start: float  #: forward speed at the start of the periodic state (phase 0) [m/s]
    power_pos: float  #: mean positive joint power P+ (both joints) [W]
    power_pos1: float  #: joint 1's share of P+ [W]
    power_pos2: float  #: joint 2's share of P+ [W]
    power_net: float  #: mean net joint power [W]
    tow_power: float  #: 1/2 rho C0 A0 vbar^3 [W]
    eta_tow: float  #: tow_power / power_pos [1]
    residual: float  #: |X0dot(T) - X0dot(0)| of the periodic state [m/s]
    periods: int  #: period integrations the secant method took

    @property
    def ratio(self) -> float:
        """A2 / A1 [1]."""
        return self.a2 / self.a1


class Eq2Kinematics:
    """The prescribed joint motion theta10 = A1 sin(w t), theta21 = A2 sin(w t + phi).

    Parameters
    ----------
    a1, a2 : float
        Joint amplitudes [rad].
    phi : float
        Phase of theta21 relative to theta10 [rad].
    frequency : float
        Tail-beat frequency [Hz].
    """

    def __init__(self, a1: float, a2: float, phi: float, frequency: float) -> None:
        if not frequency > 0:
            raise ValueError(f"frequency: expected a positive value, got {frequency}")
        self.a1, self.a2, self.phi, self.frequency = float(a1), float(a2), float(phi), float(frequency)
        self.omega = TWO_PI * self.frequency

    def kinematics(self, t: float) -> tuple[float, float, float, float, float, float]:
        """(theta10, theta21 [rad], omega10, omega21 [rad/s], their accelerations [rad/s2]) at ``t`` [s]."""
        w = self.omega
        s1, c1 = math.sin(w * t), math.cos(w * t)
        s2, c2 = math.sin(w * t + self.phi), math.cos(w * t + self.phi)
        return (
            self.a1 * s1,
            self.a2 * s2,
            self.a1 * w * c1,
            self.a2 * w * c2,
            -self.a1 * w * w * s1,
            -self.a2 * w * w * s2,
        )


class PrescribedGait(Eq2Kinematics):
    """Inverse dynamics of the plant under the Eq. 2 kinematics, one period at a time.

    Parameters
    ----------
    a1, a2, phi, frequency
        As :class:`Eq2Kinematics` [rad, rad, rad, Hz].
    plant : FishPlantParameters, optional
        Plant parameters (default: the plant's defaults; the actuation mode does not matter here).
    """

    def __init__(
        self, a1: float, a2: float, phi: float, frequency: float, plant: FishPlantParameters | None = None
    ) -> None:
        super().__init__(a1, a2, phi, frequency)
        params = dataclasses.replace(plant or FishPlantParameters(), actuation="torque")
        self.model = FishPlantModel(params)
        self.params = params
        self._u = self.model.default_inputs()  # zero torques, still water

    def surge(self, t: float, x0dot: float) -> tuple[float, float, float]:
        """(X0ddot [m/s2], M1, M2 [N.m]) at ``t`` [s] with the paper-frame surge speed ``x0dot`` [m/s]."""
        th1, th2, om1, om2, acc1, acc2 = self.kinematics(t)
        free = self.model.derivatives((th1, th2, 0.0, om1, om2, x0dot), self._u)  # zero joint torques
        d = self.model.mass_matrix(th1, th2)
        e1, e2 = acc1 - free[3], acc2 - free[4]
        e3 = -(d[2, 0] * e1 + d[2, 1] * e2) / d[2, 2]
        return (free[5] + e3, d[0, 0] * e1 + d[0, 1] * e2 + d[0, 2] * e3, d[1, 0] * e1 + d[1, 1] * e2 + d[1, 2] * e3)

    def torques(self, t: float, x0dot: float) -> tuple[float, float]:
        """Joint torques (M1, M2) [N.m] that impose the kinematics at ``t`` [s] and surge speed ``x0dot``."""
        return self.surge(t, x0dot)[1:]

    def period(self, x0dot: float, steps: int = DEFAULT_STEPS, t0: float = 0.0) -> tuple[float, np.ndarray]:
        """Integrate one period from ``t0`` [s] with the surge speed ``x0dot`` [m/s] at its start (RK4).

        Returns
        -------
        x0dot_end : float
            Surge speed at the end of the period (paper frame) [m/s].
        integrals : ndarray
            ``[X0 change [m], int M1 omega10, int M2 omega21, int max(M1 omega10, 0), int max(M2 omega21, 0)]``
            over the period [J], with the same Runge-Kutta stages as the speed.
        """
        h = 1.0 / (self.frequency * steps)
        v = float(x0dot)
        acc = np.zeros(5)

        def stage(t: float, v: float) -> tuple[float, np.ndarray]:
            a, m1, m2 = self.surge(t, v)
            _, _, om1, om2, _, _ = self.kinematics(t)
            p1, p2 = m1 * om1, m2 * om2
            return a, np.array([v, p1, p2, max(p1, 0.0), max(p2, 0.0)])

        for k in range(steps):
            t = t0 + k * h  # counted, not accumulated
            ka, qa = stage(t, v)
            kb, qb = stage(t + 0.5 * h, v + 0.5 * h * ka)
            kc, qc = stage(t + 0.5 * h, v + 0.5 * h * kb)
            kd, qd = stage(t + h, v + h * kc)
            v += h / 6.0 * (ka + 2.0 * (kb + kc) + kd)
            acc += h / 6.0 * (qa + 2.0 * (qb + qc) + qd)
        return v, acc

    def periodic_state(
        self, steps: int = DEFAULT_STEPS, tol: float = 1e-12, max_periods: int = 60, guess: float | None = None
    ) -> GaitResult:
        """The periodic steady state: the fixed point of X0dot(0) -> X0dot(T), by the secant method.

        Parameters
        ----------
        steps : int
            Runge-Kutta steps per period.
        tol : float
            Stop when |X0dot(T) - X0dot(0)| <= tol (1 + |X0dot(0)|) [m/s].
        max_periods : int
            Most period integrations before giving up (RuntimeError).
        guess : float, optional
            First forward speed tried [m/s] (default 0.2 m/s per Hz).
        """
        xa = -(0.2 * self.frequency if guess is None else guess)  # paper frame: forward is -X0
        ya, _ = self.period(xa, steps)
        xb = ya
        n = 1
        while True:
            yb, ib = self.period(xb, steps)
            n += 1
            gb = yb - xb
            if abs(gb) <= tol * (1.0 + abs(xb)) or n >= max_periods:
                break
            ga = ya - xa
            # secant on g(x) = P(x) - x; the period map is a contraction, so fall back to iterating it
            x_new = xb - gb * (xb - xa) / (gb - ga) if gb != ga else yb
            xa, ya = xb, yb
            xb = x_new
        if abs(gb) > tol * (1.0 + abs(xb)) * 1e3:
            raise RuntimeError(
                f"gait A1 = {self.a1:g}, A2 = {self.a2:g} rad, phi = {self.phi:g} rad: no periodic "
                f"state after {n} periods (residual {abs(gb):.3g} m/s)"
            )
        period = 1.0 / self.frequency
        speed = -ib[0] / period
        p = self.params
        tow = 0.5 * p.rho * p.C0 * p.A0 * speed**3
        ppos = (ib[3] + ib[4]) / period
        return GaitResult(
            a1=self.a1,
            a2=self.a2,
            phi=self.phi,
            frequency=self.frequency,
            speed=float(speed),
            speed_start=float(-xb),
            power_pos=float(ppos),
            power_pos1=float(ib[3] / period),
            power_pos2=float(ib[4] / period),
            power_net=float((ib[1] + ib[2]) / period),
            tow_power=float(tow),
            eta_tow=float(tow / ppos) if ppos > 0 else float("nan"),
            residual=float(abs(gb)),
            periods=n,
        )


# --------------------------------------------------------------------------------------------------
# The general plant: reactive water and/or the free head (fmus.plant.reactive)
# --------------------------------------------------------------------------------------------------

#: The added masses and the trailing-edge coefficient: zero in the drag plant's water on the general path.
_WATER_INERTIA = (
    "added_mass_head_axial",
    "added_mass_head_lateral",
    "added_inertia_head",
    "added_mass_body",
    "added_inertia_body",
    "added_mass_tail",
    "added_inertia_tail",
    "beta_te",
)
_STILL = (0.0,) * 6  # the water's velocity and acceleration at P0, P1, P2


def is_general(plant: FishPlantParameters) -> bool:
    """Whether the plant runs its general path (anything but the paper's drag water on the rail)."""
    return plant.hydrodynamics != "drag" or plant.head_motion != "rail"


@dataclasses.dataclass(frozen=True)
class FreeGaitResult:
    """One gait on the general plant at its periodic steady state (means over one period, SI units).

    The swimming direction d is the head's mean heading over the period (the unit vector of the mean of
    (cos psi, sin psi)); speeds, thrust and useful power project on it, as the plant's outputs project on
    their fixed direction.
    """

    a1: float  #: joint-1 amplitude A1 [rad]
    a2: float  #: joint-2 amplitude A2 [rad]
    phi: float  #: phase of theta21 relative to theta10 [rad]
    frequency: float  #: tail-beat frequency [Hz]
    speed: float  #: mean speed of joint 1 along d, displacement over the period / T [m/s]
    drift: float  #: mean speed across d (to the left) [m/s]
    turn_rate: float  #: heading change over the period / T [rad/s]
    start: tuple  #: the head's body-frame velocities (forward, left) [m/s] and yaw rate [rad/s] at phase 0
    power_pos: float  #: mean positive joint power P+ (both joints) [W]
    power_pos1: float  #: joint 1's share of P+ [W]
    power_pos2: float  #: joint 2's share of P+ [W]
    power_net: float  #: mean net joint power [W]
    useful_power: float  #: mean of thrust along d times joint 1's velocity along d [W]
    losses: tuple  #: mean head axial, head lateral, body plate, tail plate and wake losses [W]
    kinetic_energy_change: float  #: change of body plus water kinetic energy over the period / T [W]
    tow_power: float  #: 1/2 rho C0 A0 speed^3 [W]
    eta_tow: float  #: tow_power / power_pos [1]
    eta_pos: float  #: useful_power / power_pos [1]
    residual: float  #: largest change of the periodic state over the period [m/s, rad/s]
    periods: int  #: period integrations the fixed point took
    #: the period map's Jacobian at the end (Broyden's estimate): a neighbour's first guess
    jacobian: tuple = dataclasses.field(default=(), repr=False, compare=False)

    @property
    def ratio(self) -> float:
        """A2 / A1 [1]."""
        return self.a2 / self.a1


class FreeHeadGait(Eq2Kinematics):
    """Inverse dynamics of the general plant (:mod:`fmus.plant.reactive`) under the Eq. 2 kinematics.

    The joint accelerations are given; the head's coordinates (x, y, psi with the head free, x alone on the
    rail) follow from the head rows of ``M qddot + h = Q`` and the joint torques from the joint rows, with
    the plant's own mass matrix (:func:`~fmus.plant.reactive.mass_matrix`) and right-hand side
    (:func:`~fmus.plant.reactive.make_fast_rhs`, zero torques: ``M qddot0 = Q - h``). The motion needs
    ``M (qddot - qddot0) = (0, 0, 0, M1, M2)``: with ``e = qddot - qddot0`` split into head (H) and joint
    (J) rows, ``M_HH e_H = -M_HJ e_J`` (the plant's own solver on the head's sub-block) and
    ``(M1, M2) = M_JH e_H + M_JJ e_J``.

    Parameters
    ----------
    a1, a2, phi, frequency
        As :class:`Eq2Kinematics` [rad, rad, rad, Hz].
    plant : FishPlantParameters
        A plant on its general path (:func:`is_general`); the actuation mode does not matter.
    """

    def __init__(self, a1: float, a2: float, phi: float, frequency: float, plant: FishPlantParameters) -> None:
        super().__init__(a1, a2, phi, frequency)
        p = dataclasses.replace(plant, actuation="torque")
        if not is_general(p):
            raise ValueError("plant: expected hydrodynamics 'reactive' or head_motion 'free' (else PrescribedGait)")
        self.params = p
        self.free = p.head_motion == "free"
        water = p.hydrodynamics == "reactive"
        # as the plant does: the drag plant's water on the general path has no added mass and no edge force
        self.constants = reactive.ReactiveConstants(
            p if water else dataclasses.replace(p, **dict.fromkeys(_WATER_INERTIA, 0.0))
        )
        self.rhs = reactive.make_fast_rhs(p, self.free, water)
        self.head = (0, 1, 2) if self.free else (0,)

    def head_motion(self, t: float, s) -> tuple:
        """The head's motion and the joint torques at ``t`` [s] for the head state ``s``.

        ``s = (x, y, psi, xd, yd, psid)`` [m, m, rad, m/s, m/s, rad/s] (world frame). Returns
        ``(ds/dt, M1, M2, g, powers)``: ``g`` the plant's full state, ``powers = (thrust_x, thrust_y,
        head_loss, body_loss, tail_loss, wake_loss, head_lateral_loss)`` [N, N, W, W, W, W, W].
        """
        th1, th2, om1, om2, acc1, acc2 = self.kinematics(t)
        x, y, psi, xd, yd, psid = s
        g = (x, y, psi, th1, th2, xd, yd, psid, om1, om2)
        acc0, _, tx, ty, head, body, tail, wake, lateral = self.rhs(g, 0.0, 0.0, _STILL, _STILL)
        m = self.mass_matrix(g)
        e1, e2 = acc1 - acc0[3], acc2 - acc0[4]
        eh = reactive.solve(m, [-(row[3] * e1 + row[4] * e2) for row in m], self.head)  # zero off the head
        e = (eh[0], eh[1], eh[2], e1, e2)
        m1 = sum(m[3][j] * e[j] for j in range(5))
        m2 = sum(m[4][j] * e[j] for j in range(5))
        ds = (xd, yd, psid, acc0[0] + e[0], acc0[1] + e[1], acc0[2] + e[2])
        return ds, m1, m2, g, (tx, ty, head, body, tail, wake, lateral)

    def mass_matrix(self, g) -> list[list[float]]:
        """The plant's mass matrix M(q) (5 x 5 lists) at the state ``g``: :func:`~fmus.plant.reactive.mass_matrix`
        without its array."""
        psi, th1, th2 = g[2], g[3], g[4]
        cs = tuple((math.cos(a), math.sin(a)) for a in (psi, psi + th1, psi + th1 + th2))
        return reactive.to_q_matrix(reactive.system_z(self.constants, cs, (0.0,) * 5)[0])

    def joint_torques(self, t: float, s) -> tuple[float, float]:
        """Joint torques (M1, M2) [N.m] that impose the kinematics at ``t`` [s] with the head state ``s``."""
        return self.head_motion(t, s)[1:3]

    def kinetic_energy(self, g) -> float:
        """Body plus water kinetic energy [J] of the plant state ``g`` (still water)."""
        psi, th1, th2 = g[2], g[3], g[4]
        cs = tuple((math.cos(a), math.sin(a)) for a in (psi, psi + th1, psi + th1 + th2))
        z = (g[5], g[6], *reactive.rates(g[7], g[8], g[9]))
        return sum(reactive.kinetic_energies(self.constants, cs, z, _STILL))

    def head_period(self, start, steps: int = DEFAULT_STEPS, record: bool = False):
        """Integrate one period from phase 0 with the head at the origin, heading 0 and the body-frame
        velocities ``start = (u, v, r)`` (forward, left [m/s], yaw rate [rad/s]; on the rail v = r = 0), RK4.

        Returns
        -------
        s_end : tuple
            Head state ``(x, y, psi, xd, yd, psid)`` after the period.
        integrals : ndarray
            Over the period, by the same stages: ``[int P1, int P2, int max(P1, 0), int max(P2, 0) [J], the
            head, body, tail, wake and head-lateral losses [J], int T_i V_j for (i, j) = xx, xy, yx, yy [J],
            int cos psi, int sin psi [s]]`` (T the thrust, V joint 1's velocity).
        energies : tuple
            Body plus water kinetic energy at the start and at the end [J].
        held : list
            With ``record``: per step, the mean of the torques (M1, M2) at its two midpoint stages [N.m].
        """
        h = 1.0 / (self.frequency * steps)
        s = np.array([0.0, 0.0, 0.0, float(start[0]), float(start[1]), float(start[2])])
        acc = np.zeros(15)
        held = []

        def stage(t: float, s: np.ndarray):
            ds, m1, m2, g, (tx, ty, *loss) = self.head_motion(t, s)
            p1, p2 = m1 * g[8], m2 * g[9]
            quad = [p1, p2, max(p1, 0.0), max(p2, 0.0), *loss]
            quad += [tx * g[5], tx * g[6], ty * g[5], ty * g[6], math.cos(g[2]), math.sin(g[2])]
            return np.array(ds), np.array(quad), (m1, m2), g

        _, _, _, g0 = stage(0.0, s)
        ke0 = self.kinetic_energy(g0)
        for k in range(steps):
            t = k * h
            ka, qa, _, _ = stage(t, s)
            kb, qb, mb, _ = stage(t + 0.5 * h, s + 0.5 * h * ka)
            kc, qc, mc, _ = stage(t + 0.5 * h, s + 0.5 * h * kb)
            kd, qd, _, _ = stage(t + h, s + h * kc)
            s = s + h / 6.0 * (ka + 2.0 * (kb + kc) + kd)
            acc += h / 6.0 * (qa + 2.0 * (qb + qc) + qd)
            if record:
                held.append((0.5 * (mb[0] + mc[0]), 0.5 * (mb[1] + mc[1])))
        _, _, _, g1 = stage(1.0 / self.frequency, s)
        return tuple(float(v) for v in s), acc, (ke0, self.kinetic_energy(g1)), held

    def _periodic_residual(self, w: np.ndarray, steps: int):
        """The period map's change of the head's body-frame velocities and yaw rate, and the period."""
        start = (w[0], w[1], w[2]) if self.free else (w[0], 0.0, 0.0)
        s, integrals, energies, _ = self.head_period(start, steps)
        c, sn = math.cos(s[2]), math.sin(s[2])
        end = np.array([s[3] * c + s[4] * sn, -s[3] * sn + s[4] * c, s[5]])
        n = 3 if self.free else 1
        return end[:n] - w, (start, s, integrals, energies)

    def periodic_state(
        self, steps: int = DEFAULT_STEPS, tol: float = 1e-12, max_periods: int = 60, guess=None, jacobian=None
    ) -> FreeGaitResult:
        """The periodic steady state: the fixed point of the period map of the head's body-frame velocities
        and yaw rate, by Broyden's method from a finite-difference Jacobian (on the rail: the surge speed
        alone, which makes it the secant method of :class:`PrescribedGait`).

        Parameters
        ----------
        steps, tol, max_periods
            As :meth:`PrescribedGait.periodic_state` (the tolerance on the largest component).
        guess : sequence, optional
            First (u, v, r) tried [m/s, m/s, rad/s] (default forward 0.2 m/s per Hz).
        jacobian : sequence, optional
            First estimate of the residual's Jacobian (a neighbour's, :attr:`FreeGaitResult.jacobian`);
            default by differences. Should it fail to converge, the search restarts by differences.
        """
        n = 3 if self.free else 1
        w0 = np.zeros(n)
        if guess is None:
            w0[0] = 0.2 * self.frequency
        else:
            w0[:] = np.asarray(guess, dtype=float)[:n]
        out = None
        if jacobian is not None and len(jacobian) == n * n:
            out = self._broyden(w0, np.array(jacobian, dtype=float).reshape(n, n), steps, tol, max_periods // 2)
        if out is None or out[1] > tol * (1.0 + np.max(np.abs(out[3]))):
            spent = 0 if out is None else out[2]
            out = self._broyden(w0, None, steps, tol, max_periods - spent)
            out = (out[0], out[1], out[2] + spent, out[3], out[4])
        run, residual, periods, w, jac = out
        if residual > tol * (1.0 + np.max(np.abs(w))) * 1e3:
            raise RuntimeError(
                f"gait A1 = {self.a1:g}, A2 = {self.a2:g} rad, phi = {self.phi:g} rad: no periodic "
                f"state after {periods} periods (residual {residual:.3g})"
            )
        return dataclasses.replace(self._result(run, residual, periods), jacobian=tuple(jac.ravel().tolist()))

    def _broyden(self, w: np.ndarray, jac, steps: int, tol: float, max_periods: int):
        """Broyden's iteration on the period map's residual from ``w``; the Jacobian ``jac`` or by differences.

        Returns ``(run, residual, periods, w, jac)`` of the last iterate.
        """
        n = w.size
        f, run = self._periodic_residual(w, steps)
        periods = 1
        if jac is None:  # by differences (n periods)
            jac = np.empty((n, n))
            for i in range(n):
                dw = np.zeros(n)
                dw[i] = 1e-6 * (1.0 + abs(w[i]))
                jac[:, i] = (self._periodic_residual(w + dw, steps)[0] - f) / dw[i]
                periods += 1
        while np.max(np.abs(f)) > tol * (1.0 + np.max(np.abs(w))) and periods < max_periods:
            dw = -np.linalg.solve(jac, f)
            f_new, run_new = self._periodic_residual(w + dw, steps)
            periods += 1
            jac = jac + np.outer(f_new - f - jac @ dw, dw) / float(dw @ dw)
            w, f, run = w + dw, f_new, run_new
            if not np.all(np.isfinite(f)):
                break
        return run, float(np.max(np.abs(f))), periods, w, jac

    def _result(self, run, residual: float, periods: int) -> FreeGaitResult:
        start, s, q, (ke0, ke1) = run
        period = 1.0 / self.frequency
        dx, dy = q[13], q[14]
        norm = math.hypot(dx, dy)
        dx, dy = dx / norm, dy / norm  # the mean heading
        speed = (s[0] * dx + s[1] * dy) / period
        useful = (dx * (q[9] * dx + q[10] * dy) + dy * (q[11] * dx + q[12] * dy)) / period
        ppos = (q[2] + q[3]) / period
        tow = self.constants.k0 * speed**3
        return FreeGaitResult(
            a1=self.a1,
            a2=self.a2,
            phi=self.phi,
            frequency=self.frequency,
            speed=float(speed),
            drift=float((-s[0] * dy + s[1] * dx) / period),
            turn_rate=float(s[2] / period),
            start=tuple(float(v) for v in start),
            power_pos=float(ppos),
            power_pos1=float(q[2] / period),
            power_pos2=float(q[3] / period),
            power_net=float((q[0] + q[1]) / period),
            useful_power=float(useful),
            losses=tuple(float(q[i] / period) for i in (4, 8, 5, 6, 7)),
            kinetic_energy_change=float((ke1 - ke0) / period),
            tow_power=float(tow),
            eta_tow=float(tow / ppos) if ppos > 0 else float("nan"),
            eta_pos=float(useful / ppos) if ppos > 0 else float("nan"),
            residual=residual,
            periods=periods,
        )


def prescribed_gait(
    a1: float,
    a2: float,
    phi: float,
    frequency: float = DEFAULT_FREQUENCY,
    plant: FishPlantParameters | None = None,
    steps: int = DEFAULT_STEPS,
    guess=None,
    jacobian=None,
) -> GaitResult | FreeGaitResult:
    """The periodic steady state of the Eq. 2 kinematics (a1, a2 [rad], phi [rad], frequency [Hz]).

    The paper's plant (drag, rail) by :class:`PrescribedGait` (``guess``: the forward speed [m/s]), any
    other configuration by :class:`FreeHeadGait` (``guess``: the head's (u, v, r) at phase 0; ``jacobian``:
    a first estimate of the period map's).
    """
    if plant is not None and is_general(plant):
        return FreeHeadGait(a1, a2, phi, frequency, plant).periodic_state(steps, guess=guess, jacobian=jacobian)
    return PrescribedGait(a1, a2, phi, frequency, plant).periodic_state(steps, guess=guess)


def _start(g: GaitResult | FreeGaitResult) -> dict:
    """A gait's periodic state at phase 0 (and its period map's Jacobian), its neighbour's first guess."""
    return {"guess": g.speed_start} if isinstance(g, GaitResult) else {"guess": g.start, "jacobian": g.jacobian}


def efficiency_map(
    a1: float,
    ratios,
    phis,
    frequency: float = DEFAULT_FREQUENCY,
    plant: FishPlantParameters | None = None,
    steps: int = DEFAULT_STEPS,
) -> list[GaitResult]:
    """Gaits on the grid A2 = ratio a1 (ratios [1]) by phis [rad], phi fastest; each starts from its neighbour."""
    out = []
    for r in ratios:
        guess = {}
        for phi in phis:
            g = prescribed_gait(a1, r * a1, phi, frequency, plant, steps, **guess)
            guess = _start(g)
            out.append(g)
    return out


def refine_best(
    a1: float,
    results: list[GaitResult],
    frequency: float = DEFAULT_FREQUENCY,
    plant: FishPlantParameters | None = None,
    steps: int = DEFAULT_STEPS,
    rounds: int = 3,
    n: int = 5,
    key: str = "eta_tow",
):
    """The best shape near the grid's best: ``rounds`` of an n x n grid shrinking threefold around the best.

    ``key``: the efficiency maximised, ``"eta_tow"`` or (the general plant) ``"eta_pos"``.
    """

    def score(g) -> float:
        v = getattr(g, key)
        return v if math.isfinite(v) else -math.inf

    best = max(results, key=score)
    ratios = sorted({g.ratio for g in results})
    phis = sorted({g.phi for g in results})
    dr = ratios[1] - ratios[0] if len(ratios) > 1 else 0.25
    dp = phis[1] - phis[0] if len(phis) > 1 else math.radians(7.5)
    for _ in range(rounds):
        grid = efficiency_map(
            a1, best.ratio + dr * np.linspace(-1, 1, n), best.phi + dp * np.linspace(-1, 1, n), frequency, plant, steps
        )
        best = max([best, *grid], key=score)
        dr, dp = dr / 3.0, dp / 3.0
    return best


# --------------------------------------------------------------------------------------------------
# The gaits the closed loops realise
# --------------------------------------------------------------------------------------------------

_REALISED_COLUMNS = (
    "time",
    "plant.theta10",
    "plant.theta21",
    "controller.phase",
    "controller.v_ref",
    "plant.speed",
    "plant.work1_positive",
    "plant.work2_positive",
)


def _read_columns(path: Path, names) -> dict[str, np.ndarray]:
    """The named columns of a recorded CSV (read by :func:`cosim.stepping.recorder.scan_csv`, the master's own
    reader)."""
    from ..stepping.recorder import scan_csv

    blocks = list(scan_csv(path, list(names)))
    got = blocks[0][0]
    missing = [n for n in names if n not in got]
    if missing:
        raise ValueError(f"{path}: expected the columns {', '.join(missing)}")
    data = np.concatenate([block for _, _, block in blocks])
    return {n: data[:, got.index(n)] for n in names}


def realised_gait(phase: np.ndarray, theta10: np.ndarray, theta21: np.ndarray) -> tuple[float, float, float]:
    """(A1 [rad], A2 / A1 [1], phi [rad]) of the recorded joint angles at the fundamental of the reference phase.

    ``phase`` must span whole tail beats; phi is the phase of theta21's fundamental relative to theta10's,
    wrapped to (-pi, pi].
    """
    from ..analysis.metrics import fundamental

    c1, c2 = fundamental(phase, theta10), fundamental(phase, theta21)
    cycles = (phase[-1] - phase[0]) / TWO_PI
    a1 = abs(c1) / (math.pi * cycles)
    d = math.remainder(float(np.angle(c2) - np.angle(c1)), TWO_PI)
    return a1, abs(c2) / abs(c1), d


def realised_gaits(paths, plant: FishPlantParameters | None = None) -> list[dict]:
    """The realised gait of every set-point segment's steady window (its whole periods in the latter half).

    Also the window's mean speed [m/s], mean positive joint power [W] (from the plant's work integrals), the
    corresponding eta_tow and the mean tail-beat frequency [Hz] (whole beats over the window's duration).
    """
    p = plant or FishPlantParameters()
    k0 = 0.5 * p.rho * p.C0 * p.A0
    rows = []
    for path in paths:
        path = Path(path)
        c = _read_columns(path, _REALISED_COLUMNS)
        t, vref, phase = c["time"], c["controller.v_ref"], np.maximum.accumulate(c["controller.phase"])
        edges = np.concatenate(([0], np.nonzero(np.diff(vref) != 0)[0] + 1, [t.size]))
        for a, b in zip(edges[:-1], edges[1:], strict=True):
            ta, tb = t[a], t[b - 1]
            mid = ta + 0.5 * (tb - ta)
            k_lo = math.ceil(np.interp(mid, t, phase) / TWO_PI)
            k_hi = math.floor(phase[b - 1] / TWO_PI)
            if k_hi - k_lo < 2:
                continue
            t_lo, t_hi = np.interp(TWO_PI * np.array([k_lo, k_hi]), phase[a:b], t[a:b])
            m = (t >= t_lo) & (t <= t_hi)
            a1, ratio, phi = realised_gait(phase[m], c["plant.theta10"][m], c["plant.theta21"][m])
            dur = t_hi - t_lo
            x = np.concatenate(([0.0], np.cumsum(0.5 * (c["plant.speed"][1:] + c["plant.speed"][:-1]) * np.diff(t))))
            vbar = float(np.interp(t_hi, t, x) - np.interp(t_lo, t, x)) / dur
            wpos = c["plant.work1_positive"] + c["plant.work2_positive"]
            ppos = float(np.interp(t_hi, t, wpos) - np.interp(t_lo, t, wpos)) / dur
            rows.append(
                {
                    "run": f"{path.parent.name}/{path.stem}",
                    "v_ref": float(vref[a]),
                    "t_start": float(t_lo),
                    "t_stop": float(t_hi),
                    "a1": a1,
                    "ratio": ratio,
                    "phi_deg": math.degrees(phi),
                    "speed": vbar,
                    "power_pos": ppos,
                    "eta_tow": k0 * vbar**3 / ppos if ppos > 0 else float("nan"),
                    "frequency": (k_hi - k_lo) / dur,
                }
            )
    return rows


# --------------------------------------------------------------------------------------------------
# Output
# --------------------------------------------------------------------------------------------------

_MAP_HEADER = (
    "a1_rad,a2_rad,ratio,phi_deg,frequency_Hz,speed_m_per_s,power_pos_W,power_pos1_W,power_pos2_W,"
    "power_net_W,tow_power_W,eta_tow,residual_m_per_s"
)


def _map_row(g: GaitResult) -> str:
    return (
        f"{g.a1:.6g},{g.a2:.6g},{g.ratio:.6g},{math.degrees(g.phi):.6g},{g.frequency:.6g},{g.speed:.8g},"
        f"{g.power_pos:.8g},{g.power_pos1:.8g},{g.power_pos2:.8g},{g.power_net:.8g},{g.tow_power:.8g},"
        f"{g.eta_tow:.8g},{g.residual:.3g}"
    )


def write_csv(path: Path, results: list[GaitResult], comments: list[str]) -> Path:
    """A CSV of gait results (``#`` comment lines, then a header and one row per gait)."""
    lines = [f"# {c}" for c in comments] + [_MAP_HEADER] + [_map_row(g) for g in results]
    path.write_text("\n".join(lines) + "\n")
    return path


#: The quantity a heat map shows: (panel title, colour-bar label, value of a gait, whether contours are drawn
#: and at what spacing); eta_tow in per cent is the drag map's one panel per A1.
ETA_TOW_PANEL = ("eta_tow [%], prescribed kinematics", "eta_tow [%]", lambda g: 100 * g.eta_tow, 2.0)


def plot_map(
    path: Path,
    maps: dict[float, list],
    best: dict[float, GaitResult],
    realised: list[dict],
    panels: tuple = (ETA_TOW_PANEL,),
) -> Path:
    """Heat maps over (A2/A1, phi), one row per quantity of ``panels`` (default eta_tow) and one column per A1,
    with Eq. 2, the best and the realised gaits."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(panels), len(maps), figsize=(6.2 * len(maps), 5.0 * len(panels)), squeeze=False)
    for row, (title, label, value, spacing) in zip(axes, panels, strict=True):
        top = max(value(g) for res in maps.values() for g in res if math.isfinite(value(g)))
        for ax, (a1, res) in zip(row, maps.items(), strict=True):
            ratios = sorted({round(g.ratio, 9) for g in res})
            phis = sorted({round(math.degrees(g.phi), 9) for g in res})
            z = np.array([value(g) for g in res]).reshape(len(ratios), len(phis))
            mesh = ax.pcolormesh(phis, ratios, np.clip(z, 0, None), shading="nearest", cmap="viridis", vmin=0, vmax=top)
            if min(z.shape) > 1:  # contours need a 2 x 2 grid at least
                ax.contour(phis, ratios, z, levels=np.arange(spacing, top, spacing), colors="w", linewidths=0.4)
            ax.plot(
                [math.degrees(EQ2_PHI)], [EQ2_RATIO], "r*", ms=14, mec="k", label="Eq. 2 shape (A2/A1 = 3.22, -90°)"
            )
            b = best[a1]
            ax.plot(
                [math.degrees(b.phi)],
                [b.ratio],
                "wo",
                ms=9,
                mec="k",
                label=f"best: {b.ratio:.2f}, {math.degrees(b.phi):.0f}° ({100 * b.eta_tow:.1f} %)",
            )
            drawn = []
            for r in realised:
                kind = r["run"].split("/")[0]
                if min(maps, key=lambda x: abs(x - r["a1"])) != a1:
                    continue  # a realised gait is drawn on the panel of the nearest A1 only
                ax.plot([r["phi_deg"]], [r["ratio"]], _MARKERS.get(kind, "o"), ms=7, mfc="none", mec="orange", mew=1.5)
                drawn += [kind] if kind not in drawn else []
            for kind in drawn:  # the legend names only the markers this panel draws
                label_run = f"realised (nearest A1), {kind}.json"
                ax.plot([], [], _MARKERS.get(kind, "o"), mfc="none", mec="orange", label=label_run)
            ax.set_xlabel("phi: phase of theta21 relative to theta10 [deg]")
            ax.set_ylabel("A2 / A1")
            ax.set_title(f"{title}, A1 = {a1:g} rad")
            ax.legend(loc="upper left", fontsize=7)
            fig.colorbar(mesh, ax=ax, label=label)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _argument_problem(args: argparse.Namespace) -> str | None:
    """What is wrong with the command-line values, or None."""
    for name in ("a1", "ratios"):
        bad = [v for v in getattr(args, name) if not (math.isfinite(v) and v > 0)]
        if bad:
            return f"--{name}: expected positive numbers, got {bad[0]}"
    bad = [v for v in args.phis if not math.isfinite(v)]
    if bad:
        return f"--phis: expected finite phases [deg], got {bad[0]}"
    if not (math.isfinite(args.frequency) and args.frequency > 0):
        return f"--frequency: expected a positive number [Hz], got {args.frequency}"
    if args.rounds < 0:
        return f"--rounds: expected a count >= 0, got {args.rounds}"
    if args.steps < 8:
        return f"--steps: expected at least 8 steps per period, got {args.steps}"
    if args.out.exists() and not args.out.is_dir():
        return f"--out: expected a folder, got the file {args.out}"
    return None


def write_realised(path: Path, realised: list[dict], extra: tuple = ()) -> None:
    """Write the gaits the closed loops realise (:func:`realised_gaits`) as a CSV with its header comments;
    ``extra``: (key, comment line) of further columns."""
    keys = ["run", "v_ref", "t_start", "t_stop", "a1", "ratio", "phi_deg", "speed", "power_pos", "eta_tow"]
    keys += [k for k, _ in extra]
    lines = [
        "# Written by `python -m cosim.gait_map`: the gaits the closed loops realise, per set-point segment,",
        "# over the whole tail beats of the segment's latter half: theta10's fundamental amplitude a1 [rad], the",
        "# ratio of theta21's to theta10's fundamental amplitudes and the phase of theta21 relative to theta10 [deg];",
        "# mean speed [m/s], mean positive joint power [W] (plant work integrals) and eta_tow of that window.",
        *(f"# {c}" for _, c in extra if c),
        ",".join(keys),
    ]
    lines += [",".join(r[k] if isinstance(r[k], str) else f"{r[k]:.6g}" for k in keys) for r in realised]
    path.write_text("\n".join(lines) + "\n")


# --------------------------------------------------------------------------------------------------
# The map on the general plant (--plant)
# --------------------------------------------------------------------------------------------------

#: The reactive plant with the head free: the configuration whose map is committed in results/gait_map/reactive.
REACTIVE_FREE = {"hydrodynamics": "reactive", "head_motion": "free"}
#: The second joint-1 amplitude of the reactive map [rad]: what steady_reactive.json's PM realised at 0.4 m/s on the
#: gait table before its bound moved to the rest angle (0.180 rad on today's, 0.233 rad at 0.5 m/s;
#: results/gait_map/reactive/realised.csv).
REACTIVE_A1 = 0.175
#: The drag plant's best shape at the table's A1 (results/gait_map/best.csv: A2 = 0.6681 rad, phi = -128.75 deg),
#: the shape of the best_shape gait table: mapped on the general plant beside its own best.
DRAG_BEST_RATIO = 0.6681 / TABLE_A1
DRAG_BEST_PHI = -2.2471
#: The recorded runs of the reactive plant whose realised gaits are measured.
REACTIVE_RUN_FOLDERS = ("steady_reactive", "karman_reactive")

_FREE_COLUMNS = (
    ("a1_rad", lambda g: g.a1, ".6g"),
    ("a2_rad", lambda g: g.a2, ".6g"),
    ("ratio", lambda g: g.ratio, ".6g"),
    ("phi_deg", lambda g: math.degrees(g.phi), ".6g"),
    ("frequency_Hz", lambda g: g.frequency, ".6g"),
    ("speed_m_per_s", lambda g: g.speed, ".8g"),
    ("speed_per_Hz_m", lambda g: g.speed / g.frequency, ".8g"),
    ("drift_m_per_s", lambda g: g.drift, ".3g"),
    ("turn_rate_rad_per_s", lambda g: g.turn_rate, ".3g"),
    ("power_pos_W", lambda g: g.power_pos, ".8g"),
    ("power_pos1_W", lambda g: g.power_pos1, ".8g"),
    ("power_pos2_W", lambda g: g.power_pos2, ".8g"),
    ("power_net_W", lambda g: g.power_net, ".8g"),
    ("useful_power_W", lambda g: g.useful_power, ".8g"),
    ("head_loss_W", lambda g: g.losses[0], ".8g"),
    ("head_lateral_loss_W", lambda g: g.losses[1], ".8g"),
    ("body_plate_loss_W", lambda g: g.losses[2], ".8g"),
    ("tail_plate_loss_W", lambda g: g.losses[3], ".8g"),
    ("wake_loss_W", lambda g: g.losses[4], ".8g"),
    ("kinetic_energy_change_W", lambda g: g.kinetic_energy_change, ".3g"),
    ("tow_power_W", lambda g: g.tow_power, ".8g"),
    ("eta_tow", lambda g: g.eta_tow, ".8g"),
    ("eta_pos", lambda g: g.eta_pos, ".8g"),
    ("u_start_m_per_s", lambda g: g.start[0], ".8g"),
    ("v_start_m_per_s", lambda g: g.start[1], ".8g"),
    ("r_start_rad_per_s", lambda g: g.start[2], ".8g"),
    ("residual", lambda g: g.residual, ".3g"),
    ("periods", lambda g: g.periods, "d"),
)


def write_free_csv(path: Path, results: list, comments: list[str], labels: list[str] | None = None) -> Path:
    """A CSV of general-plant gait results (``#`` comments, a header, one row per gait; ``labels``: a first
    column ``shape`` naming each row)."""
    head = (["shape"] if labels else []) + [name for name, _, _ in _FREE_COLUMNS]
    lines = [f"# {c}" for c in comments] + [",".join(head)]
    for k, g in enumerate(results):
        cells = [format(value(g), fmt) for _, value, fmt in _FREE_COLUMNS]
        lines.append(",".join(([labels[k]] if labels else []) + cells))
    path.write_text("\n".join(lines) + "\n")
    return path


#: The general map's panels: both efficiencies, the speed per Hz and P+ at the map's frequency.
FREE_PANELS = (
    ETA_TOW_PANEL,
    ("eta+ = useful / P+ [%]", "eta+ [%]", lambda g: 100 * g.eta_pos, 5.0),
    ("speed per Hz [m/s per Hz]", "vbar / f [m]", lambda g: g.speed / g.frequency, 0.025),
    ("P+ at the map's frequency [W]", "P+ [W]", lambda g: g.power_pos, 5.0),
)


def _map_general(args: argparse.Namespace, plant: FishPlantParameters, realised: list[dict], settings: dict) -> int:
    """The map on the general plant: grid, the best shapes by eta_tow and by eta+, the realised gaits."""
    phis = np.radians(sorted(args.phis))
    ratios = sorted(args.ratios)
    f, steps = args.frequency, args.steps
    maps, best, best_pos = {}, {}, {}
    for a1 in args.a1:
        maps[a1] = efficiency_map(a1, ratios, phis, f, plant, steps)
        best[a1] = refine_best(a1, maps[a1], f, plant, steps, args.rounds)
        best_pos[a1] = refine_best(a1, maps[a1], f, plant, steps, args.rounds, key="eta_pos")
    eq2 = {a1: prescribed_gait(a1, EQ2_RATIO * a1, EQ2_PHI, f, plant, steps) for a1 in args.a1}
    drag_best = {a1: prescribed_gait(a1, DRAG_BEST_RATIO * a1, DRAG_BEST_PHI, f, plant, steps) for a1 in args.a1}
    named = " ".join(f"{k}={v}" for k, v in sorted(settings.items()))
    common = [
        f"Written by `python -m cosim.gait_map --plant {named}`.",
        f"Prescribed Eq. 2 kinematics on the general plant ({named}, other parameters at their",
        "defaults), still water, periodic steady state of the head's body-frame velocities and yaw rate; inverse",
        "dynamics with the",
        f"head's rows of the plant's mass matrix, RK4 with {steps} steps per period at f = {f:g} Hz (speed per Hz,",
        "eta_tow and eta_pos do not depend on f). Speeds along the head's mean heading over the period;",
        "eta_tow = 1/2 rho C0 A0 vbar^3 / P+, eta_pos = useful / P+ (useful: thrust times joint 1's velocity, both",
        "along the mean heading, as the plant's useful_work), P+ the mean positive joint power (both joints).",
    ]
    write_free_csv(args.out / "gait_map.csv", [g for a1 in args.a1 for g in maps[a1]], [*common, "Grid."])
    rows, labels = [], []
    for a1 in args.a1:
        rows += [eq2[a1], best[a1], best_pos[a1], drag_best[a1]]
        labels += ["eq2", "best_eta_tow", "best_eta_pos", "drag_best"]
    write_free_csv(
        args.out / "best.csv",
        rows,
        [
            *common,
            "Per A1: the Eq. 2 shape (A2/A1 = 1.0123/0.3144, phi = -90 deg), the best shape by eta_tow and by",
            f"eta_pos (grid best refined by {'three' if args.rounds == 3 else args.rounds} shrinking 5 x 5 grids),",
            "the drag plant's best shape (A2/A1 = 0.6681/0.3144, phi = -2.2471 rad: the best_shape table's).",
        ],
        labels,
    )
    # each realised gait's fundamentals prescribed at its own frequency: the inverse dynamics against the loop
    for r in realised:
        g = prescribed_gait(r["a1"], r["ratio"] * r["a1"], math.radians(r["phi_deg"]), r["frequency"], plant, steps)
        r.update(prescribed_speed=g.speed, prescribed_power_pos=g.power_pos, prescribed_eta_tow=g.eta_tow)
    write_realised(
        args.out / "realised.csv",
        realised,
        (
            ("frequency", "frequency: the window's mean tail-beat frequency [Hz]; prescribed_*: the same"),
            ("prescribed_speed", "fundamentals (a1, ratio, phi) prescribed at that frequency on the map's plant:"),
            ("prescribed_power_pos", "speed [m/s], P+ [W] and eta_tow of the inverse dynamics."),
            ("prescribed_eta_tow", ""),
        ),
    )
    plot_map(args.out / "gait_map.png", maps, best, realised, FREE_PANELS)
    for a1 in args.a1:
        e, b, bp = eq2[a1], best[a1], best_pos[a1]
        print(
            f"A1 = {a1:g} rad: Eq. 2 shape eta_tow {100 * e.eta_tow:.2f} %, eta+ {100 * e.eta_pos:.2f} % "
            f"(vbar {e.speed:.3f} m/s, P+ {e.power_pos:.2f} W at {f:g} Hz); best A2/A1 = {b.ratio:.3f}, "
            f"phi = {math.degrees(b.phi):.1f} deg: eta_tow {100 * b.eta_tow:.2f} % (x{b.eta_tow / e.eta_tow:.2f}); "
            f"best eta+ {100 * bp.eta_pos:.2f} % at {bp.ratio:.3f}, {math.degrees(bp.phi):.1f} deg"
        )
    for r in realised:
        print(
            f"realised {r['run']} v_ref {r['v_ref']:g}: A1 {r['a1']:.3f} rad, A2/A1 {r['ratio']:.2f}, phi "
            f"{r['phi_deg']:.0f} deg, {r['frequency']:.3f} Hz, {r['speed']:.4f} m/s, P+ {r['power_pos']:.2f} W; "
            f"prescribed {r['prescribed_speed']:.4f} m/s, P+ {r['prescribed_power_pos']:.2f} W"
        )
    print(f"wrote {args.out}/gait_map.csv, best.csv, realised.csv, gait_map.png")
    return 0


def _print_gaits(a1s: list[float], eq2: dict, best: dict, realised: list[dict], frequency: float) -> None:
    """Per A1 the Eq. 2 shape against the best one, and every realised gait, on stdout."""
    for a1 in a1s:
        e, b = eq2[a1], best[a1]
        print(
            f"A1 = {a1:g} rad: Eq. 2 shape eta_tow {100 * e.eta_tow:.2f} % (vbar {e.speed:.3f} m/s, "
            f"P+ {e.power_pos:.2f} W at {frequency:g} Hz); "
            f"best A2/A1 = {b.ratio:.3f}, phi = {math.degrees(b.phi):.1f} deg: "
            f"{100 * b.eta_tow:.2f} % (x{b.eta_tow / e.eta_tow:.2f})"
        )
    for r in realised:
        print(
            f"realised {r['run']} v_ref {r['v_ref']:g}: A1 {r['a1']:.3f} rad, A2/A1 {r['ratio']:.2f}, "
            f"phi {r['phi_deg']:.0f} deg, eta_tow {100 * r['eta_tow']:.2f} %"
        )


def _parser() -> Parser:
    ap = Parser(prog="python -m cosim.gait_map", description=__doc__.split("\n\n")[0])
    add_output_options(
        ap,
        f"output folder (default {DEFAULT_OUT})",
        "write into the committed results/gait_map/ (gait_map.csv, best.csv, realised.csv, gait_map.png), "
        "overwriting it",
    )
    ap.add_argument(
        "--runs",
        type=Path,
        default=Path("results"),
        help="folder with the recorded runs <folder>/*.csv, folders " + ", ".join(RUN_FOLDERS) + " (default results)",
    )
    ap.add_argument(
        "--a1",
        type=float,
        nargs="+",
        default=None,
        help=f"joint-1 amplitudes [rad] (default {TABLE_A1} and {OTHER_A1}; {REACTIVE_A1} for {OTHER_A1} with "
        "--plant's general plant)",
    )
    ap.add_argument(
        "--plant",
        nargs="+",
        default=[],
        metavar="NAME=VALUE",
        help="plant parameters of the map (e.g. hydrodynamics=reactive head_motion=free: the general plant, whose "
        "committed map is results/gait_map/reactive/; its recorded runs are read from "
        + ", ".join(REACTIVE_RUN_FOLDERS)
        + ")",
    )
    ap.add_argument("--ratios", type=float, nargs="+", default=list(DEFAULT_RATIOS), help="A2/A1 values")
    ap.add_argument("--phis", type=float, nargs="+", default=list(DEFAULT_PHIS_DEG), help="phases phi [deg]")
    ap.add_argument("--steps", type=int, default=DEFAULT_STEPS, help="Runge-Kutta steps per period")
    ap.add_argument("--frequency", type=float, default=DEFAULT_FREQUENCY, help="tail-beat frequency [Hz]")
    ap.add_argument(
        "--rounds", type=int, default=3, help="rounds of shrinking 5 x 5 grids refining the best shape (default 3)"
    )
    return ap


@command
def main(argv: list[str] | None = None) -> int:
    """Command line: map, refine, measure the realised gaits, write the CSVs and the PNG."""
    args = _parser().parse_args(argv)
    try:
        settings = plant_settings(args.plant)
    except ValueError as exc:
        print(f"error: --plant: {exc}", file=sys.stderr)
        return 2
    plant = FishPlantParameters(**settings)
    general = is_general(plant)
    if general and args.update_committed and settings != REACTIVE_FREE:
        print(
            "error: --update-committed: the committed general map is the reactive plant's with the head free "
            "(--plant hydrodynamics=reactive head_motion=free, nothing else); give --out",
            file=sys.stderr,
        )
        return 2
    if general:
        args.out = output_path(args, COMMITTED_OUT / "reactive", DEFAULT_OUT / "reactive", what="the committed map")
    else:
        args.out = output_path(args, COMMITTED_OUT, DEFAULT_OUT, what="the committed results/gait_map")
    if args.a1 is None:
        args.a1 = [TABLE_A1, REACTIVE_A1 if general else OTHER_A1]
    problem = _argument_problem(args)
    if problem:
        print(f"error: {problem}", file=sys.stderr)
        return 2
    # the recorded runs first: a bad file fails before the long computation
    folders = REACTIVE_RUN_FOLDERS if general else RUN_FOLDERS
    runs = [path for folder in folders for path in sorted((args.runs / folder).glob("*.csv"))]
    try:
        realised = realised_gaits(runs, plant)
        args.out.mkdir(parents=True, exist_ok=True)
    except (ValueError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if not runs:
        print(f"no recorded runs in {args.runs}/{{{','.join(folders)}}}: the map shows no realised gaits")
    if general:
        return _map_general(args, plant, realised, settings)
    plant = plant if settings else None  # the paper's plant: its defaults, as before
    phis = np.radians(sorted(args.phis))
    ratios = sorted(args.ratios)
    maps, best = {}, {}
    for a1 in args.a1:
        maps[a1] = efficiency_map(a1, ratios, phis, args.frequency, plant, args.steps)
        best[a1] = refine_best(a1, maps[a1], args.frequency, plant, args.steps, args.rounds)
    eq2 = {a1: prescribed_gait(a1, EQ2_RATIO * a1, EQ2_PHI, args.frequency, plant, args.steps) for a1 in args.a1}
    common = [
        "Prescribed Eq. 2 kinematics on the plant model (plant defaults), still water, periodic steady state;",
        f"inverse dynamics, RK4 with {args.steps} steps per period at f = {args.frequency:g} Hz",
        "(eta_tow does not depend on f).",
        "eta_tow = 1/2 rho C0 A0 vbar^3 / P+, P+ the mean positive joint power (both joints).",
    ]
    all_results = [g for a1 in args.a1 for g in maps[a1]]
    write_csv(
        args.out / "gait_map.csv",
        all_results,
        ["Written by `python -m cosim.gait_map`.", *common, "Grid: every A1, A2/A1 and phi of the run."],
    )
    rows = [g for a1 in args.a1 for g in (eq2[a1], best[a1])]
    write_csv(
        args.out / "best.csv",
        rows,
        [
            "Written by `python -m cosim.gait_map`.",
            *common,
            "Per A1: the Eq. 2 shape (A2/A1 = 1.0123/0.3144, phi = -90 deg), then the best shape "
            f"(grid best refined by {'three' if args.rounds == 3 else args.rounds} shrinking 5 x 5 grids).",
        ],
    )
    write_realised(args.out / "realised.csv", realised)
    plot_map(args.out / "gait_map.png", maps, best, realised)
    _print_gaits(args.a1, eq2, best, realised, args.frequency)
    print(f"wrote {args.out}/gait_map.csv, best.csv, realised.csv, gait_map.png")
    return 0


if __name__ == "__main__":
    sys.exit(main())
