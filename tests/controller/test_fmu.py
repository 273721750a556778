"""The built FishController FMU: validates, equals the pure model through fmpy, restores its state."""

from __future__ import annotations

import numpy as np
import pytest

from cosim.components.slaves import FmuSlave, SlaveError
from fmus.controller.model import FishControllerModel, FishControllerParameters

from .helpers import run_model, synthetic_inputs

H = 1e-3
IN = [p.name for p in FishControllerModel.INPUTS]
OUT = [p.name for p in FishControllerModel.OUTPUTS]


def _start(path, params: dict, u0):
    return FmuSlave(path, "controller").start_up(0.0, None, {**params, **dict(zip(IN, u0, strict=False))})


def _run(s, u, k0=0):
    vin, bin_ = s.real_buffer(IN)
    vout, bout = s.real_buffer(OUT)
    y = np.empty((len(u), len(OUT)))
    for k, uk in enumerate(u):
        bin_[:] = uk.tolist()
        s.set_real(vin, bin_)
        y[k] = s.get_real(vout, bout)[:]
        s.do_step((k0 + k) * H, H)
    return y


@pytest.mark.fmu
def test_fmu_validates_and_equals_the_pure_model(build_fmu):
    from fmpy.validation import validate_fmu

    path = build_fmu("controller")
    assert validate_fmu(str(path)) == []
    u = synthetic_inputs(600, H)
    params = {"spindle": "hasan", "mode": "VMM", "table": "robot"}
    s = _start(path, params, u[0])
    try:
        y_fmu = _run(s, u)
    finally:
        s.terminate()
        s.free()
    y_pure = run_model(FishControllerParameters(**params), u, H)
    np.testing.assert_array_equal(y_fmu, y_pure)


@pytest.mark.fmu
def test_fmu_state_round_trip_is_bit_identical(build_fmu):
    u = synthetic_inputs(900, H)
    s = _start(build_fmu("controller"), {"spindle": "hasan", "filter_placement": "torque"}, u[0])
    try:
        _run(s, u[:300])
        snap = s.get_state()
        first = _run(s, u[300:], k0=300)
        s.set_state(snap)
        again = _run(s, u[300:], k0=300)
        s.free_state(snap)
    finally:
        s.free()
    assert np.array_equal(first, again)


@pytest.mark.fmu
def test_fmu_rejects_invalid_parameters(build_fmu):
    s = FmuSlave(build_fmu("controller"), "controller")
    try:
        with pytest.raises(
            SlaveError, match=r"setInteger\(mode\) not called: mode: expected one of PM, VMM, got 'XYZ'"
        ):
            s.start_up(0.0, None, {"mode": "XYZ"})
    finally:
        s.free()
    s = FmuSlave(build_fmu("controller"), "controller")  # a host that sets the integer itself
    try:
        with pytest.raises(SlaveError, match=r"invalid parameters: mode: expected one of 1 \(PM\), 2 \(VMM\), got 7"):
            s.start_up(0.0, None, {"mode": 7})
    finally:
        s.free()
