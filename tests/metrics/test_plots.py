"""The figures: one PNG per quantity, every variant in each legend, missing quantities skipped."""

from __future__ import annotations

import numpy as np

from cosim.plots import build_figures, plot_variants

SEGMENTS = [{"start": 0.0, "stop": 6.0, "v_ref": 0.4}, {"start": 6.0, "stop": 12.0, "v_ref": 0.5}]
ALL = {"speed", "theta10", "omega21", "M2", "spindle", "efficiency"}


def variant(scale: float, lag: float):
    t = np.arange(0, 12.0 + 5e-4, 2e-3)
    f = np.where(t < 6, 2.2, 2.4)
    ph = 2 * np.pi * np.concatenate(([0.0], np.cumsum(0.5 * (f[1:] + f[:-1]) * np.diff(t))))
    vm = np.where(t < 6, 0.4 * (1 - np.exp(-t)), 0.4 + 0.1 * (1 - np.exp(-(t - 6))))
    M1, M2 = scale * np.sin(ph + 0.3), scale * 0.7 * np.sin(ph - 1.0)
    w10, w21 = 2 * np.cos(ph - lag), 5 * np.cos(ph - 1.8)
    return {
        "time": t,
        "controller.phase": ph,
        "controller.frequency": f,
        "controller.v_ref": np.where(t < 6, 0.4, 0.5),
        "plant.speed": vm * (1 + 0.3 * np.sin(2 * ph)),
        "plant.theta10": 0.3 * np.sin(ph - lag),
        "controller.theta10_ref": 0.31 * np.sin(ph),
        "plant.omega21": w21,
        "plant.omega10": w10,
        "plant.torque1": M1,
        "plant.torque2": M2,
        "plant.thrust": 2 * vm * (1 + np.sin(2 * ph)),
        "controller.e1": np.tanh(np.sin(ph)),
        "controller.e2": np.tanh(np.cos(ph)),
    }


def legend_texts(fig):
    texts = [t.get_text() for leg in fig.legends for t in leg.get_texts()]
    for ax in fig.axes:
        if ax.get_legend() is not None:
            texts += [t.get_text() for t in ax.get_legend().get_texts()]
    return texts


def test_one_png_per_quantity_with_both_variants(tmp_path):
    tables = {"PM": variant(1.0, 0.6), "VMM": variant(0.8, 0.5)}
    figures = build_figures(tables, SEGMENTS)
    assert set(figures) == ALL
    for name, fig in figures.items():
        texts = " | ".join(legend_texts(fig))
        assert "PM" in texts and "VMM" in texts, f"{name}: legend {texts!r}"
        for ax in fig.axes:
            assert ax.get_xlabel() and "[" in ax.get_ylabel(), f"{name}: axis labels need units"
    paths = plot_variants(tables, tmp_path / "plots", SEGMENTS)
    assert sorted(p.stem for p in paths) == sorted(ALL)
    for p in paths:
        data = p.read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000, p


def test_missing_columns_skip_figures_and_variants(tmp_path):
    a, b = variant(1.0, 0.6), variant(0.8, 0.5)
    for table in (a, b):
        for col in ("controller.e1", "controller.e2", "plant.thrust"):
            del table[col]
    del b["plant.omega21"]
    tables = {"PM": a, "VMM": b}
    figures = build_figures(tables, SEGMENTS)
    assert set(figures) == ALL - {"spindle", "efficiency"}
    texts = " | ".join(legend_texts(figures["omega21"]))
    assert "PM" in texts and "VMM" not in texts
    paths = plot_variants(tables, tmp_path, SEGMENTS)
    assert len(paths) == 4 and all(p.stat().st_size > 0 for p in paths)
    # nothing plottable at all: no files, no crash
    assert plot_variants({"X": {"time": np.arange(5.0)}}, tmp_path / "empty", SEGMENTS) == []


def test_efficiency_figure_shows_both_definitions():
    fig = build_figures({"PM": variant(1.0, 0.6)}, SEGMENTS)["efficiency"]
    texts = legend_texts(fig)
    assert any("positive joint power" in t for t in texts) and any("as printed" in t for t in texts)
    (ax,) = fig.axes
    assert len(ax.get_lines()) >= 2
