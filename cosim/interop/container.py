"""The whole system as one FMU: an SSP archive built into an FMI 2.0 co-simulation container FMU.

``python -m cosim.ssp container steady_PM.ssp -o fish.fmu [--mode parallel|sequential] [--step H]``

fmu-manipulation-toolbox's container (``fmucontainer``) embeds the archive's FMUs in one FMU whose own binary
steps them at a fixed internal step and routes the connections: in parallel mode every embedded FMU steps from
the values of the previous step (our master's Jacobi), in sequential mode one after the other in the
container's order, each seeing the outputs of those before it (our Gauss-Seidel). An importer (Simulink,
Dymola, fmpy...) then runs the fish as one FMU.

The toolbox's own SSP import (``Assembly("X.ssp")``) reads the components and connections but drops what
the archive says beyond them (docs/interop.md): every parameter set (``.ssv``), so the embedded FMUs would
run their built-in defaults (VMM in still water for our PM or Karman archives); and the ``-sequential``
flag, so the container always steps in parallel. :func:`build` takes the toolbox's reading of the
structure and puts back, from our own reading of the same archive (:func:`cosim.interop.ssp.validate_ssp`):

- every start value of every component, baked into the container's description as a start value of the
  embedded FMU (the container sets it before initialization, as our master does);
- the scheduling mode and, for sequential mode, the embedded FMUs in our master's Gauss-Seidel order;
- the step size of our annotation (SSP 1.0 has none);
- every output of every component as a container output ``<component>.<variable>``, and every input
  that no connection drives (the set point ``controller.v_ref``) as a container input of the same name,
  starting at the archive's value, so a host can apply the events the archive's annotation holds.
"""

from __future__ import annotations

import logging
import shutil
import sys
import tempfile
import zipfile
from pathlib import Path
from typing import Any, TextIO

from ..inputs.scenario import Interface, Problem, Scenario, ScenarioError

#: The container's scheduling modes, by the name of our master's algorithm each one equals.
MODES = {"parallel": "jacobi", "sequential": "gauss-seidel"}


class ContainerError(RuntimeError):
    """The container could not be built (the toolbox refused the system)."""


def _require_toolbox() -> Any:
    try:
        from fmu_manipulation_toolbox import assembly
    except ImportError as exc:  # a dependency of the project: only a broken install lacks it
        raise ContainerError(f"fmu-manipulation-toolbox is not importable ({exc}); reinstall robofish-cosim") from None
    return assembly


def start_text(iface: Interface, name: str, value: Any, md_variable: Any | None = None) -> str:
    """A start value as the container's description holds it: FMI's text for the variable's type.

    Real values are written with the shortest round-trip ``repr`` (the container parses them back to the
    same double); Integer as decimal; Boolean as ``true``/``false``; a switch or an Enumeration named by its
    item (``"PM"``) as the item's integer value (the switch's items, else the FMU's declared type); String as is.
    """
    var = iface.variables[name]
    if var.type == "Real":
        return repr(float(value))
    if var.type == "Boolean":
        return "true" if bool(value) else "false"
    if var.type in ("Integer", "Enumeration"):
        if isinstance(value, str) and not isinstance(value, bool):
            # a switch's items (ours: an Integer with named items; any FMU's Enumeration), else the declared type's
            items = dict(getattr(var, "items", ()) or ())
            if not items:
                declared = getattr(getattr(md_variable, "declaredType", None), "items", None) or []
                items = {item.name: int(item.value) for item in declared}
            if value in items:
                return str(int(items[value]))
            raise ContainerError(f"{iface.source}: {name}: {value!r} is not an item of its enumeration")
        return str(int(value))
    return str(value)


def _md_variables(path: Path) -> dict[str, Any]:
    from fmpy import read_model_description

    return {v.name: v for v in read_model_description(str(path), validate=False).modelVariables}


def build(
    archive: str | Path,
    out: str | Path | None = None,
    mode: str | None = None,
    step: float | None = None,
    stream: TextIO | None = None,
) -> Path:
    """Build the container FMU of an SSP archive.

    Parameters
    ----------
    archive : str or Path
        The ``.ssp`` archive (ours, or any our master runs).
    out : str or Path, optional
        The FMU to write; default ``<archive stem>.fmu`` beside the archive.
    mode : {"parallel", "sequential"}, optional
        The container's scheduling: ``parallel`` equals our master's Jacobi run, ``sequential`` our
        Gauss-Seidel run in the archive's order. Default: the archive's algorithm (our annotation's).
    step : float, optional
        The container's internal step [s]; default the archive's (our annotation's) step.
    stream : file, optional
        Where the toolbox's warnings go (default ``sys.stderr``); its info messages are dropped.

    Returns
    -------
    Path
        The container FMU.

    Raises
    ------
    FileNotFoundError, ScenarioError
        Missing or invalid archive (as for a run).
    ContainerError
        The toolbox refused the system.
    """
    from ..stepping.algorithm import derive_order
    from .ssp import validate_ssp

    if mode is not None and mode not in MODES:
        raise ValueError(f"mode must be one of {', '.join(MODES)}, got {mode!r}")
    archive = Path(archive)
    scn, interfaces = validate_ssp(archive)
    if mode is None:
        mode = next(m for m, kind in MODES.items() if kind == scn.algorithm)
    multi = [c.name for c in scn.components.values() if c.step_multiple != 1]
    if multi:  # the container steps every embedded FMU at its one internal step
        raise ScenarioError(
            str(archive),
            [Problem(f"components.{c}.step_multiple", "the container steps every FMU at one step") for c in multi],
        )
    h = scn.step_size if step is None else float(step)
    if not h > 0:
        raise ScenarioError(str(archive), [Problem("--step", f"expected a positive step size [s], got {step!r}")])
    out = Path(out) if out is not None else archive.with_suffix(".fmu")
    assembly = _require_toolbox()
    with tempfile.TemporaryDirectory(prefix="robofish_container_") as tmp, _toolbox_log(stream or sys.stderr):
        work = Path(tmp)
        shutil.copyfile(archive, work / "system.ssp")
        try:
            asm = assembly.Assembly("system.ssp", default_step_size=h, fmu_directory=work)
            node = asm.root
            fmu_names = _rename(node, _fmu_names(scn, node))
            _complete(node, scn, interfaces, fmu_names)
            node.step_size = h
            node.sequential = mode == "sequential"
            if node.sequential:
                order = scn.order or derive_order(list(scn.components), scn.connections)[0]
                node.fmu_names_list = [fmu_names[c] for c in order]
            node.name = "fish.fmu"
            asm.make_fmu()
        except (assembly.AssemblyError, Exception) as exc:  # noqa: BLE001 - the toolbox raises its own kinds
            if isinstance(exc, (ScenarioError, ContainerError)):
                raise
            raise ContainerError(f"{archive}: fmu-manipulation-toolbox could not build the container: {exc}") from None
        out.parent.mkdir(parents=True, exist_ok=True)
        partial = out.with_name(f".{out.name}.partial")
        shutil.copyfile(work / "fish.fmu", partial)
        partial.replace(out)
    return out


def _fmu_names(scn: Scenario, node: Any) -> dict[str, str]:
    """Our component name -> the toolbox's name of its embedded FMU (its SSP import keeps the SSD's order)."""
    names = list(node.fmu_names_list)
    if len(names) != len(scn.components):
        raise ContainerError(
            f"the toolbox read {len(names)} components, the archive has {len(scn.components)} ({', '.join(names)})"
        )
    mapping = dict(zip(scn.components, names, strict=True))
    for comp, fmu_name in mapping.items():
        if Path(node.fmu_path(fmu_name)).name != Path(scn.components[comp].fmu).name:
            raise ContainerError(f"component {comp!r}: the toolbox embeds {fmu_name}, not {scn.components[comp].fmu}")
    return mapping


def _rename(node: Any, fmu_names: dict[str, str]) -> dict[str, str]:
    """Name each embedded FMU after its component (``plant.fmu``...): the container names the local variable
    of a link ``<embedded name>.<port>``, which would clash with an output ``<component>.<port>`` whenever an
    FMU's file is named after its component (``flowfield``); ``<component>_fmu`` cannot clash."""
    from fmu_manipulation_toolbox.assembly import Connection, Port

    new = {comp: f"{comp}_fmu.fmu" for comp in fmu_names}
    by_old = {old: new[comp] for comp, old in fmu_names.items()}
    node.fmu_paths = {by_old[old]: node.fmu_path(old) for old in node.fmu_names_list}
    node.fmu_names_list = [by_old[old] for old in node.fmu_names_list]
    node.links = [
        Connection(Port(by_old[a.fmu_name], a.port_name), Port(by_old[b.fmu_name], b.port_name))
        for a, b in ((c.from_port, c.to_port) for c in node.links)
    ]
    return new


def _complete(node: Any, scn: Scenario, interfaces: dict[str, Interface], fmu_names: dict[str, str]) -> None:
    """Put back what the toolbox's SSP import drops: start values, outputs, the undriven inputs."""
    driven = {(c.dst_comp, c.dst_var) for c in scn.connections}
    for comp, spec in scn.components.items():
        iface = interfaces[comp]
        fmu_name = fmu_names[comp]
        md_vars = _md_variables(iface.fmu_path) if iface.fmu_path is not None else {}
        for var, value in spec.start.items():
            node.add_start_value(fmu_name, var, start_text(iface, var, value, md_vars.get(var)))
        for var in iface.variables.values():
            if var.causality == "output":
                node.add_output(fmu_name, var.name, f"{comp}.{var.name}")
            elif var.causality == "input" and (comp, var.name) not in driven:
                node.add_input(f"{comp}.{var.name}", fmu_name, var.name)


class _toolbox_log:
    """The toolbox's warnings and errors on ``stream`` while building, its info messages dropped."""

    def __init__(self, stream: TextIO) -> None:
        self.stream = stream

    def __enter__(self) -> "_toolbox_log":
        self.logger = logging.getLogger("fmu_manipulation_toolbox")
        self.saved = (self.logger.level, list(self.logger.handlers), self.logger.propagate)
        handler = logging.StreamHandler(self.stream)
        handler.setFormatter(logging.Formatter("fmucontainer: %(levelname)s: %(message)s"))
        self.logger.handlers = [handler]
        self.logger.setLevel(logging.WARNING)
        self.logger.propagate = False
        return self

    def __exit__(self, *exc: Any) -> None:
        self.logger.setLevel(self.saved[0])
        self.logger.handlers = self.saved[1]
        self.logger.propagate = self.saved[2]


def container_txt(fmu: str | Path) -> str:
    """The container's own description (``resources/container.txt``), for inspection and the tests."""
    with zipfile.ZipFile(fmu) as z:
        return z.read("resources/container.txt").decode()


# -- the CLI: a sub-command of ``python -m cosim.ssp`` -----------------------------------------------------
def add_parser(sub: Any) -> None:
    """Add ``container`` to the sub-commands of ``python -m cosim.ssp``."""
    c = sub.add_parser("container", help="build the whole system of an .ssp archive as one FMI 2.0 FMU")
    c.add_argument("archive", type=Path, help="the SSP archive, e.g. steady_PM.ssp")
    c.add_argument(
        "-o", "--out", type=Path, default=None, metavar="FILE.fmu", help="the FMU to write (default: <archive>.fmu)"
    )
    c.add_argument(
        "--mode",
        choices=tuple(MODES),
        default=None,
        help="parallel = our Jacobi, sequential = our Gauss-Seidel (default: the archive's algorithm)",
    )
    c.add_argument("--step", type=float, default=None, metavar="H", help="internal step [s] (default: the archive's)")


def main_args(args: Any, err: TextIO) -> int:
    """Run the ``container`` sub-command; exit status 0 written, 1 the toolbox failed, 2 bad input."""
    from fmus.build import BuildError

    from ..inputs.scenario import report_input_error

    try:
        out = build(args.archive, args.out, mode=args.mode, step=args.step, stream=err)
    except (FileNotFoundError, ScenarioError, BuildError) as exc:
        return report_input_error(exc, err)
    except ContainerError as exc:
        print(f"error: {exc}", file=err)
        return 1
    print(out)
    return 0
