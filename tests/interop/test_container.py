"""The whole fish as one FMU (cosim.container, fmu-manipulation-toolbox's container) against our master.

The container FMU, run by fmpy alone in a subprocess (no cosim import), must record every output of every
component to the last bit as our master's run of the same archive: parallel mode as ``--algorithm jacobi``,
sequential mode as ``--algorithm gauss-seidel``, for PM and VMM, in still water and in the Karman street.
The tests also pin the upstream faults the build works around, so a fixed toolbox shows up here.
"""

from __future__ import annotations

import dataclasses
import io
import json
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

from cosim.inputs.scenario import scenario_document
from cosim.interop import container, ssp
from cosim.simulation.master import run_scenario
from fmus.common.component import choices_of
from fmus.controller.model import FishControllerParameters

REPO = Path(__file__).resolve().parents[2]

pytestmark = [pytest.mark.fmu, pytest.mark.engines]

#: fmpy alone: simulate the FMU at its default step, recording every output at every step, into an .npz
FMPY_RUN = """
import sys, numpy as np
from fmpy import read_model_description, simulate_fmu
fmu, stop, out = sys.argv[1], float(sys.argv[2]), sys.argv[3]
md = read_model_description(fmu)
h = float(md.defaultExperiment.stepSize)
names = [v.name for v in md.modelVariables if v.causality == "output"]
res = simulate_fmu(fmu, stop_time=stop, step_size=h, output_interval=h, output=names)
np.savez(out, time=res["time"], **{n: res[n] for n in names})
"""

#: archive, stop [s]: 200 steps of still water (5 ms), 1000 of the street (1 ms)
ARCHIVES = {"steady_PM": 1.0, "steady_VMM": 1.0, "karman_PM": 1.0, "karman_VMM": 1.0}


@pytest.fixture(scope="module")
def archives(tmp_path_factory, fmu_dir, build_fmu):
    for c in ("plant", "controller", "flowfield"):
        build_fmu(c)
    tmp = tmp_path_factory.mktemp("container")
    out = {}
    for name in ARCHIVES:
        scenario, variant = name.split("_")
        src = REPO / f"{scenario}.json"
        out[name] = ssp.export(src, variant, tmp / f"{name}.ssp", fmu_dir=fmu_dir, stream=io.StringIO())
    return out


def fmpy_alone(fmu: Path, stop: float, tmp: Path) -> dict[str, np.ndarray]:
    out = tmp / f"{fmu.stem}.npz"
    r = subprocess.run(
        [sys.executable, "-c", FMPY_RUN, str(fmu), repr(stop), str(out)], capture_output=True, text=True, timeout=300
    )
    assert r.returncode == 0, r.stderr[-2000:]
    return dict(np.load(out))


def master(
    archive: Path, algorithm: str, stop: float, out: Path, fmu_dir: Path, variant: str | None = None
) -> dict[str, np.ndarray]:
    outcome = run_scenario(
        archive,
        out=out,
        variants=[variant] if variant else None,
        stop=stop,
        algorithm=algorithm,
        quiet=True,
        plots=False,
        fmu_dir=fmu_dir,
        tables=True,
    )
    assert outcome.ok, outcome.summary
    return next(iter(outcome.tables.values()))


@pytest.mark.parametrize("mode", list(container.MODES))
@pytest.mark.parametrize("name", list(ARCHIVES))
def test_container_equals_master_to_the_last_bit(name, mode, archives, fmu_dir, tmp_path):
    stop = ARCHIVES[name]
    fmu = container.build(archives[name], tmp_path / f"{name}_{mode}.fmu", mode=mode, stream=io.StringIO())
    got = fmpy_alone(fmu, stop, tmp_path)
    want = master(archives[name], container.MODES[mode], stop, tmp_path / "master", fmu_dir)
    outputs = [n for n in got if n != "time"]
    recorded = [n for n in want if n != "time" and n != "controller.v_ref"]  # the master's columns: all outputs
    assert sorted(outputs) == sorted(recorded)
    assert len(got["time"]) == len(want["time"]) == round(stop / float(_ssd_step(archives[name]))) + 1
    np.testing.assert_array_equal(got["time"], want["time"])
    differ = {n: float(np.max(np.abs(got[n] - want[n]))) for n in outputs if not np.array_equal(got[n], want[n])}
    assert not differ, f"{name} {mode}: outputs differ from our master's {container.MODES[mode]} run: {differ}"


def _ssd_step(archive: Path) -> str:
    with zipfile.ZipFile(archive) as z:
        ssd = z.read("SystemStructure.ssd").decode()
    return ssd.split('stepSize="', 1)[1].split('"', 1)[0]


def test_the_modes_are_different_algorithms(archives, fmu_dir, tmp_path):
    """Otherwise the comparison above could not tell the modes apart: Jacobi and Gauss-Seidel differ here."""
    a = master(archives["karman_VMM"], "jacobi", 0.2, tmp_path / "j", fmu_dir)
    b = master(archives["karman_VMM"], "gauss-seidel", 0.2, tmp_path / "gs", fmu_dir)
    assert not np.array_equal(a["plant.speed"], b["plant.speed"])


def test_sequential_mode_follows_the_archive_order(fmu_dir, build_fmu, tmp_path):
    """Another Gauss-Seidel order (the plant last: it sees this step's torques) is another result; the
    container keeps it. The shipped order steps the plant first, after which controller and flow field read
    only the plant, so their own order could not show."""
    for c in ("plant", "controller", "flowfield"):
        build_fmu(c)
    doc = scenario_document(REPO / "steady.json")
    doc["algorithm"] = {"kind": "gauss-seidel", "order": ["flowfield", "controller", "plant"]}
    (tmp_path / "late.json").write_text(json.dumps(doc))
    archive = ssp.export(tmp_path / "late.json", "VMM", tmp_path / "late.ssp", fmu_dir=fmu_dir, stream=io.StringIO())
    fmu = container.build(archive, tmp_path / "late.fmu", mode="sequential", stream=io.StringIO())
    got = fmpy_alone(fmu, 0.5, tmp_path)
    want = master(archive, "gauss-seidel", 0.5, tmp_path / "master", fmu_dir)
    shipped = master(REPO / "steady.json", "gauss-seidel", 0.5, tmp_path / "shipped", fmu_dir, "VMM")
    assert not np.array_equal(want["plant.speed"], shipped["plant.speed"])
    for n in got:
        np.testing.assert_array_equal(got[n], want[n], err_msg=n)


def test_start_values_are_baked_into_the_container(archives, tmp_path):
    """The PM archive's ``controller.mode`` and ``v_ref`` reach the embedded controller (its default is VMM, 0)."""
    fmu = container.build(archives["steady_PM"], tmp_path / "pm.fmu", stream=io.StringIO())
    txt = container.container_txt(fmu)
    # mode is a switch, an Integer whose item PM is 1 (the model's choices, numbered from 1)
    pm = 1 + choices_of(next(f for f in dataclasses.fields(FishControllerParameters) if f.name == "mode")).index("PM")
    ints = txt.split("# Start values of controller_fmu.fmu - integer32:", 1)[1].split("#", 1)[0].split("\n")[2:-1]
    assert [line.split()[-1] for line in ints] == [str(pm)], ints
    reals = txt.split("# Start values of controller_fmu.fmu - real64:", 1)[1].split("#", 1)[0].split("\n")[2:-1]
    assert any(line.split()[-1] == "0.4" for line in reals), reals


def test_upstream_ssp_import_drops_parameter_sets_and_sequential(archives, tmp_path):
    """The faults of fmu-manipulation-toolbox 2.0 that cosim.container works around (docs/interop.md).

    If this fails, the toolbox was fixed: the workaround may go.
    """
    from fmu_manipulation_toolbox.assembly import Assembly

    (tmp_path / "a.ssp").write_bytes(archives["steady_PM"].read_bytes())
    asm = Assembly("a.ssp", default_step_size=0.005, default_sequential=True, fmu_directory=tmp_path)
    assert asm.root.start_values == {}  # the .ssv files hold v_ref = 0.4 and mode = PM for the controller
    assert asm.root.sequential is False  # asked for with default_sequential=True (the CLI's -sequential)


def test_cli_builds_and_reports_bad_input(archives, tmp_path):
    out = tmp_path / "fish.fmu"
    args = [sys.executable, "-m", "cosim.ssp", "container", str(archives["steady_VMM"]), "-o", str(out)]
    r = subprocess.run(args, cwd=REPO, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0 and r.stdout.strip() == str(out), r.stderr
    # the archive's algorithm (Gauss-Seidel for steady.json) is the default mode
    assert container.container_txt(out).split("\n")[2] == "0 0 1"
    r = subprocess.run(
        [sys.executable, "-m", "cosim.ssp", "container", str(tmp_path / "missing.ssp")],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert r.returncode == 2 and r.stderr.strip() == f"error: SSP file not found: {tmp_path / 'missing.ssp'}"


def test_start_text_for_every_type():
    """The container's text of a start value, whatever the variable's type (an Enumeration by item or number)."""
    from types import SimpleNamespace

    from cosim.inputs.scenario import Interface, Variable

    kinds = {"r": "Real", "i": "Integer", "b": "Boolean", "s": "String", "e": "Enumeration"}
    iface = Interface("x.fmu", {n: Variable(n, "parameter", "fixed", t) for n, t in kinds.items()})
    md_e = SimpleNamespace(
        declaredType=SimpleNamespace(items=[SimpleNamespace(name=n, value=v) for n, v in (("PM", 1), ("VMM", 2))])
    )
    assert container.start_text(iface, "r", 0.1 + 0.2) == "0.30000000000000004"  # round trip
    assert container.start_text(iface, "r", 3) == "3.0"
    assert container.start_text(iface, "i", 7) == "7"
    assert [container.start_text(iface, "b", v) for v in (True, False)] == ["true", "false"]
    assert container.start_text(iface, "s", "karman") == "karman"
    assert container.start_text(iface, "e", "VMM", md_e) == "2"
    assert container.start_text(iface, "e", 1, md_e) == "1"
    with pytest.raises(container.ContainerError, match="'PMX' is not an item"):
        container.start_text(iface, "e", "PMX", md_e)
