"""PNG figures of a run, one per quantity, every variant overlaid (the kinds of the paper's Figs. 5-11, 13-15).

Figures (file names): ``speed.png`` (forward speed, raw and period-averaged, vs the set speed; Figs. 5, 6, 13),
``theta10.png`` (joint-1 angle vs its reference, a few periods at the end of each segment; Figs. 7, 14),
``omega21.png`` (tail angular velocity; Fig. 8), ``M2.png`` (tail torque; Fig. 9), ``spindle.png`` (virtual
spindle feedback e1, e2; Fig. 10), ``efficiency.png`` (efficiency per tail-beat period, both definitions of
``docs/metrics.md``; Figs. 11, 15). A figure whose columns no variant recorded is skipped.

Matplotlib is used through its object API with the Agg canvas (no pyplot, no display, no global state).
Long series are decimated for drawing only; metrics always use every sample.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from . import metrics as _m

#: At most this many points per drawn line of a whole run.
MAX_POINTS = 6000
#: Periods shown in each segment's zoom window.
ZOOM_PERIODS = 3
_COLOURS = ("tab:blue", "tab:red", "tab:green", "tab:orange", "tab:purple", "tab:brown", "tab:pink", "tab:gray")


def _decimate(t: np.ndarray, y: np.ndarray, max_points: int = MAX_POINTS):
    stride = max(1, math.ceil(t.size / max_points))
    return t[::stride], y[::stride]


def _colour(k: int) -> str:
    return _COLOURS[k % len(_COLOURS)]


def _segment_lines(ax, segments: list[dict]) -> None:
    for seg in segments[1:]:
        ax.axvline(float(seg["start"]), color="0.6", lw=0.8, ls=":")


def _zoom_windows(tables: dict, segments: list[dict], cols: dict[str, str]) -> list[tuple[float, float]]:
    """The last ZOOM_PERIODS whole periods of each segment (from the first variant with a phase), else 1.5 s."""
    bounds = None
    t_end = -math.inf
    for table in tables.values():
        t = _m._get(table, cols, "time")
        if t is None or t.size < 2:
            continue
        t_end = max(t_end, float(t[-1]))
        if bounds is None:
            phase, _ = _m.reference_phase(table, cols)
            if phase is not None:
                bounds = _m.period_boundaries(t, phase)
    windows = []
    for seg in segments:
        start, stop = float(seg["start"]), min(float(seg["stop"]), t_end)
        inside = bounds[(bounds >= start) & (bounds <= stop + 1e-9)] if bounds is not None else np.empty(0)
        if inside.size > ZOOM_PERIODS:
            windows.append((float(inside[-ZOOM_PERIODS - 1]), float(inside[-1])))
        else:
            windows.append((max(start, stop - 1.5), stop))
    return windows


def _set_speed(tables: dict, segments: list[dict], cols: dict[str, str]):
    for table in tables.values():
        t, vr = _m._get(table, cols, "time"), _m._get(table, cols, "v_ref")
        if t is not None and vr is not None:
            return t, vr
    if segments:
        ts = [float(s["start"]) for s in segments] + [float(segments[-1]["stop"])]
        vs = [s.get("v_ref") for s in segments]
        if all(v is not None for v in vs):
            return np.repeat(ts, 2)[1:-1], np.repeat(np.asarray(vs, dtype=float), 2)
    return None


def _speed_figure(tables, segments, cols) -> Figure | None:
    fig = Figure(figsize=(10, 5.4), layout="constrained")
    ax = fig.add_subplot()
    drawn = False
    for k, (name, table) in enumerate(tables.items()):
        t, v = _m._get(table, cols, "time"), _m._get(table, cols, "speed")
        if t is None or v is None:
            continue
        drawn = True
        ax.plot(*_decimate(t, v), color=_colour(k), lw=0.6, alpha=0.35, label=f"{name}: v (raw)")
        vbar = _m.period_averaged_speed(table, cols)
        if vbar is not None:
            ax.plot(*_decimate(t, vbar), color=_colour(k), lw=1.8, label=f"{name}: v averaged over one tail beat")
    if not drawn:
        return None
    ref = _set_speed(tables, segments, cols)
    if ref is not None:
        ax.plot(*ref, color="k", lw=1.2, ls="--", label="set speed v*")
    _segment_lines(ax, segments)
    ax.set(xlabel="time t [s]", ylabel="forward speed v [m/s]", title="Forward speed vs set speed")
    ax.grid(alpha=0.3)
    fig.legend(*ax.get_legend_handles_labels(), loc="outside lower center", ncol=3, fontsize=8)
    return fig


def _oscillation_figure(tables, segments, cols, roles: list[tuple[str, str | None, str, str]], title: str
                        ) -> Figure | None:
    """Per role: a row with the whole run and a row of zoom windows (the last periods of each segment).

    roles: (role, reference role or None, symbol, unit).
    """
    present = [r for r in roles if any(cols[r[0]] in tb for tb in tables.values())]
    if not present:
        return None
    windows = _zoom_windows(tables, segments, cols)
    nz = max(len(windows), 1)
    fig = Figure(figsize=(max(10, 3.4 * nz), 3.6 * len(present) + 0.6), layout="constrained")
    grid = fig.add_gridspec(2 * len(present), nz, height_ratios=[1.0, 1.1] * len(present))
    lags: dict[int, list[str]] = {}
    if any(r[1] == "theta10_ref" for r in present):  # joint-1 lag per segment, as in the metrics
        for name, table in tables.items():
            try:
                result = _m.compute_metrics(table, segments, cols)
            except ValueError:
                continue
            for j, seg in enumerate(result["segments"]):
                if seg["phase_lag_joint1_deg"] is not None:
                    lags.setdefault(j, []).append(f"{name} {seg['phase_lag_joint1_deg']:.1f}°")
    legend_axis = None
    for row, (role, ref_role, symbol, unit) in enumerate(present):
        full = fig.add_subplot(grid[2 * row, :])
        zooms = [fig.add_subplot(grid[2 * row + 1, j]) for j in range(len(windows))]
        for k, (name, table) in enumerate(tables.items()):
            t, y = _m._get(table, cols, "time"), _m._get(table, cols, role)
            if t is None or y is None:
                continue
            label = f"{name}: {symbol}"
            full.plot(*_decimate(t, y), color=_colour(k), lw=0.7, label=label)
            yr = _m._get(table, cols, ref_role) if ref_role else None
            for ax, (ta, tb) in zip(zooms, windows):
                sel = (t >= ta) & (t <= tb)
                ax.plot(t[sel], y[sel], color=_colour(k), lw=1.4, label=label)
                if yr is not None:
                    ax.plot(t[sel], yr[sel], color=_colour(k), lw=1.0, ls="--", label=f"{name}: {symbol}* (reference)")
        _segment_lines(full, segments)
        full.set(ylabel=f"{symbol} [{unit}]", xlabel="time t [s]", title=f"{symbol}: whole run")
        full.grid(alpha=0.3)
        for j, (ax, (ta, tb)) in enumerate(zip(zooms, windows)):
            seg = segments[j] if j < len(segments) else {}
            vr = seg.get("v_ref")
            head = f"segment {j + 1}" + (f" (v* = {vr:g} m/s)" if vr is not None else "") + ", last periods"
            if ref_role == "theta10_ref" and j in lags:
                head += "\nlag behind reference: " + ", ".join(lags[j])
            ax.set(xlabel="time t [s]", ylabel=f"{symbol} [{unit}]", title=head)
            ax.title.set_fontsize(9)
            ax.grid(alpha=0.3)
        if legend_axis is None:
            legend_axis = zooms[0] if zooms else full
    handles, labels = legend_axis.get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncol=min(4, max(1, len(labels))), fontsize=8)
    fig.suptitle(title)
    return fig


def _efficiency_figure(tables, segments, cols) -> Figure | None:
    fig = Figure(figsize=(10, 5.4), layout="constrained")
    ax = fig.add_subplot()
    values = []
    for k, (name, table) in enumerate(tables.items()):
        per = _m.efficiency_per_period(table, cols)
        if per["reason"] or per["time"].size == 0:
            continue
        tm = per["time"]
        pos, printed = 100.0 * per["efficiency_positive"], 100.0 * per["efficiency_printed"]
        ax.plot(tm, pos, color=_colour(k), lw=1.6, marker="o", ms=2.5,
                label=f"{name}: positive joint power only")
        ax.plot(tm, printed, color=_colour(k), lw=1.0, ls="--", marker="x", ms=3,
                label=f"{name}: as printed (Eq. 9-11, net joint work)")
        values.extend(x for x in np.concatenate((pos, printed)) if math.isfinite(x))
    if not values:
        return None
    lo, hi = np.percentile(values, [2, 98])
    pad = 0.15 * max(hi - lo, 1.0)
    ax.set_ylim(lo - pad, hi + pad)  # keep start-up outliers of the net-work ratio from flattening the rest
    _segment_lines(ax, segments)
    ax.set(xlabel="time t [s] (mid-period)", ylabel="propulsive efficiency eta [%]",
           title="Propulsive efficiency per tail-beat period (both definitions)")
    ax.grid(alpha=0.3)
    fig.legend(*ax.get_legend_handles_labels(), loc="outside lower center", ncol=2, fontsize=8)
    return fig


def build_figures(tables: dict[str, dict[str, np.ndarray]], segments: list[dict],
                  columns: dict[str, str] | None = None) -> dict[str, Figure]:
    """The figures as matplotlib objects, keyed by file stem; quantities no variant recorded are left out."""
    cols = _m.resolve_columns(columns)
    makers = {
        "speed": lambda: _speed_figure(tables, segments, cols),
        "theta10": lambda: _oscillation_figure(tables, segments, cols, [("theta10", "theta10_ref", "theta10", "rad")],
                                               "Joint-1 angle (head to body) vs its reference"),
        "omega21": lambda: _oscillation_figure(tables, segments, cols, [("omega21", None, "omega21", "rad/s")],
                                               "Tail angular velocity (tail relative to body)"),
        "M2": lambda: _oscillation_figure(tables, segments, cols, [("M2", None, "M2", "N.m")],
                                          "Tail (joint-2) torque"),
        "spindle": lambda: _oscillation_figure(tables, segments, cols,
                                               [("e1", None, "e1", "1"), ("e2", None, "e2", "1")],
                                               "Virtual spindle feedback"),
        "efficiency": lambda: _efficiency_figure(tables, segments, cols),
    }
    figures = {}
    for name, make in makers.items():
        fig = make()
        if fig is not None:
            figures[name] = fig
    return figures


def plot_variants(tables: dict[str, dict[str, np.ndarray]], out_dir: Path, segments: list[dict],
                  columns: dict[str, str] | None = None) -> list[Path]:
    """Write one PNG per quantity with all variants overlaid.

    Parameters
    ----------
    tables : dict of str to dict
        Variant name -> result table (as for :func:`cosim.metrics.compute_metrics`).
    out_dir : Path
        Folder for the PNGs (created if missing).
    segments : list of dict
        Set-point segments ``{"start", "stop", "v_ref"}`` [s, s, m/s].
    columns : dict of str to str, optional
        Role -> column name overrides.

    Returns
    -------
    list of Path
        The files written, in the order speed, theta10, omega21, M2, spindle, efficiency (missing ones skipped).
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = []
    for name, fig in build_figures(tables, segments, columns).items():
        FigureCanvasAgg(fig)
        path = out_dir / f"{name}.png"
        fig.savefig(path, dpi=110)
        paths.append(path)
    return paths
