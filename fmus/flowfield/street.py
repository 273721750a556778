"""Flow-field kind ``karman``: a von Karman street of Lamb-Oseen vortices, given directly or shed by a cylinder.

Sign conventions (complex velocity w = u - i v, circulation positive counter-clockwise):

- one point vortex of circulation Gamma at z0: w = Gamma / (2 pi i (z - z0));
- a row of them, spacing a: w = (Gamma / (2 i a)) cot(pi (z - z0) / a);
- a Lamb-Oseen vortex multiplies the point-vortex velocity by 1 - exp(-r^2 / rc^2).

Full derivations, the choice of defaults and the error bounds are in docs/flowfield.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from .model import FlowFieldParameters

#: von Karman's stable street: sinh(pi h / a) = 1, h / a = asinh(1) / pi = 0.28055.
H_OVER_A_STABLE = math.asinh(1.0) / math.pi

#: Relative bound on the truncated Lamb-Oseen image correction, in units of the street scale Gamma / a.
IMAGE_TOLERANCE = 1e-13

STREAM_SIGNS = (-1, 1)


def check_parameters(p: FlowFieldParameters) -> None:
    """The street's checks that are no plain interval (those are declared on the parameters).

    Raises
    ------
    ValueError
        For a ``stream_sign`` other than +1 or -1, or a cylinder whose Reynolds number gives no shedding.
    """
    if p.stream_sign not in STREAM_SIGNS:
        raise ValueError(f"stream_sign: expected +1 or -1, got {p.stream_sign}")
    if p.cylinder_D > 0:
        reynolds = p.cylinder_U * p.cylinder_D / p.nu
        if reynolds <= 19.7:
            raise ValueError(
                f"cylinder_D: Reynolds number U D / nu = {reynolds:.4g} gives no shedding "
                "(Roshko's relation needs Re > 19.7; it is fitted for 250 < Re < 2e5)"
            )


@dataclass(frozen=True)
class Street:
    """The von Karman street actually used (given directly or derived from a cylinder).

    Attributes
    ----------
    Gamma : float
        Circulation magnitude [m2/s].
    a : float
        Vortex spacing [m].
    h : float
        Row spacing [m].
    drift_speed : float
        Self-induced speed relative to the water, (Gamma / 2a) tanh(pi h / a) [m/s].
    shedding_frequency : float
        Cylinder shedding frequency [Hz] (nan if not derived from a cylinder).
    """

    Gamma: float
    a: float
    h: float
    drift_speed: float
    shedding_frequency: float = math.nan


def karman_street(p: FlowFieldParameters) -> Street:
    """Street constants from the parameters.

    With ``cylinder_D > 0``: Roshko's (1954) fit f_s = 0.198 (U / D)(1 - 19.7 / Re); the street travels at
    k U relative to the cylinder (k = ``street_speed_ratio``), so a = k U / f_s; its speed relative to the
    water is then (1 - k) U, and equating that to the self-induced speed (Gamma / 2a) tanh(pi h / a) closes
    Gamma = 2 a (1 - k) U / tanh(pi h / a).
    """
    if p.cylinder_D > 0:
        U, D = p.cylinder_U, p.cylinder_D
        reynolds = U * D / p.nu
        f_s = 0.198 * (U / D) * (1.0 - 19.7 / reynolds)
        a = p.street_speed_ratio * U / f_s
        h = p.h_over_a * a
        gamma = 2.0 * a * (1.0 - p.street_speed_ratio) * U / math.tanh(math.pi * h / a)
        return Street(gamma, a, h, (1.0 - p.street_speed_ratio) * U, f_s)
    h = p.h_over_a * p.a
    return Street(p.Gamma, p.a, h, p.Gamma / (2.0 * p.a) * math.tanh(math.pi * h / p.a))


#: Most images a row corrects (each costs every evaluation a term; the defaults need none): more means vortex
#: cores that overlap hundreds of vortex spacings, which is no street.
MAX_IMAGES = 1000


def image_bound(a: float, rc: float, n_images: int) -> float:
    """Bound B(N) [1/m] on the core corrections a row leaves out when it corrects images -N..N only.

    The correction of image n of a unit-circulation row, with zeta reduced so that |Re(zeta)| <= a/2, is
    exp(-|zeta - n a|^2 / rc^2) / (2 pi |zeta - n a|), and |zeta - n a| >= (|n| - 1/2) a. The images |n| > N
    therefore sum, over both sides, to at most

        B(N) = exp(-((N + 1/2) a / rc)^2) / (pi (N + 1/2) a) / (1 - exp(-2 (N + 1) a^2 / rc^2)),

    a geometric series (successive terms shrink at least by exp(-2 (N + 1) a^2 / rc^2)). Times Gamma, B(N)
    bounds one row's velocity error [m/s]; the street's error is at most 2 Gamma B(N).
    """
    s = (n_images + 0.5) * a / rc
    return math.exp(-s * s) / (math.pi * (n_images + 0.5) * a) / -math.expm1(-2.0 * (n_images + 1) * (a / rc) ** 2)


def image_count(a: float, rc: float, tol: float = IMAGE_TOLERANCE) -> tuple[int, float]:
    """Smallest N with B(N) <= tol / a (see :func:`image_bound`), and B(N).

    Parameters
    ----------
    a, rc : float
        Vortex spacing and core radius [m].
    tol : float
        Tolerance in units of the street's velocity scale Gamma / a.

    Returns
    -------
    N : int
        Images on each side of the nearest one that get the core correction (-1 for point vortices, rc = 0).
    bound : float
        B(N) [1/m].
    """
    if rc == 0.0:
        return -1, 0.0
    n = 0
    too_many = (
        f"a: a vortex spacing of {a!r} m with a core radius of {rc!r} m needs more than {MAX_IMAGES} image "
        f"corrections per row; expected rc / a below about {MAX_IMAGES // 5}"
    )
    if not a / rc >= 1e-6:  # far beyond the limit (and B(N) would divide by zero)
        raise ValueError(too_many)
    while image_bound(a, rc, n) > tol / a:
        n += 1
        if n > MAX_IMAGES:  # N grows as about 5 rc / a: a typo such as a = 1e-9 m would never finish
            raise ValueError(too_many)
    return n, image_bound(a, rc, n)


class KarmanStreetField:
    """The street's velocity (u, v) [m/s] at the three query points, on the uniform current.

    Parameters
    ----------
    p : FlowFieldParameters
        The flow field's parameters (kind ``karman``).
    data_dir : Path, optional
        Unused (the street reads no file); the same signature as the other kinds.

    Raises
    ------
    ValueError
        If the core correction would need more than :data:`MAX_IMAGES` images per row (``a``).
    """

    def __init__(self, p: FlowFieldParameters, data_dir: Path | None = None) -> None:
        self.params = p
        s = self.street = karman_street(p)
        self.n_images, self.image_bound = image_count(s.a, p.rc)
        #: Bound on the truncation error of the velocity [m/s] (both rows).
        self.truncation_bound = 2.0 * s.Gamma * self.image_bound
        #: Circulation of the row at y_centre + h/2 [m2/s]: clockwise (negative) for a stream toward +x (docs,
        #: section 2).
        self.gamma_upper = -p.stream_sign * s.Gamma
        drift_u = -p.stream_sign * s.drift_speed if p.drift else 0.0
        #: Velocity of the street's vortices in the world frame [m/s].
        self.street_velocity = (p.current_u + drift_u, p.current_v)
        self._inv_rc2 = 1.0 / p.rc**2 if p.rc > 0 else 0.0
        self._k = math.pi / s.a
        self._w = self.make_evaluator()

    def make_evaluator(self) -> Any:
        """A closure (x, y, t) -> (u, v) [m/s] of the street and its current, constants bound locally (speed)."""
        p, s = self.params, self.street
        a, h, k, inv_rc2, n_images = s.a, s.h, self._k, self._inv_rc2, self.n_images
        half_a = 0.5 * a
        c_cot = self.gamma_upper / (2j * a)  # row of point vortices: (Gamma / (2 i a)) cot(pi zeta / a)
        c_pt = self.gamma_upper / (2j * math.pi)  # one vortex: (Gamma / (2 pi i)) / zeta
        x0, y0 = p.x_vortex, p.y_centre + 0.5 * h
        cu, cv = self.street_velocity
        cur_u, cur_v = p.current_u, p.current_v
        floor, expm1, exp = math.floor, math.expm1, math.exp
        sin, cos, sinh, cosh = math.sin, math.cos, math.sinh, math.cosh
        images = [n * a for n in range(1, n_images + 1)]

        g_cot = self.gamma_upper / (4.0 * a)
        g_pt = self.gamma_upper / (2.0 * math.pi)

        def row(dx: float, dy: float) -> tuple[float, float]:
            # (u, v) of one row (circulation Gamma_upper each) at offset (dx, dy) from one of its vortices
            dx -= a * floor(dx / a + 0.5)  # nearest image: |dx| <= a/2
            al, be = k * dx, k * dy
            r2 = dx * dx + dy * dy
            if al * al + be * be < 1e-6:  # (near) a centre: complex Laurent series of the regular part
                X = complex(al, be)
                w = c_cot * (-X * (1.0 / 3.0 + X * X / 45.0))  # cot(X) - 1/X, truncation < 1e-18
                if inv_rc2 == 0.0:  # point vortex: the singular part itself
                    if r2 == 0.0:
                        raise FloatingPointError("query point at a point-vortex centre (rc = 0)")
                    w += c_pt / complex(dx, dy)
                else:
                    q = r2 * inv_rc2
                    g = -expm1(-q) / r2 if q > 1e-8 else inv_rc2 * (1.0 - 0.5 * q)
                    w += c_pt * complex(dx, -dy) * g  # (1 - exp(-r^2/rc^2)) / zeta = conj(zeta) g
                uu, vv = w.real, -w.imag
            else:
                # (Gamma / (2 i a)) cot(al + i be) in real form, with cosh 2be - cos 2al = 2 (sinh^2 be + sin^2 al)
                sa, ca = sin(al), cos(al)
                if -20.0 < be < 20.0:
                    sb, cb = sinh(be), cosh(be)
                    den = g_cot / (sb * sb + sa * sa)
                    uu, vv = -2.0 * sb * cb * den, 2.0 * sa * ca * den
                else:  # far from the row: coth(be) = sign(be) to 1e-17
                    uu, vv = (-2.0 * g_cot if be > 0 else 2.0 * g_cot), 0.0
                if inv_rc2 != 0.0:  # Lamb-Oseen core: remove exp(-r^2/rc^2) of the nearest point vortex
                    e = exp(-r2 * inv_rc2) * g_pt / r2
                    uu += dy * e
                    vv -= dx * e
            for na in images:  # core correction of images +-1..N (see image_count for the bound)
                for d in (dx - na, dx + na):
                    rn2 = d * d + dy * dy
                    e = exp(-rn2 * inv_rc2) * g_pt / rn2
                    uu += dy * e
                    vv -= d * e
            return uu, vv

        def evaluate(x: float, y: float, t: float) -> tuple[float, float]:
            dx = x - x0 - cu * t  # from one vortex of the row at y_centre + h/2
            dy = y - y0 - cv * t
            # the lower row: staggered by a/2, h below, opposite circulation
            u1, v1 = row(dx, dy)
            u2, v2 = row(dx - half_a, dy + h)
            return u1 - u2 + cur_u, v1 - v2 + cur_v

        return evaluate

    def velocities(self, t: float, q: Any) -> list[float]:
        """(u0, v0, u1, v1, u2, v2) [m/s] at time ``t`` [s] at the points ``q`` = (p0x, p0y, ..., p2y) [m]."""
        w = self._w
        return [*w(q[0], q[1], t), *w(q[2], q[3], t), *w(q[4], q[5], t)]
