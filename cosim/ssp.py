"""SSP 1.0: a scenario variant exported as a tool-neutral ``.ssp`` archive.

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

Format and limits: ``docs/ssp.md``.
"""
from __future__ import annotations

import argparse
import functools
import sys
import zipfile
from pathlib import Path
from typing import Any, TextIO

from .scenario import (ALL_OUTPUTS, Interface, Problem, Scenario, ScenarioError, _key, validate)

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
MASTER_XSD = Path(__file__).resolve().parent / "data" / "ssp_master.xsd"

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
            problems.append(Problem("--variant", f"no variant {variant!r}; the scenario has none (its one run is 'default')"))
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
    return (f"warning: {out}: SSP 1.0 has no events; {which}" + "; ".join(_event_text(ev) for ev in later)
            + f" {'is' if len(later) == 1 else 'are'} kept in the {ANNOTATION_TYPE} annotation only: "
            "our master applies it, other tools ignore it")


def export(scenario_path: str | Path, variant: str | None = None, out_path: str | Path | None = None,
           fmu_dir: Path | None = None, reject_events: bool = False, stream: TextIO | None = None) -> Path:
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
    problems: list[Problem] = []
    vname, overrides = _choose_variant(scn, variant, problems)
    for c in scn.components.values():
        if c.model is not None:
            problems.append(Problem(_key(c.where, "model"), "runs in-process and has no FMU; an SSP system is made of FMUs"))
    later = [ev for ev in scn.events if ev.step > 0]
    if later and reject_events:
        problems.append(Problem(later[0].where, "SSP 1.0 has no events (--reject-events), and the scenario sets values at "
                                + "; ".join(_event_text(ev) for ev in later)))
    if problems:
        raise ScenarioError(scn.source, problems)
    set_name = vname or "default"

    # the values set before initialization, in the run's order of precedence
    starts: dict[str, dict[str, Any]] = {name: dict(c.start) for name, c in scn.components.items()}
    for (comp, var), value in overrides.items():
        starts[comp][var] = value
    for ev in scn.events:
        if ev.step == 0:
            for comp, var, value in ev.sets:
                starts[comp][var] = value

    # one copy of each FMU file under resources/
    sources: dict[Path, str] = {}
    taken: set[str] = set()
    for name in scn.components:
        path = Path(interfaces[name].fmu_path).resolve()
        if path not in sources:
            arc = f"resources/{path.name}"
            if arc in taken:
                arc = f"resources/{path.stem}_{name}.fmu"
            sources[path] = arc
            taken.add(arc)
    mds = {path: read_model_description(str(path), validate=False) for path in sources}

    ssd, ssc, ssv = (functools.partial(_q, ns) for ns in (SSD_NS, SSC_NS, SSV_NS))
    system_name = scn.name + (f"_{vname}" if vname else "")
    root = etree.Element(ssd("SystemStructureDescription"), nsmap={"ssd": SSD_NS, "ssc": SSC_NS},
                         version="1.0", name=system_name)
    if scn.description:
        root.set("description", scn.description)
    root.set("generationTool", "robofish-cosim (python -m cosim.ssp export)")
    system = etree.SubElement(root, ssd("System"), name=system_name)
    elements = etree.SubElement(system, ssd("Elements"))
    units: dict[str, Any] = {}
    ssv_files: dict[str, bytes] = {}
    for name in scn.components:
        iface: Interface = interfaces[name]
        path = Path(iface.fmu_path).resolve()
        md = mds[path]
        for u in md.unitDefinitions or []:
            units.setdefault(u.name, u)
        comp = etree.SubElement(elements, ssd("Component"), name=name, type=FMU_TYPE, source=sources[path],
                                implementation="CoSimulation")
        connectors = etree.SubElement(comp, ssd("Connectors"))
        for v in md.modelVariables:
            if v.causality not in _CONNECTOR_KINDS:
                continue
            conn = etree.SubElement(connectors, ssd("Connector"), name=v.name, kind=v.causality)
            if v.type == "Real":
                t = etree.SubElement(conn, ssc("Real"))
                unit = iface.variables[v.name].unit
                if unit:
                    t.set("unit", unit)
            elif v.type == "Enumeration":
                etree.SubElement(conn, ssc("Enumeration"), name=v.declaredType.name)
            else:
                etree.SubElement(conn, ssc(v.type))
        if not len(connectors):
            comp.remove(connectors)
        # every component gets a set of the same name (empty if nothing is set), so one
        # parameter-set name selects the variant in tools that choose sets by name
        arc = f"resources/{name}.ssv"
        pset = etree.Element(ssv("ParameterSet"), nsmap={"ssv": SSV_NS}, version="1.0", name=set_name)
        params = etree.SubElement(pset, ssv("Parameters"))
        for var, value in starts[name].items():
            vtype = iface.variables[var].type
            p = etree.SubElement(params, ssv("Parameter"), name=var)
            etree.SubElement(p, ssv(_value_element(vtype)), value=_format_value(vtype, value))
        ssv_files[arc] = etree.tostring(pset, xml_declaration=True, encoding="UTF-8", pretty_print=True)
        bindings = etree.SubElement(comp, ssd("ParameterBindings"))
        etree.SubElement(bindings, ssd("ParameterBinding"), type=PARAMETER_SET_TYPE, source=arc)
    connections = etree.SubElement(system, ssd("Connections"))
    for cn in scn.connections:
        etree.SubElement(connections, ssd("Connection"), startElement=cn.src_comp, startConnector=cn.src_var,
                         endElement=cn.dst_comp, endConnector=cn.dst_var)
    if not len(connections):
        system.remove(connections)
    used = {interfaces[n].variables[v.name].unit for n in scn.components
            for v in mds[Path(interfaces[n].fmu_path).resolve()].modelVariables if v.causality in _CONNECTOR_KINDS}
    if units.keys() & used:
        units_el = etree.SubElement(root, ssd("Units"))
        for uname in sorted(units.keys() & used):
            u = units[uname]
            unit_el = etree.SubElement(units_el, ssc("Unit"), name=uname)
            base = etree.SubElement(unit_el, ssc("BaseUnit"))
            b = u.baseUnit
            if b is not None:
                for k in ("kg", "m", "s", "A", "K", "mol", "cd", "rad"):
                    if getattr(b, k):
                        base.set(k, str(int(getattr(b, k))))
                if float(b.factor) != 1.0:
                    base.set("factor", repr(float(b.factor)))
                if float(b.offset) != 0.0:
                    base.set("offset", repr(float(b.offset)))
    etree.SubElement(root, ssd("DefaultExperiment"), startTime=repr(scn.start_time), stopTime=repr(scn.stop_time))
    annotations = etree.SubElement(root, ssd("Annotations"))
    annotation = etree.SubElement(annotations, ssc("Annotation"), type=ANNOTATION_TYPE)
    annotation.append(_master_element(scn, interfaces, vname, later))

    problems = schema_problems(ssd_schema(), root, SSD_FILE) + schema_problems(master_schema(), annotation[0], SSD_FILE)
    for arc, data in ssv_files.items():
        problems += schema_problems(ssv_schema(), etree.fromstring(data), arc)
    if problems:  # our own output: a bug, not the user's scenario
        raise RuntimeError("the exported system does not validate: " + "; ".join(f"{p.where}: {p.what}" for p in problems))

    out = Path(out_path) if out_path is not None else Path(f"{system_name}.ssp")
    out.parent.mkdir(parents=True, exist_ok=True)
    partial = out.with_name(f".{out.name}.partial")
    with zipfile.ZipFile(partial, "w") as z:
        def put(arc: str, data: bytes, compress: int = zipfile.ZIP_DEFLATED) -> None:
            info = zipfile.ZipInfo(arc, _ZIP_TIME)
            info.compress_type = compress
            z.writestr(info, data)

        put(SSD_FILE, etree.tostring(root, xml_declaration=True, encoding="UTF-8", pretty_print=True))
        for arc, data in ssv_files.items():
            put(arc, data)
        for path, arc in sources.items():
            put(arc, path.read_bytes(), zipfile.ZIP_STORED)  # an FMU is a zip already
    partial.replace(out)
    if later:
        stream.write(events_warning(out, later) + "\n")
    return out


def _master_element(scn: Scenario, interfaces: dict[str, Interface], variant: str | None, later: list) -> Any:
    from lxml import etree

    m = functools.partial(_q, MASTER_NS)
    el = etree.Element(m("Master"), nsmap={"rfm": MASTER_NS}, version="1", stepSize=repr(scn.step))
    if variant:
        el.set("variant", variant)
    for name, c in scn.components.items():
        if c.step_multiple != 1:
            etree.SubElement(el, m("Element"), name=name, stepMultiple=str(c.step_multiple))
    alg = etree.SubElement(el, m("Algorithm"), kind=scn.algorithm)
    if scn.init_sweeps is not None:
        alg.set("initSweeps", str(scn.init_sweeps))
    for name in scn.order or []:
        etree.SubElement(alg, m("Order"), element=name)
    for ev in later:
        e = etree.SubElement(el, m("Event"), time=repr(ev.time))
        for comp, var, value in ev.sets:
            vtype = _value_element(interfaces[comp].variables[var].type)
            etree.SubElement(e, m("Set"), element=comp, variable=var, type=vtype, value=_format_value(vtype, value))
    rec = etree.SubElement(el, m("Recording"))  # no output folder: an SSP run writes to results/<archive stem>
    for ref in ([ALL_OUTPUTS] if scn.record == ALL_OUTPUTS else scn.record):
        if ref == ALL_OUTPUTS:
            etree.SubElement(rec, m("AllOutputs"))
        else:
            comp, _, var = ref.partition(".")
            etree.SubElement(rec, m("Variable"), element=comp, name=var)
    if scn.set_point:
        comp, _, var = scn.set_point.partition(".")
        etree.SubElement(el, m("Metrics"), setPointElement=comp, setPointVariable=var)
    return el


# -- the CLI --------------------------------------------------------------------------------------------
def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m cosim.ssp", description="SSP 1.0 export of a scenario variant (docs/ssp.md).")
    sub = p.add_subparsers(dest="command", required=True)
    e = sub.add_parser("export", help="write one variant of a scenario as an .ssp archive")
    e.add_argument("scenario", type=Path, help="scenario JSON file, e.g. steady.json")
    e.add_argument("--variant", default=None, metavar="NAME", help="the variant to export (required if the scenario has variants)")
    e.add_argument("-o", "--out", type=Path, default=None, metavar="FILE.ssp", help="the archive to write (default: <scenario>_<variant>.ssp)")
    e.add_argument("--fmu-dir", type=Path, default=None, help="where our FMUs are built (default: build/fmus)")
    e.add_argument("--reject-events", action="store_true",
                   help="fail if the scenario has events after the start time (SSP 1.0 has none; by default they go into our annotation only)")
    return p


def main(argv: list[str] | None = None) -> int:
    """Command line; returns the exit status: 0 written, 1 an FMU did not build, 2 bad input (one line per problem)."""
    from fmus.build import BuildError

    args = _parser().parse_args(argv)
    err = sys.stderr
    try:
        out = export(args.scenario, variant=args.variant, out_path=args.out, fmu_dir=args.fmu_dir,
                     reject_events=args.reject_events, stream=err)
    except FileNotFoundError as exc:
        print(f"error: {exc}", file=err)
        return 2
    except ScenarioError as exc:
        for line in exc.lines():
            print(f"error: {line}", file=err)
        return 2
    except BuildError as exc:
        print(f"error: {exc}", file=err)
        return 1
    print(out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
