"""What the gait shape allows: efficiency of prescribed Eq. 2 kinematics on the plant, over (A2/A1, phi).

``python -m cosim.gait_map [--out results/gait_map] [--runs results]``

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
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
from pathlib import Path

import numpy as np

from fmus.plant.model import FishPlantModel, FishPlantParameters

from ..console.cli import Parser, add_output_options, command, output_path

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
_MARKERS = {"steady": "^", "karman": "s", "steady_best_shape": "D"}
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


class PrescribedGait:
    """Inverse dynamics of the plant under the Eq. 2 kinematics, one period at a time.

    Parameters
    ----------
    a1, a2 : float
        Joint amplitudes [rad].
    phi : float
        Phase of theta21 relative to theta10 [rad].
    frequency : float
        Tail-beat frequency [Hz].
    plant : FishPlantParameters, optional
        Plant parameters (default: the plant's defaults; the actuation mode does not matter here).
    """

    def __init__(
        self, a1: float, a2: float, phi: float, frequency: float, plant: FishPlantParameters | None = None
    ) -> None:
        if not frequency > 0:
            raise ValueError(f"frequency: expected a positive value, got {frequency}")
        params = dataclasses.replace(plant or FishPlantParameters(), actuation="torque")
        self.model = FishPlantModel(params)
        self.params = params
        self.a1, self.a2, self.phi, self.frequency = float(a1), float(a2), float(phi), float(frequency)
        self.omega = TWO_PI * self.frequency
        self._u = self.model.default_inputs()  # zero torques, still water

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


def prescribed_gait(
    a1: float,
    a2: float,
    phi: float,
    frequency: float = DEFAULT_FREQUENCY,
    plant: FishPlantParameters | None = None,
    steps: int = DEFAULT_STEPS,
    guess: float | None = None,
) -> GaitResult:
    """The periodic steady state of the Eq. 2 kinematics (a1, a2 [rad], phi [rad], frequency [Hz])."""
    return PrescribedGait(a1, a2, phi, frequency, plant).periodic_state(steps, guess=guess)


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
        guess = None
        for phi in phis:
            g = prescribed_gait(a1, r * a1, phi, frequency, plant, steps, guess)
            guess = g.speed_start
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
) -> GaitResult:
    """The best shape near the grid's best: ``rounds`` of an n x n grid shrinking threefold around the best."""
    best = max(results, key=lambda g: g.eta_tow if math.isfinite(g.eta_tow) else -math.inf)
    ratios = sorted({g.ratio for g in results})
    phis = sorted({g.phi for g in results})
    dr = ratios[1] - ratios[0] if len(ratios) > 1 else 0.25
    dp = phis[1] - phis[0] if len(phis) > 1 else math.radians(7.5)
    for _ in range(rounds):
        grid = efficiency_map(
            a1, best.ratio + dr * np.linspace(-1, 1, n), best.phi + dp * np.linspace(-1, 1, n), frequency, plant, steps
        )
        best = max([best, *grid], key=lambda g: g.eta_tow if math.isfinite(g.eta_tow) else -math.inf)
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
    """The named columns of a recorded CSV (read by :func:`cosim.recorder.scan_csv`, the master's own reader)."""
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

    Also the window's mean speed [m/s], mean positive joint power [W] (from the plant's work integrals) and
    the corresponding eta_tow.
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


def plot_map(
    path: Path, maps: dict[float, list[GaitResult]], best: dict[float, GaitResult], realised: list[dict]
) -> Path:
    """Heat maps of eta_tow over (A2/A1, phi), one panel per A1, with Eq. 2, the best and the realised gaits."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(maps), figsize=(6.2 * len(maps), 5.0), squeeze=False)
    top = max(g.eta_tow for res in maps.values() for g in res if math.isfinite(g.eta_tow))
    for ax, (a1, res) in zip(axes[0], maps.items(), strict=True):
        ratios = sorted({round(g.ratio, 9) for g in res})
        phis = sorted({round(math.degrees(g.phi), 9) for g in res})
        z = np.array([g.eta_tow for g in res]).reshape(len(ratios), len(phis))
        mesh = ax.pcolormesh(
            phis, ratios, 100 * np.clip(z, 0, None), shading="nearest", cmap="viridis", vmin=0, vmax=100 * top
        )
        ax.contour(phis, ratios, 100 * z, levels=np.arange(2, 100 * top, 2), colors="w", linewidths=0.4)
        ax.plot([math.degrees(EQ2_PHI)], [EQ2_RATIO], "r*", ms=14, mec="k", label="Eq. 2 shape (A2/A1 = 3.22, -90°)")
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
            label = f"realised (nearest A1), {kind}.json"
            ax.plot([], [], _MARKERS.get(kind, "o"), mfc="none", mec="orange", label=label)
        ax.set_xlabel("phi: phase of theta21 relative to theta10 [deg]")
        ax.set_ylabel("A2 / A1")
        ax.set_title(f"eta_tow [%], prescribed kinematics, A1 = {a1:g} rad")
        ax.legend(loc="upper left", fontsize=7)
        fig.colorbar(mesh, ax=ax, label="eta_tow [%]")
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
    if args.steps < 8:
        return f"--steps: expected at least 8 steps per period, got {args.steps}"
    if args.out.exists() and not args.out.is_dir():
        return f"--out: expected a folder, got the file {args.out}"
    return None


def write_realised(path: Path, realised: list[dict]) -> None:
    """Write the gaits the closed loops realise (:func:`realised_gaits`) as a CSV with its header comments."""
    keys = ["run", "v_ref", "t_start", "t_stop", "a1", "ratio", "phi_deg", "speed", "power_pos", "eta_tow"]
    lines = [
        "# Written by `python -m cosim.gait_map`: the gaits the closed loops realise, per set-point segment,",
        "# over the whole tail beats of the segment's latter half: theta10's fundamental amplitude a1 [rad], the",
        "# ratio of theta21's to theta10's fundamental amplitudes and the phase of theta21 relative to theta10 [deg];",
        "# mean speed [m/s], mean positive joint power [W] (plant work integrals) and eta_tow of that window.",
        ",".join(keys),
    ]
    lines += [",".join(r[k] if isinstance(r[k], str) else f"{r[k]:.6g}" for k in keys) for r in realised]
    path.write_text("\n".join(lines) + "\n")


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
    ap.add_argument("--a1", type=float, nargs="+", default=[TABLE_A1, OTHER_A1], help="joint-1 amplitudes [rad]")
    ap.add_argument("--ratios", type=float, nargs="+", default=list(DEFAULT_RATIOS), help="A2/A1 values")
    ap.add_argument("--phis", type=float, nargs="+", default=list(DEFAULT_PHIS_DEG), help="phases phi [deg]")
    ap.add_argument("--steps", type=int, default=DEFAULT_STEPS, help="Runge-Kutta steps per period")
    ap.add_argument("--frequency", type=float, default=DEFAULT_FREQUENCY, help="tail-beat frequency [Hz]")
    return ap


@command
def main(argv: list[str] | None = None) -> int:
    """Command line: map, refine, measure the realised gaits, write the CSVs and the PNG."""
    args = _parser().parse_args(argv)
    args.out = output_path(args, COMMITTED_OUT, DEFAULT_OUT, what="the committed results/gait_map")
    problem = _argument_problem(args)
    if problem:
        print(f"error: {problem}", file=sys.stderr)
        return 2
    # the recorded runs first: a bad file fails before the long computation
    runs = [path for folder in RUN_FOLDERS for path in sorted((args.runs / folder).glob("*.csv"))]
    try:
        realised = realised_gaits(runs)
        args.out.mkdir(parents=True, exist_ok=True)
    except (ValueError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if not runs:
        print(f"no recorded runs in {args.runs}/{{{','.join(RUN_FOLDERS)}}}: the map shows no realised gaits")
    phis = np.radians(sorted(args.phis))
    ratios = sorted(args.ratios)
    maps, best = {}, {}
    for a1 in args.a1:
        maps[a1] = efficiency_map(a1, ratios, phis, args.frequency, steps=args.steps)
        best[a1] = refine_best(a1, maps[a1], args.frequency, steps=args.steps)
    eq2 = {a1: prescribed_gait(a1, EQ2_RATIO * a1, EQ2_PHI, args.frequency, steps=args.steps) for a1 in args.a1}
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
            "(grid best refined by three shrinking 5 x 5 grids).",
        ],
    )
    write_realised(args.out / "realised.csv", realised)
    plot_map(args.out / "gait_map.png", maps, best, realised)
    _print_gaits(args.a1, eq2, best, realised, args.frequency)
    print(f"wrote {args.out}/gait_map.csv, best.csv, realised.csv, gait_map.png")
    return 0


if __name__ == "__main__":
    sys.exit(main())
