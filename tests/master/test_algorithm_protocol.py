"""The algorithms behind one protocol (setup, initialize, do_step), the events applied by a hook between steps."""

from __future__ import annotations

import ast
import inspect
import textwrap

import numpy as np
import pytest

from cosim.components.slaves import ModelSlave
from cosim.inputs.scenario import ALGORITHMS as SCENARIO_KINDS
from cosim.stepping import algorithm
from cosim.stepping.algorithm import (
    ALGORITHMS,
    Algorithm,
    ComponentSetup,
    GaussSeidel,
    Jacobi,
    System,
    bare_loop,
    simulate,
)
from cosim.stepping.recorder import TableRecorder
from tests.fakes.gain.model import GainModel

H = 0.001


def _gains(kind: str, n_steps: int = 6, events: dict | None = None) -> System:
    """g1.y -> g2.u -> (g2.y) with k = 2; g1.u = 1 until the events change it."""
    comps = [
        ComponentSetup("g1", lambda log: ModelSlave(GainModel, "g1", log), {"k": 2.0, "u": 1.0}),
        ComponentSetup("g2", lambda log: ModelSlave(GainModel, "g2", log), {"k": 2.0}),
    ]
    return System(
        comps,
        [("g1", "y", "g2", "u")],
        0.0,
        H,
        n_steps,
        algorithm=kind,
        order=["g1", "g2"],
        events=events or {},
        record=[("g1", "y"), ("g2", "y")],
        step_timeout=None,
    )


def test_every_scenario_kind_is_an_algorithm_of_the_protocol():
    assert set(ALGORITHMS) == set(SCENARIO_KINDS)
    for cls in (Jacobi, GaussSeidel):
        for method in ("setup", "initialize", "do_step", "suspects"):
            assert callable(getattr(cls, method)), (cls, method)
            ours, theirs = inspect.signature(getattr(cls, method)), inspect.signature(getattr(Algorithm, method))
            assert list(ours.parameters) == list(theirs.parameters), (cls, method)


def test_the_algorithms_do_not_apply_events():
    """Events are the driving loop's hook: no algorithm's source names them."""
    for cls in (Jacobi, GaussSeidel, algorithm._FixedStep):
        names = {n.id for n in ast.walk(ast.parse(textwrap.dedent(inspect.getsource(cls)))) if isinstance(n, ast.Name)}
        names |= {
            n.attr for n in ast.walk(ast.parse(textwrap.dedent(inspect.getsource(cls)))) if isinstance(n, ast.Attribute)
        }
        assert not {"apply_events", "events", "event_steps"} & names, cls


@pytest.mark.parametrize("kind", ["jacobi", "gauss-seidel"])
def test_an_event_is_applied_between_two_steps_and_shows_in_that_row(kind, monkeypatch):
    calls: list[tuple] = []
    real_bind = {"jacobi": Jacobi._bind, "gauss-seidel": GaussSeidel._bind}[kind]

    def spy_bind(self, run, hot, marked):
        step = real_bind(self, run, hot, marked)

        def spied(n, t):
            calls.append(("step", n))
            step(n, t)

        return spied

    real_apply = algorithm.apply_events

    def spy_apply(sets, slots, phase, t, cur=None):
        calls.append(("event", round(t / H)))
        real_apply(sets, slots, phase, t, cur)

    monkeypatch.setattr({"jacobi": Jacobi, "gauss-seidel": GaussSeidel}[kind], "_bind", spy_bind)
    monkeypatch.setattr(algorithm, "apply_events", spy_apply)
    rec = TableRecorder()
    res = simulate(_gains(kind, events={3: [("g1", "u", 5.0)]}), [rec])
    assert res.status == "ok"
    assert calls == [("step", 0), ("step", 1), ("step", 2), ("event", 3), ("step", 3), ("step", 4), ("step", 5)]
    cols = rec.table()
    np.testing.assert_array_equal(cols["g1.y"], [2, 2, 2, 10, 10, 10, 10])  # the row at the event shows it
    # g2 steps from g1's new output in the step after the event under both: Jacobi routes after the hook
    np.testing.assert_array_equal(cols["g2.y"], [4, 4, 4, 4, 20, 20, 20])


@pytest.mark.parametrize("kind", ["jacobi", "gauss-seidel"])
def test_the_bare_loop_uses_the_same_algorithm_and_ends_where_the_master_does(kind):
    rec = TableRecorder()
    events = {2: [("g1", "u", 3.0)]}
    assert simulate(_gains(kind, events=events), [rec]).status == "ok"
    _per_step, outputs = bare_loop(_gains(kind, events=events))
    cols = rec.table()
    assert outputs == {"g1.y": cols["g1.y"][-1], "g2.y": cols["g2.y"][-1]} == {"g1.y": 6.0, "g2.y": 12.0}


def test_do_step_before_setup_says_so():
    with pytest.raises(RuntimeError, match=r"Jacobi.do_step before setup\(\)"):
        Jacobi().do_step(0, 0.0)


def test_suspects_of_a_failure_within_a_step():
    order = ["plant", "flowfield", "controller"]
    assert Jacobi().suspects(order, "controller") == []
    assert GaussSeidel().suspects(order, "controller") == ["plant", "flowfield"]
    assert GaussSeidel().suspects(order, "plant") == []
