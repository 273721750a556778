"""The controller of Xu et al. (2021), Sections 3.2-3.3: speed loop, gait table, Eq. 2 references, VMM / PM.

Per communication step, from the set speed v_ref, the measured speed and the joint angles and velocities::

    v_cmd  = clamp(v_ref + Kp (v_ref - v) + Ki int (v_ref - v) dt, v_cmd_min, v_cmd_max)   (Section 3.3)
    f, a   = table(v_cmd)          (Fig. 4; once per tail beat, or every step: ``gait_update``)
    phase  = 2 pi int f dt                                   (continuous when f changes)
    theta10* = a A1 sin(phase),  theta21* = a A2 sin(phase + phi)                          (Eq. 2)
    k_i    = M_max_i max(bracket_min, Kv_i (v_ref - v) + H_i e_i(theta, omega) + K_i)   (Eq. 24, 26)
    M_i    = k_i (theta_i*' - theta_i)        theta_i*' = d(s) theta_i* (the rest angle)

with the low-pass d(s) = 1 / (tau_ed s + 1) (Eq. 25) on the reference (the text), on the torque (Eq. 26) or
nowhere (``filter_placement``), and PM = the same law with H = Kv = 0. ``M_max`` is the muscle strength of
Eq. 19-21, kept explicit so that Table 2's K, H, Kv apply as printed (they are per unit of M_max).

The muscle command (the stiffness ``k_i`` with its rate, the rest angle with its first three derivatives) is
what a plant in muscle mode evaluates at every integrator stage, ``M_i = k_i (rest_i - theta_i)``; the torques
``M1``, ``M2`` are the same law evaluated at the measured angles, for a plant in torque mode. The rest angle's
derivatives are exact for the gait in force (the d(s) response to the Eq. 2 sinusoid), and the reference
filter advances by that exact response, so the rest angle does not depend on the communication step.

Timing (FMI): the outputs at t_k are computed from the state at t_k and the inputs at t_k. The spindle and
the speed error feed through directly; with ``spindle_tau`` > 0 and ``speed_filter_tau`` > 0 the stiffness
itself is a function of filter states, and only its rate feeds through.
"""

from __future__ import annotations

import copy
import functools
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..common import geometry
from ..common.component import MAX_SUBSTEPS, Component, Port, check_declared_ranges, parameter
from .spindle import FuzzySpindle, HasanSpindle
from .table import BEST_SHAPE_TABLE, ROBOT_REACTIVE_TABLE, ROBOT_TABLE, LookupTable, bio_table, read_table_file

MODES = ("PM", "VMM")
PLACEMENTS = ("reference", "torque", "none")
SPINDLES = ("fuzzy", "hasan")
NORMALISATIONS = ("followed", "given")
GAIT_UPDATES = ("beat", "step")
#: The shipped table files by name of the ``table`` parameter (besides 'bio', computed, and 'file': table_file).
_TABLE_FILES = {"robot": ROBOT_TABLE, "best_shape": BEST_SHAPE_TABLE, "robot_reactive": ROBOT_REACTIVE_TABLE}
#: The switch's items in the order of their FMI integers (1, 2, ...): a table added later goes at the end.
TABLES = ("robot", "best_shape", "bio", "file", "robot_reactive")

#: Muscle strength (torque scale) of each joint [N.m]; see docs/controller.md, "Torque scale". Joint 1 carries
#: the tail's hydrodynamic reaction at a 0.36 m lever, so it needs the larger scale to follow its reference.
DEFAULT_M_MAX1 = 200.0
DEFAULT_M_MAX2 = 60.0


@dataclass(frozen=True)
class FishControllerParameters:
    """Parameters of the controller (Table 2 gains as printed, per unit of the torque scale), SI units."""

    mode: str = parameter("VMM", "", "Joint law: 'VMM' (Eq. 26) or 'PM' (the same law with H = Kv = 0).", choices=MODES)
    K1: float = parameter(
        5.0, "1/rad", "Joint 1 stiffness (Table 2), per unit of M_max1: K1 M_max1 is in N.m/rad.", min=0.0
    )
    K2: float = parameter(16.0, "1/rad", "Joint 2 stiffness (Table 2), per unit of M_max2.", min=0.0)
    H1: float = parameter(
        1.0, "1/rad", "Joint 1 spindle feedback intensity (Table 2), per unit of M_max1 (VMM only).", min=0.0
    )
    H2: float = parameter(
        9.0, "1/rad", "Joint 2 spindle feedback intensity (Table 2), per unit of M_max2 (VMM only).", min=0.0
    )
    Kv1: float = parameter(
        0.1, "s/(m.rad)", "Joint 1 speed-deviation gain (Table 2), per unit of M_max1 (VMM only).", min=0.0
    )
    Kv2: float = parameter(
        0.1, "s/(m.rad)", "Joint 2 speed-deviation gain (Table 2), per unit of M_max2 (VMM only).", min=0.0
    )
    M_max1: float = parameter(
        DEFAULT_M_MAX1,
        "N.m",
        "Joint 1 muscle strength (Eq. 19-21): torque scale of the bracket of Eq. 24.",
        min=0.0,
        min_exclusive=True,
    )
    M_max2: float = parameter(
        DEFAULT_M_MAX2,
        "N.m",
        "Joint 2 muscle strength (Eq. 19-21): torque scale of the bracket of Eq. 24.",
        min=0.0,
        min_exclusive=True,
    )
    bracket_min: float = parameter(
        0.0,
        "1/rad",
        "Lower clamp of the stiffness bracket Kv (v* - v) + H e + K (>= 0: no negative stiffness).",
        min=0.0,
    )
    tau_ed: float = parameter(
        0.1,
        "s",
        "Time constant of the low-pass d(s) = 1 / (tau_ed s + 1) (Eq. 25) and of the spindle encoder (Eq. 16).",
        min=0.0,
        min_exclusive=True,
    )
    filter_placement: str = parameter(
        "reference",
        "",
        "Where d(s) acts: 'reference' (the text: after the given angle), 'torque' (Eq. 26) or 'none'.",
        choices=PLACEMENTS,
    )
    predict_fraction: float = parameter(
        0.5,
        "1",
        "Torque outputs M1, M2 only (a plant in torque mode): the law uses theta + omega t_p and the rest angle at t "
        "+ t_p, t_p = this fraction of the last communication step (1/2 cancels the hold's half-step delay). The "
        "muscle command needs none.",
        min=0.0,
    )
    gait_update: str = parameter(
        "beat",
        "",
        "When the gait (f, a) follows the table: 'beat' (once per tail beat, from the step boundary after the "
        "reference phase crosses a multiple of 2 pi, as a central pattern generator) or 'step' (every communication "
        "step).",
        choices=GAIT_UPDATES,
    )
    A1: float = parameter(0.3144, "rad", "Joint 1 reference amplitude at amplitude scale 1 (Section 4).", min=0.0)
    A2: float = parameter(1.0123, "rad", "Joint 2 reference amplitude at amplitude scale 1 (Section 4).", min=0.0)
    phi: float = parameter(
        -math.pi / 2,
        "rad",
        "Phase of theta21* relative to theta10* (Eq. 2); negative: the tail lags (head-first swimming).",
    )
    Kp: float = parameter(0.5, "1", "Speed loop proportional gain on the commanded speed.", min=0.0)
    Ki: float = parameter(1.0, "1/s", "Speed loop integral gain on the commanded speed.", min=0.0)
    speed_filter_tau: float = parameter(
        0.2,
        "s",
        "Time constant of a first-order filter on the measured speed used by the speed loop and Kv (0: none).",
        min=0.0,
    )
    v_cmd_min: float = parameter(
        0.0, "m/s", "Lower limit of the commanded speed (table input); the integrator stops at the limits.", min=0.0
    )
    v_cmd_max: float = parameter(2.0, "m/s", "Upper limit of the commanded speed (table input).")
    v_cmd_rate: float = parameter(
        0.2,
        "m/s2",
        "Slew-rate limit of the commanded speed, so the gait changes over several tail beats (0: none).",
        min=0.0,
    )
    table: str = parameter(
        "robot",
        "",
        "Gait table: 'robot' (data/robot_table.csv, measured on the plant), 'best_shape' "
        "(data/best_shape_table.csv, measured on the plant for the gait map's most efficient shape; needs A1, A2, "
        "phi set to that shape), 'robot_reactive' (data/robot_reactive_table.csv, measured on the reactive plant "
        "with the head free), 'bio' (Bainbridge frequency, Strouhal amplitude) or 'file' (the file table_file).",
        choices=TABLES,
    )
    table_file: str = parameter(
        "",
        "",
        "Table 'file': the gait table file (as data/robot_table.csv); a relative path is looked up in the working "
        "directory.",
    )
    strouhal: float = parameter(0.3, "1", "Strouhal number f A_pp / U of the bio table.", min=0.0)
    body_length: float = parameter(
        0.6, "m", "Fish length L of Bainbridge's relation (bio table).", min=0.0, min_exclusive=True
    )
    L1: float = parameter(
        geometry.L1,
        "m",
        "Body link length, for the tail-tip excursion of the bio table's amplitude.",
        min=0.0,
        min_exclusive=True,
    )
    L2: float = parameter(
        geometry.L2,
        "m",
        "Tail link length, for the tail-tip excursion of the bio table's amplitude.",
        min=0.0,
        min_exclusive=True,
    )
    open_loop_frequency: float = parameter(
        0.0, "Hz", "If positive: fixed tail-beat frequency, no table and no speed loop (open-loop gait).", min=0.0
    )
    open_loop_amplitude: float = parameter(
        1.0, "1", "Amplitude scale of the open-loop gait (used when open_loop_frequency > 0).", min=0.0
    )
    spindle: str = parameter(
        "fuzzy",
        "",
        "Spindle feedback e(theta, omega): 'fuzzy' (own rule base) or 'hasan' (Eq. 15-17).",
        choices=SPINDLES,
    )
    spindle_tau: float = parameter(
        0.01,
        "s",
        "Time constant of a first-order low-pass on the spindle feedback e before it enters the stiffness (0: none); "
        "keeps the velocity-dependent stiffness from chattering at a 1 ms step.",
        min=0.0,
    )
    fuzzy_min_frequency: float = parameter(
        0.5,
        "Hz",
        "Floor of the frequency that normalises the fuzzy spindle's velocity input.",
        min=0.0,
        min_exclusive=True,
    )
    fuzzy_min_amplitude: float = parameter(
        0.05,
        "1",
        "Floor of the amplitude scale that normalises the fuzzy spindle's inputs.",
        min=0.0,
        min_exclusive=True,
    )
    spindle_normalisation: str = parameter(
        "followed",
        "",
        "Amplitude that normalises the fuzzy spindle's inputs: 'followed' (the d(s)-filtered reference's, "
        "|d(j 2 pi f)| a A_i, which the joint tracks) or 'given' (the Eq. 2 amplitude a A_i before d(s)).",
        choices=NORMALISATIONS,
    )
    hasan_b: float = parameter(
        1.0,
        "1/s",
        "Hasan spindle: polar-region velocity constant b of Eq. 15 (lengths per rest length).",
        min=0.0,
        min_exclusive=True,
    )
    hasan_c: float = parameter(
        2.0, "1", "Hasan spindle: c = 1 + k_sensory / k_polar of Eq. 15 (> 1).", min=1.0, min_exclusive=True
    )
    hasan_g: float = parameter(
        0.5,
        "1",
        "Hasan spindle: polar-region rest length g of Eq. 15 (per rest length; 0 < g < x0).",
        min=0.0,
        min_exclusive=True,
    )
    hasan_N: float = parameter(
        3.0, "1", "Hasan spindle: encoder sensitivity N of Eq. 16 (per rest length).", min=0.0, min_exclusive=True
    )
    hasan_x0: float = parameter(
        1.0, "1", "Hasan spindle: muscle length at theta = 0 (normalised: 1).", min=0.0, min_exclusive=True
    )
    hasan_strain: float = parameter(
        0.05, "1/rad", "Hasan spindle: muscle strain per radian of joint angle (moment arm / rest length).", min=0.0
    )
    reflex_delay: float = parameter(0.03, "s", "Hasan spindle: spinal reflex delay of Eq. 17.", min=0.0)
    # -- course keeping for a free head (not in the paper: its head rides on a rail) -------------------------
    K_heading: float = parameter(
        0.0,
        "1",
        "Course keeping: joint-1 rest-angle bias per radian of heading error psi + theta10 - psi_ref (the body "
        "link's heading), it and y averaged over the last whole tail beat (0: off, the paper's law).",
        min=0.0,
    )
    K_lateral: float = parameter(
        0.0,
        "rad/m",
        "Course keeping: heading set point psi_ref = -K_lateral (y - y_ref), toward the line y_ref.",
        min=0.0,
    )
    y_ref: float = parameter(0.0, "m", "Course keeping: the line y = y_ref the head is steered to.")
    heading_ref_max: float = parameter(0.3, "rad", "Course keeping: bound on the heading set point |psi_ref|.", min=0.0)
    heading_tail_share: float = parameter(
        1.0,
        "1",
        "Course keeping: the joint-2 rest-angle bias as a multiple of joint 1's (the tail as a rudder).",
        min=0.0,
    )
    heading_bias_max: float = parameter(0.3, "rad", "Course keeping: bound on the joint-1 rest-angle bias.", min=0.0)

    def __post_init__(self) -> None:
        check_declared_ranges(self)  # also: every switch (mode, table, spindle...) is one of its names
        if self.table == "file" and not self.table_file:
            raise ValueError("table_file: expected the path of a gait table file for table 'file', got ''")
        if self.v_cmd_max <= self.v_cmd_min:
            raise ValueError(f"v_cmd_max: expected more than v_cmd_min = {self.v_cmd_min}, got {self.v_cmd_max}")
        if not self.hasan_g < self.hasan_x0:
            raise ValueError(f"hasan_g: expected 0 < g < hasan_x0 = {self.hasan_x0}, got {self.hasan_g}")


@functools.lru_cache(maxsize=16)
def _bio_table_cached(*args: float) -> LookupTable:
    return bio_table(*args)


def make_table(p: FishControllerParameters, data_dir: Path | None = None) -> LookupTable:
    """The gait table selected by the parameters ``p`` (see :mod:`.table`); the shipped files from ``data_dir``.

    Raises ValueError if the table was measured for an Eq. 2 shape other than the controller's A1, A2, phi.
    """
    if p.table == "bio":
        return _bio_table_cached(p.body_length, p.strouhal, p.A1, p.A2, p.phi, p.L1, p.L2, max(p.v_cmd_max, 0.1))
    if p.table in _TABLE_FILES:
        name = _TABLE_FILES[p.table].name
        table = read_table_file(_TABLE_FILES[p.table] if data_dir is None else Path(data_dir) / name)
    elif Path(p.table_file).is_file():
        table = read_table_file(p.table_file)
    else:
        raise ValueError(
            f"table_file: expected the path of an existing table file, got {p.table_file!r} (no such file)"
        )
    if table.shape is not None and not all(
        math.isclose(x, y, rel_tol=1e-9, abs_tol=1e-12) for x, y in zip(table.shape, (p.A1, p.A2, p.phi), strict=True)
    ):
        a1, a2, phi = table.shape
        raise ValueError(
            f"table {p.table!r}: measured for A1 = {a1!r}, A2 = {a2!r}, phi = {phi!r} rad; expected the controller's "
            f"A1, A2, phi to match (got {p.A1!r}, {p.A2!r}, {p.phi!r})"
        )
    return table


_TWO_PI = 2.0 * math.pi


class FishControllerModel(Component):
    """Speed loop, gait table and VMM / PM virtual muscles of the two-joint robotic fish (Xu et al. 2021).

    State: the integrated reference phase, the gait (f, a) in force, the speed-loop integrator and slewed
    command, the speed filter, the d(s) filter states (reference or torque), the spindle low-pass, the Hasan
    spindle states and their delay lines, and the time.
    """

    Parameters = FishControllerParameters
    INPUTS = (
        Port("v_ref", "m/s", "Set swimming speed v* (task planning)."),
        Port("speed", "m/s", "Measured forward speed v."),
        Port("theta10", "rad", "Measured body angle relative to the head axis."),
        Port("theta21", "rad", "Measured tail angle relative to the body."),
        Port("omega10", "rad/s", "Measured d(theta10)/dt."),
        Port("omega21", "rad/s", "Measured d(theta21)/dt."),
        Port("psi", "rad", "Measured heading of the head (free head; course keeping only)."),
        Port("y", "m", "Measured lateral position of the head (free head; course keeping only)."),
    )
    _J1 = ("v_ref", "speed", "theta10", "omega10")
    _J2 = ("v_ref", "speed", "theta21", "omega21")
    _GAIT = ("v_ref", "speed")
    # at initialization the reference filter starts at the measured pose (initialize), so the rest angles
    # depend on the joint angle too
    _REST10 = (*_GAIT, "theta10")
    _REST21 = (*_GAIT, "theta21")
    OUTPUTS = (
        Port(
            "M1",
            "N.m",
            "Joint 1 torque k1 (theta10_rest - theta10), predicted t_p ahead, for a plant in torque mode "
            "(filter_placement 'torque': d(s) of it).",
            depends_on=_J1,
        ),
        Port(
            "M2",
            "N.m",
            "Joint 2 torque k2 (theta21_rest - theta21), predicted t_p ahead, for a plant in torque mode "
            "(filter_placement 'torque': d(s) of it).",
            depends_on=_J2,
        ),
        Port("theta10_ref", "rad", "Given angle theta10* of Eq. 2 (before d(s)).", depends_on=_GAIT),
        Port("theta21_ref", "rad", "Given angle theta21* of Eq. 2 (before d(s)).", depends_on=_GAIT),
        Port("e1", "1", "Joint 1 spindle feedback e1(theta10, omega10), as it enters k1.", depends_on=_J1),
        Port("e2", "1", "Joint 2 spindle feedback e2(theta21, omega21), as it enters k2.", depends_on=_J2),
        Port("frequency", "Hz", "Tail-beat frequency f in force (from the table).", depends_on=_GAIT),
        Port(
            "amplitude", "1", "Amplitude scale a in force (theta10* amplitude a A1, theta21* a A2).", depends_on=_GAIT
        ),
        Port("v_cmd", "m/s", "Commanded speed: the table's input set by the speed loop.", depends_on=_GAIT),
        Port(
            "phase",
            "rad",
            "Reference phase 2 pi int f dt (not wrapped; whole tail beats are multiples of 2 pi).",
            depends_on=(),
        ),
        Port(
            "k1",
            "N.m/rad",
            "Joint 1 muscle stiffness M_max1 max(bracket_min, Kv1 (v* - v) + H1 e1 + K1) (Eq. 24).",
            depends_on=_J1,
        ),
        Port(
            "k1_rate",
            "N.m/(rad.s)",
            "Rate of k1 over the next step, the secant of its filter updates (0 while clamped, and for PM).",
            depends_on=_J1,
        ),
        Port(
            "theta10_rest",
            "rad",
            "Joint 1 muscle rest angle: theta10* after d(s) (filter_placement 'reference'), else theta10*.",
            depends_on=_GAIT,
            initial_depends_on=_REST10,
        ),
        Port("theta10_rest_rate", "rad/s", "d(theta10_rest)/dt.", depends_on=_GAIT, initial_depends_on=_REST10),
        Port("theta10_rest_acc", "rad/s2", "d2(theta10_rest)/dt2.", depends_on=_GAIT, initial_depends_on=_REST10),
        Port("theta10_rest_jerk", "rad/s3", "d3(theta10_rest)/dt3.", depends_on=_GAIT, initial_depends_on=_REST10),
        Port(
            "k2",
            "N.m/rad",
            "Joint 2 muscle stiffness M_max2 max(bracket_min, Kv2 (v* - v) + H2 e2 + K2) (Eq. 24).",
            depends_on=_J2,
        ),
        Port(
            "k2_rate",
            "N.m/(rad.s)",
            "Rate of k2 over the next step, the secant of its filter updates (0 while clamped, and for PM).",
            depends_on=_J2,
        ),
        Port(
            "theta21_rest",
            "rad",
            "Joint 2 muscle rest angle: theta21* after d(s) (filter_placement 'reference'), else theta21*.",
            depends_on=_GAIT,
            initial_depends_on=_REST21,
        ),
        Port("theta21_rest_rate", "rad/s", "d(theta21_rest)/dt.", depends_on=_GAIT, initial_depends_on=_REST21),
        Port("theta21_rest_acc", "rad/s2", "d2(theta21_rest)/dt2.", depends_on=_GAIT, initial_depends_on=_REST21),
        Port("theta21_rest_jerk", "rad/s3", "d3(theta21_rest)/dt3.", depends_on=_GAIT, initial_depends_on=_REST21),
    )

    def __init__(self, params: FishControllerParameters | None = None, data_dir: Path | None = None) -> None:
        super().__init__(params, data_dir)

    # -- set-up ---------------------------------------------------------------------------------------
    def _setup(self) -> None:
        p = self.params
        self._table = None if p.open_loop_frequency > 0 else make_table(p, self.data_dir)
        self._vmm = p.mode == "VMM"
        self._fuzzy = FuzzySpindle() if p.spindle == "fuzzy" else None
        self._hasan = None
        if p.spindle == "hasan":
            self._hasan = HasanSpindle(
                p.hasan_b, p.hasan_c, p.hasan_g, p.hasan_N, p.hasan_x0, p.hasan_strain, p.tau_ed, p.reflex_delay
            )
        self._h_cache = (None, 0.0, 0.0, 0.0)  # (h, d(s), speed filter, spindle low-pass factors)
        self._law_cache = (None, None)  # (inputs, result) of the last evaluation at the current state
        self._torque_filter = p.filter_placement == "torque"
        self._ref_filter = p.filter_placement == "reference"
        self._per_beat = p.gait_update == "beat" and self._table is not None
        self._follow_gain = p.spindle_normalisation == "followed" and self._ref_filter
        self._course = p.K_heading > 0  # off: the paper's law exactly

    def initialize(self, t0: float, u: np.ndarray) -> None:
        """State at ``t0`` [s]: phase 0, integrator 0, filters at rest at the measured angles and speed."""
        p = self.params
        _, speed, th1, th2, _, _ = (float(v) for v in u[:6])
        self.t = float(t0)
        self._phase = 0.0
        self._integral = 0.0
        self._vf = speed
        # the slewed command starts at the gait that matches the speed the fish has now
        self._vc = min(p.v_cmd_max, max(p.v_cmd_min, speed))
        self._gait = self._table(self._vc) if self._per_beat else (0.0, 0.0)  # (f, a) latched per beat
        self._rf1, self._rf2 = th1, th2  # reference filter starts at the current pose
        self._y1 = self._y2 = 0.0  # torque filter starts at zero torque
        self._ef1 = self._ef2 = 0.0  # spindle low-pass starts silent
        # course keeping: heading and lateral position averaged over the last whole beat, and their running sums
        psi, y = (float(u[6]), float(u[7])) if len(u) > 7 else (0.0, 0.0)  # (a caller without them: a rail)
        self._psif, self._yf = psi + th1, y
        self._course_sums = (0.0, 0.0, 0.0)
        self._ramp = (0.0, 0.0, 0.0, 1.0)  # bias from, to [rad], time into the ramp, its length [s]
        self._tp = 0.0  # prediction time of the torque outputs [s]; set by step()
        # d/dt of the speed filter and spindle low-pass per unit difference: tangents until the first step
        self._rate_factors = (
            1.0 / p.speed_filter_tau if p.speed_filter_tau > 0 else 0.0,
            1.0 / p.spindle_tau if p.spindle_tau > 0 else 0.0,
        )
        self._law_cache = (None, None)
        if self._hasan is not None:
            self._sp1 = self._hasan.initial_state(th1, self.t)
            self._sp2 = self._hasan.initial_state(th2, self.t)
        else:
            self._sp1 = self._sp2 = None

    def get_state(self) -> tuple:
        return (
            self.t,
            self._phase,
            self._gait,
            self._integral,
            self._vf,
            self._vc,
            self._rf1,
            self._rf2,
            self._y1,
            self._y2,
            self._ef1,
            self._ef2,
            self._psif,
            self._yf,
            self._course_sums,
            self._ramp,
            self._tp,
            self._rate_factors,
            copy.deepcopy(self._sp1),
            copy.deepcopy(self._sp2),
        )

    def set_state(self, state: tuple) -> None:
        self._law_cache = (None, None)
        (
            self.t,
            self._phase,
            self._gait,
            self._integral,
            self._vf,
            self._vc,
            self._rf1,
            self._rf2,
            self._y1,
            self._y2,
            self._ef1,
            self._ef2,
            self._psif,
            self._yf,
            self._course_sums,
            self._ramp,
            self._tp,
            self._rate_factors,
            sp1,
            sp2,
        ) = state
        self._sp1, self._sp2 = copy.deepcopy(sp1), copy.deepcopy(sp2)

    # -- the control law ------------------------------------------------------------------------------
    def _law(self, u: tuple) -> tuple:
        """Everything at the current time for inputs ``u``: see the module docstring for the equations."""
        key, result = self._law_cache
        if key == u:
            return result
        result = self._evaluate(u)
        self._law_cache = (u, result)
        return result

    def _feedback(self, a: float, f: float, th1: float, th2: float, om1: float, om2: float) -> tuple[float, float]:
        """The spindle feedback e_i(theta_i, omega_i) of both joints, unfiltered (Eq. 26: the second argument is
        the angular velocity); the gait's amplitude scale ``a`` and frequency ``f`` [Hz] normalise the fuzzy one."""
        p = self.params
        if self._fuzzy is not None:
            sa = max(a, p.fuzzy_min_amplitude)
            wn = _TWO_PI * max(f, p.fuzzy_min_frequency)
            if self._follow_gain:
                # the joint follows the d(s)-filtered reference, whose amplitude is |d(j w)| a A_i: normalised by
                # it, angle and velocity span about +-1 over a beat (by a A_i only +-0.54 at 2.5 Hz)
                wt = wn * p.tau_ed
                sa /= math.sqrt(1.0 + wt * wt)
            s1, s2 = sa * p.A1, sa * p.A2
            e1 = self._fuzzy(th1 / s1, om1 / (wn * s1)) if s1 > 0 else 0.0
            e2 = self._fuzzy(th2 / s2, om2 / (wn * s2)) if s2 > 0 else 0.0
        else:
            e1 = self._hasan.feedback(self._sp1, self.t, th1, om1)
            e2 = self._hasan.feedback(self._sp2, self.t, th2, om2)
        return e1, e2

    def _course_bias(self) -> tuple[float, float]:
        """Course keeping (a free head): the bias of joint 1's rest angle against the heading error [rad] and its
        rate [rad/s], held over the step."""
        # the bias ramps over a beat from its value to the target of the last beat's mean (a step of the
        # rest angle at these stiffnesses is a stroke of its own)
        b0, b1, tr, tT = self._ramp
        frac = tr / tT if tr < tT else 1.0
        bias = b0 + (b1 - b0) * frac
        rate = (b1 - b0) / tT if tr < tT else 0.0
        return bias, rate

    def _evaluate(self, u: tuple) -> tuple:
        p = self.params
        v_ref, speed, th1, th2, om1, om2 = u[:6]
        v_meas = self._vf if p.speed_filter_tau > 0 else speed
        ev = v_ref - v_meas
        if self._table is None:
            v_unsat = v_cmd = v_ref
            f, a = p.open_loop_frequency, p.open_loop_amplitude
        else:
            v_unsat = v_ref + p.Kp * ev + p.Ki * self._integral
            v_cmd = min(p.v_cmd_max, max(p.v_cmd_min, v_unsat))
            if p.v_cmd_rate > 0:
                v_cmd = self._vc  # the slewed command; step() moves it toward the PI's value
            f, a = self._gait if self._per_beat else self._table(v_cmd)
        ph = self._phase
        w = _TWO_PI * f
        sn1, cs1 = math.sin(ph), math.cos(ph)
        sn2, cs2 = math.sin(ph + p.phi), math.cos(ph + p.phi)
        A1, A2 = a * p.A1, a * p.A2
        r1, r2 = A1 * sn1, A2 * sn2  # Eq. 2
        e1, e2 = self._feedback(a, f, th1, th2, om1, om2)
        e1_raw, e2_raw = e1, e2
        # the rates of the filtered feedback and speed over the next step (secants of the exact filter updates;
        # before the first step, their tangents); zero without a filter (the inputs' own rates are unknown)
        rv, re = self._rate_factors
        de1 = de2 = 0.0
        if p.spindle_tau > 0:
            e1, e2 = (self._ef1, self._ef2)  # the low-passed feedback; step() feeds it the raw values
            de1, de2 = re * (e1_raw - e1), re * (e2_raw - e2)
        dvf = rv * (speed - self._vf)
        # stiffness bracket of Eq. 24 and its rate; PM is the same with H = Kv = 0
        if self._vmm:
            b1 = p.Kv1 * ev + p.H1 * e1 + p.K1
            b2 = p.Kv2 * ev + p.H2 * e2 + p.K2
            db1 = -p.Kv1 * dvf + p.H1 * de1
            db2 = -p.Kv2 * dvf + p.H2 * de2
        else:
            b1, b2, db1, db2 = p.K1, p.K2, 0.0, 0.0
        if b1 <= p.bracket_min:
            b1, db1 = p.bracket_min, 0.0
        if b2 <= p.bracket_min:
            b2, db2 = p.bracket_min, 0.0
        k1, k2 = p.M_max1 * b1, p.M_max2 * b2
        # the rest angle and its derivatives (f and a held): the exact d(s) response, or Eq. 2 itself
        dr1, dr2 = A1 * w * cs1, A2 * w * cs2
        ddr1, ddr2 = -w * w * r1, -w * w * r2
        if self._ref_filter:
            tau = p.tau_ed
            g1, g2 = self._rf1, self._rf2
            g1d, g2d = (r1 - g1) / tau, (r2 - g2) / tau
            g1dd, g2dd = (dr1 - g1d) / tau, (dr2 - g2d) / tau
            g1ddd, g2ddd = (ddr1 - g1dd) / tau, (ddr2 - g2dd) / tau
        else:
            g1, g2, g1d, g2d, g1dd, g2dd = r1, r2, dr1, dr2, ddr1, ddr2
            g1ddd, g2ddd = -w * w * dr1, -w * w * dr2
        if self._course:
            bias, rate = self._course_bias()
            share = p.heading_tail_share
            g1 += bias
            g2 += share * bias
            g1d += rate
            g2d += share * rate
        # the torque law (Eq. 24 / 26 with the torque scale), t_p ahead: it is held over the next step
        tp = self._tp
        if tp > 0:
            m1 = k1 * (g1 + tp * (g1d + tp * (0.5 * g1dd + tp * g1ddd / 6.0)) - th1 - om1 * tp)
            m2 = k2 * (g2 + tp * (g2d + tp * (0.5 * g2dd + tp * g2ddd / 6.0)) - th2 - om2 * tp)
        else:
            m1, m2 = k1 * (g1 - th1), k2 * (g2 - th2)
        return (
            ev,
            v_unsat,
            v_cmd,
            f,
            a,
            r1,
            r2,
            e1,
            e2,
            m1,
            m2,
            e1_raw,
            e2_raw,
            (k1, p.M_max1 * db1, g1, g1d, g1dd, g1ddd, k2, p.M_max2 * db2, g2, g2d, g2dd, g2ddd),
        )

    def outputs(self, u: np.ndarray) -> np.ndarray:
        """Outputs ordered as OUTPUTS at the current time for the inputs ``u`` (ordered as INPUTS)."""
        (_, _, v_cmd, f, a, r1, r2, e1, e2, m1, m2, _, _, muscle) = self._law(
            tuple(u.tolist()) if isinstance(u, np.ndarray) else tuple(map(float, u))
        )
        if self._torque_filter:
            m1, m2 = self._y1, self._y2  # Eq. 26: the torque is the filter's state
        return np.array([m1, m2, r1, r2, e1, e2, f, a, v_cmd, self._phase, *muscle])

    def _factors(self, h: float) -> tuple[float, float, float]:
        """Exact per-step factors for step ``h``: d(s), the speed filter and the spindle low-pass."""
        cache = self._h_cache
        if cache[0] != h:
            p = self.params
            cache = (
                h,
                math.exp(-h / p.tau_ed),
                math.exp(-h / p.speed_filter_tau) if p.speed_filter_tau > 0 else 0.0,
                math.exp(-h / p.spindle_tau) if p.spindle_tau > 0 else 0.0,
            )
            self._h_cache = cache
        return cache[1:]

    def _advance_reference(self, dt: float, f: float, a: float) -> None:
        """Move the d(s) reference filter and the phase over ``dt`` [s] with the gait (f, a) held.

        The filter's input is the sinusoid of Eq. 2, so its response is exact: the steady sinusoidal
        response plus the decaying difference, ``g(t + dt) = g_ss(t + dt) + e^(-dt/tau) (g(t) - g_ss(t))``.
        """
        p = self.params
        ph0, ph1 = self._phase, self._phase + _TWO_PI * f * dt
        if self._ref_filter:
            wt = _TWO_PI * f * p.tau_ed
            gain = a / (1.0 + wt * wt)  # g_ss = a A (sin psi - w tau cos psi) / (1 + (w tau)^2)
            decay = math.exp(-dt / p.tau_ed)
            for attr, amp, off in (("_rf1", p.A1, 0.0), ("_rf2", p.A2, p.phi)):
                ss0 = gain * amp * (math.sin(ph0 + off) - wt * math.cos(ph0 + off))
                ss1 = gain * amp * (math.sin(ph1 + off) - wt * math.cos(ph1 + off))
                setattr(self, attr, ss1 + decay * (getattr(self, attr) - ss0))
        self._phase = ph1

    def step_problem(self, h: float) -> str | None:
        """Why a communication step of ``h`` [s] is refused: more than ``MAX_SUBSTEPS`` Hasan-spindle substeps."""
        if self._hasan is not None and not h / self._hasan.max_substep <= MAX_SUBSTEPS:
            return (
                f"spindle: the Hasan spindle integrates a communication step of {h!r} s in substeps of at most "
                f"{self._hasan.max_substep!r} s, {h / self._hasan.max_substep:.3g} of them; expected at most "
                f"10^{round(math.log10(MAX_SUBSTEPS))} (a step of at most {MAX_SUBSTEPS * self._hasan.max_substep:g} s)"
            )
        return None

    def step(self, t: float, h: float, u: np.ndarray) -> None:
        """Advance from ``t`` to ``t + h`` [s] with ``u`` held; filters discretised exactly (zero-order hold).

        The reference filter sees the Eq. 2 sinusoid itself, not a held sample of it. With ``gait_update =
        'beat'`` the gait switches to the table's (f, a) for the command at the end of the step in which the
        phase crossed a whole tail beat, so that the gait is constant over every step.
        """
        if not h > 0:
            raise ValueError(f"step size: expected a positive value, got {h}")
        problem = self.step_problem(h)
        if problem:
            raise ValueError(problem)
        p = self.params
        uu = tuple(u.tolist()) if isinstance(u, np.ndarray) else tuple(map(float, u))
        ev, v_unsat, v_cmd, f, a, r1, r2, _, _, m1, m2, e1_raw, e2_raw, _ = self._law(uu)
        self._law_cache = (None, None)  # the state changes below
        ad, av, ae = self._factors(h)
        self._tp = p.predict_fraction * h  # the prediction of the torque outputs after this step
        # the reference and the phase, with the gait held over the step
        beat = math.floor(self._phase / _TWO_PI)
        self._advance_reference(h, f, a)
        # integrator with conditional integration (anti-windup): frozen while saturated or slewing outward
        if self._table is not None:
            v_target = min(p.v_cmd_max, max(p.v_cmd_min, v_unsat))
            held_up = v_unsat >= p.v_cmd_max or (p.v_cmd_rate > 0 and v_target > v_cmd)
            held_down = v_unsat <= p.v_cmd_min or (p.v_cmd_rate > 0 and v_target < v_cmd)
            if not ((held_up and ev > 0) or (held_down and ev < 0)):
                self._integral += ev * h
            if p.v_cmd_rate > 0:
                dv = p.v_cmd_rate * h
                self._vc = v_cmd + min(dv, max(-dv, v_target - v_cmd))
        # per beat: a tail beat ended within this step, so the next step starts with the table's gait for the
        # command now (the plant holds one gait per step, so the switch falls on the step boundary)
        if self._per_beat and math.floor(self._phase / _TWO_PI) > beat:
            self._gait = self._table(self._vc if p.v_cmd_rate > 0 else v_cmd)
        # the stiffness's rate for the plant's hold: the secant of the filters over a step like this one
        self._rate_factors = (
            (1.0 - av) / h if p.speed_filter_tau > 0 else 0.0,
            (1.0 - ae) / h if p.spindle_tau > 0 else 0.0,
        )
        # d(s) = 1 / (tau s + 1) on the torque for a held input: y+ = e^(-h/tau) y + (1 - e^(-h/tau)) x (Eq. 26)
        if self._torque_filter:
            self._y1 = ad * self._y1 + (1.0 - ad) * m1
            self._y2 = ad * self._y2 + (1.0 - ad) * m2
        if p.speed_filter_tau > 0:
            self._vf = av * self._vf + (1.0 - av) * uu[1]
        if p.spindle_tau > 0:
            self._ef1 = ae * self._ef1 + (1.0 - ae) * e1_raw
            self._ef2 = ae * self._ef2 + (1.0 - ae) * e2_raw
        if self._course:
            # the beat's mean heading of the body link, psi + theta10, and lateral position: the recoil yaw within
            # a beat averages out (fed back, it would add a beat-frequency component to joint 1's rest angle), and a
            # change of the bias swings the light head, not the body and tail with their added mass (fed back, that
            # recoil closes a loop of gain above 1); the bias's target changes once per beat, the bias ramps to it
            # over the next beat
            sp, sy, st = self._course_sums
            sp, sy, st = sp + (uu[6] + uu[2]) * h, sy + uu[7] * h, st + h
            b0, b1, tr, tT = self._ramp
            tr += h
            if math.floor(self._phase / _TWO_PI) > beat:
                self._psif, self._yf = sp / st, sy / st
                lim = p.heading_ref_max
                psi_ref = min(lim, max(-lim, -p.K_lateral * (self._yf - p.y_ref)))
                lim = p.heading_bias_max
                target = min(lim, max(-lim, p.K_heading * (self._psif - psi_ref)))
                b0, b1, tr, tT = b0 + (b1 - b0) * min(tr / tT, 1.0), target, 0.0, st
                sp = sy = st = 0.0
            self._ramp = (b0, b1, tr, tT)
            self._course_sums = (sp, sy, st)
        if self._hasan is not None:
            self._hasan.advance(self._sp1, t, h, uu[2], uu[4])
            self._hasan.advance(self._sp2, t, h, uu[3], uu[5])
        self.t = t + h
