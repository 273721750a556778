"""The FMI 3.0 side of a component: one pythonfmu3 wrapper class shared by all three FMUs.

The FMI 3.0 twin of :mod:`fmus.common.slave`: the same :class:`~fmus.common.adapter.ModelAdapter` owns the
values, the model's life cycle and the failure semantics; this class registers the model's parameters,
inputs and outputs as FMI 3.0 scalar variables (value references as the adapter numbers them, then the
independent variable ``time``) and turns a failure into a logged error and the status ``fmi3Error``.

What it avoids in pythonfmu3 0.3.4 (docs/interop.md, tested in tests/interop/test_fmi3.py):

- no exception ever reaches pythonfmu3: it reports one as fatal, and a second fatal call in the same process
  crashed the host here; every failure is logged and returned as a status instead;
- no array variable: pythonfmu3's array setter calls ``numpy.reshape(..., newshape=...)``, which numpy 2.4 no
  longer accepts, so every variable is a scalar; and the integer, Boolean and String values go through this
  class's own scalar getters and setters (pythonfmu3's ``set_int64`` asks an Enumeration for an array size);
- its own FMU state (a dict of the registered variables' values, restored through those setters and
  serialized as JSON) is replaced by the adapter's state (the model's integrator and filter memory too),
  pickled.
"""

from __future__ import annotations

import dataclasses
import enum
import inspect
import pickle
from pathlib import Path
from typing import Any, ClassVar

import pythonfmu3
from pythonfmu3 import DefaultExperiment, Float64, Fmi3Causality, Fmi3Slave, Fmi3Status, Fmi3Variability
from pythonfmu3.fmi3slave import Fmi3StepResult
from pythonfmu3.unit import Unit
from pythonfmu3.variable_types import EnumerationType

from .adapter import ModelAdapter, ModelFailure
from .component import Component
from .units import base_exponents

#: pythonfmu3's variable class of each of our parameter types (fmus.common.component.FMI_TYPES)
_CLASSES = {"Real": "Float64", "Integer": "Int32", "Boolean": "Boolean", "String": "String"}


def enumeration_items(field: dataclasses.Field) -> list[tuple[str, int]] | None:
    """``(name, value)`` of each item of an enumeration parameter, or None for a parameter of another type.

    An enumeration is a field whose default is an :class:`enum.Enum` member, or whose metadata names its
    ``items`` (a mapping name -> value, or a sequence of names numbered from 1 as FMI's examples do).
    """
    if isinstance(field.default, enum.Enum):
        return [(item.name, int(item.value)) for item in type(field.default)]
    items = field.metadata.get("items")
    if items is None:
        return None
    if isinstance(items, dict):
        return [(str(k), int(v)) for k, v in items.items()]
    return [(str(name), k) for k, name in enumerate(items, start=1)]


def _fmi3_type(field: dataclasses.Field) -> str:
    if enumeration_items(field) is not None:
        return "Enumeration"
    from .component import fmi_type

    return fmi_type(field.default)


class ComponentSlave3(Fmi3Slave):
    """FMI 3.0 co-simulation wrapper around a :class:`~fmus.common.component.Component`.

    Subclasses set ``model`` to the component class; nothing else is needed.
    """

    model: ClassVar[type[Component]]
    author = "robofish-cosim developers"
    license = "MIT"

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        cls = type(self).model
        doc = (cls.__doc__ or "").strip().split("\n\n")[0]
        self.description = " ".join(doc.split())
        # the FMI 2.0 FMUs' DefaultExperiment (fmus/common/slave.py)
        self.default_experiment = DefaultExperiment(start_time=0.0, stop_time=30.0, step_size=0.001)
        a = self._adapter = ModelAdapter(cls, self._log_failure, self._data_dir)
        units: dict[str, Unit] = {}

        def unit_of(name: str | None) -> str | None:
            if name and name not in units:
                units[name] = Unit(name, **base_exponents(name))
            return name or None

        for f in dataclasses.fields(cls.Parameters):
            kind = _fmi3_type(f)
            common = dict(
                causality=Fmi3Causality.parameter,
                variability=Fmi3Variability.fixed,  # the model is built from them once
                description=f.metadata["description"],
                getter=lambda n=f.name: a.params[n],
                setter=lambda v, n=f.name: a.set_parameter(n, v),
            )
            if kind == "Enumeration":
                declared = EnumerationType(f"{cls.__name__}.{f.name}", values=())  # its default None fails
                for name, value in enumeration_items(f):
                    declared.add_value(name, value)
                var = pythonfmu3.Enumeration(f.name, **common)
                self.register_variable(var, var_type=declared)
                continue
            if kind == "Real":
                var = Float64(f.name, unit=unit_of(f.metadata.get("unit")), **common)
            else:
                var = getattr(pythonfmu3, _CLASSES[kind])(f.name, **common)
            self.register_variable(var)
        for i, port in enumerate(cls.INPUTS):
            self.register_variable(
                Float64(
                    port.name,
                    causality=Fmi3Causality.input,
                    variability=Fmi3Variability.continuous,
                    description=port.description,
                    unit=unit_of(port.unit),
                    getter=lambda i=i: float(a.u[i]),
                    setter=lambda v, i=i: a.set_input(i, v),
                )
            )
        for i, port in enumerate(cls.OUTPUTS):
            self.register_variable(
                Float64(
                    port.name,
                    causality=Fmi3Causality.output,
                    variability=Fmi3Variability.continuous,
                    description=port.description,
                    unit=unit_of(port.unit),
                    getter=lambda i=i: a.outputs()[i],
                )
            )
        if [v.name for v in self.vars.values()] != a.names:  # one numbering: the adapter's
            raise RuntimeError(f"{cls.__name__}: the FMU's value references differ from the model adapter's")
        self._time = 0.0
        #: FMI 3.0 requires one independent variable; it comes after the adapter's numbering
        self.time_vr = len(a.names)
        self.register_variable(
            Float64(
                "time",
                causality=Fmi3Causality.independent,
                variability=Fmi3Variability.continuous,
                description="Simulation time",
                unit=unit_of("s"),
                getter=lambda: self._time,
            )
        )
        self.register_units(list(units.values()))

    def _log_failure(self, message: str) -> None:
        # FMI 3.0's logMessage takes the text as it is (no printf format, unlike FMI 2.0's logger)
        self.log(f"{self.instance_name}: {message}", Fmi3Status.error)

    def _data_dir(self) -> Path | None:
        """This instance's copy of the model's data folder, found as the FMI 2.0 wrapper finds it."""
        cls = type(self).model
        if not self.resources or "data_dir" not in inspect.signature(cls).parameters:
            return None
        return Path(self.resources).joinpath(*cls.__module__.split(".")[:-1], "data")

    # -- Float64 values: the adapter's, and the time -----------------------------------------------------
    def get_float64(self, vrs: list[int]) -> list[float]:
        if self.time_vr in vrs:
            return [self._time if vr == self.time_vr else self._adapter.get_real([vr])[0] for vr in vrs]
        return self._adapter.get_real(vrs)

    def set_float64(self, vrs: list[int], values: list[float]) -> None:
        if self.time_vr in vrs:  # FMI 3.0: the independent variable cannot be set
            self._adapter.fail("time is the independent variable: it cannot be set")
            return
        self._adapter.set_real(vrs, values)

    # -- the other types: scalars by value reference, never raising ------------------------------------
    # (not pythonfmu3's get_/set_ methods: its set_int64 asks an Enumeration for an array size it has not)
    def _get(self, what: str, vrs: list[int], kinds: tuple[str, ...], convert: Any, default: Any) -> list[Any]:
        try:
            out = []
            for vr in vrs:
                var = self.vars[vr]
                if type(var).__name__ not in kinds:
                    raise TypeError(f"value reference {vr} ({var.name}) is not {' or '.join(kinds)}")
                out.append(convert(var.getter()))
            return out
        except Exception as exc:  # noqa: BLE001 - an exception into pythonfmu3 is fatal (see the module doc)
            self._adapter.fail(f"{what}({list(vrs)}) failed: {exc}")
            return [default] * len(vrs)

    def _set(self, what: str, vrs: list[int], values: list[Any], kinds: tuple[str, ...], convert: Any) -> None:
        try:
            for vr, value in zip(vrs, values, strict=True):
                var = self.vars[vr]
                if type(var).__name__ not in kinds or var.setter is None:
                    raise TypeError(f"value reference {vr} ({var.name}) is not a settable {' or '.join(kinds)}")
                var.setter(convert(value))
        except Exception as exc:  # noqa: BLE001 - an exception into pythonfmu3 is fatal (see the module doc)
            self._adapter.fail(f"{what}({list(vrs)}) failed: {exc}")

    def get_int32(self, vrs: list[int]) -> list[int]:
        return self._get("getInt32", vrs, ("Int32",), int, 0)

    def get_int64(self, vrs: list[int]) -> list[int]:
        return self._get("getInt64", vrs, ("Int64", "Enumeration"), int, 0)

    def get_boolean(self, vrs: list[int]) -> list[bool]:
        return self._get("getBoolean", vrs, ("Boolean",), bool, False)

    def get_string(self, vrs: list[int]) -> list[str]:
        return self._get("getString", vrs, ("String",), str, "")

    def set_int32(self, vrs: list[int], values: list[int]) -> None:
        self._set("setInt32", vrs, values, ("Int32",), int)

    def set_int64(self, vrs: list[int], values: list[int]) -> None:
        self._set("setInt64", vrs, values, ("Int64", "Enumeration"), int)

    def set_boolean(self, vrs: list[int], values: list[bool]) -> None:
        self._set("setBoolean", vrs, values, ("Boolean",), bool)

    def set_string(self, vrs: list[int], values: list[str]) -> None:
        self._set("setString", vrs, values, ("String",), str)

    # -- FMI calls ------------------------------------------------------------------------------------
    def setup_experiment(self, start_time: float) -> None:
        self._time = float(start_time)
        self._adapter.setup(start_time)

    def enter_initialization_mode(self) -> None:
        self._adapter.enter_initialization()

    def exit_initialization_mode(self) -> None:
        try:
            self._adapter.exit_initialization()
        except ModelFailure:
            pass  # already logged; every step will be refused

    def do_step(self, current_time: float, step_size: float) -> Fmi3StepResult:
        try:
            self._adapter.do_step(current_time, step_size)
        except ModelFailure:
            return Fmi3StepResult(status=Fmi3Status.error)  # logged; a real error status (never an exception)
        self._time = current_time + step_size
        return Fmi3StepResult()

    def terminate(self) -> None:
        pass

    # -- FMU state: the adapter's (model memory included), pickled --------------------------------------
    def _get_fmu_state(self) -> dict[str, Any]:
        return {"adapter": self._adapter.get_state(), "time": self._time}

    def _set_fmu_state(self, state: dict[str, Any]) -> None:
        try:
            self._adapter.set_state(state["adapter"])
            self._time = state["time"]
        except ModelFailure:
            pass  # logged; the instance refuses to go on

    @staticmethod
    def _fmu_state_to_bytes(state: dict[str, Any]) -> bytes:
        return pickle.dumps(state, protocol=pickle.HIGHEST_PROTOCOL)

    @staticmethod
    def _fmu_state_from_bytes(state: bytes) -> dict[str, Any]:
        return pickle.loads(state)
