"""Runners: how a study's tasks become outcomes.

A runner is any ``Callable[[Sequence[RunTask]], list[RunOutcome]]`` returning one outcome per
task in task order. Provided here:

* :func:`serial_runner`: a plain loop in this process (tests, debugging).
* :class:`PoolRunner`: the house's executor (``batch.open_executor``: a local process pool,
  or a Dask cluster with ``scheduler``), with a progress line of runs done / total and runs
  per second. ``engine="batch"`` (default) sends chunks of alike runs to each worker, which
  steps a chunk in lockstep (``batch.map_outcomes``; the same outcomes as ``run_task``).
"""

from __future__ import annotations

import sys
import time
from collections.abc import Sequence
from typing import TextIO

from twmr_mj.tuning import batch
from twmr_mj.tuning.batch import RunOutcome, RunTask

__all__ = ["ENGINES", "PoolRunner", "serial_runner"]

ENGINES = batch.ENGINES


def serial_runner(tasks: Sequence[RunTask]) -> list[RunOutcome]:
    """Run every task here, one after the other."""
    return [batch.run_task(t) for t in tasks]


class PoolRunner:
    """Tasks over the house's executor, with a progress line.

    Args:
        workers: local processes (None: the CPUs available); ignored with ``scheduler``.
        scheduler: ``tcp://HOST:PORT`` of a Dask scheduler.
        engine: ``pool`` (one task per submission, ``batch.run_task``) or ``batch`` (chunks
            on ``twmr_mj.lockstep.run_tasks``).
        label: text before the progress bar.
        stream: where progress goes (default stderr); ``quiet`` silences it.

    Use as a context manager (the executor opens on enter and closes on exit).

    Raises:
        BatchError: bad worker count or scheduler; ``engine="batch"`` without the module.
    """

    def __init__(self, workers: int | None = None, scheduler: str | None = None, *,
                 engine: str = "pool", label: str = "study", stream: TextIO | None = None,
                 quiet: bool = False) -> None:
        batch.check_engine(engine)
        if scheduler is None:
            batch.check_workers(workers)
        else:
            batch.check_scheduler(scheduler)
        self.workers, self.scheduler, self.engine = workers, scheduler, engine
        self.label = label
        self.stream = stream if stream is not None else sys.stderr
        self.quiet = quiet
        self.handle: batch.ExecutorHandle | None = None

    @property
    def description(self) -> str:
        where = self.handle.description if self.handle else "not open"
        return f"{where}, engine {self.engine}"

    def __enter__(self) -> PoolRunner:
        self.handle = batch.open_executor(self.workers, self.scheduler)
        return self

    def __exit__(self, exc_type: type[BaseException] | None, *_: object) -> None:
        if self.handle is not None:
            self.handle.close(cancel=exc_type is not None)
            self.handle = None

    def _log(self, text: str) -> None:
        if not self.quiet:
            self.stream.write(text + "\n")
            self.stream.flush()

    def __call__(self, tasks: Sequence[RunTask]) -> list[RunOutcome]:
        if self.handle is None:
            raise RuntimeError("PoolRunner: use it inside `with`")
        total = len(tasks)
        bar = batch.ProgressLine(self.label, total, self.stream,
                                 enabled=False if self.quiet else None)
        self._log(f"{self.label}: {total} runs on {self.description}")
        t0 = time.perf_counter()
        done = [0]
        next_log = [0.1]

        def progress(n: int) -> None:
            done[0] += n
            rate = bar.rate(done[0])
            eta = (total - done[0]) / rate if rate > 0 else float("nan")
            note = f"{rate:.1f} runs/s, {eta:.0f} s left"
            bar.update(done[0], f"{eta:.0f} s left")  # the bar adds the runs/s itself
            if not bar.tty and not self.quiet and done[0] / total >= next_log[0]:
                next_log[0] += 0.1
                self._log(f"{self.label}: {done[0]}/{total} runs, {note}")

        try:
            out = batch.map_outcomes(self.handle, tasks, engine=self.engine,
                                     on_result=lambda i, o: progress(1))
        finally:
            bar.close()
        dt = time.perf_counter() - t0
        self._log(f"{self.label}: {total} runs in {dt:.1f} s "
                  f"({total / dt if dt > 0 else float('nan'):.1f} runs/s)")
        return out
