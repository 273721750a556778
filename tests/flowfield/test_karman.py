"""The von Karman street against independent oracles: plain image sums, closed forms, conservation laws."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fmus.flowfield.model import FlowFieldModel, FlowFieldParameters
from fmus.flowfield.street import H_OVER_A_STABLE, image_bound

EPS = np.finfo(float).eps


def street(**kw) -> FlowFieldModel:
    return FlowFieldModel(FlowFieldParameters(kind="karman", **kw))


def centres(m: FlowFieldModel, t: float) -> tuple[complex, complex]:
    """One vortex of the upper row (circulation -stream_sign Gamma) and one of the lower row at time t."""
    p, s = m.params, m.street
    cu, cv = m.field.street_velocity
    zu = complex(p.x_vortex + cu * t, p.y_centre + 0.5 * s.h + cv * t)
    return zu, zu + complex(0.5 * s.a, -s.h)


def plain_sum(
    z: complex,
    zu: complex,
    zl: complex,
    gamma_upper: float,
    a: float,
    m_images: int,
    rc: float = 0.0,
    skip: complex | None = None,
) -> tuple[complex, float]:
    """Oracle: velocity u - i v from images -M..M of each row summed one by one, and a bound on the rest.

    Each vortex is a point vortex (rc = 0) or an exact Lamb-Oseen vortex, w = Gamma/(2 pi i zeta) (1 - exp(-r^2/rc^2)).
    The tail |n| > M: the pair (upper n, lower n) contributes Gamma (zu - zl) / ((z - zu - n a)(z - zl - n a)) / (2 pi),
    at most Gamma |zu - zl| / (2 pi (|n| a - R)^2) with R = max distance to zu, zl: summed over |n| > M,
    <= Gamma |zu - zl| / (pi a^2 (M - R / a)).
    """
    n = np.arange(-m_images, m_images + 1) * a
    w = 0j
    for z0, g in ((zu, gamma_upper), (zl, -gamma_upper)):
        zeta = z - z0 - n
        if skip is not None:
            zeta = zeta[np.abs(z0 + n - skip) > 1e-12]
        factor = 1.0 if rc == 0 else -np.expm1(-(np.abs(zeta) ** 2) / rc**2)
        w += np.sum(g / (2j * np.pi * zeta) * factor)
    r = max(abs(z - zu), abs(z - zl))
    tail = abs(gamma_upper) * abs(zu - zl) / (math.pi * a * a * (m_images - r / a))
    return w, tail


def test_defaults_are_von_karmans_stable_street():
    m = street()
    assert math.sinh(math.pi * m.street.h / m.street.a) == pytest.approx(1.0, abs=1e-15)
    assert H_OVER_A_STABLE == pytest.approx(0.2805, abs=1e-4)
    # the street's scale and the fish: a = fish length 0.6 m, Gamma / a comparable to 0.4-0.5 m/s
    assert m.street.a == 0.6 and 0.3 < m.params.Gamma / m.street.a < 0.6


@pytest.mark.parametrize("rc", [0.05, 0.0])
def test_far_from_cores_equals_plain_point_vortex_sum(rc):
    """Far from the cores the street is the point-vortex street: compare with a sum over 2 x 200001 vortices."""
    m = street(rc=rc, x_vortex=0.13, y_centre=-0.07)
    rng = np.random.default_rng(3)
    t = 2.7
    zu, zl = centres(m, t)
    checked = 0
    for _ in range(150):
        z = complex(rng.uniform(-3, 3), rng.uniform(-0.8, 0.8))
        # distance to the nearest centre of either row (the rows are periodic in x)
        d = min(
            abs(complex((z - c).real - m.street.a * round((z - c).real / m.street.a), (z - c).imag)) for c in (zu, zl)
        )
        if d < 6 * max(rc, 0.01):  # exp(-36) core remnant: below rounding
            continue
        w_ref, tail = plain_sum(z, zu, zl, m.field.gamma_upper, m.street.a, 100_000)
        u, v = m.velocity(z.real, z.imag, t)
        tol = tail + 1e-12
        np.testing.assert_allclose(
            [u, v], [w_ref.real, -w_ref.imag], rtol=0, atol=tol, err_msg=f"z = {z}, oracle tail bound {tail:.2g} m/s"
        )
        checked += 1
    assert checked > 50


def core_part(
    z: complex, zu: complex, zl: complex, gamma_upper: float, a: float, rc: float, m_images: int = 60
) -> complex:
    """Oracle: the Lamb-Oseen street minus the point-vortex street, summed vortex by vortex over -M..M.

    Each vortex differs from a point vortex by -Gamma exp(-r^2/rc^2) / (2 pi i zeta): a Gaussian decay, so
    M = 60 leaves nothing (exp(-(59.5 a / rc)^2)), and the slow 1/n^2 tails of the two sums cancel term by term.
    """
    n = np.arange(-m_images, m_images + 1) * a
    w = 0j
    for z0, g in ((zu, gamma_upper), (zl, -gamma_upper)):
        zeta = z - z0 - n
        w -= np.sum(g * np.exp(-(np.abs(zeta) ** 2) / rc**2) / (2j * np.pi * zeta))
    return w


def test_truncation_bound_holds_against_brute_force_core_sum():
    """Large cores (rc = a/2) with the core correction cut at N images: error <= 2 Gamma B(N) (image_bound).

    The error of the cut is isolated by comparing (street - point-vortex street) of the model with the
    vortex-by-vortex core oracle; the point-vortex street itself is checked against the plain sum above.
    """
    rng = np.random.default_rng(5)
    t = 0.4
    points = [complex(rng.uniform(-1, 1), rng.uniform(-0.4, 0.4)) for _ in range(40)]
    for n_images in (0, 1, 2):
        m = street(rc=0.3)
        m.field.n_images = n_images
        m.field._w = m.field.make_evaluator()
        m0 = street(rc=0.0)
        bound = 2 * m.street.Gamma * image_bound(m.street.a, m.params.rc, n_images)
        zu, zl = centres(m, t)
        worst = 0.0
        for z in points:
            w_ref = core_part(z, zu, zl, m.field.gamma_upper, m.street.a, m.params.rc)
            u, v = np.subtract(m.velocity(z.real, z.imag, t), m0.velocity(z.real, z.imag, t))
            err = max(abs(u - w_ref.real), abs(v + w_ref.imag))
            assert err <= bound + 1e-14, f"N = {n_images}: error {err:.3g} > bound {bound:.3g} at z = {z}"
            worst = max(worst, err)
        # the bound is not vacuous: the cut-off images do show, within a factor of 10 of it
        assert worst > 0.1 * bound, f"N = {n_images}: worst error {worst:.3g} vs bound {bound:.3g}"
    # the default street: the nearest image only, bound below rounding; full brute force agrees to its tail
    m = street()
    assert m.field.n_images == 0 and m.field.truncation_bound < 1e-15
    zu, zl = centres(m, t)
    for z in points[:10]:
        w_ref, tail = plain_sum(z, zu, zl, m.field.gamma_upper, m.street.a, 100_000, rc=m.params.rc)
        np.testing.assert_allclose(m.velocity(z.real, z.imag, t), (w_ref.real, -w_ref.imag), atol=tail + 1e-12)


@pytest.mark.parametrize("rc", [0.05, 0.12])
def test_divergence_free(rc):
    """Central differences with step d: |div_d| <= (d^2/6)(|u_xxx| + |v_yyy|) + rounding; the third derivatives
    estimated with a 4d-step stencil (they vary by O(d / rc) = 0.2 % over the stencil, margin 2)."""
    m = street(rc=rc)
    rng = np.random.default_rng(11)
    d = 1e-4

    def f(x, y):
        return np.array(m.velocity(x, y, 1.3))

    for _ in range(80):
        x, y = rng.uniform(-1, 1), rng.uniform(-0.3, 0.3)
        ux = (f(x + d, y)[0] - f(x - d, y)[0]) / (2 * d)
        vy = (f(x, y + d)[1] - f(x, y - d)[1]) / (2 * d)
        D = 4 * d
        uxxx = (f(x + 2 * D, y)[0] - 2 * f(x + D, y)[0] + 2 * f(x - D, y)[0] - f(x - 2 * D, y)[0]) / (2 * D**3)
        vyyy = (f(x, y + 2 * D)[1] - 2 * f(x, y + D)[1] + 2 * f(x, y - D)[1] - f(x, y - 2 * D)[1]) / (2 * D**3)
        rounding = 8 * EPS * 1.0 / d  # |u| < 1 m/s
        tol = 2 * (d * d / 6) * (abs(uxxx) + abs(vyyy)) + rounding
        assert abs(ux + vy) <= tol, f"div = {ux + vy:.3g} 1/s > {tol:.3g} at ({x:.3f}, {y:.3f}); u_x = {ux:.3g}"


@pytest.mark.parametrize("stream_sign", [-1, 1])
def test_circulation_around_one_core(stream_sign):
    """Trapezoidal line integral (spectrally accurate for a periodic integrand) on a circle of radius R = 3 rc.

    A Lamb-Oseen core holds Gamma (1 - exp(-R^2/rc^2)) inside R; a neighbour at distance d puts at most
    Gamma exp(-(d - R)^2 / rc^2) of its vorticity inside (its Gaussian mass beyond radius d - R).
    """
    m = street(stream_sign=stream_sign, x_vortex=0.21)
    rc, gamma = m.params.rc, m.street.Gamma
    t = 1.7
    zu, zl = centres(m, t)
    R = 3 * rc
    n = 4000
    th = 2 * np.pi * np.arange(n) / n
    for z0, sign in ((zu, -stream_sign), (zl, stream_sign)):
        circ = 0.0
        for c, s in zip(np.cos(th), np.sin(th), strict=True):
            u, v = m.velocity(z0.real + R * c, z0.imag + R * s, t)
            circ += (-u * s + v * c) * R * (2 * np.pi / n)  # (u, v) . tangent ds
        d = abs(zu - zl)
        leak = 4 * gamma * math.exp(-(((d - R) / rc) ** 2))
        expected = sign * gamma * -math.expm1(-((R / rc) ** 2))
        assert circ == pytest.approx(expected, abs=leak + 1e-10), (
            f"circulation {circ} vs {expected} (leak bound {leak:.2g})"
        )
    # point vortices: exactly Gamma around the centre, any radius below the neighbours
    m0 = street(rc=0.0, stream_sign=stream_sign)
    zu, _ = centres(m0, 0.0)
    circ = sum(
        (
            -m0.velocity(zu.real + 0.1 * c, zu.imag + 0.1 * s, 0.0)[0] * s
            + m0.velocity(zu.real + 0.1 * c, zu.imag + 0.1 * s, 0.0)[1] * c
        )
        * 0.1
        * 2
        * np.pi
        / 2000
        for c, s in zip(np.cos(th[::2]), np.sin(th[::2]), strict=True)
    )
    assert circ == pytest.approx(-stream_sign * m0.street.Gamma, abs=1e-10)


@pytest.mark.parametrize("stream_sign", [-1, 1])
def test_flow_between_rows_is_against_the_stream(stream_sign):
    """x-averaged u: between the rows (Gamma/a) erf(h / 2 rc) against the shedding stream (the wake deficit);
    outside the street 0. From d<u>/dy = -<omega> with the rows' Gaussian vorticity."""
    m = street(stream_sign=stream_sign)
    a, h, rc, gamma = m.street.a, m.street.h, m.params.rc, m.street.Gamma
    xs = np.arange(400) * a / 400  # trapezoid over one period: spectrally accurate
    for y, expected in ((0.0, -stream_sign * gamma / a * math.erf(h / (2 * rc))), (0.9, 0.0), (-0.9, 0.0)):
        mean_u = np.mean([m.velocity(x, y, 0.0)[0] for x in xs])
        mean_v = np.mean([m.velocity(x, y, 0.0)[1] for x in xs])
        assert mean_u == pytest.approx(expected, abs=1e-12), f"<u>(y = {y}) = {mean_u}"
        assert mean_v == pytest.approx(0.0, abs=1e-12)


def test_periodic_in_x_and_glide_symmetric():
    """u(x + a) = u(x); the staggered rows of opposite sign: u(x + a/2, 2 y_c - y) = u(x, y), v -> -v."""
    m = street(y_centre=0.05)
    a, yc = m.street.a, m.params.y_centre
    rng = np.random.default_rng(2)
    for _ in range(50):
        x, y, t = rng.uniform(-2, 2), rng.uniform(-0.4, 0.4), rng.uniform(0, 30)
        u, v = m.velocity(x, y, t)
        np.testing.assert_allclose(m.velocity(x + a, y, t), (u, v), atol=1e-13, err_msg=f"period at ({x}, {y}, {t})")
        np.testing.assert_allclose(m.velocity(x + 7 * a, y, t), (u, v), atol=1e-13)
        ug, vg = m.velocity(x + a / 2, 2 * yc - y, t)
        np.testing.assert_allclose((ug, -vg), (u, v), atol=1e-13, err_msg=f"glide symmetry at ({x}, {y}, {t})")


@pytest.mark.parametrize("stream_sign", [-1, 1])
def test_street_drifts_at_its_self_induced_speed(stream_sign):
    """The velocity at a vortex centre (induced by all the others; a core induces nothing at its own centre)
    equals V = (Gamma / 2a) tanh(pi h / a) against the stream, and equals the plain sum over the other vortices;
    the street moves exactly at that velocity plus the current, and the field translates with it."""
    m = street(stream_sign=stream_sign, current_u=0.1, current_v=-0.02)
    s = m.street
    V = s.Gamma / (2 * s.a) * math.tanh(math.pi * s.h / s.a)
    assert s.drift_speed == pytest.approx(V, rel=1e-15)
    cu, cv = m.field.street_velocity
    assert (cu, cv) == pytest.approx((0.1 - stream_sign * V, -0.02), abs=1e-15)
    for t in (0.0, 3.3, 29.0):
        zu, zl = centres(m, t)
        for z0 in (zu, zl):
            u, v = m.velocity(z0.real, z0.imag, t)
            w_ref, tail = plain_sum(z0, zu, zl, m.field.gamma_upper, s.a, 100_000, skip=z0)
            np.testing.assert_allclose((u - 0.1, v + 0.02), (w_ref.real, -w_ref.imag), atol=tail + 1e-12)
            np.testing.assert_allclose((u, v), (cu, cv), atol=1e-12, err_msg=f"centre {z0} at t = {t}")
    rng = np.random.default_rng(4)
    for _ in range(30):
        x, y, t = rng.uniform(-1, 1), rng.uniform(-0.3, 0.3), rng.uniform(0, 30)
        np.testing.assert_allclose(m.velocity(x + cu * t, y + cv * t, t), m.velocity(x, y, 0.0), atol=1e-12)
    # drift off: the street is frozen in the water (moves with the current only)
    m = street(stream_sign=stream_sign, drift=False)
    assert m.field.street_velocity == (0.0, 0.0)
    np.testing.assert_allclose(m.velocity(0.3, 0.1, 12.0), m.velocity(0.3, 0.1, 0.0), atol=1e-15)


def test_street_from_cylinder():
    """Roshko's f_s = 0.198 (U/D)(1 - 19.7/Re); the street moves at k U relative to the cylinder, so in the
    cylinder's frame the field repeats every 1 / f_s (one vortex pair shed per period)."""
    D, U, k, nu = 0.14, 1.0, 0.85, 1.0e-6
    m = street(cylinder_D=D, cylinder_U=U, street_speed_ratio=k, nu=nu, Gamma=99.0, a=99.0)
    s = m.street
    re = U * D / nu
    f_s = 0.198 * U / D * (1 - 19.7 / re)
    assert s.shedding_frequency == pytest.approx(f_s, rel=1e-14)
    assert s.a == pytest.approx(k * U / f_s, rel=1e-14)
    assert 4.0 < s.a / D < 4.6  # spacing ratio of cylinder wakes
    # velocity at a centre (measured from the field) = (1 - k) U relative to the water, against the stream
    zu, _ = centres(m, 0.0)
    assert m.velocity(zu.real, zu.imag, 0.0) == pytest.approx(((1 - k) * U, 0.0), abs=1e-12)
    # cylinder frame: the stream (sign -1) flows toward -x, so the cylinder moves toward +x at U in the water
    T = 1.0 / f_s
    for X, y, t in ((0.3, 0.05, 0.0), (-1.1, -0.12, 2.2)):
        np.testing.assert_allclose(m.velocity(X + U * (t + T), y, t + T), m.velocity(X + U * t, y, t), atol=1e-12)
    # the defaults are this cylinder's street, rounded
    assert (s.Gamma, s.a) == pytest.approx((street().street.Gamma, street().street.a), rel=0.03)


def test_induced_velocity_at_the_fish_is_comparable_to_its_speed():
    """Default street along the fish's path (head point on y = 0, 15 m in 30 s at 0.5 m/s): |u - current|
    between 0.4 and 0.6 m/s; the lateral component swings by +-0.3 m/s."""
    m = street()
    ts = np.linspace(0, 30, 3001)
    uv = np.array([m.velocity(0.5 * t, 0.0, t) for t in ts])
    speed = np.hypot(uv[:, 0], uv[:, 1])
    assert 0.35 < speed.min() and speed.max() < 0.6 and 0.4 < speed.mean() < 0.55, (
        speed.min(),
        speed.mean(),
        speed.max(),
    )
    assert 0.25 < np.abs(uv[:, 1]).max() < 0.35
