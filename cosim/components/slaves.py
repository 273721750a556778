"""One interface over a component instance: an FMU through fmpy, or a pure model in-process.

Both classes expose the same calls in the FMI 2.0 co-simulation order::

    s.instantiate(); s.setup(t0, t_stop); s.set_start(values)
    s.enter_initialization(); ... s.set_real / s.get_real ...; s.exit_initialization()
    (or s.start_up(t0, t_stop, values) for all of these when no values are exchanged during initialization)
    repeat: s.set_real(vrs, values); s.do_step(t, h); s.get_real(vrs)
    s.terminate(); s.free()        # free() is always safe to call, also after a failure

Values are addressed by value reference (ints) in the hot loop; :meth:`vr` maps names once.
"""

from __future__ import annotations

import atexit
import ctypes
import hashlib
import itertools
import os
import re
import shutil
import tempfile
import time as _time
import weakref
import zipfile
from pathlib import Path
from typing import Any, Callable

import numpy as np

from fmus.common.adapter import ModelAdapter, ModelFailure

try:
    import fcntl
except ImportError:  # not POSIX: each process extracts into a temporary folder, removed at exit only
    fcntl = None

LogSink = Callable[[str, str, str], None]  # (instance name, status, message)

_STATUS = {0: "ok", 1: "warning", 2: "discard", 3: "error", 4: "fatal", 5: "pending"}


# -- where FMUs are extracted ------------------------------------------------------------------------------
# Every process extracts into its own folder `pid<PID>-<random>` below one per-user root, and holds an
# exclusive flock on the folder's `owner.lock` for as long as it lives. At exit the folder is removed; a
# process that could not (SIGKILL, a segfault, a closed terminal's SIGHUP before the handlers) leaves its
# folder unlocked, and the next process that extracts removes it. A folder whose lock is held is never
# touched: pythonfmu imports an FMU's modules from the first extraction for the life of the process.
EXTRACT_ROOT_ENV = "ROBOFISH_EXTRACT_DIR"
_LOCK_NAME = "owner.lock"
_OWN: tuple[int, Path, int] | None = None  # (pid, folder, fd holding the lock) of this process


def extraction_root() -> Path:
    """The per-user folder below which FMUs and SSP archives are extracted.

    ``$ROBOFISH_EXTRACT_DIR`` if set, else ``$XDG_CACHE_HOME/robofish-cosim/extracted`` (default
    ``~/.cache/robofish-cosim/extracted``).
    """
    env = os.environ.get(EXTRACT_ROOT_ENV)
    if env:
        return Path(env)
    cache = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(cache) / "robofish-cosim" / "extracted"


def _usable_root() -> Path:
    root = extraction_root()
    try:
        root.mkdir(parents=True, exist_ok=True, mode=0o700)
        if os.access(root, os.W_OK | os.X_OK):
            return root
    except OSError:
        pass
    # no writable home (a locked-down CI user): a per-user folder in the temp folder, if it is really ours
    uid = os.getuid()
    root = Path(tempfile.gettempdir()) / f"robofish-cosim-{uid}"
    try:
        root.mkdir(mode=0o700, exist_ok=True)
        st = os.lstat(root)
        if st.st_uid == uid and not os.path.islink(root) and os.access(root, os.W_OK | os.X_OK):
            return root
    except OSError:
        pass
    return Path(tempfile.mkdtemp(prefix="robofish-cosim-"))


def remove_stale_extractions(root: Path, grace: float = 60.0) -> list[Path]:
    """Remove the extraction folders below ``root`` whose process has ended; returns the removed folders.

    A folder ``pid*`` is stale when nobody holds the lock on its ``owner.lock``; a half-made one (``.new-*``,
    being locked and renamed by its process) only when it is also more than ``grace`` seconds old.
    """
    removed = []
    try:
        entries = list(os.scandir(root))
    except OSError:
        return removed
    for entry in entries:
        if not (entry.name.startswith(("pid", ".new-")) and entry.is_dir(follow_symlinks=False)):
            continue
        folder = Path(entry.path)
        try:
            if entry.name.startswith(".new-") and _time.time() - entry.stat(follow_symlinks=False).st_mtime <= grace:
                continue
        except OSError:
            continue
        try:
            fd = os.open(folder / _LOCK_NAME, os.O_RDWR | os.O_CLOEXEC | os.O_NOFOLLOW)
        except FileNotFoundError:  # left before its lock file was made (or removed meanwhile by another sweep)
            if entry.name.startswith(".new-"):
                shutil.rmtree(folder, ignore_errors=True)
                removed.append(folder)
            continue
        except OSError:
            continue
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:  # held: its process is alive
            os.close(fd)
            continue
        try:
            shutil.rmtree(folder, ignore_errors=True)  # removed while holding its lock: nobody adopts it meanwhile
            removed.append(folder)
        finally:
            os.close(fd)
    return removed


def process_folder() -> Path:
    """This process's extraction folder (made, and the stale folders of ended processes removed, on first use)."""
    global _OWN
    if _OWN is not None and _OWN[0] == os.getpid():
        return _OWN[1]
    if fcntl is None:
        _OWN = (os.getpid(), Path(tempfile.mkdtemp(prefix="robofish-cosim-")), -1)
        return _OWN[1]
    root = _usable_root()
    remove_stale_extractions(root)
    new = Path(tempfile.mkdtemp(prefix=".new-", dir=root))  # not taken for stale: locked before it is renamed
    try:
        fd = os.open(new / _LOCK_NAME, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o600)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            os.write(fd, f"{os.getpid()}\n".encode())
            folder = root / f"pid{os.getpid()}-{new.name[len('.new-') :]}"
            os.rename(new, folder)
        except OSError:
            os.close(fd)
            raise
    except OSError:  # a file system without locks: a temporary folder outside the root, removed at exit only
        shutil.rmtree(new, ignore_errors=True)
        _OWN = (os.getpid(), Path(tempfile.mkdtemp(prefix="robofish-cosim-")), -1)
        return _OWN[1]
    _OWN = (os.getpid(), folder, fd)
    return folder


@atexit.register
def _remove_process_folder() -> None:
    if _OWN is not None and _OWN[0] == os.getpid():  # not in a forked child: the parent still uses it
        shutil.rmtree(_OWN[1], ignore_errors=True)
        if _OWN[2] >= 0:
            os.close(_OWN[2])


# One extraction per FMU (by content) and process. Python FMUs import their modules once per process from the
# first extracted copy, so that copy must outlive every instance that was freed; it is removed at exit.
_EXTRACTED: dict[str, str] = {}
_DIGESTS: dict[tuple[str, int, int], str] = {}


def fmu_digest(path: Path) -> str:
    """SHA-256 of an FMU file (hex), cached per path, modification time and size."""
    st = path.stat()
    key = (str(path.resolve()), st.st_mtime_ns, st.st_size)
    if key not in _DIGESTS:
        h = hashlib.sha256()
        with open(path, "rb") as f:
            for chunk in iter(lambda: f.read(1 << 20), b""):
                h.update(chunk)
        _DIGESTS[key] = h.hexdigest()
    return _DIGESTS[key]


def _extract_once(path: Path) -> str:
    from .archive import extract, fmu_member

    digest = fmu_digest(path)
    if digest not in _EXTRACTED:
        # within the archive limits, and only what runs the FMU (docs/reliability.md)
        folder = tempfile.mkdtemp(prefix=f"{path.stem[:40]}-{digest[:12]}-", dir=process_folder())
        extract(path, folder, fmu_member)
        _EXTRACTED[digest] = folder
    return _EXTRACTED[digest]


# -- FMUs that returned fmi2Fatal ----------------------------------------------------------------------
# FMI 2.0: after fmi2Fatal no function of the FMU may be called again, for any instance. A pythonfmu FMU
# instantiated again after a fatal error crashed the process at exit. So a fatal status is recorded per FMU
# (by content) for the life of the process, and such an FMU is refused before it is loaded again.
_FATAL: dict[str, str] = {}  # digest -> what returned fatal, in which component, when


def fatal_record(path: str | Path) -> str | None:
    """What returned fmi2Fatal earlier in this process for the FMU at ``path`` (same content), or ``None``."""
    try:
        return _FATAL.get(fmu_digest(Path(path)))
    except OSError:
        return None


# -- FMU log messages ------------------------------------------------------------------------------------
# FMI 2.0 makes a log message a printf format with variadic arguments, which ctypes cannot receive. fmpy's
# logger proxy (fmpy.logging.addLoggerProxy) formats it in C, then calls one logger that it keeps in a single
# process-wide slot. So every FmuSlave installs the same router, and the router finds the slave by the
# componentEnvironment the slave passed to fmi2Instantiate (the FMU hands it back with every message).
_LOG_ROUTES: "weakref.WeakValueDictionary[int, FmuSlave]" = weakref.WeakValueDictionary()
_LOG_KEYS = itertools.count(1)
_double = ctypes.c_double
_LOG_ROUTER: Any = None  # the ctypes callback, made once and kept for the life of the process


def _route_log(env: Any, instance: bytes, status: int, category: bytes, message: bytes) -> None:
    slave = _LOG_ROUTES.get(env) if env else None
    if slave is not None:
        slave._on_log(status, message)
        return
    # another user of the proxy in this process (fmpy's default callbacks, fmpy.simulate_fmu): print as fmpy does
    from fmpy.fmi2 import printLogMessage

    printLogMessage(env, instance, status, category, message)


def _log_router() -> Any:
    global _LOG_ROUTER
    if _LOG_ROUTER is None:
        from fmpy import fmi2

        _LOG_ROUTER = fmi2.fmi2CallbackLoggerTYPE(_route_log)
    return _LOG_ROUTER


class SlaveError(RuntimeError):
    """A component failed: which one, when and why are in the message."""

    def __init__(self, instance: str, time: float, what: str, messages: list[str] | None = None):
        # an FMU's message may span lines (a Python traceback): kept on the error's one line
        detail = (
            f"; FMU said: {' | '.join(m.replace(chr(13), '').replace(chr(10), ' ') for m in messages)}"
            if messages
            else ""
        )
        super().__init__(f"component {instance!r} failed at t = {time:.6g} s: {what}{detail}")
        self.instance, self.time, self.what = instance, time, what


class SlaveTerminated(SlaveError):
    """A component ended the simulation itself: a ``doStep`` returned fmi2Discard with
    ``fmi2GetBooleanStatus(fmi2Terminated)`` true. Not a failure: the run ends at ``time``, the component's last
    successful time (``fmi2LastSuccessfulTime``, from the refused step's start to its end), where its outputs
    are valid. A caller that does not know this class sees a :class:`SlaveError`."""

    def __init__(self, instance: str, time: float, messages: list[str] | None = None):
        RuntimeError.__init__(self, f"component {instance!r} ended the simulation at t = {time:.6g} s")
        self.instance, self.time, self.what = instance, time, "ended the simulation"
        self.messages = list(messages or [])


def load_fmu(slave_class: Any, path: Path, md: Any, instance_name: str, fatal: str) -> tuple[str, str, Any]:
    """Instantiate the shared library of an FMU (fmpy's ``FMU2Slave`` or ``FMU3Slave``), unzipped once per process.

    Parameters
    ----------
    slave_class : type
        fmpy's slave class of the FMU's FMI version.
    path : Path
        The FMU.
    md : fmpy ModelDescription
        Its model description.
    instance_name : str
        The component's name.
    fatal : str
        The FMI version's fatal status (``"fmi2Fatal"``), for the refusal of an FMU that returned it before.

    Returns
    -------
    tuple
        ``(digest, unzip folder, fmpy slave)``.

    Raises
    ------
    SlaveError
        The FMU returned ``fatal`` earlier in this process (FMI allows no further call to it), or its binary
        does not load.
    """
    digest = fmu_digest(path)
    if digest in _FATAL:
        raise SlaveError(
            instance_name,
            0.0,
            f"{path} is not loaded again: it returned {fatal} earlier in this process ({_FATAL[digest]}), "
            "after which FMI allows no further call to it; run it in a new process",
        )
    unzip = _extract_once(path)
    try:
        fmu = slave_class(
            guid=md.guid,
            unzipDirectory=unzip,
            modelIdentifier=md.coSimulation.modelIdentifier,
            instanceName=instance_name,
        )
    except Exception as exc:  # noqa: BLE001 - fmpy raises a bare Exception for a missing binary
        # the extraction folder means nothing to the user: name the file inside the FMU instead
        why = str(exc).replace(str(unzip).rstrip("/") + "/", "")
        raise SlaveError(instance_name, 0.0, f"cannot load {path}: {why}") from None
    return digest, unzip, fmu


class _StartUp:
    """The whole set-up sequence in one call, for driving a single component (tests, tools)."""

    def start_up(
        self, start_time: float = 0.0, stop_time: float | None = None, start: dict[str, Any] | None = None
    ) -> "_StartUp":
        """instantiate, setup, set start values, enter and exit initialization mode; returns ``self``."""
        self.instantiate()
        self.setup(start_time, stop_time)
        self.set_start(start or {})
        self.enter_initialization()
        self.exit_initialization()
        return self


class FmuSlave(_StartUp):
    """An FMI 2.0 co-simulation FMU driven through fmpy's low-level API with preallocated ctypes arrays.

    Parameters
    ----------
    path : str or Path
        The ``.fmu`` file.
    instance_name : str
        Name of this instance (used in every message).
    log : callable, optional
        ``log(instance, status, message)`` for the FMU's log messages; default collects them only.
    """

    def __init__(self, path: str | Path, instance_name: str, log: LogSink | None = None) -> None:
        from fmpy import fmi2, read_model_description

        self._fmi2 = fmi2
        self.path = Path(path)
        self.name = instance_name
        self.md = read_model_description(str(self.path), validate=False)
        if self.md.coSimulation is None:
            raise ValueError(f"{self.path}: not a co-simulation FMU")
        self.variables = {v.name: v for v in self.md.modelVariables}
        from fmus.build import switch_items

        with zipfile.ZipFile(self.path) as z:
            self.switches = switch_items(z.read("modelDescription.xml"))  # variable -> ((item, value), ...)
        self._real_names = {v.valueReference: v.name for v in self.md.modelVariables if v.type == "Real"}
        self._sink = log
        self.messages: list[str] = []  # error/warning messages of the FMU, newest last
        self.errors_logged = 0  # messages logged with status error or fatal
        self._fmu = None
        self._instantiated = False
        self._digest, self._dir, self._fmu = load_fmu(fmi2.FMU2Slave, self.path, self.md, instance_name, "fmi2Fatal")
        self._time = 0.0
        self._error_time: float | None = None  # the time of the call during which the FMU last logged an error
        self._comp = None
        # pythonfmu (0.7.0) passes its messages as the format string, unescaped: formatting one that holds a
        # '%' (a path, a percentage) would read arguments that are not there, so those are not formatted
        self.formats_log = not (self.md.generationTool or "").startswith("PythonFMU")
        self._log_key = next(_LOG_KEYS)
        self._sizes: dict[int, ctypes.c_size_t] = {}

    # -- names and types ------------------------------------------------------------------------------
    def vr(self, name: str) -> int:
        """Value reference of variable ``name``."""
        return self.variables[name].valueReference

    def _on_log(self, status: int, message: bytes) -> None:
        text = message.decode("utf-8", "replace") if message else ""
        if not self.formats_log:
            text = text.replace("%%", "%")  # the message as printf would print it without arguments
        level = _STATUS.get(status, str(status))
        if status >= 1:
            self.messages.append(text)
        if status >= 3:
            self.errors_logged += 1
            self._error_time = self._time
        if self._sink is not None:
            self._sink(self.name, level, text)

    def _check(self, status: int, what: str, cause: str = "") -> None:
        if status > 1:  # warning is fine; discard, error and fatal stop the run
            if status == 4:
                _FATAL.setdefault(self._digest, f"{what} of component {self.name!r} at t = {self._time:.6g} s")
            raise SlaveError(
                self.name, self._time, f"{what} returned {_STATUS.get(status, status)}{cause}", self.messages[-3:]
            )

    def _check_values(self, status: int, call: str, vrs: Any) -> None:
        """``_check`` for getReal/setReal, naming the variables asked for, and those the FMU did not know."""
        names = [self._real_names.get(vr, f"#{vr}") for vr in vrs]
        # pythonfmu reports a value reference its Python class never registered as a Python exception with the
        # call's arguments (`[getReal] PyObject_CallMethod (999,)`): name that variable and say why
        unknown = {int(m) for text in self.messages[-3:] for m in re.findall(r"\((\d+),\)", text)} & set(vrs)
        cause = ""
        if unknown:
            cause = (
                ": the FMU does not know "
                + ", ".join(f"{self._real_names.get(vr, vr)} (value reference {vr})" for vr in sorted(unknown))
                + ", which its modelDescription.xml declares"
            )
        self._check(status, f"{call}({', '.join(names)})", cause)

    # -- life cycle -----------------------------------------------------------------------------------
    def instantiate(self, logging_on: bool = True) -> None:
        fmi2 = self._fmi2
        callbacks = fmi2.fmi2CallbackFunctions()
        callbacks.logger = _log_router()
        callbacks.allocateMemory = fmi2.fmi2CallbackAllocateMemoryTYPE(fmi2.calloc)
        callbacks.freeMemory = fmi2.fmi2CallbackFreeMemoryTYPE(fmi2.free)
        callbacks.componentEnvironment = self._log_key
        _LOG_ROUTES[self._log_key] = self
        if self.formats_log:
            from fmpy.logging import addLoggerProxy

            # at every instantiation: someone else may have put another logger into the proxy's slot since
            addLoggerProxy(ctypes.byref(callbacks))
        self._callbacks = callbacks  # the FMU keeps a pointer to it until fmi2FreeInstance
        try:
            self._fmu.instantiate(callbacks=callbacks, loggingOn=logging_on)
        except Exception as exc:
            raise SlaveError(self.name, self._time, f"instantiation failed ({exc})", self.messages[-3:]) from None
        self._instantiated = True
        self._comp = self._fmu.component
        # The hot-loop calls go to the library directly: fmpy's wrappers add a few microseconds of logging
        # and checks per call (9 calls per macro step for three FMUs); the status is checked here instead.
        # They are fresh function objects without argtypes, given ctypes arguments made once (the instance, the
        # sizes) or made directly (the times, as c_double): converting each argument through argtypes cost
        # about 0.5 µs per call.
        # A pythonfmu FMU runs its Python code under the GIL at every call: called through ctypes.PyDLL, the
        # GIL stays with this thread instead of being released by ctypes and taken back at once by the FMU
        # (0.3-0.7 µs per call). Its Python code still lets the watchdog's thread run (the interpreter hands
        # the GIL over between bytecodes); any other FMU, whose C code may block, is called with the GIL released.
        dll = self._fmu.dll
        if not self.formats_log:
            dll = ctypes.PyDLL(self._fmu.dll._name, handle=self._fmu.dll._handle)
        self._f_set_real = dll["fmi2SetReal"]  # [] makes a new function object; fmpy's stay as it set them
        self._f_get_real = dll["fmi2GetReal"]
        self._f_do_step = dll["fmi2DoStep"]
        self._c_comp = ctypes.c_void_p(self._comp)
        self._c_true = fmi2.fmi2Boolean(1)  # noSetFMUStatePriorToCurrentPoint

    def _size(self, n: int) -> ctypes.c_size_t:
        size = self._sizes.get(n)
        if size is None:
            size = self._sizes[n] = ctypes.c_size_t(n)
        return size

    def setup(self, start_time: float, stop_time: float | None = None) -> None:
        self._time = start_time
        self._call(
            "setupExperiment",
            self._fmu.fmi2SetupExperiment,
            self._comp,
            0,
            0.0,
            start_time,
            stop_time is not None,
            stop_time or 0.0,
        )

    def set_start(self, values: dict[str, Any]) -> None:
        """Set start values (parameters or inputs) by name, each with its FMI type.

        A switch (an Integer or Enumeration with named items, :func:`fmus.build.switch_items`) takes its item's
        name, as scenarios give it, or the integer itself.
        """
        for name, value in values.items():
            v = self.variables[name]
            vr = (self._fmi2.fmi2ValueReference * 1)(v.valueReference)
            if isinstance(value, str) and name in self.switches:
                try:
                    value = item_value(name, self.switches[name], value)
                except ValueError as exc:
                    raise SlaveError(self.name, self._time, f"setInteger({name}) not called: {exc}") from None
            if v.type == "Real":
                self._call(
                    f"setReal({name})",
                    self._fmu.fmi2SetReal,
                    self._comp,
                    vr,
                    1,
                    (self._fmi2.fmi2Real * 1)(float(value)),
                )
            elif v.type in ("Integer", "Enumeration"):
                self._call(
                    f"setInteger({name})",
                    self._fmu.fmi2SetInteger,
                    self._comp,
                    vr,
                    1,
                    (self._fmi2.fmi2Integer * 1)(int(value)),
                )
            elif v.type == "Boolean":
                self._call(
                    f"setBoolean({name})",
                    self._fmu.fmi2SetBoolean,
                    self._comp,
                    vr,
                    1,
                    (self._fmi2.fmi2Boolean * 1)(bool(value)),
                )
            elif v.type == "String":
                self._call(
                    f"setString({name})",
                    self._fmu.fmi2SetString,
                    self._comp,
                    vr,
                    1,
                    (self._fmi2.fmi2String * 1)(str(value).encode()),
                )
            else:
                raise TypeError(f"{self.name}.{name}: unsupported type {v.type}")

    def enter_initialization(self) -> None:
        self._call("enterInitializationMode", self._fmu.fmi2EnterInitializationMode, self._comp)

    def exit_initialization(self) -> None:
        self._call("exitInitializationMode", self._fmu.fmi2ExitInitializationMode, self._comp)
        # Our FMUs report invalid parameters by logging an error (never by raising into pythonfmu, see
        # fmus/common/slave.py): an FMU that logged an error during set-up has failed, whatever its status.
        if self.errors_logged:
            raise SlaveError(self.name, self._time, "initialization failed", self.messages[-3:])

    def _call(self, what: str, fn: Callable[..., int], *args: Any) -> None:
        try:
            status = fn(*args)
        except Exception as exc:  # fmpy raises on error statuses
            if getattr(exc, "status", None) == 4:
                _FATAL.setdefault(self._digest, f"{what} of component {self.name!r} at t = {self._time:.6g} s")
            raise SlaveError(self.name, self._time, f"{what} failed ({exc})", self.messages[-3:]) from None
        self._check(status, what)

    # -- hot loop -------------------------------------------------------------------------------------
    def real_buffer(self, names: list[str]) -> tuple[Any, Any]:
        """Preallocated (value references, values) ctypes arrays for :meth:`set_real` / :meth:`get_real`."""
        vrs = (self._fmi2.fmi2ValueReference * len(names))(*[self.vr(n) for n in names])
        return vrs, (self._fmi2.fmi2Real * len(names))()

    def set_real(self, vrs: Any, values: Any) -> None:
        status = self._f_set_real(self._c_comp, vrs, self._size(len(vrs)), values)
        if status > 1:
            self._check_values(status, "setReal", vrs)

    def get_real(self, vrs: Any, values: Any) -> Any:
        status = self._f_get_real(self._c_comp, vrs, self._size(len(vrs)), values)
        if status > 1:
            self._check_values(status, "getReal", vrs)
        return values

    def other_reader(self, names: list[str]) -> Callable[[np.ndarray], None]:
        """A function that reads the Integer, Enumeration and Boolean variables ``names`` into a float array.

        For recording: ``read(out)`` sets ``out[k]`` to the value of ``names[k]`` (an exact float for every
        32-bit integer; Booleans as 0.0 or 1.0). Each type gets its own preallocated buffer and one call.
        """
        fmi2 = self._fmi2
        calls = []
        for types, ctype, fn in (
            (("Integer", "Enumeration"), fmi2.fmi2Integer, "fmi2GetInteger"),
            (("Boolean",), fmi2.fmi2Boolean, "fmi2GetBoolean"),
        ):
            pos = [k for k, n in enumerate(names) if self.variables[n].type in types]
            if not pos:
                continue
            vrs = (fmi2.fmi2ValueReference * len(pos))(*[self.vr(names[k]) for k in pos])
            values = (ctype * len(pos))()
            f = getattr(self._fmu.dll, fn)
            f.argtypes = [
                fmi2.fmi2Component,
                ctypes.POINTER(fmi2.fmi2ValueReference),
                ctypes.c_size_t,
                ctypes.POINTER(ctype),
            ]
            f.restype = fmi2.fmi2Status
            calls.append(
                (
                    f,
                    vrs,
                    values,
                    np.frombuffer(values, dtype=np.int32),
                    np.array(pos, dtype=np.intp),
                    fn,
                    fn == "fmi2GetBoolean",
                )
            )
        unknown = [n for n in names if self.variables[n].type not in ("Integer", "Enumeration", "Boolean")]
        if unknown:
            raise TypeError(f"{self.name}: not an Integer or Boolean variable: {', '.join(unknown)}")

        def read(out: np.ndarray) -> None:
            for f, vrs, values, as_array, pos, fn, boolean in calls:
                status = f(self._comp, vrs, len(vrs), values)  # the instance may be made after this reader
                if status > 1:
                    self._check(status, fn[4:])
                out[pos] = as_array != 0 if boolean else as_array  # any non-zero fmi2Boolean is true

        return read

    def do_step(self, t: float, h: float) -> None:
        self._time = t
        status = self._f_do_step(self._c_comp, _double(t), _double(h), self._c_true)
        if status > 1:
            if status == 2 and self._error_time != t and self._terminated_itself():
                raise SlaveTerminated(self.name, self._last_successful_time(t, h), self.messages[-3:])
            self._check(status, f"doStep(t = {t:.6g} s, h = {h:.6g} s)")

    def _terminated_itself(self) -> bool:
        """After fmi2Discard from doStep: does the FMU say it ended the simulation (fmi2Terminated)?

        Asked only when the FMU logged no error during the step: pythonfmu (0.7.0) reports fmi2Terminated
        after every refused step, also after a failure, which it signals by an error message.
        """
        try:
            return self._fmu.getBooleanStatus(self._fmi2.fmi2Terminated)
        except Exception:  # noqa: BLE001 - fmpy raises for a non-OK status: an FMU that cannot tell has failed
            return False

    def _last_successful_time(self, t: float, h: float) -> float:
        """Where an FMU that ended the simulation in the step from ``t`` by ``h`` [s] got to
        (``fmi2GetRealStatus(fmi2LastSuccessfulTime)``); ``t`` if it cannot tell or names a time outside the step.

        A step may end the simulation inside it, at an event (the Reference FMUs' Stair ends at its t = 9 s
        event): its outputs are valid there, and the run's last row is recorded at that time.
        """
        try:
            t_last = float(self._fmu.getRealStatus(self._fmi2.fmi2LastSuccessfulTime))
        except Exception:  # noqa: BLE001 - fmpy raises for a non-OK status: the step's start, as before
            return t
        return t_last if t <= t_last <= t + h * (1 + 1e-9) else t

    def get_state(self) -> Any:
        """An FMU state snapshot (``fmi2GetFMUstate``); free it with :meth:`free_state`."""
        return self._fmu.getFMUstate()

    def set_state(self, state: Any) -> None:
        self._fmu.setFMUstate(state)

    def free_state(self, state: Any) -> None:
        self._fmu.freeFMUstate(state)

    def terminate(self) -> None:
        if self._instantiated:
            self._call("terminate", self._fmu.fmi2Terminate, self._comp)

    def free(self) -> None:
        """Free the instance and unload the library; safe to call twice. The extracted files stay until exit."""
        try:
            if self._instantiated:
                self._instantiated = False
                self._fmu.fmi2FreeInstance(self._comp)
        finally:
            if self._fmu is not None:
                fmu, self._fmu = self._fmu, None
                try:
                    fmu.freeLibrary()
                except Exception:  # noqa: BLE001 - already unloaded
                    pass


def item_value(variable: str, items: tuple[tuple[str, int], ...], name: str) -> int:
    """The integer of item ``name`` of switch ``variable`` with ``items`` ((name, value), ...).

    Raises
    ------
    ValueError
        ``"mode: expected one of PM, VMM, got 'X'"`` for a name that is no item.
    """
    for item, value in items:
        if item == name:
            return value
    raise ValueError(f"{variable}: expected one of {', '.join(i for i, _ in items)}, got {name!r}")


class ModelSlave(_StartUp):
    """A pure :class:`~fmus.common.component.Component` behind the same interface as :class:`FmuSlave`.

    Used for monolithic reference runs and for fake components in tests. A thin shell over
    :class:`fmus.common.adapter.ModelAdapter`, the same adapter our FMUs' wrapper delegates to: the value
    references (parameters, inputs, outputs), when the model is built, the output cache and the failures are
    the FMU's. A failure is reported to ``log`` as the FMU logs it (``<instance>: <message>``, status error)
    and raised as :class:`SlaveError` from the calls where the FMU returns an error status to the master
    (initialization, a step, restoring a state).
    """

    def __init__(self, model_cls: type, instance_name: str, log: LogSink | None = None) -> None:
        self.model_cls = model_cls
        self.name = instance_name
        self._sink = log
        self.messages: list[str] = []  # the failures reported, as the FMU logs them, newest last
        self._adapter = ModelAdapter(model_cls, self._on_failure)

    def _on_failure(self, message: str) -> None:
        text = f"{self.name}: {message}"
        self.messages.append(text)
        if self._sink is not None:
            self._sink(self.name, "error", text)

    def _raise(self, time: float, what: str, messages: bool = False) -> None:
        raise SlaveError(self.name, time, what, self.messages[-3:] if messages else None) from None

    @property
    def _time(self) -> float:
        return self._adapter.time

    def vr(self, name: str) -> int:
        return self._adapter.vr(name)

    def instantiate(self, logging_on: bool = True) -> None:
        pass

    def setup(self, start_time: float, stop_time: float | None = None) -> None:
        self._adapter.setup(start_time)

    def set_start(self, values: dict[str, Any]) -> None:
        for name, value in values.items():
            self._adapter.set_by_name(name, value)

    def enter_initialization(self) -> None:
        self._adapter.enter_initialization()

    def exit_initialization(self) -> None:
        try:
            self._adapter.exit_initialization()
        except ModelFailure as exc:
            self._raise(exc.time, "initialization failed", messages=True)
        if self._adapter.failed:  # a failure during set-up (a parameter, an output) fails it, as for the FMU
            self._raise(self._adapter.t0, "initialization failed", messages=True)

    def real_buffer(self, names: list[str]) -> tuple[tuple[int, ...], np.ndarray]:
        return tuple(self._adapter.vr(n) for n in names), np.zeros(len(names))

    def other_reader(self, names: list[str]) -> Callable[[np.ndarray], None]:
        raise TypeError(f"{self.name}: a pure model has Real variables only, not {', '.join(names)}")

    def set_real(self, vrs: Any, values: Any) -> None:
        self._adapter.set_real(vrs, values)

    def get_real(self, vrs: Any, values: Any) -> Any:
        values[: len(vrs)] = self._adapter.get_real(vrs)
        return values

    def do_step(self, t: float, h: float) -> None:
        try:
            self._adapter.do_step(t, h)
        except ModelFailure as exc:
            self._raise(exc.time, str(exc))

    def get_state(self) -> Any:
        return self._adapter.get_state()

    def set_state(self, state: Any) -> None:
        try:
            self._adapter.set_state(state)
        except ModelFailure as exc:
            self._raise(exc.time, str(exc))

    def free_state(self, state: Any) -> None:
        pass

    def terminate(self) -> None:
        pass

    def free(self) -> None:
        self._adapter.model = None
