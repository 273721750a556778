"""The built FlowField FMU: validates, runs in fmpy, equals the pure model, fails cleanly."""

from __future__ import annotations

import zipfile
from xml.etree import ElementTree as ET

import numpy as np
import pytest

from cosim.components.slaves import FmuSlave, SlaveError
from fmus.flowfield.model import FlowFieldModel, FlowFieldParameters

pytestmark = pytest.mark.fmu

INPUTS = ["p0x", "p0y", "p1x", "p1y", "p2x", "p2y"]
OUTPUTS = ["u0", "v0", "u1", "v1", "u2", "v2", "ax0", "ay0", "ax1", "ay1", "ax2", "ay2"]


@pytest.fixture(scope="module")
def fmu(build_fmu):
    return build_fmu("flowfield")


def start(path, params, name="flow"):
    s = FmuSlave(path, name)
    s.instantiate()
    s.setup(0.0, 10.0)
    s.set_start(params)
    s.enter_initialization()
    return s


def test_fmu_validates_with_units(fmu):
    from fmpy.validation import validate_fmu

    assert validate_fmu(str(fmu)) == []
    with zipfile.ZipFile(fmu) as z:
        root = ET.fromstring(z.read("modelDescription.xml"))
        names = z.namelist()
    assert root.get("modelName") == "FlowField"
    units = {
        sv.get("name"): sv.find("Real").get("unit") for sv in root.iter("ScalarVariable") if sv.find("Real") is not None
    }
    assert units["u0"] == "m/s" and units["p2y"] == "m" and units["Gamma"] == "m2/s" and units["rc"] == "m"
    assert any(n.endswith("flowfield/data/karman_window.npz") for n in names)


@pytest.mark.parametrize(
    "params",
    [
        {"kind": "uniform", "current_u": 0.07, "current_v": -0.02},
        {"kind": "karman"},
        {"kind": "karman", "accelerations": True},
        {"kind": "karman", "cylinder_D": 0.1, "cylinder_U": 0.8, "stream_sign": 1, "current_u": -0.1, "y_centre": 0.03},
        {"kind": "recorded", "data_file": "karman_window.npz", "frame_u": 0.45},  # resolves inside the FMU's data/
    ],
)
def test_fmu_outputs_equal_the_pure_model(fmu, params):
    s = start(fmu, params)
    h = 1e-3
    try:

        def path(t):
            return np.array(
                [
                    0.45 * t,
                    0.05 * np.sin(14 * t),
                    0.45 * t - 0.12,
                    0.1 * np.sin(14 * t - 1),
                    0.45 * t - 0.36,
                    0.2 * np.sin(14 * t - 2),
                ]
            )

        vin, bin_ = s.real_buffer(INPUTS)
        vout, bout = s.real_buffer(OUTPUTS)
        bin_[:] = path(0.0)
        s.set_real(vin, bin_)
        s.exit_initialization()
        model = FlowFieldModel(FlowFieldParameters(**params))
        model.initialize(0.0, path(0.0))
        np.testing.assert_allclose(s.get_real(vout, bout), model.outputs(path(0.0)), rtol=0, atol=1e-12)
        for n in range(300):
            t = n * h
            model.step(t, h, path(t))
            bin_[:] = path(t + h)
            s.do_step(t, h)
            s.set_real(vin, bin_)
            np.testing.assert_allclose(
                s.get_real(vout, bout), model.outputs(path(t + h)), rtol=0, atol=1e-12, err_msg=f"t = {t + h}"
            )
        s.terminate()
    finally:
        s.free()


def test_fmu_state_round_trip(fmu):
    s = start(fmu, {"kind": "karman"})
    try:
        s.exit_initialization()
        vout, bout = s.real_buffer(OUTPUTS)
        for n in range(10):
            s.do_step(n * 0.01, 0.01)
        state = s.get_state()
        y = np.array(s.get_real(vout, bout))
        s.do_step(0.1, 0.3)
        assert not np.allclose(s.get_real(vout, bout), y)
        s.set_state(state)
        np.testing.assert_array_equal(s.get_real(vout, bout), y)
        s.free_state(state)
    finally:
        s.free()


def run_bad(fmu, params):
    """Initialize an instance with ``params``; return (SlaveError text or "", the FMU's messages)."""
    s = FmuSlave(fmu, "badflow")
    try:
        s.start_up(0.0, 1.0, params)
        return "", s.messages
    except SlaveError as exc:
        return str(exc), s.messages
    finally:
        s.free()


@pytest.mark.parametrize(
    "params, text",
    [
        ({"kind": "karman", "rc": -0.02}, "rc: expected >= 0 m, got -0.02"),
        ({"kind": "recorded", "data_file": "no_such_field.npz"}, "data_file: no such file 'no_such_field.npz'"),
        ({"kind": "recorded", "data_file": "BAD"}, "axis x: expected strictly increasing"),
        ({"kind": "recorded", "data_file": "SHAPE"}, "u: expected shape (nt, ny, nx)"),
    ],
)
def test_bad_parameters_fail_exit_initialization_with_message(fmu, tmp_path, params, text):
    x, y, t = np.array([0.0, 1.0, 0.5]), np.array([0.0, 1.0]), np.array([0.0])
    if params.get("data_file") == "BAD":
        np.savez(tmp_path / "bad.npz", x=x, y=y, t=t, u=np.zeros((1, 2, 3)), v=np.zeros((1, 2, 3)))
        params = {**params, "data_file": str(tmp_path / "bad.npz")}
    if params.get("data_file") == "SHAPE":
        np.savez(tmp_path / "shape.npz", x=np.sort(x), y=y, t=t, u=np.zeros((1, 3, 2)), v=np.zeros((1, 2, 3)))
        params = {**params, "data_file": str(tmp_path / "shape.npz")}
    error, messages = run_bad(fmu, params)
    assert "component 'badflow' failed at t = 0 s: initialization failed" in error, error
    assert any(text in m and "badflow" in m for m in messages), messages


def test_out_of_grid_mid_run_is_an_fmi_error(fmu):
    s = start(fmu, {"kind": "recorded", "data_file": "karman_window.npz", "frame_u": 0.45})
    try:
        s.exit_initialization()
        vin, bin_ = s.real_buffer(INPUTS)
        s.do_step(0.0, 0.01)
        bin_[:] = [0.0, 0.0, 0.0, 0.0, 0.0, 0.5]  # tail point 0.5 m to the side: outside the window
        s.set_real(vin, bin_)
        with pytest.raises(SlaveError, match="doStep"):
            s.do_step(0.01, 0.01)
        assert any("point p2" in m and "outside" in m for m in s.messages), s.messages
    finally:
        s.free()
