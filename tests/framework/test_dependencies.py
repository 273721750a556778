"""Output dependencies (FMI ModelStructure/Outputs and InitialUnknowns): what the FMUs declare, and numerical
checks that it is true.

The numerical checks are independent of the declarations' reasoning: at random initialized states of each pure
model, one input at a time is perturbed and the outputs are compared bit for bit, after some steps (Outputs)
and right after initialization from the perturbed inputs (InitialUnknowns). An output declared independent of
an input must never change; an output declared dependent must change at least once (across the parameter
variants and states), so that no declaration is more conservative than the code. The built FMUs are perturbed
the same way through fmpy, at the end of initialization and after a step.
"""

from __future__ import annotations

import dataclasses
import zipfile
from xml.etree import ElementTree as ET

import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.validation import validate_fmu

from cosim.inputs.scenario import our_model_class
from fmus import COMPONENTS
from fmus.common.component import Component, Port, parameter

_STATE = ()
#: The direct dependencies each FMU must declare, by output name (from reading each model's outputs()).
EXPECTED = {
    "plant": {
        **{
            name: _STATE
            for name in (
                "x",
                "speed",
                "theta10",
                "theta21",
                "omega10",
                "omega21",
                "p0x",
                "p0y",
                "p1x",
                "p1y",
                "p2x",
                "p2y",
                "kinetic_energy",
            )
        },
        "thrust": ("u1", "v1", "u2", "v2"),
        "head_force": ("u0", "v0"),
        # at the end of the last step a state; before the first step, of the initial command
        **{name: ("M1", "k1", "theta10_rest") for name in ("torque1", "power1")},
        **{name: ("M2", "k2", "theta21_rest") for name in ("torque2", "power2")},
        "hydro_power": (
            *("u0", "v0", "u1", "v1", "u2", "v2", "ax0", "ay0", "ax1", "ay1", "ax2", "ay2"),
            *("M1", "k1", "theta10_rest", "M2", "k2", "theta21_rest"),  # the reactive plant's added-mass force
        ),
        **{
            name: _STATE
            for name in (
                "work1",
                "work2",
                "work1_positive",
                "work2_positive",
                "useful_work",
                "head_drag_loss",
                "body_plate_loss",
                "tail_plate_loss",
                "flow_work",
                "wake_loss",
                "head_lateral_loss",
            )
        },
        **{name: _STATE for name in ("y", "psi", "vx", "vy", "yaw_rate")},
        "water_kinetic_energy": _STATE,  # relative to the water held over the last step
    },
    "controller": {
        "M1": ("v_ref", "speed", "theta10", "omega10"),
        "M2": ("v_ref", "speed", "theta21", "omega21"),
        "theta10_ref": ("v_ref", "speed"),
        "theta21_ref": ("v_ref", "speed"),
        "e1": ("v_ref", "speed", "theta10", "omega10"),
        "e2": ("v_ref", "speed", "theta21", "omega21"),
        "frequency": ("v_ref", "speed"),
        "amplitude": ("v_ref", "speed"),
        "v_cmd": ("v_ref", "speed"),
        "phase": _STATE,
        "k1": ("v_ref", "speed", "theta10", "omega10"),
        "k2": ("v_ref", "speed", "theta21", "omega21"),
        "k1_rate": ("v_ref", "speed", "theta10", "omega10"),
        "k2_rate": ("v_ref", "speed", "theta21", "omega21"),
        **{f"{a}_rest{d}": ("v_ref", "speed") for a in ("theta10", "theta21") for d in ("", "_rate", "_acc", "_jerk")},
    },
    "flowfield": {
        "u0": ("p0x", "p0y"),
        "v0": ("p0x", "p0y"),
        "u1": ("p1x", "p1y"),
        "v1": ("p1x", "p1y"),
        "u2": ("p2x", "p2y"),
        "v2": ("p2x", "p2y"),
        **{f"a{c}{k}": (f"p{k}x", f"p{k}y") for k in range(3) for c in "xy"},
    },
}

#: At the end of initialization: the controller's reference filter starts at the measured pose, so the rest
#: angles depend on the joint angles as well; every other output as after a step.
EXPECTED_INITIAL = {
    component: {
        name: tuple(deps) + ((f"theta{name[5:7]}",) if name.startswith("theta") and "_rest" in name else ())
        for name, deps in outputs.items()
    }
    for component, outputs in EXPECTED.items()
}
#: ... and before the first step the water's kinetic energy takes the water's velocity at the inputs
EXPECTED_INITIAL["plant"]["water_kinetic_energy"] = ("u0", "v0", "u1", "v1", "u2", "v2")

MODELS = {c: our_model_class(c) for c in COMPONENTS}


# -- what the built FMUs declare ----------------------------------------------------------------------
@pytest.mark.fmu
@pytest.mark.parametrize("component", list(EXPECTED))
def test_model_description_declares_the_direct_dependencies(component, build_fmu):
    path = build_fmu(component)
    assert validate_fmu(str(path)) == []
    md = read_model_description(str(path))
    got = {u.variable.name: tuple(sorted(v.name for v in u.dependencies)) for u in md.outputs}
    want = {name: tuple(sorted(deps)) for name, deps in EXPECTED[component].items()}
    assert got == want
    for u in md.outputs:
        assert all(v.causality == "input" for v in u.dependencies), u.variable.name
        assert u.dependenciesKind == (["dependent"] * len(u.dependencies) if u.dependencies else [])
    # fmpy reads an empty list both for "depends on nothing" and for an absent attribute ("on every input"):
    # the raw XML must say which
    root = ET.fromstring(zipfile.ZipFile(path).read("modelDescription.xml"))
    outputs = root.findall("ModelStructure/Outputs/Unknown")
    assert len(outputs) == len(EXPECTED[component])
    assert all(u.get("dependencies") is not None for u in outputs)
    # InitialUnknowns: every output, on its inputs at initialization and on every parameter
    svs = root.findall("ModelVariables/ScalarVariable")
    parameters = {sv.get("name") for sv in svs if sv.get("causality") == "parameter"}
    initial = root.findall("ModelStructure/InitialUnknowns/Unknown")
    assert sorted(svs[int(u.get("index")) - 1].get("name") for u in initial) == sorted(EXPECTED[component])
    for u in initial:
        name = svs[int(u.get("index")) - 1].get("name")
        deps = [svs[int(i) - 1] for i in u.get("dependencies").split()]
        assert u.get("dependenciesKind").split() == ["dependent"] * len(deps), name
        inputs = sorted(sv.get("name") for sv in deps if sv.get("causality") == "input")
        assert inputs == sorted(EXPECTED_INITIAL[component][name]), name
        assert {sv.get("name") for sv in deps if sv.get("causality") != "input"} == parameters, name


def test_the_models_declare_what_the_fmus_must_carry():
    for component, cls in MODELS.items():
        declared = {p.name: tuple(sorted(p.depends_on)) for p in cls.OUTPUTS}
        assert declared == {k: tuple(sorted(v)) for k, v in EXPECTED[component].items()}, component
        names = [p.name for p in cls.INPUTS]
        initial = {
            p.name: tuple(sorted(names[k] for k in deps))
            for p, deps in zip(cls.OUTPUTS, cls.output_dependencies(initial=True), strict=True)
        }
        assert initial == {k: tuple(sorted(v)) for k, v in EXPECTED_INITIAL[component].items()}, component


@pytest.mark.fmu
def test_an_output_without_a_declaration_keeps_depending_on_every_input(gain_fmu):
    root = ET.fromstring(zipfile.ZipFile(gain_fmu).read("modelDescription.xml"))
    outputs = root.findall("ModelStructure/Outputs/Unknown")
    assert outputs and all(u.get("dependencies") is None and u.get("dependenciesKind") is None for u in outputs)


# -- a misspelt declaration fails where the class is defined (and so the import and the build) -------------
@dataclasses.dataclass(frozen=True)
class _NoParameters:
    k: float = parameter(1.0, "1", "Unused.")


_ONE_INPUT = (Port("u", "m", "Input."),)


def _component(outputs, inputs=_ONE_INPUT):
    return type(
        "Fake",
        (Component,),
        {
            "Parameters": _NoParameters,
            "INPUTS": inputs,
            "OUTPUTS": outputs,
            "initialize": lambda self, t0, u: None,
            "outputs": lambda self, u: np.zeros(len(outputs)),
            "step": lambda self, t, h, u: None,
        },
    )


def test_a_misspelt_dependency_fails_at_class_definition():
    with pytest.raises(ValueError, match=r"Fake: output y: depends_on names no input: uu \(inputs: u\)"):
        _component((Port("y", "m", "Output.", depends_on=("uu",)),))
    with pytest.raises(ValueError, match="Fake: input u: depends_on is for outputs only"):
        _component((Port("y", "m", "Output."),), inputs=(Port("u", "m", "Input.", depends_on=()),))
    with pytest.raises(TypeError, match="port y: depends_on: expected a tuple of input names, got 'u'"):
        Port("y", "m", "Output.", depends_on="u")
    with pytest.raises(ValueError, match="port y: depends_on: repeated input names"):
        Port("y", "m", "Output.", depends_on=("u", "u"))
    with pytest.raises(ValueError, match="port y: initial_depends_on: expected every input of depends_on too"):
        Port("y", "m", "Output.", depends_on=("u",), initial_depends_on=())
    with pytest.raises(ValueError, match=r"Fake: output y: depends_on names no input: w \(inputs: u\)"):
        _component((Port("y", "m", "Output.", depends_on=("u",), initial_depends_on=("u", "w")),))
    fake = _component(
        (
            Port("y", "m", "Output.", depends_on=("u",)),
            Port("z", "m", "Output."),
            Port("w", "m", "Output.", depends_on=()),
        )
    )
    assert fake.output_dependencies() == ((0,), None, ())


# -- the declarations are true: perturb one input at a time ----------------------------------------------
def _plant_inputs(rng):
    def command():  # k, k_rate, rest and its three derivatives of one joint
        return [
            rng.uniform(5.0, 50.0),
            rng.normal(0.0, 10.0),
            rng.uniform(-0.5, 0.5),
            rng.normal(0.0, 3.0),
            rng.normal(0.0, 30.0),
            rng.normal(0.0, 300.0),
        ]

    # torques, flow velocities, the two muscle commands, the water's accelerations at the points
    return np.concatenate(
        [rng.normal(0.0, 3.0, 2), rng.uniform(-0.5, 0.5, 6), command(), command(), rng.normal(0.0, 1.0, 6)]
    )


def _plant_params(rng):
    return {
        "theta10_0": rng.uniform(-0.6, 0.6),
        "theta21_0": rng.uniform(-1.0, 1.0),
        "omega10_0": rng.uniform(-4.0, 4.0),
        "omega21_0": rng.uniform(-8.0, 8.0),
        "x_0": rng.uniform(-1.0, 1.0),
        "speed_0": rng.uniform(-0.2, 0.8),
    }


def _controller_inputs(rng):
    return np.array(
        [
            rng.uniform(0.0, 1.2),
            rng.uniform(0.0, 1.2),
            rng.uniform(-0.4, 0.4),
            rng.uniform(-1.0, 1.0),
            rng.uniform(-4.0, 4.0),
            rng.uniform(-10.0, 10.0),
            rng.uniform(-0.5, 0.5),  # psi
            rng.uniform(-0.2, 0.2),  # y
        ]
    )


def _flowfield_inputs(rng):
    # inside the recorded window (x in [-0.8, 0.4], y in [-0.3, 0.3] m) with margin for the perturbation
    return np.array([rng.uniform(-0.6, 0.2) if i % 2 == 0 else rng.uniform(-0.2, 0.2) for i in range(6)])


#: Per model: parameter variants (each output's dependence shows in some of them; conservative declarations
#: cover all), random start parameters, random inputs, communication step [s] and steps before the check.
_LIVE_CONTROLLER = {"speed_filter_tau": 0.0, "v_cmd_rate": 0.0, "spindle_tau": 0.0}
CASES = {
    "plant": (
        [
            {},
            {"actuation": "torque"},
            {"hydrodynamics": "reactive", "head_motion": "free"},
            {"hydrodynamics": "reactive", "head_motion": "free", "actuation": "torque"},
        ],
        _plant_params,
        _plant_inputs,
        1e-3,
        1,  # 0 or 1 steps: see torque1
    ),
    "controller": (
        [
            {},
            _LIVE_CONTROLLER,
            {**_LIVE_CONTROLLER, "spindle": "hasan"},
            {**_LIVE_CONTROLLER, "mode": "PM"},
            {**_LIVE_CONTROLLER, "filter_placement": "torque"},
            {**_LIVE_CONTROLLER, "filter_placement": "none"},
            {**_LIVE_CONTROLLER, "open_loop_frequency": 1.5},
            {"spindle": "hasan"},
            {"gait_update": "step", "v_cmd_rate": 0.0},
            {**_LIVE_CONTROLLER, "gait_update": "step"},
            {**_LIVE_CONTROLLER, "gait_update": "step", "filter_placement": "none"},
            {**_LIVE_CONTROLLER, "K_heading": 1.0, "K_lateral": 1.0},  # course keeping reads psi and y
        ],
        lambda rng: {},
        _controller_inputs,
        1e-3,
        60,  # > reflex_delay 0.03 s: the Hasan spindle sees theta
    ),
    "flowfield": (
        [
            {"kind": "uniform", "current_u": 0.2, "current_v": -0.1},
            {"kind": "karman"},
            {"kind": "karman", "rc": 0.0},
            {"kind": "recorded", "data_file": "karman_window.npz", "frame_u": 0.45},
            {"kind": "karman", "accelerations": True},  # the water's acceleration at the points
            {"kind": "recorded", "data_file": "karman_window.npz", "frame_u": 0.45, "accelerations": True},
        ],
        lambda rng: {},
        _flowfield_inputs,
        1e-2,
        20,
    ),
}
TRIALS = 12  # random states per parameter variant


@pytest.mark.parametrize("component", list(CASES))
def test_declared_dependencies_match_the_outputs_numerically(component):
    cls = MODELS[component]
    variants, random_params, random_inputs, h, n_steps = CASES[component]
    n_in, n_out = len(cls.INPUTS), len(cls.OUTPUTS)
    declared = np.zeros((n_out, n_in), dtype=bool)
    for i, deps in enumerate(cls.output_dependencies()):
        declared[i, list(range(n_in) if deps is None else deps)] = True
    changed = np.zeros_like(declared)
    rng = np.random.default_rng(20210)
    for variant in variants:
        for _ in range(TRIALS):
            model = cls(cls.Parameters(**variant, **random_params(rng)))
            model.initialize(0.0, random_inputs(rng))
            n = int(rng.integers(n_steps // 2, n_steps + 1))
            for k in range(n):
                model.step(k * h, h, random_inputs(rng))
            u = random_inputs(rng)
            y = model.outputs(u.copy())
            for j in range(n_in):
                du = u.copy()
                du[j] += rng.choice([-1.0, 1.0]) * rng.uniform(0.01, 0.05) * max(1.0, abs(u[j]))
                yj = model.outputs(du)
                diff = yj != y
                wrong = diff & ~declared[:, j]
                assert not wrong.any(), (
                    f"{component} {variant}: outputs {[cls.OUTPUTS[i].name for i in np.flatnonzero(wrong)]} changed "
                    f"when input {cls.INPUTS[j].name} changed, but they declare no dependence on it"
                )
                changed[:, j] |= diff
            assert np.array_equal(model.outputs(u.copy()), y), f"{component}: outputs() changed the state"
    unseen = declared & ~changed
    assert not unseen.any(), f"{component}: declared dependencies never seen: " + ", ".join(
        f"{cls.OUTPUTS[i].name} on {cls.INPUTS[j].name}" for i, j in zip(*np.nonzero(unseen), strict=True)
    )


def _declared(cls, initial=False):
    n_in = len(cls.INPUTS)
    declared = np.zeros((len(cls.OUTPUTS), n_in), dtype=bool)
    for i, deps in enumerate(cls.output_dependencies(initial=initial)):
        declared[i, list(range(n_in) if deps is None else deps)] = True
    return declared


def _perturbed(rng, u, j):
    du = u.copy()
    du[j] += rng.choice([-1.0, 1.0]) * rng.uniform(0.01, 0.05) * max(1.0, abs(u[j]))
    return du


@pytest.mark.parametrize("component", list(CASES))
def test_declared_initial_dependencies_match_the_outputs_numerically(component):
    """InitialUnknowns: the outputs right after ``initialize(t0, u)`` from perturbed inputs ``u``."""
    cls = MODELS[component]
    variants, random_params, random_inputs, _h, _n = CASES[component]
    declared = _declared(cls, initial=True)
    changed = np.zeros_like(declared)
    rng = np.random.default_rng(20211)
    for variant in variants:
        for _ in range(TRIALS // 2):
            params = cls.Parameters(**variant, **random_params(rng))
            u = random_inputs(rng)
            model = cls(params)
            model.initialize(0.0, u.copy())
            y = model.outputs(u.copy())
            for j in range(len(cls.INPUTS)):
                du = _perturbed(rng, u, j)
                model.initialize(0.0, du.copy())  # again: initialize() sets the whole state at t0
                diff = model.outputs(du.copy()) != y
                wrong = diff & ~declared[:, j]
                assert not wrong.any(), (
                    f"{component} {variant}: outputs {[cls.OUTPUTS[i].name for i in np.flatnonzero(wrong)]} changed at "
                    f"initialization when input {cls.INPUTS[j].name} changed, but they declare no dependence on it"
                )
                changed[:, j] |= diff
    # the extra dependencies at initialization must be real; the others are those after a step, which may be
    # conservative here (at t0 the phase is 0: theta10_ref = 0 whatever the gait)
    unseen = declared & ~_declared(cls) & ~changed
    assert not unseen.any(), f"{component}: declared initial dependencies never seen: " + ", ".join(
        f"{cls.OUTPUTS[i].name} on {cls.INPUTS[j].name}" for i, j in zip(*np.nonzero(unseen), strict=True)
    )


#: Per built FMU: start values under which, together, every input moves some output (see CASES).
FMU_CASES = {
    "plant": [{}, {"actuation": "torque"}, {"hydrodynamics": "reactive", "head_motion": "free"}],
    "controller": [_LIVE_CONTROLLER, {**_LIVE_CONTROLLER, "K_heading": 1.0, "K_lateral": 1.0}],
    "flowfield": [{"kind": "karman"}, {"kind": "karman", "accelerations": True}],
}


@pytest.mark.fmu
@pytest.mark.parametrize("component", list(FMU_CASES))
def test_the_built_fmus_move_only_the_declared_outputs(component, build_fmu):
    """Each input of each built FMU perturbed through fmpy: at the end of initialization (InitialUnknowns), and
    after a step (Outputs), only the outputs its model description declares dependent on it change."""
    path = build_fmu(component)
    md = read_model_description(str(path))
    by_vr = {v.valueReference: v.name for v in md.modelVariables}
    inputs = [v.name for v in md.modelVariables if v.causality == "input"]
    outputs = [u.variable.name for u in md.outputs]
    declared = {
        "step": {u.variable.name: {v.name for v in u.dependencies} for u in md.outputs},
        "init": {},
    }
    root = ET.fromstring(zipfile.ZipFile(path).read("modelDescription.xml"))
    svs = root.findall("ModelVariables/ScalarVariable")
    for u in root.findall("ModelStructure/InitialUnknowns/Unknown"):
        name = svs[int(u.get("index")) - 1].get("name")
        declared["init"][name] = {svs[int(i) - 1].get("name") for i in u.get("dependencies").split()}
    assert by_vr and set(declared["init"]) == set(outputs)
    _, random_params, random_inputs, h, _n = CASES[component]
    rng = np.random.default_rng(7)
    moved = {"init": set(), "step": set()}
    for variant in FMU_CASES[component]:
        start = {**variant, **random_params(rng)}
        _perturb_fmu(path, component, inputs, outputs, start, random_inputs(rng), h, rng, moved)
    for phase in ("init", "step"):
        wrong = sorted((out, inp) for out, inp in moved[phase] if inp not in declared[phase][out])
        assert not wrong, f"{component} ({phase}): undeclared dependencies moved: {wrong}"
    # the check can fail: every input with declared dependents moves some output here, at initialization or
    # after the step (one declaration covers both times: the plant's torque1 follows its command inputs before
    # the first step only, and FMI has no dependency that changes in time)
    with_dependents = {inp for phase in declared.values() for deps in phase.values() for inp in deps if inp in inputs}
    assert with_dependents == {inp for phase in moved.values() for _, inp in phase}, component
    assert moved["step"], component


def _perturb_fmu(path, component, inputs, outputs, start, u0, h, rng, moved):
    """Add to ``moved[phase]`` every (output, input) pair that changed with the input, at initialization and
    after one step of ``h`` [s] from inputs ``u0``."""
    from cosim.components.slaves import FmuSlave

    def initialized(u):
        s = FmuSlave(path, component)
        s.instantiate()
        s.setup(0.0, 1.0)
        s.set_start(start)
        s.enter_initialization()
        vr_in, val_in = s.real_buffer(inputs)
        val_in[:] = u
        s.set_real(vr_in, val_in)
        s.exit_initialization()
        return s, vr_in, val_in

    def read(s):
        vr_out, val_out = s.real_buffer(outputs)
        return np.array(s.get_real(vr_out, val_out))

    base, vr_in, val_in = initialized(u0)
    try:
        y0 = read(base)
        for j, name in enumerate(inputs):
            s, _, _ = initialized(_perturbed(rng, u0, j))
            try:
                for k in np.flatnonzero(read(s) != y0):
                    moved["init"].add((outputs[k], name))
            finally:
                s.free()
        base.do_step(0.0, h)
        y1 = read(base)
        for j, name in enumerate(inputs):
            val_in[:] = _perturbed(rng, u0, j)
            base.set_real(vr_in, val_in)
            for k in np.flatnonzero(read(base) != y1):
                moved["step"].add((outputs[k], name))
            val_in[:] = u0
            base.set_real(vr_in, val_in)
        assert np.array_equal(read(base), y1)  # setting the inputs back restores the outputs
    finally:
        base.free()


@pytest.mark.parametrize("component", ["plant", "controller"])
def test_a_model_used_before_initialize_says_so(component):
    """outputs() or step() before initialize() is the caller's mistake: the message names the missing call."""
    from cosim.inputs.scenario import our_model_class

    cls = our_model_class(component)
    model, u = cls(cls.Parameters()), cls.default_inputs()
    for call in (lambda: model.step(0.0, 0.005, u), lambda: model.outputs(u)):
        with pytest.raises(AttributeError, match=rf"{cls.__name__}\._\w+ is not set: initialize\(t0, u\)"):
            call()
    with pytest.raises(AttributeError, match="has no attribute 'not_there'"):
        model.not_there  # noqa: B018 - a public name keeps Python's message
