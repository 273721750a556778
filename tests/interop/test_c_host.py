"""Our plant FMU in a plain C host (dlopen, as a C/C++ FMI tool loads it): what the host must provide.

pythonfmu's binary embeds the host's CPython but does not link libpython: a C host has to load it with global
symbols first (LD_PRELOAD or dlopen RTLD_GLOBAL), and the FMU's model needs numpy importable in that
interpreter. ``c_host/host.c`` is compiled with gcc against fmpy's FMI 2.0 headers into a temporary folder.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import sysconfig
from pathlib import Path

import fmpy
import numpy as np
import pytest
from fmpy.fmi2 import FMU2Slave

HOST_C = Path(__file__).parent / "c_host" / "host.c"
STEPS, H = 20, 0.001
#: a held muscle command (stiffness [N.m/rad], rest angle [rad]) and a head-on current [m/s]
INPUTS = {"k1": 100.0, "theta10_rest": 0.2, "k2": 40.0, "theta21_rest": -0.3, "u0": 0.05}
OUTPUTS = ("x", "speed", "theta10", "theta21", "omega10", "omega21", "torque1", "power1", "thrust")

pytestmark = [pytest.mark.fmu, pytest.mark.engines]


def libpython() -> Path:
    """The running interpreter's shared library (``libpython3.11.so.1.0``)."""
    libdir = Path(sysconfig.get_config_var("LIBDIR"))
    name = sysconfig.get_config_var("INSTSONAME") or sysconfig.get_config_var("LDLIBRARY")
    path = libdir / name
    assert path.is_file(), f"no {path}: this Python has no shared libpython (built without --enable-shared)"
    return path


@pytest.fixture(scope="module")
def host(tmp_path_factory) -> Path:
    gcc = shutil.which("gcc")
    assert gcc, "gcc is needed to compile the C host"
    out = tmp_path_factory.mktemp("c_host") / "host"
    headers = Path(fmpy.__file__).parent / "c-code"
    subprocess.run(
        [gcc, "-std=c99", "-Wall", "-Wextra", "-Werror", f"-I{headers}", "-o", str(out), str(HOST_C), "-ldl"],
        check=True,
        capture_output=True,
        text=True,
    )
    return out


@pytest.fixture(scope="module")
def plant(build_fmu, tmp_path_factory):
    """(binary, resources folder, model description) of an extracted FishPlant.fmu."""
    fmu = build_fmu("plant")
    where = Path(fmpy.extract(str(fmu), str(tmp_path_factory.mktemp("plant_extracted"))))
    md = fmpy.read_model_description(str(fmu))
    binary = where / "binaries" / "linux64" / f"{md.coSimulation.modelIdentifier}.so"
    assert binary.is_file()
    return binary, where / "resources", md


def _python_env(extra: dict[str, str] | None = None, first_on_path: Path | None = None) -> dict[str, str]:
    """The environment of the C host: this interpreter's import path, so its embedded Python finds numpy."""
    env = {k: v for k, v in os.environ.items() if k not in ("LD_PRELOAD", "PYTHONPATH")}
    # not the resources/ folders of the pythonfmu FMUs other tests ran in this process (pythonfmu puts them on
    # sys.path): their copies of pythonfmu and their modules would shadow the plant's own in the C host
    path = [p for p in sys.path if p and Path(p).is_dir() and not (Path(p) / "slavemodule.txt").is_file()]
    if first_on_path is not None:
        path.insert(0, str(first_on_path))
    env["PYTHONPATH"] = os.pathsep.join(path)
    env.update(extra or {})
    return env


def _run_host(host: Path, plant, env: dict[str, str], preload_flag: bool = False) -> subprocess.CompletedProcess:
    binary, resources, md = plant
    vr = {v.name: v.valueReference for v in md.modelVariables}
    args = [str(host)] + (["-p", str(libpython())] if preload_flag else [])
    args += [str(binary), resources.as_uri(), md.guid, str(STEPS), repr(H), str(len(INPUTS))]
    for name, value in INPUTS.items():
        args += [str(vr[name]), repr(value)]
    args += [str(len(OUTPUTS))] + [str(vr[n]) for n in OUTPUTS]
    return subprocess.run(args, env=env, capture_output=True, text=True, timeout=60)


def _fmpy_reference(plant) -> np.ndarray:
    """The same call sequence through fmpy in this process: the oracle."""
    binary, resources, md = plant
    vr = {v.name: v.valueReference for v in md.modelVariables}
    fmu = FMU2Slave(
        guid=md.guid,
        unzipDirectory=str(resources.parent),
        modelIdentifier=md.coSimulation.modelIdentifier,
        instanceName="host",
    )
    fmu.instantiate()
    try:
        fmu.setupExperiment(startTime=0.0)
        vin, uin = [vr[n] for n in INPUTS], list(INPUTS.values())
        vout = [vr[n] for n in OUTPUTS]
        fmu.setReal(vin, uin)
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        rows = [[0.0] + fmu.getReal(vout)]
        for n in range(1, STEPS + 1):
            fmu.setReal(vin, uin)
            fmu.doStep((n - 1) * H, H)
            rows.append([n * H] + fmu.getReal(vout))
        fmu.terminate()
    finally:
        fmu.freeInstance()
    return np.array(rows)


def test_without_libpython_the_binary_does_not_load(host, plant):
    r = _run_host(host, plant, _python_env())
    assert r.returncode == 3, (r.returncode, r.stdout, r.stderr)
    assert "undefined symbol" in r.stderr and "_Py" in r.stderr, r.stderr


@pytest.mark.parametrize("how", ["LD_PRELOAD", "dlopen RTLD_GLOBAL"])
def test_with_libpython_and_numpy_it_runs_as_in_fmpy(host, plant, how):
    env = _python_env({"LD_PRELOAD": str(libpython())} if how == "LD_PRELOAD" else None)
    r = _run_host(host, plant, env, preload_flag=how != "LD_PRELOAD")
    assert r.returncode == 0, (r.returncode, r.stderr)
    got = np.array([[float(x) for x in line.split(",")] for line in r.stdout.splitlines()])
    want = _fmpy_reference(plant)
    assert got.shape == (STEPS + 1, len(OUTPUTS) + 1)
    assert np.abs(want[1:, 1:]).max() > 0, "the inputs must move the plant, or the comparison says nothing"
    np.testing.assert_array_equal(got, want, err_msg="the C host's outputs differ from fmpy's (bit for bit)")


def test_without_numpy_instantiation_returns_null(host, plant, tmp_path):
    hide = tmp_path / "no_numpy"
    (hide / "numpy").mkdir(parents=True)
    (hide / "numpy" / "__init__.py").write_text("raise ImportError('numpy hidden from the C host by the test')\n")
    r = _run_host(host, plant, _python_env({"LD_PRELOAD": str(libpython())}, first_on_path=hide))
    assert r.returncode == 4, (r.returncode, r.stdout, r.stderr)
    assert "fmi2Instantiate returned NULL" in r.stderr
    assert "numpy" in r.stderr, "the FMU should log why (the ImportError) through the host's logger"
