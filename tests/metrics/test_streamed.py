"""Metrics and plot data read from the CSV in chunks against the same computed on the whole in-memory table."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

import cosim.analysis.metrics
import cosim.simulation.master
import cosim.simulation.run
import cosim.stepping.recorder
from cosim.analysis.metrics import compute_metrics, period_averaged_speed, read_csv, resolve_columns
from cosim.analysis.plots import collect_all
from cosim.analysis.streamed import Columns, metrics_from_columns, metrics_from_csv, vbar_chunks
from cosim.stepping.recorder import CsvRecorder
from fmus.plant.model import FishPlantParameters

from .test_plots import SEGMENTS, variant

REPO = Path(__file__).resolve().parents[2]
CHUNKS = (7, 64, 10_000)  # a chunk shorter than a period, a few periods, the whole record


def write_csv(path, table) -> None:
    rec = CsvRecorder(path)
    names = list(table)
    rec.start(names, [""] * len(names))
    rec.write(np.column_stack([table[n] for n in names]))
    rec.close()


def floats_close(a, b, path="", rel=1e-12):
    """Same structure and strings; floats equal to rel (an absolute 1e-12 for values near zero)."""
    if isinstance(a, dict):
        assert set(a) == set(b), f"{path}: keys {sorted(set(a) ^ set(b))}"
        for k in a:
            floats_close(a[k], b[k], f"{path}.{k}", rel)
    elif isinstance(a, list):
        assert len(a) == len(b), f"{path}: {len(a)} != {len(b)} items"
        for i, (x, y) in enumerate(zip(a, b, strict=False)):
            floats_close(x, y, f"{path}[{i}]", rel)
    elif isinstance(a, float) and isinstance(b, float):
        assert math.isclose(a, b, rel_tol=rel, abs_tol=1e-12), f"{path}: {a!r} != {b!r}"
    else:
        assert a == b, f"{path}: {a!r} != {b!r}"


def tables():
    """Records that take each path: the plant's integrals, sampled powers, joint powers from torque x speed,
    a wrapped phase, a frequency only, and a record cut mid-segment."""
    base = variant(1.0, 0.6)
    rng = np.random.default_rng(3)
    t = base["time"]
    full = dict(
        base,
        **{
            "plant.power1": base["plant.torque1"] * base["plant.omega10"],
            "plant.power2": base["plant.torque2"] * base["plant.omega21"],
        },
    )
    dt = np.diff(t)
    for name, p in (("plant.work1", full["plant.power1"]), ("plant.work2", full["plant.power2"])):
        full[name] = np.concatenate(([0.0], np.cumsum(0.5 * (p[1:] + p[:-1]) * dt)))
        pos = np.maximum(p, 0.0)
        full[name + "_positive"] = np.concatenate(([0.0], np.cumsum(0.5 * (pos[1:] + pos[:-1]) * dt)))
    fv = full["plant.thrust"] * full["plant.speed"]
    full["plant.useful_work"] = np.concatenate(([0.0], np.cumsum(0.5 * (fv[1:] + fv[:-1]) * dt)))
    for name in ("head_drag_loss", "body_plate_loss", "tail_plate_loss", "flow_work"):  # the budget's integrals
        full[f"plant.{name}"] = np.cumsum(rng.random(t.size)) * 1e-3
    full["plant.kinetic_energy"] = 0.5 + 0.1 * np.sin(full["controller.phase"])
    full["plant.speed"] = full["plant.speed"] + 1e-3 * rng.standard_normal(t.size)  # no exact symmetries
    wrapped = dict(base, **{"controller.phase": np.mod(base["controller.phase"], 2 * np.pi)})
    frequency = {k: v for k, v in base.items() if k != "controller.phase"}
    cut = {k: v[: int(0.9 * t.size)] for k, v in full.items()}
    return {"integrals": full, "torque_x_speed": base, "wrapped": wrapped, "frequency": frequency, "cut": cut}


@pytest.mark.parametrize("case", sorted(tables()))
def test_metrics_from_the_csv_equal_those_of_the_whole_table(tmp_path, case):
    table = tables()[case]
    write_csv(tmp_path / "run.csv", table)
    drag = {"rho": 1000.0, "C0": 0.9, "A0": 0.03}
    whole = compute_metrics(read_csv(tmp_path / "run.csv"), SEGMENTS, head_drag=drag)
    assert whole["segments"][1]["mean_speed"] is not None, "the case must exercise the steady window"
    if case in ("integrals", "cut"):
        assert whole["segments"][1]["power_budget"] is not None, "the case must exercise the power budget"
    for rows in CHUNKS:
        streamed = metrics_from_csv(tmp_path / "run.csv", SEGMENTS, chunk_rows=rows, head_drag=drag)
        # per-period values are the same doubles: the same code on the same samples
        assert streamed["efficiency_series"] == whole["efficiency_series"], f"{case}, {rows} rows per chunk"
        for a, b in zip(streamed["segments"], whole["segments"], strict=False):
            assert (a["window"], a["periods_used"], a["reasons"]) == (b["window"], b["periods_used"], b["reasons"])
        # window integrals are sums of per-chunk sums: equal to rounding
        floats_close(streamed, whole, f"{case}/{rows}")


def test_period_averaged_speed_in_chunks_is_the_same_double():
    table = tables()["integrals"]
    cols = resolve_columns()
    whole = period_averaged_speed(table)
    for rows in CHUNKS:
        blocks = list(vbar_chunks(Columns.from_table(table, chunk_rows=rows), cols, "phase", []))
        index = np.concatenate([b["index"] for b in blocks])
        np.testing.assert_array_equal(index, np.arange(whole.size), err_msg="every sample once, in order")
        np.testing.assert_array_equal(
            np.concatenate([b["vbar"] for b in blocks]), whole, err_msg=f"{rows} rows per chunk"
        )


def test_truncated_last_row_is_dropped_as_by_read_csv(tmp_path):
    table = tables()["integrals"]
    write_csv(tmp_path / "run.csv", table)
    text = (tmp_path / "run.csv").read_text()
    (tmp_path / "run.csv").write_text(text[: text.rindex("\n", 0, len(text) - 1) + 9])  # half the last row
    whole = compute_metrics(read_csv(tmp_path / "run.csv"), SEGMENTS)
    src = Columns.from_csv(tmp_path / "run.csv", chunk_rows=64)
    assert src.rows == len(table["time"]) - 1
    floats_close(metrics_from_columns(src, SEGMENTS), whole)
    lines = text.splitlines(keepends=True)
    (tmp_path / "bad.csv").write_text("".join(lines[:3] + ["1,2\n"] + lines[3:]))  # a short row mid-file
    with pytest.raises(ValueError, match=r"bad\.csv:4: expected \d+ fields, got 2"):
        Columns.from_csv(tmp_path / "bad.csv")


def test_plot_series_from_the_csv_equal_those_of_the_table(tmp_path):
    tabs = {"PM": tables()["integrals"], "VMM": variant(0.8, 0.5)}
    for name, table in tabs.items():
        write_csv(tmp_path / f"{name}.csv", table)
    cols = list(resolve_columns().values())
    from_table = collect_all({k: Columns.from_table(v, cols) for k, v in tabs.items()}, SEGMENTS)
    from_csv = collect_all({k: Columns.from_csv(tmp_path / f"{k}.csv", cols, chunk_rows=50) for k in tabs}, SEGMENTS)
    for name in tabs:
        a, b = from_table[name], from_csv[name]
        assert a.windows == b.windows and a.lags == b.lags
        for role in a.lines:
            np.testing.assert_array_equal(a.lines[role], b.lines[role], err_msg=role)
            for j, (za, zb) in enumerate(zip(a.zoom.get(role, []), b.zoom.get(role, []), strict=False)):
                np.testing.assert_array_equal(za, zb, err_msg=f"{role} zoom {j}")
        np.testing.assert_array_equal(a.vbar, b.vbar)
        np.testing.assert_array_equal(a.efficiency["time"], b.efficiency["time"])
    t = tabs["PM"]["time"]
    vbar = period_averaged_speed(tabs["PM"])
    stride = math.ceil(t.size / 6000)
    np.testing.assert_array_equal(from_csv["PM"].vbar[1], vbar[::stride], err_msg="every stride-th sample")
    # the set speed is drawn through the samples where it changes: 0.4 until 6 s, then 0.5
    tv, vv = from_csv["PM"].v_ref
    i = int(np.searchsorted(t, 6.0 - 1e-9))
    np.testing.assert_array_equal(tv, [t[0], t[i - 1], t[i], t[-1]])
    np.testing.assert_array_equal(vv, [0.4, 0.4, 0.5, 0.5])


@pytest.mark.slow
def test_run_scenario_builds_no_table_unless_asked(tmp_path, monkeypatch, fmu_dir):
    """The master's metrics and plots come from the CSV in chunks; tables=True still returns every value."""
    data = json.loads((REPO / "steady.json").read_text())
    data["events"] = [{"time": 1.5, "set": {"controller.v_ref": 0.5}}]

    def forbidden(*args, **kwargs):
        raise AssertionError("a whole table was built")

    with monkeypatch.context() as m:
        m.setattr(cosim.simulation.run, "TableRecorder", forbidden)
        m.setattr(cosim.stepping.recorder, "read_csv", forbidden)
        m.setattr(cosim.analysis.metrics, "read_csv", forbidden)
        m.setattr(cosim.analysis.metrics, "compute_metrics", forbidden)
        lean = cosim.simulation.master.run_scenario(
            tmp_path / "steady.json", out=tmp_path / "lean", variants=["PM"], stop=3.0, data=data, fmu_dir=fmu_dir
        )
    assert lean.ok and lean.tables == {}
    assert {p.name for p in lean.plots} == {
        "speed.png",
        "theta10.png",
        "omega21.png",
        "M2.png",
        "efficiency.png",
        "gait_table.png",
        "power_budget.png",
    }  # no spindle figure: in PM the spindle does not act
    full = cosim.simulation.master.run_scenario(
        tmp_path / "steady.json",
        out=tmp_path / "full",
        variants=["PM"],
        stop=3.0,
        data=data,
        fmu_dir=fmu_dir,
        plots=False,
        tables=True,
    )
    table = full.tables["PM"]
    on_disk = read_csv(tmp_path / "lean" / "PM.csv")
    assert set(table) == set(on_disk)
    for name in table:
        np.testing.assert_array_equal(table[name], on_disk[name], err_msg=name)
    metrics = lean.summary["variants"]["PM"]["metrics"]
    assert metrics["segments"][1]["mean_speed"] is not None
    p = FishPlantParameters()  # the master reads the plant's head-drag parameters from its start values
    floats_close(
        metrics, compute_metrics(table, lean.summary["segments"], head_drag={"rho": p.rho, "C0": p.C0, "A0": p.A0})
    )


def test_a_full_temporary_folder_is_one_line_naming_the_csv(tmp_path, monkeypatch):
    write_csv(tmp_path / "run.csv", variant(1.0, 0.6))

    class Full:
        def write(self, data):
            raise OSError(28, "No space left on device")

        def close(self):
            self.closed = True

    monkeypatch.setattr("cosim.analysis.streamed.tempfile.TemporaryFile", lambda **kw: Full())
    with pytest.raises(
        OSError,
        match=r"^\[Errno 28\] No space left on device: writing a temporary copy of "
        r"columns of .*run\.csv in ",
    ):
        Columns.from_csv(tmp_path / "run.csv")
