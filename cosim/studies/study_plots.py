"""Figures of the study (``python -m cosim.study``), from its tables (``tables.json``).

- ``parameter_studies.png``: positive-power efficiency against each of K1, K2, H1, H2, Kv1, Kv2, both flows and
  set speeds (the kind of the paper's Figs. 16-18, which plot efficiency against one gain).
- ``street.png``: P+ at the set speed against the street's lateral position, PM and VMM, error bars the spread
  over the street's phases (no counterpart in the paper, which shows one street run).
- ``tuning.png``: P+ at the set speed over the stiffness grids of PM and VMM (no counterpart in the paper).

Matplotlib's object API with the Agg canvas, as :mod:`cosim.analysis.plots`.
"""

from __future__ import annotations

from pathlib import Path

from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

_STYLE = {  # (flow, set speed) -> colour, line style
    ("steady", "0.4"): ("tab:blue", "-"),
    ("steady", "0.5"): ("tab:blue", "--"),
    ("karman", "0.4"): ("tab:orange", "-"),
    ("karman", "0.5"): ("tab:orange", "--"),
}
_TABLE2 = {"K1": 5.0, "K2": 16.0, "H1": 1.0, "H2": 9.0, "Kv1": 0.1, "Kv2": 0.1}


def _save(fig: Figure, path: Path) -> Path:
    FigureCanvasAgg(fig)
    fig.savefig(path, dpi=110)
    return path


def parameter_studies(tables: dict, out: Path) -> Path | None:
    studies = tables.get("parameter_studies") or {}
    if not any(c["curves"] for c in studies.values()):
        return None
    fig = Figure(figsize=(13, 7.5), layout="constrained")
    axes = fig.subplots(2, 3).ravel()
    for ax, (name, cell) in zip(axes, studies.items(), strict=False):
        for key, c in cell["curves"].items():
            flow, v, variant = key.split()
            colour, ls = _STYLE[(flow, v)]
            marker = "o" if variant == "VMM" else "x"
            ax.plot(
                c["values"],
                [100 * e for e in c["efficiency_positive"]],
                ls=ls,
                color=colour,
                alpha=1.0 if variant == "VMM" else 0.5,
                label=f"{variant}, {flow}, {v} m/s",
            )
            held = [(x, 100 * e) for x, e, h in zip(c["values"], c["efficiency_positive"], c["held"], strict=True) if h]
            missed = [
                (x, 100 * e) for x, e, h in zip(c["values"], c["efficiency_positive"], c["held"], strict=True) if not h
            ]
            if held:
                ax.plot(*zip(*held, strict=True), marker, color=colour, ls="none")
            if missed:
                ax.plot(*zip(*missed, strict=True), marker, color=colour, ls="none", mfc="none", ms=9)
        ax.axvline(_TABLE2[name], color="0.6", lw=0.8, ls=":")
        ax.set_xlabel(f"{name} (Table 2: {_TABLE2[name]:g})")
        ax.set_ylabel("efficiency, positive power [%]")
        ax.set_title(f"Fig. {cell['figure']}: paper: {cell['paper']}", fontsize=8)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=6, ncol=2)
    fig.suptitle("Parameter studies (one gain varied, Table 2 elsewhere); hollow: speed not held within 2 %")
    return _save(fig, out / "parameter_studies.png")


def street(tables: dict, out: Path) -> Path | None:
    cells = tables.get("street") or {}
    if not any(cells.values()):
        return None
    fig = Figure(figsize=(11, 4.2), layout="constrained")
    axes = fig.subplots(1, 2)
    for ax, (v, rows) in zip(axes, cells.items(), strict=False):
        y = [c["y_centre"] for c in rows]
        for variant, colour, dx in (("PM", "tab:gray", -0.001), ("VMM", "tab:red", 0.001)):
            ax.errorbar(
                [a + dx for a in y],
                [c[variant]["P_plus_star"] for c in rows],
                yerr=[c[variant]["P_plus_star_spread"] for c in rows],
                color=colour,
                marker="o",
                capsize=3,
                label=variant,
            )
        ax.axvline(-0.15, color="0.6", lw=0.8, ls=":")
        # ticks at the positions run (PM and VMM drawn 1 mm either side), and at least the shipped +-2 cm in view,
        # so that a single position (a reduced run) does not spread over an axis of 0.1 mm ticks
        ticks = sorted(set(y)) or [-0.15]
        ax.set_xticks(ticks, [f"{t:.2f}" for t in ticks], rotation=45 if len(ticks) > 5 else 0)
        ax.set_xlim(min(ticks + [-0.17]) - 0.01, max(ticks + [-0.13]) + 0.01)
        if not rows:
            ax.text(0.5, 0.5, f"no runs at {v} m/s", transform=ax.transAxes, ha="center", va="center")
        ax.set_xlabel("street centreline y_centre [m] (karman.json: -0.15)")
        ax.set_ylabel("P+ at the set speed [W]")
        ax.set_title(f"v* = {v} m/s, Table 2's gains; bars: spread over 4 street phases", fontsize=9)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    return _save(fig, out / "street.png")


def tuning(tables: dict, out: Path) -> Path | None:
    pairs = tables.get("tuning_grid") or []
    if not pairs:
        return None
    fig = Figure(figsize=(11, 7.5), layout="constrained")
    axes = fig.subplots(2, 2).ravel()
    keys = [("steady", 0.4), ("steady", 0.5), ("karman", 0.4), ("karman", 0.5)]
    for ax, (flow, v) in zip(axes, keys, strict=False):
        sel = [p for p in pairs if p["flow"] == flow and abs(p["v_star"] - v) < 1e-9]
        lines: dict[tuple, list] = {}
        for p in sel:
            g = p["gains"]
            label = (p["variant"], g["K2"], g["H2"] if p["variant"] == "VMM" else None)
            lines.setdefault(label, []).append((g["K1"], p["P_plus_star"], p["held"]))
        for (variant, k2, h2), pts in sorted(lines.items(), key=lambda kv: (kv[0][0], kv[0][1], kv[0][2] or 0)):
            pts.sort()
            name = f"PM K2 {k2:g}" if variant == "PM" else f"VMM K2 {k2:g} H2 {h2:g}"
            ax.plot(
                [a for a, _, _ in pts],
                [b for _, b, _ in pts],
                ls="-" if variant == "PM" else "--",
                marker="x" if variant == "PM" else "o",
                label=name,
            )
        ax.set_xscale("log")
        ax.set_xlabel("K1 (VMM: H1 = K1 / 5)")
        ax.set_ylabel("P+ at the set speed [W]")
        ax.set_title(
            f"{flow}, v* = {v:g} m/s" + (" (shipped street position and phase)" if flow == "karman" else ""), fontsize=9
        )
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=6, ncol=2)
    return _save(fig, out / "tuning.png")


def plot_all(tables: dict, out: Path) -> list[Path]:
    """Every figure the tables allow, into ``out``; returns the files written."""
    made = [parameter_studies(tables, out), street(tables, out), tuning(tables, out)]
    return [p for p in made if p is not None]
