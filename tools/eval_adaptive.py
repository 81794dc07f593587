"""Adaptive (absmc / abfsmc, Plestan et al. 2010) against the fixed PSO gains they start from,
on the same draws: gains used on trajectories they were not tuned for, and under Table 5.3's
disturbance and m, I change.

    python tools/eval_adaptive.py [--offsets 4] [--seed 0] [--json out.json]
        [--adaptive-set gains.absmc.gamma_v=20 ...] [--only held-out,literal]

Experiments (30 s each, the scenarios' own EKF and noise):

* ``held-out <trajectory>``: circle, infinity, spiral, stair with the *square's* tuned gains
  (outer and inner loop, ``scenarios/tuned/square_*.toml``): gains tuned elsewhere;
* ``infinity_disturbed_rejectable``: the study's scaled Table 5.3 (eq 5.4 at 1/4, half the
  m, I change) with the infinity's tuned gains;
* ``infinity_disturbed (literal)``: Table 5.3 as printed (both fixed loops fail there).

Draws: the zero offset plus ``--offsets`` Latin-hypercube offsets (|x|, |y| <= 0.15 m,
|theta| <= 0.3 rad, the study's box), each with its own noise seed, from
``numpy.random.default_rng(--seed)``; the fixed and the adaptive loop run on the same draws.
Per metric: the mean over the draws of each, and the mean paired difference adaptive - fixed
relative to the fixed mean, with a 95 % t-interval. The final gain K/K0 of each channel
(mean over the draws) says where the adaptation went. A run that stopped (tracking error
beyond limits.max_error) has metrics up to its stop: compare the stopped counts before the
means. ``--adaptive-set`` changes the adaptive loops' law (``--set`` syntax); ``--only`` keeps
the experiments whose label contains one of the words.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

import numpy as np
from scipy import stats
from scipy.stats import qmc

from twmr_mj import loop, scenario
from twmr_mj.study.experiments import REJECTABLE_DISTURBANCE

KEYS = ("iae", "reach_iae", "ss_iae", "chattering", "ss_chattering")
SQUARE = ("gains_file.bsmc=tuned/square_bsmc.toml", "gains_file.bfsmc=tuned/square_bfsmc.toml")
EXPERIMENTS: tuple[tuple[str, str, tuple[str, ...]], ...] = (
    *((f"held-out {t} (square's gains)", t, SQUARE)
      for t in ("circle", "infinity", "spiral", "stair")),
    ("infinity_disturbed_rejectable", "infinity_disturbed", REJECTABLE_DISTURBANCE),
    ("infinity_disturbed (literal)", "infinity_disturbed", ()),
)
PAIRS = (("bsmc", "absmc"), ("bfsmc", "abfsmc"))


def run_one(name: str, sets: list[str]) -> tuple[dict[str, float], bool, tuple[float, float]]:
    sc = scenario.load(name, sets)
    p = loop.build(sc)
    result = loop.finish(p, loop.steps(p))
    ad = getattr(p.inner, "adaptation", None)
    ratio = (ad.k_v / ad.k0_v, ad.k_w / ad.k0_w) if ad is not None else (1.0, 1.0)
    return result.metrics, result.completed, ratio


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--offsets", type=int, default=4)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", type=Path)
    ap.add_argument("--adaptive-set", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--only", default="", help="comma-separated words of experiment labels")
    args = ap.parse_args()
    words = [w for w in args.only.split(",") if w]
    rng = np.random.default_rng(args.seed)
    offsets = [(0.0, 0.0, 0.0)]
    if args.offsets:
        u = qmc.LatinHypercube(d=3, seed=rng).random(args.offsets)
        offsets += [tuple(float(x) for x in r) for r in (2 * u - 1) * [0.15, 0.15, 0.3]]
    seeds = [int(s) for s in rng.integers(0, 2**31 - 1, len(offsets))]
    out = []
    t0 = time.perf_counter()
    for label, name, extra in EXPERIMENTS:
        if words and not any(w in label for w in words):
            continue
        for fixed, adaptive in PAIRS:
            res: dict[str, list] = {fixed: [], adaptive: []}
            for (dx, dy, dth), seed in zip(offsets, seeds, strict=True):
                draw = [f"seed={seed}", f"initial_offset.x={dx}", f"initial_offset.y={dy}",
                        f"initial_offset.theta={dth}"]
                for c in (fixed, adaptive):
                    own = args.adaptive_set if c == adaptive else []
                    res[c].append(run_one(name, [*extra, *draw, f"controller={c}", *own]))
            row: dict = {"experiment": label, "fixed": fixed, "adaptive": adaptive,
                         "n": len(offsets),
                         "stopped": {c: sum(not ok for _, ok, _ in res[c]) for c in res},
                         "k_ratio_end": [float(np.mean([r[2][i] for r in res[adaptive]]))
                                         for i in (0, 1)]}
            for k in KEYS:
                f = np.array([m[k] for m, _, _ in res[fixed]], dtype=float)
                a = np.array([m[k] for m, _, _ in res[adaptive]], dtype=float)
                d = a - f
                ok = np.isfinite(d)
                mean_f = float(np.nanmean(f))
                if ok.sum() >= 2:
                    half = float(stats.t.ppf(0.975, ok.sum() - 1) * d[ok].std(ddof=1)
                                 / math.sqrt(ok.sum()))
                else:
                    half = math.nan
                row[k] = {"fixed": mean_f, "adaptive": float(np.nanmean(a)),
                          "diff_pct": 100 * float(d[ok].mean()) / mean_f if ok.any() else math.nan,
                          "ci95_pct": [100 * (float(d[ok].mean()) - half) / mean_f,
                                       100 * (float(d[ok].mean()) + half) / mean_f]}
            out.append(row)
            print(_line(row), flush=True)
    print(f"\n{len(out) * 2 * len(offsets)} runs, {time.perf_counter() - t0:.0f} s")
    print(_table(out))
    if args.json:
        args.json.write_text(json.dumps(out, indent=1) + "\n", encoding="utf-8")


def _line(row: dict) -> str:
    parts = [f"{row['experiment']:40s} {row['adaptive']:6s}"]
    for k in KEYS:
        r = row[k]
        parts.append(f"{k} {r['diff_pct']:+.1f}% [{r['ci95_pct'][0]:+.1f}, "
                     f"{r['ci95_pct'][1]:+.1f}]")
    return "  ".join(parts)


def _table(rows: list[dict]) -> str:
    head = ("| experiment | loop | IAE fixed -> adaptive (diff % [95 % CI]) | reaching IAE | "
            "steady IAE | chattering | steady chattering | stopped (fixed/adaptive) | K/K0 "
            "at the end (v, w) |")
    lines = [head, "|---" * 9 + "|"]
    for r in rows:
        cells = []
        for k in KEYS:
            x = r[k]
            cells.append(f"{x['fixed']:.4g} -> {x['adaptive']:.4g} ({x['diff_pct']:+.1f} % "
                         f"[{x['ci95_pct'][0]:+.1f}, {x['ci95_pct'][1]:+.1f}])")
        s = r["stopped"]
        lines.append(f"| {r['experiment']} | {r['fixed']} / {r['adaptive']} | "
                     + " | ".join(cells) + f" | {s[r['fixed']]}/{s[r['adaptive']]} of {r['n']}"
                     f" | {r['k_ratio_end'][0]:.2f}, {r['k_ratio_end'][1]:.2f} |")
    return "\n".join(lines)


if __name__ == "__main__":
    main()
