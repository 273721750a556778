"""The coupled system: FMUs against the same models in-process, and convergence in the communication step."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from cosim.inputs.scenario import scenario_document
from cosim.simulation.master import run_scenario
from cosim.stepping.recorder import read_csv
from fmus import model_reference

REPO = Path(__file__).resolve().parents[2]

pytestmark = pytest.mark.slow


def _scenario(name: str, *, stop: float, step: float = 1e-3, in_process: bool = False) -> dict:
    data = scenario_document(REPO / name)  # its base scenarios merged in
    data["time"].update(stop=stop, step=step)
    data["events"] = [e for e in data.get("events", []) if e["time"] < stop]
    if in_process:
        for comp, spec in data["components"].items():
            spec.pop("fmu")
            spec["model"] = model_reference(comp)
    return data


def _run(tmp_path: Path, tag: str, data: dict, fmu_dir: Path) -> dict[str, dict]:
    outcome = run_scenario(REPO / "steady.json", out=tmp_path / tag, data=data, plots=False, fmu_dir=fmu_dir)
    assert outcome.ok, {v: r.error for v, r in outcome.results.items()}
    return {v: read_csv(tmp_path / tag / f"{v}.csv") for v in outcome.results}


@pytest.mark.fmu
def test_fmus_equal_the_models_run_in_process_bit_for_bit(tmp_path, fmu_dir):
    data = _scenario("karman.json", stop=1.5)
    through_fmi = _run(tmp_path, "fmu", data, fmu_dir / "coupled")
    in_process = _run(tmp_path, "models", _scenario("karman.json", stop=1.5, in_process=True), fmu_dir / "coupled")
    for variant, table in through_fmi.items():
        assert list(table) == list(in_process[variant])
        for column in table:
            np.testing.assert_array_equal(table[column], in_process[variant][column], err_msg=f"{variant}: {column}")


@pytest.mark.parametrize("flow, h", [("steady.json", 5e-3), ("karman.json", 1e-3)])
def test_halving_the_communication_step_changes_mean_speed_well_under_one_percent(tmp_path, fmu_dir, flow, h):
    # check 10 of the model notes, from each scenario's shipped step (docs/master.md has the full table)
    stop = 8.0
    means = {}
    for step in (h, h / 2):
        tables = _run(tmp_path, f"h{step:g}", _scenario(flow, stop=stop, step=step, in_process=True), fmu_dir)
        for variant, table in tables.items():
            # over the same fixed window in both runs: the metrics' window of whole tail beats can differ by a
            # beat when a beat ends within a step of its start, and in the street a beat moves the mean by 4 %
            x = np.interp([stop / 2, stop], table["time"], table["plant.x"])
            means[(variant, step)] = (x[1] - x[0]) / (stop / 2)
    coarse_h, fine_h = sorted({k[1] for k in means}, reverse=True)
    for variant in ("PM", "VMM"):
        coarse, fine = means[(variant, coarse_h)], means[(variant, fine_h)]
        assert abs(coarse - fine) < 0.01 * fine, (
            f"{flow} {variant}: mean speed {coarse:.5f} at {coarse_h * 1e3:g} ms, {fine:.5f} at {fine_h * 1e3:g} ms"
        )
