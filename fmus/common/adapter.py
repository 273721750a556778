"""One adapter between value references and a pure model, for the FMU wrapper and for the in-process slave.

:class:`ModelAdapter` owns what both sides must agree on: the value-reference numbering (parameters in their
dataclass's order, then ``INPUTS``, then ``OUTPUTS``), when the model is built from the parameters, the cache
of its outputs, and what a failure does. ``fmus.common.slave.ComponentSlave`` (inside the FMU, pythonfmu)
delegates every value and every FMI call to it, and so does ``cosim.components.slaves.ModelSlave`` (in-process); they
differ only in how a failure reaches the host: the FMU logs it with status error and returns fmi2Discard, the
in-process slave raises ``cosim.components.slaves.SlaveError``.

Failure semantics: a failure (invalid parameters, a parameter set after initialization, a model call that
raises, a non-finite input or output of a step, a value reference of the wrong kind) is reported once through
``on_failure(message)`` and marks the adapter failed. A failed adapter shows NaN for every output (a host that
goes on after a failed step records NaN from then on, not the last finite state) and refuses every further
step. Calls that have a result to return (:meth:`get_real`, :meth:`set_real`, the setters) report and return;
calls that a host must see fail (:meth:`exit_initialization`, :meth:`do_step`, :meth:`set_state`) also raise
:class:`ModelFailure`.
"""

from __future__ import annotations

import dataclasses
import math
from operator import itemgetter
from pathlib import Path
from typing import Any, Callable

import numpy as np

from .component import Component, choice_name, choice_value, choices_of


class ModelFailure(Exception):
    """A model could not do what was asked; ``str()`` is the message (without the instance name).

    Attributes
    ----------
    time : float
        Model time of the failing call [s] (the step's start for a step).
    """

    def __init__(self, message: str, time: float):
        super().__init__(message)
        self.time = time


def _names(values: Any) -> str:
    return ", ".join(values)


class ModelAdapter:
    """Value references, lazy building, output caching and failure semantics of one pure model instance.

    Parameters
    ----------
    model_cls : type
        A :class:`~fmus.common.component.Component` subclass.
    on_failure : callable, optional
        ``on_failure(message)``, called once per failure (see the module docstring).
    data_dir : callable, optional
        ``data_dir() -> Path or None``: the folder to build a model that reads data files with (asked when
        the model is built; ``None`` or no callable: the model's own default).
    """

    def __init__(
        self,
        model_cls: type[Component],
        on_failure: Callable[[str], None] | None = None,
        data_dir: Callable[[], Path | None] | None = None,
    ) -> None:
        self.model_cls = model_cls
        self._on_failure = on_failure
        self._data_dir = data_dir
        fields = dataclasses.fields(model_cls.Parameters)
        #: parameter name -> value in effect (the model is built from these)
        self.params: dict[str, Any] = {f.name: f.default for f in fields}
        self._real_params = {i for i, f in enumerate(fields) if isinstance(f.default, float)}
        #: the switches (parameters declared with choices) by name: FMI sets them by their items' integers
        self.switches = {f.name: f for f in fields if choices_of(f)}
        self._configuration = [f.name for f in fields if f.name in self.switches or isinstance(f.default, bool)]
        #: every variable's name, indexed by value reference: parameters, then inputs, then outputs
        self.names: list[str] = (
            [f.name for f in fields] + [p.name for p in model_cls.INPUTS] + [p.name for p in model_cls.OUTPUTS]
        )
        self._vr = {n: i for i, n in enumerate(self.names)}
        self.vr_in = len(fields)  # first input
        self.vr_out = self.vr_in + len(model_cls.INPUTS)  # first output
        self.vr_end = self.vr_out + len(model_cls.OUTPUTS)
        self._n_out = len(model_cls.OUTPUTS)
        #: the inputs (ordered as ``INPUTS``)
        self.u = model_cls.default_inputs()
        self.model: Component | None = None  # built lazily: parameters may change until initialization ends
        self._y: list[float] | None = None  # the outputs for the current state and inputs, once computed
        self._init_u = self.u.copy()
        self.t0 = 0.0
        self.time = 0.0  # [s] the model time (for messages)
        self.initialized = False
        self.failed = False
        self._readers: dict[tuple[int, ...], Callable[[], list[float]]] = {}
        self._writers: dict[tuple[int, ...], Any] = {}

    # -- names ----------------------------------------------------------------------------------------
    def vr(self, name: str) -> int:
        """Value reference of variable ``name``."""
        return self._vr[name]

    def kind(self, vr: int) -> str:
        """``"parameter"``, ``"input"`` or ``"output"``; ``ValueError`` for an unknown value reference."""
        if 0 <= vr < self.vr_in:
            return "parameter"
        if self.vr_in <= vr < self.vr_out:
            return "input"
        if self.vr_out <= vr < self.vr_end:
            return "output"
        raise ValueError(f"unknown value reference {vr}")

    # -- failures -------------------------------------------------------------------------------------
    def fail(self, message: str, time: float | None = None) -> ModelFailure:
        """Mark the adapter failed, report ``message`` and return the exception to raise (if the call raises)."""
        self.failed = True
        self._y = None
        if self._on_failure is not None:
            self._on_failure(message)
        return ModelFailure(message, self.time if time is None else time)

    # -- values ---------------------------------------------------------------------------------------
    def set_parameter(self, name: str, value: Any) -> None:
        """Set parameter ``name``; after initialization it is a failure (every parameter is fixed).

        A switch takes its item's name or its FMI Integer value (1, 2, ...); the model sees the name.
        """
        if self.initialized:
            # the model's derived constants were computed from the values in effect when initialization
            # ended, so a later change could not take effect
            self.fail(f"parameter {name} is fixed: it cannot change after initialization")
            return
        if name in self.switches:
            value = choice_name(self.switches[name], value)
        self.params[name] = value
        self.model = None  # rebuilt with the new value when next needed
        self._y = None

    def switch_value(self, name: str) -> int:
        """The FMI Integer value of switch ``name`` in effect (0 for a value that is no item)."""
        try:
            return choice_value(self.switches[name], self.params[name])
        except ValueError:
            return 0  # reported when the model is built from it

    def configuration(self) -> str:
        """The switches (those with choices, and the Booleans) in effect, for the log line at initialization:
        ``configuration: mode = PM, table = robot, ...``."""
        return "configuration: " + (", ".join(f"{n} = {self.params[n]}" for n in self._configuration) or "no switches")

    def set_input(self, index: int, value: float) -> None:
        """Set input number ``index`` (ordered as ``INPUTS``)."""
        self.u[index] = value
        self._y = None  # outputs may feed through from inputs: recomputed on the next read

    def set_by_name(self, name: str, value: Any) -> None:
        """Set a parameter or an input by name."""
        vr = self._vr[name]
        if vr < self.vr_in:
            self.set_parameter(name, value)
        elif vr < self.vr_out:
            self.set_input(vr - self.vr_in, value)
        else:
            self.fail(f"{name} is an output: it cannot be set")

    def outputs(self) -> list[float]:
        """The outputs (ordered as ``OUTPUTS``) for the current state and inputs; NaN once failed."""
        y = self._y
        if y is not None:
            return y
        if not self.failed:
            model = self.ensure_model()
            if model is not None:
                try:
                    if not self.initialized and not np.array_equal(self._init_u, self.u):
                        # initialization mode: the state at t0 follows the inputs set so far, as it will when
                        # initialization ends (what the model description's InitialUnknowns declare)
                        model.initialize(self.t0, self.u.copy())
                        self._init_u = self.u.copy()
                    y = self._y = np.asarray(model.outputs(self.u), dtype=float).tolist()
                    return y
                except Exception as exc:  # noqa: BLE001 - see the failure semantics above
                    self.fail(f"outputs failed: {exc}")
        return [math.nan] * self._n_out

    def get_real(self, vrs: Any) -> list[float]:
        """The Real values of value references ``vrs``: outputs, inputs or Real parameters.

        An unknown value reference, or a parameter that is not a number, is a failure (NaN for all of ``vrs``).
        """
        key = tuple(vrs)
        read = self._readers.get(key)
        if read is None:
            read = self._readers[key] = self._reader(key)
        try:
            return read()
        except Exception as exc:  # noqa: BLE001 - see the failure semantics above
            self.fail(f"getReal({list(key)}) failed: {exc!r}")
            return [math.nan] * len(key)

    def _reader(self, vrs: tuple[int, ...]) -> Callable[[], list[float]]:
        # the usual request, outputs only, is one C-level item selection from the cached list
        if vrs and all(self.vr_out <= vr < self.vr_end for vr in vrs):
            pos = [vr - self.vr_out for vr in vrs]
            if pos == list(range(self._n_out)):  # every output in order (our master asks so): the cached list
                return self.outputs
            if len(pos) == 1:
                (p,) = pos
                return lambda: [self.outputs()[p]]
            pick = itemgetter(*pos)
            return lambda: list(pick(self.outputs()))
        if vrs and all(self.vr_in <= vr < self.vr_end for vr in vrs):
            # outputs and inputs (a master recording an input): one selection from the outputs then the inputs
            pick = itemgetter(*[vr - self.vr_out if vr >= self.vr_out else self._n_out + vr - self.vr_in for vr in vrs])
            if len(vrs) == 1:
                return lambda: [pick(self.outputs() + self.u.tolist())]
            return lambda: list(pick(self.outputs() + self.u.tolist()))
        getters = []
        for vr in vrs:
            if self.vr_out <= vr < self.vr_end:
                getters.append(lambda i=vr - self.vr_out: self.outputs()[i])
            elif self.vr_in <= vr < self.vr_out:
                getters.append(lambda i=vr - self.vr_in: float(self.u[i]))
            elif 0 <= vr < self.vr_in:  # a parameter (one that is not a number raises)
                getters.append(lambda n=self.names[vr]: float(self.params[n]))
            else:
                getters.append(lambda vr=vr: _unknown(vr))
        return lambda: [g() for g in getters]

    def set_real(self, vrs: Any, values: Any) -> None:
        """Set inputs or Real parameters; another kind of value reference is a failure (nothing set after it)."""
        key = tuple(vrs)
        plan = self._writers.get(key)
        if plan is None:
            plan = self._writers[key] = self._writer(key)
        try:
            if plan is not None:
                self.u[plan] = values
            else:
                for vr, value in zip(key, values, strict=False):
                    if self.vr_in <= vr < self.vr_out:
                        self.u[vr - self.vr_in] = value
                    elif vr in self._real_params:
                        self.set_parameter(self.names[vr], value)
                    elif not 0 <= vr < self.vr_end:
                        raise KeyError(vr)
                    else:
                        raise TypeError(f"value reference {vr} is not a Real parameter or input")
            self._y = None  # outputs may feed through from inputs: recomputed on the next read
        except Exception as exc:  # noqa: BLE001 - see the failure semantics above
            self.fail(f"setReal({list(key)}) failed: {exc!r}")

    def _writer(self, vrs: tuple[int, ...]) -> np.ndarray | None:
        """Input positions for a request of inputs only (one numpy assignment), else None."""
        if vrs and all(self.vr_in <= vr < self.vr_out for vr in vrs):
            return np.array([vr - self.vr_in for vr in vrs], dtype=np.intp)
        return None

    # -- life cycle -----------------------------------------------------------------------------------
    def ensure_model(self) -> Component | None:
        """The model built from the current parameters and initialized; None once failed."""
        if self.model is None and not self.failed:
            try:
                params = self.model_cls.Parameters(**self.params)
                folder = self._data_dir() if self._data_dir is not None else None
                model = self.model_cls(params, **({"data_dir": folder} if folder is not None else {}))
                model.initialize(self.t0, self.u.copy())
            except Exception as exc:  # noqa: BLE001 - see the failure semantics above
                self.fail(f"invalid parameters: {exc}")
                return None
            self.model = model
            self._init_u = self.u.copy()  # the inputs the state at t0 was made from
            self.initialized = False
        return self.model

    def setup(self, start_time: float) -> None:
        self.t0 = self.time = float(start_time)

    def enter_initialization(self) -> None:
        self.model = None  # built again from the parameters as they are when first needed
        self._y = None

    def exit_initialization(self) -> None:
        """Build the model if needed and initialize it with the final inputs; raises :class:`ModelFailure`."""
        model = self.ensure_model()
        if model is None:
            raise ModelFailure("initialization failed", self.t0)  # the cause was reported when it happened
        try:
            model.initialize(self.t0, self.u.copy())  # inputs are final only now
        except Exception as exc:  # noqa: BLE001 - see the failure semantics above
            raise self.fail(f"initialization failed: {exc}") from None
        self.initialized = True
        self._y = None

    def do_step(self, t: float, h: float) -> None:
        """Advance the model from ``t`` by ``h`` [s] with the inputs held; raises :class:`ModelFailure`.

        A non-finite input or output, or a model that raises, fails the step (and the adapter).
        """
        self.time = t
        if self.failed:
            raise self.fail(f"step from t = {t:.6g} s refused after an earlier failure")
        try:
            model = self.model
            if model is None or not self.initialized:
                raise RuntimeError("doStep called before initialization")
            u = self.u
            if not math.isfinite(u.dot(u)):  # NaN or inf anywhere (a huge finite value only costs the check)
                bad = [p.name for p, v in zip(self.model_cls.INPUTS, u.tolist(), strict=False) if not math.isfinite(v)]
                if bad:
                    raise ValueError(f"non-finite input {_names(bad)} at t = {t:.6g} s")
            model.step(t, h, u.copy())
            y = np.asarray(model.outputs(u), dtype=float)
            if not math.isfinite(y.dot(y)):
                bad = [p.name for p, v in zip(self.model_cls.OUTPUTS, y.tolist(), strict=False) if not math.isfinite(v)]
                if bad:
                    raise FloatingPointError(f"non-finite output {_names(bad)} at t = {t + h:.6g} s")
            self._y = y.tolist()
            self.time = t + h
        except Exception as exc:  # noqa: BLE001 - see the failure semantics above
            raise self.fail(f"step from t = {t:.6g} s failed: {exc}") from None

    # -- state ----------------------------------------------------------------------------------------
    def get_state(self) -> dict[str, Any]:
        """Everything needed to continue from here: parameters, inputs, the model's own memory, flags."""
        return {
            "params": dict(self.params),
            "u": self.u.copy(),
            "model": None if self.model is None else self.model.get_state(),
            "initialized": self.initialized,
            "failed": self.failed,
            "time": self.time,
        }

    def set_state(self, state: dict[str, Any]) -> None:
        """Restore a state taken with :meth:`get_state`; raises :class:`ModelFailure`."""
        self.params = dict(state["params"])
        self.u = np.array(state["u"], dtype=float)
        self.model = None
        self.failed = False
        self._y = None
        self.time = state.get("time", self.time)
        if state["model"] is not None:
            model = self.ensure_model()
            if model is None:
                raise ModelFailure("restoring the state failed", self.time)
            try:
                model.set_state(state["model"])
            except Exception as exc:  # noqa: BLE001 - see the failure semantics above
                raise self.fail(f"restoring the FMU state failed: {exc}") from None
        self.initialized = state["initialized"]
        self.failed = state["failed"]


def _unknown(vr: int) -> float:
    raise KeyError(vr)
