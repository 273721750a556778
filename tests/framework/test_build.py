"""The shared build path: units, InitialUnknowns, validation, staleness."""

from __future__ import annotations

import shutil
import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET

import pytest
from fmpy.validation import validate_fmu

from fmus.build import (
    BuildError,
    _postprocess_model_description,
    build_component,
    is_stale,
    recorded_digest,
    source_digest,
)
from tests.fakes.gain.model import GainModel

REPO = Path(__file__).resolve().parents[2]
GAIN = REPO / "tests" / "fakes" / "gain"


def _model_description(fmu: Path) -> ET.Element:
    with zipfile.ZipFile(fmu) as z:
        return ET.fromstring(z.read("modelDescription.xml"))


@pytest.mark.fmu
def test_built_fmu_validates_and_carries_units(gain_fmu):
    assert validate_fmu(str(gain_fmu)) == []
    root = _model_description(gain_fmu)
    units = {u.get("name") for u in root.find("UnitDefinitions")}
    reals = [
        (sv.get("name"), sv.find("Real").get("unit"))
        for sv in root.iter("ScalarVariable")
        if sv.find("Real") is not None
    ]
    assert dict(reals) == {"k": "1", "fail_at": "s", "u": "m", "y": "m", "n": "1"}
    assert units == {"1", "m", "s"}
    m = root.find("UnitDefinitions/Unit[@name='m']/BaseUnit")
    assert m.attrib == {"m": "1"}


@pytest.mark.fmu
def test_initial_unknowns_list_every_output(gain_fmu):
    root = _model_description(gain_fmu)
    variables = root.findall("ModelVariables/ScalarVariable")
    outputs = {str(i) for i, sv in enumerate(variables, 1) if sv.get("causality") == "output"}
    initial = {u.get("index") for u in root.find("ModelStructure/InitialUnknowns")}
    assert initial == outputs == {"5", "6"}


@pytest.mark.fmu
def test_state_flags_are_declared(gain_fmu):
    cs = _model_description(gain_fmu).find("CoSimulation")
    assert cs.get("canGetAndSetFMUstate") == "true"
    assert cs.get("canSerializeFMUstate") == "true"


@pytest.mark.fmu
def test_rebuild_only_when_a_source_changes(tmp_path):
    src = tmp_path / "gain"
    shutil.copytree(GAIN, src, ignore=shutil.ignore_patterns("__pycache__"))
    out = tmp_path / "out"
    fmu = build_component(src, "Gain", out, package="robofish_fake_gain_copy")
    assert recorded_digest(fmu) == source_digest(src)
    assert not is_stale(src, fmu)
    (src / "model.py").write_text((src / "model.py").read_text() + "\n# changed\n")
    assert is_stale(src, fmu)
    assert is_stale(src, out / "Missing.fmu")


def test_real_without_unit_is_a_build_error():
    xml = b"""<fmiModelDescription fmiVersion="2.0"><CoSimulation modelIdentifier="Gain"/>
      <ModelVariables><ScalarVariable name="mystery" causality="output"><Real/></ScalarVariable></ModelVariables>
      <ModelStructure><Outputs><Unknown index="1"/></Outputs></ModelStructure></fmiModelDescription>"""
    with pytest.raises(BuildError, match="'mystery' has no unit"):
        _postprocess_model_description(xml, GainModel)


@pytest.mark.fmu
def test_real_start_values_round_trip_exactly(build_fmu):
    import dataclasses

    from fmpy import read_model_description

    from fmus.plant.model import FishPlantParameters

    md = read_model_description(str(build_fmu("plant")))
    starts = {v.name: v.start for v in md.modelVariables if v.causality == "parameter" and v.type == "Real"}
    for f in dataclasses.fields(FishPlantParameters):
        if isinstance(f.default, float):
            assert float(starts[f.name]) == f.default, f.name


@pytest.mark.fmu
@pytest.mark.parametrize("component", ["plant", "controller", "flowfield"])
def test_default_experiment_is_the_time_grid_of_the_shipped_scenarios(build_fmu, component):
    from fmpy import read_model_description

    from cosim.inputs.scenario import scenario_document

    path = build_fmu(component)
    assert validate_fmu(str(path)) == []
    ex = read_model_description(str(path)).defaultExperiment
    grids = [scenario_document(REPO / scenario)["time"] for scenario in ("steady.json", "karman.json")]
    for grid in grids:
        assert (float(ex.startTime), float(ex.stopTime)) == (grid["start"], grid["stop"])
    # the step that stays within 1 % of the converged numbers in both flows (docs/master.md): the smallest
    assert float(ex.stepSize) == min(grid["step"] for grid in grids)
    tags = [child.tag for child in _model_description(path)]
    # FMI 2.0 element order: DefaultExperiment, then VendorAnnotations (the switches' items), ModelVariables
    assert tags[tags.index("DefaultExperiment") + 1 : tags.index("ModelVariables")] in ([], ["VendorAnnotations"])


@pytest.mark.parametrize("component", ["plant", "controller", "flowfield"])
def test_a_component_is_made_from_its_own_folder_and_the_framework(component):
    """The source digest (and so the staleness check) covers what the FMU ships: the component and fmus/common,
    with the shared geometry the other components' defaults read; no other component's files."""
    from fmus.build import PACKAGE_DIR, _source_files

    folders = {arc.split("/")[0] for arc, _ in _source_files(PACKAGE_DIR / component)}
    assert folders == {"common", component}
    assert "common/geometry.py" in {arc for arc, _ in _source_files(PACKAGE_DIR / component)}


@pytest.mark.fmu
def test_the_suite_builds_our_fmus_once_per_run(tmp_path, monkeypatch, fmu_dir):
    """The first process builds into the run's folder under the lock; the next finds them built."""
    import fmus.build
    from fmus import COMPONENTS
    from fmus.build import PACKAGE_DIR
    from tests import conftest

    monkeypatch.setattr(conftest, "build_component", fmus.build.build_component)
    first = conftest.shared_fmus(tmp_path)
    stamps = {p.name: p.stat().st_mtime_ns for p in first.glob("*.fmu")}
    assert sorted(stamps) == ["FishController.fmu", "FishPlant.fmu", "FlowField.fmu"]

    def no_second_build(*args, **kwargs):
        raise AssertionError("built again")

    monkeypatch.setattr(conftest, "build_component", no_second_build)
    assert conftest.shared_fmus(tmp_path) == first
    assert {p.name: p.stat().st_mtime_ns for p in first.glob("*.fmu")} == stamps
    # and this worker's folder holds FMUs of the sources as they are now
    for component in ("plant", "controller", "flowfield"):
        fmu = fmu_dir / f"{COMPONENTS[component]}.fmu"
        assert recorded_digest(fmu) == recorded_digest(first / fmu.name) == source_digest(PACKAGE_DIR / component)
