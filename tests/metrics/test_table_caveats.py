"""The printed comparison marks the step-response numbers that do not describe a step response."""

from __future__ import annotations

from cosim.analysis.report import comparison_table


def _summary(settling_time):
    seg = {"mean_speed": 0.5, "rise_time": 0.07, "overshoot": 2.549, "settling_time": settling_time}
    entry = {"status": "ok", "steps": 10, "wall_time_s": 1.0, "us_per_step": 1.0, "metrics": {"segments": [seg]}}
    return {"segments": [{"start": 0.0, "stop": 15.0, "v_ref": 0.5}], "variants": {"PM": entry}}


def _row(table: str, label: str) -> list[str]:
    return next(line for line in table.splitlines() if line.strip().startswith(label)).split()


def test_a_speed_that_never_settles_has_no_overshoot_in_the_table_and_says_why():
    table = comparison_table(_summary(None))
    assert _row(table, "overshoot [%]")[-1] == "-*" and _row(table, "rise time [s]")[-1] == "-*"
    lines = table.splitlines()
    note = next(i for i, line in enumerate(lines) if line.strip().startswith("-*: not a step response"))
    settling = next(i for i, line in enumerate(lines) if line.strip().startswith("settling time [s]"))
    assert note == settling + 1  # the reason one line below the marked rows
    assert "254.9" not in table


def test_a_settled_step_response_is_printed():
    table = comparison_table(_summary(1.36))
    assert _row(table, "overshoot [%]")[-1] == "254.9" and _row(table, "rise time [s]")[-1] == "0.07"
    assert "not a step response" not in table
