"""The shared FMU wrapper, through built FMUs driven by fmpy, and the pure-model slave beside it."""

from __future__ import annotations

import math

import pytest
from fmpy import read_model_description

from cosim.components.slaves import FmuSlave, ModelSlave, SlaveError
from tests.fakes.gain.model import GainModel

pytestmark = pytest.mark.fmu


def _start(slave, **start):
    return slave.start_up(0.0, 1.0, start)


def _run(slave, u: float, steps: int, h: float = 0.1) -> list[list[float]]:
    vin, bin_ = slave.real_buffer(["u"])
    vout, bout = slave.real_buffer(["y", "n"])
    rows = []
    for n in range(steps):
        bin_[0] = u
        slave.set_real(vin, bin_)
        slave.do_step(n * h, h)
        rows.append([float(v) for v in slave.get_real(vout, bout)])
    return rows


def test_parameters_reach_the_model_and_outputs_follow_inputs(gain_fmu):
    s = _start(FmuSlave(gain_fmu, "g"), k=3.0)
    try:
        assert _run(s, 2.0, 3) == [[6.0, 1.0], [6.0, 2.0], [6.0, 3.0]]
    finally:
        s.free()


def test_fmu_equals_pure_model(gain_fmu):
    rows = []
    for slave in (FmuSlave(gain_fmu, "fmu"), ModelSlave(GainModel, "pure")):
        _start(slave, k=-1.5)
        try:
            rows.append(_run(slave, 0.7, 5))
        finally:
            slave.free()
    assert rows[0] == rows[1]


def test_two_instances_stay_independent(gain_fmu):
    a, b = _start(FmuSlave(gain_fmu, "a"), k=2.0), _start(FmuSlave(gain_fmu, "b"), k=5.0)
    try:
        assert _run(a, 1.0, 2) == [[2.0, 1.0], [2.0, 2.0]]
        assert _run(b, 1.0, 1) == [[5.0, 1.0]]
        # a's step counter went on from 2, untouched by b's step
        vout, bout = a.real_buffer(["n"])
        a.do_step(0.2, 0.1)
        assert list(a.get_real(vout, bout)) == [3.0]
    finally:
        a.free()
        b.free()


def test_many_instantiations_in_one_process(gain_fmu):
    # pythonfmu 0.7.0 loses a reference to the entry module per instantiation; the build pins one.
    for k in range(40):
        s = _start(FmuSlave(gain_fmu, f"g{k}"), k=float(k))
        try:
            assert _run(s, 1.0, 1) == [[float(k), 1.0]]
        finally:
            s.free()


def test_outputs_are_nan_after_a_failed_step(gain_fmu):
    s = _start(FmuSlave(gain_fmu, "after"), k=2.0, fail_at=0.2)
    try:
        assert _run(s, 1.0, 2) == [[2.0, 1.0], [2.0, 2.0]]
        vout, bout = s.real_buffer(["y", "n", "u"])
        with pytest.raises(SlaveError, match="deliberate failure"):
            s.do_step(0.2, 0.1)
        y, n, u = s.get_real(vout, bout)
        assert math.isnan(y) and math.isnan(n), "outputs after a failed step"  # not the last finite state
        assert u == 1.0  # an input reads back what was set
    finally:
        s.free()


def test_failing_step_is_an_error_with_the_components_message_and_the_host_survives(gain_fmu):
    for k in range(4):  # several in a row: an escaping exception would crash the process by the third
        s = _start(FmuSlave(gain_fmu, f"failing{k}"), fail_at=0.2)
        try:
            with pytest.raises(SlaveError, match=rf"component 'failing{k}' failed at t = 0.2 s: .*deliberate failure"):
                _run(s, 1.0, 5)
        finally:
            s.free()


def test_non_finite_input_is_refused(gain_fmu):
    s = _start(FmuSlave(gain_fmu, "nan"))
    try:
        with pytest.raises(SlaveError, match="non-finite input u"):
            _run(s, float("nan"), 1)
    finally:
        s.free()


def test_invalid_parameter_fails_initialization_with_its_name(gain_fmu):
    for k in range(3):  # and the process goes on loading FMUs afterwards (a fatal status here used to crash it)
        s = FmuSlave(gain_fmu, f"bad{k}")
        try:
            with pytest.raises(SlaveError, match=r"initialization failed.*invalid parameters: k: expected at most 1e6"):
                _start(s, k=1e9)
            vout, bout = s.real_buffer(["y"])
            assert str(s.get_real(vout, bout)[0]) == "nan"
            with pytest.raises(SlaveError, match="refused after an earlier failure"):
                s.do_step(0.0, 0.1)
        finally:
            s.free()
        good = _start(FmuSlave(gain_fmu, f"good{k}"), k=2.0)
        try:
            assert _run(good, 1.0, 1) == [[2.0, 1.0]]
        finally:
            good.free()


def test_state_round_trip_restores_the_run(gain_fmu):
    s = _start(FmuSlave(gain_fmu, "state"), k=1.0)
    try:
        _run(s, 1.0, 2)
        state = s.get_state()
        after = _run(s, 1.0, 3)
        s.set_state(state)
        assert _run(s, 1.0, 3) == after
        s.free_state(state)
    finally:
        s.free()


def test_serialized_state_round_trip(gain_fmu):
    s = _start(FmuSlave(gain_fmu, "ser"), k=1.0)
    try:
        _run(s, 1.0, 2)
        blob = s._fmu.serializeFMUstate(s.get_state())
        after = _run(s, 1.0, 2)
        s.set_state(s._fmu.deSerializeFMUstate(blob))
        assert _run(s, 1.0, 2) == after
    finally:
        s.free()


def test_model_description_names_the_component(gain_fmu):
    md = read_model_description(str(gain_fmu))
    assert md.modelName == "Gain"
    assert md.description.startswith("Static gain")


def test_setting_an_output_is_an_error_not_a_crash(gain_fmu):
    s = _start(FmuSlave(gain_fmu, "wrong"))
    try:
        vrs, vals = s.real_buffer(["y"])
        vals[0] = 1.0
        s.set_real(vrs, vals)
        with pytest.raises(SlaveError, match=r"setReal\(\[4\]\) failed: TypeError.*refused after an earlier failure"):
            s.do_step(0.0, 0.1)
    finally:
        s.free()


def test_setting_a_parameter_after_initialization_is_an_error_naming_it(gain_fmu):
    # every parameter is fixed: a change after initialization could not reach the built model
    for name, value in (("k", 5.0), ("label", "other")):  # a Real and a String (pythonfmu's own setter path)
        s = _start(FmuSlave(gain_fmu, f"late_{name}"), k=3.0)
        try:
            assert _run(s, 2.0, 1) == [[6.0, 1.0]]
            s.set_start({name: value})  # returns without an error status: the error is logged (docs/fmi.md)
            assert s.errors_logged == 1
            assert s.messages[-1] == f"late_{name}: parameter {name} is fixed: it cannot change after initialization"
            vrs, vals = s.real_buffer(["k", "y"])
            k, y = s.get_real(vrs, vals)
            assert k == 3.0  # the value in effect is kept and reported
            assert math.isnan(y)  # a failed instance's outputs are NaN
            with pytest.raises(SlaveError, match="refused after an earlier failure"):
                s.do_step(0.1, 0.1)
        finally:
            s.free()


def test_parameters_can_change_until_initialization_ends(gain_fmu):
    s = FmuSlave(gain_fmu, "early")
    try:
        s.instantiate()
        s.setup(0.0, 1.0)
        s.set_start({"k": 3.0, "u": 2.0})
        vrs, vals = s.real_buffer(["y"])
        assert list(s.get_real(vrs, vals)) == [6.0]  # the model is built for this read...
        s.enter_initialization()
        s.set_start({"k": 4.0})  # ...and rebuilt after a change in initialization mode
        assert list(s.get_real(vrs, vals)) == [8.0]
        s.set_start({"k": 5.0})
        s.exit_initialization()
        assert s.errors_logged == 0
        assert _run(s, 2.0, 2) == [[10.0, 1.0], [10.0, 2.0]]
    finally:
        s.free()


# -- one adapter: the same calls through the FMU and through the in-process slave ---------------------------
def _outcome(call):
    """What a call gave: its values (NaN as the string "nan", so that runs compare), or the error's class."""
    try:
        result = call()
    except SlaveError:
        return "SlaveError"
    if result is None:
        return None
    return [repr(float(v)) for v in result]


def _read(slave, *names):
    vrs, vals = slave.real_buffer(list(names))
    return slave.get_real(vrs, vals)


def _set(slave, name, value):
    vrs, vals = slave.real_buffer([name])
    vals[0] = value
    slave.set_real(vrs, vals)


CASES = {
    "a normal run": ({"k": 3.0}, [lambda s: _set(s, "u", 2.0), lambda s: s.do_step(0.0, 0.1)]),
    "a failing step": ({"fail_at": 0.1}, [lambda s: s.do_step(0.0, 0.1), lambda s: s.do_step(0.1, 0.1)]),
    "a non-finite input": ({}, [lambda s: _set(s, "u", math.nan), lambda s: s.do_step(0.0, 0.1)]),
    "an invalid parameter": ({"k": 1e9}, []),
    "a parameter after initialization": ({"k": 3.0}, [lambda s: s.set_start({"k": 5.0})]),
    "setting an output": ({}, [lambda s: _set(s, "y", 1.0)]),
}


@pytest.mark.parametrize("case", list(CASES))
def test_the_fmu_and_the_in_process_slave_give_the_same_values_and_fail_alike(case, gain_fmu):
    start, calls = CASES[case]
    traces = []
    for slave in (FmuSlave(gain_fmu, "g"), ModelSlave(GainModel, "g")):
        try:
            trace = [_outcome(lambda s=slave: _start(s, **start) and None)]
            for call in calls:
                trace.append(_outcome(lambda s=slave, c=call: c(s)))
                trace.append(_outcome(lambda s=slave: _read(s, "y", "n", "u", "k")))
            trace.append(_outcome(lambda s=slave: s.do_step(0.5, 0.1)))  # refused by both once failed
            trace.append(_outcome(lambda s=slave: _read(s, "y", "n", "u", "k")))
            traces.append((trace, list(slave.messages)))
        finally:
            slave.free()
    assert traces[0] == traces[1], f"{case}: FMU {traces[0]} != in-process {traces[1]}"
    if case != "a normal run":
        assert traces[0][1], f"{case}: the failure is reported"
        assert traces[0][0][-1][:2] == ["nan", "nan"], f"{case}: a failed instance's outputs are NaN"


def test_the_fmu_numbers_its_variables_as_the_adapter_does(gain_fmu):
    from fmus.common.adapter import ModelAdapter

    adapter = ModelAdapter(GainModel)
    md = read_model_description(str(gain_fmu))
    assert {v.name: v.valueReference for v in md.modelVariables} == {n: adapter.vr(n) for n in adapter.names}
    assert ModelSlave(GainModel, "g").vr("y") == adapter.vr("y") == adapter.vr_out
