"""Running an exported SSP system in other FMI engines: libcosim (``libcosimpy``) and ECOS (``ecospy``).

``python -m cosim.engines {libcosim,ecos} SYSTEM.ssp --stop T [--step H] [-o out.csv]`` runs the ``.ssp``
archive written by ``python -m cosim.ssp export`` in that engine's fixed-step Jacobi algorithm, applies the
scenario's events through the engine's own API, and writes a CSV in :mod:`cosim.stepping.recorder`'s format
(``time`` then ``component.variable`` columns), so :func:`cosim.stepping.recorder.read_csv` and
:mod:`cosim.analysis.metrics`
apply to it. :func:`run` is the importable API; :func:`main` is a thin CLI over it.

Rows follow the conventions of our master's Jacobi run (``docs/interop.md`` explains each):

- the row at ``t_k = t0 + k h`` (times computed from the step count, never taken from an engine's clock)
  holds every output as read right after the step that ends at ``t_k``, before the engine routes them;
- an input that no connection drives (set by start values and events) shows, in the row at ``t_k``, the
  value the step from ``t_k`` uses, so an event at ``t_e`` shows in the row at ``t_e``;
- the row at ``t0`` holds the outputs after initialization.

Both engines pass each FMU its inputs from the outputs of the previous macro step (Jacobi) and resolve no
direct feedthrough; both start from the parameter values bound in the SSD.
"""

from __future__ import annotations

import contextlib
import ctypes
import math
import os
import re
import sys
import sysconfig
import tempfile
import time as _time
import xml.etree.ElementTree as ET
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np

from ..console.cli import Parser, command
from ..inputs.scenario import Variable, step_index
from ..stepping.recorder import CsvRecorder, RecordingError

ENGINES = ("libcosim", "ecos")

_SSV = "{http://ssp-standard.org/SSP1/SystemStructureParameterValues}"


Event = tuple[float, str, str, Any]  # (time [s], component, variable, value)


class EngineError(RuntimeError):
    """A run in another engine failed; ``str()`` is one line naming the engine, the component and the cause."""

    def __init__(
        self, engine: str, cause: str, component: str | None = None, time: float | None = None, bad_input: bool = False
    ):
        self.engine, self.cause, self.component, self.time = engine, cause, component, time
        self.bad_input = bad_input  # the file, an option or the system is wrong (exit 2), not the run (exit 1)
        where = (f"components {component}" if "," in component else f"component '{component}'") if component else ""
        when = f" at t = {time:.9g} s" if time is not None else ""
        super().__init__(f"{engine}: " + (f"{where}{when}: ".lstrip() if where or when else "") + cause)


# -- what the runners need to know of the system ---------------------------------------------------------
@dataclass
class EngineSystem:
    """An exported ``.ssp`` as the engine runners see it (read by :func:`cosim.interop.ssp.validate_ssp`)."""

    path: Path
    start_time: float  # [s]
    stop_time: float  # [s] the SSD's DefaultExperiment
    step_size: float  # [s] our annotation's stepSize
    components: dict[str, dict[str, Variable]]  # component -> variable name -> Variable, model-description order
    connections: list[tuple[str, str, str, str]]  # (src component, src var, dst component, dst var)
    events: list[Event]  # after the start, from our annotation (SSP 1.0 has no events)
    record: list[tuple[str, str]]  # the recorded columns, as our master records them
    parameter_sets: list[str] = field(default_factory=list)  # names of the bound parameter sets
    fmi_versions: dict[str, str] = field(default_factory=dict)  # component -> its FMU's fmiVersion

    def variable(self, comp: str, var: str, engine: str = "ssp") -> Variable:
        try:
            return self.components[comp][var]
        except KeyError:
            raise EngineError(engine, f"{self.path}: no variable {comp}.{var}", comp, bad_input=True) from None


def read_system(ssp_path: str | Path, engine: str = "ssp") -> EngineSystem:
    """Read and validate an ``.ssp`` archive as our master does (:func:`cosim.interop.ssp.validate_ssp`).

    Raises
    ------
    EngineError
        The file is missing or is not a valid SSP system (the first problem, one line; ``python -m
        cosim.master X.ssp --check`` lists them all), or it uses what the engines lack (step multiples).
    """
    from ..components.slaves3 import fmi_version
    from ..inputs.scenario import ScenarioError
    from ..stepping.recorder import recorded_columns
    from .ssp import validate_ssp

    path = Path(ssp_path)
    try:
        scn, interfaces = validate_ssp(path, build=False)
    except FileNotFoundError as exc:
        raise EngineError(engine, str(exc), bad_input=True) from None
    except ScenarioError as exc:
        more = f" (and {len(exc.problems) - 1} more)" if len(exc.problems) > 1 else ""
        raise EngineError(engine, exc.lines()[0] + more, bad_input=True) from None
    multi = [c.name for c in scn.components.values() if c.step_multiple != 1]
    if multi:
        raise EngineError(
            engine,
            f"{path}: {', '.join(multi)} step at a multiple of the macro step; the engine runners use one step for all",
            bad_input=True,
        )
    components = {name: dict(interfaces[name].variables) for name in scn.components}
    connections = [(c.src_comp, c.src_var, c.dst_comp, c.dst_var) for c in scn.connections]
    events = [(ev.time, comp, var, value) for ev in scn.events if ev.step_index > 0 for comp, var, value in ev.sets]
    return EngineSystem(
        path,
        scn.start_time,
        scn.stop_time,
        scn.step_size,
        components,
        connections,
        events,
        recorded_columns(scn, interfaces),
        _parameter_set_names(path),
        {name: fmi_version(interfaces[name].fmu_path) for name in scn.components},
    )


def _parameter_set_names(path: Path) -> list[str]:
    """Names of the ``ssv:ParameterSet`` s in the archive (inline in the SSD or in ``.ssv`` files)."""
    names: list[str] = []
    with zipfile.ZipFile(path) as z:
        for member in z.namelist():
            if member == "SystemStructure.ssd" or member.endswith(".ssv"):
                for ps in ET.fromstring(z.read(member)).iter(f"{_SSV}ParameterSet"):
                    if ps.get("name") and ps.get("name") not in names:
                        names.append(ps.get("name"))
    return names


# -- results ------------------------------------------------------------------------------------------------
@dataclass
class EngineResult:
    """A finished run in another engine."""

    engine: str
    columns: list[str]  # "time", then "component.variable"
    units: list[str]
    rows: np.ndarray  # (steps + 1, columns)
    steps: int
    step_time: float  # [s] spent inside the engine's stepping calls
    wall_time: float  # [s] loading, initialization, stepping and reading the values back

    @property
    def us_per_step(self) -> float:
        """Engine time per macro step [us] (stepping calls only, recording excluded)."""
        return 1e6 * self.step_time / self.steps if self.steps else math.nan

    def table(self) -> dict[str, np.ndarray]:
        return {c: self.rows[:, j].copy() for j, c in enumerate(self.columns)}


def _plan(
    engine: str,
    system: EngineSystem,
    stop: float | None,
    step: float | None,
    events: list[Event] | None,
    record: list[tuple[str, str]] | None,
) -> tuple[float, int, dict[int, list[tuple[str, str, Any]]], list[tuple[str, str]]]:
    """Step, number of steps, events by step, recorded columns (each defaulting to the SSP's); every problem
    raised as one EngineError."""
    step = system.step_size if step is None else step
    stop = system.stop_time if stop is None else stop
    events = system.events if events is None else list(events)
    if not (math.isfinite(step) and step > 0):
        raise EngineError(engine, f"step: expected a positive number of seconds, got {step!r}", bad_input=True)
    t0 = system.start_time
    n = step_index(stop, t0, step) if math.isfinite(stop) else None
    if n is None or n < 1:
        raise EngineError(
            engine, f"stop: {stop!r} s is not on the step grid {t0!r} + n * {step!r} s after the start", bad_input=True
        )
    by_step: dict[int, list[tuple[str, str, Any]]] = {}
    for t, comp, var, value in events:
        k = step_index(t, t0, step)
        if k is None or k < 1:
            raise EngineError(
                engine,
                f"event at t = {t!r} s: expected a time on the step grid after the start "
                "(an event at the start is a start value: bind it in the SSD)",
                comp,
                bad_input=True,
            )
        system.variable(comp, var, engine)
        if k <= n:
            by_step.setdefault(k, []).append((comp, var, value))
    cols = list(record) if record is not None else list(system.record)
    for comp, var in cols:
        v = system.variable(comp, var, engine)
        if v.type != "Real":
            raise EngineError(
                engine, f"{comp}.{var} is {v.type}: only Real variables can be recorded", comp, bad_input=True
            )
    return step, n, by_step, cols


def _undriven_inputs(system: EngineSystem, cols: list[tuple[str, str]]) -> list[int]:
    driven = {(dc, dv) for _, _, dc, dv in system.connections}
    return [j for j, (c, v) in enumerate(cols) if system.components[c][v].causality == "input" and (c, v) not in driven]


def _inputs_to_step_start(
    rows: np.ndarray,
    system: EngineSystem,
    cols: list[tuple[str, str]],
    by_step: dict[int, list[tuple[str, str, Any]]],
    n_steps: int,
) -> None:
    """Shift the columns of inputs no connection drives by one row, in place.

    Both engines show an input, after the step that ends at ``t_k``, as the value that step used; our master's
    row at ``t_k`` shows the value the step from ``t_k`` uses (so an event at ``t_e`` appears in the row at
    ``t_e``). The last row keeps its value unless an event sets it at the stop time.
    """
    for j in _undriven_inputs(system, cols):
        c, v = cols[j]
        col = rows[:, j + 1]
        last = col[-1]
        col[:-1] = col[1:].copy()
        col[-1] = next((x for comp, var, x in reversed(by_step.get(n_steps, [])) if (comp, var) == (c, v)), last)


# -- libcosim ----------------------------------------------------------------------------------------------
def _libcosim_clock(system: EngineSystem, step: float) -> tuple[int, int]:
    """The step and the start time in libcosim's integer nanoseconds, or the refusal: an FMU of a version
    libcosim does not load, a step that is no whole number of nanoseconds."""
    engine = "libcosim"
    fmi3 = [c for c, version in system.fmi_versions.items() if not version.startswith("2.")]
    if fmi3:
        # libcosim 0.0.6 loads FMI 1.0 and 2.0 only; its own message names a temporary folder, not the component
        raise EngineError(
            engine,
            f"FMI {'/'.join(sorted({system.fmi_versions[c] or '?' for c in fmi3}))} in {system.path}; "
            "libcosim (libcosimpy 0.0.6) loads FMI 1.0 and 2.0 FMUs only",
            ", ".join(fmi3),
            bad_input=True,
        )
    h_ns, t0_ns = round(step * 1e9), round(system.start_time * 1e9)
    if abs(h_ns - step * 1e9) > 1e-6 * max(1.0, step * 1e9) or h_ns < 1:
        raise EngineError(
            engine, f"step {step!r} s is not a whole number of nanoseconds (libcosim's clock)", bad_input=True
        )
    return h_ns, t0_ns


def _libcosim_rows(series, index: dict, vr: dict, cols: list, system: EngineSystem, step: float, n_steps: int, clock):
    """The recorded rows (time, then ``cols``) of every step from libcosim's time-series observer, step 0
    included; ``clock``: (start, step) [ns]."""
    from libcosimpy._internal import libcosimc, wrap_function

    engine = "libcosim"
    t0_ns, h_ns = clock
    get_samples = wrap_function(
        lib=libcosimc(),
        funcname="cosim_observer_slave_get_real_samples",
        argtypes=[
            ctypes.c_void_p,
            ctypes.c_int,
            ctypes.c_uint32,
            ctypes.c_int64,
            ctypes.c_size_t,
            ctypes.c_void_p,
            ctypes.c_void_p,
            ctypes.c_void_p,
        ],
        restype=ctypes.c_int64,
    )
    # libcosimpy's own sample reader drops the sample of step 0 (it trims by step number != 0); read directly
    observer_ptr = ctypes.cast(series._CosimObserver__ptr, ctypes.c_void_p)
    m = n_steps + 1
    rows = np.empty((m, len(cols) + 1))
    rows[:, 0] = system.start_time + np.arange(m) * step
    steps_buf, times_buf = np.empty(m, dtype=np.int64), np.empty(m, dtype=np.int64)
    for j, (c, v) in enumerate(cols, start=1):
        vals = np.empty(m)
        got = get_samples(
            observer_ptr, index[c], vr[c][v], 0, m, vals.ctypes.data, steps_buf.ctypes.data, times_buf.ctypes.data
        )
        if got != m or not np.array_equal(steps_buf, np.arange(m)):
            raise EngineError(engine, f"the time-series observer returned {got} samples of {c}.{v}, expected {m}", c)
        rows[:, j] = vals
    if not np.array_equal(times_buf, t0_ns + np.arange(m) * h_ns):
        raise EngineError(engine, "the observer's sample times are not t0 + k h")
    return rows


def run_libcosim(
    ssp_path: str | Path,
    stop: float | None = None,
    step: float | None = None,
    events: list[Event] | None = None,
    record: list[tuple[str, str]] | None = None,
) -> EngineResult:
    """Run an ``.ssp`` in libcosim's fixed-step algorithm (``libcosimpy``).

    Start values come from the SSD's parameter bindings (libcosim applies them at initialization). Events
    are overrides (``CosimManipulator.create_override``) set once the execution reached their time; the
    values come from a time-series observer with room for every step (libcosim samples each variable once
    per step, right after the step, and also at initialization, step 0; its default buffer keeps only the
    last 10000 samples). libcosim counts time in integer nanoseconds, so ``step``
    and the start time must be whole nanoseconds.

    Parameters
    ----------
    ssp_path : str or Path
        The ``.ssp`` archive.
    stop : float, optional
        Stop time [s], on the grid ``start + n * step`` (default: the SSD's ``DefaultExperiment``).
    step : float, optional
        Macro step [s] (default: the ``stepSize`` of our annotation).
    events : list of (time, component, variable, value), optional
        Values to set after the step that ends at ``time`` [s] (default: the events of our annotation).
    record : list of (component, variable), optional
        Real variables to record (default: those our master records, from the annotation).
    """
    engine = "libcosim"
    t_wall = _time.perf_counter()
    system = read_system(ssp_path, engine)
    step, n_steps, by_step, cols = _plan(engine, system, stop, step, events, record)
    h_ns, t0_ns = _libcosim_clock(system, step)
    try:
        from libcosimpy._internal import get_last_error_message
        from libcosimpy.CosimEnums import CosimVariableType
        from libcosimpy.CosimExecution import CosimExecution
        from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
        from libcosimpy.CosimManipulator import CosimManipulator
        from libcosimpy.CosimObserver import CosimObserver
    except ImportError as exc:
        raise EngineError(engine, f"libcosimpy is not importable ({exc}); pip install '.[test]'") from None
    log_output_level(CosimLogLevel.ERROR)  # FMU errors still reach stderr; libcosim's own info lines do not
    try:
        ex = CosimExecution.from_ssp_file(str(system.path), step_size=h_ns)
    except AssertionError:
        raise EngineError(engine, f"cannot load {system.path}: {get_last_error_message()}") from None
    index = {c: ex.slave_index_from_instance_name(c) for c in system.components}
    vr = {c: {v.name.decode(): v.reference for v in ex.slave_variables(i)} for c, i in index.items()}
    series = CosimObserver.create_time_series(buffer_size=n_steps + 1)  # the default keeps only the last 10000
    ex.add_observer(series)
    override = CosimManipulator.create_override()
    ex.add_manipulator(override)
    for c, v in cols:
        series.start_time_series(index[c], vr[c][v], CosimVariableType.REAL)
    setters: dict[str, Callable] = {
        "Real": override.slave_real_values,
        "Integer": override.slave_integer_values,
        "Boolean": override.slave_boolean_values,
        "String": lambda i, r, x: override.slave_string_values(i, r, [s.encode() for s in x]),
        "Enumeration": override.slave_integer_values,  # FMI 2.0 sets an Enumeration as its Integer
    }

    step_time = 0.0
    for k in sorted(k for k in by_step if k < n_steps) + [n_steps]:  # an event at the stop changes no step
        with _stdout_copied() as log:  # libcosim prints the FMUs' log there, and nowhere else
            t = _time.perf_counter()
            ok = ex.simulate_until(t0_ns + k * h_ns)
            step_time += _time.perf_counter() - t
        if not ok:
            reached = ex.status().current_time
            raise _libcosim_failure(
                get_last_error_message(), log(), system, (reached - t0_ns) / 1e9 + system.start_time
            )
        for comp, var, value in by_step.get(k, []) if k < n_steps else ():
            variable = system.components[comp][var]
            if not setters[variable.type](index[comp], [vr[comp][var]], [variable.item_value(value)]):
                raise EngineError(engine, f"cannot set {comp}.{var} = {value!r}: {get_last_error_message()}", comp)

    rows = _libcosim_rows(series, index, vr, cols, system, step, n_steps, (t0_ns, h_ns))
    _inputs_to_step_start(rows, system, cols, by_step, n_steps)
    del ex
    return _result(engine, system, cols, rows, n_steps, step_time, _time.perf_counter() - t_wall)


@contextlib.contextmanager
def _stdout_copied():
    """Capture what native code writes to file descriptor 1, pass it on afterwards; yields a reader of it."""
    sys.stdout.flush()
    saved = os.dup(1)
    text = ""
    with tempfile.TemporaryFile() as tmp:
        os.dup2(tmp.fileno(), 1)
        try:
            yield lambda: text
        finally:
            os.dup2(saved, 1)
            os.close(saved)
            tmp.seek(0)
            data = tmp.read()
            if data:
                os.write(1, data)
            text = data.decode("utf-8", errors="replace")


_FMI_LOG = re.compile(r"\[FMI status=(?:error|fatal|discard)[^\]]*\]\s*(.*)$")


def _libcosim_failure(message: str, log: str, system: EngineSystem, t: float) -> EngineError:
    """libcosim's last error, naming the component its message starts with, and that FMU's last error log line."""
    message = "; ".join(line.strip() for line in message.splitlines() if line.strip())
    message = message.removeprefix("Simulation error: ")
    comp = next((c for c in system.components if message.startswith((f"{c}:", f"{c} "))), None)
    if comp is None:
        comp = next((c for c in system.components if f"'{c}'" in message or f" {c}:" in message), None)
    said = [m.group(1).strip() for m in map(_FMI_LOG.search, log.splitlines()) if m]
    if comp is not None:
        said = [x for x in said if x.startswith(f"{comp}")] or said
    cause = message.strip() or "the step failed"
    if said:
        cause += f"; FMU said: {said[-1]}"
    return EngineError("libcosim", cause, comp, t)


# -- ECOS ------------------------------------------------------------------------------------------------
def _preload_tbb() -> None:
    """Load ``libtbb.so.12`` (the ``tbb`` wheel puts it in the interpreter's lib folder) before ``ecospy``,
    which needs it and does not find it there by itself."""
    if os.name == "nt":
        return
    candidates = [
        Path(sysconfig.get_config_var("LIBDIR") or ""),
        Path(sys.prefix) / "lib",
        Path(sys.base_prefix) / "lib",
    ]
    for folder in candidates:
        lib = folder / "libtbb.so.12"
        if lib.is_file():
            ctypes.CDLL(str(lib), mode=ctypes.RTLD_GLOBAL)
            return
    raise EngineError("ecos", f"libtbb.so.12 not found in {', '.join(map(str, candidates))}; pip install tbb")


def _ecos_start(sim, system: EngineSystem) -> None:
    """Initialize the ECOS simulation at the system's start time (ECOS 0.7.2 steps from 0 whatever it is)."""
    from ecospy import EcosLib

    engine = "ecos"
    if not sim.init(
        start_time=system.start_time, parameter_set=system.parameter_sets[0] if system.parameter_sets else None
    ):
        raise EngineError(engine, f"initialization failed: {EcosLib.get_last_error()}")
    if sim.get_time() != system.start_time:  # ECOS 0.7.2 sets up the FMUs at start_time but steps from 0
        raise EngineError(
            engine,
            f"the system starts at {system.start_time!r} s, but ECOS steps from "
            f"{sim.get_time()!r} s whatever the start time; export it to start at 0",
            bad_input=True,
        )


def _ecos_reader(sim, system: EngineSystem, cols: list) -> Callable[[np.ndarray, float], None]:
    """``read(row, t)``: the values of ``cols`` after a step, as their connections carry them, into ``row[1:]``;
    a non-finite one is an error naming its components (ECOS ignores fmi2Discard and shows no FMU log)."""
    from ecospy import EcosLib
    from ecospy.lib import dll

    engine = "ecos"
    carried = {}  # an output's value read right after the step, as its connection carries it
    for sc, sv, dc, dv in system.connections:
        carried.setdefault((sc, sv), (dc, dv))
    get_real = dll.ecos_simulation_get_real
    get_real.argtypes = [ctypes.c_void_p, ctypes.c_char_p, ctypes.POINTER(ctypes.c_double)]
    get_real.restype = ctypes.c_bool
    ids = [f"{c}::{v}".encode() for c, v in (carried.get(cv, cv) for cv in cols)]
    handle = ctypes.c_void_p(sim.sim)
    box = ctypes.c_double()
    ref = ctypes.byref(box)
    outputs_of = {c: [j for j, (cc, _) in enumerate(cols) if cc == c] for c in system.components}

    def read(row: np.ndarray, t: float) -> None:
        for j, ident in enumerate(ids, start=1):
            if not get_real(handle, ident, ref):
                raise EngineError(
                    engine,
                    f"cannot read {ident.decode()}: {EcosLib.get_last_error()}",
                    ident.decode().split("::")[0],
                    t,
                )
            row[j] = box.value
        if not math.isfinite(row.dot(row)):
            bad = [(c, [cols[j][1] for j in js if not math.isfinite(row[j + 1])]) for c, js in outputs_of.items()]
            bad = [(c, vs) for c, vs in bad if vs]

            def names(c: str, vs: list[str]) -> str:
                return f"{c}.{', '.join(vs)}" if len(vs) <= 4 else f"{c}.{', '.join(vs[:3])}, ... ({len(vs)} outputs)"

            raise EngineError(
                engine,
                "non-finite "
                + "; ".join(names(c, vs) for c, vs in bad)
                + " (ECOS ignores fmi2Discard and does not show the FMUs' log)",
                ", ".join(c for c, _ in bad),
                t,
            )

    return read


def run_ecos(
    ssp_path: str | Path,
    stop: float | None = None,
    step: float | None = None,
    events: list[Event] | None = None,
    record: list[tuple[str, str]] | None = None,
) -> EngineResult:
    """Run an ``.ssp`` in ECOS's fixed-step algorithm (``ecospy``).

    ECOS applies an SSD parameter set only when it is named at initialization; the system's one bound set
    is passed to ``init``. The run is driven one macro step at a time (``step(1)``; ECOS accumulates its
    clock in floating point, so ``step_until`` can stop one step short), events are ``set_*`` calls after
    the step that ends at their time.

    ECOS reads every output again after it has routed the new inputs, and its getters return those values:
    an output with direct feedthrough from a connected input then shows the next step's input. A connected
    output is therefore read from the input its connection drives, which holds the value read right after
    the step, as in our master. An output that no connection carries has no such copy and keeps ECOS's value.
    ECOS ignores a step's ``fmi2Discard``: a failure is detected by non-finite outputs (our FMUs return NaN
    after a failed step).

    Parameters are those of :func:`run_libcosim`.
    """
    engine = "ecos"
    t_wall = _time.perf_counter()
    system = read_system(ssp_path, engine)
    step, n_steps, by_step, cols = _plan(engine, system, stop, step, events, record)
    _preload_tbb()
    try:
        from ecospy import EcosSimulation
    except (ImportError, OSError) as exc:
        raise EngineError(engine, f"ecospy is not importable ({exc}); pip install '.[test]'") from None
    if len(system.parameter_sets) > 1:
        raise EngineError(
            engine,
            f"{system.path} binds parameter sets {', '.join(system.parameter_sets)}: "
            "ECOS applies only one, named at initialization",
        )
    try:
        sim = EcosSimulation(ssp_path=str(system.path), step_size=step)
    except Exception as exc:  # noqa: BLE001 - ecospy raises a bare Exception with ECOS's message
        raise EngineError(engine, f"cannot load {system.path}: {exc}") from None
    try:
        _ecos_start(sim, system)
        read = _ecos_reader(sim, system, cols)
        setters = {
            "Real": sim.set_real,
            "Integer": sim.set_integer,
            "Enumeration": sim.set_integer,  # FMI 2.0 sets an Enumeration as its Integer
            "Boolean": sim.set_bool,
            "String": sim.set_string,
        }
        rows = np.empty((n_steps + 1, len(cols) + 1))
        rows[:, 0] = system.start_time + np.arange(n_steps + 1) * step
        read(rows[0], system.start_time)
        step_time = 0.0
        perf = _time.perf_counter
        ecos_step = sim._step_simulation  # the bound C function: EcosSimulation.step adds only a Python call
        handle = ctypes.c_void_p(sim.sim)
        for k in range(1, n_steps + 1):
            t = perf()
            ecos_step(handle, 1)
            step_time += perf() - t
            for comp, var, value in by_step.get(k, ()):
                try:
                    variable = system.components[comp][var]
                    setters[variable.type](f"{comp}::{var}", variable.item_value(value))
                except Exception as exc:  # noqa: BLE001
                    raise EngineError(engine, f"cannot set {comp}.{var} = {value!r}: {exc}", comp, rows[k, 0]) from None
            read(rows[k], rows[k, 0])
        sim.terminate()
        _inputs_to_step_start(rows, system, cols, by_step, n_steps)
    finally:
        sim.free()
    return _result(engine, system, cols, rows, n_steps, step_time, _time.perf_counter() - t_wall)


def _result(
    engine: str,
    system: EngineSystem,
    cols: list[tuple[str, str]],
    rows: np.ndarray,
    n: int,
    step_time: float,
    wall: float,
) -> EngineResult:
    columns = ["time"] + [f"{c}.{v}" for c, v in cols]
    units = ["s"] + [system.components[c][v].unit for c, v in cols]
    return EngineResult(engine, columns, units, rows, n, step_time, wall)


RUNNERS = {"libcosim": run_libcosim, "ecos": run_ecos}


def run(
    engine: str,
    ssp_path: str | Path,
    stop: float | None = None,
    step: float | None = None,
    events: list[Event] | None = None,
    record: list[tuple[str, str]] | None = None,
    out: str | Path | None = None,
) -> EngineResult:
    """Run ``ssp_path`` in ``engine`` (one of :data:`ENGINES`) and write the CSV to ``out`` if given.

    ``stop``, ``step``, ``events`` and ``record`` default to the SSP's (see :func:`run_libcosim`).

    Raises
    ------
    EngineError
        Bad input (file, stop, step, event, variable) or a failed run, as one line.
    """
    if engine not in RUNNERS:
        raise EngineError(engine, f"unknown engine; expected one of {', '.join(ENGINES)}", bad_input=True)
    result = RUNNERS[engine](ssp_path, stop, step, events, record)
    if out is not None:
        rec = CsvRecorder(out)
        rec.start(result.columns, result.units)
        try:
            rec.write(result.rows)
        finally:
            rec.close()
    return result


@command
def main(argv: list[str] | None = None) -> int:
    parser = Parser(
        prog="python -m cosim.engines", description="Run an exported .ssp in libcosim or ECOS (docs/interop.md)."
    )
    parser.add_argument("engine", choices=ENGINES)
    parser.add_argument("ssp", help="the .ssp archive (python -m cosim.ssp export ...)")
    parser.add_argument("--stop", type=float, help="stop time [s] (default: the SSD's DefaultExperiment)")
    parser.add_argument("--step", type=float, help="macro step [s] (default: the stepSize of our annotation)")
    parser.add_argument("-o", "--out", help="CSV file to write (default: <ssp stem>_<engine>.csv)")
    args = parser.parse_args(argv)
    out = args.out or f"{Path(args.ssp).stem}_{args.engine}.csv"
    try:
        result = run(args.engine, args.ssp, args.stop, args.step, out=out)
    except EngineError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2 if exc.bad_input else 1
    except RecordingError as exc:  # the CSV cannot be written (a full disk): one line, not a traceback
        print(f"error: {exc}", file=sys.stderr)
        return 1
    print(f"{args.engine}: {result.steps} steps, {result.us_per_step:.1f} us per macro step; {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
