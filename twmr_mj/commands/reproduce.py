"""``twmr-mj reproduce``: every chapter-5 experiment, a report beside the thesis's numbers."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from twmr_mj.commands.batching import add_quiet_option, compile_note
from twmr_mj.commands.common import UsageError, output_dir, say_default

DESCRIPTION = """\
Run the thesis's chapter 5 on the physics engine: the comparison study on every chapter-5
experiment (both inner loops behind one shared outer loop, on the same draws, verdicts from
95 % intervals), one example run per experiment and controller on MuJoCo and on the
thesis-style analytic plant, and a report.md with figures and the thesis's numbers beside
ours. About 6 minutes on 2 cores (--quick: a smoke test of about 20 s, every run 4 s)."""


def add_parser(sub: Any) -> None:
    """Register ``reproduce``."""
    rep = sub.add_parser("reproduce", description=DESCRIPTION,
                         help="run every chapter-5 experiment, write a report")
    rep.add_argument("--out", metavar="DIR",
                     help="folder for report.md and its figures (default: out/reproduce/)")
    rep.add_argument("--workers", type=int, default=2, help="processes (default 2)")
    rep.add_argument("--scheduler", metavar="tcp://HOST:PORT",
                     help="run on this Dask scheduler instead of a local process pool")
    rep.add_argument("--readme", metavar="PATH",
                     help="also rewrite the headline table between the reproduce markers")
    rep.add_argument("--force", action="store_true", help="replace an existing report")
    rep.add_argument("--seed", type=int, default=0, help="seed of the study's draws (default 0)")
    rep.add_argument("--offsets", type=int, help="initial offsets besides zero (default 16)")
    rep.add_argument("--seeds", type=int, help="noise seeds per offset (default 5)")
    rep.add_argument("--engine", choices=("auto", "batch", "pool"), default="auto",
                     help="batch: lockstep chunks on mujoco.batch; pool: one run per task; auto "
                          "(default): batch from 8 runs per worker on (same numbers)")
    rep.add_argument("--quick", action="store_true",
                     help="smoke test: 4 s runs, 2 offsets x 2 seeds")
    add_quiet_option(rep)
    rep.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import time

    from twmr_mj import reproduce

    if args.scheduler is not None:
        from twmr_mj.tuning.batch import BatchError, check_scheduler

        try:
            check_scheduler(args.scheduler)
        except BatchError as exc:
            raise UsageError(str(exc)) from None
    out = output_dir(args.out, "reproduce", "--out")
    if (out / "report.md").exists() and not args.force:
        raise UsageError(f"--out {out}: report.md exists there; use --force to replace it")
    readme = Path(args.readme) if args.readme else None
    if readme is not None:
        if not readme.is_file():
            raise UsageError(f"--readme {args.readme}: no such file")
        if reproduce.README_BEGIN not in readme.read_text(encoding="utf-8"):
            raise UsageError(f"--readme {args.readme}: no {reproduce.README_BEGIN} marker")
    if args.workers < 1:
        raise UsageError(f"--workers {args.workers}: expected >= 1")
    quick = 2 if args.quick else None
    offsets = args.offsets if args.offsets is not None else quick or 16
    seeds = args.seeds if args.seeds is not None else quick or 5
    for flag, v in (("--offsets", offsets), ("--seeds", seeds)):
        if v < 2:
            raise UsageError(f"{flag} {v}: expected an integer >= 2")
    overrides = list(reproduce.QUICK_OVERRIDES) if args.quick else []
    if not args.out:
        say_default(out, "--out DIR")
    compile_note(args)
    start = time.perf_counter()
    path, table = reproduce.reproduce(out, workers=args.workers, n_offsets=offsets,
                                      n_seeds=seeds, seed=args.seed, engine=args.engine,
                                      overrides=overrides, scheduler=args.scheduler,
                                      quiet=args.quiet)
    if readme is not None:
        reproduce.update_readme(readme, table)
        _study_blocks(readme, out / "study" / "study.json")
    print(table)
    print(f"wrote {path} in {time.perf_counter() - start:.0f} s", file=sys.stderr)
    return 0


def _study_blocks(readme: Path, study_json: Path) -> None:
    """The README's blocks made from the study (``twmr_mj.study.summary.README_BLOCKS``:
    the verdict table, the run count and time, the slip and shove), each one the README has."""
    import json

    from twmr_mj import readme_block
    from twmr_mj.study import summary

    text = readme.read_text(encoding="utf-8")
    doc = json.loads(study_json.read_text(encoding="utf-8"))
    for name in summary.README_BLOCKS:
        if readme_block.read_block(text, name) is None:
            continue
        try:
            readme_block.replace_block(readme, name, summary.readme_block(doc, name))
        except ValueError as exc:  # a study without what the block needs: left as it was
            print(f"twmr-mj: note: README block {name} left as it was ({exc})",
                  file=sys.stderr)
