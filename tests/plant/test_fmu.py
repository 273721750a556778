"""The FishPlant FMU: the wrapper class in-process, then the built FMU driven through fmpy."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.validation import validate_fmu

from cosim.components.slaves import FmuSlave, SlaveError
from fmus.common.component import choice_value, choices_of
from fmus.plant.fmu import FishPlant
from fmus.plant.model import FishPlantModel, FishPlantParameters

H = 1e-3
INPUTS = [p.name for p in FishPlantModel.INPUTS]
OUTPUTS = [p.name for p in FishPlantModel.OUTPUTS]
ISSUE_INPUTS = {
    "M1": "N.m",
    "M2": "N.m",
    **{n: "m/s" for n in ("u0", "v0", "u1", "v1", "u2", "v2")},
    **{
        n: u
        for j, a in ((1, "theta10"), (2, "theta21"))
        for n, u in (
            (f"k{j}", "N.m/rad"),
            (f"k{j}_rate", "N.m/(rad.s)"),
            (f"{a}_rest", "rad"),
            (f"{a}_rest_rate", "rad/s"),
            (f"{a}_rest_acc", "rad/s2"),
            (f"{a}_rest_jerk", "rad/s3"),
        )
    },
    **{n: "m/s2" for n in ("ax0", "ay0", "ax1", "ay1", "ax2", "ay2")},
}
ISSUE_OUTPUTS = {
    "x": "m",
    "speed": "m/s",
    "theta10": "rad",
    "theta21": "rad",
    "omega10": "rad/s",
    "omega21": "rad/s",
    **{n: "m" for n in ("p0x", "p0y", "p1x", "p1y", "p2x", "p2y")},
    "thrust": "N",
    "head_force": "N",
    "torque1": "N.m",
    "torque2": "N.m",
    "power1": "W",
    "power2": "W",
    **{
        n: "J"
        for n in (
            "work1",
            "work2",
            "work1_positive",
            "work2_positive",
            "useful_work",
            "head_drag_loss",
            "body_plate_loss",
            "tail_plate_loss",
            "flow_work",
        )
    },
}
N_MUSCLE = len(INPUTS) - 8  # the muscle command (and the water's acceleration) inputs follow M1, M2 and the flow


def _inputs(k: int) -> list[float]:
    """Torque-mode inputs of step k: torques, flow, and a zero muscle command (ignored in torque mode)."""
    return [*_torques(k), *_flow(k), *[0.0] * N_MUSCLE]


def _torques(k: int) -> tuple[float, float]:
    w = 2 * math.pi * 2.2 * k * H
    return 2.0 * math.sin(w), 0.8 * math.sin(w - math.pi / 2)


def _flow(k: int) -> list[float]:
    return [0.05, 0.0, 0.04 * math.sin(0.9 * k * H), 0.1, -0.02, 0.15 * math.cos(1.3 * k * H)]


def _pure_run(steps: int, **params) -> np.ndarray:
    model = FishPlantModel(FishPlantParameters(**{"actuation": "torque", **params}))
    model.initialize(0.0, model.default_inputs())
    u = model.default_inputs()
    rows = []
    for k in range(steps):
        u[:] = _inputs(k)
        model.step(k * H, H, u)
        rows.append(model.outputs(u))
    return np.array(rows)


# -- the wrapper class, without building an FMU ---------------------------------------------------------
def test_wrapper_registers_the_interface_and_steps_like_the_model():
    s = FishPlant(instance_name="inproc")
    by_name = {v.name: v for v in s.vars.values()}
    params = [f.name for f in dataclasses.fields(FishPlantParameters)]
    assert [v.name for v in s.vars.values()] == params + INPUTS + OUTPUTS
    assert set(ISSUE_INPUTS) == set(INPUTS) and set(ISSUE_OUTPUTS) <= set(OUTPUTS)
    by_name["m0"].setter(1.1)
    by_name["actuation"].setter("torque")
    s.setup_experiment(0.0, None, None)
    s.enter_initialization_mode()
    s.exit_initialization_mode()
    expected = _pure_run(50, m0=1.1)
    for k in range(50):
        for name, value in zip(INPUTS, _inputs(k), strict=False):
            by_name[name].setter(value)
        assert s.do_step(k * H, H)
        got = [by_name[n].getter() for n in OUTPUTS]
        assert got == list(expected[k]), f"step {k}"
    by_name["M1"].setter(math.nan)
    assert s.do_step(50 * H, H) is False
    assert "inproc: step from t = 0.05 s failed: non-finite input M1" in s.log_queue[-1].msg


# -- the built FMU --------------------------------------------------------------------------------------


def _start(slave: FmuSlave, **start) -> FmuSlave:
    return slave.start_up(0.0, 30.0, {"actuation": "torque", **start})


def _fmu_steps(slave: FmuSlave, k0: int, steps: int) -> np.ndarray:
    vin, bin_ = slave.real_buffer(INPUTS)
    vout, bout = slave.real_buffer(OUTPUTS)
    rows = []
    for k in range(k0, k0 + steps):
        bin_[:] = _inputs(k)
        slave.set_real(vin, bin_)
        slave.do_step(k * H, H)
        rows.append(list(slave.get_real(vout, bout)))
    return np.array(rows)


@pytest.mark.fmu
def test_fmu_validates_with_units_and_the_issue_interface(build_fmu):
    path = build_fmu("plant")
    assert validate_fmu(str(path)) == []
    md = read_model_description(str(path))
    assert md.modelName == "FishPlant"
    variables = {v.name: v for v in md.modelVariables}
    for name, unit in ISSUE_INPUTS.items():
        assert (variables[name].causality, variables[name].unit) == ("input", unit), name
    for name, unit in ISSUE_OUTPUTS.items():
        assert (variables[name].causality, variables[name].unit) == ("output", unit), name
    for f in dataclasses.fields(FishPlantParameters):
        v = variables[f.name]
        assert (v.causality, v.unit or "") == ("parameter", f.metadata["unit"]), f.name
        if choices_of(f):  # a switch: an Integer, its default's item value
            assert (v.type, int(v.start)) == ("Integer", choice_value(f, f.default)), f.name
        elif isinstance(f.default, str):
            assert v.start == f.default, f.name
        else:
            assert float(v.start) == pytest.approx(f.default, rel=1e-15), f.name  # the XML keeps 16 digits


@pytest.mark.fmu
def test_fmu_reproduces_the_pure_model_bit_for_bit(build_fmu):
    s = _start(FmuSlave(build_fmu("plant"), "plant"), speed_0=0.1, theta21_0=0.2)
    try:
        got = _fmu_steps(s, 0, 1500)
    finally:
        s.free()
    expected = _pure_run(1500, speed_0=0.1, theta21_0=0.2)
    np.testing.assert_array_equal(got, expected)
    assert np.ptp(got[:, OUTPUTS.index("theta21")]) > 0.1


@pytest.mark.fmu
def test_two_instances_in_one_process_stay_independent(build_fmu):
    path = build_fmu("plant")
    a = _start(FmuSlave(path, "a"))
    b = _start(FmuSlave(path, "b"), m0=1.6, A0=0.02)
    try:
        rows_a, rows_b = [], []
        for k0 in range(0, 600, 100):  # interleaved in blocks
            rows_a.append(_fmu_steps(a, k0, 100))
            rows_b.append(_fmu_steps(b, k0, 100))
    finally:
        a.free()
        b.free()
    np.testing.assert_array_equal(np.vstack(rows_a), _pure_run(600))
    np.testing.assert_array_equal(np.vstack(rows_b), _pure_run(600, m0=1.6, A0=0.02))


@pytest.mark.fmu
def test_fmu_state_rollback_repeats_the_steps(build_fmu):
    s = _start(FmuSlave(build_fmu("plant"), "rollback"))
    try:
        _fmu_steps(s, 0, 200)
        state = s.get_state()
        first = _fmu_steps(s, 200, 100)
        s.set_state(state)
        again = _fmu_steps(s, 200, 100)
        s.free_state(state)
    finally:
        s.free()
    np.testing.assert_array_equal(first, again)


@pytest.mark.fmu
def test_nan_torque_is_an_fmi_error_with_a_message_several_times_in_a_row(build_fmu):
    path = build_fmu("plant")
    for k in range(4):  # an escaping exception would crash the host by the third
        s = _start(FmuSlave(path, f"nan{k}"))
        try:
            _fmu_steps(s, 0, 20)
            vin, bin_ = s.real_buffer(["M1"])
            bin_[0] = math.nan
            s.set_real(vin, bin_)
            with pytest.raises(SlaveError, match=rf"'nan{k}' failed at t = 0.02 s: doStep.*non-finite input M1"):
                s.do_step(20 * H, H)
            assert any("non-finite input M1" in m for m in s.messages)
        finally:
            s.free()
    s = _start(FmuSlave(path, "after"))  # the process and the FMU still work
    try:
        np.testing.assert_array_equal(_fmu_steps(s, 0, 50), _pure_run(50))
    finally:
        s.free()


@pytest.mark.fmu
def test_runaway_state_is_an_fmi_error(build_fmu):
    s = _start(FmuSlave(build_fmu("plant"), "runaway"), max_omega=50.0)
    try:
        vin, bin_ = s.real_buffer(["M1"])
        bin_[0] = 100.0
        s.set_real(vin, bin_)
        with pytest.raises(SlaveError, match="runaway or non-finite plant state.*max_omega 50"):
            for k in range(1000):
                s.do_step(k * H, H)
    finally:
        s.free()


@pytest.mark.fmu
def test_a_step_of_too_many_substeps_is_an_fmi_error_not_a_hang(build_fmu):
    # another host runs no scenario validation: max_substep = 1e-300 would make one doStep last forever
    import time

    s = _start(FmuSlave(build_fmu("plant"), "tiny"), max_substep=1e-300)
    try:
        t0 = time.perf_counter()
        with pytest.raises(
            SlaveError,
            match=r"'tiny' failed at t = 0 s: doStep.*max_substep: a communication step "
            r"of 0.001 s .* takes 1e\+297 substeps; expected at most 10\^5",
        ):
            s.do_step(0.0, H)
        assert time.perf_counter() - t0 < 1.0
    finally:
        s.free()


def _initialize_with(path, name: str, value: float, instance: str) -> str:
    """Initialize a plant instance with one parameter changed; return the SlaveError text ("" if none)."""
    s = FmuSlave(path, instance)
    try:
        s.start_up(0.0, 1.0, {name: value})
        return ""
    except SlaveError as exc:
        return str(exc)
    finally:
        s.free()


@pytest.mark.fmu
@pytest.mark.parametrize("name, value", [("m0", -0.8), ("Lc2", 0.3)])
def test_invalid_parameter_fails_initialization_naming_it(build_fmu, name, value):
    error = _initialize_with(build_fmu("plant"), name, value, "bad0")
    assert "component 'bad0' failed at t = 0 s: initialization failed" in error, error
    assert f"bad0: invalid parameters: {name}: expected" in error, error


@pytest.mark.fmu
def test_several_invalid_parameter_failures_in_one_process_survive(build_fmu):
    path = build_fmu("plant")
    for k, (name, value) in enumerate([("m0", -0.8), ("C1", -1.0), ("m2", 0.0)]):
        assert f"invalid parameters: {name}: expected" in _initialize_with(path, name, value, f"bad{k}")
    s = _start(FmuSlave(path, "after"))  # the process and the FMU still work
    try:
        np.testing.assert_array_equal(_fmu_steps(s, 0, 20), _pure_run(20))
    finally:
        s.free()
