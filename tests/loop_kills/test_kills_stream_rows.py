"""MeasurementStream's lazily built rows (2026-12-22): the scalar loop reads next(), the batch
engine take(); a block's Python rows are built only when next() first reads it. In mutmut's
selection, so the stream's mutants meet it."""

from __future__ import annotations

from twmr_mj import scenario
from twmr_mj.loop import MeasurementStream


def test_next_and_take_mixed_in_one_stream_give_the_numbers_of_next_alone() -> None:
    """next() builds a block's Python rows only when it first reads that block (the batch
    engine reads the arrays through take() and never pays for them): a stream that mixes the
    two, next() first in a block, after a take() in it, and across the 1000-row blocks, gives
    what next() alone gives, and take() alone builds no rows."""
    sc = scenario.load("circle", ["seed=9", "faults.dropout_probability=0.3",
                                  "faults.outlier_probability=0.2", "faults.outlier_size=0.5"])
    mixed, ref = MeasurementStream(sc, 1), MeasurementStream(sc, 1)
    for kind, n in (("next", 2), ("take", 5), ("next", 3), ("take", 989), ("next", 4),
                    ("take", 1200), ("next", 900)):
        if kind == "take":
            noise, lost, _ = mixed.take(n)
            for j in range(n):
                row = ref.next()
                assert bool(lost[j]) == (row is None)
                if row is not None:
                    assert list(noise[j]) == list(row[:3])
        else:
            for _ in range(n):
                assert mixed.next() == ref.next()
    only_take = MeasurementStream(sc, 1)
    only_take.take(2500)
    assert only_take._rows == []
