"""``twmr-mj study`` (issue 10): BSMC vs BFSMC on the same draws, verdicts from intervals."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from twmr_mj import scenario as scenario_mod
from twmr_mj.commands.batching import (
    add_batch_options_no_duration,
    add_record_runs_options,
    compile_note,
    open_run_recorder,
    record_runs,
)
from twmr_mj.commands.common import UsageError, dumps, output_dir, say_default
from twmr_mj.scenario import ScenarioError

DESCRIPTION = """\
BSMC against BFSMC as an experiment: per experiment both inner loops behind one shared outer
loop on the same draws (the zero offset and a Latin hypercube of initial offsets, each with
several noise seeds), the mean paired difference BFSMC - BSMC with a cluster-bootstrap
interval and a verdict, failures flagged and never ranked, reaching phase and steady state
apart; optional Pareto and control-period sweeps. Writes report.md, forest and Pareto
figures, study.json and runs.csv. About 7.5 minutes on 2 cores for every experiment."""


def add_parser(sub: Any) -> None:
    """Register ``study``."""
    st = sub.add_parser(
        "study", description=DESCRIPTION,
        help="BSMC vs BFSMC on the same draws (offsets x noise seeds): paired differences, "
             "intervals, verdicts, a report")
    st.add_argument("experiments", nargs="*", metavar="EXPERIMENT",
                    help="experiments to run (default: all; names in twmr_mj/study/"
                         "experiments.py)")
    st.add_argument("--out", metavar="DIR",
                    help="study folder for report.md, figures, study.json, runs.csv "
                         "(default: out/study/)")
    st.add_argument("--force", action="store_true", help="write into an existing folder")
    st.add_argument("--seed", type=int, default=0, help="seed of every draw (default 0)")
    st.add_argument("--offsets", type=int, help="Latin-hypercube initial offsets besides the "
                                                "zero offset (default 16; 2 with --quick)")
    st.add_argument("--seeds", type=int, help="noise seeds per offset (default 5; 2 with "
                                              "--quick)")
    st.add_argument("--confidence", type=float, default=0.95,
                    help="level of the intervals, in (0, 1) (default 0.95)")
    st.add_argument("--protocol", choices=("shared", "thesis", "both"), default="shared",
                    help="shared outer loop (default), each its own (thesis), or both")
    st.add_argument("--outer-from", choices=("auto", "bsmc", "bfsmc"), default="auto",
                    help="shared protocol: whose outer gains both controllers get (default: "
                         "the trajectory's _outer.toml; bsmc / bfsmc: that controller's "
                         "first-round tune in tuned/own_outer/, else its gains file)")
    st.add_argument("--retune", action="store_true",
                    help="first redo the tuning (shared outer loop, inner loops behind it, 3 "
                         "PSO seeds; twmr_mj.tuning.protocol) into OUT/tuned/, then evaluate "
                         "with those gains (about an hour on 2 cores; --quick: a minute)")
    st.add_argument("--engine", choices=("auto", "batch", "pool"), default="auto",
                    help="batch: chunks of alike runs stepped in lockstep on mujoco.batch; "
                         "pool: one run per worker task; auto (default): batch from 8 runs "
                         "per worker on (same outcomes)")
    st.add_argument("--quick", action="store_true",
                    help="smoke test: 4 s runs, 2 offsets x 2 seeds, small Pareto and "
                         "discretisation sets")
    st.add_argument("--no-pareto", action="store_true",
                    help="leave out the switching-gain sweep (Pareto figures)")
    st.add_argument("--adaptive", action="store_true",
                    help="also run the adaptive twins absmc / abfsmc (their law from "
                         "[gains.absmc] / [gains.abfsmc]; --set changes it) on the same draws "
                         "and compare each with its fixed-gain base")
    st.add_argument("--no-discretisation", action="store_true",
                    help="leave out the 2 / 1 / 0.5 ms control-period runs")
    add_batch_options_no_duration(st)
    add_record_runs_options(st, "run i = the i-th data line of runs.csv, the study's plan order")
    st.set_defaults(func=run)


STUDY_SIGN = ("mean diff = mean over the paired draws of BFSMC - BSMC, in the metric's unit "
              "(report.md lists them); CI its confidence interval; n the valid pairs; below 0: "
              "BFSMC's index is lower")
"""The sign convention of the study's table (the opposite of eq 5.3's improvement)."""
ADAPTIVE_SIGN = ("rel diff = mean paired (adaptive - fixed) / mean fixed, in %; CI its "
                 "cluster-bootstrap interval; below 0: the adaptive loop's index is lower")


def run(args: argparse.Namespace) -> int:
    from twmr_mj import study
    from twmr_mj.study import report, runner
    from twmr_mj.study.core import KEY_METRICS
    from twmr_mj.tuning.batch import BatchError

    config = _config(args)
    try:
        plan = study.plan_study(config)
        out = output_dir(args.out, "study", "--out")
        if out.exists() and not args.force:
            raise UsageError(f"--out {out}: the study folder exists; use --force to "
                             "write into it")
        recorder = open_run_recorder(args, len(plan.tasks), "study", "study")
        engine = args.engine or "auto"
        compile_note(args)
        pool = runner.PoolRunner(args.workers, args.scheduler, engine=engine,
                                 quiet=args.quiet)
    except (study.StudyError, BatchError, ValueError) as exc:
        if isinstance(exc, ScenarioError):
            raise
        raise UsageError(str(exc)) from None
    if not args.out:
        say_default(out, "--out DIR")
    try:
        with pool:
            if args.retune:
                config = _retune_for_study(config, pool, out, engine)
                plan = study.plan_study(config)
            result = study.run_study(config, pool, plan=plan, runner_name=pool.description)
    except BatchError as exc:
        raise UsageError(str(exc)) from None
    command = "twmr-mj " + " ".join(sys.argv[1:]) if sys.argv[1:2] == ["study"] else ""
    written = report.write_report(result, out, command)
    if args.json:
        print(dumps(result.summary()))
    else:
        print(f"{'protocol':<8} {'experiment':<30} {'metric':<14} {'mean diff':>11} "
              f"{'CI':>25} {'n':>4}  verdict")
        for r in result.rows:
            if r.metric in KEY_METRICS:
                s = r.stats
                print(f"{r.protocol:<8} {r.experiment:<30} {r.metric:<14} {s.mean_diff:>11.4g} "
                      f"{f'[{s.ci[0]:.3g}, {s.ci[1]:.3g}]':>25} {s.n:>4}  {s.verdict}")
        print(STUDY_SIGN)
        if result.adaptive_rows:
            print(f"\n{'protocol':<8} {'experiment':<30} {'loop':<15} {'metric':<14} "
                  f"{'rel diff %':>10} {'CI %':>18} {'n':>4}  verdict")
            for r in result.adaptive_rows:
                if r.metric in KEY_METRICS:
                    s = r.stats
                    ci = f"[{100 * s.rel_ci[0]:+.1f}, {100 * s.rel_ci[1]:+.1f}]"
                    print(f"{r.protocol:<8} {r.experiment:<30} {r.pair[0] + '->' + r.pair[1]:<15}"
                          f" {r.metric:<14} {100 * s.rel_diff:>+10.1f} {ci:>18} {s.n:>4}  "
                          f"{s.verdict}")
            print(ADAPTIVE_SIGN)
    print(f"wrote {', '.join(str(p) for p in written)} ({len(result.outcomes)} runs in "
          f"{result.elapsed:.0f} s)", file=sys.stderr)
    record_runs(recorder, result.plan.tasks)
    return 0


def _config(args: argparse.Namespace) -> Any:
    """The ``StudyConfig`` the options describe (checked by ``plan_study``)."""
    from twmr_mj import study

    quick = 2 if args.quick else None
    return study.StudyConfig(
        experiments=tuple(args.experiments),
        protocols=("shared", "thesis") if args.protocol == "both" else (args.protocol,),
        n_offsets=args.offsets if args.offsets is not None else quick or 16,
        n_seeds=args.seeds if args.seeds is not None else quick or 5,
        seed=args.seed, confidence=args.confidence, overrides=tuple(args.set),
        quick=args.quick, outer_from=args.outer_from, pareto=not args.no_pareto,
        discretisation=not args.no_discretisation, adaptive=args.adaptive)


def _retune_for_study(config: Any, pool: Any, out: Path, engine: str) -> Any:
    """``study --retune``: the shared-outer-loop tuning protocol (twmr_mj.tuning.protocol) on
    the trajectories of the study's experiments, gains files written to OUT/tuned/, and the
    evaluation run with them (StudyConfig.gains_override)."""
    import dataclasses

    from twmr_mj.study import experiments as exps
    from twmr_mj.study.core import QUICK_DURATION
    from twmr_mj.tuning import protocol

    names = sorted({scenario_mod.load(exps.get(n).scenario).trajectory
                    for n in config.validate().experiments} & set(protocol.NOMINAL))
    tuned = out / "tuned"
    print(f"retune: {', '.join(names)} (checkpoints in {tuned / 'work'}; a stopped retune "
          "continues from them)", file=sys.stderr)
    overrides = [f"duration={QUICK_DURATION}"] if config.quick else []
    results = protocol.retune(names, pool.handle, engine=engine, workdir=tuned / "work",
                              log=lambda text: print(f"retune: {text}", file=sys.stderr),
                              overrides=[*overrides, *config.overrides],
                              evals_per_dim=2 if config.quick else protocol.EVALS_PER_DIM)
    override: dict[str, dict[str, dict[str, dict[str, float]]]] = {}
    for name, r in results.items():
        protocol.write_protocol_files(r, tuned, "twmr-mj " + " ".join(sys.argv[1:]))
        override[name] = {c: r.gains(c) for c in r.inner}
    print(f"retune: wrote {tuned}/*.toml in {max(r.elapsed for r in results.values()):.0f} s; "
          "the evaluation uses them (copy them to scenarios/tuned/ to make them the default)",
          file=sys.stderr)
    return dataclasses.replace(config, gains_override=override)
