"""How fast the co-simulation runs against the models themselves and against other engines, in one command.

``python -m cosim.bench [--quick] [--repeat N] [--cpu]`` measures, in the same run, ``steady.json`` variant PM at its
shipped 5 ms step (``docs/performance.md`` has the figures and what limits each):

=====================  ===========================================================================================
monolithic             the same pure plant, flow-field and controller models stepped in one plain Python loop
                       (:func:`monolithic`: Gauss-Seidel in the scenario's order, no FMI, no master, no recording)
reactive plant         the monolithic loop on ``steady_reactive.json`` PM (reactive plant, head free) at steady.json's
                       5 ms step (it ships 0.125 ms); its plant's time
                       per macro step against the drag plant's, both from timed runs (target at most 2 x)
bare FMU loop          the same FMUs making the master's calls in a plain loop
                       (:func:`cosim.stepping.algorithm.bare_loop`)
master over the FMUs   :func:`cosim.simulation.master.run_scenario` on ``steady.json``, 30 s, recording as shipped,
                       no plots
master over the SSP    the same, on the variant exported by :func:`cosim.interop.ssp.export`
libcosim, ECOS         :func:`cosim.interop.engines.run_libcosim` and :func:`cosim.interop.engines.run_ecos` on that
                       ``.ssp``
sweep                  8 points of ``cosim.studies.sweep.run_sweep``: serially in this process, then on 2 dask workers
memory                 peak resident memory of ``python -m cosim.master steady.json --variant PM`` (plots
                       included) at 600 s and at 30 s, each in its own child process
=====================  ===========================================================================================

Time per macro step is the wall time of the stepping loop divided by the steps: :attr:`RunResult.step_time
<cosim.stepping.algorithm.RunResult.step_time>` for our master (routing, recording and the watchdog's marks included;
loading, initialization, metrics and figures not), the time spent in the engines' stepping calls for
libcosim (whose time-series observer records inside them) and ECOS (the values are read after each call, outside
the time), and the loop itself for the monolithic run. ``--repeat N`` measures in N rounds of one of each and
takes the best of the N times of each (another process only ever adds time); the table also shows the range of
each ratio computed within one round, to show the machine's noise. ``--cpu`` takes these times as the process's
CPU time (``time.process_time``: every thread of the process, the engines' own threads included) instead of
wall time: on a loaded shared machine it leaves out the time other processes held the cores; an engine whose
threads wait by spinning is charged for it.
The sweep and memory figures are wall time and peak RSS either way.

The last line printed is always, with numbers for R, P, S and M (``n/a (reason)`` for one that could not be
measured)::

    bench: fmus/monolithic R, ours/libcosim R, ours/ecos R, overhead P %, sweep 2 workers S x, memory 600s/30s M

for example (the format, not measured figures)
``bench: fmus/monolithic 1.21, ours/libcosim 0.62, ours/ecos 0.71, overhead 11 %, sweep 2 workers 1.86 x,
memory 600s/30s 1.04``, where

- ``fmus/monolithic`` = master-over-FMUs time per step / monolithic time per step;
- ``ours/libcosim``, ``ours/ecos`` = master-over-SSP time per step / that engine's time per step;
- ``overhead`` = 100 (T - B) / T, the share of our master's time over the FMUs (T per step) spent outside its
  components' own computation, which for a master is what happens inside each component's FMI calls: B is the
  time per step of the same FMUs making the same calls in a plain loop (:func:`cosim.stepping.algorithm.bare_loop`: the
  same set-up, order, arrays and events; no recording, checks, watchdog or marks), so T - B is what the master
  adds around the calls. The table also prints the stricter share 100 (T - C) / T outside the pure models'
  computation, C per step: the time of the models' ``outputs`` and ``step`` calls (``initialize`` runs before
  the loop), the monolithic loop's time less that of the same loop with every model replaced by a stand-in that
  computes nothing and returns its outputs (:func:`monolithic` ``replay=True``); T - C also holds the cost of
  FMI itself (pythonfmu's C side and our wrapper inside each FMU), which ``fmus/monolithic`` measures. The FMUs
  make exactly the same model calls with the same values (the trajectories agree). A third monolithic run times
  every call, only to split C between the components in the table;
- ``sweep`` = wall time of the 8-point sweep run serially / its wall time on a 2-worker cluster (both whole
  ``run_sweep`` calls: the cluster's start-up is inside the time, as a user waits for it);
- ``memory`` = peak RSS of the 600 s run / that of the 30 s run.

``--quick`` shortens every run (0.5 s of simulated time, sweep points of 0.25 s, memory at 2 s over 1 s) to check
the command itself; its ratios mean little.
"""

from __future__ import annotations

import contextlib
import dataclasses
import inspect
import io
import json
import os
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np

from ..console.cli import Parser, command

REPO = Path(__file__).resolve().parents[2]
SCENARIO = REPO / "steady.json"
VARIANT = "PM"
#: The same on the reactive plant with the head free (its cost against the drag plant's, per macro step).
REACTIVE_SCENARIO = REPO / "steady_reactive.json"


def _at_drag_step(folder: Path) -> Path:
    """:data:`REACTIVE_SCENARIO` at :data:`SCENARIO`'s communication step (a scenario extending it, in ``folder``):
    the two plants compared over the same macro step and the same substeps (steady_reactive.json itself ships
    0.125 ms, one substep per step, against steady.json's 5 ms and ten)."""
    from ..inputs.scenario import scenario_document

    step = scenario_document(SCENARIO)["time"]["step"]
    path = folder / "steady_reactive_at_drag_step.json"
    path.write_text(json.dumps({"extends": str(REACTIVE_SCENARIO), "time": {"step": step}}))
    return path


# -- the monolithic loop ----------------------------------------------------------------------------------
@dataclass
class Monolithic:
    """A monolithic run: its cost and where it ended."""

    steps: int
    step_size: float  # [s] macro step
    step_time: float  # [s] wall time of the stepping loop
    outputs: dict[str, np.ndarray]  # component -> outputs (ordered as its OUTPUTS) at the end
    component_time: dict[str, float] = field(default_factory=dict)  # [s] in outputs/step calls (timed runs only)

    @property
    def per_step(self) -> float:
        """Wall time per macro step [s]."""
        return self.step_time / self.steps


def _system(path: Path, variant: str | None, stop: float | None) -> tuple[Any, Any]:
    from ..simulation.system import apply_options, build_system, load

    scn, interfaces = load(path)
    problems = apply_options(scn, variants=[variant] if variant else None, stop=stop)
    if problems:
        raise ValueError("; ".join(f"{p.where}: {p.what}" for p in problems))
    overrides = (scn.variants or {}).get(variant, {}) if variant else {}
    return scn, build_system(scn, interfaces, overrides)


def _steps(plan, events, models, inputs, Y, y0, t0, h, n_steps, jacobi) -> None:
    """:func:`monolithic`'s loop: every component stepped every macro step, its outputs into ``Y``, then the
    events of the step."""
    for k in range(n_steps):
        t = t0 + k * h
        if jacobi:
            for _, u, dst, src, _, _ in plan:
                u[dst] = Y[src]
        for model, u, dst, src, out, _ in plan:
            if not jacobi:
                u[dst] = Y[src]
            model.step(t, h, u)
            Y[out] = model.outputs(u)
        if k + 1 in events:
            for c, i, x in events[k + 1]:
                inputs[c][i] = x
                yn = models[c].outputs(inputs[c])
                Y[y0[c] : y0[c] + len(yn)] = yn


def _timed_steps(plan, events, models, inputs, Y, y0, t0, h, n_steps, jacobi, spent) -> None:
    """:func:`_steps` with each component's step and outputs timed into ``spent[name]`` [s]."""
    perf = time.perf_counter
    for k in range(n_steps):
        t = t0 + k * h
        if jacobi:
            for _, u, dst, src, _, _ in plan:
                u[dst] = Y[src]
        for model, u, dst, src, out, n in plan:
            if not jacobi:
                u[dst] = Y[src]
            c0 = perf()
            model.step(t, h, u)
            yn = model.outputs(u)
            spent[n] += perf() - c0
            Y[out] = yn
        for c, i, x in events.get(k + 1, ()):
            inputs[c][i] = x
            c0 = perf()
            yn = models[c].outputs(inputs[c])
            spent[c] += perf() - c0
            Y[y0[c] : y0[c] + len(yn)] = yn


def monolithic(
    path: str | Path = SCENARIO,
    variant: str | None = VARIANT,
    stop: float | None = None,
    timed: bool = False,
    replay: bool = False,
) -> Monolithic:
    """Step the scenario's pure models in one plain Python loop, as the master steps their FMUs.

    Every component must be one of ours (``{"fmu": "plant"}`` etc., run here as
    :func:`cosim.inputs.scenario.our_model_class`) or a ``"model"``, with ``step_multiple`` 1. The calls are those
    the FMU wrapper makes for the master's calls, in the same order, so the numbers are the master's:
    initialization builds each model from its start values and initializes it, reads every output, routes
    ``init_sweeps`` times in the stepping order, initializes again with the final inputs and reads every
    output; each macro step then routes a component's connected inputs from the freshest outputs
    (Gauss-Seidel; all from the outputs at the step's start under Jacobi), calls ``step(t, h, u)`` and reads
    ``outputs(u)``; an event sets an input and reads that component's outputs again.

    Parameters
    ----------
    path : str or Path
        Scenario JSON file.
    variant : str, optional
        Variant whose overrides apply (``None``: a scenario without variants).
    stop : float, optional
        Stop time [s] instead of the scenario's.
    timed : bool
        Time every ``outputs`` and ``step`` call (into :attr:`Monolithic.component_time`); the loop's own
        time then includes the timers.
    replay : bool
        After initialization, replace every model by a stand-in whose ``step`` does nothing and whose
        ``outputs`` returns the model's outputs at the start: the loop's time is then what the loop itself
        costs (routing, calls), without the models' computation.

    Returns
    -------
    Monolithic
    """
    from ..inputs.scenario import import_model, our_model_class

    scn, system = _system(Path(path), variant, stop)
    h, t0, n_steps = system.step_size, system.start_time, system.n_steps
    names = [c.name for c in system.components]
    order = system.order or names
    models, inputs, y, y0 = {}, {}, {}, {}
    ny = 0
    for cs in system.components:
        spec = scn.components[cs.name]
        if cs.step_multiple != 1:
            raise ValueError(f"component {cs.name}: the monolithic loop steps every component every macro step")
        cls = import_model(spec.model) if spec.model else our_model_class(spec.fmu)
        start = dict(cs.start)
        start.update({var: value for comp, var, value in system.events.get(0, []) if comp == cs.name})
        fields = {f.name for f in dataclasses.fields(cls.Parameters)}
        u = cls.default_inputs()
        for var, value in start.items():
            if var not in fields:
                u[cls.input_index(var)] = value
        models[cs.name] = (cls, cls.Parameters(**{k: v for k, v in start.items() if k in fields}))
        inputs[cs.name] = u
        y0[cs.name] = ny
        ny += len(cls.OUTPUTS)
    # all outputs in one flat array, so that a component's inputs are one gather from it
    Y = np.zeros(ny)
    routes: dict[str, list[tuple[int, int]]] = {n: [] for n in names}
    for sc, sv, dc, dv in system.connections:
        routes[dc].append((models[dc][0].input_index(dv), y0[sc] + models[sc][0].output_index(sv)))
    gather = {
        n: (np.array([i for i, _ in r], dtype=np.intp), np.array([j for _, j in r], dtype=np.intp))
        for n, r in routes.items()
    }
    for n in names:  # enter initialization: the model is built and initialized, then its outputs read
        cls, params = models[n]
        models[n] = cls(params)
        models[n].initialize(t0, inputs[n].copy())
    for n in names:
        y[n] = models[n].outputs(inputs[n])
        Y[y0[n] : y0[n] + len(y[n])] = y[n]
    for _ in range(system.init_sweeps):
        for n in order:
            dst, src = gather[n]
            inputs[n][dst] = Y[src]
            y[n] = models[n].outputs(inputs[n])
            Y[y0[n] : y0[n] + len(y[n])] = y[n]
    for n in order:  # exit initialization: the inputs are final
        models[n].initialize(t0, inputs[n].copy())
    for n in names:
        y[n] = models[n].outputs(inputs[n])
        Y[y0[n] : y0[n] + len(y[n])] = y[n]
    events = {k: [(c, models[c].input_index(v), x) for c, v, x in sets] for k, sets in system.events.items() if k > 0}
    if replay:
        models = {n: _Replay(Y[y0[n] : y0[n] + len(models[n].OUTPUTS)].copy()) for n in names}
    # the loop: per component (model, its inputs, gather indices, its slice of Y)
    plan = [
        (models[n], inputs[n], gather[n][0], gather[n][1], slice(y0[n], y0[n] + len(models[n].OUTPUTS)), n)
        for n in order
    ]
    jacobi = system.algorithm == "jacobi"
    spent = dict.fromkeys(names, 0.0)
    perf = time.perf_counter
    t_start = perf()
    if timed:
        _timed_steps(plan, events, models, inputs, Y, y0, t0, h, n_steps, jacobi, spent)
    else:
        _steps(plan, events, models, inputs, Y, y0, t0, h, n_steps, jacobi)
    elapsed = perf() - t_start
    outputs = {n: Y[y0[n] : y0[n] + len(models[n].OUTPUTS)].copy() for n in names}
    return Monolithic(n_steps, h, elapsed, outputs, spent if timed else {})


class _Replay:
    """A model's stand-in for :func:`monolithic` ``(replay=True)``: no computation, fixed outputs."""

    def __init__(self, y: np.ndarray):
        self.y = y
        self.OUTPUTS = y  # only its length is used

    def step(self, t: float, h: float, u: np.ndarray) -> None:
        pass

    def outputs(self, u: np.ndarray) -> np.ndarray:
        return self.y


# -- the master, the other engines ------------------------------------------------------------------------
def master_per_step(path: str | Path, stop: float, variant: str | None = VARIANT) -> float:
    """Our master's stepping time per macro step [s]: :func:`cosim.simulation.master.run_scenario`, no plots, in a
    temporary folder (recording as the scenario says)."""
    from ..simulation.run import run_scenario

    with tempfile.TemporaryDirectory(prefix="cosim-bench-") as out:
        outcome = run_scenario(path, out=out, variants=[variant] if variant else None, stop=stop, plots=False)
    (result,) = outcome.results.values()
    if result.status != "ok":
        raise RuntimeError(f"{path}: run {result.status}: {result.error}")
    return result.step_time / result.steps


def bare_per_step(path: str | Path = SCENARIO, stop: float | None = None, variant: str | None = VARIANT) -> float:
    """Wall time per macro step [s] of the scenario's FMUs called in a plain loop
    (:func:`cosim.stepping.algorithm.bare_loop`:
    the master's calls without the master)."""
    from ..stepping.algorithm import bare_loop

    _, system = _system(Path(path), variant, stop)
    return bare_loop(system)[0]


def export_ssp(folder: Path, variant: str = VARIANT) -> Path:
    """``steady.json``'s ``variant`` as an SSP archive in ``folder`` (:func:`cosim.interop.ssp.export`)."""
    from ..interop.ssp import export

    return export(SCENARIO, variant=variant, out_path=folder / f"steady_{variant}.ssp", stream=io.StringIO())


def engine_per_step(engine: str, ssp: Path, stop: float) -> float:
    """Time per macro step [s] inside ``engine``'s stepping calls on ``ssp`` (:mod:`cosim.interop.engines`)."""
    from ..interop.engines import run

    with contextlib.redirect_stdout(io.StringIO()):
        result = run(engine, ssp, stop=stop)
    return result.step_time / result.steps


# -- the sweep ------------------------------------------------------------------------------------------------
def sweep_spec(stop: float, points: int = 8) -> dict:
    """An ``points``-point sweep of ``steady.json`` PM over the joint-2 stiffness ``K2``, ``stop`` [s] each."""
    return {
        "description": "cosim.bench: joint-2 stiffness of PM in still water",
        "scenario": str(SCENARIO),
        "axes": {"controller.K2": {"start": 8.0, "stop": 24.0, "num": points}},
        "variants": [VARIANT],
        "time": {"stop": stop},
        "metrics": ["mean_speed"],
    }


def sweep_speedup(stop: float, repeat: int = 1, workers: int = 2) -> tuple[float, float]:
    """Wall times [s] of the same 8-point sweep run serially and on a ``workers``-worker dask LocalCluster.

    Both are whole :func:`cosim.studies.sweep.run_sweep` calls, each into a fresh folder (nothing is skipped as done):
    ``serial=True`` in this process, then ``workers=workers`` on the local cluster that ``run_sweep`` starts
    (its start-up is part of what a user waits for, so it is inside the time). With ``repeat`` > 1, in rounds
    of one of each; the best of each is returned.
    """
    from ..studies.sweep import run_sweep

    optional = inspect.signature(run_sweep).parameters
    extra = {"plots": False} if "plots" in optional else {}
    spec = sweep_spec(stop)

    def timed(**kw: Any) -> float:
        with tempfile.TemporaryDirectory(prefix="cosim-bench-sweep-") as out:
            t0 = time.perf_counter()
            with contextlib.redirect_stderr(io.StringIO()):
                result = run_sweep(spec, out=out, **kw, **extra)
            elapsed = time.perf_counter() - t0
        failed = getattr(result, "failed", 0)  # the number of failed points
        if failed:
            raise RuntimeError(f"sweep: {failed if isinstance(failed, int) else len(failed)} of 8 points failed")
        return elapsed

    pairs = [(timed(serial=True), timed(workers=workers)) for _ in range(max(1, repeat))]  # rounds of one of each
    return min(p[0] for p in pairs), min(p[1] for p in pairs)


# -- memory ---------------------------------------------------------------------------------------------------
def peak_rss(stop: float, tables: bool = False) -> tuple[float, float]:
    """Peak resident memory [MB] and wall time [s] of ``steady.json`` PM to ``stop`` [s], plots included, in a
    fresh child process (``python -m cosim.master``, or ``run_scenario(tables=True)`` with ``tables``).

    The peak is the child's own ``ru_maxrss`` as ``os.wait4`` returns it (the kernel's high-water mark of that
    process), so other children of this process (dask workers) do not enter.
    """
    with tempfile.TemporaryDirectory(prefix="cosim-memory-") as out:
        if tables:
            code = (
                "import sys; from cosim.master import run_scenario; "
                "o = run_scenario('steady.json', out=sys.argv[2], variants=['PM'], stop=float(sys.argv[1]), "
                "tables=True); sys.exit(0 if o.ok else 1)"
            )
            cmd = [sys.executable, "-c", code, str(stop), out]
        else:
            cmd = [sys.executable, "-m", "cosim.master", "steady.json", "--variant", VARIANT, "--stop", str(stop)]
            cmd += ["--out", out, "--quiet"]
        env = dict(os.environ, PYTHONPATH=str(REPO), MPLBACKEND="Agg")
        t0 = time.perf_counter()
        child = subprocess.Popen(cmd, cwd=REPO, env=env, stdout=subprocess.DEVNULL)
        _, status, usage = os.wait4(child.pid, 0)
        child.returncode = os.waitstatus_to_exitcode(status)
        wall = time.perf_counter() - t0
    if child.returncode != 0:
        raise RuntimeError(f"the {stop:g} s run exited with status {child.returncode}")
    return usage.ru_maxrss / 1024.0, wall  # [KiB on Linux]


# -- the command -------------------------------------------------------------------------------------------------
@dataclass
class Figures:
    """Everything one bench run measured (times per macro step [s], sweep wall times [s], peaks [MB])."""

    step_size: float  # [s] macro step
    steps: int
    monolithic: float
    loop: float  # the monolithic loop with the models replayed (its own cost)
    components: dict[str, float]  # [s] per macro step: the models' computation, split by the timed run's shares
    master_fmus: float
    bare: float  # the same FMU calls in a plain loop (the components' calls without the master)
    master_ssp: float | None = None
    engines: dict[str, float | str] = field(default_factory=dict)  # engine -> time per step, or why not
    sweep: tuple[float, float] | str | None = None  # (serial, parallel) or why not
    memory: tuple[tuple[float, float], tuple[float, float], float, float] | str | None = None
    clock: str = "wall time"  # what the per-step times are
    #: steady_reactive.json PM: (monolithic time per step, its plant's share, the drag plant's share) [s]
    reactive: tuple[float, float, float] | None = None
    rounds: list[dict[str, Any]] = field(default_factory=list)  # each round's times per step (or an engine's failure)

    @property
    def component_time(self) -> float:
        """C [s] per macro step: the monolithic loop's time less that of the same loop with the models replayed."""
        return self.monolithic - self.loop

    def ratios(self) -> dict[str, float | str]:
        """The last line's figures, the time ratios from the best time of each measurement over the rounds.

        Another process slowing this one down only ever adds time, so the best of several is the estimate of
        each time least disturbed by it (:meth:`spread` shows how far the rounds' own ratios scatter)."""
        sweep = self.sweep if isinstance(self.sweep, tuple) else None
        memory = self.memory if isinstance(self.memory, tuple) else None
        out = _time_ratios(self._best())
        out["sweep"] = sweep[0] / sweep[1] if sweep else f"n/a ({self.sweep or 'not run'})"
        out["memory"] = memory[1][0] / memory[0][0] if memory else f"n/a ({self.memory or 'not run'})"
        return out

    def spread(self) -> dict[str, tuple[float, float]]:
        """The lowest and highest of each time ratio computed within one round (its terms seconds apart)."""
        per_round = [_time_ratios(r) for r in self.rounds]
        out = {}
        for key in per_round[0] if per_round else ():
            values = [r[key] for r in per_round if not isinstance(r[key], str)]
            if values:
                out[key] = (min(values), max(values))
        return out

    def _best(self) -> dict[str, float | str]:
        return {
            "monolithic": self.monolithic,
            "loop": self.loop,
            "master_fmus": self.master_fmus,
            "bare": self.bare,
            "master_ssp": self.master_ssp,
            **self.engines,
        }


def _best_of(rounds: list[dict[str, Any]]) -> dict[str, float | str]:
    """Per measurement, its best (least) time over the rounds; for an engine that failed in every round, the
    last reason."""
    best: dict[str, float | str] = {}
    for r in rounds:
        for key, value in r.items():
            old = best.get(key)
            if old is None or isinstance(old, str) or (not isinstance(value, str) and value < old):
                best[key] = value  # a time replaces a failure; a failure replaces only an earlier one
    return best


def _time_ratios(r: dict[str, Any]) -> dict[str, float | str]:
    """The time ratios of one round's measurements (times per step [s]; an engine's is a reason if it failed)."""

    def ratio(engine: str) -> float | str:
        t = r.get(engine)
        if isinstance(t, str) or t is None or r.get("master_ssp") is None:
            return f"n/a ({t or 'not run'})"
        return r["master_ssp"] / t

    T = r["master_fmus"]
    return {
        "fmus/monolithic": T / r["monolithic"],
        "ours/libcosim": ratio("libcosim"),
        "ours/ecos": ratio("ecos"),
        "overhead": 100.0 * (T - r["bare"]) / T,
        "outside the models": 100.0 * (T - (r["monolithic"] - r["loop"])) / T,
    }


def last_line(ratios: dict[str, float | str]) -> str:
    """The command's last line (the format is in the module docstring; a figure not measured is ``n/a (why)``,
    without its unit)."""

    def fmt(key: str, digits: int, unit: str = "") -> str:
        value = ratios[key]
        return value if isinstance(value, str) else f"{value:.{digits}f}{unit}"

    return (
        f"bench: fmus/monolithic {fmt('fmus/monolithic', 2)}, ours/libcosim {fmt('ours/libcosim', 2)}"
        f", ours/ecos {fmt('ours/ecos', 2)}, overhead {fmt('overhead', 0, ' %')}"
        f", sweep 2 workers {fmt('sweep', 2, ' x')}, memory 600s/30s {fmt('memory', 2)}"
    )


@contextlib.contextmanager
def _clock(cpu: bool):
    """With ``cpu``, every time the run takes through ``time.perf_counter`` (the master's, the engines' runners',
    the monolithic loop's) is this process's CPU time instead (``time.process_time``, all its threads)."""
    if not cpu:
        yield
        return
    wall = time.perf_counter
    time.perf_counter = time.process_time
    try:
        yield
    finally:
        time.perf_counter = wall


def measure(
    quick: bool = False, repeat: int = 1, log: Callable[[str], None] = lambda s: None, cpu: bool = False
) -> Figures:
    """Run every measurement of the bench (see the module docstring) and return the figures.

    The per-step times are taken in rounds, one of each per round, ``repeat`` rounds; the best of each is kept
    (:meth:`Figures.ratios`), and the table also shows how far each ratio scatters between the rounds.
    """
    from fmus.build import ensure_built

    stop = 0.5 if quick else 30.0
    sweep_stop = 0.25 if quick else 30.0
    short, long_ = (1.0, 2.0) if quick else (30.0, 600.0)
    ensure_built()
    timed: Monolithic | None = None
    timed_reactive: Monolithic | None = None

    rounds: list[dict[str, Any]] = []

    def keep(key: str, measure_once: Callable[[], float]) -> None:
        try:
            rounds[-1][key] = measure_once()
        except Exception as exc:  # noqa: BLE001 - an engine that does not run here is a figure not measured
            if key not in ("libcosim", "ecos"):
                raise
            rounds[-1][key] = f"{key} failed: {exc}"

    with tempfile.TemporaryDirectory(prefix="cosim-bench-ssp-") as tmp:
        ssp = export_ssp(Path(tmp))
        reactive = _at_drag_step(Path(tmp))
        for r in range(max(1, repeat)):
            log(f"round {r + 1} of {max(1, repeat)}: monolithic loop, master (FMUs, SSP), libcosim, ECOS")
            rounds.append({})
            with _clock(cpu):  # each ratio's two terms measured one after the other
                keep("monolithic", lambda: monolithic(stop=stop).per_step)
                keep("master_fmus", lambda: master_per_step(SCENARIO, stop))
                keep("bare", lambda: bare_per_step(SCENARIO, stop))
                keep("loop", lambda: monolithic(stop=stop, replay=True).per_step)
                run = monolithic(stop=stop, timed=True)
                if timed is None or run.step_time < timed.step_time:
                    timed = run
                keep("reactive", lambda: monolithic(reactive, stop=stop).per_step)
                run_r = monolithic(reactive, stop=stop, timed=True)
                if timed_reactive is None or run_r.step_time < timed_reactive.step_time:
                    timed_reactive = run_r
                keep("master_ssp", lambda: master_per_step(ssp, stop, variant=None))
                for engine in ("libcosim", "ecos"):
                    keep(engine, lambda e=engine: engine_per_step(e, ssp, stop))
    best = _best_of(rounds)
    fig = Figures(
        step_size=timed.step_size,
        steps=timed.steps,
        monolithic=best["monolithic"],
        loop=best["loop"],
        components={},
        master_fmus=best["master_fmus"],
        bare=best["bare"],
        master_ssp=best["master_ssp"],
        engines={e: best[e] for e in ("libcosim", "ecos")},
        clock="CPU time of this process" if cpu else "wall time",
        rounds=rounds,
    )
    spent = sum(timed.component_time.values())
    fig.components = {n: fig.component_time * x / spent for n, x in timed.component_time.items()}
    fig.reactive = (
        best["reactive"],
        timed_reactive.component_time["plant"] / timed_reactive.steps,
        timed.component_time["plant"] / timed.steps,
    )
    log("sweep")
    try:
        fig.sweep = sweep_speedup(sweep_stop, repeat)
    except ImportError as exc:
        fig.sweep = f"cosim.sweep or dask not importable: {exc}"
    log("memory")
    peak_short, peak_long = peak_rss(short), peak_rss(long_)
    fig.memory = (peak_short, peak_long, short, long_)
    return fig


def table(fig: Figures) -> str:
    """The figures as a text table: per-step times, real-time factors, peak memory."""
    h = fig.step_size
    lines = [f"steady.json {VARIANT}, {fig.steps} macro steps of {h * 1e3:g} ms; times per step are {fig.clock}", ""]
    lines.append(f"  {'':<40} {'us/step':>9} {'x real time':>12}")

    def row(label: str, t: float | str) -> None:
        if isinstance(t, str):
            lines.append(f"  {label:<40} {t}")
        else:
            lines.append(f"  {label:<40} {t * 1e6:9.1f} {h / t:12.1f}")

    row("monolithic loop (pure models, no FMI)", fig.monolithic)
    row("  the same loop, the models replayed", fig.loop)
    for name, t in fig.components.items():
        row(f"  the models' computation: {name}", t)
    row("the FMUs' calls in a plain loop (no master)", fig.bare)
    row("master over the FMUs (steady.json)", fig.master_fmus)
    if fig.master_ssp is not None:
        row("master over the exported SSP", fig.master_ssp)
    for engine, t in fig.engines.items():
        row(f"{engine} over the exported SSP", t)
    if fig.reactive is not None:
        sys_r, plant_r, plant_d = fig.reactive
        row("monolithic loop, steady_reactive.json", sys_r)
        lines.append(
            f"  the reactive free plant per macro step: {plant_r * 1e6:.1f} us, {plant_r / plant_d:.2f} x the drag "
            f"plant's {plant_d * 1e6:.1f} us (timed runs); the whole loop {sys_r / fig.monolithic:.2f} x"
        )
    if isinstance(fig.sweep, tuple):
        lines.append(f"  sweep of 8 points: serial {fig.sweep[0]:.2f} s, 2 dask workers {fig.sweep[1]:.2f} s")
    if isinstance(fig.memory, tuple):
        (p0, w0), (p1, w1), s0, s1 = fig.memory
        lines.append(f"  peak memory, plots included: {s0:g} s run {p0:.1f} MB ({w0:.1f} s wall)")
        lines.append(f"  {'':<29} {s1:g} s run {p1:.1f} MB ({w1:.1f} s wall)")
    spread = fig.spread()
    if len(fig.rounds) > 1 and spread:
        lines.append(
            f"  the ratios within each of the {len(fig.rounds)} rounds: "
            + ", ".join(
                f"{k} {lo:.2f}-{hi:.2f}"
                if k in ("fmus/monolithic", "ours/libcosim", "ours/ecos")
                else f"{k} {lo:.0f}-{hi:.0f} %"
                for k, (lo, hi) in spread.items()
            )
        )
    r = fig.ratios()
    lines.append(
        f"  our master's time outside its components' FMI calls: {r['overhead']:.0f} %;"
        f" outside the pure models' computation (FMI calls included): {r['outside the models']:.0f} %"
    )
    return "\n".join(lines)


@command
def main(argv: list[str] | None = None) -> int:
    parser = Parser(prog="python -m cosim.bench", description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="short runs, to check the command (ratios mean little)")
    parser.add_argument("--repeat", type=int, default=1, metavar="N", help="take the best of N rounds of every time")
    parser.add_argument(
        "--cpu",
        action="store_true",
        help="per-step times as this process's CPU time, not wall time (a loaded shared machine; see the docstring)",
    )
    args = parser.parse_args(argv)
    if args.repeat < 1:
        print(f"error: --repeat: expected a whole number >= 1, got {args.repeat}", file=sys.stderr)
        return 2
    if not SCENARIO.is_file():  # an installed package without the repository's scenarios
        print(f"error: {SCENARIO}: not found; the bench runs from a source checkout", file=sys.stderr)
        return 2
    fig = measure(
        args.quick, args.repeat, log=lambda s: print(f"measuring: {s}", file=sys.stderr, flush=True), cpu=args.cpu
    )
    ratios = fig.ratios()
    print(table(fig))
    print()
    print(last_line(ratios))
    return 0


if __name__ == "__main__":
    sys.exit(main())
