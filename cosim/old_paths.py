"""The flat layout's module paths: imports kept for one release, `python -m` commands for good (docs/layout.md).

``import cosim.algorithm`` gives the module :mod:`cosim.stepping.algorithm` itself (the same object, so a
monkeypatch through either name is seen through both), and ``python -m cosim.master`` runs
:func:`cosim.simulation.master.main`. No file stands at an old path: a finder first in ``sys.meta_path`` answers
for the names of :data:`OLD_PATHS` alone (first, so that no other finder, an editable install's, answers for them).
"""

from __future__ import annotations

import importlib
import importlib.abc
import importlib.machinery
import sys
from types import CodeType, ModuleType

#: The sub-package each module of the flat layout moved into (bottom layer first, as in cosim/__init__.py).
_MOVED = {
    "components": ("archive", "slaves", "slaves3", "watchdog", "worker"),
    "inputs": ("rules", "scenario"),
    "stepping": ("folder_lock", "recorder", "algorithm"),
    "analysis": ("report", "metrics", "streamed", "plots"),
    "console": ("cli",),
    "interop": ("ssp", "container", "engines"),
    "simulation": ("system", "run", "master"),
    "studies": ("codekey", "sweep_guards", "sweep", "sweep_plots", "study_plots", "study", "gait_map"),
    "tools": ("animate", "bench", "robot_table", "doc_tables"),
}
#: Old module path -> new module path.
OLD_PATHS = {f"cosim.{name}": f"cosim.{package}.{name}" for package, names in _MOVED.items() for name in names}


class _Alias(importlib.abc.Loader):
    """Loads an old path as the module at its new path; runs the new module's ``main`` under ``python -m``."""

    def __init__(self, new: str) -> None:
        self.new = new
        self._spec: importlib.machinery.ModuleSpec | None = None

    def create_module(self, spec: importlib.machinery.ModuleSpec) -> ModuleType:
        module = importlib.import_module(self.new)
        self._spec = module.__spec__
        return module

    def exec_module(self, module: ModuleType) -> None:
        module.__spec__ = self._spec  # the import system set the old path's spec on it: the module keeps its own

    def get_code(self, fullname: str) -> CodeType:  # what runpy executes for python -m OLD
        return compile(f"import sys\nfrom {self.new} import main\nsys.exit(main())\n", f"<{self.new}>", "exec")


class _Finder(importlib.abc.MetaPathFinder):
    def find_spec(
        self, fullname: str, path: object = None, target: object = None
    ) -> importlib.machinery.ModuleSpec | None:
        new = OLD_PATHS.get(fullname)
        return None if new is None else importlib.machinery.ModuleSpec(fullname, _Alias(new))


def install() -> None:
    """Answer for the old paths from now on (once per process)."""
    if not any(isinstance(finder, _Finder) for finder in sys.meta_path):
        sys.meta_path.insert(0, _Finder())
