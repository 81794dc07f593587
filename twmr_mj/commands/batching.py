"""Options and helpers of the batch commands (tune, sweep, study): runs over a process pool
or a Dask cluster (issue 4)."""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from typing import Any

from twmr_mj import scenario as scenario_mod
from twmr_mj.commands.common import UsageError, add_search_option, output_dir, say_default


def batch_errors() -> tuple[type[Exception], ...]:
    from twmr_mj.tuning.batch import BatchError
    from twmr_mj.tuning.gains import GainError
    from twmr_mj.tuning.pso import PSOError
    from twmr_mj.tuning.sweep import SweepError
    from twmr_mj.tuning.tune import TuneError

    return (BatchError, GainError, PSOError, SweepError, TuneError)


def batch_scenario(name: str, args: argparse.Namespace, controller: str) -> dict[str, Any]:
    overrides = [*args.set, f"controller={json.dumps(controller)}"]
    if args.duration is not None:
        overrides.append(f"duration={json.dumps(args.duration)}")
    return scenario_mod.load(name, overrides, search=args.scenario_dirs).as_dict()


def open_batch_executor(args: argparse.Namespace) -> Any:
    from twmr_mj.tuning import batch

    if args.scheduler is None:
        batch.check_workers(args.workers)
    handle = batch.open_executor(args.workers, args.scheduler)
    compile_note(args)
    return handle


def kernels_cached() -> bool:
    """Whether numba's cache of the batch engine's kernels is beside them (``cache=True``
    writes ``kernels.*.nbi`` into ``twmr_mj/lockstep/__pycache__``, or into numba's user cache
    folder when that is read-only, which this does not look at)."""
    import importlib.util
    from pathlib import Path

    spec = importlib.util.find_spec("twmr_mj.lockstep.kernels")
    if spec is None or spec.origin is None:  # pragma: no cover - always installed
        return True
    return any((Path(spec.origin).parent / "__pycache__").glob("kernels.*.nbi"))


def compile_note(args: argparse.Namespace) -> None:
    """One line on stderr before a batch command's first run after an install: the batch
    engine compiles its kernels first (the bar says 'starting' meanwhile), so the wait is
    explained. Not on a Dask cluster (its workers have their own cache), not with --quiet or
    --engine pool, not when the cache is there."""
    if (getattr(args, "quiet", False) or getattr(args, "scheduler", None) is not None
            or getattr(args, "engine", "auto") == "pool" or kernels_cached()):
        return
    print("twmr-mj: note: first batch run on this install: the batch engine compiles its "
          "kernels before the first run (about 30 s on an idle machine, once; later runs "
          "load them)", file=sys.stderr)


def add_batch_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--duration", type=float, help="run length [s] (default: the scenario's)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a key of every scenario, e.g. --set seed=3")
    p.add_argument("--workers", type=int, help="local worker processes (default: all CPUs)")
    p.add_argument("--scheduler", metavar="tcp://HOST:PORT",
                   help="run on this Dask scheduler instead of a local process pool")
    p.add_argument("--engine", choices=("auto", "batch", "pool"), default="auto",
                   help="batch: each worker steps a chunk of runs in lockstep on mujoco.batch; "
                        "pool: one run per worker task; auto (default): batch from 8 runs "
                        "per worker on (same numbers either way)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    add_quiet_option(p)
    add_search_option(p)


def add_quiet_option(p: argparse.ArgumentParser) -> None:
    """``--quiet``: no progress bar and no progress lines (the results still print). The bar
    is drawn only when stderr is a terminal anyway."""
    p.add_argument("--quiet", action="store_true",
                   help="no progress (shown only on a terminal anyway: runs done, runs per "
                        "second, time left)")


def add_batch_options_no_duration(p: argparse.ArgumentParser) -> None:
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a key of every scenario, e.g. --set duration=10")
    p.add_argument("--workers", type=int, help="local worker processes (default: all CPUs)")
    p.add_argument("--scheduler", metavar="tcp://HOST:PORT",
                   help="run on this Dask scheduler instead of a local process pool")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    add_quiet_option(p)


def add_record_runs_options(p: argparse.ArgumentParser, what: str) -> None:
    """``--record-runs`` / ``--record-dir`` (issue 18): record chosen runs of a batch, by
    index (``what`` says what the index counts), never all by default."""
    g = p.add_argument_group("recording chosen runs (MCAP, Foxglove schemas)")
    g.add_argument("--record-runs", metavar="I,J,K-L",
                   help=f"record these runs to MCAP ({what}); each is run again after the "
                        "batch on the single-run loop, which gives the batch's numbers bit "
                        "for bit (none by default)")
    g.add_argument("--record-dir", metavar="DIR",
                   help="folder of the --record-runs files STEM_runI.mcap (default: the "
                        "command's output folder, out/COMMAND/)")


def open_run_recorder(args: argparse.Namespace, n: int, stem: str, command: str) -> Any:
    """The ``--record-runs`` choice checked against a batch of ``n`` runs (None: not asked);
    the files go to ``--record-dir`` or the command's default output folder."""
    if getattr(args, "record_runs", None) is None:
        return None
    from twmr_mj.recorders.batch_runs import RecordRunsError, RunRecorder

    folder = output_dir(args.record_dir, command, "--record-dir")
    made = []  # the default folder and the parents this call makes (removed if refused)
    if not args.record_dir:
        p = folder
        while not p.exists():
            made.append(p)
            p = p.parent
        folder.mkdir(parents=True, exist_ok=True)
    try:
        rec = RunRecorder(args.record_runs, n, str(folder), stem,
                          force=bool(getattr(args, "force", False)))
    except RecordRunsError as exc:
        for p in made:  # nothing left behind by a refused command
            p.rmdir()
        raise UsageError(str(exc)) from None
    if not args.record_dir:
        say_default(folder, "--record-dir DIR")
    return rec


def record_runs(recorder: Any, tasks: Sequence[Any]) -> None:
    """Run and record the chosen tasks (after the batch); one line per file on stderr."""
    if recorder is None:
        return
    for r in recorder.record(tasks):
        sc = r.result.scenario
        print(f"wrote {r.path} (run {r.index}: {sc.name} {sc.controller}, seed {sc.seed}, "
              f"IAE {r.result.metrics['iae']:.6g})", file=sys.stderr)
