"""Parameter sweeps: ``python -m cosim.sweep SWEEP.json [options]``.

A sweep file names a base scenario, axes over component start values (grids, lists, and ``zip`` groups of
axes that vary together), the variants to run and the metrics to collect (docs/sweep.md). Every point of the
axes' product is the base scenario with the point's values, run through :func:`cosim.simulation.master.run_scenario`
from a cold start, serially or on a ``dask.distributed`` cluster. Each point's summary lands in
``<out>/points/<id>.json`` as soon as it finishes, so a rerun skips finished points and an interrupted sweep
resumes; ``<out>/results.csv`` holds one row per point, variant and set-point segment, and the figures show
each metric against each axis.

:func:`run_sweep` is the importable API; :func:`main` is a thin CLI over it. Exit status: 0 every point ran;
1 a point failed (the others land; the table says which and why); 2 the sweep file (or its base scenario,
or the command line) is invalid; 130 interrupted, 143 terminated (the finished points stay on disk).
"""

from __future__ import annotations

import argparse
import asyncio
import concurrent.futures
import contextlib
import copy
import csv
import functools
import hashlib
import io
import itertools
import json
import math
import os
import re
import shutil
import signal
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

from ..analysis.report import git_commit, write_json
from ..console.cli import Parser, Terminated, command, exit_status, stop_on_signals
from ..inputs.rules import (
    Problem,
    ScenarioError,
    did_you_mean,
    document_problems,
    key_path,
    one_line,
    read_json,
    report_input_error,
    start_value_problem,
    takes_start_value,
    unknown_variable,
)
from ..inputs.rules import kind as _kind
from ..stepping.folder_lock import FolderBusy, hold, releasing
from ..stepping.recorder import os_reason
from . import sweep_guards
from .sweep_guards import (  # noqa: F401 - re-exported: the limits and errors of a sweep's API
    CONNECT_TIMEOUT,
    MAX_POINTS,
    SweepStopped,
    cluster_lost,
    points_problem,
    quiet_dask_logs,
    scheduler_problem,
)

#: Axis keys that are not ``<component>.<variable>`` start values.
SCENARIO_AXIS, EVENTS_AXIS = "scenario", "events"
#: Top-level keys of a sweep file.
SWEEP_KEYS = ("description", "scenario", "axes", "variants", "time", "events", "metrics", "output")
#: Per-variant numbers of a run (not per segment) that can be collected as metrics.
RUN_METRICS = ("steps", "end_time", "wall_time_s", "us_per_step")
#: Statuses of a variant's run that count as finished without failure (as the master's ``Outcome.ok``).
OK_STATUSES = ("ok", "terminated")
#: Keys of a scenario that do not change its results, left out of a point's id.
_UNHASHED = ("description",)


# -- the sweep file ------------------------------------------------------------------------------------
@dataclass
class Axis:
    """One axis of the product: a single key, or the keys of a ``zip`` group, with one tuple per position."""

    keys: tuple[str, ...]
    values: list[tuple[Any, ...]]
    where: str


@dataclass
class Sweep:
    """A structurally valid sweep (pass 1); scenario paths are absolute."""

    source: str
    folder: Path
    description: str
    scenario: Path | None  # the base scenario, unless ``scenario`` is an axis
    axes: list[Axis]
    variants: list[str] | None  # None: every variant of the base scenario
    stop: float | None  # [s] overrides time.stop
    events: list | None  # overrides the base scenario's events (e.g. [] to hold one set speed)
    metrics: list[str]
    output: Path | None = None
    keys: list[str] = field(default_factory=list)  # every axis key, in column order

    def bases(self) -> list[Path]:
        """The base scenario files, in axis order."""
        for axis in self.axes:
            if SCENARIO_AXIS in axis.keys:
                j = axis.keys.index(SCENARIO_AXIS)
                return list(dict.fromkeys(Path(v[j]) for v in axis.values))
        return [self.scenario]


def metric_names() -> list[str]:
    """Every name a sweep can collect: the per-segment metrics of :func:`cosim.analysis.metrics.compute_metrics` (read
    from what it returns, so a new metric is collectable without a change here) and :data:`RUN_METRICS`."""
    import numpy as np

    from ..analysis.metrics import compute_metrics

    seg = compute_metrics({"time": np.array([0.0, 1.0])}, [{"start": 0.0, "stop": 1.0, "v_ref": 0.0}])["segments"][0]
    not_metrics = ("start", "stop", "v_ref", "window", "reasons")  # the segment itself, and what is not a number
    return [k for k in seg if k not in not_metrics] + list(RUN_METRICS)


def _is_number(x: Any) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool)


class _Unbuilt(int):
    """The number of values of a grid axis too long to build (more than the sweep's points allow)."""


def _axis_values(
    spec: Any, where: str, key: str, problems: list[Problem], limit: int = MAX_POINTS
) -> list[Any] | _Unbuilt | None:
    """The values of one axis: a non-empty list, or ``{"start", "stop", "num"}`` (evenly spaced, both ends);
    only the number of values of a grid of more than ``limit``."""
    if isinstance(spec, list):
        if not spec:
            problems.append(Problem(where, "expected at least one value, got an empty list"))
            return None
        bad = [j for j, v in enumerate(spec) if not _value_shape_ok(key, v)]
        if bad:
            j = bad[0]
            problems.append(Problem(key_path(where, j), f"expected {_value_kind(key)}, got {json.dumps(spec[j])}"))
            return None
        return list(spec)
    if isinstance(spec, dict):
        if key in (SCENARIO_AXIS, EVENTS_AXIS):
            problems.append(Problem(where, f"expected a list of {_value_kind(key)}s"))
            return None
        unknown = [k for k in spec if k not in ("start", "stop", "num")]
        for k in unknown:
            problems.append(
                Problem(
                    key_path(where, k),
                    f"unknown key{did_you_mean(k, ('start', 'stop', 'num'))} "
                    '(a grid is {"start": a, "stop": b, "num": n})',
                )
            )
        missing = [k for k in ("start", "stop", "num") if k not in spec]
        if missing:
            problems.append(Problem(where, f"a grid needs start, stop and num; missing {', '.join(missing)}"))
        if unknown or missing:
            return None
        a, b, n = spec["start"], spec["stop"], spec["num"]
        ok = True
        for k, v in (("start", a), ("stop", b)):
            if not _is_number(v) or not math.isfinite(v):
                problems.append(Problem(key_path(where, k), f"expected a finite number, got {json.dumps(v)}"))
                ok = False
        if not isinstance(n, int) or isinstance(n, bool) or n < 1:
            problems.append(
                Problem(key_path(where, "num"), f"expected a whole number of values >= 1, got {json.dumps(n)}")
            )
            ok = False
        if not ok:
            return None
        if n > limit:  # the sweep is refused with its size: never build the values
            return _Unbuilt(n)
        if n == 1:
            return [float(a)]
        # a + k (b - a) / (n - 1), with the end exact: the values (and the points' ids) do not depend on numpy
        return [float(a) + k * (float(b) - float(a)) / (n - 1) if k < n - 1 else float(b) for k in range(n)]
    problems.append(
        Problem(where, f'expected a list of values or a grid {{"start", "stop", "num"}}, got {_kind(spec)}')
    )
    return None


def _value_kind(key: str) -> str:
    return {SCENARIO_AXIS: "a scenario file path", EVENTS_AXIS: "an events list"}.get(
        key, "a number, string or true/false"
    )


def _value_shape_ok(key: str, v: Any) -> bool:
    if key == SCENARIO_AXIS:
        return isinstance(v, str) and bool(v)
    if key == EVENTS_AXIS:
        return isinstance(v, list)
    return isinstance(v, (str, bool)) or (_is_number(v) and math.isfinite(v))


def _axis_key_problem(key: str) -> str | None:
    if key in (SCENARIO_AXIS, EVENTS_AXIS):
        return None
    comp, dot, var = key.partition(".")
    if not dot or not comp or not var:
        return f'expected <component>.<variable> (e.g. "controller.K1"), "{SCENARIO_AXIS}", "{EVENTS_AXIS}" or "zip"'
    return None


def count_points(sweep: Sweep) -> int:
    """The number of distinct points of a checked sweep (:func:`check`), computed from its axes without
    enumerating their product: each axis counts its distinct values (an events list without the events at
    or after the sweep's stop time, which never happen)."""

    def canonical(key: str, value: Any) -> Any:
        if not isinstance(value, (list, dict)):
            return (type(value).__name__, value)  # True and 1 are equal in Python, not as start values
        if key == EVENTS_AXIS and sweep.stop is not None and isinstance(value, list):
            value = [e for e in value if not _after(e, sweep.stop)]
        return json.dumps(value, sort_keys=True)

    return math.prod(
        len({tuple(canonical(k, x) for k, x in zip(a.keys, v, strict=True)) for v in a.values}) for a in sweep.axes
    )


def _read_axes(data: dict, problems: list[Problem], max_points: int) -> tuple[list[Axis], list[str], list[int]]:
    """The sweep's axes (each one key, or a zip group of keys that vary together), the keys in order and each
    axis's number of values (built or not: a range too large to build is counted, not built)."""
    axes: list[Axis] = []
    keys: list[str] = []
    sizes: list[int] = []  # each axis's number of values, in order, built or not
    raw_axes = data.get("axes", {})
    if not isinstance(raw_axes, dict):
        problems.append(Problem("axes", f"expected an object of axes, got {_kind(raw_axes)}"))
        raw_axes = {}

    def add(key: str, where: str) -> bool:
        problem = _axis_key_problem(key)
        if problem:
            problems.append(Problem(where, problem))
            return False
        if key in keys:
            problems.append(Problem(where, f"{key} is already an axis; each key varies along one axis only"))
            return False
        keys.append(key)
        return True

    for key, spec in raw_axes.items():
        where = key_path("axes", key)
        if key == "zip":
            groups = spec if isinstance(spec, list) else [spec]
            for g, group in enumerate(groups):
                gwhere = key_path(where, g) if isinstance(spec, list) else where
                if not isinstance(group, dict) or not group:
                    problems.append(
                        Problem(
                            gwhere,
                            "expected an object of axes that vary together, "
                            'e.g. {"controller.v_ref": [0.3, 0.4], "flowfield.y_centre": [0.1, 0.2]}, '
                            f"got {_kind(group)}",
                        )
                    )
                    continue
                _zip_group(group, gwhere, add, problems, max_points, axes, sizes)
            continue
        if not add(key, where):
            continue
        vals = _axis_values(spec, where, key, problems, max_points)
        if isinstance(vals, _Unbuilt):
            sizes.append(int(vals))
        elif vals is not None:
            axes.append(Axis((key,), [(v,) for v in vals], where))
            sizes.append(len(vals))
    return axes, keys, sizes


def _zip_group(
    group: dict, gwhere: str, add, problems: list[Problem], max_points: int, axes: list, sizes: list
) -> None:
    """One zip group's axis (its keys' values side by side) onto ``axes`` and its size onto ``sizes``."""
    columns, lengths = [], {}
    for k, s in group.items():
        kw = key_path(gwhere, k)
        if not add(k, kw):
            continue
        vals = _axis_values(s, kw, k, problems, max_points)
        if isinstance(vals, _Unbuilt):
            lengths[k] = int(vals)
        elif vals is not None:
            columns.append((k, vals))
            lengths[k] = len(vals)
    if len(set(lengths.values())) > 1:
        problems.append(
            Problem(
                gwhere,
                "the axes of a zip group need the same number of values, got "
                + ", ".join(f"{k}: {n}" for k, n in lengths.items()),
            )
        )
    elif columns and len(columns) == len(group):
        axes.append(Axis(tuple(k for k, _ in columns), list(zip(*(v for _, v in columns), strict=True)), gwhere))
        sizes.append(len(axes[-1].values))
    elif lengths:
        sizes.append(max(lengths.values()))


def _read_scenario(data: dict, keys: list[str], axes: list[Axis], folder: Path, problems: list[Problem]) -> Path | None:
    """The base scenario's path (or None if it is an axis), relative to the sweep file as the axis's paths."""
    scenario = None
    if "scenario" in data:
        if SCENARIO_AXIS in keys:
            problems.append(Problem("scenario", "given both here and as an axis; keep one"))
        elif not isinstance(data["scenario"], str) or not data["scenario"]:
            problems.append(
                Problem(
                    "scenario",
                    f"expected the base scenario's path (relative to the sweep file), got {_kind(data['scenario'])}",
                )
            )
        else:
            scenario = (folder / data["scenario"]).resolve()
    elif SCENARIO_AXIS not in keys:
        problems.append(Problem("", "missing key 'scenario': the base scenario's path, relative to the sweep file"))
    for axis in axes:  # scenario paths in an axis are relative to the sweep file too
        if SCENARIO_AXIS in axis.keys:
            j = axis.keys.index(SCENARIO_AXIS)
            axis.values = [v[:j] + (str((folder / v[j]).resolve()),) + v[j + 1 :] for v in axis.values]

    return scenario


def _read_variants(data: dict, problems: list[Problem]) -> list[str] | None:
    """The variants each point runs (None: all of the scenario's)."""
    variants = data.get("variants")
    if variants is not None and (
        not isinstance(variants, list) or not variants or not all(isinstance(v, str) for v in variants)
    ):
        problems.append(Problem("variants", f"expected a non-empty list of variant names, got {json.dumps(variants)}"))
        variants = None
    elif variants is not None and len(set(variants)) < len(variants):
        problems.append(Problem("variants", "a variant is named more than once; each runs once per point"))

    return variants


def _read_stop(data: dict, problems: list[Problem]) -> float | None:
    """The stop time [s] the sweep gives its runs (``time.stop``, the only time key it overrides), or None."""
    stop = None
    t = data.get("time")
    if t is not None:
        if not isinstance(t, dict):
            problems.append(Problem("time", f'expected an object such as {{"stop": 10.0}}, got {_kind(t)}'))
        else:
            for k in t:
                if k != "stop":
                    problems.append(
                        Problem(
                            key_path("time", k),
                            f"unknown key{did_you_mean(k, ('stop',))}; a sweep overrides only time.stop",
                        )
                    )
            if "stop" in t:
                if not _is_number(t["stop"]) or not math.isfinite(t["stop"]) or t["stop"] <= 0:
                    problems.append(
                        Problem("time.stop", f"expected a positive stop time [s], got {json.dumps(t['stop'])}")
                    )
                else:
                    stop = float(t["stop"])

    return stop


def _read_metrics(data: dict, problems: list[Problem]) -> list[str]:
    """The metrics of the results table, each a known one, once."""
    metrics = data.get("metrics")
    known = metric_names()
    if not isinstance(metrics, list) or not metrics or not all(isinstance(m, str) for m in metrics):
        problems.append(
            Problem(
                "metrics",
                f'expected a non-empty list of metric names (e.g. ["mean_speed", '
                f'"efficiency_positive"]), got {json.dumps(metrics)}',
            )
        )
        metrics = []
    for j, m in enumerate(metrics):
        if m not in known:
            problems.append(
                Problem(
                    key_path("metrics", j), f"unknown metric {m!r}{did_you_mean(m, known)} (docs/metrics.md lists them)"
                )
            )
    if len(set(metrics)) < len(metrics):
        problems.append(Problem("metrics", "a metric is named more than once"))

    return metrics


def load_sweep(source: str | Path | dict, folder: Path | None = None, max_points: int = MAX_POINTS) -> Sweep:
    """Read and structurally validate a sweep (pass 1).

    Parameters
    ----------
    source : str, Path or dict
        The sweep file, or its content already parsed (then relative paths are resolved against ``folder``,
        default the current directory).
    max_points : int
        The most points the sweep may have (the product of its axes' lengths, computed without enumerating
        them); a larger sweep is refused with its size.

    Raises
    ------
    FileNotFoundError
        The file does not exist.
    ScenarioError
        With every structural problem, each at its JSON path.
    """
    if isinstance(source, dict):
        data, name, folder = source, "<sweep>", Path(folder or Path.cwd()).resolve()
    else:
        path = Path(source)
        data, name, folder = read_json(path, "sweep file"), str(path), path.resolve().parent
    # the scenario's document rules (keys given twice, integers beyond float64, nesting, values that are not
    # JSON): reported with the other problems, or alone for what the reading below cannot survive
    problems, fatal = document_problems(data)
    if fatal:
        raise ScenarioError(name, problems)
    if not isinstance(data, dict):
        raise ScenarioError(name, [Problem("", f"expected a JSON object, got {_kind(data)}")])
    for k in data:
        if k not in SWEEP_KEYS:
            problems.append(
                Problem(
                    key_path("", k), f"unknown key{did_you_mean(k, SWEEP_KEYS)} (a sweep has {', '.join(SWEEP_KEYS)})"
                )
            )
    description = data.get("description", "")
    if not isinstance(description, str):
        problems.append(Problem("description", f"expected a string, got {_kind(description)}"))
        description = ""

    axes, keys, sizes = _read_axes(data, problems, max_points)
    size_problem = points_problem(sizes, max_points)
    if size_problem:
        problems.append(size_problem)

    scenario = _read_scenario(data, keys, axes, folder, problems)

    variants = _read_variants(data, problems)
    stop = _read_stop(data, problems)

    events = data.get("events")
    if events is not None and not isinstance(events, list):
        problems.append(Problem("events", f"expected a list of events (or [] for none), got {_kind(events)}"))
        events = None
    if events is not None and EVENTS_AXIS in keys:
        problems.append(Problem("events", "given both here and as an axis; keep one"))

    metrics = _read_metrics(data, problems)

    output = data.get("output")
    if output is not None and (not isinstance(output, str) or not output):
        problems.append(Problem("output", f"expected a folder path, got {_kind(output)}"))
        output = None
    if problems:
        raise ScenarioError(name, problems)
    return Sweep(
        name,
        folder,
        description,
        scenario,
        axes,
        variants,
        stop,
        events,
        metrics,
        Path(output) if output else None,
        keys,
    )


# -- points ---------------------------------------------------------------------------------------------
@dataclass
class Point:
    """One point of the sweep: its axis values, the scenario it runs and its id."""

    id: str
    values: dict[str, Any]  # axis key -> value, in axis order
    scenario: Path
    data: dict  # the scenario content with the point's values applied
    code: dict = field(default_factory=dict)  # what computes it (cosim.studies.codekey.code_key)


def point_id(data: dict, code: str | None = None) -> str:
    """A stable id of a point: a hash of the scenario content it runs (the base with the point's values) and
    of the key of the code that computes it (:func:`cosim.studies.codekey.code_key`).

    JSON with sorted keys and Python's shortest float repr: the same content run by the same code gives the
    same id on every machine and run; a changed model, table or metric gives another id, so the point runs
    again. Keys that do not change results (:data:`_UNHASHED`) are left out.
    """
    kept = {k: v for k, v in data.items() if k not in _UNHASHED}
    text = json.dumps(kept, sort_keys=True, separators=(",", ":"), allow_nan=False)
    if code is not None:
        text += "\n" + code
    return hashlib.sha256(text.encode("utf-8")).hexdigest()[:16]


def apply_point(base: dict, values: dict[str, Any], stop: float | None = None, events: list | None = None) -> dict:
    """The base scenario's content with a point's values: ``<component>.<variable>`` as the start value (and
    in every variant that sets the same variable: the axis value is what the table reports for every
    variant), ``events`` replacing the events, and the sweep's stop time (events at or after it are left
    out: they would never happen)."""
    data = copy.deepcopy(base)
    if events is not None:
        data["events"] = copy.deepcopy(events)
    for key, value in values.items():
        if key == SCENARIO_AXIS:
            continue
        if key == EVENTS_AXIS:
            data["events"] = copy.deepcopy(value)
            continue
        comp, _, var = key.partition(".")
        spec = data["components"][comp]
        spec["start"] = dict(spec.get("start") or {}, **{var: value})
        for overrides in (data.get("variants") or {}).values():
            if isinstance(overrides, dict) and key in overrides:
                overrides[key] = value
    if stop is not None:
        data.setdefault("time", {})["stop"] = stop
        if isinstance(data.get("events"), list):  # never reached, as with the master's --stop
            data["events"] = [e for e in data["events"] if not _after(e, stop)]
    return data


def _after(event: Any, stop: float) -> bool:
    return isinstance(event, dict) and _is_number(event.get("time")) and event["time"] >= stop


def expand(sweep: Sweep, bases: dict[Path, dict]) -> list[Point]:
    """Every point of the axes' product, the first axis varying slowest."""
    from .codekey import code_key

    points = []
    memo: dict = {}  # the components' digests, computed once per sweep
    for combo in itertools.product(*(a.values for a in sweep.axes)):
        values: dict[str, Any] = {}
        for axis, vals in zip(sweep.axes, combo, strict=True):
            values.update(zip(axis.keys, vals, strict=True))
        scenario = Path(values[SCENARIO_AXIS]) if SCENARIO_AXIS in values else sweep.scenario
        data = apply_point(bases[scenario], values, sweep.stop, sweep.events)
        code = code_key(data, Path(scenario).parent, memo)
        points.append(Point(point_id(data, code["key"]), values, scenario, data, code))
    return points


# -- pass 2: against the base scenarios and the components' interfaces --------------------------------
def check(sweep: Sweep, fmu_dir: Path | None = None) -> tuple[dict[Path, dict], dict[Path, list[str]]]:
    """Validate each base scenario (with the sweep's stop time and events) and every axis key and value
    against its components; return the bases' content and their variants' names.

    Values are checked for their type here; their range (a negative time constant, say) is the model's to
    judge, per point: such a point fails with the model's message and the others run.

    Raises
    ------
    FileNotFoundError, ScenarioError
        A missing or invalid base scenario (its problems, at their place in it), or problems of the sweep.
    """
    from ..inputs.scenario import scenario_document, validate

    problems: list[Problem] = []
    bases: dict[Path, dict] = {}
    variants: dict[Path, list[str]] = {}
    reals: set[str] = set()
    where_of = {k: a.where if len(a.keys) == 1 else key_path(a.where, k) for a in sweep.axes for k in a.keys}
    values_of = {k: [v[a.keys.index(k)] for v in a.values] for a in sweep.axes for k in a.keys}
    for base in sweep.bases():
        if not os.path.lexists(base):  # a folder, a FIFO: the scenario reader's "not a regular file"
            where = where_of.get(SCENARIO_AXIS, "scenario")
            raise ScenarioError(sweep.source, [Problem(where, f"no such scenario file {str(base)!r}")])
        if base.suffix.lower() == ".ssp":
            raise ScenarioError(
                sweep.source,
                [
                    Problem(
                        where_of.get(SCENARIO_AXIS, "scenario"),
                        f"{base.name}: a sweep runs a JSON scenario, not an SSP archive",
                    )
                ],
            )
        # with its base scenarios ("extends") merged in: a point's content, and so its id, includes theirs
        data = scenario_document(base)
        if not isinstance(data, dict):
            raise ScenarioError(str(base), [Problem("", f"expected a JSON object, got {_kind(data)}")])
        bases[base] = data
        probe = apply_point(data, {}, sweep.stop, sweep.events)
        with tempfile.TemporaryDirectory(prefix="sweep-check-") as tmp:
            scn, interfaces = validate(base, fmu_dir=fmu_dir, data=probe, out=Path(tmp))
        variants[base] = list(scn.variants) or ["default"]
        connected = {(c.dst_comp, c.dst_var) for c in scn.connections}
        label = base.name
        for key in sweep.keys:
            if key in (SCENARIO_AXIS, EVENTS_AXIS):
                continue
            where = where_of[key]
            comp, _, var = key.partition(".")
            if comp not in interfaces:
                problems.append(
                    Problem(
                        where,
                        f"no component {comp!r} in {label}{did_you_mean(comp, interfaces)} "
                        f"(it has {', '.join(interfaces)})",
                    )
                )
                continue
            v = interfaces[comp].variables.get(var)
            if v is None:
                problems.append(Problem(where, unknown_variable(comp, var, interfaces[comp].variables)))
                continue
            # the scenario's rule for a start value, value by value; the base named when there are several
            in_base = f" (in {label})" if len(sweep.bases()) > 1 else ""
            settable = takes_start_value(v.causality, v.variability) and (comp, var) not in connected
            for j, value in enumerate(values_of[key]):
                problem = start_value_problem(comp, v, var, value, (comp, var) in connected)
                if problem:  # a wrong type at its value, the others at the axis
                    problems.append(Problem(key_path(where, j) if settable else where, problem + in_base))
                    break
            if v.type == "Real":
                reals.add(key)
        for name in sweep.variants or []:
            if name not in variants[base]:
                problems.append(
                    Problem(
                        "variants",
                        f"{label} has no variant {name!r}{did_you_mean(name, variants[base])} "
                        f"(it has {', '.join(variants[base])})",
                    )
                )
        if EVENTS_AXIS in sweep.keys:  # each events list is checked as the base's events
            problems += _events_problems(base, data, values_of[EVENTS_AXIS], where_of[EVENTS_AXIS], sweep, fmu_dir)
    if problems:
        raise ScenarioError(sweep.source, problems)
    for axis in sweep.axes:  # 8 and 8.0 are one value of a Real: one point id, one way in the table
        axis.values = [
            tuple(float(x) if k in reals else x for k, x in zip(axis.keys, v, strict=True)) for v in axis.values
        ]
    return bases, variants


_EVENT_AT = re.compile(r"events\[(\d+)\](.*)", re.DOTALL)


def _events_problems(
    base: Path, data: dict, lists: list, where: str, sweep: Sweep, fmu_dir: Path | None
) -> list[Problem]:
    """The problems of the values of an events axis, each at its list and event: all lists are validated as the
    base's events in one validation (one per list took 0.1 s each: 10^5 lists, hours), each problem mapped back
    to the list and the event it came from. Events at or after the sweep's stop time are left out, as in a run."""
    from ..inputs.scenario import validate

    merged, owner = [], []
    for j, events in enumerate(lists):
        for i, event in enumerate(events):
            if sweep.stop is None or not _after(event, sweep.stop):
                merged.append(event)
                owner.append((j, i))
    with tempfile.TemporaryDirectory(prefix="sweep-check-") as tmp:
        try:
            validate(base, fmu_dir=fmu_dir, data=apply_point(data, {EVENTS_AXIS: merged}, sweep.stop), out=Path(tmp))
        except ScenarioError as exc:
            found = []
            for p in exc.problems:
                m = _EVENT_AT.match(p.where)
                if m:
                    j, i = owner[int(m.group(1))]
                    found.append(Problem(key_path(where, j), f"events[{i}]{m.group(2)}: {p.what}"))
            return found
    return []


# -- one point: runs on a worker (or in this process) ---------------------------------------------------
def run_point(task: dict) -> dict:
    """Run one point and return its record (what ``<out>/points/<id>.json`` holds); never raises for a
    failed run.

    ``task``: ``{"id", "scenario" (path), "data" (scenario content), "variants" (names), "keep" (folder for
    the run's CSV and log files, or None: a temporary folder, removed)}``. Small on purpose: it travels to a
    worker with every point.
    """
    from ..simulation.master import run_scenario

    record: dict[str, Any] = {"id": task["id"], "status": "ok", "error": None, "segments": None, "variants": {}}
    keep = task.get("keep")
    out = Path(keep) if keep else Path(tempfile.mkdtemp(prefix=f"sweep-{task['id']}-"))
    t0 = time.perf_counter()
    try:
        with contextlib.redirect_stderr(io.StringIO()):  # the master's error lines: the record carries them
            extra = {"fmu_dir": Path(task["fmu_dir"])} if task.get("fmu_dir") else {}
            outcome = run_scenario(
                task["scenario"],
                out=out,
                variants=task["variants"],
                data=task["data"],
                plots=False,
                quiet=True,
                **extra,
            )
    except ScenarioError as exc:  # a value the model rejects (e.g. a negative time constant)
        record.update(status="invalid", error=one_line("; ".join(exc.lines())))
    except Exception as exc:  # a build failure, results that cannot be written, an unexpected error: this point only
        record.update(status="failed", error=one_line(f"{type(exc).__name__}: {exc}"))
    else:
        summary = outcome.summary
        record["segments"] = summary.get("segments")
        failures = []
        for vname, entry in summary["variants"].items():
            metrics = entry.get("metrics") or {}
            record["variants"][vname] = {
                "status": entry.get("status"),
                "error": entry.get("error"),
                "note": entry.get("note"),
                **{k: entry.get(k) for k in RUN_METRICS},
                "segments": metrics.get("segments"),  # not the per-period series: points stay small
            }
            if entry.get("status") not in OK_STATUSES:
                failures.append(f"variant {vname}: {entry.get('error') or entry.get('status')}")
        missing = [v for v in task["variants"] if v not in summary["variants"]]
        failures += [f"variant {v}: not run (an earlier variant's call timed out)" for v in missing]
        if failures:
            record.update(status="failed", error=one_line("; ".join(failures)))
    finally:
        if not keep:
            shutil.rmtree(out, ignore_errors=True)
    record["wall_time_s"] = time.perf_counter() - t0
    return record


# -- results ----------------------------------------------------------------------------------------------
@dataclass
class SweepResult:
    """What :func:`run_sweep` did and produced."""

    out_dir: Path
    rows: list[dict[str, Any]]  # results.csv's rows: axis values, variant, segment, v_ref, metrics, status, error
    columns: list[str]
    total: int  # points in the sweep
    ran: int  # points run now
    skipped: int  # points finished by an earlier run
    failed: int  # points that failed (now or earlier)
    results_csv: Path
    plots: list[Path] = field(default_factory=list)
    wall_time_s: float = 0.0

    @property
    def ok(self) -> bool:
        return self.failed == 0


def _cell(value: Any) -> Any:
    if value is None:
        return ""
    if isinstance(value, (list, dict)):
        return json.dumps(value, separators=(",", ":"))
    return value


def table_rows(
    sweep: Sweep, points: list[Point], records: dict[str, dict], variants: dict[Path, list[str]]
) -> tuple[list[str], list[dict[str, Any]]]:
    """results.csv: one row per point, variant and set-point segment (one row per variant for a point that
    produced no segments), for every point that has a record."""
    columns = ["point"] + sweep.keys + ["variant", "segment", "v_ref"] + sweep.metrics + ["status", "error"]
    rows = []
    for p in points:
        rec = records.get(p.id)
        if rec is None:
            continue
        axis_cells = {k: (Path(v).name if k == SCENARIO_AXIS else v) for k, v in p.values.items()}
        for vname in sweep.variants or variants[p.scenario]:
            entry = rec["variants"].get(vname)
            status = entry["status"] if entry else rec["status"]
            error = (entry.get("error") if entry else None) or (rec["error"] if status not in OK_STATUSES else None)
            segs = (entry or {}).get("segments") or [{}] * max(1, len(rec.get("segments") or []))
            plan = rec.get("segments") or [{}] * len(segs)
            for j, seg in enumerate(segs):
                row = {
                    "point": p.id,
                    **axis_cells,
                    "variant": vname,
                    "segment": j + 1 if rec.get("segments") else None,
                    "v_ref": (plan[j] if j < len(plan) else {}).get("v_ref"),
                    "status": status,
                    "error": error,
                }
                for m in sweep.metrics:
                    value = entry.get(m) if m in RUN_METRICS and entry else seg.get(m)
                    row[m] = value if status in OK_STATUSES else None  # a failed run's partial metrics would mislead
                rows.append(row)
    return columns, rows


def write_table(path: Path, columns: list[str], rows: list[dict[str, Any]]) -> None:
    """The tidy table as CSV (floats at full precision), written atomically: a failed write leaves the previous
    table, and no partial file beside it."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.partial")
    try:
        with open(tmp, "w", newline="", encoding="utf-8") as f:
            w = csv.writer(f)
            w.writerow(columns)
            for row in rows:
                w.writerow([_cell(row.get(c)) for c in columns])
        tmp.replace(path)
    except OSError:
        with contextlib.suppress(OSError):
            tmp.unlink(missing_ok=True)
        raise


# -- progress ---------------------------------------------------------------------------------------------
class SweepProgress:
    """Points done / total and failures on a stream: redrawn in place on a terminal, else a line per tenth."""

    def __init__(self, total: int, skipped: int, stream: TextIO, width: int = 30):
        self.total, self.done, self.failed, self.skipped = total, skipped, 0, skipped
        self.stream, self.width, self.tty = stream, width, stream.isatty() if hasattr(stream, "isatty") else False
        self._tenth = -1
        self.t0 = time.perf_counter()
        self._draw()

    def update(self, failed: bool) -> None:
        self.done += 1
        self.failed += bool(failed)
        self._draw()

    def _draw(self) -> None:
        frac = self.done / self.total if self.total else 1.0
        elapsed, ran = time.perf_counter() - self.t0, self.done - self.skipped
        # the points still to run at the mean time of those run so far (they differ little within a sweep)
        left = elapsed / ran * (self.total - self.done) if ran and self.done < self.total else None
        filled = int(round(frac * self.width))
        text = (
            f"sweep [{'#' * filled}{'.' * (self.width - filled)}] {self.done}/{self.total} points"
            + (f", {self.skipped} from an earlier run" if self.skipped else "")
            + (f", {self.failed} failed" if self.failed else "")
            + f", {elapsed:.0f} s"
            + (f", about {left:.0f} s left" if left is not None else "")
        )
        try:
            if self.tty:
                self.stream.write("\r" + text)
            elif int(frac * 10) != self._tenth:
                self._tenth = int(frac * 10)
                self.stream.write(text + "\n")
            self.stream.flush()
        except OSError:  # the terminal is gone: the sweep goes on
            pass

    def close(self) -> None:
        if self.tty:
            try:
                self.stream.write("\n")
                self.stream.flush()
            except OSError:
                pass


# -- the API ----------------------------------------------------------------------------------------------
def _claim(out_dir: Path, spec: Any, where: str) -> None:
    """Create the output folder and hold it (one writer per folder, docs/reliability.md), after the checks: an
    invalid sweep leaves no folder behind. ``where`` names the option or key that gave the folder."""
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
        try:  # one writer per folder: a second sweep (or a master run) there is refused (docs/reliability.md)
            hold(out_dir)
        except FolderBusy as exc:
            raise ScenarioError(spec.source, [Problem(where, str(exc))]) from None
        (out_dir / "points").mkdir(exist_ok=True)
    except OSError as exc:
        raise ScenarioError(spec.source, [Problem(where, f"{out_dir} cannot be created: {exc.strerror}")]) from None


def _pending(points: list, spec: Any, variants: dict, out_dir: Path, retry_failed: bool) -> tuple[dict, list]:
    """The records of the points already done in ``out_dir`` and the (point, variants to run) still to do:
    a point is done unless it failed (with ``retry_failed``) or variants were added to the sweep since."""
    records: dict[str, dict] = {}
    todo: list[tuple[Point, list[str]]] = []
    for p in _unique(points):
        wanted = spec.variants or variants[p.scenario]
        rec = _read_record(out_dir / "points" / f"{p.id}.json")
        if rec is not None and (rec["status"] == "ok" or not retry_failed):
            missing = [v for v in wanted if v not in rec["variants"]] if rec["status"] != "invalid" else []
            if not missing:
                records[p.id] = rec
                continue
            wanted = missing  # variants added to the sweep since: run only those, keep the others
            records[p.id] = rec
        todo.append((p, wanted))
    return records, todo


def _write_plan(out_dir: Path, spec: Any, sweep: Any, points: list) -> None:
    """``sweep.json``: the sweep's axes and every point's values, scenario and code key."""
    write_json(
        out_dir / "sweep.json",
        {
            "sweep": _shown(Path(spec.source), out_dir) if isinstance(sweep, (str, Path)) else None,
            "description": spec.description,
            "metrics": spec.metrics,
            "axes": spec.keys,
            "points": [
                {
                    "id": p.id,
                    "values": {k: (Path(v).name if k == SCENARIO_AXIS else v) for k, v in p.values.items()},
                    "scenario": _shown(p.scenario, out_dir),
                    "code": p.code.get("key"),
                }
                for p in points
            ],
        },
        indent=1,
    )


def _run_sweep(
    sweep: str | Path | dict,
    out: str | Path | None = None,
    workers: int = 2,
    scheduler: str | None = None,
    serial: bool = False,
    progress: bool = False,
    stream: TextIO | None = None,
    plots: bool = True,
    fmu_dir: Path | None = None,
    keep_runs: bool = False,
    retry_failed: bool = False,
    max_points: int = MAX_POINTS,
) -> SweepResult:
    """Run every point of a sweep that has no result yet, then write ``results.csv`` and the figures.

    Parameters
    ----------
    sweep : str, Path or dict
        The sweep file, or its content (relative paths then resolve against the current directory).
    out : str or Path, optional
        Output folder; default the sweep's ``output``, else ``results/<sweep file name>`` (``results/sweep``
        for a dict), relative to the current directory. The points already recorded there are not run again
        (``SweepResult.ran`` counts those that were): to time a sweep, give each run a fresh folder.
    workers : int
        Worker processes of the local ``dask.distributed`` cluster (one thread each).
    scheduler : str, optional
        Address of a running dask scheduler (``tcp://host:port``) to use instead of a local cluster; its
        workers need this package and the base scenarios' files at the same paths.
    serial : bool
        Run the points one after the other in this process, without dask.
    progress : bool
        Draw points done / total and failures on ``stream`` (default ``sys.stderr``).
    plots : bool
        Write the figures.
    fmu_dir : Path, optional
        Where our FMUs are built (default :func:`fmus.build.default_out_dir`).
    keep_runs : bool
        Keep each point's CSV and log files in ``<out>/runs/<id>/`` (a 30 s run of steady.json is about
        5 MB per variant); by default they are removed once the point's metrics are in its record.
    retry_failed : bool
        Run again the points whose earlier run failed (by default a finished point, failed or not, is skipped).
    max_points : int
        Refuse a sweep of more points (:data:`MAX_POINTS` by default; docs/reliability.md).

    Returns
    -------
    SweepResult

    Raises
    ------
    FileNotFoundError, ScenarioError
        A missing or invalid sweep or base scenario (nothing is run).
    """
    t_start = time.perf_counter()
    stream = stream or sys.stderr
    spec = load_sweep(sweep, max_points=max_points)
    default_out = Path("results") / (Path(sweep).stem if isinstance(sweep, (str, Path)) else "sweep")
    out_dir = Path(out) if out is not None else (spec.output or default_out)
    if workers is None or isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ScenarioError(spec.source, [Problem("--workers", f"expected a whole number >= 1, got {workers!r}")])
    if scheduler is not None and scheduler_problem(scheduler):
        raise ScenarioError(spec.source, [Problem("scheduler", scheduler_problem(scheduler))])
    bases, variants = check(spec, fmu_dir)
    points = expand(spec, bases)
    _claim(out_dir, spec, "--out" if out is not None else "output")
    records, todo = _pending(points, spec, variants, out_dir, retry_failed)
    total = len(_unique(points))
    _write_plan(out_dir, spec, sweep, points)
    bar = SweepProgress(total, total - len(todo), stream) if progress else None
    git = git_commit() if todo else None
    ran = 0
    try:
        for p, rec in _execute(todo, out_dir, keep_runs, workers, scheduler, serial, fmu_dir):
            earlier = records.get(p.id)
            if earlier is not None and rec["status"] != "invalid" and earlier["status"] != "invalid":
                rec = _merge(earlier, rec)
            rec["values"] = {k: (Path(v).name if k == SCENARIO_AXIS else v) for k, v in p.values.items()}
            rec["scenario"] = _shown(p.scenario, out_dir)
            rec["code"] = _code_record(p.code, git)
            point_file = out_dir / "points" / f"{p.id}.json"
            try:
                write_json(point_file, rec, indent=1)
            except OSError as exc:  # a full disk: this point is lost, the finished ones are kept whole
                raise SweepStopped(
                    f"cannot write {point_file}: {os_reason(exc)}; the {len(records)} finished points are kept in "
                    f"{out_dir / 'points'}: run the same command to resume"
                ) from None
            records[p.id] = rec
            ran += 1
            if bar is not None:
                bar.update(rec["status"] != "ok")
    finally:  # also when interrupted: the table of the points finished so far
        if bar is not None:
            bar.close()
        stopped = sys.exc_info()[1]  # what stopped the sweep, if anything did: it is what the user sees
        columns, rows = table_rows(spec, points, records, variants)
        try:
            write_table(out_dir / "results.csv", columns, rows)
        except OSError as exc:
            if stopped is None or isinstance(stopped, SweepStopped):
                why = f"results.csv not written: {os_reason(exc)}"
                raise SweepStopped(f"{stopped}; {why}" if stopped else f"{out_dir}: {why}") from None
    figures: list[Path] = []
    if plots and rows:
        from .sweep_plots import plot_sweep

        figures = plot_sweep(spec, rows, out_dir)
    failed = sum(1 for p in _unique(points) if records.get(p.id, {}).get("status", "ok") != "ok")
    return SweepResult(
        out_dir,
        rows,
        columns,
        total,
        ran,
        total - len(todo),
        failed,
        out_dir / "results.csv",
        figures,
        time.perf_counter() - t_start,
    )


@functools.wraps(_run_sweep)
def run_sweep(*args: Any, **kwargs: Any) -> SweepResult:
    with releasing():  # the output folder's lock, whatever happens
        return _run_sweep(*args, **kwargs)


def _shown(scenario: Path, out_dir: Path) -> str:
    """The scenario's path as the output folder's files record it: relative to that folder, so the results name
    no machine's folders and stay true when the tree is moved or cloned."""
    from ..analysis.report import portable

    return portable(scenario, out_dir)


def _code_record(code: dict, git: dict | None) -> dict:
    """What a point's record says of the code that computed it: the key (part of the id), the package version,
    the git commit of the checkout (None outside one) and the digests the key is made of."""
    return {"key": code.get("key"), "version": code.get("version"), "git": git, "parts": code.get("parts")}


def _unique(points: list[Point]) -> list[Point]:
    # two combinations can give the same scenario (a zip group repeating a pair): it runs once
    return list({p.id: p for p in points}.values())


def _read_record(path: Path) -> dict | None:
    try:
        rec = read_json(path, "point file")  # the guarded reader: a point file is input too
    except (OSError, ScenarioError):
        return None  # absent, or not ours: the point runs (again)
    ok = (
        isinstance(rec, dict)
        and isinstance(rec.get("variants"), dict)
        and rec.get("status") in ("ok", "failed", "invalid")
    )
    return rec if ok else None


def _merge(earlier: dict, new: dict) -> dict:
    rec = dict(new, variants={**earlier["variants"], **new["variants"]})
    rec["segments"] = new.get("segments") or earlier.get("segments")
    bad = [
        f"variant {v}: {e.get('error') or e.get('status')}"
        for v, e in rec["variants"].items()
        if e.get("status") not in OK_STATUSES
    ]
    rec["status"], rec["error"] = ("failed", one_line("; ".join(bad))) if bad else ("ok", None)
    return rec


def _tasks(todo: list[tuple[Point, list[str]]], out_dir: Path, keep_runs: bool) -> list[dict]:
    return [
        {
            "id": p.id,
            "scenario": str(p.scenario),
            "data": p.data,
            "variants": wanted,
            "keep": str((out_dir / "runs" / p.id).resolve()) if keep_runs else None,
        }
        for p, wanted in todo
    ]


#: dask's periodic diagnostics in a local worker: config key -> (dask's default, ours). A point is one thread of
#: pure Python for seconds; every wake-up of another thread in its process (the event loop's 20 ms tick, the
#: statistical profiler's 10 ms samples, the system and memory monitors) takes the GIL from it. With all four
#: as dask sets them, a step of the monolithic loop took 18 % longer in a worker than in this process (best of
#: twelve: 117 against 99 µs); with these values, 101 against 99 µs (docs/performance.md). Each alone did not
#: help. They only feed the dashboard and the warnings about a blocked event loop; a worker over its memory
#: limit is still stopped, within 10 s.
_QUIET_WORKERS = {
    "distributed.admin.tick.interval": ("20ms", "1s"),
    "distributed.worker.profile.enabled": (True, False),
    "distributed.admin.system-monitor.interval": ("500ms", "10s"),
    "distributed.worker.memory.monitor-interval": ("100ms", "10s"),
}


def _execute(todo, out_dir, keep_runs, workers, scheduler, serial, fmu_dir):
    """Yield ``(point, record)`` as each point finishes, in completion order."""
    tasks = _tasks(todo, out_dir, keep_runs)
    if fmu_dir is not None:
        for t in tasks:
            t["fmu_dir"] = str(fmu_dir)
    if not tasks:
        return
    if serial:
        for (p, _), task in zip(todo, tasks, strict=True):
            yield p, run_point(task)
        return
    import logging

    from dask.distributed import Client, LocalCluster, as_completed

    with contextlib.ExitStack() as stack:
        stack.enter_context(quiet_dask_logs())
        if scheduler is None:
            stack.enter_context(_local_worker_config())
            with _workers_ignore_ctrl_c():
                cluster = stack.enter_context(
                    LocalCluster(
                        n_workers=workers,
                        threads_per_worker=1,
                        processes=True,
                        dashboard_address="127.0.0.1:0",  # None would still bind the HTTP port 8787, and warn if taken
                        silence_logs=logging.ERROR,
                    )
                )
        try:
            client = stack.enter_context(
                Client(scheduler or cluster, set_as_default=False, timeout=sweep_guards.CONNECT_TIMEOUT)
            )
        except OSError as exc:
            raise OSError(f"--scheduler {scheduler}: cannot connect ({exc})") from None
        futures = {
            client.submit(run_point, task, pure=False): (p, task) for (p, _), task in zip(todo, tasks, strict=True)
        }
        for fut in as_completed(futures, loop=client.loop):
            p, task = futures.pop(fut)
            try:
                rec = fut.result()
            except (Exception, asyncio.CancelledError, concurrent.futures.CancelledError) as exc:
                if cluster_lost(client, exc):  # not the point's fault: it is not recorded, a rerun runs it
                    raise SweepStopped(
                        f"the scheduler {scheduler or 'of the local cluster'} was lost during the sweep "
                        f"({type(exc).__name__}); the finished points are kept in {out_dir / 'points'}: run the "
                        "same command (on a new cluster) to resume"
                    ) from None
                # the worker died (a crash inside an FMU, killed more often than dask retries a task)
                error = one_line(f"the point's worker failed: {type(exc).__name__}: {exc}")
                rec = {"id": p.id, "status": "failed", "segments": None, "variants": {}, "error": error}
            yield p, rec


@contextlib.contextmanager
def _local_worker_config():
    """dask's configuration for the local cluster's life (a restarted worker gets it too)."""
    import multiprocessing

    import dask
    import distributed  # noqa: F401 - its defaults join dask's configuration on import

    settings = {}
    # fork, where there is one: a worker starts in a fraction of a second with this process's modules (numpy,
    # fmpy, the master) already imported, where spawn takes seconds per worker to import them again, and a
    # script calling run_sweep needs no __main__ guard. Set for the cluster's life: a restarted worker too.
    # Only over dask's default (spawn): a method chosen in dask's config (forkserver, say) is kept.
    method = dask.config.get("distributed.worker.multiprocessing-method", "spawn")
    if method == "spawn" and "fork" in multiprocessing.get_all_start_methods():
        settings["distributed.worker.multiprocessing-method"] = "fork"
    # dask's diagnostics, where left at their defaults, run less often in our workers (see _QUIET_WORKERS)
    settings.update({key: ours for key, (default, ours) in _QUIET_WORKERS.items() if dask.config.get(key) == default})
    with dask.config.set(settings):
        yield


@contextlib.contextmanager
def _workers_ignore_ctrl_c():
    """SIGINT ignored while the local workers start: they inherit that, so Ctrl-C at a terminal (which reaches
    the whole process group) stops this process, which closes the cluster, instead of raising inside every
    worker too (a traceback from each)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


# -- the CLI ----------------------------------------------------------------------------------------------
def _parser() -> argparse.ArgumentParser:
    p = Parser(prog="python -m cosim.sweep", description="Run a parameter sweep over a scenario (docs/sweep.md).")
    p.add_argument("sweep", help="sweep file (JSON)")
    p.add_argument("--out", type=Path, help="output folder (default: the sweep's output, else results/<sweep name>)")
    p.add_argument("--workers", type=int, default=2, help="worker processes of the local dask cluster (default 2)")
    p.add_argument("--scheduler", help="address of a running dask scheduler, e.g. tcp://10.0.0.5:8786")
    p.add_argument("--serial", action="store_true", help="run the points one after the other in this process")
    p.add_argument("--retry-failed", action="store_true", help="run again the points that failed in an earlier run")
    p.add_argument("--keep-runs", action="store_true", help="keep each point's CSV and log files in <out>/runs/")
    p.add_argument("--no-plots", action="store_true", help="write results.csv only")
    p.add_argument("--check", action="store_true", help="validate the sweep and its base scenarios only")
    p.add_argument("--fmu-dir", type=Path, help="where our FMUs are built (default: the shared build folder)")
    p.add_argument("--quiet", action="store_true", help="no progress bar, no closing line")
    p.add_argument(
        "--max-points",
        type=int,
        default=MAX_POINTS,
        help=f"refuse a sweep of more points than this (default {MAX_POINTS}: docs/reliability.md)",
    )
    return p


@command
def main(argv: list[str] | None = None) -> int:
    """Command line entry point; returns the exit status (0 ok, 1 a point failed, 2 bad input, 130/143 stopped).

    SIGTERM and SIGINT stop it through the master's stop request (:func:`cosim.console.cli.stop_on_signals`): during a
    run in this process (``--serial``) at the next macro step, from the master's code, not inside an FMU's
    doStep (where pythonfmu would report a fatal error and the point would be recorded as failed); at once
    otherwise.
    """
    err = sys.stderr
    args = _parser().parse_args(argv)
    if args.serial and args.scheduler:
        print("error: --serial and --scheduler exclude each other", file=err)
        return 2
    if args.workers < 1:
        print(f"error: --workers: expected a whole number >= 1, got {args.workers}", file=err)
        return 2
    if args.scheduler is not None and scheduler_problem(args.scheduler):
        print(f"error: --scheduler: {scheduler_problem(args.scheduler)}", file=err)
        return 2
    if args.max_points < 1:
        print(f"error: --max-points: expected a whole number >= 1, got {args.max_points}", file=err)
        return 2
    from fmus.build import BuildError

    with stop_on_signals(hang_up=False, watchdog=False):
        try:
            if args.check:
                spec = load_sweep(args.sweep, max_points=args.max_points)
                check(spec, args.fmu_dir)
                n = count_points(spec)  # from the axes: --check answers at once whatever the size
                if not args.quiet:
                    print(f"{args.sweep}: valid, {n} points", file=err)
                return 0
            result = run_sweep(
                args.sweep,
                out=args.out,
                workers=args.workers,
                scheduler=args.scheduler,
                serial=args.serial,
                progress=not args.quiet,
                stream=err,
                plots=not args.no_plots,
                fmu_dir=args.fmu_dir,
                keep_runs=args.keep_runs,
                retry_failed=args.retry_failed,
                max_points=args.max_points,
            )
        except (FileNotFoundError, ScenarioError, BuildError) as exc:
            return report_input_error(exc, err)
        except KeyboardInterrupt as exc:  # Ctrl-C, SIGTERM
            what = "terminated" if isinstance(exc, Terminated) else "interrupted"
            print(f"{what}: the finished points are in the output folder; run the same command to resume", file=err)
            return exit_status(exc)
        except OSError as exc:  # the output folder became unwritable, the scheduler cannot be reached
            print(f"error: {one_line(str(exc))}", file=err)
            return 1
    if result.failed:
        print(
            f"error: {result.failed} of {result.total} points failed (status and error in {result.results_csv})",
            file=err,
        )
    elif not args.quiet:
        print(
            f"{result.total} points ({result.ran} run now, {result.skipped} from an earlier run) in "
            f"{result.wall_time_s:.1f} s; results in {result.results_csv}",
            file=err,
        )
    return 1 if result.failed else 0


if __name__ == "__main__":
    sys.exit(main())
