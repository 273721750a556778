"""A recorded run's columns read in chunks of rows, so memory does not grow with its length; its metrics from them.

:func:`metrics_from_csv` gives what :func:`cosim.analysis.metrics.compute_metrics` gives for the whole table, from the
CSV the master streamed to disk: the needed columns are parsed once, chunk by chunk, into an anonymous
temporary file of float64 rows (:class:`Columns`), which :func:`cosim.analysis.metrics.metrics_from_columns` reads in
chunks of :data:`CHUNK_ROWS` rows. This module only reads; every metric is computed in :mod:`cosim.analysis.metrics`.
"""

from __future__ import annotations

import tempfile
from pathlib import Path
from typing import Iterator

import numpy as np

from ..stepping.recorder import scan_csv
from . import metrics as _m

#: Rows per chunk (about 0.2 MB per chunk for the 25 columns the metrics use).
CHUNK_ROWS = 1024


class Columns:
    """Some columns of a recorded run, handed out in chunks of rows; never all rows at once.

    Build it with :meth:`from_csv` (the rows go to an anonymous temporary file, removed when this object is
    closed or collected, and by the operating system if the process dies) or :meth:`from_table`.

    Attributes
    ----------
    names : list of str
        The columns held (those of the requested ones that the record has), in the record's order.
    rows : int
        Number of rows.
    """

    def __init__(
        self,
        names: list[str],
        rows: int,
        label: str,
        spool=None,
        table: dict | None = None,
        chunk_rows: int = CHUNK_ROWS,
    ):
        self.names, self.rows, self.label = names, rows, label
        self._spool, self._table, self.chunk_rows = spool, table, chunk_rows

    @classmethod
    def from_csv(cls, path: str | Path, wanted: list[str] | None = None, chunk_rows: int = CHUNK_ROWS) -> "Columns":
        """Parse the columns ``wanted`` (default: all) of a result CSV (the format of :mod:`cosim.stepping.recorder`).

        Blank lines and ``#`` comments are skipped; a truncated last row (an interrupted run) is dropped, as by
        :func:`cosim.stepping.recorder.read_csv`; any other malformed row raises ``ValueError`` naming its line. The
        file is read by :func:`cosim.stepping.recorder.scan_csv`, block by block.
        """
        path = Path(path)
        blocks = scan_csv(path, wanted, chunk_rows)  # the one reader (cosim.recorder): its header first
        names, _units, block = next(blocks)
        spool = tempfile.TemporaryFile(prefix="cosim-columns-")
        rows = 0
        try:
            while block is not None:
                spool.write(np.ascontiguousarray(block, dtype=float).tobytes())
                rows += block.shape[0]
                block = next(blocks, (None, None, None))[2]
            spool.flush()
        except OSError as exc:  # e.g. a full temporary folder: say which file and where
            spool.close()
            raise OSError(
                exc.errno,
                f"{exc.strerror}: writing a temporary copy of columns of {path} in {tempfile.gettempdir()}",
            ) from None
        except BaseException:
            spool.close()
            raise
        finally:
            blocks.close()
        return cls(names, rows, str(path), spool=spool, chunk_rows=chunk_rows)

    @classmethod
    def from_table(cls, table: dict, wanted: list[str] | None = None, chunk_rows: int = CHUNK_ROWS) -> "Columns":
        """The columns ``wanted`` of an in-memory table, in chunks (for tables and tests)."""
        names = [n for n in table if wanted is None or n in wanted]
        rows = len(next(iter(table.values()))) if table else 0
        return cls(
            names, rows, "table", table={n: np.asarray(table[n], dtype=float) for n in names}, chunk_rows=chunk_rows
        )

    def chunks(self, names: list[str]) -> Iterator[dict[str, np.ndarray]]:
        """Consecutive chunks ``{name: array}`` of the columns ``names`` (all held), covering every row."""
        step = self.chunk_rows
        if self._table is not None:
            for a in range(0, self.rows, step):
                yield {n: self._table[n][a : a + step] for n in names}
            return
        idx = [self.names.index(n) for n in names]
        width = len(self.names)
        self._spool.seek(0)
        for a in range(0, self.rows, step):
            block = np.fromfile(self._spool, dtype=float, count=min(step, self.rows - a) * width)
            block = block.reshape(-1, width)
            yield {n: block[:, j].copy() for n, j in zip(names, idx, strict=False)}

    def whole(self, names: list[str]) -> dict[str, np.ndarray]:
        """The columns ``names`` in full (for the rare cases that need them all at once)."""
        parts = list(self.chunks(names))
        return {n: np.concatenate([p[n] for p in parts]) if parts else np.empty(0) for n in names}

    def close(self) -> None:
        if self._spool is not None:
            self._spool.close()
            self._spool = None


def metrics_from_csv(
    path: str | Path,
    segments: list[dict],
    columns: dict[str, str] | None = None,
    chunk_rows: int = CHUNK_ROWS,
    head_drag: dict | None = None,
) -> dict:
    """:func:`cosim.analysis.metrics.compute_metrics` of a result CSV, read in chunks (see the module's notes).

    Parameters
    ----------
    path : str or Path
        A result CSV (:mod:`cosim.stepping.recorder`'s format).
    segments, columns
        As for :func:`cosim.analysis.metrics.compute_metrics`.
    chunk_rows : int
        Rows per chunk.
    head_drag : dict, optional
        The plant's ``rho``, ``C0``, ``A0``, as for :func:`cosim.analysis.metrics.compute_metrics`.
    """
    cols = _m.resolve_columns(columns)
    src = Columns.from_csv(path, list(cols.values()), chunk_rows=chunk_rows)
    try:
        return _m.metrics_from_columns(src, segments, columns, head_drag)
    finally:
        src.close()


# the chunked passes, for the callers that read them here before they moved to cosim.metrics
metrics_from_columns, vbar_chunks = _m.metrics_from_columns, _m.vbar_chunks
