"""Tracking with each caster (issue 19): BSMC and BFSMC on the circle and the square, on the
frictionless ball and on the swivel caster, the same scenario otherwise (its seed, noise, EKF,
gains). Prints one row per run and the swivel's change against the ball.

    .venv/bin/python tools/caster_tracking.py [--duration 30] [--json]

The same runs one at a time: ``twmr-mj scenario circle --controller bsmc --set
caster.kind='"swivel"'``.
"""

from __future__ import annotations

import argparse
import json

from twmr_mj import loop, scenario

METRICS = ("iae", "itae", "ss_rms", "ss_max", "max_error", "heading_iae", "effort",
           "saturation_time")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=None, help="run length [s] (default: "
                                                                  "the scenario's)")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    rows = []
    for name in ("circle", "square"):
        for controller in ("bsmc", "bfsmc"):
            for kind in ("ball", "swivel"):
                sets = [f'controller="{controller}"', f'caster.kind="{kind}"']
                if args.duration is not None:
                    sets.append(f"duration={args.duration}")
                r = loop.run(scenario.load(name, sets))
                rows.append({"scenario": name, "controller": controller, "caster": kind,
                             "completed": r.completed, "warnings": r.counts["mujoco_warnings"],
                             **{m: r.metrics[m] for m in METRICS}})
    if args.json:
        print(json.dumps(rows, indent=2))
        return
    head = f"{'scenario':<8} {'ctrl':<6} {'caster':<7}" + "".join(f" {m:>15}" for m in METRICS)
    print(head)
    for r in rows:
        print(f"{r['scenario']:<8} {r['controller']:<6} {r['caster']:<7}"
              + "".join(f" {r[m]:>15.5g}" for m in METRICS)
              + ("" if r["completed"] and not r["warnings"] else "  (stopped or warnings)"))
    print("\nswivel / ball")
    for ball, swivel in zip(rows[::2], rows[1::2], strict=True):
        print(f"{ball['scenario']:<8} {ball['controller']:<6} {'ratio':<7}"
              + "".join(f" {swivel[m] / ball[m] if ball[m] else float('nan'):>15.4f}"
                        for m in METRICS))


if __name__ == "__main__":
    main()
