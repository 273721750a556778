"""The three components as FMI 3.0 FMUs (pythonfmu3, fmus/build3.py) in our master, ECOS and libcosim.

The FMI 3.0 FMUs wrap the same models through the same adapter as the FMI 2.0 ones, so every system built of
them must record the FMI 2.0 system's numbers to the last bit: in our master (both algorithms) and in ECOS.
libcosim loads no FMI 3.0 FMU: that must be one clear line. The pythonfmu3 0.3.4 faults the wrapper avoids
are tested too: state restore (the wrapper's own, pickled), array setters (none registered; the fault itself
is pinned), and failures, which must reach the host as fmi3Error statuses, never as fatal calls.
"""

from __future__ import annotations

import io
import json
import subprocess
import sys
import textwrap
import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET

import numpy as np
import pytest

from cosim.components.slaves3 import Fmu3Slave, fmi_version, open_fmu
from cosim.inputs.scenario import scenario_document
from cosim.interop import ssp
from cosim.simulation.master import run_scenario
from cosim.stepping.recorder import read_csv
from fmus.build import PACKAGE_DIR
from fmus.build3 import ensure_built3, source_digest3

REPO = Path(__file__).resolve().parents[2]

pytestmark = [pytest.mark.fmu]


@pytest.fixture(scope="module")
def fmus3(tmp_path_factory) -> dict[str, Path]:
    return ensure_built3(out_dir=tmp_path_factory.mktemp("fmi3"))


@pytest.fixture(scope="module")
def fmus2(build_fmu) -> dict[str, Path]:
    return {c: build_fmu(c) for c in ("plant", "controller", "flowfield")}


def _scenario(src: str, fmus: dict[str, Path], tmp: Path, name: str) -> Path:
    """``src`` (its bases merged) with every component's FMU replaced by the given files."""
    doc = scenario_document(REPO / src)
    for spec in doc["components"].values():
        spec["fmu"] = str(fmus[spec["fmu"]])
    out = tmp / name
    out.write_text(json.dumps(doc))
    return out


def _table(scenario: Path, variant: str, stop: float, algorithm: str, out: Path) -> dict[str, np.ndarray]:
    outcome = run_scenario(
        scenario, out=out, variants=[variant], stop=stop, algorithm=algorithm, quiet=True, plots=False, tables=True
    )
    assert outcome.ok, outcome.summary
    return next(iter(outcome.tables.values()))


def _assert_same(got: dict[str, np.ndarray], want: dict[str, np.ndarray], what: str) -> None:
    assert list(got) == list(want), f"{what}: columns {set(got) ^ set(want)}"
    differ = {n: float(np.max(np.abs(got[n] - want[n]))) for n in got if not np.array_equal(got[n], want[n])}
    assert not differ, f"{what}: {differ}"


# -- the build ----------------------------------------------------------------------------------------------
def test_fmi3_fmus_validate_with_units_bounds_and_dependencies(fmus3):
    from fmpy.validation import validate_fmu

    for component, path in fmus3.items():
        assert validate_fmu(str(path)) == [], component
        assert fmi_version(path) == "3.0"
        with zipfile.ZipFile(path) as z:
            root = ET.fromstring(z.read("modelDescription.xml"))
        floats = root.find("ModelVariables").findall("Float64")
        assert floats and all(f.get("unit") for f in floats), component  # every Float64 has a unit
        units = {u.get("name") for u in root.find("UnitDefinitions")}
        assert {f.get("unit") for f in floats} <= units
        assert not list(root.iter("Dimension"))  # scalars only (pythonfmu3's array setter fails, see below)
        assert root.find("CoSimulation").get("canGetAndSetFMUState") == "true"
        outputs = root.find("ModelStructure").findall("Output")
        assert outputs and any(o.get("dependencies") for o in outputs), component
    with zipfile.ZipFile(fmus3["controller"]) as z:
        root = ET.fromstring(z.read("modelDescription.xml"))
    v_ref = next(f for f in root.iter("Float64") if f.get("name") == "v_ref")
    assert v_ref.get("unit") == "m/s"
    bounded = [f for f in root.iter("Float64") if f.get("causality") == "parameter" and f.get("min") is not None]
    assert bounded, "no parameter carries its declared min"


def test_build_cli_and_digest(tmp_path):
    r = subprocess.run(
        [sys.executable, "-m", "fmus.build", "--fmi", "3", "plant", "--out", str(tmp_path)],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert r.returncode == 0, r.stderr
    fmu = tmp_path / "FishPlant.fmu"
    assert r.stdout.strip() == f"plant: {fmu}" and fmi_version(fmu) == "3.0"
    with zipfile.ZipFile(fmu) as z:
        info = json.loads(z.read("resources/robofish_build.json"))
        names = z.namelist()
    assert info["source_digest"] == source_digest3(PACKAGE_DIR / "plant")
    # the FMI 2.0 wrapper (it imports pythonfmu) is not shipped; the FMI 3.0 package has its own name
    assert "resources/robofish3_plant/common/slave3.py" in names
    assert not any(n.endswith("common/slave.py") for n in names)


# -- our master -------------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "scenario, variant, algorithm, stop",
    [("steady.json", "PM", "gauss-seidel", 1.0), ("karman.json", "VMM", "jacobi", 1.0)],
    ids=["steady-PM-gauss-seidel", "karman-VMM-jacobi"],
)
def test_master_runs_fmi3_system_as_the_fmi2_one(scenario, variant, algorithm, stop, fmus3, fmus2, tmp_path):
    s3 = _scenario(scenario, fmus3, tmp_path, "fmi3.json")
    s2 = _scenario(scenario, fmus2, tmp_path, "fmi2.json")
    got = _table(s3, variant, stop, algorithm, tmp_path / "o3")
    want = _table(s2, variant, stop, algorithm, tmp_path / "o2")
    assert len(got["time"]) == round(stop / json.loads(s3.read_text())["time"]["step"]) + 1
    _assert_same(got, want, f"{scenario} {variant} {algorithm}")


def test_fmi3_components_in_worker_processes(fmus3, tmp_path):
    """``--workers``: each FMI 3.0 FMU in a worker process (cosim.worker opens it by its version) as in-process."""
    s3 = _scenario("steady.json", fmus3, tmp_path, "fmi3.json")
    kw = dict(out=tmp_path / "w", variants=["VMM"], stop=0.2, quiet=True, plots=False, tables=True)
    workers = run_scenario(s3, workers=True, **kw)
    assert workers.ok, workers.summary
    _assert_same(next(iter(workers.tables.values())), _table(s3, "VMM", 0.2, "gauss-seidel", tmp_path / "i"), "workers")


def test_open_fmu_picks_the_fmi_version(fmus3, fmus2):
    a = open_fmu(fmus3["plant"], "p3")
    b = open_fmu(fmus2["plant"], "p2")
    try:
        assert isinstance(a, Fmu3Slave) and not isinstance(b, Fmu3Slave)
    finally:
        a.free(), b.free()


def test_state_restore_continues_bit_for_bit(fmus3):
    """The wrapper's own state (the adapter's, model memory included, pickled) instead of pythonfmu3's."""
    s = Fmu3Slave(fmus3["controller"], "ctrl").start_up(0.0, 1.0, {"v_ref": 0.4, "mode": "VMM"})
    try:
        names = ["M1", "M2", "k1", "theta10_rest"]
        vrs, vals = s.real_buffer(names)
        h = 0.001
        for k in range(50):
            s.do_step(k * h, h)
        state = s.get_state()
        for k in range(50, 80):
            s.do_step(k * h, h)
        first = list(s.get_real(vrs, vals))
        s.set_state(state)
        for k in range(50, 80):
            s.do_step(k * h, h)
        assert list(s.get_real(vrs, vals)) == first
        s.free_state(state)
        # serialized and back (fmi3SerializeFMUState / fmi3DeserializeFMUState)
        fmu = s._fmu
        blob = fmu.serializeFMUState(fmu.getFMUState())
        s.do_step(80 * h, h)
        after = list(s.get_real(vrs, vals))
        fmu.setFMUState(fmu.deserializeFMUState(blob))
        s.do_step(80 * h, h)
        assert list(s.get_real(vrs, vals)) == after
    finally:
        s.free()


FAILING = """
import sys
from fmpy import fmi3, read_model_description, extract
from fmpy.fmi1 import FMICallException
fmu = sys.argv[1]
md = read_model_description(fmu)
statuses = []
for run in range(3):  # three instances, each failing: pythonfmu3 crashed at the second fatal call
    d = extract(fmu)
    s = fmi3.FMU3Slave(guid=md.guid, unzipDirectory=d, modelIdentifier=md.coSimulation.modelIdentifier,
                       instanceName=f"plant{run}")
    messages = []
    s.instantiate(loggingOn=True, logMessage=lambda env, status, cat, msg: messages.append((status, msg)))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    s.setFloat64([vr["m0"]], [-1.0])  # a negative mass: invalid
    s.enterInitializationMode(startTime=0.0)
    s.exitInitializationMode()
    for k in range(5):
        try:
            s.doStep(k * 0.001, 0.001)
            statuses.append("ok")
        except FMICallException as e:
            statuses.append(e.status)
    s.terminate(); s.freeInstance(); s.freeLibrary()
    assert any(b"m0" in m for st, m in messages if st == 3), messages
print("statuses", sorted(set(statuses)), len(statuses))
"""


def test_failures_are_error_statuses_never_fatal(fmus3):
    """Invalid parameters and every refused step come back as fmi3Error; the process survives 15 of them."""
    r = subprocess.run(
        [sys.executable, "-c", FAILING, str(fmus3["plant"])], capture_output=True, text=True, timeout=120
    )
    assert r.returncode == 0, r.stderr[-2000:]
    assert r.stdout.strip() == "statuses [3] 15", r.stdout


def test_pythonfmu3_array_setter_fails_with_this_numpy():
    """The upstream fault the wrapper avoids by registering scalars only (if this fails, pythonfmu3 or numpy
    changed: arrays may become usable)."""
    code = textwrap.dedent(
        """
        import numpy as np
        from pythonfmu3 import Dimension, Fmi3Causality, Fmi3Slave, Float64
        class A(Fmi3Slave):
            def __init__(self, **kw):
                super().__init__(**kw)
                self.x = np.zeros(2)
                two = [Dimension(start="2")]
                self.register_variable(Float64("x", causality=Fmi3Causality.parameter, dimensions=two))
            def do_step(self, t, h):
                return True
        a = A(instance_name="a")
        try:
            a.set_float64([0], [1.0, 2.0])
        except TypeError as exc:
            print("TypeError", "newshape" in str(exc))
        else:
            print("set", a.x.tolist())
        """
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    if np.lib.NumpyVersion(np.__version__) >= "2.4.0":
        assert r.stdout.strip() == "TypeError True"


# -- other engines ----------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def archives(fmus3, fmus2, tmp_path_factory):
    tmp = tmp_path_factory.mktemp("fmi3_ssp")
    out = {}
    for tag, fmus in (("fmi3", fmus3), ("fmi2", fmus2)):
        scn = _scenario("karman.json", fmus, tmp, f"karman_{tag}.json")
        out[tag] = ssp.export(scn, "VMM", tmp / f"karman_{tag}.ssp", stream=io.StringIO())
    return out


def _engine(engine: str, archive: Path, out: Path, stop: float) -> subprocess.CompletedProcess:
    args = [sys.executable, "-m", "cosim.engines", engine, str(archive), "-o", str(out), "--stop", repr(stop)]
    return subprocess.run(args, cwd=REPO, capture_output=True, text=True, timeout=300)


@pytest.mark.engines
def test_ecos_runs_fmi3_system_as_the_fmi2_one(archives, tmp_path):
    results = {}
    for tag, archive in archives.items():
        r = _engine("ecos", archive, tmp_path / f"{tag}.csv", 0.5)
        assert r.returncode == 0, r.stderr
        results[tag] = read_csv(tmp_path / f"{tag}.csv")
    assert len(results["fmi3"]["time"]) == 501
    _assert_same(results["fmi3"], results["fmi2"], "ECOS, karman VMM")


@pytest.mark.engines
def test_libcosim_refuses_fmi3_in_one_line(archives, tmp_path):
    r = _engine("libcosim", archives["fmi3"], tmp_path / "x.csv", 0.1)
    assert r.returncode == 2
    assert r.stderr.strip() == (
        f"error: libcosim: components plant, controller, flowfield: FMI 3.0 in {archives['fmi3']}; "
        "libcosim (libcosimpy 0.0.6) loads FMI 1.0 and 2.0 FMUs only"
    )
    assert not (tmp_path / "x.csv").exists()


def test_build_rejects_an_unknown_component(tmp_path):
    from fmus.build import BuildError

    with pytest.raises(BuildError, match="unknown component 'fin'"):
        ensure_built3(["fin"], tmp_path)


def test_every_parameter_type_through_fmi3(tmp_path):
    """Real, Integer, Boolean, String and an Enumeration parameter, set by a host and used by the model."""
    from fmpy import read_model_description

    from fmus.build3 import build_component3
    from tests.fakes.switch.model import SwitchModel

    fmu = build_component3(
        REPO / "tests" / "fakes" / "switch", "Switch", tmp_path, package="robofish3_fake_switch", model_cls=SwitchModel
    )
    with zipfile.ZipFile(fmu) as z:
        root = ET.fromstring(z.read("modelDescription.xml"))
    enum_type = root.find("TypeDefinitions").find("EnumerationType")
    assert [i.get("name") for i in enum_type.findall("Item")] == ["single", "double", "triple"]
    mode = next(v for v in root.find("ModelVariables") if v.get("name") == "mode")
    assert mode.tag == "Enumeration" and mode.get("declaredType") == enum_type.get("name")
    assert {v.get("name"): v.tag for v in root.find("ModelVariables")} == {
        "gain": "Float64",
        "count": "Int32",
        "on": "Boolean",
        "label": "String",
        "mode": "Enumeration",
        "u": "Float64",
        "y": "Float64",
        "n_label": "Float64",
        "time": "Float64",
    }
    md = read_model_description(str(fmu))
    assert {v.name: v.type for v in md.modelVariables}["mode"] == "Enumeration"
    s = Fmu3Slave(fmu, "switch").start_up(
        0.0, 1.0, {"gain": 2.0, "count": 5, "on": True, "label": "hello", "mode": 3, "u": 0.25}
    )
    try:
        vrs, vals = s.real_buffer(["y", "n_label"])
        assert list(s.get_real(vrs, vals)) == [2.0 * 0.25 * 3 + 5, 5.0]
        read = s.other_reader(["count", "on", "mode"])
        out = np.zeros(3)
        read(out)
        assert out.tolist() == [5.0, 1.0, 3.0]
        s.do_step(0.0, 0.1)
    finally:
        s.free()
