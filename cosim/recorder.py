"""Observers of a run: a CSV file streamed to disk, and an in-memory table.

CSV format (one header row, then one row per macro step)::

    time [s],plant.speed [m/s],plant.theta10 [rad],controller.v_ref [m/s],...
    0.0,0.0,0.0,0.4,...

Each header cell is ``name [unit]`` (``[1]`` for dimensionless). Values are written with Python's shortest
round-trip ``repr``, so reading the file back gives the recorded floats bit for bit. Rows arrive in blocks
(see :func:`cosim.algorithm.simulate`) and every block is flushed to the operating system at once, so a
run that fails or is interrupted leaves every row it computed on disk.
"""
from __future__ import annotations

import io
import os
import re
from pathlib import Path

import numpy as np

_HEADER = re.compile(r"^(.*?)(?: \[(.*)\])?$")


def header_cell(name: str, unit: str) -> str:
    """``"plant.speed [m/s]"``; the unit is left out if unknown."""
    return f"{name} [{unit}]" if unit else name


def parse_header(line: str) -> tuple[list[str], list[str]]:
    """Column names and units from a header line written by :class:`CsvRecorder`."""
    names, units = [], []
    for cell in line.rstrip("\r\n").split(","):
        m = _HEADER.match(cell.strip())
        names.append(m.group(1))
        units.append(m.group(2) or "")
    return names, units


def read_csv(path: str | Path) -> tuple[dict[str, np.ndarray], dict[str, str]]:
    """Read a results CSV into ``{column name: array}`` and ``{column name: unit}``.

    Parameters
    ----------
    path : str or Path
        A file written by :class:`CsvRecorder` (possibly cut short by a failed run).

    Returns
    -------
    table : dict of str to numpy.ndarray
        One float array per column, keyed by the name without its unit (``"plant.speed"``).
    units : dict of str to str
        The unit of each column (``"m/s"``).
    """
    with open(path, encoding="utf-8") as f:
        names, units = parse_header(f.readline())
        rows = [line.split(",") for line in f if line.strip()]
    data = np.array(rows, dtype=float).reshape(len(rows), len(names))
    return {n: data[:, j].copy() for j, n in enumerate(names)}, dict(zip(names, units))


class CsvRecorder:
    """Streams rows to ``path`` as CSV, one flush per block of rows.

    Parameters
    ----------
    path : str or Path
        Output file (its folder is created; an existing file is replaced).
    fsync : bool
        Also ``os.fsync`` after each block (survives a power cut, costs a disk round trip per block).
    """

    def __init__(self, path: str | Path, fsync: bool = False):
        self.path = Path(path)
        self.fsync = fsync
        self._f: io.TextIOBase | None = None
        self.rows = 0

    def start(self, columns: list[str], units: list[str]) -> None:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._f = open(self.path, "w", encoding="utf-8", newline="\n")
        self._f.write(",".join(header_cell(c, u) for c, u in zip(columns, units)) + "\n")
        self._f.flush()

    def write(self, rows: np.ndarray) -> None:
        r = repr
        self._f.write("".join(",".join(map(r, row)) + "\n" for row in rows.tolist()))
        self._f.flush()
        if self.fsync:
            os.fsync(self._f.fileno())
        self.rows += len(rows)

    def close(self) -> None:
        if self._f is not None:
            self._f.close()
            self._f = None


class TableRecorder:
    """Keeps every row in memory; :meth:`table` gives ``{column name: array}``."""

    def __init__(self) -> None:
        self.columns: list[str] = []
        self.units: list[str] = []
        self._blocks: list[np.ndarray] = []

    def start(self, columns: list[str], units: list[str]) -> None:
        self.columns, self.units, self._blocks = list(columns), list(units), []

    def write(self, rows: np.ndarray) -> None:
        self._blocks.append(rows.copy())

    def close(self) -> None:
        pass

    def array(self) -> np.ndarray:
        """All rows as one (rows, columns) array."""
        if not self._blocks:
            return np.empty((0, len(self.columns)))
        return np.concatenate(self._blocks)

    def table(self) -> dict[str, np.ndarray]:
        data = self.array()
        return {c: data[:, j].copy() for j, c in enumerate(self.columns)}
