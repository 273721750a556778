"""The importable API: :func:`run_scenario` validates a scenario, runs its variants and writes their results.

Every variant's rows stream to ``<out>/<variant>.csv`` (:mod:`cosim.stepping.recorder`) and its FMU messages to
``<variant>.log``; ``summary.json`` (:mod:`cosim.analysis.report`) holds the metrics per set-point segment
(:mod:`cosim.analysis.streamed`), how each run ended and the provenance; the figures come from
:mod:`cosim.analysis.plots`.
:mod:`cosim.simulation.master` is the command line over it (and re-exports :func:`run_scenario` and :class:`Outcome`).
"""

from __future__ import annotations

import functools
import platform
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from ..analysis import report
from ..analysis.report import SCHEMA_VERSION, Progress, provenance, write_summary
from ..inputs.scenario import Problem, Scenario, ScenarioError
from ..stepping.algorithm import RunResult, simulate
from ..stepping.folder_lock import FolderBusy, hold, releasing
from ..stepping.recorder import CsvRecorder, RecordingError, TableRecorder, os_reason
from .system import DEFAULT_VARIANT, apply_options, build_system, load, plant_parameters, segments_of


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


def _run_scenario(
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
        relative to the current directory; the latter followed by what was run for some variants or a
        shortened run (:func:`part_output`: ``results/steady_VMM_to5s``).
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
        (:mod:`cosim.analysis.streamed`), so memory does not grow with the run's length.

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
    out_dir = _output_folder(scn, out, variants, list(all_variants), stop)
    summary: dict[str, Any] = {
        "schema_version": SCHEMA_VERSION,
        "scenario": str(scn.path),
        "description": scn.description,
        "time": {"start": scn.start_time, "stop": scn.stop_time, "step": scn.step_size, "steps": scn.n_steps},
        "algorithm": scn.algorithm,
        "segments": None,
        "variants": {},
        "host": {"python": platform.python_version(), "machine": platform.machine()},
        "provenance": provenance(scn.path, interfaces, data),
    }
    report.shareable(summary, out_dir)  # paths relative to the output folder: no machine's folders in it
    outcome = Outcome(scn, out_dir, summary)
    all_segments: list[dict] = []
    rows: dict[str, int] = {}  # rows written per variant
    terminal = _Terminal(stream, quiet, progress)
    for vname in variants or list(all_variants):
        overrides = all_variants[vname]
        segments = segments_of(scn, interfaces, overrides)
        all_segments = all_segments or segments
        result = _run_variant(outcome, interfaces, vname, overrides, segments, all_segments, rows, tables, terminal)
        if result.status == "timeout":  # a stuck component would most likely hang the next variant too
            break
    if plots and all_segments is not None and any(r.steps > 0 for r in outcome.results.values()):
        _plot_variants(outcome, all_segments, rows)
        write_summary(out_dir, summary)
    return outcome


@dataclass(frozen=True)
class _Terminal:
    """Where a run talks: the stream, whether it prints only errors, whether it draws a progress bar."""

    stream: TextIO
    quiet: bool
    progress: bool


def _output_folder(
    scn: Scenario, out: str | Path | None, variants: list[str] | None, all_variants: list[str], stop: float | None
) -> Path:
    """The run's output folder, created and held (:func:`_claim`): ``out``, else the scenario's (the default
    one followed by what was run, :func:`part_output`)."""
    out_dir = Path(out) if out is not None else scn.output
    if out is None and scn.output == Path("results") / Path(scn.path).stem:  # the default folder, not one named
        out_dir = part_output(scn.output, variants, all_variants, stop)
    where = "--out" if out is not None else "recording.output"
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:  # checked by validate(); the file system may have changed since
        raise ScenarioError(scn.source, [Problem(where, f"{out_dir} cannot be created: {exc.strerror}")]) from None
    _claim(out_dir, where, scn.source)
    return out_dir


def _run_variant(
    outcome: Outcome,
    interfaces: dict,
    vname: str,
    overrides: dict,
    segments: list[dict],
    all_segments: list[dict],
    rows: dict[str, int],
    tables: bool,
    terminal: _Terminal,
) -> RunResult:
    """Run one variant into ``<out>/<variant>.csv`` (its FMUs' messages into ``<variant>.log``), its entry
    and metrics into the summary, written after it; a failure to record raises :class:`RecordingError`."""
    scn, out_dir, summary, stream = outcome.scenario, outcome.out_dir, outcome.summary, terminal.stream
    system = build_system(scn, interfaces, overrides)
    csv_path, log_path = out_dir / f"{vname}.csv", out_dir / f"{vname}.log"
    table = TableRecorder() if tables else None
    csv = CsvRecorder(csv_path)
    bar = Progress(vname, stream) if terminal.progress and not terminal.quiet else None
    try:
        log_file = open(log_path, "w", encoding="utf-8")
    except OSError as exc:
        raise _recording_failed(RecordingError(log_path, os_reason(exc)), summary, out_dir, vname, csv) from None
    log_failure: list[OSError] = []
    try:
        sink = functools.partial(_log_line, log_file, log_failure, vname, terminal)
        abandon = functools.partial(_abandon, outcome, log_file, csv, vname, log_path, stream)
        try:
            observers = [csv] + ([table] if table is not None else [])
            result = simulate(system, observers, log=sink, progress=bar, on_abandon=abandon)
        except RecordingError as exc:
            raise _recording_failed(exc, summary, out_dir, vname, csv) from None
        except KeyboardInterrupt as exc:
            _note_interrupted(exc, outcome, vname, csv, log_path)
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
    if not log_failure and _is_empty(log_path):  # no FMU said anything: no empty file beside the CSV
        log_path.unlink(missing_ok=True)
    entry = summary["variants"][vname] = _variant_entry(overrides, csv_path, log_path, result)
    outcome.results[vname] = result
    rows[vname] = csv.rows
    if table is not None:
        outcome.tables[vname] = table.table()
    if segments and result.steps > 0:
        _add_metrics(entry, csv_path, segments, plant_parameters(scn, interfaces, overrides))
    summary["segments"] = all_segments
    if log_failure:
        raise _recording_failed(RecordingError(log_path, os_reason(log_failure[0])), summary, out_dir, vname, csv)
    write_summary(out_dir, summary)
    if result.status == "terminated" and not terminal.quiet:
        stream.write(f"variant {vname}: {result.note}\n")
    elif result.status not in ("ok", "terminated"):
        stream.write(f"error: variant {vname}: {result.error}\n")
    return result


def _log_line(
    log_file, failure: list, vname: str, terminal: _Terminal, instance: str, status: str, message: str
) -> None:
    """An FMU's log message into the variant's log (and, not quiet, its warnings and errors on the terminal).

    Called from inside an FMU (a ctypes callback): never raises; a failed write is kept in ``failure``.
    """
    if not failure:
        try:
            log_file.write(f"{instance} [{status}] {message}\n")
            log_file.flush()
        except OSError as exc:
            failure.append(exc)
    if not terminal.quiet and status not in ("ok", "pending"):
        try:
            terminal.stream.write(f"{vname}: {instance} [{status}] {message}\n")
        except OSError:  # the terminal is gone
            pass


def _abandon(
    outcome: Outcome, log_file, csv: CsvRecorder, vname: str, log_path: Path, stream: TextIO, status: str, message: str
) -> None:
    """From the watchdog, a call in this process stuck: the rows and the summary kept; the process ends after."""
    csv.close()
    log_file.flush()
    outcome.summary["variants"][vname] = {
        "status": status,
        "error": message,
        "steps": max(csv.rows - 1, 0),
        "csv": csv.path.name,
        "log": log_path.name,
    }
    report.write_json(outcome.out_dir / "summary.json", outcome.summary)
    stream.write(
        f"error: variant {vname}: {message}; the rows computed so far are in {csv.path.name}, and the process ends\n"
    )
    stream.flush()


def _note_interrupted(exc: KeyboardInterrupt, outcome: Outcome, vname: str, csv: CsvRecorder, log_path: Path) -> None:
    """The summary of a variant stopped by a signal (or the watchdog, whose message names the stuck call)."""
    summary = outcome.summary
    summary["variants"][vname] = {
        "status": "interrupted",
        "steps": max(csv.rows - 1, 0),
        "csv": csv.path.name,
        "log": log_path.name,
    }
    if exc.args and " while component " in str(exc):  # the watchdog's: names the stuck call
        summary["variants"][vname]["error"] = str(exc)
    try:
        report.write_json(outcome.out_dir / "summary.json", summary)
    except OSError as exc2:  # said in main()'s message
        exc.summary_error = os_reason(exc2)


def _variant_entry(overrides: dict, csv_path: Path, log_path: Path, result: RunResult) -> dict[str, Any]:
    """A finished variant's entry of the summary (its metrics added after)."""
    return {
        "overrides": {f"{c}.{v}": x for (c, v), x in overrides.items()},
        "csv": csv_path.name,
        "log": log_path.name if log_path.exists() else None,
        "status": result.status,
        "error": result.error,
        "note": result.note,
        "steps": result.steps,
        "end_time": result.end_time,
        "wall_time_s": result.wall_time,
        "us_per_step": result.us_per_step,
        "metrics": None,
    }


def _add_metrics(entry: dict, csv_path: Path, segments: list[dict], head_drag: dict | None) -> None:
    """The variant's metrics, from its CSV in chunks (not from a copy of every value in memory)."""
    try:
        from ..analysis.streamed import metrics_from_csv
    except ImportError as exc:  # the metrics are optional for a run
        entry["metrics_error"] = f"cosim.metrics unavailable: {exc}"
    else:
        entry["metrics"] = metrics_from_csv(csv_path, segments, head_drag=head_drag)


def _plot_variants(outcome: Outcome, all_segments: list[dict], rows: dict[str, int]) -> None:
    """The figures of the variants with rows; a figure that cannot be written fails the run, said in the summary."""
    out_dir, summary = outcome.out_dir, outcome.summary
    try:
        from ..analysis.plots import plot_csvs
    except ImportError as exc:
        summary["plots_error"] = f"cosim.plots unavailable: {exc}"
        return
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
            report.write_json(out_dir / "summary.json", summary)
        except OSError as exc2:
            failure.summary_error = os_reason(exc2)
        raise failure from None
    summary["plots"] = [p.name for p in outcome.plots]


def _claim(out_dir: Path, where: str, source: str) -> None:
    """Hold the output folder for this run (docs/reliability.md): one writer per folder."""
    try:
        hold(out_dir)
    except FolderBusy as exc:
        raise ScenarioError(source, [Problem(where, str(exc))]) from None


@functools.wraps(_run_scenario)
def run_scenario(*args: Any, **kwargs: Any) -> Outcome:
    with releasing():  # the output folder's lock, whatever happens
        return _run_scenario(*args, **kwargs)


def part_output(folder: Path, variants: list[str] | None, every: list[str], stop: float | None) -> Path:
    """The default output folder of a run of some variants or of a shortened run: the scenario's, its name
    followed by what was run (``results/steady_VMM_to5s``), so that it never shares a folder with the full run.

    Parameters
    ----------
    folder : Path
        The scenario's output folder (``recording.output``, else ``results/<scenario name>``).
    variants : list of str or None
        The variants asked for (None: all).
    every : list of str
        All the scenario's variants.
    stop : float or None
        The stop time asked for [s] (None: the scenario's).
    """
    parts = []
    if variants and sorted(set(variants)) != sorted(every):
        parts.append("+".join(variants))
    if stop is not None:
        parts.append(f"to{stop:g}s")
    return folder.with_name("_".join([folder.name, *parts])) if parts else folder


def _is_empty(path: Path) -> bool:
    try:
        return path.stat().st_size == 0
    except OSError:
        return False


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
        report.write_json(out_dir / "summary.json", summary)
    except OSError as exc2:
        exc.summary_error = os_reason(exc2)
    return exc
