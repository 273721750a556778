"""Faults of a real cluster during a sweep (``dask scheduler`` and ``dask worker`` processes on loopback): a worker
SIGKILLed in the middle of a point, and the scheduler SIGKILLed mid-sweep (docs/reliability.md)."""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from .conftest import REPO

SWEEP = {
    "axes": {"controller.K2": [8.0, 12.0, 16.0]},
    "variants": ["PM"],
    "time": {"stop": 2.0},
    "events": [],
    "metrics": ["mean_speed", "steps"],
}
pytestmark = pytest.mark.slow  # real scheduler and worker processes, points of 2 s: about 25 s each

ENV = dict(os.environ, PYTHONPATH=os.pathsep.join([str(REPO), os.environ.get("PYTHONPATH", "")]).rstrip(os.pathsep))


def scheduler_address(file: Path, timeout: float = 60.0) -> str:
    """The address a dask scheduler writes into its scheduler file, once the file is whole: the file appears
    before its contents do, and a read in between finds it empty (seen on a loaded machine)."""
    deadline = time.monotonic() + timeout
    while True:
        try:
            return json.loads(file.read_text())["address"]
        except (OSError, ValueError, KeyError):
            if time.monotonic() > deadline:
                raise
            time.sleep(0.1)


class Cluster:
    """A scheduler on a free loopback port and ``n`` one-thread workers without nannies, all separate processes."""

    def __init__(self, folder: Path, n: int):
        folder.mkdir(parents=True, exist_ok=True)
        file = folder / "scheduler.json"
        quiet = {"cwd": folder, "env": ENV, "stdout": subprocess.DEVNULL, "stderr": subprocess.DEVNULL}
        self.scheduler = subprocess.Popen(
            [sys.executable, "-m", "dask", "scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard"]
            + ["--scheduler-file", str(file)],
            **quiet,
        )
        self.workers = [
            subprocess.Popen(
                [sys.executable, "-m", "dask", "worker", "--scheduler-file", str(file), "--host", "127.0.0.1"]
                + ["--nthreads", "1", "--no-nanny", "--no-dashboard"],
                **quiet,
            )
            for _ in range(n)
        ]
        self.address = scheduler_address(file)
        from dask.distributed import Client

        with Client(self.address, timeout=30) as client:
            client.wait_for_workers(n, timeout=60)

    def stop(self) -> None:
        for p in self.workers + [self.scheduler]:  # the workers first: without a scheduler they keep trying
            if p.poll() is None:
                p.kill()
            p.wait()


def _sweep(path: Path, out: Path, address: str) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "cosim.sweep", str(path), "--out", str(out), "--scheduler", address, "--no-plots"],
        cwd=path.parent,
        env=ENV,
        stderr=subprocess.PIPE,
        text=True,
    )


def _rows(out: Path) -> list[dict]:
    with open(out / "results.csv", newline="", encoding="utf-8") as f:
        return list(csv.DictReader(f))


def _wait(condition, seconds: float, what: str) -> None:
    deadline = time.monotonic() + seconds
    while not condition():
        if time.monotonic() > deadline:
            pytest.fail(f"timed out waiting for {what}")
        time.sleep(0.05)


def test_a_worker_killed_in_the_middle_of_a_point_loses_and_duplicates_nothing(write_sweep, tmp_path):
    from dask.distributed import Client

    cluster = Cluster(tmp_path / "cluster", 2)
    path, out = write_sweep(SWEEP), tmp_path / "o"
    try:
        with Client(cluster.address, timeout=30) as client:
            pids = client.run(os.getpid)  # worker address -> its process
            proc = _sweep(path, out, cluster.address)
            busy: list[str] = []

            def a_point_runs() -> bool:
                busy[:] = [w for w, keys in client.processing().items() if keys]
                return bool(busy)

            _wait(a_point_runs, 120, "a point to start")
            time.sleep(0.5)  # well inside the point: a run of 2 s, about 0.5 s of set-up
            os.kill(pids[busy[0]], signal.SIGKILL)
            _, err = proc.communicate(timeout=300)
        assert proc.returncode == 0, err
        rows = _rows(out)
        # every point once, each ran to its end (on the surviving worker), none lost or run twice into the table
        assert sorted(r["controller.K2"] for r in rows) == ["12.0", "16.0", "8.0"], rows
        assert {r["status"] for r in rows} == {"ok"} and {r["steps"] for r in rows} == {"400"}
        assert len({r["point"] for r in rows}) == 3 and len(list((out / "points").glob("*.json"))) == 3
    finally:
        cluster.stop()


def test_the_scheduler_killed_mid_sweep_is_exit_1_the_finished_points_kept_and_a_new_cluster_resumes(
    write_sweep, tmp_path
):
    cluster = Cluster(tmp_path / "first", 1)
    path, out = write_sweep(SWEEP), tmp_path / "o"
    try:
        proc = _sweep(path, out, cluster.address)
        _wait(lambda: list((out / "points").glob("*.json")), 180, "the first point")
        cluster.scheduler.kill()
        _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        cluster.stop()
    assert proc.returncode == 1, err
    assert "Traceback" not in err
    line = err.strip().splitlines()[-1]
    assert line.startswith(f"error: the scheduler {cluster.address} was lost during the sweep ("), err
    assert line.endswith("run the same command (on a new cluster) to resume"), err
    kept = sorted(p.name for p in (out / "points").glob("*.json"))
    assert 1 <= len(kept) < 3
    for p in (out / "points").glob("*.json"):
        assert json.loads(p.read_text())["status"] == "ok"  # no point recorded as failed by the lost cluster
    assert len(_rows(out)) == len(kept)

    again = Cluster(tmp_path / "second", 1)
    try:
        proc = _sweep(path, out, again.address)
        _, err = proc.communicate(timeout=300)
    finally:
        again.stop()
    assert proc.returncode == 0, err
    assert f"({3 - len(kept)} run now, {len(kept)} from an earlier run)" in err, err
    rows = _rows(out)
    assert sorted(r["controller.K2"] for r in rows) == ["12.0", "16.0", "8.0"] and {r["status"] for r in rows} == {"ok"}
