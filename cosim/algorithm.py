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

Every FMU call is marked for the run's :class:`~cosim.watchdog.Watchdog` (a precomputed tag stored before
the call), which ends a call beyond ``System.step_timeout`` or stuck when a signal arrives.

All values live in two flat float arrays: ``Y`` (time, then every slave's read variables) and ``U`` (every
slave's connected inputs). Each slave's ctypes value buffer is a view into them, a connection is an index
copy ``U[dst] = Y[src]`` (one ``numpy.take`` per routing), and a recorded row is ``Y[columns]``.
"""

from __future__ import annotations

import contextlib
import ctypes
import math
import threading
import time as _time
from dataclasses import dataclass, field
from typing import Any, Callable, Protocol

import numpy as np

from .recorder import RecordingError, os_reason
from .slaves import SlaveError, SlaveTerminated
from .watchdog import DEFAULT_STEP_TIMEOUT, CallTimeout, Watchdog


class StopRequest:
    """A stop asked for by a signal handler, raised by :func:`simulate` between macro steps.

    A pythonfmu FMU runs its Python code in this interpreter, so a ``KeyboardInterrupt`` raised by a signal
    handler lands inside an FMU's ``doStep`` most of the time; pythonfmu then reports it as a fatal error
    (the run ends ``failed``, and a few such errors can crash the process). While :func:`simulate` runs in
    the main thread, :meth:`request` therefore only keeps the exception, and the run raises it at the next
    macro-step boundary (after the step's row is recorded), from the master's own code. Further requests
    before then are deferred too: a call that is stuck is ended by the run's :class:`~cosim.watchdog.Watchdog`,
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


#: The stop request :func:`simulate` honours (see :func:`cosim.master.main`'s signal handlers).
STOP = StopRequest()


class Observer(Protocol):
    """Receives blocks of recorded rows (``time`` first), see :mod:`cosim.recorder`."""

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
    """Everything :func:`simulate` needs; built from a scenario by :func:`cosim.master.build_system`."""

    components: list[ComponentSetup]
    connections: list[tuple[str, str, str, str]]  # (src comp, src var, dst comp, dst var)
    start_time: float
    step: float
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
        return self.start_time + self.n_steps * self.step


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
        beyond ``system.step_timeout`` plus :data:`cosim.watchdog.GRACE` (status ``"timeout"``), or for
        :data:`~cosim.watchdog.GRACE` after a signal (``"interrupted"``): the recorded rows have reached the
        observers; it writes what else must survive (the summary), then the process ends (``os._exit``) with
        status 1, or the signal's. Default: close the observers and print the message.

    Returns
    -------
    RunResult
        ``status`` is ``"failed"`` with ``error`` naming component, time and cause if a slave failed,
        ``"timeout"`` with ``error`` naming component, call and time if a call exceeded ``system.step_timeout``
        and returned (a worker process's call is ended by killing the worker), and
        ``"terminated"`` with ``note`` naming it if a slave ended the simulation itself (see
        :class:`~cosim.slaves.SlaveTerminated`): the run then ends normally at the start of that step, the
        last row recorded, every slave terminated and freed.
        ``KeyboardInterrupt`` is re-raised after the rows done so far reached the observers; one requested
        through :data:`STOP` is raised at the next macro-step boundary.
    """
    h, t0, N = system.step, system.start_time, system.n_steps
    names = [c.name for c in system.components]
    order = system.order or names
    columns = ["time"] + [f"{c}.{v}" for c, v in system.record]
    units = ["s"] + [system.units.get(cv, "") for cv in system.record]
    types = ["Real"] + [system.types.get(cv, "Real") for cv in system.record]
    for ob in observers:
        ob.start(columns, units, types)
    rows = np.empty((batch, len(columns)))
    k = 0  # rows filled in the current block
    n_done = 0
    t_wall0 = _time.perf_counter()
    t_loop0 = t_loop1 = t_wall0

    def flush() -> None:
        nonlocal k
        if k:
            cur[0] = None  # writing is not a component's call
            with wd.lock:  # the watchdog may be writing the same rows before it ends the process
                block, k = rows[:k], 0  # emptied first: an interrupted write is never written twice
                for ob in observers:
                    try:
                        ob.write(block)
                    except OSError as exc:  # an observer of another kind: still a recording failure, not a component's
                        raise RecordingError(
                            getattr(exc, "filename", None) or getattr(ob, "path", "?"), os_reason(exc)
                        ) from None

    deferring = threading.current_thread() is threading.main_thread()  # signal handlers run there only
    stop = STOP if deferring else StopRequest()  # the watchdog leaves a timeout here

    def abandon(status: str, message: str) -> None:  # from the watchdog thread, the main one stuck in a call
        flush()
        if on_abandon is not None:
            on_abandon(status, message)
            return
        for ob in observers:
            close = getattr(ob, "close", None)
            if close is not None:
                close()
        import sys

        sys.stderr.write(f"error: {status}: {message}; the process ends\n")

    phase_time = [t0]  # [s] the time named for calls outside the stepping loop
    wd = Watchdog(system.step_timeout, lambda n: t0 + n * h if n >= 0 else phase_time[0], stop, abandon)
    cur = wd.cur
    marks = [0]  # counts down: each call outside the loop is told apart from the one before

    def mark(name: str, call: str, slave: Any) -> None:  # a call outside the hot loop, for the watchdog
        marks[0] -= 1
        cur[0], cur[1] = (name, call, slave), marks[0]

    status, error, note = "ok", None, None
    phase_who = None  # the slave being called outside the hot loop (for a message naming it)
    stage = "initialization"  # or "stepping"
    with wd, contextlib.ExitStack() as stack:
        slots: dict[str, _Slot] = {}
        try:
            if deferring:
                stop.pending, stop.deferring = None, True
            for cs in system.components:
                mark(cs.name, "loading", None)
                phase_who = cs.name  # loading an FMU can fail (a missing binary): blame it by name
                try:
                    slave = cs.factory(log)
                except SlaveError as exc:  # made before the start time is known to it
                    raise SlaveError(cs.name, t0, exc.what) from None
                stack.callback(_marked_free, mark, cs.name, slave)  # freed in all cases, in reverse order of creation
                slots[cs.name] = _Slot(cs, slave)

            # -- layout of Y (time, then per slave: connected outputs and recorded variables) and U --------
            for sc, sv, dc, dv in system.connections:
                if sv not in slots[sc].reads:
                    slots[sc].reads.append(sv)
                slots[dc].inputs.append(dv)
            for c, v in system.record:
                names_of = slots[c].reads if system.types.get((c, v), "Real") == "Real" else slots[c].others
                if v not in names_of:
                    names_of.append(v)
            y_pos: dict[tuple[str, str], int] = {}
            u_pos: dict[tuple[str, str], int] = {}
            ny, nu = 1, 0
            for name in names:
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
            Y = np.zeros(ny)
            U = np.zeros(nu)
            src = np.zeros(nu, dtype=np.intp)
            for sc, sv, dc, dv in system.connections:
                src[u_pos[(dc, dv)]] = y_pos[(sc, sv)]
            rec = np.array([0] + [y_pos[cv] for cv in system.record], dtype=np.intp)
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

            def read(s: _Slot) -> None:
                nonlocal phase_who
                phase_who = s.name
                if s.reads:
                    mark(s.name, "getReal", s.slave)
                    s.slave.get_real(s.vr_out, s.val_out)
                if s.read_others is not None:
                    mark(s.name, "getInteger/getBoolean", s.slave)
                    s.read_others(s.Yo)

            def feed(s: _Slot) -> None:
                nonlocal phase_who
                phase_who = s.name
                if s.inputs:
                    np.take(Y, s.src, out=s.U)
                    mark(s.name, "setReal", s.slave)
                    s.slave.set_real(s.vr_in, s.val_in)

            # -- initialization -------------------------------------------------------------------------
            t_stop = t0 + N * h
            for name in names:
                phase_who = name
                mark(name, "instantiate", slots[name].slave)
                slots[name].slave.instantiate()
                mark(name, "setupExperiment", slots[name].slave)
                slots[name].slave.setup(t0, t_stop)
            starts = {name: dict(slots[name].setup.start) for name in names}
            for comp, var, value in system.events.get(0, []):  # an event at t0 is a start value
                starts[comp][var] = value
            for name in names:
                phase_who = name
                mark(name, "setting start values", slots[name].slave)
                slots[name].slave.set_start(starts[name])
            for name in names:
                phase_who = name
                mark(name, "enterInitializationMode", slots[name].slave)
                slots[name].slave.enter_initialization()
            for name in names:
                read(slots[name])
            for _ in range(system.init_sweeps):
                for name in order:
                    feed(slots[name])
                    read(slots[name])
            for name in order:
                phase_who = name
                mark(name, "exitInitializationMode", slots[name].slave)
                slots[name].slave.exit_initialization()
            Y[0] = t0
            for name in names:
                read(slots[name])
            _check_finite(Y, slots, order, t0)
            np.take(Y, rec, out=rows[0])
            k = 1
            if stop.pending is not None:
                raise stop.pending

            # -- stepping -------------------------------------------------------------------------------
            period = math.lcm(*(s.m for s in slots.values()))
            seq = [slots[n] for n in order]

            def plan(r: int) -> list[tuple]:
                # per phase r of the multi-rate period: (slave, due to step, publishes at the end of this step)
                return [(s, r % s.m == 0, (r + 1) % s.m == 0, s.m * h) for s in seq]

            phases = [plan(r) for r in range(period)]
            jacobi = system.algorithm == "jacobi"
            # hot-loop tuples of bound methods; one list per phase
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
                    feed_t = (np.take, Y, s.src, s.U, s.slave.set_real, s.vr_in, s.val_in) if s.inputs else None
                    read_t = (s.slave.get_real, s.vr_out, s.val_out) if (pub and s.reads) else None
                    # the watchdog's marks of this slave's calls, made once: the hot loop only stores them
                    tags = tuple((s.name, call, s.slave) for call in ("setReal", "doStep", "getReal"))
                    if due or read_t:
                        steps.append(
                            (feed_t if due else None, s.slave.do_step if due else None, H, read_t, s.name, tags)
                        )
                    if read_t:
                        reads.append((*read_t, s.name, tags[2]))
                hot.append((steps, reads, others))
            event_steps = {n: sets for n, sets in system.events.items() if n > 0}
            tick = max(1, N // 100)
            take = np.take
            isfinite = math.isfinite
            t_loop0 = _time.perf_counter()
            phase_who = None
            if jacobi:
                np.take(Y, src, out=U)
            stage = "stepping"
            for n in range(N):
                t = t0 + n * h
                cur[1] = n
                steps, reads, others = hot[n % period]
                if jacobi:
                    for ft, do_step, H, _, who, tags in steps:  # noqa: B007 - `who`: read via locals() on failure
                        if do_step is not None:
                            if ft is not None:
                                cur[0] = tags[0]
                                ft[4](ft[5], ft[6])
                            cur[0] = tags[1]
                            do_step(t, H)
                    for get, vrs, vals, who, tag in reads:  # noqa: B007 - `who`: read via locals() on failure
                        cur[0] = tag
                        get(vrs, vals)
                else:
                    for ft, do_step, H, rt, who, tags in steps:  # noqa: B007 - `who`: read via locals() on failure
                        if do_step is not None:
                            if ft is not None:
                                take(ft[1], ft[2], out=ft[3])
                                cur[0] = tags[0]
                                ft[4](ft[5], ft[6])
                            cur[0] = tags[1]
                            do_step(t, H)
                        if rt is not None:
                            cur[0] = tags[2]
                            rt[0](rt[1], rt[2])
                if others:
                    for read_others, view, who, tag in others:  # noqa: B007 - `who`: read via locals() on failure
                        cur[0] = tag
                        read_others(view)
                n1 = n + 1
                t1 = t0 + n1 * h
                Y[0] = t1
                if n1 in event_steps:
                    _apply_events(event_steps[n1], slots, phases[n % period], t1, cur)
                if not isfinite(Y.dot(Y)):  # NaN or inf anywhere (a huge finite value only costs a recheck)
                    _check_finite(Y, slots, order, t1)  # in stepping order: the first one had finite inputs
                if jacobi:
                    take(Y, src, out=U)
                take(Y, rec, out=rows[k])
                k += 1
                n_done = n1
                if k == batch:
                    flush()
                if progress is not None and n1 % tick == 0:
                    cur[0] = None  # a terminal that blocks the bar is not a component's call
                    progress(n1, N)
                if stop.pending is not None:
                    raise stop.pending
            t_loop1 = _time.perf_counter()
            who = None
            phase_time[0] = t0 + n_done * h
            for name in names:
                phase_who = name
                mark(name, "terminate", slots[name].slave)
                slots[name].slave.terminate()
            if stop.pending is not None:
                raise stop.pending
        except RecordingError:
            t_loop1 = _time.perf_counter()
            raise  # the caller reports it (the file and the reason); the components are freed on the way out
        except SlaveTerminated as exc:
            # a normal end at the last recorded row (t0 + n_done h, where the refused step began)
            t_loop1 = _time.perf_counter()
            status, note = "terminated", str(exc)
            phase_time[0] = t0 + n_done * h
            try:
                for name in names:
                    phase_who = name
                    mark(name, "terminate", slots[name].slave)
                    slots[name].slave.terminate()
            except Exception as exc2:  # noqa: BLE001 - a failing fmi2Terminate is a failed run after all
                status, error = (
                    "failed",
                    str(exc2)
                    if isinstance(exc2, SlaveError)
                    else str(
                        SlaveError(phase_who or "?", t0 + n_done * h, f"terminate: {type(exc2).__name__}: {exc2}")
                    ),
                )
        except CallTimeout as exc:
            t_loop1 = _time.perf_counter()
            status, error = "timeout", str(exc)
        except SlaveError as exc:
            t_loop1 = _time.perf_counter()
            if stage == "stepping" and system.algorithm == "jacobi":
                culprits: list[str] = []  # every input was routed from outputs checked finite
            else:  # Gauss-Seidel routes at once; initialization routes from every output read so far
                culprits = (
                    order[: order.index(exc.instance)]
                    if stage == "stepping" and exc.instance in order
                    else [n for n in order if n != exc.instance]
                )
            status, error = (
                "failed",
                str(
                    _first_non_finite(
                        exc, locals().get("Y"), slots, culprits, t0 + (n_done + (stage == "stepping")) * h
                    )
                ),
            )
        except Exception as exc:  # noqa: BLE001 - fmpy raises its own exceptions from setReal/getReal
            # `who` names the slave being called (a zero-cost try: nothing is tracked per step for this)
            t_loop1 = _time.perf_counter()
            name = locals().get("who") or phase_who
            messages = slots[name].slave.messages[-3:] if name in slots else None
            status, error = (
                "failed",
                str(SlaveError(name or "?", t0 + n_done * h, f"{type(exc).__name__}: {exc}", messages)),
            )
        except KeyboardInterrupt as exc:
            try:
                flush()
            except RecordingError as failure:  # the signal still decides the exit; the message tells the rest
                exc.recording_error = failure
            raise
        finally:
            if deferring:
                stop.deferring, stop.pending = False, None
            flush()
            phase_time[0] = t0 + n_done * h
    wall = _time.perf_counter() - t_wall0
    return RunResult(status, n_done, t0 + n_done * h, wall, max(t_loop1 - t_loop0, 0.0), error, note)


def _marked_free(mark: Callable[[str, str, Any], None], name: str, slave: Any) -> None:
    mark(name, "freeInstance", slave)
    slave.free()


def _apply_events(
    sets: list[tuple[str, str, Any]], slots: dict[str, _Slot], phase: list[tuple], t: float, cur: list | None = None
) -> None:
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
