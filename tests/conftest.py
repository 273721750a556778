"""Shared fixtures: our FMUs built once per test run, shared by the xdist workers; each worker's own FMU folder.

The suite runs on three worker processes (``-n 3`` in pyproject's addopts; ``-n 0`` runs it in one). A
session-scoped fixture runs once per worker, so our three FMUs are built under a file lock into one folder
of the run that every worker sees (named by the sources' digest), and copied into each worker's own
``fmu_dir``: the tests that build their fakes there or hand it to the master never share a file.
"""

from __future__ import annotations

import contextlib
import fcntl
import hashlib
import os
import shutil
from pathlib import Path

import pytest

from fmus.build import COMPONENTS, PACKAGE_DIR, build_component, fmu_path, is_stale, source_digest

REPO = Path(__file__).resolve().parents[1]


def _run_folder(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A folder of this test run that every xdist worker sees (the workers' base folders are inside the
    run's); without xdist, the session's own base folder."""
    base = tmp_path_factory.getbasetemp()
    return base.parent if os.environ.get("PYTEST_XDIST_WORKER") else base


@contextlib.contextmanager
def _locked(path: Path):
    """An exclusive lock on ``path`` (created) across processes, released on the way out."""
    with open(path, "a") as f:
        fcntl.flock(f, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(f, fcntl.LOCK_UN)


def shared_fmus(root: Path) -> Path:
    """Our FMUs built once into ``root/fmus-<digest>`` by whichever process comes first; the others wait for
    the lock and find them built (the same staleness check as the master's)."""
    digest = hashlib.sha256("".join(source_digest(PACKAGE_DIR / c) for c in COMPONENTS).encode()).hexdigest()
    folder = root / f"fmus-{digest[:16]}"
    with _locked(root / f"fmus-{digest[:16]}.lock"):
        for component, name in COMPONENTS.items():
            if is_stale(PACKAGE_DIR / component, fmu_path(component, folder)):
                build_component(PACKAGE_DIR / component, name, folder)
    return folder


@pytest.fixture(scope="session")
def fmu_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """This worker's FMU folder: our three FMUs (copied from the run's shared build), and room for fakes."""
    own = tmp_path_factory.mktemp("fmus")
    shared = shared_fmus(_run_folder(tmp_path_factory))
    for component in COMPONENTS:
        shutil.copy2(fmu_path(component, shared), fmu_path(component, own))
    return own


@pytest.fixture(scope="session")
def build_fmu(fmu_dir: Path):
    """``build_fmu("plant")`` -> path of our component's validated FMU, built for this test run."""

    checked: set[str] = set()

    def _build(component: str) -> Path:
        path = fmu_path(component, fmu_dir)
        if component not in checked and is_stale(PACKAGE_DIR / component, path):
            build_component(PACKAGE_DIR / component, COMPONENTS[component], fmu_dir)
        checked.add(component)
        return path

    return _build


@pytest.fixture(scope="session")
def gain_fmu(fmu_dir: Path) -> Path:
    """The test fake ``tests/fakes/gain`` built as an FMU."""
    return build_component(REPO / "tests" / "fakes" / "gain", "Gain", fmu_dir / "fakes", package="robofish_fake_gain")


@pytest.fixture(scope="session")
def uniform_c_fmu(build_fmu, fmu_dir: Path) -> Path:
    """``tests/fakes/uniform_c``: a C FMU with the uniform flow field's interface, compiled with gcc."""
    from tests.fakes.uniform_c.build import build

    return build(build_fmu("flowfield"), fmu_dir / "fakes")


def pytest_configure(config: pytest.Config) -> None:
    """The suite's subprocesses start as from a terminal: SIGINT and SIGHUP not ignored. A runner that starts
    the suite as a background job or under nohup leaves them ignored, its children inherit that, and the master
    keeps an ignored SIGINT or SIGHUP by design (cosim.console.cli.stop_on_signals), so the tests that send
    them would see no effect."""
    import signal

    if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
        signal.signal(signal.SIGINT, signal.default_int_handler)
    if signal.getsignal(signal.SIGHUP) is signal.SIG_IGN:
        signal.signal(signal.SIGHUP, signal.SIG_DFL)


#: The suite's longest tests (a minute or so each on a quiet machine: whole studies on reduced grids, the README's
#: commands in a fresh copy), run first: the workers take the first tests one each, so these start at once and the
#: others fill the time around them, instead of one of them starting last and holding the run's end.
LONGEST_FIRST = (
    "tests/study/test_study_reactive.py::test_reduced_reactive_run_reproduces_the_committed_points",
    "tests/test_readme.py::test_every_readme_command_runs_in_a_fresh_copy_and_leaves_git_status_clean",
    "tests/study/test_study.py::test_reduced_run_reproduces_the_committed_points",
)


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Move :data:`LONGEST_FIRST` to the front, in its order; the rest keep theirs."""
    rank = {nodeid: k for k, nodeid in enumerate(LONGEST_FIRST)}
    items.sort(key=lambda item: rank.get(item.nodeid, len(rank)))
