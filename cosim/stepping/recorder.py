"""Observers of a run: a CSV file streamed to disk, and an in-memory table.

CSV format (one header row, then one row per macro step)::

    time [s],plant.speed [m/s],plant.theta10 [rad],controller.v_ref [m/s],...
    0.0,0.0,0.0,0.4,...

Each header cell is ``name [unit]`` (``[1]`` for dimensionless). Values are written as the shortest decimal
that reads back as the same double (``0.00001``, ``1e+16``), so reading the file back gives the recorded floats bit
for bit; a recorded Integer is written as an integer (``42``) and a Boolean as ``0`` or ``1``, without a unit, and
NaN and infinities as ``nan``, ``inf``, ``-inf``. A block of finite Reals is formatted by orjson in compiled code
(about 4 µs per row of 59 numbers, where Python's ``repr`` of each number takes about 30 µs, a quarter of the
models' own time per step); a block holding an Integer or Boolean column, a NaN or an infinity is formatted with
``repr``, which writes the same doubles (its exponents look different: ``1e-05``). Rows arrive in blocks
(see :func:`cosim.stepping.algorithm.simulate`) and every block is flushed to the operating system at once, so a
run that fails or is interrupted (Ctrl-C, SIGTERM through :func:`cosim.simulation.master.main`) leaves every row it
computed on disk. A process killed outright (SIGKILL) loses the block being filled (up to ``batch - 1`` rows);
a power cut can also lose what the operating system had not written yet, unless ``fsync=True``.

A block that cannot be written (a full disk) is cut off again: the file is truncated to the end of the last
complete row and :class:`RecordingError` is raised, so the file never ends in a partial row.
"""

from __future__ import annotations

import csv
import errno
import io
import itertools
import math
import os
import re
from pathlib import Path
from typing import TYPE_CHECKING, Iterator

import numpy as np
import orjson

from ..inputs.scenario import ALL_OUTPUTS, RECORDABLE_TYPES

if TYPE_CHECKING:
    from ..inputs.scenario import Interface, Scenario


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


#: Rows per block that :func:`scan_csv` parses at once.
CHUNK_ROWS = 4096


def read_csv(path: str | Path) -> Table:
    """Read a result CSV into a :class:`Table` (a dict of float arrays with ``.units``).

    The format is the one :func:`scan_csv` reads (this is its rows gathered in memory).

    Parameters
    ----------
    path : str or Path
        The CSV file.

    Returns
    -------
    Table
        Column name -> 1-D float array, all of equal length; ``table.units[name]`` is the unit string.
    """
    parts = list(scan_csv(path, chunk_rows=1 << 16))
    names, units = parts[0][0], parts[0][1]
    arr = np.concatenate([block for _, _, block in parts]) if len(parts) > 1 else parts[0][2]
    return Table({n: arr[:, j].copy() for j, n in enumerate(names)}, units)


def scan_csv(
    path: str | Path, wanted: list[str] | None = None, chunk_rows: int = CHUNK_ROWS
) -> Iterator[tuple[list[str], dict[str, str], np.ndarray]]:
    """Parse a result CSV block by block, never holding more than ``chunk_rows`` of its lines: the one CSV reader.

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
    wanted : list of str, optional
        The columns to keep (default all), in the file's order.
    chunk_rows : int
        Rows per block.

    Yields
    ------
    names : list of str
        The kept columns' names (the same every time).
    units : dict
        Kept column name -> unit string.
    block : numpy.ndarray
        The next rows, shape ``(rows, len(names))``; a file without rows yields one empty block.
    """
    path = Path(path)
    with path.open(newline="") as fh:
        lines = (
            (no, line) for no, line in enumerate(fh, start=1) if line.strip() and not line.lstrip().startswith("#")
        )
        head = list(itertools.islice(lines, 2))
        if not head:
            raise ValueError(f"{path}: no header")
        first = head[0][1]
        delimiter = next((d for d in (",", ";", "\t") if d in first), ",")
        rows = list(csv.reader([line for _, line in head], delimiter=delimiter))
        names, units = [], []
        for cell in (c.strip() for c in rows[0]):
            m = _NAME_UNIT.match(cell)
            names.append(m.group(1) if m else cell)
            units.append(m.group(2).strip() if m else "")
        if len(set(names)) != len(names):
            raise ValueError(f"{path}: duplicate column names in the header")
        pending = head[1:]
        if len(rows) > 1 and len(rows[1]) == len(names) and not all(_is_number(c) or not c.strip() for c in rows[1]):
            units, pending = [c.strip() for c in rows[1]], []
        keep = [j for j, n in enumerate(names) if wanted is None or n in wanted]
        kept = [names[j] for j in keep]
        kept_units = {names[j]: units[j] for j in keep}
        chunk = pending + list(itertools.islice(lines, chunk_rows - len(pending)))
        if not chunk:
            yield kept, kept_units, np.empty((0, len(keep)))
        while chunk:
            nxt = list(itertools.islice(lines, chunk_rows))
            yield kept, kept_units, _parse_rows(path, chunk, delimiter, len(names), keep, last=not nxt)
            chunk = nxt


def _parse_rows(
    path: Path, chunk: list[tuple[int, str]], delimiter: str, width: int, keep: list[int], last: bool
) -> np.ndarray:
    """The columns ``keep`` of the numbered lines ``chunk``; ``last``: the file's final lines (may be truncated)."""
    complete = chunk[-1][1].endswith(("\n", "\r"))  # the writer ends every row with a newline
    if complete or not last:
        text = [line for _, line in chunk]
        try:  # fast path: a well-formed chunk (the usual case); the loop below explains failures
            if all(line.count(delimiter) == width - 1 for line in text):
                return np.loadtxt(text, delimiter=delimiter, ndmin=2, dtype=float, comments=None, usecols=keep)
        except ValueError:
            pass
    data = []
    for k, (no, line) in enumerate(chunk):
        row = next(csv.reader([line], delimiter=delimiter))
        final = last and k == len(chunk) - 1
        if final and not complete and any(not c.strip() for c in row):
            break  # truncated by an interrupted run
        if len(row) != width:
            if final:
                break
            raise ValueError(f"{path}:{no}: expected {width} fields, got {len(row)}")
        try:
            data.append([_to_float(c) for c in row])
        except ValueError:
            if final:
                break
            raise ValueError(f"{path}:{no}: not a number in {row!r}") from None
    return np.array(data, dtype=float).reshape(-1, width)[:, keep]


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
        self._put((",".join(header_cell(c, u) for c, u in zip(columns, units, strict=False)) + "\n").encode("utf-8"), 0)

    def write(self, rows: np.ndarray) -> None:
        if not len(rows):
            return
        if not self._whole and np.isfinite(rows).all():
            # one row per inner list: "[[a,b],[c,d]]" -> "a,b\nc,d\n" (orjson writes NaN and inf as null, and a
            # whole number as 42.0, so those blocks take the other path)
            text = orjson.dumps(np.ascontiguousarray(rows), option=orjson.OPT_SERIALIZE_NUMPY)
            self._put(text[2:-2].replace(b"],[", b"\n") + b"\n", len(rows))
            return
        r = repr
        lines = []
        for row in rows.tolist():
            cells = list(map(r, row))
            for j in self._whole:
                cells[j] = str(int(row[j])) if math.isfinite(row[j]) else r(row[j])
            lines.append(",".join(cells) + "\n")
        self._put("".join(lines).encode("utf-8"), len(rows))

    def _put(self, encoded: bytes, n_rows: int) -> None:
        """Write whole rows; on failure truncate back to the last complete row and raise RecordingError."""
        if self._failed is not None:
            raise self._failed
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


def recorded_columns(scn: Scenario, interfaces: dict[str, Interface]) -> list[tuple[str, str]]:
    """The recorded ``(component, variable)`` pairs in column order (``time`` comes first, not listed).

    ``"all outputs"`` means every Real, Integer, Enumeration and Boolean output of every component, in the
    scenario's component order and each component's model-description order.
    """
    entries = [ALL_OUTPUTS] if scn.record == ALL_OUTPUTS else scn.record
    cols: list[tuple[str, str]] = []
    for ref in entries:
        if ref == ALL_OUTPUTS:
            for name in scn.components:
                for v in interfaces[name].variables.values():
                    if v.causality == "output" and v.type in RECORDABLE_TYPES:
                        cols.append((name, v.name))
        else:
            comp, _, var = ref.partition(".")
            cols.append((comp, var))
    seen: set = set()
    return [c for c in cols if not (c in seen or seen.add(c))]
