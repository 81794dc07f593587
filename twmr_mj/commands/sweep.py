"""``twmr-mj sweep``: Monte Carlo robustness, N draws of plant, noise and disturbance."""

from __future__ import annotations

import argparse
import sys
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
Monte Carlo robustness: N draws of the plant (mass, inertia, wheel friction), the pose noise
and the disturbance, each run with every controller named, on a process pool or a Dask
cluster. Prints percentiles of ITAE and IAE and the failures per controller and writes a box
plot. About 1-2 s per 10 runs per core after the first batch run's compile."""


def add_parser(sub: Any) -> None:
    """Register ``sweep``."""
    sw = sub.add_parser(
        "sweep", description=DESCRIPTION,
        help="Monte Carlo robustness: N draws of the plant, noise and disturbance, every "
             "controller")
    sw.add_argument("scenario", help="a name from scenarios/ or a path to a scenario file")
    sw.add_argument("-n", "--draws", type=int, default=100, help="number of draws (default 100)")
    sw.add_argument("--seed", type=int, default=0, help="seed of the draws (default 0)")
    sw.add_argument("--controllers", default="bsmc,bfsmc",
                    help="comma-separated (default bsmc,bfsmc)")
    sw.add_argument("--gains", action="append", default=[], metavar="FILE.toml",
                    help="a gains file (from tune) for its controller; repeatable")
    sw.add_argument("--plot", metavar="FILE.png",
                    help="box plot to write (default out/sweep/SCENARIO_sweep.png)")
    add_batch_options(sw)
    add_record_runs_options(sw, "run = draw x number of controllers + the controller's "
                                "position in --controllers")
    sw.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    try:
        return _sweep(args)
    except batch_errors() as exc:
        raise UsageError(str(exc)) from None


def _sweep(args: argparse.Namespace) -> int:
    from twmr_mj.tuning import batch, gains, sweep

    controllers = [c.strip() for c in args.controllers.split(",") if c.strip()]
    for c in controllers:
        if c not in scenario_mod.CONTROLLERS:
            raise UsageError(f"--controllers {args.controllers}: {c!r} is not one of "
                             f"{', '.join(scenario_mod.CONTROLLERS)}"
                             f"{did_you_mean(c, scenario_mod.CONTROLLERS, CONTROLLER_WORDS)}")
    check_gain_sets(args.set, controllers)
    tuned: dict[str, dict[str, dict[str, float]]] = {}
    for path in args.gains:
        gf = gains.load_gains(path)
        if gf.controller is None:
            raise UsageError(f"--gains {path}: cannot tell which controller it is for")
        tuned[gf.controller] = gf.gains
    bases = {c: batch_scenario(args.scenario, args, c) for c in controllers}
    for c, g in tuned.items():
        if c in bases:
            bases[c] = gains.apply_gains(bases[c], g)
    engine = args.engine
    draws = sweep.make_draws(args.draws, args.seed)
    tasks = sweep.prepare_tasks(bases, draws)
    plot = output_file(args.plot, "sweep", f"{bases[controllers[0]]['name']}_sweep.png",
                       "--plot")
    recorder = open_run_recorder(args, len(tasks), f"sweep_{bases[controllers[0]]['name']}",
                                 "sweep")
    with open_batch_executor(args) as handle:
        bar = batch.ProgressLine(f"sweep {args.scenario}", len(tasks), quiet=args.quiet)
        bar.log(f"sweep {args.scenario}: {args.draws} draws x {len(controllers)} controllers "
                f"= {len(tasks)} runs on {handle.description}")
        count = [0]

        def on_result(i: int, out: Any) -> None:
            count[0] += 1
            bar.update(count[0])

        try:
            result = sweep.run_sweep(bases, args.draws, args.seed, handle, on_result=on_result,
                                     tasks=tasks, engine=engine, on_progress=bar.update)
        finally:
            bar.close()
    if args.json:
        print(dumps(result.summary()))
    else:
        print(result.table())
        for d in sweep.DISTRIBUTIONS:
            print(f"  drawn: {d.describe()}")
    if not args.plot:
        say_default(plot.parent, "--plot FILE.png")
    plot.parent.mkdir(parents=True, exist_ok=True)
    print(f"wrote {sweep.box_plot(result, plot)}", file=sys.stderr)
    record_runs(recorder, tasks)
    return 0
