"""The house's one progress bar (batch.ProgressLine): runs per second for batch work, a
percentage for a single run (commands.common.Progress), nothing but plain lines off a terminal."""

from __future__ import annotations

import io

from twmr_mj.tuning.batch import ProgressLine


def test_batch_bar_counts_runs_and_their_rate() -> None:
    out = io.StringIO()
    bar = ProgressLine("sweep circle", 40, out, enabled=True)
    bar.update(10, force=True)
    text = out.getvalue()
    assert text.startswith("\rsweep circle [#######.......................] 10/40 (")
    assert " runs/s) " in text
    bar.close()
    assert out.getvalue().endswith("\n")


def test_single_run_bar_is_a_percentage() -> None:
    out = io.StringIO()
    bar = ProgressLine("spiral bfsmc", 1000, out, enabled=True, unit=None)
    bar.update(250, force=True)
    assert "[#######.......................]  25.0% " in out.getvalue()
    assert "/s" not in out.getvalue()


def test_off_a_terminal_only_log_lines_are_written() -> None:
    out = io.StringIO()  # not a tty
    bar = ProgressLine("tune", 5, out)
    for k in range(6):
        bar.update(k, force=True)
    bar.log("iteration 1: best 0.3")
    bar.close()
    assert out.getvalue() == "iteration 1: best 0.3\n"


def test_the_single_run_progress_is_that_bar() -> None:
    from twmr_mj.commands.common import Progress

    p = Progress("circle bsmc")
    assert p._bar.unit is None and p._bar.total == 1000
    p(0.5)
    p(1.0)  # closes the line; nothing drawn off a terminal
