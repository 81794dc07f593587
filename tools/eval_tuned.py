"""Cross-evaluation of the first round's tuned gains (scenarios/tuned/own_outer/: each controller
with its own outer loop, one start) against the hand-set ones.

    python tools/eval_tuned.py [--seeds 0,1,2] [--workers 2] [--metric itae]

Every gains file (tuned on one trajectory, and the ``general_*`` files tuned on circle +
infinity + square) is run on every nominal scenario with each noise seed; printed per
controller: the mean metric, rows = gains (default = hand-set), columns = scenario, and
which held-out cases the tuned gains beat the hand-set ones on. Seed 0 is the seed the tunes
used; other seeds are held-out noise. 2 controllers x 7 gains x 5 scenarios x 3 seeds = 210
runs (about 1 minute on 2 workers).
"""

from __future__ import annotations

import argparse
import math
import statistics
from pathlib import Path

from twmr_mj import scenario
from twmr_mj.tuning import batch, gains, tune

NAMES = ("circle", "infinity", "spiral", "square", "stair")
TUNED = Path(__file__).resolve().parents[1] / "scenarios" / "tuned" / "own_outer"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--seeds", default="0,1,2")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--metric", default="itae", choices=tune.COSTS)
    args = ap.parse_args()
    seeds = [int(s) for s in args.seeds.split(",")]
    sources = ["default", *NAMES, "general"]
    tasks = []
    for c in ("bsmc", "bfsmc"):
        for src in sources:
            g = None if src == "default" else gains.load_gains(TUNED / f"{src}_{c}.toml").gains
            for n in NAMES:
                for seed in seeds:
                    d = scenario.load(n, [f'controller="{c}"', f"seed={seed}"]).as_dict()
                    tasks.append(batch.RunTask(d if g is None else gains.apply_gains(d, g),
                                               None, (c, src, n, seed)))
    with batch.open_executor(args.workers) as handle:
        outs = batch.map_runs(handle, batch.run_task, tasks)
    value = {o.tag: tune.penalised_metrics(o)[args.metric] for o in outs}

    def mean(c: str, src: str, n: str) -> float:
        return statistics.mean(value[(c, src, n, s)] for s in seeds)

    for c in ("bsmc", "bfsmc"):
        print(f"\n{c}: {args.metric.upper()}, mean over noise seeds {args.seeds}; rows: gains "
              "(tuned on), columns: scenario run")
        print(f"{'gains':<10}" + "".join(f"{n:>11}" for n in NAMES))
        for src in sources:
            print(f"{src:<10}" + "".join(f"{mean(c, src, n):>11.4g}" for n in NAMES))
        own = sum(mean(c, n, n) < mean(c, "default", n) for n in NAMES)
        held = [(g, n) for g in NAMES for n in NAMES if g != n]
        wins = sum(mean(c, g, n) < mean(c, "default", n) for g, n in held)
        gen = [n for n in NAMES if mean(c, "general", n) < mean(c, "default", n)]
        print(f"tuned beat hand-set: on their own scenario {own}/5; on another trajectory "
              f"{wins}/{len(held)}; general_{c} on {', '.join(gen) or 'none'} "
              "(spiral and stair held out)")
    # each file's recorded best cost must come out of a fresh run of its gains (seed 0)
    if 0 in seeds and args.metric == "itae":
        now = tune.source_hash()
        print("\nreproduced (recorded best cost == fresh runs, noise seed 0):")
        for c in ("bsmc", "bfsmc"):
            for src in sources[1:]:
                info = gains.load_gains(TUNED / f"{src}_{c}.toml").tuning
                fresh = sum(value[(c, src, n, 0)] for n in info["scenarios"])
                same = math.isclose(fresh, info["best_cost"], rel_tol=1e-12)
                stale = "" if info.get("source_hash") == now else " (tuned on other code)"
                print(f"  {src}_{c}: recorded {info['best_cost']:.6g}, fresh {fresh:.6g}: "
                      f"{'yes' if same else 'NO'}{stale}")
    stopped = [o.tag for o in outs if not o.completed]
    print(f"\nruns stopped early: {len(stopped)} {stopped if stopped else ''}")


if __name__ == "__main__":
    main()
