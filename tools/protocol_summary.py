"""Summarise the shared-outer-loop tunes (``scenarios/tuned/*_outer.toml``, ``*_bsmc.toml``,
``*_bfsmc.toml``) as Markdown, and check each file's gains against its recorded cost.

    python tools/protocol_summary.py [--dir scenarios/tuned] [--check] [--workers 2]

Per trajectory and part (shared outer loop, BSMC, BFSMC): the budget (particles x iterations,
evaluations per searched gain, runs per evaluation), the mean ITAE over the tuning draws of
the kept tune, of the hand-set start and of every PSO seed, the spread across seeds, and the
gains that ended on a bound. ``--check`` reruns every file's gains on the tuning draws and
prints how far the mean ITAE is from the recorded one (0 when the simulation code is the one
that tuned them).
"""

from __future__ import annotations

import argparse
import tomllib
from pathlib import Path

from twmr_mj import scenario
from twmr_mj.tuning import batch, gains, protocol, tune

ROOT = Path(__file__).resolve().parents[1]


def rows(folder: Path) -> list[tuple[str, str, dict]]:
    out = []
    for name in protocol.NOMINAL:
        for part in ("outer", "bsmc", "bfsmc"):
            p = folder / f"{name}_{part}.toml"
            if p.is_file():
                out.append((name, part, tomllib.loads(p.read_text(encoding="utf-8"))))
    return out


def check(folder: Path, workers: int) -> list[str]:
    """Rerun every controller file's gains on its tuning draws; lines of text."""
    lines = []
    tasks, where = [], []
    for name, part, doc in rows(folder):
        if part == "outer":
            continue
        base = scenario.load(name, [f"controller={part}"]).as_dict()
        base = gains.apply_gains(base, doc["gains"])
        for i, sc in enumerate(protocol.tuning_set(base)):
            tasks.append(batch.RunTask(sc, None, (name, part, i)))
        where.append((name, part, doc["tuning"]["mean_itae"]))
    with batch.open_executor(workers) as handle:
        outs = batch.map_outcomes(handle, tasks)
    cost = tune.CostSpec("itae")
    per: dict[tuple[str, str], list[float]] = {}
    for o in outs:
        per.setdefault(o.tag[:2], []).append(cost(o))
    for name, part, recorded in where:
        vals = per[(name, part)]
        mean = sum(vals) / len(vals)
        lines.append(f"{name} {part}: rerun mean ITAE {mean:.10g}, recorded {recorded:.10g}, "
                     f"relative difference {abs(mean - recorded) / recorded:.2e}")
    return lines


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dir", type=Path, default=ROOT / "scenarios" / "tuned")
    ap.add_argument("--check", action="store_true")
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args()
    print("| trajectory | part | particles x iterations | evaluations / gain | mean ITAE kept "
          "[m s^2] | hand-set start | per PSO seed | spread | on a bound |")
    print("|---|---|---|---|---|---|---|---|---|")
    for name, part, doc in rows(args.dir):
        t = doc["tuning"]
        dim = len(t["gains_searched"])
        seeds = ", ".join(f"{v:.4g}" for v in t["spread_mean_itae_per_seed"])
        label = "shared outer loop" if part == "outer" else part.upper()
        print(f"| {name} | {label} | {t['particles']} x {t['iterations']} | "
              f"{t['evaluations'] / dim:.1f} x {t['runs_per_evaluation']} runs | "
              f"{t['mean_itae']:.4g} | {t['mean_itae_start']:.4g} | {seeds} | "
              f"{t['spread_cost_pct']:.1f} % | {t['on_bound']} |")
    if args.check:
        print()
        for line in check(args.dir, args.workers):
            print(line)


if __name__ == "__main__":
    main()
