"""``python -m cosim.bench``: the monolithic loop against the master, and the command's last line."""

from __future__ import annotations

import importlib.util
import math
import re

import pytest

from cosim.inputs.scenario import our_model_class
from cosim.simulation.run import run_scenario
from cosim.tools.bench import SCENARIO, main, monolithic

_FIG = r"(?:n/a \(.*?\)|-?\d+(?:\.\d+)?)"  # a number, or n/a with the reason
LAST_LINE = re.compile(
    rf"bench: fmus/monolithic (?P<mono>{_FIG}), ours/libcosim (?P<libcosim>{_FIG}), ours/ecos (?P<ecos>{_FIG}), "
    rf"overhead (?P<overhead>{_FIG})(?: %)?, sweep 2 workers (?P<sweep>{_FIG})(?: x)?, "
    rf"memory 600s/30s (?P<memory>{_FIG})"
)


@pytest.mark.fmu
def test_the_monolithic_loop_ends_where_the_master_over_the_fmus_does(tmp_path):
    mono = monolithic(stop=1.0)
    outcome = run_scenario(SCENARIO, out=tmp_path, variants=["PM"], stop=1.0, plots=False, tables=True)
    table = outcome.tables["PM"]
    assert mono.steps == outcome.results["PM"].steps == 200
    compared = 0
    for comp, y in mono.outputs.items():
        for port, value in zip(our_model_class(comp).OUTPUTS, y, strict=True):
            recorded = table[f"{comp}.{port.name}"][-1]  # every output is recorded in steady.json
            assert abs(value - recorded) <= 1e-9 * max(1.0, abs(recorded)), f"{comp}.{port.name}"
            compared += 1
    assert compared == sum(len(our_model_class(c).OUTPUTS) for c in mono.outputs)
    # the run moved: a loop that skipped steps would not end at the master's state either
    assert table["plant.x"][-1] > 1e-3 and table["plant.speed"][-1] > 0.01


@pytest.mark.fmu
@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_the_bare_fmu_loop_ends_where_the_master_does(tmp_path, algorithm):
    """The bare loop makes the master's calls: after 1 s (200 steps) every output it read is the master's."""
    from cosim.stepping.algorithm import bare_loop
    from cosim.tools.bench import _system

    _, system = _system(SCENARIO, "PM", 1.0)
    system.algorithm = algorithm
    per_step, outputs = bare_loop(system)
    outcome = run_scenario(
        SCENARIO, out=tmp_path, variants=["PM"], stop=1.0, plots=False, tables=True, algorithm=algorithm
    )
    table = outcome.tables["PM"]
    n_outputs = sum(len(our_model_class(c).OUTPUTS) for c in ("plant", "controller", "flowfield"))
    assert per_step > 0 and len(outputs) == n_outputs + 1  # every output, and the recorded input controller.v_ref
    for name, value in outputs.items():
        assert value == table[name][-1], name  # the same doubles: the same calls with the same values
    assert outputs["plant.x"] > 1e-3


def test_the_timed_monolithic_loop_computes_the_same_numbers():
    plain, timed = monolithic(stop=0.1), monolithic(stop=0.1, timed=True)
    for comp in plain.outputs:
        assert plain.outputs[comp].tolist() == timed.outputs[comp].tolist(), comp
    assert set(timed.component_time) == set(plain.outputs) and all(t > 0 for t in timed.component_time.values())
    assert sum(timed.component_time.values()) <= timed.step_time


def test_the_replayed_loop_computes_nothing_and_costs_less():
    plain, replay = monolithic(stop=0.2), monolithic(stop=0.2, replay=True)
    start = monolithic(stop=0.005)  # the replayed outputs are those after initialization; one step moves them
    assert replay.outputs["plant"].tolist() != start.outputs["plant"].tolist()
    assert replay.outputs["plant"][our_model_class("plant").output_index("x")] == 0.0
    assert plain.outputs["plant"][our_model_class("plant").output_index("x")] != 0.0
    assert replay.step_time < plain.step_time


@pytest.mark.slow
@pytest.mark.fmu
@pytest.mark.engines
def test_quick_bench_ends_with_the_line_of_finite_ratios(capsys):
    assert main(["--quick"]) == 0
    out = capsys.readouterr().out.rstrip("\n").splitlines()
    m = LAST_LINE.fullmatch(out[-1])
    assert m, out[-1]
    figures = m.groupdict()
    if importlib.util.find_spec("cosim.sweep") is None:  # the sweep runner is not part of this tree yet
        assert figures.pop("sweep").startswith("n/a (cosim.sweep")
    numbers = {name: float(text) for name, text in figures.items()}  # n/a fails here: every figure measured
    assert all(math.isfinite(v) for v in numbers.values()), out[-1]
    assert all(v > 0 for name, v in numbers.items() if name != "overhead"), out[-1]
    # 100 (T - B) / T of two times of a quick run: below 100 with B > 0; its sign is the machine's noise at 0.2 s
    # (a run beside other work gave -146 %), the bench's own repeated rounds are where it means something
    assert numbers["overhead"] < 100, out[-1]
    assert re.search(r" %, sweep 2 workers .* x, memory", out[-1]) or "sweep" not in numbers
    assert "us/step" in "\n".join(out)


def test_repeat_must_be_positive(capsys):
    assert main(["--repeat", "0"]) == 2
    assert capsys.readouterr().err.strip() == "error: --repeat: expected a whole number >= 1, got 0"


def test_the_ratios_come_from_the_best_times_and_the_spread_from_each_round():
    from cosim.tools.bench import Figures

    rounds = [
        {"monolithic": 1.0, "master_fmus": 1.5, "bare": 1.2, "loop": 0.1, "master_ssp": 1.5, "libcosim": 3.0},
        {"monolithic": 2.0, "master_fmus": 2.4, "bare": 2.2, "loop": 0.2, "master_ssp": 2.0, "libcosim": 2.5},
    ]
    rounds[0]["ecos"] = rounds[1]["ecos"] = "ecos failed: no engine"
    best = {k: min(r[k] for r in rounds) for k in ("monolithic", "master_fmus", "bare", "loop", "master_ssp")}
    fig = Figures(
        step_size=0.005, steps=10, components={}, rounds=rounds, engines={"libcosim": 2.5, "ecos": "x"}, **best
    )
    r = fig.ratios()
    assert r["fmus/monolithic"] == 1.5 / 1.0 and r["ours/libcosim"] == 1.5 / 2.5
    assert r["overhead"] == pytest.approx(100 * (1.5 - 1.2) / 1.5)
    assert r["outside the models"] == pytest.approx(100 * (1.5 - (1.0 - 0.1)) / 1.5)
    assert r["ours/ecos"].startswith("n/a")
    spread = fig.spread()
    assert spread["fmus/monolithic"] == (1.2, 1.5) and "ours/ecos" not in spread
    assert spread["overhead"][0] == pytest.approx(100 * 0.2 / 2.4) and spread["overhead"][1] == pytest.approx(20.0)


def test_the_best_of_the_rounds_keeps_a_time_over_a_failure():
    from cosim.tools.bench import _best_of

    rounds = [
        {"bare": 2.0, "ecos": "ecos failed: a", "libcosim": 3.0},
        {"bare": 1.0, "ecos": 4.0, "libcosim": "libcosim failed: b"},
        {"bare": 1.5, "ecos": "ecos failed: c", "libcosim": "libcosim failed: d"},
    ]
    assert _best_of(rounds) == {"bare": 1.0, "ecos": 4.0, "libcosim": 3.0}
    assert _best_of([{"ecos": "ecos failed: a"}, {"ecos": "ecos failed: b"}]) == {"ecos": "ecos failed: b"}
