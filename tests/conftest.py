"""Shared fixtures: FMUs built once per test session into a temporary folder."""

from __future__ import annotations

from pathlib import Path

import pytest

from fmus.build import COMPONENTS, PACKAGE_DIR, build_component

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="session")
def fmu_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("fmus")


@pytest.fixture(scope="session")
def build_fmu(fmu_dir: Path):
    """``build_fmu("plant")`` -> path of a freshly built, validated FMU of our component (cached)."""
    built: dict[str, Path] = {}

    def _build(component: str) -> Path:
        if component not in built:
            built[component] = build_component(PACKAGE_DIR / component, COMPONENTS[component], fmu_dir)
        return built[component]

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
