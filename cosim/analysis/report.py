"""What a run shows and leaves behind besides its CSV files: the progress bar, the comparison table, summary.json.

``summary.json`` is written whole or not at all (:func:`write_json`), with every value made JSON-ready by
:func:`jsonable` (the one sanitiser: numpy types to Python ones, non-finite floats to null), and carries the
run's :func:`provenance`: what was run, from which sources, with which libraries (docs/master.md).
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import platform
import subprocess
import time
from importlib import metadata
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from ..stepping.recorder import RecordingError, os_reason

#: Version of the layout of ``summary.json``; raised when a key is renamed, removed or changes its meaning.
SCHEMA_VERSION = 1

#: The distribution this package is installed as (pyproject.toml).
DISTRIBUTION = "robofish-cosim"

_REPO = Path(__file__).resolve().parents[2]


class Progress:
    """A one-line progress bar on a terminal (``\\r`` redraws); nothing on a pipe or file."""

    def __init__(self, label: str, stream: TextIO, width: int = 30):
        self.label, self.stream, self.width = label, stream, width
        self.t0 = time.perf_counter()

    def __call__(self, n: int, total: int) -> None:
        if self.stream is None:
            return
        frac = n / total
        filled = int(round(frac * self.width))
        elapsed = time.perf_counter() - self.t0
        eta = elapsed / frac * (1 - frac) if frac > 0 else 0.0
        self._put(
            f"\r{self.label:>10} [{'#' * filled}{'.' * (self.width - filled)}] {100 * frac:5.1f} %  "
            f"{elapsed:6.1f} s, {eta:5.1f} s left "
        )

    def done(self) -> None:
        if self.stream is not None:
            self._put("\n")

    def _put(self, text: str) -> None:
        try:
            self.stream.write(text)
            self.stream.flush()
        except OSError:  # the terminal is gone (closed: SIGHUP follows): the run goes on without a bar
            self.stream = None


_TABLE_ROWS = (
    ("mean_speed", "mean speed [m/s]", "{:.4f}"),
    ("speed_error", "speed error [%]", "{:+.2%}"),
    ("rise_time", "rise time [s]", "{:.2f}"),
    ("overshoot", "overshoot [%]", "{:.1%}"),
    ("settling_time", "settling time [s]", "{:.2f}"),
    ("mean_frequency", "tail-beat frequency [Hz]", "{:.3f}"),
    ("phase_lag_joint1_deg", "joint-1 lag [deg]", "{:.1f}"),
    ("amplitude_ratio_joint1", "joint-1 amplitude / reference", "{:.2f}"),
    ("M1_amplitude", "M1 amplitude [N.m]", "{:.3f}"),
    ("M2_amplitude", "M2 amplitude [N.m]", "{:.3f}"),
    ("efficiency_printed", "efficiency as printed [%]", "{:.2%}"),
    ("efficiency_positive", "efficiency, positive power [%]", "{:.2%}"),
    ("efficiency_mean_product_positive", "  mean thrust x mean speed [%]", "{:.2%}"),
    ("positive_joint_power", "positive joint power [W]", "{:.3f}"),
    ("mean_thrust_x_mean_speed", "mean thrust x mean speed [W]", "{:.4f}"),
    ("eta_tow", "tow-power efficiency [%]", "{:.2%}"),
    ("settled_at", "speed settled at [s]", "{:.2f}"),
)


#: The step-response rows that mean nothing when the speed never settled after the step (a Karman street swings
#: the beat-averaged speed by +-30-45 %: an "overshoot" of 250 % is the swing), marked ``-*`` with the reason.
_STEP_ROWS = ("rise_time", "overshoot")
_NOT_A_STEP = (
    "    -*: not a step response: the beat-averaged speed never stays within 5 % of the step (docs/metrics.md)"
)


def _fmt(fmt: str, v: Any) -> str:
    if v is None:
        return "-"
    s = fmt.format(v)
    return s.replace("%", "") if fmt.endswith("%}") else s


def comparison_table(summary: dict[str, Any]) -> str:
    """A plain-text table: one column per variant, rows per segment and metric, then run statistics."""
    names = list(summary["variants"])
    rows: list[list[str]] = []
    segs = summary.get("segments") or []
    for i, seg in enumerate(segs):
        rows.append(
            [f"segment {i + 1}: {seg['start']:g}-{seg['stop']:g} s, v_ref = {seg['v_ref']:g} m/s"] + [""] * len(names)
        )
        marked = False
        for key, label, fmt in _TABLE_ROWS:
            vals = []
            for n in names:
                m = summary["variants"][n].get("metrics") or {}
                ms = m.get("segments") or []
                x = ms[i] if i < len(ms) else {}
                if key in _STEP_ROWS and x.get(key) is not None and x.get("settling_time") is None:
                    vals.append("-*")  # in summary.json still, with what it measures there
                    marked = True
                else:
                    vals.append(_fmt(fmt, x.get(key)) if x else "-")
            rows.append(["  " + label] + vals)
            if key == "settling_time" and marked:
                rows.append([_NOT_A_STEP])  # a note, not a row of the columns
    rows.append(["status"] + [summary["variants"][n]["status"] for n in names])
    rows.append(["steps"] + [str(summary["variants"][n]["steps"]) for n in names])
    rows.append(["wall time [s]"] + [f"{summary['variants'][n]['wall_time_s']:.2f}" for n in names])
    rows.append(["us per macro step"] + [f"{summary['variants'][n]['us_per_step']:.1f}" for n in names])
    header = [""] + names
    widths = [max(len(r[j]) for r in rows + [header] if len(r) > 1) for j in range(len(header))]

    def line(r: list[str]) -> str:
        if len(r) == 1:  # a note: as it is
            return r[0]
        return "  ".join(c.ljust(widths[0]) if j == 0 else c.rjust(widths[j]) for j, c in enumerate(r))

    return "\n".join([line(header), "  ".join("-" * w for w in widths)] + [line(r) for r in rows])


def write_summary(out_dir: Path, summary: dict[str, Any]) -> None:
    """Write ``<out_dir>/summary.json``; a failure is a :class:`~cosim.stepping.recorder.RecordingError` naming the
    file."""
    try:
        write_json(out_dir / "summary.json", summary)
    except OSError as exc:
        raise RecordingError(out_dir / "summary.json", os_reason(exc)) from None


def jsonable(obj: Any) -> Any:
    """``obj`` in plain JSON types: dict keys as strings, tuples and arrays as lists, numpy scalars as Python
    ones, and non-finite floats (NaN, inf) as None, which JSON cannot hold."""
    if isinstance(obj, dict):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return jsonable(obj.tolist())
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (np.floating, float)):
        return float(obj) if math.isfinite(obj) else None
    if isinstance(obj, np.integer):
        return int(obj)
    return obj


def write_json(path: Path, obj: Any, indent: int = 2) -> None:
    """Write ``jsonable(obj)`` (``indent`` spaces per level) to ``path`` through a temporary file beside it, so a
    reader sees the old file or the new one, never a part; an ``OSError`` leaves no partial file behind. The
    temporary name is hidden and per process, so writers in several processes do not share one."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.partial")
    try:
        tmp.write_text(json.dumps(jsonable(obj), indent=indent) + "\n", encoding="utf-8")
        tmp.replace(path)  # a reader never sees half a summary
    except OSError:
        try:  # a full disk: the previous summary stays, without a partial one beside it
            tmp.unlink(missing_ok=True)
        except OSError:
            pass
        raise


# -- provenance ---------------------------------------------------------------------------------------------
def package_version() -> str | None:
    """This package's version: the installed distribution's, else the ``version`` of a source checkout's
    pyproject.toml; None if neither is found."""
    pyproject = _REPO / "pyproject.toml"
    if pyproject.is_file():  # a checkout run in place may differ from what is installed
        import tomllib

        try:
            return str(tomllib.loads(pyproject.read_text(encoding="utf-8"))["project"]["version"])
        except (OSError, ValueError, KeyError):
            pass
    try:
        return metadata.version(DISTRIBUTION)
    except metadata.PackageNotFoundError:
        return None


def git_commit(folder: Path = _REPO) -> dict[str, Any] | None:
    """``{"commit": <hex>, "dirty": <bool>}`` of the git checkout holding ``folder``; None outside one (or without git).

    ``dirty`` is true when tracked files differ from the commit (untracked files are not counted).
    """
    if not (folder / ".git").exists():  # a folder, or a file in a worktree
        return None
    try:
        head = subprocess.run(
            ["git", "-C", str(folder), "rev-parse", "HEAD"], capture_output=True, text=True, timeout=10, check=True
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "-C", str(folder), "diff", "--quiet", "HEAD", "--"], capture_output=True, timeout=10
        ).returncode
    except (OSError, subprocess.SubprocessError):
        return None
    return {"commit": head, "dirty": dirty == 1}


def library_versions() -> dict[str, str | None]:
    """Versions of the libraries a run's numbers depend on (None for one that is not installed)."""
    versions: dict[str, str | None] = {"python": platform.python_version(), "numpy": np.__version__}
    for name in ("fmpy", "pythonfmu"):
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = None
    return versions


def file_sha256(path: Path) -> str:
    """SHA-256 (hex) of a file's bytes."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def portable(path: str | Path, out_dir: Path) -> str:
    """A path as a run's output folder records it: relative to that folder (``../../steady.json``,
    ``../../build/fmus/FishPlant.fmu``), or the file's name alone when the two share no folder but the root (an
    FMU folder elsewhere, e.g. ``$ROBOFISH_FMU_DIR``): nothing written names the machine's folders."""
    target, folder = Path(path).resolve(), Path(out_dir).resolve()
    common = Path(os.path.commonpath([target, folder]))
    if common == Path(common.anchor):
        return target.name
    return os.path.relpath(target, folder).replace(os.sep, "/")


def shareable(summary: dict[str, Any], out_dir: Path) -> dict[str, Any]:
    """``summary`` with its scenario and FMU paths made :func:`portable` (in place; returned)."""
    if isinstance(summary.get("scenario"), str):
        summary["scenario"] = portable(summary["scenario"], out_dir)
    prov = summary.get("provenance") or {}
    if isinstance((prov.get("scenario") or {}).get("path"), str):
        prov["scenario"]["path"] = portable(prov["scenario"]["path"], out_dir)
    for entry in (prov.get("components") or {}).values():
        if isinstance(entry, dict) and isinstance(entry.get("fmu"), str):
            entry["fmu"] = portable(entry["fmu"], out_dir)
    return summary


def provenance(scenario_path: Path, interfaces: dict[str, Any], data: dict | None = None) -> dict[str, Any]:
    """What a run was made from, for ``summary.json``.

    Parameters
    ----------
    scenario_path : Path
        The scenario file (JSON or SSP).
    interfaces : dict
        Component name -> :class:`~cosim.inputs.scenario.Interface` (its ``fmu_path`` or ``model_cls``).
    data : dict, optional
        Scenario content given in memory instead of the file's: its sha256 is then that of its canonical JSON
        (sorted keys, no spaces), and ``scenario.content`` says so.

    Returns
    -------
    dict
        ``package`` (name, version, git commit or None), ``libraries`` (python, numpy, fmpy, pythonfmu),
        ``scenario`` (path, sha256, content), and ``components``: per component ``{"fmu", "sha256"}`` for an
        FMU (:func:`cosim.components.slaves.fmu_digest`) or ``{"model"}`` for a pure model run in process.
    """
    from ..components.slaves import fmu_digest

    if data is not None:
        content = "data"
        digest = hashlib.sha256(json.dumps(jsonable(data), sort_keys=True, separators=(",", ":")).encode()).hexdigest()
    else:
        content = "file"
        try:
            digest = file_sha256(Path(scenario_path))
        except OSError:  # validated already; gone since
            digest = None
    components: dict[str, Any] = {}
    for name, iface in interfaces.items():
        if iface.model_cls is not None:
            components[name] = {"model": f"{iface.model_cls.__module__}:{iface.model_cls.__qualname__}"}
        elif iface.fmu_path is not None:
            path = Path(iface.fmu_path)
            try:
                components[name] = {"fmu": str(path), "sha256": fmu_digest(path)}
            except OSError:
                components[name] = {"fmu": str(path), "sha256": None}
    return {
        "package": {"name": DISTRIBUTION, "version": package_version(), "git": git_commit()},
        "libraries": library_versions(),
        "scenario": {"path": str(scenario_path), "sha256": digest, "content": content},
        "components": components,
    }
