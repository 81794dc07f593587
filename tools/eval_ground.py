"""Tracking on unfamiliar ground (issue 16, "Must show"): BSMC, BFSMC and PI on the slip patch,
the ramp, the bump, the payload and the worn wheel, against the same scenario on flat nominal
ground, on the study's paired, seeded protocol.

Protocol (``twmr_mj.study``, /work/shared/DESIGN.md "Comparisons are experiments"): one design
of draws (the zero offset plus a Latin hypercube of initial offsets, each with several pose-noise
seeds, ``study.design.make_design``); every controller runs every draw of every variant and of
its flat baseline (``circle`` for the patch, ramp, bump and payload, ``square`` for the worn
wheel: the ground scenario minus its ``[ground]`` table), behind the same outer loop (the
study's shared protocol: ``scenarios/tuned/<trajectory>_outer.toml``; BSMC and BFSMC their own
tuned inner gains, PI the scenario defaults). Degradation is the paired difference ground -
flat per draw, its mean with a 95 % cluster-bootstrap interval (clusters: the offsets,
``study.stats.cluster_bootstrap``). A failed run (stopped, or saturated more than half the
run: ``study.core.failure``'s first two rules) is counted and left out of the means, never
ranked. The study's third rule (steady-state max error > 5 cm, "lost the path") is reported as
a count (``>5cm``), not a failure here: the ground is crossed inside the steady window, and a
short excursion there is the degradation being measured, not a lost path. Transient and
steady state apart: ``rms``/``max`` over the whole run,
``ss_rms``/``ss_max`` over its second half (the loop's steady window, 15-30 s: the circle
crosses the ground feature at ~6 s, in the transient, and again at ~19 s, in the steady window).

Slip: ``loop.py`` has no slip check (its "kinematic slip" is eq 5.5's disturbance, a velocity
added to the chassis). What flags a slip in the loop today is the EKF's NIS gate: the
odometry's prediction disagreeing with the pose measurement (counts ``ekf_rejected`` and
``ekf_reacquired``). Beside those, this tool flags slip from the run's trace (100 Hz) against
the truth: the wheel odometry on the nominal model (R (dphi_R + dphi_L) / 2, R (dphi_R -
dphi_L) / (2 L)) against the true motion of A; a sample is flagged when the longitudinal slip
speed exceeds ``--slip-v`` (0.05 m/s), the side-slip speed ``--slip-lat`` (0.02 m/s) or the
yaw-rate slip ``--slip-w`` (0.2 rad/s); it reports the flagged seconds and the first and last
flagged times.

    .venv/bin/python tools/eval_ground.py [--offsets 4] [--seeds 2] [--seed 0] [--workers 1]
        [--duration 30] [--json OUT.json]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from concurrent.futures import ProcessPoolExecutor
from typing import Any

import numpy as np

from twmr_mj import loop, scenario
from twmr_mj.params import RobotParams
from twmr_mj.study import core
from twmr_mj.study import experiments as exps
from twmr_mj.study.design import make_design
from twmr_mj.study.stats import cluster_bootstrap
from twmr_mj.tuning.batch import RunOutcome

CONTROLLERS = ("bsmc", "bfsmc", "pi")
VARIANTS = {"ground_slip": "circle", "ground_ramp": "circle", "ground_bump": "circle",
            "ground_payload": "circle", "ground_worn_wheel": "square"}
METRICS = ("rms", "max_error", "ss_rms", "ss_max", "effort", "saturation_time")
TRACE_DT = 0.01


def slip_flags(trace: dict[str, np.ndarray], p: RobotParams, v_tol: float, lat_tol: float,
               w_tol: float) -> dict[str, float]:
    """Flagged samples of the trace: wheel odometry (nominal R, L) against the true motion."""
    t, x, y, th = trace["t"], trace["x"], trace["y"], trace["theta"]
    if t.size < 3:
        return {"slip_s": 0.0, "slip_first": math.nan, "slip_last": math.nan}
    dt = np.diff(t)
    dx, dy = np.diff(x), np.diff(y)
    dth = np.diff(np.unwrap(th))
    mid = np.unwrap(th)[:-1] + dth / 2
    fwd = (dx * np.cos(mid) + dy * np.sin(mid)) / dt
    lat = (-dx * np.sin(mid) + dy * np.cos(mid)) / dt
    dpr, dpl = np.diff(trace["phi_r"]), np.diff(trace["phi_l"])
    v_odo = p.R * (dpr + dpl) / 2 / dt
    w_odo = p.R * (dpr - dpl) / (2 * p.L) / dt
    flag = (np.abs(v_odo - fwd) > v_tol) | (np.abs(lat) > lat_tol) | \
        (np.abs(w_odo - dth / dt) > w_tol)
    ts = t[1:][flag]
    return {"slip_s": float(dt[flag].sum()),
            "slip_first": float(ts[0]) if ts.size else math.nan,
            "slip_last": float(ts[-1]) if ts.size else math.nan}


def run_one(job: tuple[dict[str, Any], tuple[float, float, float]]) -> dict[str, Any]:
    """One run: metrics, counts, failure text (study.core.failure) and the slip flags."""
    data, tol = job
    sc = scenario.from_dict(data, f"<{data['name']} {data['controller']}>")
    r = loop.run(sc, trace_every=TRACE_DT, raise_on_stop=False)
    out = RunOutcome(metrics=dict(r.metrics), completed=r.completed, t_stop=float(r.t_stop),
                     duration=sc.duration, max_error_bound=sc.max_error, reason=r.stop_reason)
    metrics = dict(r.metrics)
    metrics["rms"] = math.sqrt(metrics["mse"]) if math.isfinite(metrics["mse"]) else math.nan
    why = core.failure(out)
    lost = why.startswith("steady-state")  # the study's third rule: counted, not a failure
    return {"metrics": metrics, "counts": dict(r.counts), "failure": "" if lost else why,
            "ss_over": lost,
            **slip_flags(r.trace, sc.nominal_params(), *tol)}


def _bases(name: str, c: str, config: core.StudyConfig) -> dict[str, Any]:
    base, _ = core.base_scenario(exps.get(name), "shared", c, config)
    return base


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--offsets", type=int, default=4, help="drawn offsets besides the zero one")
    ap.add_argument("--seeds", type=int, default=2, help="noise seeds per offset")
    ap.add_argument("--seed", type=int, default=0, help="the design's seed")
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--duration", type=float, default=None)
    ap.add_argument("--only", nargs="*", default=list(VARIANTS), choices=list(VARIANTS))
    ap.add_argument("--slip-v", type=float, default=0.05)
    ap.add_argument("--slip-lat", type=float, default=0.02)
    ap.add_argument("--slip-w", type=float, default=0.2)
    ap.add_argument("--json", metavar="OUT")
    args = ap.parse_args(argv)
    design = make_design(args.offsets, args.seeds, args.seed)
    draws = design.draws()
    overrides = () if args.duration is None else (f"duration={args.duration}",)
    config = core.StudyConfig(experiments=tuple(args.only), overrides=overrides,
                              pareto=False, discretisation=False).validate()
    tol = (args.slip_v, args.slip_lat, args.slip_w)
    names = sorted({*args.only, *(VARIANTS[n] for n in args.only)},
                   key=lambda n: (n.startswith("ground"), n))
    jobs, keys = [], []
    for name in names:
        for c in CONTROLLERS:
            base = _bases(name, c, config)
            for d in draws:
                jobs.append((core._with_draw(base, d), tol))
                keys.append((name, c, d.index))
    print(f"{len(jobs)} runs: {len(names)} scenarios x {len(CONTROLLERS)} controllers x "
          f"{len(draws)} draws ({design.n_offsets} offsets x {design.n_seeds} seeds, design "
          f"seed {args.seed})", file=sys.stderr)
    if args.workers > 1:
        with ProcessPoolExecutor(args.workers) as ex:
            results = list(ex.map(run_one, jobs, chunksize=4))
    else:
        results = [run_one(j) for j in jobs]
    res = dict(zip(keys, results, strict=True))
    clusters = np.array([d.offset_index for d in draws])
    rng = np.random.default_rng(args.seed)
    summary: dict[str, Any] = {}
    for name in names:
        for c in CONTROLLERS:
            runs = [res[(name, c, d.index)] for d in draws]
            ok = [not r["failure"] for r in runs]
            row: dict[str, Any] = {"failed": len(runs) - sum(ok),
                                   "failures": sorted({r["failure"] for r in runs
                                                       if r["failure"]})}
            for m in METRICS:
                vals = np.array([r["metrics"][m] for r in runs])
                row[m] = float(np.mean(vals[ok])) if any(ok) else math.nan
            for k in ("ekf_rejected", "ekf_reacquired", "saturated_steps"):
                row[k] = float(np.mean([r["counts"].get(k, 0) for r in runs]))
            row["slip_s"] = float(np.mean([r["slip_s"] for r in runs]))
            row["ss_over"] = sum(bool(r["ss_over"]) for r in runs)
            firsts = [r["slip_first"] for r in runs if math.isfinite(r["slip_first"])]
            lasts = [r["slip_last"] for r in runs if math.isfinite(r["slip_last"])]
            row["slip_runs"] = len(firsts)
            row["slip_window"] = (min(firsts), max(lasts)) if firsts else None
            if name in VARIANTS:
                flat = [res[(VARIANTS[name], c, d.index)] for d in draws]
                both = np.array([a and not f["failure"] for a, f in zip(ok, flat, strict=True)])
                row["paired"] = int(both.sum())
                for m in ("rms", "max_error", "ss_rms", "ss_max", "effort"):
                    g = np.array([r["metrics"][m] for r in runs])
                    f = np.array([r["metrics"][m] for r in flat])
                    diff = (g - f)[both]
                    ci = cluster_bootstrap(diff, clusters[both], rng) if both.sum() > 1 \
                        else (math.nan, math.nan)
                    row[f"d_{m}"] = (float(diff.mean()) if diff.size else math.nan, *ci)
                    row[f"ratio_{m}"] = float(g[both].mean() / f[both].mean()) \
                        if both.any() and f[both].mean() else math.nan
            summary[f"{name}/{c}"] = row
    versus = _versus_bsmc(res, draws, clusters, [n for n in names if n in VARIANTS], rng)
    _print(summary, names)
    _print_versus(versus)
    if args.json:
        with open(args.json, "w", encoding="utf-8") as fh:
            json.dump({"design": design.as_dict(), "summary": summary, "versus_bsmc": versus,
                       "runs": [{"scenario": k[0], "controller": k[1], "draw": k[2], **v}
                                for k, v in res.items()]}, fh, indent=1, default=float)
    return 0


def _versus_bsmc(res: dict[tuple[str, str, int], dict[str, Any]], draws: list[Any],
                 clusters: np.ndarray, names: list[str], rng: np.random.Generator
                 ) -> dict[str, Any]:
    """Which controller degrades more: per draw, (ground - flat) of BFSMC or PI minus that of
    BSMC, over the draws where all four runs completed; mean and cluster-bootstrap CI."""
    out: dict[str, Any] = {}
    for name in names:
        flat = VARIANTS[name]
        for c in ("bfsmc", "pi"):
            ok = np.array([not any(res[(n, k, d.index)]["failure"] for n in (name, flat)
                                   for k in ("bsmc", c)) for d in draws])
            row: dict[str, Any] = {"pairs": int(ok.sum())}
            for m in ("rms", "ss_rms", "ss_max", "effort"):
                deg = {k: np.array([res[(name, k, d.index)]["metrics"][m]
                                    - res[(flat, k, d.index)]["metrics"][m] for d in draws])
                       for k in ("bsmc", c)}
                diff = (deg[c] - deg["bsmc"])[ok]
                ci = cluster_bootstrap(diff, clusters[ok], rng) if ok.sum() > 1 \
                    else (math.nan, math.nan)
                row[m] = (float(diff.mean()) if diff.size else math.nan, *ci)
            out[f"{name}/{c}"] = row
    return out


def _print_versus(versus: dict[str, Any]) -> None:
    print("\ndegradation against BSMC's, paired ((ground - flat) of the controller minus BSMC's; "
          "< 0: degrades less than BSMC; errors in mm)")
    for key, r in versus.items():
        cells = []
        for m in ("rms", "ss_rms", "ss_max"):
            d, lo, hi = r[m]
            cells.append(f"{m} {1e3 * d:+.2f} [{1e3 * lo:+.2f}, {1e3 * hi:+.2f}]")
        d, lo, hi = r["effort"]
        cells.append(f"effort {d:+.2f} [{lo:+.2f}, {hi:+.2f}]")
        print(f"{key:<26} pairs {r['pairs']}: " + "; ".join(cells))


def _print(summary: dict[str, Any], names: list[str]) -> None:
    head = (f"{'scenario/controller':<26}{'fail':>5}{'rms mm':>9}{'max mm':>9}{'ss_rms':>9}"
            f"{'ss_max':>9}{'>5cm':>5}{'effort':>9}{'sat s':>7}{'slip s':>8}{'gate rej':>9}"
            f"{'reacq':>7}")
    print(head)
    for name in names:
        for c in CONTROLLERS:
            r = summary[f"{name}/{c}"]
            print(f"{name + '/' + c:<26}{r['failed']:>5}{1e3 * r['rms']:>9.2f}"
                  f"{1e3 * r['max_error']:>9.1f}{1e3 * r['ss_rms']:>9.2f}"
                  f"{1e3 * r['ss_max']:>9.1f}{r['ss_over']:>5}{r['effort']:>9.2f}"
                  f"{r['saturation_time']:>7.2f}"
                  f"{r['slip_s']:>8.2f}{r['ekf_rejected']:>9.1f}{r['ekf_reacquired']:>7.1f}")
    print("\ndegradation, ground - flat, paired (mean [95 % cluster-bootstrap CI]), "
          "errors in mm; ratio = ground / flat")
    for name in names:
        if not name.startswith("ground"):
            continue
        for c in CONTROLLERS:
            r = summary[f"{name}/{c}"]
            cells = []
            for m in ("rms", "max_error", "ss_rms", "ss_max"):
                d, lo, hi = r[f"d_{m}"]
                cells.append(f"{m} {1e3 * d:+.2f} [{1e3 * lo:+.2f}, {1e3 * hi:+.2f}] "
                             f"x{r[f'ratio_{m}']:.2f}")
            d, lo, hi = r["d_effort"]
            cells.append(f"effort {d:+.2f} [{lo:+.2f}, {hi:+.2f}]")
            win = r["slip_window"]
            slip = f"slip in {r['slip_runs']} runs, {win[0]:.2f}-{win[1]:.2f} s" if win else \
                "no slip flagged"
            print(f"{name + '/' + c:<26} pairs {r['paired']}: " + "; ".join(cells)
                  + f"; {slip}")


if __name__ == "__main__":
    sys.exit(main())
