"""Failures around a run: a full disk, a folder removed mid-run, the component to blame, a fatal FMU not
loaded again, SIGHUP (also with the terminal gone), and the extraction folders a killed run leaves."""

from __future__ import annotations

import contextlib
import errno
import json
import math
import os
import pty
import select
import shutil
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from cosim.simulation.master import main
from cosim.stepping import recorder
from cosim.stepping.recorder import CsvRecorder, RecordingError, read_csv
from tests.fakes.plain_nan.build import build, build_ghost

REPO = Path(__file__).resolve().parents[2]
CLOCK = "tests.fakes.clock.model:ClockModel"
GAIN = "tests.fakes.gain.model:GainModel"
H = 0.001
BATCH = 500  # rows per block written (cosim.stepping.algorithm.simulate's default)

#: A clock feeding a gain for 1000 s: long enough never to end by itself within a test.
LONG = {
    "components": {"c": {"model": CLOCK}, "g": {"model": GAIN}},
    "connections": [["c.ramp", "g.u"]],
    "time": {"stop": 1000.0, "step": H},
    "algorithm": {"kind": "gauss-seidel"},
    "variants": {"long": {"g.k": 3.0}},
    "recording": {"variables": ["c.ramp", "g.y"]},
}


def write(tmp_path: Path, data: dict, name: str = "case") -> Path:
    path = tmp_path / f"{name}.json"
    path.write_text(json.dumps(data))
    return path


def check_rows(csv: Path, n: int | None = None) -> int:
    """The CSV ends at a row boundary and holds the exact clock rows 0 .. n-1; returns n."""
    text = csv.read_bytes()
    assert text.endswith(b"\n"), text[-200:]
    tab = read_csv(csv)
    rows = tab["time"].size
    if n is not None:
        assert rows == n, (rows, n)
    np.testing.assert_array_equal(tab["time"], np.arange(rows) * H)
    np.testing.assert_array_equal(tab["c.ramp"], np.arange(rows, dtype=float))
    np.testing.assert_array_equal(tab["g.y"], 3.0 * tab["c.ramp"])
    assert text.count(b"\n") == rows + 1  # the header and whole rows, nothing else
    return rows


# -- a full disk -------------------------------------------------------------------------------------------
class _QuotaFile:
    """A raw file that accepts ``quota`` bytes in all, then writes part of a block and fails with ENOSPC."""

    quota = 0

    def __init__(self, path, mode, buffering=-1):
        self._f = open(path, mode, buffering=buffering)
        self.used = 0

    def write(self, data) -> int:
        room = _QuotaFile.quota - self.used
        if room <= 0:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        n = self._f.write(bytes(data[:room]))  # a short write, as the kernel makes at the edge of a full disk
        self.used += n
        return n

    def __getattr__(self, name):
        return getattr(self._f, name)


@contextlib.contextmanager
def full_disk(tmp_path: Path, monkeypatch, size_kib: int):
    """A folder on a ``size_kib`` tmpfs (as root, where mounting is allowed), else one whose result files hold
    that many bytes only (the write error injected below the recorder). Yields (folder, kind)."""
    mnt = tmp_path / "small"
    mnt.mkdir()
    mounted = (
        os.geteuid() == 0
        and subprocess.run(
            ["mount", "-t", "tmpfs", "-o", f"size={size_kib}k", "tmpfs", str(mnt)], capture_output=True
        ).returncode
        == 0
    )
    try:
        if not mounted:
            _QuotaFile.quota = size_kib * 1024
            monkeypatch.setattr(recorder, "open", _QuotaFile, raising=False)
        yield mnt, "tmpfs" if mounted else "injected"
    finally:
        if mounted:
            subprocess.run(["umount", "-l", str(mnt)], check=True)


def test_a_full_disk_leaves_whole_rows_and_one_line_exit_1(tmp_path, monkeypatch, capsys):
    path = write(tmp_path, LONG)
    with full_disk(tmp_path, monkeypatch, 64) as (mnt, kind):
        out = mnt / "o"
        assert main([str(path), "--out", str(out), "--quiet", "--no-plots"]) == 1
        err = capsys.readouterr().err
        rows = check_rows(out / "long.csv")
        assert rows > 0 and rows % BATCH == 0, (kind, rows)  # whole blocks only: the failing one was cut off again
        line = (
            f"error: cannot write {out / 'long.csv'}: [Errno 28] No space left on device; "
            f"its {rows} complete rows are kept"
        )
        # the summary fits in what cutting the CSV back freed, or the line says it could not be written
        if (out / "summary.json").exists():
            assert err == line + "\n", (kind, err)
            entry = json.loads((out / "summary.json").read_text())["variants"]["long"]
            assert entry["status"] == "failed" and entry["steps"] == rows - 1, entry
            assert entry["error"] == line[len("error: ") :]
        else:
            assert err == line + "; summary.json not written: [Errno 28] No space left on device\n", (kind, err)
        assert not list(out.glob("*.partial"))


def test_a_summary_that_cannot_be_written_is_said_so(tmp_path, monkeypatch, capsys):
    from cosim.analysis import report

    def full(path, obj):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path))

    path = write(tmp_path, LONG)
    with full_disk(tmp_path, monkeypatch, 64) as (mnt, kind):
        monkeypatch.setattr(report, "write_json", full)
        out = mnt / "o"
        assert main([str(path), "--out", str(out), "--quiet", "--no-plots"]) == 1
        rows = check_rows(out / "long.csv")
        assert capsys.readouterr().err == (
            f"error: cannot write {out / 'long.csv'}: [Errno 28] No space left on device; its {rows} complete rows "
            f"are kept; summary.json not written: [Errno 28] No space left on device\n"
        ), kind
        assert not (out / "summary.json").exists()


SHORT = dict(LONG, time={"stop": 0.2, "step": H}, metrics={"set_point": "c.u"})


def test_a_log_that_cannot_be_created_is_one_line_exit_1(tmp_path, monkeypatch, capsys):
    import builtins

    from cosim.simulation import run

    def no_log(path, *args, **kw):
        if str(path).endswith(".log"):
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path))
        return builtins.open(path, *args, **kw)

    monkeypatch.setattr(run, "open", no_log, raising=False)
    out = tmp_path / "o"
    assert main([str(write(tmp_path, SHORT)), "--out", str(out), "--quiet", "--no-plots"]) == 1
    assert capsys.readouterr().err == f"error: cannot write {out / 'long.log'}: [Errno 28] No space left on device\n"
    entry = json.loads((out / "summary.json").read_text())["variants"]["long"]
    assert entry["status"] == "failed" and entry["steps"] == 0, entry


def test_a_figure_that_cannot_be_written_is_one_line_exit_1(tmp_path, monkeypatch, capsys):
    from cosim.analysis import plots

    def full(csvs, out_dir, segments, metrics=None):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(out_dir / "speed.png"))

    monkeypatch.setattr(plots, "plot_csvs", full)  # the master draws its figures from the CSV files
    out = tmp_path / "o"
    assert main([str(write(tmp_path, SHORT)), "--out", str(out), "--quiet"]) == 1
    line = f"cannot write {out / 'speed.png'}: [Errno 28] No space left on device"
    assert capsys.readouterr().err == f"error: {line}\n"
    summary = json.loads((out / "summary.json").read_text())
    assert summary["plots_error"] == line and summary["variants"]["long"]["status"] == "ok"
    check_rows(out / "long.csv", 201)


def test_a_short_write_is_cut_back_to_the_last_whole_row(tmp_path, monkeypatch):
    # the kernel writes part of a block and then fails: the file must not end in that part
    monkeypatch.setattr(recorder, "open", _QuotaFile, raising=False)
    _QuotaFile.quota = 100
    rec = CsvRecorder(tmp_path / "r.csv")
    rec.start(["time", "x"], ["s", "m"])
    rec.write(np.array([[0.0, 1.0], [0.001, 2.0]]))
    with pytest.raises(RecordingError) as info:
        rec.write(np.array([[0.002, 1.0 / 3.0], [0.003, 2.0 / 3.0]] * 4))
    assert (
        str(info.value) == f"cannot write {tmp_path / 'r.csv'}: [Errno 28] No space left on device; "
        "its 2 complete rows are kept"
    )
    assert (tmp_path / "r.csv").read_text() == "time [s],x [m]\n0.0,1.0\n0.001,2.0\n"
    with pytest.raises(RecordingError):  # and nothing more is written after a failure
        rec.write(np.array([[0.004, 0.0]]))
    rec.close()
    assert (tmp_path / "r.csv").read_text() == "time [s],x [m]\n0.0,1.0\n0.001,2.0\n"


def test_a_signal_on_a_full_disk_says_what_could_not_be_written(tmp_path, monkeypatch, capsys):
    import cosim.stepping.algorithm as algorithm
    from cosim.analysis import report
    from cosim.simulation.master import HungUp

    calls = {"n": 0}

    class HangingUpMath:  # the stepping loop's finite check, once per macro step
        def __getattr__(self, name):
            return getattr(math, name)

        @staticmethod
        def isfinite(x):  # the disk fills, then SIGHUP arrives, in the middle of a block
            calls["n"] += 1
            if calls["n"] == 3000:
                _QuotaFile.quota = 0
                raise HungUp()
            return math.isfinite(x)

    def full(path, obj):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path))

    path = write(tmp_path, LONG)
    _QuotaFile.quota = 1 << 30
    monkeypatch.setattr(recorder, "open", _QuotaFile, raising=False)
    monkeypatch.setattr(algorithm, "math", HangingUpMath())
    monkeypatch.setattr(report, "write_json", full)
    out = tmp_path / "o"
    assert main([str(path), "--out", str(out), "--quiet", "--no-plots"]) == 129  # the signal decides the status
    monkeypatch.undo()
    rows = check_rows(out / "long.csv")
    assert rows > 0 and rows % BATCH == 0, rows
    assert capsys.readouterr().err == (
        "error: hung up (SIGHUP); the rows computed so far are in the CSV files; but cannot write "
        f"{out / 'long.csv'}: [Errno 28] No space left on device; its {rows} complete rows are kept; "
        "summary.json not written: [Errno 28] No space left on device\n"
    )


def _wait_for_rows(proc: subprocess.Popen, csv: Path, rows: int) -> None:
    deadline = time.monotonic() + 120
    while not (csv.is_file() and csv.read_bytes().count(b"\n") > rows):
        assert proc.poll() is None, f"the run ended early: {proc.communicate()}"
        assert time.monotonic() < deadline, "no rows written within 120 s"
        time.sleep(0.05)


def test_an_output_folder_removed_mid_run_is_one_line_exit_1(tmp_path):
    path = write(tmp_path, LONG)
    out = tmp_path / "o"
    proc = subprocess.Popen(
        [sys.executable, "-m", "cosim.master", str(path), "--out", str(out), "--quiet", "--no-plots"],
        cwd=REPO,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        _wait_for_rows(proc, out / "long.csv", 1500)
        shutil.rmtree(out)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 1, err  # not 2, the code of a bad scenario
    assert (
        err == f"error: cannot write {out / 'long.csv'}: [Errno 2] No such file or directory; the file was "
        "removed during the run, with the rows written before; summary.json not written: [Errno 2] "
        "No such file or directory\n"
    )


# -- the component to blame --------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def plain_nan_fmu(fmu_dir: Path) -> Path:
    return build(fmu_dir / "plain_nan")


@pytest.mark.fmu
@pytest.mark.parametrize("downstream", ["model", "fmu"])
def test_a_non_finite_output_is_blamed_on_its_component_under_gauss_seidel(
    downstream, tmp_path, plain_nan_fmu, gain_fmu
):
    # the third-party FMU `src` checks nothing; Gauss-Seidel routes its NaN to g at once, and g fails on it
    # (in-process: a non-finite output; as our FMU: "non-finite input u"). `src` is declared last, so an
    # end-of-step check in declaration order would have blamed g.
    gain = {"model": GAIN} if downstream == "model" else {"fmu": str(gain_fmu)}
    data = {
        "components": {"g": gain, "src": {"fmu": str(plain_nan_fmu), "start": {"nan_at": 0.005}}},
        "connections": [["src.y", "g.u"]],
        "time": {"stop": 0.02, "step": H},
        "algorithm": {"kind": "gauss-seidel", "order": ["src", "g"]},
        "recording": {"variables": ["g.y"]},
    }
    from cosim.simulation.master import run_scenario

    outcome = run_scenario(write(tmp_path, data), out=tmp_path / "o", plots=False)
    res = outcome.results["default"]
    assert res.status == "failed" and res.steps == 4, (res.steps, res.error)
    assert res.error.startswith(
        "component 'src' failed at t = 0.005 s: non-finite output y, routed to 'g', which then failed: "
    ), res.error
    data["algorithm"]["kind"] = "jacobi"  # Jacobi checks before it routes: src is blamed by the end-of-step check
    res = run_scenario(write(tmp_path, data, "j"), out=tmp_path / "oj", plots=False).results["default"]
    assert res.error == "component 'src' failed at t = 0.005 s: non-finite output y", res.error


@pytest.mark.fmu
def test_a_missing_binary_names_the_component(tmp_path, plain_nan_fmu):
    import zipfile

    fmu = tmp_path / "NoBinary.fmu"
    with zipfile.ZipFile(plain_nan_fmu) as zi, zipfile.ZipFile(fmu, "w") as zo:
        for info in zi.infolist():
            if not info.filename.startswith("binaries/"):
                zo.writestr(info, zi.read(info))
    data = {"components": {"src": {"fmu": str(fmu)}}, "connections": [], "time": {"stop": 0.01, "step": H}}
    from cosim.simulation.master import run_scenario

    res = run_scenario(write(tmp_path, data), out=tmp_path / "o", plots=False).results["default"]
    assert res.status == "failed"
    assert (
        res.error == f"component 'src' failed at t = 0 s: cannot load {fmu}: Cannot find shared library "
        "binaries/linux64/PlainNan.so."
    ), res.error


@pytest.mark.fmu
def test_an_unknown_variable_and_a_fatal_fmu_not_loaded_again(tmp_path, fmu_dir):
    # in a process of its own: a pythonfmu FMU loaded again after fmi2Fatal crashed the process at exit
    ghost = build_ghost(fmu_dir / "plain_ghost")
    data = {
        "components": {"src": {"fmu": str(ghost)}, "c": {"model": CLOCK}},
        "connections": [],
        "time": {"stop": 0.01, "step": H},
        "variants": {"first": {}, "second": {"c.scale": 2.0}},
        "recording": {"variables": ["src.ghost", "c.t"]},
    }
    path = write(tmp_path, data)
    r = subprocess.run(
        [sys.executable, "-m", "cosim.master", str(path), "--out", str(tmp_path / "o"), "--quiet", "--no-plots"],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 1, (r.returncode, r.stderr)
    lines = r.stderr.splitlines()
    assert len(lines) == 2 and "Traceback" not in r.stderr, r.stderr
    assert lines[0].startswith(
        "error: variant first: component 'src' failed at t = 0 s: getReal(ghost) returned "
        "fatal: the FMU does not know ghost (value reference 999), which its "
        "modelDescription.xml declares; FMU said: "
    ), lines[0]
    assert lines[1] == (
        f"error: variant second: component 'src' failed at t = 0 s: {ghost} is not loaded again: it "
        "returned fmi2Fatal earlier in this process (getReal(ghost) of component 'src' at t = 0 s), "
        "after which FMI allows no further call to it; run it in a new process"
    ), lines[1]
    summary = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert [v["status"] for v in summary["variants"].values()] == ["failed", "failed"]
    for name in ("first", "second"):
        assert read_csv(tmp_path / "o" / f"{name}.csv")["time"].size == 0  # the header is there, no row


# -- SIGHUP ------------------------------------------------------------------------------------------------
def _start(path: Path, out: Path, **kw) -> subprocess.Popen:
    return subprocess.Popen(
        [
            sys.executable,
            "-m",
            "cosim.master",
            str(path),
            "--out",
            str(out),
            "--no-plots",
            *kw.pop("args", ["--quiet"]),
        ],
        cwd=REPO,
        **kw,
    )


def test_sighup_keeps_the_rows_and_the_summary_exit_129(tmp_path):
    out = tmp_path / "o"
    proc = _start(write(tmp_path, LONG), out, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        _wait_for_rows(proc, out / "long.csv", 1500)
        proc.send_signal(signal.SIGHUP)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 129, err
    assert err == "error: hung up (SIGHUP); the rows computed so far are in the CSV files\n"
    n = check_rows(out / "long.csv")
    entry = json.loads((out / "summary.json").read_text())["variants"]["long"]
    assert entry["status"] == "interrupted" and entry["steps"] == n - 1, (entry, n)


def test_sighup_with_the_terminal_gone(tmp_path):
    # stderr on a terminal (the progress bar is drawn) whose other end is then closed: every later write
    # fails with EIO, as after a real hang-up; the run still stops cleanly with its rows and summary
    out = tmp_path / "o"
    master_fd, slave_fd = pty.openpty()
    proc = _start(write(tmp_path, LONG), out, stdin=subprocess.DEVNULL, stdout=slave_fd, stderr=slave_fd, args=[])
    os.close(slave_fd)
    try:
        _wait_for_rows(proc, out / "long.csv", 1500)
        assert select.select([master_fd], [], [], 60)[0], "no progress bar within 60 s"
        assert b"%" in os.read(master_fd, 4096)  # the progress bar
        os.close(master_fd)
        proc.send_signal(signal.SIGHUP)
        proc.wait(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 129
    n = check_rows(out / "long.csv")
    assert json.loads((out / "summary.json").read_text())["variants"]["long"]["steps"] == n - 1


def test_main_restores_the_sighup_handler(tmp_path):
    before = signal.getsignal(signal.SIGHUP)
    assert main([str(write(tmp_path, SHORT)), "--out", str(tmp_path / "o"), "--quiet", "--no-plots"]) == 0
    assert signal.getsignal(signal.SIGHUP) == before


def test_sighup_ignored_under_nohup(tmp_path):
    out = tmp_path / "o"
    proc = _start(
        write(tmp_path, LONG),
        out,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=lambda: signal.signal(signal.SIGHUP, signal.SIG_IGN),
    )
    try:
        _wait_for_rows(proc, out / "long.csv", 1500)
        proc.send_signal(signal.SIGHUP)
        time.sleep(0.5)
        assert proc.poll() is None, "nohup's SIGHUP must not stop the run"
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 143, err


# -- extraction folders ------------------------------------------------------------------------------------
_EXTRACT_AND = textwrap.dedent("""
    import os, signal, sys, time
    from cosim.components.slaves import FmuSlave, process_folder
    s = FmuSlave(sys.argv[1], "src")
    print(process_folder(), flush=True)
    if sys.argv[2] == "kill":
        os.kill(os.getpid(), signal.SIGKILL)
    if sys.argv[2] == "sleep":
        time.sleep(60)
""")


def _extract_in_subprocess(fmu: Path, root: Path, then: str, **kw):
    env = dict(os.environ, ROBOFISH_EXTRACT_DIR=str(root), PYTHONPATH=str(REPO))
    return subprocess.Popen(
        [sys.executable, "-c", _EXTRACT_AND, str(fmu), then], env=env, stdout=subprocess.PIPE, text=True, cwd=REPO, **kw
    )


@pytest.mark.fmu
def test_extraction_folders_are_removed_at_exit_and_after_a_kill_by_the_next_run(tmp_path, plain_nan_fmu):
    from cosim.components.slaves import remove_stale_extractions

    root = tmp_path / "extracted"
    p = _extract_in_subprocess(plain_nan_fmu, root, "exit")
    folder = Path(p.communicate(timeout=60)[0].strip())
    assert p.returncode == 0 and folder.parent == root and not folder.exists()  # removed at a normal exit

    p = _extract_in_subprocess(plain_nan_fmu, root, "kill")
    killed = Path(p.communicate(timeout=60)[0].strip())
    assert p.returncode == -signal.SIGKILL
    assert (killed / "owner.lock").read_text() == f"{p.pid}\n" and any(killed.glob("PlainNan-*/binaries"))

    live = _extract_in_subprocess(plain_nan_fmu, root, "sleep")
    try:
        alive = Path(live.stdout.readline().strip())  # this run removed the killed one's folder when it started
        assert alive.is_dir() and not killed.exists()
        assert remove_stale_extractions(root) == [] and alive.is_dir()  # a live process's folder stays
    finally:
        live.kill()
        live.wait()
    assert remove_stale_extractions(root) == [alive] and not alive.exists()
    assert os.listdir(root) == []
