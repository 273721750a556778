"""The co-simulation master: ``python -m cosim.master SCENARIO.json [options]``.

Loads and validates a scenario (:mod:`cosim.scenario`), runs every variant (:mod:`cosim.algorithm`) with
its results streamed to ``<out>/<variant>.csv`` (:mod:`cosim.recorder`), then writes ``summary.json``
(metrics per set-point segment from :mod:`cosim.metrics`), plots (:mod:`cosim.plots`) and prints a table
comparing the variants. :func:`run_scenario` is the importable API; :func:`main` is a thin CLI over it.

Exit status: 0 all variants ran (to the stop time, or, status ``terminated``, to where a component ended the
simulation itself); 1 a run failed (a component error, a call beyond the step timeout, a build error, results that
cannot be written); 2 the
scenario is invalid or missing, or the command line is (every problem on its own line, no traceback); 130
interrupted (Ctrl-C, SIGINT); 143
terminated (SIGTERM); 129 hung up (SIGHUP, a closed terminal; ignored under ``nohup``). An interrupted,
terminated or hung-up run keeps the rows it computed and its summary.
"""

from __future__ import annotations

import argparse
import json
import math
import platform
import signal
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from .algorithm import STOP, ComponentSetup, RunResult, System, simulate
from .recorder import CsvRecorder, RecordingError, TableRecorder, os_reason
from .scenario import (
    Interface,
    Problem,
    Scenario,
    ScenarioError,
    _step_of,
    derive_order,
    one_line,
    recorded_columns,
    report_input_error,
    step_timeout_problem,
    time_grid_problems,
    validate,
)
from .watchdog import listen_to_signals

DEFAULT_VARIANT = "default"


@dataclass
class Outcome:
    """What :func:`run_scenario` produced."""

    scenario: Scenario
    out_dir: Path
    summary: dict[str, Any]
    results: dict[str, RunResult] = field(default_factory=dict)
    tables: dict[str, dict[str, np.ndarray]] = field(default_factory=dict)  # only with run_scenario(tables=True)
    plots: list[Path] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return all(r.status in ("ok", "terminated") for r in self.results.values())


# -- scenario -> system ---------------------------------------------------------------------------------
def load(
    path: str | Path, fmu_dir: Path | None = None, data: dict | None = None, out: Path | None = None
) -> tuple[Scenario, dict[str, Interface]]:
    """A validated scenario and its components' interfaces, from a JSON file or an SSP archive (``.ssp``).

    An ``.ssp`` is converted by :func:`cosim.ssp.validate_ssp` into the same scenario structure and validated
    by the same two passes (docs/ssp.md).
    """
    if data is None and Path(path).suffix.lower() == ".ssp":
        from .ssp import validate_ssp

        return validate_ssp(path, fmu_dir=fmu_dir, out=out)
    return validate(path, fmu_dir=fmu_dir, data=data, out=out)


def _factory(name: str, iface: Interface, worker: bool = False):
    if iface.model_cls is not None:
        from .slaves import ModelSlave

        return lambda log: ModelSlave(iface.model_cls, name, log=log)
    if worker:
        from .worker import WorkerSlave

        return lambda log: WorkerSlave(iface.fmu_path, name, log=log)
    from .slaves import FmuSlave

    return lambda log: FmuSlave(iface.fmu_path, name, log=log)


def build_system(
    scn: Scenario, interfaces: dict[str, Interface], variant: dict[tuple[str, str], Any] | None = None
) -> System:
    """The runnable :class:`~cosim.algorithm.System` of a validated scenario with one variant's overrides."""
    variant = variant or {}
    comps = []
    for name, c in scn.components.items():
        start = dict(c.start)
        start.update({var: v for (comp, var), v in variant.items() if comp == name})
        comps.append(ComponentSetup(name, _factory(name, interfaces[name], c.worker), start, c.step_multiple))
    conns = [(c.src_comp, c.src_var, c.dst_comp, c.dst_var) for c in scn.connections]
    order, lagging = derive_order(list(scn.components), scn.connections)
    if scn.order:
        pos = {c: i for i, c in enumerate(scn.order)}
        order = list(scn.order)
        lagging = [cn for cn in scn.connections if pos[cn.src_comp] >= pos[cn.dst_comp]]
    sweeps = scn.init_sweeps or (1 if not lagging else len(scn.components) + 1)
    events: dict[int, list] = {}
    for ev in scn.events:
        if ev.step <= scn.n_steps:
            events.setdefault(ev.step, []).extend(ev.sets)
    record = recorded_columns(scn, interfaces)
    units = {(c, v): interfaces[c].variables[v].unit or "" for c, v in record}
    types = {
        (c, v): _RECORDED_TYPE[interfaces[c].variables[v].type]
        for c, v in record
        if interfaces[c].variables[v].type != "Real"
    }
    return System(
        comps,
        conns,
        scn.start_time,
        scn.step,
        scn.n_steps,
        scn.algorithm,
        order,
        sweeps,
        events,
        record,
        units,
        types,
        step_timeout=scn.step_timeout,
    )


#: How a recorded variable's FMI type is stored (an Enumeration is its integer value).
_RECORDED_TYPE = {"Integer": "Integer", "Enumeration": "Integer", "Boolean": "Boolean"}


def segments_of(scn: Scenario, interfaces: dict[str, Interface], variant: dict | None = None) -> list[dict]:
    """Set-point segments ``[{"start", "stop", "v_ref"}]`` from ``metrics.set_point``'s start value and events."""
    if not scn.set_point:
        return []
    comp, _, var = scn.set_point.partition(".")
    value = interfaces[comp].variables[var].start
    value = scn.components[comp].start.get(var, value)
    value = (variant or {}).get((comp, var), value)
    changes: list[tuple[float, Any]] = []
    for ev in scn.events:
        for c, v, x in ev.sets:
            if (c, v) == (comp, var) and ev.step <= scn.n_steps:
                if ev.step == 0:
                    value = x
                else:
                    changes.append((ev.time, x))
    segs, t = [], scn.start_time
    for te, x in changes:
        if te > t:
            segs.append({"start": t, "stop": te, "v_ref": float(value)})
        t, value = te, x
    segs.append({"start": t, "stop": scn.stop_time, "v_ref": float(value)})
    return segs


def plant_parameters(
    scn: Scenario,
    interfaces: dict[str, Interface],
    variant: dict | None = None,
    names: tuple[str, ...] = ("rho", "C0", "A0"),
) -> dict | None:
    """The plant's parameters ``names`` in force for a variant (its start values after the scenario's and the
    variant's settings), from the component whose ``speed`` the metrics read; None if one is missing."""
    from .metrics import DEFAULT_COLUMNS

    comp = DEFAULT_COLUMNS["speed"].partition(".")[0]
    if comp not in scn.components or comp not in interfaces:
        return None
    values = {}
    for name in names:
        var = interfaces[comp].variables.get(name)
        value = scn.components[comp].start.get(name, var.start if var is not None else None)
        value = (variant or {}).get((comp, name), value)
        try:  # an FMU's model description gives its start values as text
            values[name] = float(value) if not isinstance(value, bool) else math.nan
        except (TypeError, ValueError):
            return None
        if not math.isfinite(values[name]):
            return None
    return values


# -- terminal output ----------------------------------------------------------------------------------
class Progress:
    """A one-line progress bar on a terminal (``\\r`` redraws); nothing on a pipe or file."""

    def __init__(self, label: str, stream: TextIO, width: int = 30):
        self.label, self.stream, self.width = label, stream, width
        self.t0 = time.perf_counter()

    def __call__(self, n: int, total: int) -> None:
        if self.stream is None:
            return
        frac = n / total
        filled = int(round(frac * self.width))
        elapsed = time.perf_counter() - self.t0
        eta = elapsed / frac * (1 - frac) if frac > 0 else 0.0
        self._put(
            f"\r{self.label:>10} [{'#' * filled}{'.' * (self.width - filled)}] {100 * frac:5.1f} %  "
            f"{elapsed:6.1f} s, {eta:5.1f} s left "
        )

    def done(self) -> None:
        if self.stream is not None:
            self._put("\n")

    def _put(self, text: str) -> None:
        try:
            self.stream.write(text)
            self.stream.flush()
        except OSError:  # the terminal is gone (closed: SIGHUP follows): the run goes on without a bar
            self.stream = None


_TABLE_ROWS = (
    ("mean_speed", "mean speed [m/s]", "{:.4f}"),
    ("speed_error", "speed error [%]", "{:+.2%}"),
    ("rise_time", "rise time [s]", "{:.2f}"),
    ("overshoot", "overshoot [%]", "{:.1%}"),
    ("settling_time", "settling time [s]", "{:.2f}"),
    ("mean_frequency", "tail-beat frequency [Hz]", "{:.3f}"),
    ("phase_lag_joint1_deg", "joint-1 lag [deg]", "{:.1f}"),
    ("amplitude_ratio_joint1", "joint-1 amplitude / reference", "{:.2f}"),
    ("M1_amplitude", "M1 amplitude [N.m]", "{:.3f}"),
    ("M2_amplitude", "M2 amplitude [N.m]", "{:.3f}"),
    ("efficiency_printed", "efficiency as printed [%]", "{:.2%}"),
    ("efficiency_positive", "efficiency, positive power [%]", "{:.2%}"),
    ("efficiency_mean_product_positive", "  mean thrust x mean speed [%]", "{:.2%}"),
    ("positive_joint_power", "positive joint power [W]", "{:.3f}"),
    ("mean_thrust_x_mean_speed", "mean thrust x mean speed [W]", "{:.4f}"),
    ("eta_tow", "tow-power efficiency [%]", "{:.2%}"),
    ("settled_at", "speed settled at [s]", "{:.2f}"),
)


def _fmt(fmt: str, v: Any) -> str:
    if v is None:
        return "-"
    s = fmt.format(v)
    return s.replace("%", "") if fmt.endswith("%}") else s


def comparison_table(summary: dict[str, Any]) -> str:
    """A plain-text table: one column per variant, rows per segment and metric, then run statistics."""
    names = list(summary["variants"])
    rows: list[list[str]] = []
    segs = summary.get("segments") or []
    for i, seg in enumerate(segs):
        rows.append(
            [f"segment {i + 1}: {seg['start']:g}-{seg['stop']:g} s, v_ref = {seg['v_ref']:g} m/s"] + [""] * len(names)
        )
        for key, label, fmt in _TABLE_ROWS:
            vals = []
            for n in names:
                m = summary["variants"][n].get("metrics") or {}
                ms = m.get("segments") or []
                vals.append(_fmt(fmt, ms[i].get(key)) if i < len(ms) else "-")
            rows.append(["  " + label] + vals)
    rows.append(["status"] + [summary["variants"][n]["status"] for n in names])
    rows.append(["steps"] + [str(summary["variants"][n]["steps"]) for n in names])
    rows.append(["wall time [s]"] + [f"{summary['variants'][n]['wall_time_s']:.2f}" for n in names])
    rows.append(["us per macro step"] + [f"{summary['variants'][n]['us_per_step']:.1f}" for n in names])
    header = [""] + names
    widths = [max(len(r[j]) for r in rows + [header]) for j in range(len(header))]
    line = lambda r: "  ".join(c.ljust(widths[0]) if j == 0 else c.rjust(widths[j]) for j, c in enumerate(r))  # noqa: E731
    return "\n".join([line(header), "  ".join("-" * w for w in widths)] + [line(r) for r in rows])


# -- the API --------------------------------------------------------------------------------------------
def run_scenario(
    path: str | Path,
    out: str | Path | None = None,
    variants: list[str] | None = None,
    stop: float | None = None,
    algorithm: str | None = None,
    quiet: bool = True,
    plots: bool = True,
    fmu_dir: Path | None = None,
    progress: bool = False,
    stream: TextIO | None = None,
    data: dict | None = None,
    step_timeout: float | None = None,
    workers: bool = False,
    tables: bool = False,
) -> Outcome:
    """Validate a scenario and run its variants.

    Parameters
    ----------
    path : str or Path
        Scenario JSON file, or an SSP archive (``.ssp``; see :func:`load`).
    out : str or Path, optional
        Output folder; default ``recording.output`` of the scenario, else ``results/<scenario name>``,
        relative to the current directory.
    variants : list of str, optional
        Run only these variants (default: all; a scenario without variants has one, ``"default"``).
    stop : float, optional
        Stop time [s] overriding ``time.stop`` (on the step grid).
    algorithm : {"jacobi", "gauss-seidel"}, optional
        Overrides ``algorithm.kind``.
    quiet : bool
        Print nothing but errors (FMU warnings and errors still go to ``<out>/<variant>.log``).
    plots : bool
        Write the PNG figures.
    fmu_dir : Path, optional
        Where our FMUs are built (default :func:`fmus.build.default_out_dir`).
    progress : bool
        Draw a progress bar on ``stream``.
    stream : file, optional
        Terminal output (default ``sys.stderr``).
    data : dict, optional
        Scenario content already parsed (``path`` then names it and anchors relative FMU paths).
    step_timeout : float, optional
        Bound on every FMU call [s], overriding ``algorithm.step_timeout`` (docs/reliability.md).
    workers : bool
        Run every FMU component in a worker process (as ``"worker": true`` does for one).
    tables : bool
        Also keep every recorded value in memory, in ``Outcome.tables`` (about 0.5 KB per macro step for
        steady.json). Off by default: the metrics and plots are computed from the CSV files in chunks
        (:mod:`cosim.streamed`), so memory does not grow with the run's length.

    Returns
    -------
    Outcome
        Summary, per-variant results, and (with ``tables``) the in-memory tables.

    Raises
    ------
    FileNotFoundError, ScenarioError
        Missing or invalid scenario (nothing is run).
    """
    stream = stream or sys.stderr
    scn, interfaces = load(path, fmu_dir=fmu_dir, data=data, out=out)
    problems = apply_options(
        scn, variants=variants, stop=stop, algorithm=algorithm, step_timeout=step_timeout, workers=workers
    )
    if problems:
        raise ScenarioError(scn.source, problems)
    all_variants = scn.variants or {DEFAULT_VARIANT: {}}
    chosen = variants or list(all_variants)

    out_dir = Path(out) if out is not None else scn.output
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:  # checked by validate(); the file system may have changed since
        raise ScenarioError(
            scn.source,
            [
                Problem(
                    "--out" if out is not None else "recording.output", f"{out_dir} cannot be created: {exc.strerror}"
                )
            ],
        ) from None
    summary: dict[str, Any] = {
        "scenario": str(scn.path),
        "description": scn.description,
        "time": {"start": scn.start_time, "stop": scn.stop_time, "step": scn.step, "steps": scn.n_steps},
        "algorithm": scn.algorithm,
        "segments": None,
        "variants": {},
        "host": {"python": platform.python_version(), "machine": platform.machine()},
    }
    outcome = Outcome(scn, out_dir, summary)
    all_segments: list[dict] = []
    rows: dict[str, int] = {}  # rows written per variant
    for vname in chosen:
        overrides = all_variants[vname]
        system = build_system(scn, interfaces, overrides)
        segments = segments_of(scn, interfaces, overrides)
        all_segments = all_segments or segments
        csv_path = out_dir / f"{vname}.csv"
        log_path = out_dir / f"{vname}.log"
        table = TableRecorder() if tables else None
        csv = CsvRecorder(csv_path)
        bar = Progress(vname, stream) if progress and not quiet else None
        try:
            log_file = open(log_path, "w", encoding="utf-8")
        except OSError as exc:
            raise _recording_failed(RecordingError(log_path, os_reason(exc)), summary, out_dir, vname, csv) from None
        log_failure: list[OSError] = []
        try:

            def sink(instance: str, status: str, message: str, _f=log_file, _failure=log_failure, _v=vname) -> None:
                # called from inside an FMU (a ctypes callback): never raise
                if not _failure:
                    try:
                        _f.write(f"{instance} [{status}] {message}\n")
                        _f.flush()
                    except OSError as exc:
                        _failure.append(exc)
                if not quiet and status not in ("ok", "pending"):
                    try:
                        stream.write(f"{_v}: {instance} [{status}] {message}\n")
                    except OSError:  # the terminal is gone
                        pass

            def abandon(status: str, message: str, _f=log_file, _csv=csv, _v=vname, _log=log_path) -> None:
                # from the watchdog: a call in this process is stuck; the process ends after this
                _csv.close()
                _f.flush()
                summary["variants"][_v] = {
                    "status": status,
                    "error": message,
                    "steps": max(_csv.rows - 1, 0),
                    "csv": _csv.path.name,
                    "log": _log.name,
                }
                _write_json(out_dir / "summary.json", summary)
                stream.write(
                    f"error: variant {_v}: {message}; the rows computed so far are in {_csv.path.name}, "
                    "and the process ends\n"
                )
                stream.flush()

            try:
                result = simulate(
                    system, [csv] + ([table] if table is not None else []), log=sink, progress=bar, on_abandon=abandon
                )
            except RecordingError as exc:
                raise _recording_failed(exc, summary, out_dir, vname, csv) from None
            except KeyboardInterrupt as exc:
                summary["variants"][vname] = {
                    "status": "interrupted",
                    "steps": max(csv.rows - 1, 0),
                    "csv": csv_path.name,
                    "log": log_path.name,
                }
                if exc.args and " while component " in str(exc):  # the watchdog's: names the stuck call
                    summary["variants"][vname]["error"] = str(exc)
                try:
                    _write_json(out_dir / "summary.json", summary)
                except OSError as exc2:  # said in main()'s message
                    exc.summary_error = os_reason(exc2)
                raise
            finally:
                csv.close()
                if bar is not None:
                    bar.done()
        finally:
            try:
                log_file.close()
            except OSError as exc:  # a last buffered message that cannot be written
                log_failure.append(exc)
        entry: dict[str, Any] = {
            "overrides": {f"{c}.{v}": x for (c, v), x in overrides.items()},
            "csv": csv_path.name,
            "log": log_path.name,
        }
        summary["variants"][vname] = entry
        entry.update(
            {
                "status": result.status,
                "error": result.error,
                "note": result.note,
                "steps": result.steps,
                "end_time": result.end_time,
                "wall_time_s": result.wall_time,
                "us_per_step": result.us_per_step,
            }
        )
        outcome.results[vname] = result
        rows[vname] = csv.rows
        if table is not None:
            outcome.tables[vname] = table.table()
        entry["metrics"] = None
        if segments and result.steps > 0:
            try:
                from .streamed import metrics_from_csv
            except ImportError as exc:  # the metrics are optional for a run
                entry["metrics_error"] = f"cosim.metrics unavailable: {exc}"
            else:  # from the CSV in chunks, not from a copy of every value in memory
                entry["metrics"] = metrics_from_csv(
                    csv_path, segments, head_drag=plant_parameters(scn, interfaces, overrides)
                )
        summary["segments"] = all_segments
        if log_failure:
            raise _recording_failed(RecordingError(log_path, os_reason(log_failure[0])), summary, out_dir, vname, csv)
        _write_summary(out_dir, summary)
        if result.status == "terminated" and not quiet:
            stream.write(f"variant {vname}: {result.note}\n")
        elif result.status not in ("ok", "terminated"):
            stream.write(f"error: variant {vname}: {result.error}\n")
        if result.status == "timeout":  # a stuck component would most likely hang the next variant too
            break
    if plots and all_segments is not None and any(r.steps > 0 for r in outcome.results.values()):
        try:
            from .plots import plot_csvs
        except ImportError as exc:
            summary["plots_error"] = f"cosim.plots unavailable: {exc}"
        else:
            drawn = [v for v in outcome.results if rows.get(v, 0) > 1]
            try:
                outcome.plots = list(
                    plot_csvs(
                        {v: out_dir / f"{v}.csv" for v in drawn},
                        out_dir,
                        all_segments,
                        metrics={v: summary["variants"][v].get("metrics") for v in drawn},
                    )
                )
            except OSError as exc:  # a figure that cannot be written: the summary says so, the run fails
                failure = RecordingError(exc.filename or out_dir, os_reason(exc))
                summary["plots_error"] = str(failure)
                try:
                    _write_json(out_dir / "summary.json", summary)
                except OSError as exc2:
                    failure.summary_error = os_reason(exc2)
                raise failure from None
            summary["plots"] = [p.name for p in outcome.plots]
        _write_summary(out_dir, summary)
    return outcome


def _recording_failed(
    exc: RecordingError, summary: dict[str, Any], out_dir: Path, vname: str, csv: CsvRecorder
) -> RecordingError:
    """``exc``, after marking the variant failed in the summary and writing that where it can be."""
    summary["variants"][vname] = {
        "status": "failed",
        "error": str(exc),
        "steps": max(csv.rows - 1, 0),
        "csv": csv.path.name,
        "log": f"{vname}.log",
    }
    try:
        _write_json(out_dir / "summary.json", summary)
    except OSError as exc2:
        exc.summary_error = os_reason(exc2)
    return exc


def _write_summary(out_dir: Path, summary: dict[str, Any]) -> None:
    try:
        _write_json(out_dir / "summary.json", summary)
    except OSError as exc:
        raise RecordingError(out_dir / "summary.json", os_reason(exc)) from None


def apply_options(
    scn: Scenario,
    variants: list[str] | None = None,
    stop: float | None = None,
    algorithm: str | None = None,
    step_timeout: float | None = None,
    workers: bool = False,
) -> list[Problem]:
    """Check the command-line overrides against a validated scenario and apply the valid ones to it.

    Returns the problems, each at its option (``--stop``, ``--algorithm``, ``--variant``). ``stop`` [s] must
    be on the step grid after the start, within the limits of :func:`cosim.scenario.time_grid_problems`.
    """
    problems: list[Problem] = []
    if stop is not None:
        stop = float(stop)
        grid = (
            time_grid_problems(scn.start_time, stop, scn.step, "--stop", "--stop")
            if math.isfinite(stop) and stop > scn.start_time
            else []
        )
        n = _step_of(stop, scn.start_time, scn.step) if math.isfinite(stop) and not grid else None
        if not math.isfinite(stop):
            problems.append(Problem("--stop", f"expected a finite time [s], got {stop!r}"))
        elif grid:
            problems += grid
        elif n is None or n < 1:
            problems.append(
                Problem("--stop", f"{stop!r} s is not on the step grid start + n * {scn.step!r} s after the start")
            )
        else:
            bad = [c.name for c in scn.components.values() if n % c.step_multiple]
            if bad:
                problems.append(Problem("--stop", f"{n} steps are not a whole number of the steps of {', '.join(bad)}"))
            scn.n_steps, scn.stop_time = n, scn.start_time + n * scn.step
    if algorithm is not None:
        if algorithm not in ("jacobi", "gauss-seidel"):
            problems.append(Problem("--algorithm", f"expected jacobi or gauss-seidel, got {algorithm!r}"))
        scn.algorithm = algorithm
    all_variants = scn.variants or {DEFAULT_VARIANT: {}}
    for v in variants or []:
        if v not in all_variants:
            problems.append(Problem("--variant", f"no variant {v!r}; the scenario has {', '.join(all_variants)}"))
    if step_timeout is not None:
        value, problem = step_timeout_problem(step_timeout, "--step-timeout")
        if problem:
            problems.append(problem)
        else:
            scn.step_timeout = value
    if workers:
        for c in scn.components.values():
            c.worker = c.model is None
    repeated = sorted({v for v in variants or [] if (variants or []).count(v) > 1})
    if repeated:
        problems.append(
            Problem("--variant", f"{', '.join(map(repr, repeated))} given more than once; each variant runs once")
        )
    return problems


def _jsonable(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _jsonable(obj.tolist())
    if isinstance(obj, (np.floating, float)):
        return float(obj) if math.isfinite(obj) else None
    if isinstance(obj, np.integer):
        return int(obj)
    return obj


def _write_json(path: Path, obj: Any) -> None:
    tmp = path.with_suffix(".json.partial")
    try:
        tmp.write_text(json.dumps(_jsonable(obj), indent=2) + "\n", encoding="utf-8")
        tmp.replace(path)  # a reader never sees half a summary
    except OSError:
        try:  # a full disk: the previous summary stays, without a partial one beside it
            tmp.unlink(missing_ok=True)
        except OSError:
            pass
        raise


# -- the CLI --------------------------------------------------------------------------------------------
class _UsageError(Exception):
    """A malformed command line (argparse's message)."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one line and exit status 2 from main(), not usage text and SystemExit
        raise _UsageError(message)


def _parser() -> argparse.ArgumentParser:
    p = _Parser(prog="python -m cosim.master", description="Run a co-simulation scenario (docs/master.md).")
    p.add_argument(
        "scenario", type=Path, help="scenario JSON file (e.g. steady.json) or SSP archive (.ssp, docs/ssp.md)"
    )
    p.add_argument(
        "--out",
        type=Path,
        default=None,
        help="output folder (default: recording.output, else results/<scenario name>; relative to the current folder)",
    )
    p.add_argument(
        "--variant", action="append", default=None, metavar="NAME", help="run only this variant (repeatable)"
    )
    p.add_argument("--stop", type=float, default=None, metavar="T", help="stop time [s] instead of time.stop")
    p.add_argument("--algorithm", choices=("jacobi", "gauss-seidel"), default=None, help="override algorithm.kind")
    p.add_argument("--fmu-dir", type=Path, default=None, help="where our FMUs are built (default: build/fmus)")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG figures")
    p.add_argument("--check", action="store_true", help="validate the scenario (both passes) and exit")
    p.add_argument("--quiet", action="store_true", help="print errors only")
    p.add_argument(
        "--step-timeout",
        type=float,
        default=None,
        metavar="S",
        help="bound on every FMU call [s] instead of algorithm.step_timeout (default 60)",
    )
    p.add_argument("--workers", action="store_true", help="run every FMU in a worker process (docs/reliability.md)")
    return p


class Terminated(KeyboardInterrupt):
    """Raised in the main thread by :func:`main`'s SIGTERM handler: the run stops as on Ctrl-C."""

    signal_name, verb, exit_status = "SIGTERM", "terminated", 143


class HungUp(Terminated):
    """Raised by :func:`main`'s SIGHUP handler (the terminal was closed): handled as SIGTERM, exit status 129."""

    signal_name, verb, exit_status = "SIGHUP", "hung up", 129


#: For the watchdog (cosim.watchdog.listen_to_signals): per signal that main() handles, the exception that a run
#: stuck in a call ends with (from a message naming the call), the signal's name and the exit status.
_STUCK_EXITS = {
    signal.SIGINT: (KeyboardInterrupt, "SIGINT", 130),
    signal.SIGTERM: (Terminated, "SIGTERM", 143),
    signal.SIGHUP: (HungUp, "SIGHUP", 129),
}


def _on_signal(signum: int, frame: Any) -> None:
    # raised between macro steps during a run (cosim.algorithm.StopRequest), at once otherwise
    STOP.request({signal.SIGTERM: Terminated, signal.SIGHUP: HungUp}.get(signum, KeyboardInterrupt)())


def _say(stream: TextIO, line: str) -> None:
    """Print ``line``; a terminal that is gone (after SIGHUP: EIO) changes nothing about the exit status."""
    try:
        print(line, file=stream)
        stream.flush()
    except (OSError, ValueError):
        pass


def _stopped(exc: KeyboardInterrupt) -> str:
    """The one line for a run stopped by a signal."""
    what = f"{exc.verb} ({exc.signal_name})" if isinstance(exc, Terminated) else "interrupted"
    line = f"error: {what}; the rows computed so far are in the CSV files"
    if getattr(exc, "recording_error", None):  # the last rows could not be written
        line += f"; but {exc.recording_error}"
    if getattr(exc, "summary_error", None):
        line += f"; summary.json not written: {exc.summary_error}"
    return line


def main(argv: list[str] | None = None) -> int:
    """Command line entry point; returns the exit status.

    0 ok (also when a component ended the simulation itself), 1 run failed, 2 bad scenario, 130 interrupted
    (``KeyboardInterrupt``: Ctrl-C), 143 terminated
    (SIGTERM, 128 + 15), 129 hung up (SIGHUP, 128 + 1). While it runs in the main thread, SIGTERM raises
    :class:`Terminated` (a ``KeyboardInterrupt``), SIGHUP (unless ignored, as under ``nohup``) :class:`HungUp`
    (a :class:`Terminated`), and SIGINT (unless ignored) a ``KeyboardInterrupt``; during a run they are raised
    at the next macro-step boundary, never inside an FMU (see :class:`cosim.algorithm.StopRequest`), so a
    terminated run keeps its rows and summary as an interrupted one does. A second signal before that
    boundary is deferred too. A call that has been stuck for :data:`cosim.watchdog.GRACE` seconds when a signal
    arrives, or that exceeds the step timeout, is ended by the watchdog (docs/reliability.md): a worker
    process is killed; in this process, the rows and the summary are written and the process ends with the
    signal's status (timeout: 1). The previous handlers are restored on return.
    """
    try:
        args = _parser().parse_args(argv)
    except _UsageError as exc:
        print(f"error: {one_line(str(exc))} (see python -m cosim.master --help)", file=sys.stderr)
        return 2
    previous: dict[int, Any] = {}
    if threading.current_thread() is threading.main_thread():
        for signum in (signal.SIGTERM, signal.SIGINT, signal.SIGHUP):
            old = signal.getsignal(signum)
            if signum != signal.SIGTERM and old in (signal.SIG_IGN, None):
                continue  # e.g. a background job (Ctrl-C is not for it), nohup (a hang-up is not)
            previous[signum] = old
            signal.signal(signum, _on_signal)
    undo = listen_to_signals({s: _STUCK_EXITS[s] for s in previous if s in _STUCK_EXITS}) if previous else None
    try:
        return _main(args)
    except Terminated as exc:  # arrived outside _main's own handling (e.g. while it printed)
        _say(sys.stderr, _stopped(exc))
        return exc.exit_status
    finally:
        if undo is not None:
            undo()
        for signum, old in previous.items():
            signal.signal(signum, old)


def _main(args: argparse.Namespace) -> int:
    err = sys.stderr
    from fmus.build import BuildError

    try:
        if args.check:
            scn, _ = load(args.scenario, fmu_dir=args.fmu_dir, out=args.out)
            problems = apply_options(
                scn,
                variants=args.variant,
                stop=args.stop,
                algorithm=args.algorithm,
                step_timeout=args.step_timeout,
                workers=args.workers,
            )
            if problems:
                raise ScenarioError(scn.source, problems)
            if not args.quiet:
                print(f"{args.scenario}: valid", file=err)
            return 0
        outcome = run_scenario(
            args.scenario,
            out=args.out,
            variants=args.variant,
            stop=args.stop,
            algorithm=args.algorithm,
            quiet=args.quiet,
            plots=not args.no_plots,
            fmu_dir=args.fmu_dir,
            progress=err.isatty(),
            stream=err,
            step_timeout=args.step_timeout,
            workers=args.workers,
        )
    except (FileNotFoundError, ScenarioError, BuildError) as exc:
        return report_input_error(exc, err)
    except RecordingError as exc:  # writing results failed after the checks (a full disk, a folder removed meanwhile)
        _say(err, f"error: {one_line(str(exc))}")
        return 1
    except OSError as exc:
        _say(err, f"error: {one_line(str(exc))}")
        return 1
    except Terminated as exc:
        _say(err, _stopped(exc))
        return exc.exit_status
    except KeyboardInterrupt as exc:
        _say(err, _stopped(exc))
        return 130
    if not args.quiet:
        print(comparison_table(outcome.summary))
        print(
            f"\nresults in {outcome.out_dir}/: "
            + ", ".join([f"{v}.csv" for v in outcome.results] + ["summary.json"] + [p.name for p in outcome.plots])
        )
    return 0 if outcome.ok else 1


if __name__ == "__main__":
    sys.exit(main())
