"""The CSV recorder's text: every double reads back bit for bit, whichever path formats its block."""

import numpy as np
import pytest

from cosim.stepping.recorder import CsvRecorder, read_csv


def _doubles(n: int, seed: int) -> np.ndarray:
    """Doubles of every kind: random bit patterns (subnormals to the largest), plain numbers, the edge cases."""
    rng = np.random.default_rng(seed)
    bits = rng.integers(0, 2**63, size=n, dtype=np.int64) * rng.choice([1, -1], n)
    x = bits.view(np.float64)
    x = np.where(np.isfinite(x), x, 1.5)
    edges = [0.0, -0.0, 5e-324, 2.2250738585072014e-308, 1.7976931348623157e308, 1e-5, 1e16, 0.1, 1 / 3]
    x[: len(edges)] = edges
    return x


def _record(path, rows, types=None):
    rec = CsvRecorder(path)
    names = [f"c{j}" for j in range(rows.shape[1])]
    rec.start(names, [""] * len(names), types)
    for block in np.array_split(rows, 3):
        rec.write(block)
    rec.close()
    return read_csv(path), names


@pytest.mark.parametrize("seed", [0, 1])
def test_finite_blocks_read_back_bit_for_bit(tmp_path, seed):
    rows = _doubles(20 * 37, seed).reshape(20, 37)
    table, names = _record(tmp_path / "r.csv", rows)
    back = np.column_stack([table[n] for n in names])
    assert back.view(np.int64).tolist() == rows.view(np.int64).tolist()


def test_a_block_with_nan_or_inf_and_whole_columns_keeps_them(tmp_path):
    rows = _doubles(6 * 4, 2).reshape(6, 4)
    rows[1, 2], rows[4, 1], rows[5, 3] = np.nan, np.inf, -np.inf
    rows[:, 0] = [0, 1, 2, 3, 4, 5]
    table, names = _record(tmp_path / "r.csv", rows)
    back = np.column_stack([table[n] for n in names])
    np.testing.assert_array_equal(back, rows)  # NaN equal to NaN
    text = (tmp_path / "r.csv").read_text().splitlines()
    assert text[2].split(",")[2] == "nan" and text[5].split(",")[1] == "inf" and text[6].split(",")[3] == "-inf"
    whole, _ = _record(tmp_path / "w.csv", rows[:, :1].copy(), types=["Integer"])
    assert (tmp_path / "w.csv").read_text().splitlines()[1:] == ["0", "1", "2", "3", "4", "5"]
    assert whole["c0"].tolist() == [0.0, 1.0, 2.0, 3.0, 4.0, 5.0]


def test_an_empty_block_writes_nothing(tmp_path):
    rec = CsvRecorder(tmp_path / "e.csv")
    rec.start(["time"], ["s"])
    rec.write(np.empty((0, 1)))
    rec.close()
    assert (tmp_path / "e.csv").read_text() == "time [s]\n"
