"""The master's layers: every import inside cosim/ runs down the layer order, and no circle ties its sub-packages.

Every import is read from the source (``ast``): those at the top of a module, those inside a function (lazy)
and those under ``TYPE_CHECKING`` alike, since each is a dependency of the code that holds it.
"""

from __future__ import annotations

import ast
import shutil
from pathlib import Path

from cosim.old_paths import OLD_PATHS

COSIM = Path(__file__).resolve().parents[2] / "cosim"
#: The sub-packages of cosim, ground first: each imports only itself and those before it (cosim/__init__.py).
LAYERS = ("components", "inputs", "stepping", "analysis", "console", "interop", "simulation", "studies", "tools")
#: The only modules beside the sub-packages: the package itself, ``python -m cosim`` and the old paths.
ROOT_MODULES = ("__init__.py", "__main__.py", "old_paths.py")


def _imports(path: Path, root: Path, modules: bool = False) -> list[tuple[int, str]]:
    """(line, absolute name) of every name that ``path`` imports from ``cosim``; with ``modules``, of the module
    each ``import`` or ``from ... import`` statement names instead."""
    parts = list(path.relative_to(root.parent).with_suffix("").parts)
    package = parts if path.name == "__init__.py" else parts[:-1]
    found = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            found += [(node.lineno, alias.name) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = ".".join(package[: len(package) - node.level + 1]) if node.level else ""
            module = ".".join(filter(None, (base, node.module)))
            found += [(node.lineno, module if modules else f"{module}.{alias.name}") for alias in node.names]
    return [(line, name) for line, name in found if name == "cosim" or name.startswith("cosim.")]


def _package_of(name: str, root: Path) -> str | None:
    """The sub-package an imported name lies in; None for the package ``cosim`` itself or a module at its root."""
    parts = name.split(".")
    return parts[1] if len(parts) > 1 and (root / parts[1] / "__init__.py").is_file() else None


def package_imports(root: Path = COSIM) -> dict[tuple[str, str], list[str]]:
    """(importing sub-package, imported sub-package) -> where (``file:line name``), between distinct ones.

    A module inside a sub-package that imports the root of :mod:`cosim` (an old flat path, ``cosim.old_paths``)
    is listed under the imported name ``"cosim"``.
    """
    found: dict[tuple[str, str], list[str]] = {}
    for path in sorted(root.glob("*/*.py")):
        here = path.parent.name
        for line, name in _imports(path, root):
            there = _package_of(name, root) or "cosim"
            if there != here:
                found.setdefault((here, there), []).append(f"{path.relative_to(root.parent)}:{line} {name}")
    return found


def upward_imports(root: Path = COSIM) -> list[str]:
    """Every import from a sub-package to one later in :data:`LAYERS` (or to the root of ``cosim``)."""
    rank = {name: i for i, name in enumerate(LAYERS)}
    return [
        where
        for (here, there), places in package_imports(root).items()
        if rank.get(there, len(LAYERS)) > rank.get(here, -1)
        for where in places
    ]


def circles(root: Path = COSIM) -> list[list[str]]:
    """Every circle of imports between sub-packages, each as the packages around it (a depth-first search)."""
    edges: dict[str, set[str]] = {}
    for here, there in package_imports(root):
        edges.setdefault(here, set()).add(there)
    found, done = [], set()

    def visit(node: str, path: list[str]) -> None:
        for nxt in sorted(edges.get(node, ())):
            if nxt in path:
                circle = path[path.index(nxt) :]
                if frozenset(circle) not in done:
                    done.add(frozenset(circle))
                    found.append(circle + [nxt])
            else:
                visit(nxt, path + [nxt])

    for start in sorted(edges):
        visit(start, [start])
    return found


def test_every_module_of_the_master_is_in_a_layer():
    packages = sorted(p.name for p in COSIM.iterdir() if (p / "__init__.py").is_file())
    assert packages == sorted(LAYERS)
    assert sorted(p.name for p in COSIM.glob("*.py")) == sorted(ROOT_MODULES)
    assert [p for p in COSIM.glob("*/*/*.py")] == []  # one level of sub-packages


def test_every_import_runs_down_the_layers():
    assert upward_imports() == []


def test_no_circle_between_sub_packages():
    assert circles() == []


def test_inside_the_master_nothing_imports_an_old_path():
    old = [
        f"{path.relative_to(COSIM.parent)}:{line} {name}"
        for path in sorted(COSIM.rglob("*.py"))
        if path.name != "old_paths.py"
        for line, name in _imports(path, COSIM)
        if any(name == o or name.startswith(o + ".") for o in OLD_PATHS)
    ]
    assert old == []


def test_every_import_inside_the_master_names_a_module_of_the_tree():
    """A flat-layout import left in a moved module (``from .scenario import`` in cosim/tools/) fails here."""
    missing = [
        f"{path.relative_to(COSIM.parent)}:{line} {name}"
        for path in sorted(COSIM.rglob("*.py"))
        for line, name in _imports(path, COSIM, modules=True)
        if name not in OLD_PATHS
        and not (COSIM.parent / (name.replace(".", "/") + ".py")).is_file()
        and not (COSIM.parent / name.replace(".", "/") / "__init__.py").is_file()
    ]
    assert missing == []


def test_an_upward_import_and_the_circle_it_closes_are_found(tmp_path):
    """The check can fail: a lazy import from the ground floor up to the tools, in a copy of the tree."""
    root = tmp_path / "cosim"
    shutil.copytree(COSIM, root, ignore=shutil.ignore_patterns("__pycache__"))
    assert upward_imports(root) == [] and circles(root) == []
    with open(root / "components" / "slaves.py", "a", encoding="utf-8") as f:
        f.write("\n\ndef _up():\n    from ..tools import bench\n\n    return bench\n")
    (up,) = upward_imports(root)
    assert up.startswith("cosim/components/slaves.py:") and up.endswith(" cosim.tools.bench")
    assert ["components", "tools", "components"] in circles(root)
