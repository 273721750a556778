"""Bounded calls: fault-injection FMUs (tests/fakes/faulty_c in C, tests/fakes/faulty in Python) in the master.

Every fault is stopped with the rows computed before it on disk and a summary that says what happened, in
this process (``run_scenario``) where the process survives the fault, and in a subprocess (the CLI) where
it may not: hangs in a step and in initialization, a segfault, signals (SIGINT, SIGTERM, SIGHUP, SIGKILL)
while a call is stuck, in-process and in a worker process. The timeouts here are 0.3-1 s, so each stuck run
ends within a few seconds (docs/reliability.md).
"""

from __future__ import annotations

import io
import json
import os
import re
import signal
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest

from cosim.components.watchdog import GRACE
from cosim.inputs.scenario import ScenarioError
from cosim.simulation import master
from cosim.simulation.master import main, run_scenario
from cosim.simulation.system import load
from cosim.stepping.recorder import read_csv

REPO = Path(__file__).resolve().parents[2]
CLOCK = "tests.fakes.clock.model:ClockModel"
FAULTY_MODEL = "tests.fakes.faulty.model:FaultyModel"
H = 0.001
AT = 0.5  # [s] when the faults happen: 500 steps, so one block of 500 rows has been written before
ROWS_BEFORE = round(AT / H) + 1  # t0 .. AT

pytestmark = pytest.mark.fmu


@pytest.fixture(scope="module")
def faulty_c(fmu_dir: Path) -> Path:
    from tests.fakes.faulty_c.build import build

    return build(fmu_dir / "fakes")


@pytest.fixture(scope="module")
def faulty_py(fmu_dir: Path) -> Path:
    from fmus.build import build_component

    return build_component(
        REPO / "tests" / "fakes" / "faulty", "Faulty", fmu_dir / "fakes" / "py", package="robofish_fake_faulty"
    )


@pytest.fixture(scope="module")
def ghost_py(faulty_py: Path, fmu_dir: Path) -> Path:
    """The Python fake with a variable in its model description that the FMU itself does not have."""
    out = fmu_dir / "fakes" / "ghost" / "Faulty.fmu"
    out.parent.mkdir(parents=True, exist_ok=True)
    with zipfile.ZipFile(faulty_py) as src, zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as dst:
        for item in src.infolist():
            data = src.read(item)
            if item.filename == "modelDescription.xml":
                xml = data.decode()
                n = xml.count("<ScalarVariable ")
                ghost = (
                    f'<ScalarVariable name="ghost" valueReference="{n + 100}" causality="output" '
                    'variability="continuous" initial="exact"><Real start="0.0"/></ScalarVariable>'
                )
                xml = xml.replace("</ModelVariables>", ghost + "</ModelVariables>")
                data = xml.encode()
            dst.writestr(item, data)
    return out


def scenario(fmu: Path | str, start: dict, worker: bool = False, stop: float = 2.0, **extra) -> dict:
    f = {"model": fmu} if fmu == FAULTY_MODEL else {"fmu": str(fmu)}
    if worker:
        f["worker"] = True
    return {
        "components": {"c": {"model": CLOCK}, "f": {**f, "start": start}},
        "connections": [["c.ramp", "f.u"]],
        "time": {"stop": stop, "step": H},
        "variants": {"first": {}, "second": {}},
        "recording": {"variables": ["c.ramp", "f.y"]},
        **extra,
    }


def write(tmp_path: Path, data: dict) -> Path:
    path = tmp_path / "faulty.json"
    path.write_text(json.dumps(data))
    return path


def assert_rows_kept(csv: Path, rows: int) -> None:
    """``csv`` holds exactly ``rows`` whole rows from t0 on: time, the clock's ramp and the FMU's own time."""
    text = csv.read_text()
    assert text.endswith("\n"), "no partial last row"
    tab = read_csv(csv)
    assert tab["time"].size == rows, (tab["time"].size, rows)
    np.testing.assert_array_equal(tab["c.ramp"], np.arange(rows, dtype=float))
    np.testing.assert_allclose(tab["time"], np.arange(rows) * H, rtol=0, atol=1e-12)
    np.testing.assert_allclose(tab["f.y"], tab["time"], rtol=0, atol=1e-12)


def summary(out: Path) -> dict:
    return json.loads((out / "summary.json").read_text())["variants"]


# -- validation ---------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "value, message",
    [
        (0, "expected a positive number of seconds, got a number 0"),
        (-1.5, "expected a positive number of seconds, got a number -1.5"),
        ("10", "expected a positive number of seconds, got a string '10'"),
        (True, "expected a positive number of seconds, got true/false True"),
        (1e6, "expected at most 86400 s (a day), got 1000000.0"),
    ],
)
def test_a_bad_step_timeout_is_one_line_at_its_json_path(tmp_path, capsys, value, message):
    data = scenario(FAULTY_MODEL, {}, algorithm={"step_timeout": value})
    path = write(tmp_path, data)
    assert main([str(path), "--check"]) == 2
    assert capsys.readouterr().err.splitlines() == [f"error: {path}: algorithm.step_timeout: {message}"]


def test_a_bad_step_timeout_option_and_worker_key_are_one_line_each(tmp_path, capsys, faulty_c):
    data = scenario(faulty_c, {})
    data["components"]["f"]["worker"] = "yes"
    data["components"]["c"]["worker"] = True
    path = write(tmp_path, data)
    assert main([str(path), "--check"]) == 2
    assert capsys.readouterr().err.splitlines() == [
        f'error: {path}: components.c.worker: only an FMU runs in a worker process; a "model" runs in the master\'s',
        f"error: {path}: components.f.worker: expected true or false, got a string",
    ]
    path = write(tmp_path, scenario(faulty_c, {}))
    assert main([str(path), "--check", "--step-timeout", "0"]) == 2
    assert capsys.readouterr().err.splitlines() == [
        f"error: {path}: --step-timeout: expected a positive number of seconds, got a number 0.0"
    ]
    assert main([str(path), "--check", "--step-timeout", "2.5", "--workers"]) == 0


# -- faults the process survives: run_scenario in this process --------------------------------------------
FAILURES = {
    # fault: (component, start values, the error, the rows before it); our wrapper reports a non-finite output
    # itself, as a failed step
    "raise": (
        "py",
        {"fault": "raise", "at": AT},
        "component 'f' failed at t = 0.5 s: doStep(t = 0.5 s, h = 0.001 s) "
        "returned discard; FMU said: f: step from t = 0.5 s failed: deliberate failure at t = 0.5 s",
        ROWS_BEFORE,
    ),
    "nan": (
        "py",
        {"fault": "nan", "at": AT},
        "component 'f' failed at t = 0.5 s: doStep(t = 0.5 s, h = 0.001 s) "
        "returned discard; FMU said: f: step from t = 0.5 s failed: non-finite output y at t = 0.501 s",
        ROWS_BEFORE,
    ),
    "inf": (
        "py",
        {"fault": "inf", "at": AT},
        "component 'f' failed at t = 0.5 s: doStep(t = 0.5 s, h = 0.001 s) "
        "returned discard; FMU said: f: step from t = 0.5 s failed: non-finite output y at t = 0.501 s",
        ROWS_BEFORE,
    ),
    "error status": (
        "c",
        {"error_at": AT},
        "component 'f' failed at t = 0.5 s: doStep(t = 0.5 s, h = 0.001 s) "
        "returned error; FMU said: f: deliberate error at t = 0.5 s",
        ROWS_BEFORE,
    ),
    # pythonfmu logs the unknown value reference with status error (and returns a status below error)
    "missing variable": (
        "ghost",
        {},
        "component 'f' failed at t = 0 s: initialization failed; FMU said: "
        "f: getReal([4, 105]) failed: KeyError(105) | f: getReal([4, 105]) failed: KeyError(105)",
        0,
    ),
}


@pytest.mark.parametrize("worker", [False, True], ids=["in-process", "worker"])
@pytest.mark.parametrize("fault", list(FAILURES))
def test_a_failing_fmu_is_stopped_with_its_rows_and_the_next_variant_runs(tmp_path, request, fault, worker):
    kind, start, error, rows = FAILURES[fault]
    fmu = request.getfixturevalue({"py": "faulty_py", "c": "faulty_c", "ghost": "ghost_py"}[kind])
    data = scenario(fmu, start, worker=worker, stop=1.0)
    data["variants"]["second"] = {"f.at": 2.0} if kind == "py" else ({"f.error_at": -1.0} if kind == "c" else {})
    if kind == "ghost":
        data["recording"]["variables"].append("f.ghost")
    out = run_scenario(tmp_path / "s.json", out=tmp_path / "o", plots=False, data=data)
    first = out.results["first"]
    assert first.status == "failed", first
    assert first.error == error
    if rows:
        assert_rows_kept(out.out_dir / "first.csv", rows)
    assert (out.out_dir / "first.csv").read_text().count("\n") == rows + 1
    assert summary(out.out_dir)["first"]["status"] == "failed"
    second = out.results["second"]
    if kind == "ghost":
        assert second.status == "failed" and second.error == first.error
    else:
        assert second.status == "ok", second.error
        assert_rows_kept(out.out_dir / "second.csv", 1001)


def test_a_call_that_returns_after_its_timeout_stops_the_run_at_the_next_step(tmp_path):
    data = scenario(
        FAULTY_MODEL, {"fault": "sleep", "at": 0.01, "seconds": 0.8}, stop=1.0, algorithm={"step_timeout": 0.3}
    )
    t0 = time.monotonic()
    out = run_scenario(tmp_path / "s.json", out=tmp_path / "o", plots=False, data=data)
    assert time.monotonic() - t0 < 0.8 + GRACE, "the call returned: nothing waits beyond it"
    assert list(out.results) == ["first"], "no further variant starts after a timeout"
    r = out.results["first"]
    assert (r.status, r.steps) == ("timeout", 11), r
    assert r.error == "component 'f' timed out at t = 0.01 s: doStep did not return within 0.3 s (step_timeout)"
    assert_rows_kept(out.out_dir / "first.csv", 12)
    assert summary(out.out_dir)["first"]["status"] == "timeout"
    assert not out.ok


def test_the_worker_path_gives_the_in_process_doubles(tmp_path, build_fmu, fmu_dir):
    for c in ("plant", "controller", "flowfield"):
        build_fmu(c)
    a = run_scenario(REPO / "steady.json", out=tmp_path / "a", variants=["PM"], stop=0.25, plots=False, fmu_dir=fmu_dir)
    b = run_scenario(
        REPO / "steady.json", out=tmp_path / "b", variants=["PM"], stop=0.25, plots=False, fmu_dir=fmu_dir, workers=True
    )
    assert a.results["PM"].status == b.results["PM"].status == "ok"
    assert (tmp_path / "a" / "PM.csv").read_bytes() == (tmp_path / "b" / "PM.csv").read_bytes()
    # the same FMU messages, or none at all (then no log file in either)
    texts = [p.read_text() if p.exists() else None for p in (tmp_path / "a" / "PM.log", tmp_path / "b" / "PM.log")]
    assert texts[0] == texts[1]


# -- faults the process may not survive: the CLI in a subprocess --------------------------------------------
def start_cli(tmp_path: Path, data: dict, *options: str) -> tuple[subprocess.Popen, Path]:
    path = write(tmp_path, data)
    out = tmp_path / "o"
    proc = subprocess.Popen(
        [sys.executable, "-m", "cosim.master", str(path), "--out", str(out), "--quiet", "--no-plots", *options],
        cwd=REPO,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env={**os.environ, "PYTHONPATH": str(REPO)},
    )
    return proc, out


def finish(proc: subprocess.Popen, timeout: float) -> tuple[int, str, float]:
    """(exit status, stderr, seconds taken) of ``proc``; fails if it takes longer than ``timeout``."""
    t0 = time.monotonic()
    try:
        _, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.communicate()
        pytest.fail(f"still running after {timeout} s")
    return proc.returncode, err, time.monotonic() - t0


def wait_until_stuck(proc: subprocess.Popen, out: Path, variant: str = "first") -> int:
    """Wait for the faulty FMU's message that it hangs; returns the process id it names."""
    log = out / f"{variant}.log"
    deadline = time.monotonic() + 60
    while True:
        text = log.read_text() if log.is_file() else ""
        m = re.search(r"hanging in \w+ at t = [\d.e+-]+ s \(pid (\d+)\)", text)
        if m:
            return int(m.group(1))
        assert proc.poll() is None, f"ended early: {proc.communicate()}"
        assert time.monotonic() < deadline, "never got stuck"
        time.sleep(0.05)


def alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    # a zombie (killed, not yet reaped by a parent that is itself gone) counts as dead
    try:
        return Path(f"/proc/{pid}/stat").read_text().split(")")[-1].split()[0] != "Z"
    except OSError:
        return False


@pytest.mark.parametrize(
    "where",
    ["c step", pytest.param("c init", marks=pytest.mark.slow), pytest.param("python step", marks=pytest.mark.slow)],
)
def test_a_hang_in_this_process_ends_it_after_the_timeout_with_rows_and_summary(tmp_path, request, where):
    fmu, start = {
        "c step": ("faulty_c", {"hang_at": AT}),
        "c init": ("faulty_c", {"hang_in_init": 1.0}),
        "python step": ("faulty_py", {"fault": "hang", "at": AT}),
    }[where]
    proc, out = start_cli(tmp_path, scenario(request.getfixturevalue(fmu), start), "--step-timeout", "1")
    rc, err, took = finish(proc, 60)
    assert took < 1 + GRACE + 10, took  # the timeout, the wait for a return, and the start-up on a loaded machine
    call, t, rows = ("exitInitializationMode", "0", 0) if where == "c init" else ("doStep", "0.5", ROWS_BEFORE)
    error = f"component 'f' timed out at t = {t} s: {call} did not return within 1 s (step_timeout)"
    assert rc == 1, err
    assert err.splitlines() == [
        f"error: variant first: {error}; the rows computed so far are in first.csv, and the process ends"
    ]
    assert summary(out) == {
        "first": {
            "status": "timeout",
            "error": error,
            "steps": max(rows - 1, 0),
            "csv": "first.csv",
            "log": "first.log",
        }
    }, "no further variant started"
    if rows:
        assert_rows_kept(out / "first.csv", rows)
    else:
        assert (out / "first.csv").read_text().count("\n") == 1  # the header


@pytest.mark.slow
def test_a_hang_in_a_worker_is_killed_at_the_timeout_and_no_further_variant_starts(tmp_path, faulty_c):
    proc, out = start_cli(tmp_path, scenario(faulty_c, {"hang_at": AT}, worker=True), "--step-timeout", "1")
    pid = wait_until_stuck(proc, out)
    rc, err, _ = finish(proc, 60)
    error = "component 'f' timed out at t = 0.5 s: doStep did not return within 1 s (step_timeout)"
    assert (rc, err.splitlines()) == (1, [f"error: variant first: {error}"])
    entry = summary(out)
    assert list(entry) == ["first"] and entry["first"]["status"] == "timeout" and entry["first"]["error"] == error
    assert_rows_kept(out / "first.csv", ROWS_BEFORE)
    assert not alive(pid), "the stuck worker was killed"


@pytest.mark.slow
@pytest.mark.parametrize("worker", [False, True], ids=["in-process", "worker"])
def test_a_segfault_kills_the_master_in_process_but_only_the_worker_in_a_worker(tmp_path, faulty_c, worker):
    data = scenario(faulty_c, {"crash_at": AT}, worker=worker)
    data["variants"]["second"] = {"f.crash_at": -1.0}
    proc, out = start_cli(tmp_path, data)
    rc, err, _ = finish(proc, 60)
    if not worker:
        # native code in this process: nothing can catch it; the rows of every full block are on disk, whole
        assert rc == -signal.SIGSEGV, err
        assert_rows_kept(out / "first.csv", 500)
        return
    assert rc == 1, err
    error = "component 'f' failed at t = 0.5 s: its worker process ended during doStep (killed by SIGSEGV)"
    assert err.splitlines() == [f"error: variant first: {error}"]
    entry = summary(out)
    assert (entry["first"]["status"], entry["first"]["error"]) == ("failed", error)
    assert entry["second"]["status"] == "ok"
    assert_rows_kept(out / "first.csv", ROWS_BEFORE)
    assert_rows_kept(out / "second.csv", 2001)


#: The exit status and summary the master gives a signal it handles (cosim.simulation.master.STUCK_EXITS).
HANDLED = {s: code for s, (_exc, _name, code) in master.STUCK_EXITS.items()}


@pytest.mark.slow
@pytest.mark.parametrize("worker", [False, True], ids=["in-process", "worker"])
@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM, signal.SIGHUP], ids=lambda s: s.name)
def test_a_signal_during_a_stuck_c_call_ends_the_run_within_the_grace_period(tmp_path, faulty_c, signum, worker):
    proc, out = start_cli(tmp_path, scenario(faulty_c, {"hang_at": AT}, worker=worker))  # the default 60 s timeout
    pid = wait_until_stuck(proc, out)
    proc.send_signal(signum)
    rc, err, took = finish(proc, 30)
    if signum not in HANDLED:  # the master does not handle it: the default action ends the process at once
        assert rc == -signum, err
        assert_rows_kept(out / "first.csv", 500)  # the full blocks
    else:
        assert rc == HANDLED[signum], err
        assert took < GRACE + 5, took
        entry = summary(out)
        assert list(entry) == ["first"] and entry["first"]["status"] == "interrupted", entry
        assert re.fullmatch(
            rf"{signum.name} while component 'f' was stuck in doStep at t = 0.5 s for \d+\.\d s",
            entry["first"]["error"],
        ), entry
        assert_rows_kept(out / "first.csv", ROWS_BEFORE)
    if worker:
        deadline = time.monotonic() + 5
        while alive(pid) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert not alive(pid), "the worker does not outlive the master"


@pytest.mark.slow
def test_two_ctrl_c_during_a_stuck_python_call_end_it_cleanly(tmp_path, faulty_py):
    # pythonfmu runs the hang in this interpreter, where the signal handler does run: the first is deferred,
    # the second no longer raises inside the FMU (it was a fatal error, and a few of them a segfault)
    proc, out = start_cli(tmp_path, scenario(faulty_py, {"fault": "hang", "at": AT}))
    log = out / "first.csv"
    deadline = time.monotonic() + 60
    while not (log.is_file() and log.read_text().count("\n") > 500):
        assert proc.poll() is None and time.monotonic() < deadline, proc.communicate()
        time.sleep(0.05)
    time.sleep(0.3)
    proc.send_signal(signal.SIGINT)
    time.sleep(0.3)
    proc.send_signal(signal.SIGINT)
    rc, err, _ = finish(proc, 30)
    assert rc == 130, err
    entry = summary(out)
    assert list(entry) == ["first"] and entry["first"]["status"] == "interrupted"
    assert re.fullmatch(
        r"SIGINT while component 'f' was stuck in doStep at t = 0.5 s for \d+\.\d s", entry["first"]["error"]
    ), entry
    assert_rows_kept(out / "first.csv", ROWS_BEFORE)


@pytest.mark.slow
@pytest.mark.parametrize("worker", [False, True], ids=["in-process", "worker"])
def test_sigkill_during_a_stuck_call_leaves_whole_rows_and_no_worker(tmp_path, faulty_c, worker):
    proc, out = start_cli(tmp_path, scenario(faulty_c, {"hang_at": AT}, worker=worker))
    pid = wait_until_stuck(proc, out)
    proc.kill()
    rc, err, _ = finish(proc, 30)
    assert rc == -signal.SIGKILL
    assert_rows_kept(out / "first.csv", 500)  # the full blocks: the rows in memory die with the process
    deadline = time.monotonic() + 5
    while alive(pid) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not alive(pid), "the worker does not outlive the master"


@pytest.mark.parametrize("start", [{"terminate_at": 0.25}, {"fail_at": 0.25}], ids=["ends itself", "fmi2Error"])
def test_a_worker_ends_integer_outputs_and_errors_as_in_process(tmp_path, fmu_dir, uniform_c_fmu, start):
    data = json.loads((REPO / "steady.json").read_text())
    data["components"]["flowfield"]["fmu"] = str(uniform_c_fmu)
    data["components"]["flowfield"]["start"].update(start)
    data["recording"]["variables"] = ["flowfield.steps", "flowfield.still_water", "flowfield.u0", "plant.speed"]
    runs = [
        run_scenario(
            REPO / "steady.json",
            out=tmp_path / str(w),
            variants=["PM"],
            stop=0.5,
            plots=False,
            fmu_dir=fmu_dir,
            data=data,
            workers=w,
        )
        for w in (False, True)
    ]
    a, b = (r.results["PM"] for r in runs)
    assert (a.status, a.steps) == (b.status, b.steps) == ("terminated" if "terminate_at" in start else "failed", 50)
    assert (a.note, a.error) == (b.note, b.error)
    for name in ("PM.csv", "PM.log"):
        assert (tmp_path / "False" / name).read_bytes() == (tmp_path / "True" / name).read_bytes(), name


@pytest.mark.parametrize(
    "value, problem", [(0.5, None), (-2.0, "expected a positive number of seconds, got a number -2.0")]
)
def test_the_step_timeout_goes_through_an_ssp_archive(tmp_path, fmu_dir, value, problem):
    from cosim.interop import ssp

    spec = json.loads((REPO / "steady.json").read_text())
    spec["algorithm"]["step_timeout"] = 0.5
    path = tmp_path / "timeout.json"
    path.write_text(json.dumps(spec))
    archive = ssp.export(path, "PM", tmp_path / "t.ssp", fmu_dir=fmu_dir, stream=io.StringIO())
    if value != 0.5:  # an archive written by hand: checked as the scenario key, at its element
        with zipfile.ZipFile(archive) as z:
            members = {n: z.read(n) for n in z.namelist()}
        members["SystemStructure.ssd"] = members["SystemStructure.ssd"].replace(
            b'stepTimeout="0.5"', f'stepTimeout="{value!r}"'.encode()
        )
        with zipfile.ZipFile(archive, "w") as z:
            for n, data in members.items():
                z.writestr(n, data)
    if problem is None:
        scn, _ = load(archive, fmu_dir=fmu_dir, out=tmp_path / "o")
        assert scn.step_timeout == 0.5
        default, _ = load(
            ssp.export(REPO / "steady.json", "PM", tmp_path / "d.ssp", fmu_dir=fmu_dir, stream=io.StringIO()),
            fmu_dir=fmu_dir,
            out=tmp_path / "o",
        )
        assert default.step_timeout == 60.0
    else:
        with pytest.raises(ScenarioError) as err:
            load(archive, fmu_dir=fmu_dir, out=tmp_path / "o")
        lines = err.value.lines()
        assert len(lines) == 1 and re.fullmatch(
            rf"{re.escape(str(archive))}: SystemStructure.ssd line \d+: "
            rf"{re.escape(problem)}",
            lines[0],
        ), lines
