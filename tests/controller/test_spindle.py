"""The fuzzy spindle surface and Hasan's spindle (Eq. 15-17) against independent references."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from fmus.controller.model import FishControllerModel, FishControllerParameters
from fmus.controller.spindle import FUZZY_CENTRES, FUZZY_SIGMA, FuzzySpindle, HasanSpindle

GRID = np.linspace(-4.0, 4.0, 161)


def _sugeno(rules, x, y):
    """Plain zero-order Sugeno inference written out: product t-norm, weighted mean of the 25 singletons."""
    x, y = np.clip(x, -3, 3), np.clip(y, -3, 3)
    mx = np.exp(-((x - np.array(FUZZY_CENTRES)) ** 2) / (2 * FUZZY_SIGMA**2))
    my = np.exp(-((y - np.array(FUZZY_CENTRES)) ** 2) / (2 * FUZZY_SIGMA**2))
    w = np.outer(mx, my)
    return float((w * np.array(rules)).sum() / w.sum())


def test_fuzzy_equals_the_written_out_rule_base():
    fz = FuzzySpindle()
    worst = max(abs(fz(x, y) - _sugeno(fz.rules, x, y)) for x in GRID[::4] for y in GRID[::4])
    assert worst < 1e-14


def test_fuzzy_surface_is_bounded_odd_and_monotone():
    fz = FuzzySpindle()
    e = np.array([[fz(x, y) for y in GRID] for x in GRID])
    assert e.min() >= -1.0 and e.max() <= 1.0
    assert e.max() > 0.95 and e.min() < -0.95, "the output range is used"
    odd = np.array([[fz(-x, -y) for y in GRID] for x in GRID])
    np.testing.assert_allclose(odd, -e, atol=1e-15, err_msg="e(-x, -y) = -e(x, y)")
    assert abs(fz(0.0, 0.0)) < 1e-16
    assert np.all(np.diff(e, axis=0) >= -1e-15) and np.all(np.diff(e, axis=1) >= -1e-15), (
        "rises with stretch and velocity"
    )


def test_fuzzy_surface_is_smooth():
    fz = FuzzySpindle()
    d = 1e-5
    xs = np.linspace(-1.5, 1.5, 61)
    for y in (-0.7, 0.0, 0.3):
        slope = np.array([(fz(x + d, y) - fz(x - d, y)) / (2 * d) for x in xs])
        # derivative continuous: neighbouring slopes differ by O(grid spacing), no kinks
        assert np.max(np.abs(np.diff(slope))) < 0.5
        assert np.all(np.isfinite(slope))


def test_fuzzy_velocity_dependence_is_sublinear():
    fz = FuzzySpindle()
    # consequents follow |y|^0.6: the response to doubling the velocity from 0.5 to 1 grows by about 2^0.6
    r = (fz(0, 1.0) - fz(0, 0)) / (fz(0, 0.5) - fz(0, 0))
    assert 1.3 < r < 1.75, r


def test_fuzzy_is_fast():
    fz = FuzzySpindle()
    n = 20000
    t0 = time.perf_counter()
    for _ in range(n):
        fz(0.3, -0.7)
    per_call = (time.perf_counter() - t0) / n
    assert per_call < 20e-6, f"{per_call * 1e6:.1f} us per call"


def _hasan():
    p = FishControllerParameters(spindle="hasan")
    return p, HasanSpindle(
        p.hasan_b, p.hasan_c, p.hasan_g, p.hasan_N, p.hasan_x0, p.hasan_strain, p.tau_ed, p.reflex_delay
    )


def _ramp(h: float, omega: float = 3.0, duration: float = 0.6):
    """Spindle stretched by a ramp theta = omega t, integrated by the model; mu at the step times."""
    p, sp = _hasan()
    sp.max_substep = h  # one trapezoidal step per communication step, to see the order
    st = sp.initial_state(0.0, 0.0)
    n = int(round(duration / h))
    mu = np.empty(n + 1)
    mu[0] = st["mu"]
    for k in range(n):
        sp.advance(st, k * h, h, omega * k * h, omega)
        mu[k + 1] = st["mu"]
    return p, np.arange(n + 1) * h, mu


def _eq15_reference(p, t, omega):
    """Eq. 15 with Hasan's cube, written out independently, for x = x0 + eps omega t."""
    eps = p.hasan_strain

    def rhs(tt, m):
        x = p.hasan_x0 + eps * omega * tt
        q = (p.hasan_c * m[0] - x + p.hasan_g) / (x - m[0] - p.hasan_g)
        return [eps * omega - p.hasan_b * q**3]

    mu0 = (p.hasan_x0 - p.hasan_g) / p.hasan_c
    sol = solve_ivp(rhs, (t[0], t[-1]), [mu0], t_eval=t, method="Radau", rtol=1e-11, atol=1e-13)
    return sol.y[0]


@pytest.mark.parametrize("omega", [3.0, -3.0])
def test_hasan_ramp_stretch_matches_an_independent_solution(omega):
    p, t, mu = _ramp(2e-3, omega)
    ref = _eq15_reference(p, t, omega)
    err1 = np.max(np.abs(mu - ref))
    _, t2, mu2 = _ramp(1e-3, omega)
    err2 = np.max(np.abs(mu2 - _eq15_reference(p, t2, omega)))
    assert err1 < 1e-6 * np.ptp(ref), f"max |mu - mu_ref| = {err1:.3g} at h = 2 ms"
    # second order: halving the step quarters the error (the rule is trapezoidal)
    assert err2 < err1 / 3, (err1, err2)


def test_hasan_ramp_reaches_the_velocity_plateau_of_eq15():
    # on a steady ramp Eq. 15 settles where dmu/dt = xdot / c, i.e. b q^3 = xdot (1 - 1/c) with
    # q = (c mu - x + g) / (x - mu - g): the sensory stretch carries a cube-root velocity term
    omega = 3.0
    p, t, mu = _ramp(1e-3, omega, duration=3.0)
    x_end = p.hasan_x0 + p.hasan_strain * omega * t[-1]
    q = (p.hasan_c * mu[-1] - x_end + p.hasan_g) / (x_end - mu[-1] - p.hasan_g)
    xdot = p.hasan_strain * omega
    # quasi-steady only: x - mu - g keeps growing along the ramp, so q trails the plateau by a few per cent
    assert q == pytest.approx((xdot * (1 - 1 / p.hasan_c) / p.hasan_b) ** (1 / 3), rel=0.1)
    # at the onset q = 0: the polar region does not yield and the sensory region takes all the stretch;
    # later it takes a falling share, towards 1/c
    assert (mu[1] - mu[0]) / (t[1] - t[0]) == pytest.approx(xdot, rel=1e-3)
    rate_end = (mu[-1] - mu[-101]) / (t[-1] - t[-101])
    assert xdot / p.hasan_c < rate_end < 0.25 * xdot + 0.75 * xdot / p.hasan_c


def _delay_run(h: float, n: int):
    p = FishControllerParameters(spindle="hasan", open_loop_frequency=2.0, spindle_tau=0.0)  # the raw spindle
    m = FishControllerModel(p)
    t = np.arange(n) * h
    u = np.zeros(6)
    m.initialize(0.0, u)
    r, e = np.empty(n), np.empty(n)
    for k in range(n):
        u[3] = 0.6 * math.sin(12.0 * t[k]) + (0.3 if t[k] > 0.05 else 0.0)
        u[5] = 7.2 * math.cos(12.0 * t[k])
        r[k] = m._hasan.encoder(m._sp2, u[3], u[5])
        e[k] = m.outputs(u)[5]
        m.step(t[k], h, u)
    return m._hasan, t, r, e


def test_hasan_reflex_delay_is_exactly_30_ms():
    sp, t, r, e = _delay_run(1e-3, 400)
    # e(t_k) = r(t_k - 0.03) - r_rest with t_k - 0.03 = t_(k-30): the very same numbers
    np.testing.assert_array_equal(e[30:], r[:-30] - sp.r_rest)
    # before t0 + 0.03 the spindle was at rest
    assert np.all(e[:30] == e[0])


def test_hasan_reflex_delay_interpolates_between_steps():
    sp, t, r, e = _delay_run(7e-4, 500)
    k = t >= 0.03 + 7e-4
    np.testing.assert_allclose(e[k], np.interp(t[k] - 0.03, t, r) - sp.r_rest, rtol=0, atol=1e-12)


@pytest.mark.parametrize(
    "placement, normalisation, followed",
    [
        ("reference", "followed", True),  # the joint follows d(s) of Eq. 2: inputs normalised by |d(j w)| a A
        ("reference", "given", False),  # by the Eq. 2 amplitude a A: the inputs span only |d(j w)|
        ("none", "followed", True),  # no filter: the followed reference is Eq. 2 itself
    ],
)
def test_fuzzy_inputs_span_plus_minus_one_on_the_followed_reference(placement, normalisation, followed):
    f, a, tau = 2.5, 0.8, 0.1
    p = FishControllerParameters(
        mode="VMM",
        open_loop_frequency=f,
        open_loop_amplitude=a,
        spindle_tau=0.0,
        tau_ed=tau,
        filter_placement=placement,
        spindle_normalisation=normalisation,
    )
    model = FishControllerModel(p)
    model.initialize(0.0, model.default_inputs())
    w = 2 * math.pi * f
    gain = abs(1.0 / (1.0 + 1j * w * tau)) if placement == "reference" else 1.0  # |d(j w)|
    scale = 1.0 if followed else gain  # the normalised amplitude the spindle sees
    fuzzy = FuzzySpindle()
    for psi in np.linspace(0.0, 2 * math.pi, 17):
        # both joints exactly on the steady response to their reference (any phase offset: e is memoryless)
        th1, th2 = (gain * a * p.A1 * math.sin(psi), gain * a * p.A2 * math.sin(psi + 0.3))
        om1, om2 = (gain * a * p.A1 * w * math.cos(psi), gain * a * p.A2 * w * math.cos(psi + 0.3))
        y = model.outputs(np.array([0.4, 0.4, th1, th2, om1, om2]))
        e1, e2 = y[4], y[5]
        assert e1 == pytest.approx(fuzzy(scale * math.sin(psi), scale * math.cos(psi)), abs=1e-12)
        assert e2 == pytest.approx(fuzzy(scale * math.sin(psi + 0.3), scale * math.cos(psi + 0.3)), abs=1e-12)
