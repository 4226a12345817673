"""The record's rows (awareness.harness.recorder.Recorder.append): every value lands in its
column with numpy's conversions, whatever mix of scalars and arrays the getters return."""

from __future__ import annotations

import math

import numpy as np
import pytest

from awareness.harness.recorder import Column, Recorder

COLUMNS = [
    Column("a", "-", lambda s: s["a"]),
    Column("v", "-", lambda s: s["v"], 3),
    Column("flag", "-", lambda s: s["flag"], dtype="bool"),
    Column("none", "-", lambda s: None),
    Column("one", "-", lambda s: np.array([7.5])),
    Column("t", "-", lambda s: (1, 2), 2),
]


def _by_column(source) -> np.ndarray:
    """The row as assigning each column's value to its slice gives (the reference)."""
    row = np.full(sum(c.width for c in COLUMNS), np.nan)
    k = 0
    for c in COLUMNS:
        row[k : k + c.width] = c.get(source)
        k += c.width
    return row


def test_a_row_holds_what_assigning_column_by_column_would():
    src = {"a": np.float64(0.1) + 0.2, "v": np.array([1e-300, -0.0, 3.0]), "flag": True}
    rec = Recorder(COLUMNS, 2)
    rec.append(src)
    got = rec.data[0]
    assert got.tobytes() == _by_column(src).tobytes()
    assert math.isnan(got[5]) and got[4] == 1.0 and got[6] == 7.5


def test_a_value_of_the_wrong_width_is_refused():
    cols = [Column("v", "-", lambda s: np.zeros(2), 3), Column("w", "-", lambda s: 1.0, 1)]
    with pytest.raises(ValueError):
        Recorder(cols, 1).append(None)
    cols = [Column("v", "-", lambda s: (1.0, 2.0), 3), Column("w", "-", lambda s: [1.0, 2.0])]
    with pytest.raises(ValueError):
        Recorder(cols, 1).append(None)
