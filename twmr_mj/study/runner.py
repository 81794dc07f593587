"""Runners: how a study's tasks become outcomes.

A runner is any ``Callable[[Sequence[RunTask]], list[RunOutcome]]`` returning one outcome per
task in task order. Provided here:

* :func:`serial_runner`: a plain loop in this process (tests, debugging).
* :class:`PoolRunner`: the house's executor (``batch.open_executor``: a local process pool,
  or a Dask cluster with ``scheduler``), with a progress bar on a terminal (runs done / total,
  runs per second, time left; quiet off a terminal and with ``quiet``). ``engine="batch"``
  (default) sends chunks of alike runs to each worker, which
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
        bar = batch.ProgressLine(self.label, total, self.stream, quiet=self.quiet)
        self._log(f"{self.label}: {total} runs on {self.description}")
        t0 = time.perf_counter()
        done = [0]

        def finished(_: int, __: RunOutcome) -> None:
            done[0] += 1
            bar.update(done[0])

        try:  # the bar moves per run and inside the batch engine's chunks (on_progress)
            out = batch.map_outcomes(self.handle, tasks, engine=self.engine,
                                     on_result=finished, on_progress=bar.update)
        finally:
            bar.close()
        dt = time.perf_counter() - t0
        self._log(f"{self.label}: {total} runs in {dt:.1f} s "
                  f"({total / dt if dt > 0 else float('nan'):.1f} runs/s)")
        return out
