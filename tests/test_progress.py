"""The house's one progress bar (batch.ProgressLine): runs per second for batch work, a
percentage for a single run (commands.common.Progress), nothing but plain lines off a terminal."""

from __future__ import annotations

import io

import pytest

from twmr_mj.tuning.batch import ProgressLine


def test_batch_bar_counts_runs_and_their_rate() -> None:
    out = io.StringIO()
    bar = ProgressLine("sweep circle", 40, out, enabled=True)
    bar.update(10, force=True)
    text = out.getvalue()
    assert text.startswith("\rsweep circle [#######.......................] 10/40 (")
    assert " runs/s, " in text and " left) " in text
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


def test_batch_bar_shows_the_time_left_at_the_rate_so_far(monkeypatch: pytest.MonkeyPatch
                                                          ) -> None:
    """10 of 40 runs in 5 s: 2 runs/s, so 30 runs left take 15 s."""
    from twmr_mj.tuning import batch

    clock = [100.0]
    monkeypatch.setattr(batch.time, "monotonic", lambda: clock[0])
    out = io.StringIO()
    bar = ProgressLine("sweep circle", 40, out, enabled=True)
    clock[0] += 5.0
    bar.update(10, force=True)
    assert "10/40 (2.0 runs/s, 15 s left) " in out.getvalue()
    assert bar.time_left(10) == pytest.approx(15.0)
    clock[0] += 5.0
    bar.update(7.5, force=True)  # a poller's estimate below what is done: the bar stays
    assert out.getvalue().rsplit("\r", 1)[1].startswith("sweep circle [#######")
    assert "10/40 (1.0 runs/s, 30 s left)" in out.getvalue().rsplit("\r", 1)[1]


def test_format_seconds() -> None:
    from twmr_mj.tuning.batch import format_seconds

    assert format_seconds(42.4) == "42 s"
    assert format_seconds(185) == "3 min 05 s"
    assert format_seconds(3720) == "1 h 02 min"
    assert format_seconds(float("nan")) == "?"


def test_quiet_bar_writes_nothing_even_on_a_terminal() -> None:
    out = io.StringIO()
    bar = ProgressLine("tune", 5, out, enabled=True, quiet=True)
    bar.update(3, force=True)
    bar.log("iteration 1: best 0.3")
    bar.close()
    assert out.getvalue() == ""


def test_engine_reports_progress_inside_a_chunk_adding_up_to_its_runs() -> None:
    """The batch engine reports per 1000-step block (2.5 s runs: at 1 s and 2 s) and tops up
    at the end, so a bar reaches exactly the number of runs."""
    from twmr_mj import lockstep, scenario
    from twmr_mj.tuning.batch import RunTask

    tasks = [RunTask(scenario.load("circle", [f"seed={k}", "duration=2.5",
                                              'controller="bsmc"']).as_dict(), None, k)
             for k in range(3)]
    calls: list[float] = []
    lockstep.run_tasks(tasks, on_progress=calls.append)
    assert calls[:2] == pytest.approx([3 * 1000 / 2500, 3 * 1000 / 2500])
    assert sum(calls) == pytest.approx(3.0)


@pytest.mark.parametrize("engine", ["batch", "pool"])
def test_pool_workers_share_their_progress_with_the_main_process(engine: str) -> None:
    """The workers add each run's worth of work to the pool's shared count as it is done
    (the batch engine per block, the scalar loop per percent): by the end exactly the number
    of runs; the poller hands map_outcomes' caller values that never exceed it."""
    from twmr_mj import scenario
    from twmr_mj.tuning import batch

    tasks = [batch.RunTask(scenario.load("circle", [f"seed={k}", "duration=1.5",
                                                    'controller="bsmc"']).as_dict(), None, k)
             for k in range(2)]
    seen: list[float] = []
    with batch.open_executor(1) as handle:
        start = handle.runs_done.value
        batch.map_outcomes(handle, tasks, engine=engine, on_progress=seen.append)
        assert handle.runs_done.value - start == pytest.approx(2.0)
    assert all(0.0 <= v <= 2.0 for v in seen)


def _hold_the_count_and_die(_: object) -> None:
    """A pool task: take the pool's progress count's lock, then die with it held (as a worker
    SIGKILLed inside ``_add_runs`` does)."""
    import os
    import signal

    from twmr_mj.tuning import batch

    batch._RUNS_DONE.get_lock().acquire()
    os.kill(os.getpid(), signal.SIGKILL)


@pytest.mark.timeout(120)  # before the fix the next runs waited for the lock for good
def test_a_worker_killed_holding_the_count_stops_no_later_run() -> None:
    """A worker that dies holding the count's lock leaves it held. The renewed pool gets a
    fresh count that goes on from the old one's value, and the poller reads without the lock:
    the later runs finish and the progress reaches their number."""
    import concurrent.futures as cf

    from twmr_mj import scenario
    from twmr_mj.tuning import batch

    tasks = [batch.RunTask(scenario.load("circle", [f"seed={k}", "duration=0.3",
                                                    'controller="bsmc"']).as_dict(), None, k)
             for k in range(2)]
    seen: list[float] = []
    with batch.open_executor(1) as handle:
        old = handle.runs_done
        batch.map_outcomes(handle, tasks[:1], engine="pool")
        before = batch.count_value(old)
        assert before == pytest.approx(1.0)
        with pytest.raises(cf.process.BrokenProcessPool):
            handle.executor.submit(_hold_the_count_and_die, None).result(timeout=60)
        assert not old.get_lock().acquire(block=False)  # held by the dead worker, for good
        assert batch.count_value(old) == before  # read without the lock
        handle.renew()
        assert handle.runs_done is not old and batch.count_value(handle.runs_done) == before
        outs = batch.map_outcomes(handle, tasks, engine="pool", on_progress=seen.append)
        assert all(o.completed for o in outs)
        assert batch.count_value(handle.runs_done) == pytest.approx(before + 2.0)
    assert all(0.0 <= v <= 2.0 for v in seen)


def test_adding_work_waits_for_the_lock_a_moment_only(monkeypatch: pytest.MonkeyPatch
                                                      ) -> None:
    """With the count's lock held elsewhere, ``_add_runs`` returns after ``ADD_WAIT`` and
    keeps the work; the next call that gets the lock adds all of it."""
    import multiprocessing
    import threading
    import time

    from twmr_mj.tuning import batch

    count = multiprocessing.get_context("forkserver").Value("d", 0.0)
    monkeypatch.setattr(batch, "_RUNS_DONE", count)
    monkeypatch.setattr(batch, "_UNADDED", [0.0])
    held, release = threading.Event(), threading.Event()

    def hold() -> None:
        with count.get_lock():
            held.set()
            release.wait(10)

    t = threading.Thread(target=hold)
    t.start()
    held.wait(10)
    t0 = time.monotonic()
    batch._add_runs(1.0)  # returns: the lock is another thread's
    assert time.monotonic() - t0 < 5.0  # (the holder lets go after 10 s)
    assert batch.count_value(count) == 0.0 and batch._UNADDED == [1.0]
    release.set()
    t.join()
    batch._add_runs(0.5)
    assert batch.count_value(count) == 1.5 and batch._UNADDED == [0.0]
