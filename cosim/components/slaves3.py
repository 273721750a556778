"""An FMI 3.0 co-simulation FMU behind :class:`cosim.components.slaves.FmuSlave`'s interface, and the choice between
them.

The master speaks FMI 2.0's names (``Real``, ``Integer``...) throughout; an FMI 3.0 FMU's scalar types map onto
them (:data:`FMI2_TYPE`: ``Float64`` is ``Real``, the integer types are ``Integer``), so a scenario naming an
FMI 3.0 ``.fmu`` runs through the same validation, algorithm and recorder. :func:`open_fmu` picks the class by
the ``fmiVersion`` of the model description.

FMI 3.0 has no ``setupExperiment``: the start and stop time given to :meth:`Fmu3Slave.setup` are passed to
``fmi3EnterInitializationMode``. A step is ``fmi3DoStep`` without event mode or early return; an FMU that asks
to end the simulation (``terminateSimulation``) ends the run at the step's start as an FMI 2.0 FMU's
``fmi2Terminated`` does (:class:`~cosim.components.slaves.SlaveTerminated`). Arrays, clocks and the other FMI 3.0
interfaces are not used.
"""

from __future__ import annotations

import ctypes
import zipfile
from pathlib import Path
from typing import Any, Callable
from xml.etree import ElementTree as ET

import numpy as np

from .slaves import (
    _FATAL,
    _STATUS,
    FmuSlave,
    LogSink,
    SlaveError,
    SlaveTerminated,
    _double,
    _StartUp,
    item_value,
    load_fmu,
)

#: The FMI 2.0 type name the master uses for each FMI 3.0 scalar type it can drive.
FMI2_TYPE = {
    "Float64": "Real",
    "Float32": "Real",
    "Int8": "Integer",
    "UInt8": "Integer",
    "Int16": "Integer",
    "UInt16": "Integer",
    "Int32": "Integer",
    "UInt32": "Integer",
    "Int64": "Integer",
    "UInt64": "Integer",
    "Boolean": "Boolean",
    "String": "String",
    "Enumeration": "Enumeration",
}


def fmi_version(path: str | Path) -> str:
    """The ``fmiVersion`` attribute of an FMU's model description (``"2.0"``, ``"3.0"``); ``""`` if unreadable."""
    try:
        with zipfile.ZipFile(path) as z, z.open("modelDescription.xml") as f:
            for _, el in ET.iterparse(f, events=("start",)):
                return el.get("fmiVersion", "")
    except (OSError, KeyError, zipfile.BadZipFile, ET.ParseError):
        return ""
    return ""


def open_fmu(path: str | Path, instance_name: str, log: LogSink | None = None) -> Any:
    """The slave for an FMU file: :class:`Fmu3Slave` for FMI 3.0, else :class:`~cosim.components.slaves.FmuSlave`."""
    if fmi_version(path).startswith("3."):
        return Fmu3Slave(path, instance_name, log=log)
    return FmuSlave(path, instance_name, log=log)


class Fmu3Slave(_StartUp):
    """An FMI 3.0 co-simulation FMU driven through fmpy's ``FMU3Slave`` (the same calls as ``FmuSlave``).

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
        from fmpy import fmi3, read_model_description

        self._fmi3 = fmi3
        self.path = Path(path)
        self.name = instance_name
        self.md = read_model_description(str(self.path), validate=False)
        if self.md.coSimulation is None:
            raise ValueError(f"{self.path}: not a co-simulation FMU")
        self.variables = {v.name: v for v in self.md.modelVariables}
        self.switches = {  # an Enumeration's items: a scenario names them, as for an FMI 2.0 switch
            v.name: tuple((item.name, int(item.value)) for item in v.declaredType.items)
            for v in self.md.modelVariables
            if v.type == "Enumeration" and v.declaredType is not None
        }
        self._float_names = {v.valueReference: v.name for v in self.md.modelVariables if v.type == "Float64"}
        self._sink = log
        self.messages: list[str] = []
        self.errors_logged = 0
        self._fmu = None
        self._instantiated = False
        self._time = 0.0
        self._stop: float | None = None
        self._digest, self._dir, self._fmu = load_fmu(fmi3.FMU3Slave, self.path, self.md, instance_name, "fmi3Fatal")

    def vr(self, name: str) -> int:
        """Value reference of variable ``name``."""
        return self.variables[name].valueReference

    # -- messages and statuses ------------------------------------------------------------------------
    def _on_log(self, env: Any, status: int, category: bytes, message: bytes) -> None:
        text = message.decode("utf-8", "replace") if message else ""
        if status >= 1:
            self.messages.append(text)
        if status >= 3:
            self.errors_logged += 1
        if self._sink is not None:
            self._sink(self.name, _STATUS.get(status, str(status)), text)

    def _check(self, status: int, what: str) -> None:
        if status > 1:
            if status == 4:
                _FATAL.setdefault(self._digest, f"{what} of component {self.name!r} at t = {self._time:.6g} s")
            what = f"{what} returned {_STATUS.get(status, status)}"
            raise SlaveError(self.name, self._time, what, self.messages[-3:])

    def _call(self, what: str, fn: Callable[..., Any], *args: Any) -> Any:
        try:
            return fn(*args)
        except Exception as exc:  # noqa: BLE001 - fmpy raises FMICallException on an error status
            status = getattr(exc, "status", None)
            if status == 4:
                _FATAL.setdefault(self._digest, f"{what} of component {self.name!r} at t = {self._time:.6g} s")
            raise SlaveError(self.name, self._time, f"{what} failed ({exc})", self.messages[-3:]) from None

    # -- life cycle -----------------------------------------------------------------------------------
    def instantiate(self, logging_on: bool = True) -> None:
        fmi3 = self._fmi3
        self._call(
            "instantiate",
            self._fmu.instantiate,
            False,
            logging_on,
            False,
            False,
            lambda env, status, category, message: self._on_log(env, status, category, message),
        )
        self._instantiated = True
        dll = self._fmu.dll
        if (self.md.generationTool or "").startswith("PythonFMU"):
            # its Python code runs under the GIL: keep it rather than release and take it back at every call
            dll = ctypes.PyDLL(dll._name, handle=dll._handle)
        self._f_set = dll["fmi3SetFloat64"]
        self._f_get = dll["fmi3GetFloat64"]
        self._f_step = dll["fmi3DoStep"]
        self._c_inst = ctypes.c_void_p(self._fmu.component)
        self._c_true = fmi3.fmi3Boolean(True)
        self._event, self._terminate, self._early, self._last = (
            fmi3.fmi3Boolean(),
            fmi3.fmi3Boolean(),
            fmi3.fmi3Boolean(),
            fmi3.fmi3Float64(),
        )
        self._refs = tuple(ctypes.byref(x) for x in (self._event, self._terminate, self._early, self._last))

    def setup(self, start_time: float, stop_time: float | None = None) -> None:
        self._time = start_time
        self._stop = stop_time

    def set_start(self, values: dict[str, Any]) -> None:
        """Set start values (parameters or inputs) by name, each with its FMI 3.0 type; an Enumeration takes its
        item's name, as scenarios give it, or the integer itself."""
        fmu = self._fmu
        for name, value in values.items():
            v = self.variables[name]
            kind = v.type
            if isinstance(value, str) and name in self.switches:
                try:
                    value = item_value(name, self.switches[name], value)
                except ValueError as exc:
                    raise SlaveError(self.name, self._time, f"setInt64({name}) not called: {exc}") from None
            if kind in ("Float64", "Float32"):
                self._call(f"set{kind}({name})", getattr(fmu, f"set{kind}"), [v.valueReference], [float(value)])
            elif kind == "Enumeration" or kind.startswith(("Int", "UInt")):
                setter = "setInt64" if kind == "Enumeration" else f"set{kind}"
                self._call(f"{setter}({name})", getattr(fmu, setter), [v.valueReference], [int(value)])
            elif kind == "Boolean":
                self._call(f"setBoolean({name})", fmu.setBoolean, [v.valueReference], [bool(value)])
            elif kind == "String":
                self._call(f"setString({name})", fmu.setString, [v.valueReference], [str(value)])
            else:
                raise TypeError(f"{self.name}.{name}: unsupported type {kind}")

    def enter_initialization(self) -> None:
        self._call("enterInitializationMode", self._fmu.enterInitializationMode, None, self._time, self._stop)

    def exit_initialization(self) -> None:
        self._call("exitInitializationMode", self._fmu.exitInitializationMode)
        if self.errors_logged:  # as for FMI 2.0: an FMU that logged an error during set-up has failed
            raise SlaveError(self.name, self._time, "initialization failed", self.messages[-3:])

    # -- hot loop -------------------------------------------------------------------------------------
    def real_buffer(self, names: list[str]) -> tuple[Any, Any]:
        """Preallocated (value references, values) ctypes arrays for :meth:`set_real` / :meth:`get_real`."""
        fmi3 = self._fmi3
        vrs = (fmi3.fmi3ValueReference * len(names))(*[self.vr(n) for n in names])
        return vrs, (fmi3.fmi3Float64 * len(names))()

    def set_real(self, vrs: Any, values: Any) -> None:
        n = len(vrs)
        status = self._f_set(self._c_inst, vrs, ctypes.c_size_t(n), values, ctypes.c_size_t(n))
        if status > 1:
            self._check(status, f"setFloat64({', '.join(self._float_names.get(vr, str(vr)) for vr in vrs)})")

    def get_real(self, vrs: Any, values: Any) -> Any:
        n = len(vrs)
        status = self._f_get(self._c_inst, vrs, ctypes.c_size_t(n), values, ctypes.c_size_t(n))
        if status > 1:
            self._check(status, f"getFloat64({', '.join(self._float_names.get(vr, str(vr)) for vr in vrs)})")
        return values

    def other_reader(self, names: list[str]) -> Callable[[np.ndarray], None]:
        """A function that reads the integer, Enumeration and Boolean variables ``names`` into a float array."""
        getters = []
        for k, n in enumerate(names):
            v = self.variables[n]
            if v.type == "Boolean":
                getters.append((k, "getBoolean", v.valueReference))
            elif v.type == "Enumeration" or v.type.startswith(("Int", "UInt")):
                getters.append((k, "getInt64" if v.type == "Enumeration" else f"get{v.type}", v.valueReference))
            else:
                raise TypeError(f"{self.name}: not an Integer or Boolean variable: {n}")

        def read(out: np.ndarray) -> None:
            for k, getter, vr in getters:
                out[k] = float(self._call(getter, getattr(self._fmu, getter), [vr])[0])

        return read

    def do_step(self, t: float, h: float) -> None:
        self._time = t
        status = self._f_step(self._c_inst, _double(t), _double(h), self._c_true, *self._refs)
        if self._terminate.value and status <= 2 and not self.errors_logged:
            raise SlaveTerminated(self.name, t, self.messages[-3:])
        if status > 1:
            self._check(status, f"doStep(t = {t:.6g} s, h = {h:.6g} s)")

    def get_state(self) -> Any:
        return self._call("getFMUState", self._fmu.getFMUState)

    def set_state(self, state: Any) -> None:
        self._call("setFMUState", self._fmu.setFMUState, state)

    def free_state(self, state: Any) -> None:
        self._call("freeFMUState", self._fmu.freeFMUState, state)

    def terminate(self) -> None:
        if self._instantiated:
            self._call("terminate", self._fmu.terminate)

    def free(self) -> None:
        """Free the instance and unload the library; safe to call twice."""
        try:
            if self._instantiated:
                self._instantiated = False
                self._fmu.freeInstance()
        finally:
            if self._fmu is not None:
                fmu, self._fmu = self._fmu, None
                try:
                    fmu.freeLibrary()
                except Exception:  # noqa: BLE001 - already unloaded
                    pass
