"""The flow-field component's contract: kinds, parameters, time, state, interface, docs."""

from __future__ import annotations

import dataclasses
import re
from pathlib import Path

import numpy as np
import pytest

from cosim.components.slaves import ModelSlave
from fmus.common.component import parameter_table
from fmus.common.units import base_exponents
from fmus.flowfield.model import FlowFieldModel, FlowFieldParameters

REPO = Path(__file__).resolve().parents[2]


def test_uniform_returns_exactly_the_current():
    m = FlowFieldModel(FlowFieldParameters(kind="uniform", current_u=0.1234, current_v=-0.0567))
    m.initialize(0.0, FlowFieldModel.default_inputs())
    rng = np.random.default_rng(0)
    for _ in range(20):
        m.step(m.t, 1e-3, None)
        y = m.outputs(rng.normal(scale=10.0, size=6))
        np.testing.assert_array_equal(y, [0.1234, -0.0567] * 3 + [0.0] * 6)  # a current does not accelerate
    still = FlowFieldModel()
    still.initialize(0.0, FlowFieldModel.default_inputs())
    np.testing.assert_array_equal(still.outputs(rng.normal(size=6)), np.zeros(12))


def test_outputs_are_the_field_at_the_model_time_and_inputs():
    m = FlowFieldModel(FlowFieldParameters(kind="karman"))
    u = np.array([0.1, 0.02, -0.05, 0.06, -0.3, -0.11])
    m.initialize(2.0, u)
    assert m.t == 2.0
    for n in range(5):
        m.step(2.0 + n * 0.01, 0.01, u)
    assert m.t == pytest.approx(2.05, abs=1e-15)
    expected = [c for i in (0, 2, 4) for c in m.velocity(u[i], u[i + 1], 2.05)]
    np.testing.assert_array_equal(m.outputs(u)[:6], expected)
    state = m.get_state()
    y = m.outputs(u)
    m.step(m.t, 0.5, u)
    assert not np.allclose(m.outputs(u), y)
    m.set_state(state)
    np.testing.assert_array_equal(m.outputs(u), y)


def test_runs_behind_the_model_slave():
    s = ModelSlave(FlowFieldModel, "flow")
    s.set_start({"kind": "karman", "Gamma": 0.3})
    s.setup(0.0, 1.0)
    s.enter_initialization()
    s.exit_initialization()
    vrs_in, buf_in = s.real_buffer(["p0x", "p0y", "p1x", "p1y", "p2x", "p2y"])
    vrs_out, buf_out = s.real_buffer(["u0", "v0", "u1", "v1", "u2", "v2"])
    ref = FlowFieldModel(FlowFieldParameters(kind="karman", Gamma=0.3))
    for n in range(10):
        t = n * 0.01
        buf_in[:] = [0.45 * t, 0.01, 0.45 * t - 0.12, 0.03, 0.45 * t - 0.36, -0.08]
        s.set_real(vrs_in, buf_in)
        s.do_step(t, 0.01)
        s.get_real(vrs_out, buf_out)
        ref.t = t + 0.01
        np.testing.assert_array_equal(buf_out, ref.outputs(np.array(buf_in))[:6])


@pytest.mark.parametrize(
    "kw, message",
    [
        ({"kind": "vortex"}, r"kind: expected one of uniform, karman, recorded, got 'vortex'"),
        ({"kind": "karman", "rc": -0.01}, r"rc: expected >= 0 m, got -0.01$"),
        ({"kind": "karman", "a": 0.0}, r"a: expected > 0 m, got 0.0$"),
        ({"kind": "karman", "Gamma": -1.0}, r"Gamma: expected >= 0 m2/s, got -1.0$"),
        ({"kind": "karman", "h_over_a": 0.0}, r"h_over_a: expected > 0, got 0.0$"),
        ({"kind": "karman", "stream_sign": 0}, r"stream_sign: expected \+1 or -1, got 0"),
        ({"kind": "karman", "cylinder_D": -0.1}, r"cylinder_D: expected >= 0 m, got -0.1$"),
        (
            {"kind": "karman", "cylinder_D": 1e-5, "cylinder_U": 1.0},
            r"cylinder_D: Reynolds number .* gives no shedding",
        ),
        (
            {"kind": "karman", "cylinder_D": 0.1, "street_speed_ratio": 1.0},
            r"street_speed_ratio: expected < 1, got 1.0$",
        ),
        ({"kind": "karman", "street_speed_ratio": 0.0}, r"street_speed_ratio: expected > 0, got 0.0$"),
        # a declared interval holds whatever the kind: a negative core radius is a typo also in still water
        ({"kind": "uniform", "rc": -0.01}, r"rc: expected >= 0 m, got -0.01$"),
        ({"kind": "karman", "current_u": float("nan")}, r"current_u: expected a finite number, got nan"),
        ({"kind": "recorded"}, r"data_file: expected a file path for kind 'recorded'"),
        (
            {"kind": "recorded", "data_file": "karman_window.npz", "current_u": 0.1},
            r"current_u: expected 0 for kind 'recorded'",
        ),
        ({"kind": "recorded", "data_file": "karman_window.npz", "period": -1.0}, r"period: expected >= 0 s, got -1.0$"),
    ],
)
def test_bad_parameters_name_the_field(kw, message):
    with pytest.raises(ValueError, match="^" + message):
        FlowFieldModel(FlowFieldParameters(**kw))


def test_missing_data_file_is_an_error_at_instantiation():
    with pytest.raises(ValueError, match=r"^data_file: no such file 'absent\.npz'"):
        FlowFieldModel(FlowFieldParameters(kind="recorded", data_file="absent.npz"))


def test_point_vortices_refuse_the_singular_centre():
    m = FlowFieldModel(FlowFieldParameters(kind="karman", rc=0.0))
    h = m.street.h
    with pytest.raises(FloatingPointError, match="point-vortex centre"):
        m.velocity(0.0, 0.5 * h, 0.0)
    assert np.isfinite(m.velocity(1e-6, 0.5 * h, 0.0)).all()


def test_parameter_and_port_units_parse_and_docs_list_every_parameter():
    doc = (REPO / "docs" / "flowfield.md").read_text()
    readme = (REPO / "fmus" / "flowfield" / "README.md").read_text()
    for name, default, unit, description in parameter_table(FlowFieldParameters):
        assert description, name
        if isinstance(default, float):
            base_exponents(unit)
        row = re.search(rf"^\| `{name}` \|[^\n]*$", doc, re.M)
        assert row, f"docs/flowfield.md has no table row for parameter {name}"
        if unit:
            assert f"| {unit} |" in row.group(0), f"docs/flowfield.md: {name} row lacks its unit {unit}"
    for port in (*FlowFieldModel.INPUTS, *FlowFieldModel.OUTPUTS):
        assert f"`{port.name}`" in doc and f"`{port.name}`" in readme, port.name
    assert len(dataclasses.fields(FlowFieldParameters)) == len(parameter_table(FlowFieldParameters))


@pytest.mark.parametrize(
    "params",
    [
        {"kind": "karman", "y_centre": -0.15},
        {"kind": "karman", "cylinder_D": 0.1, "cylinder_U": 0.8, "stream_sign": 1, "current_u": -0.1, "drift": False},
        {"kind": "recorded", "data_file": "karman_window.npz", "frame_u": 0.45},
    ],
)
def test_acceleration_is_that_of_a_water_particle(params):
    """ax, ay: the rate of change of the velocity along a water particle's path, u(x + u dt, t + dt), here by a
    central difference along that path (another derivative than the model's separate time and space ones); off
    (the default) they are 0."""
    m = FlowFieldModel(FlowFieldParameters(**params, accelerations=True))
    q = [0.11, 0.02, -0.04, -0.07, -0.31, 0.05]
    m.initialize(0.37, q)
    y = m.outputs(np.array(q))
    dt = 1e-5
    for i in range(3):
        x, yy = q[2 * i], q[2 * i + 1]
        u, v = m.velocity(x, yy, 0.37)
        ahead = m.velocity(x + u * dt, yy + v * dt, 0.37 + dt)
        behind = m.velocity(x - u * dt, yy - v * dt, 0.37 - dt)
        path = [(a - b) / (2 * dt) for a, b in zip(ahead, behind, strict=True)]
        scale = max(1.0, abs(path[0]) + abs(path[1]))
        np.testing.assert_allclose(y[6 + 2 * i : 8 + 2 * i], path, rtol=0, atol=1e-5 * scale)
    assert abs(y[6]) + abs(y[7]) > 1e-3  # the street does accelerate the water here
    off = FlowFieldModel(FlowFieldParameters(**params))
    off.initialize(0.37, q)
    np.testing.assert_array_equal(off.outputs(np.array(q))[6:], np.zeros(6))
