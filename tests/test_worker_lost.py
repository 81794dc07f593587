"""A worker that dies mid-batch (issue 15, item 1): the batch finishes with every run's result,
identical to an undisturbed batch, and says what was run again; a run that kills its worker
every time is given up after ``batch.RETRIES`` retries and the rest complete.

The deaths are real: SIGKILL to one process of a local pool (from the progress callback, so
at a known point of the batch), and a task function that ends its worker with ``os._exit``
for one tag (this module is importable in the workers: pytest puts tests/ on sys.path and the
forkserver inherits it).
"""

from __future__ import annotations

import os
import signal
from typing import Any

import pytest

from twmr_mj.tuning import batch, sweep

POISON = ("bfsmc", 4)


def _tasks(n: int = 6) -> list[batch.RunTask]:
    from twmr_mj import scenario

    base = scenario.load("circle", ["duration=0.3"]).as_dict()
    return sweep.prepare_tasks(sweep.bases_for(base, ["bsmc", "bfsmc"]), sweep.make_draws(n, 3))


def _same(a: batch.RunOutcome, b: batch.RunOutcome) -> bool:
    """Bit for bit (repr: exact for floats, and nan equals nan)."""
    return repr((a.tag, a.metrics, a.completed, a.t_stop, a.reason, a.counts)) == repr(
        (b.tag, b.metrics, b.completed, b.t_stop, b.reason, b.counts))


def _poison_or_run(task: batch.RunTask) -> batch.RunOutcome:
    if task.tag == POISON:
        os._exit(3)  # a crash in C, an OOM kill: the worker is gone without a word
    return batch.run_task(task)


@pytest.fixture(scope="module")
def reference() -> tuple[list[batch.RunTask], list[batch.RunOutcome]]:
    tasks = _tasks()
    return tasks, [batch.run_task(t) for t in tasks]


@pytest.fixture(scope="module")
def pool() -> Any:
    with batch.open_executor(2) as handle:
        yield handle


@pytest.mark.parametrize("engine", ["pool", "batch"])
def test_a_worker_killed_mid_batch_changes_no_result(
        engine: str, reference: Any, pool: Any, capsys: pytest.CaptureFixture[str]) -> None:
    tasks, expect = reference
    killed: list[int] = []
    seen: list[int] = []

    def on_result(i: int, out: batch.RunOutcome) -> None:
        seen.append(i)
        if len(seen) == 2 and not killed:  # the second run is back: kill its worker
            killed.append(out.worker)
            os.kill(out.worker, signal.SIGKILL)

    outs = batch.map_outcomes(pool, tasks, engine=engine, on_result=on_result, max_chunk=2)
    err = capsys.readouterr().err
    assert killed
    assert len(outs) == len(tasks) and all(_same(a, b) for a, b in zip(outs, expect,
                                                                          strict=True))
    assert sorted(seen) == list(range(len(tasks)))  # every run reported once
    lines = [x for x in err.splitlines() if "worker crash" in x]
    assert len(lines) == 1 and "recovered" in lines[0] and "given up" not in lines[0], err
    # the batch ran on a fresh pool: it still works
    assert _same(batch.map_outcomes(pool, tasks[:1], engine="pool")[0], expect[0])


def test_a_run_that_kills_its_worker_every_time_is_given_up(
        reference: Any, pool: Any, capsys: pytest.CaptureFixture[str]) -> None:
    tasks, expect = reference
    assert any(t.tag == POISON for t in tasks)
    outs = batch.map_runs(pool, _poison_or_run, tasks, on_lost=lambda _, t: batch.lost_outcome(t))
    err = capsys.readouterr().err
    for task, out, ref in zip(tasks, outs, expect, strict=True):
        if task.tag == POISON:
            assert not out.completed and out.reason == batch.LOST_REASON and out.tag == POISON
        else:
            assert _same(out, ref)
    lines = [x for x in err.splitlines() if "worker crash" in x]
    assert len(lines) == 1 and f"given up after {batch.RETRIES + 1} attempts" in lines[0], err
    # without on_lost: the others finish, then WorkerLost names the task
    with pytest.raises(batch.WorkerLost, match="killed their worker"):
        batch.map_runs(pool, _poison_or_run, tasks, report=lambda _: None)


def test_a_worker_killed_mid_tune_changes_no_result(pool: Any,
                                                    capsys: pytest.CaptureFixture[str]) -> None:
    from twmr_mj import scenario
    from twmr_mj.tuning import gains, tune

    sc = scenario.load("circle", ['controller="bfsmc"', "duration=0.3"]).as_dict()
    config = tune.TuneConfig((sc,), gains.gain_vector("bfsmc"), particles=4, iterations=3,
                             seed=2)
    straight = tune.tune(config, pool, engine="pool")
    killed: list[int] = []

    def progress(event: str, info: Any) -> None:
        if event == "run" and info["iteration"] == 2 and not killed:
            pid = next(iter(pool.executor._processes))  # one process of the pool
            killed.append(pid)
            os.kill(pid, signal.SIGKILL)

    res = tune.tune(config, pool, engine="pool", progress=progress)
    assert killed and "worker crash" in capsys.readouterr().err
    assert res.gains == straight.gains and res.history == straight.history
    assert res.best_cost == straight.best_cost and res.runs == straight.runs == 12


def _dask_cluster(n_workers: int) -> Any:
    """A local Dask cluster of ``n_workers`` one-thread worker processes, each with its nanny.

    Scheduler settings (read when the scheduler starts): ``allowed-failures`` 1, so a task on a
    worker that dies twice is KilledWorker (two nanny restarts per Dask attempt, not Dask's
    default four); ``worker-saturation`` 1.0, so a worker holds the one task it runs and not a
    second one queued behind it (Dask's 1.1 rounds up to two per thread), so fewer ordinary
    runs share the poisoned run's worker. Those that still do are KilledWorker beside it and
    must come back through ``map_runs``'s rerun alone: the test checks every one of them.
    """
    import dask
    import distributed

    with dask.config.set({"distributed.scheduler.allowed-failures": 1,
                          "distributed.scheduler.worker-saturation": 1.0}):
        return distributed.LocalCluster(host="127.0.0.1", n_workers=n_workers,
                                        threads_per_worker=1, processes=True,
                                        dashboard_address="127.0.0.1:0")


@pytest.mark.slow
@pytest.mark.timeout(300)  # measured 22 s alone, about 60 s at load 4: never a hung CI
def test_a_dask_worker_killed_mid_batch_and_a_poisoned_run(reference: Any,
                                                            capsys: pytest.CaptureFixture[str]
                                                            ) -> None:
    """Dask reruns a dead worker's tasks itself (its nanny restarts the worker); a task that
    kills every worker it lands on ends in KilledWorker, is run once more alone and given up,
    and the ordinary runs beside it all complete (Dask marks those KilledWorker too when they
    shared a dying worker often enough: ``map_runs`` runs them again alone)."""
    pytest.importorskip("distributed")
    tasks, expect = reference
    with _dask_cluster(2) as cluster, \
            batch.open_executor(scheduler=cluster.scheduler_address) as handle:
        pids = list(handle._client.run(os.getpid).values())
        killed: list[int] = []

        def on_result(_: int, out: batch.RunOutcome) -> None:
            if not killed:
                killed.append(out.worker)
                os.kill(out.worker, signal.SIGKILL)

        outs = batch.map_outcomes(handle, tasks, engine="pool", on_result=on_result)
        assert killed and killed[0] in pids
        assert all(_same(a, b) for a, b in zip(outs, expect, strict=True))
        outs = batch.map_runs(handle, _poison_or_run, tasks,
                              on_lost=lambda _, t: batch.lost_outcome(t))
    for task, out, ref in zip(tasks, outs, expect, strict=True):
        assert (out.reason == batch.LOST_REASON) if task.tag == POISON else _same(out, ref)
    lines = [x for x in capsys.readouterr().err.splitlines() if "worker crash" in x]
    assert lines and "1 given up after 2 attempts" in lines[-1], lines


def _square_or_exit(x: int) -> int:
    """x * x; for x < 0 the worker ends without a word."""
    if x < 0:
        os._exit(3)
    return x * x


@pytest.mark.slow
@pytest.mark.timeout(120)  # before the fix this map waited forever
def test_a_dask_map_whose_cluster_has_no_worker_left_ends_with_no_workers() -> None:
    """The cluster's one worker dies on the fourth of six items and its nanny does not bring it
    back (told to close, as when a restart fails under load or the host is gone): the map ends
    ``no_workers_timeout`` later with NoWorkers, which says how many runs were not done and
    carries those that were (it used to wait on the futures forever)."""
    import time

    pytest.importorskip("distributed")
    with _dask_cluster(1) as cluster, \
            batch.open_executor(scheduler=cluster.scheduler_address,
                                no_workers_timeout=3.0) as handle:
        for nanny in cluster.workers.values():
            nanny.close_gracefully(reason="test: no restart")
        start = time.monotonic()
        with pytest.raises(batch.NoWorkers, match=r"^dask tcp://127\.0\.0\.1:\d+ \(1 worker "
                           r"threads\): no worker for 3 s; [3-6] of 6 run\(s\) not done$") as info:
            batch.map_runs(handle, _square_or_exit, iter([0, 1, 2, -1, 4, 5]), window=2)
        elapsed = time.monotonic() - start
        assert not handle._client.nthreads()
    assert 3.0 <= elapsed < 60.0, elapsed
    assert 3 not in info.value.results  # the item that ended the worker
    assert info.value.results == {i: i * i for i in info.value.results}
    assert set(info.value.results) <= {0, 1, 2, 4, 5}


def test_no_workers_timeout_must_be_positive() -> None:
    pytest.importorskip("distributed")
    with _dask_cluster(0) as cluster, pytest.raises(
            batch.BatchError, match=r"^no_workers_timeout 0: expected seconds > 0$"):
        batch.open_executor(scheduler=cluster.scheduler_address, no_workers_timeout=0)
