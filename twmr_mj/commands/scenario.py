"""``twmr-mj scenario``: run one scenario, print its metrics (figures, recordings)."""

from __future__ import annotations

import argparse
import sys
from typing import Any

from twmr_mj.commands.common import (
    add_plot_options,
    add_run_options,
    dumps,
    format_metrics,
    load_scenario,
    output_dir,
    resolve_plot,
    run_one,
    say_default,
    stop_code,
)
from twmr_mj.commands.outputs import Outputs, add_recording_options

DESCRIPTION = """\
Run one scenario (a name from `twmr-mj list` or a path to a .toml) on the MuJoCo robot and
print its tracking metrics with units, the initial offset and the counts of the EKF and the
actuator. Flags override the file's keys (--controller, --duration, --seed, --robot, --set
KEY=VALUE); --plot writes the run's figures; the recording options view or record it. Exit
0 completed, 2 bad input, 3 the run stopped early."""


def add_parser(sub: Any) -> None:
    """Register ``scenario``."""
    p = sub.add_parser("scenario", description=DESCRIPTION,
                       help="run one scenario and print its metrics")
    add_run_options(p)
    add_plot_options(p, "scenario", "the run's figures")
    add_recording_options(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from twmr_mj import plots, run_plots

    resolve_plot(args, "scenario", args.scenario_dirs)
    sc = load_scenario(args)
    plot_dir = output_dir(args.plot, "scenario", "--plot") if args.plot is not None else None
    outputs = Outputs.open(args, [sc], [""])
    with outputs:
        result = run_one(sc, plot_dir is not None, outputs.recorders(""), args.quiet)
        outputs.finish()
    if args.json:
        print(dumps(result.summary()))
    else:
        print(format_metrics(result))
    if result.message:
        print(f"twmr-mj: {result.message}", file=sys.stderr)
    if plot_dir is not None and result.trace:
        if not args.plot:
            say_default(plot_dir, "--plot DIR")
        for path in run_plots.write_all({sc.controller: result.trace},
                                        run_plots.context(sc, [sc.controller]), plot_dir,
                                        f"{sc.name}_{sc.controller}"):
            print(f"wrote {path}", file=sys.stderr)
        path = plots.pose_figure(result.trace, f"{sc.name} {sc.controller}",
                                 plot_dir / f"{sc.name}_{sc.controller}_pose.png")
        print(f"wrote {path}", file=sys.stderr)
    outputs.linger()
    return stop_code(result)
