"""Loading and validating a scenario file, in two passes.

0. **The document** (:func:`_read_json`, :func:`_document_problems`): a regular file of at most
   :data:`MAX_FILE_BYTES`, nesting of at most :data:`MAX_DEPTH` levels, no key twice in an object, integers
   within float64; checked without recursion, so no document can exhaust the stack (docs/reliability.md).
1. **Structure** (:func:`load_scenario`): a scenario that ``extends`` a base scenario is merged with it
   (:func:`_resolved`); then the JSON Schema ``cosim/data/scenario.schema.json`` (:data:`SCHEMA_PATH`) checks
   types, required keys, value ranges and key names, unknown keys being errors (a typo never falls back to a
   default silently); one short reader per top-level section then checks what a schema cannot (references
   to defined components, the time grid, events on it) and builds the :class:`Scenario`.
2. **Meaning** (:func:`check_interfaces`): names, causality, types, units and settability against the
   components' model descriptions (``fmpy.read_model_description`` for FMUs, the class attributes for
   in-process models); then (:func:`check_parameters`) the parameter values of our components and of
   in-process models, by building each model's ``Parameters`` and the model itself for every variant.

Every problem is collected with its location (file and JSON path) and all are raised at once in a
:class:`ScenarioError`, one line per problem. The scenario format is documented in ``docs/master.md``.
"""

from __future__ import annotations

import dataclasses
import functools
import importlib
import json
import math
import os
import re
import reprlib
import stat
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

from fmus import COMPONENTS, model_reference

from ..components.watchdog import DEFAULT_STEP_TIMEOUT, MAX_STEP_TIMEOUT
from .rules import (  # noqa: F401 - the document's limits, the error type and its helpers, re-exported
    _NAME,
    MAX_DEPTH,
    MAX_FILE_BYTES,
    MAX_VALUES,
    Problem,
    ScenarioError,
    _Object,
    did_you_mean,
    key_path,
    one_line,
    parse_json,
    report_input_error,
    start_value_problem,
    unknown_variable,
    value_problem,
)
from .rules import document_problems as _document_problems
from .rules import kind as _kind
from .rules import read_json as _read_json

#: Our components, addressed in a scenario by these names (fmus.COMPONENTS).
OUR_COMPONENTS = tuple(COMPONENTS)
ALGORITHMS = ("jacobi", "gauss-seidel")
ALL_OUTPUTS = "all outputs"
#: FMI types a recording can hold (a String output is left out of "all outputs").
RECORDABLE_TYPES = ("Real", "Integer", "Enumeration", "Boolean")

# Limits that no sane run comes near; each stops a typo from hanging or overflowing (docs/reliability.md).
#: Macro steps of a run: at the fastest measured 6-25 us per step, 10^9 steps take hours.
MAX_STEPS = 10**9
#: Initialization sweeps: a fixed-point iteration that has not settled in 1000 sweeps will not.
MAX_INIT_SWEEPS = 1000
#: Length of a variant name, which names its files (<name>.csv, <name>.log).
MAX_VARIANT_NAME = 100
#: Time stamps t0 + n h stay distinct in float64 if h exceeds this many float64 spacings at the run's
#: largest time: n h and the sum are each rounded once (at most one spacing each, either way).
TIME_RESOLUTION_SPACINGS = 4


def _pow10(n: int) -> str:
    return f"10^{round(math.log10(n))}"


# -- the parsed scenario ------------------------------------------------------------------------------
@dataclass
class ComponentSpec:
    """A component of the scenario.

    Exactly one of ``fmu`` (one of :data:`OUR_COMPONENTS`, or a path to an ``.fmu`` relative to the scenario
    file) and ``model`` (``"package.module:Class"``, a pure :class:`~fmus.common.component.Component` run
    in-process) is given.
    """

    name: str
    fmu: str | None = None
    model: str | None = None
    start: dict[str, Any] = field(default_factory=dict)
    step_multiple: int = 1
    worker: bool = False  # run the FMU in a worker process (cosim.worker)
    where: str = ""


@dataclass(frozen=True)
class Connection:
    """``src_comp.src_var`` (an output) drives ``dst_comp.dst_var`` (an input)."""

    src_comp: str
    src_var: str
    dst_comp: str
    dst_var: str
    where: str = ""

    def __str__(self) -> str:
        return f"{self.src_comp}.{self.src_var} -> {self.dst_comp}.{self.dst_var}"


@dataclass(frozen=True)
class Event:
    """At macro step ``step_index`` (time ``time``) set each ``(component, variable, value)`` of ``sets``."""

    time: float  # [s]
    step_index: int  # n of t0 + n h; -1 in a scenario that is invalid anyway (its time not on the grid)
    sets: tuple[tuple[str, str, Any], ...]
    where: str = ""


@dataclass
class Scenario:
    """A structurally valid scenario (pass 1). Times in [s]."""

    path: Path
    name: str
    description: str
    components: dict[str, ComponentSpec]
    connections: list[Connection]
    start_time: float
    stop_time: float
    step_size: float  # the macro step h [s] (the scenario's time.step)
    n_steps: int
    algorithm: str = "jacobi"
    order: list[str] | None = None
    init_sweeps: int | None = None
    step_timeout: float = DEFAULT_STEP_TIMEOUT  # [s] bound on every FMU call (cosim.watchdog)
    events: list[Event] = field(default_factory=list)
    variants: dict[str, dict[tuple[str, str], Any]] = field(default_factory=dict)
    variant_where: dict[str, str] = field(default_factory=dict)
    record: list[str] | str = ALL_OUTPUTS
    output: Path = Path("results")
    set_point: str | None = None

    @property
    def source(self) -> str:
        return str(self.path)

    def time_of(self, n: int) -> float:
        """Time of macro step ``n`` [s]: ``t0 + n h``, never accumulated."""
        return self.start_time + n * self.step_size


class _Names(frozenset):
    """Component names, with their listing for messages made once (not once per bad reference)."""

    @functools.cached_property
    def listing(self) -> str:
        names = sorted(self)
        return ", ".join(names if len(names) <= _LISTED else names[:_LISTED] + [f"... ({len(names)} in all)"])


def _listing(components: Any) -> str:
    return components.listing if isinstance(components, _Names) else _Names(components).listing


def step_timeout_problem(value: Any, where: str) -> tuple[float | None, "Problem | None"]:
    """(the timeout [s], None) if ``value`` is a valid bound on one FMU call, else (None, the problem)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
        return None, Problem(where, f"expected a positive number of seconds, got {_kind(value)} {value!r}")
    if value > MAX_STEP_TIMEOUT:
        return None, Problem(where, f"expected at most {MAX_STEP_TIMEOUT:g} s (a day), got {value!r}")
    return float(value), None


def step_index(t: float, t0: float, h: float) -> int | None:
    """The macro step ``n`` with ``t0 + n h == t`` (within 1e-12 relative, 1e-9 h absolute), or None off the grid.

    Parameters
    ----------
    t, t0, h : float
        A time, the start time and the macro step [s].
    """
    q = (t - t0) / h
    if not math.isfinite(q):  # (t - t0) / h overflows for t far from t0 or a tiny h: never on the grid
        return None
    n = round(q)
    return n if math.isclose(t0 + n * h, t, rel_tol=1e-12, abs_tol=1e-9 * h) else None


def time_grid_problems(t0: float, stop: float, h: float, where_stop: str, where_step: str) -> list[Problem]:
    """Problems of a run from ``t0`` to ``stop`` in steps of ``h`` [s] (all finite, ``stop > t0``, ``h > 0``).

    At most :data:`MAX_STEPS` macro steps, and a step above :data:`TIME_RESOLUTION_SPACINGS` float64
    spacings at the run's largest time, so that the time stamps ``t0 + n h`` are distinct.
    """
    problems = []
    steps = (stop - t0) / h  # inf when it overflows
    if not steps <= MAX_STEPS + 0.5:
        return [
            Problem(
                where_stop, f"(stop - start) / step = {steps:.10g} macro steps; expected at most {_pow10(MAX_STEPS)}"
            )
        ]
    spacing = math.ulp(max(abs(t0), abs(stop)))
    if not h > TIME_RESOLUTION_SPACINGS * spacing:
        problems.append(
            Problem(
                where_step,
                f"{h!r} s is below the time resolution at {max(abs(t0), abs(stop))!r} s "
                f"(float64 spacing {spacing:.3g} s): the time stamps start + n * step would "
                f"repeat; expected a step above {TIME_RESOLUTION_SPACINGS * spacing:.3g} s",
            )
        )
    return problems


# -- pass 1: structure --------------------------------------------------------------------------------
#: The scenario format as a JSON Schema (draft 2020-12): the structure pass below checks it, editors can too.
SCHEMA_PATH = Path(__file__).resolve().parents[1] / "data" / "scenario.schema.json"
#: The top-level sections, in the order their problems are listed.
SECTIONS = (
    "description",
    "components",
    "time",
    "connections",
    "algorithm",
    "events",
    "variants",
    "recording",
    "metrics",
)
#: How many base scenarios a chain of "extends" may have.
MAX_EXTENDS = 16
_TYPE_WORDS = {
    "object": "an object",
    "array": "a list",
    "string": "a string",
    "number": "a number",
    "integer": "an integer",
    "boolean": "true or false",
    "null": "null",
}


@functools.cache
def _schema_validator() -> Any:
    """The schema's validator, reading numbers as the loader does: a number is finite (Python's JSON reader
    accepts Infinity and NaN), an integer has no fraction part (JSON Schema takes 1.0 as an integer)."""
    import jsonschema

    base = jsonschema.Draft202012Validator
    checker = base.TYPE_CHECKER.redefine_many(
        {
            "number": lambda _, x: isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x),
            "integer": lambda _, x: isinstance(x, int) and not isinstance(x, bool),
        }
    )
    schema = json.loads(SCHEMA_PATH.read_text(encoding="utf-8"))
    return jsonschema.validators.extend(base, type_checker=checker)(_inlined(schema, schema["$defs"]))


def _inlined(node: Any, defs: dict) -> Any:
    """The schema with each ``{"$ref": "#/$defs/name", ...}`` replaced by that definition (wrapped in an
    ``allOf`` beside the node's other keywords): the same meaning, but validating a large scenario takes a
    third of the time (a ``$ref`` is looked up anew at every use). The schema's refs are all to ``$defs``."""
    if isinstance(node, list):
        return [_inlined(v, defs) for v in node]
    if not isinstance(node, dict):
        return node
    out = {k: _inlined(v, defs) for k, v in node.items() if k not in ("$ref", "$defs")}
    if "$ref" not in node:
        return out
    target = _inlined(defs[node["$ref"].removeprefix("#/$defs/")], defs)
    rest = {k: v for k, v in out.items() if k != "description"}
    return {"allOf": [target], **rest} if rest else target


class _Failures:
    """Where the schema failed: JSON paths (tuples of keys) with the keywords that failed there."""

    def __init__(self) -> None:
        self.at: dict[tuple, set[str]] = {}
        self.under: set[tuple] = set()  # every failed path and its ancestors

    def add(self, path: tuple, keyword: str) -> None:
        self.at.setdefault(path, set()).add(keyword)
        for i in range(len(path) + 1):
            self.under.add(path[:i])

    def failed(self, path: tuple, *keywords: str) -> bool:
        """Whether ``path`` itself failed (one of ``keywords``, if given)."""
        return bool(self.at.get(path, set()) & set(keywords)) if keywords else path in self.at

    def ok(self, path: tuple) -> bool:
        """Whether nothing at ``path`` or below it failed."""
        return path not in self.under


def _where(path: tuple) -> str:
    where = ""
    for k in path:
        where = key_path(where, k)
    return where


def _message(error: Any, default: str, **fields: Any) -> str:
    """The schema node's ``x-message`` for the failed keyword (else ``default``) with its fields filled in."""
    custom = error.schema.get("x-message")
    if isinstance(custom, dict):
        custom = custom.get(error.validator)
    # one pass, so that a key or value that itself reads "{kind}" is not filled in again
    return _FIELD.sub(lambda m: str(fields[m.group(1)]) if m.group(1) in fields else m.group(), custom or default)


_REPR = reprlib.Repr()  # keyword arguments only from Python 3.12
_REPR.maxlevel, _REPR.maxlist, _REPR.maxdict, _REPR.maxstring = 2, 4, 4, 40
_FIELD = re.compile(r"\{(kind|value|key|length)\}")


def _schema_problems(data: dict) -> tuple[dict[str, list[Problem]], _Failures]:
    """The schema's verdict on ``data``: problems by top-level section ("" for the top level), and where."""
    failures = _Failures()
    found: list[tuple[tuple, str, str]] = []  # (path, keyword, message)
    for error in _schema_validator().iter_errors(data):
        path, inst = tuple(error.absolute_path), error.instance
        if "propertyNames" in error.absolute_schema_path:  # the instance is the key itself
            path += (inst,)
        value = _REPR.repr(inst) if isinstance(inst, (dict, list)) else repr(inst)  # a container abbreviated
        fields = {"kind": _kind(inst), "value": value, "length": len(inst) if hasattr(inst, "__len__") else ""}
        if error.validator == "additionalProperties" and error.validator_value is False:
            allowed = sorted(error.schema.get("properties", {}))
            patterns = list(error.schema.get("patternProperties", {}))
            for k in inst:
                if k not in allowed and not any(re.search(p, k) for p in patterns):
                    hint = did_you_mean(k, allowed)
                    default = f"unknown key {{key}}; allowed: {', '.join(allowed)}{hint}"
                    found.append((path + (k,), "additionalProperties", _message(error, default, key=repr(k), **fields)))
        elif error.validator == "required":
            for k in error.validator_value:
                if isinstance(inst, dict) and k not in inst:
                    found.append((path, "required", f"missing required key {k!r}"))
        elif error.validator == "type":
            types = error.validator_value if isinstance(error.validator_value, list) else [error.validator_value]
            default = f"expected {' or '.join(_TYPE_WORDS[t] for t in types)}, got {{kind}}"
            found.append((path, "type", _message(error, default, **fields)))
        else:
            found.append((path, error.validator, _message(error, error.message, **fields)))
    # a value of the wrong type gets one message, not also the consequences for the other keywords
    typed = {path for path, keyword, _ in found if keyword == "type"}
    by_section: dict[str, list[Problem]] = {}
    seen: set[tuple] = set()  # paths with their type message, (path, message) for the others
    index: dict[int, dict] = {}
    for path, keyword, what in sorted(found, key=lambda f: _document_order(data, f[0], index)):
        once = path if keyword == "type" else (path, what)
        if once in seen or (keyword != "type" and path in typed):
            continue
        seen.add(once)
        failures.add(path, keyword)
        where = _where(path) or ("(top level)" if keyword == "required" else "")
        by_section.setdefault(path[0] if path and path[0] in SECTIONS else "", []).append(Problem(where, what))
    return by_section, failures


def _document_order(data: Any, path: tuple, index: dict[int, dict]) -> tuple:
    """A sort key that lists problems in the order their places appear in the document (``index``: the
    position of each key, by object, filled in as needed)."""
    key, node = [], data
    for k in path:
        if isinstance(node, list) and isinstance(k, int):
            key.append(k)
            node = node[k]
        elif isinstance(node, dict) and k in node:
            if id(node) not in index:
                index[id(node)] = {name: i for i, name in enumerate(node)}
            key.append(index[id(node)][k])
            node = node[k]
        else:  # a missing key (a required one): after the places that are there
            key.append(math.inf)
            break
    return tuple(key)


@dataclass
class _Pass1:
    """What the section readers share: the document, the schema's verdict, the problems found so far."""

    data: dict
    failures: _Failures
    problems: list[Problem]
    known: _Names  # component names defined (also broken ones: their references are not re-reported)

    def node(self, section: str, kind: type) -> Any:
        """The section's value if it is of the right type, else an empty one."""
        value = self.data.get(section, kind())
        return value if isinstance(value, kind) else kind()

    def reference(self, ref: str, path: tuple) -> tuple[str, str] | None:
        """``(component, variable)`` of a reference that passed the schema, if its component is defined."""
        if not self.failures.ok(path):
            return None
        comp, _, var = ref.partition(".")
        if comp not in self.known:
            defined = f"components are {_listing(self.known)}" if self.known else "no component is defined"
            self.problems.append(Problem(_where(path), f"unknown component {comp!r} in {ref!r}; {defined}"))
            return None
        return comp, var


def load_scenario(path: str | Path, data: dict | None = None) -> Scenario:
    """Read and structurally validate a scenario file (pass 1 only).

    Parameters
    ----------
    path : str or Path
        The JSON file (relative FMU paths are resolved against its folder).
    data : dict, optional
        Already-parsed content (then ``path`` only names it in messages and anchors relative paths).

    Returns
    -------
    Scenario

    Raises
    ------
    FileNotFoundError
        If the file does not exist.
    ScenarioError
        With every structural problem found.
    """
    scn, problems, named = _parse(path, data)
    if problems:
        raise ScenarioError(str(path), named(problems))
    return scn


def _parse(path: str | Path, data: dict | None) -> tuple[Scenario, list[Problem], Callable]:
    """Pass 1: the scenario as far as it parses, the structural problems found, and the function that names
    the base scenario in the problems whose place comes from one (:func:`_resolved`)."""
    path = Path(path)
    src = str(path)
    data, problems, origin = _resolved(path, data)
    schema_problems, failures = _schema_problems(data)
    if failures.failed((), "type"):
        raise ScenarioError(src, schema_problems[""])
    comps = data.get("components")
    p = _Pass1(data, failures, problems + schema_problems.get("", []), _Names(comps if isinstance(comps, dict) else ()))
    section = functools.partial(_section, p, schema_problems)
    description = section("description", _description)
    components = section("components", _components)
    t0, stop, h, n_steps = section("time", _time, components)
    connections = section("connections", _connections)
    kind, order, sweeps, step_timeout = section("algorithm", _algorithm)
    events = section("events", _events, t0, stop, h, n_steps)
    variants, variant_where = section("variants", _variants)
    record, output = section("recording", _recording, path)
    set_point = section("metrics", _metrics)
    scn = Scenario(
        path=path,
        name=path.stem,
        description=description,
        components=components,
        connections=connections,
        start_time=t0,
        stop_time=stop,
        step_size=h,
        n_steps=n_steps,
        algorithm=kind,
        order=order,
        init_sweeps=sweeps,
        events=events,
        variants=variants,
        **({"step_timeout": step_timeout} if step_timeout is not None else {}),
        variant_where=variant_where,
        record=record,
        output=output,
        set_point=set_point,
    )
    return scn, p.problems, origin


def _section(p: _Pass1, schema_problems: dict[str, list[Problem]], name: str, read: Any, *args: Any) -> Any:
    """Read one top-level section: its schema problems first, then those its reader finds."""
    p.problems += schema_problems.get(name, [])
    return read(p, *args)


def _description(p: _Pass1) -> str:
    return p.data.get("description", "") if p.failures.ok(("description",)) else ""


def _components(p: _Pass1) -> dict[str, ComponentSpec]:
    components: dict[str, ComponentSpec] = {}
    for name, spec in p.node("components", dict).items():
        at = ("components", name)
        if not _NAME.match(name) or p.failures.failed(at, "type", "oneOf"):
            continue
        if not (p.failures.ok(at + ("fmu",)) and p.failures.ok(at + ("model",))):
            continue  # no such component: its references are not checked
        c = ComponentSpec(name, fmu=spec.get("fmu"), model=spec.get("model"), where=_where(at))
        if not p.failures.failed(at + ("start",), "type"):
            c.start = {k: v for k, v in spec.get("start", {}).items() if p.failures.ok(at + ("start", k))}
        if p.failures.ok(at + ("step_multiple",)):
            c.step_multiple = spec.get("step_multiple", 1)
        if p.failures.ok(at + ("worker",)):
            c.worker = spec.get("worker", False)
        components[name] = c
    return components


def _time(p: _Pass1, components: dict[str, ComponentSpec]) -> tuple[float | None, float | None, float | None, int]:
    """(start, stop, step) [s] as far as they are valid, and the number of macro steps (0 if unknown)."""
    if p.failures.failed(("time",), "type"):
        return None, None, None, 0
    tnode = p.node("time", dict)

    def number(key: str, default: float | None = None) -> float | None:
        ok = key in tnode and p.failures.ok(("time", key))
        return float(tnode[key]) if ok else (default if key not in tnode else None)

    t0, stop, h = number("start", 0.0), number("stop"), number("step")
    if None not in (t0, stop) and stop <= t0:
        p.problems.append(Problem("time.stop", f"expected stop > start = {t0!r}, got {tnode['stop']!r}"))
        stop = None
    if None in (t0, stop, h):
        return t0, stop, h, 0
    grid = time_grid_problems(t0, stop, h, "time.stop", "time.step")
    p.problems += grid
    n = step_index(stop, t0, h) if not grid else None
    if n is None:
        if not grid:
            p.problems.append(
                Problem("time.stop", f"stop - start = {stop - t0!r} s is not a whole number of steps of {h!r} s")
            )
        return t0, stop, h, 0
    for c in components.values():
        if c.step_multiple > 1 and n % c.step_multiple:
            p.problems.append(
                Problem(
                    key_path(c.where, "step_multiple"),
                    f"the run's {n} steps are not a whole number of this component's steps of {c.step_multiple}",
                )
            )
    return t0, stop, h, n


def _connections(p: _Pass1) -> list[Connection]:
    connections: list[Connection] = []
    for i, cn in enumerate(p.node("connections", list)):
        at = ("connections", i)
        if p.failures.failed(at, "type", "required", "minItems", "maxItems"):
            continue
        ends = (0, 1) if isinstance(cn, list) else ("from", "to")
        refs = [p.reference(cn[e], at + (e,)) for e in ends]  # both: each may report a problem
        if refs[0] and refs[1]:
            connections.append(Connection(*refs[0], *refs[1], _where(at)))
    return connections


def _algorithm(p: _Pass1) -> tuple[str, list[str] | None, int | None, float | None]:
    """(kind, order, init_sweeps, step_timeout), each None (the kind "jacobi") where not given or invalid."""
    anode = p.node("algorithm", dict)
    given = {k: v for k, v in anode.items() if p.failures.ok(("algorithm", k))}
    order = given.get("order")
    if order is not None:
        listed: dict[str, int] = {}
        for x in order:  # counted once: order.count per entry is quadratic in a long (hostile) list
            listed[x] = listed.get(x, 0) + 1
        unknown = [x for x in listed if x not in p.known]
        dup = sorted(x for x, k in listed.items() if k > 1)
        missing = [x for x in p.node("components", dict) if x not in listed]
        if unknown:
            p.problems.append(Problem("algorithm.order", f"unknown component(s) {', '.join(map(repr, unknown))}"))
        if dup:
            p.problems.append(
                Problem("algorithm.order", f"component(s) listed more than once: {', '.join(map(repr, dup))}")
            )
        if missing:
            p.problems.append(
                Problem(
                    "algorithm.order",
                    f"missing component(s) {', '.join(map(repr, missing))}: the order must list every component once",
                )
            )
        order = list(order)
    timeout = given.get("step_timeout")
    return given.get("kind", "jacobi"), order, given.get("init_sweeps"), None if timeout is None else float(timeout)


def _events(p: _Pass1, t0: float | None, stop: float | None, h: float | None, n_steps: int) -> list[Event]:
    events: list[Event] = []
    time_ok = None not in (t0, stop, h) and n_steps > 0
    for i, ev in enumerate(p.node("events", list)):
        at = ("events", i)
        if p.failures.failed(at, "type"):
            continue
        te = float(ev["time"]) if "time" in ev and p.failures.ok(at + ("time",)) else None
        sets = []
        if "set" in ev and not p.failures.failed(at + ("set",), "type"):
            for ref, v in ev["set"].items():
                r = p.reference(ref, at + ("set", ref))
                if r:
                    sets.append((r[0], r[1], v))
        w = _where(at)
        if te is None or not time_ok:
            if sets:  # kept for the meaning pass; the scenario is invalid anyway
                events.append(Event(te if te is not None else math.nan, -1, tuple(sets), w))
            continue
        n = step_index(te, t0, h)
        if n is None and not t0 <= te <= stop:
            p.problems.append(Problem(key_path(w, "time"), f"{te!r} s is outside the run [{t0!r}, {stop!r}] s"))
        elif n is None:
            p.problems.append(Problem(key_path(w, "time"), f"{te!r} s is not on the step grid start + n * {h!r} s"))
        elif not 0 <= n <= n_steps:
            p.problems.append(Problem(key_path(w, "time"), f"{te!r} s is outside the run [{t0!r}, {stop!r}] s"))
        elif sets:
            events.append(Event(t0 + n * h, n, tuple(sets), w))
    events.sort(key=lambda e: e.step_index)  # stable: events at one step keep their file order
    return events


def _variants(p: _Pass1) -> tuple[dict[str, dict[tuple[str, str], Any]], dict[str, str]]:
    """The variants' overrides by name, and each variant's JSON path."""
    variants: dict[str, dict[tuple[str, str], Any]] = {}
    variant_where: dict[str, str] = {}
    for vname, overrides in p.node("variants", dict).items():
        at = ("variants", vname)
        if p.failures.failed(at, "pattern", "maxLength"):  # a name that cannot name its files
            continue
        variants[vname], variant_where[vname] = {}, _where(at)
        if p.failures.failed(at, "type"):
            continue
        for ref, v in overrides.items():
            r = p.reference(ref, at + (ref,))
            if r:
                variants[vname][r] = v
    return variants, variant_where


def _recording(p: _Pass1, path: Path) -> tuple[list[str] | str, Path]:
    """The recorded variables (``"all outputs"`` or a list of references and that word) and the output folder."""
    rnode = p.node("recording", dict)
    record: list[str] | str = ALL_OUTPUTS
    rv = rnode.get("variables")
    if isinstance(rv, list) and not p.failures.failed(("recording", "variables"), "type"):
        record = []
        for j, ref in enumerate(rv):
            if ref == ALL_OUTPUTS or (isinstance(ref, str) and p.reference(ref, ("recording", "variables", j))):
                record.append(ref)
    ok = "output" in rnode and p.failures.ok(("recording", "output"))
    return record, Path(rnode["output"]) if ok else Path("results") / path.stem


def _metrics(p: _Pass1) -> str | None:
    set_point = p.node("metrics", dict).get("set_point")
    return set_point if set_point is not None and p.reference(set_point, ("metrics", "set_point")) else None


# -- a scenario that extends another ------------------------------------------------------------------
def scenario_document(path: str | Path) -> dict:
    """The JSON document of a scenario file with its base scenarios (``extends``) merged in: what the
    structure pass checks. Raises ``FileNotFoundError`` or :class:`ScenarioError` if it cannot be read."""
    return _resolved(Path(path), None)[0]


def _resolved(path: Path, data: Any) -> tuple[Any, list[Problem], Any]:
    """The scenario document with its chain of ``extends`` merged in, the problems of the documents, and a
    function that names the base file in a problem whose place comes from a base.

    Raises :class:`ScenarioError` (naming the file at fault) for what stops validation: an unreadable or
    invalid document, a bad ``extends``, a cycle.
    """
    src = str(path)
    if data is None:
        data = _read_json(path)
    problems, fatal = _document_problems(data)
    if fatal:
        raise ScenarioError(src, problems)  # the passes would recurse into, convert or index by such values
    chain = [(path, data)]  # the scenario, then its base, then the base's base...
    while isinstance(chain[-1][1], dict) and "extends" in chain[-1][1]:
        here, doc = chain[-1]
        base_path = _base_path(here, doc["extends"], [c[0] for c in chain])
        try:
            base = _read_json(base_path)
        except FileNotFoundError:
            raise ScenarioError(str(here), [Problem("extends", f"base scenario not found: {base_path}")]) from None
        more, fatal = _document_problems(base)
        more = [dataclasses.replace(m, source=str(base_path)) for m in more]
        if fatal:
            raise ScenarioError(str(base_path), more)
        if not isinstance(base, dict):  # it would be replaced whole, not merged: a mistake, not a base
            raise ScenarioError(str(base_path), [Problem("", f"expected an object, got {_kind(base)}")])
        problems += more
        chain.append((base_path, base))
    if len(chain) == 1:
        return data, problems, lambda found: found
    # relative .fmu paths are relative to the file that names them: make them relative to the scenario's
    docs = [(str(f), doc if f is path else _rebased(doc, f.parent, path.parent)) for f, doc in chain]
    merged, origin = docs[-1][1], docs[-1][0]
    for name, doc in reversed(docs[:-1]):
        merged, origin = _merge(merged, origin, doc, name)
    merged = _Object((k, v) for k, v in merged.items() if k != "extends") if isinstance(merged, dict) else merged

    def name_the_base(found: list[Problem]) -> list[Problem]:
        sources = _sources(merged, origin) if found else {}
        return [
            dataclasses.replace(q, source=sources[q.where]) if not q.source and sources.get(q.where, src) != src else q
            for q in found
        ]

    return merged, problems, name_the_base


def _base_path(here: Path, ref: Any, chain: list[Path]) -> Path:
    """The base scenario that ``here`` extends (``ref``, relative to it); a bad or cyclic one raises."""
    if not isinstance(ref, str) or not ref or "\0" in ref:
        what = f"got {_kind(ref)}" if not isinstance(ref, str) else f"got {ref!r}"
        raise ScenarioError(str(here), [Problem("extends", f"expected the path of a base scenario (a string), {what}")])
    base = Path(os.path.normpath(here.parent / ref))
    if any(os.path.normpath(c) == str(base) for c in chain):
        cycle = " -> ".join(str(c) for c in chain + [base])
        raise ScenarioError(str(here), [Problem("extends", f"the scenarios extend each other in a cycle: {cycle}")])
    if len(chain) > MAX_EXTENDS:
        raise ScenarioError(str(here), [Problem("extends", f"more than {MAX_EXTENDS} base scenarios in a chain")])
    return base


def _merge(base: Any, base_origin: Any, over: Any, src: str) -> tuple[Any, Any]:
    """``over`` merged onto ``base``: objects key by key (recursively), anything else replaces, a null value
    deletes the key. Also the merged document's origin: a file name for a value taken whole from that file, or
    ``(file, {key: origin})`` for a merged object (the object itself counts as the overlay's)."""
    if not (isinstance(base, dict) and isinstance(over, dict)):
        return over, src
    kids = base_origin[1] if isinstance(base_origin, tuple) else {}
    merged, origin = _Object(base), {k: kids.get(k, base_origin) for k in base}
    for k, v in over.items():
        if v is None:
            merged.pop(k, None)
            origin.pop(k, None)
        elif k in merged:
            merged[k], origin[k] = _merge(merged[k], origin[k], v, src)
        else:
            merged[k], origin[k] = v, src
    return merged, (src, origin)


def _rebased(doc: Any, base_dir: Path, top_dir: Path) -> Any:
    """``doc`` with its relative ``.fmu`` paths (relative to ``base_dir``) made relative to ``top_dir``."""
    comps = doc.get("components") if isinstance(doc, dict) else None
    if not isinstance(comps, dict) or os.path.normpath(base_dir) == os.path.normpath(top_dir):
        return doc
    out = dict(comps)
    for name, spec in comps.items():
        fmu = spec.get("fmu") if isinstance(spec, dict) else None
        if isinstance(fmu, str) and fmu.endswith(".fmu") and "\0" not in fmu and not os.path.isabs(fmu):
            out[name] = _Object(spec, fmu=os.path.relpath(base_dir / fmu, top_dir))
    return _Object(doc, components=_Object(out))


def _sources(doc: Any, origin: Any) -> dict[str, str]:
    """The file each JSON path of a merged document comes from (walked without recursion)."""
    sources: dict[str, str] = {}
    stack = [(doc, origin, "")]
    while stack:
        node, org, where = stack.pop()
        src, kids = org if isinstance(org, tuple) else (org, None)
        sources[where or "(top level)"] = src
        items = node.items() if isinstance(node, dict) else enumerate(node) if isinstance(node, list) else ()
        for k, v in items:
            stack.append((v, kids.get(k, src) if kids is not None else src, key_path(where, k)))
    return sources


# -- interfaces: what the meaning pass checks against -------------------------------------------------
@dataclass(frozen=True)
class Variable:
    """A variable of a component's interface (FMI 2.0 terms)."""

    name: str
    causality: str  # parameter, calculatedParameter, input, output, local, independent
    variability: str  # constant, fixed, tunable, discrete, continuous
    type: str  # Real, Integer, Boolean, String, Enumeration
    unit: str | None = None
    unit_key: tuple | None = None  # (base-unit exponents, factor, offset): equal keys need no conversion
    start: Any = None
    items: tuple[tuple[str, int], ...] = ()  # a switch's items (name, value): scenarios give the name

    def item_value(self, value: Any) -> Any:
        """A switch's value as FMI sets it: the item's integer for its name; anything else unchanged."""
        return dict(self.items).get(value, value) if isinstance(value, str) else value


@dataclass
class Interface:
    """A component's variables by name, and where they came from."""

    source: str
    variables: dict[str, Variable]
    fmu_path: Path | None = None
    model_cls: type | None = None


def _our_unit_key(unit: str) -> tuple | None:
    from fmus.common.units import base_exponents

    try:
        return (tuple(sorted(base_exponents(unit).items())), 1.0, 0.0)
    except ValueError:
        return None


def _fmi2_type(fmi3_type: str) -> str:
    from ..components.slaves3 import FMI2_TYPE

    return FMI2_TYPE.get(fmi3_type, fmi3_type)  # a type the master cannot drive keeps its name (and is refused)


def interface_from_model_description(md: Any, source: str, fmu_path: Path | None = None) -> Interface:
    """Interface of an FMU from ``fmpy.read_model_description``; unit keys from its ``UnitDefinitions``."""
    units = {}
    for u in md.unitDefinitions or []:
        b = u.baseUnit
        units[u.name] = (
            (
                tuple(
                    sorted((k, getattr(b, k)) for k in ("kg", "m", "s", "A", "K", "mol", "cd", "rad") if getattr(b, k))
                ),
                float(b.factor),
                float(b.offset),
            )
            if b is not None
            else ((), 1.0, 0.0)
        )
    from fmus.build import switch_items

    items_of = {}
    if fmu_path is not None:
        try:
            with zipfile.ZipFile(fmu_path) as z:
                items_of = switch_items(z.read("modelDescription.xml"))
        except (OSError, KeyError, ValueError, zipfile.BadZipFile):
            pass  # fmpy read it: an FMU that cannot be read here has no switches we know of
    variables = {}
    for v in md.modelVariables:
        unit = v.unit or (
            v.declaredType.unit if v.declaredType is not None and getattr(v.declaredType, "unit", None) else None
        )
        key = units.get(unit) or (_our_unit_key(unit) if unit else None) or ((("?", unit),), 1.0, 0.0) if unit else None
        kind = v.type if not md.fmiVersion.startswith("3.") else _fmi2_type(v.type)  # the master's type names
        items = items_of.get(v.name, ())
        if not items and v.type == "Enumeration" and v.declaredType is not None:
            items = tuple((item.name, int(item.value)) for item in v.declaredType.items)
        variables[v.name] = Variable(v.name, v.causality, v.variability, kind, unit, key, v.start, items)
    return Interface(source, variables, fmu_path=fmu_path)


def interface_from_model(model_cls: type, source: str) -> Interface:
    """Interface of a pure :class:`~fmus.common.component.Component` class, numbered as the FMU wrapper does."""
    from fmus.common.component import choices_of, field_fmi_type

    variables = {}
    for f in dataclasses.fields(model_cls.Parameters):
        t = field_fmi_type(f)
        unit = f.metadata.get("unit") or None if t == "Real" else None
        variables[f.name] = Variable(
            f.name,
            "parameter",
            "fixed",
            t,  # parameters are fixed (fmus.common.slave)
            unit,
            _our_unit_key(unit) if unit else None,
            f.default,
            tuple((name, k) for k, name in enumerate(choices_of(f), start=1)),  # as the build declares them
        )
    for causality, ports in (("input", model_cls.INPUTS), ("output", model_cls.OUTPUTS)):
        for p in ports:
            variables[p.name] = Variable(
                p.name,
                causality,
                "continuous",
                "Real",
                p.unit,
                _our_unit_key(p.unit),
                p.start if causality == "input" else None,
            )
    return Interface(source, variables, model_cls=model_cls)


def import_model(ref: str) -> type:
    """The class named by ``"package.module:Class"``."""
    module, _, name = ref.partition(":")
    return getattr(importlib.import_module(module), name)


def load_interfaces(
    scn: Scenario, fmu_dir: Path | None = None, build: bool = True
) -> tuple[dict[str, Interface], list[Problem]]:
    """Locate (building ours when missing or stale) and read every component's model description.

    Returns the interfaces that could be read and the problems with those that could not.
    Our FMUs that fail to build raise :class:`fmus.build.BuildError` (not a scenario problem).
    """
    import zipfile

    from fmpy import read_model_description

    from ..components.archive import archive_problem

    interfaces: dict[str, Interface] = {}
    problems: list[Problem] = []
    for name, c in scn.components.items():
        if c.model is not None:
            try:
                cls = import_model(c.model)
                for attr in ("Parameters", "INPUTS", "OUTPUTS"):
                    getattr(cls, attr)
            except Exception as exc:  # noqa: BLE001 - any import failure is the scenario's problem
                problems.append(Problem(key_path(c.where, "model"), f"cannot import {c.model!r}: {exc}"))
                continue
            except SystemExit as exc:  # a module that is a program (e.g. a __main__) exits when imported
                problems.append(
                    Problem(
                        key_path(c.where, "model"),
                        f"cannot import {c.model!r}: the module exited (SystemExit: {exc.code!r}) on import",
                    )
                )
                continue
            try:
                interfaces[name] = interface_from_model(cls, c.model)
            except Exception as exc:  # noqa: BLE001 - e.g. Parameters that is not a dataclass
                problems.append(
                    Problem(
                        key_path(c.where, "model"),
                        f"{c.model!r} is not a component model (fmus.common.component.Component): {exc}",
                    )
                )
            continue
        if c.fmu in OUR_COMPONENTS:
            if build:
                from fmus.build import ensure_built

                path = ensure_built([c.fmu], fmu_dir)[c.fmu]
            else:
                from fmus.build import fmu_path

                path = fmu_path(c.fmu, fmu_dir)
        else:
            path = Path(c.fmu)
            if not path.is_absolute():
                path = scn.path.parent / path
            if not path.is_file():
                problems.append(
                    Problem(
                        key_path(c.where, "fmu"),
                        f"{str(path)!r} has a NUL byte; expected an .fmu path"
                        if "\0" in str(path)
                        else f"{path} is not a regular file"
                        if path.exists()
                        else f"FMU file not found: {path}",
                    )
                )
                continue
        # its limits, before its model description is read (what is no zip at all, fmpy says so below)
        refused = archive_problem(path) if zipfile.is_zipfile(path) else None
        if refused:
            member, what = refused
            problems.append(
                Problem(key_path(c.where, "fmu"), f"{path}: {member}: {what}" if member else f"{path}: {what}")
            )
            continue
        try:
            md = read_model_description(str(path), validate=False)
        except Exception as exc:  # noqa: BLE001 - a broken archive or XML is the scenario's problem
            problems.append(Problem(key_path(c.where, "fmu"), f"cannot read the model description of {path}: {exc}"))
            continue
        if md.coSimulation is None:
            problems.append(Problem(key_path(c.where, "fmu"), f"{path} is not a co-simulation FMU"))
            continue
        if not md.fmiVersion.startswith(("2.", "3.")):
            problems.append(
                Problem(key_path(c.where, "fmu"), f"{path} is FMI {md.fmiVersion}; FMI 2.0 and 3.0 are supported")
            )
            continue
        interfaces[name] = interface_from_model_description(md, str(path), fmu_path=path)
    return interfaces, problems


# -- pass 2: meaning ----------------------------------------------------------------------------------
def _lookup(
    interfaces: dict[str, Interface], comp: str, var: str, where: str, problems: list[Problem]
) -> Variable | None:
    if comp not in interfaces:
        return None  # unknown or unreadable component: reported where it is defined
    v = interfaces[comp].variables.get(var)
    if v is None:
        problems.append(Problem(where, unknown_variable(comp, var, interfaces[comp].variables)))
    return v


def _connection_problems(cn: Any, src: Any, dst: Any) -> list[str]:
    """What is wrong with a connection between two existing variables: not output to input, not Real, units."""
    problems: list[str] = []
    if src.causality != "output":
        problems.append(
            f"{cn.src_comp}.{cn.src_var} is not an output (causality {src.causality}); a connection goes from an output"
        )
    if dst.causality != "input":
        problems.append(
            f"{cn.dst_comp}.{cn.dst_var} is not an input (causality {dst.causality}); a connection goes to an input"
        )
    if src.type != "Real" or dst.type != "Real":
        problems.append(
            f"only Real variables can be connected: {cn.src_comp}.{cn.src_var} is {src.type}, "
            f"{cn.dst_comp}.{cn.dst_var} is {dst.type}"
        )
    elif src.unit_key != dst.unit_key:
        problems.append(
            f"units differ: {cn.src_comp}.{cn.src_var} [{src.unit or 'none'}] -> {cn.dst_comp}.{cn.dst_var} "
            f"[{dst.unit or 'none'}] (connections do not convert units)"
        )
    return problems


def _event_problem(comp: str, var: str, v: Any, value: Any, connected: bool) -> str | None:
    """What is wrong with an event's value for ``comp.var`` after the start time, or None."""
    if not (v.causality == "input" or (v.causality == "parameter" and v.variability == "tunable")):
        return (
            f"{comp}.{var} cannot be set during the run (causality {v.causality}, variability "
            f"{v.variability}); only inputs and tunable parameters can"
        )
    if connected:
        return f"{comp}.{var} is a connected input: its connection would overwrite the event's value at the next step"
    return value_problem(comp, v, var, value)


def _recording_problems(scn: Scenario, interfaces: dict[str, Interface]) -> list[Problem]:
    """The recorded variables and the metrics' set point against the interfaces."""
    problems: list[Problem] = []
    if isinstance(scn.record, list):
        for j, ref in enumerate(scn.record):
            if ref == ALL_OUTPUTS:
                continue
            comp, _, var = ref.partition(".")
            v = _lookup(interfaces, comp, var, key_path("recording.variables", j), problems)
            if v is not None and v.type not in RECORDABLE_TYPES:
                problems.append(
                    Problem(
                        key_path("recording.variables", j),
                        f"{ref} is {v.type}; only Real, Integer, Enumeration and Boolean variables are recorded",
                    )
                )
    if scn.set_point:
        comp, _, var = scn.set_point.partition(".")
        v = _lookup(interfaces, comp, var, "metrics.set_point", problems)
        if v is not None and (v.type != "Real" or v.causality not in ("input", "parameter")):
            problems.append(
                Problem(
                    "metrics.set_point",
                    f"{scn.set_point} must be a Real input or parameter (it is {v.type} {v.causality})",
                )
            )
    return problems


def check_interfaces(scn: Scenario, interfaces: dict[str, Interface]) -> list[Problem]:
    """The meaning pass: every rule of ``docs/master.md`` checked against the components' interfaces."""
    problems: list[Problem] = []
    connected: dict[tuple[str, str], str] = {}
    for cn in scn.connections:
        src = _lookup(interfaces, cn.src_comp, cn.src_var, key_path(cn.where, "from"), problems)
        dst = _lookup(interfaces, cn.dst_comp, cn.dst_var, key_path(cn.where, "to"), problems)
        if (cn.dst_comp, cn.dst_var) in connected:
            problems.append(
                Problem(
                    cn.where,
                    f"input {cn.dst_comp}.{cn.dst_var} is already connected by {connected[(cn.dst_comp, cn.dst_var)]}",
                )
            )
        else:
            connected[(cn.dst_comp, cn.dst_var)] = cn.where
        if src is None or dst is None:
            continue
        problems += [Problem(cn.where, what) for what in _connection_problems(cn, src, dst)]
        if cn.src_comp == cn.dst_comp:
            problems.append(Problem(cn.where, f"connects component {cn.src_comp!r} to itself"))

    def settable_start(comp: str, var: str, value: Any, where: str) -> None:
        v = _lookup(interfaces, comp, var, where, problems)
        if v is None:
            return
        problem = start_value_problem(comp, v, var, value, (comp, var) in connected)
        if problem:
            problems.append(Problem(where, problem))

    for name, c in scn.components.items():
        for var, value in c.start.items():
            settable_start(name, var, value, key_path(key_path(c.where, "start"), var))
    for vname, overrides in scn.variants.items():
        for (comp, var), value in overrides.items():
            settable_start(comp, var, value, key_path(scn.variant_where[vname], f"{comp}.{var}"))
    for ev in scn.events:
        for comp, var, value in ev.sets:
            where = key_path(key_path(ev.where, "set"), f"{comp}.{var}")
            v = _lookup(interfaces, comp, var, where, problems)
            if v is None:
                continue
            if ev.step_index == 0:
                settable_start(comp, var, value, where)  # an event at the start time is a start value
            elif problem := _event_problem(comp, var, v, value, (comp, var) in connected):
                problems.append(Problem(where, problem))
    problems += _recording_problems(scn, interfaces)
    return problems


def our_model_class(component: str) -> type:
    """The pure model class of one of :data:`OUR_COMPONENTS`: ``fmus.<component>.model:<FMU model name>Model``."""
    return import_model(model_reference(component))


def our_build_of(fmu: Path | None) -> str | None:
    """Which of :data:`OUR_COMPONENTS` an FMU file is a build of, if it was built from the sources here as they are now.

    Such a file (a copy of ``build/fmus/FishController.fmu``, or the one inside an exported SSP archive) runs
    the very model :func:`our_model_class` returns, so its parameter values can be checked the same way;
    a build of other sources (another version) checks them itself at initialization.
    """
    if fmu is None:
        return None

    from fmus.build import BUILD_INFO, PACKAGE_DIR, source_digest

    try:
        with zipfile.ZipFile(fmu) as z:
            member = z.getinfo(f"resources/{BUILD_INFO}")
            if member.file_size > 2**16:  # ours has 150 bytes: a larger one is not ours, and is not read
                return None
            info = parse_json(z.read(member).decode("utf-8"), str(fmu))
    except (OSError, KeyError, ValueError, zipfile.BadZipFile):
        return None
    component = info.get("component") if isinstance(info, dict) else None
    if component not in OUR_COMPONENTS:
        return None
    if info.get("fmi") == 3:  # an FMI 3.0 build (fmus/build3.py) of the same model
        from fmus.build3 import source_digest3 as source_digest
    if info.get("source_digest") != source_digest(PACKAGE_DIR / component):
        return None
    return component


def _parameter_value(f: dataclasses.Field, value: Any) -> tuple[bool, Any]:
    """``(fits, value)``: a scenario value as the FMU would receive it for parameter field ``f``."""
    from fmus.common.component import choice_name, choices_of

    if choices_of(f):  # a switch: one of its names, or its Enumeration value (the model sees the name)
        value = choice_name(f, value)
        return value in choices_of(f), value
    kind = type(f.default)
    if kind in (float, int):
        if isinstance(value, bool) or not isinstance(value, (int, float) if kind is float else int):
            return False, value
        return True, kind(value)  # a JSON integer for a Real parameter arrives as a float (fmi2SetReal)
    return isinstance(value, kind), value


_FIELD_PREFIX = re.compile(r"^([A-Za-z_][A-Za-z0-9_]*):")


def _model_class_of(name: str, c: Any, interfaces: dict[str, Interface], problems: list[Problem]) -> type | None:
    """The model class whose parameters :func:`check_parameters` builds for component ``name``, or None: a
    third-party FMU checks its own parameters at initialization, and an import failure is reported (here for
    our components, by load_interfaces for a ``"model"``)."""
    if c.model is not None:
        return interfaces[name].model_cls if name in interfaces else None
    if c.fmu in OUR_COMPONENTS:
        try:
            return our_model_class(c.fmu)
        except Exception as exc:  # noqa: BLE001 - our own package should import; say so if not
            problems.append(Problem(key_path(c.where, "fmu"), f"cannot import the model of {c.fmu!r}: {exc}"))
            return None
    if name in interfaces and (ours := our_build_of(interfaces[name].fmu_path)):
        return our_model_class(ours)  # an FMU file of ours, e.g. inside an SSP archive
    return None


def check_parameters(scn: Scenario, interfaces: dict[str, Interface] | None = None) -> list[Problem]:
    """Build every component of ours or ``"model"`` component's parameters and model for every variant.

    For each such component and each variant (the scenario itself if it has none), its start values, the
    variant's overrides and the events at the start time (in that order of precedence, as the run sets
    them) that name a parameter of the model go into ``Model.Parameters(**values)`` and then ``Model(params)``
    (which loads data files), so an invalid value is reported now rather than at initialization, once per
    variant. A failure is reported at the JSON path of the value the model's message names (``"mode:
    expected ..."`` -> the entry that set ``mode``), else at the component; a failure that is not tied to a
    variant's own entry but occurs in some variants only names them. Values of the wrong type are left out
    (:func:`check_interfaces` reports them). An FMU file that is a build of ours from the current sources
    (:func:`our_build_of`, e.g. inside an SSP archive) is checked as ours; other third-party FMUs are not
    (their parameters are checked by the FMU at initialization).
    """
    interfaces = interfaces or {}
    problems: list[Problem] = []
    variants = scn.variants or {None: {}}
    # entries grouped by component once: per component and variant, the work is that component's own entries
    # (a loop over every variant's overrides for every component was quadratic in a large scenario)
    overrides_of: dict[str, dict[str | None, list[tuple[str, Any, str]]]] = {}
    for vname, overrides in variants.items():
        for (comp, var), value in overrides.items():
            overrides_of.setdefault(comp, {}).setdefault(vname, []).append(
                (var, value, key_path(scn.variant_where[vname], f"{comp}.{var}"))
            )
    t0_sets_of: dict[str, list[tuple[str, Any, str]]] = {}
    for ev in scn.events:
        if ev.step_index == 0:
            for comp, var, value in ev.sets:
                t0_sets_of.setdefault(comp, []).append(
                    (var, value, key_path(key_path(ev.where, "set"), f"{comp}.{var}"))
                )
    position = {v: i for i, v in enumerate(variants)}
    built: dict[tuple, str | None] = {}  # (class, parameter values, step) -> failure message or None
    for name, c in scn.components.items():
        cls = _model_class_of(name, c, interfaces, problems)
        if cls is None:
            continue
        fields = {f.name: f for f in dataclasses.fields(cls.Parameters)}
        found: dict[tuple[str, str], list[str | None]] = {}  # (where, what) -> variants it occurs in
        variant_entries: set[str] = set()
        mentioning = overrides_of.get(name, {})
        others = len(variants) - len(mentioning)  # the variants without an override of this component
        groups = list(mentioning.items()) + ([(_OTHER_VARIANTS, [])] if others else [])
        start = [(var, value, key_path(key_path(c.where, "start"), var)) for var, value in c.start.items()]
        t0 = t0_sets_of.get(name, [])
        h = scn.step_size * c.step_multiple if scn.step_size else None  # the component's communication step [s]
        for vname, own in groups:  # all variants without an override build the same model: one stands for them
            values: dict[str, Any] = {}
            source: dict[str, str] = {}
            variant_entries.update(where for _, _, where in own)
            for var, value, where in start + own + t0:
                if var in fields:
                    fits, value = _parameter_value(fields[var], value)
                    if fits:
                        values[var], source[var] = value, where
            key = (cls, tuple(sorted(values.items())), h)
            if key not in built:
                built[key] = _build_message(cls, values, h)
            message = built[key]
            if message is None:
                continue
            m = _FIELD_PREFIX.match(message)
            if m and m.group(1) in fields:
                where, what = source.get(m.group(1), c.where), f"{name}.{message}"
            else:
                where, what = c.where, f"{name}: {message}"
            found.setdefault((where, what), []).append(vname)
        for (where, what), in_variants in found.items():
            count = sum(others if v is _OTHER_VARIANTS else 1 for v in in_variants)
            if scn.variants and where not in variant_entries and count < len(variants):
                names = [v for v in in_variants if v is not _OTHER_VARIANTS][:_LISTED]
                if _OTHER_VARIANTS in in_variants:  # the first few of them, without visiting them all
                    names += _first_not_in(variants, mentioning, _LISTED)
                names = sorted(names, key=position.__getitem__)[:_LISTED]
                more = f" and {count - len(names)} more" if count > len(names) else ""
                what += f" (in variant{'s' if count > 1 else ''} {', '.join(names)}{more})"
            problems.append(Problem(where, what))
    return problems


_OTHER_VARIANTS = object()  # stands for the variants that do not override a component
_LISTED = 10  # variant names listed in one message at most


def _first_not_in(names: dict, excluded: dict, k: int) -> list:
    """The first ``k`` keys of ``names`` not in ``excluded``, visiting at most ``len(excluded) + k`` keys."""
    out = []
    for n in names:
        if len(out) == k:
            break
        if n not in excluded:
            out.append(n)
    return out


def _build_message(cls: type, values: dict[str, Any], h: float | None = None) -> str | None:
    """None if ``cls(cls.Parameters(**values))`` builds and takes steps of ``h`` [s], else the model's message."""
    try:
        model = cls(cls.Parameters(**values))
        step_problem = getattr(model, "step_problem", None)  # Component's bound on a step (e.g. its substeps)
        return step_problem(h) if h is not None and callable(step_problem) else None
    except ValueError as exc:  # the contract: a bad value raises ValueError("<field>: expected ..., got ...")
        return str(exc)
    except Exception as exc:  # noqa: BLE001 - anything else the model raises is still the scenario's problem
        return f"cannot be built: {type(exc).__name__}: {exc}"


_FILE_KINDS = (
    (stat.S_ISREG, "a file"),
    (stat.S_ISCHR, "a character device"),
    (stat.S_ISBLK, "a block device"),
    (stat.S_ISFIFO, "a FIFO"),
    (stat.S_ISSOCK, "a socket"),
)


def folder_problem(folder: str | Path, need_write: bool = True) -> str | None:
    """Why ``folder`` cannot be used as an output folder, or None.

    Usable: a sane path (no NUL byte, each name within the system's limits) that is a folder (``need_write``:
    a writable one) or can be created (its nearest existing ancestor is a writable folder). Relative paths are
    taken from the current directory. The message starts with the path.
    """
    text = str(folder)
    if "\0" in text:
        return f"{text!r} has a NUL byte; expected a folder path"
    probe = os.path.abspath(text)
    while True:
        try:
            st = os.stat(probe)
            break
        except (FileNotFoundError, NotADirectoryError):  # missing, or below a file: look further up
            parent = os.path.dirname(probe)
            if parent == probe:
                return f"{text} cannot be created: no existing folder above it"
            probe = parent
        except OSError as exc:  # a name too long, a loop of links, no permission to look
            return f"{text} is not a usable folder path: {exc.strerror}"
    is_target = probe == os.path.abspath(text)
    if not stat.S_ISDIR(st.st_mode):
        kind = next((k for test, k in _FILE_KINDS if test(st.st_mode)), "not a folder")
        return (
            f"{text} is {kind}, not a folder"
            if is_target
            else f"{text} cannot be created: {probe} is {kind}, not a folder"
        )
    if (need_write or not is_target) and not os.access(probe, os.W_OK | os.X_OK):
        return f"{text} is not a writable folder" if is_target else f"{text} cannot be created: {probe} is not writable"
    return None


def output_problems(out: Path, variants: list[str], where: str) -> list[Problem]:
    """Problems of ``out`` as the output folder of ``variants``: :func:`folder_problem`, and no folder (or other
    non-file) in the place of a file the run writes (``<variant>.csv``, ``<variant>.log``, ``summary.json``)."""
    reason = folder_problem(out)
    if reason:
        return [Problem(where, reason)]
    problems = []
    for name in [f"{v}{ext}" for v in variants for ext in (".csv", ".log")] + ["summary.json"]:
        target = Path(out) / name
        if target.exists() and not target.is_file():
            problems.append(Problem(where, f"{target} is not a file; the run writes {name} there"))
    return problems


def validate(
    path: str | Path, fmu_dir: Path | None = None, build: bool = True, data: dict | None = None, out: Path | None = None
) -> tuple[Scenario, dict[str, Interface]]:
    """Both passes; raises :class:`ScenarioError` with every problem, else returns the scenario and interfaces.

    The meaning pass also runs when the structure pass found problems, on the parts that parsed (references
    to a component whose definition is broken are not checked), so one run lists everything. It includes the
    folders: the output folder (``out``, reported as ``--out``, else ``recording.output``) and, for our
    components, the FMU folder (``fmu_dir``, reported as ``--fmu-dir``, else the default, which is written
    only when an FMU must be built).
    """
    scn, problems, named = _parse(path, data)
    if out is not None:
        problems += output_problems(Path(out), list(scn.variants) or ["default"], "--out")
    elif "\0" not in str(scn.output):
        problems += output_problems(scn.output, list(scn.variants) or ["default"], "recording.output")
    ours = {c.fmu for c in scn.components.values() if c.fmu in OUR_COMPONENTS} if build else set()
    if not ours and fmu_dir is not None:
        reason = folder_problem(fmu_dir, need_write=False)  # not used by this scenario, but given: a mistake
        if reason:
            problems.append(Problem("--fmu-dir", reason))
    elif ours:
        from fmus.build import PACKAGE_DIR, default_out_dir, fmu_path, is_stale

        folder = Path(fmu_dir) if fmu_dir is not None else default_out_dir()
        reason = folder_problem(folder, need_write=False)
        if reason is None and any(is_stale(PACKAGE_DIR / c, fmu_path(c, folder)) for c in ours):
            reason = folder_problem(folder, need_write=True)  # a read-only folder of built FMUs is fine
        if reason:  # the meaning pass needs our FMUs' model descriptions: stop here
            where = "--fmu-dir" if fmu_dir is not None else ""
            what = reason if fmu_dir is not None else f"the FMU folder: {reason}"
            raise ScenarioError(scn.source, named(problems + [Problem(where, what)]))
    interfaces, more = load_interfaces(scn, fmu_dir, build)
    problems += more + check_interfaces(scn, interfaces) + check_parameters(scn, interfaces)
    if problems:
        raise ScenarioError(scn.source, named(problems))
    return scn, interfaces
