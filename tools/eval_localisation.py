"""Localisation over 60 s on each thesis trajectory in the arena (issue 16's "must show").

For every trajectory (scenarios/arena_<name>.toml: BFSMC, 60 s) three estimators drive the
closed loop, each on the same seeds:

* ``fused``: encoders + gyro predict, the lidar corrects against the map (no pose sensor);
* ``odometry``: the same filter with every scan refused (``fused.min_beams`` = 10^6,
  ``fused.reacquire_after`` = 0): dead reckoning on encoder counts + gyro;
* ``pose EKF``: the thesis's EKF on a motion-capture pose (100 Hz, 2 mm / 2 mrad noise).

Reported per trajectory and estimator: the localisation error |(x_hat, y_hat) - (x, y)| as RMS
and maximum over the run (mean over seeds of each), the tracking IAE, and for ``fused`` the
position NEES e^T P_pos^-1 e averaged over the seeds at every 0.1 s sample against the
two-sided 95 % bounds chi2(2 N) / N (the fraction of samples inside and the mean), plus the
counters (scans rejected, beams gated, re-initialisations, slip flags).

    python tools/eval_localisation.py                 # 10 seeds fused, 3 for the baselines
    python tools/eval_localisation.py --seeds 4 --base-seeds 2 --json out.json
"""

from __future__ import annotations

import argparse
import concurrent.futures as cf
import json
import math
import sys
from typing import Any

import numpy as np
from scipy.stats import chi2

TRAJ = ("circle", "infinity", "spiral", "square", "stair")
MODES: dict[str, list[str]] = {
    "fused": [],
    "odometry": ["fused.min_beams=1000000", "fused.reacquire_after=0"],
    "pose EKF": ["estimator=ekf"],
}


def one(job: tuple[str, str, int, float]) -> dict[str, Any]:
    """One run: errors, NEES samples and counts."""
    from twmr_mj import loop, scenario

    traj, mode, seed, duration = job
    sc = scenario.load(f"arena_{traj}", [*MODES[mode], f"seed={seed}",
                                         f"duration={duration}"])
    res = loop.run(sc, trace_every=0.1, raise_on_stop=False)
    tr = res.trace
    ex, ey = tr["x_hat"] - tr["x"], tr["y_hat"] - tr["y"]
    err = np.hypot(ex, ey)
    pxx, pxy, pyy = tr["p_xx"], tr["p_xy"], tr["p_yy"]
    det = pxx * pyy - pxy * pxy
    nees = (pyy * ex * ex - 2 * pxy * ex * ey + pxx * ey * ey) / det
    return {"traj": traj, "mode": mode, "seed": seed, "completed": res.completed,
            "rms": float(np.sqrt(np.mean(err ** 2))), "max": float(err.max()),
            "iae": res.metrics.get("iae", math.nan), "nees": nees[1:].tolist(),
            "counts": res.counts}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, default=10, help="seeds of the fused runs")
    ap.add_argument("--base-seeds", type=int, default=3, help="seeds of the two baselines")
    ap.add_argument("--duration", type=float, default=60.0)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--json", help="write every run's numbers here")
    args = ap.parse_args(argv)
    jobs = [(t, m, s, args.duration) for t in TRAJ for m in MODES
            for s in range(args.seeds if m == "fused" else args.base_seeds)]
    with cf.ProcessPoolExecutor(args.workers) as ex:
        runs = list(ex.map(one, jobs))
    print(f"localisation error over {args.duration:g} s, BFSMC in the arena "
          f"(fused: {args.seeds} seeds, baselines: {args.base_seeds})")
    print(f"{'trajectory':10s} {'estimator':9s} {'RMS [mm]':>9s} {'max [mm]':>9s} "
          f"{'IAE':>8s}  notes")
    for t in TRAJ:
        for m in MODES:
            rs = [r for r in runs if r["traj"] == t and r["mode"] == m]
            note = "" if all(r["completed"] for r in rs) else "STOPPED RUNS"
            if m == "fused":
                n = len(rs)
                samples = min(len(r["nees"]) for r in rs)
                anees = np.mean([r["nees"][:samples] for r in rs], axis=0)
                lo, hi = chi2.ppf([0.025, 0.975], 2 * n) / n
                inside = float(np.mean((anees >= lo) & (anees <= hi)))
                c = {k: sum(r["counts"].get(k, 0) for r in rs) for k in
                     ("lidar_scans", "lidar_rejected_scans", "lidar_beams_used",
                      "lidar_beams_gated", "fused_reinit", "slip_samples", "slip_events")}
                beams = c["lidar_beams_used"] + c["lidar_beams_gated"]
                note += (f"NEES mean {anees.mean():.2f} in [{lo:.2f}, {hi:.2f}] "
                         f"{100 * inside:.0f} % of samples; scans rejected "
                         f"{c['lidar_rejected_scans']}/{c['lidar_scans']}, beams gated "
                         f"{c['lidar_beams_gated']}/{beams}"
                         f", reinit {c['fused_reinit']}, slip events {c['slip_events']}")
            print(f"{t:10s} {m:9s} {1e3 * np.mean([r['rms'] for r in rs]):9.2f} "
                  f"{1e3 * np.mean([r['max'] for r in rs]):9.2f} "
                  f"{np.mean([r['iae'] for r in rs]):8.4f}  {note}")
    if args.json:
        with open(args.json, "w", encoding="utf-8") as f:
            json.dump(runs, f)
    return 0


if __name__ == "__main__":
    sys.exit(main())
