"""Figures that do not mislead: lines without gaps, text inside the canvas and not overlapping.

The oracle of the gap test is the line itself: a smooth, slowly varying line crosses every pixel column of
its axes, so each column must hold a pixel of its colour. The same line drawn with matplotlib's
``agg.path.chunksize`` (which leaves out the segments between its chunks) is shown to fail the check.
"""

from __future__ import annotations

import itertools
from pathlib import Path

import matplotlib
import numpy as np
import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.image import imread

from cosim.analysis import plots
from cosim.simulation.master import run_scenario

REPO = Path(__file__).resolve().parents[2]


def _line_figure(draw) -> tuple[Figure, tuple[int, int]]:
    fig = Figure(figsize=(10, 3))
    ax = fig.add_axes((0.05, 0.1, 0.9, 0.8))
    t = np.linspace(0.0, 1.0, 600)  # 600 vertices over about 1000 pixels: 1.7 pixels a segment
    draw(ax, t, 0.5 + 0.3 * np.sin(2 * np.pi * t))
    ax.set(xlim=(0, 1), ylim=(0, 1))
    ax.set_axis_off()
    return fig, (0.05, 0.95)


def _missing_columns(path, span) -> list[int]:
    img = imread(path)[..., :3]
    blue = (img[..., 2] > 0.6) & (img[..., 0] < 0.6) & (img[..., 1] < 0.6)
    width = img.shape[1]
    first, last = int(span[0] * width) + 3, int(span[1] * width) - 3  # clear of the line's end caps
    return [c for c in range(first, last) if not blue[:, c].any()]


def test_a_long_smooth_line_is_drawn_without_gaps(tmp_path, monkeypatch):
    monkeypatch.setattr(plots, "LINE_PIECE", 100)  # six pieces: five joins to check
    fig, span = _line_figure(lambda ax, t, y: plots._line(ax, t, y, color="#0000ff", lw=1.0))
    (path,) = plots._save({"line": fig}, tmp_path)
    assert _missing_columns(path, span) == []

    # the check finds the gaps of matplotlib's own chunking (what the figures used before)
    fig, span = _line_figure(lambda ax, t, y: ax.plot(t, y, color="#0000ff", lw=1.0))
    with matplotlib.rc_context({"agg.path.chunksize": 200}):  # chunks of 200 vertices: 2 joins
        FigureCanvasAgg(fig)
        fig.savefig(tmp_path / "chunked.png", dpi=110)
    missing = _missing_columns(tmp_path / "chunked.png", span)
    assert len([c for c in missing if c - 1 not in missing]) == 2, missing  # one gap at each join


def _texts(fig: Figure, renderer) -> list:
    """The drawn texts of a figure with their boxes [pixels]: titles, axis labels, the tick labels inside the
    view, legend texts, free texts."""
    texts = list(fig.texts)
    if fig._suptitle is not None:
        texts.append(fig._suptitle)
    for leg in fig.legends:
        texts += leg.get_texts() + [leg.get_title()]
    for ax in fig.axes:
        texts += [ax.title, ax._left_title, ax._right_title, ax.xaxis.label, ax.yaxis.label]
        texts += [ax.xaxis.get_offset_text(), ax.yaxis.get_offset_text()]
        for axis in (ax.xaxis, ax.yaxis):
            for tick in axis._update_ticks():
                texts += [tick.label1, tick.label2]
        if ax.get_legend() is not None:
            texts += ax.get_legend().get_texts()
        texts += [c for c in ax.texts]
    out = []
    for t in dict.fromkeys(texts):  # each once (the suptitle is among the figure's texts too)
        if t.get_visible() and t.get_text().strip() and (t.axes is None or t.axes.get_visible()):
            out.append((t, t.get_window_extent(renderer)))
    return out


def layout_problems(fig: Figure) -> list[str]:
    """Texts outside the canvas, and pairs of texts whose boxes overlap (by more than a pixel either way)."""
    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    renderer = canvas.get_renderer()
    width, height = fig.bbox.width, fig.bbox.height
    texts = _texts(fig, renderer)
    problems = []
    for t, bb in texts:
        if bb.x0 < -0.5 or bb.y0 < -0.5 or bb.x1 > width + 0.5 or bb.y1 > height + 0.5:
            problems.append(f"outside the canvas: {t.get_text()!r} at {bb.bounds}")
    for (a, ba), (b, bb) in itertools.combinations(texts, 2):
        overlap_x = min(ba.x1, bb.x1) - max(ba.x0, bb.x0)
        overlap_y = min(ba.y1, bb.y1) - max(ba.y0, bb.y0)
        if overlap_x > 1.0 and overlap_y > 1.0:
            problems.append(f"overlapping: {a.get_text()!r} and {b.get_text()!r}")
    return problems


@pytest.fixture(scope="module")
def steady_figures(tmp_path_factory, fmu_dir):
    # both set-point segments (the step at 15 s) with a few beats after it; every variant of steady.json
    out = run_scenario(
        REPO / "steady.json",
        out=tmp_path_factory.mktemp("layout"),
        stop=16.5,
        plots=False,
        quiet=True,
        tables=True,
        fmu_dir=fmu_dir,
    )
    return plots.build_figures(out.tables, out.summary["segments"])


@pytest.mark.fmu
@pytest.mark.slow
@pytest.mark.parametrize(
    "name", ["speed", "theta10", "omega21", "M2", "spindle", "efficiency", "gait_table", "power_budget"]
)
def test_the_run_figures_keep_their_text_inside_and_apart(steady_figures, name):
    assert name in steady_figures
    assert layout_problems(steady_figures[name]) == []


@pytest.mark.fmu
@pytest.mark.slow
def test_efficiencies_and_shares_are_drawn_in_per_cent(steady_figures):
    labels = [ax.get_ylabel() for n in ("efficiency", "power_budget") for ax in steady_figures[n].axes]
    assert labels and all("[%]" in label for label in labels if label), labels


def test_sweep_figures_have_titles_units_and_room_for_their_text(tmp_path, monkeypatch):
    from cosim.studies.study import read_results
    from cosim.studies.sweep import load_sweep
    from cosim.studies.sweep_plots import plot_sweep

    made = []
    save = Figure.savefig
    monkeypatch.setattr(Figure, "savefig", lambda self, *a, **k: (made.append(self), save(self, *a, **k))[1])
    for name in ("study_K1", "street_tuned_pm"):  # lines over three axes; heat maps over two
        folder = REPO / "results" / "study" / name
        spec = load_sweep(folder / "spec.json")
        spec.metrics = ["efficiency_positive", "positive_joint_power", "mean_speed", "phase_lag_joint1_deg"]
        plot_sweep(spec, read_results(folder / "results.csv"), tmp_path)
    assert len(made) >= 10
    for fig in made:
        titles = [fig._suptitle.get_text() if fig._suptitle else ""] + [ax.get_title() for ax in fig.axes]
        assert any(titles), "a sweep figure without a title"
        labels = [ax.get_ylabel() for ax in fig.axes if ax.get_ylabel()]
        assert labels and all("[" in label for label in labels), labels  # every quantity with its unit
        if any("efficiency_positive" in label for label in labels):
            assert all("[%]" in label for label in labels if "efficiency" in label)
        assert layout_problems(fig) == []
