"""The FMI side of a component: one pythonfmu wrapper class shared by all three FMUs.

A component's ``fmu.py`` only names its model (``model = FishPlantModel``); this class registers the model's
parameters, inputs and outputs as FMI variables in one loop and moves values between them and the model.

Failure policy (see docs/fmi.md): no exception ever escapes into pythonfmu. It reports one as fatal, and after
that the host process can crash (a few failed steps in a row, or the next instantiation once the library was
unloaded). So every failure is logged with status error, naming the instance and the cause, and the instance
refuses to go on: invalid parameters are logged when the model is built (at the latest when initialization mode
is left), and so is setting a parameter after that (all are ``fixed``); outputs read then are NaN, and every
``do_step`` returns ``False`` (fmi2Discard).
"""

from __future__ import annotations

import dataclasses
import inspect
import math
import pickle
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import pythonfmu
from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real
from pythonfmu.default_experiment import DefaultExperiment
from pythonfmu.enums import Fmi2Status

from .component import Component, fmi_type


class ComponentSlave(Fmi2Slave):
    """FMI 2.0 co-simulation wrapper around a :class:`~fmus.common.component.Component`.

    Subclasses set ``model`` to the component class; nothing else is needed.
    """

    model: ClassVar[type[Component]]
    author = "robofish-cosim developers"
    license = "MIT"
    #: The modelDescription's DefaultExperiment, what an FMI tool runs when nothing else is given: the shipped
    #: scenarios' 30 s at the step that is within 1 % of the converged numbers in both flows (karman.json's;
    #: still water allows 5 ms, docs/master.md). [s]
    default_experiment: ClassVar[DefaultExperiment] = DefaultExperiment(start_time=0.0, stop_time=30.0, step_size=0.001)

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        cls = type(self).model
        doc = (cls.__doc__ or "").strip().split("\n\n")[0]
        self.description = " ".join(doc.split())
        self._param_values: dict[str, Any] = {}
        for f in dataclasses.fields(cls.Parameters):
            self._param_values[f.name] = f.default
            variable_class = getattr(pythonfmu, fmi_type(f.default))  # pythonfmu.Real, .Integer, ...
            self.register_variable(
                variable_class(
                    f.name,
                    causality=Fmi2Causality.parameter,
                    variability=Fmi2Variability.fixed,  # the model is built from them once
                    description=f.metadata["description"],
                    getter=lambda n=f.name: self._param_values[n],
                    setter=lambda v, n=f.name: self._set_parameter(n, v),
                )
            )
        self._u = cls.default_inputs()
        for i, port in enumerate(cls.INPUTS):
            self.register_variable(
                Real(
                    port.name,
                    causality=Fmi2Causality.input,
                    description=port.description,
                    getter=lambda i=i: float(self._u[i]),
                    setter=lambda v, i=i: self._set_input(i, v),
                )
            )
        for i, port in enumerate(cls.OUTPUTS):
            self.register_variable(
                Real(
                    port.name,
                    causality=Fmi2Causality.output,
                    description=port.description,
                    getter=lambda i=i: float(self._current_outputs()[i]),
                )
            )
        # value references in registration order: parameters, then inputs, then outputs
        self._vr_in = len(self._param_values)
        self._vr_out = self._vr_in + len(cls.INPUTS)
        self._vr_end = self._vr_out + len(cls.OUTPUTS)
        self._impl: Component | None = None  # built lazily: parameters may change until initialization ends
        self._y: np.ndarray | None = None
        self._t0 = 0.0
        self._failed = False

    # -- value transfer -------------------------------------------------------------------------------
    def _set_parameter(self, name: str, value: Any) -> None:
        if self._initialized:
            # every parameter is fixed: the model's derived constants were computed from the values in effect
            # when initialization ended, so a later change could not take effect
            self._fail(f"parameter {name} is fixed: it cannot change after initialization")
            return
        self._param_values[name] = value
        self._impl = None  # rebuilt with the new value when next needed
        self._y = None

    def _set_input(self, index: int, value: float) -> None:
        self._u[index] = value
        self._y = None  # outputs may feed through from inputs: recompute on the next get

    def log(self, msg: str, status: Fmi2Status = Fmi2Status.ok, category: str | None = None, debug: Any = None) -> None:
        """Log through the host's callback; a ``%`` is doubled, since FMI 2.0 makes the message a printf format.

        pythonfmu hands the text over as the format string itself, and a host that formats it (fmpy's logger
        proxy does) would read a stray ``%s`` in a value or path as an argument that is not there.
        """
        super().log(msg.replace("%", "%%"), status, category)

    def _fail(self, message: str) -> None:
        self._failed = True
        self.log(f"{self.instance_name}: {message}", Fmi2Status.error)

    def _ensure_model(self) -> Component | None:
        """The model built from the current parameters and initialized; None once this instance has failed."""
        if self._impl is None and not self._failed:
            try:
                params = type(self).model.Parameters(**self._param_values)
                impl = type(self).model(params, **self._data_dir_argument())
                impl.initialize(self._t0, self._u.copy())
            except Exception as exc:  # noqa: BLE001 - see the failure policy above
                self._fail(f"invalid parameters: {exc}")
                return None
            self._impl = impl
            self._initialized = False
        return self._impl

    def _current_outputs(self) -> np.ndarray:
        if self._failed:
            # a failed instance shows no stale values: a host that goes on after a failed step (ECOS ignores
            # fmi2Discard) records NaN from then on, not the last finite state
            return np.full(len(type(self).model.OUTPUTS), np.nan)
        if self._y is None:
            model = self._ensure_model()
            if model is None:
                return np.full(len(type(self).model.OUTPUTS), np.nan)
            try:
                self._y = model.outputs(self._u)
            except Exception as exc:  # noqa: BLE001 - see the failure policy above
                self._fail(f"outputs failed: {exc}")
                return np.full(len(type(self).model.OUTPUTS), np.nan)
        return self._y

    _initialized = False

    def _data_dir_argument(self) -> dict[str, Path]:
        """``{"data_dir": <this instance's copy of the model's data folder>}`` for a model that reads data files.

        The folder is found through the resource location the host passed to fmi2Instantiate, never through a
        module's ``__file__``: pythonfmu keeps the model's package imported from the first instance's
        extraction folder, which a host may have deleted by now. Empty at build time (no resources) and for a
        model without data.
        """
        cls = type(self).model
        if not self.resources or "data_dir" not in inspect.signature(cls).parameters:
            return {}
        # the build stages the model's package under resources/ (fmus/build.py), e.g. robofish_controller/controller
        return {"data_dir": Path(self.resources).joinpath(*cls.__module__.split(".")[:-1], "data")}

    # -- Real values: the hot path of a master, without pythonfmu's per-variable lookups -------------------
    def get_real(self, vrs: list[int]) -> list[float]:
        try:
            y = None
            values = []
            for vr in vrs:
                if vr >= self._vr_out and vr < self._vr_end:
                    if y is None:
                        y = self._current_outputs().tolist()
                    values.append(y[vr - self._vr_out])
                elif vr >= self._vr_in and vr < self._vr_out:
                    values.append(float(self._u[vr - self._vr_in]))
                else:
                    values.append(float(self.vars[vr].getter()))  # a Real parameter (raises for another type)
            return values
        except Exception as exc:  # noqa: BLE001 - see the failure policy above
            self._fail(f"getReal({list(vrs)}) failed: {exc!r}")
            return [math.nan] * len(vrs)

    def set_real(self, vrs: list[int], values: list[float]) -> None:
        try:
            for vr, value in zip(vrs, values, strict=False):
                if vr >= self._vr_in and vr < self._vr_out:
                    self._u[vr - self._vr_in] = value
                elif vr < self._vr_in and isinstance(self.vars[vr], Real):
                    self._set_parameter(self.vars[vr].name, value)
                else:
                    raise TypeError(f"value reference {vr} is not a Real parameter or input")
            self._y = None  # outputs may feed through from inputs: recompute on the next get
        except Exception as exc:  # noqa: BLE001 - see the failure policy above
            self._fail(f"setReal({list(vrs)}) failed: {exc!r}")

    # -- FMI calls ------------------------------------------------------------------------------------
    def setup_experiment(self, start_time: float, stop_time: float | None, tolerance: float | None) -> None:
        self._t0 = float(start_time)

    def enter_initialization_mode(self) -> None:
        self._impl = None

    def exit_initialization_mode(self) -> None:
        model = self._ensure_model()
        if model is None:
            return  # already logged; every step will be refused
        try:
            model.initialize(self._t0, self._u.copy())  # inputs are final only now
        except Exception as exc:  # noqa: BLE001 - see the failure policy above
            self._fail(f"initialization failed: {exc}")
            return
        self._initialized = True
        self._y = None

    def do_step(self, current_time: float, step_size: float) -> bool:
        if self._failed:
            self.log(
                f"{self.instance_name}: step from t = {current_time:.6g} s refused after an earlier failure",
                Fmi2Status.error,
            )
            return False
        try:
            model = self._impl
            if model is None or not self._initialized:
                raise RuntimeError("doStep called before initialization")
            bad = [p.name for p, v in zip(type(self).model.INPUTS, self._u, strict=False) if not math.isfinite(v)]
            if bad:
                raise ValueError(f"non-finite input {', '.join(bad)} at t = {current_time:.6g} s")
            model.step(current_time, step_size, self._u.copy())
            y = model.outputs(self._u)
            bad = [p.name for p, v in zip(type(self).model.OUTPUTS, y, strict=False) if not math.isfinite(v)]
            if bad:
                raise FloatingPointError(f"non-finite output {', '.join(bad)} at t = {current_time + step_size:.6g} s")
            self._y = y
            return True
        except Exception as exc:  # noqa: BLE001 - see the failure policy above
            self._fail(f"step from t = {current_time:.6g} s failed: {exc}")
            return False

    # -- FMU state: the model's own memory (integrator, filters, delay lines) is part of it ------------
    def _get_fmu_state(self) -> dict[str, Any]:
        return {
            "params": dict(self._param_values),
            "u": self._u.copy(),
            "model": None if self._impl is None else self._impl.get_state(),
            "initialized": self._initialized,
            "failed": self._failed,
        }

    def _set_fmu_state(self, state: dict[str, Any]) -> None:
        self._param_values = dict(state["params"])
        self._u = np.array(state["u"], dtype=float)
        self._impl = None
        self._failed = False
        if state["model"] is not None:
            model = self._ensure_model()
            if model is None:
                return
            try:
                model.set_state(state["model"])
            except Exception as exc:  # noqa: BLE001 - see the failure policy above
                self._fail(f"restoring the FMU state failed: {exc}")
                return
        self._initialized = state["initialized"]
        self._failed = state["failed"]
        self._y = None

    @staticmethod
    def _fmu_state_to_bytes(state: dict[str, Any]) -> bytes:
        return pickle.dumps(state, protocol=pickle.HIGHEST_PROTOCOL)

    @staticmethod
    def _fmu_state_from_bytes(state: bytes) -> dict[str, Any]:
        return pickle.loads(state)
