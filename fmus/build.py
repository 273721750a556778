"""Build the component FMUs: one path for every folder in ``fmus/``.

``python -m fmus.build [plant controller flowfield] [--out DIR] [--force]``

For a component folder it

1. stages the folder and the framework ``fmus/common`` (a component imports no other component) as a
   package of the component's own name (``robofish_plant``...), so two FMUs loaded in one process never share
   a module by accident (pythonfmu runs every FMU in the host's interpreter), with the component's compiled
   twins (``*_native.c``, :mod:`fmus.common.native`) compiled into it where a C compiler is found;
2. writes the entry script pythonfmu needs and builds the FMU with ``pythonfmu.FmuBuilder``;
3. post-processes ``modelDescription.xml``: SI ``UnitDefinitions`` and ``unit=`` on every Real, the declared
   ``min`` / ``max`` of the parameters, the items of every switch (a parameter declared with ``choices``, an
   Integer 1..n; :func:`_write_switches`) and ``ModelStructure/InitialUnknowns`` (pythonfmu writes none of
   them), and the ``dependencies`` of each output on the inputs it feeds through from, declared by the ports'
   ``depends_on`` (``Outputs``) and ``initial_depends_on`` (``InitialUnknowns``);
4. checks the result with ``fmpy.validation.validate_fmu`` and fails on any problem.

An FMU is rebuilt only when it is missing or its recorded source digest (all staged files, this script, the
pythonfmu version) differs from the sources now. The master calls :func:`ensure_built` for the same check.
"""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
import importlib
import json
import os
import shutil
import sys
import tempfile
import zipfile
from pathlib import Path
from typing import Callable
from xml.etree import ElementTree as ET

import pythonfmu

from . import COMPONENTS
from .common import native
from .common.component import bounds_of, choices_of
from .common.units import base_exponents

PACKAGE_DIR = Path(__file__).resolve().parent
COMMON_DIR = PACKAGE_DIR / "common"


BUILD_INFO = "robofish_build.json"
_IGNORE = shutil.ignore_patterns("__pycache__", "*.pyc", "tests")


class BuildError(RuntimeError):
    """An FMU could not be built or does not validate."""


def default_out_dir() -> Path:
    """Where FMUs are built: ``$ROBOFISH_FMU_DIR``, else ``build/fmus`` of a source checkout, else a user cache."""
    if os.environ.get("ROBOFISH_FMU_DIR"):
        return Path(os.environ["ROBOFISH_FMU_DIR"])
    repo = PACKAGE_DIR.parent
    if (repo / "pyproject.toml").is_file():
        return repo / "build" / "fmus"
    return Path.home() / ".cache" / "robofish-cosim" / "fmus"


def _staged_dirs(component_dir: Path) -> list[tuple[Path, str]]:
    """``(folder, name in the staged package)`` of everything a component's FMU is made from: its own folder and
    the framework."""
    return [(COMMON_DIR, "common"), (component_dir, component_dir.name)]


def _source_files(component_dir: Path) -> list[tuple[str, Path]]:
    files = []
    for root, arc in _staged_dirs(component_dir):
        for f in sorted(root.rglob("*")):
            if (
                f.is_file()
                and "__pycache__" not in f.parts
                and f.suffix != ".pyc"
                and "tests" not in f.relative_to(root).parts
            ):
                files.append((f"{arc}/{f.relative_to(root).as_posix()}", f))
    return files


def source_digest(component_dir: Path) -> str:
    """SHA-256 over everything an FMU is made from (staged files, this script, the pythonfmu version)."""
    h = hashlib.sha256()
    h.update(pythonfmu.__version__.encode())
    h.update(Path(__file__).read_bytes())
    for arc, f in _source_files(Path(component_dir)):
        h.update(arc.encode())
        h.update(f.read_bytes())
    return h.hexdigest()


def fmu_path(component: str, out_dir: Path | None = None) -> Path:
    """Path of our component's FMU (``plant`` -> ``<out>/FishPlant.fmu``)."""
    return Path(out_dir or default_out_dir()) / f"{COMPONENTS[component]}.fmu"


def recorded_digest(fmu: Path) -> str | None:
    """The source digest recorded in an FMU at build time, or None if absent or unreadable."""
    try:
        with zipfile.ZipFile(fmu) as z:
            return json.loads(z.read(f"resources/{BUILD_INFO}"))["source_digest"]
    except (OSError, KeyError, ValueError, zipfile.BadZipFile):
        return None


def is_stale(component_dir: Path, fmu: Path) -> bool:
    """True if ``fmu`` is missing or was built from other sources than ``component_dir`` holds now."""
    return not Path(fmu).is_file() or recorded_digest(fmu) != source_digest(component_dir)


def _forget_modules(prefixes: tuple[str, ...]) -> None:
    # pythonfmu imports the entry script and the staged package by name; a module left from an earlier
    # build of the same component would be used instead of the new sources.
    for name in list(sys.modules):
        if name.split(".")[0] in prefixes:
            del sys.modules[name]


def _entry_script(package: str, component: str, class_name: str) -> str:
    return f'''"""FMU entry point generated by fmus/build.py; the model is in {package}/{component}/."""
from {package}.{component} import fmu as _wrapper

# pythonfmu 0.7.0 re-executes this file at every instantiation and then releases one reference to this
# module's globals too many; pin one reference per execution so repeated instantiation stays safe.
globals().setdefault("_GLOBALS_PINS", []).append(globals())


class {class_name}(_wrapper.{class_name}):
    """{class_name} FMU."""
'''


def _unit_and_start(model_cls: type, name: str) -> tuple[str | None, float | None]:
    for port in model_cls.INPUTS:
        if port.name == name:
            return port.unit, port.start
    for port in model_cls.OUTPUTS:
        if port.name == name:
            return port.unit, None
    for f in dataclasses.fields(model_cls.Parameters):
        if f.name == name:
            return f.metadata.get("unit") or None, f.default
    return None, None


def _write_bounds(variables: ET.Element, model_cls: type) -> None:
    """FMI ``min`` / ``max`` on each parameter declared with bounds (pythonfmu 0.7.0 writes neither).

    FMI's bounds are inclusive: an exclusive bound (``> 0``) is written as the bound itself and enforced by
    the parameter check (see :class:`fmus.common.component.Bounds`).
    """
    fields = {f.name: f for f in dataclasses.fields(model_cls.Parameters)}
    for sv in variables.findall("ScalarVariable"):
        field = fields.get(sv.get("name")) if sv.get("causality") == "parameter" else None
        if field is None:
            continue
        bounds = bounds_of(field)
        real, integer = sv.find("Real"), sv.find("Integer")
        element = real if real is not None else integer
        for attribute, value in (("min", bounds.min), ("max", bounds.max)):
            if value is None:
                continue
            if element is None:
                raise BuildError(
                    f"{model_cls.__name__}: parameter {field.name!r} has bounds but is not Real or Integer"
                )
            element.set(attribute, repr(float(value)) if real is not None else str(int(value)))


#: The tool name of our ``VendorAnnotations``, which list each switch's items (see :func:`_write_switches`).
SWITCHES_TOOL = "robofish-cosim"


def _write_switches(root: ET.Element, variables: ET.Element, model_cls: type) -> None:
    """Every switch (a parameter declared with ``choices``) as an FMI Integer valued 1, 2, ... by its items.

    Not an FMI ``Enumeration``: libcosim 0.0.6 and ECOS 0.7.2 ignore Enumeration variables altogether (libcosim
    logs "FMI 2.0 Enumeration variable type not supported, variable ... will be ignored", ECOS "No variable
    named 'mode' of type int"), so neither could select the variant. An Integer every host sets. Its ``min`` /
    ``max`` bound it to the items, its description ends with them (``[1 = PM, 2 = VMM]``), and the items are
    declared in ``VendorAnnotations`` (tool :data:`SWITCHES_TOOL`), from which our master and SSP export
    translate the names scenarios use (:func:`switch_items`).
    """
    fields = {f.name: f for f in dataclasses.fields(model_cls.Parameters) if choices_of(f)}
    if not fields:
        return
    switches = ET.Element("Switches")
    for sv in variables.findall("ScalarVariable"):
        field = fields.get(sv.get("name")) if sv.get("causality") == "parameter" else None
        if field is None:
            continue
        integer = sv.find("Integer")
        if integer is None:
            raise BuildError(f"{model_cls.__name__}: switch {field.name!r} is not registered as an Integer")
        names = choices_of(field)
        integer.set("min", "1")
        integer.set("max", str(len(names)))
        items = ", ".join(f"{k} = {n}" for k, n in enumerate(names, start=1))
        sv.set("description", f"{sv.get('description', '')} [{items}]".strip())
        switch = ET.SubElement(switches, "Switch", name=field.name)
        for value, name in enumerate(names, start=1):
            ET.SubElement(switch, "Item", name=name, value=str(value))
    annotations = ET.Element("VendorAnnotations")
    ET.SubElement(annotations, "Tool", name=SWITCHES_TOOL).append(switches)
    root.insert(list(root).index(variables), annotations)  # FMI 2.0 order: ..., VendorAnnotations, ModelVariables


def switch_items(xml: bytes) -> dict[str, tuple[tuple[str, int], ...]]:
    """``{variable: ((item name, value), ...)}`` of a model description's switches.

    Ours (:func:`_write_switches`), and every FMI ``Enumeration`` variable by its declared type, so that a
    scenario can name the items of any FMU's switch.
    """
    root = ET.fromstring(xml)
    out: dict[str, tuple[tuple[str, int], ...]] = {}
    types = {
        t.get("name"): tuple((i.get("name"), int(i.get("value"))) for i in t.findall("Enumeration/Item"))
        for t in root.findall("TypeDefinitions/SimpleType")
        if t.find("Enumeration") is not None
    }
    for sv in root.findall("ModelVariables/ScalarVariable"):
        enumeration = sv.find("Enumeration")
        if enumeration is not None and enumeration.get("declaredType") in types:
            out[sv.get("name")] = types[enumeration.get("declaredType")]
    for tool in root.findall("VendorAnnotations/Tool"):
        if tool.get("name") == SWITCHES_TOOL:
            for switch in tool.findall("Switches/Switch"):
                out[switch.get("name")] = tuple((i.get("name"), int(i.get("value"))) for i in switch.findall("Item"))
    return out


def _write_output_dependencies(structure: ET.Element, variables: ET.Element, model_cls: type) -> None:
    """``dependencies`` / ``dependenciesKind`` on each ``Outputs/Unknown`` from the ports' ``depends_on``.

    An output without ``depends_on`` keeps neither attribute (FMI 2.0: it depends on every input).
    """
    try:
        deps = dict(zip((p.name for p in model_cls.OUTPUTS), model_cls.output_dependencies(), strict=False))
    except (TypeError, ValueError) as exc:
        raise BuildError(str(exc)) from exc
    svs = variables.findall("ScalarVariable")
    index_of = {sv.get("name"): i for i, sv in enumerate(svs, start=1)}
    input_index = []
    for port in model_cls.INPUTS:
        i = index_of.get(port.name)
        if i is None or svs[i - 1].get("causality") != "input":
            raise BuildError(f"{model_cls.__name__}: input {port.name!r} is not an input ScalarVariable")
        input_index.append(i)
    outputs = structure.find("Outputs")
    for unknown in outputs.findall("Unknown") if outputs is not None else []:
        name = svs[int(unknown.get("index")) - 1].get("name")
        if name not in deps:
            raise BuildError(f"{model_cls.__name__}: ModelStructure output {name!r} is not one of the model's OUTPUTS")
        if deps[name] is None:
            continue
        indices = sorted(input_index[k] for k in deps[name])
        unknown.set("dependencies", " ".join(map(str, indices)))
        unknown.set("dependenciesKind", " ".join(["dependent"] * len(indices)))


def _write_initial_unknowns(structure: ET.Element, variables: ET.Element, model_cls: type) -> None:
    """``ModelStructure/InitialUnknowns``: every output whose ``initial`` is not exact, with its dependencies.

    What an output depends on at the end of initialization: the inputs of the port's ``initial_depends_on``
    (else ``depends_on``; the model's ``initialize(t0, u)`` may set state from the inputs), and the parameters,
    all of them (the model is built from them, and no tool connects a parameter: listing them costs nothing).
    An output without a declaration keeps no attribute (FMI 2.0: it depends on every known).
    """
    deps = dict(zip((p.name for p in model_cls.OUTPUTS), model_cls.output_dependencies(initial=True), strict=False))
    svs = variables.findall("ScalarVariable")
    index_of = {sv.get("name"): i for i, sv in enumerate(svs, start=1)}
    input_index = [index_of[p.name] for p in model_cls.INPUTS]
    parameters = [i for i, sv in enumerate(svs, start=1) if sv.get("causality") == "parameter"]
    unknowns = ET.Element("InitialUnknowns")
    for index, sv in enumerate(svs, start=1):
        if sv.get("causality") != "output" or sv.get("initial") not in (None, "calculated", "approx"):
            continue
        unknown = ET.SubElement(unknowns, "Unknown", index=str(index))
        if deps.get(sv.get("name")) is None:
            continue
        indices = sorted([input_index[k] for k in deps[sv.get("name")]] + parameters)
        unknown.set("dependencies", " ".join(map(str, indices)))
        unknown.set("dependenciesKind", " ".join(["dependent"] * len(indices)))
    if len(unknowns):
        outputs = structure.find("Outputs")
        structure.insert(list(structure).index(outputs) + 1 if outputs is not None else 0, unknowns)


def _postprocess_model_description(xml: bytes, model_cls: type) -> bytes:
    root = ET.fromstring(xml)
    units: dict[str, dict[str, int]] = {}
    variables = root.find("ModelVariables")
    for sv in variables.findall("ScalarVariable"):
        real = sv.find("Real")
        if real is None:
            continue
        unit, start = _unit_and_start(model_cls, sv.get("name"))
        if not unit:
            raise BuildError(f"{model_cls.__name__}: Real variable {sv.get('name')!r} has no unit")
        units[unit] = base_exponents(unit)
        real.set("unit", unit)
        if start is not None and real.get("start") is not None:
            real.set("start", repr(float(start)))  # pythonfmu keeps 16 digits; a start value must round-trip
    unit_defs = ET.Element("UnitDefinitions")
    for name in sorted(units):
        unit_el = ET.SubElement(unit_defs, "Unit", name=name)
        if units[name]:
            ET.SubElement(unit_el, "BaseUnit", {b: str(e) for b, e in units[name].items()})
    children = list(root)
    position = children.index(root.find("CoSimulation")) + 1
    root.insert(position, unit_defs)

    _write_switches(root, variables, model_cls)
    _write_bounds(variables, model_cls)
    structure = root.find("ModelStructure")
    _write_output_dependencies(structure, variables, model_cls)
    # FMI 2.0: outputs whose initial is not exact belong to InitialUnknowns (we have no calculated parameters)
    _write_initial_unknowns(structure, variables, model_cls)
    ET.indent(root)
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True)


def build_component(component_dir: Path, class_name: str, out_dir: Path, package: str | None = None) -> Path:
    """Build one component folder into ``<out_dir>/<class_name>.fmu``.

    Parameters
    ----------
    component_dir : Path
        Folder with ``model.py`` and ``fmu.py``; ``fmu.py`` defines ``class_name`` (a ``ComponentSlave``).
    class_name : str
        FMU model name and entry class.
    out_dir : Path
        Destination folder (created).
    package : str, optional
        Name of the staged package inside the FMU; default ``robofish_<folder name>``.

    Returns
    -------
    Path
        The validated FMU.
    """
    component_dir = Path(component_dir).resolve()
    component = component_dir.name
    package = package or f"robofish_{component}"
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    target = out_dir / f"{class_name}.fmu"
    digest = source_digest(component_dir)
    _forget_modules((package, class_name))
    with tempfile.TemporaryDirectory(prefix=f"robofish_build_{component}_") as tmp:
        stage = Path(tmp) / "stage"
        pkg = stage / package
        pkg.mkdir(parents=True)
        (pkg / "__init__.py").write_text(f'"""{class_name} FMU sources (staged by fmus/build.py)."""\n')
        for folder, name in _staged_dirs(component_dir):
            shutil.copytree(folder, pkg / name, ignore=_IGNORE)
        _compile_native(component_dir, pkg / component)
        info = stage / BUILD_INFO
        info.write_text(json.dumps({"source_digest": digest, "component": component, "package": package}))
        script = stage / f"{class_name}.py"
        script.write_text(_entry_script(package, component, class_name))
        raw = Path(tmp) / "raw"
        sys.path.insert(0, str(stage))
        try:
            built = pythonfmu.FmuBuilder.build_FMU(
                script,
                dest=raw,
                project_files=[pkg, info],
                canGetAndSetFMUstate=True,
                canSerializeFMUstate=True,
            )
            model_cls = importlib.import_module(f"{package}.{component}.fmu").__dict__[class_name].model
        except Exception as exc:
            raise BuildError(f"{component_dir}: pythonfmu build failed: {exc}") from exc
        finally:
            sys.path.remove(str(stage))
        partial = out_dir / f".{class_name}.fmu.{os.getpid()}.partial"  # concurrent builds (workers) never share it
        _copy_with_description(built, partial, lambda data: _postprocess_model_description(data, model_cls))
        _forget_modules((package, class_name))
    return _publish(partial, target, f"{class_name}.fmu")


def _compile_native(component_dir: Path, staged: Path) -> None:
    """Compile the component's compiled twins (``*_native.c``) into its staged folder, where the FMU loads them
    (:mod:`fmus.common.native`). Without a C compiler the FMU is built without them and runs its Python path
    (the same numbers, slower); the build says so on stderr."""
    for source in sorted(component_dir.glob("*_native.c")):
        try:
            native.compile_library(source, staged)
        except RuntimeError as exc:
            print(f"fmus.build: {component_dir.name}: {exc}; the FMU runs its Python path", file=sys.stderr)


def _copy_with_description(built: Path, partial: Path, postprocess: Callable[[bytes], bytes]) -> None:
    """Copy the FMU ``built`` to ``partial``, its modelDescription.xml passed through ``postprocess``."""
    with zipfile.ZipFile(built) as src, zipfile.ZipFile(partial, "w", zipfile.ZIP_DEFLATED) as dst:
        for item in src.infolist():
            data = src.read(item.filename)
            if item.filename == "modelDescription.xml":
                data = postprocess(data)
            dst.writestr(item, data)


def _publish(partial: Path, target: Path, label: str) -> Path:
    """Validate the FMU ``partial`` and move it to ``target`` (atomic: a reader never sees a half-written FMU)."""
    from fmpy.validation import validate_fmu  # imported here: the pure models never need fmpy

    problems = validate_fmu(str(partial))
    if problems:
        partial.unlink()
        raise BuildError(f"{label} does not validate: " + "; ".join(p.strip() for p in problems))
    partial.replace(target)
    return target


def ensure_built(
    components: list[str] | None = None, out_dir: Path | None = None, force: bool = False
) -> dict[str, Path]:
    """Build our components that are missing or stale; return their FMU paths by component name."""
    return build_when_stale(components, Path(out_dir or default_out_dir()), force, fmu_path, is_stale, build_component)


def build_when_stale(
    components: list[str] | None,
    out_dir: Path,
    force: bool,
    path_of: Callable[[str, Path], Path],
    stale: Callable[[Path, Path], bool],
    build: Callable[[Path, str, Path], Path],
) -> dict[str, Path]:
    """Build the named components (default all) with ``build(folder, class name, out_dir)`` where
    ``stale(folder, fmu)`` or ``force``; return the FMU paths ``path_of(component, out_dir)`` by component."""
    paths = {}
    for component in components or list(COMPONENTS):
        if component not in COMPONENTS:
            raise BuildError(f"unknown component {component!r}; expected one of {', '.join(COMPONENTS)}")
        path = path_of(component, out_dir)
        if force or stale(PACKAGE_DIR / component, path):
            build(PACKAGE_DIR / component, COMPONENTS[component], out_dir)
        paths[component] = path
    return paths


def main(argv: list[str] | None = None, parser_class: type[argparse.ArgumentParser] = argparse.ArgumentParser) -> int:
    """Command line: build the named components (default all) when missing or stale.

    ``parser_class``: the master's ``robofish build`` passes its own parser (:class:`cosim.console.cli.Parser`); the
    FMUs' side imports nothing from the master.
    """
    description = __doc__.split("\n\n")[0].replace("``", "")  # the help text without the docstring's markup
    parser = parser_class(prog="python -m fmus.build", description=description)
    parser.add_argument(
        "components", nargs="*", metavar="COMPONENT", help=f"any of {', '.join(COMPONENTS)} (default: all)"
    )
    parser.add_argument(
        "--out", type=Path, default=None, help=f"output folder (default: {default_out_dir()}, for FMI 3.0 its fmi3/)"
    )
    parser.add_argument("--force", action="store_true", help="rebuild even if up to date")
    parser.add_argument(
        "--fmi", choices=("2", "3"), default="2", help="FMI version: 3 builds with pythonfmu3 (fmus/build3.py)"
    )
    args = parser.parse_args(argv)
    build = ensure_built
    if args.fmi == "3":
        from .build3 import ensure_built3 as build
    try:
        for name, path in build(args.components or None, args.out, args.force).items():
            print(f"{name}: {path}")
    except BuildError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
