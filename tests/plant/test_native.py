"""The general plant's compiled twin (fmus/plant/reactive_native.c) against its Python reference
(:func:`fmus.plant.reactive.make_stepper`): the same doubles, to the last bit, in every configuration; the
FMU carries it; without it the plant runs in Python with the same numbers.

Exact equality, not a tolerance: the twin repeats the Python's operations in the same order, so a changed
grouping, a dropped term or a wrong sign in either shows as a difference in the last bits at a random state
(the first test), and the closed loops amplify any difference over a few seconds (the second)."""

from __future__ import annotations

import itertools
import random
import zipfile

import pytest

from cosim.tools import bench
from fmus.common import native
from fmus.plant import reactive
from fmus.plant.model import FishPlantParameters

pytestmark = pytest.mark.skipif(native.compiler() is None, reason="needs a C compiler (CI has gcc)")
REPO = bench.REPO


@pytest.fixture(scope="module")
def library():
    lib, how = reactive.native_library()
    assert lib is not None, how
    return lib


def _random_case(rng: random.Random, moving: bool, accelerating: bool):
    g = tuple(rng.uniform(-1.0, 1.0) for _ in range(5)) + tuple(rng.uniform(-3.0, 3.0) for _ in range(5))
    w = tuple(rng.uniform(-10.0, 10.0) for _ in range(11))
    flow = tuple(rng.uniform(-0.6, 0.6) for _ in range(6)) if moving else (0.0,) * 6
    acc = tuple(rng.uniform(-2.0, 2.0) for _ in range(6)) if accelerating else (0.0,) * 6
    cmd1 = (rng.uniform(0, 200), rng.uniform(-4e3, 4e3), *(rng.uniform(-2, 2) * 10**k for k in range(4)))
    cmd2 = (rng.uniform(0, 200), rng.uniform(-4e3, 4e3), *(rng.uniform(-2, 2) * 10**k for k in range(4)))
    return g, w, flow, acc, cmd1, cmd2


@pytest.mark.parametrize(
    "free, hydro, muscle", list(itertools.product((True, False), ("reactive", "drag"), (True, False)))
)
def test_the_twin_gives_the_python_steppers_doubles_at_random_states(library, free, hydro, muscle):
    params = FishPlantParameters(hydrodynamics=hydro, head_motion="free" if free else "rail")
    rng = random.Random(f"{free}-{hydro}-{muscle}")  # the same states in every run (str hashes are salted)
    direction = (0.8, 0.6)
    python = reactive.make_stepper(params, free, hydro == "reactive", muscle, direction)
    compiled = reactive.make_native_stepper(params, free, hydro == "reactive", muscle, direction)
    assert compiled is not None
    for k in range(60):
        g, w, flow, acc, cmd1, cmd2 = _random_case(rng, moving=k % 2 == 1, accelerating=k % 3 == 2)
        n, dt = 1 + k % 4, 2.5e-4
        M1, M2 = rng.uniform(-30, 30), rng.uniform(-30, 30)
        args = (g, w, n, dt, M1, M2, cmd1 if muscle else None, cmd2 if muscle else None, flow, acc)
        assert compiled(*args) == python(*args), f"case {k}"


@pytest.mark.parametrize(
    "scenario, variant, stop",
    [("steady_reactive.json", "VMM", 0.5), ("karman_reactive.json", "PM", 1.0)],
)
def test_a_closed_loop_run_ends_in_the_same_doubles_with_and_without_the_twin(monkeypatch, scenario, variant, stop):
    compiled = bench.monolithic(REPO / scenario, variant, stop=stop)
    monkeypatch.setenv("ROBOFISH_NATIVE", "0")
    assert reactive.native_library() == (None, "Python (ROBOFISH_NATIVE=0)")
    python = bench.monolithic(REPO / scenario, variant, stop=stop)
    assert compiled.steps == python.steps
    for name, values in compiled.outputs.items():
        assert values.tolist() == python.outputs[name].tolist(), name


def test_a_stale_or_foreign_library_is_never_loaded(tmp_path, monkeypatch):
    """The library's name carries the source's digest: an edited source names another file, which the loader
    compiles afresh rather than loading the old one."""
    source = tmp_path / "demo_native.c"
    source.write_text("int robofish_layout(void) { return 1; }\n")
    first = native.library_name(source)
    source.write_text("int robofish_layout(void) { return 2; }\n")
    assert native.library_name(source) != first
    monkeypatch.setenv("ROBOFISH_NATIVE_DIR", str(tmp_path / "cache"))
    lib, how = native.load(source, compile_missing=True)
    assert lib.robofish_layout() == 2 and how.startswith("compiled (")
    other = tmp_path / "other_native.c"
    other.write_text("int robofish_layout(void) { return 3; }\n")
    lib, how = native.load(other, compile_missing=False)  # as inside an FMU: nothing is compiled
    assert lib is None and how.startswith("Python (no _other_native_")


def test_the_plant_fmu_carries_the_twin(build_fmu):
    source = reactive.NATIVE_SOURCE
    with zipfile.ZipFile(build_fmu("plant")) as z:
        names = z.namelist()
    assert any(n.endswith("/plant/" + native.library_name(source)) for n in names), names


def test_the_plant_fmu_steps_on_the_twin_it_carries(build_fmu):
    """In a host's process the FMU's own package (pythonfmu imports it there) loads the library from the FMU's
    extracted resources, not from this checkout's build folder."""
    import sys

    from cosim.components.slaves import FmuSlave

    start = {"hydrodynamics": "reactive", "head_motion": "free"}
    s = FmuSlave(build_fmu("plant"), "reactive").start_up(0.0, 1.0, start)
    try:
        s.do_step(0.0, 1e-3)
        inside = sys.modules["robofish_plant.plant.reactive"]
        library, how = inside.native_library()
        assert library is not None and how.startswith("compiled ("), how
        assert "/robofish_plant/plant/_reactive_native_" in how and "build/native" not in how, how
    finally:
        s.free()
