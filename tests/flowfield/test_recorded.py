"""Recorded fields: replay against the analytic street within the stated interpolation bound; formats; errors."""

from __future__ import annotations

import json
import math
import runpy

import numpy as np
import pytest

from fmus.flowfield.grid import DATA_DIR
from fmus.flowfield.model import FlowFieldModel, FlowFieldParameters

EXAMPLE = DATA_DIR / "karman_window.npz"
SCRIPT = DATA_DIR / "make_example_field.py"


def recorded(path, **kw) -> FlowFieldModel:
    return FlowFieldModel(FlowFieldParameters(kind="recorded", data_file=str(path), **kw))


def sample_street(street: FlowFieldModel, x, y, t, frame_u=0.0):
    """Grid arrays of the analytic street seen from a window moving at frame_u."""
    u = np.empty((len(t), len(y), len(x)))
    v = np.empty_like(u)
    for k, tk in enumerate(t):
        for j, yj in enumerate(y):
            for i, xi in enumerate(x):
                u[k, j, i], v[k, j, i] = street.velocity(xi + frame_u * tk, yj, tk)
    return u, v


def interpolation_bound(f, xg, yg, tg, cell, n_sub=5):
    """(hx^2 max|f_xx| + hy^2 max|f_yy| + ht^2 max|f_tt|) / 8 on the cell around (xg, yg, tg).

    Trilinear interpolation is Ix Iy It, each linear interpolation has max-norm 1 and error <= h^2/8 max|f''|
    on its interval, so the errors add. The maxima are sampled on n_sub^3 points of the cell (central
    differences, step h/20); sampling can miss the true maximum by O((h/n_sub)^2 f'''') - covered by a
    margin of 1.25.
    """
    (x0, x1), (y0, y1), (t0, t1) = cell
    hx, hy, ht = x1 - x0, y1 - y0, t1 - t0
    m = np.zeros((3, 2))
    for xs in np.linspace(x0, x1, n_sub):
        for ys in np.linspace(y0, y1, n_sub):
            for ts in np.linspace(t0, t1, n_sub):
                c = np.array(f(xs, ys, ts))
                for axis, (h, d) in enumerate(((hx, (1, 0, 0)), (hy, (0, 1, 0)), (ht, (0, 0, 1)))):
                    e = h / 20
                    p = np.array(f(xs + e * d[0], ys + e * d[1], ts + e * d[2]))
                    q = np.array(f(xs - e * d[0], ys - e * d[1], ts - e * d[2]))
                    m[axis] = np.maximum(m[axis], np.abs(p - 2 * c + q) / e**2)
    return 1.25 * (hx**2 * m[0] + hy**2 * m[1] + ht**2 * m[2]) / 8


def check_replay(rec: FlowFieldModel, street: FlowFieldModel, frame_u: float, n_points: int, rng, float32=False):
    grid = rec.recorded
    period = rec.field.period
    worst = 0.0
    for _ in range(n_points):
        xg, yg = rng.uniform(grid.x[0], grid.x[-1]), rng.uniform(grid.y[0], grid.y[-1])
        t = rng.uniform(0.0, 3 * period if math.isfinite(period) else grid.t[-1])
        tau = t % period if math.isfinite(period) else t
        i = min(np.searchsorted(grid.x, xg, side="right") - 1, grid.nx - 2)
        j = min(np.searchsorted(grid.y, yg, side="right") - 1, grid.ny - 2)
        k = min(np.searchsorted(grid.t, tau, side="right") - 1, grid.nt - 2)
        cell = ((grid.x[i], grid.x[i + 1]), (grid.y[j], grid.y[j + 1]), (grid.t[k] + t - tau, grid.t[k + 1] + t - tau))
        f = lambda x, y, s: street.velocity(x + frame_u * s, y, s)  # noqa: E731 - the field in the window frame
        bound = interpolation_bound(f, xg, yg, t, cell)
        if float32:
            bound = bound + 2.0**-24 * 1.0  # storage rounding, |u| < 1 m/s
        got = np.array(rec.velocity(xg + frame_u * t, yg, t))
        exact = np.array(street.velocity(xg + frame_u * t, yg, t))
        err = np.abs(got - exact)
        assert np.all(err <= bound), f"({xg:.4f}, {yg:.4f}, t = {t:.4f}): error {err} > bound {bound}"
        worst = max(worst, float(np.max(err / np.maximum(bound, 1e-300))))
    return worst


def test_replay_of_sampled_street_within_interpolation_bound(tmp_path):
    """A grid sampled from the analytic street (window moving at 0.3 m/s, open periodic cycle) replays it
    within (h^2/8) max|f''| per axis."""
    street = FlowFieldModel(FlowFieldParameters(kind="karman"))
    frame_u = 0.3
    V = street.field.street_velocity[0]
    T = street.street.a / abs(V - frame_u)
    x = np.linspace(-0.5, 0.5, 41)
    y = np.linspace(-0.3, 0.3, 25)
    nt = 20
    t = np.arange(nt) * T / nt  # open cycle: the frame at T is the one at 0
    u, v = sample_street(street, x, y, t, frame_u)
    path = tmp_path / "street.npz"
    np.savez(path, x=x, y=y, t=t, u=u, v=v)
    rec = recorded(path, frame_u=frame_u, period=T)
    assert rec.field.period == T
    worst = check_replay(rec, street, frame_u, 60, np.random.default_rng(7))
    assert worst > 0.01  # the bound is not vacuous


def test_shipped_example_replays_default_street_and_regenerates(tmp_path):
    meta = json.loads(str(np.load(EXAMPLE)["meta"].reshape(-1)[0]))
    replay = {k: v for k, v in meta["replay"].items() if k not in ("kind", "data_file")}
    rec = FlowFieldModel(FlowFieldParameters(kind="recorded", data_file="karman_window.npz", **replay))
    street = FlowFieldModel(FlowFieldParameters(kind="karman"))
    assert meta["street"]["Gamma"] == street.street.Gamma and meta["street"]["rc"] == street.params.rc
    assert meta["street"]["drift_speed"] == pytest.approx(street.street.drift_speed, rel=1e-15)
    worst = check_replay(rec, street, replay["frame_u"], 25, np.random.default_rng(8), float32=True)
    assert worst > 0.01
    assert EXAMPLE.stat().st_size < 400_000
    out = tmp_path / "again.npz"
    runpy.run_path(str(SCRIPT), run_name="not_main")["main"]([str(out)])
    assert out.read_bytes() == EXAMPLE.read_bytes(), "make_example_field.py no longer reproduces the shipped file"


def small_grid():
    x = np.array([0.0, 0.5, 1.5])
    y = np.array([-1.0, 1.0])
    t = np.array([0.0, 1.0, 3.0])
    rng = np.random.default_rng(1)
    return x, y, t, rng.normal(size=(3, 2, 3)), rng.normal(size=(3, 2, 3))


def test_trilinear_is_exact_for_trilinear_fields(tmp_path):
    """f = c0 + c1 x + c2 y + c3 t + c4 x y + c5 y t + c6 x t + c7 x y t is reproduced to rounding."""
    x, y, t, _, _ = small_grid()
    c = np.arange(1.0, 9.0)

    def f(X, Y, T):
        return c[0] + c[1] * X + c[2] * Y + c[3] * T + c[4] * X * Y + c[5] * Y * T + c[6] * X * T + c[7] * X * Y * T

    T_, Y_, X_ = np.meshgrid(t, y, x, indexing="ij")
    np.savez(tmp_path / "lin.npz", x=x, y=y, t=t, u=f(X_, Y_, T_), v=-f(X_, Y_, T_))
    m = recorded(
        tmp_path / "lin.npz", periodic=False, x_offset=2.0, y_offset=-0.5, frame_u=0.1, frame_v=0.05, t_offset=0.5
    )
    rng = np.random.default_rng(0)
    for _ in range(50):
        s = rng.uniform(0, 2.5)
        xg, yg = rng.uniform(0, 1.5), rng.uniform(-1, 1)
        u, v = m.velocity(xg + 2.0 + 0.1 * s, yg - 0.5 + 0.05 * s, s)
        assert u == pytest.approx(f(xg, yg, s + 0.5), abs=1e-12) and v == pytest.approx(-f(xg, yg, s + 0.5), abs=1e-12)


def test_periodic_wrap_and_time_range(tmp_path):
    x, y, t, u, v = small_grid()
    np.savez(tmp_path / "g.npz", x=x, y=y, t=t, u=u, v=v)
    m = recorded(tmp_path / "g.npz", period=4.0)  # open cycle: t = 3 -> 4 interpolates back to the first frame
    for s in (3.5, 7.5, -0.5):
        np.testing.assert_allclose(
            m.velocity(0.0, -1.0, s), (0.5 * (u[2, 0, 0] + u[0, 0, 0]), 0.5 * (v[2, 0, 0] + v[0, 0, 0])), atol=1e-15
        )
    np.testing.assert_allclose(m.velocity(0.5, 1.0, 9.0), (u[1, 1, 1], v[1, 1, 1]), atol=1e-15)  # 9 = 1 + 2 periods
    closed = recorded(tmp_path / "g.npz")  # period 0: t[-1] - t[0], the last frame closes the cycle
    assert closed.field.period == 3.0
    np.testing.assert_allclose(closed.velocity(1.5, 1.0, 4.0), (u[1, 1, 2], v[1, 1, 2]), atol=1e-15)
    once = recorded(tmp_path / "g.npz", periodic=False)
    with pytest.raises(ValueError, match=r"time t = 3\.5 s .* outside \[0, 3\] s"):
        once.velocity(0.0, 0.0, 3.5)
    with pytest.raises(ValueError, match="period: expected >= the recording's span"):
        recorded(tmp_path / "g.npz", period=2.0)


def test_long_csv_equals_npz(tmp_path):
    x, y, t, u, v = small_grid()
    rows = [
        (float(xi), float(yj), float(tk), float(u[k, j, i]), float(v[k, j, i]))
        for k, tk in enumerate(t)
        for j, yj in enumerate(y)
        for i, xi in enumerate(x)
    ]
    order = np.random.default_rng(2).permutation(len(rows))
    lines = ["# exported velocity field", "t, x, u, y, v"] + [
        f"{rows[n][2]!r}, {rows[n][0]!r}, {rows[n][3]!r}, {rows[n][1]!r}, {rows[n][4]!r}" for n in order
    ]
    (tmp_path / "f.csv").write_text("\n".join(lines) + "\n")
    np.savez(tmp_path / "f.npz", x=x, y=y, t=t, u=u, v=v)
    a, b = recorded(tmp_path / "f.csv"), recorded(tmp_path / "f.npz")
    for q in [(0.2, 0.3, 0.7), (1.4, -0.9, 2.2), (0.5, 1.0, 1.0)]:
        assert a.velocity(*q) == b.velocity(*q)
    # incomplete grid and repeated rows
    (tmp_path / "short.csv").write_text("\n".join(lines[:-1]) + "\n")
    with pytest.raises(ValueError, match="data_file: .*do not form a full grid"):
        recorded(tmp_path / "short.csv")
    (tmp_path / "rep.csv").write_text("\n".join(lines[:-1] + [lines[3]]) + "\n")
    with pytest.raises(ValueError, match="data_file: .*repeated"):
        recorded(tmp_path / "rep.csv")
    (tmp_path / "hdr.csv").write_text("a, b, c\n1, 2, 3\n")
    with pytest.raises(ValueError, match="data_file: .*header must name columns"):
        recorded(tmp_path / "hdr.csv")


@pytest.mark.parametrize(
    "change, message",
    [
        (lambda d: d.update(x=d["x"][::-1].copy()), r"axis x: expected strictly increasing"),
        (lambda d: d.update(y=np.array([0.0, 0.0])), r"axis y: expected strictly increasing"),
        (lambda d: d.update(u=d["u"][:, :, :2]), r"u: expected shape \(nt, ny, nx\) = \(3, 2, 3\), got \(3, 2, 2\)"),
        (lambda d: d.update(v=d["v"][:2]), r"v: expected shape .* got \(2, 2, 3\)"),
        (lambda d: d.pop("t"), r"missing array\(s\) t"),
        (lambda d: d["u"].__setitem__((0, 0, 0), np.nan), r"u: non-finite"),
        (lambda d: d.update(x=np.array([1.0])), r"axis x: expected a 1-D array of at least 2"),
        (lambda d: d.update(meta=np.array(json.dumps({"units": {"u": "cm/s"}}))), r"u in 'cm/s', expected SI 'm/s'"),
    ],
)
def test_malformed_grid_is_rejected_naming_data_file(tmp_path, change, message):
    x, y, t, u, v = small_grid()
    d = dict(x=x, y=y, t=t, u=u, v=v)
    change(d)
    np.savez(tmp_path / "bad.npz", **d)
    with pytest.raises(ValueError, match=r"^data_file: .*" + message):
        recorded(tmp_path / "bad.npz")


def test_out_of_grid_query_names_the_point(tmp_path):
    x, y, t, u, v = small_grid()
    np.savez(tmp_path / "g.npz", x=x, y=y, t=t, u=u, v=v)
    m = recorded(tmp_path / "g.npz")
    m.initialize(0.0, np.array([0.1, 0.0, 0.2, 0.0, 0.3, 0.0]))
    with pytest.raises(ValueError, match=r"point p1 = \(1\.6, 0\) m at t = 0 s .* outside x in \[0, 1\.5\]"):
        m.outputs(np.array([0.1, 0.0, 1.6, 0.0, 0.3, 0.0]))
    with pytest.raises(ValueError, match="point p0"):  # initialization fails early for a start outside the grid
        m.initialize(0.0, np.array([0.1, 1.5, 0.2, 0.0, 0.3, 0.0]))


def test_relative_paths_look_in_data_folder_then_cwd(tmp_path, monkeypatch):
    x, y, t, u, v = small_grid()
    monkeypatch.chdir(tmp_path)
    np.savez(tmp_path / "karman_window.npz", x=x, y=y, t=t, u=u, v=v)  # shadows nothing: data/ comes first
    np.savez(tmp_path / "mine.npz", x=x, y=y, t=t, u=u, v=v)
    assert recorded("karman_window.npz").recorded.source.endswith(str(EXAMPLE))
    assert recorded("mine.npz").recorded.nx == 3
    with pytest.raises(ValueError, match=r"data_file: no such file 'nothere.npz' \(looked in .*data, .*\)"):
        recorded("nothere.npz")
