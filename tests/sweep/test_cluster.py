"""The sweep on a real dask cluster (the ``dask scheduler`` and ``dask worker`` command lines on loopback) gives
exactly the numbers of the same sweep run serially in this process."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from cosim.studies.sweep import main

from .conftest import REPO
from .test_cluster_faults import scheduler_address

SWEEP = {
    "axes": {"controller.K2": [8.0, 12.0, 16.0, 24.0]},
    "variants": ["PM"],
    "time": {"stop": 3.0},
    "events": [],
    "metrics": ["mean_speed", "mean_frequency", "M1_amplitude", "M2_amplitude", "efficiency_positive", "steps"],
}


@pytest.fixture
def cluster(tmp_path: Path):
    """A scheduler on a free loopback port and two one-thread workers, all separate processes; its address."""
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(REPO), os.environ.get("PYTHONPATH", "")]).rstrip(os.pathsep))
    file = tmp_path / "scheduler.json"
    procs = []
    try:
        procs.append(
            subprocess.Popen(
                [
                    sys.executable,
                    "-m",
                    "dask",
                    "scheduler",
                    "--host",
                    "127.0.0.1",
                    "--port",
                    "0",
                    "--no-dashboard",
                    "--scheduler-file",
                    str(file),
                ],
                cwd=tmp_path,
                env=env,
                stdout=subprocess.DEVNULL,
                stderr=subprocess.DEVNULL,
            )
        )
        for _ in range(2):
            procs.append(
                subprocess.Popen(
                    [
                        sys.executable,
                        "-m",
                        "dask",
                        "worker",
                        "--scheduler-file",
                        str(file),
                        "--host",
                        "127.0.0.1",
                        "--nthreads",
                        "1",
                        "--no-nanny",  # one process per worker: nothing left behind when it is stopped
                        "--no-dashboard",
                    ],
                    cwd=tmp_path,
                    env=env,
                    stdout=subprocess.DEVNULL,
                    stderr=subprocess.DEVNULL,
                )
            )
        address = scheduler_address(file)
        from dask.distributed import Client

        with Client(address, timeout=30) as client:
            client.wait_for_workers(2, timeout=60)
            assert len(client.scheduler_info()["workers"]) == 2
        yield address
    finally:  # the workers first, each ended before the scheduler is: a worker whose scheduler is gone keeps
        # trying to reach it (and one stopped with it took the whole 10 s before it was killed)
        for p in procs[::-1]:
            p.terminate()
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()


@pytest.mark.slow
def test_scheduler_gives_the_serial_numbers(cluster, write_sweep, tmp_path):
    path = write_sweep(SWEEP)
    assert main([str(path), "--out", str(tmp_path / "dist"), "--scheduler", cluster, "--quiet", "--no-plots"]) == 0
    assert main([str(path), "--out", str(tmp_path / "serial"), "--serial", "--quiet", "--no-plots"]) == 0
    dist = (tmp_path / "dist" / "results.csv").read_text()
    serial = (tmp_path / "serial" / "results.csv").read_text()
    assert dist == serial  # every digit: the same code on the same inputs, wherever it runs
    lines = serial.splitlines()
    assert len(lines) == 5 and lines[0].startswith("point,controller.K2,variant,segment,v_ref,mean_speed")
    assert all(",ok," in line for line in lines[1:])
    assert len({line.split(",")[5] for line in lines[1:]}) == 4  # K2 changes the speed: not one run four times


@pytest.mark.slow
def test_local_cluster_gives_the_serial_numbers(write_sweep, tmp_path):
    from cosim.studies.sweep import run_sweep

    path = write_sweep({**SWEEP, "axes": {"controller.K2": [8.0, 24.0]}})
    local = run_sweep(path, out=tmp_path / "local", workers=2, plots=False)
    serial = run_sweep(path, out=tmp_path / "serial", serial=True, plots=False)
    assert (local.total, local.ran, local.failed) == (2, 2, 0)
    assert local.rows == serial.rows and local.rows[0]["mean_speed"] != local.rows[1]["mean_speed"]


@pytest.mark.slow
def test_ctrl_c_stops_the_local_cluster_quietly(write_sweep, tmp_path):
    # Ctrl-C at a terminal reaches the whole process group: the workers too
    path = write_sweep({**SWEEP, "time": {"stop": 6.0}, "axes": {"controller.K2": [8.0, 12.0, 16.0, 24.0]}})
    out = tmp_path / "o"
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(REPO), os.environ.get("PYTHONPATH", "")]).rstrip(os.pathsep))
    proc = subprocess.Popen(
        [sys.executable, "-m", "cosim.sweep", str(path), "--out", str(out), "--workers", "2", "--no-plots"],
        cwd=tmp_path,
        env=env,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),  # as at a terminal, even from a background job
    )
    try:
        deadline = time.monotonic() + 120
        while not list((out / "points").glob("*.json")) and time.monotonic() < deadline:
            time.sleep(0.05)
        os.killpg(proc.pid, signal.SIGINT)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    assert proc.returncode == 130, err
    assert "Traceback" not in err and err.strip().endswith("run the same command to resume"), err
    assert 1 <= len(list((out / "points").glob("*.json"))) < 4
