"""SSP 1.0 export (docs/ssp.md): schema-valid archives that say what the JSON says."""
from __future__ import annotations

import io
import json
import zipfile
from pathlib import Path

import fmpy
import pytest
from fmpy import read_model_description
from lxml import etree

from cosim import ssp
from fmus.build import build_component, fmu_path

REPO = Path(__file__).resolve().parents[2]
SCHEMAS = Path(fmpy.__file__).parent / "ssp" / "schema"
NS = {"ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
      "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
      "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
      "rfm": "urn:org.robofish-cosim:ssp-master:1"}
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
    """``{component: {parameter: value}}`` from the SSV files the SSD binds, read with plain lxml."""
    files = members(archive)
    out = {}
    for comp in ssd_of(archive).iterfind(".//ssd:Component", NS):
        values = {}
        for pb in comp.iterfind("ssd:ParameterBindings/ssd:ParameterBinding", NS):
            for p in etree.fromstring(files[pb.get("source")]).iterfind(".//ssv:Parameter", NS):
                (v,) = list(p)
                kind, text = etree.QName(v).localname, v.get("value")
                values[p.get("name")] = {"Real": float, "Integer": int, "String": str,
                                         "Boolean": lambda s: s == "true"}[kind](text)
        out[comp.get("name")] = values
    return out


@pytest.fixture(scope="module")
def exported(tmp_path_factory, fmu_dir):
    """steady PM and karman VMM exported once: ``{(scenario, variant): (archive, warning text)}``."""
    out = tmp_path_factory.mktemp("ssp")
    result = {}
    for scenario, variant in (("steady", "PM"), ("karman", "VMM")):
        stream = io.StringIO()
        path = ssp.export(REPO / f"{scenario}.json", variant, out / f"{scenario}_{variant}.ssp", fmu_dir=fmu_dir,
                          stream=stream)
        result[scenario, variant] = path, stream.getvalue()
    return result


@pytest.fixture(scope="module")
def clock_fmu(fmu_dir: Path) -> Path:
    return build_component(REPO / "tests" / "fakes" / "clock", "Clock", fmu_dir / "ssp_fakes", package="robofish_fake_clock")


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
    spec = json.loads((REPO / f"{scenario}.json").read_text())
    root = ssd_of(archive)
    files = members(archive)
    comps = root.findall("ssd:System/ssd:Elements/ssd:Component", NS)
    assert [c.get("name") for c in comps] == list(spec["components"])
    for c in comps:  # the FMU the master builds, byte for byte
        assert files[c.get("source")] == fmu_path(spec["components"][c.get("name")]["fmu"], fmu_dir).read_bytes()
    conns = [[f"{c.get('startElement')}.{c.get('startConnector')}", f"{c.get('endElement')}.{c.get('endConnector')}"]
             for c in root.iterfind("ssd:System/ssd:Connections/ssd:Connection", NS)]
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
    units = {u.get("name") for u in root.iterfind("ssd:Units/ssc:Unit", NS)}
    assert {"m", "m/s", "rad", "rad/s", "N.m"} <= units
    exp = root.find("ssd:DefaultExperiment", NS)
    assert (float(exp.get("startTime")), float(exp.get("stopTime"))) == (spec["time"].get("start", 0.0), spec["time"]["stop"])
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
    events = [(float(e.get("time")), [(s.get("element"), s.get("variable"), float(s.get("value"))) for s in e])
              for e in master.findall("rfm:Event", NS)]
    assert events == [(ev["time"], [(*k.split("."), v) for k, v in ev["set"].items()]) for ev in spec["events"]]


def test_export_warns_in_one_line_that_events_are_for_our_master_only(exported):
    archive, warning = exported["steady", "PM"]
    assert warning.count("\n") == 1 and warning.startswith(f"warning: {archive}: SSP 1.0 has no events")
    assert "t = 15 s (controller.v_ref = 0.5)" in warning and "org.robofish-cosim.master" in warning
    assert "other tools ignore it" in warning


def test_reject_events_fails_with_one_line_naming_the_events(tmp_path, capsys, fmu_dir):
    out = tmp_path / "x.ssp"
    rc = ssp.main(["export", str(REPO / "steady.json"), "--variant", "PM", "-o", str(out), "--reject-events",
                   "--fmu-dir", str(fmu_dir)])
    err = capsys.readouterr().err
    assert rc == 2 and not out.exists()
    assert err.splitlines() == [f"error: {REPO / 'steady.json'}: events[0]: SSP 1.0 has no events (--reject-events), "
                                "and the scenario sets values at t = 15 s (controller.v_ref = 0.5)"]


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


@pytest.mark.parametrize("args, message", [
    (["--variant", "PMX"], "steady.json: --variant: no variant 'PMX'; the scenario has PM, VMM, PM_open_loop_bio"),
    ([], "steady.json: --variant: expected one of the scenario's variants: PM, VMM, PM_open_loop_bio"),
])
def test_export_of_a_variant_that_does_not_exist_is_one_line_and_exit_2(args, message, tmp_path, capsys, fmu_dir):
    rc = ssp.main(["export", str(REPO / "steady.json"), "-o", str(tmp_path / "x.ssp"), "--fmu-dir", str(fmu_dir)] + args)
    err = capsys.readouterr().err
    assert rc == 2 and err.splitlines() == [f"error: {REPO}/{message}"]


def test_export_of_a_missing_scenario_or_an_in_process_model_is_refused(tmp_path, capsys):
    assert ssp.main(["export", str(tmp_path / "none.json")]) == 2
    assert capsys.readouterr().err.splitlines() == [f"error: scenario file not found: {tmp_path / 'none.json'}"]
    path = tmp_path / "inproc.json"
    path.write_text(json.dumps({"components": {"c": {"model": "tests.fakes.clock.model:ClockModel"}},
                                "connections": [], "time": {"stop": 0.01, "step": 0.001}}))
    assert ssp.main(["export", str(path), "-o", str(tmp_path / "x.ssp")]) == 2
    assert capsys.readouterr().err.splitlines() == [
        f"error: {path}: components.c.model: runs in-process and has no FMU; an SSP system is made of FMUs"]
