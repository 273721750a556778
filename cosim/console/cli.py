"""One command line for every tool: ``robofish COMMAND``, one parser, one signal handler, one exit-status table.

Each tool keeps its ``python -m`` form (``python -m cosim.master steady.json`` is ``robofish run steady.json``)
and its importable ``main(argv=None) -> int``; this module is what they share:

- :class:`Parser`: argparse whose malformed command line is one ``error:`` line and exit status 2 (no usage
  text, no ``SystemExit`` out of ``main``); :func:`command` turns the :class:`UsageError` into that line;
- :func:`stop_on_signals`: SIGTERM, SIGINT and SIGHUP raised as exceptions between macro steps, never inside an
  FMU (through :data:`cosim.stepping.algorithm.STOP`), so a stopped run keeps its rows;
- :class:`Exit`: the exit statuses, the same for every tool;
- :func:`add_output_options` and :func:`output_path`: ``--out`` or ``--update-committed`` (the tracked results a
  tool ships), the same options and refusals in every tool that writes committed results;
- :func:`main`: the ``robofish`` console script (``[project.scripts]`` in pyproject.toml), which runs the
  tool named by :data:`COMMANDS` with the rest of the command line.

docs/cli.md lists the commands and the exit statuses.
"""

from __future__ import annotations

import argparse
import contextlib
import enum
import functools
import importlib
import signal
import sys
import threading
from pathlib import Path
from typing import Any, Callable, Iterator


class Exit(enum.IntEnum):
    """Exit status of every tool (docs/cli.md)."""

    OK = 0  #: done (a run that a component ended itself included)
    FAILED = 1  #: a run, a point or a build failed; results that cannot be written
    BAD_INPUT = 2  #: a bad command line, a missing or invalid input file (one line per problem)
    HUNG_UP = 129  #: SIGHUP, 128 + 1 (a closed terminal)
    INTERRUPTED = 130  #: SIGINT, 128 + 2 (Ctrl-C)
    TERMINATED = 143  #: SIGTERM, 128 + 15


#: ``robofish COMMAND``: (module whose ``main(argv)`` it runs, one line on what it does).
COMMANDS: dict[str, tuple[str, str]] = {
    "run": ("cosim.master", "run a scenario (.json or .ssp), or validate it with --check"),
    "sweep": ("cosim.sweep", "a parameter sweep over a scenario on dask workers"),
    "study": ("cosim.study", "the paper's Section 4 reproduced (sweeps, tables, figures)"),
    "gait-map": ("cosim.gait_map", "efficiency map of the gait shape"),
    "animate": ("cosim.animate", "a recorded run as a GIF"),
    "engines": ("cosim.engines", "an exported .ssp run in libcosim or ECOS"),
    "ssp": ("cosim.ssp", "a scenario variant exported as an SSP 1.0 archive"),
    "bench": ("cosim.bench", "speed and memory against the models and other engines"),
    "build": ("fmus.build", "build (or refresh) the FMUs"),
    "robot-table": ("cosim.robot_table", "re-measure the controller's gait table on the plant"),
    "doc-tables": ("cosim.doc_tables", "the docs' interface and parameter tables, from the models"),
}
#: Other names of a command.
ALIASES = {"master": "run"}

_invoked_as: str | None = None  # "robofish run" while main() runs a command: the tool's parser takes it as prog


class UsageError(Exception):
    """A malformed command line (argparse's message, with the ``--help`` hint)."""


class Parser(argparse.ArgumentParser):
    """The parser of every tool: a malformed command line raises :class:`UsageError` (see :func:`command`).

    Run through ``robofish``, its ``prog`` is the command's name there (``robofish run``), whatever the tool
    passed (``python -m cosim.master``); sub-parsers are of this class too.
    """

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        if _invoked_as is not None and not args:
            kwargs["prog"] = _invoked_as
        super().__init__(*args, **kwargs)

    def add_subparsers(self, **kwargs: Any) -> Any:
        kwargs.setdefault("parser_class", _SubParser)
        return super().add_subparsers(**kwargs)

    def error(self, message: str) -> None:
        raise UsageError(f"{message} (see {self.prog} --help)")


class _SubParser(Parser):
    def __init__(self, *args: Any, **kwargs: Any) -> None:
        argparse.ArgumentParser.__init__(self, *args, **kwargs)  # its prog is made from the parent's


def command(main: Callable[..., int]) -> Callable[..., int]:
    """Decorate a tool's ``main(argv)``: a :class:`UsageError` becomes one ``error:`` line and exit status 2."""

    @functools.wraps(main)
    def wrapper(*args: Any, **kwargs: Any) -> int:
        try:
            return main(*args, **kwargs)
        except UsageError as exc:
            from ..inputs.scenario import one_line

            print(f"error: {one_line(str(exc))}", file=sys.stderr)
            return Exit.BAD_INPUT

    return wrapper


# -- where a tool writes: --out or --update-committed ---------------------------------------------------------
def plant_settings(items: list[str]) -> dict:
    """``--plant`` items, ``["hydrodynamics=reactive", "Lc0=0.1"]`` -> plant parameters typed as the plant's defaults
    and checked (the tools that measure the plant in another configuration: gait tables, gait maps).

    Raises
    ------
    ValueError
        An item that is not ``NAME=VALUE`` with a plant parameter's name, a value of the wrong type, or a value the
        plant refuses, named.
    """
    import dataclasses

    from fmus.plant.model import FishPlantParameters

    defaults = {f.name: f.default for f in dataclasses.fields(FishPlantParameters)}
    out: dict = {}
    for item in items:
        name, sep, text = item.partition("=")
        if not sep or name not in defaults:
            raise ValueError(f"expected NAME=VALUE with a plant parameter's name, got {item!r}")
        kind = type(defaults[name])
        try:
            out[name] = text if kind is str else kind(text)
        except ValueError:
            raise ValueError(f"{name}: expected a {kind.__name__}, got {text!r}") from None
    FishPlantParameters(**out)  # a bad value fails here, with its name
    return out


def add_output_options(
    parser: argparse.ArgumentParser, out_help: str, committed_help: str, short: bool = False
) -> None:
    """Add ``--out`` (also ``-o`` if ``short``) and ``--update-committed`` (write the tracked results instead)."""
    parser.add_argument(*(["-o"] if short else []), "--out", type=Path, default=None, help=out_help)
    parser.add_argument("--update-committed", action="store_true", help=committed_help)


def output_path(
    args: argparse.Namespace,
    committed: Path,
    default: Path | None,
    conflicts: dict[str, bool] | None = None,
    what: str = "",
) -> Path | None:
    """Where a tool writes: ``committed`` with ``--update-committed`` (said on stderr: tracked files are
    overwritten), else ``--out``, else ``default``.

    Parameters
    ----------
    args : argparse.Namespace
        With ``out`` (Path or None) and ``update_committed`` (bool), from :func:`add_output_options`.
    committed : Path
        The tracked results the tool ships (file or folder).
    default : Path or None
        Without either option.
    conflicts : dict of str to bool, optional
        Other options that ``--update-committed`` refuses, by name, and whether they were given (``--out``
        is always refused with it).
    what : str
        What ``--update-committed`` writes, for the refusal (``"the committed GIF"``).

    Raises
    ------
    UsageError
        ``--update-committed`` together with ``--out`` or a given option of ``conflicts``.
    """
    if args.update_committed:
        given = [name for name, on in {"--out": args.out is not None, **(conflicts or {})}.items() if on]
        if given:
            refused = ", ".join(f"no {name}" for name in {"--out": True, **(conflicts or {})})
            raise UsageError(f"--update-committed writes {what or committed}: {refused}")
        print(f"--update-committed: {committed} (tracked) is overwritten", file=sys.stderr)
        return committed
    return args.out if args.out is not None else default


# -- signals ---------------------------------------------------------------------------------------------
class Terminated(KeyboardInterrupt):
    """Raised in the main thread on SIGTERM: a run stops as on Ctrl-C."""

    signal_name, verb, exit_status = "SIGTERM", "terminated", Exit.TERMINATED


class HungUp(Terminated):
    """Raised on SIGHUP (the terminal was closed): handled as SIGTERM, with its own exit status."""

    signal_name, verb, exit_status = "SIGHUP", "hung up", Exit.HUNG_UP


#: Per signal handled: the exception a run ends with, the signal's name and the exit status (also what the
#: watchdog needs to end a run stuck in a call, :func:`cosim.components.watchdog.listen_to_signals`).
STUCK_EXITS = {
    signal.SIGINT: (KeyboardInterrupt, "SIGINT", Exit.INTERRUPTED),
    signal.SIGTERM: (Terminated, "SIGTERM", Exit.TERMINATED),
    signal.SIGHUP: (HungUp, "SIGHUP", Exit.HUNG_UP),
}


def exit_status(exc: KeyboardInterrupt) -> Exit:
    """The exit status of a run stopped by ``exc`` (Ctrl-C, or a signal :func:`stop_on_signals` handles)."""
    return getattr(exc, "exit_status", Exit.INTERRUPTED)


def _on_signal(signum: int, frame: Any) -> None:
    # raised between macro steps during a run (cosim.stepping.algorithm.StopRequest), at once otherwise
    from ..stepping.algorithm import STOP

    STOP.request(STUCK_EXITS[signum][0]())


@contextlib.contextmanager
def stop_on_signals(hang_up: bool = True, watchdog: bool = True) -> Iterator[None]:
    """While inside: SIGTERM raises :class:`Terminated`, SIGINT ``KeyboardInterrupt`` and (``hang_up``) SIGHUP
    :class:`HungUp`, at the next macro-step boundary during a run (never inside an FMU), at once otherwise.

    SIGINT and SIGHUP stay ignored where they are (a background job: Ctrl-C is not for it; ``nohup``: a
    hang-up is not). With ``watchdog``, the run's watchdog sees these signals while the main thread is stuck in
    a call and ends the run after its grace time. Outside the main thread nothing is installed. The previous
    handlers are restored on the way out.
    """
    previous: dict[int, Any] = {}
    if threading.current_thread() is threading.main_thread():
        for signum in (signal.SIGTERM, signal.SIGINT, *((signal.SIGHUP,) if hang_up else ())):
            old = signal.getsignal(signum)
            if signum != signal.SIGTERM and old in (signal.SIG_IGN, None):
                continue
            previous[signum] = old
            signal.signal(signum, _on_signal)
    undo = None
    if watchdog and previous:
        from ..components.watchdog import listen_to_signals

        undo = listen_to_signals({s: STUCK_EXITS[s] for s in previous})
    try:
        yield
    finally:
        if undo is not None:
            undo()
        for signum, old in previous.items():
            signal.signal(signum, old)


# -- robofish ----------------------------------------------------------------------------------------------
def _usage() -> str:
    width = max(map(len, COMMANDS))
    lines = ["usage: robofish COMMAND [options]   (robofish COMMAND --help for a command's options)", "", "commands:"]
    lines += [f"  {name:<{width}}  {what} (python -m {module})" for name, (module, what) in COMMANDS.items()]
    lines += ["", "exit status: " + ", ".join(f"{int(e)} {e.name.lower().replace('_', ' ')}" for e in Exit)]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """``robofish COMMAND [options]``: run the tool ``COMMAND`` names (see :data:`COMMANDS`); returns its status."""
    global _invoked_as
    argv = sys.argv[1:] if argv is None else list(argv)
    if not argv or argv[0] in ("-h", "--help"):
        print(_usage(), file=sys.stdout if argv else sys.stderr)
        return Exit.OK if argv else Exit.BAD_INPUT
    name = ALIASES.get(argv[0], argv[0])
    if name not in COMMANDS:
        print(f"error: unknown command {argv[0]!r}; expected one of {', '.join(COMMANDS)}", file=sys.stderr)
        return Exit.BAD_INPUT
    module = importlib.import_module(COMMANDS[name][0])
    _invoked_as = f"robofish {name}"
    try:
        if name == "build":  # fmus imports nothing from the master: its parser is given here
            return command(module.main)(argv[1:], parser_class=Parser)
        return module.main(argv[1:])
    finally:
        _invoked_as = None


if __name__ == "__main__":  # python -m cosim.cli: the tools read the state of the module cosim.cli, not this copy
    from cosim.console.cli import main as _main

    sys.exit(_main())
