"""Sentences about data that carry the claim they make, so that the claim can be checked against the data again.

A report's sentence that names a maximum, a trend, a sign or a comparison is a claim about its tables. The
generators here take a model's tables (the nested dict of ``tables.json``) and places in it, and return a
:class:`Phrase`: the text, and the :class:`Claim` objects it asserts. A claim keeps *where* its numbers are
(:data:`Ref` paths into the tables) and *what* it asserts about them, so :func:`check` re-reads the numbers from
any tables (the committed ones, or a changed copy) and names every sentence that no longer follows from them.

Phrases compose: :func:`fill` puts phrases into a template (the report's text, kept as data) and
:func:`sentences` attaches each finished sentence to its claims, so that a failing check quotes it.

Claims (``Claim.kind``): ``quote`` (a number as printed), ``argmax`` / ``argmin`` (where a series peaks, among
its valid points), ``trend`` (the runs of rising and falling values along the axis, with where they break),
``sign`` (of one number), ``exceeds`` (one number above another, or not), ``within`` (a series' range inside a
bound), ``count`` (how many of a series' points satisfy a condition), ``equals`` (one value, e.g. a criterion's
yes or no), ``tally`` (how many places hold a value, e.g. a verdict), ``span`` (a series' smallest and largest
values as printed), ``agrees`` (a number against the paper's by :func:`agrees`), ``extreme`` (a series'
largest or smallest value as printed), ``total`` (a series' sum as printed), ``finding`` (whether a series
peaks at a value or has a trend).
"""

from __future__ import annotations

import math
import string
from dataclasses import dataclass, field, replace
from typing import Any, Callable

#: A place in a model's tables: the keys and list indices from the top, e.g. ``("street", "0.4", 3, "spread")``.
Ref = tuple[Any, ...]


def get(tables: dict, ref: Ref) -> Any:
    """The value at ``ref`` in ``tables``; None where the path does not exist."""
    node: Any = tables
    for key in ref:
        try:
            node = node[key]
        except (KeyError, IndexError, TypeError):
            return None
    return node


def _num(value: Any) -> float | None:
    return float(value) if isinstance(value, (int, float)) and not isinstance(value, bool) else None


@dataclass(frozen=True)
class Series:
    """Numbers along an axis, each by its place in the tables.

    ``axis`` names the axis in the text (e.g. ``"K1"``); ``x`` and ``y`` are the places of the axis values and
    of the measure (``x`` empty: the points' order); ``valid`` the places of a boolean per point (e.g. the speed
    held): only points where it is true count (all count when empty); ``scale`` multiplies ``y`` for the text (100
    for per cent); ``absolute``: the points are the magnitudes; ``over``: the places of a divisor per point (the
    points are then the ratios y / over).
    """

    axis: str
    x: tuple[Ref, ...]
    y: tuple[Ref, ...]
    valid: tuple[Ref, ...] = ()
    scale: float = 1.0
    absolute: bool = False
    over: tuple[Ref, ...] = ()

    def points(self, tables: dict) -> list[tuple[float, float]]:
        """(x, scale * y) of the valid points with numbers, in axis order."""
        flags = [get(tables, r) is True for r in self.valid] if self.valid else [True] * len(self.y)
        xs = [_num(get(tables, r)) for r in self.x] if self.x else [float(i) for i in range(len(self.y))]
        out = []
        divisors = [_num(get(tables, r)) for r in self.over] if self.over else [1.0] * len(self.y)
        for x, ry, ok, d in zip(xs, self.y, flags, divisors, strict=True):
            y = _num(get(tables, ry))
            y = y / d if y is not None and d else None
            if ok and x is not None and y is not None:
                out.append((x, self.scale * (abs(y) if self.absolute else y)))
        return sorted(out)


def curve(
    ref: Ref, axis: str, n: int, measure: str = "efficiency_positive", held_only: bool = True, scale: float = 100.0
) -> Series:
    """The :class:`Series` of a parameter study's curve at ``ref`` (a dict with ``values``, ``measure`` and
    ``held`` lists of ``n`` points), valid where the speed is held (every point if not ``held_only``); in per
    cent by default."""
    return Series(
        axis,
        tuple(ref + ("values", i) for i in range(n)),
        tuple(ref + (measure, i) for i in range(n)),
        tuple(ref + ("held", i) for i in range(n)) if held_only else (),
        scale,
    )


def rows_series(ref: Ref, n: int, x: Ref, y: Ref, axis: str, valid: Ref | None = None, scale: float = 1.0) -> Series:
    """The :class:`Series` over a list of ``n`` rows at ``ref``: ``x``, ``y`` (and ``valid``) are paths inside
    each row."""
    return Series(
        axis,
        tuple(ref + (i,) + x for i in range(n)),
        tuple(ref + (i,) + y for i in range(n)),
        tuple(ref + (i,) + valid for i in range(n)) if valid else (),
        scale,
    )


@dataclass(frozen=True)
class Claim:
    """What one sentence asserts about the tables: ``kind`` (a key of :data:`CHECKS`), the places it reads
    (``refs``, or a ``series``), the asserted outcome ``expect``, and the sentence that says it."""

    kind: str
    expect: Any
    refs: tuple[Ref, ...] = ()
    series: Series | None = None
    sentence: str = ""


@dataclass(frozen=True)
class Phrase:
    """Text and the claims it makes."""

    text: str
    claims: tuple[Claim, ...] = field(default=())

    def __str__(self) -> str:
        return self.text


# -- what each kind of claim asserts --------------------------------------------------------------------
def _check_quote(c: Claim, tables: dict) -> str | None:
    spec, scale = c.expect[1], c.expect[2]
    value = _num(get(tables, c.refs[0]))
    have = "-" if value is None else spec.format(scale * value)
    return None if have == c.expect[0] else f"quotes {c.expect[0]}, the tables give {have}"


def _extremum(c: Claim, tables: dict, pick: Callable) -> str | None:
    pts = c.series.points(tables)
    if not pts:
        return "no valid point"
    best = pick(y for _, y in pts)
    at = [x for x, y in pts if y == best]
    return None if c.expect in at else f"at {c.series.axis} = {c.expect:g}, the tables' is at {at[0]:g}"


def runs(points: list[tuple[float, float]]) -> tuple[tuple[str, float, float], ...]:
    """The monotonic runs of a series: (``"rises"`` | ``"falls"`` | ``"flat"``, first x, last x) in axis
    order, consecutive equal steps merged."""
    out: list[list] = []
    for (x0, y0), (x1, y1) in zip(points, points[1:], strict=False):
        way = "rises" if y1 > y0 else "falls" if y1 < y0 else "flat"
        if out and out[-1][0] == way:
            out[-1][2] = x1
        else:
            out.append([way, x0, x1])
    return tuple(tuple(r) for r in out)


def _check_trend(c: Claim, tables: dict) -> str | None:
    want, decimals = c.expect
    have = runs(_rounded(c.series.points(tables), decimals))
    return None if have == want else f"trend {_runs_text(want)}, the tables' is {_runs_text(have)}"


def _rounded(points: list[tuple[float, float]], decimals: int | None) -> list[tuple[float, float]]:
    return points if decimals is None else [(x, round(y, decimals)) for x, y in points]


def _runs_text(rs) -> str:
    return ", ".join(f"{w} {a:g}-{b:g}" for w, a, b in rs) or "none"


def _check_sign(c: Claim, tables: dict) -> str | None:
    value = _num(get(tables, c.refs[0]))
    have = None if value is None else (value > 0) - (value < 0)
    return None if have == c.expect else f"sign {c.expect:+d}, the tables give {value}"


def _check_exceeds(c: Claim, tables: dict) -> str | None:
    a, b = (_num(get(tables, r)) for r in c.refs)
    if a is None or b is None:
        return "a number is missing"
    return None if (abs(a) > b) == c.expect else f"|{a:.4g}| > {b:.4g} is {abs(a) > b}, the text says {c.expect}"


def _check_within(c: Claim, tables: dict) -> str | None:
    ys = [y for _, y in c.series.points(tables)]
    span = max(ys) - min(ys) if ys else math.inf
    return None if span <= c.expect else f"range {span:.4g} exceeds {c.expect:g}"


def _check_count(c: Claim, tables: dict) -> str | None:
    test, want = c.expect
    have = sum(1 for _, y in c.series.points(tables) if CONDITIONS[test](y))
    return None if have == want else f"{want} points {test}, the tables have {have}"


def _check_span(c: Claim, tables: dict) -> str | None:
    ys = [y for _, y in c.series.points(tables)]
    spec = c.expect[2]
    have = (spec.format(min(ys)), spec.format(max(ys))) if ys else ("-", "-")
    return None if have == c.expect[:2] else f"{c.expect[0]}-{c.expect[1]}, the tables give {have[0]}-{have[1]}"


def _check_agrees(c: Claim, tables: dict) -> str | None:
    paper, scale, factor, said = c.expect
    value = _num(get(tables, c.refs[0]))
    have = value is not None and agrees(scale * value, paper, factor)
    return None if have == said else f"agrees with {paper:g} is {have}, the text says {said}"


def agrees(value: float, paper: float, factor: float) -> bool:
    """The agreement rule of a side-by-side table: the same sign and within ``factor`` of the paper's value."""
    return value * paper > 0 and 1 / factor <= value / paper <= factor


def _check_extreme(c: Claim, tables: dict) -> str | None:
    said, which, spec = c.expect
    ys = [y for _, y in c.series.points(tables)]
    have = spec.format((max if which == "max" else min)(ys)) if ys else "-"
    return None if have == said else f"{which} {said}, the tables give {have}"


def _check_total(c: Claim, tables: dict) -> str | None:
    said, spec = c.expect
    have = spec.format(sum(y for _, y in c.series.points(tables)))
    return None if have == said else f"total {said}, the tables give {have}"


def finding(tables: dict, s: Series, what: str, at: Any, decimals: int | None = None) -> bool:
    """Whether ``s`` shows a finding: ``what`` = ``"argmax"`` / ``"argmin"`` with ``at`` the axis value of its
    extremum, or ``"trend"`` with ``at`` = ``"rises"`` / ``"falls"`` over every point."""
    pts = s.points(tables)
    if not pts:
        return False
    if what == "trend":
        rs = runs(_rounded(pts, decimals))
        return len(rs) == 1 and rs[0][0] == at
    best = (max if what == "argmax" else min)(y for _, y in pts)
    return any(x == at for x, y in pts if y == best)


def _check_finding(c: Claim, tables: dict) -> str | None:
    what, at, decimals, said = c.expect
    have = finding(tables, c.series, what, at, decimals)
    return None if have == said else f"{what} {at} is {have}, the text says {said}"


def _check_equals(c: Claim, tables: dict) -> str | None:
    have = get(tables, c.refs[0])
    return None if have == c.expect else f"{c.expect!r}, the tables give {have!r}"


def _check_tally(c: Claim, tables: dict) -> str | None:
    value, want = c.expect
    have = sum(1 for r in c.refs if get(tables, r) == value)
    return None if have == want else f"{want} of {len(c.refs)} are {value!r}, the tables have {have}"


#: Conditions a ``count`` claim may name.
CONDITIONS: dict[str, Callable[[float], bool]] = {
    "positive": lambda y: y > 0,
    "negative": lambda y: y < 0,
    "1 or more": lambda y: y >= 1.0,  # e.g. a half-step change in per cent at or above the rule's 1 % bar
}

CHECKS: dict[str, Callable[[Claim, dict], str | None]] = {
    "quote": _check_quote,
    "argmax": lambda c, t: _extremum(c, t, max),
    "argmin": lambda c, t: _extremum(c, t, min),
    "trend": _check_trend,
    "sign": _check_sign,
    "exceeds": _check_exceeds,
    "within": _check_within,
    "count": _check_count,
    "equals": _check_equals,
    "span": _check_span,
    "agrees": _check_agrees,
    "extreme": _check_extreme,
    "total": _check_total,
    "finding": _check_finding,
    "tally": _check_tally,
}


def check(claims: list[Claim] | tuple[Claim, ...], tables: dict) -> list[str]:
    """Every claim that ``tables`` contradict, as ``"<sentence>": <what is wrong>``; empty if all hold."""
    out = []
    for c in claims:
        problem = CHECKS[c.kind](c, tables)
        if problem:
            out.append(f"{c.sentence or '(no sentence)'!r}: {c.kind}: {problem}")
    return out


# -- generators -----------------------------------------------------------------------------------------
def number(tables: dict, ref: Ref, spec: str = "{:g}", scale: float = 1.0) -> Phrase:
    """A number of the tables as printed (``spec``), claiming it rounds so."""
    value = _num(get(tables, ref))
    text = "-" if value is None else spec.format(scale * value)
    return Phrase(text, (Claim("quote", (text, spec, scale), (ref,)),))


def extremum(tables: dict, s: Series, which: str = "max", spec: str = "{:.3f}", unit: str = "") -> Phrase:
    """``"at <axis> = x (y)"``: where the valid points of ``s`` are largest (``which="max"``) or smallest."""
    pts = s.points(tables)
    x, y = (max if which == "max" else min)(pts, key=lambda p: p[1])
    i = next(i for i, r in enumerate(s.x) if _num(get(tables, r)) == x)
    quoted = number(tables, s.y[i], spec, s.scale)
    return Phrase(f"{s.axis} = {x:g} ({quoted.text}{unit})", (Claim("arg" + which, x, series=s),) + quoted.claims)


def trend(tables: dict, s: Series, spec: str = "{:.3f}", unit: str = "", decimals: int | None = None) -> Phrase:
    """How ``s`` changes along its axis: ``"rises with K1 from a at 2.5 to b at 40"``, or, where it is not
    monotonic, each run with where it breaks (``"rises from ... to ..., then falls to ..."``). With
    ``decimals``, values equal to that many decimals count as equal (a step below the printed digits is flat)."""
    pts = s.points(tables)
    rs = runs(_rounded(pts, decimals))
    ys = dict(pts)
    claim = Claim("trend", (rs, decimals), series=s)

    def at(x: float) -> str:
        return f"{spec.format(ys[x])}{unit} at {s.axis} = {x:g}"

    if not rs:
        return Phrase(f"has a single valid point ({at(pts[0][0])})" if pts else "has no valid point", (claim,))
    verb = {"rises": "rises", "falls": "falls", "flat": "is flat"}
    if len(rs) == 1:
        return Phrase(f"{verb[rs[0][0]]} with {s.axis} from {at(rs[0][1])} to {at(rs[0][2])}", (claim,))
    parts = [f"{verb[rs[0][0]]} from {at(rs[0][1])} to {at(rs[0][2])}"]
    parts += [f"{verb[w]} to {at(b)}" for w, _, b in rs[1:]]
    return Phrase(f"is not monotonic in {s.axis}: it " + ", then ".join(parts), (claim,))


def sign_word(tables: dict, ref: Ref, words: tuple[str, str, str] = ("less", "the same", "more")) -> Phrase:
    """One of ``words`` by the sign of the number at ``ref`` (negative, zero, positive)."""
    value = _num(get(tables, ref))
    s = 0 if value is None else (value > 0) - (value < 0)
    return Phrase(words[s + 1], (Claim("sign", s, (ref,)),))


def compare(tables: dict, diff: Ref, bound: Ref, words: tuple[str, str] = ("within", "above")) -> Phrase:
    """``words[1]`` if |diff| exceeds ``bound``, else ``words[0]``: e.g. a difference against a spread."""
    a, b = _num(get(tables, diff)), _num(get(tables, bound))
    above = a is not None and b is not None and abs(a) > b
    return Phrase(words[above], (Claim("exceeds", above, (diff, bound)),))


def within(tables: dict, s: Series, decimals: int = 2) -> Phrase:
    """``"within <bound>"``: the range (largest minus smallest) of the valid points of ``s``, rounded up to
    ``decimals``, so that the claim (range <= the printed bound) holds."""
    ys = [y for _, y in s.points(tables)]
    span = max(ys) - min(ys) if ys else 0.0
    bound = math.ceil(round(span * 10**decimals, 9)) / 10**decimals
    return Phrase(f"within {bound:.{decimals}f}", (Claim("within", bound, series=s),))


def count(tables: dict, s: Series, condition: str) -> Phrase:
    """How many valid points of ``s`` satisfy ``condition`` (a key of :data:`CONDITIONS`)."""
    n = sum(1 for _, y in s.points(tables) if CONDITIONS[condition](y))
    return Phrase(str(n), (Claim("count", (condition, n), series=s),))


def span(tables: dict, s: Series, spec: str = "{:.2f}", sep: str = "-") -> Phrase:
    """``"lo-hi"`` (``sep`` between): the smallest and the largest of the valid points of ``s`` as printed."""
    ys = [y for _, y in s.points(tables)]
    lo, hi = (spec.format(min(ys)), spec.format(max(ys))) if ys else ("-", "-")
    return Phrase(f"{lo}{sep}{hi}", (Claim("span", (lo, hi, spec), series=s),))


def agreement(
    tables: dict, ref: Ref, paper: float, scale: float = 1.0, factor: float = 1.5, words=("no", "yes")
) -> Phrase:
    """``words[1]`` if the number at ``ref`` (times ``scale``) agrees with the paper's value by :func:`agrees`."""
    value = _num(get(tables, ref))
    said = value is not None and agrees(scale * value, paper, factor)
    return Phrase(words[said], (Claim("agrees", (paper, scale, factor, said), (ref,)),))


def extreme(tables: dict, s: Series, which: str = "max", spec: str = "{:.2f}") -> Phrase:
    """The largest (``which="max"``) or smallest valid value of ``s`` as printed."""
    ys = [y for _, y in s.points(tables)]
    said = spec.format((max if which == "max" else min)(ys)) if ys else "-"
    return Phrase(said, (Claim("extreme", (said, which, spec), series=s),))


def total(tables: dict, s: Series, spec: str = "{:g}") -> Phrase:
    """The sum of the valid values of ``s`` as printed (e.g. a count over several table cells)."""
    said = spec.format(sum(y for _, y in s.points(tables)))
    return Phrase(said, (Claim("total", (said, spec), series=s),))


def shows(tables: dict, series: list[Series], what: str, at: Any, decimals: int | None = None) -> Phrase:
    """``"n of m"``: how many of the series (those with valid points) show a :func:`finding`."""
    live = [s for s in series if s.points(tables)]
    said = [finding(tables, s, what, at, decimals) for s in live]
    claims = tuple(Claim("finding", (what, at, decimals, ok), series=s) for s, ok in zip(live, said, strict=True))
    return Phrase(f"{sum(said)} of {len(live)}", claims)


def flag(tables: dict, ref: Ref, words: tuple[str, str] = ("no", "yes")) -> Phrase:
    """``words[1]`` if the value at ``ref`` is true, else ``words[0]`` (e.g. a criterion of a rule)."""
    value = get(tables, ref)
    return Phrase(words[bool(value)], (Claim("equals", value, (ref,)),))


def tally(tables: dict, refs: tuple[Ref, ...], value: Any) -> Phrase:
    """How many of the places ``refs`` hold ``value`` (e.g. how many verdicts are "VMM better")."""
    n = sum(1 for r in refs if get(tables, r) == value)
    return Phrase(str(n), (Claim("tally", (value, n), tuple(refs)),))


def text(value: str) -> Phrase:
    """Text that asserts nothing about the data."""
    return Phrase(value)


def fill(template: str, **parts: Phrase | str) -> Phrase:
    """The template (``str.format`` fields) with each field's phrase; the claims of all of them."""
    names = [f for _, f, _, _ in string.Formatter().parse(template) if f]
    missing = sorted(set(names) - set(parts))
    if missing:
        raise KeyError(f"template {template[:40]!r}...: no phrase for {missing}")
    phrases = {k: v if isinstance(v, Phrase) else Phrase(v) for k, v in parts.items()}
    claims = tuple(c for k in dict.fromkeys(names) for c in phrases[k].claims)
    return Phrase(template.format(**{k: p.text for k, p in phrases.items()}), claims)


def sentences(*phrases: Phrase, sep: str = " ") -> Phrase:
    """Phrases joined into one text; each claim records the phrase (the sentence) it is made in, unless it already
    names one (phrases that are themselves joined sentences)."""
    claims = tuple(c if c.sentence else replace(c, sentence=p.text) for p in phrases for c in p.claims)
    return Phrase(sep.join(p.text for p in phrases), claims)
