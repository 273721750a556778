"""The FMUs are the ground floor: nothing under ``fmus/`` imports the master, no component imports another.

Read from the syntax trees (every ``import`` and ``from ... import``, also those inside functions), so a lazy
import in a function body counts as much as one at the top of a module.
"""

from __future__ import annotations

import ast
import zipfile
from pathlib import Path

import pytest

from fmus import COMPONENTS

FMUS = Path(__file__).resolve().parents[2] / "fmus"


def _imports(path: Path, source: str | None = None) -> list[tuple[int, str]]:
    """``(line, absolute module name)`` of every import in ``path`` (relative ones resolved against ``fmus``)."""
    package = path.relative_to(FMUS.parent).with_suffix("").parts[:-1]
    found = []
    for node in ast.walk(ast.parse(path.read_text() if source is None else source, str(path))):
        if isinstance(node, ast.Import):
            found += [(node.lineno, alias.name) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = list(package[: len(package) - node.level + 1]) if node.level else []
            module = ".".join([*base, *([node.module] if node.module else [])])
            # ``from .. import plant`` imports a package, as ``import fmus.plant`` would
            found += [(node.lineno, module)] + [
                (node.lineno, f"{module}.{a.name}") for a in node.names if not node.module
            ]
    return found


def _modules():
    return sorted(FMUS.rglob("*.py"))


def test_the_import_reader_sees_absolute_relative_and_lazy_imports():
    source = (
        "import cosim.run\n"
        "def f():\n    from ..plant.model import X\n    from cosim import master\n    from .. import plant\n"
    )
    found = [m for _, m in _imports(FMUS / "controller" / "probe.py", source)]
    assert found == ["cosim.run", "fmus.plant.model", "cosim", "fmus", "fmus.plant"]


def test_no_module_under_fmus_imports_the_master():
    offending = [
        f"{path.relative_to(FMUS.parent)}:{line}: {module}"
        for path in _modules()
        for line, module in _imports(path)
        if module == "cosim" or module.startswith("cosim.")
    ]
    assert offending == []


@pytest.mark.parametrize("component", list(COMPONENTS))
def test_a_component_imports_only_its_own_folder_and_the_framework(component):
    others = tuple(f"fmus.{c}" for c in COMPONENTS if c != component)
    offending = [
        f"{path.relative_to(FMUS.parent)}:{line}: {module}"
        for path in sorted((FMUS / component).rglob("*.py"))
        for line, module in _imports(path)
        if module in others or module.startswith(tuple(f"{o}." for o in others))
    ]
    assert offending == []


@pytest.mark.fmu
@pytest.mark.parametrize("component", list(COMPONENTS))
def test_each_fmu_ships_its_own_package_and_the_framework_only(build_fmu, component):
    package = f"resources/robofish_{component}/"
    with zipfile.ZipFile(build_fmu(component)) as z:
        ours = [n for n in z.namelist() if n.startswith(package)]
    folders = {n[len(package) :].split("/")[0] for n in ours if "/" in n[len(package) :]}
    assert folders == {"common", component}, folders
    assert f"{package}common/geometry.py" in ours
