"""Spindle feedback e(theta, omega) of the VMM law (Eq. 15-17, 24): a fuzzy surface and Hasan's spindle.

Both are plain scalar ``math`` code (they run every communication step for two joints).

- :class:`FuzzySpindle`: a zero-order Sugeno fuzzy surface of the normalised joint angle and angular
  velocity, 5 x 5 rules, Gaussian memberships; smooth, odd (e(-x, -y) = -e(x, y)), bounded in [-1, 1].
  The paper's rule base (its ref. 23) is unpublished; this one is documented in docs/controller.md.
- :class:`HasanSpindle`: the physiological spindle of Eq. 15-17 with Hasan's (1983) cubed polar-region
  term, the encoder r = N (mu + tau_ed dmu/dt) and an exact reflex delay on a line of past samples.
"""

from __future__ import annotations

import math
from collections import deque

#: Label centres of both inputs (NB, NS, ZE, PS, PB) on the normalised axes.
FUZZY_CENTRES = (-1.0, -0.5, 0.0, 0.5, 1.0)
#: Width (standard deviation) of the Gaussian memberships [1]; 0.3 overlaps neighbours at 25 % each.
FUZZY_SIGMA = 0.3
#: Weights of the angle (length) and velocity parts of the rule consequents; they sum to 1.
FUZZY_W_ANGLE = 0.4
FUZZY_W_VELOCITY = 0.6
#: Exponent of the velocity dependence of the consequents (spindle firing ~ velocity^0.5-0.6,
#: Prochazka & Gorassini 1998).
FUZZY_VELOCITY_EXPONENT = 0.6
#: Normalised inputs are clipped to this range before fuzzification (the outer labels saturate anyway).
FUZZY_CLIP = 3.0


def fuzzy_rule_table() -> tuple[tuple[float, ...], ...]:
    """Rule consequents R[i][j] for angle label i and velocity label j (singletons in [-1, 1]).

    R[i][j] = w_a c_i + w_v sgn(c_j) |c_j|^0.6 with the label centres c (``FUZZY_CENTRES``): the spindle of
    the muscle that positive angles stretch fires more when it is longer and, more strongly, when it is
    being stretched faster, with the sub-linear velocity dependence of real spindle afferents.
    """
    g = [math.copysign(abs(c) ** FUZZY_VELOCITY_EXPONENT, c) if c else 0.0 for c in FUZZY_CENTRES]
    return tuple(tuple(FUZZY_W_ANGLE * ci + FUZZY_W_VELOCITY * gj for gj in g) for ci in FUZZY_CENTRES)


class FuzzySpindle:
    """Fuzzy spindle-like feedback e(x, y) of normalised angle x and normalised angular velocity y.

    Each input has five Gaussian labels (centres ``FUZZY_CENTRES``, width ``FUZZY_SIGMA``); rule (i, j)
    "if x is label i and y is label j then e = R[i][j]" fires with the product of the two memberships and
    the output is the firing-weighted mean of the consequents (zero-order Sugeno). Consequently

    - e is infinitely differentiable,
    - e(-x, -y) = -e(x, y) (symmetric labels, odd rule table),
    - -1 <= e <= 1 (a convex combination of consequents in [-1, 1]).

    The rule table is additive, R[i][j] = w_a c_i + w_v g_j, so the weighted mean splits exactly into
    w_a (sum_i mu_i c_i / sum_i mu_i) + w_v (sum_j nu_j g_j / sum_j nu_j). With centres spaced by 0.5 the
    Gaussian memberships are exp(k x^2) exp(k c_m^2) q^m with q = exp(-k x) and m = -2..2; the common
    factor cancels in each ratio, so one exponential per input is enough (about a microsecond per call).
    """

    def __init__(self) -> None:
        self.rules = fuzzy_rule_table()
        self._k = k = -0.5 / FUZZY_SIGMA**2
        step = FUZZY_CENTRES[1] - FUZZY_CENTRES[0]
        if any(abs(c - (m - 2) * step) > 1e-15 for m, c in enumerate(FUZZY_CENTRES)) or step != 0.5:
            raise ValueError("FuzzySpindle: the fast evaluation needs centres -1, -0.5, 0, 0.5, 1")
        g = [math.copysign(abs(c) ** FUZZY_VELOCITY_EXPONENT, c) if c else 0.0 for c in FUZZY_CENTRES]
        self._cw = [math.exp(k * c * c) for c in FUZZY_CENTRES]  # exp(k c_m^2)
        self._ca = [w * FUZZY_W_ANGLE * c for w, c in zip(self._cw, FUZZY_CENTRES, strict=False)]
        self._cv = [w * FUZZY_W_VELOCITY * gj for w, gj in zip(self._cw, g, strict=False)]

    def memberships(self, x: float) -> tuple[float, ...]:
        """Gaussian membership degrees of ``x`` in the five labels (unnormalised)."""
        x = min(FUZZY_CLIP, max(-FUZZY_CLIP, x))
        k = self._k
        return tuple(math.exp(k * (x - c) * (x - c)) for c in FUZZY_CENTRES)

    def __call__(self, x: float, y: float) -> float:
        """Spindle feedback e [1] for normalised angle ``x`` and normalised angular velocity ``y``."""
        return self._part(x, self._ca) + self._part(y, self._cv)

    def _part(self, x: float, consequents: list[float]) -> float:
        """sum_m mu_m R_m / sum_m mu_m for one input, the memberships up to a common factor: w_m Q^m, Q = exp(-k x)."""
        w0, w1, w2, w3, w4 = self._cw
        c0, c1, c2, c3, c4 = consequents
        x = FUZZY_CLIP if x > FUZZY_CLIP else (-FUZZY_CLIP if x < -FUZZY_CLIP else x)
        q = math.exp(-self._k * x)
        q2 = q * q
        q3 = q2 * q
        q4 = q2 * q2
        return (c0 + c1 * q + c2 * q2 + c3 * q3 + c4 * q4) / (w0 + w1 * q + w2 * q2 + w3 * q3 + w4 * q4)


class HasanSpindle:
    """Hasan's (1983) spindle, Eq. 15-17 with the cubed term, for one joint.

    Muscle length (normalised by its rest length) x = x0 + strain_per_rad * theta: the spindle sits in the
    muscle that positive joint angles stretch. The sensory-region stretch mu obeys (Eq. 15)::

        dmu/dt = dx/dt - b [(c mu - x + g) / (x - mu - g)]^3

    (a sensory spring in series with a polar region whose spring-dashpot has Hasan's cube-root
    force-velocity law; c = 1 + k_sensory / k_polar, g = polar-region rest length, so x - mu - g > 0).
    The encoder gives r = N (mu + tau_ed dmu/dt) (Eq. 16) and the reflex pathway e(t) = r(t - delay)
    (Eq. 17). The output used by the controller is e minus the resting rate r_rest = N (x0 - g) / c, so that
    the spindle modulates the stiffness around K as the fuzzy surface does.

    Over a communication step the angle is extrapolated linearly with the held angular velocity, and Eq. 15
    is integrated by the trapezoidal rule (A-stable; Newton iterations on the scalar implicit equation) in
    substeps of at most ``max_substep``. The delay line keeps the samples r(t_k) of whole steps; when the
    delay is not a multiple of the step, r is interpolated linearly between the two neighbouring samples.
    Before the start time the spindle is taken at rest at the initial length.
    """

    def __init__(
        self,
        b: float,
        c: float,
        g: float,
        N: float,
        x0: float,
        strain_per_rad: float,
        tau_ed: float,
        delay: float,
        max_substep: float = 5e-4,
    ) -> None:
        self.b, self.c, self.g, self.N = b, c, g, N
        self.x0, self.eps, self.tau_ed, self.delay = x0, strain_per_rad, tau_ed, delay
        self.max_substep = max_substep
        self.r_rest = N * (x0 - g) / c

    # -- Eq. 15 ----------------------------------------------------------------------------------------
    def rate(self, mu: float, x: float, xdot: float) -> float:
        """dmu/dt of Eq. 15 [1/s] for stretch ``mu``, length ``x`` and lengthening rate ``xdot``."""
        d = x - mu - self.g
        if not d > 0.0:
            raise FloatingPointError(
                f"Hasan spindle: polar region at or below its rest length (x - mu - g = {d:.6g}); "
                f"muscle length x = {x:.6g}, mu = {mu:.6g}, g = {self.g:.6g}"
            )
        q = (self.c * mu - x + self.g) / d
        return xdot - self.b * q * q * q

    def _rate_and_slope(self, mu: float, x: float, xdot: float) -> tuple[float, float]:
        d = x - mu - self.g
        if not d > 0.0:
            return math.nan, math.nan
        n = self.c * mu - x + self.g
        q = n / d
        dq = (self.c * d + n) / (d * d)  # d q / d mu
        return xdot - self.b * q * q * q, -3.0 * self.b * q * q * dq

    def initial_state(self, theta: float, t0: float) -> dict:
        """Spindle at rest at the angle ``theta`` [rad] at time ``t0`` [s]: mu at equilibrium, flat history."""
        x = self.x0 + self.eps * theta
        mu = (x - self.g) / self.c  # Eq. 15 with dx/dt = 0 and dmu/dt = 0
        if not x - mu - self.g > 0.0:
            raise ValueError(f"Hasan spindle: initial muscle length {x:.6g} is at or below g = {self.g:.6g}")
        return {"mu": mu, "hist": deque(), "r_before": self.N * mu, "t0": t0}

    def encoder(self, state: dict, theta: float, omega: float) -> float:
        """r(t) = N (mu + tau_ed dmu/dt) (Eq. 16) at the current state for the current angle and velocity."""
        x = self.x0 + self.eps * theta
        mu = state["mu"]
        return self.N * (mu + self.tau_ed * self.rate(mu, x, self.eps * omega))

    def feedback(self, state: dict, t: float, theta: float, omega: float) -> float:
        """e(t) - r_rest = r(t - delay) - r_rest [1] (Eq. 17) at time ``t`` [s]."""
        target = t - self.delay
        hist = state["hist"]
        if target < state["t0"] - 1e-12:
            return state["r_before"] - self.r_rest
        n = len(hist)
        # the samples are (t_j, r_j) for past steps; the current sample r(t) comes from the state now
        for j in range(n):
            tj, rj = hist[j]
            t_next, r_next = hist[j + 1] if j + 1 < n else (t, None)
            if t_next > target:
                span = t_next - tj
                w = (target - tj) / span if span > 0 else 0.0
                if w < 1e-9:
                    return rj - self.r_rest
                if r_next is None:
                    r_next = self.encoder(state, theta, omega)
                if w > 1.0 - 1e-9:
                    return r_next - self.r_rest
                return rj + w * (r_next - rj) - self.r_rest
        # delay shorter than the time since the last sample: interpolate towards the current sample
        r_now = self.encoder(state, theta, omega)
        if n == 0:
            return r_now - self.r_rest
        tj, rj = hist[-1]
        w = (target - tj) / (t - tj) if t > tj else 1.0
        return rj + w * (r_now - rj) - self.r_rest

    def advance(self, state: dict, t: float, h: float, theta: float, omega: float) -> None:
        """Advance ``state`` from ``t`` to ``t + h`` [s] with ``omega`` held (theta extrapolated linearly)."""
        hist = state["hist"]
        hist.append((t, self.encoder(state, theta, omega)))
        # drop samples no longer needed: keep the last one at or before t + h - delay
        target = t + h - self.delay
        while len(hist) >= 2 and hist[1][0] <= target + 1e-12:
            hist.popleft()
        xdot = self.eps * omega
        n = max(1, math.ceil(h / self.max_substep - 1e-9))
        dt = h / n
        mu = state["mu"]
        x = self.x0 + self.eps * theta
        f0 = self.rate(mu, x, xdot)
        for _ in range(n):
            x1 = x + xdot * dt
            # trapezoidal rule: m = mu + dt/2 (f0 + f(m, x1)); Newton from the explicit Euler guess
            m = mu + dt * f0
            for _it in range(50):
                f1, df1 = self._rate_and_slope(m, x1, xdot)
                if not math.isfinite(f1):  # outside the domain: step back towards mu
                    m = 0.5 * (m + mu)
                    continue
                gval = m - mu - 0.5 * dt * (f0 + f1)
                dm = -gval / (1.0 - 0.5 * dt * df1)
                m += dm
                if abs(dm) <= 1e-14 * (1.0 + abs(m)):
                    break
            else:
                raise FloatingPointError(
                    f"Hasan spindle: implicit step did not converge at t = {t:.6g} s (mu = {m:.6g})"
                )
            mu, x = m, x1
            f0 = self.rate(mu, x, xdot)
        state["mu"] = mu
