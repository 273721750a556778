"""The controller of Xu et al. (2021), Sections 3.2-3.3: speed loop, gait table, Eq. 2 references, VMM / PM.

Per communication step, from the set speed v_ref, the measured speed and the joint angles and velocities::

    v_cmd  = clamp(v_ref + Kp (v_ref - v) + Ki int (v_ref - v) dt, v_cmd_min, v_cmd_max)   (Section 3.3)
    f, a   = table(v_cmd)                                                                  (Fig. 4)
    phase  = 2 pi int f dt                                   (continuous when f changes)
    theta10* = a A1 sin(phase),  theta21* = a A2 sin(phase + phi)                          (Eq. 2)
    M_i = M_max_i max(bracket_min, Kv_i (v_ref - v) + H_i e_i(theta, omega) + K_i) (theta_i* - theta_i)  (Eq. 24, 26)

with the low-pass d(s) = 1 / (tau_ed s + 1) (Eq. 25) on the torque (Eq. 26), on the reference (the text)
or nowhere (``filter_placement``), and PM = the same law with H = Kv = 0. ``M_max`` is the muscle strength
of Eq. 19-21, kept explicit so that Table 2's K, H, Kv apply as printed (they are per unit of M_max).

Timing (FMI): the outputs at t_k are computed from the state at t_k and the inputs at t_k. The angle
error, the spindle and the speed error feed through directly; with ``filter_placement = "torque"`` the
torques are the filter state and do not. The torque is held over the next step, so the law is evaluated
t_p = ``predict_fraction`` x h ahead (theta_i + omega_i t_p against the reference at t + t_p, h the last
communication step; t_p = 0 before the first step); with the default fraction 1/2 this cancels the half-step
delay of the zero-order hold, which otherwise makes a stiff joint chatter.
"""
from __future__ import annotations

import copy
import functools
import math
from dataclasses import dataclass, fields
from pathlib import Path

import numpy as np

from ..common.component import MAX_SUBSTEPS, Component, Port, parameter
from .spindle import FuzzySpindle, HasanSpindle
from .table import ROBOT_TABLE, LookupTable, bio_table, read_table_file

MODES = ("PM", "VMM")
PLACEMENTS = ("reference", "torque", "none")
SPINDLES = ("fuzzy", "hasan")

#: Muscle strength (torque scale) of each joint [N.m]; see docs/controller.md, "Torque scale". Joint 1 carries
#: the tail's hydrodynamic reaction at a 0.36 m lever, so it needs the larger scale to follow its reference.
DEFAULT_M_MAX1 = 200.0
DEFAULT_M_MAX2 = 60.0


@dataclass(frozen=True)
class FishControllerParameters:
    """Parameters of the controller (Table 2 gains as printed, per unit of the torque scale), SI units."""

    mode: str = parameter("VMM", "", "Joint law: 'VMM' (Eq. 26) or 'PM' (the same law with H = Kv = 0).")
    K1: float = parameter(5.0, "1/rad", "Joint 1 stiffness (Table 2), per unit of M_max1: K1 M_max1 is in N.m/rad.")
    K2: float = parameter(16.0, "1/rad", "Joint 2 stiffness (Table 2), per unit of M_max2.")
    H1: float = parameter(1.0, "1/rad", "Joint 1 spindle feedback intensity (Table 2), per unit of M_max1 (VMM only).")
    H2: float = parameter(9.0, "1/rad", "Joint 2 spindle feedback intensity (Table 2), per unit of M_max2 (VMM only).")
    Kv1: float = parameter(0.1, "s/(m.rad)", "Joint 1 speed-deviation gain (Table 2), per unit of M_max1 (VMM only).")
    Kv2: float = parameter(0.1, "s/(m.rad)", "Joint 2 speed-deviation gain (Table 2), per unit of M_max2 (VMM only).")
    M_max1: float = parameter(DEFAULT_M_MAX1, "N.m", "Joint 1 muscle strength (Eq. 19-21): torque scale of the bracket of Eq. 24.")
    M_max2: float = parameter(DEFAULT_M_MAX2, "N.m", "Joint 2 muscle strength (Eq. 19-21): torque scale of the bracket of Eq. 24.")
    bracket_min: float = parameter(0.0, "1/rad", "Lower clamp of the stiffness bracket Kv (v* - v) + H e + K (>= 0: no negative stiffness).")
    tau_ed: float = parameter(0.1, "s", "Time constant of the low-pass d(s) = 1 / (tau_ed s + 1) (Eq. 25) and of the spindle encoder (Eq. 16).")
    filter_placement: str = parameter("reference", "", "Where d(s) acts: 'reference' (the text: after the given angle), 'torque' (Eq. 26) or 'none'.")
    predict_fraction: float = parameter(0.5, "1", "The law uses theta + omega t_p and the reference at t + t_p, t_p = this fraction of the communication step (1/2 cancels the hold delay).")
    A1: float = parameter(0.3144, "rad", "Joint 1 reference amplitude at amplitude scale 1 (Section 4).")
    A2: float = parameter(1.0123, "rad", "Joint 2 reference amplitude at amplitude scale 1 (Section 4).")
    phi: float = parameter(-math.pi / 2, "rad", "Phase of theta21* relative to theta10* (Eq. 2); negative: the tail lags (head-first swimming).")
    Kp: float = parameter(0.5, "1", "Speed loop proportional gain on the commanded speed.")
    Ki: float = parameter(1.0, "1/s", "Speed loop integral gain on the commanded speed.")
    speed_filter_tau: float = parameter(0.2, "s", "Time constant of a first-order filter on the measured speed used by the speed loop and Kv (0: none).")
    v_cmd_min: float = parameter(0.0, "m/s", "Lower limit of the commanded speed (table input); the integrator stops at the limits.")
    v_cmd_max: float = parameter(2.0, "m/s", "Upper limit of the commanded speed (table input).")
    v_cmd_rate: float = parameter(0.2, "m/s2", "Slew-rate limit of the commanded speed, so the gait changes over several tail beats (0: none).")
    table: str = parameter("robot", "", "Gait table: 'robot' (data/robot_table.csv, measured on the plant), 'bio' (Bainbridge frequency, Strouhal amplitude) or a table file path.")
    strouhal: float = parameter(0.3, "1", "Strouhal number f A_pp / U of the bio table.")
    body_length: float = parameter(0.6, "m", "Fish length L of Bainbridge's relation (bio table).")
    L1: float = parameter(0.24, "m", "Body link length, for the tail-tip excursion of the bio table's amplitude.")
    L2: float = parameter(0.16, "m", "Tail link length, for the tail-tip excursion of the bio table's amplitude.")
    open_loop_frequency: float = parameter(0.0, "Hz", "If positive: fixed tail-beat frequency, no table and no speed loop (open-loop gait).")
    open_loop_amplitude: float = parameter(1.0, "1", "Amplitude scale of the open-loop gait (used when open_loop_frequency > 0).")
    spindle: str = parameter("fuzzy", "", "Spindle feedback e(theta, omega): 'fuzzy' (own rule base) or 'hasan' (Eq. 15-17).")
    spindle_tau: float = parameter(0.01, "s", "Time constant of a first-order low-pass on the spindle feedback e before it enters the stiffness (0: none); keeps the velocity-dependent stiffness from chattering at a 1 ms step.")
    fuzzy_min_frequency: float = parameter(0.5, "Hz", "Floor of the frequency that normalises the fuzzy spindle's velocity input.")
    fuzzy_min_amplitude: float = parameter(0.05, "1", "Floor of the amplitude scale that normalises the fuzzy spindle's inputs.")
    hasan_b: float = parameter(1.0, "1/s", "Hasan spindle: polar-region velocity constant b of Eq. 15 (lengths per rest length).")
    hasan_c: float = parameter(2.0, "1", "Hasan spindle: c = 1 + k_sensory / k_polar of Eq. 15 (> 1).")
    hasan_g: float = parameter(0.5, "1", "Hasan spindle: polar-region rest length g of Eq. 15 (per rest length; 0 < g < x0).")
    hasan_N: float = parameter(3.0, "1", "Hasan spindle: encoder sensitivity N of Eq. 16 (per rest length).")
    hasan_x0: float = parameter(1.0, "1", "Hasan spindle: muscle length at theta = 0 (normalised: 1).")
    hasan_strain: float = parameter(0.05, "1/rad", "Hasan spindle: muscle strain per radian of joint angle (moment arm / rest length).")
    reflex_delay: float = parameter(0.03, "s", "Hasan spindle: spinal reflex delay of Eq. 17.")

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, float) and not math.isfinite(value):
                raise ValueError(f"{f.name}: expected a finite number, got {value}")
        if self.mode not in MODES:
            raise ValueError(f"mode: expected one of {', '.join(MODES)}, got {self.mode!r}")
        if self.filter_placement not in PLACEMENTS:
            raise ValueError(f"filter_placement: expected one of {', '.join(PLACEMENTS)}, got {self.filter_placement!r}")
        if self.spindle not in SPINDLES:
            raise ValueError(f"spindle: expected one of {', '.join(SPINDLES)}, got {self.spindle!r}")
        for name in ("tau_ed", "M_max1", "M_max2", "body_length", "L1", "L2", "hasan_b", "hasan_N",
                     "hasan_x0", "fuzzy_min_frequency", "fuzzy_min_amplitude"):
            if getattr(self, name) <= 0:
                raise ValueError(f"{name}: expected a positive value, got {getattr(self, name)}")
        for name in ("bracket_min", "predict_fraction", "Kp", "Ki", "speed_filter_tau", "strouhal", "open_loop_frequency",
                     "open_loop_amplitude", "reflex_delay", "v_cmd_rate", "spindle_tau", "K1", "K2", "H1", "H2", "Kv1", "Kv2", "A1", "A2", "hasan_strain"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name}: expected a non-negative value, got {getattr(self, name)}")
        if self.v_cmd_max <= self.v_cmd_min:
            raise ValueError(f"v_cmd_max: expected more than v_cmd_min = {self.v_cmd_min}, got {self.v_cmd_max}")
        if self.v_cmd_min < 0:
            raise ValueError(f"v_cmd_min: expected a non-negative value, got {self.v_cmd_min}")
        if self.hasan_c <= 1:
            raise ValueError(f"hasan_c: expected more than 1 (c = 1 + k_sensory / k_polar), got {self.hasan_c}")
        if not 0 < self.hasan_g < self.hasan_x0:
            raise ValueError(f"hasan_g: expected 0 < g < hasan_x0 = {self.hasan_x0}, got {self.hasan_g}")
        if self.table not in ("bio", "robot") and not Path(self.table).is_file():
            raise ValueError(f"table: expected 'bio', 'robot' or the path of an existing table file, got {self.table!r} (no such file)")


@functools.lru_cache(maxsize=16)
def _bio_table_cached(*args: float) -> LookupTable:
    return bio_table(*args)


def make_table(p: FishControllerParameters) -> LookupTable:
    """The gait table selected by the parameters ``p`` (see :mod:`.table`)."""
    if p.table == "bio":
        return _bio_table_cached(p.body_length, p.strouhal, p.A1, p.A2, p.phi, p.L1, p.L2, max(p.v_cmd_max, 0.1))
    if p.table == "robot":
        return read_table_file(ROBOT_TABLE)
    return read_table_file(p.table)


_TWO_PI = 2.0 * math.pi


class FishControllerModel(Component):
    """Speed loop, gait table and VMM / PM joint torques of the two-joint robotic fish (Xu et al. 2021).

    State: the integrated reference phase, the speed-loop integrator, the speed filter, the d(s) filter
    states (reference or torque), the Hasan spindle states and their delay lines, and the time.
    """

    Parameters = FishControllerParameters
    INPUTS = (
        Port("v_ref", "m/s", "Set swimming speed v* (task planning)."),
        Port("speed", "m/s", "Measured forward speed v."),
        Port("theta10", "rad", "Measured body angle relative to the head axis."),
        Port("theta21", "rad", "Measured tail angle relative to the body."),
        Port("omega10", "rad/s", "Measured d(theta10)/dt."),
        Port("omega21", "rad/s", "Measured d(theta21)/dt."),
    )
    OUTPUTS = (
        Port("M1", "N.m", "Joint 1 torque (head on body).", depends_on=("v_ref", "speed", "theta10", "omega10")),
        Port("M2", "N.m", "Joint 2 torque (body on tail).", depends_on=("v_ref", "speed", "theta21", "omega21")),
        Port("theta10_ref", "rad", "Given angle theta10* of Eq. 2 (before d(s)).", depends_on=("v_ref", "speed")),
        Port("theta21_ref", "rad", "Given angle theta21* of Eq. 2 (before d(s)).", depends_on=("v_ref", "speed")),
        Port("e1", "1", "Joint 1 spindle feedback e1(theta10, omega10).", depends_on=("v_ref", "speed", "theta10", "omega10")),
        Port("e2", "1", "Joint 2 spindle feedback e2(theta21, omega21).", depends_on=("v_ref", "speed", "theta21", "omega21")),
        Port("frequency", "Hz", "Tail-beat frequency f from the table.", depends_on=("v_ref", "speed")),
        Port("amplitude", "1", "Amplitude scale a from the table (theta10* amplitude a A1, theta21* a A2).", depends_on=("v_ref", "speed")),
        Port("v_cmd", "m/s", "Commanded speed: the table's input set by the speed loop.", depends_on=("v_ref", "speed")),
        Port("phase", "rad", "Reference phase 2 pi int f dt (not wrapped; whole tail beats are multiples of 2 pi).", depends_on=()),
    )

    def __init__(self, params: FishControllerParameters | None = None) -> None:
        super().__init__(params)
        self.initialize(0.0, self.default_inputs())

    # -- set-up ---------------------------------------------------------------------------------------
    def _setup(self) -> None:
        p = self.params
        self._table = None if p.open_loop_frequency > 0 else make_table(p)
        self._vmm = p.mode == "VMM"
        self._fuzzy = FuzzySpindle() if p.spindle == "fuzzy" else None
        self._hasan = None
        if p.spindle == "hasan":
            self._hasan = HasanSpindle(p.hasan_b, p.hasan_c, p.hasan_g, p.hasan_N, p.hasan_x0, p.hasan_strain,
                                       p.tau_ed, p.reflex_delay)
        self._h_cache = (None, 0.0, 0.0, 0.0, 0.0)
        self._law_cache = (None, None)  # (inputs, result) of the last evaluation at the current state
        self._torque_filter = p.filter_placement == "torque"
        self._ref_filter = p.filter_placement == "reference"

    def initialize(self, t0: float, u: np.ndarray) -> None:
        """State at ``t0`` [s]: phase 0, integrator 0, filters at rest at the measured angles and speed."""
        self._setup()
        _, speed, th1, th2, _, _ = (float(v) for v in u)
        self.t = float(t0)
        self._phase = 0.0
        self._integral = 0.0
        self._vf = speed
        # the slewed command starts at the gait that matches the speed the fish has now
        self._vc = min(self.params.v_cmd_max, max(self.params.v_cmd_min, speed))
        self._rf1, self._rf2 = th1, th2  # reference filter starts at the current pose
        self._y1 = self._y2 = 0.0        # torque filter starts at zero torque
        self._ef1 = self._ef2 = 0.0      # spindle low-pass starts silent
        self._tp, self._beta_pred = 0.0, 0.0  # prediction time [s] and its d(s) factor; set by step()
        self._law_cache = (None, None)
        if self._hasan is not None:
            self._sp1 = self._hasan.initial_state(th1, self.t)
            self._sp2 = self._hasan.initial_state(th2, self.t)
        else:
            self._sp1 = self._sp2 = None

    def get_state(self) -> tuple:
        return (self.t, self._phase, self._integral, self._vf, self._vc, self._rf1, self._rf2, self._y1, self._y2,
                self._ef1, self._ef2, self._tp, self._beta_pred, copy.deepcopy(self._sp1), copy.deepcopy(self._sp2))

    def set_state(self, state: tuple) -> None:
        self._law_cache = (None, None)
        (self.t, self._phase, self._integral, self._vf, self._vc, self._rf1, self._rf2, self._y1, self._y2,
         self._ef1, self._ef2, self._tp, self._beta_pred, sp1, sp2) = state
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

    def _evaluate(self, u: tuple) -> tuple:
        p = self.params
        v_ref, speed, th1, th2, om1, om2 = u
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
            f, a = self._table(v_cmd)
        ph = self._phase
        r1 = a * p.A1 * math.sin(ph)                       # Eq. 2
        r2 = a * p.A2 * math.sin(ph + p.phi)
        # spindle feedback e_i(theta_i, omega_i) (Eq. 26: the second argument is the angular velocity)
        if self._fuzzy is not None:
            sa = max(a, p.fuzzy_min_amplitude)
            w = _TWO_PI * max(f, p.fuzzy_min_frequency)
            s1, s2 = sa * p.A1, sa * p.A2
            e1 = self._fuzzy(th1 / s1, om1 / (w * s1)) if s1 > 0 else 0.0
            e2 = self._fuzzy(th2 / s2, om2 / (w * s2)) if s2 > 0 else 0.0
        else:
            e1 = self._hasan.feedback(self._sp1, self.t, th1, om1)
            e2 = self._hasan.feedback(self._sp2, self.t, th2, om2)
        e1_raw, e2_raw = e1, e2
        if p.spindle_tau > 0:
            e1, e2 = self._ef1, self._ef2  # the low-passed feedback; step() feeds it the raw values
        # stiffness bracket of Eq. 24; PM is the same with H = Kv = 0
        if self._vmm:
            k1 = p.Kv1 * ev + p.H1 * e1 + p.K1
            k2 = p.Kv2 * ev + p.H2 * e2 + p.K2
        else:
            k1, k2 = p.K1, p.K2
        k1 = k1 if k1 > p.bracket_min else p.bracket_min
        k2 = k2 if k2 > p.bracket_min else p.bracket_min
        # the reference the joints follow, t_p ahead
        tp = self._tp
        if self._ref_filter:
            g1 = self._rf1 + self._beta_pred * (r1 - self._rf1)  # exact d(s) response to the held r
            g2 = self._rf2 + self._beta_pred * (r2 - self._rf2)
        elif tp > 0:
            php = ph + _TWO_PI * f * tp
            g1 = a * p.A1 * math.sin(php)
            g2 = a * p.A2 * math.sin(php + p.phi)
        else:
            g1, g2 = r1, r2
        m1 = p.M_max1 * k1 * (g1 - th1 - om1 * tp)        # Eq. 24 / 26 with the torque scale
        m2 = p.M_max2 * k2 * (g2 - th2 - om2 * tp)
        return ev, v_unsat, v_cmd, f, a, r1, r2, e1, e2, m1, m2, e1_raw, e2_raw

    def outputs(self, u: np.ndarray) -> np.ndarray:
        """Outputs ordered as OUTPUTS at the current time for the inputs ``u`` (ordered as INPUTS)."""
        _, _, v_cmd, f, a, r1, r2, e1, e2, m1, m2, _, _ = self._law(tuple(u.tolist()) if isinstance(u, np.ndarray) else tuple(map(float, u)))
        if self._torque_filter:
            m1, m2 = self._y1, self._y2  # Eq. 26: the torque is the filter's state
        return np.array([m1, m2, r1, r2, e1, e2, f, a, v_cmd, self._phase])

    def _factors(self, h: float) -> tuple[float, float, float, float]:
        """Exact per-step factors for step ``h``: d(s), speed filter, prediction time and its d(s) factor."""
        cache = self._h_cache
        if cache[0] != h:
            p = self.params
            tp = p.predict_fraction * h
            cache = (h, math.exp(-h / p.tau_ed),
                     math.exp(-h / p.speed_filter_tau) if p.speed_filter_tau > 0 else 0.0,
                     tp, -math.expm1(-tp / p.tau_ed))
            self._h_cache = cache
        return cache[1:]

    def step_problem(self, h: float) -> str | None:
        """Why a communication step of ``h`` [s] is refused: more than ``MAX_SUBSTEPS`` Hasan-spindle substeps."""
        if self._hasan is not None and not h / self._hasan.max_substep <= MAX_SUBSTEPS:
            return (f"spindle: the Hasan spindle integrates a communication step of {h!r} s in substeps of at most "
                    f"{self._hasan.max_substep!r} s, {h / self._hasan.max_substep:.3g} of them; expected at most "
                    f"10^{round(math.log10(MAX_SUBSTEPS))} (a step of at most {MAX_SUBSTEPS * self._hasan.max_substep:g} s)")
        return None

    def step(self, t: float, h: float, u: np.ndarray) -> None:
        """Advance from ``t`` to ``t + h`` [s] with ``u`` held; filters discretised exactly (zero-order hold)."""
        if not h > 0:
            raise ValueError(f"step size: expected a positive value, got {h}")
        problem = self.step_problem(h)
        if problem:
            raise ValueError(problem)
        p = self.params
        uu = tuple(u.tolist()) if isinstance(u, np.ndarray) else tuple(map(float, u))
        ev, v_unsat, v_cmd, f, _, r1, r2, _, _, m1, m2, e1_raw, e2_raw = self._law(uu)
        self._law_cache = (None, None)  # the state changes below
        ad, av, self._tp, self._beta_pred = self._factors(h)  # the prediction for the outputs after this step
        self._phase += _TWO_PI * f * h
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
        # d(s) = 1 / (tau s + 1) for a held input: y+ = e^(-h/tau) y + (1 - e^(-h/tau)) x (Eq. 25)
        if self._ref_filter:
            self._rf1 = ad * self._rf1 + (1.0 - ad) * r1
            self._rf2 = ad * self._rf2 + (1.0 - ad) * r2
        elif self._torque_filter:
            self._y1 = ad * self._y1 + (1.0 - ad) * m1
            self._y2 = ad * self._y2 + (1.0 - ad) * m2
        if p.speed_filter_tau > 0:
            self._vf = av * self._vf + (1.0 - av) * uu[1]
        if p.spindle_tau > 0:
            ae = math.exp(-h / p.spindle_tau)
            self._ef1 = ae * self._ef1 + (1.0 - ae) * e1_raw
            self._ef2 = ae * self._ef2 + (1.0 - ae) * e2_raw
        if self._hasan is not None:
            self._hasan.advance(self._sp1, t, h, uu[2], uu[4])
            self._hasan.advance(self._sp2, t, h, uu[3], uu[5])
        self.t = t + h
