"""PNG figures of a run, one per quantity, every variant overlaid (the kinds of the paper's Figs. 5-11, 13-15).

Figures (file names): ``speed.png`` (forward speed, raw and period-averaged, vs the set speed; Figs. 5, 6, 13),
``theta10.png`` (joint-1 angle vs its reference, a few periods at the end of each segment; Figs. 7, 14),
``omega21.png`` (tail angular velocity; Fig. 8), ``M2.png`` (tail torque; Fig. 9), ``spindle.png`` (virtual
spindle feedback e1, e2; Fig. 10), ``efficiency.png`` (efficiency per tail-beat period, both definitions of
``docs/metrics.md``; Figs. 11, 15), ``gait_table.png`` (the controller's gait tables, frequency and amplitude
against the commanded speed, with each variant's steady operating points; Fig. 4), ``power_budget.png`` (where
the net joint work goes, per variant and segment). A figure whose columns no variant recorded is skipped.

Variants that coincide stay visible: each has its own colour and line style (later ones dashed over earlier
ones), and with both a ``PM`` and a ``VMM`` variant the speed and oscillation figures add a VMM − PM panel.
The spindle figure leaves out variants whose recorded stiffness never changes (PM: the spindle does not act).

Matplotlib is used through its object API with the Agg canvas (no pyplot, no display; the one rc setting it
needs is set only while it saves). Long series are decimated for drawing only; metrics always use every sample. The
figures are drawn from a
:class:`PlotSeries` per variant, collected chunk by chunk (:mod:`cosim.analysis.streamed`) from a result CSV
(:func:`plot_csvs`, what the master uses: memory does not grow with the run's length) or from in-memory
tables (:func:`plot_variants`) by the same code.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from . import metrics as _m
from .streamed import Columns

#: At most this many points per drawn line of a whole run.
MAX_POINTS = 6000
#: Vertices per piece of a drawn line (see :func:`_line`).
LINE_PIECE = 200
#: Periods shown in each segment's zoom window.
ZOOM_PERIODS = 3
_COLOURS = ("tab:blue", "tab:red", "tab:green", "tab:orange", "tab:purple", "tab:brown", "tab:pink", "tab:gray")


#: Line style per variant: solid first, later ones dashed, dash-dotted, dotted, so coinciding lines show both.
_STYLES = ("-", (0, (5, 2.5)), "-.", ":")
#: The difference panels compare these two variants when both are drawn.
_DIFFERENCE = ("VMM", "PM")


def _line(ax, t, y, **style) -> None:
    """``ax.plot(t, y, **style)``, in pieces of at most :data:`LINE_PIECE` vertices that share their end vertices.

    Agg rasterises a line in one piece, with memory growing with its drawn length: the decimated whole-run line
    of a long run zigzags over the full height, and drawn whole took about 100 MB more at 600 s than at 30 s.
    Each piece is rasterised on its own, so the peak stays that of a short run. Not matplotlib's
    ``agg.path.chunksize``: its chunks leave out the segments between them, gaps in the drawn line.
    """
    t, y = np.asarray(t), np.asarray(y)
    if t.size <= LINE_PIECE:
        ax.plot(t, y, **style)
        return
    label = style.pop("label", None)
    style.setdefault("solid_capstyle", "round")  # the joins of the pieces as smooth as within one
    for k, i0 in enumerate(range(0, t.size - 1, LINE_PIECE - 1)):
        piece = slice(i0, i0 + LINE_PIECE)
        ax.plot(t[piece], y[piece], label=label if k == 0 else "_nolegend_", **style)


def _colour(k: int) -> str:
    return _COLOURS[k % len(_COLOURS)]


def _style(k: int, lw: float) -> dict:
    """Colour, line style and width of variant k: the first drawn widest, so a dashed line on top shows both."""
    return {"color": _colour(k), "ls": _STYLES[k % len(_STYLES)], "lw": lw * (1.5 if k == 0 else 1.0)}


def _difference(series: dict[str, "PlotSeries"], get) -> tuple[np.ndarray, np.ndarray] | None:
    """VMM - PM of the line ``get(series)`` gives ((t, y) or None), on PM's samples; None unless both exist."""
    a, b = (series.get(n) for n in _DIFFERENCE)
    la, lb = (get(x) if x is not None else None for x in (a, b))
    if la is None or lb is None or la[0].size < 2 or lb[0].size < 2:
        return None
    t = lb[0]
    inside = (t >= la[0][0]) & (t <= la[0][-1])
    return t[inside], np.interp(t[inside], la[0], la[1]) - lb[1][inside]


def _beat_difference(series: dict[str, "PlotSeries"], role: str):
    """VMM - PM of the per-beat amplitude and mean of ``role``, at PM's beat mid-times (VMM's interpolated):
    ``(t, d_amplitude, d_mean)``, or None unless both have them. Not the instantaneous difference: two runs whose
    beat frequencies differ slightly drift apart in phase, and their difference then grows to the full swing
    without the controllers differing."""
    a, b = (series.get(n) for n in _DIFFERENCE)
    if a is None or b is None or role not in a.beats or role not in b.beats:
        return None
    ta, tb = a.beats["time"], b.beats["time"]
    if ta.size < 2 or tb.size < 2:
        return None
    inside = (tb >= ta[0]) & (tb <= ta[-1])
    t = tb[inside]
    (amp_a, mean_a), (amp_b, mean_b) = a.beats[role], b.beats[role]
    return t, np.interp(t, ta, amp_a) - amp_b[inside], np.interp(t, ta, mean_a) - mean_b[inside]


def _segment_lines(ax, segments: list[dict]) -> None:
    for seg in segments[1:]:
        ax.axvline(float(seg["start"]), color="0.6", lw=0.8, ls=":")


def _last_time(src: Columns, cols: dict[str, str]) -> float:
    last = -math.inf
    for c in src.chunks([cols["time"]]):
        last = float(c[cols["time"]][-1])
    return last


def _zoom_windows(sources: dict[str, Columns], segments: list[dict], cols: dict[str, str]) -> list[tuple[float, float]]:
    """The last ZOOM_PERIODS whole periods of each segment (from the first variant with a phase), else 1.5 s."""
    bounds = None
    t_end = -math.inf
    for src in sources.values():
        if cols["time"] not in src.names or src.rows < 2:
            continue
        kind = _m.phase_kind({r for r, n in cols.items() if n in src.names})
        if bounds is None and kind is not None:
            bounds, last = _m.boundaries(src, cols, kind)
        elif bounds is None:
            table = src.whole(src.names)
            phase, _ = _m.reference_phase(table, cols)
            last = float(table[cols["time"]][-1])
            if phase is not None:
                bounds = _m.period_boundaries(table[cols["time"]], phase)
        else:
            last = _last_time(src, cols)
        t_end = max(t_end, last)
    windows = []
    for seg in segments:
        start, stop = float(seg["start"]), min(float(seg["stop"]), t_end)
        inside = bounds[(bounds >= start) & (bounds <= stop + 1e-9)] if bounds is not None else np.empty(0)
        if inside.size > ZOOM_PERIODS:
            windows.append((float(inside[-ZOOM_PERIODS - 1]), float(inside[-1])))
        else:
            windows.append((max(start, stop - 1.5), stop))
    return windows


#: Roles drawn: whole-run lines (decimated) and zoom windows (every sample).
_LINE_ROLES = ("speed", "theta10", "omega21", "M2", "e1", "e2")
_ZOOM_ROLES = ("theta10", "theta10_ref", "omega21", "M2", "e1", "e2")


@dataclass
class PlotSeries:
    """What the figures draw of one variant, collected chunk by chunk (bounded by :data:`MAX_POINTS` and the
    zoom windows, whatever the run's length).

    lines: role -> (t, y) every ``stride``-th sample of the run; vbar: the period-averaged speed at the same
    samples; zoom: role -> one (t, y) per zoom window, every sample; v_ref: the set speed's samples where it
    changes (and the first and last); efficiency: per-period ``time``, ``efficiency_positive``,
    ``efficiency_printed`` arrays (None when unavailable); lags: segment index -> joint-1 lag [deg].
    """

    lines: dict[str, tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)
    vbar: tuple[np.ndarray, np.ndarray] | None = None
    zoom: dict[str, list[tuple[np.ndarray, np.ndarray]]] = field(default_factory=dict)
    v_ref: tuple[np.ndarray, np.ndarray] | None = None
    efficiency: dict[str, np.ndarray] | None = None
    lags: dict[int, float] = field(default_factory=dict)
    windows: list[tuple[float, float]] = field(default_factory=list)
    #: whether the recorded stiffness k1 or k2 ever changed (the spindle acts); None without those columns
    stiffness_varies: bool | None = None
    #: per segment: the metrics' steady values (mean_speed, mean_frequency, theta10_ref_amplitude, power_budget)
    steady: list[dict] = field(default_factory=list)
    #: per whole tail-beat period (the metrics' periods), from every sample: ``time`` (mid-period) [s], and per
    #: role of the whole-run lines but the speed ``(amplitude, mean)``: half the peak-to-peak and the mean
    beats: dict[str, Any] = field(default_factory=dict)


def collect(src: Columns, cols: dict[str, str], windows: list[tuple[float, float]], metrics: dict | None) -> PlotSeries:
    """The :class:`PlotSeries` of one variant's record; ``metrics`` its
    :func:`cosim.analysis.metrics.compute_metrics`."""
    out = PlotSeries(windows=list(windows))
    present = {r for r, n in cols.items() if n in src.names}
    roles = [r for r in dict.fromkeys(_LINE_ROLES + _ZOOM_ROLES + ("v_ref", "k1", "k2")) if r in present]
    k_range = {r: [math.inf, -math.inf] for r in ("k1", "k2") if r in present}
    stride = max(1, math.ceil(src.rows / MAX_POINTS))
    kind = _m.phase_kind(present)
    whole_vbar = None
    if "speed" in present and kind is not None:
        blocks = _m.vbar_chunks(src, cols, kind, [r for r in roles if r != "speed"])
    else:
        if "speed" in present:  # a phase from theta10_ref crossings: the speed and its phase whole
            whole_vbar = _m.period_averaged_speed(src.whole(src.names), cols)
        blocks = _indexed(src, cols, roles)
    lines: dict[str, list] = {r: [] for r in roles if r in _LINE_ROLES}
    vbar: list = []
    zoom: dict[str, list[list]] = {r: [[] for _ in windows] for r in roles if r in _ZOOM_ROLES}
    vref = _SetPointChanges()
    series = (metrics or {}).get("efficiency_series") or {}
    starts = np.asarray(series.get("start") or [], dtype=float)
    stops = np.asarray(series.get("stop") or [], dtype=float)
    per_beat = {r: _BeatStats(starts.size) for r in lines if r != "speed"} if starts.size else {}
    for b in blocks:
        t, i = b["time"], b["index"]
        keep = i % stride == 0
        for r in lines:
            lines[r].append((t[keep], b[r][keep]))
        if per_beat:
            k = np.searchsorted(starts, t, side="right") - 1
            inside = (k >= 0) & (t <= stops[np.clip(k, 0, None)])
            for r, acc in per_beat.items():
                acc.add(k[inside], b[r][inside])
        for r, rng in k_range.items():
            rng[0], rng[1] = min(rng[0], float(np.min(b[r]))), max(rng[1], float(np.max(b[r])))
        if "vbar" in b:
            vbar.append((t[keep], b["vbar"][keep]))
        elif whole_vbar is not None:
            vbar.append((t[keep], whole_vbar[i[keep]]))
        for j, (ta, tb) in enumerate(windows):
            sel = (t >= ta) & (t <= tb)
            if sel.any():
                for r in zoom:
                    zoom[r][j].append((t[sel], b[r][sel]))
        if "v_ref" in b:
            vref.feed(t, b["v_ref"])
    cat = lambda parts: (np.concatenate([p[0] for p in parts]), np.concatenate([p[1] for p in parts]))  # noqa: E731
    out.lines = {r: cat(p) for r, p in lines.items() if p}
    if vbar:
        out.vbar = cat(vbar)
    out.zoom = {r: [cat(p) if p else (np.empty(0), np.empty(0)) for p in per] for r, per in zoom.items()}
    if vref.parts:
        out.v_ref = vref.result(cat)
    if k_range:
        out.stiffness_varies = any(hi > lo for lo, hi in k_range.values())
    if per_beat:
        out.beats = {"time": 0.5 * (starts + stops), **{r: acc.result() for r, acc in per_beat.items()}}
    if metrics is not None:
        _from_metrics(out, metrics)
    return out


def _from_metrics(out: PlotSeries, metrics: dict) -> None:
    """What the plots take from a variant's metrics: the steady segments, the efficiency series, the lags."""
    keys = ("mean_speed", "mean_frequency", "theta10_ref_amplitude", "power_budget", "start", "stop", "v_ref")
    out.steady = [{k: seg.get(k) for k in keys} for seg in metrics.get("segments") or []]
    series = metrics.get("efficiency_series") or {}
    if not series.get("reason") and series.get("time"):
        out.efficiency = {
            k: np.array([np.nan if x is None else x for x in series[k]], dtype=float)
            for k in ("time", "efficiency_positive", "efficiency_printed")
        }
    for j, seg in enumerate(metrics.get("segments") or []):
        if seg.get("phase_lag_joint1_deg") is not None:
            out.lags[j] = seg["phase_lag_joint1_deg"]


class _SetPointChanges:
    """The samples of v_ref on either side of each change (and its first and last), block by block: the set
    speed drawn as steps without all its samples."""

    def __init__(self) -> None:
        self.parts: list = []
        self.prev: tuple[np.ndarray, np.ndarray] | None = None

    def feed(self, t: np.ndarray, v_ref: np.ndarray) -> None:
        prev = self.prev
        et = t if prev is None else np.concatenate((prev[0], t))
        ey = v_ref if prev is None else np.concatenate((prev[1], v_ref))
        change = np.nonzero(ey[1:] != ey[:-1])[0]
        mark = np.zeros(et.size, dtype=bool)
        mark[change] = mark[change + 1] = True
        if prev is None:
            mark[0] = True
        else:
            mark[0] = False  # the previous block's last sample: marked there if needed
            if change.size and change[0] == 0:
                self.parts.append((prev[0], prev[1]))
        self.parts.append((et[mark], ey[mark]))
        self.prev = (t[-1:], v_ref[-1:])

    def result(self, cat) -> tuple[np.ndarray, np.ndarray]:
        t, y = cat(self.parts)
        prev = self.prev
        if prev is not None and (not t.size or t[-1] != prev[0][0]):
            t, y = np.append(t, prev[0]), np.append(y, prev[1])
        t, idx = np.unique(t, return_index=True)  # a sample marked twice (both ends of a change) once
        return t, y[idx]


class _BeatStats:
    """Running maximum, minimum and sum of a signal per tail-beat period, chunk by chunk."""

    def __init__(self, n: int):
        self.hi, self.lo = np.full(n, -np.inf), np.full(n, np.inf)
        self.sum, self.count = np.zeros(n), np.zeros(n)

    def add(self, k: np.ndarray, y: np.ndarray) -> None:
        np.maximum.at(self.hi, k, y)
        np.minimum.at(self.lo, k, y)
        np.add.at(self.sum, k, y)
        np.add.at(self.count, k, 1.0)

    def result(self) -> tuple[np.ndarray, np.ndarray]:
        with np.errstate(invalid="ignore", divide="ignore"):
            seen = self.count > 0
            amplitude = np.where(seen, 0.5 * (self.hi - self.lo), np.nan)
            return amplitude, np.where(seen, self.sum / np.maximum(self.count, 1.0), np.nan)


def _indexed(src: Columns, cols: dict[str, str], roles: list[str]):
    """Chunks ``{role: array, "index"}`` of time and ``roles``."""
    first = 0
    want = list(dict.fromkeys(["time"] + roles))
    for c in src.chunks([cols[r] for r in want]):
        b = {r: c[cols[r]] for r in want}
        b["index"] = np.arange(first, first + b["time"].size)
        first += b["time"].size
        yield b


def _set_speed(series: dict[str, PlotSeries], segments: list[dict]):
    for s in series.values():
        if s.v_ref is not None:
            return s.v_ref
    if segments:
        ts = [float(s["start"]) for s in segments] + [float(segments[-1]["stop"])]
        vs = [s.get("v_ref") for s in segments]
        if all(v is not None for v in vs):
            return np.repeat(ts, 2)[1:-1], np.repeat(np.asarray(vs, dtype=float), 2)
    return None


def _speed_figure(series: dict[str, PlotSeries], segments, cols) -> Figure | None:
    if not any("speed" in s.lines for s in series.values()):
        return None
    diff = _difference(series, lambda s: s.vbar)
    fig = Figure(figsize=(10, 7.4 if diff is not None else 5.4), layout="constrained")
    if diff is not None:
        ax, dax = fig.subplots(2, 1, sharex=True, height_ratios=[3, 1])
    else:
        ax, dax = fig.add_subplot(), None
    for k, (name, s) in enumerate(series.items()):
        if "speed" not in s.lines:
            continue
        _line(ax, *s.lines["speed"], color=_colour(k), lw=0.6, alpha=0.35, label=f"{name}: v (raw)")
        if s.vbar is not None:
            _line(ax, *s.vbar, **_style(k, 1.6), label=f"{name}: v averaged over one tail beat")
    if dax is not None:
        _line(dax, *diff, color="k", lw=1.0)
        dax.axhline(0.0, color="0.6", lw=0.8)
        _segment_lines(dax, segments)
        dax.set(xlabel="time t [s]", ylabel="VMM - PM [m/s]", title="Difference of the beat-averaged speeds")
        dax.title.set_fontsize(9)
        dax.grid(alpha=0.3)
    ref = _set_speed(series, segments)
    if ref is not None:
        ax.plot(*ref, color="k", lw=1.2, ls="--", label="set speed v*")
    _segment_lines(ax, segments)
    ax.set(xlabel="time t [s]", ylabel="forward speed v [m/s]", title="Forward speed vs set speed")
    ax.grid(alpha=0.3)
    fig.legend(*ax.get_legend_handles_labels(), loc="outside lower center", ncol=3, fontsize=8)
    return fig


def _oscillation_figure(
    series: dict[str, PlotSeries], segments, windows, roles: list[tuple[str, str | None, str, str]], title: str
) -> Figure | None:
    """Per role: a row with the whole run and a row of zoom windows (the last periods of each segment).

    roles: (role, reference role or None, symbol, unit).
    """
    present = [r for r in roles if any(r[0] in s.lines for s in series.values())]
    if not present:
        return None
    nz = max(len(windows), 1)
    diffs = {r[0]: _beat_difference(series, r[0]) for r in present}
    rows = 3 if any(d is not None for d in diffs.values()) else 2
    fig = Figure(figsize=(max(10, 3.4 * nz), 1.8 * rows * len(present) + 0.6), layout="constrained")
    ratios = [1.0, 1.1, 0.6][:rows] * len(present)
    grid = fig.add_gridspec(rows * len(present), nz, height_ratios=ratios)
    lags: dict[int, list[str]] = {}
    if any(r[1] == "theta10_ref" for r in present):  # joint-1 lag per segment, as in the metrics
        for name, s in series.items():
            for j, lag in s.lags.items():
                lags.setdefault(j, []).append(f"{name} {lag:.1f}°")
    legend_axis = None
    for row, (role, ref_role, symbol, unit) in enumerate(present):
        full = fig.add_subplot(grid[rows * row, :])
        zooms = [fig.add_subplot(grid[rows * row + 1, j]) for j in range(len(windows))]
        for k, (name, s) in enumerate(series.items()):
            if role not in s.lines:
                continue
            label = f"{name}: {symbol}"
            _line(full, *s.lines[role], **_style(k, 0.6), label=label)
            refs = s.zoom.get(ref_role) if ref_role else None
            for j, ax in enumerate(zooms):
                _line(ax, *s.zoom[role][j], **_style(k, 1.3), label=label)
                if refs is not None:
                    _line(
                        ax,
                        *refs[j],
                        color=_colour(k),
                        lw=0.9,
                        ls=":",
                        alpha=0.8,
                        label=f"{name}: {symbol}* (reference)",
                    )
        if rows == 3:
            dax = fig.add_subplot(grid[rows * row + 2, :], sharex=full)
            if diffs[role] is not None:
                t, d_amp, d_mean = diffs[role]
                _line(dax, t, d_amp, color="k", lw=1.0, marker=".", ms=2, label="amplitude (half peak-to-peak)")
                _line(dax, t, d_mean, color="tab:purple", lw=1.0, ls="--", label="mean")
                dax.legend(fontsize=7, loc="best", ncol=2)
            dax.axhline(0.0, color="0.6", lw=0.8)
            _segment_lines(dax, segments)
            dax.set(
                xlabel="time t [s]",
                ylabel=f"VMM - PM [{unit}]",
                title=f"{symbol}: VMM - PM per tail beat (each run's own beats, so a drift of phase does not enter)",
            )
            dax.title.set_fontsize(9)
            dax.grid(alpha=0.3)
        _segment_lines(full, segments)
        full.set(ylabel=f"{symbol} [{unit}]", xlabel="time t [s]", title=f"{symbol}: whole run")
        full.grid(alpha=0.3)
        for j, (ax, _) in enumerate(zip(zooms, windows, strict=False)):
            seg = segments[j] if j < len(segments) else {}
            vr = seg.get("v_ref")
            head = f"segment {j + 1}" + (f" (v* = {vr:g} m/s)" if vr is not None else "") + ", last periods"
            if ref_role == "theta10_ref" and j in lags:  # two variants a line: the title stays within its axes
                pairs = [", ".join(lags[j][i : i + 2]) for i in range(0, len(lags[j]), 2)]
                head += "\nlag behind reference: " + ",\n".join(pairs)
            ax.set(xlabel="time t [s]", ylabel=f"{symbol} [{unit}]", title=head)
            ax.title.set_fontsize(9)
            ax.grid(alpha=0.3)
        if legend_axis is None:
            legend_axis = zooms[0] if zooms else full
    handles, labels = legend_axis.get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncol=min(4, max(1, len(labels))), fontsize=8)
    fig.suptitle(title)
    return fig


def _efficiency_figure(series: dict[str, PlotSeries], segments) -> Figure | None:
    fig = Figure(figsize=(10, 5.4), layout="constrained")
    ax = fig.add_subplot()
    values = []
    for k, (name, s) in enumerate(series.items()):
        if s.efficiency is None:
            continue
        tm = s.efficiency["time"]
        pos, printed = 100.0 * s.efficiency["efficiency_positive"], 100.0 * s.efficiency["efficiency_printed"]
        marks = ("o", "s", "^", "D")[k % 4]
        ax.plot(
            tm,
            pos,
            **_style(k, 1.3),
            marker=marks,
            ms=3.5 - k % 2,
            mfc="none" if k else None,
            label=f"{name}: positive joint power only",
        )
        ax.plot(
            tm,
            printed,
            color=_colour(k),
            lw=0.9,
            ls="--",
            marker="x",
            ms=3,
            label=f"{name}: as printed (Eq. 9-11, net joint work)",
        )
        values.extend(x for x in np.concatenate((pos, printed)) if math.isfinite(x))
    if not values:
        return None
    lo, hi = np.percentile(values, [2, 98])
    pad = 0.15 * max(hi - lo, 1.0)
    ax.set_ylim(lo - pad, hi + pad)  # keep start-up outliers of the net-work ratio from flattening the rest
    _segment_lines(ax, segments)
    ax.set(
        xlabel="time t [s] (mid-period)",
        ylabel="propulsive efficiency eta [%]",
        title="Propulsive efficiency per tail-beat period (both definitions)",
    )
    ax.grid(alpha=0.3)
    fig.legend(*ax.get_legend_handles_labels(), loc="outside lower center", ncol=2, fontsize=8)
    return fig


#: The power budget's terms in the order they are stacked, with their labels and colours.
_BUDGET_TERMS = (
    ("tail_plate_loss", "tail plate drag loss", "tab:blue"),
    ("body_plate_loss", "body plate drag loss", "tab:cyan"),
    ("head_drag_loss", "head drag loss", "tab:orange"),
    ("kinetic_energy_change", "change of kinetic energy", "tab:gray"),
    ("flow_work", "work of the flow (minus)", "tab:green"),
)


def _gait_table_figure(series: dict[str, PlotSeries]) -> Figure:
    """The controller's gait tables (Fig. 4): frequency and amplitude scale against the commanded speed, at the
    controller's default parameters, with each variant's steady operating points."""
    from fmus.controller.model import FishControllerParameters, make_table

    p = FishControllerParameters()
    tables = (
        (make_table(p), "robot table (measured on the plant, default)", "-"),
        (make_table(FishControllerParameters(table="bio", v_cmd_max=0.7)), "bio table (Bainbridge, St = 0.3)", "--"),
    )
    fig = Figure(figsize=(10, 6.4), layout="constrained")
    af, aa = fig.subplots(2, 1, sharex=True)
    for tb, label, ls in tables:
        af.plot(tb.v, tb.f, color="k", ls=ls, lw=1.2, marker="." if ls == "-" else None, ms=4, label=label)
        aa.plot(tb.v, tb.a, color="k", ls=ls, lw=1.2, marker="." if ls == "-" else None, ms=4, label=label)
    for k, (name, s) in enumerate(series.items()):
        pts = [x for x in s.steady if x.get("mean_speed") is not None and x.get("mean_frequency") is not None]
        if not pts:
            continue
        v = [x["mean_speed"] for x in pts]
        marker = ("o", "s", "^", "D")[k % 4]
        style = {"color": _colour(k), "marker": marker, "ls": "none", "ms": 8 - 2 * (k % 3), "mfc": "none"}
        af.plot(v, [x["mean_frequency"] for x in pts], **style, label=f"{name}: steady (mean speed, frequency)")
        amp = [(x["mean_speed"], x["theta10_ref_amplitude"] / p.A1) for x in pts if x.get("theta10_ref_amplitude")]
        if amp:
            aa.plot(*zip(*amp, strict=True), **style, label=f"{name}: steady (mean speed, a)")
    af.set(
        xlabel="commanded speed v_cmd [m/s]",
        ylabel="tail-beat frequency f [Hz]",
        title="Gait table (Fig. 4): the speed loop's command to the gait",
    )
    aa.set(xlabel="commanded speed v_cmd; operating points at the mean speed [m/s]", ylabel="amplitude scale a [1]")
    for ax in (af, aa):
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc="upper left")
    return fig


def _wrap_name(name: str, width: int = 9) -> str:
    """A variant's name broken after underscores into lines of about ``width`` characters (tick labels side by side)."""
    lines = [""]
    for part in name.split("_"):
        piece = part if not lines[-1] else "_" + part
        if lines[-1] and len(lines[-1]) + len(piece) > width:
            lines[-1] += "_"
            lines.append(part)
        else:
            lines[-1] += piece
    return "\n".join(lines)


def _power_budget_figure(series: dict[str, PlotSeries]) -> Figure | None:
    """Stacked shares of the net joint work per variant and segment, and the small terms with the useful work."""
    bars = [(name, j, x) for name, s in series.items() for j, x in enumerate(s.steady) if x.get("power_budget")]
    if not bars:
        return None
    fig = Figure(figsize=(max(10, 1.3 * len(bars) + 4), 5.6), layout="constrained")
    ax, small = fig.subplots(1, 2, width_ratios=[1, 1.4])
    labels = [
        f"{_wrap_name(name)}\nseg. {j + 1}" + (f"\n{x['v_ref']:g} m/s" if x.get("v_ref") is not None else "")
        for name, j, x in bars
    ]
    pos = np.arange(len(bars))
    up, down = np.zeros(len(bars)), np.zeros(len(bars))
    for key, label, colour in _BUDGET_TERMS:
        share = 100.0 * np.array([x["power_budget"][key] or 0.0 for _, _, x in bars])
        bottom = np.where(share >= 0, up, down)
        ax.bar(pos, share, 0.6, bottom=bottom, color=colour, label=label)
        up, down = up + np.maximum(share, 0), down + np.minimum(share, 0)
    ax.axhline(100.0, color="k", lw=0.8, ls=":")
    ax.axhline(0.0, color="k", lw=0.8)
    ax.set(xticks=pos, ylabel="share of the net joint work [%]", title="Power budget (sums to 100 %)")
    ax.set_xticklabels(labels, fontsize=8)
    ax.grid(alpha=0.3, axis="y")
    terms = [t for t in _BUDGET_TERMS[1:]] + [("useful_work", "useful work (thrust x speed, Eq. 11)", "tab:red")]
    width = 0.8 / len(terms)
    for i, (key, label, colour) in enumerate(terms):
        share = [100.0 * (x["power_budget"].get(key) or 0.0) for _, _, x in bars]
        hatch = "//" if key == "useful_work" else None
        small.bar(
            pos + (i - (len(terms) - 1) / 2) * width,
            share,
            width,
            color=colour,
            hatch=hatch,
            label=label,
            edgecolor="k" if hatch else None,
            lw=0.5,
        )
    small.axhline(0.0, color="k", lw=0.8)
    small.set(
        xticks=pos,
        ylabel="share of the net joint work [%]",
        title="The smaller terms, and the useful work (not a further sink)",
    )
    small.set_xticklabels(labels, fontsize=8)
    small.grid(alpha=0.3, axis="y")
    handles, names = ax.get_legend_handles_labels()
    h2, n2 = small.get_legend_handles_labels()
    fig.legend(handles + h2[-1:], names + n2[-1:], loc="outside lower center", ncol=3, fontsize=8)
    return fig


def collect_all(
    sources: dict[str, Columns],
    segments: list[dict],
    columns: dict[str, str] | None = None,
    metrics: dict[str, dict | None] | None = None,
) -> dict[str, PlotSeries]:
    """:func:`collect` of every variant, with the zoom windows shared; metrics computed where not given."""
    cols = _m.resolve_columns(columns)
    sources = {k: src for k, src in sources.items() if cols["time"] in src.names and src.rows > 1}
    windows = _zoom_windows(sources, segments, cols)
    series = {}
    for name, src in sources.items():
        m = (metrics or {}).get(name)
        if m is None:
            try:
                m = _m.metrics_from_columns(src, segments, columns)
            except ValueError:
                m = None
        series[name] = collect(src, cols, windows, m)
    return series


def figures_of(
    series: dict[str, PlotSeries], segments: list[dict], windows: list[tuple[float, float]] | None = None
) -> dict[str, Figure]:
    """The figures of collected series, keyed by file stem; quantities no variant recorded are left out."""
    if windows is None:
        windows = next((s.windows for s in series.values()), [])
    makers = {
        "speed": lambda: _speed_figure(series, segments, None),
        "theta10": lambda: _oscillation_figure(
            series,
            segments,
            windows,
            [("theta10", "theta10_ref", "theta10", "rad")],
            "Joint-1 angle (head to body) vs its reference",
        ),
        "omega21": lambda: _oscillation_figure(
            series,
            segments,
            windows,
            [("omega21", None, "omega21", "rad/s")],
            "Tail angular velocity (tail relative to body)",
        ),
        "M2": lambda: _oscillation_figure(
            series, segments, windows, [("M2", None, "M2", "N.m")], "Tail (joint-2) torque"
        ),
        "spindle": lambda: _oscillation_figure(
            {n: s for n, s in series.items() if s.stiffness_varies is not False},  # the spindle acts: VMM
            segments,
            windows,
            [("e1", None, "e1", "1"), ("e2", None, "e2", "1")],
            "Virtual spindle feedback (variants where it changes the stiffness)",
        ),
        "efficiency": lambda: _efficiency_figure(series, segments),
        "gait_table": lambda: _gait_table_figure(series) if any(s.lines for s in series.values()) else None,
        "power_budget": lambda: _power_budget_figure(series),
    }
    figures = {}
    for name, make in makers.items():
        fig = make()
        if fig is not None:
            figures[name] = fig
    return figures


def build_figures(
    tables: dict[str, dict[str, np.ndarray]], segments: list[dict], columns: dict[str, str] | None = None
) -> dict[str, Figure]:
    """The figures of in-memory tables as matplotlib objects, keyed by file stem (see :func:`figures_of`)."""
    cols = _m.resolve_columns(columns)
    sources = {k: Columns.from_table(tb, list(cols.values())) for k, tb in tables.items()}
    metrics = {}
    for k, tb in tables.items():
        try:
            metrics[k] = _m.compute_metrics(tb, segments, cols)
        except ValueError:
            metrics[k] = None
    return figures_of(collect_all(sources, segments, columns, metrics), segments)


def _save(figures: dict[str, Figure], out_dir: Path) -> list[Path]:
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = []
    for name, fig in figures.items():
        FigureCanvasAgg(fig)
        path = out_dir / f"{name}.png"
        fig.savefig(path, dpi=110)
        paths.append(path)
    return paths


def plot_variants(
    tables: dict[str, dict[str, np.ndarray]], out_dir: Path, segments: list[dict], columns: dict[str, str] | None = None
) -> list[Path]:
    """Write one PNG per quantity with all variants overlaid.

    Parameters
    ----------
    tables : dict of str to dict
        Variant name -> result table (as for :func:`cosim.analysis.metrics.compute_metrics`).
    out_dir : Path
        Folder for the PNGs (created if missing).
    segments : list of dict
        Set-point segments ``{"start", "stop", "v_ref"}`` [s, s, m/s].
    columns : dict of str to str, optional
        Role -> column name overrides.

    Returns
    -------
    list of Path
        The files written, in the order speed, theta10, omega21, M2, spindle, efficiency, gait_table,
        power_budget (missing ones skipped).
    """
    return _save(build_figures(tables, segments, columns), out_dir)


def plot_csvs(
    csvs: dict[str, Path],
    out_dir: Path,
    segments: list[dict],
    columns: dict[str, str] | None = None,
    metrics: dict[str, dict | None] | None = None,
) -> list[Path]:
    """:func:`plot_variants` of result CSVs (variant name -> path), read in chunks: memory does not grow with
    the runs' length. ``metrics``: variant name -> its metrics, if already computed (the joint-1 lags and the
    efficiency per period are taken from them)."""
    cols = _m.resolve_columns(columns)
    sources = {k: Columns.from_csv(p, list(cols.values())) for k, p in csvs.items()}
    try:
        return _save(figures_of(collect_all(sources, segments, columns, metrics), segments), out_dir)
    finally:
        for src in sources.values():
            src.close()
