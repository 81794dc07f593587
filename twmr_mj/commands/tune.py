"""``twmr-mj tune``: PSO-tune a controller's gains on one or more scenarios."""

from __future__ import annotations

import argparse
import contextlib
import math
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from twmr_mj import scenario as scenario_mod
from twmr_mj.commands.batching import (
    add_batch_options,
    add_record_runs_options,
    batch_errors,
    batch_scenario,
    open_batch_executor,
    open_run_recorder,
    record_runs,
)
from twmr_mj.commands.common import (
    UsageError,
    check_gain_sets,
    dumps,
    output_file,
    say_default,
)
from twmr_mj.names import CONTROLLER_WORDS, did_you_mean

DESCRIPTION = """\
Tune an inner loop's gains by particle swarm optimisation: every particle runs every scenario
named, the cost is the summed index (ITAE by default, optionally plus a weighted effort),
runs go to a process pool or a Dask cluster. Writes a gains TOML (for --gains or a scenario's
gains_file), the convergence figure and its JSON, and a checkpoint that --resume continues."""


def add_parser(sub: Any) -> None:
    """Register ``tune``."""
    tn = sub.add_parser("tune", description=DESCRIPTION,
                        help="PSO-tune a controller's gains on one or more scenarios")
    tn.add_argument("scenarios", nargs="+", metavar="SCENARIO",
                    help="names or paths; with several, the cost is summed over them")
    tn.add_argument("--controller", type=_tunable,
                    help="inner loop to tune: bsmc, bfsmc, or the adaptive absmc / abfsmc (their "
                         "base's gains and the law's gamma, eps) (default: the first "
                         "scenario's)")
    tn.add_argument("--cost", default="itae", help="itae (default), iae, ise or mse")
    tn.add_argument("--effort-weight", type=float, default=0.0, metavar="W",
                    help="add W x control effort int tau^2 dt to the cost (default 0)")
    tn.add_argument("--particles", type=int, default=30, help="swarm size (default 30)")
    tn.add_argument("--iterations", type=int, default=30,
                    help="swarm evaluations, the first the initial swarm (default 30)")
    tn.add_argument("--seed", type=int, default=0, help="PSO seed (default 0); the runs keep "
                    "their scenario's noise seed (change it with --set seed=N)")
    tn.add_argument("--lb", metavar="V1,V2,...", help="lower bounds, one per gain")
    tn.add_argument("--ub", metavar="V1,V2,...", help="upper bounds, one per gain")
    tn.add_argument("--bound", action="append", default=[], metavar="NAME=LB:UB",
                    help="bounds of one gain, e.g. --bound k1=0.5:20")
    tn.add_argument("--random-start", action="store_true",
                    help="do not put the scenario's current gains in the initial swarm")
    tn.add_argument("--out", metavar="FILE.toml",
                    help="gains file to write (default out/tune/SCENARIO_CONTROLLER.toml); the "
                         "convergence .png/.json and the checkpoint go beside it")
    tn.add_argument("--resume", action="store_true",
                    help="continue from the checkpoint beside --out")
    add_batch_options(tn)
    add_record_runs_options(tn, "run i = the tuned gains on the i-th scenario")
    tn.set_defaults(func=run)


TUNABLE = ("bsmc", "bfsmc", "absmc", "abfsmc")
"""The inner loops ``tune`` searches the gains of (the sliding-mode ones, fixed and adaptive;
``twmr_mj.tuning.gains`` states each vector and its bounds)."""


def _tunable(value: str) -> str:
    """``--controller`` of tune: bsmc or bfsmc, with a hint for a near miss."""
    if value in TUNABLE:
        return value
    raise argparse.ArgumentTypeError(
        f"invalid choice: {value!r}{did_you_mean(value, TUNABLE, CONTROLLER_WORDS)} (choose "
        "from bsmc, bfsmc: the sliding-mode and the fuzzy sliding-mode inner loop, or absmc, "
        "abfsmc: the same with adaptive switching gains)")


def run(args: argparse.Namespace) -> int:
    try:
        return _tune(args)
    except batch_errors() as exc:
        raise UsageError(str(exc)) from None


def _tune(args: argparse.Namespace) -> int:
    from twmr_mj.tuning import tune

    config = _config(args)
    controller = config.vector.controller
    names = "+".join(config.names)
    out = output_file(args.out, "tune", f"{names}_{controller}.toml", "--out")
    paths = tune.output_paths(out)
    recorder = open_run_recorder(args, len(config.scenarios), f"tune_{names}_{controller}",
                                 "tune")
    if args.resume and not paths["checkpoint"].is_file():
        raise UsageError(f"--resume: no checkpoint at {paths['checkpoint']}")
    if args.resume:
        tune.check_checkpoint(paths["checkpoint"], config)  # one line before any worker
    command = "twmr-mj tune " + " ".join(sys.argv[2:]) if sys.argv[1:2] == ["tune"] else ""
    # one tune per checkpoint (and so per set of outputs): a second one is refused
    with open_batch_executor(args) as handle, _made(out, not args.out), \
            tune.CheckpointLock(paths["checkpoint"]):
        bar, progress = _progress(args, config, handle.description)
        try:
            result = tune.tune(config, handle, checkpoint=paths["checkpoint"],
                               resume=args.resume, progress=progress, engine=args.engine)
        except KeyboardInterrupt:
            bar.close()
            print(f"twmr-mj: tune stopped; continue with --resume (checkpoint "
                  f"{paths['checkpoint']})", file=sys.stderr)
            raise
        bar.close()
        written = tune.write_outputs(result, out, command)
    if args.json:
        print(dumps(result.summary()))
    else:
        _print_result(result, config)
    for p in written:
        print(f"wrote {p}", file=sys.stderr)
    record_runs(recorder, config.tasks([result.gains]))
    return 0


@contextlib.contextmanager
def _made(out: Path, default: bool) -> Iterator[None]:
    """The gains file's folder, made once the workers are up (every input checked); the
    default one named on stderr."""
    if default:
        say_default(out.parent, "--out FILE.toml")
    out.parent.mkdir(parents=True, exist_ok=True)
    yield


def _config(args: argparse.Namespace) -> Any:
    """The ``TuneConfig`` the options describe (checked: gains, bounds, cost, scenarios)."""
    from twmr_mj.tuning import gains, tune

    controller = args.controller or scenario_mod.load(args.scenarios[0], args.set,
                                                      search=args.scenario_dirs).controller
    check_gain_sets(args.set, [controller])
    vec = gains.gain_vector(controller)
    vec = vec.with_bounds(
        gains.parse_vector(args.lb, "lb") if args.lb else None,
        gains.parse_vector(args.ub, "ub") if args.ub else None,
        dict(gains.parse_bound(b) for b in args.bound))
    cost = tune.CostSpec(args.cost, args.effort_weight)
    bases = tuple(batch_scenario(n, args, controller) for n in args.scenarios)
    config = tune.TuneConfig(bases, vec, cost, args.particles, args.iterations, args.seed,
                             start_from_current=not args.random_start)
    config.validate_tasks()
    return config


def _progress(args: argparse.Namespace, config: Any, where: str) -> tuple[Any, Any]:
    """The progress bar (with its first line) and the ``progress(event, info)`` callback."""
    from twmr_mj.tuning import batch

    names = "+".join(config.names)
    controller = config.vector.controller
    total = args.particles * len(config.scenarios)
    bar = batch.ProgressLine(f"tune {names} {controller}", total * args.iterations,
                             quiet=args.quiet)
    bar.log(f"tune {controller} on {names}: {len(config.vector)} gains, {args.particles} "
            f"particles x {args.iterations} iterations x {len(config.scenarios)} scenario(s) = "
            f"{total * args.iterations} runs, cost {config.cost.label}, on {where}")

    def progress(event: str, info: Any) -> None:
        done = (info["iteration"] - 1) * total
        if event == "run":
            best = info["best"]
            note = (f"it {info['iteration']}/{args.iterations} best {best:.5g}"
                    if math.isfinite(best) else f"it {info['iteration']}/{args.iterations}")
            bar.update(done + info["done"], note)
        else:
            bar.update(done + total, f"it {info['iteration']}/{args.iterations} best "
                       f"{info['best']:.5g}", force=True)
            if not bar.tty:
                bar.log(f"iteration {info['iteration']}/{args.iterations}: best "
                        f"{info['best']:.6g}, swarm mean {info['mean']:.4g}, "
                        f"{info['elapsed']:.1f} s")

    return bar, progress


def _print_result(result: Any, config: Any) -> None:
    print(f"best cost {result.best_cost:.6g} ({config.cost.label}; starting gains "
          f"{result.default_cost:.6g}) after {result.runs} runs in {result.elapsed:.1f} s")
    for name in config.names:
        print(f"  {name:<24} {result.default_breakdown.get(name, math.nan):>11.5g} -> "
              f"{result.best_breakdown.get(name, math.nan):.5g}")
    for table, values in result.gains.items():
        print(f"  [gains.{table}] " + ", ".join(f"{k} = {v:.4g}" for k, v in values.items()))
