"""An FMU in a worker process, behind :class:`cosim.components.slaves.FmuSlave`'s interface.

The worker (``python -m cosim.worker FD``) holds one :class:`~cosim.components.slaves.FmuSlave` and serves the master's
calls over a socket pair, one message per call (:mod:`multiprocessing.connection` framing, pickled tuples).
A hang, a segfault or a fatal error of the FMU then stays in the worker: the master kills it on a timeout or
a signal (:meth:`WorkerSlave.abort`, from :mod:`cosim.components.watchdog`), sees its death as the component's failure,
and goes on with the next variant. The price is one round trip per call (docs/reliability.md).

Protocol: ``(op, *args)`` from the master; the worker answers ``("ok", value)`` or ``("error", kind, instance,
time, what, message)``, after any number of ``("log", status, message)`` messages of the FMU. ``set`` (setReal)
gets no answer: a failure is reported with the next call's answer, which comes before any step uses the value.
The answer to ``step`` carries the outputs of every buffer the master has read so far, read right after the
step: the master's getReal calls that follow are then answered without a round trip, until
any other call could change the outputs. So a macro step costs one round trip per FMU.
"""

from __future__ import annotations

import ctypes
import os
import signal
import socket
import subprocess
import sys
from multiprocessing.connection import Connection
from pathlib import Path
from typing import Any, Callable

import numpy as np

from .slaves import LogSink, SlaveError, SlaveTerminated

_PR_SET_PDEATHSIG = 1


def _signal_name(code: int | None) -> str:
    if code is None:
        return "still running"
    if code < 0:
        try:
            return f"killed by {signal.Signals(-code).name}"
        except ValueError:
            return f"killed by signal {-code}"
    return f"exit status {code}"


class WorkerSlave:
    """An FMI 2.0 co-simulation FMU run by a worker process; the same calls as
    :class:`~cosim.components.slaves.FmuSlave`.

    Parameters
    ----------
    path : str or Path
        The ``.fmu`` file.
    instance_name : str
        Name of this instance (used in every message).
    log : callable, optional
        ``log(instance, status, message)`` for the FMU's log messages.
    """

    def __init__(self, path: str | Path, instance_name: str, log: LogSink | None = None) -> None:
        self.path, self.name, self._sink = Path(path), instance_name, log
        self.messages: list[str] = []
        self._time = 0.0
        self._abort: BaseException | None = None
        self._closed = False
        self._ahead: dict[int, bytes] = {}  # outputs the worker read right after the last step, by buffer key
        parent, child = socket.socketpair()
        env = dict(os.environ)
        root = str(Path(__file__).resolve().parents[2])  # this package's folder, wherever it is imported from
        env["PYTHONPATH"] = os.pathsep.join([root] + [p for p in env.get("PYTHONPATH", "").split(os.pathsep) if p])
        try:
            # its own session: a Ctrl-C at the terminal goes to the master, which decides what the worker does
            self._proc = subprocess.Popen(
                [sys.executable, "-m", "cosim.components.worker", str(child.fileno())],
                pass_fds=(child.fileno(),),
                env=env,
                stdin=subprocess.DEVNULL,
                start_new_session=True,
            )
        finally:
            child.close()
        self._conn = Connection(parent.detach())
        self.variables = self._ask("open", str(self.path), instance_name)

    # -- messages -------------------------------------------------------------------------------------
    def abort(self, reason: BaseException) -> None:
        """Kill the worker (from another thread); the call in progress, and every later one, raises ``reason``."""
        self._abort = reason
        try:
            self._proc.kill()
        except OSError:
            pass

    def _dead(self, what: str) -> BaseException:
        if self._abort is not None:
            return self._abort
        try:
            code = self._proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            code = None
        return SlaveError(
            self.name, self._time, f"its worker process ended during {what} ({_signal_name(code)})", self.messages[-3:]
        )

    def _send(self, msg: tuple, what: str) -> None:
        if self._abort is not None:
            raise self._abort
        try:
            self._conn.send(msg)
        except (OSError, EOFError):
            raise self._dead(what) from None

    def _ask(self, *msg: Any, what: str | None = None) -> Any:
        what = what or msg[0]
        self._ahead = {}  # any call may change the outputs
        self._send(msg, what)
        while True:
            try:
                reply = self._conn.recv()
            except (OSError, EOFError):
                raise self._dead(what) from None
            if reply[0] == "ok":
                return reply[1]
            if reply[0] == "log":
                self._on_log(reply[1], reply[2])
                continue
            _, kind, instance, time, what_failed, text = reply
            exc = SlaveTerminated(instance, time) if kind == "terminated" else SlaveError(instance, time, what_failed)
            exc.args = (text,)  # the worker's message as it made it
            raise exc

    def _on_log(self, status: str, message: str) -> None:
        if status not in ("ok", "pending"):
            self.messages.append(message)
        if self._sink is not None:
            self._sink(self.name, status, message)

    # -- the FmuSlave calls ---------------------------------------------------------------------------
    def vr(self, name: str) -> int:
        return self.variables[name]

    def instantiate(self, logging_on: bool = True) -> None:
        self._ask("instantiate", logging_on)

    def setup(self, start_time: float, stop_time: float | None = None) -> None:
        self._time = start_time
        self._ask("setup", start_time, stop_time, what="setupExperiment")

    def set_start(self, values: dict[str, Any]) -> None:
        self._ask("set_start", values, what="setting start values")

    def enter_initialization(self) -> None:
        self._ask("enter_initialization", what="enterInitializationMode")

    def exit_initialization(self) -> None:
        self._ask("exit_initialization", what="exitInitializationMode")

    def real_buffer(self, names: list[str]) -> tuple[int, np.ndarray]:
        """(a key of the worker's preallocated buffer, a value array) for :meth:`set_real` / :meth:`get_real`."""
        return self._ask("buffer", list(names)), np.zeros(len(names))

    def set_real(self, key: int, values: Any) -> None:
        self._ahead = {}  # outputs may feed through from the inputs
        self._send(("set", key, np.asarray(values, dtype=float).tobytes()), "setReal")

    def get_real(self, key: int, values: Any) -> Any:
        data = self._ahead.pop(key, None)
        if data is None:
            data = self._ask("get", key, what="getReal")
        values[:] = np.frombuffer(data, dtype=float)
        return values

    def other_reader(self, names: list[str]) -> Callable[[np.ndarray], None]:
        key = self._ask("others", list(names))

        def read(out: np.ndarray) -> None:
            out[:] = np.frombuffer(self._ask("read_others", key, what="getInteger/getBoolean"), dtype=float)

        return read

    def do_step(self, t: float, h: float) -> None:
        self._time = t
        self._ahead = self._ask("step", t, h, what="doStep")

    def terminate(self) -> None:
        self._ask("terminate")

    def free(self) -> None:
        """Free the instance and end the worker; safe to call twice, also after the worker died."""
        if self._closed:
            return
        self._closed = True
        try:
            if self._abort is None and self._proc.poll() is None:
                self._conn.send(("free",))
                if self._conn.poll(5):  # a worker that hangs in fmi2FreeInstance is killed below
                    while self._conn.recv()[0] == "log":
                        pass
        except (OSError, EOFError):
            pass
        finally:
            self._conn.close()
            if self._proc.poll() is None:
                try:
                    self._proc.wait(timeout=1)
                except subprocess.TimeoutExpired:
                    self._proc.kill()
                    self._proc.wait()


# -- the worker side ------------------------------------------------------------------------------------
def _read_ahead(slave: Any, buffers: list, keys: list[int]) -> dict[int, bytes]:
    """The buffers ``keys`` the master reads after every step, read right after it (sent with the step's
    answer, saving a round trip each); none if one fails: the master's own getReal then reports it."""
    value = {}
    try:
        for key in keys:
            vrs, vals = buffers[key]
            value[key] = bytes(slave.get_real(vrs, vals))
    except Exception:  # noqa: BLE001 - not read ahead: the master's own getReal reports it
        return {}
    return value


def _error_reply(exc: BaseException, msg: tuple, slave: Any) -> tuple:
    """The answer to a call that failed: a :class:`SlaveError` (or :class:`SlaveTerminated`) as a message."""
    op = msg[0]
    kind = "terminated" if isinstance(exc, SlaveTerminated) else "error"
    if not isinstance(exc, SlaveError):
        name = slave.name if slave is not None else (msg[2] if op == "open" else "?")
        exc = SlaveError(name, getattr(slave, "_time", 0.0), f"{op}: {type(exc).__name__}: {exc}")
    return ("error", kind, exc.instance, exc.time, exc.what, str(exc))


def serve(conn: Connection) -> None:
    """Answer the master's calls on ``conn`` until ``free`` or the master's end."""
    from .slaves3 import open_fmu  # FMI 2.0 or 3.0

    def sink(_instance: str, status: str, message: str) -> None:
        conn.send(("log", status, message))

    slave: Any = None
    buffers: list[tuple[Any, Any]] = []
    readers: list[tuple[Callable[[np.ndarray], None], np.ndarray]] = []
    deferred: BaseException | None = None  # a failed setReal, reported with the next answer
    read_after_step: list[int] = []  # buffer keys the master has read: read again right after every step
    while True:
        try:
            msg = conn.recv()
        except (EOFError, OSError):
            return  # the master ended
        op = msg[0]
        try:
            if op == "set":
                if deferred is None:
                    vrs, vals = buffers[msg[1]]
                    ctypes.memmove(vals, msg[2], len(msg[2]))
                    slave.set_real(vrs, vals)
                continue
            if deferred is not None:
                exc, deferred = deferred, None
                raise exc
            if op == "step":
                slave.do_step(msg[1], msg[2])
                value = _read_ahead(slave, buffers, read_after_step)
            elif op == "get":
                vrs, vals = buffers[msg[1]]
                value = bytes(slave.get_real(vrs, vals))
                if msg[1] not in read_after_step:
                    read_after_step.append(msg[1])
            elif op == "read_others":
                read, out = readers[msg[1]]
                read(out)
                value = out.tobytes()
            elif op == "open":
                slave = open_fmu(msg[1], msg[2], log=sink)
                value = {n: v.valueReference for n, v in slave.variables.items()}
            elif op == "buffer":
                buffers.append(slave.real_buffer(msg[1]))
                value = len(buffers) - 1
            elif op == "others":
                readers.append((slave.other_reader(msg[1]), np.zeros(len(msg[1]))))
                value = len(readers) - 1
            elif op == "setup":
                slave.setup(msg[1], msg[2])
                value = None
            elif op == "free":
                if slave is not None:
                    slave.free()
                conn.send(("ok", None))
                return
            else:  # instantiate, set_start, enter_initialization, exit_initialization, terminate
                value = getattr(slave, op)(*msg[1:])
        except BaseException as exc:  # noqa: BLE001 - every failure goes back to the master as a message
            if op == "set":
                deferred = exc
                continue
            conn.send(_error_reply(exc, msg, slave))
            continue
        conn.send(("ok", value))


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    # the master decides about signals; this process ends with it (also when it is killed)
    for signum in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
        signal.signal(signum, signal.SIG_IGN)
    try:
        ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_PDEATHSIG, signal.SIGKILL)
    except (OSError, AttributeError):  # not Linux: the worker still ends at the master's end of the pipe
        pass
    if os.getppid() == 1:
        return 1  # the master is already gone
    serve(Connection(int(argv[0])))
    return 0


if __name__ == "__main__":
    sys.exit(main())
