"""Observers of a run: a CSV file streamed to disk, and an in-memory table.

CSV format (one header row, then one row per macro step)::

    time [s],plant.speed [m/s],plant.theta10 [rad],controller.v_ref [m/s],...
    0.0,0.0,0.0,0.4,...

Each header cell is ``name [unit]`` (``[1]`` for dimensionless). Values are written with Python's shortest
round-trip ``repr``, so reading the file back gives the recorded floats bit for bit; a recorded Integer is
written as an integer (``42``) and a Boolean as ``0`` or ``1``, without a unit. Rows arrive in blocks
(see :func:`cosim.algorithm.simulate`) and every block is flushed to the operating system at once, so a
run that fails or is interrupted (Ctrl-C, SIGTERM through :func:`cosim.master.main`) leaves every row it
computed on disk. A process killed outright (SIGKILL) loses the block being filled (up to ``batch - 1`` rows);
a power cut can also lose what the operating system had not written yet, unless ``fsync=True``.
"""
from __future__ import annotations

import csv
import io
import math
import os
import re
from pathlib import Path

import numpy as np


def header_cell(name: str, unit: str) -> str:
    """``"plant.speed [m/s]"``; the unit is left out if unknown."""
    return f"{name} [{unit}]" if unit else name


class Table(dict):
    """A result table: column name -> float array, with the units in :attr:`units` (name -> unit string)."""

    def __init__(self, data=(), units: dict[str, str] | None = None):
        super().__init__(data)
        self.units: dict[str, str] = dict(units or {})


_NAME_UNIT = re.compile(r"^\s*(.*?)\s*\[([^\[\]]*)\]\s*$")


def _is_number(cell: str) -> bool:
    try:
        float(cell)
    except ValueError:
        return False
    return True


def _to_float(cell: str) -> float:
    cell = cell.strip()
    return float(cell) if cell else math.nan


def read_csv(path: str | Path) -> Table:
    """Read a result CSV into a :class:`Table` (a dict of float arrays with ``.units``).

    The header is either one row of ``name [unit]`` cells (a cell without brackets has unit ``""``), or two
    rows: the names, then the units (recognised because at least one cell of the second row is not a number,
    e.g. ``s`` for time). The delimiter is ``,``, ``;`` or a tab (taken from the header). Blank lines and lines
    starting with ``#`` are skipped. An empty cell reads as NaN. A truncated last row (an interrupted run:
    too few fields, a cell that is not a number, or an empty cell without the final newline) is dropped;
    any other malformed row raises ``ValueError`` naming its line.

    Parameters
    ----------
    path : str or Path
        The CSV file.

    Returns
    -------
    Table
        Column name -> 1-D float array, all of equal length; ``table.units[name]`` is the unit string.
    """
    path = Path(path)
    with path.open(newline="") as fh:
        text = fh.read()
    complete = text.endswith(("\n", "\r"))  # the writer ends every row with a newline
    lines = [(no, line) for no, line in enumerate(text.splitlines(), start=1)
             if line.strip() and not line.lstrip().startswith("#")]
    if not lines:
        raise ValueError(f"{path}: no header")
    first = lines[0][1]
    delimiter = next((d for d in (",", ";", "\t") if d in first), ",")
    rows = list(csv.reader([line for _, line in lines[:2]], delimiter=delimiter))
    header = [c.strip() for c in rows[0]]
    names, units = [], []
    for cell in header:
        m = _NAME_UNIT.match(cell)
        names.append(m.group(1) if m else cell)
        units.append(m.group(2).strip() if m else "")
    if len(set(names)) != len(names):
        raise ValueError(f"{path}: duplicate column names in the header")
    start = 1
    if len(rows) > 1 and len(rows[1]) == len(names) and not all(_is_number(c) or not c.strip() for c in rows[1]):
        units = [c.strip() for c in rows[1]]
        start = 2
    body_lines = [line for _, line in lines[start:]]
    if body_lines and complete:
        try:  # fast path: a well-formed body (the usual case); the row-by-row loop below explains failures
            arr = np.loadtxt(body_lines, delimiter=delimiter, ndmin=2, dtype=float, comments=None)
        except ValueError:
            arr = None
        if arr is not None and arr.shape[1] == len(names):
            return Table({n: arr[:, j].copy() for j, n in enumerate(names)}, dict(zip(names, units)))
    data: list[list[float]] = []
    body = list(csv.reader(body_lines, delimiter=delimiter))
    for k, row in enumerate(body):
        line_no = lines[start + k][0]
        last = k == len(body) - 1
        if last and not complete and any(not c.strip() for c in row):
            break  # truncated by an interrupted run
        if len(row) != len(names):
            if last:
                break  # truncated by an interrupted run
            raise ValueError(f"{path}:{line_no}: expected {len(names)} fields, got {len(row)}")
        try:
            data.append([_to_float(c) for c in row])
        except ValueError:
            if last:
                break
            raise ValueError(f"{path}:{line_no}: not a number in {row!r}") from None
    arr = np.array(data, dtype=float).reshape(-1, len(names))
    return Table({n: arr[:, j].copy() for j, n in enumerate(names)}, dict(zip(names, units)))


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
        self._whole: list[int] = []  # columns of Integer and Boolean variables

    def start(self, columns: list[str], units: list[str], types: list[str] | None = None) -> None:
        self._whole = [j for j, t in enumerate(types or []) if t != "Real"]
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._f = open(self.path, "w", encoding="utf-8", newline="\n")
        self._f.write(",".join(header_cell(c, u) for c, u in zip(columns, units)) + "\n")
        self._f.flush()

    def write(self, rows: np.ndarray) -> None:
        r = repr
        if not self._whole:
            self._f.write("".join(",".join(map(r, row)) + "\n" for row in rows.tolist()))
        else:
            lines = []
            for row in rows.tolist():
                cells = list(map(r, row))
                for j in self._whole:
                    cells[j] = str(int(row[j]))
                lines.append(",".join(cells) + "\n")
            self._f.write("".join(lines))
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
        self.types: list[str] = []
        self._blocks: list[np.ndarray] = []

    def start(self, columns: list[str], units: list[str], types: list[str] | None = None) -> None:
        self.columns, self.units, self._blocks = list(columns), list(units), []
        self.types = list(types or ["Real"] * len(columns))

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
