"""``twmr-mj compare``: BSMC vs BFSMC (and PI, and the plug-ins) on one scenario, in the
layout of Tables 5.1 / 5.2, with the thesis's row."""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from twmr_mj.commands.common import (
    add_plot_options,
    add_run_options,
    check_gain_sets,
    controller_arg,
    dumps,
    load_scenario,
    offset_text,
    output_dir,
    resolve_plot,
    run_one,
    say_default,
    stop_code,
)
from twmr_mj.commands.outputs import Outputs, add_recording_options

if TYPE_CHECKING:
    from twmr_mj.loop import RunResult


DESCRIPTION = """\
Run one scenario with each built-in inner loop (BSMC, BFSMC, the PI baseline) and every
installed plug-in controller, from the same start and with the same noise, and print the
Table 5.1 / 5.2 layout: ITAE, IAE, ISE and the time saturated per controller, the improvement
of BFSMC over BSMC (eq 5.3: (BSMC - BFSMC) / BSMC x 100; positive means BFSMC's index is
lower, i.e. better) and the thesis's rows. --plot writes the controllers' runs overlaid
(x-y, tracking error, v and omega, wheel torques and voltages with their limits, sliding
surfaces)."""


def add_parser(sub: Any) -> None:
    """Register ``compare``."""
    cmp_ = sub.add_parser(
        "compare", description=DESCRIPTION,
        help="BSMC vs BFSMC (and the PI baseline, and every installed plug-in controller) on "
             "one scenario")
    add_run_options(cmp_, with_controller=False)
    cmp_.add_argument("--controller", dest="extra_controllers", action="append", default=[],
                      type=controller_arg, metavar="CONTROLLER",
                      help="also run this controller (package.module:Class or a plug-in's "
                           "name); repeatable")
    add_plot_options(cmp_, "compare", "the runs overlaid (x-y, tracking error, v and omega, "
                                      "wheel torques and voltages with their limits, sliding "
                                      "surfaces)")
    add_recording_options(cmp_)
    cmp_.set_defaults(func=run, controller=None)


def run(args: argparse.Namespace) -> int:
    from twmr_mj import thesis as thesis_mod
    from twmr_mj.reproduce import improvement

    results: dict[str, RunResult] = {}
    stopped = []
    code = 0
    resolve_plot(args, "compare", args.scenario_dirs)
    controllers = _compare_controllers(args.extra_controllers)
    check_gain_sets(args.set, controllers)
    scenarios = [load_scenario(args, c) for c in controllers]
    plot_dir = output_dir(args.plot, "compare", "--plot") if args.plot is not None else None
    outputs = Outputs.open(args, scenarios, list(controllers))
    with outputs:
        for controller, sc in zip(controllers, scenarios, strict=True):
            results[controller] = r = run_one(sc, plot_dir is not None,
                                              outputs.recorders(controller), args.quiet)
            if r.message:
                stopped.append(f"{controller}: {r.message}")
                code = max(code, stop_code(r))
                if code == 130:  # Ctrl-C: print what ran, skip the rest
                    break
        outputs.log_markdown("compare", _compare_markdown(results))
        outputs.finish()
    sc = next(iter(results.values())).scenario
    keys = ("itae", "iae", "ise")
    both = "bsmc" in results and "bfsmc" in results
    imp = ([improvement(results["bsmc"].metrics[k], results["bfsmc"].metrics[k]) for k in keys]
           if both else [math.nan] * 3)
    thesis = thesis_mod.TABLE_5_1.get(sc.trajectory)
    if args.json:
        doc = {"scenario": sc.name, "runs": {c: r.summary() for c, r in results.items()},
               "improvement_pct": dict(zip(keys, imp, strict=True)),
               "improvement_convention": IMPROVEMENT_SIGN, "thesis": thesis}
        print(dumps(doc))
    else:
        _print_table(results, imp, thesis)
    for line in stopped:
        print(f"twmr-mj: {line}", file=sys.stderr)
    if plot_dir is not None:
        _plot(results, plot_dir, default=not args.plot)
    outputs.linger()
    return code


IMPROVEMENT_SIGN = ("improvement (eq 5.3) = (BSMC - BFSMC) / BSMC x 100 %: > 0 BFSMC lower "
                    "(better), < 0 BFSMC worse")
"""The sign convention of every improvement figure ``compare`` prints."""


def _print_table(results: dict[str, RunResult], imp: Sequence[float],
                 thesis: Mapping[str, Sequence[float]] | None) -> None:
    """Tables 5.1 / 5.2's layout: our rows, the improvement (eq 5.3), the thesis's rows."""
    from twmr_mj.reproduce import improvement

    sc = next(iter(results.values())).scenario
    print(f"{sc.name}: {sc.estimator} pose, {sc.plant} plant, {sc.duration:g} s, "
          f"seed {sc.seed}  (Table 5.1 / 5.2 layout)")
    width = max(16, *(len(c) + 7 for c in results))
    print(f"{'':<{width}} {'ITAE':>11} {'IAE':>11} {'ISE':>11} {'saturated [s]':>14}")
    for c, r in results.items():
        m = r.metrics
        partial = "" if r.completed else "  (partial)"
        print(f"{c + ' (ours)':<{width}} {m['itae']:>11.4g} {m['iae']:>11.4g} "
              f"{m['ise']:>11.4g} "
              f"{m['saturation_time']:>14.3f}{partial}")
    print(f"{'improvement % *':<{width}} {imp[0]:>11.2f} {imp[1]:>11.2f} {imp[2]:>11.2f}")
    if thesis:
        for c in ("bsmc", "bfsmc"):
            print(f"{c + ' (thesis)':<{width}} " + " ".join(f"{v:>11.4g}" for v in thesis[c]))
        timp = [improvement(b, f) for b, f in zip(thesis["bsmc"], thesis["bfsmc"],
                                                     strict=True)]
        print(f"{'thesis impr. % *':<{width}} {timp[0]:>11.2f} {timp[1]:>11.2f} "
              f"{timp[2]:>11.2f}")
    print(f"* {IMPROVEMENT_SIGN}")
    print("  units: ITAE [m s^2], IAE [m s], ISE [m^2 s]")
    print(f"  {offset_text(sc)}")


def _plot(results: dict[str, RunResult], plot_dir: Path, default: bool) -> None:
    """The controllers' runs overlaid (``run_plots.write_all``), named on stderr."""
    from twmr_mj import run_plots

    runs = {c: r.trace for c, r in results.items() if r.trace}
    if not runs:
        return
    sc = next(iter(results.values())).scenario
    if default:
        say_default(plot_dir, "--plot DIR")
    ctx = run_plots.context(sc, list(runs), "compare")
    for path in run_plots.write_all(runs, ctx, plot_dir, f"{sc.name}_compare"):
        print(f"wrote {path}", file=sys.stderr)


def _compare_controllers(extra: Sequence[str]) -> list[str]:
    """The built-in inner loops, the installed plug-ins, then ``--controller`` extras (the
    adaptive absmc / abfsmc only as extras: ``--controller absmc``)."""
    from twmr_mj import plugins

    out = [c for c in plugins.available() if c not in plugins.ADAPTIVE]
    return out + [c for c in extra if c not in out]


def _compare_markdown(results: dict[str, RunResult]) -> str:
    from twmr_mj.reproduce import improvement

    keys = ("itae", "iae", "ise", "max_error", "effort", "chattering", "saturation_time")
    lines = ["| controller | " + " | ".join(keys) + " |", "|---" * (len(keys) + 1) + "|"]
    for c, r in results.items():
        lines.append(f"| {c} | " + " | ".join(f"{r.metrics.get(k, math.nan):.4g}"
                                               for k in keys) + " |")
    if "bsmc" in results and "bfsmc" in results:
        imp = [improvement(results["bsmc"].metrics[k], results["bfsmc"].metrics[k])
               for k in keys[:3]]
        lines += ["", "BFSMC improvement over BSMC: "
                  + ", ".join(f"{k.upper()} {v:.2f} %" for k, v in zip(keys, imp, strict=False))
                  + f" ({IMPROVEMENT_SIGN})"]
    return "\n".join(lines)
