"""SSP 1.0: a scenario variant exported as a tool-neutral ``.ssp`` archive, and an ``.ssp`` read back as a scenario.

``python -m cosim.ssp export steady.json --variant PM -o steady_PM.ssp`` writes a zip with

- ``SystemStructure.ssd``: one ``ssd:Component`` per component (its FMU under ``resources/``, a connector per
  input, output and parameter with its type and unit), the connections, ``ssd:Units`` from the FMUs' unit
  definitions, ``ssd:DefaultExperiment`` start and stop;
- ``resources/<component>.ssv``: the values the run sets before initialization (component start values, the
  variant's overrides, events at the start time), bound to the component by ``ssd:ParameterBindings``; every
  set is named after the variant;
- what SSP 1.0 cannot express (step size, algorithm, order, initialization sweeps, step multiples, events
  after the start, recording, metrics) in an ``ssc:Annotation`` of type :data:`ANNOTATION_TYPE`, whose schema
  is ``cosim/data/ssp_master.xsd``. Other tools ignore it.

:func:`read_ssp` goes the other way: it checks the SSD and SSV files against the SSP XSDs fmpy ships and
converts them into the scenario dict the JSON loader reads, with the FMU paths relative to the extraction
folder; :func:`validate_ssp` runs that dict through :func:`cosim.inputs.scenario.validate`, so an SSP system gets the
JSON scenario's validation and run path. Format and limits: ``docs/ssp.md``.
"""

from __future__ import annotations

import argparse
import atexit
import functools
import math
import shutil
import sys
import tempfile
import zipfile
from dataclasses import dataclass
from pathlib import Path, PurePosixPath
from typing import Any, TextIO
from urllib.parse import unquote, urlparse

from ..components.watchdog import DEFAULT_STEP_TIMEOUT
from ..console.cli import Parser, command
from ..inputs.scenario import (
    ALL_OUTPUTS,
    Interface,
    Problem,
    Scenario,
    ScenarioError,
    key_path,
    report_input_error,
    validate,
)

SSD_NS = "http://ssp-standard.org/SSP1/SystemStructureDescription"
SSC_NS = "http://ssp-standard.org/SSP1/SystemStructureCommon"
SSV_NS = "http://ssp-standard.org/SSP1/SystemStructureParameterValues"
#: Namespace of the elements inside our annotation (schema: ``cosim/data/ssp_master.xsd``).
MASTER_NS = "urn:org.robofish-cosim:ssp-master:1"
#: ``ssc:Annotation/@type`` of the annotation our master reads and other tools ignore.
ANNOTATION_TYPE = "org.robofish-cosim.master"
OSP_ANNOTATION_TYPE = "com.opensimulationplatform"
SSD_FILE = "SystemStructure.ssd"
FMU_TYPE = "application/x-fmu-sharedlibrary"
PARAMETER_SET_TYPE = "application/x-ssp-parameter-set"
MASTER_XSD = Path(__file__).resolve().parents[1] / "data" / "ssp_master.xsd"

_PREFIXES = {SSD_NS: "ssd:", SSC_NS: "ssc:", SSV_NS: "ssv:", MASTER_NS: "rfm:"}
_CONNECTOR_KINDS = ("input", "output", "parameter", "calculatedParameter")
_ZIP_TIME = (1980, 1, 1, 0, 0, 0)  # fixed member times: the same scenario exports to the same bytes


def _q(ns: str, tag: str) -> str:
    return f"{{{ns}}}{tag}"


def _short(text: str) -> str:
    """``{namespace}Tag`` -> ``ssd:Tag`` in lxml's messages."""
    for ns, prefix in _PREFIXES.items():
        text = text.replace(f"{{{ns}}}", prefix)
    return text


# -- schemas ------------------------------------------------------------------------------------------
def schema_dir() -> Path:
    """The SSP 1.0 XSDs shipped with fmpy (``fmpy/ssp/schema``)."""
    import fmpy

    return Path(fmpy.__file__).resolve().parent / "ssp" / "schema"


@functools.lru_cache(maxsize=None)
def _schema(name: str) -> Any:
    from lxml import etree

    path = MASTER_XSD if name == "master" else schema_dir() / name
    return etree.XMLSchema(etree.parse(str(path)))


def ssd_schema() -> Any:
    """``lxml.etree.XMLSchema`` of SSP 1.0 ``SystemStructureDescription.xsd``."""
    return _schema("SystemStructureDescription.xsd")


def ssv_schema() -> Any:
    """``lxml.etree.XMLSchema`` of SSP 1.0 ``SystemStructureParameterValues.xsd``."""
    return _schema("SystemStructureParameterValues.xsd")


def master_schema() -> Any:
    """``lxml.etree.XMLSchema`` of our annotation's content (``cosim/data/ssp_master.xsd``)."""
    return _schema("master")


def schema_problems(schema: Any, doc: Any, where: str) -> list[Problem]:
    """One :class:`Problem` per XSD violation of ``doc`` (an lxml tree or element), located ``<where> line N``."""
    if schema.validate(doc):
        return []
    return [Problem(f"{where} line {e.line}", _short(e.message)) for e in schema.error_log]


# -- export -------------------------------------------------------------------------------------------
def _format_value(vtype: str, value: Any) -> str:
    if vtype == "Real":
        return repr(float(value))  # shortest round-trip text: read back, the same double
    if vtype == "Boolean":
        return "true" if value else "false"
    if vtype in ("Integer", "Enumeration"):
        return str(int(value))
    return str(value)


def _value_element(vtype: str) -> str:
    return "Integer" if vtype == "Enumeration" else vtype  # an enumeration's value as its integer


def _choose_variant(scn: Scenario, variant: str | None, problems: list[Problem]) -> tuple[str | None, dict]:
    if not scn.variants:
        if variant not in (None, "default"):
            problems.append(
                Problem("--variant", f"no variant {variant!r}; the scenario has none (its one run is 'default')")
            )
        return None, {}
    if variant is None:
        problems.append(Problem("--variant", f"expected one of the scenario's variants: {', '.join(scn.variants)}"))
        return None, {}
    if variant not in scn.variants:
        problems.append(Problem("--variant", f"no variant {variant!r}; the scenario has {', '.join(scn.variants)}"))
        return None, {}
    return variant, scn.variants[variant]


def _event_text(ev: Any) -> str:
    return f"t = {ev.time:g} s (" + ", ".join(f"{c}.{v} = {x!r}" for c, v, x in ev.sets) + ")"


def events_warning(out: Path, later: list) -> str:
    """The one line :func:`export` prints when events after the start go into the annotation only."""
    which = "the event at " if len(later) == 1 else "the events at "
    return (
        f"warning: {out}: SSP 1.0 has no events; {which}"
        + "; ".join(_event_text(ev) for ev in later)
        + f" {'is' if len(later) == 1 else 'are'} kept in the {ANNOTATION_TYPE} annotation only: "
        "our master applies it, other tools ignore it"
    )


def _exportable(scn: Scenario, variant: str | None, reject_events: bool) -> tuple[str | None, dict, list]:
    """The variant chosen, its overrides and the events after the start, or the scenario's problems raised."""
    problems: list[Problem] = []
    vname, overrides = _choose_variant(scn, variant, problems)
    for c in scn.components.values():
        if c.model is not None:
            problems.append(
                Problem(key_path(c.where, "model"), "runs in-process and has no FMU; an SSP system is made of FMUs")
            )
    later = [ev for ev in scn.events if ev.step_index > 0]
    if later and reject_events:
        problems.append(
            Problem(
                later[0].where,
                "SSP 1.0 has no events (--reject-events), and the scenario sets values at "
                + "; ".join(_event_text(ev) for ev in later),
            )
        )
    if problems:
        raise ScenarioError(scn.source, problems)
    return vname, overrides, later


def _fmu_members(scn: Scenario, interfaces: dict) -> dict[Path, str]:
    """One copy of each FMU file under resources/: its path in the archive, by the file."""
    sources: dict[Path, str] = {}
    for name in scn.components:
        path = Path(interfaces[name].fmu_path).resolve()
        if path not in sources:
            arc = f"resources/{path.name}"
            sources[path] = arc if arc not in sources.values() else f"resources/{path.stem}_{name}.fmu"
    return sources


def _check_own_output(root: Any, master: Any, ssv_files: dict[str, bytes]) -> None:
    """The exported system description, its annotation and parameter sets against their schemas."""
    from lxml import etree

    problems = schema_problems(ssd_schema(), root, SSD_FILE) + schema_problems(master_schema(), master, SSD_FILE)
    for arc, data in ssv_files.items():
        problems += schema_problems(ssv_schema(), etree.fromstring(data), arc)
    if problems:  # our own output: a bug, not the user's scenario
        raise RuntimeError(
            "the exported system does not validate: " + "; ".join(f"{p.where}: {p.what}" for p in problems)
        )


def export(
    scenario_path: str | Path,
    variant: str | None = None,
    out_path: str | Path | None = None,
    fmu_dir: Path | None = None,
    reject_events: bool = False,
    stream: TextIO | None = None,
) -> Path:
    """Write one variant of a scenario as an SSP 1.0 archive.

    Parameters
    ----------
    scenario_path : str or Path
        Scenario JSON file; validated as the master does (our FMUs are built when missing or stale).
    variant : str, optional
        The variant to export; required when the scenario has variants.
    out_path : str or Path, optional
        The ``.ssp`` to write; default ``<scenario stem>_<variant>.ssp`` in the current folder.
    fmu_dir : Path, optional
        Where our FMUs are built (default :func:`fmus.build.default_out_dir`).
    reject_events : bool
        Fail if the scenario has events after the start time (SSP 1.0 has no events; they would otherwise be
        kept in our annotation only, and other tools would run without them).
    stream : file, optional
        Where the warning about events goes (default ``sys.stderr``).

    Returns
    -------
    Path
        The archive written.

    Raises
    ------
    FileNotFoundError, ScenarioError
        Missing or invalid scenario, unknown variant, an in-process ``"model"`` component, or events after the
        start with ``reject_events``.
    """
    from fmpy import read_model_description
    from lxml import etree

    stream = stream or sys.stderr
    scn, interfaces = validate(scenario_path, fmu_dir=fmu_dir)
    vname, overrides, later = _exportable(scn, variant, reject_events)
    set_name = vname or "default"
    starts = _start_values(scn, overrides)

    sources = _fmu_members(scn, interfaces)
    mds = {path: read_model_description(str(path), validate=False) for path in sources}

    ssd = functools.partial(_q, SSD_NS)
    system_name = scn.name + (f"_{vname}" if vname else "")
    root = etree.Element(
        ssd("SystemStructureDescription"), nsmap={"ssd": SSD_NS, "ssc": SSC_NS}, version="1.0", name=system_name
    )
    if scn.description:
        root.set("description", scn.description)
    root.set("generationTool", "robofish-cosim (python -m cosim.ssp export)")
    system = etree.SubElement(root, ssd("System"), name=system_name)
    elements = etree.SubElement(system, ssd("Elements"))
    ssv_files: dict[str, bytes] = {}
    for name in scn.components:
        path = Path(interfaces[name].fmu_path).resolve()
        arc = f"resources/{name}.ssv"
        elements.append(_component_element(name, sources[path], mds[path], interfaces[name], arc))
        ssv_files[arc] = _parameter_set(set_name, starts[name], interfaces[name])
    if scn.connections:
        connections = etree.SubElement(system, ssd("Connections"))
        for cn in scn.connections:
            etree.SubElement(
                connections,
                ssd("Connection"),
                startElement=cn.src_comp,
                startConnector=cn.src_var,
                endElement=cn.dst_comp,
                endConnector=cn.dst_var,
            )
    units = _units_element(root.iterfind(f".//{{{SSC_NS}}}Real"), mds.values())
    if units is not None:
        root.append(units)
    etree.SubElement(root, ssd("DefaultExperiment"), startTime=repr(scn.start_time), stopTime=repr(scn.stop_time))
    annotation = etree.SubElement(
        etree.SubElement(root, ssd("Annotations")), _q(SSC_NS, "Annotation"), type=ANNOTATION_TYPE
    )
    annotation.append(_master_element(scn, interfaces, vname, later))

    _check_own_output(root, annotation[0], ssv_files)
    out = Path(out_path) if out_path is not None else Path(f"{system_name}.ssp")
    members = {SSD_FILE: etree.tostring(root, xml_declaration=True, encoding="UTF-8", pretty_print=True), **ssv_files}
    _write_zip(out, members, {arc: path for path, arc in sources.items()})
    if later:
        stream.write(events_warning(out, later) + "\n")
    return out


def _start_values(scn: Scenario, overrides: dict[tuple[str, str], Any]) -> dict[str, dict[str, Any]]:
    """Per component, the values the run sets before initialization, in its order of precedence."""
    starts = {name: dict(c.start) for name, c in scn.components.items()}
    for (comp, var), value in overrides.items():
        starts[comp][var] = value
    for ev in scn.events:
        if ev.step_index == 0:  # an event at the start time is a start value
            for comp, var, value in ev.sets:
                starts[comp][var] = value
    return starts


def _component_element(name: str, source: str, md: Any, iface: Interface, ssv_arc: str) -> Any:
    """``ssd:Component`` with a connector per input, output and parameter and the binding of its ``.ssv``."""
    from lxml import etree

    ssd, ssc = functools.partial(_q, SSD_NS), functools.partial(_q, SSC_NS)
    comp = etree.Element(ssd("Component"), name=name, type=FMU_TYPE, source=source, implementation="CoSimulation")
    connectors = etree.SubElement(comp, ssd("Connectors"))
    for v in md.modelVariables:
        if v.causality not in _CONNECTOR_KINDS:
            continue
        conn = etree.SubElement(connectors, ssd("Connector"), name=v.name, kind=v.causality)
        kind = iface.variables[v.name].type  # FMI 2.0's name, also for an FMI 3.0 FMU (Float64 is Real)
        if kind == "Real":
            t = etree.SubElement(conn, ssc("Real"))
            if iface.variables[v.name].unit:
                t.set("unit", iface.variables[v.name].unit)
        elif kind == "Enumeration":  # (none of ours: libcosim 0.0.6's SSP parser aborts on ssc:Enumeration)
            etree.SubElement(conn, ssc("Enumeration"), name=v.declaredType.name)
        else:
            etree.SubElement(conn, ssc(kind))
    if not len(connectors):
        comp.remove(connectors)
    etree.SubElement(
        etree.SubElement(comp, ssd("ParameterBindings")),
        ssd("ParameterBinding"),
        type=PARAMETER_SET_TYPE,
        source=ssv_arc,
    )
    return comp


def _parameter_set(set_name: str, values: dict[str, Any], iface: Interface) -> bytes:
    """An ``.ssv`` file: ``values`` typed by the component's variables.

    Every component gets a set of the same name (empty if nothing is set), so one parameter-set name selects
    the variant in tools that choose sets by name (ECOS).
    """
    from lxml import etree

    ssv = functools.partial(_q, SSV_NS)
    pset = etree.Element(ssv("ParameterSet"), nsmap={"ssv": SSV_NS}, version="1.0", name=set_name)
    params = etree.SubElement(pset, ssv("Parameters"))
    for var, value in values.items():
        variable = iface.variables[var]
        p = etree.SubElement(params, ssv("Parameter"), name=var)
        if variable.items:
            # a switch as its integer, which every tool applies (OMSimulator drops String and Enumeration
            # values), the item's name beside it for the reader
            name = next((n for n, k in variable.items if k == variable.item_value(value)), None)
            if name is not None:
                p.set("description", name)
            value = variable.item_value(value)
        etree.SubElement(p, ssv(_value_element(variable.type)), value=_format_value(variable.type, value))
    return etree.tostring(pset, xml_declaration=True, encoding="UTF-8", pretty_print=True)


def _units_element(reals: Any, mds: Any) -> Any:
    """``ssd:Units`` with the base units (from the FMUs' ``UnitDefinitions``) of the units ``reals`` use, or None."""
    from lxml import etree

    used = {r.get("unit") for r in reals if r.get("unit")}
    defined: dict[str, Any] = {}
    for md in mds:
        for u in md.unitDefinitions or []:
            defined.setdefault(u.name, u)
    names = sorted(used & defined.keys())
    if not names:
        return None
    ssc = functools.partial(_q, SSC_NS)
    units = etree.Element(_q(SSD_NS, "Units"))
    for uname in names:
        base = etree.SubElement(etree.SubElement(units, ssc("Unit"), name=uname), ssc("BaseUnit"))
        b = defined[uname].baseUnit
        if b is None:
            continue
        for k in ("kg", "m", "s", "A", "K", "mol", "cd", "rad"):
            if getattr(b, k):
                base.set(k, str(int(getattr(b, k))))
        if float(b.factor) != 1.0:
            base.set("factor", repr(float(b.factor)))
        if float(b.offset) != 0.0:
            base.set("offset", repr(float(b.offset)))
    return units


def _write_zip(out: Path, members: dict[str, bytes], files: dict[str, Path]) -> None:
    """The archive, written beside ``out`` and renamed over it (a reader never sees half an archive)."""
    out.parent.mkdir(parents=True, exist_ok=True)
    partial = out.with_name(f".{out.name}.partial")
    with zipfile.ZipFile(partial, "w") as z:

        def put(arc: str, data: bytes, compress: int) -> None:
            info = zipfile.ZipInfo(arc, _ZIP_TIME)
            info.compress_type = compress
            z.writestr(info, data)

        for arc, data in members.items():
            put(arc, data, zipfile.ZIP_DEFLATED)
        for arc, path in files.items():
            put(arc, path.read_bytes(), zipfile.ZIP_STORED)  # an FMU is a zip already
    partial.replace(out)


def _master_element(scn: Scenario, interfaces: dict[str, Interface], variant: str | None, later: list) -> Any:
    from lxml import etree

    m = functools.partial(_q, MASTER_NS)
    el = etree.Element(m("Master"), nsmap={"rfm": MASTER_NS}, version="1", stepSize=repr(scn.step_size))
    if variant:
        el.set("variant", variant)
    for name, c in scn.components.items():
        if c.step_multiple != 1:
            etree.SubElement(el, m("Element"), name=name, stepMultiple=str(c.step_multiple))
    alg = etree.SubElement(el, m("Algorithm"), kind=scn.algorithm)
    if scn.init_sweeps is not None:
        alg.set("initSweeps", str(scn.init_sweeps))
    if scn.step_timeout != DEFAULT_STEP_TIMEOUT:
        alg.set("stepTimeout", repr(scn.step_timeout))
    for name in scn.order or []:
        etree.SubElement(alg, m("Order"), element=name)
    for ev in later:
        e = etree.SubElement(el, m("Event"), time=repr(ev.time))
        for comp, var, value in ev.sets:
            vtype = _value_element(interfaces[comp].variables[var].type)
            etree.SubElement(e, m("Set"), element=comp, variable=var, type=vtype, value=_format_value(vtype, value))
    rec = etree.SubElement(el, m("Recording"))  # no output folder: an SSP run writes to results/<archive stem>
    for ref in [ALL_OUTPUTS] if scn.record == ALL_OUTPUTS else scn.record:
        if ref == ALL_OUTPUTS:
            etree.SubElement(rec, m("AllOutputs"))
        else:
            comp, _, var = ref.partition(".")
            etree.SubElement(rec, m("Variable"), element=comp, name=var)
    if scn.set_point:
        comp, _, var = scn.set_point.partition(".")
        etree.SubElement(el, m("Metrics"), setPointElement=comp, setPointVariable=var)
    return el


# -- import -------------------------------------------------------------------------------------------
_EXTRACTED: list[str] = []


@atexit.register
def _remove_extracted() -> None:
    # kept to the end of the process: the FMUs in them run (and pythonfmu imports from them) until then
    for folder in _EXTRACTED:
        shutil.rmtree(folder, ignore_errors=True)


@dataclass
class SspSystem:
    """An SSP archive read as a scenario: the dict for :func:`cosim.inputs.scenario.validate` and where each part
    came from."""

    path: Path
    folder: Path
    data: dict[str, Any]
    where: dict[str, str]  # scenario path (``components.plant.start.v_ref``) -> ``file line N``
    units: list[tuple[str, str, str, str]]  # (component, variable, unit, location) declared in the SSD/SSV

    @property
    def anchor(self) -> Path:
        """The path the scenario is validated as: in the extraction folder, named after the archive."""
        return self.folder / self.path.name

    def relocate(self, p: Problem) -> Problem:
        """``p`` with its scenario path replaced by the SSD/SSV location it came from (longest match)."""
        best = ""
        for k in self.where:
            if len(k) > len(best) and (p.where == k or p.where.startswith(k) and p.where[len(k)] in ".["):
                best = k
        return Problem(self.where[best], p.what) if best else p


def _parse_xml(path: Path, arc: str, problems: list[Problem]) -> Any:
    from lxml import etree

    parser = etree.XMLParser(resolve_entities=False, no_network=True, huge_tree=False)
    try:
        return etree.parse(str(path), parser)
    except etree.XMLSyntaxError as exc:
        problems.append(Problem(f"{arc} line {exc.lineno}", f"not well-formed XML: {exc.msg}"))
    except OSError as exc:
        problems.append(Problem(arc, f"cannot read: {exc}"))
    return None


def _extract(path: Path) -> Path:
    src = str(path)
    if not path.is_file():
        if path.exists():
            raise ScenarioError(src, [Problem("", "expected an SSP archive (a zip file), got a folder")])
        raise FileNotFoundError(f"SSP file not found: {src}")
    if not zipfile.is_zipfile(path):
        raise ScenarioError(src, [Problem("", f"not a zip archive; an .ssp is a zip with {SSD_FILE} at its root")])
    from ..components.archive import ArchiveError, archive_problem, extract
    from ..components.slaves import process_folder  # removed at exit, or by a later run if this one is killed

    problem = archive_problem(path)  # the limits, before anything is written
    if problem:
        raise ScenarioError(src, [Problem(*problem)])
    folder = Path(tempfile.mkdtemp(prefix="ssp_", dir=process_folder()))
    _EXTRACTED.append(str(folder))
    try:
        extract(path, folder, _ssp_member)
    except (ArchiveError, OSError) as exc:
        raise ScenarioError(src, [Problem("", getattr(exc, "what", None) or f"cannot extract: {exc}")]) from None
    if not (folder / SSD_FILE).is_file():
        raise ScenarioError(src, [Problem("", f"no {SSD_FILE} at the archive's root (SSP 1.0 requires one)")])
    return folder


#: The members of an SSP archive that the conversion reads: the SSD, parameter and mapping files, FMUs.
_SSP_PARTS = (".ssd", ".ssv", ".ssm", ".ssb", ".fmu")


def _ssp_member(name: str) -> bool:
    return name == SSD_FILE or PurePosixPath(name).suffix.lower() in _SSP_PARTS


def _member(folder: Path, uri: str) -> tuple[Path | None, str]:
    """The file a relative URI in the SSD names, and its name in the archive (None if it is not a relative path)."""
    parsed = urlparse(uri)
    if parsed.scheme or parsed.netloc or uri.startswith("/"):
        return None, uri
    rel = PurePosixPath(unquote(parsed.path))
    if ".." in rel.parts:
        return None, uri
    return folder / Path(*rel.parts), rel.as_posix()


def _typed(kind: str, text: str) -> Any:
    """A value of an SSV/annotation type from its XML text; ValueError if it does not parse."""
    if kind == "Real":
        value = float(text)
        if not math.isfinite(value):
            raise ValueError(f"expected a finite number, got {text!r}")
        return value
    if kind == "Integer":
        return int(text)
    if kind == "Boolean":
        if text.strip() in ("true", "1"):
            return True
        if text.strip() in ("false", "0"):
            return False
        raise ValueError(f"expected true or false, got {text!r}")
    if kind in ("String", "Enumeration"):  # an ssv:Enumeration's value is the item's name
        return text
    raise ValueError(f"{kind} values are not supported (Real, Integer, Boolean, String, Enumeration)")


def read_ssp(path: str | Path) -> SspSystem:
    """Extract an SSP archive, check it against the SSP 1.0 XSDs and convert it to a scenario dict.

    Parameters
    ----------
    path : str or Path
        The ``.ssp`` archive.

    Returns
    -------
    SspSystem
        The scenario dict (FMU paths relative to the extraction folder) and the location of its parts.

    Raises
    ------
    FileNotFoundError
        If the file does not exist.
    ScenarioError
        Not a zip, no SSD, XML or XSD errors, or parts the master does not support, one line each.
    """
    path = Path(path)
    src = str(path)
    folder = _extract(path)
    problems: list[Problem] = []
    tree = _parse_xml(folder / SSD_FILE, SSD_FILE, problems)
    if tree is None:
        raise ScenarioError(src, problems)
    problems += schema_problems(ssd_schema(), tree, SSD_FILE)
    if problems:
        raise ScenarioError(src, problems)
    sys_ = SspSystem(path, folder, {}, {}, [])
    _convert(tree.getroot(), sys_, problems)
    if problems:
        raise ScenarioError(src, problems)
    return sys_


def _at(el: Any, arc: str = SSD_FILE) -> str:
    return f"{arc} line {el.sourceline}"


def _read_parameter_set(
    pset: Any, arc: str, prefix: str, problems: list[Problem]
) -> list[tuple[str, Any, str, str | None]]:
    """``(name, value, location, unit)`` of every parameter of an ``ssv:ParameterSet`` element."""
    v = functools.partial(_q, SSV_NS)
    out = []
    for p in pset.iter(v("Parameter")):
        where = _at(p, arc)
        name = prefix + p.get("name")
        value_el = next(
            (
                c
                for c in p
                if isinstance(c.tag, str) and c.tag.startswith(f"{{{SSV_NS}}}") and c.tag != v("Annotations")
            ),
            None,
        )
        if value_el is None:
            problems.append(Problem(where, f"parameter {name!r} has no value"))
            continue
        kind = value_el.tag.rpartition("}")[2]
        try:
            value = _typed(kind, value_el.get("value", ""))
        except ValueError as exc:
            problems.append(Problem(where, f"parameter {name!r}: {exc}"))
            continue
        out.append((name, value, where, value_el.get("unit") if kind == "Real" else None))
    return out


def _bindings(owner: Any, sys_: SspSystem, problems: list[Problem]) -> list[tuple[str, Any, str, str | None]]:
    """The parameters of every ``ssd:ParameterBinding`` of a component or system, in document order."""
    from lxml import etree

    d = functools.partial(_q, SSD_NS)
    out = []
    pbs = owner.find(d("ParameterBindings"))
    for pb in pbs if pbs is not None else []:
        if pb.tag != d("ParameterBinding"):
            continue
        where = _at(pb)
        if pb.get("type", PARAMETER_SET_TYPE) != PARAMETER_SET_TYPE:
            problems.append(
                Problem(where, f"parameter binding of type {pb.get('type')!r}; expected {PARAMETER_SET_TYPE}")
            )
            continue
        if pb.find(d("ParameterMapping")) is not None:
            problems.append(Problem(where, "ssd:ParameterMapping is not supported: name parameters as the FMU does"))
            continue
        if pb.get("sourceBase", "SSD") != "SSD":
            problems.append(
                Problem(where, "sourceBase='component' is not supported: give the source relative to the SSD")
            )
            continue
        prefix = pb.get("prefix", "")
        source = pb.get("source")
        values = pb.find(d("ParameterValues"))
        if source:
            file, arc = _member(sys_.folder, source)
            if file is None or not file.is_file():
                problems.append(Problem(where, f"parameter file {source!r} not found in the archive"))
                continue
            doc = _parse_xml(file, arc, problems)
            if doc is None:
                continue
            bad = schema_problems(ssv_schema(), doc, arc)
            if bad:
                problems += bad
                continue
            out += _read_parameter_set(doc.getroot(), arc, prefix, problems)
        elif values is not None:
            sets = [c for c in values if c.tag == _q(SSV_NS, "ParameterSet")]
            if len(sets) != 1:
                problems.append(Problem(where, "expected one ssv:ParameterSet in ssd:ParameterValues"))
                continue
            bad = schema_problems(ssv_schema(), etree.ElementTree(etree.fromstring(etree.tostring(sets[0]))), SSD_FILE)
            if bad:  # line numbers of the copy count from its own start
                problems.append(Problem(_at(sets[0]), "the inline ssv:ParameterSet does not validate: " + bad[0].what))
                continue
            out += _read_parameter_set(sets[0], SSD_FILE, prefix, problems)
        else:
            problems.append(Problem(where, "parameter binding without a source or ssd:ParameterValues"))
    return out


def _convert(root: Any, sys_: SspSystem, problems: list[Problem]) -> None:
    """Fill ``sys_.data`` (the scenario dict) and ``sys_.where`` from a schema-valid SSD root element."""
    d = functools.partial(_q, SSD_NS)
    data = sys_.data
    system = root.find(d("System"))
    description = root.get("description") or system.get("description")
    if description:
        data["description"] = description
    components, declared = _convert_components(system, sys_, problems)
    data["components"] = components
    data["connections"] = _convert_connections(system, declared, sys_, problems)
    experiment = root.find(d("DefaultExperiment"))
    time = _convert_stop(root, experiment, sys_, problems)
    master = _our_master(root, problems)
    if master is not None:
        time["step"] = float(master.get("stepSize"))
        sys_.where["time.step"] = _at(master)
    else:
        step = _osp_step(experiment)
        if step is not None:
            time["step"] = step
        else:
            problems.append(
                Problem(
                    _at(root),
                    f"no communication step size: SSP 1.0 has none; give it as stepSize in an "
                    f"ssc:Annotation of type {ANNOTATION_TYPE} (docs/ssp.md)",
                )
            )
    data["time"] = time
    if master is not None:
        _convert_master(master, sys_, problems)


def _convert_components(system: Any, sys_: SspSystem, problems: list[Problem]) -> tuple[dict, dict]:
    """The scenario's components from the system's ssd:Component elements and parameter bindings, and the
    connectors each declares (name -> element), by component."""
    d, c = functools.partial(_q, SSD_NS), functools.partial(_q, SSC_NS)
    where = sys_.where
    components: dict[str, dict] = {}
    declared: dict[str, dict[str, Any]] = {}
    elements = system.find(d("Elements"))
    for el in elements if elements is not None else []:
        if not isinstance(el.tag, str):
            continue
        if el.tag != d("Component"):
            problems.append(
                Problem(
                    _at(el), f"{_short(el.tag)} is not supported: the master runs one flat system of FMU components"
                )
            )
            continue
        name = el.get("name")
        w = key_path("components", name)
        where[w] = _at(el)
        arc = _component_source(el, name, sys_, problems)
        if arc is None:
            continue
        components[name] = {"fmu": arc}
        conns = el.find(d("Connectors"))
        declared[name] = {}
        for cn in conns if conns is not None else []:
            if cn.tag == d("Connector"):
                declared[name][cn.get("name")] = cn
                real = cn.find(c("Real"))
                if real is not None and real.get("unit"):
                    sys_.units.append((name, cn.get("name"), real.get("unit"), _at(real)))
        start: dict[str, Any] = {}
        for var, value, loc, unit in _bindings(el, sys_, problems):
            start[var] = value
            where[key_path(key_path(w, "start"), var)] = loc
            if unit:
                sys_.units.append((name, var, unit, loc))
        if start:
            components[name]["start"] = start
    # a system's bindings name "component.variable" and take precedence over the components' own
    for var, value, loc, unit in _bindings(system, sys_, problems):
        comp, dot, rest = var.partition(".")
        if not dot or comp not in components:
            problems.append(
                Problem(loc, f'system parameter {var!r} does not name a component\'s variable ("component.variable")')
            )
            continue
        components[comp].setdefault("start", {})[rest] = value
        where[key_path(key_path(key_path("components", comp), "start"), rest)] = loc
        if unit:
            sys_.units.append((comp, rest, unit, loc))
    for spec in components.values():
        _name_switches(sys_.folder / spec["fmu"], spec.get("start", {}))
    return components, declared


def _component_source(el: Any, name: str, sys_: SspSystem, problems: list[Problem]) -> str | None:
    """The FMU of an ssd:Component (its path in the archive), or None with the problem said: not an FMU, model
    exchange, or a source that is no .fmu inside the archive."""
    ctype = el.get("type", FMU_TYPE)
    if ctype != FMU_TYPE:
        problems.append(Problem(_at(el), f"component {name!r} has type {ctype!r}; expected {FMU_TYPE} (an FMU)"))
        return None
    if el.get("implementation", "any") == "ModelExchange":
        problems.append(
            Problem(_at(el), f"component {name!r} asks for implementation='ModelExchange'; the master co-simulates")
        )
        return None
    file, arc = _member(sys_.folder, el.get("source"))
    if file is None:
        problems.append(
            Problem(_at(el), f"component {name!r}: source {el.get('source')!r} is not a path inside the archive")
        )
        return None
    if not arc.lower().endswith(".fmu"):
        problems.append(Problem(_at(el), f"component {name!r}: source {arc!r} is not an .fmu"))
        return None
    if not file.is_file():
        problems.append(Problem(_at(el), f"component {name!r}: {arc} not found in the archive"))
        return None
    return arc


def _convert_connections(system: Any, declared: dict, sys_: SspSystem, problems: list[Problem]) -> list:
    """The scenario's connections from the system's ssd:Connection elements (between components' connectors)."""
    d = functools.partial(_q, SSD_NS)
    where = sys_.where
    connections = []
    conns = system.find(d("Connections"))
    for cn in conns if conns is not None else []:
        if cn.tag != d("Connection"):
            continue
        loc = _at(cn)
        a, b = cn.get("startElement"), cn.get("endElement")
        if not a or not b:
            problems.append(
                Problem(loc, "a connection to the system's own connectors is not supported; connect components")
            )
            continue
        transform = [t for t in cn if isinstance(t.tag, str) and t.tag.startswith(f"{{{SSC_NS}}}")]
        if transform:
            problems.append(
                Problem(
                    loc, f"{_short(transform[0].tag)} is not supported: connections do not transform or convert values"
                )
            )
            continue
        bad = False
        for elem, conn in ((a, cn.get("startConnector")), (b, cn.get("endConnector"))):
            if elem in declared and declared[elem] and conn not in declared[elem]:
                problems.append(
                    Problem(loc, f"connector {conn!r} is not declared in component {elem!r}'s ssd:Connectors")
                )
                bad = True
        if bad:
            continue
        where[key_path("connections", len(connections))] = loc
        connections.append([f"{a}.{cn.get('startConnector')}", f"{b}.{cn.get('endConnector')}"])
    return connections


def _convert_stop(root: Any, experiment: Any, sys_: SspSystem, problems: list[Problem]) -> dict[str, Any]:
    """The scenario's start and stop time [s] from ssd:DefaultExperiment."""
    time: dict[str, Any] = {}
    if experiment is None or experiment.get("stopTime") is None:
        problems.append(
            Problem(
                _at(experiment if experiment is not None else root),
                "no stop time: expected <ssd:DefaultExperiment stopTime=...>",
            )
        )
    else:
        sys_.where["time"] = _at(experiment)
        time["stop"] = float(experiment.get("stopTime"))
        if experiment.get("startTime") is not None:
            time["start"] = float(experiment.get("startTime"))
    return time


def _our_master(root: Any, problems: list[Problem]) -> Any:
    """The rfm:Master element of our annotation, if there is one and it matches its schema."""
    from lxml import etree

    d = functools.partial(_q, SSD_NS)
    master = None
    annotations = root.find(d("Annotations"))
    ours = [a for a in (annotations if annotations is not None else []) if a.get("type") == ANNOTATION_TYPE]
    if len(ours) > 1:
        problems.append(Problem(_at(ours[1]), f"more than one annotation of type {ANNOTATION_TYPE}"))
    elif ours:
        children = [x for x in ours[0] if isinstance(x.tag, str)]
        if len(children) != 1 or children[0].tag != _q(MASTER_NS, "Master"):
            problems.append(
                Problem(
                    _at(ours[0]), f"expected one rfm:Master element ({MASTER_NS}) in the {ANNOTATION_TYPE} annotation"
                )
            )
        else:
            master = children[0]
            bad = schema_problems(
                master_schema(), etree.ElementTree(etree.fromstring(etree.tostring(master))), SSD_FILE
            )
            if bad:
                problems.append(
                    Problem(
                        _at(master),
                        f"the {ANNOTATION_TYPE} annotation does not match cosim/data/ssp_master.xsd: {bad[0].what}",
                    )
                )
                master = None
    return master


def _name_switches(fmu: Path, start: dict[str, Any]) -> None:
    """Replace, in ``start``, each Integer value of one of the FMU's switches by its item's name.

    Our export writes a switch as its integer (see :func:`_parameter_set`); the scenario the archive becomes
    names it, as scenarios do (``"mode": "PM"``). A value that is no item stays, for the check to report.
    """
    if not start:
        return
    from fmus.build import switch_items

    try:
        with zipfile.ZipFile(fmu) as z:
            switches = switch_items(z.read("modelDescription.xml"))
    except (OSError, KeyError, ValueError, zipfile.BadZipFile):
        return  # an unreadable FMU is reported when the interfaces are loaded
    for var, items in switches.items():
        value = start.get(var)
        if type(value) is int:
            start[var] = next((name for name, k in items if k == value), value)


def _osp_step(experiment: Any) -> float | None:
    """The step of an Open Simulation Platform annotation (``osp:FixedStepAlgorithm baseStepSize``), if any."""
    if experiment is None:
        return None
    for ann in experiment.iter(_q(SSC_NS, "Annotation")):
        if ann.get("type") == OSP_ANNOTATION_TYPE:
            for el in ann.iter():
                if isinstance(el.tag, str) and el.tag.endswith("FixedStepAlgorithm") and el.get("baseStepSize"):
                    try:
                        return float(el.get("baseStepSize"))
                    except ValueError:
                        return None
    return None


def _convert_master(master: Any, sys_: SspSystem, problems: list[Problem]) -> None:
    m = functools.partial(_q, MASTER_NS)
    data, where = sys_.data, sys_.where
    for el in master.findall(m("Element")):
        name = el.get("name")
        if name not in data["components"]:
            problems.append(Problem(_at(el), f"rfm:Element names no component: {name!r}"))
            continue
        data["components"][name]["step_multiple"] = int(el.get("stepMultiple"))
        where[key_path(key_path("components", name), "step_multiple")] = _at(el)
    alg = master.find(m("Algorithm"))
    if alg is not None:
        algorithm: dict[str, Any] = {"kind": alg.get("kind")}
        if alg.get("initSweeps"):
            algorithm["init_sweeps"] = int(alg.get("initSweeps"))
        if alg.get("stepTimeout"):  # a double by the schema; validated as the scenario key
            algorithm["step_timeout"] = float(alg.get("stepTimeout"))
        order = [o.get("element") for o in alg.findall(m("Order"))]
        if order:
            algorithm["order"] = order
        data["algorithm"] = algorithm
        where["algorithm"] = _at(alg)
    events = []
    for ev in master.findall(m("Event")):
        sets = {}
        for s in ev.findall(m("Set")):
            ref = f"{s.get('element')}.{s.get('variable')}"
            try:
                sets[ref] = _typed(s.get("type"), s.get("value"))
            except ValueError as exc:
                problems.append(Problem(_at(s), f"{ref}: {exc}"))
        where[key_path("events", len(events))] = _at(ev)
        events.append({"time": float(ev.get("time")), "set": sets})
    if events:
        data["events"] = events
    rec = master.find(m("Recording"))
    if rec is not None:
        recording: dict[str, Any] = {}
        refs = [
            ALL_OUTPUTS if r.tag == m("AllOutputs") else f"{r.get('element')}.{r.get('name')}"
            for r in rec
            if isinstance(r.tag, str)
        ]
        if refs:
            recording["variables"] = refs
        if rec.get("output"):
            recording["output"] = rec.get("output")
        data["recording"] = recording
        where["recording"] = _at(rec)
    metrics = master.find(m("Metrics"))
    if metrics is not None:
        data["metrics"] = {"set_point": f"{metrics.get('setPointElement')}.{metrics.get('setPointVariable')}"}
        where["metrics"] = _at(metrics)
    if master.get("variant"):
        data["variants"] = {master.get("variant"): {}}  # the values are in the SSV files; this names the run
        where["variants"] = _at(master)


def validate_ssp(
    path: str | Path, fmu_dir: Path | None = None, build: bool = True, out: Path | None = None
) -> tuple[Scenario, dict[str, Interface]]:
    """:func:`read_ssp`, then both passes of :func:`cosim.inputs.scenario.validate` on the result.

    Problems are reported against the archive, at the SSD or SSV line they come from. The returned
    scenario's ``path`` is the archive (its name is the archive's stem); the FMUs are in the extraction
    folder, which lives until the process exits.
    """
    sys_ = read_ssp(path)
    try:
        scn, interfaces = validate(sys_.anchor, fmu_dir=fmu_dir, build=build, data=sys_.data, out=out)
    except ScenarioError as exc:
        raise ScenarioError(str(path), [sys_.relocate(p) for p in exc.problems]) from None
    problems = []
    for comp, var, unit, loc in sys_.units:
        v = interfaces[comp].variables.get(var)
        if v is not None and v.type == "Real" and unit != (v.unit or ""):
            problems.append(
                Problem(
                    loc,
                    f"{comp}.{var}: unit {unit!r} here, {v.unit or 'none'!r} in the FMU "
                    "(the master does not convert units)",
                )
            )
    if problems:
        raise ScenarioError(str(path), problems)
    scn.path = Path(path)
    return scn, interfaces


# -- the CLI --------------------------------------------------------------------------------------------
def _parser() -> argparse.ArgumentParser:
    p = Parser(prog="python -m cosim.ssp", description="SSP 1.0 export of a scenario variant (docs/ssp.md).")
    sub = p.add_subparsers(dest="command", required=True)
    e = sub.add_parser("export", help="write one variant of a scenario as an .ssp archive")
    e.add_argument("scenario", type=Path, help="scenario JSON file, e.g. steady.json")
    e.add_argument(
        "--variant", default=None, metavar="NAME", help="the variant to export (required if the scenario has variants)"
    )
    e.add_argument(
        "-o",
        "--out",
        type=Path,
        default=None,
        metavar="FILE.ssp",
        help="the archive to write (default: <scenario>_<variant>.ssp)",
    )
    e.add_argument("--fmu-dir", type=Path, default=None, help="where our FMUs are built (default: build/fmus)")
    e.add_argument(
        "--reject-events",
        action="store_true",
        help=(
            "fail if the scenario has events after the start time "
            "(SSP 1.0 has none; by default they go into our annotation only)"
        ),
    )
    from .container import add_parser as _add_container_parser

    _add_container_parser(sub)
    return p


@command
def main(argv: list[str] | None = None) -> int:
    """Command line; returns the exit status: 0 written, 1 an FMU did not build, 2 bad input (one line per problem)."""
    from fmus.build import BuildError

    args = _parser().parse_args(argv)
    err = sys.stderr
    if args.command == "container":
        from .container import main_args

        return main_args(args, err)
    try:
        out = export(
            args.scenario,
            variant=args.variant,
            out_path=args.out,
            fmu_dir=args.fmu_dir,
            reject_events=args.reject_events,
            stream=err,
        )
    except (FileNotFoundError, ScenarioError, BuildError) as exc:
        return report_input_error(exc, err)
    print(out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
