"""Batch execution: independent runs mapped over a ``concurrent.futures.Executor``.

A run is a pure function of (scenario, gains, seed): :func:`run_task` takes one
:class:`RunTask` (a complete scenario as a plain dict, gains and seed already in it, plus an
optional plant parameter set) and returns a small :class:`RunOutcome` (the metrics, never a
trace). Both pickle, and nothing assumes a shared file system, so the same task runs in a
local process pool or on a Dask cluster and gives the same numbers.

Executors (:func:`open_executor`):

* default: a local ``ProcessPoolExecutor`` with ``workers`` processes (``forkserver`` start,
  the simulation modules preloaded once in the server). Worker processes ignore SIGINT, so
  Ctrl-C reaches only the main process, which cancels what has not started, lets the runs in
  flight finish (each < 1 s) and shuts the pool down: no orphan, no traceback from a worker.
  As with any non-fork start method, a script that opens a pool must guard its entry point
  with ``if __name__ == "__main__":`` (the workers import the main module).
* ``scheduler="tcp://HOST:PORT"``: a ``distributed.Client`` connected to that scheduler and its
  ``Client.get_executor()``. The connection is made (with a timeout) before any run is
  submitted, so an unreachable address is a one-line :class:`BatchError`.

:func:`map_runs` keeps a bounded window of futures in flight (memory stays flat for any number
of runs), returns the results in task order whatever order they finish in, and reports each
finished run to a callback (progress bars).
"""

from __future__ import annotations

import concurrent.futures as cf
import functools
import math
import multiprocessing
import os
import resource
import signal
import socket
import sys
import threading
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, TextIO, TypeVar

import numpy as np

from twmr_mj.params import RobotParams

__all__ = [
    "ENGINES",
    "LOST_REASON",
    "NO_WORKERS_TIMEOUT",
    "RETRIES",
    "BatchError",
    "ExecutorHandle",
    "NoWorkers",
    "ProgressLine",
    "RunOutcome",
    "RunTask",
    "WorkerLost",
    "lost_outcome",
    "map_outcomes",
    "map_runs",
    "open_executor",
    "run_chunk",
    "run_task",
]

ENGINES = ("auto", "batch", "pool")
"""How a batch of runs is computed: ``batch``: chunks of runs stepped in lockstep on
``mujoco.batch`` (``twmr_mj.lockstep``), one chunk per worker task; ``pool``: one run per worker
task on the scalar loop (``loop.run``); ``auto`` (default): whichever is faster for the batch's
size (:data:`AUTO_MIN_PER_WORKER`). All give the same outcomes (tests/test_lockstep_*)."""
AUTO_MIN_PER_WORKER = 8
"""``engine="auto"`` takes the batch engine when every worker gets at least this many runs, else
the pool. Measured with the compiled step (tools/bench_batch.py, 2 workers): a 30-particle PSO
iteration (15 runs per worker) costs 1.45x the physics floor in CPU time on the batch engine
against about 2.3x on the pool; a compiled call costs about one bare mj_step, so the
batch engine pays from a handful of robots per chunk on (a chunk's setup is about 25 ms)."""
MAX_CHUNK = 256
"""Runs per chunk on the batch engine at most (the engine's cost per robot-step is flat from
about 128 simulations on, tools/bench_batch.py; smaller chunks keep every worker busy and a
lost chunk cheap)."""

T = TypeVar("T")
R = TypeVar("R")


class BatchError(RuntimeError):
    """The executor cannot be made (bad worker count, unreachable scheduler): one line."""


@dataclass(frozen=True)
class RunTask:
    """One run: a complete scenario (``Scenario.as_dict()`` layout, gains and seed in it).

    Attributes:
        scenario: the scenario as plain builtins (picklable; a ``Scenario`` holds mapping
            proxies, which do not pickle).
        plant_params: MuJoCo plant parameters, or None for the scenario's own
            (``plant_change`` applied to the nominal set).
        tag: free label carried to the outcome (e.g. ``(particle, scenario)``).
    """

    scenario: Mapping[str, Any]
    plant_params: RobotParams | None = None
    tag: Any = None


@dataclass(frozen=True)
class RunOutcome:
    """What a run returns to the batch: small and picklable.

    Attributes:
        metrics: the run's metrics (``loop.RunResult.metrics``), up to where it stopped.
        completed: False if the run stopped early (diverged, tracking error bound, warning).
        t_stop: simulated time reached [s].
        duration: the scenario's duration [s].
        max_error_bound: the scenario's ``limits.max_error`` [m].
        reason: why it stopped ("" if completed).
        tag: the task's tag.
        wall: wall-clock time of the run in the worker [s].
        worker: the worker's process id.
        worker_peak_rss_kb: the worker process's peak resident set size so far [KiB].
    """

    metrics: dict[str, float]
    completed: bool
    t_stop: float
    duration: float
    max_error_bound: float
    reason: str = ""
    tag: Any = None
    wall: float = 0.0
    worker: int = 0
    worker_peak_rss_kb: int = 0
    counts: dict[str, int] = field(default_factory=dict)


_MALLOC_SET = False


def _fixed_mmap_threshold() -> None:
    """Once per process: make glibc hand large blocks straight back to the OS.

    Every MjData allocates a 13.6 MB arena (and compiled models held 5 MB of textures
    until ``plant.build_spec`` dropped them). glibc raises its mmap threshold after the first
    such block is freed, and from then on serves them from the heap, which fragments:
    measured over 1,000 runs with distinct plant parameters a worker grew from 360 to 740 MB.
    A fixed threshold (1 MiB, ``mallopt(M_MMAP_THRESHOLD)``) keeps it flat. No-op where
    glibc is absent.
    """
    global _MALLOC_SET
    if _MALLOC_SET:
        return
    _MALLOC_SET = True
    try:
        import ctypes

        ctypes.CDLL("libc.so.6").mallopt(-3, 1 << 20)  # M_MMAP_THRESHOLD = -3
    except (OSError, AttributeError):  # pragma: no cover - not glibc
        pass


def run_task(task: RunTask) -> RunOutcome:
    """Run one task (in whatever process the executor chose); pure in (scenario, gains, seed).

    Raises:
        ScenarioError / ParameterError: the task's scenario is invalid (the callers validate
            every task before submitting, so this means a bug).
        KeyboardInterrupt: the run was interrupted (never counted as a diverged run).
    """
    from twmr_mj import loop
    from twmr_mj.scenario import from_dict

    _fixed_mmap_threshold()
    t0 = time.perf_counter()
    sc = from_dict(task.scenario, f"<task {task.tag!r}>")
    adder = _progress_adder()
    try:
        result = loop.run(sc, plant_params=task.plant_params, progress=_run_progress(adder))
        reason = ""
        t_stop = sc.duration
    except loop.RunInterrupted:
        raise KeyboardInterrupt from None
    except loop.RunDiverged as exc:
        if exc.result is None:  # pragma: no cover - the loop always attaches it
            raise
        result = exc.result
        reason = exc.reason
        t_stop = exc.t
    finally:
        if isinstance(adder, _DaskEvents):
            adder.flush()
    return RunOutcome(
        metrics=dict(result.metrics), completed=result.completed, t_stop=float(t_stop),
        duration=sc.duration, max_error_bound=sc.max_error, reason=reason, tag=task.tag,
        wall=time.perf_counter() - t0, worker=os.getpid(),
        worker_peak_rss_kb=resource.getrusage(resource.RUSAGE_SELF).ru_maxrss,
        counts=dict(result.counts))


def run_chunk(tasks: Sequence[RunTask]) -> list[RunOutcome]:
    """Run a chunk of tasks in lockstep on the batch engine (in whatever process the executor
    chose); the same outcomes as ``[run_task(t) for t in tasks]``.

    Raises:
        KeyboardInterrupt: the chunk was interrupted.
    """
    from twmr_mj import lockstep

    _fixed_mmap_threshold()
    adder = _progress_adder()
    try:
        out: list[RunOutcome] = lockstep.run_tasks(list(tasks), nthread=1, on_progress=adder)
    finally:
        if isinstance(adder, _DaskEvents):
            adder.flush()
    return out


_RUNS_DONE: Any = None
"""In a process-pool worker: the pool's shared count of runs' worth of work done (a
``multiprocessing.Value("d")``, given by :func:`open_executor`), read by the main process for
a progress bar between the results of whole chunks; None elsewhere (Dask, this process)."""


_UNADDED = [0.0]
"""Runs' worth of work this worker has not yet put into :data:`_RUNS_DONE` (its lock was
held when it tried)."""

ADD_WAIT = 0.05
"""Seconds ``_add_runs`` waits for the count's lock: a live worker holds it for microseconds,
a dead one for good."""


def _add_runs(runs: float) -> None:
    """Add ``runs`` runs' worth of work to the pool's shared count (:data:`_RUNS_DONE`).

    Waits at most :data:`ADD_WAIT` for the count's lock: a worker SIGKILLed while it held the
    lock leaves it held for good, and a wait without a bound stopped every later run of the
    pool (the worker killed mid-tune test hung CI once, 2026-12-22). Work not added is kept
    and added at the next call that gets the lock; the count is only the progress bar's, and
    a renewed pool gets a fresh one (:meth:`ExecutorHandle.renew`). The bounded wait, not a
    single try, so that a worker's last addition is not left behind while another worker
    holds the lock for a moment."""
    counter = _RUNS_DONE
    if counter is None:
        return
    _UNADDED[0] += runs
    lock = counter.get_lock()
    if lock.acquire(timeout=ADD_WAIT):
        try:
            raw = counter.get_obj()
            raw.value += _UNADDED[0]
            _UNADDED[0] = 0.0
        finally:
            lock.release()


def count_value(counter: Any) -> float:
    """The value of a handle's ``runs_done`` without taking its lock (a process pool's
    ``multiprocessing.Value``: a killed worker may hold the lock; an aligned double is read
    whole), or an :class:`EventCount`'s."""
    raw = getattr(counter, "get_obj", None)
    return float(raw().value if raw is not None else counter.value)


def _run_progress(adder: Callable[[float], None] | None) -> Callable[[float], None] | None:
    """``loop.run``'s progress callback for a scalar run in a worker: the fraction done
    given to ``adder`` (:func:`_progress_adder`) as it grows (None without an adder)."""
    if adder is None:
        return None
    last = [0.0]

    def progress(fraction: float) -> None:
        if fraction > last[0]:
            adder(fraction - last[0])
            last[0] = fraction

    return progress


# ---- progress from Dask workers ------------------------------------------------------------
# A Dask worker shares no memory with the client, so its runs' progress travels as Dask
# events: the worker sends the runs' worth of work done since its last event at most every
# PROGRESS_EVENT_PERIOD seconds (Worker.log_event, one small message through the scheduler);
# the client subscribes to the handle's own topic (Client.subscribe_topic) and adds them up in
# ExecutorHandle.runs_done, which map_outcomes polls as it polls a process pool's shared count.
# The topic travels with each task (_reporting), so two clients of one cluster do not mix.

PROGRESS_EVENT_PERIOD = 0.5
"""Seconds between two progress events of one task on a Dask worker (the last is sent when
the task ends)."""

_TASK = threading.local()
"""On a Dask worker thread: ``topic``, the progress topic of the task it runs (None else)."""


def _reporting(fn: Callable[[T], R], topic: str, item: T) -> R:
    """``fn(item)`` on a Dask worker, its progress sent as events under ``topic``."""
    _TASK.topic = topic
    try:
        return fn(item)
    finally:
        _TASK.topic = None


class _DaskEvents:
    """A progress adder on a Dask worker: sums runs' worth of work and sends the sum as an
    event under ``topic`` every :data:`PROGRESS_EVENT_PERIOD` seconds (``flush``: now)."""

    def __init__(self, worker: Any, topic: str) -> None:
        self.worker, self.topic = worker, topic
        self.pending = 0.0
        self.sent_at = time.monotonic()

    def __call__(self, runs: float) -> None:
        self.pending += runs
        if time.monotonic() - self.sent_at >= PROGRESS_EVENT_PERIOD:
            self.flush()

    def flush(self) -> None:
        if self.pending > 0:
            self.worker.log_event(self.topic, self.pending)
            self.pending = 0.0
        self.sent_at = time.monotonic()


def _progress_adder() -> Callable[[float], None] | None:
    """Where this worker's runs report their work: a process pool's shared count, a Dask
    task's events, or nowhere (None: this process, or an executor without progress)."""
    if _RUNS_DONE is not None:
        return _add_runs
    topic = getattr(_TASK, "topic", None)
    if topic is None:
        return None
    from distributed import get_worker

    try:
        return _DaskEvents(get_worker(), topic)
    except ValueError:  # pragma: no cover - _reporting runs only on a worker
        return None


class EventCount:
    """The client's sum of its Dask workers' progress events (``value``, runs' worth of work
    done), fed by ``Client.subscribe_topic`` on the scheduler's event stream."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._value = 0.0

    def add(self, event: tuple[float, Any]) -> None:
        """A ``(timestamp, runs)`` event as the client's event handler receives it."""
        with self._lock:
            self._value += float(event[1])

    @property
    def value(self) -> float:
        with self._lock:
            return self._value


def check_engine(engine: str) -> str:
    """A valid engine name (BatchError otherwise)."""
    if engine not in ENGINES:
        raise BatchError(f"--engine {engine}: expected one of {', '.join(ENGINES)}")
    return engine


def chunks(n: int, workers: int, max_chunk: int = MAX_CHUNK) -> list[tuple[int, int]]:
    """Split n tasks into contiguous [start, stop) chunks: at least one per worker (when there
    are enough tasks), at most ``max_chunk`` each, sizes differing by at most one."""
    if n <= 0:
        return []
    k = max(min(workers, n), -(-n // max_chunk))
    base, extra = divmod(n, k)
    out, start = [], 0
    for i in range(k):
        stop = start + base + (1 if i < extra else 0)
        out.append((start, stop))
        start = stop
    return out


def weighted_chunks(weights: Sequence[float], workers: int, max_chunk: int = MAX_CHUNK
                    ) -> list[tuple[int, int]]:
    """Split tasks of the given weights (simulated steps) into contiguous chunks of about equal
    total weight, as many as :func:`chunks` makes (at least one per worker, at most
    ``max_chunk`` tasks each), so that no worker waits for another one's longer runs."""
    n = len(weights)
    k = len(chunks(n, workers, max_chunk))
    if k <= 1:
        return chunks(n, workers, max_chunk)
    cum = np.cumsum(np.asarray(weights, dtype=float))
    total = float(cum[-1])
    spans, start = [], 0
    for j in range(1, k + 1):
        stop = n if j == k else int(np.searchsorted(cum, total * j / k, side="left")) + 1
        stop = max(start + 1, min(stop, n - (k - j), start + max_chunk))
        if j == k:
            stop = n
        spans.append((start, stop))
        start = stop
    # the last chunk may exceed max_chunk when the weights are very uneven: split it
    out: list[tuple[int, int]] = []
    for a, b in spans:
        while b - a > max_chunk:
            out.append((a, a + max_chunk))
            a += max_chunk
        out.append((a, b))
    return out


def _steps(task: RunTask) -> float:
    sc = task.scenario
    return float(sc.get("duration", 1.0)) / float(sc.get("timing", {}).get("control_dt", 1.0))


def auto_engine(tasks: Sequence[RunTask], workers: int) -> str:
    """The faster engine for these tasks (measured, :data:`AUTO_MIN_PER_WORKER`): ``batch`` when
    every worker gets at least AUTO_MIN_PER_WORKER runs, else ``pool``. A plant per run (a
    sweep's draws) costs the batch engine one model compile per plant (about 25 ms against the
    seconds a run simulates), no longer a reason for the pool."""
    return "batch" if len(tasks) >= AUTO_MIN_PER_WORKER * workers else "pool"


def map_outcomes(handle: ExecutorHandle | cf.Executor, tasks: Sequence[RunTask], *,
                 engine: str = "auto",
                 on_result: Callable[[int, RunOutcome], None] | None = None,
                 max_chunk: int = MAX_CHUNK,
                 on_progress: Callable[[float], None] | None = None) -> list[RunOutcome]:
    """:func:`_map_outcomes`; with ``on_progress``, also called about 5 times a second from
    a thread with the runs' worth of work done so far (whole and partial runs, from
    :attr:`ExecutorHandle.runs_done`: a process pool's shared count, or on Dask the sum of
    the workers' progress events, which arrive up to :data:`PROGRESS_EVENT_PERIOD` late), so a
    progress bar moves inside the chunks of the batch engine."""
    counter = handle.runs_done if isinstance(handle, ExecutorHandle) else None
    if on_progress is None or counter is None:
        return _map_outcomes(handle, tasks, engine=engine, on_result=on_result,
                             max_chunk=max_chunk)
    import threading

    start = count_value(counter)
    stop = threading.Event()

    def poll() -> None:  # the handle's count now (a renewed pool has a new one)
        while not stop.wait(PROGRESS_POLL):
            now = count_value(handle.runs_done)  # type: ignore[union-attr]
            on_progress(min(float(len(tasks)), now - start))

    watcher = threading.Thread(target=poll, name="twmr-mj-progress", daemon=True)
    watcher.start()
    try:
        return _map_outcomes(handle, tasks, engine=engine, on_result=on_result,
                             max_chunk=max_chunk)
    finally:
        stop.set()
        watcher.join()


PROGRESS_POLL = 0.2
"""Seconds between two reads of the shared progress count (:func:`map_outcomes`)."""


def _map_outcomes(handle: ExecutorHandle | cf.Executor, tasks: Sequence[RunTask], *,
                  engine: str = "auto",
                  on_result: Callable[[int, RunOutcome], None] | None = None,
                  max_chunk: int = MAX_CHUNK) -> list[RunOutcome]:
    """``[run_task(t) for t in tasks]`` on the executor with the chosen engine, in task order.

    ``engine="auto"`` (default) is the batch engine for large batches and the pool for small
    ones (:data:`AUTO_MIN_PER_WORKER`). With ``engine="batch"`` the tasks go out in contiguous
    chunks (:func:`weighted_chunks`), each run in lockstep by one worker (on Dask each chunk is
    one task); ``on_result`` is still called once per run, as its chunk finishes. The lockstep
    engine knows only the built-in controllers: tasks whose controller is a plug-in
    (``twmr_mj.plugins``) run one by one on ``run_task``.
    """
    check_engine(engine)
    workers = handle.workers if isinstance(handle, ExecutorHandle) else default_workers()
    if engine == "auto":
        engine = auto_engine(tasks, workers)
    if engine == "pool":
        return map_runs(handle, run_task, tasks, on_result=on_result,
                        on_lost=lambda _, t: lost_outcome(t))
    scalar = [i for i, t in enumerate(tasks) if not _builtin_controller(t)]
    onboard = sum(1 for i in scalar if _onboard_sensors(tasks[i]))
    if onboard:  # issue 16: one line, then the pool runs them
        import sys

        print(f"twmr-mj: note: {onboard} run(s) with estimator = \"fused\" or the arena go to "
              "the per-run pool (the batch engine has no onboard sensors)", file=sys.stderr)
    if scalar:
        return _split_map(handle, tasks, scalar, on_result, max_chunk)
    # Chunks of alike runs: the engine steps each (controller, reference) group of a chunk as
    # one slice, so its Python cost per step grows with the number of groups in a chunk.
    order = sorted(range(len(tasks)), key=lambda i: _group_key(tasks[i]))
    spans = weighted_chunks([_steps(tasks[i]) for i in order], workers, max_chunk)
    parts = [[tasks[i] for i in order[a:b]] for a, b in spans]

    lost: list[int] = []

    def chunk_done(j: int, outs: list[RunOutcome]) -> None:
        if on_result is not None and j not in lost:
            for i, out in zip(order[spans[j][0]:spans[j][1]], outs, strict=True):
                on_result(i, out)

    def chunk_lost(j: int, _: list[RunTask]) -> list[RunOutcome]:
        lost.append(j)
        return []

    done = map_runs(handle, run_chunk, parts, window=max(2, 2 * workers), on_result=chunk_done,
                    on_lost=chunk_lost)
    results: list[RunOutcome | None] = [None] * len(tasks)
    for j, ((a, b), outs) in enumerate(zip(spans, done, strict=True)):
        if j not in lost:
            for i, out in zip(order[a:b], outs, strict=True):
                results[i] = out
    if lost:  # a chunk that kills its worker: its runs one by one, to find the culprit
        index = [i for j in sorted(lost) for i in order[spans[j][0]:spans[j][1]]]
        callback = on_result
        alone = map_runs(handle, run_task, [tasks[i] for i in index],
                         on_result=None if callback is None else
                         (lambda k, out: callback(index[k], out)),
                         on_lost=lambda _, t: lost_outcome(t))
        for i, out in zip(index, alone, strict=True):
            results[i] = out
    return [r for r in results if r is not None]


LOST_REASON = "its worker died on every attempt"


def lost_outcome(task: RunTask) -> RunOutcome:
    """The outcome of a run given up after its worker died on every attempt
    (:func:`map_runs`): stopped at t = 0 with no metrics, so the tuner charges it as a run
    that diverged at once and a sweep counts it as stopped, with ``reason`` saying why."""
    sc = task.scenario
    return RunOutcome(metrics={}, completed=False, t_stop=0.0,
                      duration=float(sc.get("duration", 0.0)),
                      max_error_bound=float(sc.get("limits", {}).get("max_error", 0.0)),
                      reason=LOST_REASON, tag=task.tag)


def _onboard_sensors(task: RunTask) -> bool:
    """The fused estimator or the arena (issue 16): a scalar-loop task."""
    sc = task.scenario
    return sc.get("estimator") == "fused" or sc.get("scene", "plain") != "plain"


def _builtin_controller(task: RunTask) -> bool:
    """Whether the lockstep engine can run the task: a built-in controller, and (issue 16)
    neither the fused estimator nor the arena, which go to the per-run pool instead."""
    from twmr_mj import plugins
    from twmr_mj.scenario import DEFAULTS

    if _onboard_sensors(task):
        return False
    return plugins.on_batch_engine(str(task.scenario.get("controller",
                                                         DEFAULTS["controller"])))


def _split_map(handle: ExecutorHandle | cf.Executor, tasks: Sequence[RunTask],
               scalar: list[int], on_result: Callable[[int, RunOutcome], None] | None,
               max_chunk: int) -> list[RunOutcome]:
    """``map_outcomes`` with the plug-in tasks (indices ``scalar``) on ``run_task`` and the
    others on the batch engine, results in task order."""
    in_scalar = set(scalar)
    batched = [i for i in range(len(tasks)) if i not in in_scalar]

    def renumber(index: list[int]) -> Callable[[int, RunOutcome], None] | None:
        if on_result is None:
            return None
        callback = on_result
        return lambda j, out: callback(index[j], out)

    results: list[RunOutcome | None] = [None] * len(tasks)
    parts = [(scalar, map_runs(handle, run_task, [tasks[i] for i in scalar],
                               on_result=renumber(scalar), on_lost=lambda _, t: lost_outcome(t)))]
    if batched:
        parts.append((batched, map_outcomes(handle, [tasks[i] for i in batched], engine="batch",
                                            on_result=renumber(batched), max_chunk=max_chunk)))
    for index, outs in parts:
        for i, out in zip(index, outs, strict=True):
            results[i] = out
    return [r for r in results if r is not None]


def _group_key(task: RunTask) -> tuple[str, ...]:
    """Runs that the batch engine steps together cheaply: same timing, duration, controller and
    reference (the sort is stable, so the order inside a group is the tasks' own)."""
    import json

    sc = task.scenario
    return (json.dumps(sc.get("timing", {}), sort_keys=True), f"{sc.get('duration', 0):020.6f}",
            str(sc.get("controller", "")), str(sc.get("trajectory", "")),
            json.dumps(sc.get("trajectory_params", {}), sort_keys=True))


# ---- executors -----------------------------------------------------------------------------
NO_WORKERS_TIMEOUT = 60.0
"""Seconds a map on Dask waits while the scheduler has no worker (all died and none came back:
a nanny restarts a dead worker in a few seconds) before it raises :class:`NoWorkers`, as
Dask's own ``distributed.scheduler.no-workers-timeout`` fails unrunnable tasks (that setting is
the scheduler's, off by default, and out of a client's reach)."""
WORKER_POLL = 1.0
"""Seconds between two looks at a Dask cluster's workers while a map waits for its runs."""
ORPHAN_POLL = 0.5
"""Seconds between a pool worker's checks that the process which opened the pool is alive."""


def _worker_init(main_pid: int | None = None, runs_done: Any = None) -> None:
    """Process-pool worker start: leave Ctrl-C to the main process, and exit when orphaned;
    keep the pool's shared progress count ``runs_done`` (:data:`_RUNS_DONE`).

    A main process killed with SIGKILL cannot shut its pool down, and its workers, which hold
    both ends of their task queue, never see it go: measured, the worker of a SIGKILLed tune
    sat idle for good and kept the forkserver and the resource tracker alive with it. A daemon
    thread checks ``main_pid`` every :data:`ORPHAN_POLL` seconds and ends the worker once it
    has gone (the forkserver and the tracker then exit by themselves).
    """
    import threading

    global _RUNS_DONE
    _RUNS_DONE = runs_done
    _UNADDED[0] = 0.0
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if main_pid is None:
        return

    def watch() -> None:
        while True:
            time.sleep(ORPHAN_POLL)
            try:
                os.kill(main_pid, 0)
            except ProcessLookupError:
                os._exit(0)
            except PermissionError:  # pragma: no cover - the pid was reused by another user
                os._exit(0)

    threading.Thread(target=watch, name="twmr-mj-orphan-watch", daemon=True).start()


@dataclass
class ExecutorHandle:
    """An executor and what owns it; close it (or use ``with``) to release the workers.

    Attributes:
        executor: the ``concurrent.futures.Executor``.
        workers: number of parallel slots (processes, or the cluster's threads).
        description: ``"process pool (2 workers)"`` or ``"dask tcp://..."``.
    """

    executor: cf.Executor
    workers: int
    description: str
    _client: Any = None
    _respawn: Callable[[Any], tuple[cf.Executor, Any]] | None = None
    """A process pool's: a fresh pool and its count, given the old count."""
    runs_done: Any = None
    """The workers' count of runs' worth of work done (a process pool's shared
    ``multiprocessing.Value``; on Dask an :class:`EventCount` fed by the workers' events):
    ``map_outcomes(on_progress=...)`` reads its ``value``."""
    progress_topic: str | None = None
    """On Dask: the event topic this handle's tasks report their progress under."""
    no_workers_timeout: float = NO_WORKERS_TIMEOUT
    """On Dask: seconds :func:`map_runs` waits while the cluster has no worker before it
    raises :class:`NoWorkers` (the default is :data:`NO_WORKERS_TIMEOUT`)."""

    @property
    def can_renew(self) -> bool:
        """A fresh executor can replace a broken one (a process pool of ``open_executor``)."""
        return self._respawn is not None

    def renew(self) -> cf.Executor:
        """Replace a broken process pool with a fresh one of the same size; returns it."""
        if self._respawn is None:
            raise BatchError(f"{self.description}: cannot be renewed")
        self.executor.shutdown(wait=True, cancel_futures=True)
        # a new count too: a worker killed while it held the old one's lock holds it for good
        self.executor, self.runs_done = self._respawn(self.runs_done)
        return self.executor

    def close(self, cancel: bool = False) -> None:
        """Shut the executor down (``cancel``: drop queued work first, as on a Dask cluster
        left with no worker), then the client."""
        try:
            if isinstance(self.executor, cf.ProcessPoolExecutor):
                self.executor.shutdown(wait=True, cancel_futures=cancel)
            else:  # Dask: waiting for tasks that no worker will run would never end
                self.executor.shutdown(wait=not cancel and (
                    self._client is None or _workers_connected(self._client) > 0))
        finally:
            if self._client is not None:
                self._client.close()
                self._client = None

    def __enter__(self) -> ExecutorHandle:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, *_: object) -> None:
        self.close(cancel=exc_type is not None)


def default_workers() -> int:
    """The number of CPUs this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


def check_workers(workers: int | None) -> int:
    """A valid worker count (None: all CPUs); BatchError otherwise."""
    if workers is None:
        return default_workers()
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise BatchError(f"--workers {workers}: expected an integer >= 1")
    return workers


def check_scheduler(address: str) -> str:
    """A scheduler address of the form ``tcp://HOST:PORT`` (BatchError otherwise)."""
    scheme, sep, rest = address.partition("://")
    host, colon, port = rest.rpartition(":")
    if not sep or scheme not in ("tcp", "tls", "inproc", "ucx", "ws", "wss") or not (
            colon and host and port.isdigit() and 0 < int(port) < 65536):
        raise BatchError(f"--scheduler {address}: expected an address like tcp://HOST:PORT")
    return address


def open_executor(workers: int | None = None, scheduler: str | None = None, *,
                  connect_timeout: float = 10.0,
                  no_workers_timeout: float | None = None) -> ExecutorHandle:
    """A process pool (default) or a Dask cluster's executor (``scheduler`` given).

    Args:
        workers: process-pool size (None: the CPUs available). Ignored with a scheduler.
        scheduler: ``tcp://HOST:PORT`` of a running Dask scheduler.
        connect_timeout: seconds to wait for the scheduler.
        no_workers_timeout: on Dask, seconds a map waits while the cluster has no worker
            before it gives up (:class:`NoWorkers`; None: :data:`NO_WORKERS_TIMEOUT`).

    Raises:
        BatchError: a bad worker count, a malformed or unreachable scheduler address, or
            Dask not installed (the ``cluster`` extra).
    """
    if scheduler is not None:
        check_scheduler(scheduler)
        try:
            from distributed import Client
        except ImportError:
            raise BatchError("--scheduler needs dask distributed: pip install "
                             "'twmr-mj[cluster]'") from None
        if scheduler.startswith("tcp://"):  # fail fast on a refused or unknown address
            host, _, port = scheduler[len("tcp://"):].rpartition(":")
            try:
                socket.create_connection((host.strip("[]"), int(port)),
                                         timeout=connect_timeout).close()
            except OSError as exc:
                raise BatchError(f"--scheduler {scheduler}: cannot reach the scheduler "
                                 f"({exc.strerror or exc})") from None
        try:
            client = Client(scheduler, timeout=connect_timeout, set_as_default=False)
        except (OSError, TimeoutError) as exc:
            msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            raise BatchError(f"--scheduler {scheduler}: cannot reach the scheduler "
                             f"({msg})") from None
        n = sum(client.nthreads().values()) or 1
        topic = f"twmr-mj-progress-{client.id}"
        count = EventCount()
        client.subscribe_topic(topic, count.add)
        wait = NO_WORKERS_TIMEOUT if no_workers_timeout is None else float(no_workers_timeout)
        if not wait > 0:
            client.close()
            raise BatchError(f"no_workers_timeout {no_workers_timeout}: expected seconds > 0")
        return ExecutorHandle(client.get_executor(pure=False), n, f"dask {scheduler} ({n} "
                              "worker threads)", client, runs_done=count, progress_topic=topic,
                              no_workers_timeout=wait)
    n = check_workers(workers)
    ctx = multiprocessing.get_context("forkserver")
    ctx.set_forkserver_preload(["twmr_mj.loop", "twmr_mj.tuning.batch", "twmr_mj.lockstep"])

    def make(old: Any = None) -> tuple[cf.Executor, Any]:
        """A pool and its shared count, which goes on from ``old``'s value."""
        runs_done = ctx.Value("d", 0.0 if old is None else count_value(old))
        return cf.ProcessPoolExecutor(max_workers=n, mp_context=ctx, initializer=_worker_init,
                                      initargs=(os.getpid(), runs_done)), runs_done

    executor, runs_done = make()
    return ExecutorHandle(executor, n, f"process pool ({n} worker{'s' if n > 1 else ''})",
                          _respawn=make, runs_done=runs_done)


RETRIES = 2
"""Times a task whose worker died is run again (on a fresh pool) before it is given up."""


class WorkerLost(BatchError):
    """Tasks that killed their worker on every attempt (``map_runs`` without ``on_lost``)."""


class NoWorkers(BatchError):
    """A Dask cluster without a worker for ``no_workers_timeout`` seconds while runs were left.

    Attributes:
        results: the runs that had finished, by item index (the others never will).
    """

    def __init__(self, message: str, results: Mapping[int, Any]) -> None:
        super().__init__(message)
        self.results = dict(results)


def _workers_connected(client: Any) -> int:
    """Workers the Dask scheduler has now (0 if the scheduler does not answer in time)."""
    try:
        return len(client.nthreads(callback_timeout=10 * WORKER_POLL))
    except Exception:  # a scheduler gone or not answering has no worker for us either
        return 0


def _lost_to_a_dead_worker(fut: cf.Future[Any]) -> bool:
    exc = fut.exception()
    return isinstance(exc, cf.BrokenExecutor) or type(exc).__name__ == "KilledWorker"


def map_runs(handle: ExecutorHandle | cf.Executor, fn: Callable[[T], R], items: Iterable[T],
             *, window: int | None = None,
             on_result: Callable[[int, R], None] | None = None,
             retries: int = RETRIES,
             on_lost: Callable[[int, T], R] | None = None,
             report: Callable[[str], None] | None = None) -> list[R]:
    """``[fn(item) for item in items]`` on the executor, results in item order.

    A worker that dies (SIGKILL, out of memory, a crash in C) breaks a process pool and every
    task in flight on it. Those tasks are run again on a fresh pool, one at a time so that a
    task that kills its worker is told apart from the ones that were only beside it; a task
    lost ``retries + 1`` times (once beside others, then alone) is given up: its result is
    ``on_lost(index, item)``, or, without ``on_lost``, :class:`WorkerLost` is raised once
    every other task has finished. Runs are pure, so a retried run gives the result it would
    have given. What was retried is said in one line (``report``, default stderr). On Dask,
    whose scheduler reruns a lost worker's tasks itself, a ``KilledWorker`` (a task that was on
    a worker when it died, the scheduler's ``allowed-failures`` + 1 times) is run once more
    alone, once the tasks in flight are done, since Dask counts every task on a dying worker
    (the one beside the culprit too); ``KilledWorker`` alone gives it up; and a cluster left
    with no worker (all died, none came back) for ``handle.no_workers_timeout`` seconds
    (:data:`NO_WORKERS_TIMEOUT`) ends the map with :class:`NoWorkers`, which says how many
    runs were not done and carries those that were: the map never waits forever.

    Args:
        handle: an :class:`ExecutorHandle` or any ``Executor`` (only a handle from
            :func:`open_executor` can be renewed after a worker died; with any other a
            broken pool is raised as before).
        fn: a picklable function of one item.
        items: the inputs (consumed lazily).
        window: futures in flight at most (default: 4 per worker, at least 8).
        on_result: called as ``on_result(index, result)`` in the main thread as runs finish.
        retries: runs again of a task whose worker died, before it is given up.
        on_lost: the result of a task given up (None: raise :class:`WorkerLost`).
        report: where the retry line goes (default: ``twmr-mj: ...`` on stderr).

    Raises:
        KeyboardInterrupt: Ctrl-C: futures not started are cancelled first; the runs in flight
            are left to finish and their results dropped.
        WorkerLost: tasks given up, without ``on_lost``.
        NoWorkers: on Dask, no worker for ``handle.no_workers_timeout`` seconds [s] while runs
            were left (those in flight are cancelled).
        Exception: the first exception a run raised (the rest are cancelled).
    """
    from collections import deque

    executor = handle.executor if isinstance(handle, ExecutorHandle) else handle
    workers = handle.workers if isinstance(handle, ExecutorHandle) else default_workers()
    limit = window if window is not None else max(8, 4 * workers)
    if isinstance(handle, ExecutorHandle) and handle.progress_topic is not None:
        fn = functools.partial(_reporting, fn, handle.progress_topic)  # progress as events
    it = iter(enumerate(items))
    results: dict[int, R] = {}
    pending: dict[cf.Future[R], tuple[int, T]] = {}
    suspects: deque[tuple[int, T]] = deque()
    losses: dict[int, int] = {}
    given_up: list[int] = []
    crashes = 0
    client = handle._client if isinstance(handle, ExecutorHandle) else None
    total: list[int] = []  # items read so far (the length of ``items`` is not known up front)

    def wait(futs: list[cf.Future[R]], when: str = cf.ALL_COMPLETED) -> set[cf.Future[R]]:
        """``cf.wait``; on Dask, bounded by the cluster having a worker (NoWorkers)."""
        if client is None:
            return cf.wait(futs, return_when=when)[0]
        assert isinstance(handle, ExecutorHandle)
        since: float | None = None
        while True:
            done, left = cf.wait(futs, timeout=WORKER_POLL, return_when=when)
            if not left or (done and when == cf.FIRST_COMPLETED):
                return done
            if _workers_connected(client):
                since = None
                continue
            now = time.monotonic()
            since = now if since is None else since
            if now - since >= handle.no_workers_timeout:
                n = len(total) + sum(1 for _ in it)
                raise NoWorkers(f"{handle.description}: no worker for "
                                f"{handle.no_workers_timeout:g} s; {n - len(results)} of {n} "
                                "run(s) not done", results)

    def fill() -> None:
        while len(pending) < limit:
            try:
                i, item = next(it)
            except StopIteration:
                return
            total.append(i)
            pending[executor.submit(fn, item)] = (i, item)

    def record(i: int, res: R) -> None:
        results[i] = res
        if on_result is not None:
            on_result(i, res)

    def renew(exc: BaseException | None) -> cf.Executor:
        nonlocal crashes
        crashes += 1
        if not isinstance(handle, ExecutorHandle) or not handle.can_renew:
            if exc is not None:
                raise exc
            return executor
        return handle.renew()

    def lost(i: int, item: T, *, front: bool = False, final: bool = False) -> None:
        losses[i] = losses.get(i, 0) + 1
        if losses[i] <= retries and not final:
            if front:
                suspects.appendleft((i, item))
            else:
                suspects.append((i, item))
            return
        given_up.append(i)
        if on_lost is not None:
            record(i, on_lost(i, item))

    try:
        fill()
        while pending or suspects:
            if suspects and not pending:  # alone on the executor: a death now is this task's
                i, item = suspects.popleft()
                fut = executor.submit(fn, item)
                wait([fut])
                if not _lost_to_a_dead_worker(fut):
                    record(i, fut.result())
                elif client is not None:  # Dask: alone, it killed its allowed number of workers
                    crashes += 1
                    lost(i, item, final=True)
                else:
                    executor = renew(fut.exception())
                    lost(i, item, front=True)
                if not suspects:
                    fill()
                continue
            done = wait(list(pending), cf.FIRST_COMPLETED)
            dead = [f for f in done if _lost_to_a_dead_worker(f)]
            if dead and isinstance(executor, cf.ProcessPoolExecutor):
                wait(list(pending))  # a broken pool fails all the others at once
                for fut in sorted(pending, key=lambda f: pending[f][0]):
                    i, item = pending[fut]
                    if _lost_to_a_dead_worker(fut):
                        lost(i, item)
                    else:
                        record(i, fut.result())
                pending.clear()
                executor = renew(dead[0].exception())
                continue
            for fut in done:
                i, item = pending.pop(fut)
                if fut in dead:  # Dask: its scheduler reran it on other workers, then gave up;
                    crashes += 1  # beside others it may only have shared the culprit's worker,
                    lost(i, item)  # so it is run once more alone (once the others are done)
                else:
                    record(i, fut.result())
            if not suspects:
                fill()
    except BaseException:
        for fut in pending:
            fut.cancel()
        raise
    attempts = max((losses[i] for i in given_up), default=0)  # given up: each is in losses
    culprits = ", ".join(f"#{i}" for i in sorted(given_up))
    if losses:
        ok = sum(1 for i in losses if i not in given_up)
        line = (f"twmr-mj: {crashes} worker crash(es) during the batch: {len(losses)} task(s) "
                f"run again on a fresh pool, {ok} recovered")
        if given_up:
            line += (f", {len(given_up)} given up after {attempts} attempts (task(s) "
                     f"{culprits} kill their worker)")
        (report or _stderr_line)(line)
    if given_up and on_lost is None:
        raise WorkerLost(f"task(s) {culprits} killed their worker on each of {attempts} "
                         "attempts")
    return [results[i] for i in range(len(results))]


def _stderr_line(line: str) -> None:
    print(line, file=sys.stderr, flush=True)


# ---- progress ------------------------------------------------------------------------------
class ProgressLine:
    """A one-line progress bar on a terminal (the house's only one); plain lines (``log``)
    otherwise. Quiet off a terminal and with ``enabled=False`` (``--quiet``): the bar is drawn
    only on a terminal, and ``log`` lines are dropped when ``quiet``.

    Args:
        label: text before the bar.
        total: number of steps of the bar.
        stream: where to draw (default stderr).
        enabled: force the bar on/off (default: when the stream is a terminal).
        unit: what is counted ("runs": done/total, runs per second and the time left), or
            None for a percentage (a single run's progress).
        quiet: drop ``log`` lines too (``--quiet``).

    ``update`` and ``log`` may be called from several threads (a poller of the workers'
    progress beside the results coming in).
    """

    def __init__(self, label: str, total: int, stream: TextIO | None = None,
                 enabled: bool | None = None, unit: str | None = "runs",
                 quiet: bool = False) -> None:
        import threading

        self.label = label
        self.unit = unit
        self.total = max(1, total)
        self.stream = stream if stream is not None else sys.stderr
        self.quiet = quiet
        self.tty = (self.stream.isatty() if enabled is None else enabled) and not quiet
        self._drawn = False
        self._last = 0.0
        self._done = 0.0
        self._t0 = time.monotonic()
        self._first: tuple[float, float] | None = None  # (time, done) of the first progress
        self._lock = threading.Lock()

    def rate(self, done: float) -> float:
        """Steps done per second: since the first progress when that was at least
        :data:`RATE_SPAN` seconds ago and more has been done since (so the start-up, a pool's
        spawn or the batch engine's first compile, does not drag the estimate for the rest of
        the work), else since the bar was made."""
        now = time.monotonic()
        if self._first is not None:
            t1, d1 = self._first
            if now - t1 >= RATE_SPAN and done > d1:
                return (done - d1) / (now - t1)
        dt = now - self._t0
        return done / dt if dt > 0 else 0.0

    def _measuring(self, now: float) -> bool:
        """After a start-up longer than :data:`STARTUP` (a compile, a cluster's workers), the
        rate since the bar was made would mislead until :meth:`rate` can measure from the
        first progress: the bar says so instead of a number."""
        if self._first is None:
            return False
        t1 = self._first[0]
        return t1 - self._t0 > STARTUP and now - t1 < RATE_SPAN

    def time_left(self, done: float) -> float:
        """Seconds to the end at the rate so far (nan before anything is done)."""
        rate = self.rate(done)
        return (self.total - done) / rate if rate > 0 else math.nan

    def update(self, done: float, note: str = "", force: bool = False) -> None:
        """Redraw the bar (at most 10 times a second unless ``force``), with the runs done, per
        second so far and the time left at that rate. ``done`` may be fractional (runs under
        way) and never moves the bar back."""
        if not self.tty:
            return
        with self._lock:
            done = max(done, self._done) if self.unit else done
            self._done = done
            now = time.monotonic()
            if self._first is None and done > 0:
                self._first = (now, done)
            if not force and done < self.total and now - self._last < 0.1:
                return
            self._last = now
            frac = min(1.0, done / self.total)
            n = int(30 * frac)
            if self.unit and done <= 0:
                count = f"0/{self.total} (starting)"
            elif self.unit and self._measuring(now):
                count = f"{int(done)}/{self.total} (measuring the rate)"
            elif self.unit:
                count = (f"{int(done)}/{self.total} ({self.rate(done):.1f} {self.unit}/s, "
                         f"{format_seconds(self.time_left(done))} left)")
            else:
                count = f"{100 * frac:5.1f}%"
            self.stream.write(f"\r{self.label} [{'#' * n}{'.' * (30 - n)}] {count} {note}"
                              "\x1b[K")
            self.stream.flush()
            self._drawn = True

    def log(self, text: str) -> None:
        """A line of its own (on a terminal: above the bar, which is redrawn next update);
        nothing with ``quiet``."""
        if self.quiet:
            return
        with self._lock:
            if self.tty and self._drawn:
                self.stream.write("\r\x1b[K")
            self.stream.write(text + "\n")
            self.stream.flush()

    def close(self) -> None:
        """End the bar's line."""
        with self._lock:
            if self.tty and self._drawn:
                self.stream.write("\n")
                self.stream.flush()
                self._drawn = False


RATE_SPAN = 2.0
"""Seconds of progress after the first before :meth:`ProgressLine.rate` measures from it."""
STARTUP = 10.0
"""Seconds before the first progress beyond which the bar shows no rate until it can measure
one from the first progress (``ProgressLine._measuring``)."""


def format_seconds(seconds: float) -> str:
    """``"42 s"``, ``"3 min 05 s"``, ``"1 h 02 min"``; ``"?"`` for nan."""
    if not math.isfinite(seconds):
        return "?"
    s = max(0, round(seconds))
    if s < 60:
        return f"{s} s"
    if s < 3600:
        return f"{s // 60} min {s % 60:02d} s"
    return f"{s // 3600} h {s % 3600 // 60:02d} min"


def percentile(values: Sequence[float], q: float) -> float:
    """The q-th percentile (0-100, linear interpolation) of finite values; nan if none."""
    import numpy as np

    a = np.asarray([v for v in values if math.isfinite(v)], dtype=np.float64)
    return float(np.percentile(a, q)) if a.size else math.nan
