"""The bar's rate and time left leave the start-up out (issue 14, first use): a fresh install
spends its first minute spawning workers and compiling the batch engine, and a rate counted
from the bar's creation then promised an hour for two minutes of work."""

from __future__ import annotations

import io

import pytest

from twmr_mj.tuning import batch


def test_rate_is_measured_from_the_first_progress_once_it_spans_two_seconds(
        monkeypatch: pytest.MonkeyPatch) -> None:
    clock = [100.0]
    monkeypatch.setattr(batch.time, "monotonic", lambda: clock[0])
    out = io.StringIO()
    bar = batch.ProgressLine("sweep spiral", 30, out, enabled=True)
    clock[0] += 5.0
    bar.update(0, force=True)
    assert out.getvalue().endswith("0/30 (starting) \x1b[K")
    clock[0] += 85.0  # 90 s of start-up, then the first run's worth
    bar.update(1, force=True)
    assert out.getvalue().endswith("1/30 (measuring the rate) \x1b[K")  # not "43 min left"
    assert bar.rate(1) == pytest.approx(1 / 90)  # nothing since the first progress yet
    clock[0] += 1.0
    assert bar.rate(2) == pytest.approx(2 / 91)  # less than RATE_SPAN since it: as before
    clock[0] += 9.0  # 10 s after the first progress, 10 more runs
    bar.update(11, force=True)
    assert bar.rate(11) == pytest.approx(1.0)
    assert bar.time_left(11) == pytest.approx(19.0)
    assert "11/30 (1.0 runs/s, 19 s left)" in out.getvalue().rsplit("\r", 1)[1]


@pytest.mark.parametrize("cached, extra, says", [
    (False, {}, True), (True, {}, False), (False, {"quiet": True}, False),
    (False, {"scheduler": "tcp://h:1"}, False), (False, {"engine": "pool"}, False)])
def test_first_batch_run_on_an_install_says_it_compiles(
        cached: bool, extra: dict, says: bool, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    import argparse

    from twmr_mj.commands import batching

    monkeypatch.setattr(batching, "kernels_cached", lambda: cached)
    args = argparse.Namespace(**{"quiet": False, "scheduler": None, "engine": "auto", **extra})
    batching.compile_note(args)
    err = capsys.readouterr().err
    assert ("compiles its kernels" in err) is says
    assert len(err.splitlines()) == (1 if says else 0)

