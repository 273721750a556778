"""A third-party C FMU in the master: the uniform flow field written in C (tests/fakes/uniform_c).

It has our FlowField.fmu's interface for the uniform kind (its model description is generated from ours), so
swapping it into steady.json must give the same doubles. It also exercises what only a C FMU can do here:
a log message with printf arguments, ending the simulation itself (fmi2Discard with fmi2Terminated), failing
with fmi2Error, and Integer and Boolean outputs.
"""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from cosim.components.slaves import FmuSlave, SlaveError
from cosim.simulation.master import main, run_scenario
from cosim.stepping.recorder import read_csv

pytestmark = pytest.mark.fmu

REPO = Path(__file__).resolve().parents[2]
STOP = 0.5
H = json.loads((REPO / "steady.json").read_text())["time"]["step"]


def _steady(flowfield: str, **flow_start) -> dict:
    data = json.loads((REPO / "steady.json").read_text())
    data["components"]["flowfield"]["fmu"] = flowfield
    data["components"]["flowfield"]["start"].update(flow_start)
    return data


def _run(tmp_path: Path, name: str, data: dict, fmu_dir: Path):
    return run_scenario(
        REPO / "steady.json",
        out=tmp_path / name,
        variants=["PM"],
        stop=STOP,
        plots=False,
        fmu_dir=fmu_dir,
        data=data,
        tables=True,
    )


@pytest.mark.parametrize("current", [{}, {"current_u": -0.05, "current_v": 0.0125}], ids=["still", "current"])
def test_the_c_flow_field_gives_the_python_flow_fields_result_bit_for_bit(
    tmp_path, build_fmu, fmu_dir, uniform_c_fmu, current
):
    build_fmu("flowfield")
    python = _run(tmp_path, "python", _steady("flowfield", **current), fmu_dir)
    c = _run(tmp_path, "c", _steady(str(uniform_c_fmu), **current), fmu_dir)
    assert python.results["PM"].status == c.results["PM"].status == "ok"
    py_csv, c_csv = read_csv(python.out_dir / "PM.csv"), read_csv(c.out_dir / "PM.csv")
    assert len(py_csv["time"]) == round(STOP / H) + 1
    assert set(c_csv) - set(py_csv) == {"flowfield.steps", "flowfield.still_water"}  # its non-Real outputs
    assert set(py_csv) <= set(c_csv)
    for name in py_csv:
        np.testing.assert_array_equal(c_csv[name], py_csv[name], err_msg=name)
    assert c_csv.units == {**py_csv.units, "flowfield.steps": "", "flowfield.still_water": ""}
    if current:
        assert np.all(py_csv["flowfield.u2"] == current["current_u"]) and np.all(
            py_csv["flowfield.v0"] == current["current_v"]
        )
    # the C FMU's message, formatted from its printf arguments by fmpy's logger proxy
    u, v = current.get("current_u", 0.0), current.get("current_v", 0.0)
    log = (c.out_dir / "PM.log").read_text()
    assert f"flowfield [ok] flowfield: kind: uniform, current ({u:g}, {v:g}) m/s\n" in log, log


def test_integer_and_boolean_outputs_are_recorded_as_whole_numbers(tmp_path, fmu_dir, uniform_c_fmu):
    data = _steady(str(uniform_c_fmu))
    data["recording"]["variables"] = ["flowfield.steps", "flowfield.still_water", "flowfield.u0"]
    out = _run(tmp_path, "ints", data, fmu_dir)
    lines = (out.out_dir / "PM.csv").read_text().splitlines()
    assert lines[0] == "time [s],flowfield.steps,flowfield.still_water,flowfield.u0 [m/s]"
    assert lines[1] == "0.0,0,1,0.0"
    assert lines[-1] == f"{STOP!r},{round(STOP / H)},1,0.0"
    tab = out.tables["PM"]
    np.testing.assert_array_equal(tab["flowfield.steps"], np.arange(round(STOP / H) + 1))


def test_an_fmu_that_ends_the_simulation_itself_ends_the_run_normally(tmp_path, fmu_dir, uniform_c_fmu):
    scenario = tmp_path / "ends.json"
    data = _steady(str(uniform_c_fmu), terminate_at=0.25)
    data["recording"]["output"] = str(tmp_path / "ends")
    scenario.write_text(json.dumps(data))
    assert (
        main([str(scenario), "--variant", "PM", "--stop", "0.5", "--fmu-dir", str(fmu_dir), "--no-plots", "--quiet"])
        == 0
    )
    summary = json.loads((tmp_path / "ends" / "summary.json").read_text())["variants"]["PM"]
    assert summary["status"] == "terminated"
    assert summary["error"] is None
    assert summary["note"] == "component 'flowfield' ended the simulation at t = 0.25 s"
    assert summary["steps"] == round(0.25 / H) and summary["end_time"] == 0.25
    csv = read_csv(tmp_path / "ends" / "PM.csv")
    np.testing.assert_array_equal(
        csv["time"], np.arange(round(0.25 / H) + 1) * H
    )  # every row up to its last successful time
    assert csv["flowfield.steps"][-1] == round(0.25 / H)
    assert np.all(np.isfinite(csv["plant.speed"]))


def test_an_fmu_that_returns_fmi2error_fails_the_run_with_its_message(tmp_path, fmu_dir, uniform_c_fmu, capsys):
    scenario = tmp_path / "fails.json"
    data = _steady(str(uniform_c_fmu), fail_at=0.125)
    data["recording"]["output"] = str(tmp_path / "fails")
    scenario.write_text(json.dumps(data))
    assert (
        main([str(scenario), "--variant", "PM", "--stop", "0.5", "--fmu-dir", str(fmu_dir), "--no-plots", "--quiet"])
        == 1
    )
    err = capsys.readouterr().err
    assert f"component 'flowfield' failed at t = 0.125 s: doStep(t = 0.125 s, h = {H:g} s) returned error" in err, err
    assert "flowfield: deliberate error at t = 0.125 s (fail_at = 0.125 s)" in err, err
    summary = json.loads((tmp_path / "fails" / "summary.json").read_text())["variants"]["PM"]
    assert summary["status"] == "failed" and summary["steps"] == round(0.125 / H)
    assert read_csv(tmp_path / "fails" / "PM.csv")["time"][-1] == 0.125


def test_the_c_fmu_validates_and_exports_every_common_and_co_simulation_function(uniform_c_fmu, tmp_path):
    import ctypes
    import re
    import zipfile

    import fmpy
    from fmpy.validation import validate_fmu

    assert validate_fmu(str(uniform_c_fmu)) == []

    header = (Path(fmpy.__file__).parent / "c-code" / "fmi2Functions.h").read_text()
    declarations = header[header.index("FMI2_Export fmi2GetTypesPlatformTYPE") :]
    model_exchange = declarations.index("Functions for FMI2 for Model Exchange")
    co_simulation = declarations.index("Functions for FMI2 for Co-Simulation")
    wanted = re.findall(
        r"FMI2_Export\s+\w+TYPE\s+(fmi2\w+);", declarations[:model_exchange] + declarations[co_simulation:]
    )
    assert len(wanted) == 34
    with zipfile.ZipFile(uniform_c_fmu) as z:
        z.extract("binaries/linux64/UniformFlow.so", tmp_path)
    library = ctypes.CDLL(str(tmp_path / "binaries" / "linux64" / "UniformFlow.so"))
    assert [name for name in wanted if not hasattr(library, name)] == []


def test_log_messages_of_two_instances_reach_their_own_slave(uniform_c_fmu):
    # fmpy's proxy keeps one logger for the whole process; the master routes by componentEnvironment
    got = []
    a = FmuSlave(uniform_c_fmu, "a", log=lambda *m: got.append(("a", *m)))
    b = FmuSlave(uniform_c_fmu, "b", log=lambda *m: got.append(("b", *m)))
    try:
        a.start_up(0.0, 1.0, {"current_u": 0.5})
        b.start_up(0.0, 1.0, {"current_u": -0.5})
        assert got == [
            ("a", "a", "ok", "a: kind: uniform, current (0.5, 0) m/s"),
            ("b", "b", "ok", "b: kind: uniform, current (-0.5, 0) m/s"),
        ]
        with pytest.raises(SlaveError, match=r"kind: expected 1 \(uniform\), got 2"):
            FmuSlave(uniform_c_fmu, "k").start_up(0.0, 1.0, {"kind": "karman"})
    finally:
        a.free()
        b.free()


def test_a_percent_sign_in_our_fmus_messages_survives_a_host_that_formats_them(build_fmu, tmp_path):
    # FMI 2.0 makes the message a printf format; fmpy.simulate_fmu formats it, so an unescaped '%s' from a
    # pythonfmu FMU read an argument that is not there (a crash here). Our wrapper doubles every '%'.
    fmu = build_fmu("controller")
    table = "no%sfile%n.csv"
    script = textwrap.dedent(f"""
        from fmpy import simulate_fmu
        try:
            simulate_fmu({str(fmu)!r}, stop_time=0.01, output_interval=0.001,
                         start_values={{"table": 4, "table_file": {table!r}}}, debug_logging=True,
                         logger=lambda env, name, status, cat, msg: print(msg.decode()))
        except Exception as exc:
            print("raised", type(exc).__name__)
    """)
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert f"got {table!r} (no such file)" in proc.stdout, proc.stdout
    # and in our master, which does not format pythonfmu's messages, it reads the same
    s = FmuSlave(fmu, "controller")
    try:
        with pytest.raises(SlaveError, match=r"no%sfile%n\.csv"):
            s.start_up(0.0, 1.0, {"table": "file", "table_file": table})
        assert "%%" not in " ".join(s.messages)
    finally:
        s.free()
