"""SSP 1.0 export and import (docs/ssp.md): schema-valid archives that say what the JSON says, and runs of them
that record the JSON run's CSV byte for byte."""

from __future__ import annotations

import io
import json
import subprocess
import sys
import zipfile
from pathlib import Path

import fmpy
import pytest
from fmpy import read_model_description
from lxml import etree

from cosim.inputs.scenario import our_build_of, scenario_document
from cosim.interop import ssp
from cosim.simulation.master import main as master_main
from cosim.simulation.master import run_scenario
from cosim.stepping.recorder import read_csv
from fmus.build import build_component, fmu_path, switch_items

REPO = Path(__file__).resolve().parents[2]
SCHEMAS = Path(fmpy.__file__).parent / "ssp" / "schema"
NS = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
    "rfm": "urn:org.robofish-cosim:ssp-master:1",
}
#: Short runs: 100 macro steps of 1 ms.
STOP = 0.1

pytestmark = pytest.mark.fmu


def schema(name: str) -> etree.XMLSchema:
    return etree.XMLSchema(etree.parse(str(SCHEMAS / name)))


def members(archive: Path) -> dict[str, bytes]:
    with zipfile.ZipFile(archive) as z:
        return {n: z.read(n) for n in z.namelist()}


def rewrite(archive: Path, out: Path, **changes: bytes | None) -> Path:
    """A copy of ``archive`` with members replaced (bytes) or removed (None)."""
    files = members(archive)
    for name, data in changes.items():
        if data is None:
            files.pop(name)
        else:
            files[name] = data
    with zipfile.ZipFile(out, "w") as z:
        for name, data in files.items():
            z.writestr(name, data)
    return out


def ssd_of(archive: Path) -> etree._Element:
    return etree.fromstring(members(archive)["SystemStructure.ssd"])


def ssv_values(archive: Path) -> dict[str, dict[str, object]]:
    """``{component: {parameter: value}}`` from the SSV files the SSD binds, read with plain lxml.

    A switch is written as its Integer with the item's name as the parameter's description: it is read as
    that name, after checking it is the FMU's item of that value.
    """
    files = members(archive)
    out = {}
    for comp in ssd_of(archive).iterfind(".//ssd:Component", NS):
        values = {}
        for pb in comp.iterfind("ssd:ParameterBindings/ssd:ParameterBinding", NS):
            for p in etree.fromstring(files[pb.get("source")]).iterfind(".//ssv:Parameter", NS):
                (v,) = list(p)
                kind, text = etree.QName(v).localname, v.get("value")
                values[p.get("name")] = {
                    "Real": float,
                    "Integer": int,
                    "String": str,
                    "Boolean": lambda s: s == "true",
                }[kind](text)
                if p.get("description") is not None:  # a switch
                    assert kind == "Integer", p.get("name")
                    with zipfile.ZipFile(io.BytesIO(files[comp.get("source")])) as fmu:
                        items = dict(switch_items(fmu.read("modelDescription.xml"))[p.get("name")])
                    assert items[p.get("description")] == int(text), p.get("name")
                    values[p.get("name")] = p.get("description")
        out[comp.get("name")] = values
    return out


@pytest.fixture(scope="module")
def exported(tmp_path_factory, fmu_dir):
    """steady PM and karman VMM exported once: ``{(scenario, variant): (archive, warning text)}``."""
    out = tmp_path_factory.mktemp("ssp")
    result = {}
    for scenario, variant in (("steady", "PM"), ("karman", "VMM")):
        stream = io.StringIO()
        path = ssp.export(
            REPO / f"{scenario}.json", variant, out / f"{scenario}_{variant}.ssp", fmu_dir=fmu_dir, stream=stream
        )
        result[scenario, variant] = path, stream.getvalue()
    return result


@pytest.fixture(scope="module")
def clock_fmu(fmu_dir: Path) -> Path:
    return build_component(
        REPO / "tests" / "fakes" / "clock", "Clock", fmu_dir / "ssp_fakes", package="robofish_fake_clock"
    )


# -- export ---------------------------------------------------------------------------------------------
def test_every_exported_ssd_and_ssv_validates_against_the_ssp_schemas(exported):
    ssd_xsd, ssv_xsd = schema("SystemStructureDescription.xsd"), schema("SystemStructureParameterValues.xsd")
    master_xsd = etree.XMLSchema(etree.parse(str(REPO / "cosim" / "data" / "ssp_master.xsd")))
    for archive, _ in exported.values():
        files = members(archive)
        ssds = [n for n in files if n.endswith(".ssd")]
        ssvs = [n for n in files if n.endswith(".ssv")]
        assert ssds == ["SystemStructure.ssd"] and len(ssvs) == 3, sorted(files)
        for name in ssds:
            doc = etree.fromstring(files[name])
            assert ssd_xsd.validate(doc), f"{archive.name}/{name}: {ssd_xsd.error_log}"
            (master,) = doc.iterfind("ssd:Annotations/ssc:Annotation[@type='org.robofish-cosim.master']/rfm:Master", NS)
            assert master_xsd.validate(etree.fromstring(etree.tostring(master))), master_xsd.error_log
        for name in ssvs:
            assert ssv_xsd.validate(etree.fromstring(files[name])), f"{archive.name}/{name}: {ssv_xsd.error_log}"


@pytest.mark.parametrize("scenario, variant", [("steady", "PM"), ("karman", "VMM")])
def test_the_archive_says_what_the_scenario_says(exported, scenario, variant, fmu_dir):
    archive, _ = exported[scenario, variant]
    spec = scenario_document(REPO / f"{scenario}.json")
    root = ssd_of(archive)
    files = members(archive)
    comps = root.findall("ssd:System/ssd:Elements/ssd:Component", NS)
    assert [c.get("name") for c in comps] == list(spec["components"])
    for c in comps:  # the FMU the master builds, byte for byte
        assert files[c.get("source")] == fmu_path(spec["components"][c.get("name")]["fmu"], fmu_dir).read_bytes()
    conns = [
        [f"{c.get('startElement')}.{c.get('startConnector')}", f"{c.get('endElement')}.{c.get('endConnector')}"]
        for c in root.iterfind("ssd:System/ssd:Connections/ssd:Connection", NS)
    ]
    assert conns == spec["connections"]
    # each connected connector is declared with the unit of the FMU's variable
    for end in (0, 1):
        for ref in (cn[end] for cn in spec["connections"]):
            comp, var = ref.split(".")
            (conn,) = root.iterfind(f".//ssd:Component[@name='{comp}']/ssd:Connectors/ssd:Connector[@name='{var}']", NS)
            src = root.find(f".//ssd:Component[@name='{comp}']", NS).get("source")
            z = archive.parent / f"{scenario}_{comp}.fmu"
            z.write_bytes(files[src])
            md_var = next(v for v in read_model_description(str(z)).modelVariables if v.name == var)
            assert conn.get("kind") == md_var.causality and conn.find("ssc:Real", NS).get("unit") == md_var.unit
    # every unit a connector uses is defined with the base units of the FMUs' UnitDefinitions
    defined = {}
    for c in comps:
        z = archive.parent / f"{scenario}_{c.get('name')}.fmu"
        z.write_bytes(files[c.get("source")])
        defined.update({u.name: u.baseUnit for u in read_model_description(str(z)).unitDefinitions})
    used = {r.get("unit") for r in root.iterfind(".//ssd:Connector/ssc:Real", NS)}
    units = {u.get("name"): u.find("ssc:BaseUnit", NS) for u in root.iterfind("ssd:Units/ssc:Unit", NS)}
    assert set(units) == used and len(used) > 5
    for name, base in units.items():
        for k in ("kg", "m", "s", "A", "K", "mol", "cd", "rad"):
            assert int(base.get(k, 0)) == (getattr(defined[name], k) if defined[name] else 0), (name, k)
    exp = root.find("ssd:DefaultExperiment", NS)
    assert (float(exp.get("startTime")), float(exp.get("stopTime"))) == (
        spec["time"].get("start", 0.0),
        spec["time"]["stop"],
    )
    # parameter values: start values, then the variant's overrides
    expected = {name: dict(c.get("start", {})) for name, c in spec["components"].items()}
    for ref, value in spec["variants"][variant].items():
        comp, var = ref.split(".")
        expected[comp][var] = value
    assert ssv_values(archive) == expected
    (master,) = root.iterfind("ssd:Annotations/ssc:Annotation/rfm:Master", NS)
    assert float(master.get("stepSize")) == spec["time"]["step"] and master.get("variant") == variant
    alg = master.find("rfm:Algorithm", NS)
    assert alg.get("kind") == spec["algorithm"]["kind"]
    assert [o.get("element") for o in alg.findall("rfm:Order", NS)] == spec["algorithm"]["order"]
    events = [
        (float(e.get("time")), [(s.get("element"), s.get("variable"), float(s.get("value"))) for s in e])
        for e in master.findall("rfm:Event", NS)
    ]
    assert events == [(ev["time"], [(*k.split("."), v) for k, v in ev["set"].items()]) for ev in spec["events"]]


def test_export_warns_in_one_line_that_events_are_for_our_master_only(exported):
    archive, warning = exported["steady", "PM"]
    assert warning.count("\n") == 1 and warning.startswith(f"warning: {archive}: SSP 1.0 has no events")
    assert "t = 15 s (controller.v_ref = 0.5)" in warning and "org.robofish-cosim.master" in warning
    assert "other tools ignore it" in warning


def test_reject_events_fails_with_one_line_naming_the_events(tmp_path, capsys, fmu_dir):
    out = tmp_path / "x.ssp"
    rc = ssp.main(
        [
            "export",
            str(REPO / "steady.json"),
            "--variant",
            "PM",
            "-o",
            str(out),
            "--reject-events",
            "--fmu-dir",
            str(fmu_dir),
        ]
    )
    err = capsys.readouterr().err
    assert rc == 2 and not out.exists()
    assert err.splitlines() == [
        f"error: {REPO / 'steady.json'}: events[0]: SSP 1.0 has no events (--reject-events), "
        "and the scenario sets values at t = 15 s (controller.v_ref = 0.5)"
    ]


def test_an_event_at_the_start_is_a_start_value_and_needs_no_warning(tmp_path, fmu_dir):
    spec = json.loads((REPO / "steady.json").read_text())
    spec["events"] = [{"time": 0.0, "set": {"controller.v_ref": 0.45}}]
    path = tmp_path / "start_event.json"
    path.write_text(json.dumps(spec))
    stream = io.StringIO()
    archive = ssp.export(path, "VMM", tmp_path / "s.ssp", fmu_dir=fmu_dir, stream=stream, reject_events=True)
    assert stream.getvalue() == ""
    assert ssv_values(archive)["controller"] == {"v_ref": 0.45, "mode": "VMM"}
    assert ssd_of(archive).find(".//rfm:Event", NS) is None


def test_export_is_deterministic(exported, tmp_path, fmu_dir):
    archive, _ = exported["steady", "PM"]
    again = ssp.export(REPO / "steady.json", "PM", tmp_path / archive.name, fmu_dir=fmu_dir, stream=io.StringIO())
    assert again.read_bytes() == archive.read_bytes()


@pytest.mark.parametrize(
    "args, message",
    [
        (["--variant", "PMX"], "steady.json: --variant: no variant 'PMX'; the scenario has PM, VMM, PM_open_loop_bio"),
        ([], "steady.json: --variant: expected one of the scenario's variants: PM, VMM, PM_open_loop_bio"),
    ],
)
def test_export_of_a_variant_that_does_not_exist_is_one_line_and_exit_2(args, message, tmp_path, capsys, fmu_dir):
    rc = ssp.main(
        ["export", str(REPO / "steady.json"), "-o", str(tmp_path / "x.ssp"), "--fmu-dir", str(fmu_dir)] + args
    )
    err = capsys.readouterr().err
    assert rc == 2 and err.splitlines() == [f"error: {REPO}/{message}"]


def test_export_of_a_missing_scenario_or_an_in_process_model_is_refused(tmp_path, capsys):
    assert ssp.main(["export", str(tmp_path / "none.json")]) == 2
    assert capsys.readouterr().err.splitlines() == [f"error: scenario file not found: {tmp_path / 'none.json'}"]
    path = tmp_path / "inproc.json"
    path.write_text(
        json.dumps(
            {
                "components": {"c": {"model": "tests.fakes.clock.model:ClockModel"}},
                "connections": [],
                "time": {"stop": 0.01, "step": 0.001},
            }
        )
    )
    assert ssp.main(["export", str(path), "-o", str(tmp_path / "x.ssp")]) == 2
    assert capsys.readouterr().err.splitlines() == [
        f"error: {path}: components.c.model: runs in-process and has no FMU; an SSP system is made of FMUs"
    ]


# -- import: the same run ---------------------------------------------------------------------------------
@pytest.mark.parametrize("scenario, variant", [("steady", "PM"), ("karman", "VMM")])
def test_running_the_archive_records_the_json_runs_csv_byte_for_byte(exported, scenario, variant, tmp_path, fmu_dir):
    archive, _ = exported[scenario, variant]
    a = run_scenario(
        REPO / f"{scenario}.json", out=tmp_path / "json", variants=[variant], stop=STOP, plots=False, fmu_dir=fmu_dir
    )
    b = run_scenario(archive, out=tmp_path / "ssp", stop=STOP, plots=False)
    assert a.ok and b.ok and list(b.results) == [variant]
    csv = (tmp_path / "json" / f"{variant}.csv").read_bytes()
    h = scenario_document(REPO / f"{scenario}.json")["time"]["step"]
    assert csv.count(b"\n") == round(STOP / h) + 2  # header, t0 and one row per step
    assert (tmp_path / "ssp" / f"{variant}.csv").read_bytes() == csv


def test_events_reach_the_archives_run_on_their_step(tmp_path, fmu_dir):
    spec = json.loads((REPO / "steady.json").read_text())
    spec["events"][0]["time"] = 0.03
    spec["time"].update(stop=0.05, step=0.001)
    path = tmp_path / "early.json"
    path.write_text(json.dumps(spec))
    archive = ssp.export(path, "PM", tmp_path / "early_PM.ssp", fmu_dir=fmu_dir, stream=io.StringIO())
    a = run_scenario(path, out=tmp_path / "json", variants=["PM"], plots=False, fmu_dir=fmu_dir)
    b = run_scenario(archive, out=tmp_path / "ssp", plots=False)
    assert a.ok and b.ok
    csv = (tmp_path / "json" / "PM.csv").read_bytes()
    assert (tmp_path / "ssp" / "PM.csv").read_bytes() == csv
    tab = read_csv(tmp_path / "ssp" / "PM.csv")
    assert list(tab["controller.v_ref"][[0, 29, 30, 50]]) == [0.4, 0.4, 0.5, 0.5]


def test_a_system_of_third_party_fmus_round_trips_every_master_setting(tmp_path, gain_fmu, clock_fmu):
    """Jacobi, initialization sweeps, a step multiple, one FMU file for two components, typed start values,
    events at and after the start, a recording list and the set point."""
    spec = {
        "description": "clock -> gain -> gain",
        "components": {
            "c": {"fmu": str(clock_fmu), "step_multiple": 2, "start": {"scale": 2}},
            "g": {"fmu": str(gain_fmu), "start": {"k": 3.0, "label": "first"}},
            "g2": {"fmu": str(gain_fmu)},
        },
        "connections": [["c.ramp", "g.u"], ["g.y", "g2.u"]],
        "time": {"start": 0.5, "stop": 0.52, "step": 0.001},
        "algorithm": {"kind": "jacobi", "init_sweeps": 2},
        "events": [{"time": 0.5, "set": {"c.u": 1.5}}, {"time": 0.51, "set": {"c.u": 2.5}}],
        "variants": {"A": {"g2.k": 5.0}},
        "recording": {"variables": ["g2.y", "c.u_held", "c.t", "c.u"]},
        "metrics": {"set_point": "c.u"},
    }
    path = tmp_path / "chain.json"
    path.write_text(json.dumps(spec))
    archive = ssp.export(path, "A", tmp_path / "chain_A.ssp", stream=io.StringIO())
    files = members(archive)
    assert sorted(n for n in files if n.endswith(".fmu")) == ["resources/Clock.fmu", "resources/Gain.fmu"]
    assert ssv_values(archive) == {"c": {"scale": 2.0, "u": 1.5}, "g": {"k": 3.0, "label": "first"}, "g2": {"k": 5.0}}
    a = run_scenario(path, out=tmp_path / "json", plots=False)
    b = run_scenario(archive, out=tmp_path / "ssp", plots=False)
    assert a.ok and b.ok
    csv = (tmp_path / "json" / "A.csv").read_bytes()
    assert csv.splitlines()[0] == b"time [s],g2.y [m],c.u_held [m],c.t [s],c.u [m]"
    assert (tmp_path / "ssp" / "A.csv").read_bytes() == csv
    scn = b.scenario
    assert (scn.algorithm, scn.init_sweeps, scn.components["c"].step_multiple) == ("jacobi", 2, 2)
    assert (scn.start_time, scn.n_steps, scn.set_point) == (0.5, 20, "c.u")


def test_the_run_reads_the_ssd_and_ssv_not_a_copy_of_the_json(exported, tmp_path):
    archive, _ = exported["steady", "PM"]
    files = members(archive)
    ssv_text = files["resources/controller.ssv"].replace(b'value="0.4"', b'value="0.45"')
    ssd_text = files["SystemStructure.ssd"].replace(b'rfm:Event time="15.0"', b'rfm:Event time="0.1"')
    edited = rewrite(
        archive, tmp_path / "edited.ssp", **{"resources/controller.ssv": ssv_text, "SystemStructure.ssd": ssd_text}
    )
    out = run_scenario(edited, out=tmp_path / "run", stop=0.15, plots=False)
    assert out.ok
    v_ref = read_csv(tmp_path / "run" / "PM.csv")["controller.v_ref"]
    assert list(v_ref[[0, 19, 20, 30]]) == [0.45, 0.45, 0.5, 0.5]  # 5 ms steps: the event at 0.1 s is row 20


def test_inline_prefixed_and_system_level_bindings_apply_in_the_standards_order(exported, tmp_path):
    archive, _ = exported["steady", "PM"]
    ssd = members(archive)["SystemStructure.ssd"]
    own = b'<ssd:ParameterBinding type="application/x-ssp-parameter-set" source="resources/controller.ssv"/>'
    inline = (
        own + b'<ssd:ParameterBinding prefix="v_"><ssd:ParameterValues>'
        b'<ssv:ParameterSet xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues" version="1.0" '
        b'name="PM">'
        b'<ssv:Parameters><ssv:Parameter name="ref"><ssv:Real value="0.41"/></ssv:Parameter>'
        b'<ssv:Parameter name="cmd_max"><ssv:Real value="1.5"/></ssv:Parameter></ssv:Parameters>'
        b"</ssv:ParameterSet></ssd:ParameterValues></ssd:ParameterBinding>"
    )
    system_level = (
        b"<ssd:ParameterBindings><ssd:ParameterBinding><ssd:ParameterValues>"
        b'<ssv:ParameterSet xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues" version="1.0" '
        b'name="PM">'
        b'<ssv:Parameters><ssv:Parameter name="controller.v_ref"><ssv:Real value="0.42"/></ssv:Parameter>'
        b'<ssv:Parameter name="flowfield.drift"><ssv:Boolean value="false"/></ssv:Parameter></ssv:Parameters>'
        b"</ssv:ParameterSet></ssd:ParameterValues></ssd:ParameterBinding></ssd:ParameterBindings>"
    )
    assert own in ssd
    changed = ssd.replace(own, inline).replace(b"<ssd:Elements>", system_level + b"<ssd:Elements>", 1)
    scn, _ = ssp.validate_ssp(rewrite(archive, tmp_path / "bound.ssp", **{"SystemStructure.ssd": changed}))
    assert scn.components["controller"].start == {"v_ref": 0.42, "mode": "PM", "v_cmd_max": 1.5}
    assert scn.components["flowfield"].start["drift"] is False


def test_without_our_annotation_the_step_comes_from_an_osp_annotation_or_the_archive_is_refused(
    exported, tmp_path, capsys
):
    archive, _ = exported["steady", "PM"]
    root = ssd_of(archive)
    root.remove(root.find("ssd:Annotations", NS))
    bare = rewrite(archive, tmp_path / "bare.ssp", **{"SystemStructure.ssd": etree.tostring(root)})
    assert master_main([str(bare), "--check"]) == 2
    assert capsys.readouterr().err.splitlines() == [
        f"error: {bare}: SystemStructure.ssd line 1: no communication step size: SSP 1.0 has none; give it as stepSize "
        "in an ssc:Annotation of type org.robofish-cosim.master (docs/ssp.md)"
    ]
    exp = root.find("ssd:DefaultExperiment", NS)
    exp.append(
        etree.fromstring(
            '<ssd:Annotations xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription" '
            'xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon"><ssc:Annotation '
            'type="com.opensimulationplatform">'
            '<osp:Algorithm xmlns:osp="http://opensimulationplatform.com/SSP/OSPAnnotations">'
            '<osp:FixedStepAlgorithm baseStepSize="0.002"/></osp:Algorithm></ssc:Annotation></ssd:Annotations>'
        )
    )
    osp = rewrite(archive, tmp_path / "osp.ssp", **{"SystemStructure.ssd": etree.tostring(root)})
    scn, _ = ssp.validate_ssp(osp)
    assert (scn.step_size, scn.n_steps, scn.algorithm, scn.events, scn.variants) == (0.002, 15000, "jacobi", [], {})
    assert scn.components["controller"].start == {"v_ref": 0.4, "mode": "PM"}


# -- import: bad input ------------------------------------------------------------------------------------
def _ssd_edit(old: bytes, new: bytes):
    return lambda files: {**files, "SystemStructure.ssd": files["SystemStructure.ssd"].replace(old, new, 1)}


#: The input that steady.json's first connection drives.
FIRST_INPUT = tuple(json.loads((REPO / "steady.json").read_text())["connections"][0][1].split("."))


def _wrong_unit(files: dict[str, bytes], comp: str, var: str) -> dict[str, bytes]:
    root = etree.fromstring(files["SystemStructure.ssd"])
    real = root.find(f".//ssd:Component[@name='{comp}']/ssd:Connectors/ssd:Connector[@name='{var}']/ssc:Real", NS)
    real.set("unit", "furlong")
    return {**files, "SystemStructure.ssd": etree.tostring(root, xml_declaration=True, encoding="UTF-8")}


#: (case, change of the archive's members, expected message; ``{n}``: the line of the SSD's first changed byte)
BAD = [
    (
        "not a zip",
        lambda files: b"just text",
        "{p}: not a zip archive; an .ssp is a zip with SystemStructure.ssd at its root",
    ),
    (
        "no SSD",
        lambda files: {k: v for k, v in files.items() if k != "SystemStructure.ssd"},
        "{p}: no SystemStructure.ssd at the archive's root (SSP 1.0 requires one)",
    ),
    (
        "SSD not XML",
        lambda files: {**files, "SystemStructure.ssd": b"<ssd:System"},
        "{p}: SystemStructure.ssd line 1: not well-formed XML: ",
    ),
    (
        "SSD fails the XSD",
        _ssd_edit(b"<ssd:DefaultExperiment startTime", b"<ssd:DefaultExperiment startTme"),
        "{p}: SystemStructure.ssd line {n}: Element 'ssd:DefaultExperiment', attribute 'startTme': "
        "The attribute 'startTme' is not allowed.",
    ),
    (
        "unknown component type",
        _ssd_edit(b'type="application/x-fmu-sharedlibrary"', b'type="application/x-ssp-package"'),
        "{p}: SystemStructure.ssd line {n}: component 'plant' has type 'application/x-ssp-package'; "
        "expected application/x-fmu-sharedlibrary (an FMU)",
    ),
    (
        "a parameter the FMU does not have",
        lambda files: {
            **files,
            "resources/controller.ssv": files["resources/controller.ssv"].replace(b'"v_ref"', b'"v_reff"'),
        },
        "{p}: resources/controller.ssv line 4: component 'controller' has no variable 'v_reff'",
    ),
    (
        "a switch value that is no item",
        lambda files: {
            **files,
            "resources/controller.ssv": files["resources/controller.ssv"].replace(
                b'<ssv:Integer value="1"/>', b'<ssv:Integer value="7"/>'
            ),
        },
        "{p}: resources/controller.ssv line 7: controller.mode: expected one of PM, VMM, got 7",
    ),
    (
        "a switch by a name that is no item (as ssv:Enumeration or ssv:String)",
        lambda files: {
            **files,
            "resources/controller.ssv": files["resources/controller.ssv"].replace(
                b'<ssv:Integer value="1"/>', b'<ssv:Enumeration value="PMX"/>'
            ),
        },
        "{p}: resources/controller.ssv line 7: controller.mode: expected one of PM, VMM, got 'PMX'",
    ),
    (
        "a member outside the archive",
        lambda files: {**files, "../evil.txt": b"x"},
        "{p}: ../evil.txt: archive member outside the archive's folder",
    ),
    (
        "a connector unit the FMU does not have",
        lambda files: _wrong_unit(files, *FIRST_INPUT),
        "{p}: SystemStructure.ssd line {n}: %s.%s: unit 'furlong' here, " % FIRST_INPUT,
    ),
]


def _line_of(data: bytes, old: bytes) -> int:
    return data[: data.index(old)].count(b"\n") + 1


@pytest.mark.parametrize("case, change, expected", BAD, ids=[b[0] for b in BAD])
def test_bad_archives_get_one_line_naming_the_file_and_exit_2(case, change, expected, exported, tmp_path, capsys):
    archive, _ = exported["steady", "PM"]
    files = members(archive)
    changed = change(files)
    bad = tmp_path / "bad.ssp"
    n = None
    if isinstance(changed, bytes):
        bad.write_bytes(changed)
    else:
        rewrite(archive, bad, **{k: None for k in files if k not in changed}, **changed)
        old, new = files["SystemStructure.ssd"], changed.get("SystemStructure.ssd", b"")
        if new != old and new.startswith(old[:100]):
            n = new[: next(i for i in range(len(old)) if old[i] != new[i])].count(b"\n") + 1
    rc = master_main([str(bad), "--check"])
    err = capsys.readouterr().err
    assert rc == 2, err
    assert len(err.splitlines()) == 1 and "Traceback" not in err, err
    assert err.startswith("error: " + expected.format(p=bad, n=n)), err


def test_running_a_variant_the_archive_does_not_have_is_one_line_and_exit_2(exported, tmp_path, capsys):
    archive, _ = exported["steady", "PM"]
    assert master_main([str(archive), "--variant", "VMM", "--out", str(tmp_path)]) == 2
    assert capsys.readouterr().err.splitlines() == [
        f"error: {archive}: --variant: no variant 'VMM'; the scenario has PM"
    ]
    assert list(tmp_path.iterdir()) == []


def test_only_builds_of_the_current_sources_are_checked_as_ours(build_fmu, gain_fmu, tmp_path):
    controller = build_fmu("controller")
    assert our_build_of(controller) == "controller" and our_build_of(gain_fmu) is None
    files = members(controller)
    info = json.loads(files["resources/robofish_build.json"])
    other = rewrite(
        controller,
        tmp_path / "FishController.fmu",
        **{"resources/robofish_build.json": json.dumps({**info, "source_digest": "0" * 64}).encode()},
    )
    assert our_build_of(other) is None and our_build_of(tmp_path / "none.fmu") is None


def test_a_missing_archive_is_one_line_and_exit_2(tmp_path, capsys):
    assert master_main([str(tmp_path / "none.ssp")]) == 2
    assert capsys.readouterr().err.splitlines() == [f"error: SSP file not found: {tmp_path / 'none.ssp'}"]


def test_a_connection_with_a_transformation_is_refused(exported, tmp_path, capsys):
    archive, _ = exported["steady", "PM"]
    ssd = members(archive)["SystemStructure.ssd"]
    (a, b) = (ref.split(".") for ref in json.loads((REPO / "steady.json").read_text())["connections"][0])
    tag = (
        f'<ssd:Connection startElement="{a[0]}" startConnector="{a[1]}" endElement="{b[0]}" endConnector="{b[1]}"'
    ).encode()
    old, new = tag + b"/>", tag + b'><ssc:LinearTransformation factor="2"/></ssd:Connection>'

    assert old in ssd
    bad = rewrite(archive, tmp_path / "bad.ssp", **{"SystemStructure.ssd": ssd.replace(old, new)})
    assert master_main([str(bad), "--check"]) == 2
    assert capsys.readouterr().err.splitlines() == [
        f"error: {bad}: SystemStructure.ssd line {_line_of(ssd, old)}: ssc:LinearTransformation is not supported: "
        "connections do not transform or convert values"
    ]


def test_the_command_line_prints_no_traceback_for_a_bad_archive(tmp_path):
    bad = tmp_path / "bad.ssp"
    bad.write_text("not a zip")
    proc = subprocess.run(
        [sys.executable, "-m", "cosim.master", str(bad)], capture_output=True, text=True, cwd=REPO, timeout=120
    )
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert proc.stderr.splitlines() == [
        f"error: {bad}: not a zip archive; an .ssp is a zip with SystemStructure.ssd at its root"
    ]
