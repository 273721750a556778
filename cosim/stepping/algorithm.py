"""Stepping: initialization, then fixed-step Jacobi or Gauss-Seidel macro steps, multi-rate, events.

Call order (``docs/master.md`` has the full text)::

    for each slave: instantiate; setupExperiment(t0, t_stop); set start values (parameters, inputs)
    for each slave: enterInitializationMode
    get every output; then `sweeps` times, in the initialization order:
        set the slave's connected inputs from the current outputs; get its outputs
    for each slave (in order): exitInitializationMode; get outputs; record the row at t0
    for n = 0 .. N-1, with t = t0 + n h (never accumulated):
        Jacobi:        every due slave: setReal(inputs routed from the outputs at t); doStep(t, m h)
                       then every slave whose step ends at t + h: getReal
        Gauss-Seidel:  in order, every due slave: route its inputs from the freshest outputs; setReal;
                       doStep(t, m h); getReal if its step ends at t + h
        slaves whose step ended and that have recorded Integer/Boolean variables: getInteger, getBoolean
        apply the events of step n + 1 (set by name), get the outputs of the slaves they touched
        check all outputs are finite; route (Jacobi); record the row at t + h
    terminate every slave (also when one ended the simulation itself); free every slave (always, in a ``finally``)

A slave with ``step_multiple`` m is due every m-th macro step and steps by m h; its inputs are the
values routed at its step start, and its outputs are published (read) when its step ends, so other
slaves see them held constant over its step (zero-order hold, no look-ahead).

Every FMU call is marked for the run's :class:`~cosim.components.watchdog.Watchdog` (a precomputed tag stored before
the call), which ends a call beyond ``System.step_timeout`` or stuck when a signal arrives.

:func:`simulate` runs these phases as methods of one run's state (``_Run``): set-up (``load``: make the
slaves; ``lay_out``: the flat arrays and each slave's views into them), ``initialize``, ``step_loop`` (the hot
loop over precomputed tuples, ``plan``) and ``terminate_all``; it keeps the failure handling in one place.

All values live in two flat float arrays: ``Y`` (time, then every slave's read variables) and ``U`` (every
slave's connected inputs). Each slave's ctypes value buffer is a view into them, a connection is an index
copy ``U[dst] = Y[src]`` (one ``numpy.take`` per routing), and a recorded row is ``Y[columns]``.
"""

from __future__ import annotations

import contextlib
import ctypes
import functools
import math
import threading
import time as _time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Callable, Protocol

import numpy as np

from ..components.slaves import SlaveError, SlaveTerminated
from ..components.watchdog import DEFAULT_STEP_TIMEOUT, CallTimeout, Watchdog
from .recorder import RecordingError, os_reason

if TYPE_CHECKING:
    from ..inputs.scenario import Connection


class StopRequest:
    """A stop asked for by a signal handler, raised by :func:`simulate` between macro steps.

    A pythonfmu FMU runs its Python code in this interpreter, so a ``KeyboardInterrupt`` raised by a signal
    handler lands inside an FMU's ``doStep`` most of the time; pythonfmu then reports it as a fatal error
    (the run ends ``failed``, and a few such errors can crash the process). While :func:`simulate` runs in
    the main thread, :meth:`request` therefore only keeps the exception, and the run raises it at the next
    macro-step boundary (after the step's row is recorded), from the master's own code. Further requests
    before then are deferred too: a call that is stuck is ended by the run's
    :class:`~cosim.components.watchdog.Watchdog`,
    which sees the signal even when this handler cannot run. A request outside a run raises at once.
    """

    def __init__(self) -> None:
        self.deferring = False
        self.pending: BaseException | None = None

    def request(self, exc: BaseException) -> None:
        """Called from a signal handler (main thread): defer ``exc`` during a run, else raise it."""
        if self.deferring:
            if self.pending is None:
                self.pending = exc
            return
        raise exc


#: The stop request :func:`simulate` honours (see :func:`cosim.simulation.master.main`'s signal handlers).
STOP = StopRequest()


class Observer(Protocol):
    """Receives blocks of recorded rows (``time`` first), see :mod:`cosim.stepping.recorder`."""

    def start(self, columns: list[str], units: list[str], types: list[str]) -> None: ...
    # types: per column "Real", "Integer" or "Boolean" (the value is a float either way)
    def write(self, rows: np.ndarray) -> None: ...
    def close(self) -> None: ...


@dataclass
class ComponentSetup:
    """One component of a system: how to make its slave and how to drive it."""

    name: str
    factory: Callable[[Any], Any]  # factory(log_sink) -> a slave (cosim.slaves interface)
    start: dict[str, Any] = field(default_factory=dict)
    step_multiple: int = 1


@dataclass
class System:
    """Everything :func:`simulate` needs; built from a scenario by :func:`cosim.simulation.system.build_system`."""

    components: list[ComponentSetup]
    connections: list[tuple[str, str, str, str]]  # (src comp, src var, dst comp, dst var)
    start_time: float  # [s]
    step_size: float  # [s] the macro step h
    n_steps: int
    algorithm: str = "jacobi"
    order: list[str] | None = None  # stepping order (Gauss-Seidel) and initialization order
    init_sweeps: int = 1
    events: dict[int, list[tuple[str, str, Any]]] = field(default_factory=dict)  # macro step -> sets
    record: list[tuple[str, str]] = field(default_factory=list)
    units: dict[tuple[str, str], str] = field(default_factory=dict)
    types: dict[tuple[str, str], str] = field(default_factory=dict)  # recorded non-Real variables: "Integer", "Boolean"
    step_timeout: float | None = DEFAULT_STEP_TIMEOUT  # [s] bound on every FMU call (cosim.watchdog); None: none

    @property
    def stop_time(self) -> float:
        return self.start_time + self.n_steps * self.step_size


@dataclass
class RunResult:
    """How a run ended."""

    status: str  # "ok", "terminated" (a component ended the simulation itself), "failed", "timeout", "interrupted"
    steps: int  # macro steps completed
    end_time: float  # [s] time of the last recorded row
    wall_time: float  # [s] initialization and stepping
    step_time: float  # [s] stepping loop only
    error: str | None = None
    note: str | None = None  # status "terminated": which component ended the simulation, and when

    @property
    def us_per_step(self) -> float:
        return 1e6 * self.step_time / self.steps if self.steps else float("nan")


class _Slot:
    """A slave and its views into the flat arrays (built once, used in the hot loop)."""

    def __init__(self, setup: ComponentSetup, slave: Any):
        self.setup, self.slave, self.name = setup, slave, setup.name
        self.m = setup.step_multiple
        self.inputs: list[str] = []
        self.reads: list[str] = []  # Real variables read after each step (connected or recorded)
        self.others: list[str] = []  # recorded Integer and Boolean variables
        self.read_others: Callable[[np.ndarray], None] | None = None


def _view(slave_values: Any, arr: np.ndarray, a: int, b: int) -> Any:
    """A value buffer for slave calls over ``arr[a:b]``: ctypes for FMUs, a numpy view otherwise."""
    if isinstance(slave_values, ctypes.Array):
        return (type(slave_values)).from_buffer(arr, a * arr.itemsize) if b > a else slave_values
    return arr[a:b]


def _abandon(run: "_Run", observers: list, on_abandon, status: str, message: str) -> None:
    """From the watchdog thread, the main one stuck in a call: the rows to the observers, then ``on_abandon``
    (default: close the observers and say why the process ends)."""
    run.flush()
    if on_abandon is not None:
        on_abandon(status, message)
        return
    for ob in observers:
        close = getattr(ob, "close", None)
        if close is not None:
            close()
    import sys

    sys.stderr.write(f"error: {status}: {message}; the process ends\n")


def _end_terminated(run: "_Run", exc: SlaveTerminated) -> tuple[str, str | None, str]:
    """(status, error, note) of a run a component ended itself: its last row, every slave terminated; a
    failing fmi2Terminate makes it a failed run after all."""
    t0, h = run.system.start_time, run.system.step_size
    try:
        run.record_last_successful(exc)
        run.terminate_all(honour_stop=False)
    except Exception as exc2:  # noqa: BLE001 - a failing fmi2Terminate is a failed run after all
        if isinstance(exc2, SlaveError):
            return "failed", str(exc2), str(exc)
        failure = SlaveError(run.phase_who or "?", t0 + run.n_done * h, f"terminate: {type(exc2).__name__}: {exc2}")
        return "failed", str(failure), str(exc)
    return "terminated", None, str(exc)


def _unexpected_failure(run: "_Run", exc: Exception) -> str:
    """The error of a run ended by an exception that is no :class:`SlaveError` (fmpy raises its own from
    setReal/getReal): ``who`` names the slave being called (a zero-cost try: nothing is tracked per step)."""
    t0, h = run.system.start_time, run.system.step_size
    name = run.who or run.phase_who
    messages = run.slots[name].slave.messages[-3:] if name in run.slots else None
    return str(SlaveError(name or "?", t0 + run.n_done * h, f"{type(exc).__name__}: {exc}", messages))


def simulate(
    system: System,
    observers: list[Observer] = (),
    log: Callable[[str, str, str], None] | None = None,
    progress: Callable[[int, int], None] | None = None,
    batch: int = 500,
    make_slave: Callable[[ComponentSetup, Any], Any] | None = None,
    on_abandon: Callable[[str, str], None] | None = None,
) -> RunResult:
    """Run ``system`` and stream its recorded rows to ``observers``.

    Parameters
    ----------
    system : System
        Components, connections, time grid, algorithm, events, recorded columns.
    observers : list of Observer
        Each gets ``start(columns, units)``, blocks of rows through ``write`` (every ``batch`` rows, and the
        rows done when the run stops for any reason), but not ``close`` (the caller owns them).
    log : callable, optional
        ``log(instance, status, message)`` for the FMUs' log messages.
    progress : callable, optional
        ``progress(n, N)`` about every 1 % of the run.
    batch : int
        Rows per block handed to the observers.
    on_abandon : callable, optional
        ``on_abandon(status, message)``, called from the watchdog thread when a call in this process is stuck
        beyond ``system.step_timeout`` plus :data:`cosim.components.watchdog.GRACE` (status ``"timeout"``), or for
        :data:`~cosim.components.watchdog.GRACE` after a signal (``"interrupted"``): the recorded rows have reached the
        observers; it writes what else must survive (the summary), then the process ends (``os._exit``) with
        status 1, or the signal's. Default: close the observers and print the message.

    Returns
    -------
    RunResult
        ``status`` is ``"failed"`` with ``error`` naming component, time and cause if a slave failed,
        ``"timeout"`` with ``error`` naming component, call and time if a call exceeded ``system.step_timeout``
        and returned (a worker process's call is ended by killing the worker), and
        ``"terminated"`` with ``note`` naming it if a slave ended the simulation itself (see
        :class:`~cosim.components.slaves.SlaveTerminated`): the run then ends normally at that slave's last successful
        time, with a row there if it is inside the refused step (:meth:`_Run.record_last_successful`), every
        slave terminated and freed.
        ``KeyboardInterrupt`` is re-raised after the rows done so far reached the observers; one requested
        through :data:`STOP` is raised at the next macro-step boundary.
    """
    deferring = threading.current_thread() is threading.main_thread()  # signal handlers run there only
    stop = STOP if deferring else StopRequest()  # the watchdog leaves a timeout here
    run = _Run(system, observers, batch, stop)
    t0, h = system.start_time, system.step_size
    abandon = functools.partial(_abandon, run, observers, on_abandon)
    wd = run.wd = Watchdog(system.step_timeout, lambda n: t0 + n * h if n >= 0 else run.phase_time, stop, abandon)
    run.cur = wd.cur
    t_wall0 = run.t_loop0 = run.t_loop1 = _time.perf_counter()
    status, error, note = "ok", None, None
    with wd, contextlib.ExitStack() as stack:
        try:
            if deferring:
                stop.pending, stop.deferring = None, True
            run.load(stack, log)
            run.lay_out()
            algorithm = run.algorithm = ALGORITHMS[system.algorithm]()
            algorithm.setup(run)
            algorithm.initialize()
            run.step_loop(algorithm, progress)
            run.terminate_all()
        except RecordingError:
            run.t_loop1 = _time.perf_counter()
            raise  # the caller reports it (the file and the reason); the components are freed on the way out
        except SlaveTerminated as exc:
            # a normal end, at the component's last successful time (a row of its own if after the refused
            # step's start, t0 + n_done h)
            run.t_loop1 = _time.perf_counter()
            status, error, note = _end_terminated(run, exc)
        except CallTimeout as exc:
            run.t_loop1 = _time.perf_counter()
            status, error = "timeout", str(exc)
        except SlaveError as exc:
            run.t_loop1 = _time.perf_counter()
            status, error = "failed", str(run.blame(exc))
        except Exception as exc:  # noqa: BLE001 - fmpy raises its own exceptions from setReal/getReal
            run.t_loop1 = _time.perf_counter()
            status, error = "failed", _unexpected_failure(run, exc)
        except KeyboardInterrupt as exc:
            try:
                run.flush()
            except RecordingError as failure:  # the signal still decides the exit; the message tells the rest
                exc.recording_error = failure
            raise
        finally:
            if deferring:
                stop.deferring, stop.pending = False, None
            run.flush()
            run.phase_time = t0 + run.n_done * h
    wall = _time.perf_counter() - t_wall0
    n_done = run.n_done
    end = run.end_time if run.end_time is not None else t0 + n_done * h
    return RunResult(status, n_done, end, wall, max(run.t_loop1 - run.t_loop0, 0.0), error, note)


def bare_loop(system: System) -> tuple[float, dict[str, float]]:
    """``system``'s slaves stepped in a plain loop, without the master around them.

    The floor any master over these slaves pays: the same set-up, initialization and FMI calls as
    :func:`simulate` (the same order, arrays and events hook; the same :class:`Algorithm`, bound without the
    watchdog's marks), but no recording, no finite checks, no watchdog and no marks of the call in progress.
    :mod:`cosim.tools.bench` compares our master's time with it: what the master adds outside its components' calls.
    Every component must have ``step_multiple`` 1.

    Returns
    -------
    per_step : float
        Wall time per macro step of the loop [s].
    outputs : dict
        ``"component.variable"`` -> value read after the last step, for every Real output the master reads.
    """
    if any(c.step_multiple != 1 for c in system.components):
        raise ValueError("the bare loop steps every component every macro step (step_multiple 1)")
    run = _Run(system, [], 1, StopRequest())
    run.wd = Watchdog(system.step_timeout, lambda n: system.start_time, run.stop, lambda status, message: None)
    run.cur = run.wd.cur  # the thread is not started: nothing watches the calls
    with contextlib.ExitStack() as stack:
        run.load(stack, None)
        run.lay_out()
        algorithm = run.algorithm = ALGORITHMS[system.algorithm]()
        algorithm.setup(run, marked=False)
        algorithm.initialize()
        do_step, phase = algorithm.do_step, algorithm.phases[0]
        h, t0, N = system.step_size, system.start_time, system.n_steps
        events = {n: sets for n, sets in system.events.items() if n > 0}
        t_start = _time.perf_counter()
        for n in range(N):
            do_step(n, t0 + n * h)
            if n + 1 in events:
                apply_events(events[n + 1], run.slots, phase, t0 + (n + 1) * h)
        elapsed = _time.perf_counter() - t_start
        seq = [run.slots[name] for name in run.order]
        outputs = {f"{s.name}.{v}": float(run.Y[s.y0 + i]) for s in seq for i, v in enumerate(s.reads)}
        run.terminate_all(honour_stop=False)
    return (elapsed / N if N else float("nan")), outputs


class _Run:
    """The state of one :func:`simulate` run, shared by its phases (set-up, initialization, stepping, ending),
    the failure handling and the watchdog thread (which writes the rows done when it ends a stuck run)."""

    def __init__(self, system: System, observers: list[Observer], batch: int, stop: StopRequest) -> None:
        self.system, self.observers, self.batch, self.stop = system, observers, batch, stop
        self.names = [c.name for c in system.components]
        self.order = system.order or self.names
        columns = ["time"] + [f"{c}.{v}" for c, v in system.record]
        units = ["s"] + [system.units.get(cv, "") for cv in system.record]
        types = ["Real"] + [system.types.get(cv, "Real") for cv in system.record]
        for ob in observers:
            ob.start(columns, units, types)
        self.rows = np.empty((batch, len(columns)))
        self.k = 0  # rows filled in the current block
        self.n_done = 0  # macro steps completed
        self.slots: dict[str, _Slot] = {}
        self.Y: np.ndarray | None = None
        self.phase_time = system.start_time  # [s] the time named for calls outside the stepping loop
        self.phase_who: str | None = None  # the slave being called outside the hot loop (for a message naming it)
        self.who: str | None = None  # the slave being called in the hot loop when it raised
        self.stage = "initialization"  # or "stepping"
        self.marks = 0  # counts down: each call outside the loop is told apart from the one before
        self.wd: Watchdog | None = None
        self.cur: list = [None, -1]
        self.end_time: float | None = None  # [s] the last row's time when it is off the grid (a component's end)
        self.algorithm: Algorithm | None = None

    def flush(self) -> None:
        """Hand the rows of the current block to the observers (the block is emptied first: an interrupted
        write is never written twice)."""
        if self.k:
            self.cur[0] = None  # writing is not a component's call
            with self.wd.lock:  # the watchdog may be writing the same rows before it ends the process
                block, self.k = self.rows[: self.k], 0
                for ob in self.observers:
                    try:
                        ob.write(block)
                    except OSError as exc:  # an observer of another kind: still a recording failure, not a component's
                        raise RecordingError(
                            getattr(exc, "filename", None) or getattr(ob, "path", "?"), os_reason(exc)
                        ) from None

    def mark(self, name: str, call: str, slave: Any) -> None:
        """Tell the watchdog about a call outside the hot loop."""
        self.marks -= 1
        self.cur[0], self.cur[1] = (name, call, slave), self.marks
        self.phase_who = name

    # -- set-up -----------------------------------------------------------------------------------------------
    def load(self, stack: contextlib.ExitStack, log: Any) -> None:
        """Make every slave (loading its FMU); each is freed on the way out of ``stack``, in reverse order."""
        t0 = self.system.start_time
        for cs in self.system.components:
            self.mark(cs.name, "loading", None)  # loading an FMU can fail (a missing binary): blame it by name
            try:
                slave = cs.factory(log)
            except SlaveError as exc:  # made before the start time is known to it
                raise SlaveError(cs.name, t0, exc.what) from None
            stack.callback(_marked_free, self.mark, cs.name, slave)
            self.slots[cs.name] = _Slot(cs, slave)

    def lay_out(self) -> None:
        """Place every value in the flat arrays ``Y`` (time, then per slave: read outputs, then recorded
        Integer/Boolean values) and ``U`` (connected inputs), and give each slave its views into them."""
        system, slots = self.system, self.slots
        for sc, sv, dc, dv in system.connections:
            if sv not in slots[sc].reads:
                slots[sc].reads.append(sv)
            slots[dc].inputs.append(dv)
        for c, v in system.record:
            names_of = slots[c].reads if system.types.get((c, v), "Real") == "Real" else slots[c].others
            if v not in names_of:
                names_of.append(v)
        for s in slots.values():  # read in value-reference order: an FMU that keeps its outputs in that order
            s.reads.sort(key=s.slave.vr)  # (ours do) can answer the request without a selection
        y_pos: dict[tuple[str, str], int] = {}
        u_pos: dict[tuple[str, str], int] = {}
        ny, nu = 1, 0
        for name in self.names:
            s = slots[name]
            s.y0, s.u0 = ny, nu
            for v in s.reads:
                y_pos[(name, v)] = ny
                ny += 1
            s.o0 = ny  # the non-Real recorded values follow, read by their own call
            for v in s.others:
                y_pos[(name, v)] = ny
                ny += 1
            for v in s.inputs:
                u_pos[(name, v)] = nu
                nu += 1
            s.y1, s.u1 = ny, nu
        Y = self.Y = np.zeros(ny)
        U = self.U = np.zeros(nu)
        src = self.src = np.zeros(nu, dtype=np.intp)
        for sc, sv, dc, dv in system.connections:
            src[u_pos[(dc, dv)]] = y_pos[(sc, sv)]
        self.rec = np.array([0] + [y_pos[cv] for cv in system.record], dtype=np.intp)
        for s in slots.values():
            s.vr_in, vals_in = s.slave.real_buffer(s.inputs)
            s.vr_out, vals_out = s.slave.real_buffer(s.reads)
            s.val_in = _view(vals_in, U, s.u0, s.u1)
            s.val_out = _view(vals_out, Y, s.y0, s.o0)
            s.U = U[s.u0 : s.u1]
            s.src = src[s.u0 : s.u1]
            if s.others:
                s.read_others = s.slave.other_reader(s.others)
                s.Yo = Y[s.o0 : s.y1]

    def read(self, s: _Slot) -> None:
        """Get a slave's read outputs into ``Y`` (outside the hot loop)."""
        if s.reads:
            self.mark(s.name, "getReal", s.slave)
            s.slave.get_real(s.vr_out, s.val_out)
        if s.read_others is not None:
            self.mark(s.name, "getInteger/getBoolean", s.slave)
            s.read_others(s.Yo)

    def feed(self, s: _Slot) -> None:
        """Route a slave's connected inputs from ``Y`` and set them (outside the hot loop)."""
        if s.inputs:
            np.take(self.Y, s.src, out=s.U)
            self.mark(s.name, "setReal", s.slave)
            s.slave.set_real(s.vr_in, s.val_in)

    # -- initialization ---------------------------------------------------------------------------------------
    def initialize(self) -> None:
        """Instantiate, set up, set start values, initialize in sweeps; record the row at the start time."""
        system, slots, names, order = self.system, self.slots, self.names, self.order
        t0, N, h = system.start_time, system.n_steps, system.step_size
        t_stop = t0 + N * h
        for name in names:
            self.mark(name, "instantiate", slots[name].slave)
            slots[name].slave.instantiate()
            self.mark(name, "setupExperiment", slots[name].slave)
            slots[name].slave.setup(t0, t_stop)
        starts = {name: dict(slots[name].setup.start) for name in names}
        for comp, var, value in system.events.get(0, []):  # an event at t0 is a start value
            starts[comp][var] = value
        for name in names:
            self.mark(name, "setting start values", slots[name].slave)
            slots[name].slave.set_start(starts[name])
        for name in names:
            self.mark(name, "enterInitializationMode", slots[name].slave)
            slots[name].slave.enter_initialization()
        for name in names:
            self.read(slots[name])
        for _ in range(system.init_sweeps):
            for name in order:
                self.feed(slots[name])
                self.read(slots[name])
        for name in order:
            self.mark(name, "exitInitializationMode", slots[name].slave)
            slots[name].slave.exit_initialization()
        self.Y[0] = t0
        for name in names:
            self.read(slots[name])
        _check_finite(self.Y, slots, order, t0)
        np.take(self.Y, self.rec, out=self.rows[0])
        self.k = 1
        if self.stop.pending is not None:
            raise self.stop.pending

    # -- stepping ---------------------------------------------------------------------------------------------
    def plan(self) -> tuple[list[list[tuple]], list[tuple]]:
        """Per phase of the multi-rate period: the slaves' plan ``(slave, due, publishes, H)`` and the hot
        loop's tuples of bound methods (steps, reads, other reads), made once before the loop (by the
        algorithm's :meth:`~Algorithm.setup`)."""
        slots, h = self.slots, self.system.step_size
        period = math.lcm(*(s.m for s in slots.values()))
        seq = [slots[n] for n in self.order]
        # per phase r of the multi-rate period: (slave, due to step, publishes at the end of this step)
        phases = [[(s, r % s.m == 0, (r + 1) % s.m == 0, s.m * h) for s in seq] for r in range(period)]
        hot = []
        for ph in phases:
            steps, reads = [], []
            # the few slaves with recorded Integer or Boolean outputs, read once their step ended; the
            # Real path above stays as it is when there are none
            others = [
                (s.read_others, s.Yo, s.name, (s.name, "getInteger/getBoolean", s.slave))
                for s, _due, pub, _H in ph
                if pub and s.read_others is not None
            ]
            for s, due, pub, H in ph:
                feed_t = (self.Y.take, self.Y, s.src, s.U, s.slave.set_real, s.vr_in, s.val_in) if s.inputs else None
                read_t = (s.slave.get_real, s.vr_out, s.val_out) if (pub and s.reads) else None
                # the watchdog's marks of this slave's calls, made once: the hot loop only stores them
                tags = tuple((s.name, call, s.slave) for call in ("setReal", "doStep", "getReal"))
                if due or read_t:
                    steps.append((feed_t if due else None, s.slave.do_step if due else None, H, read_t, s.name, tags))
                if read_t:
                    reads.append((*read_t, s.name, tags[2]))
            hot.append((steps, reads, others))
        return phases, hot

    def step_loop(self, algorithm: Algorithm, progress: Callable[[int, int], None] | None) -> None:
        """The macro steps 0 .. N-1 (the hot loop: locals and precomputed tuples only).

        Per step: the algorithm's ``do_step``; the events of the next step's start (the hook, outside the
        algorithm); the finite check; the recorded row; progress and a requested stop.
        """
        system = self.system
        h, t0, N = system.step_size, system.start_time, system.n_steps
        do_step, phases, others_of = algorithm.do_step, algorithm.phases, algorithm.others
        period = len(phases)
        slots, order, stop, cur, rows, batch, flush = (
            self.slots,
            self.order,
            self.stop,
            self.cur,
            self.rows,
            self.batch,
            self.flush,
        )
        Y, rec = self.Y, self.rec
        event_steps = {n: sets for n, sets in system.events.items() if n > 0}
        tick = max(1, N // 100)
        take = Y.take  # the bound method: np.take adds a Python-level wrapper per call
        isfinite = math.isfinite
        who = None
        self.t_loop0 = _time.perf_counter()
        self.phase_who = None
        self.stage = "stepping"
        try:
            for n in range(N):
                cur[1] = n
                do_step(n, t0 + n * h)
                others = others_of[n % period]
                if others:
                    for read_others, view, who, tag in others:  # noqa: B007 - `who`: kept for a failure's message
                        cur[0] = tag
                        read_others(view)
                n1 = n + 1
                t1 = t0 + n1 * h
                Y[0] = t1
                if n1 in event_steps:  # the events hook: at the start of step n1, after step n's outputs
                    apply_events(event_steps[n1], slots, phases[n % period], t1, cur)
                if not isfinite(Y.dot(Y)):  # NaN or inf anywhere (a huge finite value only costs a recheck)
                    _check_finite(Y, slots, order, t1)  # in stepping order: the first one had finite inputs
                k = self.k
                take(rec, out=rows[k])
                self.k = k + 1
                self.n_done = n1
                if k + 1 == batch:
                    flush()
                if progress is not None and n1 % tick == 0:
                    cur[0] = None  # a terminal that blocks the bar is not a component's call
                    progress(n1, N)
                if stop.pending is not None:
                    raise stop.pending
        except BaseException:
            if self.who is None:  # not named by the algorithm's step: a read of the others, an event
                self.who = who
            raise
        self.t_loop1 = _time.perf_counter()

    # -- the end ----------------------------------------------------------------------------------------------
    def record_last_successful(self, exc: SlaveTerminated) -> None:
        """The row at the last successful time of a component that ended the simulation inside a step.

        ``exc.time`` is that time; if it is after the refused step's start (the last recorded row), the
        component's outputs are read there and recorded in one more row at that time. The other components
        show their values of the last recorded row, held (as the connections see them between communication
        points: their own steps from there, if taken, are not shown). Nothing is added when it ended where the
        step began.
        """
        system = self.system
        t = system.start_time + self.n_done * system.step_size
        if not exc.time > t:
            return
        s = self.slots[exc.instance]
        self.read(s)  # its outputs at the last successful time
        previous = self.rows[self.k - 1] if self.k else self.rows[self.batch - 1]  # flushed, still in the buffer
        row = previous.copy()
        own = (self.rec >= s.y0) & (self.rec < s.y1)
        row[own] = self.Y[self.rec[own]]
        row[0] = exc.time
        self.rows[self.k] = row
        self.k += 1
        self.end_time = exc.time
        self.phase_time = exc.time

    def terminate_all(self, honour_stop: bool = True) -> None:
        """fmi2Terminate every slave at the last recorded row (after the loop, or after a slave ended the run);
        then raise a stop requested meanwhile, unless ``honour_stop`` is false (a run that ended itself)."""
        self.phase_time = self.system.start_time + self.n_done * self.system.step_size
        for name in self.names:
            self.mark(name, "terminate", self.slots[name].slave)
            self.slots[name].slave.terminate()
        if honour_stop and self.stop.pending is not None:
            raise self.stop.pending

    def blame(self, exc: SlaveError) -> SlaveError:
        """The error to report for a slave's failure (see :func:`_first_non_finite`)."""
        order = self.order
        if self.stage == "stepping":
            culprits = self.algorithm.suspects(order, exc.instance)
        else:  # initialization routes from every output read so far
            culprits = [n for n in order if n != exc.instance]
        t = self.system.start_time + (self.n_done + (self.stage == "stepping")) * self.system.step_size
        return _first_non_finite(exc, self.Y, self.slots, culprits, t)


class Algorithm(Protocol):
    """A fixed-step co-simulation algorithm: how the slaves exchange values and step over one macro step.

    The protocol of libcosim's ``algorithm.hpp``, for the master's flat arrays. The loop that drives it
    (:meth:`_Run.step_loop`, :func:`bare_loop`) calls, in this order:

    1. ``setup(run, marked)`` once, after the slaves are made and laid out: bind to the run's arrays and
       its plan (:meth:`_Run.plan`); ``marked``: tell the watchdog about every call (false only in the
       bare loop, which no watchdog watches);
    2. ``initialize()``: the slaves' initialization (start values, ``init_sweeps`` sweeps in the order, the
       row at the start time);
    3. ``do_step(n, t)`` for n = 0 .. N-1, t = t0 + n h: set the due slaves' inputs, ``doStep``, get the
       Real outputs of the slaves whose step ends at t + h.

    Events, the finite check, recording, progress and stop requests are the driving loop's, between two
    ``do_step`` calls (:func:`apply_events` is the events hook). ``suspects(order, failing)`` names the slaves
    whose outputs of this step may already have reached the ``failing`` one (for the message of a failure).
    """

    name: str
    phases: list[list[tuple]]  # per phase of the multi-rate period: (slot, due, publishes, H) per slave
    others: list[list[tuple]]  # per phase: the recorded Integer/Boolean reads, done by the driving loop

    def setup(self, run: _Run, marked: bool = True) -> None: ...
    def initialize(self) -> None: ...
    def do_step(self, n: int, t: float) -> None: ...
    def suspects(self, order: list[str], failing: str) -> list[str]: ...


class _FixedStep:
    """What both algorithms share: the plan and the initialization; ``do_step`` is bound in :meth:`setup` to
    a closure over locals (the hot path: no attribute lookups per call)."""

    name = ""

    def setup(self, run: _Run, marked: bool = True) -> None:
        self.run = run
        self.phases, hot = run.plan()
        self.others = [others for _steps, _reads, others in hot]
        self.do_step = self._bind(run, hot, marked)

    def initialize(self) -> None:
        self.run.initialize()

    def do_step(self, n: int, t: float) -> None:
        raise RuntimeError(f"{type(self).__name__}.do_step before setup()")

    def _bind(self, run: _Run, hot: list[tuple], marked: bool) -> Callable[[int, float], None]:
        raise NotImplementedError


class Jacobi(_FixedStep):
    """Every due slave steps from the outputs at the step's start: route all, set, step all, then read all."""

    name = "jacobi"

    def suspects(self, order: list[str], failing: str) -> list[str]:
        return []  # every input was routed from outputs checked finite at the step's start

    def _bind(self, run: _Run, hot: list[tuple], marked: bool) -> Callable[[int, float], None]:
        take, src, U, cur, period = run.Y.take, run.src, run.U, run.cur, len(hot)
        if not marked:

            def bare_step(n: int, t: float) -> None:
                steps, reads, _others = hot[n % period]
                take(src, out=U)
                for ft, do_step, H, _rt, _who, _tags in steps:
                    if do_step is not None:
                        if ft is not None:
                            ft[4](ft[5], ft[6])
                        do_step(t, H)
                for get, vrs, vals, _who, _tag in reads:
                    get(vrs, vals)

            return bare_step

        def step(n: int, t: float) -> None:
            steps, reads, _others = hot[n % period]
            take(src, out=U)  # the inputs of every slave from the outputs at t
            who = None
            try:
                for ft, do_step, H, _, who, tags in steps:  # noqa: B007 - `who`: kept for a failure's message
                    if do_step is not None:
                        if ft is not None:
                            cur[0] = tags[0]
                            ft[4](ft[5], ft[6])
                        cur[0] = tags[1]
                        do_step(t, H)
                for get, vrs, vals, who, tag in reads:  # noqa: B007 - `who`: kept for a failure's message
                    cur[0] = tag
                    get(vrs, vals)
            except BaseException:
                run.who = who  # the slave whose call raised (nothing is tracked per step for it)
                raise

        return step


class GaussSeidel(_FixedStep):
    """In order, every due slave routes its inputs from the freshest outputs, steps, and is read at once."""

    name = "gauss-seidel"

    def suspects(self, order: list[str], failing: str) -> list[str]:
        # the slaves before the failing one in the order: their outputs of this step reached it already
        return order[: order.index(failing)] if failing in order else [n for n in order if n != failing]

    def _bind(self, run: _Run, hot: list[tuple], marked: bool) -> Callable[[int, float], None]:
        cur, period = run.cur, len(hot)
        if not marked:

            def bare_step(n: int, t: float) -> None:
                for ft, do_step, H, rt, _who, _tags in hot[n % period][0]:
                    if do_step is not None:
                        if ft is not None:
                            ft[0](ft[2], out=ft[3])
                            ft[4](ft[5], ft[6])
                        do_step(t, H)
                    if rt is not None:
                        rt[0](rt[1], rt[2])

            return bare_step

        def step(n: int, t: float) -> None:
            who = None
            try:
                for ft, do_step, H, rt, who, tags in hot[n % period][0]:  # noqa: B007 - `who`: for a failure
                    if do_step is not None:
                        if ft is not None:
                            ft[0](ft[2], out=ft[3])  # Y.take: the bound method, without np.take's wrapper
                            cur[0] = tags[0]
                            ft[4](ft[5], ft[6])
                        cur[0] = tags[1]
                        do_step(t, H)
                    if rt is not None:
                        cur[0] = tags[2]
                        rt[0](rt[1], rt[2])
            except BaseException:
                run.who = who  # the slave whose call raised (nothing is tracked per step for it)
                raise

        return step


#: The algorithms by the scenario's ``algorithm.kind``.
ALGORITHMS: dict[str, type[_FixedStep]] = {a.name: a for a in (Jacobi, GaussSeidel)}


def _marked_free(mark: Callable[[str, str, Any], None], name: str, slave: Any) -> None:
    mark(name, "freeInstance", slave)
    slave.free()


def apply_events(
    sets: list[tuple[str, str, Any]], slots: dict[str, _Slot], phase: list[tuple], t: float, cur: list | None = None
) -> None:
    """The events hook: set each ``(component, variable, value)`` of ``sets`` at a step boundary (time ``t``),
    then read again the outputs of the touched slaves that published at this boundary (per ``phase``).

    Called by the loop that drives an :class:`Algorithm`, between its steps, never by the algorithm (as
    libcosim's scenario manager applies its events); the recorded row at ``t`` shows the new outputs. ``cur``:
    the watchdog's mark of the call in progress (None: not watched).
    """
    touched = []
    for comp, var, value in sets:
        if cur is not None:
            cur[0] = (comp, f"setting {var} (event)", slots[comp].slave)
        slots[comp].slave.set_start({var: value})
        if comp not in touched:
            touched.append(comp)
    publishing = {s.name for s, _due, pub, _H in phase if pub}
    for comp in touched:
        s = slots[comp]
        if comp in publishing:  # a slave in mid-step keeps showing its held outputs
            if cur is not None:
                cur[0] = (comp, "getReal (event)", s.slave)
            if s.reads:
                s.slave.get_real(s.vr_out, s.val_out)
            if s.read_others is not None:
                s.read_others(s.Yo)


def _check_finite(Y: np.ndarray, slots: dict[str, _Slot], names: list[str], t: float) -> None:
    for name in names:
        s = slots[name]
        bad = [v for v, x in zip(s.reads, Y[s.y0 : s.y1], strict=False) if not math.isfinite(x)]
        if bad:
            raise SlaveError(name, t, f"non-finite output {', '.join(bad)}")


def _first_non_finite(
    exc: SlaveError, Y: np.ndarray | None, slots: dict[str, _Slot], culprits: list[str], t: float
) -> SlaveError:
    """The error to report for ``exc``: ``exc`` itself, unless one of ``culprits`` (the slaves whose outputs may
    have been routed to the failing one already, in stepping order) holds a non-finite output: the first such
    slave is then the one to blame. Looked for only after a failure, so the hot loop pays nothing for it.
    """
    if Y is None:
        return exc
    for name in culprits:
        s = slots[name]
        bad = [v for v, x in zip(s.reads, Y[s.y0 : s.y1], strict=False) if not math.isfinite(x)]
        if bad:
            return SlaveError(
                name,
                t,
                f"non-finite output {', '.join(bad)}, routed to {exc.instance!r}, which then failed: {exc.what}",
            )
    return exc


def derive_order(components: list[str], connections: list[Connection]) -> tuple[list[str], list[Connection]]:
    """A Gauss-Seidel order from the connection graph, and the connections that lag by a step in it.

    Kahn's topological sort; components ready together are taken in the scenario's order. When every
    remaining component waits for another (a cycle), the one with the fewest distinct unplaced sources is
    placed next (ties: scenario order), which breaks the cycle at its inputs from those sources.
    """
    sources = {c: set() for c in components}
    for cn in connections:
        if cn.src_comp != cn.dst_comp and cn.src_comp in sources and cn.dst_comp in sources:
            sources[cn.dst_comp].add(cn.src_comp)
    placed: list[str] = []
    remaining = list(components)
    while remaining:
        ready = [c for c in remaining if not (sources[c] - set(placed))]
        pick = ready[0] if ready else min(remaining, key=lambda c: (len(sources[c] - set(placed)), remaining.index(c)))
        placed.append(pick)
        remaining.remove(pick)
    pos = {c: i for i, c in enumerate(placed)}
    lagging = [cn for cn in connections if pos[cn.src_comp] >= pos[cn.dst_comp]]
    return placed, lagging
