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

A block that cannot be written (a full disk) is cut off again: the file is truncated to the end of the last
complete row and :class:`RecordingError` is raised, so the file never ends in a partial row.
"""

from __future__ import annotations

import csv
import errno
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
    lines = [
        (no, line)
        for no, line in enumerate(text.splitlines(), start=1)
        if line.strip() and not line.lstrip().startswith("#")
    ]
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
            return Table({n: arr[:, j].copy() for j, n in enumerate(names)}, dict(zip(names, units, strict=False)))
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
    return Table({n: arr[:, j].copy() for j, n in enumerate(names)}, dict(zip(names, units, strict=False)))


class RecordingError(Exception):
    """A result file could not be written: which file, the operating system's reason, what is kept.

    Parameters
    ----------
    path : Path
        The file.
    reason : str
        The operating system's reason (``"[Errno 28] No space left on device"``).
    rows : int, optional
        Complete data rows in the file (for a CSV file), ``None`` otherwise.
    removed : bool
        The file itself was removed during the run (with its folder, say), so nothing of it is kept.
    """

    def __init__(self, path: Path, reason: str, rows: int | None = None, removed: bool = False):
        self.path, self.reason, self.rows, self.removed = Path(path), reason, rows, removed
        self.summary_error: str | None = None  # why summary.json could not be written either, if it could not
        super().__init__(path, reason)

    def __str__(self) -> str:
        text = f"cannot write {self.path}: {self.reason}"
        if self.removed:
            text += "; the file was removed during the run, with the rows written before"
        elif self.rows is not None:
            text += f"; its {self.rows} complete rows are kept"
        if self.summary_error:
            text += f"; summary.json not written: {self.summary_error}"
        return text


def os_reason(exc: OSError) -> str:
    """``"[Errno 28] No space left on device"``: an ``OSError``'s number and text without the file name."""
    if exc.errno is None:
        return str(exc)
    return f"[Errno {exc.errno}] {exc.strerror or os.strerror(exc.errno)}"


class CsvRecorder:
    """Streams rows to ``path`` as CSV, one write per block of rows, always ending at a row boundary.

    Parameters
    ----------
    path : str or Path
        Output file (its folder is created; an existing file is replaced).
    fsync : bool
        Also ``os.fsync`` after each block (survives a power cut, costs a disk round trip per block).

    Raises
    ------
    RecordingError
        From :meth:`start` or :meth:`write` when the file cannot be written (a full disk, a removed file):
        the file is then truncated back to its last complete row, and further writes are refused.
    """

    def __init__(self, path: str | Path, fsync: bool = False):
        self.path = Path(path)
        self.fsync = fsync
        self._f: io.RawIOBase | None = None
        self.rows = 0
        self._good = 0  # bytes in the file up to the end of its last complete row
        self._failed: RecordingError | None = None
        self._whole: list[int] = []  # columns of Integer and Boolean variables

    def start(self, columns: list[str], units: list[str], types: list[str] | None = None) -> None:
        self._whole = [j for j, t in enumerate(types or []) if t != "Real"]
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            # unbuffered: a failed write leaves nothing behind in a buffer that close() would write half of
            self._f = open(self.path, "wb", buffering=0)
        except OSError as exc:
            raise RecordingError(self.path, os_reason(exc)) from None
        self._put(",".join(header_cell(c, u) for c, u in zip(columns, units, strict=False)) + "\n", 0)

    def write(self, rows: np.ndarray) -> None:
        r = repr
        if not self._whole:
            text = "".join(",".join(map(r, row)) + "\n" for row in rows.tolist())
        else:
            lines = []
            for row in rows.tolist():
                cells = list(map(r, row))
                for j in self._whole:
                    cells[j] = str(int(row[j]))
                lines.append(",".join(cells) + "\n")
            text = "".join(lines)
        self._put(text, len(rows))

    def _put(self, text: str, n_rows: int) -> None:
        """Write whole rows; on failure truncate back to the last complete row and raise RecordingError."""
        if self._failed is not None:
            raise self._failed
        encoded = text.encode("utf-8")
        data = memoryview(encoded)
        fd = self._f.fileno()
        try:
            while data:
                data = data[self._f.write(data) :]  # a raw write may write part of the block and then fail
            if self.fsync:
                os.fsync(fd)
            if os.fstat(fd).st_nlink == 0:  # removed (its folder deleted): rows would go nowhere
                raise OSError(errno.ENOENT, os.strerror(errno.ENOENT))
        except OSError as exc:
            removed = exc.errno == errno.ENOENT
            try:
                os.ftruncate(fd, self._good)
                os.lseek(fd, self._good, os.SEEK_SET)
            except OSError:
                pass
            self._failed = RecordingError(self.path, os_reason(exc), None if removed else self.rows, removed)
            raise self._failed from None
        self._good += len(encoded)
        self.rows += n_rows

    def close(self) -> None:
        if self._f is not None:
            f, self._f = self._f, None
            try:
                f.close()
            except OSError:  # nothing is buffered: a failure here (NFS) changes nothing that was written
                pass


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
