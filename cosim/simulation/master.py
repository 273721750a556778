"""The co-simulation master's command line: ``python -m cosim.master SCENARIO.json [options]``.

A thin CLI over :func:`cosim.simulation.run.run_scenario` (re-exported here with
:class:`~cosim.simulation.run.Outcome`): it parses
the options, runs the scenario (or only validates it, ``--check``), prints the comparison table
(:func:`cosim.analysis.report.comparison_table`) and turns every way a run can end into one line and an exit status.

Exit status (:class:`cosim.console.cli.Exit`, the same for every tool): 0 all variants ran (to the stop time, or,
status ``terminated``, to where a component ended the simulation itself); 1 a run failed (a component error, a
call beyond the step timeout, a build error, results that cannot be written); 2 the scenario is invalid or
missing, or the command line is (every problem on its own line, no traceback); 130 interrupted (Ctrl-C,
SIGINT); 143 terminated (SIGTERM); 129 hung up (SIGHUP, a closed terminal; ignored under ``nohup``). An
interrupted, terminated or hung-up run keeps the rows it computed and its summary. ``robofish run`` is the same
command (:mod:`cosim.console.cli`).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import TextIO

from ..analysis.report import comparison_table
from ..console.cli import STUCK_EXITS, Exit, HungUp, Parser, Terminated, command, exit_status, stop_on_signals
from ..inputs.scenario import ScenarioError, one_line, report_input_error
from ..stepping.recorder import RecordingError
from .run import Outcome, run_scenario
from .system import apply_options, load

__all__ = ["HungUp", "Outcome", "STUCK_EXITS", "Terminated", "main", "run_scenario"]


def _parser() -> argparse.ArgumentParser:
    p = Parser(prog="python -m cosim.master", description="Run a co-simulation scenario (docs/master.md).")
    p.add_argument(
        "scenario", type=Path, help="scenario JSON file (e.g. steady.json) or SSP archive (.ssp, docs/ssp.md)"
    )
    p.add_argument(
        "--out",
        type=Path,
        default=None,
        help="output folder (default: recording.output, else results/<scenario name>, with --variant or --stop "
        "results/<scenario name>_<variants>_to<T>s; relative to the current folder)",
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


@command
def main(argv: list[str] | None = None) -> int:
    """Command line entry point; returns the exit status.

    0 ok (also when a component ended the simulation itself), 1 run failed, 2 bad scenario, 130 interrupted
    (``KeyboardInterrupt``: Ctrl-C), 143 terminated
    (SIGTERM, 128 + 15), 129 hung up (SIGHUP, 128 + 1). While it runs in the main thread, SIGTERM raises
    :class:`Terminated` (a ``KeyboardInterrupt``), SIGHUP (unless ignored, as under ``nohup``) :class:`HungUp`
    (a :class:`Terminated`), and SIGINT (unless ignored) a ``KeyboardInterrupt``; during a run they are raised
    at the next macro-step boundary, never inside an FMU (see :class:`cosim.stepping.algorithm.StopRequest`), so a
    terminated run keeps its rows and summary as an interrupted one does. A second signal before that
    boundary is deferred too. A call that has been stuck for :data:`cosim.components.watchdog.GRACE` seconds when a
    signal
    arrives, or that exceeds the step timeout, is ended by the watchdog (docs/reliability.md): a worker
    process is killed; in this process, the rows and the summary are written and the process ends with the
    signal's status (timeout: 1). The previous handlers are restored on return.
    """
    args = _parser().parse_args(argv)
    with stop_on_signals(hang_up=True, watchdog=True):
        try:
            return _main(args)
        except Terminated as exc:  # arrived outside _main's own handling (e.g. while it printed)
            _say(sys.stderr, _stopped(exc))
            return exc.exit_status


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
            return Exit.OK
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
        return Exit.FAILED
    except OSError as exc:
        _say(err, f"error: {one_line(str(exc))}")
        return Exit.FAILED
    except KeyboardInterrupt as exc:  # Ctrl-C, or a signal stop_on_signals handles
        _say(err, _stopped(exc))
        return exit_status(exc)
    if not args.quiet:
        print(comparison_table(outcome.summary))
        print(
            f"\nresults in {outcome.out_dir}/: "
            + ", ".join([f"{v}.csv" for v in outcome.results] + ["summary.json"] + [p.name for p in outcome.plots])
        )
    return Exit.OK if outcome.ok else Exit.FAILED


if __name__ == "__main__":
    sys.exit(main())
