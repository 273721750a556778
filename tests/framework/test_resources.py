"""Every FMU instance finds its data files through its own resource location, not through a module's file.

pythonfmu keeps an FMU's Python package imported for the life of the process, from the folder the first
instance was extracted to. A host that extracts each instance to a fresh folder and deletes it after
``fmi2FreeInstance`` (libcosim and ECOS can) must still get working instances. The cycles run in a fresh
interpreter: in this one the packages may already be imported from a folder that still exists, which would
hide the fault.
"""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
import zipfile
from pathlib import Path

import numpy as np
import pytest

from fmus.build import switch_items
from fmus.controller.model import FishControllerModel, FishControllerParameters
from fmus.flowfield.model import FlowFieldModel, FlowFieldParameters

pytestmark = pytest.mark.fmu

REPO = Path(__file__).resolve().parents[2]
CYCLES = 10
STEPS = 20
H = 1e-3

# Runs in a fresh interpreter: CYCLES times per FMU, extract to a new folder, instantiate, run, free, delete.
_HOST = textwrap.dedent("""
    import json, shutil, sys, tempfile
    from fmpy import extract, fmi2, read_model_description

    def cycle(path, start, inputs, outputs, steps, h):
        md = read_model_description(path, validate=False)
        vr = {v.name: v.valueReference for v in md.modelVariables}
        folder = extract(path, tempfile.mkdtemp(prefix="fresh_host_"))
        messages = []
        callbacks = fmi2.fmi2CallbackFunctions()
        callbacks.logger = fmi2.fmi2CallbackLoggerTYPE(
            lambda env, name, status, cat, msg: messages.append(msg.decode())
        )
        callbacks.allocateMemory = fmi2.fmi2CallbackAllocateMemoryTYPE(fmi2.calloc)
        callbacks.freeMemory = fmi2.fmi2CallbackFreeMemoryTYPE(fmi2.free)
        fmu = fmi2.FMU2Slave(guid=md.guid, unzipDirectory=folder, modelIdentifier=md.coSimulation.modelIdentifier,
                             instanceName="fresh")
        rows = []
        try:
            fmu.instantiate(callbacks=callbacks, loggingOn=True)
            fmu.setupExperiment(startTime=0.0)
            for name, value in start.items():
                if isinstance(value, str):
                    fmu.setString([vr[name]], [value])
                elif isinstance(value, int):  # a switch, by its item's integer
                    fmu.setInteger([vr[name]], [value])
                else:
                    fmu.setReal([vr[name]], [value])
            fmu.setReal([vr[k] for k in inputs], list(inputs.values()))  # held from the start on
            fmu.enterInitializationMode()
            fmu.exitInitializationMode()
            for n in range(steps):
                fmu.setReal([vr[k] for k in inputs], list(inputs.values()))
                fmu.doStep(n * h, h)
                rows.append(fmu.getReal([vr[k] for k in outputs]))
            fmu.terminate()
        finally:
            fmu.freeInstance()
            shutil.rmtree(folder)  # the host deletes the extraction folder after freeing the instance
        return {"rows": rows, "messages": messages}

    jobs = json.loads(sys.argv[1])
    print(json.dumps([[cycle(**job) for job in jobs] for _ in range(int(sys.argv[2]))]))
""")


def _item(fmu, switch: str, name: str) -> int:
    """The integer of item ``name`` of ``switch``, as the FMU's model description lists it."""
    with zipfile.ZipFile(fmu) as z:
        return dict(switch_items(z.read("modelDescription.xml"))[switch])[name]


def _pure(model_cls, params, inputs: dict, outputs: list[str]) -> list[list[float]]:
    model = model_cls(params)
    u = model_cls.default_inputs()
    for name, value in inputs.items():
        u[model_cls.input_index(name)] = value
    model.initialize(0.0, u)
    rows = []
    for n in range(STEPS):
        model.step(n * H, H, u.copy())
        y = model.outputs(u)
        rows.append([float(y[model_cls.output_index(k)]) for k in outputs])
    return rows


def test_instances_extracted_to_fresh_folders_that_the_host_deletes_find_their_data(build_fmu):
    controller_in = {"v_ref": 0.4, "speed": 0.1, "theta10": 0.05, "theta21": -0.02, "omega10": 0.3, "omega21": 0.1}
    controller_out = ["frequency", "amplitude", "M1", "M2"]
    flow_in = {"p0x": 0.01, "p0y": 0.02, "p1x": -0.11, "p1y": 0.0, "p2x": -0.35, "p2y": -0.03}
    flow_out = ["u0", "v0", "u1", "v1", "u2", "v2"]
    jobs = [
        # the default gait table, 'robot': data/robot_table.csv inside the FMU
        {
            "path": str(build_fmu("controller")),
            "start": {"table": _item(build_fmu("controller"), "table", "robot")},
            "inputs": controller_in,
            "outputs": controller_out,
            "steps": STEPS,
            "h": H,
        },
        # a relative data_file is looked up in the FMU's data folder
        {
            "path": str(build_fmu("flowfield")),
            "start": {
                "kind": _item(build_fmu("flowfield"), "kind", "recorded"),
                "data_file": "karman_window.npz",
                "frame_u": 0.45,
            },
            "inputs": flow_in,
            "outputs": flow_out,
            "steps": STEPS,
            "h": H,
        },
    ]
    proc = subprocess.run(
        [sys.executable, "-c", _HOST, json.dumps(jobs), str(CYCLES)],
        capture_output=True,
        text=True,
        cwd=REPO / "tests",
        timeout=300,
    )  # not the repository: no fallback to its data folders
    assert proc.returncode == 0, proc.stderr[-2000:]
    cycles = json.loads(proc.stdout)
    assert len(cycles) == CYCLES
    expected = [
        _pure(FishControllerModel, FishControllerParameters(table="robot"), controller_in, controller_out),
        _pure(
            FlowFieldModel,
            FlowFieldParameters(kind="recorded", data_file="karman_window.npz", frame_u=0.45),
            flow_in,
            flow_out,
        ),
    ]
    # one message each: the configuration, at the end of initialization
    configurations = [
        "fresh: configuration: mode = VMM, filter_placement = reference, gait_update = beat, table = robot, "
        "spindle = fuzzy, spindle_normalisation = followed",
        "fresh: configuration: kind = recorded, drift = True, periodic = True, accelerations = False",
    ]
    for k, results in enumerate(cycles):
        for job, result, want, conf in zip(jobs, results, expected, configurations, strict=True):
            assert result["messages"] == [conf], f"cycle {k}, {Path(job['path']).name}: {result['messages']}"
            np.testing.assert_array_equal(result["rows"], want, err_msg=f"cycle {k}, {Path(job['path']).name}")


def test_the_wrapper_passes_the_instance_resource_folder_to_the_model(tmp_path):
    from fmus.controller.fmu import FishController

    # a resource folder holding the staged package with a gait table of its own
    data = tmp_path / "resources" / "fmus" / "controller" / "data"
    data.mkdir(parents=True)
    (data / "robot_table.csv").write_text("v,f,a\n0.0,1.0,0.5\n1.0,3.0,0.9\n")
    slave = FishController(instance_name="c", resources=str(tmp_path / "resources"))
    slave.setup_experiment(0.0, None, None)
    slave.enter_initialization_mode()
    slave.exit_initialization_mode()
    frequency = slave.get_real([slave._adapter.vr_out + FishControllerModel.output_index("frequency")])[0]
    assert slave._adapter.model.data_dir == data
    assert frequency == 1.0  # v_ref 0 -> the first row of this table, not of the shipped one
    # without a resource location (in-process) the model uses its package's own data folder
    assert FishControllerModel().data_dir == FishControllerModel.default_data_dir()
    assert (FishControllerModel.default_data_dir() / "robot_table.csv").is_file()
