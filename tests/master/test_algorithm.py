"""Stepping with fake components: delays per link, exact time stamps, events, multi-rate, failures, freeing.

The fakes: ``tests/fakes/gain`` (y = k u, n = steps taken, fail_at) and ``tests/fakes/clock`` (its own time t,
the input held over its last step, its step count n and ramp = n metres, its last step size), each run
in-process (ModelSlave) and as an FMU built for the test.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from cosim.components.slaves import ModelSlave, SlaveError
from cosim.simulation.master import main, run_scenario
from cosim.stepping.algorithm import ComponentSetup, System, simulate
from cosim.stepping.recorder import TableRecorder, read_csv
from fmus.build import build_component
from tests.fakes.gain.model import GainModel

REPO = Path(__file__).resolve().parents[2]
CLOCK = "tests.fakes.clock.model:ClockModel"
GAIN = "tests.fakes.gain.model:GainModel"
H = 0.001


@pytest.fixture(scope="module")
def clock_fmu(fmu_dir: Path) -> Path:
    return build_component(
        REPO / "tests" / "fakes" / "clock", "Clock", fmu_dir / "fakes", package="robofish_fake_clock"
    )


def chain(kind: str, clock: str = CLOCK, gain: str = GAIN, stop: float = 0.02, t0: float = 0.0) -> dict:
    """clock.ramp -> g.u, g.y -> g2.u; k = 2 in both gains."""
    key = "fmu" if clock.endswith(".fmu") else "model"
    gkey = "fmu" if gain.endswith(".fmu") else "model"
    return {
        "components": {
            "c": {key: clock},
            "g": {gkey: gain, "start": {"k": 2.0}},
            "g2": {gkey: gain, "start": {"k": 2.0}},
        },
        "connections": [["c.ramp", "g.u"], ["g.y", "g2.u"]],
        "time": {"start": t0, "stop": stop, "step": H},
        "algorithm": {"kind": kind},
        "recording": {"variables": ["all outputs", "c.u"]},
    }


def run(tmp_path: Path, data: dict, name: str = "case", **kw):
    path = tmp_path / f"{name}.json"
    path.write_text(json.dumps(data))
    return run_scenario(path, out=tmp_path / f"out_{name}", plots=False, tables=True, **kw)


def table(outcome, variant: str = "default") -> dict[str, np.ndarray]:
    return outcome.tables[variant]


@pytest.mark.parametrize("where", ["python", "fmu"])
def test_one_step_of_delay_per_link_under_jacobi_and_none_along_the_gauss_seidel_order(
    where, tmp_path, gain_fmu, clock_fmu
):
    args = {} if where == "python" else {"clock": str(clock_fmu), "gain": str(gain_fmu)}
    j = table(run(tmp_path, chain("jacobi", **args), "j"))
    gs = table(run(tmp_path, chain("gauss-seidel", **args), "gs"))
    n = np.arange(21.0)
    for tab in (j, gs):
        np.testing.assert_array_equal(tab["c.ramp"], n, err_msg="the source counts its steps")
    # Jacobi: each link reads the outputs of the previous macro step
    np.testing.assert_array_equal(j["g.y"], 2 * np.maximum(n - 1, 0), err_msg="Jacobi: one step of delay on link 1")
    np.testing.assert_array_equal(j["g2.y"], 4 * np.maximum(n - 2, 0), err_msg="Jacobi: two steps after two links")
    # Gauss-Seidel in the derived order c, g, g2: every link sees the output of the same macro step
    np.testing.assert_array_equal(gs["g.y"], 2 * n, err_msg="Gauss-Seidel: no delay along the order")
    np.testing.assert_array_equal(gs["g2.y"], 4 * n, err_msg="Gauss-Seidel: no delay along the order")


def test_gauss_seidel_against_its_order_delays_like_jacobi(tmp_path):
    data = chain("gauss-seidel")
    data["algorithm"]["order"] = ["g2", "g", "c"]
    tab = table(run(tmp_path, data))
    n = np.arange(21.0)
    np.testing.assert_array_equal(tab["g.y"], 2 * np.maximum(n - 1, 0))
    np.testing.assert_array_equal(tab["g2.y"], 4 * np.maximum(n - 2, 0))


def test_time_stamps_are_exact_multiples_of_the_step(tmp_path):
    t0, stop = 0.1, 1.1  # 1000 steps of 1 ms: t += h would drift in the last bits
    out = run(tmp_path, chain("jacobi", stop=stop, t0=t0))
    expected = np.array([t0 + n * H for n in range(1001)])
    np.testing.assert_array_equal(table(out)["time"], expected, err_msg="time column is t0 + n h, bit for bit")
    np.testing.assert_array_equal(table(out)["c.t_last"][1:], expected[:-1], err_msg="doStep received t0 + n h")
    accumulated = np.cumsum(np.r_[t0, np.full(1000, H)])
    assert not np.array_equal(accumulated, expected), "the check would not see accumulation"
    csv = read_csv(out.out_dir / "default.csv")
    units = csv.units
    np.testing.assert_array_equal(csv["time"], expected, err_msg="the CSV keeps the float bits")
    assert units["time"] == "s" and units["c.ramp"] == "m" and units["g.n"] == "1"


def test_events_land_on_their_step(tmp_path):
    data = chain("jacobi")
    data["events"] = [
        {"time": 0.007, "set": {"c.u": 3.0}},
        {"time": 0.0, "set": {"c.u": 1.0}},
        {"time": 0.012, "set": {"c.u": -2.0}},
    ]
    tab = table(run(tmp_path, data))
    n = np.arange(21)
    # the recorded input: the value in force from its event's row on
    np.testing.assert_array_equal(tab["c.u"], np.where(n < 7, 1.0, np.where(n < 12, 3.0, -2.0)))
    # the clock held the new value over the step that starts at the event: seen in the next row
    np.testing.assert_array_equal(
        tab["c.u_held"], np.where(n < 8, np.where(n == 0, 1.0, 1.0), np.where(n < 13, 3.0, -2.0))
    )


@pytest.mark.parametrize("kind", ["jacobi", "gauss-seidel"])
@pytest.mark.parametrize("where", ["python", "fmu"])
def test_multi_rate_component_steps_at_its_rate_and_samples_inputs_at_its_step_start(kind, where, tmp_path, clock_fmu):
    m = 4
    comp = {"fmu": str(clock_fmu)} if where == "fmu" else {"model": CLOCK}
    data = {
        "components": {"fast": dict(comp), "slow": dict(comp, step_multiple=m), "probe": dict(comp)},
        "connections": [["fast.ramp", "slow.u"], ["slow.ramp", "probe.u"]],
        "time": {"stop": 0.02, "step": H},
        "algorithm": {"kind": kind, "order": ["fast", "slow", "probe"]},
    }
    tab = table(run(tmp_path, data))
    j = np.arange(21)
    np.testing.assert_array_equal(tab["slow.n"], j // m, err_msg="one slow step per m macro steps")
    np.testing.assert_array_equal(tab["slow.h_last"], np.where(j >= m, m * H, 0.0), err_msg="slow steps are m h")
    np.testing.assert_array_equal(
        tab["slow.t_last"],
        [max(k // m - 1, 0) * m * H for k in j],
        err_msg="slow steps start on its own grid, at t0 + n h",
    )
    # slow samples fast.ramp at its step start k = m * (j // m - 1); fast.ramp(t_k) = k under Jacobi,
    # and k too under Gauss-Seidel (the fast component ahead in the order has not stepped past t_k + h yet)
    start = m * (j // m - 1)
    lag = 0 if kind == "jacobi" else 1
    np.testing.assert_array_equal(
        tab["slow.u_held"], np.where(j >= m, start + lag, 0.0), err_msg="inputs sampled at the slow step's start"
    )
    # the probe sees slow.ramp held constant between slow steps (no look-ahead)
    seen = tab["probe.u_held"]
    d = 1 if kind == "jacobi" else 0
    expected = np.array([(k + 1 - d) // m for k in j[:-1]], dtype=float)  # Jacobi: one step later
    np.testing.assert_array_equal(seen[1:], expected, err_msg="slow outputs published at the end of its step")


def test_results_are_bit_identical_run_to_run(tmp_path, gain_fmu, clock_fmu):
    data = chain("gauss-seidel", clock=str(clock_fmu), gain=str(gain_fmu), stop=0.2)
    data["events"] = [{"time": 0.1, "set": {"c.u": 0.3}}]
    a, b = run(tmp_path, data, "a"), run(tmp_path, data, "b")
    for k in table(a):
        np.testing.assert_array_equal(table(a)[k], table(b)[k], err_msg=k)
    assert (a.out_dir / "default.csv").read_bytes() == (b.out_dir / "default.csv").read_bytes()


def test_initialization_propagates_start_values_through_connections(tmp_path):
    data = {
        "components": {"g2": {"model": GAIN, "start": {"k": 3.0}}, "g": {"model": GAIN, "start": {"k": 2.0, "u": 1.5}}},
        "connections": [["g.y", "g2.u"]],
        "time": {"stop": 0.002, "step": H},
        "algorithm": {"kind": "jacobi"},
    }
    tab = table(run(tmp_path, data))
    assert tab["g.y"][0] == 3.0 and tab["g2.y"][0] == 9.0, (
        "row t0: g2's input came from g's output during initialization"
    )
    np.testing.assert_array_equal(tab["g2.y"], [9.0, 9.0, 9.0])


@pytest.mark.parametrize("where", ["python", "fmu"])
def test_failing_component_stops_the_run_and_the_rows_before_it_are_on_disk(where, tmp_path, gain_fmu, clock_fmu):
    args = {} if where == "python" else {"clock": str(clock_fmu), "gain": str(gain_fmu)}
    data = chain("jacobi", stop=2.0, **args)
    data["components"]["g2"]["start"]["fail_at"] = 1.2345
    out = run(tmp_path, data)
    res = out.results["default"]
    assert res.status == "failed"
    assert "component 'g2' failed at t = 1.235 s" in res.error and "deliberate failure" in res.error, res.error
    assert res.steps == 1235  # the step from t = 1.235 s failed
    csv = read_csv(out.out_dir / "default.csv")
    assert csv["time"].size == 1236, "row t0 and one row per completed step"
    np.testing.assert_array_equal(csv["time"], table(out)["time"])
    summary = json.loads((out.out_dir / "summary.json").read_text())
    assert summary["variants"]["default"]["status"] == "failed"
    assert "deliberate failure" in summary["variants"]["default"]["error"]


@pytest.mark.fmu
def test_cli_failing_fmu_exit_1_one_line_and_the_fmu_log_names_the_component(tmp_path, gain_fmu, capsys):
    data = chain("jacobi", gain=str(gain_fmu), stop=0.05)
    data["components"]["g2"]["start"]["fail_at"] = 0.01
    path = tmp_path / "case.json"
    path.write_text(json.dumps(data))
    assert main([str(path), "--out", str(tmp_path / "out"), "--quiet"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: variant default: component 'g2' failed at t = 0.01 s"), err
    assert "Traceback" not in "".join(err)
    log = (tmp_path / "out" / "default.log").read_text()
    assert "g2 [error] g2: step from t = 0.01 s failed: deliberate failure" in log, log


def test_non_finite_output_stops_the_run(tmp_path):
    data = chain("jacobi")
    data["components"]["c"]["start"] = {"nan_at": 0.0}  # NaN from the start: the master's own check sees it
    res = run(tmp_path, data).results["default"]
    assert res.status == "failed" and res.error == "component 'c' failed at t = 0 s: non-finite output t", res.error
    data["components"]["c"]["start"] = {"nan_at": 0.005}
    res = run(tmp_path, data, "later").results["default"]
    # the step from 0.004 s fails, as the component's FMU reports it (one adapter, fmus.common.adapter)
    want = "component 'c' failed at t = 0.004 s: step from t = 0.004 s failed: non-finite output t at t = 0.005 s"
    assert res.status == "failed" and res.error == want, res.error


class _Tracked(ModelSlave):
    freed: list[str] = []

    def free(self) -> None:
        _Tracked.freed.append(self.name)
        super().free()


def test_every_slave_is_freed_on_failure_and_on_interruption():
    def factory(name, fail=None):
        def make(log):
            if fail == "create":
                raise SlaveError(name, 0.0, "cannot load")
            return _Tracked(GainModel, name, log)

        return make

    def system(third):
        comps = [
            ComponentSetup("a", factory("a")),
            ComponentSetup("b", factory("b"), {"fail_at": 0.003}),
            ComponentSetup("c", third),
        ]
        return System(comps, [("a", "y", "b", "u")], 0.0, H, 10, record=[("b", "n")])

    _Tracked.freed = []
    res = simulate(system(factory("c")))
    assert res.status == "failed" and "'b'" in res.error and sorted(_Tracked.freed) == ["a", "b", "c"]
    _Tracked.freed = []
    res = simulate(system(factory("c", fail="create")))
    assert res.status == "failed" and "cannot load" in res.error and sorted(_Tracked.freed) == ["a", "b"]

    class Interrupt:
        def start(self, columns, units, types):
            pass

        def write(self, rows):
            raise KeyboardInterrupt

    _Tracked.freed = []
    with pytest.raises(KeyboardInterrupt):
        simulate(system(factory("c")), [Interrupt()], batch=2)
    assert sorted(_Tracked.freed) == ["a", "b", "c"]


def test_observers_get_every_row_in_blocks():
    class Blocks(TableRecorder):
        def write(self, rows):
            sizes.append(len(rows))
            super().write(rows)

    sizes: list[int] = []
    rec = Blocks()
    comps = [ComponentSetup("g", lambda log: ModelSlave(GainModel, "g", log), {"u": 1.0})]
    res = simulate(System(comps, [], 0.0, H, 1234, record=[("g", "n")]), [rec], batch=100)
    assert res.status == "ok" and res.steps == 1234
    np.testing.assert_array_equal(rec.table()["g.n"], np.arange(1235.0))
    assert sizes == [100] * 12 + [35]


@pytest.mark.fmu
def test_speed_per_macro_step_with_three_fmus(tmp_path, gain_fmu, clock_fmu, capsys):
    """Reports the master's cost per macro step (three pythonfmu FMUs); the bound only catches a gross regression."""
    data = chain("jacobi", clock=str(clock_fmu), gain=str(gain_fmu), stop=2.0)
    rows = {}
    for kind in ("jacobi", "gauss-seidel"):
        data["algorithm"]["kind"] = kind
        rows[kind] = run(tmp_path, data, kind).results["default"].us_per_step
    with capsys.disabled():
        print(
            f"\n    us per macro step, 3 fake FMUs: Jacobi {rows['jacobi']:.1f}, Gauss-Seidel "
            f"{rows['gauss-seidel']:.1f}"
        )
    assert all(v < 1000 for v in rows.values()), rows


@pytest.mark.fmu
def test_no_module_from_a_deleted_fmu_folder_survives_a_run(tmp_path, gain_fmu):
    """The next variant's instance of the same FMU must import its package from its own folder."""
    import os
    import sys

    run(tmp_path, chain("jacobi", gain=str(gain_fmu)))
    stale = [
        n
        for n, m in list(sys.modules.items())
        if "robofish_" in (getattr(m, "__file__", None) or "") and not os.path.exists(m.__file__)
    ]
    assert stale == []
