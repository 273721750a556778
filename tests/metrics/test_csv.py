"""The result-CSV reader (cosim.stepping.recorder.scan_csv, whole or in blocks): both header styles, delimiters,
truncated last rows, and metrics after a round trip."""

from __future__ import annotations

import numpy as np
import pytest

from cosim.analysis.metrics import compute_metrics, read_csv


def write(path, text):
    path.write_text(text)
    return path


def test_one_row_header_with_units_in_brackets(tmp_path):
    p = write(
        tmp_path / "a.csv", "time [s],plant.speed [m/s],controller.phase [rad],flag\n0,0.1,0,1\n0.001,0.2,0.5,0\n"
    )
    table = read_csv(p)
    assert list(table) == ["time", "plant.speed", "controller.phase", "flag"]
    assert table.units == {"time": "s", "plant.speed": "m/s", "controller.phase": "rad", "flag": ""}
    np.testing.assert_array_equal(table["plant.speed"], [0.1, 0.2])


def test_two_row_header_names_then_units(tmp_path):
    p = write(tmp_path / "b.csv", "time,plant.speed,plant.thrust,x\ns,m/s,N,1\n0,1.5,2,3\n1,2.5,3,4\n")
    table = read_csv(p)
    assert table.units == {"time": "s", "plant.speed": "m/s", "plant.thrust": "N", "x": "1"}
    np.testing.assert_array_equal(table["time"], [0.0, 1.0])
    np.testing.assert_array_equal(table["x"], [3.0, 4.0])


def test_semicolon_comments_blank_lines_and_quotes(tmp_path):
    p = write(tmp_path / "c.csv", '# produced by a run\n"time [s]";"a.b [N.m]"\n\n0;1e-3\n# note\n1;-2.5\n')
    table = read_csv(p)
    assert table.units == {"time": "s", "a.b": "N.m"}
    np.testing.assert_array_equal(table["a.b"], [1e-3, -2.5])


def test_truncated_last_row_is_dropped_but_a_bad_middle_row_raises(tmp_path):
    p = write(tmp_path / "d.csv", "time [s],v [m/s]\n0,1\n1,2\n2,")
    assert read_csv(p)["time"].size == 2  # cut after the delimiter, no final newline
    p = write(tmp_path / "d2.csv", "time [s],v [m/s]\n0,1\n1,2\n2,\n")
    table = read_csv(p)  # a complete row with an empty cell: NaN
    assert table["time"].size == 3 and np.isnan(table["v"][-1])
    p = write(tmp_path / "d3.csv", "time [s],v [m/s]\n0,1\n1,2")
    assert read_csv(p)["time"].size == 2  # no final newline but complete: kept
    p = write(tmp_path / "e.csv", "time [s],v [m/s]\n0,1\n1,2\n2")
    assert read_csv(p)["time"].size == 2
    p = write(tmp_path / "f.csv", "time [s],v [m/s]\n0,1\n1\n2,3\n")
    with pytest.raises(ValueError, match=r"f\.csv:3: expected 2 fields"):
        read_csv(p)
    p = write(tmp_path / "g.csv", "time [s],v [m/s]\n0,1\n1,x\n2,3\n")
    with pytest.raises(ValueError, match=r"g\.csv:3: not a number"):
        read_csv(p)


def test_header_only_and_duplicates(tmp_path):
    table = read_csv(write(tmp_path / "h.csv", "time [s],v [m/s]\n"))
    assert table["time"].size == 0 and table.units["v"] == "m/s"
    with pytest.raises(ValueError, match="duplicate"):
        read_csv(write(tmp_path / "i.csv", "time [s],v [m/s],v [m/s]\n0,1,2\n"))
    with pytest.raises(ValueError, match="no header"):
        read_csv(write(tmp_path / "j.csv", "\n# nothing\n"))


@pytest.mark.parametrize("style", ["one-row", "two-row"])
def test_metrics_survive_the_round_trip(tmp_path, style):
    t = np.arange(0, 8.0 + 5e-4, 1e-3)
    ph = 2 * np.pi * 2.2 * t
    table = {
        "time": t,
        "controller.phase": ph,
        "plant.speed": 0.4 + 0.1 * np.sin(2 * ph),
        "plant.theta10": 0.3 * np.sin(ph - 0.5),
        "controller.theta10_ref": 0.3 * np.sin(ph),
        "plant.thrust": 1 + np.sin(2 * ph),
        "plant.power1": 1 + np.sin(ph),
        "plant.power2": np.cos(ph),
    }
    units = {
        "time": "s",
        "controller.phase": "rad",
        "plant.speed": "m/s",
        "plant.theta10": "rad",
        "controller.theta10_ref": "rad",
        "plant.thrust": "N",
        "plant.power1": "W",
        "plant.power2": "W",
    }
    names = list(table)
    if style == "one-row":
        header = ",".join(f"{n} [{units[n]}]" for n in names) + "\n"
    else:
        header = ",".join(names) + "\n" + ",".join(units[n] for n in names) + "\n"
    rows = np.column_stack([table[n] for n in names])
    body = "\n".join(",".join(repr(float(x)) for x in row) for row in rows) + "\n"
    back = read_csv(write(tmp_path / "r.csv", header + body))
    assert back.units == units
    segs = [{"start": 0.0, "stop": 8.0, "v_ref": 0.4}]
    assert compute_metrics(back, segs) == compute_metrics(table, segs)


CASES = {
    "one-row": "time [s],v [m/s],w\n0,1,2\n0.5,,3\n1,2,4\n1.5,3,5\n2,4,6\n",
    "two-row": "time,v,w\ns,m/s,1\n0,1,2\n1,2,3\n2,3,4\n",
    "comments": "# a run\ntime [s];v [m/s];w\n\n0;1;2\n# note\n1;2;3\n2;3;4\n",
    "truncated": "time [s],v [m/s],w\n0,1,2\n1,2,3\n2,3,",
    "header only": "time [s],v [m/s],w\n",
}


@pytest.mark.parametrize("case", list(CASES))
@pytest.mark.parametrize("chunk_rows", [1, 2, 1000])
def test_the_streamed_columns_read_what_read_csv_reads(tmp_path, case, chunk_rows):
    from cosim.analysis.streamed import Columns
    from cosim.stepping.recorder import scan_csv

    p = write(tmp_path / "x.csv", CASES[case])
    whole = read_csv(p)
    blocks = list(scan_csv(p, ["time", "w"], chunk_rows=chunk_rows))
    assert all(names == ["time", "w"] and units == {k: whole.units[k] for k in names} for names, units, _ in blocks)
    got = np.concatenate([b for _, _, b in blocks])
    np.testing.assert_array_equal(got, np.column_stack([whole["time"], whole["w"]]).reshape(-1, 2))
    cols = Columns.from_csv(p, ["v", "time"], chunk_rows=chunk_rows)
    try:
        assert cols.names == ["time", "v"] and cols.rows == whole["time"].size
        back = cols.whole(["time", "v"])
        np.testing.assert_array_equal(back["v"], whole["v"])
    finally:
        cols.close()


def test_a_bad_row_in_a_later_block_is_named_by_its_line(tmp_path):
    from cosim.stepping.recorder import scan_csv

    p = write(tmp_path / "bad.csv", "time [s],v [m/s]\n0,1\n1,2\n2,3\n3,x\n4,5\n")
    with pytest.raises(ValueError, match=r"bad\.csv:5: not a number"):
        list(scan_csv(p, chunk_rows=2))
