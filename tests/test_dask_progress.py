"""Progress on a Dask cluster (issue 14): the workers' runs send their work done as Dask
events under the handle's own topic, the client adds them up in ``runs_done``, and
``map_outcomes(on_progress=...)`` sees the bar move inside a chunk, as on the process pool."""

from __future__ import annotations

import time

import pytest

from twmr_mj import scenario
from twmr_mj.tuning import batch


def _tasks(n: int, duration: float) -> list[batch.RunTask]:
    return [batch.RunTask(scenario.load("circle", [f"seed={k}", f"duration={duration}",
                                                   'controller="bsmc"']).as_dict(), None, k)
            for k in range(n)]


def _settled(count: batch.EventCount, target: float, timeout: float = 10.0) -> float:
    """``count.value`` once it reaches ``target`` (events arrive after the results)."""
    end = time.monotonic() + timeout
    while count.value < target - 1e-9 and time.monotonic() < end:
        time.sleep(0.05)
    return count.value


@pytest.mark.parametrize("engine", ["batch", "pool"])
def test_dask_workers_report_progress_inside_a_chunk(engine: str,
                                                     monkeypatch: pytest.MonkeyPatch) -> None:
    """One in-process worker (so the event period can be shortened here): the values handed
    to on_progress include some strictly between 0 and the number of runs before the chunk
    (or, on the pool, the runs) ended, and the events add up to exactly the runs."""
    distributed = pytest.importorskip("distributed")
    monkeypatch.setattr(batch, "PROGRESS_EVENT_PERIOD", 0.0)
    monkeypatch.setattr(batch, "PROGRESS_POLL", 0.02)
    tasks = _tasks(2, 3.0)
    seen: list[float] = []
    with distributed.LocalCluster(host="127.0.0.1", n_workers=1, threads_per_worker=1,
                                  processes=False, protocol="tcp",
                                  dashboard_address="127.0.0.1:0") as cluster, \
            batch.open_executor(scheduler=cluster.scheduler_address) as handle:
        assert isinstance(handle.runs_done, batch.EventCount)
        assert handle.progress_topic and handle.progress_topic.startswith("twmr-mj-progress-")
        out = batch.map_outcomes(handle, tasks, engine=engine, on_progress=seen.append)
        assert [o.tag for o in out] == [0, 1]
        assert _settled(handle.runs_done, 2.0) == pytest.approx(2.0)
    inside = [v for v in seen if 0.0 < v < (2.0 if engine == "pool" else 2.0 - 1e-9)]
    assert inside, f"no progress inside the work: {seen[:5]}"
    assert all(0.0 <= v <= 2.0 for v in seen)


def test_event_count_sums_the_events_and_adders_send_by_period(
        monkeypatch: pytest.MonkeyPatch) -> None:
    count = batch.EventCount()
    for e in [(0.0, 0.25), (1.0, 0.5), (2.0, 1)]:
        count.add(e)
    assert count.value == pytest.approx(1.75)

    class Worker:
        def __init__(self) -> None:
            self.sent: list[tuple[str, float]] = []

        def log_event(self, topic: str, msg: float) -> None:
            self.sent.append((topic, msg))

    w = Worker()
    monkeypatch.setattr(batch, "PROGRESS_EVENT_PERIOD", 3600.0)
    adder = batch._DaskEvents(w, "t")
    adder(0.25)
    adder(0.5)
    assert w.sent == []  # within the period: held back
    adder.flush()
    assert w.sent == [("t", 0.75)]
    adder.flush()  # nothing pending: nothing sent
    assert w.sent == [("t", 0.75)]
    monkeypatch.setattr(batch, "PROGRESS_EVENT_PERIOD", 0.0)
    adder(0.125)
    assert w.sent == [("t", 0.75), ("t", 0.125)]


@pytest.mark.parametrize("engine", ["batch", "pool"])
def test_dask_events_add_up_to_the_runs_when_the_period_holds_them_all(
        engine: str, monkeypatch: pytest.MonkeyPatch) -> None:
    """With a period longer than the work, only each task's last event (sent as it ends)
    carries its work: the sum is still exactly the number of runs."""
    distributed = pytest.importorskip("distributed")
    monkeypatch.setattr(batch, "PROGRESS_EVENT_PERIOD", 3600.0)
    with distributed.LocalCluster(host="127.0.0.1", n_workers=1, threads_per_worker=1,
                                  processes=False, protocol="tcp",
                                  dashboard_address="127.0.0.1:0") as cluster, \
            batch.open_executor(scheduler=cluster.scheduler_address) as handle:
        batch.map_outcomes(handle, _tasks(2, 0.5), engine=engine, on_progress=lambda _: None)
        assert _settled(handle.runs_done, 2.0, timeout=5.0) == pytest.approx(2.0)
