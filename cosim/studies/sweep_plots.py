"""Figures of a sweep (:mod:`cosim.studies.sweep`): each metric against each axis, and heat maps over two axes.

Line figures: one per metric and axis, ``<metric>_vs_<axis>.png``, the metric against the axis's values with
one line per variant (and per set-point segment when the scenario has several). When other axes vary too, each
combination of their values is a line of its own while there are at most :data:`MAX_LINES` of them per
variant, otherwise the line is the median over them with their range shaded. A zip group is drawn against its
first key. Text values (a variant name, an events list, a scenario file) are evenly spaced categories.

Heat maps: with exactly two axes, ``<metric>_map.png``, one panel per variant and segment. Failed points are
gaps (no line point, a blank cell).
"""

from __future__ import annotations

import math
import re
import warnings
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

#: Lines per variant before the other axes' combinations are summarised as a median and a range.
MAX_LINES = 6

_COLOURS = ("#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b", "#e377c2", "#17becf")
_STYLES = ("-", "--", ":", "-.")


#: Metrics that are fractions (unit 1 in results.csv and the records), drawn in per cent.
PERCENT = (
    "speed_error",
    "overshoot",
    "efficiency_printed",
    "efficiency_positive",
    "efficiency_mean_product_printed",
    "efficiency_mean_product_positive",
    "eta_tow",
)
#: Units of the other metrics (docs/metrics.md); those not here by their name's ending (:func:`metric_label`).
UNITS = {
    "mean_speed": "m/s",
    "peak_speed": "m/s",
    "step_from": "m/s",
    "step_to": "m/s",
    "mean_frequency": "Hz",
    "mean_thrust": "N",
    "mean_thrust_x_mean_speed": "W",
    "theta10_offset": "rad",
    "us_per_step": "µs",
    "end_time": "s",
    "settled_at": "s",
    "steps": "1",
    "periods_used": "1",
}
_SUFFIX_UNITS = (
    ("_deg", "deg"),
    ("_time", "s"),
    ("_time_s", "s"),
    ("_power", "W"),
    ("_work", "J"),
    ("_product", "J"),
    ("_rms", "N.m"),
)


def metric_label(metric: str) -> tuple[str, float]:
    """The axis label of a metric with its unit, and the factor from its value in results.csv to the drawn one
    (100 for a fraction drawn in per cent, which the figure's title says)."""
    if metric in PERCENT:
        return f"{metric} [%]", 100.0
    unit = UNITS.get(metric)
    if unit is None and metric.startswith("M") and metric.endswith("_amplitude"):
        unit = "N.m"
    elif unit is None and metric.startswith("theta") and metric.endswith("_amplitude"):
        unit = "rad"
    elif unit is None and metric.startswith("amplitude_ratio"):
        unit = "1"
    for suffix, u in _SUFFIX_UNITS if unit is None else ():
        if metric.endswith(suffix):
            unit = u
    return (f"{metric} [{unit}]" if unit else metric), 1.0


def _safe(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", name)


def _label(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:g}"
    if isinstance(value, list):  # an events list
        if not value:
            return "no events"
        text = "; ".join(_event_label(e) for e in value)
        return text if len(text) <= 40 else text[:39] + "..."
    return str(value)


def _event_label(event: Any) -> str:
    if not isinstance(event, dict):
        return str(event)
    sets = event.get("set") if isinstance(event.get("set"), dict) else {}
    return f"{_label(event.get('time'))} s: " + ", ".join(
        f"{k.partition('.')[2] or k}={_label(v)}" for k, v in sets.items()
    )


def _positions(values: list[Any]) -> tuple[np.ndarray, list[str] | None]:
    """x positions of an axis's values: the numbers themselves, or categories 0, 1, ... with their labels."""
    if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values):
        return np.asarray(values, dtype=float), None
    return np.arange(len(values), dtype=float), [_label(v) for v in values]


def _number(x: Any) -> float:
    return float(x) if isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) else math.nan


def _groups(rows: list[dict]) -> list[tuple[str, int | None, str]]:
    """(variant, segment, legend label) in order of appearance; the segment only when there are several."""
    segments = sorted({r["segment"] for r in rows if r.get("segment") not in (None, "")})
    v_ref = {r["segment"]: r.get("v_ref") for r in rows if r.get("segment") not in (None, "")}
    seen = []
    for r in rows:
        if r["variant"] not in seen:
            seen.append(r["variant"])
    if len(segments) <= 1:
        return [(v, None, v) for v in seen]
    return [
        (v, s, f"{v}, segment {s}" + (f" (v_ref {_label(v_ref[s])})" if v_ref.get(s) not in (None, "") else ""))
        for v in seen
        for s in segments
    ]


def _select(rows: list[dict], variant: str, segment: int | None) -> list[dict]:
    return [r for r in rows if r["variant"] == variant and (segment is None or r.get("segment") in (segment, None))]


def plot_sweep(sweep, rows: list[dict], out_dir: Path) -> list[Path]:
    """Write the figures of a sweep's results (``rows`` as in results.csv); return their paths."""
    axes = [a for a in sweep.axes if len(a.values) > 1]  # an axis of one value is a constant, not an axis
    written: list[Path] = []
    for m in sweep.metrics:
        for axis in axes:
            written.append(_line_figure(sweep, rows, m, axis, [a for a in axes if a is not axis], out_dir))
        if len(axes) == 2:
            written.append(_heat_map(rows, m, axes[0], axes[1], out_dir))
    return written


def _axis_value(row: dict, axis) -> tuple:
    return tuple(_hashable(row.get(k)) for k in axis.keys)


def _hashable(v: Any) -> Any:
    return repr(v) if isinstance(v, (list, dict)) else v


def _axis_shown(axis) -> list[tuple]:
    # the values as results.csv holds them (a scenario path by its file name)
    from .sweep import SCENARIO_AXIS

    return [
        tuple(Path(x).name if k == SCENARIO_AXIS else x for k, x in zip(axis.keys, v, strict=True)) for v in axis.values
    ]


def _axis_cells(axis) -> list[tuple]:
    return [tuple(_hashable(x) for x in v) for v in _axis_shown(axis)]


def _sweep_name(sweep) -> str:
    path = Path(sweep.source)
    return path.parent.name if path.name == "spec.json" else path.stem  # the study's sweeps: by their folder


def axis_unit(key: str) -> str | None:
    """The unit of an axis key ``<component>.<variable>`` of our components (their parameter and input tables),
    None if unknown (another component, a text value, ``scenario``)."""
    import dataclasses

    from fmus import COMPONENTS

    comp, _, var = key.partition(".")
    if comp not in COMPONENTS:
        return None
    try:
        from ..inputs.scenario import our_model_class

        model = our_model_class(comp)
    except Exception:  # noqa: BLE001 - a label only
        return None
    for f in dataclasses.fields(model.Parameters):
        if f.name == var:
            return f.metadata.get("unit") or None
    return next((port.unit or None for port in model.INPUTS if port.name == var), None)


def _key_label(key: str) -> str:
    unit = axis_unit(key)
    return f"{key} [{unit}]" if unit else key


def _axis_name(axis) -> str:
    first = _key_label(axis.keys[0])
    return first if len(axis.keys) == 1 else f"{first} (zip: {', '.join(axis.keys[1:])})"


def _line_figure(sweep, rows, metric: str, axis, others: list, out_dir: Path) -> Path:
    label_y, scale = metric_label(metric)
    cells = _axis_cells(axis)
    xs, ticks = _positions([v[0] for v in _axis_shown(axis)])
    index = {c: j for j, c in enumerate(cells)}
    fig = Figure(figsize=(7.0, 4.2))
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    for g, (variant, segment, label) in enumerate(_groups(rows)):
        colour = _COLOURS[g % len(_COLOURS)]
        lines: dict[tuple, np.ndarray] = {}
        for r in _select(rows, variant, segment):
            rest = tuple(v for o in others for v in _axis_value(r, o))
            y = lines.setdefault(rest, np.full(len(cells), np.nan))
            j = index.get(_axis_value(r, axis))
            if j is not None:
                y[j] = scale * _number(r.get(metric))
        if not lines:
            continue
        order = np.argsort(xs, kind="stable")
        if len(lines) <= MAX_LINES:
            for k, (rest, y) in enumerate(lines.items()):
                name = (
                    label
                    if len(lines) == 1
                    else f"{label}; "
                    + ", ".join(
                        f"{key}={_label(v)}" for key, v in zip([k2 for o in others for k2 in o.keys], rest, strict=True)
                    )
                )
                ax.plot(xs[order], y[order], _STYLES[k % len(_STYLES)], marker="o", ms=3, color=colour, label=name)
        else:
            stack = np.vstack(list(lines.values()))
            with warnings.catch_warnings():  # a value no combination has (all failed) is a gap
                warnings.simplefilter("ignore", RuntimeWarning)
                med, lo, hi = np.nanmedian(stack, axis=0), np.nanmin(stack, axis=0), np.nanmax(stack, axis=0)
            ax.plot(
                xs[order],
                med[order],
                marker="o",
                ms=3,
                color=colour,
                label=f"{label} (median over {len(lines)} combinations of the other axes)",
            )
            ax.fill_between(xs[order], lo[order], hi[order], color=colour, alpha=0.15, lw=0)
    if ticks is not None:
        ax.set_xticks(xs, ticks)
    ax.set_xlabel(_axis_name(axis))
    ax.set_ylabel(label_y)
    ax.set_title(
        f"{metric} against {axis.keys[0]}"
        + (f" ({_sweep_name(sweep)})" if sweep.source else "")
        + ("\nin per cent (a fraction in results.csv)" if scale == 100.0 else "")
    )
    ax.title.set_fontsize(10)
    ax.grid(True, alpha=0.3)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=7)
    fig.tight_layout()
    path = out_dir / f"{_safe(metric)}_vs_{_safe(axis.keys[0])}.png"
    fig.savefig(path, dpi=110)
    return path


def _heat_map(rows, metric: str, ax_a, ax_b, out_dir: Path) -> Path:
    label_z, scale = metric_label(metric)
    ca, cb = _axis_cells(ax_a), _axis_cells(ax_b)
    ia, ib = {c: j for j, c in enumerate(ca)}, {c: j for j, c in enumerate(cb)}
    groups = _groups(rows)
    ncol = min(len(groups), 3)
    nrow = math.ceil(len(groups) / ncol)
    fig = Figure(figsize=(4.4 * ncol, 3.6 * nrow + 0.6), layout="constrained")
    FigureCanvasAgg(fig)
    grids = []
    for variant, segment, label in groups:
        z = np.full((len(cb), len(ca)), np.nan)
        for r in _select(rows, variant, segment):
            j, k = ia.get(_axis_value(r, ax_a)), ib.get(_axis_value(r, ax_b))
            if j is not None and k is not None:
                z[k, j] = scale * _number(r.get(metric))
        grids.append((label, z))
    finite = np.concatenate([z[np.isfinite(z)] for _, z in grids]) if grids else np.empty(0)
    vmin, vmax = (float(finite.min()), float(finite.max())) if finite.size else (0.0, 1.0)
    for n, (label, z) in enumerate(grids):
        ax = fig.add_subplot(nrow, ncol, n + 1)
        image = ax.imshow(np.ma.masked_invalid(z), origin="lower", aspect="auto", vmin=vmin, vmax=vmax, cmap="viridis")
        ax.set_xticks(np.arange(len(ca)), [_label(v[0]) for v in _axis_shown(ax_a)], fontsize=7, rotation=45)
        ax.set_yticks(np.arange(len(cb)), [_label(v[0]) for v in _axis_shown(ax_b)], fontsize=7)
        ax.set_xlabel(_key_label(ax_a.keys[0]))
        ax.set_ylabel(_key_label(ax_b.keys[0]))
        ax.set_title(label, fontsize=9)
        fig.colorbar(image, ax=ax, label=label_z)
    fig.suptitle(
        f"{metric} over {ax_a.keys[0]}\nand {ax_b.keys[0]} (blank: no result)"
        + ("\nin per cent (a fraction in results.csv)" if scale == 100.0 else ""),
        fontsize=9,
    )
    path = out_dir / f"{_safe(metric)}_map.png"
    fig.savefig(path, dpi=110)
    return path
