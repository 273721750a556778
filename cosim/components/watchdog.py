"""Bounded FMU calls: a thread that watches the call in progress and ends a run that is stuck in one.

The main thread marks every FMU call it makes (:attr:`Watchdog.cur`: the call's tag and the macro step); the
watchdog thread samples the mark every twentieth of the timeout (from :data:`TICK` to :data:`SLOW_TICK` seconds),
so a call that has not returned is seen without timing each call. It acts in two cases:

- the call has run longer than the timeout (``algorithm.step_timeout``, ``--step-timeout``);
- a signal (SIGINT, SIGTERM, SIGHUP) arrived while the call has been stuck for :data:`GRACE` seconds. The
  master's signal handlers run in the main thread only, between two Python instructions, so a C FMU in a busy
  loop never lets them run; the watchdog learns of the signal through ``signal.set_wakeup_fd``, which the
  interpreter's C-level handler writes at once (:func:`listen_to_signals`).

A component in a worker process (:mod:`cosim.components.worker`) is then killed, and its call raises the reason in the
main thread: the run ends as any failed or interrupted one does. A call in this process cannot be
interrupted safely: after a timeout the run stops when the call returns (the reason is raised at the next
macro-step boundary); if it does not return within :data:`GRACE` seconds more, the watchdog writes the rows
recorded so far and the summary (``on_abandon``), and ends the process with ``os._exit``.
"""

from __future__ import annotations

import os
import select
import signal
import sys
import threading
import time
from typing import Any, Callable

from .slaves import SlaveError

#: [s] The default bound on one FMU call. Our components' longest call is fmi2Instantiate (pythonfmu imports
#: the model): 20-60 ms here; their doStep takes well under 1 ms on average and at most about 9 ms under this
#: machine's load. 60 s is a margin of about a thousand for a slower machine or a heavier third-party FMU, and
#: still ends a stuck batch job within a minute. A scenario whose components legitimately take longer sets
#: ``algorithm.step_timeout``.
DEFAULT_STEP_TIMEOUT = 60.0
#: [s] The largest timeout accepted (a day; in effect no bound, for a debugger session).
MAX_STEP_TIMEOUT = 86400.0
#: [s] How long a call must have been stuck for a signal to end the run from the watchdog (a shorter wait for
#: the call to return is not worth a lost summary), and how long a call in this process may still take to
#: return after its timeout before the process is ended.
GRACE = 2.0
#: [s] The watchdog's shortest sampling period: a bound is detected at most a period late.
TICK = 0.05
#: [s] Its longest period, for the default timeout and for no timeout (signals wake it at once in any case).
#: Every wake-up of a second thread costs the stepping thread time on this 2-core machine (about 3 % of a macro
#: step at 20 wake-ups per second, docs/performance.md); a twentieth of the timeout keeps the bound's precision.
SLOW_TICK = 0.5


class CallTimeout(SlaveError):
    """A component's call did not return within the timeout (run status ``timeout``)."""

    def __init__(self, instance: str, time: float, what: str):
        RuntimeError.__init__(self, f"component {instance!r} timed out at t = {time:.6g} s: {what}")
        self.instance, self.time, self.what = instance, time, what


# -- signals seen from the watchdog thread ----------------------------------------------------------------
_SIGNAL_PIPE: tuple[int, int] | None = None  # (read end, write end), made once per process
_SIGNALS: dict[int, tuple[Callable[[str], BaseException], str, int]] = {}  # signum -> (exception, name, exit code)


def listen_to_signals(signals: dict[int, tuple[Callable[[str], BaseException], str, int]]) -> Callable[[], None]:
    """Let the watchdog see ``signals`` even while the main thread is stuck in a C call; returns an undo.

    Call from the main thread after installing Python handlers for them. ``signals`` maps a signal number to
    (a function making the exception the run ends with from a message, the signal's name, the exit status).
    """
    global _SIGNAL_PIPE
    if _SIGNAL_PIPE is None:
        r, w = os.pipe()
        os.set_blocking(r, False)
        os.set_blocking(w, False)
        _SIGNAL_PIPE = (r, w)
    _drain(_SIGNAL_PIPE[0])
    old = signal.set_wakeup_fd(_SIGNAL_PIPE[1], warn_on_full_buffer=False)
    _SIGNALS.clear()
    _SIGNALS.update(signals)

    def undo() -> None:
        signal.set_wakeup_fd(old)
        _SIGNALS.clear()

    return undo


def _drain(fd: int) -> bytes:
    out = b""
    while True:
        try:
            chunk = os.read(fd, 512)
        except BlockingIOError:
            return out
        if not chunk:
            return out
        out += chunk


class Watchdog:
    """Watches one run's calls. ``with Watchdog(...) as wd:`` around the run.

    Parameters
    ----------
    timeout : float or None
        Bound on one call [s]; None: no bound (signals are still watched).
    when : callable
        ``when(n)``: the time [s] of macro step ``n`` (-1: initialization), for messages.
    stop : StopRequest
        Where a timeout of a call in this process is left for the run to raise at its next boundary.
    abandon : callable
        ``abandon(status, message)``: writes what is recorded and the summary before the process ends.
    """

    def __init__(
        self, timeout: float | None, when: Callable[[int], float], stop: Any, abandon: Callable[[str, str], None]
    ) -> None:
        self.timeout, self.when, self.stop_request, self.abandon = timeout, when, stop, abandon
        #: [tag of the call in progress or None, macro step]; a tag is (component, call, slave)
        self.cur: list[Any] = [None, -1]
        self.lock = threading.RLock()  # held by the run while it writes rows, and by the watchdog to end it
        self._done = threading.Event()
        self._thread = threading.Thread(target=self._watch, name="cosim-watchdog", daemon=True)
        self._signal: int | None = None
        self._timed_out: Any = None  # the sample whose call has timed out
        self._timeout_exc: CallTimeout | None = None
        self.tick = SLOW_TICK if timeout is None else min(SLOW_TICK, max(TICK, timeout / 20))

    def __enter__(self) -> "Watchdog":
        if _SIGNAL_PIPE is not None and _SIGNALS:
            _drain(_SIGNAL_PIPE[0])  # signals from before this run were handled by the handlers
        self._thread.start()
        return self

    def __exit__(self, *exc: Any) -> None:
        self.cur[0] = None
        self._done.set()
        if _SIGNAL_PIPE is not None and _SIGNALS:
            try:
                os.write(_SIGNAL_PIPE[1], b"\0")  # wakes the thread's select now (0 is no signal), not a tick later
            except OSError:
                pass
        with self.lock:  # a watchdog ending the process holds it: the run does not go on meanwhile
            pass
        self._thread.join()

    # -- the thread -----------------------------------------------------------------------------------
    def _watch(self) -> None:
        last, since = None, time.monotonic()
        fd = _SIGNAL_PIPE[0] if _SIGNAL_PIPE is not None and _SIGNALS else None
        while not self._done.is_set():
            if fd is not None:
                ready, _, _ = select.select([fd], [], [], self.tick)
                if ready:
                    for b in _drain(fd):
                        if b in _SIGNALS and self._signal is None:
                            self._signal = b
            else:
                self._done.wait(self.tick)
            tag, n = self.cur
            now = time.monotonic()
            sample = (id(tag), n)
            if tag is None or sample != last:
                last, since = sample, now
                continue
            stuck = now - since
            if self._signal is not None and stuck >= GRACE:
                make, name, code = _SIGNALS[self._signal]
                msg = f"{name} while component {tag[0]!r} was stuck in {self._call(tag, n)} for {stuck:.1f} s"
                self._end(tag, sample, make(msg), "interrupted", code, msg)
            elif self.timeout is not None and stuck >= self.timeout and self._timed_out != sample:
                self._timed_out = sample
                what = f"{tag[1]} did not return within {self.timeout:g} s (step_timeout)"
                exc = self._timeout_exc = CallTimeout(tag[0], self.when(n), what)
                if hasattr(tag[2], "abort"):
                    tag[2].abort(exc)  # a worker process: killed, the call raises exc
                elif self.stop_request.pending is None:  # a signal's stop, already asked for, goes first
                    self.stop_request.pending = exc  # raised at the run's next boundary, if the call returns
            elif self._timed_out == sample and stuck >= self.timeout + GRACE:
                self._end(tag, sample, None, "timeout", 1, str(self._timeout_exc))

    def _call(self, tag: tuple, n: int) -> str:
        return f"{tag[1]} at t = {self.when(n):.6g} s"

    def _end(self, tag: tuple, sample: tuple, exc: BaseException | None, status: str, code: int, msg: str) -> None:
        if exc is not None and hasattr(tag[2], "abort"):
            tag[2].abort(exc)
            self._signal = None
            return
        with self.lock:
            if self._done.is_set() or (id(self.cur[0]), self.cur[1]) != sample:
                return  # the call returned meanwhile: the run ends by itself
            try:
                self.abandon(status, msg)
            except BaseException as err:  # noqa: BLE001 - the process ends in any case
                try:
                    sys.stderr.write(f"error: the results could not be completed: {err}\n")
                except Exception:  # noqa: BLE001
                    pass
            try:
                sys.stderr.flush()
            finally:
                os._exit(code)
