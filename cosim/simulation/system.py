"""From a validated scenario to a runnable system: loading, command-line overrides, the system, its segments.

:func:`load` reads and validates a scenario (JSON or SSP), :func:`apply_options` applies the command line's
overrides to it, :func:`build_system` makes the :class:`~cosim.stepping.algorithm.System` of one variant and
:func:`segments_of` its set-point segments (what the metrics are computed over).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from ..inputs.scenario import (
    Interface,
    Problem,
    Scenario,
    step_index,
    step_timeout_problem,
    time_grid_problems,
    validate,
)
from ..stepping.algorithm import ComponentSetup, System, derive_order
from ..stepping.recorder import recorded_columns

#: The name of the one variant of a scenario without ``variants``.
DEFAULT_VARIANT = "default"


def load(
    path: str | Path, fmu_dir: Path | None = None, data: dict | None = None, out: Path | None = None
) -> tuple[Scenario, dict[str, Interface]]:
    """A validated scenario and its components' interfaces, from a JSON file or an SSP archive (``.ssp``).

    An ``.ssp`` is converted by :func:`cosim.interop.ssp.validate_ssp` into the same scenario structure and validated
    by the same two passes (docs/ssp.md).
    """
    if data is None and Path(path).suffix.lower() == ".ssp":
        from ..interop.ssp import validate_ssp

        return validate_ssp(path, fmu_dir=fmu_dir, out=out)
    return validate(path, fmu_dir=fmu_dir, data=data, out=out)


def _factory(name: str, iface: Interface, worker: bool = False):
    if iface.model_cls is not None:
        from ..components.slaves import ModelSlave

        return lambda log: ModelSlave(iface.model_cls, name, log=log)
    if worker:
        from ..components.worker import WorkerSlave

        return lambda log: WorkerSlave(iface.fmu_path, name, log=log)
    from ..components.slaves3 import open_fmu  # FMI 2.0 or 3.0, by the model description

    return lambda log: open_fmu(iface.fmu_path, name, log=log)


def build_system(
    scn: Scenario, interfaces: dict[str, Interface], variant: dict[tuple[str, str], Any] | None = None
) -> System:
    """The runnable :class:`~cosim.stepping.algorithm.System` of a validated scenario with one variant's overrides."""
    variant = variant or {}
    comps = []
    for name, c in scn.components.items():
        start = dict(c.start)
        start.update({var: v for (comp, var), v in variant.items() if comp == name})
        comps.append(ComponentSetup(name, _factory(name, interfaces[name], c.worker), start, c.step_multiple))
    conns = [(c.src_comp, c.src_var, c.dst_comp, c.dst_var) for c in scn.connections]
    order, lagging = derive_order(list(scn.components), scn.connections)
    if scn.order:
        pos = {c: i for i, c in enumerate(scn.order)}
        order = list(scn.order)
        lagging = [cn for cn in scn.connections if pos[cn.src_comp] >= pos[cn.dst_comp]]
    sweeps = scn.init_sweeps or (1 if not lagging else len(scn.components) + 1)
    events: dict[int, list] = {}
    for ev in scn.events:
        if ev.step_index <= scn.n_steps:
            events.setdefault(ev.step_index, []).extend(ev.sets)
    record = recorded_columns(scn, interfaces)
    units = {(c, v): interfaces[c].variables[v].unit or "" for c, v in record}
    types = {
        (c, v): _RECORDED_TYPE[interfaces[c].variables[v].type]
        for c, v in record
        if interfaces[c].variables[v].type != "Real"
    }
    return System(
        comps,
        conns,
        scn.start_time,
        scn.step_size,
        scn.n_steps,
        scn.algorithm,
        order,
        sweeps,
        events,
        record,
        units,
        types,
        step_timeout=scn.step_timeout,
    )


#: How a recorded variable's FMI type is stored (an Enumeration is its integer value).
_RECORDED_TYPE = {"Integer": "Integer", "Enumeration": "Integer", "Boolean": "Boolean"}


def segments_of(scn: Scenario, interfaces: dict[str, Interface], variant: dict | None = None) -> list[dict]:
    """Set-point segments ``[{"start", "stop", "v_ref"}]`` from ``metrics.set_point``'s start value and events."""
    if not scn.set_point:
        return []
    comp, _, var = scn.set_point.partition(".")
    value = interfaces[comp].variables[var].start
    value = scn.components[comp].start.get(var, value)
    value = (variant or {}).get((comp, var), value)
    changes: list[tuple[float, Any]] = []
    for ev in scn.events:
        for c, v, x in ev.sets:
            if (c, v) == (comp, var) and ev.step_index <= scn.n_steps:
                if ev.step_index == 0:
                    value = x
                else:
                    changes.append((ev.time, x))
    segs, t = [], scn.start_time
    for te, x in changes:
        if te > t:
            segs.append({"start": t, "stop": te, "v_ref": float(value)})
        t, value = te, x
    segs.append({"start": t, "stop": scn.stop_time, "v_ref": float(value)})
    return segs


def apply_options(
    scn: Scenario,
    variants: list[str] | None = None,
    stop: float | None = None,
    algorithm: str | None = None,
    step_timeout: float | None = None,
    workers: bool = False,
) -> list[Problem]:
    """Check the command-line overrides against a validated scenario and apply the valid ones to it.

    Returns the problems, each at its option (``--stop``, ``--algorithm``, ``--variant``). ``stop`` [s] must
    be on the step grid after the start, within the limits of :func:`cosim.inputs.scenario.time_grid_problems`.
    """
    problems: list[Problem] = []
    if stop is not None:
        stop = float(stop)
        grid = (
            time_grid_problems(scn.start_time, stop, scn.step_size, "--stop", "--stop")
            if math.isfinite(stop) and stop > scn.start_time
            else []
        )
        n = step_index(stop, scn.start_time, scn.step_size) if math.isfinite(stop) and not grid else None
        if not math.isfinite(stop):
            problems.append(Problem("--stop", f"expected a finite time [s], got {stop!r}"))
        elif grid:
            problems += grid
        elif n is None or n < 1:
            problems.append(
                Problem("--stop", f"{stop!r} s is not on the step grid start + n * {scn.step_size!r} s after the start")
            )
        else:
            bad = [c.name for c in scn.components.values() if n % c.step_multiple]
            if bad:
                problems.append(Problem("--stop", f"{n} steps are not a whole number of the steps of {', '.join(bad)}"))
            scn.n_steps, scn.stop_time = n, scn.start_time + n * scn.step_size
    if algorithm is not None:
        if algorithm not in ("jacobi", "gauss-seidel"):
            problems.append(Problem("--algorithm", f"expected jacobi or gauss-seidel, got {algorithm!r}"))
        scn.algorithm = algorithm
    all_variants = scn.variants or {DEFAULT_VARIANT: {}}
    for v in variants or []:
        if v not in all_variants:
            problems.append(Problem("--variant", f"no variant {v!r}; the scenario has {', '.join(all_variants)}"))
    if step_timeout is not None:
        value, problem = step_timeout_problem(step_timeout, "--step-timeout")
        if problem:
            problems.append(problem)
        else:
            scn.step_timeout = value
    if workers:
        for c in scn.components.values():
            c.worker = c.model is None
    repeated = sorted({v for v in variants or [] if (variants or []).count(v) > 1})
    if repeated:
        problems.append(
            Problem("--variant", f"{', '.join(map(repr, repeated))} given more than once; each variant runs once")
        )
    return problems


def plant_parameters(
    scn: Scenario,
    interfaces: dict[str, Interface],
    variant: dict | None = None,
    names: tuple[str, ...] = ("rho", "C0", "A0"),
) -> dict | None:
    """The plant's parameters ``names`` in force for a variant (its start values after the scenario's and the
    variant's settings), from the component whose ``speed`` the metrics read; None if one is missing."""
    from ..analysis.metrics import DEFAULT_COLUMNS

    comp = DEFAULT_COLUMNS["speed"].partition(".")[0]
    if comp not in scn.components or comp not in interfaces:
        return None
    values = {}
    for name in names:
        var = interfaces[comp].variables.get(name)
        value = scn.components[comp].start.get(name, var.start if var is not None else None)
        value = (variant or {}).get((comp, name), value)
        try:  # an FMU's model description gives its start values as text
            values[name] = float(value) if not isinstance(value, bool) else math.nan
        except (TypeError, ValueError):
            return None
        if not math.isfinite(values[name]):
            return None
    return values
