"""The two-joint robotic fish of Xu et al. (2021), Section 2 and Appendix A, as a pure model.

Three rigid parts: a head that translates along the swimming axis (a rail: no sway, no yaw), a body link
and a tail link. Generalized coordinates (paper frame) q = (theta10, theta21, X0): body angle relative to
the head axis, tail angle relative to the body, head position. Equations of motion (Eq. 3, 8)::

    D(q) qddot + H(q, qdot) = Q(q, qdot, M1, M2, flow)

with D, H derived from the kinetic energy (docs/plant.md; the Appendix's misprints corrected, see
docs/deviations.md) and Q by virtual work from the joint torques and quasi-steady drag that opposes the
normal velocity relative to the water at the pressure points Ld1, Ld2 and the axial velocity at the head.

Frames: the equations are written in the paper's frame, in which the body lies toward +x of the head and
the fish swims toward -x. The world frame of every input and output is the paper's frame turned by
180 degrees: x_world = -X0, speed = -dX0/dt, and a world flow velocity (u, v) is (-u, -v) in the paper
frame. Angles are the same in both frames (a positive theta10 puts the body on the fish's right, -y).

Actuation (``actuation``): in ``"muscle"`` mode (the default) each joint is driven by a virtual muscle of
Eq. 24, ``M_i = k_i(t) (theta_i*(t) - theta_i(t))``, evaluated at every integrator stage from the muscle
command the controller sends at the start of a communication step: the stiffness ``k_i`` and its rate (a
first-order hold, clamped at zero) and the rest angle ``theta_i*`` with its first three derivatives (a
third-order Taylor hold). The stiff joint loop then stays inside this component, and a co-simulation master
only carries the slowly varying command. In ``"torque"`` mode the joint torques ``M1``, ``M2`` are inputs held
over the step (for controllers that compute torques; their loop through the master is stiff and needs small
steps and Gauss-Seidel).

Energy bookkeeping: the joint work (net and positive), the useful work of Eq. 11, the drag losses and the work
of the moving water are integrated with the state by the same Runge-Kutta stages (quadrature states), so they
are exact to the integrator's order at any communication step, and are outputs as cumulative values.

Reactive water and a free head (``hydrodynamics = "reactive"``, ``head_motion = "free"``, beyond the paper):
any combination other than the defaults runs a general path on the world-frame state ``(x, y, psi, theta10,
theta21)`` and its rates (:mod:`.reactive`: added mass in the mass matrix, Lighthill's trailing-edge force, the
head's lateral drag), with the same substeps, muscle holds and energy integrals; the paper's path below is
untouched.

The right-hand side is scalar ``math`` code (the 3x3 system is solved by eliminating X0ddot and Cramer's
rule on the remaining 2x2), integrated by classical fourth-order Runge-Kutta in substeps of at most
``max_substep``.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from ..common import geometry
from ..common.component import MAX_SUBSTEPS, Component, Port, check_declared_ranges, parameter
from . import reactive

ACTUATIONS = ("muscle", "torque")
HYDRODYNAMICS = ("drag", "reactive")
HEAD_MOTIONS = ("rail", "free")

_L1, _L2, _M1, _M2 = geometry.L1, geometry.L2, geometry.M1, geometry.M2  # Table 1 / Section 2.1
# The head as an ellipsoid of Table 1's cross-section A0 = pi (0.127/2)(0.3/2), 0.2 m long, ending at joint 1
_HEAD_A, _HEAD_B, _M0 = 0.1, 0.0635, 0.8  # semi-axes along the head and across it [m], m0 [kg]


@dataclass(frozen=True)
class FishPlantParameters:
    """Parameters of the fish plant (Table 1, Table 2 and the documented additions), SI units."""

    m0: float = parameter(0.8, "kg", "Head mass (Table 1).", min=0.0, min_exclusive=True)
    m1: float = parameter(_M1, "kg", "Body link mass (Table 1).", min=0.0, min_exclusive=True)
    m2: float = parameter(_M2, "kg", "Tail link mass (Table 1).", min=0.0, min_exclusive=True)
    L1: float = parameter(_L1, "m", "Body link length, joint 1 to joint 2 (Section 2.1).", min=0.0, min_exclusive=True)
    L2: float = parameter(_L2, "m", "Tail link length (Section 2.1).", min=0.0, min_exclusive=True)
    Lc1: float = parameter(0.12, "m", "Joint 1 to body centre of mass (Table 1).", min=0.0)
    Ld1: float = parameter(geometry.LD1, "m", "Joint 1 to body pressure point P1, where F1 acts (Table 1).", min=0.0)
    Lc2: float = parameter(0.12, "m", "Joint 2 to tail centre of mass (Table 1; exceeds L2/2).", min=0.0)
    Ld2: float = parameter(geometry.LD2, "m", "Joint 2 to tail pressure point P2, where F2 acts (Table 1).", min=0.0)
    Jc1: float = parameter(
        _M1 * _L1**2 / 12,
        "kg.m2",
        "Body inertia about its centre of mass (uniform rod m1 L1^2/12 of the defaults; not in the paper).",
        min=0.0,
    )
    Jc2: float = parameter(
        _M2 * _L2**2 / 12,
        "kg.m2",
        "Tail inertia about its centre of mass (uniform rod m2 L2^2/12 of the defaults; not in the paper).",
        min=0.0,
    )
    A0: float = parameter(0.03, "m2", "Head maximum cross-section (Table 1).", min=0.0)
    A1: float = parameter(0.05, "m2", "Body plate area (Table 1).", min=0.0)
    A2: float = parameter(0.05, "m2", "Tail plate area (Table 1).", min=0.0)
    C0: float = parameter(0.9, "1", "Head drag coefficient (Table 2).", min=0.0)
    C1: float = parameter(1.54, "1", "Body normal drag coefficient (Table 2).", min=0.0)
    C2: float = parameter(1.54, "1", "Tail normal drag coefficient (Table 2).", min=0.0)
    rho: float = parameter(1000.0, "kg/m3", "Water density (Table 2).", min=0.0)
    theta10_0: float = parameter(0.0, "rad", "Initial body angle relative to the head axis.")
    theta21_0: float = parameter(0.0, "rad", "Initial tail angle relative to the body.")
    omega10_0: float = parameter(0.0, "rad/s", "Initial d(theta10)/dt.")
    omega21_0: float = parameter(0.0, "rad/s", "Initial d(theta21)/dt.")
    x_0: float = parameter(geometry.X_0, "m", "Initial head position (world frame).")
    speed_0: float = parameter(0.0, "m/s", "Initial forward speed dx/dt (world frame).")
    actuation: str = parameter(
        "muscle",
        "",
        "Joint drive: 'muscle' (M_i = k_i (theta_i* - theta_i) from the muscle command inputs, at every integrator "
        "stage) or 'torque' (the inputs M1, M2 held over the step).",
        choices=ACTUATIONS,
    )
    max_substep: float = parameter(
        5e-4,
        "s",
        "Largest Runge-Kutta substep; a communication step is split into ceil(h / max_substep) equal substeps.",
        min=0.0,
        min_exclusive=True,
    )
    max_speed: float = parameter(
        20.0, "m/s", "Runaway guard: a step ending with |speed| above this fails.", min=0.0, min_exclusive=True
    )
    max_omega: float = parameter(
        500.0,
        "rad/s",
        "Runaway guard: a step ending with |omega10| or |omega21| above this fails.",
        min=0.0,
        min_exclusive=True,
    )

    # -- reactive hydrodynamics and the free head (docs/plant.md, "Reactive plant") --------------------------
    hydrodynamics: str = parameter(
        "drag",
        "",
        "Water forces: 'drag' (the paper's quasi-steady drag on the plates and the head) or 'reactive' (plus the "
        "added mass of head, body and tail and Lighthill's trailing-edge force).",
        choices=HYDRODYNAMICS,
    )
    head_motion: str = parameter(
        "rail",
        "",
        "Head: 'rail' (only x free, as in the paper) or 'free' (x, y and yaw psi in the horizontal plane).",
        choices=HEAD_MOTIONS,
    )
    Lc0: float = parameter(
        _HEAD_A,
        "m",
        "Joint 1 to the head's centre of mass, ahead along the head axis (ellipsoid ending at joint 1).",
        min=0.0,
    )
    J0: float = parameter(
        _M0 * (_HEAD_A**2 + _HEAD_B**2) / 5,
        "kg.m2",
        "Head yaw inertia about its centre of mass (uniform ellipsoid m0 (a^2 + b^2)/5, a = 0.1 m, b = 0.0635 m).",
        min=0.0,
    )
    added_mass_head_axial: float = parameter(
        1.77, "kg", "Head added mass along its axis (Lamb's ellipsoid 0.2 x 0.127 x 0.3 m; 'reactive').", min=0.0
    )
    added_mass_head_lateral: float = parameter(
        4.17, "kg", "Head added mass across its axis (the same ellipsoid; 'reactive').", min=0.0
    )
    added_inertia_head: float = parameter(
        0.00187, "kg.m2", "Head added yaw inertia (the same ellipsoid; 'reactive').", min=0.0
    )
    added_mass_body: float = parameter(
        5.33,
        "kg",
        "Body plate added mass normal to it, centred at P1 (elliptic disc of the plate's area and aspect; 'reactive').",
        min=0.0,
    )
    added_inertia_body: float = parameter(
        0.0135, "kg.m2", "Body plate added yaw inertia about P1 (the same disc; 'reactive').", min=0.0
    )
    added_mass_tail: float = parameter(
        4.94,
        "kg",
        "Tail plate added mass normal to it, centred at P2 (elliptic disc of the plate's area and aspect; 'reactive').",
        min=0.0,
    )
    added_inertia_tail: float = parameter(
        0.00464, "kg.m2", "Tail plate added yaw inertia about P2 (the same disc; 'reactive').", min=0.0
    )
    beta_te: float = parameter(
        0.4,
        "1",
        "Trailing-edge added mass over strip theory's rho pi (h_te/2)^2 (the tail's 3-D over strip added mass, "
        "4.94 / 12.3 kg; 'reactive').",
        min=0.0,
    )
    h_te: float = parameter(
        0.05 / _L2, "m", "Trailing-edge height (the tail plate's A2 / L2 with the defaults; 'reactive').", min=0.0
    )
    C_head_lateral: float = parameter(
        0.9, "1", "Head lateral drag coefficient (the paper's C0 of the same head; 'free' head only).", min=0.0
    )
    A_head_lateral: float = parameter(
        math.pi * _HEAD_A * 0.15,
        "m2",
        "Head lateral projected area (the ellipsoid's side, pi 0.1 x 0.15 m; 'free' head only).",
        min=0.0,
    )
    y_0: float = parameter(0.0, "m", "Initial y of joint 1 (world frame; 'free' head only).")
    psi_0: float = parameter(
        0.0, "rad", "Initial heading of the head; also the swimming direction speed and thrust project on ('free')."
    )
    vy_0: float = parameter(
        0.0, "m/s", "Initial velocity of joint 1 across the swimming direction, to the left ('free' head only)."
    )
    yaw_rate_0: float = parameter(0.0, "rad/s", "Initial d(psi)/dt ('free' head only).")

    def __post_init__(self) -> None:
        check_declared_ranges(self)
        if self.head_motion == "rail":
            for name in ("y_0", "psi_0", "vy_0", "yaw_rate_0"):
                if getattr(self, name) != 0.0:
                    raise ValueError(
                        f"{name}: expected 0 with head_motion 'rail' (the head moves along x only), "
                        f"got {getattr(self, name)}"
                    )
        for name, link, length in (
            ("Lc1", "L1", self.L1),
            ("Ld1", "L1", self.L1),
            ("Lc2", "L2", self.L2),
            ("Ld2", "L2", self.L2),
        ):
            if not 0 <= getattr(self, name) <= length:
                raise ValueError(
                    f"{name}: expected a point on the link, 0 <= {name} <= {link} = {length}, got {getattr(self, name)}"
                )


def _muscle_ports(j: int, angle: str) -> tuple[Port, ...]:
    """The six muscle-command inputs of joint ``j`` (angle ``angle``), held over a step from its start."""
    return (
        Port(
            f"k{j}",
            "N.m/rad",
            f"Joint {j} muscle stiffness k{j} at the step start (Eq. 24: M_max{j} times the bracket).",
        ),
        Port(
            f"k{j}_rate",
            "N.m/(rad.s)",
            f"d(k{j})/dt at the step start (first-order hold; k{j} is clamped at zero within the step).",
        ),
        Port(
            f"{angle}_rest",
            "rad",
            f"Joint {j} muscle rest angle {angle}* at the step start (the d(s)-filtered reference).",
        ),
        Port(f"{angle}_rest_rate", "rad/s", f"d({angle}*)/dt at the step start."),
        Port(f"{angle}_rest_acc", "rad/s2", f"d2({angle}*)/dt2 at the step start."),
        Port(
            f"{angle}_rest_jerk",
            "rad/s3",
            f"d3({angle}*)/dt3 at the step start (third-order Taylor hold of the rest angle).",
        ),
    )


_MUSCLE_INPUTS = (*_muscle_ports(1, "theta10"), *_muscle_ports(2, "theta21"))
_ACCELERATION_INPUTS = tuple(
    Port(
        f"a{axis}{i}",
        "m/s2",
        f"Water acceleration {axis} at the {where} (world frame; 'reactive' only: the added mass's Morison term).",
    )
    for i, where in enumerate(("head point P0", "body pressure point P1", "tail pressure point P2"))
    for axis in ("x", "y")
)
_N_COMMAND_END = 20  # the acceleration inputs follow the base and muscle inputs
_N_BASE_INPUTS = 8  # M1, M2 and the six flow velocities come first
_TORQUE1_INPUTS = ("M1", "k1", "theta10_rest")  # what the torques depend on at the start of a step
_TORQUE2_INPUTS = ("M2", "k2", "theta21_rest")


class FishPlantModel(Component):
    """Two-joint robotic fish: rail-mounted head, body and tail links, quasi-steady drag (Xu et al. 2021).

    State (paper frame): ``theta10, theta21, X0, omega10, omega21, X0dot``, and the energy integrals; see the
    module docstring for the frames and the actuation modes. Inputs and outputs are in the world frame.
    """

    Parameters = FishPlantParameters
    INPUTS = (
        Port("M1", "N.m", "Joint 1 torque, head on body; positive increases theta10 (actuation 'torque' only)."),
        Port("M2", "N.m", "Joint 2 torque, body on tail; positive increases theta21 (actuation 'torque' only)."),
        Port("u0", "m/s", "Water velocity x at the head point P0 (world frame)."),
        Port(
            "v0",
            "m/s",
            "Water velocity y at the head point P0 (world frame; no effect: the head only feels axial drag).",
        ),
        Port("u1", "m/s", "Water velocity x at the body pressure point P1 (world frame)."),
        Port("v1", "m/s", "Water velocity y at the body pressure point P1 (world frame)."),
        Port("u2", "m/s", "Water velocity x at the tail pressure point P2 (world frame)."),
        Port("v2", "m/s", "Water velocity y at the tail pressure point P2 (world frame)."),
        *_MUSCLE_INPUTS,
        *_ACCELERATION_INPUTS,
    )
    OUTPUTS = (
        Port("x", "m", "Head position (joint 1) along the swimming axis (world frame).", depends_on=()),
        Port("speed", "m/s", "Forward velocity dx/dt (positive head-first).", depends_on=()),
        Port("theta10", "rad", "Body angle relative to the head axis (not wrapped).", depends_on=()),
        Port("theta21", "rad", "Tail angle relative to the body (not wrapped).", depends_on=()),
        Port("omega10", "rad/s", "d(theta10)/dt.", depends_on=()),
        Port("omega21", "rad/s", "d(theta21)/dt.", depends_on=()),
        Port("p0x", "m", "Head point P0 (joint 1), x (world frame).", depends_on=()),
        Port("p0y", "m", "Head point P0 (joint 1), y (world frame; always 0: the rail).", depends_on=()),
        Port("p1x", "m", "Body pressure point P1, x (world frame).", depends_on=()),
        Port("p1y", "m", "Body pressure point P1, y (world frame).", depends_on=()),
        Port("p2x", "m", "Tail pressure point P2, x (world frame).", depends_on=()),
        Port("p2y", "m", "Tail pressure point P2, y (world frame).", depends_on=()),
        Port(
            "thrust",
            "N",
            "Forward (world +x) component of the body and tail forces F1 + F2.",
            depends_on=("u1", "v1", "u2", "v2"),
        ),
        Port(
            "head_force",
            "N",
            "Forward component of the head force F0 (negative when it brakes).",
            depends_on=("u0", "v0"),  # v0: the free head's lateral drag, once it yaws
        ),
        # the torques are those at the end of the last step (a state); before the first step, those of the command
        # at its start: M1 (torque mode) or k1 and theta10_rest (muscle mode), and likewise for joint 2
        Port(
            "torque1",
            "N.m",
            "Joint 1 torque at the end of the last step (the muscle's or M1); before the first step, of the initial "
            "command.",
            depends_on=_TORQUE1_INPUTS,
        ),
        Port(
            "torque2",
            "N.m",
            "Joint 2 torque at the end of the last step (the muscle's or M2); before the first step, of the initial "
            "command.",
            depends_on=_TORQUE2_INPUTS,
        ),
        Port("power1", "W", "Joint 1 power torque1 * omega10.", depends_on=_TORQUE1_INPUTS),
        Port("power2", "W", "Joint 2 power torque2 * omega21.", depends_on=_TORQUE2_INPUTS),
        Port("kinetic_energy", "J", "Kinetic energy of head, body and tail (1/2 qdot' D qdot).", depends_on=()),
        Port(
            "hydro_power",
            "W",
            "Power of the water forces on the fish, F0.V0 + F1.V1 + F2.V2 (ground frame).",
            # v0, the accelerations and the joint drive: the free head's lateral drag, the reactive plant's Morison
            # terms and its added-mass force, which takes the body's acceleration under the joint torques
            depends_on=(
                ("u0", "v0", "u1", "v1", "u2", "v2", "ax0", "ay0", "ax1", "ay1", "ax2", "ay2")
                + _TORQUE1_INPUTS
                + _TORQUE2_INPUTS
            ),
        ),
        Port(
            "work1",
            "J",
            "Joint 1 work int M1 omega10 dt since the start (net: work the water does on the joint counts negative).",
            depends_on=(),
        ),
        Port("work2", "J", "Joint 2 work int M2 omega21 dt since the start.", depends_on=()),
        Port(
            "work1_positive",
            "J",
            "Joint 1 positive work int max(M1 omega10, 0) dt since the start (motors do not regenerate).",
            depends_on=(),
        ),
        Port("work2_positive", "J", "Joint 2 positive work int max(M2 omega21, 0) dt since the start.", depends_on=()),
        Port(
            "useful_work",
            "J",
            "Useful work of Eq. 11, int (F1x + F2x) V0 dt (thrust times forward speed) since the start.",
            depends_on=(),
        ),
        Port(
            "head_drag_loss",
            "J",
            "Energy dissipated by the head drag, int 1/2 rho C0 A0 |w0|^3 dt (w: velocity relative to the water).",
            depends_on=(),
        ),
        Port(
            "body_plate_loss",
            "J",
            "Energy dissipated by the normal drag on the body plate, int 1/2 rho C1 A1 |w1.n1|^3 dt.",
            depends_on=(),
        ),
        Port(
            "tail_plate_loss",
            "J",
            "Energy dissipated by the normal drag on the tail plate, int 1/2 rho C2 A2 |w2.n2|^3 dt.",
            depends_on=(),
        ),
        Port(
            "flow_work",
            "J",
            "Work of the moving water on the fish, int F.u_flow dt (zero in still water): hydro_power integrates to "
            "it less the losses (and, 'reactive', the change of water_kinetic_energy).",
            depends_on=(),
        ),
        Port("y", "m", "Joint 1 (head point P0), y (world frame; 0 on the rail).", depends_on=()),
        Port(
            "psi",
            "rad",
            "Heading of the head's forward axis from world +x (0 on the rail; not wrapped).",
            depends_on=(),
        ),
        Port("vx", "m/s", "Velocity of joint 1, x (world frame).", depends_on=()),
        Port("vy", "m/s", "Velocity of joint 1, y (world frame; 0 on the rail).", depends_on=()),
        Port("yaw_rate", "rad/s", "d(psi)/dt (0 on the rail).", depends_on=()),
        Port(
            "water_kinetic_energy",
            "J",
            "Kinetic energy of the added masses, 1/2 sum mt (w.t)^2 + mn (w.n)^2 + Ia Omega^2 (w relative to the water "
            "held over the last step; before the first step, the water's velocity at the inputs; 0 with 'drag').",
            depends_on=(),
            initial_depends_on=("u0", "v0", "u1", "v1", "u2", "v2"),
        ),
        Port(
            "wake_loss",
            "J",
            "Energy shed into the wake at the trailing edge, int 1/2 m_te w^2 u dt (0 with 'drag').",
            depends_on=(),
        ),
        Port(
            "head_lateral_loss",
            "J",
            "Energy dissipated by the head's lateral drag, int 1/2 rho C_head_lateral A_head_lateral |w.n0|^3 dt "
            "(0 on the rail).",
            depends_on=(),
        ),
    )

    def __init__(self, params: FishPlantParameters | None = None) -> None:
        super().__init__(params)

    def _setup(self) -> None:
        p = self.params
        self._a = p.m1 * p.Lc1 + p.m2 * p.L1  # first moment of body and tail about joint 1 along the body
        self._b = p.m2 * p.Lc2  # first moment of the tail about joint 2
        self._c = p.m2 * p.L1 * p.Lc2
        self._d11 = p.Jc1 + p.Jc2 + p.m1 * p.Lc1**2 + p.m2 * (p.L1**2 + p.Lc2**2)  # D11 without 2c cos(theta21)
        self._d12 = p.Jc2 + p.m2 * p.Lc2**2  # D12 without c cos(theta21)
        self._d22 = p.Jc2 + p.m2 * p.Lc2**2
        self._mass = p.m0 + p.m1 + p.m2  # D33
        self._k0 = 0.5 * p.rho * p.C0 * p.A0
        self._k1 = 0.5 * p.rho * p.C1 * p.A1
        self._k2 = 0.5 * p.rho * p.C2 * p.A2
        self._muscle = p.actuation == "muscle"
        self._rhs = _make_rhs(self)
        #: Any other combination than drag + rail runs the general path (fmus.plant.reactive); drag + rail keeps the
        #: paper's unrolled integrator above, bit for bit.
        self._general = p.hydrodynamics != "drag" or p.head_motion != "rail"
        if self._general:
            self._free = p.head_motion == "free"
            self._rc = reactive.ReactiveConstants(p)
            if p.hydrodynamics == "drag":  # the general path with the water's reactive terms off
                self._rc = reactive.ReactiveConstants(
                    dataclasses.replace(
                        p,
                        added_mass_head_axial=0.0,
                        added_mass_head_lateral=0.0,
                        added_inertia_head=0.0,
                        added_mass_body=0.0,
                        added_inertia_body=0.0,
                        added_mass_tail=0.0,
                        added_inertia_tail=0.0,
                        beta_te=0.0,
                    )
                )
            self._direction = (math.cos(p.psi_0), math.sin(p.psi_0))
            self._out_rhs = reactive.make_fast_rhs(p, self._free, p.hydrodynamics == "reactive")
            # the compiled twin where a library can be had (the same doubles), else the Python stepper
            stepper = (p, self._free, p.hydrodynamics == "reactive", self._muscle, self._direction)
            self._advance = reactive.make_native_stepper(*stepper) or reactive.make_stepper(*stepper)

    # -- state ----------------------------------------------------------------------------------------
    def initialize(self, t0: float, u: np.ndarray) -> None:
        """Set the state at ``t0`` [s] from the initial-state parameters (the inputs do not enter)."""
        p = self.params
        # paper frame: X0 = -x, dX0/dt = -speed
        self._s = (p.theta10_0, p.theta21_0, -p.x_0, p.omega10_0, p.omega21_0, -p.speed_0)
        self._w = (0.0,) * 9  # W1, W2, W1+, W2+, useful, flow work, head, body, tail losses [J]
        self._torque = (0.0, 0.0)  # at the end of the last step
        self._stepped = False
        self.t = float(t0)
        if self._general:
            dx, dy = self._direction
            # world frame: (x, y, psi, theta10, theta21) and their rates; speed_0 along, vy_0 across the direction
            self._s = (
                p.x_0,
                p.y_0,
                p.psi_0,
                p.theta10_0,
                p.theta21_0,
                p.speed_0 * dx - p.vy_0 * dy,
                p.speed_0 * dy + p.vy_0 * dx,
                p.yaw_rate_0,
                p.omega10_0,
                p.omega21_0,
            )
            self._w = (0.0,) * 11  # as above, then the wake and the head's lateral drag losses [J]
            uu = u.tolist() if isinstance(u, np.ndarray) else [float(v) for v in u]
            self._flow = tuple(uu[2:_N_BASE_INPUTS])  # the water's velocity the water's energy is relative to

    def generalized_state(self) -> tuple[np.ndarray, np.ndarray]:
        """``(q, qdot)`` in the world convention ``q = (x, y, psi, theta10, theta21)`` of :mod:`.reactive`
        [m, m, rad, rad, rad] and their rates, whatever the mode (on the rail y = psi = 0)."""
        if self._general:
            return np.array(self._s[:5]), np.array(self._s[5:])
        th1, th2, x, om1, om2, xd = self._s
        return np.array([-x, 0.0, 0.0, th1, th2]), np.array([-xd, 0.0, 0.0, om1, om2])

    def get_state(self) -> tuple:
        """``(t, state, energy integrals, end-of-step torques, whether a step was taken)``; the state is
        ``(theta10, theta21, X0, omega10, omega21, X0dot)`` (paper frame) on the drag + rail path, else
        ``(x, y, psi, theta10, theta21)`` and their rates (world frame) and then the water's velocity the water's
        energy is relative to."""
        if self._general:
            return (self.t, self._s, self._w, self._torque, self._stepped, self._flow)
        return (self.t, *self._s, self._w, self._torque, self._stepped)

    def set_state(self, state: tuple) -> None:
        self.t = float(state[0])
        if self._general:
            self._s = tuple(float(v) for v in state[1])
            self._w = tuple(float(v) for v in state[2])
            self._torque = (float(state[3][0]), float(state[3][1]))
            self._stepped = bool(state[4])
            self._flow = tuple(float(v) for v in state[5])
            return
        self._s = tuple(float(v) for v in state[1:7])
        self._w = tuple(float(v) for v in state[7])
        self._torque = (float(state[8][0]), float(state[8][1]))
        self._stepped = bool(state[9])

    @property
    def state(self) -> np.ndarray:
        """Current state ``[theta10, theta21, X0, omega10, omega21, X0dot]`` (paper frame) [rad, m, rad/s, m/s]."""
        return np.array(self._s)

    def joint_torques(
        self, u, tau: float = 0.0, theta10: float | None = None, theta21: float | None = None
    ) -> tuple[float, float]:
        """The joint torques (M1, M2) [N.m] for inputs ``u`` at ``tau`` [s] after the hold's start.

        Torque mode: the inputs M1, M2. Muscle mode: ``max(k + k_rate tau, 0) (rest(tau) - theta)`` with the
        rest angle's third-order Taylor hold; the angles default to the current state.
        """
        u = [float(v) for v in u]
        if not self._muscle:
            return u[0], u[1]
        i = 3 if self._general else 0  # where theta10 is in the state
        th1 = self._s[i] if theta10 is None else theta10
        th2 = self._s[i + 1] if theta21 is None else theta21
        c = u[_N_BASE_INPUTS:]
        return _muscle(c[0:6], tau, th1), _muscle(c[6:12], tau, th2)

    # -- equations of motion --------------------------------------------------------------------------
    def mass_matrix(self, theta10: float, theta21: float) -> np.ndarray:
        """Inertia matrix D(q) of Eq. 8 for q = (theta10, theta21, X0) [kg.m2, kg.m, kg]."""
        c21, s1, s20 = math.cos(theta21), math.sin(theta10), math.sin(theta10 + theta21)
        d13 = -self._a * s1 - self._b * s20
        d23 = -self._b * s20
        return np.array(
            [
                [self._d11 + 2 * self._c * c21, self._d12 + self._c * c21, d13],
                [self._d12 + self._c * c21, self._d22, d23],
                [d13, d23, self._mass],
            ]
        )

    def bias_forces(self, theta10: float, theta21: float, omega10: float, omega21: float) -> np.ndarray:
        """Centrifugal and Coriolis vector H(q, qdot) of Eq. 8 [N.m, N.m, N] (it does not depend on X0dot)."""
        s21 = math.sin(theta21)
        om20 = omega10 + omega21
        return np.array(
            [
                -self._c * s21 * (2 * omega10 * omega21 + omega21**2),
                self._c * s21 * omega10**2,
                -self._a * math.cos(theta10) * omega10**2 - self._b * math.cos(theta10 + theta21) * om20**2,
            ]
        )

    def derivatives(self, state, u, tau: float = 0.0) -> np.ndarray:
        """d(state)/dt for a state (paper frame, as :attr:`state`) and inputs ``u`` (ordered as INPUTS).

        ``tau`` [s] is the time since the start of the hold of the muscle command (muscle mode only).
        """
        th1, th2, _, om1, om2, xd = (float(v) for v in state)
        u = [float(v) for v in u]
        M1, M2 = self.joint_torques(u, tau, th1, th2)
        _, _, u0, _, u1, v1, u2, v2 = u[:_N_BASE_INPUTS]
        a1, a2, xdd = self._rhs(th1, th2, om1, om2, xd, M1, M2, u0, u1, v1, u2, v2)[:3]
        return np.array([om1, om2, xd, a1, a2, xdd])

    # -- stepping -------------------------------------------------------------------------------------
    def step_problem(self, h: float) -> str | None:
        """Why a communication step of ``h`` [s] is refused: more than ``MAX_SUBSTEPS`` substeps, or None."""
        n = h / self.params.max_substep
        if not n <= MAX_SUBSTEPS:
            return (
                f"max_substep: a communication step of {h!r} s in substeps of at most {self.params.max_substep!r} s "
                f"takes {n:.3g} substeps; expected at most 10^{round(math.log10(MAX_SUBSTEPS))} "
                f"(max_substep >= {h / MAX_SUBSTEPS:.3g} s)"
            )
        return None

    def step(self, t: float, h: float, u: np.ndarray) -> None:
        """Advance from ``t`` to ``t + h`` [s] with the command ``u`` held: RK4 in ceil(h / max_substep) substeps.

        The energy integrals advance with the same stages. In muscle mode the joint torques are re-evaluated
        at every stage from the stage's joint angles and the held muscle command.

        Hot path: the RK4 substeps stay unrolled in this one function (over 80 lines). Dividing it, its substep
        a function called once per substep, costs +15 % instructions per step (valgrind --tool=callgrind,
        199,400 -> 229,800 per 1 ms step of the default drag plant on its rail, two 0.5 ms substeps) and
        +11 % time (71.5 -> 79.3 us per step, best of 7 rounds of 3000 steps).

        Raises
        ------
        FloatingPointError
            If the state at the end of the step is not finite or exceeds ``max_speed`` / ``max_omega``.
        """
        if h <= 0:
            raise ValueError(f"step size: expected a positive value, got {h}")
        problem = self.step_problem(h)
        if problem:
            raise ValueError(problem)
        if self._general:
            self._step_general(t, h, u)
            return
        n = max(1, math.ceil(h / self.params.max_substep - 1e-9))
        dt = h / n
        half = 0.5 * dt
        sixth = dt / 6.0
        uu = u.tolist() if isinstance(u, np.ndarray) else [float(v) for v in u]
        M1, M2, u0, _, u1, v1, u2, v2 = uu[:_N_BASE_INPUTS]
        muscle = self._muscle
        if muscle:
            # k(tau) = k + kr tau (clamped at 0), rest(tau) = g0 + g1 tau + g2 tau^2 / 2 + g3 tau^3 / 6
            ka, kra, ga0, ga1, ga2, ga3, kb, krb, gb0, gb1, gb2, gb3 = uu[_N_BASE_INPUTS : _N_BASE_INPUTS + 12]
            ga2, ga3, gb2, gb3 = 0.5 * ga2, ga3 / 6.0, 0.5 * gb2, gb3 / 6.0
        acc = self._rhs
        th1, th2, x, om1, om2, xd = self._s
        w1, w2, w1p, w2p, wu, wf, dh, db, dtl = self._w
        for i in range(n):
            if muscle:
                # the command at the stage times tau0, tau0 + dt/2 and tau0 + dt of this substep
                ta, tb, tc = i * dt, i * dt + half, (i + 1) * dt
                ka_a, ka_b, ka_c = ka + kra * ta, ka + kra * tb, ka + kra * tc
                kb_a, kb_b, kb_c = kb + krb * ta, kb + krb * tb, kb + krb * tc
                ka_a, ka_b, ka_c = (
                    (ka_a if ka_a > 0.0 else 0.0),
                    (ka_b if ka_b > 0.0 else 0.0),
                    (ka_c if ka_c > 0.0 else 0.0),
                )
                kb_a, kb_b, kb_c = (
                    (kb_a if kb_a > 0.0 else 0.0),
                    (kb_b if kb_b > 0.0 else 0.0),
                    (kb_c if kb_c > 0.0 else 0.0),
                )
                ra_a, ra_b, ra_c = (
                    ga0 + ta * (ga1 + ta * (ga2 + ta * ga3)),
                    ga0 + tb * (ga1 + tb * (ga2 + tb * ga3)),
                    ga0 + tc * (ga1 + tc * (ga2 + tc * ga3)),
                )
                rb_a, rb_b, rb_c = (
                    gb0 + ta * (gb1 + ta * (gb2 + ta * gb3)),
                    gb0 + tb * (gb1 + tb * (gb2 + tb * gb3)),
                    gb0 + tc * (gb1 + tc * (gb2 + tc * gb3)),
                )
                M1, M2 = ka_a * (ra_a - th1), kb_a * (rb_a - th2)
            a1, a2, a3, pfa, pua, dha, dba, dta = acc(th1, th2, om1, om2, xd, M1, M2, u0, u1, v1, u2, v2)
            P1a, P2a = M1 * om1, M2 * om2
            b1o, b2o, b3o = om1 + half * a1, om2 + half * a2, xd + half * a3
            s1, s2 = th1 + half * om1, th2 + half * om2
            if muscle:
                M1, M2 = ka_b * (ra_b - s1), kb_b * (rb_b - s2)
            b1, b2, b3, pfb, pub, dhb, dbb, dtb = acc(s1, s2, b1o, b2o, b3o, M1, M2, u0, u1, v1, u2, v2)
            P1b, P2b = M1 * b1o, M2 * b2o
            c1o, c2o, c3o = om1 + half * b1, om2 + half * b2, xd + half * b3
            s1, s2 = th1 + half * b1o, th2 + half * b2o
            if muscle:
                M1, M2 = ka_b * (ra_b - s1), kb_b * (rb_b - s2)
            c1, c2, c3, pfc, puc, dhc, dbc, dtc = acc(s1, s2, c1o, c2o, c3o, M1, M2, u0, u1, v1, u2, v2)
            P1c, P2c = M1 * c1o, M2 * c2o
            d1o, d2o, d3o = om1 + dt * c1, om2 + dt * c2, xd + dt * c3
            s1, s2 = th1 + dt * c1o, th2 + dt * c2o
            if muscle:
                M1, M2 = ka_c * (ra_c - s1), kb_c * (rb_c - s2)
            d1, d2, d3, pfd, pud, dhd, dbd, dtd = acc(s1, s2, d1o, d2o, d3o, M1, M2, u0, u1, v1, u2, v2)
            P1d, P2d = M1 * d1o, M2 * d2o
            th1 += sixth * (om1 + 2.0 * (b1o + c1o) + d1o)
            th2 += sixth * (om2 + 2.0 * (b2o + c2o) + d2o)
            x += sixth * (xd + 2.0 * (b3o + c3o) + d3o)
            om1 += sixth * (a1 + 2.0 * (b1 + c1) + d1)
            om2 += sixth * (a2 + 2.0 * (b2 + c2) + d2)
            xd += sixth * (a3 + 2.0 * (b3 + c3) + d3)
            # quadrature states: the same RK4 weights on the stage powers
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
            wu += sixth * (pua + 2.0 * (pub + puc) + pud)
            wf += sixth * (pfa + 2.0 * (pfb + pfc) + pfd)
            dh += sixth * (dha + 2.0 * (dhb + dhc) + dhd)
            db += sixth * (dba + 2.0 * (dbb + dbc) + dbd)
            dtl += sixth * (dta + 2.0 * (dtb + dtc) + dtd)
        p = self.params
        # "not (|v| <= limit)" is also true for NaN
        if not (
            abs(xd) <= p.max_speed
            and abs(om1) <= p.max_omega
            and abs(om2) <= p.max_omega
            and math.isfinite(x)
            and math.isfinite(th1)
            and math.isfinite(th2)
            and math.isfinite(w1 + w2)
        ):
            cmd = (
                f"muscle command k1 = {ka:.6g}, k2 = {kb:.6g} N.m/rad"
                if muscle
                else f"inputs M1 = {M1:.6g}, M2 = {M2:.6g} N.m"
            )
            raise FloatingPointError(
                f"runaway or non-finite plant state at t = {t + h:.6g} s: speed = {-xd:.6g} m/s "
                f"(max_speed {p.max_speed:g}), omega10 = {om1:.6g}, omega21 = {om2:.6g} rad/s "
                f"(max_omega {p.max_omega:g}), theta10 = {th1:.6g}, theta21 = {th2:.6g} rad, x = {-x:.6g} m; {cmd}"
            )
        self._s = (th1, th2, x, om1, om2, xd)
        self._w = (w1, w2, w1p, w2p, wu, wf, dh, db, dtl)
        # the torque acting at the end of the step, from the held command (muscle) or the held input (torque)
        self._torque = (ka_c * (ra_c - th1), kb_c * (rb_c - th2)) if muscle else (M1, M2)
        self._stepped = True
        self.t = t + h

    # -- outputs --------------------------------------------------------------------------------------
    def outputs(self, u: np.ndarray) -> np.ndarray:
        """Outputs ordered as OUTPUTS for the current state and the inputs ``u`` (forces feed through).

        The joint torques (and powers) are those at the end of the last step, from the command held over it;
        before the first step, those of the command ``u`` at its start.
        """
        if self._general:
            return self._outputs_general(u)
        uu = u.tolist() if isinstance(u, np.ndarray) else [float(v) for v in u]
        _, _, u0, _, u1, v1, u2, v2 = uu[:_N_BASE_INPUTS]
        M1, M2 = self._torque if self._stepped else self.joint_torques(uu)
        th1, th2, x, om1, om2, xd = self._s
        p = self.params
        s1, c1 = math.sin(th1), math.cos(th1)
        th20 = th1 + th2
        s20, c20 = math.sin(th20), math.cos(th20)
        c21 = math.cos(th2)
        # the same relative velocities and drag as the right-hand side (_make_rhs)
        _, _, _, flow_power, _, loss0, loss1, loss2 = self._rhs(th1, th2, om1, om2, xd, M1, M2, u0, u1, v1, u2, v2)
        wn1 = (xd + u1) * s1 - v1 * c1 - p.Ld1 * om1
        wn2 = (xd + u2) * s20 - v2 * c20 - p.L1 * c21 * om1 - p.Ld2 * (om1 + om2)
        w0 = xd + u0
        fn1 = -self._k1 * abs(wn1) * wn1
        fn2 = -self._k2 * abs(wn2) * wn2
        f0 = -self._k0 * abs(w0) * w0
        c = self._c
        d13 = -self._a * s1 - self._b * s20
        d23 = -self._b * s20
        ke = (
            0.5
            * (
                (self._d11 + 2 * c * c21) * om1 * om1
                + 2 * (self._d12 + c * c21) * om1 * om2
                + self._d22 * om2 * om2
                + self._mass * xd * xd
            )
            + (d13 * om1 + d23 * om2) * xd
        )
        w1, w2, w1p, w2p, wu, wf, dh, db, dtl = self._w
        xw = -x  # world frame: positions and the forward direction negated
        return np.array(
            [
                xw,
                -xd,
                th1,
                th2,
                om1,
                om2,
                xw,
                0.0,
                xw - p.Ld1 * c1,
                -p.Ld1 * s1,
                xw - p.L1 * c1 - p.Ld2 * c20,
                -p.L1 * s1 - p.Ld2 * s20,
                -(fn1 * s1 + fn2 * s20),  # thrust: forward component of F1 + F2 (F = fn n)
                -f0,  # head_force
                M1,
                M2,
                M1 * om1,
                M2 * om2,
                ke,
                flow_power - loss0 - loss1 - loss2,  # hydro_power, F.V: the flow's power less the dissipation
                w1,
                w2,
                w1p,
                w2p,
                wu,
                dh,
                db,
                dtl,
                wf,
                0.0,  # y, psi: the rail
                0.0,
                -xd,  # vx
                0.0,
                0.0,
                0.0,  # no added mass, no trailing-edge force, no lateral head drag
                0.0,
                0.0,
            ]
        )

    # -- the general path: reactive hydrodynamics and/or the free head (fmus.plant.reactive) -----------------
    def _step_general(self, t: float, h: float, u) -> None:
        """RK4 of the world-frame state ``(q, qdot)`` and the eleven energy integrals; the same substeps and
        the same muscle holds as the drag + rail path."""
        p = self.params
        n = max(1, math.ceil(h / p.max_substep - 1e-9))
        dt = h / n
        uu = u.tolist() if isinstance(u, np.ndarray) else [float(v) for v in u]
        M1, M2 = uu[0], uu[1]
        flow = tuple(uu[2:_N_BASE_INPUTS])
        acc_flow = tuple(uu[_N_COMMAND_END : _N_COMMAND_END + 6])
        muscle = self._muscle
        cmd1 = uu[_N_BASE_INPUTS : _N_BASE_INPUTS + 6] if muscle else None
        cmd2 = uu[_N_BASE_INPUTS + 6 : _N_BASE_INPUTS + 12] if muscle else None
        g = self._s
        w = self._w
        if flow != self._flow:
            # the water's velocity changed between steps: so did the water's energy relative to the fish, by the
            # flow's work (the energy balance closes over the steps)
            w = (*w[:5], w[5] + (self._water_energy(g, flow) - self._water_energy(g, self._flow)), *w[6:])
            self._flow = flow
        g, w = self._advance(g, w, n, dt, M1, M2, cmd1, cmd2, flow, acc_flow)
        speed = math.hypot(g[5], g[6])
        if not (
            speed <= p.max_speed
            and abs(g[7]) <= p.max_omega
            and abs(g[8]) <= p.max_omega
            and abs(g[9]) <= p.max_omega
            and all(math.isfinite(v) for v in g)
            and math.isfinite(w[0] + w[1])
        ):
            cmd = (
                f"muscle command k1 = {cmd1[0]:.6g}, k2 = {cmd2[0]:.6g} N.m/rad"
                if muscle
                else f"inputs M1 = {M1:.6g}, M2 = {M2:.6g} N.m"
            )
            raise FloatingPointError(
                f"runaway or non-finite plant state at t = {t + h:.6g} s: |velocity| = {speed:.6g} m/s "
                f"(max_speed {p.max_speed:g}), yaw rate = {g[7]:.6g}, omega10 = {g[8]:.6g}, omega21 = {g[9]:.6g} "
                f"rad/s (max_omega {p.max_omega:g}), psi = {g[2]:.6g}, theta10 = {g[3]:.6g}, "
                f"theta21 = {g[4]:.6g} rad, x = {g[0]:.6g}, y = {g[1]:.6g} m; {cmd}"
            )
        self._s = tuple(g)
        self._w = tuple(w)
        if muscle:
            self._torque = (_muscle(cmd1, h, g[3]), _muscle(cmd2, h, g[4]))
        else:
            self._torque = (M1, M2)
        self._stepped = True
        self.t = t + h

    def _water_energy(self, g, flow) -> float:
        cs = reactive._trig(g[2], g[3], g[4])
        z = (g[5], g[6], *reactive.rates(g[7], g[8], g[9]))
        return reactive.kinetic_energies(self._rc, cs, z, flow)[1]

    def _outputs_general(self, u) -> np.ndarray:
        uu = u.tolist() if isinstance(u, np.ndarray) else [float(v) for v in u]
        M1, M2 = self._torque if self._stepped else self.joint_torques(uu)
        flow = tuple(uu[2:_N_BASE_INPUTS])
        acc_flow = tuple(uu[_N_COMMAND_END : _N_COMMAND_END + 6])
        g = self._s
        p = self.params
        _, _, tx, ty, _, _, _, _, _, hfx, hfy, hydro = self._out_rhs(g, M1, M2, flow, acc_flow, True)
        x, y, psi, th1, th2, xd, yd, psid, om1, om2 = g
        cs = reactive._trig(psi, th1, th2)
        (c1, s1), (c2, s2) = cs[1], cs[2]
        z = (xd, yd, *reactive.rates(psid, om1, om2))
        ke, kw = reactive.kinetic_energies(self._rc, cs, z, self._flow)
        w1, w2, w1p, w2p, wu, wf, dh, db, dtl, wake, dlat = self._w
        dx, dy = self._direction
        p1x, p1y = x - p.Ld1 * c1, y - p.Ld1 * s1
        j2x, j2y = x - p.L1 * c1, y - p.L1 * s1
        return np.array(
            [
                x * dx + y * dy,  # x: along the swimming direction (world x with psi_0 = 0)
                xd * dx + yd * dy,  # speed: joint 1's velocity along the swimming direction
                th1,
                th2,
                om1,
                om2,
                x,
                y,
                p1x,
                p1y,
                j2x - p.Ld2 * c2,
                j2y - p.Ld2 * s2,
                tx * dx + ty * dy,  # thrust: plates and trailing edge along the swimming direction
                hfx * dx + hfy * dy,  # head_force: head drag along it
                M1,
                M2,
                M1 * om1,
                M2 * om2,
                ke,
                hydro,
                w1,
                w2,
                w1p,
                w2p,
                wu,
                dh,
                db,
                dtl,
                wf,
                y,
                psi,
                xd,
                yd,
                psid,
                kw,
                wake,
                dlat,
            ]
        )


def _muscle(command, tau: float, theta: float) -> float:
    """Muscle torque [N.m] of one joint: ``max(k + k_rate tau, 0) (rest(tau) - theta)`` (see the module docstring)."""
    k, kr, g0, g1, g2, g3 = command
    k = k + kr * tau
    return (k if k > 0.0 else 0.0) * (g0 + tau * (g1 + tau * (0.5 * g2 + tau * g3 / 6.0)) - theta)


def _make_rhs(model: FishPlantModel):
    """The accelerations and powers as a closure over the model's constants (closure cells beat attributes).

    ``rhs(th1, th2, om1, om2, xd, M1, M2, u0, u1, v1, u2, v2) -> (theta10ddot, theta21ddot, X0ddot,
    flow_power, useful_power, head_loss, body_loss, tail_loss)`` [rad/s2, rad/s2, m/s2, W, W, W, W, W] for
    the paper-frame state and world-frame inputs (v0 does not enter). ``flow_power`` is the power of the water
    forces on the moving water's velocity, F.u_flow, so that the power on the fish F0.V0 + F1.V1 + F2.V2 is
    flow_power minus the losses; ``useful_power`` is thrust times forward speed (Eq. 11), the losses
    k |w.n|^3 >= 0.
    """
    p = model.params
    a, b, c = model._a, model._b, model._c
    d11, d12, d22, m = model._d11, model._d12, model._d22, model._mass
    k0, k1, k2 = model._k0, model._k1, model._k2
    L1, Ld1, Ld2 = p.L1, p.Ld1, p.Ld2
    two_c = 2.0 * c
    sin, cos = math.sin, math.cos

    def rhs(th1, th2, om1, om2, xd, M1, M2, u0, u1, v1, u2, v2):
        s1 = sin(th1)
        c1 = cos(th1)
        th20 = th1 + th2
        s20 = sin(th20)
        c20 = cos(th20)
        s21 = sin(th2)
        c21 = cos(th2)
        om20 = om1 + om2
        # Relative velocity w = V - u_flow with u_flow(paper) = -(u, v)(world); normal components w.n,
        # n1 = (sin th10, -cos th10), n2 = (sin th20, -cos th20) (Eq. 6-7 with the levers Ld1, Ld2, not L1)
        vn1 = xd * s1 - Ld1 * om1  # V_P1 . n1 (ground frame)
        vn2 = xd * s20 - L1 * c21 * om1 - Ld2 * om20  # V_P2 . n2
        wn1 = vn1 + u1 * s1 - v1 * c1
        wn2 = vn2 + u2 * s20 - v2 * c20
        w0 = xd + u0
        # Drag opposing the relative velocity (Eq. 5-7 corrected): F = fn n with fn = -k |w.n| (w.n)
        fn1 = -k1 * abs(wn1) * wn1
        fn2 = -k2 * abs(wn2) * wn2
        f0 = -k0 * abs(w0) * w0
        # Generalized forces by virtual work (Eq. 4 corrected): dp1/dtheta10 = -Ld1 n1,
        # dp2/dtheta10 = -L1 n1 - Ld2 n2 (n1.n2 = cos th21), dp2/dtheta21 = -Ld2 n2, dp/dX0 = (1, 0);
        # minus H (Eq. 8, Appendix A corrected)
        fx = fn1 * s1 + fn2 * s20  # paper-frame x force of the plates (the thrust is its negative)
        r1 = M1 - Ld1 * fn1 - (L1 * c21 + Ld2) * fn2 + c * s21 * (2.0 * om1 * om2 + om2 * om2)
        r2 = M2 - Ld2 * fn2 - c * s21 * om1 * om1
        r3 = f0 + fx + a * c1 * om1 * om1 + b * c20 * om20 * om20
        # D qddot = r: eliminate X0ddot with row 3 (D33 = m constant), then Cramer on the 2x2 Schur complement
        d13 = -a * s1 - b * s20
        d23 = -b * s20
        g13 = d13 / m
        g23 = d23 / m
        e11 = d11 + two_c * c21 - d13 * g13
        e12 = d12 + c * c21 - d13 * g23
        e22 = d22 - d23 * g23
        f1 = r1 - g13 * r3
        f2 = r2 - g23 * r3
        det = e11 * e22 - e12 * e12
        acc1 = (f1 * e22 - e12 * f2) / det
        acc2 = (e11 * f2 - e12 * f1) / det
        # powers: of the moving water F.u_flow (F.V = F.w + F.u_flow; exactly 0 in still water), thrust x speed
        # = (-fx)(-xd), dissipation -F.w = k |w|^3
        return (
            acc1,
            acc2,
            (r3 - d13 * acc1 - d23 * acc2) / m,
            fn1 * (vn1 - wn1) + fn2 * (vn2 - wn2) - f0 * u0,
            fx * xd,
            -f0 * w0,
            -fn1 * wn1,
            -fn2 * wn2,
        )

    return rhs
