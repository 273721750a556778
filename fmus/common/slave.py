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
import pickle
from pathlib import Path
from typing import Any, ClassVar

import pythonfmu
from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real
from pythonfmu.default_experiment import DefaultExperiment
from pythonfmu.enums import Fmi2Status

from .adapter import ModelAdapter, ModelFailure
from .component import Component, fmi_type


class ComponentSlave(Fmi2Slave):
    """FMI 2.0 co-simulation wrapper around a :class:`~fmus.common.component.Component`.

    Subclasses set ``model`` to the component class; nothing else is needed. Values, the model's life cycle
    and failures are :class:`~fmus.common.adapter.ModelAdapter`'s; this class registers the variables and
    turns a failure into a logged error and fmi2Discard.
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
        a = self._adapter = ModelAdapter(cls, self._log_failure, self._data_dir)
        # registered in the adapter's value-reference order: parameters, then inputs, then outputs
        for f in dataclasses.fields(cls.Parameters):
            if f.name in a.switches:
                # an FMI Integer valued by the items; the build lists them in the model description (fmus/build.py)
                kind, getter = pythonfmu.Integer, (lambda n=f.name: a.switch_value(n))
            else:
                kind, getter = getattr(pythonfmu, fmi_type(f.default)), (lambda n=f.name: a.params[n])
            self.register_variable(
                kind(
                    f.name,
                    causality=Fmi2Causality.parameter,
                    variability=Fmi2Variability.fixed,  # the model is built from them once
                    description=f.metadata["description"],
                    getter=getter,
                    setter=lambda v, n=f.name: a.set_parameter(n, v),
                )
            )
        for i, port in enumerate(cls.INPUTS):
            self.register_variable(
                Real(
                    port.name,
                    causality=Fmi2Causality.input,
                    description=port.description,
                    getter=lambda i=i: float(a.u[i]),
                    setter=lambda v, i=i: a.set_input(i, v),
                )
            )
        for i, port in enumerate(cls.OUTPUTS):
            self.register_variable(
                Real(
                    port.name,
                    causality=Fmi2Causality.output,
                    description=port.description,
                    getter=lambda i=i: a.outputs()[i],
                )
            )
        if [v.name for v in self.vars.values()] != a.names:  # one numbering: the adapter's
            raise RuntimeError(f"{cls.__name__}: the FMU's value references differ from the model adapter's")
        # pythonfmu's C side looks the methods up on the instance at every call: the adapter's own bound
        # methods there save a Python call per getReal/setReal (they never raise, see the adapter)
        self.get_real = a.get_real
        self.set_real = a.set_real

    def log(self, msg: str, status: Fmi2Status = Fmi2Status.ok, category: str | None = None, debug: Any = None) -> None:
        """Log through the host's callback; a ``%`` is doubled, since FMI 2.0 makes the message a printf format.

        pythonfmu hands the text over as the format string itself, and a host that formats it (fmpy's logger
        proxy does) would read a stray ``%s`` in a value or path as an argument that is not there.
        """
        super().log(msg.replace("%", "%%"), status, category)

    def _log_failure(self, message: str) -> None:
        self.log(f"{self.instance_name}: {message}", Fmi2Status.error)

    def _data_dir(self) -> Path | None:
        """This instance's copy of the model's data folder, for a model that reads data files; else None.

        The folder is found through the resource location the host passed to fmi2Instantiate, never through a
        module's ``__file__``: pythonfmu keeps the model's package imported from the first instance's
        extraction folder, which a host may have deleted by now. None at build time (no resources) and for a
        model without data.
        """
        cls = type(self).model
        if not self.resources or "data_dir" not in inspect.signature(cls).parameters:
            return None
        # the build stages the model's package under resources/ (fmus/build.py), e.g. robofish_controller/controller
        return Path(self.resources).joinpath(*cls.__module__.split(".")[:-1], "data")

    # -- Real values: the hot path of a master, without pythonfmu's per-variable lookups -------------------
    # (bound to the adapter's methods on the instance in __init__; these are the same, for the class's readers)
    def get_real(self, vrs: list[int]) -> list[float]:
        return self._adapter.get_real(vrs)

    def set_real(self, vrs: list[int], values: list[float]) -> None:
        self._adapter.set_real(vrs, values)

    # -- FMI calls ------------------------------------------------------------------------------------
    def setup_experiment(self, start_time: float, stop_time: float | None, tolerance: float | None) -> None:
        self._adapter.setup(start_time)

    def enter_initialization_mode(self) -> None:
        self._adapter.enter_initialization()

    def exit_initialization_mode(self) -> None:
        try:
            self._adapter.exit_initialization()
        except ModelFailure:
            return  # already logged; every step will be refused
        # which variant runs, once: a host that dropped a start value shows here what it runs instead
        self.log(f"{self.instance_name}: {self._adapter.configuration()}")

    def do_step(self, current_time: float, step_size: float) -> bool:
        try:
            self._adapter.do_step(current_time, step_size)
        except ModelFailure:
            return False  # logged with status error: fmi2Discard (never an exception into pythonfmu)
        return True

    # -- FMU state: the model's own memory (integrator, filters, delay lines) is part of it ------------
    def _get_fmu_state(self) -> dict[str, Any]:
        return self._adapter.get_state()

    def _set_fmu_state(self, state: dict[str, Any]) -> None:
        try:
            self._adapter.set_state(state)
        except ModelFailure:
            pass  # logged; the instance refuses to go on

    @staticmethod
    def _fmu_state_to_bytes(state: dict[str, Any]) -> bytes:
        return pickle.dumps(state, protocol=pickle.HIGHEST_PROTOCOL)

    @staticmethod
    def _fmu_state_from_bytes(state: bytes) -> dict[str, Any]:
        return pickle.loads(state)
