"""The rules every input of the project is read by: one JSON reader, one error type, and the checks of a start
value, shared by the scenario loader (:mod:`cosim.inputs.scenario`), the sweep (:mod:`cosim.studies.sweep`) and every
other
reader of JSON (point files, tables, summaries), so the same fault gets the same line wherever it is found.

- :func:`read_json`: a regular file of at most :data:`MAX_FILE_BYTES`, nesting of at most :data:`MAX_DEPTH`
  levels (scanned before the decoder, which recurses per level), UTF-8 JSON; :func:`document_problems` then
  finds keys given twice, integers beyond float64 and more than :data:`MAX_VALUES` values, without
  recursion; :func:`read_document` is both, for readers that have no other problems to report beside them.
- :class:`Problem` and :class:`ScenarioError`: one line per problem, naming the file and the JSON path.
- :func:`kind`, :func:`did_you_mean`, :func:`start_value_problem` (may a variable take a start value, of this
  type?) and :func:`value_ok`.

Limits and messages: docs/reliability.md.
"""

from __future__ import annotations

import difflib
import json
import math
import os
import re
import stat
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable, TextIO

#: Nesting levels of a document (a scenario needs 4, a sweep 5).
MAX_DEPTH = 32
#: Size of a JSON file the project reads [bytes]: the shipped scenarios and sweeps are about 2 kB.
MAX_FILE_BYTES = 16 * 2**20
#: Values (objects, lists, scalars) in a document: the shipped ones have about 100.
MAX_VALUES = 10**6

_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")


def _pow10(n: int) -> str:
    return f"10^{round(math.log10(n))}"


_CONTROL = re.compile(r"[\x00-\x1f\x7f]")


# -- problems -----------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Problem:
    """One thing wrong with a scenario: where (JSON path) and what; ``source`` names the file when it is not the
    scenario's own (a base scenario it extends)."""

    where: str
    what: str
    source: str = ""


class ScenarioError(ValueError):
    """A scenario is invalid; ``problems`` lists every problem found, ``str()`` gives one line each."""

    def __init__(self, source: str, problems: list[Problem]):
        self.source, self.problems = source, list(problems)
        super().__init__("\n".join(self.lines()))

    def lines(self) -> list[str]:
        # a control character from the file (a newline in a path, a terminal escape) never breaks the line
        return [
            one_line(
                f"{p.source or self.source}: {p.where}: {p.what}" if p.where else f"{p.source or self.source}: {p.what}"
            )
            for p in self.problems
        ]


def one_line(text: str) -> str:
    """``text`` with every control character shown as an escape (``\\n``, ``\\x1b``), so it prints as one line."""
    return _CONTROL.sub(lambda m: repr(m.group())[1:-1], text)


def key_path(path: str, key: str | int) -> str:
    """The JSON path of ``key`` (an object key or a list index) below ``path``, as the messages name places."""
    if isinstance(key, int):
        return f"{path}[{key}]"
    if _NAME.match(key):
        return f"{path}.{key}" if path else key
    return f"{path}[{json.dumps(key)}]"


def kind(value: Any) -> str:
    return {
        dict: "an object",
        list: "a list",
        str: "a string",
        bool: "true/false",
        type(None): "null",
        int: "a number",
        float: "a number",
    }.get(dict if isinstance(value, dict) else type(value), type(value).__name__)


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


def read_json(path: str | Path, what: str = "scenario file") -> Any:
    """The parsed content of a JSON file the project reads (``what`` names its kind in messages: "scenario
    file", "sweep file", ...); raises ``FileNotFoundError``, or a one-problem :class:`ScenarioError` for what
    cannot be read or parsed: not a regular file, over :data:`MAX_FILE_BYTES`, nested over :data:`MAX_DEPTH`
    levels, not UTF-8, not JSON. Keys given twice and long integers are kept for :func:`document_problems`."""
    path = Path(path)
    src = str(path)
    try:
        # opened without blocking (a FIFO would wait for a writer), then checked on the open file itself, and
        # read to one byte past the limit at most: a file that grows or is swapped meanwhile is still bounded
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | os.O_CLOEXEC)
        try:
            st = os.fstat(fd)
            regular = stat.S_ISREG(st.st_mode)
            raw = b""
            if regular:
                with open(fd, "rb", closefd=False) as f:
                    raw = f.read(MAX_FILE_BYTES + 1)
        finally:
            os.close(fd)
        size = max(st.st_size, len(raw))
        text = raw.decode("utf-8") if regular and size <= MAX_FILE_BYTES else ""
    except FileNotFoundError:
        raise FileNotFoundError(f"{what} not found: {src}") from None
    except (OSError, ValueError) as exc:  # ValueError: a NUL byte in the path; UnicodeDecodeError
        raise ScenarioError(src, [Problem("", f"cannot read: {exc}")]) from None
    if not regular:
        raise ScenarioError(src, [Problem("", "cannot read: not a regular file")])
    if size > MAX_FILE_BYTES:
        raise ScenarioError(
            src, [Problem("", f"cannot read: {size} bytes; a {what} is at most {MAX_FILE_BYTES // 2**20} MiB")]
        )
    return parse_json(text, src)


def parse_json(text: str, src: str) -> Any:
    """``text`` parsed as :func:`read_json` parses a file's content (``src`` names it in messages)."""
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


def document_problems(data: Any) -> tuple[list[Problem], bool]:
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
                        key_path(_trail_path(trail), k),
                        f"key {k!r} given more than once; each key at most "
                        "once (JSON readers disagree on which value counts)",
                    )
                )
            children = []
            for k, v in node.items():
                if not isinstance(k, str):
                    problems.append(
                        Problem(
                            _trail_path(trail) or "(top level)", f"expected string keys, got {kind(k)} key {k!r}"[:200]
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
        where = key_path(where, k)
    return where


def _fits_float(n: int) -> bool:
    try:
        float(n)
    except OverflowError:
        return False
    return True


def read_document(path: str | Path, what: str) -> Any:
    """:func:`read_json` and :func:`document_problems` together: the content, or a :class:`ScenarioError` with
    every problem of the document (for readers with no problems of their own to report beside them)."""
    data = read_json(path, what)
    problems, _ = document_problems(data)
    if problems:
        raise ScenarioError(str(path), problems)
    return data


def report_input_error(exc: Exception, stream: TextIO) -> int:
    """For a command line: print a missing file, a bad scenario or an FMU that did not build as ``error:``
    lines (one per problem) on ``stream``; return the exit status (2 bad input, 1 a build failure)."""
    lines = exc.lines() if isinstance(exc, ScenarioError) else [one_line(str(exc))]
    for line in lines:
        print(f"error: {line}", file=stream)
    return 2 if isinstance(exc, (FileNotFoundError, ScenarioError)) else 1


# -- names and values -------------------------------------------------------------------------------------
def close_names(name: str, names: Iterable[str], n: int = 3) -> list[str]:
    """The names most like ``name`` (a slip of case first, then a typo: a swap, a letter too many or few)."""
    names = list(names)
    same = [c for c in names if c.lower() == name.lower() and c != name]
    if same or len(name) > 200:  # no typo is that long; difflib's cost grows with the product of the lengths
        return same[:n]
    # difflib's ratio 2M / (len(a) + len(b)) >= 0.6 needs the shorter at least 3/7 of the longer: skip the rest
    near = [c for c in names if 2 * min(len(c), len(name)) >= 0.6 * (len(c) + len(name))]
    return difflib.get_close_matches(name, near, n=n, cutoff=0.6)


def did_you_mean(name: str, names: Iterable[str], n: int = 3) -> str:
    """``"; did you mean 'a', 'b' or 'c'?"`` for the names closest to ``name``, or ``""`` if none is close."""
    close = [repr(c) for c in close_names(name, names, n)]
    if not close:
        return ""
    return f"; did you mean {close[0] if len(close) == 1 else ', '.join(close[:-1]) + ' or ' + close[-1]}?"


_PY_TYPE = {"Real": (int, float), "Integer": (int,), "Enumeration": (int,), "Boolean": (bool,), "String": (str,)}


def value_ok(fmi_type: str, value: Any) -> bool:
    """Whether ``value`` (from JSON) is a value of the FMI type ``fmi_type`` (true/false only for Boolean)."""
    if isinstance(value, bool) and fmi_type != "Boolean":
        return False
    return isinstance(value, _PY_TYPE.get(fmi_type, ()))


def value_problem(comp: str, var: Any, name: str, value: Any) -> str | None:
    """What is wrong with ``value`` (from JSON) as a value of ``comp.name`` (``var`` has ``type`` and ``items``,
    the item names and integers of a switch), or None. A switch takes one of its items, by name (as scenarios
    give it) or by its integer."""
    items = getattr(var, "items", ())
    if items and not isinstance(value, bool) and isinstance(value, (str, int)):
        if value in (dict(items) if isinstance(value, str) else dict(items).values()):
            return None
        return f"{comp}.{name}: expected one of {', '.join(n for n, _ in items)}, got {value!r}"
    if not value_ok(var.type, value):
        return f"{comp}.{name} is {var.type}, got {kind(value)} {value!r}"
    return None


def takes_start_value(causality: str, variability: str) -> bool:
    """Whether a variable may be given a start value: a parameter or an input that is not a constant."""
    return causality in ("parameter", "input") and variability != "constant"


def start_value_problem(comp: str, var: Any, name: str, value: Any, connected: bool) -> str | None:
    """What is wrong with ``value`` as the start value of ``comp.name`` (``var`` has ``causality``,
    ``variability``, ``type`` and ``items``), or None. The scenario's ``start`` and variants, its events at the start
    time and a sweep's axes are all checked by this."""
    if not takes_start_value(var.causality, var.variability):
        return (
            f"{comp}.{name} cannot be given a start value (causality {var.causality}, variability "
            f"{var.variability}); only parameters and inputs can"
        )
    if connected:
        return f"{comp}.{name} is a connected input: its connection sets it, a start value would be overwritten"
    return value_problem(comp, var, name, value)


def unknown_variable(comp: str, name: str, variables: Iterable[str]) -> str:
    """The message for a variable that ``comp`` does not have, with the closest names."""
    return f"component {comp!r} has no variable {name!r}{did_you_mean(name, variables)}"
