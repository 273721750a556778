"""Measure the robot's own gait table (speed -> tail-beat frequency, amplitude scale) on the plant model.

``python -m cosim.robot_table [--out FILE | --update-committed] [--plant NAME=VALUE ...] [--frequencies ...]
[--amplitudes ...]``

By default the table goes to ``results/robot_table/robot_table.csv`` (not tracked by git); ``--update-committed``
replaces the shipped table of the plant configuration measured, that the controller FMU reads:
``fmus/controller/data/robot_table.csv``, or ``robot_reactive_table.csv`` for the reactive plant with the head free.

A host tool on the master's side (the FMUs import nothing from :mod:`cosim`): it writes the controller's table
file ``fmus/controller/data/robot_table.csv`` by running the pure models through the master's algorithm. For every
(frequency f, amplitude scale a) of a sweep, the pure plant and controller models run open loop in one process,
coupled by the master's algorithm (:func:`coupled_system`) at a communication step of 1 ms: the controller's joint
law (PM, i.e. Eq. 26 with H = Kv = 0, its torque scale and d(s) placement) tracks the Eq. 2 references at the
fixed f and a, with no speed loop, in still water. The mean forward speed and the mean positive joint power are
taken over the whole tail-beat periods after a transient. The table then gives, for each speed, the cheapest gait
of the sweep (the least positive joint power among the amplitude lines that reach that speed), with the frequency
and amplitude then made non-decreasing along the speeds, and each row's speed read back from the measured surface
(bilinear between the sweep's nodes), so that every row is a point of the sweep. The table starts at the slowest
gait of the smallest amplitude (below it the table clamps). The file's header records the sweep, the settings and
the measured surfaces.

The amplitude is bounded on the angle the muscle drives the joint to, not on the Eq. 2 command: a node (f, a)
is run only if its rest-angle amplitude scale a |d(j 2 pi f)| (d(s) of Eq. 25 on the reference, |d| = 1 for the
other placements) is at most :data:`REST_AMPLITUDE_LIMIT`, i.e. joint 2's rest angle stays within 1.5 A2 (87
degrees at the default shape). With d(s) on the reference the command a A2 may then exceed 90 degrees at high
frequency while the tail is never driven past it; every row of the table interpolates nodes that keep the bound,
and the header records the joint-2 amplitude each node realised (docs/deviations.md).
"""

from __future__ import annotations

import dataclasses
import math
import sys
import time
from pathlib import Path

import numpy as np

from fmus.controller.model import FishControllerModel, FishControllerParameters
from fmus.controller.table import ROBOT_REACTIVE_TABLE, ROBOT_TABLE, LookupTable, write_table_file
from fmus.plant.model import FishPlantModel

from ..components.slaves import ModelSlave
from ..console.cli import Parser, add_output_options, command, output_path, plant_settings
from ..stepping.algorithm import ComponentSetup, System, simulate
from ..stepping.recorder import TableRecorder

#: The shipped tables and the plant configuration each is measured on (``--plant``), which ``--update-committed``
#: replaces.
SHIPPED_TABLES = (
    (ROBOT_TABLE, ()),
    (ROBOT_REACTIVE_TABLE, (("head_motion", "free"), ("hydrodynamics", "reactive"))),
)
#: Where the table goes without ``--out`` or ``--update-committed`` (relative to the current folder, not tracked).
DEFAULT_OUT = Path("results") / "robot_table" / "robot_table.csv"
#: The header's line that opens the realised joint-2 amplitudes (what the tests read back).
TAIL_SURFACE = "Measured amplitude of joint 2's angle theta21, half its range"
DEFAULT_FREQUENCIES = (0.75, 1.0, 1.5, 2.0, 2.5, 3.0, 3.5, 4.0, 4.5)
#: Amplitude scales swept by default (the shipped drag-plant table's sweep).
DEFAULT_AMPLITUDES = (0.25, 0.5, 0.75, 1.0, 1.25, 1.5)
#: Largest rest-angle amplitude scale a |d(j 2 pi f)| of a node: joint 2's rest angle within 1.5 A2 (87 degrees
#: at the default A2 = 1.0123 rad), the bound the command a A2 had before d(s) was counted.
REST_AMPLITUDE_LIMIT = 1.5


@dataclasses.dataclass(frozen=True)
class GaitResult:
    """Mean values of one open-loop run over whole tail-beat periods after the transient."""

    frequency: float  #: [Hz]
    amplitude: float  #: amplitude scale [1]
    speed: float  #: mean forward speed [m/s]
    power_pos: float  #: mean positive joint power sum(max(M_i omega_i, 0)) [W]
    power: float  #: mean net joint power [W]
    periods: int  #: whole periods averaged
    tail_amplitude: float = math.nan  #: realised amplitude of joint 2's angle theta21, half its range [rad]


#: What the plant measures for the controller (plant output -> controller input of the same name).
MEASURED = ("speed", "theta10", "theta21", "omega10", "omega21")
#: The muscle command (controller output -> plant input of the same name); the torques M1, M2 are the plant's own.
COMMAND = tuple(
    port.name
    for port in FishControllerModel.OUTPUTS
    if port.name in {q.name for q in FishPlantModel.INPUTS} and port.name not in ("M1", "M2")
)
#: The columns a gait run records.
RECORDED = (("plant", "speed"), ("plant", "power1"), ("plant", "power2"), ("plant", "theta21"), ("controller", "phase"))


def rest_gain(frequency: float, cp: FishControllerParameters) -> float:
    """|d(j 2 pi f)| [1]: the rest angle's amplitude over the Eq. 2 command's (1 unless d(s) is on the reference)."""
    if cp.filter_placement != "reference":
        return 1.0
    return 1.0 / math.hypot(1.0, 2 * math.pi * frequency * cp.tau_ed)


def within_rest_limit(frequency: float, amplitude: float, cp: FishControllerParameters) -> bool:
    """Whether the gait (f [Hz], a [1]) keeps the rest-angle amplitude scale within :data:`REST_AMPLITUDE_LIMIT`."""
    return amplitude * rest_gain(frequency, cp) <= REST_AMPLITUDE_LIMIT + 1e-12


def coupled_system(duration: float, h: float = 1e-3, controller: dict | None = None, plant: dict | None = None):
    """The plant and the controller as pure models, coupled in still water by the master's algorithm.

    Fixed-step Jacobi (:func:`cosim.stepping.algorithm.simulate`): over each step, the controller steps from the plant's
    measurements at its start and the plant under the muscle command at its start, the coupling of the
    scenarios' plant and controller without the flow field.

    Parameters
    ----------
    duration : float
        Run length [s], a whole number of steps ``h``.
    h : float
        Communication step [s].
    controller, plant : dict, optional
        Start values (parameters, inputs such as ``v_ref`` [m/s]) of the two models.

    Returns
    -------
    cosim.stepping.algorithm.System
        Recording :data:`RECORDED` (``plant.speed`` [m/s], ``plant.power1``, ``plant.power2`` [W],
        ``plant.theta21``, ``controller.phase`` [rad]) at ``0, h, ..., duration``.
    """

    def setup(name: str, cls: type, start: dict | None) -> ComponentSetup:
        return ComponentSetup(name, lambda log: ModelSlave(cls, name, log=log), dict(start or {}))

    connections = [("plant", v, "controller", v) for v in MEASURED] + [("controller", v, "plant", v) for v in COMMAND]
    return System(
        [setup("plant", FishPlantModel, plant), setup("controller", FishControllerModel, controller)],
        connections,
        start_time=0.0,
        step_size=h,
        n_steps=int(round(duration / h)),
        algorithm="jacobi",
        order=["plant", "controller"],
        init_sweeps=1,  # the plant's measurements reach the controller; its command reaches the plant at its first step
        record=list(RECORDED),
        step_timeout=None,  # pure models in this process: nothing to bound
    )


def coupled_run(duration: float, h: float = 1e-3, controller: dict | None = None, plant: dict | None = None):
    """Run :func:`coupled_system` and return its recorded columns ``{"plant.speed": array, ...}``.

    Raises
    ------
    RuntimeError
        The run did not end normally (a model's error, with its time).
    """
    rec = TableRecorder()
    result = simulate(coupled_system(duration, h, controller, plant), [rec])
    if result.status != "ok":
        raise RuntimeError(f"coupled run of the plant and controller: {result.status}: {result.error}")
    return rec.table()


def open_loop_run(
    frequency: float,
    amplitude: float,
    duration: float = 6.0,
    transient: float = 3.0,
    h: float = 1e-3,
    controller: dict | None = None,
    plant: dict | None = None,
) -> GaitResult:
    """Run the plant under the PM joint law at a fixed gait and return the means over whole periods.

    Parameters
    ----------
    frequency, amplitude : float
        Tail-beat frequency [Hz] and amplitude scale [1] of the Eq. 2 references.
    duration, transient : float
        Run length and the initial part left out of the means [s].
    h : float
        Communication step [s] (the plant and controller exchange values once per step).
    controller, plant : dict, optional
        Parameter overrides of the two models.
    """
    ckw = {"mode": "PM", **(controller or {}), "open_loop_frequency": frequency, "open_loop_amplitude": amplitude}
    # the samples at 0, h, ..., duration - h: the state after each step but the last
    cols = coupled_run(duration - h, h, {"v_ref": 0.0, **ckw}, plant)
    start = int(round(transient / h))
    speed, phase = cols["plant.speed"][start:], cols["controller.phase"][start:]
    p1, p2 = cols["plant.power1"][start:], cols["plant.power2"][start:]
    ppos, pnet = np.maximum(p1, 0.0) + np.maximum(p2, 0.0), p1 + p2
    k0 = math.ceil(phase[0] / (2 * math.pi))
    k1 = math.floor(phase[-1] / (2 * math.pi))
    if k1 <= k0:
        raise ValueError(f"open-loop run at f = {frequency} Hz: no whole period after the transient; lengthen the run")
    m = (phase >= 2 * math.pi * k0) & (phase < 2 * math.pi * k1)
    tail = cols["plant.theta21"][start:][m]
    return GaitResult(
        frequency,
        amplitude,
        float(speed[m].mean()),
        float(ppos[m].mean()),
        float(pnet[m].mean()),
        k1 - k0,
        float(0.5 * (tail.max() - tail.min())),
    )


def sweep(frequencies, amplitudes, **run_kw) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mean speed, mean positive power and joint 2's realised amplitude [rad] on the grid [amplitude index,
    frequency index]; NaN at the nodes beyond the rest-angle bound (:func:`within_rest_limit`), which are not run."""
    cp = FishControllerParameters(**(run_kw.get("controller") or {}))
    v = np.full((len(amplitudes), len(frequencies)), np.nan)
    pw, tail = v.copy(), v.copy()
    for i, a in enumerate(amplitudes):
        for j, f in enumerate(frequencies):
            if within_rest_limit(f, a, cp):
                r = open_loop_run(f, a, **run_kw)
                v[i, j], pw[i, j], tail[i, j] = r.speed, r.power_pos, r.tail_amplitude
    return v, pw, tail


def _rising(line: np.ndarray) -> int:
    """Number of leading nodes over which ``line`` rises strictly (at least 1)."""
    n = 1
    while n < len(line) and line[n] > line[n - 1]:
        n += 1
    return n


def _across(a: float, amplitudes: np.ndarray, column: np.ndarray) -> float:
    """``column`` (one frequency's nodes over the amplitudes) interpolated linearly at ``a``; NaN where a node
    it rests on was not run."""
    i = int(np.clip(np.searchsorted(amplitudes, a, side="right") - 1, 0, len(amplitudes) - 2))
    lo, hi = column[i], column[i + 1]
    w = (a - amplitudes[i]) / (amplitudes[i + 1] - amplitudes[i])
    if w <= 0.0:
        return float(lo)
    if w >= 1.0:
        return float(hi)
    return float(lo + w * (hi - lo))


def build_table(frequencies, amplitudes, v, power, n_speeds: int = 25, n_amplitudes: int = 201) -> LookupTable:
    """Table speed -> (f, a) from a measured surface (see the module docstring for the rule).

    The surfaces are interpolated linearly between amplitude lines and, on each line, between frequencies;
    only the part of a line over which the speed rises with frequency is used. NaN marks a node not run (beyond
    the rest-angle bound, at the low frequencies of the large amplitudes): a line starts at its first frequency
    whose bracketing nodes were both run.
    """
    fr = np.asarray(frequencies, float)
    am = np.asarray(amplitudes, float)
    v, power = np.asarray(v, float), np.asarray(power, float)
    a_fine = np.linspace(am[0], am[-1], n_amplitudes)

    def line(a: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        vl = np.array([_across(a, am, v[:, j]) for j in range(len(fr))])
        pl = np.array([_across(a, am, power[:, j]) for j in range(len(fr))])
        run = ~np.isnan(vl)
        if not run.any():
            return fr[:0], vl[:0], pl[:0]
        j0 = int(np.argmax(run))  # the bound cuts the low frequencies: the nodes run are the line's tail
        n = _rising(vl[j0:])
        return fr[j0 : j0 + n], vl[j0 : j0 + n], pl[j0 : j0 + n]

    lines = [line(a) for a in a_fine]
    lo = max(0.0, float(v[0, 0]))  # the slowest gait of the gentlest line: the table starts there
    hi = max(vl[-1] for _, vl, _ in lines if len(vl))
    if hi <= lo:
        raise ValueError(f"measured speeds do not rise with frequency: {np.round(v, 4)}")
    speeds = np.linspace(lo, hi, n_speeds)
    a_best = np.empty(n_speeds)
    for k, s in enumerate(speeds):
        best = None
        for a, (fl, vl, pl) in zip(a_fine, lines, strict=False):
            if len(vl) and vl[0] <= s <= vl[-1]:
                p = np.interp(np.interp(s, vl, fl), fl, pl)
                if best is None or p < best[0]:
                    best = (p, a)
        a_best[k] = best[1] if best is not None else a_fine[0]
    f_best = np.empty(n_speeds)
    for k, (s, a) in enumerate(zip(speeds, a_best, strict=False)):
        fl, vl, _ = line(a)
        f_best[k] = np.interp(s, vl, fl)
    # a monotone path through the cheapest gaits, then each row's speed read back from the surface, so that
    # every row is a measured (interpolated) point of the sweep
    a_path = np.maximum.accumulate(a_best)
    f_path = np.maximum.accumulate(f_best)
    v_path = np.array([surface_speed(fr, am, v, f, a) for f, a in zip(f_path, a_path, strict=False)])
    keep = [0]
    for k in range(1, n_speeds):
        if v_path[k] > v_path[keep[-1]] + 1e-9:
            keep.append(k)
    return LookupTable(v_path[keep], f_path[keep], a_path[keep], source="measured")


def surface_speed(frequencies, amplitudes, v, f: float, a: float) -> float:
    """Mean speed [m/s] at (f, a) interpolated bilinearly on the measured grid."""
    fr = np.asarray(frequencies, float)
    am = np.asarray(amplitudes, float)
    col = np.array([_across(a, am, v[:, j]) for j in range(len(fr))])
    return float(np.interp(f, fr, col))


def _parser() -> Parser:
    parser = Parser(prog="python -m cosim.robot_table", description=__doc__.split("\n\n")[0])
    add_output_options(
        parser,
        f"table file to write (default {DEFAULT_OUT})",
        "replace the shipped gait table of the plant measured instead: fmus/controller/data/robot_table.csv, or "
        "robot_reactive_table.csv with --plant hydrodynamics=reactive head_motion=free",
    )
    parser.add_argument(
        "--frequencies", type=float, nargs="+", default=list(DEFAULT_FREQUENCIES), help="tail-beat frequencies [Hz]"
    )
    parser.add_argument(
        "--amplitudes", type=float, nargs="+", default=list(DEFAULT_AMPLITUDES), help="amplitude scales [1]"
    )
    parser.add_argument("--duration", type=float, default=6.0, help="length of each run [s]")
    parser.add_argument("--transient", type=float, default=3.0, help="initial part left out of the means [s]")
    parser.add_argument("--step", type=float, default=1e-3, help="communication step [s]")
    parser.add_argument("--speeds", type=int, default=25, help="rows of the table")
    parser.add_argument(
        "--plant",
        nargs="+",
        default=[],
        metavar="NAME=VALUE",
        help="plant parameters of the configuration the table is measured on (e.g. hydrodynamics=reactive "
        "head_motion=free), written to the file's header",
    )
    parser.add_argument(
        "--shape",
        type=float,
        nargs=3,
        default=None,
        metavar=("A1", "A2", "PHI"),
        help="Eq. 2 shape [rad] instead of the controller's defaults (written to the file as its gait shape)",
    )
    return parser


def _header(
    args, cp: FishControllerParameters, plant: dict, fr: list, am: list, v: np.ndarray, pw: np.ndarray, tail: np.ndarray
) -> list:
    """The table file's header lines: how it was measured, on which configuration, and the measured surfaces."""

    def row(x: np.ndarray, fmt: str) -> str:
        return " ".join("-" if math.isnan(c) else format(c, fmt) for c in x)

    return [
        "Gait table of the robotic fish measured on its plant model by `python -m cosim.robot_table`.",
        "Open-loop runs (no speed loop), still water, PM joint law (Eq. 26 with H = Kv = 0) tracking the Eq. 2 "
        "references;",
        f"controller defaults: K1 = {cp.K1:g}, K2 = {cp.K2:g} per unit of M_max1 = {cp.M_max1:g}, M_max2 = "
        f"{cp.M_max2:g} N.m,"
        f" tau_ed = {cp.tau_ed:g} s on the {cp.filter_placement!r} placement, gait update per {cp.gait_update},"
        f" A1 = {cp.A1:g}, A2 = {cp.A2:g} rad, phi = {cp.phi:.6g} rad; plant defaults"
        + ("." if not plant else " but " + ", ".join(f"{k} = {v!r}" for k, v in plant.items()) + "."),
        f"Communication step {args.step:g} s, runs of {args.duration:g} s, means over whole tail beats after "
        f"{args.transient:g} s.",
        "Rule: for each speed the sweep's gait of least mean positive joint power; frequency and amplitude made",
        "non-decreasing; each row's speed read back from the measured surface (bilinear between the sweep's nodes).",
        f"Frequencies [Hz]: {' '.join(f'{f:g}' for f in fr)}",
        f"Amplitude scales: {' '.join(f'{a:g}' for a in am)}",
        *(
            [
                f"Nodes not run ('-'): rest-angle amplitude scale a |d(j 2 pi f)| above {REST_AMPLITUDE_LIMIT:g} "
                f"(joint 2's rest angle beyond {REST_AMPLITUDE_LIMIT:g} A2)."
            ]
            if np.isnan(v).any()
            else []
        ),
        "Measured mean speed [m/s] (rows: amplitude scale; columns: frequency):",
        *[f"  a = {a:g}: " + row(v[i], ".4f") for i, a in enumerate(am)],
        "Measured mean positive joint power [W]:",
        *[f"  a = {a:g}: " + row(pw[i], ".3f") for i, a in enumerate(am)],
        f"{TAIL_SURFACE} [deg]:",
        *[f"  a = {a:g}: " + row(np.degrees(tail[i]), ".1f") for i, a in enumerate(am)],
        "Columns: commanded speed v_cmd [m/s], tail-beat frequency [Hz], amplitude scale [1].",
    ]


@command
def main(argv: list[str] | None = None) -> int:
    """Command line: sweep, build the table, write the file."""
    args = _parser().parse_args(argv)
    try:
        plant = plant_settings(args.plant)
    except ValueError as exc:
        print(f"error: --plant: {exc}", file=sys.stderr)
        return 2
    # the shipped table of the plant configuration measured: each is read by the scenarios of its plant
    shipped = {name: path for path, name in SHIPPED_TABLES}.get(tuple(sorted(plant.items())))
    if args.update_committed and shipped is None:
        print(
            f"error: --update-committed: no shipped table is measured on --plant {' '.join(args.plant)}; give --out",
            file=sys.stderr,
        )
        return 2
    args.out = output_path(args, shipped, DEFAULT_OUT, {"--shape": bool(args.shape)}, "the shipped table")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    fr, am = sorted(args.frequencies), sorted(args.amplitudes)
    shape = dict(zip(("A1", "A2", "phi"), args.shape, strict=True)) if args.shape else {}
    try:
        cp = FishControllerParameters(**shape)
    except ValueError as exc:
        print(f"error: --shape: {exc}", file=sys.stderr)
        return 2
    v, pw, tail = sweep(
        fr, am, duration=args.duration, transient=args.transient, h=args.step, controller=shape, plant=plant or None
    )
    table = build_table(fr, am, v, pw, args.speeds)
    header = _header(args, cp, plant, fr, am, v, pw, tail)
    write_table_file(args.out, table.v, table.f, table.a, header, shape=tuple(args.shape) if args.shape else None)
    # the run time is printed, not written: the same sweep must give the same file (it is an FMU source)
    print(
        f"wrote {args.out}: {len(table.v)} rows, v_cmd {table.v[0]:.3f}..{table.v[-1]:.3f} m/s, "
        f"f {table.f[0]:.3f}..{table.f[-1]:.3f} Hz, a {table.a[0]:.3f}..{table.a[-1]:.3f}; "
        f"sweep {time.perf_counter() - t0:.0f} s"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
