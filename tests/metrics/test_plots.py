"""The figures: one PNG per quantity, every variant in each legend, missing quantities skipped."""

from __future__ import annotations

import numpy as np
import pytest

from cosim.analysis.plots import build_figures, plot_variants
from fmus.controller.table import ROBOT_TABLE

SEGMENTS = [{"start": 0.0, "stop": 6.0, "v_ref": 0.4}, {"start": 6.0, "stop": 12.0, "v_ref": 0.5}]
ALL = {"speed", "theta10", "omega21", "M2", "spindle", "efficiency", "gait_table"}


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
    assert len(paths) == 5 and all(p.stat().st_size > 0 for p in paths)
    # nothing plottable at all: no files, no crash
    assert plot_variants({"X": {"time": np.arange(5.0)}}, tmp_path / "empty", SEGMENTS) == []


def test_efficiency_figure_shows_both_definitions():
    fig = build_figures({"PM": variant(1.0, 0.6)}, SEGMENTS)["efficiency"]
    texts = legend_texts(fig)
    assert any("positive joint power" in t for t in texts) and any("as printed" in t for t in texts)
    (ax,) = fig.axes
    assert len(ax.get_lines()) >= 2


def test_coinciding_variants_stay_visible_and_their_difference_is_drawn():
    tables = {"PM": variant(1.0, 0.6), "VMM": variant(1.0, 0.6)}  # identical runs
    figures = build_figures(tables, SEGMENTS)
    for name in ("speed", "M2"):
        lines = {ln.get_label(): ln for ax in figures[name].axes for ln in ax.get_lines()}
        pm = next(ln for label, ln in lines.items() if label.startswith("PM: ") and "raw" not in label)
        vmm = next(ln for label, ln in lines.items() if label.startswith("VMM: ") and "raw" not in label)
        assert (pm.get_linestyle(), pm.get_linewidth()) != (vmm.get_linestyle(), vmm.get_linewidth()), name
        diff = [ax for ax in figures[name].axes if "VMM - PM" in ax.get_ylabel()]
        assert len(diff) == 1, f"{name}: one difference panel"
        (line,) = diff[0].get_lines()[:1]
        d = line.get_xydata()[:, 1]
        d = d[np.isfinite(d)]  # the beat-averaged speed is undefined in the record's last half period
        # the speed: beat-averaged, at every drawn sample; the torque: per tail beat (24 whole beats in 12 s)
        assert d.size > (100 if name == "speed" else 20) and np.all(d == 0.0), "identical runs"
    # a single variant: no difference panel
    single = build_figures({"PM": variant(1.0, 0.6)}, SEGMENTS)
    assert not any("VMM - PM" in ax.get_ylabel() for ax in single["speed"].axes)


def test_the_difference_panel_compares_beats_not_a_drifting_phase():
    # the same torque amplitude and mean, at 2.2 against 2.25 Hz: the phases drift apart by a tenth of a beat per
    # second, so the instantaneous difference reaches the full swing; per beat there is no difference
    pm, vmm = variant(1.0, 0.6), variant(1.0, 0.6)
    t = vmm["time"]
    ph = 2 * np.pi * 2.25 * t
    vmm.update({"controller.phase": ph, "controller.frequency": np.full(t.size, 2.25)})
    vmm["plant.torque2"] = 0.7 * np.sin(ph - 1.0)
    pm["plant.torque2"] = 0.7 * np.sin(pm["controller.phase"] - 1.0)
    assert np.max(np.abs(vmm["plant.torque2"] - pm["plant.torque2"])) > 1.0  # what the old panel drew
    fig = build_figures({"PM": pm, "VMM": vmm}, SEGMENTS)["M2"]
    (dax,) = [ax for ax in fig.axes if "VMM - PM" in ax.get_ylabel()]
    for line in dax.get_lines()[:2]:  # amplitude, mean
        d = line.get_xydata()[:, 1]
        assert np.nanmax(np.abs(d)) < 0.01, line.get_label()  # the sampling of the peaks within a beat, 2 ms


def test_spindle_figure_leaves_out_variants_whose_stiffness_never_changes():
    pm, vmm = variant(1.0, 0.6), variant(0.8, 0.5)
    n = pm["time"].size
    pm["controller.k1"], pm["controller.k2"] = np.full(n, 1000.0), np.full(n, 960.0)  # PM: k fixed
    vmm["controller.k1"], vmm["controller.k2"] = 1000.0 + 200.0 * vmm["controller.e1"], np.full(n, 960.0)
    texts = " | ".join(legend_texts(build_figures({"PM": pm, "VMM": vmm}, SEGMENTS)["spindle"]))
    assert "VMM" in texts and "PM" not in texts
    # the other figures keep both
    texts = " | ".join(legend_texts(build_figures({"PM": pm, "VMM": vmm}, SEGMENTS)["M2"]))
    assert "VMM" in texts and "PM" in texts


def test_gait_table_figure_draws_the_robot_table_file():
    rows = np.loadtxt(
        ROBOT_TABLE,
        delimiter=",",
        comments="#",
        skiprows=1 + sum(1 for line in ROBOT_TABLE.read_text().splitlines() if line.startswith("#")),
    )
    fig = build_figures({"PM": variant(1.0, 0.6)}, SEGMENTS)["gait_table"]
    freq_ax, amp_ax = fig.axes
    robot_f = next(ln for ln in freq_ax.get_lines() if ln.get_label().startswith("robot table"))
    robot_a = next(ln for ln in amp_ax.get_lines() if ln.get_label().startswith("robot table"))
    np.testing.assert_allclose(robot_f.get_xydata(), rows[:, [0, 1]], rtol=1e-12)
    np.testing.assert_allclose(robot_a.get_xydata(), rows[:, [0, 2]], rtol=1e-12)
    assert "[" in freq_ax.get_ylabel() and "[" in amp_ax.get_ylabel() and "[" in amp_ax.get_xlabel()
    # the variant's steady operating points: (mean speed, mean frequency) of each segment
    pts = next(ln for ln in freq_ax.get_lines() if ln.get_label().startswith("PM"))
    assert pts.get_xydata().shape == (2, 2)
    np.testing.assert_allclose(pts.get_xydata()[:, 1], [2.2, 2.4], rtol=1e-9)


def test_power_budget_figure_stacks_the_metrics_shares_to_100_per_cent():
    # constant powers that close the balance W + flow = losses (+ no change of kinetic energy): the joints put in
    # 14 W, the flow 0.5 W; the tail plate dissipates 11 W, the body plate 1.5 W, the head 2 W
    table = variant(1.0, 0.6)
    t = table["time"]
    table.update(
        {
            "plant.work1": 10.0 * t,
            "plant.work2": 4.0 * t,
            "plant.work1_positive": 10.0 * t,
            "plant.work2_positive": 4.5 * t,
            "plant.useful_work": 0.7 * t,
            "plant.tail_plate_loss": 11.0 * t,
            "plant.body_plate_loss": 1.5 * t,
            "plant.head_drag_loss": 2.0 * t,
            "plant.flow_work": 0.5 * t,
            "plant.kinetic_energy": np.zeros_like(t),
        }
    )
    fig = build_figures({"VMM": table}, SEGMENTS)["power_budget"]
    stack, small = fig.axes[:2]
    by_x: dict[float, list[float]] = {}
    for bar in stack.patches:
        by_x.setdefault(round(bar.get_x() + bar.get_width() / 2, 6), []).append(bar.get_height())
    assert len(by_x) == 2  # one bar per segment
    for heights in by_x.values():
        # tail, body, head, kinetic energy, flow (negative: the water gives energy)
        shares = [100 * x for x in (11 / 14, 1.5 / 14, 2 / 14, 0.0, -0.5 / 14)]  # drawn in per cent
        np.testing.assert_allclose(heights, shares, atol=1e-10)
        assert sum(heights) == pytest.approx(100.0, abs=1e-10)
    # the useful work is drawn apart (hatched), at its share of the net joint work
    useful = [b.get_height() for b in small.patches if b.get_hatch()]
    np.testing.assert_allclose(useful, [100 * 0.7 / 14] * 2, atol=1e-10)
