"""Runners: how a study's tasks become outcomes.

A runner is any ``Callable[[Sequence[RunTask]], list[RunOutcome]]`` returning one outcome per
task in task order. Provided here:

* :func:`serial_runner`: a plain loop in this process (tests, debugging).
* :class:`PoolRunner`: the house's executor (``batch.open_executor``: a local process pool,
  or a Dask cluster with ``scheduler``), with a progress line of runs done / total and runs
  per second. ``engine="batch"`` sends chunks of tasks to each worker, which runs a chunk on
  the batched engine ``twmr_mj.lockstep.run_tasks`` (same outcomes as ``run_task``); it needs
  that module (:func:`batch_engine_available`).
"""

from __future__ import annotations

import importlib.util
import sys
import time
from collections.abc import Sequence
from typing import Any, TextIO

from twmr_mj.tuning import batch
from twmr_mj.tuning.batch import RunOutcome, RunTask

__all__ = ["ENGINES", "PoolRunner", "batch_engine_available", "serial_runner"]

ENGINES = ("pool", "batch")
CHUNK = 256
"""Tasks per chunk with ``engine="batch"`` (at most; fewer so that every worker gets one):
the lockstep engine gains with the chunk's width, progress comes per chunk."""


def serial_runner(tasks: Sequence[RunTask]) -> list[RunOutcome]:
    """Run every task here, one after the other."""
    return [batch.run_task(t) for t in tasks]


def batch_engine_available() -> bool:
    """Whether ``twmr_mj.lockstep`` (with ``run_tasks``) can be imported."""
    if importlib.util.find_spec("twmr_mj.lockstep") is None:
        return False
    try:
        from twmr_mj import lockstep
    except ImportError:
        return False
    return hasattr(lockstep, "run_tasks")


def run_chunk(chunk: Sequence[RunTask]) -> list[RunOutcome]:
    """One worker's chunk on the batched engine (picklable, imported in the worker)."""
    from twmr_mj import lockstep

    batch._fixed_mmap_threshold()
    out: list[RunOutcome] = lockstep.run_tasks(list(chunk), nthread=1)
    return out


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
        if engine not in ENGINES:
            raise batch.BatchError(f"--engine {engine}: expected one of {', '.join(ENGINES)}")
        if engine == "batch" and not batch_engine_available():
            raise batch.BatchError("--engine batch: twmr_mj.lockstep.run_tasks is not "
                                   "available here; use --engine pool")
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
            dt = time.perf_counter() - t0
            rate = done[0] / dt if dt > 0 else 0.0
            eta = (total - done[0]) / rate if rate > 0 else float("nan")
            note = f"{rate:.1f} runs/s, {eta:.0f} s left"
            bar.update(done[0], note)
            if not bar.tty and not self.quiet and done[0] / total >= next_log[0]:
                next_log[0] += 0.1
                self._log(f"{self.label}: {done[0]}/{total} runs, {note}")

        try:
            if self.engine == "pool":
                out = batch.map_runs(self.handle, batch.run_task, tasks,
                                     on_result=lambda i, o: progress(1))
            else:
                n = max(1, min(CHUNK, -(-total // self.handle.workers)))
                chunks = [list(tasks[i:i + n]) for i in range(0, total, n)]
                res: list[Any] = batch.map_runs(self.handle, run_chunk, chunks,
                                                on_result=lambda i, o: progress(len(o)))
                out = [o for chunk in res for o in chunk]
        finally:
            bar.close()
        dt = time.perf_counter() - t0
        self._log(f"{self.label}: {total} runs in {dt:.1f} s "
                  f"({total / dt if dt > 0 else float('nan'):.1f} runs/s)")
        return out
