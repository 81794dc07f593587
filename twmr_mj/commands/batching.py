"""Options and helpers of the batch commands (tune, sweep, study): runs over a process pool
or a Dask cluster (issue 4)."""

from __future__ import annotations

import argparse
import json
from typing import Any

from twmr_mj import scenario as scenario_mod
from twmr_mj.commands.common import add_search_option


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
    return batch.open_executor(args.workers, args.scheduler)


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
