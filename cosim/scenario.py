"""Loading and validating a scenario file, in two passes.

0. **The document** (:func:`_read_json`, :func:`_document_problems`): a regular file of at most
   :data:`MAX_FILE_BYTES`, nesting of at most :data:`MAX_DEPTH` levels, no key twice in an object, integers
   within float64; checked without recursion, so no document can exhaust the stack (docs/reliability.md).
1. **Structure** (:func:`load_scenario`): JSON syntax, types, required keys, value ranges; unknown keys are
   errors (a typo never falls back to a default silently).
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
import stat
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

from .watchdog import DEFAULT_STEP_TIMEOUT, MAX_STEP_TIMEOUT

#: Our components, addressed in a scenario by these names (see fmus.build.COMPONENTS).
OUR_COMPONENTS = ("plant", "controller", "flowfield")
ALGORITHMS = ("jacobi", "gauss-seidel")
ALL_OUTPUTS = "all outputs"
#: FMI types a recording can hold (a String output is left out of "all outputs").
RECORDABLE_TYPES = ("Real", "Integer", "Enumeration", "Boolean")

_TOP_KEYS = {
    "description",
    "components",
    "connections",
    "time",
    "algorithm",
    "events",
    "variants",
    "recording",
    "metrics",
}
_COMPONENT_KEYS = {"fmu", "model", "start", "step_multiple", "worker"}
_TIME_KEYS = {"start", "stop", "step"}
_ALGORITHM_KEYS = {"kind", "order", "init_sweeps", "step_timeout"}
_EVENT_KEYS = {"time", "set"}
_RECORDING_KEYS = {"variables", "output"}
_METRICS_KEYS = {"set_point"}
_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")

# Limits that no sane run comes near; each stops a typo from hanging or overflowing (docs/reliability.md).
#: Macro steps of a run: at the fastest measured 6-25 us per step, 10^9 steps take hours.
MAX_STEPS = 10**9
#: Initialization sweeps: a fixed-point iteration that has not settled in 1000 sweeps will not.
MAX_INIT_SWEEPS = 1000
#: Nesting levels of a scenario document (the format itself needs 4).
MAX_DEPTH = 32
#: Size of a scenario file [bytes]: the shipped ones are about 2 kB.
MAX_FILE_BYTES = 16 * 2**20
#: Values (objects, lists, scalars) in a scenario: the shipped ones have about 100.
MAX_VALUES = 10**6
#: Length of a variant name, which names its files (<name>.csv, <name>.log).
MAX_VARIANT_NAME = 100
#: Time stamps t0 + n h stay distinct in float64 if h exceeds this many float64 spacings at the run's
#: largest time: n h and the sum are each rounded once (at most one spacing each, either way).
TIME_RESOLUTION_SPACINGS = 4


def _pow10(n: int) -> str:
    return f"10^{round(math.log10(n))}"


_CONTROL = re.compile(r"[\x00-\x1f\x7f]")


# -- problems -----------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Problem:
    """One thing wrong with a scenario: where (JSON path) and what."""

    where: str
    what: str


class ScenarioError(ValueError):
    """A scenario is invalid; ``problems`` lists every problem found, ``str()`` gives one line each."""

    def __init__(self, source: str, problems: list[Problem]):
        self.source, self.problems = source, list(problems)
        super().__init__("\n".join(self.lines()))

    def lines(self) -> list[str]:
        # a control character from the file (a newline in a path, a terminal escape) never breaks the line
        return [
            one_line(f"{self.source}: {p.where}: {p.what}" if p.where else f"{self.source}: {p.what}")
            for p in self.problems
        ]


def one_line(text: str) -> str:
    """``text`` with every control character shown as an escape (``\\n``, ``\\x1b``), so it prints as one line."""
    return _CONTROL.sub(lambda m: repr(m.group())[1:-1], text)


def report_input_error(exc: Exception, stream: TextIO) -> int:
    """For a command line: print a missing file, a bad scenario or an FMU that did not build as ``error:``
    lines (one per problem) on ``stream``; return the exit status (2 bad input, 1 a build failure)."""
    lines = exc.lines() if isinstance(exc, ScenarioError) else [one_line(str(exc))]
    for line in lines:
        print(f"error: {line}", file=stream)
    return 2 if isinstance(exc, (FileNotFoundError, ScenarioError)) else 1


def _key(path: str, key: str | int) -> str:
    if isinstance(key, int):
        return f"{path}[{key}]"
    if _NAME.match(key):
        return f"{path}.{key}" if path else key
    return f"{path}[{json.dumps(key)}]"


def _kind(value: Any) -> str:
    return {
        dict: "an object",
        list: "a list",
        str: "a string",
        bool: "true/false",
        type(None): "null",
        int: "a number",
        float: "a number",
    }.get(dict if isinstance(value, dict) else type(value), type(value).__name__)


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
    """At macro step ``step`` (time ``time``) set each ``(component, variable, value)`` of ``sets``."""

    time: float
    step: int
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
    step: float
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
        return self.start_time + n * self.step


class _Names(frozenset):
    """Component names, with their listing for messages made once (not once per bad reference)."""

    @functools.cached_property
    def listing(self) -> str:
        names = sorted(self)
        return ", ".join(names if len(names) <= _LISTED else names[:_LISTED] + [f"... ({len(names)} in all)"])


def _listing(components: Any) -> str:
    return components.listing if isinstance(components, _Names) else _Names(components).listing


def _split_ref(ref: Any, where: str, problems: list[Problem], components: dict | None = None) -> tuple[str, str] | None:
    if not isinstance(ref, str):
        problems.append(Problem(where, f'expected "component.variable" (a string), got {_kind(ref)}'))
        return None
    comp, dot, var = ref.partition(".")
    if not dot or not comp or not var:
        problems.append(Problem(where, f'expected "component.variable", got {ref!r}'))
        return None
    if components is not None and comp not in components:
        defined = f"components are {_listing(components)}" if components else "no component is defined"
        problems.append(Problem(where, f"unknown component {comp!r} in {ref!r}; {defined}"))
        return None
    return comp, var


def step_timeout_problem(value: Any, where: str) -> tuple[float | None, "Problem | None"]:
    """(the timeout [s], None) if ``value`` is a valid bound on one FMU call, else (None, the problem)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
        return None, Problem(where, f"expected a positive number of seconds, got {_kind(value)} {value!r}")
    if value > MAX_STEP_TIMEOUT:
        return None, Problem(where, f"expected at most {MAX_STEP_TIMEOUT:g} s (a day), got {value!r}")
    return float(value), None


def _check_keys(node: Any, where: str, allowed: set[str], required: set[str], problems: list[Problem]) -> bool:
    if not isinstance(node, dict):
        problems.append(Problem(where, f"expected an object, got {_kind(node)}"))
        return False
    for k in node:
        if k not in allowed:
            problems.append(Problem(_key(where, k), f"unknown key {k!r}; allowed: {', '.join(sorted(allowed))}"))
    for k in sorted(required - set(node)):
        problems.append(Problem(where or "(top level)", f"missing required key {k!r}"))
    return True


def _number(node: dict, key: str, where: str, problems: list[Problem], default: float | None = None) -> float | None:
    if key not in node:
        return default
    v = node[key]
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        problems.append(Problem(_key(where, key), f"expected a finite number, got {_kind(v)} {v!r}"))
        return None
    return float(v)


def _values(node: Any, where: str, problems: list[Problem]) -> dict[str, Any]:
    """An object of variable -> value (number, true/false or string)."""
    if not isinstance(node, dict):
        problems.append(Problem(where, f"expected an object of variable: value, got {_kind(node)}"))
        return {}
    out = {}
    for k, v in node.items():
        if isinstance(v, (bool, int, float, str)) and not (isinstance(v, float) and not math.isfinite(v)):
            out[k] = v
        else:
            problems.append(Problem(_key(where, k), f"expected a number, true/false or a string, got {_kind(v)}"))
    return out


def _step_of(t: float, t0: float, h: float) -> int | None:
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


# -- the document: size, nesting, duplicate keys, integers beyond float64 ------------------------------
class _Object(dict):
    """A JSON object that remembers the keys it was given more than once (the last value is kept)."""

    duplicates: tuple[str, ...] = ()


def _object(pairs: list[tuple[str, Any]]) -> _Object:
    obj = _Object(pairs)
    if len(obj) < len(pairs):
        seen: set[str] = set()
        obj.duplicates = tuple(dict.fromkeys(k for k, _ in pairs if k in seen or seen.add(k)))
    return obj


class _LongInteger:
    """An integer literal too long to be a float64 (kept as its digit count, never converted)."""

    def __init__(self, digits: int):
        self.digits = digits


def _integer(text: str) -> int | _LongInteger:
    digits = len(text.lstrip("-"))
    return int(text) if digits <= 309 else _LongInteger(digits)  # Python refuses to convert 4301 digits


# a string (possessive, and to the end of the text if unterminated: a failed match retried from every later
# quote would be quadratic, e.g. for '"\\' repeated) or a bracket
_TOKEN = re.compile(r'"(?:[^"\\]|\\.)*+(?:"|\\?\Z)|[\[\]{}]', re.DOTALL)


def _read_json(path: Path) -> Any:
    """The parsed content of a scenario file; raises a one-problem ScenarioError for what cannot be parsed."""
    src = str(path)
    try:
        st = os.stat(path)
        regular, size = stat.S_ISREG(st.st_mode), st.st_size
        # a FIFO or /dev/zero would block or never end; a huge file is no scenario
        text = path.read_text(encoding="utf-8") if regular and size <= MAX_FILE_BYTES else ""
    except FileNotFoundError:
        raise FileNotFoundError(f"scenario file not found: {src}") from None
    except (OSError, ValueError) as exc:  # ValueError: a NUL byte in the path; UnicodeDecodeError
        raise ScenarioError(src, [Problem("", f"cannot read: {exc}")]) from None
    if not regular:
        raise ScenarioError(src, [Problem("", "cannot read: not a regular file")])
    if size > MAX_FILE_BYTES:
        raise ScenarioError(
            src, [Problem("", f"cannot read: {size} bytes; a scenario file is at most {MAX_FILE_BYTES // 2**20} MiB")]
        )
    depth = 0
    for m in _TOKEN.finditer(text):  # json's C decoder recurses per level: refuse deep documents first
        c = m.group()
        if c in "[{":
            depth += 1
            if depth > MAX_DEPTH:
                line = text.count("\n", 0, m.start()) + 1
                col = m.start() - (text.rfind("\n", 0, m.start()) + 1) + 1
                raise ScenarioError(
                    src,
                    [
                        Problem(
                            f"line {line} column {col}",
                            f"nested more than {MAX_DEPTH} levels deep; expected at most {MAX_DEPTH}",
                        )
                    ],
                )
        elif c in "]}":
            depth -= 1
    try:
        return json.loads(text, object_pairs_hook=_object, parse_int=_integer)
    except json.JSONDecodeError as exc:
        raise ScenarioError(
            src, [Problem(f"line {exc.lineno} column {exc.colno}", f"invalid JSON: {exc.msg}")]
        ) from None
    except (RecursionError, ValueError) as exc:  # not expected after the depth scan; still one line
        raise ScenarioError(src, [Problem("", f"invalid JSON: {exc}")]) from None


def _document_problems(data: Any) -> tuple[list[Problem], bool]:
    """Problems of the document as a whole, found without recursion, and whether the passes must not run.

    Keys given twice are reported with the other problems (the last value is used meanwhile); nesting
    deeper than :data:`MAX_DEPTH`, more than :data:`MAX_VALUES` values, integers beyond float64, keys that
    are not strings and values that are not JSON (the last two only from ``data`` given in-process) stop
    validation before the passes.
    """
    problems: list[Problem] = []
    fatal = False
    # (value, trail, depth); a trail is (parent trail, key), turned into a JSON path only for a problem
    stack: list[tuple[Any, Any, int]] = [(data, None, 1)]
    count = 0
    while stack:
        node, trail, depth = stack.pop()
        count += 1
        if count > MAX_VALUES:  # a shared sub-list given in-process is walked once per reference
            return problems + [Problem("", f"more than {_pow10(MAX_VALUES)} values; expected at most that many")], True
        if isinstance(node, (dict, list)) and depth > MAX_DEPTH:
            where = _trail_path(trail) or "(top level)"
            return problems + [
                Problem(where, f"nested more than {MAX_DEPTH} levels deep; expected at most {MAX_DEPTH}")
            ], True
        if isinstance(node, dict):
            for k in getattr(node, "duplicates", ()):
                problems.append(
                    Problem(
                        _key(_trail_path(trail), k),
                        f"key {k!r} given more than once; each key at most "
                        "once (JSON readers disagree on which value counts)",
                    )
                )
            children = []
            for k, v in node.items():
                if not isinstance(k, str):
                    problems.append(
                        Problem(
                            _trail_path(trail) or "(top level)", f"expected string keys, got {_kind(k)} key {k!r}"[:200]
                        )
                    )
                    fatal = True
                    continue
                children.append((v, (trail, k), depth + 1))
            stack.extend(reversed(children))
        elif isinstance(node, list):
            stack.extend([(v, (trail, i), depth + 1) for i, v in enumerate(node)][::-1])
        elif isinstance(node, (str, float, bool, type(None))):
            continue
        elif isinstance(node, _LongInteger) or (type(node) is int and not _fits_float(node)):
            digits = node.digits if isinstance(node, _LongInteger) else math.floor(math.log10(abs(node))) + 1
            problems.append(
                Problem(
                    _trail_path(trail) or "(top level)",
                    f"an integer of {digits} digits is beyond float64; expected a number of magnitude below 1.8e308",
                )
            )
            fatal = True
        elif not isinstance(node, int):
            problems.append(
                Problem(
                    _trail_path(trail) or "(top level)",
                    "expected a JSON value (object, list, string, "
                    f"number, true/false, null), got {type(node).__name__}",
                )
            )
            fatal = True
    return problems, fatal


def _trail_path(trail: Any) -> str:
    keys = []
    while trail is not None:
        trail, k = trail
        keys.append(k)
    where = ""
    for k in reversed(keys):
        where = _key(where, k)
    return where


def _fits_float(n: int) -> bool:
    try:
        float(n)
    except OverflowError:
        return False
    return True


# -- pass 1: structure --------------------------------------------------------------------------------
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
    scn, problems = _parse(path, data)
    if problems:
        raise ScenarioError(str(path), problems)
    return scn


def _parse(path: str | Path, data: dict | None) -> tuple[Scenario, list[Problem]]:
    """Pass 1: the scenario as far as it parses, and the structural problems found."""
    path = Path(path)
    src = str(path)
    if data is None:
        data = _read_json(path)
    problems, fatal = _document_problems(data)
    if fatal:
        raise ScenarioError(src, problems)  # the passes below would recurse into, convert or index by such values
    if not _check_keys(data, "", _TOP_KEYS, {"components", "connections", "time"}, problems):
        raise ScenarioError(src, problems)

    description = data.get("description", "")
    if not isinstance(description, str):
        problems.append(Problem("description", f"expected a string, got {_kind(description)}"))

    # components
    components: dict[str, ComponentSpec] = {}
    comps = data.get("components", {})
    if _check_keys(comps, "components", set(comps) if isinstance(comps, dict) else set(), set(), problems):
        if not comps:
            problems.append(Problem("components", "expected at least one component"))
        for name, spec in comps.items():
            w = _key("components", name)
            if not _NAME.match(name):
                problems.append(
                    Problem(w, f"component name {name!r} must be an identifier (letters, digits, _; no dots)")
                )
                continue
            if not _check_keys(spec, w, _COMPONENT_KEYS, set(), problems):
                continue
            c = ComponentSpec(name, where=w)
            ok = True
            if ("fmu" in spec) == ("model" in spec):
                problems.append(
                    Problem(
                        w,
                        "expected exactly one of 'fmu' (ours: plant, controller, flowfield, or a .fmu path) and "
                        "'model' (\"module:Class\")",
                    )
                )
                ok = False
            if "fmu" in spec:
                if not isinstance(spec["fmu"], str) or not spec["fmu"]:
                    problems.append(
                        Problem(_key(w, "fmu"), f"expected a component name or an .fmu path, got {_kind(spec['fmu'])}")
                    )
                    ok = False
                elif spec["fmu"] not in OUR_COMPONENTS and not spec["fmu"].endswith(".fmu"):
                    problems.append(
                        Problem(
                            _key(w, "fmu"),
                            f"expected one of {', '.join(OUR_COMPONENTS)} or a path ending in .fmu, got "
                            f"{spec['fmu']!r}",
                        )
                    )
                    ok = False
                else:
                    c.fmu = spec["fmu"]
            if "model" in spec:
                if not isinstance(spec["model"], str) or ":" not in spec["model"]:
                    problems.append(
                        Problem(_key(w, "model"), f'expected "package.module:Class", got {spec["model"]!r}')
                    )
                    ok = False
                else:
                    c.model = spec["model"]
            if "start" in spec:
                c.start = _values(spec["start"], _key(w, "start"), problems)
            if "step_multiple" in spec:
                m = spec["step_multiple"]
                if isinstance(m, bool) or not isinstance(m, int) or m < 1:
                    problems.append(Problem(_key(w, "step_multiple"), f"expected an integer >= 1, got {m!r}"))
                else:
                    c.step_multiple = m
            if "worker" in spec:
                if not isinstance(spec["worker"], bool):
                    problems.append(Problem(_key(w, "worker"), f"expected true or false, got {_kind(spec['worker'])}"))
                elif spec["worker"] and "model" in spec:
                    problems.append(
                        Problem(
                            _key(w, "worker"), 'only an FMU runs in a worker process; a "model" runs in the master\'s'
                        )
                    )
                else:
                    c.worker = spec["worker"]
            if ok:
                components[name] = c
    known = _Names(comps if isinstance(comps, dict) else ())  # references to a broken component are not re-reported

    # time
    t0 = stop = h = None
    n_steps = 0
    tnode = data.get("time", {})
    if _check_keys(tnode, "time", _TIME_KEYS, {"stop", "step"}, problems):
        t0 = _number(tnode, "start", "time", problems, 0.0)
        stop = _number(tnode, "stop", "time", problems)
        h = _number(tnode, "step", "time", problems)
        if h is not None and h <= 0:
            problems.append(Problem("time.step", f"expected a positive step, got {tnode['step']!r}"))
            h = None
        if None not in (t0, stop) and stop <= t0:
            problems.append(Problem("time.stop", f"expected stop > start = {t0!r}, got {tnode['stop']!r}"))
            stop = None
        if None not in (t0, stop, h):
            grid = time_grid_problems(t0, stop, h, "time.stop", "time.step")
            n = _step_of(stop, t0, h) if not grid else None
            problems += grid
            if n is None:
                if not grid:
                    problems.append(
                        Problem(
                            "time.stop", f"stop - start = {stop - t0!r} s is not a whole number of steps of {h!r} s"
                        )
                    )
            else:
                n_steps = n
                for c in components.values():
                    if c.step_multiple > 1 and n % c.step_multiple:
                        problems.append(
                            Problem(
                                _key(c.where, "step_multiple"),
                                f"the run's {n} steps are not a whole number of this component's steps of "
                                f"{c.step_multiple}",
                            )
                        )
    time_ok = None not in (t0, stop, h) and n_steps > 0

    # connections
    connections: list[Connection] = []
    conns = data.get("connections", [])
    if not isinstance(conns, list):
        problems.append(Problem("connections", f"expected a list, got {_kind(conns)}"))
        conns = []
    for i, cn in enumerate(conns):
        w = _key("connections", i)
        if isinstance(cn, list):
            if len(cn) != 2:
                problems.append(Problem(w, f'expected ["from.output", "to.input"], got a list of {len(cn)}'))
                continue
            a, b, wa, wb = cn[0], cn[1], _key(w, 0), _key(w, 1)
        elif isinstance(cn, dict):
            if not _check_keys(cn, w, {"from", "to"}, {"from", "to"}, problems) or not {"from", "to"} <= set(cn):
                continue
            a, b, wa, wb = cn["from"], cn["to"], _key(w, "from"), _key(w, "to")
        else:
            problems.append(
                Problem(w, f'expected ["from.output", "to.input"] or {{"from": ..., "to": ...}}, got {_kind(cn)}')
            )
            continue
        ra, rb = _split_ref(a, wa, problems, known), _split_ref(b, wb, problems, known)
        if ra and rb:
            connections.append(Connection(ra[0], ra[1], rb[0], rb[1], w))

    # algorithm
    kind, order, sweeps, step_timeout = "jacobi", None, None, None
    anode = data.get("algorithm", {})
    if _check_keys(anode, "algorithm", _ALGORITHM_KEYS, set(), problems):
        if "kind" in anode:
            if anode["kind"] not in ALGORITHMS:
                problems.append(
                    Problem("algorithm.kind", f"expected one of {', '.join(ALGORITHMS)}, got {anode['kind']!r}")
                )
            else:
                kind = anode["kind"]
        if "order" in anode:
            o = anode["order"]
            if not isinstance(o, list) or not all(isinstance(x, str) for x in o):
                problems.append(Problem("algorithm.order", f"expected a list of component names, got {_kind(o)}"))
            else:
                listed: dict[str, int] = {}
                for x in o:  # counted once: o.count per entry is quadratic in a long (hostile) list
                    listed[x] = listed.get(x, 0) + 1
                unknown = [x for x in listed if x not in known]
                dup = sorted(x for x, k in listed.items() if k > 1)
                missing = [x for x in (comps if isinstance(comps, dict) else ()) if x in known and x not in listed]
                if unknown:
                    problems.append(Problem("algorithm.order", f"unknown component(s) {', '.join(map(repr, unknown))}"))
                if dup:
                    problems.append(
                        Problem("algorithm.order", f"component(s) listed more than once: {', '.join(map(repr, dup))}")
                    )
                if missing:
                    problems.append(
                        Problem(
                            "algorithm.order",
                            f"missing component(s) {', '.join(map(repr, missing))}: the order must list every "
                            "component once",
                        )
                    )
                order = list(o)
        if "init_sweeps" in anode:
            s = anode["init_sweeps"]
            if isinstance(s, bool) or not isinstance(s, int) or s < 1:
                problems.append(Problem("algorithm.init_sweeps", f"expected an integer >= 1, got {s!r}"))
            elif s > MAX_INIT_SWEEPS:
                problems.append(
                    Problem("algorithm.init_sweeps", f"expected at most {MAX_INIT_SWEEPS} sweeps, got {s!r}")
                )
            else:
                sweeps = s
        if "step_timeout" in anode:
            step_timeout, problem = step_timeout_problem(anode["step_timeout"], "algorithm.step_timeout")
            if problem:
                problems.append(problem)

    # events
    events: list[Event] = []
    enodes = data.get("events", [])
    if not isinstance(enodes, list):
        problems.append(Problem("events", f"expected a list, got {_kind(enodes)}"))
        enodes = []
    for i, ev in enumerate(enodes):
        w = _key("events", i)
        if not _check_keys(ev, w, _EVENT_KEYS, _EVENT_KEYS, problems):
            continue
        te = _number(ev, "time", w, problems)
        sets = []
        if "set" in ev:
            vals = _values(ev["set"], _key(w, "set"), problems)
            if isinstance(ev["set"], dict) and not ev["set"]:
                problems.append(Problem(_key(w, "set"), "expected at least one variable to set"))
            for ref, v in vals.items():
                r = _split_ref(ref, _key(_key(w, "set"), ref), problems, known)
                if r:
                    sets.append((r[0], r[1], v))
        if te is None or not time_ok:
            if sets:  # kept for the meaning pass; the scenario is invalid anyway
                events.append(Event(te if te is not None else math.nan, -1, tuple(sets), w))
            continue
        n = _step_of(te, t0, h)
        if n is None and not t0 <= te <= stop:
            problems.append(Problem(_key(w, "time"), f"{te!r} s is outside the run [{t0!r}, {stop!r}] s"))
        elif n is None:
            problems.append(Problem(_key(w, "time"), f"{te!r} s is not on the step grid start + n * {h!r} s"))
        elif not 0 <= n <= n_steps:
            problems.append(Problem(_key(w, "time"), f"{te!r} s is outside the run [{t0!r}, {stop!r}] s"))
        elif sets:
            events.append(Event(t0 + n * h, n, tuple(sets), w))
    events.sort(key=lambda e: e.step)  # stable: events at one step keep their file order

    # variants
    variants: dict[str, dict[tuple[str, str], Any]] = {}
    variant_where: dict[str, str] = {}
    vnode = data.get("variants", {})
    if not isinstance(vnode, dict):
        problems.append(
            Problem("variants", f'expected an object of name: {{"component.variable": value}}, got {_kind(vnode)}')
        )
        vnode = {}
    for vname, overrides in vnode.items():
        w = _key("variants", vname)
        if not re.match(r"^[A-Za-z0-9_.-]+$", vname):
            problems.append(
                Problem(w, f"variant name {vname!r} must be usable as a file name (letters, digits, _ . -)")
            )
            continue
        if len(vname) > MAX_VARIANT_NAME:
            problems.append(
                Problem(
                    w, f"variant name of {len(vname)} characters; expected at most {MAX_VARIANT_NAME} (it names files)"
                )
            )
            continue
        vals = _values(overrides, w, problems)
        variants[vname] = {}
        variant_where[vname] = w
        for ref, v in vals.items():
            r = _split_ref(ref, _key(w, ref), problems, known)
            if r:
                variants[vname][r] = v

    # recording
    record: list[str] | str = ALL_OUTPUTS
    output = Path("results") / path.stem
    rnode = data.get("recording", {})
    if _check_keys(rnode, "recording", _RECORDING_KEYS, set(), problems):
        if "variables" in rnode:
            rv = rnode["variables"]
            if rv == ALL_OUTPUTS:
                record = ALL_OUTPUTS
            elif isinstance(rv, list) and all(isinstance(x, str) for x in rv):
                record = []
                for j, ref in enumerate(rv):
                    if ref == ALL_OUTPUTS:
                        record.append(ref)
                    elif _split_ref(ref, _key("recording.variables", j), problems, known):
                        record.append(ref)
            else:
                problems.append(
                    Problem(
                        "recording.variables",
                        f'expected "{ALL_OUTPUTS}" or a list of "component.variable", got {_kind(rv)}',
                    )
                )
        if "output" in rnode:
            if not isinstance(rnode["output"], str) or not rnode["output"]:
                problems.append(
                    Problem("recording.output", f"expected a folder path (a string), got {_kind(rnode['output'])}")
                )
            elif "\0" in rnode["output"]:
                problems.append(Problem("recording.output", "expected a folder path, got a string with a NUL byte"))
            else:
                output = Path(rnode["output"])

    # metrics
    set_point = None
    mnode = data.get("metrics", {})
    if _check_keys(mnode, "metrics", _METRICS_KEYS, set(), problems) and "set_point" in mnode:
        if _split_ref(mnode["set_point"], "metrics.set_point", problems, known):
            set_point = mnode["set_point"]

    return Scenario(
        path=path,
        name=path.stem,
        description=description,
        components=components,
        connections=connections,
        start_time=t0,
        stop_time=stop,
        step=h,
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
    ), problems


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
    variables = {}
    for v in md.modelVariables:
        unit = v.unit or (
            v.declaredType.unit if v.declaredType is not None and getattr(v.declaredType, "unit", None) else None
        )
        key = units.get(unit) or (_our_unit_key(unit) if unit else None) or ((("?", unit),), 1.0, 0.0) if unit else None
        variables[v.name] = Variable(v.name, v.causality, v.variability, v.type, unit, key, v.start)
    return Interface(source, variables, fmu_path=fmu_path)


def interface_from_model(model_cls: type, source: str) -> Interface:
    """Interface of a pure :class:`~fmus.common.component.Component` class, numbered as the FMU wrapper does."""
    types = {bool: "Boolean", int: "Integer", float: "Real", str: "String"}
    variables = {}
    for f in dataclasses.fields(model_cls.Parameters):
        t = types.get(type(f.default), "Real")
        unit = f.metadata.get("unit") or None if t == "Real" else None
        variables[f.name] = Variable(
            f.name,
            "parameter",
            "fixed",
            t,  # parameters are fixed (fmus.common.slave)
            unit,
            _our_unit_key(unit) if unit else None,
            f.default,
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
    from fmpy import read_model_description

    interfaces: dict[str, Interface] = {}
    problems: list[Problem] = []
    for name, c in scn.components.items():
        if c.model is not None:
            try:
                cls = import_model(c.model)
                for attr in ("Parameters", "INPUTS", "OUTPUTS"):
                    getattr(cls, attr)
            except Exception as exc:  # noqa: BLE001 - any import failure is the scenario's problem
                problems.append(Problem(_key(c.where, "model"), f"cannot import {c.model!r}: {exc}"))
                continue
            except SystemExit as exc:  # a module that is a program (e.g. a __main__) exits when imported
                problems.append(
                    Problem(
                        _key(c.where, "model"),
                        f"cannot import {c.model!r}: the module exited (SystemExit: {exc.code!r}) on import",
                    )
                )
                continue
            try:
                interfaces[name] = interface_from_model(cls, c.model)
            except Exception as exc:  # noqa: BLE001 - e.g. Parameters that is not a dataclass
                problems.append(
                    Problem(
                        _key(c.where, "model"),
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
                        _key(c.where, "fmu"),
                        f"{str(path)!r} has a NUL byte; expected an .fmu path"
                        if "\0" in str(path)
                        else f"{path} is not a regular file"
                        if path.exists()
                        else f"FMU file not found: {path}",
                    )
                )
                continue
        try:
            md = read_model_description(str(path), validate=False)
        except Exception as exc:  # noqa: BLE001 - a broken archive or XML is the scenario's problem
            problems.append(Problem(_key(c.where, "fmu"), f"cannot read the model description of {path}: {exc}"))
            continue
        if md.coSimulation is None:
            problems.append(Problem(_key(c.where, "fmu"), f"{path} is not a co-simulation FMU"))
            continue
        if not md.fmiVersion.startswith("2."):
            problems.append(Problem(_key(c.where, "fmu"), f"{path} is FMI {md.fmiVersion}; only FMI 2.0 is supported"))
            continue
        interfaces[name] = interface_from_model_description(md, str(path), fmu_path=path)
    return interfaces, problems


# -- pass 2: meaning ----------------------------------------------------------------------------------
_PY_TYPE = {"Real": (int, float), "Integer": (int,), "Enumeration": (int,), "Boolean": (bool,), "String": (str,)}


def _value_ok(var: Variable, value: Any) -> bool:
    if isinstance(value, bool) and var.type != "Boolean":
        return False
    return isinstance(value, _PY_TYPE.get(var.type, ()))


def _lookup(
    interfaces: dict[str, Interface], comp: str, var: str, where: str, problems: list[Problem]
) -> Variable | None:
    if comp not in interfaces:
        return None  # unknown or unreadable component: reported where it is defined
    v = interfaces[comp].variables.get(var)
    if v is None:
        near = [n for n in interfaces[comp].variables if n.lower() == var.lower()]
        hint = f" (did you mean {near[0]!r}?)" if near else ""
        problems.append(Problem(where, f"component {comp!r} has no variable {var!r}{hint}"))
    return v


def check_interfaces(scn: Scenario, interfaces: dict[str, Interface]) -> list[Problem]:
    """The meaning pass: every rule of ``docs/master.md`` checked against the components' interfaces."""
    problems: list[Problem] = []
    connected: dict[tuple[str, str], str] = {}
    for cn in scn.connections:
        src = _lookup(interfaces, cn.src_comp, cn.src_var, _key(cn.where, "from"), problems)
        dst = _lookup(interfaces, cn.dst_comp, cn.dst_var, _key(cn.where, "to"), problems)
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
        if src.causality != "output":
            problems.append(
                Problem(
                    cn.where,
                    f"{cn.src_comp}.{cn.src_var} is not an output (causality {src.causality}); a connection goes from "
                    "an output",
                )
            )
        if dst.causality != "input":
            problems.append(
                Problem(
                    cn.where,
                    f"{cn.dst_comp}.{cn.dst_var} is not an input (causality {dst.causality}); a connection goes to an "
                    "input",
                )
            )
        if src.type != "Real" or dst.type != "Real":
            problems.append(
                Problem(
                    cn.where,
                    f"only Real variables can be connected: {cn.src_comp}.{cn.src_var} is {src.type}, "
                    f"{cn.dst_comp}.{cn.dst_var} is {dst.type}",
                )
            )
        elif src.unit_key != dst.unit_key:
            problems.append(
                Problem(
                    cn.where,
                    f"units differ: {cn.src_comp}.{cn.src_var} [{src.unit or 'none'}] -> {cn.dst_comp}.{cn.dst_var} "
                    f"[{dst.unit or 'none'}] (connections do not convert units)",
                )
            )
        if cn.src_comp == cn.dst_comp:
            problems.append(Problem(cn.where, f"connects component {cn.src_comp!r} to itself"))

    def settable_start(comp: str, var: str, value: Any, where: str) -> None:
        v = _lookup(interfaces, comp, var, where, problems)
        if v is None:
            return
        if v.causality not in ("parameter", "input") or v.variability == "constant":
            problems.append(
                Problem(
                    where,
                    f"{comp}.{var} cannot be given a start value (causality {v.causality}, variability "
                    f"{v.variability}); only parameters and inputs can",
                )
            )
        elif (comp, var) in connected:
            problems.append(
                Problem(
                    where,
                    f"{comp}.{var} is a connected input: its connection sets it, a start value would be overwritten",
                )
            )
        elif not _value_ok(v, value):
            problems.append(Problem(where, f"{comp}.{var} is {v.type}, got {_kind(value)} {value!r}"))

    for name, c in scn.components.items():
        for var, value in c.start.items():
            settable_start(name, var, value, _key(_key(c.where, "start"), var))
    for vname, overrides in scn.variants.items():
        for (comp, var), value in overrides.items():
            settable_start(comp, var, value, _key(scn.variant_where[vname], f"{comp}.{var}"))
    for ev in scn.events:
        for comp, var, value in ev.sets:
            where = _key(_key(ev.where, "set"), f"{comp}.{var}")
            v = _lookup(interfaces, comp, var, where, problems)
            if v is None:
                continue
            if ev.step == 0:
                settable_start(comp, var, value, where)  # an event at the start time is a start value
            elif not (v.causality == "input" or (v.causality == "parameter" and v.variability == "tunable")):
                problems.append(
                    Problem(
                        where,
                        f"{comp}.{var} cannot be set during the run (causality {v.causality}, variability "
                        f"{v.variability}); only inputs and tunable parameters can",
                    )
                )
            elif (comp, var) in connected:
                problems.append(
                    Problem(
                        where,
                        f"{comp}.{var} is a connected input: its connection would overwrite the event's value at the "
                        "next step",
                    )
                )
            elif not _value_ok(v, value):
                problems.append(Problem(where, f"{comp}.{var} is {v.type}, got {_kind(value)} {value!r}"))
    if isinstance(scn.record, list):
        for j, ref in enumerate(scn.record):
            if ref == ALL_OUTPUTS:
                continue
            comp, _, var = ref.partition(".")
            v = _lookup(interfaces, comp, var, _key("recording.variables", j), problems)
            if v is not None and v.type not in RECORDABLE_TYPES:
                problems.append(
                    Problem(
                        _key("recording.variables", j),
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


def our_model_class(component: str) -> type:
    """The pure model class of one of :data:`OUR_COMPONENTS`: ``fmus.<component>.model:<FMU model name>Model``."""
    from fmus.build import COMPONENTS

    return import_model(f"fmus.{component}.model:{COMPONENTS[component]}Model")


def our_build_of(fmu: Path | None) -> str | None:
    """Which of :data:`OUR_COMPONENTS` an FMU file is a build of, if it was built from the sources here as they are now.

    Such a file (a copy of ``build/fmus/FishController.fmu``, or the one inside an exported SSP archive) runs
    the very model :func:`our_model_class` returns, so its parameter values can be checked the same way;
    a build of other sources (another version) checks them itself at initialization.
    """
    if fmu is None:
        return None
    import zipfile

    from fmus.build import BUILD_INFO, PACKAGE_DIR, source_digest

    try:
        with zipfile.ZipFile(fmu) as z:
            info = json.loads(z.read(f"resources/{BUILD_INFO}"))
    except (OSError, KeyError, ValueError, zipfile.BadZipFile):
        return None
    component = info.get("component") if isinstance(info, dict) else None
    if component not in OUR_COMPONENTS or info.get("source_digest") != source_digest(PACKAGE_DIR / component):
        return None
    return component


def _parameter_value(f: dataclasses.Field, value: Any) -> tuple[bool, Any]:
    """``(fits, value)``: a scenario value as the FMU would receive it for parameter field ``f``."""
    kind = type(f.default)
    if kind in (float, int):
        if isinstance(value, bool) or not isinstance(value, (int, float) if kind is float else int):
            return False, value
        return True, kind(value)  # a JSON integer for a Real parameter arrives as a float (fmi2SetReal)
    return isinstance(value, kind), value


_FIELD_PREFIX = re.compile(r"^([A-Za-z_][A-Za-z0-9_]*):")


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
                (var, value, _key(scn.variant_where[vname], f"{comp}.{var}"))
            )
    t0_sets_of: dict[str, list[tuple[str, Any, str]]] = {}
    for ev in scn.events:
        if ev.step == 0:
            for comp, var, value in ev.sets:
                t0_sets_of.setdefault(comp, []).append((var, value, _key(_key(ev.where, "set"), f"{comp}.{var}")))
    position = {v: i for i, v in enumerate(variants)}
    built: dict[tuple, str | None] = {}  # (class, parameter values, step) -> failure message or None
    for name, c in scn.components.items():
        if c.model is not None:
            cls = interfaces[name].model_cls if name in interfaces else None
        elif c.fmu in OUR_COMPONENTS:
            try:
                cls = our_model_class(c.fmu)
            except Exception as exc:  # noqa: BLE001 - our own package should import; say so if not
                problems.append(Problem(_key(c.where, "fmu"), f"cannot import the model of {c.fmu!r}: {exc}"))
                continue
        elif name in interfaces and (ours := our_build_of(interfaces[name].fmu_path)):
            cls = our_model_class(ours)  # an FMU file of ours, e.g. inside an SSP archive
        else:
            continue  # a third-party FMU checks its own parameters at initialization
        if cls is None:
            continue  # the import failure is reported by load_interfaces
        fields = {f.name: f for f in dataclasses.fields(cls.Parameters)}
        found: dict[tuple[str, str], list[str | None]] = {}  # (where, what) -> variants it occurs in
        variant_entries: set[str] = set()
        mentioning = overrides_of.get(name, {})
        others = len(variants) - len(mentioning)  # the variants without an override of this component
        groups = list(mentioning.items()) + ([(_OTHER_VARIANTS, [])] if others else [])
        start = [(var, value, _key(_key(c.where, "start"), var)) for var, value in c.start.items()]
        t0 = t0_sets_of.get(name, [])
        h = scn.step * c.step_multiple if scn.step else None  # the component's communication step [s]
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
    scn, problems = _parse(path, data)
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
            raise ScenarioError(scn.source, problems + [Problem(where, what)])
    interfaces, more = load_interfaces(scn, fmu_dir, build)
    problems += more + check_interfaces(scn, interfaces) + check_parameters(scn, interfaces)
    if problems:
        raise ScenarioError(scn.source, problems)
    return scn, interfaces


def recorded_columns(scn: Scenario, interfaces: dict[str, Interface]) -> list[tuple[str, str]]:
    """The recorded ``(component, variable)`` pairs in column order (``time`` comes first, not listed).

    ``"all outputs"`` means every Real, Integer, Enumeration and Boolean output of every component, in the
    scenario's component order and each component's model-description order.
    """
    entries = [ALL_OUTPUTS] if scn.record == ALL_OUTPUTS else scn.record
    cols: list[tuple[str, str]] = []
    for ref in entries:
        if ref == ALL_OUTPUTS:
            for name in scn.components:
                for v in interfaces[name].variables.values():
                    if v.causality == "output" and v.type in RECORDABLE_TYPES:
                        cols.append((name, v.name))
        else:
            comp, _, var = ref.partition(".")
            cols.append((comp, var))
    seen: set = set()
    return [c for c in cols if not (c in seen or seen.add(c))]


def derive_order(components: list[str], connections: list[Connection]) -> tuple[list[str], list[Connection]]:
    """A Gauss-Seidel order from the connection graph, and the connections that lag by a step in it.

    Kahn's topological sort; components ready together are taken in the scenario's order. When every
    remaining component waits for another (a cycle), the one with the fewest distinct unplaced sources is
    placed next (ties: scenario order), which breaks the cycle at its inputs from those sources.
    """
    sources = {c: set() for c in components}
    for cn in connections:
        if cn.src_comp != cn.dst_comp and cn.src_comp in sources and cn.dst_comp in sources:
            sources[cn.dst_comp].add(cn.src_comp)
    placed: list[str] = []
    remaining = list(components)
    while remaining:
        ready = [c for c in remaining if not (sources[c] - set(placed))]
        pick = ready[0] if ready else min(remaining, key=lambda c: (len(sources[c] - set(placed)), remaining.index(c)))
        placed.append(pick)
        remaining.remove(pick)
    pos = {c: i for i, c in enumerate(placed)}
    lagging = [cn for cn in connections if pos[cn.src_comp] >= pos[cn.dst_comp]]
    return placed, lagging
