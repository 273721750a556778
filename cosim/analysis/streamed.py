"""Metrics and plot data of a recorded run read in chunks of rows, so memory does not grow with its length.

:func:`metrics_from_csv` gives what :func:`cosim.metrics.compute_metrics` gives for the whole table, from the
CSV the master streamed to disk. The needed columns are parsed once, chunk by chunk, into an anonymous
temporary file of float64 rows (:class:`Columns`), and every pass then reads that file in chunks of
:data:`CHUNK_ROWS` rows:

1. time and phase: the reference phase (unwrapped and made non-decreasing with the state carried from one
   chunk to the next) and the tail-beat period boundaries;
2. the per-period works, energy-budget terms and mean speeds (from a buffer that holds the periods not yet
   complete);
3. the steady windows' integrals, fundamentals and extremes (accumulated chunk by chunk; the windows start
   where the per-period mean speeds show the speed loop settled, so they are known only after pass 2);
4. time, speed and phase: the period-averaged speed (from a buffer reaching half a period either side, with
   the cumulative integral of the speed carried) and the step responses.

Every per-sample and per-period value is computed by the same code on the same samples as in memory, so it
is the same double. The integrals over a steady window are sums of per-chunk sums instead of one pairwise
sum over the window: the metrics made from them (mean speed, amplitudes, phase lags, offsets, RMS torques)
may differ from the in-memory ones in the last bits (relative 1e-12 at most; tests/metrics/test_streamed.py).
Memory stays flat as long as the reference phase advances (a buffer holds about a period); a reference phase
taken from ``theta10_ref`` crossings (neither a phase nor a frequency recorded) reads the needed columns whole.
"""

from __future__ import annotations

import itertools
import math
import tempfile
from pathlib import Path
from typing import Any, Iterator

import numpy as np

from ..stepping.recorder import scan_csv
from . import metrics as _m

#: Rows per chunk (about 0.2 MB per chunk for the 25 columns the metrics use).
CHUNK_ROWS = 1024
TWO_PI = _m.TWO_PI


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
        """Parse the columns ``wanted`` (default: all) of a result CSV (the format of :mod:`cosim.recorder`).

        Blank lines and ``#`` comments are skipped; a truncated last row (an interrupted run) is dropped, as by
        :func:`cosim.recorder.read_csv`; any other malformed row raises ``ValueError`` naming its line. The
        file is read by :func:`cosim.recorder.scan_csv`, block by block.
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


# -- pass 1: the reference phase and the period boundaries -----------------------------------------------
class _Phase:
    """The reference phase of :func:`cosim.metrics.reference_phase`, chunk by chunk (source phase or frequency)."""

    def __init__(self, kind: str):
        self.kind = kind
        self.role = kind  # "phase" or "frequency"
        self.prev_raw = self.prev_t = None
        self.carry = 0.0  # the cumulative correction (phase) or integral (frequency) at the previous sample
        self.top = -math.inf

    def __call__(self, t: np.ndarray, y: np.ndarray) -> np.ndarray:
        first = self.prev_raw is None
        if self.kind == "phase":  # np.unwrap, with its cumulative sum carried over
            ext = y if first else np.concatenate((self.prev_raw, y))
            dd = np.diff(ext)
            ddmod = np.mod(dd + math.pi, TWO_PI) - math.pi
            np.copyto(ddmod, math.pi, where=(ddmod == -math.pi) & (dd > 0))
            corr = ddmod - dd
            np.copyto(corr, 0, where=np.abs(dd) < math.pi)
            acc = np.cumsum(np.concatenate(([self.carry], corr)))
            out = y.copy()
            if first:
                out[1:] = y[1:] + acc[1:]
            else:
                out = y + acc[1:]
            self.carry = float(acc[-1])
        else:  # 2 pi int f dt, trapezoid, phi(t0) = 0
            et = t if first else np.concatenate((self.prev_t, t))
            ef = y if first else np.concatenate((self.prev_raw, y))
            inc = 0.5 * (ef[1:] + ef[:-1]) * np.diff(et)
            acc = np.cumsum(np.concatenate(([self.carry], inc)))
            cum = acc if first else acc[1:]
            self.carry = float(acc[-1])
            out = TWO_PI * cum
        self.prev_raw, self.prev_t = y[-1:], t[-1:]
        out = np.maximum.accumulate(np.concatenate(([self.top], out)))[1:]
        self.top = float(out[-1]) if out.size else self.top
        return out


def phase_kind(present: set[str]) -> str | None:
    """Where the reference phase comes from, given the roles a record has: ``"phase"``, else ``"frequency"``
    (integrated), else None (then only ``theta10_ref`` crossings, which need the whole column)."""
    return "phase" if "phase" in present else "frequency" if "frequency" in present else None


def _with_phase(src: Columns, cols: dict[str, str], kind: str, roles: list[str]) -> Iterator[dict[str, np.ndarray]]:
    """Chunks ``{role: array}`` of time, ``roles`` and ``"phi"`` (the reference phase), in order."""
    ph = _Phase(kind)
    want = list(dict.fromkeys(["time", kind] + roles))
    for c in src.chunks([cols[r] for r in want]):
        chunk = {r: c[cols[r]] for r in want}
        chunk["phi"] = ph(chunk["time"], chunk[kind])
        yield chunk


def boundaries(src: Columns, cols: dict[str, str], kind: str) -> tuple[np.ndarray, float]:
    """:func:`cosim.metrics.period_boundaries` of the whole record, and its last time [s]."""
    found: list[np.ndarray] = []
    next_k = None
    prev_t = prev_p = None
    last_value, t_reached = None, math.nan
    for c in _with_phase(src, cols, kind, []):
        t, p = c["time"], c["phi"]
        et = t if prev_t is None else np.concatenate((prev_t, t))
        ep = p if prev_p is None else np.concatenate((prev_p, p))
        if np.any(np.diff(et) < 0):
            raise ValueError(f"{src.label}: time is not non-decreasing")
        if next_k is None:
            next_k = math.ceil(p[0] / TWO_PI - 1e-12)
        hi = ep[-1]
        # the targets 2 pi k below this chunk's last phase; the first sample above each is in the chunk
        ks = np.arange(next_k, max(next_k, math.ceil(hi / TWO_PI) + 1))
        ks = ks[TWO_PI * ks < hi]
        if ks.size:
            tb = _m.time_at_phase(et, ep, TWO_PI * ks)
            found.append(tb[np.isfinite(tb)])
            next_k = int(ks[-1]) + 1
        j = int(np.searchsorted(ep, hi, side="left"))
        if not (j == 0 and last_value == hi):
            t_reached = float(et[j])  # the first instant the phase reached its current last value
        last_value = hi
        prev_t, prev_p = t[-1:], p[-1:]
    if prev_t is None:
        return np.empty(0), -math.inf
    k1 = math.floor(last_value / TWO_PI + 1e-12)
    if next_k <= k1 and TWO_PI * np.arange(next_k, k1 + 1)[0] <= last_value:
        rest = TWO_PI * np.arange(next_k, k1 + 1)
        found.append(np.array([t_reached] * int(np.count_nonzero(rest == last_value))))
    tb = np.concatenate(found) if found else np.empty(0)
    tb = tb[np.concatenate(([True], np.diff(tb) > 0))] if tb.size else tb
    return tb, float(prev_t[0])


# -- the period-averaged speed, half a period of buffer either side ------------------------------------------
def vbar_chunks(src: Columns, cols: dict[str, str], kind: str, roles: list[str]) -> Iterator[dict[str, np.ndarray]]:
    """Blocks ``{role: array, "phi", "vbar", "index"}`` of consecutive samples, with the period-averaged speed."""
    buf: dict[str, np.ndarray] | None = None
    done = 0  # samples of the buffer already handed out
    offset = 0  # record index of the buffer's first sample
    carry = 0.0  # cumulative integral of the speed at the last sample read
    t0 = v0 = None
    chunks = _with_phase(src, cols, kind, ["speed"] + roles)
    for c in itertools.chain(chunks, [None]):
        if c is not None:
            t, v = c["time"], c["speed"]
            if buf is None:
                inc = 0.5 * (v[1:] + v[:-1]) * np.diff(t)
                c["cum"] = np.cumsum(np.concatenate(([0.0], inc)))  # = cosim.metrics._cumtrapz
                t0, v0 = float(t[0]), float(v[0])
                buf = c
            else:
                ev, et = (np.concatenate((buf["speed"][-1:], v)), np.concatenate((buf["time"][-1:], t)))
                inc = 0.5 * (ev[1:] + ev[:-1]) * np.diff(et)
                c["cum"] = np.cumsum(np.concatenate(([carry], inc)))[1:]
                buf = {k: np.concatenate((buf[k], c[k])) for k in buf}
            carry = float(buf["cum"][-1])
            phi = buf["phi"]
            if phi.size < 3:
                continue
            # hand out the samples whose window ends well inside the buffer (two samples of margin)
            ready = int(np.count_nonzero(phi + math.pi < phi[-2]))
        else:
            if buf is None:
                return
            ready = buf["time"].size
        if ready > done:
            idx = np.arange(done, ready)
            if buf["time"].size >= 2:
                vbar = _m.vbar_at(buf["time"], buf["speed"], buf["phi"], buf["cum"], idx, t0, v0)
            else:
                vbar = np.full(idx.size, np.nan)
            block = {k: buf[k][done:ready] for k in buf}
            block["vbar"], block["index"] = vbar, idx + offset
            yield block
            done = ready
        if c is None:
            return
        # keep half a period before the next sample to hand out (and at least one sample)
        nxt = min(done, buf["time"].size - 1)
        keep = max(0, min(int(np.searchsorted(buf["phi"], buf["phi"][nxt] - math.pi, side="right")) - 1, nxt))
        if keep:
            buf = {k: a[keep:] for k, a in buf.items()}
            done -= keep
            offset += keep


# -- pass 2: the per-period works and the steady windows ---------------------------------------------------
class _WindowAcc:
    """A steady window's :func:`cosim.metrics.window_stats`, accumulated over the chunks that cover it."""

    def __init__(self, ta: float, tz: float, names: list[str], speed: bool):
        self.ta, self.tz, self.names, self.speed = ta, tz, names, speed
        self.carry: tuple | None = None
        self.done = False
        self.st: dict[str, Any] = {}
        self.phi0 = None

    def feed(self, et: np.ndarray, e: dict[str, np.ndarray], own: slice) -> None:
        """et, e: the chunk with the previous chunk's last sample in front; own: the chunk's own samples."""
        if self.done or et[-1] < self.ta:
            return
        roles = self.names + ["phi"] + (["speed"] if self.speed else [])
        if self.carry is None:
            self.carry = (self.ta, [np.interp(self.ta, et, e[r]) for r in roles])
            self.phi0 = self.carry[1][len(self.names)]
        t = et[own]
        inner = (t > self.ta) & (t < self.tz)
        tw = [np.array([self.carry[0]]), t[inner]]
        ys = [[np.array([y0]), e[r][own][inner]] for y0, r in zip(self.carry[1], roles, strict=False)]
        if et[-1] >= self.tz:
            tw.append(np.array([self.tz]))
            for y, r in zip(ys, roles, strict=False):
                y.append(np.array([np.interp(self.tz, et, e[r])]))
            self.done = True
        tw = np.concatenate(tw)
        ys = [np.concatenate(y) for y in ys]
        part = _m.window_stats(
            tw, dict(zip(self.names, ys, strict=False)), ys[len(self.names)], ys[-1] if self.speed else None
        )
        for k, x in part.items():
            if k.endswith("_max"):
                self.st[k] = max(self.st.get(k, -math.inf), x)
            elif k.endswith("_min"):
                self.st[k] = min(self.st.get(k, math.inf), x)
            elif k != "phase_span":
                self.st[k] = self.st.get(k, 0.0) + x
        self.carry = (float(tw[-1]), [float(y[-1]) for y in ys])
        if self.done:
            self.st["phase_span"] = float(ys[len(self.names)][-1] - self.phi0)


_WINDOW_ROLES = ("theta10", "theta10_ref", "theta21", "theta21_ref", "M1", "M2")
_INTEGRALS = ("useful_work", "work1", "work2", "work1_positive", "work2_positive")


def metrics_from_csv(
    path: str | Path,
    segments: list[dict],
    columns: dict[str, str] | None = None,
    chunk_rows: int = CHUNK_ROWS,
    head_drag: dict | None = None,
) -> dict:
    """:func:`cosim.metrics.compute_metrics` of a result CSV, read in chunks (see the module's notes).

    Parameters
    ----------
    path : str or Path
        A result CSV (:mod:`cosim.recorder`'s format).
    segments, columns
        As for :func:`cosim.metrics.compute_metrics`.
    chunk_rows : int
        Rows per chunk.
    head_drag : dict, optional
        The plant's ``rho``, ``C0``, ``A0``, as for :func:`cosim.metrics.compute_metrics`.
    """
    cols = _m.resolve_columns(columns)
    src = Columns.from_csv(path, list(cols.values()), chunk_rows=chunk_rows)
    try:
        return metrics_from_columns(src, segments, columns, head_drag)
    finally:
        src.close()


def metrics_from_columns(
    src: Columns, segments: list[dict], columns: dict[str, str] | None = None, head_drag: dict | None = None
) -> dict:
    """:func:`cosim.metrics.compute_metrics` of the record held by ``src``, pass by pass over its chunks."""
    cols = _m.resolve_columns(columns)
    present = {r for r, n in cols.items() if n in src.names}
    if "time" not in present:
        raise ValueError(f"{src.label}: no {cols['time']!r} column")
    kind = phase_kind(present)
    if kind is None or src.rows < 2:  # theta10_ref crossings need the whole column; or too short to matter
        return _m.compute_metrics(src.whole(list(src.names)), segments, columns, head_drag)
    tb, t_end = boundaries(src, cols, kind)
    n = max(tb.size - 1, 0)
    keys = _m.PERIOD_KEYS + _m.BUDGET_KEYS
    periods: dict[str, Any] = {k: np.full(n, np.nan) for k in keys}
    periods["start"], periods["stop"] = tb[:-1].copy(), tb[1:].copy()
    periods["time"] = 0.5 * (periods["start"] + periods["stop"])
    periods["frequency"] = 1.0 / (periods["stop"] - periods["start"]) if n else np.empty(0)
    integrals = all(r in present for r in _INTEGRALS)
    if integrals:
        power_roles, why = [], ""
    else:
        power_roles, why = [], ""
        for j, (p, mm, w) in enumerate((("power1", "M1", "omega10"), ("power2", "M2", "omega21")), start=1):
            if p in present:
                power_roles.append((p,))
            elif mm in present and w in present:
                power_roles.append((mm, w))
            else:
                power_roles, why = (
                    None,
                    (f"joint {j} power: neither {cols[p]!r} nor both {cols[mm]!r} and {cols[w]!r} are recorded"),
                )
                break
    reasons = []
    if "speed" not in present:
        reasons.append(f"column {cols['speed']!r} missing")
    if "thrust" not in present:
        reasons.append(f"column {cols['thrust']!r} missing")
    if power_roles is None:
        reasons.append(why)
    periods["reason"] = "; ".join(reasons)
    budget = all(r in present for r in _m.BUDGET_ROLES)
    periods["budget_reason"] = (
        ""
        if budget
        else (
            "the plant's energy integrals "
            + ", ".join(repr(cols[r]) for r in _m.BUDGET_ROLES)
            + " are not all recorded"
        )
    )

    reactive = budget and all(r in present for r in _m.REACTIVE_BUDGET_ROLES)
    if reactive:
        for key in _m.REACTIVE_BUDGET_KEYS:
            periods[key] = np.full(n, np.nan)

    names = [r for r in _WINDOW_ROLES if r in present]
    stop_effs = {idx: min(float(spec["stop"]), t_end) for idx, spec in enumerate(segments)}
    first_speed: dict[float, float] = {}
    phase_stop: dict[float, float] = {}  # by the segment's effective stop
    need = [
        r
        for r in ["speed", "thrust"]
        + list(_INTEGRALS if integrals else ())
        + list(_m.BUDGET_ROLES if budget else ())
        + list(_m.REACTIVE_BUDGET_ROLES if reactive else ())
        + [r for pr in (power_roles or []) for r in pr]
        if r in present
    ]
    need = list(dict.fromkeys(need))
    levels_seen = dict.fromkeys(_m.REACTIVE_BUDGET_ROLES, False)
    buf: dict[str, np.ndarray] | None = None
    k = 0
    prev: dict[str, np.ndarray] | None = None
    starts0 = float(segments[0]["start"]) if segments else None
    for c in itertools.chain(_with_phase(src, cols, kind, need), [None]):
        if c is not None:
            e = c if prev is None else {r: np.concatenate((prev[r], c[r])) for r in c}
            et = e["time"]
            for se in stop_effs.values():
                if se not in phase_stop and et[-1] >= se:
                    phase_stop[se] = float(np.interp(se, et, e["phi"]))
            if starts0 is not None and "speed" in present and starts0 not in first_speed:
                hit = np.nonzero(c["time"] >= starts0)[0]
                if hit.size:
                    first_speed[starts0] = float(c["speed"][hit[0]])
            prev = {r: a[-1:] for r, a in c.items()}
            buf = c if buf is None else {r: np.concatenate((buf[r], c[r])) for r in buf}
        # the periods that end inside the buffer (all of them at the end)
        bt = buf["time"] if buf is not None else np.empty(0)
        while k < n and (c is None or periods["stop"][k] < bt[-1]):
            ta, tz = periods["start"][k], periods["stop"][k]
            v = buf.get("speed")
            thrust = buf.get("thrust")
            integ = None
            powers = None
            if integrals:
                at = [np.interp([ta, tz], bt, buf[r]) for r in _INTEGRALS]
                integ = (
                    at[0][1] - at[0][0],
                    (at[1][1] + at[2][1]) - (at[1][0] + at[2][0]),
                    (at[3][1] + at[4][1]) - (at[3][0] + at[4][0]),
                )
            elif power_roles is not None:
                powers = [buf[pr[0]] if len(pr) == 1 else buf[pr[0]] * buf[pr[1]] for pr in power_roles]
            _m.period_row(periods, k, bt, v, thrust, powers, ta, tz, integ)
            if budget:
                for key, r in zip(_m.BUDGET_KEYS, _m.BUDGET_ROLES, strict=True):
                    a0, a1 = np.interp([ta, tz], bt, buf[r])
                    periods[key][k] = a1 - a0
            if reactive:
                for key, r in zip(_m.REACTIVE_BUDGET_KEYS, _m.REACTIVE_BUDGET_ROLES, strict=True):
                    a0, a1 = np.interp([ta, tz], bt, buf[r])
                    levels_seen[r] = levels_seen[r] or bool(np.any(buf[r] != 0.0))
                    periods[key][k] = a1 - a0
            k += 1
        if c is None:
            break
        # keep the samples from the one at or before the next period's start
        cut = int(np.searchsorted(bt, periods["start"][k], side="right")) - 1 if k < n else bt.size - 1
        cut = max(0, min(cut, bt.size - 1))
        if cut:
            buf = {r: a[cut:] for r, a in buf.items()}
    if starts0 is not None and "speed" in present and starts0 not in first_speed and prev is not None:
        first_speed[starts0] = float(prev["speed"][-1])
    if reactive and not any(levels_seen.values()):  # the drag plant's: zero throughout, its budget as before
        for key in _m.REACTIVE_BUDGET_KEYS:
            del periods[key]

    # the steady windows start where the speed has settled (from the per-period mean speeds): one more pass
    accs: dict[int, _WindowAcc] = {}
    for idx, spec in enumerate(segments):
        start, stop = float(spec["start"]), float(spec["stop"])
        if stop > start and src.rows >= 2 and t_end > start:
            sel, _ = _m.steady_window(periods, start, stop, stop_effs[idx], spec.get("v_ref"))
            if sel.size:
                accs[idx] = _WindowAcc(
                    float(periods["start"][sel[0]]), float(periods["stop"][sel[-1]]), names, "speed" in present
                )
    if accs:
        prev = None
        for c in _with_phase(src, cols, kind, [r for r in ["speed"] + names if r in present]):
            e = c if prev is None else {r: np.concatenate((prev[r], c[r])) for r in c}
            own = slice(0, None) if prev is None else slice(1, None)
            for acc in accs.values():
                acc.feed(e["time"], e, own)
            if all(a.done for a in accs.values()):
                break
            prev = {r: a[-1:] for r, a in c.items()}

    def window(ta: float, tz: float) -> dict:
        return next(a.st for a in accs.values() if a.ta == ta and a.tz == tz)

    def steps(requests: list) -> None:
        trackers = []
        for seg, start, stop_eff, step_from, reasons_, final in requests:
            delta = _m.step_setup(seg, "speed" in present, step_from, reasons_, final)
            if delta is not None:
                trackers.append(_StepTracker(seg, start, reasons_, step_from, delta, phase_stop[stop_eff]))
        if not trackers:
            return
        for b in vbar_chunks(src, cols, kind, []):
            for tr in trackers:
                tr.feed(b["time"], b["phi"], b["vbar"])
        for tr in trackers:
            tr.finish()

    return _m.assemble(
        segments,
        cols,
        src.rows,
        t_end,
        True,
        kind,
        periods,
        set(names) | ({"speed"} if "speed" in present else set()),
        window,
        lambda start: first_speed.get(start),
        steps,
        head_drag,
    )


class _StepTracker:
    """:func:`cosim.metrics._step_metrics` on the period-averaged speed, sample block by sample block."""

    def __init__(self, seg, start, reasons, step_from, delta, phase_stop):
        self.seg, self.start, self.reasons = seg, start, reasons
        self.step_from, self.delta = step_from, delta
        self.sign = 1.0 if delta > 0 else -1.0
        self.phase_stop = phase_stop
        self.n = 0
        self.y0 = None
        self.prev: tuple[float, float] | None = None
        self.cross: dict[float, float | None] = {}
        self.never: set[float] = set()
        self.peak_y, self.peak_v = -math.inf, math.nan
        self.any_out = self.last_out = False
        self.settle = None

    def feed(self, t: np.ndarray, phi: np.ndarray, vbar: np.ndarray) -> None:
        sel = (t >= self.start - _m.TIME_EPS) & (phi + math.pi <= self.phase_stop + 1e-9) & np.isfinite(vbar)
        tt, vv = t[sel], vbar[sel]
        if not tt.size:
            return
        y = self.sign * (vv - self.step_from) / abs(self.delta)
        if self.n == 0:
            self.y0 = float(y[0])
        et = tt if self.prev is None else np.concatenate(([self.prev[0]], tt))
        ey = y if self.prev is None else np.concatenate(([self.prev[1]], y))
        for level in (_m.RISE_LOW, _m.RISE_HIGH):
            if level in self.cross or level in self.never:
                continue
            s = ey - level
            if self.prev is None and s[0] >= 0.0:
                self.never.add(level)
                continue
            i = np.nonzero(s >= 0.0)[0]
            if i.size:
                i = int(i[0])
                self.cross[level] = float(et[i - 1] + (0.0 - s[i - 1]) / (s[i] - s[i - 1]) * (et[i] - et[i - 1]))
        p = int(np.argmax(y))
        if y[p] > self.peak_y:
            self.peak_y, self.peak_v = float(y[p]), float(vv[p])
        out = np.abs(ey - 1.0) > _m.SETTLING_BAND
        self.any_out = self.any_out or bool(out.any())
        j = np.nonzero(out[:-1] & ~out[1:])[0]
        if j.size:
            j = int(j[-1])
            e0, e1 = (abs(ey[j] - 1.0) - _m.SETTLING_BAND, abs(ey[j + 1] - 1.0) - _m.SETTLING_BAND)
            self.settle = float(et[j] + e0 / (e0 - e1) * (et[j + 1] - et[j]))
        self.last_out = bool(out[-1])
        self.n += int(tt.size)
        self.prev = (float(tt[-1]), float(y[-1]))

    def finish(self) -> None:
        _m.step_result(
            self.seg,
            self.start,
            self.reasons,
            self.n,
            self.y0,
            self.cross.get(_m.RISE_LOW),
            self.cross.get(_m.RISE_HIGH),
            self.peak_y,
            self.peak_v,
            self.last_out,
            self.any_out,
            self.settle if not self.last_out else None,
        )
