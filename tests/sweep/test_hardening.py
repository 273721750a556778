"""A sweep refuses what a scenario refuses, by the same code, with the same line; its grid is bounded before it
is built; a bad scheduler address is one line before any connection; one writer per output folder; a full disk
keeps the finished points (docs/reliability.md)."""

from __future__ import annotations

import csv
import errno
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

import cosim.studies.sweep as sweep_module
from cosim.inputs import rules, scenario
from cosim.simulation.master import main as master_main
from cosim.stepping.folder_lock import LOCK_NAME
from cosim.studies import sweep_guards
from cosim.studies.sweep import main, run_sweep

from .conftest import REPO

GOOD = {"axes": {"controller.K2": [8.0, 16.0]}, "variants": ["PM"], "time": {"stop": 1.0}, "metrics": ["mean_speed"]}
SMALL = {"variants": ["PM"], "time": {"stop": 0.5}, "events": [], "metrics": ["mean_speed", "steps"]}
ENV = dict(os.environ, PYTHONPATH=os.pathsep.join([str(REPO), os.environ.get("PYTHONPATH", "")]).rstrip(os.pathsep))


# -- one set of rules ---------------------------------------------------------------------------------------
def test_the_sweep_and_the_scenario_share_one_reader_and_one_set_of_rules():
    assert sweep_module.read_json is rules.read_json is scenario._read_json
    assert sweep_module.ScenarioError is scenario.ScenarioError is rules.ScenarioError
    assert sweep_module.start_value_problem is scenario.start_value_problem
    assert sweep_module.did_you_mean is scenario.did_you_mean and sweep_module._kind is scenario._kind is rules.kind
    assert not hasattr(sweep_module, "_suggest") and not hasattr(sweep_module, "_type_ok")


def _deep(n: int) -> str:
    return "[" * n + "]" * n


#: Faults of the document itself: (id, text written to the file, or a callable that makes the path)
DOCUMENT_FAULTS = [
    ("not JSON", '{"axes": '),
    ("nested 100000 levels", '{"axes": ' + _deep(100_000) + "}"),
    ("nested 33 levels", '{"axes": ' + _deep(32) + "}"),
    ("a key twice", '{"metrics": 1, "metrics": 2}'),
    ("an integer of 400 digits", '{"time": {"stop": ' + "9" * 400 + "}}"),
    ("not UTF-8", b'{"description": "\xff"}'),
    ("top level not an object", "[1, 2]"),
]


def _write(path: Path, content) -> Path:
    if callable(content):
        content(path)
    elif isinstance(content, bytes):
        path.write_bytes(content)
    else:
        path.write_text(content, encoding="utf-8")
    return path


def _lines(run, path: Path, capsys) -> tuple[int, list[str]]:
    rc = run([str(path), "--check"])
    err = capsys.readouterr().err
    assert "Traceback" not in err
    return rc, [line.replace(str(path), "<file>") for line in err.splitlines()]


def _scenario_error_lines(path: Path) -> list[str]:
    with pytest.raises(rules.ScenarioError) as info:
        scenario.load_scenario(path)
    return [line.replace(str(path), "<file>") for line in info.value.lines()]


@pytest.mark.parametrize("case, content", DOCUMENT_FAULTS, ids=[c[0] for c in DOCUMENT_FAULTS])
def test_a_fault_of_the_document_gets_the_scenarios_line_in_a_sweep(case, content, tmp_path, capsys):
    as_sweep = _write(tmp_path / "sweep.json", content)
    as_scenario = _write(tmp_path / "scenario.json", content)
    rc, sweep_lines = _lines(main, as_sweep, capsys)
    assert rc == 2 and sweep_lines, sweep_lines
    scenario_lines = _scenario_error_lines(as_scenario)
    if case == "top level not an object":  # the schema's wording for a scenario, the same fact
        assert sweep_lines == ["error: <file>: expected a JSON object, got a list"]
        return
    if case == "a key twice":  # reported with the other problems, which differ (a sweep is not a scenario)
        assert sweep_lines[0] == f"error: {scenario_lines[0]}" and "given more than once" in sweep_lines[0]
        return
    assert sweep_lines == [f"error: {line}" for line in scenario_lines], (sweep_lines, scenario_lines)


def test_a_file_over_16_mib_and_a_folder_and_a_fifo_are_refused_alike(tmp_path, capsys):
    big = tmp_path / "big.json"
    with open(big, "wb") as f:  # sparse: nothing is really written
        f.truncate(rules.MAX_FILE_BYTES + 1)
    rc, lines = _lines(main, big, capsys)
    assert rc == 2 and lines == [
        f"error: <file>: cannot read: {rules.MAX_FILE_BYTES + 1} bytes; a sweep file is at most 16 MiB"
    ]
    assert _scenario_error_lines(big) == [
        f"<file>: cannot read: {rules.MAX_FILE_BYTES + 1} bytes; a scenario file is at most 16 MiB"
    ]
    fifo = tmp_path / "fifo.json"
    os.mkfifo(fifo)
    for path in (fifo, tmp_path):
        rc, lines = _lines(main, path, capsys)
        assert rc == 2 and lines == ["error: <file>: cannot read: not a regular file"] == [
            f"error: {line}" for line in _scenario_error_lines(path)
        ]


def test_a_folder_as_the_base_scenario_is_not_a_regular_file(write_sweep, tmp_path, capsys):
    (tmp_path / "base").mkdir()
    path = write_sweep({**GOOD, "scenario": str(tmp_path / "base")})
    assert main([str(path), "--check"]) == 2
    assert capsys.readouterr().err.splitlines() == [f"error: {tmp_path / 'base'}: cannot read: not a regular file"]


@pytest.mark.parametrize(
    "start, axis",
    [
        ({"speed": 0.1}, "controller.speed"),  # a connected input
        ({"K2": "stiff"}, "controller.K2"),  # a Real given a string
        ({"mode": 3}, "controller.mode"),  # a switch given a number that is none of its items
        ({"K22": 1.0}, "controller.K22"),  # no such variable: the same did-you-mean
    ],
)
def test_a_start_value_is_refused_by_the_same_rule_in_a_sweep_and_in_a_scenario(
    start, axis, write_sweep, tmp_path, capsys
):
    (var, value) = next(iter(start.items()))
    doc = json.loads((REPO / "steady.json").read_text())
    doc["components"]["controller"].setdefault("start", {})[var] = value
    scn = tmp_path / "scn.json"
    scn.write_text(json.dumps(doc))
    assert master_main([str(scn), "--check"]) == 2
    (scenario_line,) = capsys.readouterr().err.splitlines()
    path = write_sweep({**GOOD, "axes": {axis: [value]}})
    assert main([str(path), "--check"]) == 2
    (sweep_line,) = capsys.readouterr().err.splitlines()
    # the place differs (components.controller.start.K2, axes["controller.K2"][0]), the message does not
    assert scenario_line.split(": ", 3)[3] == sweep_line.split(": ", 3)[3], (scenario_line, sweep_line)


def test_a_point_file_of_a_hostile_size_or_depth_is_not_ours_and_the_point_runs_again(tmp_path):
    deep = tmp_path / "deep.json"
    deep.write_text(_deep(100_000))
    big = tmp_path / "big.json"
    with open(big, "wb") as f:
        f.truncate(rules.MAX_FILE_BYTES + 1)
    assert sweep_module._read_record(deep) is None and sweep_module._read_record(big) is None


# -- bounded grids ------------------------------------------------------------------------------------------
def test_a_grid_of_10_to_the_10_points_is_refused_at_once_with_its_count(write_sweep, monkeypatch, capsys):
    monkeypatch.setattr(sweep_module, "expand", lambda *a: pytest.fail("the points were enumerated"))
    grid = {"start": 1.0, "stop": 2.0, "num": 100_000}
    path = write_sweep({**GOOD, "axes": {"controller.K1": grid, "controller.K2": grid}})
    t0 = time.monotonic()
    assert main([str(path), "--check"]) == 2
    assert time.monotonic() - t0 < 10  # it was minutes of enumeration, then killed; no value is built now
    assert capsys.readouterr().err.splitlines() == [
        f"error: {path}: axes: 10000000000 points (100000 x 100000); expected at most 100000 "
        "(a sweep's size: --max-points raises it)"
    ]
    # a zip group counts once, and a grid longer than the limit is never built
    path = write_sweep(
        {**GOOD, "axes": {"zip": {"controller.K1": [1.0, 2.0], "controller.K2": [1.0, 2.0]}, "controller.H1": grid}}
    )
    assert main([str(path), "--check", "--max-points", "1000"]) == 2
    assert "axes: 200000 points (2 x 100000); expected at most 1000" in capsys.readouterr().err


def test_check_counts_a_large_valid_sweep_without_enumerating_it(write_sweep, monkeypatch, capsys):
    monkeypatch.setattr(sweep_module, "expand", lambda *a: pytest.fail("the points were enumerated"))
    grid = {"start": 1.0, "stop": 2.0, "num": 100_000}
    path = write_sweep({**GOOD, "axes": {"controller.K1": grid, "controller.K2": grid, "controller.H1": [1, 1.0]}})
    assert main([str(path), "--check", "--max-points", str(10**11)]) == 0
    # 1 and 1.0 are one value of a Real: one point
    assert capsys.readouterr().err.strip() == f"{path}: valid, 10000000000 points"
    assert main([str(path), "--check", "--max-points", "0"]) == 2
    assert capsys.readouterr().err.strip() == "error: --max-points: expected a whole number >= 1, got 0"


def test_run_sweep_refuses_above_its_max_points(write_sweep, tmp_path):
    path = write_sweep({**GOOD, "axes": {"controller.K2": {"start": 1.0, "stop": 2.0, "num": 3}}})
    with pytest.raises(rules.ScenarioError, match=r"axes: 3 points \(3\); expected at most 2"):
        run_sweep(path, out=tmp_path / "o", serial=True, max_points=2)
    assert not (tmp_path / "o").exists()


# -- the scheduler's address ----------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "address, why",
    [
        ("not a url at all", "no port"),
        ("http://10.0.0.5:8786", "unknown scheme 'http'"),
        ("tcp://10.0.0.5", "no port"),
        ("tcp://10.0.0.5:0", "the port '0' is not a whole number from 1 to 65535"),
        ("tcp://10.0.0.5:99999", "the port '99999' is not a whole number from 1 to 65535"),
        ("tcp://10.0.0.5:87a6", "the port '87a6' is not a whole number from 1 to 65535"),
        ("tcp://bad host:8786", "'bad host' is not a host name or IP address"),
        ("tcp://:8786", "'' is not a host name or IP address"),
        ("tcp://[::zz]:8786", "'[::zz]' is not an IPv6 address"),
        ("tcp://h\n:1", "'h\\n' is not a host name or IP address"),
    ],
)
def test_a_bad_scheduler_address_is_one_line_and_exit_2_before_any_connection(
    address, why, write_sweep, tmp_path, monkeypatch, capsys
):
    monkeypatch.setattr(sweep_module, "_execute", lambda *a, **k: pytest.fail("a connection was tried"))
    path = write_sweep({**SMALL, "axes": {"controller.K2": [8.0]}})
    t0 = time.monotonic()
    assert main([str(path), "--scheduler", address, "--out", str(tmp_path / "o")]) == 2
    assert time.monotonic() - t0 < 10  # was: a traceback, then 30 s of trying
    (line,) = capsys.readouterr().err.splitlines()
    assert line.startswith(f"error: --scheduler: {rules.one_line(repr(address))} is not a scheduler address: {why}")
    assert line.endswith("expected [tcp://]host:port, e.g. tcp://10.0.0.5:8786")
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize(
    "address", ["tcp://10.0.0.5:8786", "10.0.0.5:8786", "tls://sched.example.org:8786", "tcp://[::1]:1"]
)
def test_good_scheduler_addresses_pass(address):
    assert sweep_guards.scheduler_problem(address) is None


def test_an_unreachable_scheduler_is_exit_1_within_the_connect_timeout(write_sweep, tmp_path, monkeypatch, capsys):
    import socket

    with socket.socket() as s:  # a port nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    monkeypatch.setattr(sweep_guards, "CONNECT_TIMEOUT", 2.0)
    path = write_sweep({**SMALL, "axes": {"controller.K2": [8.0]}})
    t0 = time.monotonic()
    rc = main([str(path), "--scheduler", f"tcp://127.0.0.1:{port}", "--out", str(tmp_path / "o"), "--quiet"])
    elapsed = time.monotonic() - t0
    err = capsys.readouterr().err
    assert rc == 1 and elapsed < 2.0 + 20, (rc, elapsed, err)
    (line,) = err.splitlines()
    assert line.startswith(f"error: --scheduler tcp://127.0.0.1:{port}: cannot connect") and "Traceback" not in err


# -- one writer per output folder ----------------------------------------------------------------------------
def _holder(folder: Path) -> subprocess.Popen:
    """A process that holds the folder's lock as a run does, until it is killed."""
    proc = subprocess.Popen(
        [
            sys.executable,
            "-c",
            "import sys, time; from cosim.stepping.folder_lock import claim; claim(sys.argv[1]); "
            "print('held', flush=True); "
            "time.sleep(600)",
            str(folder),
        ],
        cwd=REPO,
        env=ENV,
        stdout=subprocess.PIPE,
        text=True,
    )
    assert proc.stdout.readline().strip() == "held"
    return proc


def test_a_second_writer_to_an_output_folder_is_refused_and_a_dead_ones_lock_is_taken_over(
    write_sweep, tmp_path, capsys
):
    out = tmp_path / "o"
    out.mkdir()
    holder = _holder(out)
    try:
        path = write_sweep({**SMALL, "axes": {"controller.K2": [8.0]}})
        assert main([str(path), "--serial", "--out", str(out), "--quiet", "--no-plots"]) == 2
        line = (
            f"{out} is in use by another run (process {holder.pid} writes there); wait for it to end or choose "
            "another output folder"
        )
        assert capsys.readouterr().err.splitlines() == [f"error: {path}: --out: {line}"]
        assert master_main([str(REPO / "steady.json"), "--variant", "PM", "--stop", "0.1", "--out", str(out)]) == 2
        assert capsys.readouterr().err.splitlines() == [f"error: {REPO / 'steady.json'}: --out: {line}"]
        assert sorted(p.name for p in out.iterdir()) == [LOCK_NAME]  # nothing written by either
    finally:
        holder.send_signal(signal.SIGKILL)  # dies holding it: the kernel drops the lock, the file stays
        holder.wait()
    assert (out / LOCK_NAME).exists()
    res = run_sweep(path, out=out, serial=True, plots=False)
    assert res.ok and res.ran == 1
    assert not (out / LOCK_NAME).exists()  # released on the way out
    assert master_main([str(REPO / "steady.json"), "--variant", "PM", "--stop", "0.1", "--out", str(out)]) == 0


def test_a_run_in_the_same_process_into_the_same_folder_is_refused_too(tmp_path):
    from cosim.stepping.folder_lock import FolderBusy, claim

    lock = claim(tmp_path)
    try:
        with pytest.raises(FolderBusy, match="in use by another run of this process"):
            claim(tmp_path)
    finally:
        lock.release()
    claim(tmp_path).release()


# -- a full disk during a sweep ------------------------------------------------------------------------------
def test_a_full_disk_keeps_the_finished_points_one_line_exit_1_and_a_rerun_resumes(
    write_sweep, tmp_path, monkeypatch, capsys
):
    out = tmp_path / "small"
    out.mkdir()
    mounted = (
        os.geteuid() == 0
        and subprocess.run(
            ["mount", "-t", "tmpfs", "-o", "size=256k", "tmpfs", str(out)], capture_output=True
        ).returncode
        == 0
    )
    path = write_sweep({**SMALL, "axes": {"controller.K2": [8.0, 12.0, 16.0]}})
    real_run_point = sweep_module.run_point
    calls = []

    def run_point_then_fill(task):  # the disk fills while the second point runs
        rec = real_run_point(task)
        calls.append(task["id"])
        if len(calls) == 2:
            if mounted:
                with open(out / "filler", "wb") as f:
                    try:
                        while True:
                            f.write(b"\0" * 65536)
                            f.flush()
                    except OSError as exc:
                        assert exc.errno == errno.ENOSPC
            else:

                def no_space(*a, **k):
                    raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

                monkeypatch.setattr(sweep_module, "write_json", no_space)
                monkeypatch.setattr(sweep_module, "write_table", no_space)
        return rec

    monkeypatch.setattr(sweep_module, "run_point", run_point_then_fill)
    try:
        assert main([str(path), "--serial", "--out", str(out), "--quiet", "--no-plots"]) == 1
        err = capsys.readouterr().err
        kept = sorted((out / "points").glob("*.json"))
        assert len(kept) == 1, err
        (line,) = err.splitlines()
        assert (
            line.startswith(f"error: cannot write {out / 'points'}/") and "[Errno 28] No space left on device" in line
        )
        assert "the 1 finished points are kept" in line, line
        # the table of the finished point, unless the disk had no room for it either (then the line says so)
        if not line.endswith("run the same command to resume"):
            assert line.endswith("resume; results.csv not written: [Errno 28] No space left on device"), line
        else:
            assert [r["controller.K2"] for r in csv.DictReader(open(out / "results.csv"))] == ["8.0"]
        assert not list(out.rglob("*.partial")) and "Traceback" not in err
        json.loads(kept[0].read_text())  # whole
        (out / "filler").unlink(missing_ok=True)
        monkeypatch.undo()
        res = run_sweep(path, out=out, serial=True, plots=False)
        assert (res.ran, res.skipped, res.total) == (2, 1, 3) and res.ok
        assert sorted(r["controller.K2"] for r in res.rows) == [8.0, 12.0, 16.0]
    finally:
        if mounted:
            subprocess.run(["umount", "-l", str(out)], check=True)


@pytest.mark.slow
def test_two_sweeps_into_one_folder_at_once_the_second_is_refused_and_the_first_completes(
    write_sweep, tmp_path, capsys
):
    path = write_sweep({**SMALL, "time": {"stop": 2.0}, "axes": {"controller.K2": [8.0, 12.0]}})
    out = tmp_path / "o"
    first = subprocess.Popen(
        [sys.executable, "-m", "cosim.sweep", str(path), "--serial", "--out", str(out), "--quiet", "--no-plots"],
        cwd=REPO,
        env=ENV,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        deadline = time.monotonic() + 120
        while not (out / "points").is_dir() and time.monotonic() < deadline:
            time.sleep(0.05)
        assert main([str(path), "--serial", "--out", str(out), "--quiet", "--no-plots"]) == 2
        (line,) = capsys.readouterr().err.splitlines()
        assert line == (
            f"error: {path}: --out: {out} is in use by another run (process {first.pid} writes there); wait for it "
            "to end or choose another output folder"
        )
        _, err = first.communicate(timeout=300)
    finally:
        if first.poll() is None:
            first.kill()
            first.wait()
    assert first.returncode == 0, err
    assert len(list((out / "points").glob("*.json"))) == 2 and not (out / LOCK_NAME).exists()


def test_an_events_axis_is_checked_in_one_validation_each_problem_at_its_list_and_event(write_sweep, monkeypatch):
    calls = []
    real = scenario.validate
    monkeypatch.setattr(scenario, "validate", lambda *a, **k: calls.append(1) or real(*a, **k))
    fine = [[{"time": 0.5, "set": {"controller.v_ref": 0.3 + 0.001 * j}}] for j in range(50)]
    spec = sweep_module.load_sweep(write_sweep({**GOOD, "axes": {"events": fine}}))
    sweep_module.check(spec)
    assert len(calls) == 2  # the base, then every list at once (was one validation per list: 0.1 s each)
    bad = [
        [],
        [{"time": 0.5, "set": {"controller.v_ref": "fast"}}],
        [{"time": 0.25, "set": {"controller.v_ref": 0.3}}, {"time": 0.3, "set": {"controller.vref": 0.3}}],
        [{"time": 5.0, "set": {"x.y": 1}}, {"time": 0.1234567, "set": {"controller.v_ref": 0.3}}],  # 5 s: after stop
    ]
    path = write_sweep({**GOOD, "axes": {"events": bad}})
    with pytest.raises(rules.ScenarioError) as info:
        sweep_module.check(sweep_module.load_sweep(path))
    assert sorted(info.value.lines()) == [
        f"{path}: axes.events[1]: events[0].set[\"controller.v_ref\"]: controller.v_ref is Real, got a string 'fast'",
        f"{path}: axes.events[2]: events[1].set[\"controller.vref\"]: component 'controller' has no variable 'vref'; "
        "did you mean 'v_ref' or 'y_ref'?",
        f"{path}: axes.events[3]: events[1].time: 0.1234567 s is not on the step grid start + n * 0.005 s",
    ]
