"""The pure-model side of a component: parameter tables, ports and the stepping contract.

Nothing here imports pythonfmu or fmpy: a model is plain Python and numpy, testable on its own and
importable by the master for a monolithic reference run.

Lifecycle, the same for every component (plant, controller, flow field)::

    params = Model.Parameters(**values)   # 1. checks the values alone
    model = Model(params[, data_dir])      # 2. _setup(): derived constants, tables, data files
    model.initialize(t0, u0)               # 3. the state at t0
    y = model.outputs(u); model.step(t, h, u); ...

1. The parameter dataclass's ``__post_init__`` first calls :func:`check_declared_ranges` (every float finite,
   every value inside the interval declared with :func:`parameter`'s ``min`` / ``max``), then checks what is
   no plain interval (a choice among names, a bound set by another parameter, a rule of one kind). Nothing
   here reads a file.
2. :class:`Component`'s constructor stores the parameters and calls the model's ``_setup()`` once: it computes
   the constants derived from the parameters and reads the data files; a problem found only then (a missing
   file, a period shorter than its recording) is a ``ValueError`` naming the parameter, as in step 1.
3. :meth:`Component.initialize` sets the state only; it may be called again to restart from new inputs.

Every check raises ``ValueError("<parameter>: expected ..., got ...")``; the FMU wrapper and the master's
scenario check report that one line.
"""

from __future__ import annotations

import abc
import copy
import dataclasses
import math
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from .units import base_exponents

#: The FMI 2.0 type of a parameter, by the exact Python type of its default (a ``bool`` is no Integer).
FMI_TYPES: dict[type, str] = {float: "Real", int: "Integer", bool: "Boolean", str: "String"}


def fmi_type(value: Any) -> str:
    """The FMI type name (Real, Integer, Boolean, String) of a parameter value or default.

    A switch among names (:func:`parameter`'s ``choices``) is a String here; :func:`field_fmi_type` gives its
    FMI type, Integer.

    Raises
    ------
    TypeError
        For a value of another Python type.
    """
    try:
        return FMI_TYPES[type(value)]
    except KeyError:
        raise TypeError(f"no FMI type for a {type(value).__name__} value {value!r}") from None


def field_fmi_type(field: dataclasses.Field) -> str:
    """The FMI type of a parameter field: ``"Integer"`` for a switch (``choices``, see :func:`choices_of`), else
    by its default."""
    return "Integer" if choices_of(field) else fmi_type(field.default)


def choices_of(field: dataclasses.Field) -> tuple[str, ...]:
    """The names a switch declared with :func:`parameter`'s ``choices`` may take (empty for any other field).

    In an FMU the switch is an FMI Integer: ``choices[k]`` is the item of value ``k + 1``, in the order
    declared (the build lists the items in the model description, ``fmus.build._write_switches``).
    """
    return field.metadata.get("choices", ())


def choice_value(field: dataclasses.Field, name: str) -> int:
    """The FMI value (1, 2, ...) of switch ``field``'s item ``name``; ValueError for another name."""
    choices = choices_of(field)
    if name not in choices:
        raise ValueError(f"{field.name}: expected one of {', '.join(choices)}, got {name!r}")
    return choices.index(name) + 1


def choice_name(field: dataclasses.Field, value: Any) -> Any:
    """The item name of switch ``field`` for its FMI value ``value`` (an int); any other value unchanged.

    A value that is no item stays as it is, for the parameter check to report in one place.
    """
    choices = choices_of(field)
    if choices and isinstance(value, int) and not isinstance(value, bool) and 1 <= value <= len(choices):
        return choices[value - 1]
    return value


def _number(x: float) -> str:
    """A bound as written in messages and docs: short where that is exact (``0``, ``1``, ``0.5``)."""
    short = f"{x:g}"
    return short if float(short) == x else repr(x)


@dataclass(frozen=True)
class Bounds:
    """The interval a parameter's value must lie in, declared with :func:`parameter`.

    FMI 2.0's ``min`` and ``max`` are inclusive; an exclusive bound (``> 0``) is written to the model
    description as the bound itself, the closure of the interval, and the exclusivity is enforced by
    :meth:`problem` (the nearest double inside, e.g. 5e-324 above 0, is subnormal: C's ``strtod`` reports a
    range error for it, so a tool's parser may reject it).
    """

    min: float | None = None
    max: float | None = None
    min_exclusive: bool = False
    max_exclusive: bool = False

    def problem(self, value: float) -> str | None:
        """``"expected > 0"`` for a value outside, or None (NaN is outside every declared bound)."""
        if self.min is not None and not (value > self.min if self.min_exclusive else value >= self.min):
            return f"expected {'>' if self.min_exclusive else '>='} {_number(self.min)}"
        if self.max is not None and not (value < self.max if self.max_exclusive else value <= self.max):
            return f"expected {'<' if self.max_exclusive else '<='} {_number(self.max)}"
        return None

    def text(self) -> str:
        """The interval for the docs: ``> 0``, ``>= 0``, ``(0, 1)``; ``-`` for none."""
        lo, hi = self.min, self.max
        if lo is None and hi is None:
            return "-"
        if hi is None:
            return f"{'>' if self.min_exclusive else '>='} {_number(lo)}"
        if lo is None:
            return f"{'<' if self.max_exclusive else '<='} {_number(hi)}"
        return f"{'(' if self.min_exclusive else '['}{_number(lo)}, {_number(hi)}{')' if self.max_exclusive else ']'}"


def parameter(
    default: Any,
    unit: str,
    description: str,
    min: float | None = None,  # named as the FMI attributes (the builtins are not needed here)
    max: float | None = None,
    *,
    min_exclusive: bool = False,
    max_exclusive: bool = False,
    choices: tuple[str, ...] = (),
) -> Any:
    """A field of a frozen parameter dataclass, with the metadata the FMU, the checks and the docs are made from.

    Every parameter is FMI ``fixed``: it may be set after instantiation and during initialization mode, and
    the model is built from the values in effect when initialization mode is left. (A ``tunable`` parameter
    would need the model to rebuild its derived constants in the middle of a run; none is offered.)

    Parameters
    ----------
    default : float, int, bool or str
        Default value (SI units); its type sets the FMI type (:data:`FMI_TYPES`).
    unit : str
        SI unit (see :mod:`fmus.common.units`); ``"1"`` for dimensionless, ``""`` for non-Real.
    description : str
        One line, shown in the model description and in the docs' parameter table.
    min, max : float, optional
        Bounds of the value (Real or Integer parameters), in the parameter's unit: checked by
        :func:`check_declared_ranges`, written as the FMI ``min`` / ``max`` attributes and shown in the docs.
    min_exclusive, max_exclusive : bool
        The bound itself is outside (``> min`` rather than ``>= min``); see :class:`Bounds`.
    choices : tuple of str, optional
        A switch: the names the value may take (``default`` among them), checked by
        :func:`check_declared_ranges`. The model works with the names; in its FMU the switch is an FMI Integer
        valued 1, 2, ... in this order (:func:`choice_value`), so that a tool that sets only numeric start
        values still selects the variant.
    """
    kind = fmi_type(default)  # fail at import for a type FMI has not
    if kind == "Real" and unit:
        base_exponents(unit)  # fail at import for a unit typo
    bounds = Bounds(min, max, min_exclusive, max_exclusive)
    if (min is not None or max is not None) and kind not in ("Real", "Integer"):
        raise TypeError(f"bounds on a {kind} parameter (default {default!r}); only Real and Integer have them")
    if (min_exclusive and min is None) or (max_exclusive and max is None):
        raise TypeError("an exclusive bound needs its value (min_exclusive with min, max_exclusive with max)")
    if choices:
        if kind != "String" or isinstance(choices, str) or not all(isinstance(c, str) and c for c in choices):
            raise TypeError(f"choices: expected a tuple of names and a String default, got {choices!r}, {default!r}")
        if len(set(choices)) != len(choices) or default not in choices:
            raise ValueError(f"choices {choices!r}: expected distinct names including the default {default!r}")
    problem = bounds.problem(default)
    if problem:
        raise ValueError(f"default {default!r}: {problem}")
    metadata = {"unit": unit, "description": description, "bounds": bounds, "choices": tuple(choices)}
    return dataclasses.field(default=default, metadata=metadata)


def bounds_of(field: dataclasses.Field) -> Bounds:
    """The declared :class:`Bounds` of a parameter field (none for a field not made with :func:`parameter`)."""
    return field.metadata.get("bounds") or Bounds()


def check_declared_ranges(params: Any) -> None:
    """Check what :func:`parameter` declares: every float field finite, every value within its bounds, every
    switch one of its names.

    Called first by each parameter dataclass's ``__post_init__``.

    Raises
    ------
    ValueError
        ``"<name>: expected > 0 s, got -0.1"``: the first field out of range, its bound (and unit) and value.
    """
    for f in dataclasses.fields(params):
        value = getattr(params, f.name)
        choices = choices_of(f)
        if choices and value not in choices:
            if isinstance(value, int) and not isinstance(value, bool):  # an FMI value that is no item
                items = ", ".join(f"{k} ({c})" for k, c in enumerate(choices, start=1))
                raise ValueError(f"{f.name}: expected one of {items}, got {value}")
            raise ValueError(f"{f.name}: expected one of {', '.join(choices)}, got {value!r}")
        if isinstance(value, float) and not math.isfinite(value):
            raise ValueError(f"{f.name}: expected a finite number, got {value}")
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            continue
        problem = bounds_of(f).problem(value)
        if problem:
            unit = f.metadata.get("unit", "")
            unit = f" {unit}" if unit and unit != "1" else ""
            raise ValueError(f"{f.name}: {problem}{unit}, got {value}")


@dataclass(frozen=True)
class Port:
    """An input or output of a component.

    Parameters
    ----------
    name : str
        FMI variable name (other components connect to it by this name).
    unit : str
        SI unit.
    description : str
        One line.
    start : float
        Value before the first connection or step.
    depends_on : tuple of str, optional
        Outputs only: the names of the inputs this output depends on directly, at the same instant
        (FMI ``ModelStructure/Outputs`` ``dependencies``). ``None`` (the default) means every input;
        ``()`` means none (the output is a function of the state alone). List an input whenever the output
        can depend on it for some parameter values: an omitted true dependency hides an algebraic loop from
        the importing tool, a superfluous one only costs it an iteration.
    initial_depends_on : tuple of str, optional
        Outputs only: the inputs this output depends on at the end of initialization (FMI
        ``ModelStructure/InitialUnknowns``), where the model's ``initialize(t0, u)`` may also set its state
        from the inputs. ``None`` (the default): the same as ``depends_on``. It must include ``depends_on``.
    """

    name: str
    unit: str
    description: str
    start: float = 0.0
    depends_on: tuple[str, ...] | None = None
    initial_depends_on: tuple[str, ...] | None = None

    def __post_init__(self) -> None:
        base_exponents(self.unit)
        for attribute in ("depends_on", "initial_depends_on"):
            deps = getattr(self, attribute)
            if deps is None:
                continue
            if isinstance(deps, str) or not all(isinstance(n, str) for n in deps):
                raise TypeError(f"port {self.name}: {attribute}: expected a tuple of input names, got {deps!r}")
            deps = tuple(deps)
            if len(set(deps)) != len(deps):
                raise ValueError(f"port {self.name}: {attribute}: repeated input names in {deps!r}")
            object.__setattr__(self, attribute, deps)
        if self.initial_depends_on is not None and not (
            self.depends_on is not None and set(self.depends_on) <= set(self.initial_depends_on)
        ):
            raise ValueError(
                f"port {self.name}: initial_depends_on: expected every input of depends_on too, got "
                f"{self.initial_depends_on!r} (depends_on {self.depends_on!r})"
            )


#: Most substeps a model's integrator takes in one communication step. A model whose substep follows from a
#: parameter refuses a step that would need more (about 0.8 s of computing per step for the plant's RK4 here):
#: a typo such as ``max_substep = 1e-300`` is an error, not a hang.
MAX_SUBSTEPS = 10**5


def parameter_table(params_cls: type) -> list[tuple[str, Any, str, str]]:
    """Rows ``(name, default, unit, description)`` of a parameter dataclass, for docs and checks."""
    return [
        (f.name, f.default, f.metadata.get("unit", ""), f.metadata.get("description", ""))
        for f in dataclasses.fields(params_cls)
    ]


class Component(abc.ABC):
    """A co-simulation component as a pure model.

    Subclasses set ``Parameters`` (a frozen dataclass whose fields are made with :func:`parameter` and whose
    ``__post_init__`` calls :func:`check_declared_ranges`, then raises ``ValueError`` naming the field for a
    bad value that is no plain interval), ``INPUTS`` and ``OUTPUTS`` (tuples of :class:`Port`), and implement
    the three methods below and, if anything follows from the parameters, ``_setup``. A model that reads data
    files takes ``data_dir`` as a second constructor argument, hands it to this class and finds its files in
    ``self.data_dir``; the FMU wrapper then passes the instance's resource folder.

    Call order, the same in the FMU wrapper and in a monolithic loop (see the module docstring)::

        model = Model(params)            # _setup(): derived constants, data files (from data_dir)
        model.initialize(t0, u0)         # state at t0 from the parameters and the inputs at t0
        y = model.outputs(u)             # outputs at the current time for inputs u (direct feedthrough allowed)
        model.step(t, h, u)              # advance from t to t + h with u held; then outputs() again
    """

    Parameters: ClassVar[type]
    INPUTS: ClassVar[tuple[Port, ...]]
    OUTPUTS: ClassVar[tuple[Port, ...]]

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        if hasattr(cls, "INPUTS") and hasattr(cls, "OUTPUTS"):
            cls.output_dependencies(initial=True)  # a misspelt depends_on fails when the class is defined
            cls.output_dependencies()

    def __init__(self, params: Any = None, data_dir: str | Path | None = None) -> None:
        self.params = params if params is not None else self.Parameters()
        #: Folder of the component's data files. In-process: the ``data/`` folder beside the model's module. In an
        #: FMU the wrapper passes the instance's own resource folder instead: the module stays imported from the
        #: first extraction folder, which a host may delete before the next instance is made.
        self.data_dir = Path(data_dir) if data_dir is not None else self.default_data_dir()
        self._setup()

    def __getattr__(self, name: str) -> Any:
        # reached only when normal lookup fails (no cost otherwise): above all a model stepped or asked for its
        # outputs before initialize(), which sets its private state
        if name.startswith("_") and not name.startswith("__"):
            raise AttributeError(
                f"{type(self).__name__}.{name} is not set: initialize(t0, u) sets the model's state and must come "
                "before outputs() and step()"
            )
        raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")

    def _setup(self) -> None:  # noqa: B027 - optional: a model without derived constants builds nothing
        """Build what follows from the parameters alone, once: derived constants, tables, data files.

        Raises ``ValueError`` naming the parameter for a problem that shows only here (a missing data file).
        Nothing that evolves in time is set here (that is :meth:`initialize`'s). The default builds nothing.
        """

    @classmethod
    def default_data_dir(cls) -> Path:
        """The ``data/`` folder beside the module that defines the model class."""
        return Path(sys.modules[cls.__module__].__file__).resolve().parent / "data"

    @classmethod
    def output_dependencies(cls, initial: bool = False) -> tuple[tuple[int, ...] | None, ...]:
        """Per output (ordered as ``OUTPUTS``), the positions in ``INPUTS`` it depends on directly.

        ``None`` for an output without ``depends_on`` (it may depend on every input). With ``initial``, the
        dependencies at the end of initialization (``initial_depends_on``, else ``depends_on``).

        Raises
        ------
        ValueError
            If a ``depends_on`` names no input, or an input declares ``depends_on``.
        """
        names = [p.name for p in cls.INPUTS]
        for p in cls.INPUTS:
            if p.depends_on is not None or p.initial_depends_on is not None:
                raise ValueError(f"{cls.__name__}: input {p.name}: depends_on is for outputs only")
        result = []
        for p in cls.OUTPUTS:
            deps = p.initial_depends_on if initial and p.initial_depends_on is not None else p.depends_on
            if deps is None:
                result.append(None)
                continue
            unknown = [n for n in deps if n not in names]
            if unknown:
                raise ValueError(
                    f"{cls.__name__}: output {p.name}: depends_on names no input: {', '.join(unknown)} "
                    f"(inputs: {', '.join(names) or 'none'})"
                )
            result.append(tuple(sorted(names.index(n) for n in deps)))
        return tuple(result)

    @classmethod
    def input_index(cls, name: str) -> int:
        """Position of input ``name`` in the input vector."""
        return [p.name for p in cls.INPUTS].index(name)

    @classmethod
    def output_index(cls, name: str) -> int:
        """Position of output ``name`` in the output vector."""
        return [p.name for p in cls.OUTPUTS].index(name)

    @classmethod
    def default_inputs(cls) -> np.ndarray:
        """Input vector of the ports' start values."""
        return np.array([p.start for p in cls.INPUTS], dtype=float)

    @abc.abstractmethod
    def initialize(self, t0: float, u: np.ndarray) -> None:
        """Set the state at the start time ``t0`` [s] given the inputs ``u`` (ordered as ``INPUTS``)."""

    @abc.abstractmethod
    def outputs(self, u: np.ndarray) -> np.ndarray:
        """Outputs at the current time (ordered as ``OUTPUTS``) for the inputs ``u``."""

    @abc.abstractmethod
    def step(self, t: float, h: float, u: np.ndarray) -> None:
        """Advance the state from ``t`` to ``t + h`` [s] with the inputs ``u`` held over the step."""

    def step_problem(self, h: float) -> str | None:
        """Why this model cannot take communication steps of ``h`` [s], or None (the default: any step).

        A model with a bound (e.g. :data:`MAX_SUBSTEPS`) says so here, as ``"<parameter>: ..."`` when a
        parameter sets it, and refuses such a step in :meth:`step` with ``ValueError`` of the same message; a
        master calls this before the run (``cosim.inputs.scenario.check_parameters`` does).
        """
        return None

    def get_state(self) -> Any:
        """A deep copy of everything that evolves in time (for FMI get/set FMU state)."""
        # neither the parameters nor where this instance finds its data: a state restored into another
        # instance must keep that instance's own resource folder
        return copy.deepcopy({k: v for k, v in self.__dict__.items() if k not in ("params", "data_dir")})

    def set_state(self, state: Any) -> None:
        """Restore a state taken with :meth:`get_state`."""
        self.__dict__.update(copy.deepcopy(state))
