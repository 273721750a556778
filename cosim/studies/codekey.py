"""What computes a result, as one digest: the key a cached result is valid under.

A sweep point's id covers its scenario content and this key (:func:`code_key`), so a point computed by other
code (a changed model, gait table, integrator or metric) has another id and runs again, and an unchanged one
resumes. The key is made of what the numbers depend on and nothing of the machine:

- this package's version (pyproject.toml);
- per component of the scenario: for ours, the source digest the build records in the FMU
  (:func:`fmus.build.source_digest`: the component's files and data tables, the shared framework, the build
  script, the pythonfmu version); for another FMU, the SHA-256 of its file; for a pure model named by
  ``"model"``, the SHA-256 of its module's source;
- the SHA-256 of every file a start value names (a recorded flow field, a gait table given as a path), found
  relative to the scenario's folder;
- the sources of the parts of :mod:`cosim` that compute: loading and merging the scenario, the stepping, the
  recording, the metrics (:data:`COMPUTING`), not the printing, the figures or the command lines.

The key is computed in the process that plans the sweep, so workers need not agree on paths.
"""

from __future__ import annotations

import hashlib
import importlib.util
import json
from functools import lru_cache
from pathlib import Path
from typing import Any

from fmus import COMPONENTS

COSIM_DIR = Path(__file__).resolve().parents[1]
#: The modules of :mod:`cosim` whose code changes the numbers of a run (paths relative to ``cosim/``).
COMPUTING = (
    "stepping/algorithm.py",
    "analysis/metrics.py",
    "stepping/recorder.py",
    "simulation/run.py",
    "inputs/scenario.py",
    "components/slaves.py",
    "analysis/streamed.py",
    "simulation/system.py",
)


def _sha256_file(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


@lru_cache(maxsize=None)
def _cached_file_digest(path: str, mtime_ns: int, size: int) -> str:
    return _sha256_file(Path(path))


def file_digest(path: Path) -> str:
    """SHA-256 of a file, cached per path, modification time and size."""
    st = Path(path).stat()
    return _cached_file_digest(str(Path(path).resolve()), st.st_mtime_ns, st.st_size)


def cosim_digest() -> str:
    """SHA-256 over the sources of :data:`COMPUTING`, by name."""
    h = hashlib.sha256()
    for name in COMPUTING:
        h.update(name.encode())
        h.update(file_digest(COSIM_DIR / name).encode())
    return h.hexdigest()


def _ours(name: str, memo: dict) -> str:
    from fmus.build import PACKAGE_DIR, source_digest

    if name not in memo:
        memo[name] = "source:" + source_digest(PACKAGE_DIR / name)
    return memo[name]


def _component_digest(spec: Any, folder: Path, memo: dict) -> str | None:
    if not isinstance(spec, dict):
        return None
    fmu, model = spec.get("fmu"), spec.get("model")
    if isinstance(fmu, str) and fmu in COMPONENTS:
        return _ours(fmu, memo)
    if isinstance(fmu, str):
        path = folder / fmu  # an absolute path stays itself
        return "fmu:" + file_digest(path) if path.is_file() else None
    if isinstance(model, str):
        module = model.partition(":")[0]
        parts = module.split(".")
        if len(parts) == 3 and parts[0] == "fmus" and parts[1] in COMPONENTS:  # our model: what the FMU is built of
            return _ours(parts[1], memo)
        try:
            found = importlib.util.find_spec(module)
        except (ImportError, ValueError):
            found = None
        if found is not None and found.origin and Path(found.origin).is_file():
            return "model:" + file_digest(Path(found.origin))
    return None


def _named_files(data: dict, folder: Path) -> dict[str, str]:
    """``{value: sha256}`` of every string start value (components' and variants') naming a file."""
    values: list[Any] = []
    for spec in (data.get("components") or {}).values():
        if isinstance(spec, dict) and isinstance(spec.get("start"), dict):
            values += list(spec["start"].values())
    for overrides in (data.get("variants") or {}).values():
        if isinstance(overrides, dict):
            values += list(overrides.values())
    found = {}
    for v in values:
        if isinstance(v, str) and ("/" in v or "." in v) and len(v) < 4096:
            path = folder / v
            try:
                if path.is_file():
                    found[v] = file_digest(path)
            except OSError:
                pass
    return found


def code_key(data: dict, folder: Path, memo: dict | None = None) -> dict[str, Any]:
    """What computes the results of a scenario's content ``data`` whose relative paths start at ``folder``.

    ``memo`` (a dict kept across calls) holds our components' source digests, so that planning many points
    reads the sources once.

    Returns
    -------
    dict
        ``{"key": <16 hex digits>, "version": <package version>, "parts": {...}}``: ``parts`` the digests the
        key is made of (per component, the named files, ``cosim``), ``key`` the first 16 hex digits of the
        SHA-256 of ``version`` and ``parts`` as canonical JSON.
    """
    from ..analysis.report import package_version

    components = data.get("components") or {}
    parts = {
        "components": {
            name: _component_digest(spec, folder, memo if memo is not None else {})
            for name, spec in sorted(components.items())
        },
        "files": _named_files(data, folder),
        "cosim": cosim_digest(),
    }
    version = package_version()
    text = json.dumps({"version": version, "parts": parts}, sort_keys=True, separators=(",", ":"))
    return {"key": hashlib.sha256(text.encode()).hexdigest()[:16], "version": version, "parts": parts}
