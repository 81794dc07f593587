"""Cost of the closed loop with the onboard sensors and the fused estimator (issue 16), as a
CPU-time ratio to bare ``mj_step`` on the same model, measured in one process and one run.

Measured (``time.process_time``), for the arena scene:

* bare: ``mj_step`` of the arena model, n steps, nothing else;
* lidar alone: one ``Lidar.scan`` (360 rays, ``mj_multiRay``) per call;
* the fused update alone: one ``FusedEKF.correct`` (36 of the 360 rays, map ray casting);
* closed loop, pose EKF (the thesis's estimator, in the arena);
* closed loop, fused (encoders every step, IMU at 200 Hz, lidar at 10 Hz).

Each closed loop is one ``loop.run`` of the scenario; its cost per control step is divided
by the bare ``mj_step`` cost per physics step (control_dt = physics_dt here).

    python tools/bench_sensors.py [--duration 20] [--rays 360] [--lidar-rate 10]
"""

from __future__ import annotations

import argparse
import sys
import time

import mujoco
import numpy as np


def main(argv: list[str] | None = None) -> int:
    from twmr_mj import loop, scenario
    from twmr_mj.localisation.onboard import Onboard
    from twmr_mj.plant import MODEL_DIR, Plant

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--duration", type=float, default=20.0)
    ap.add_argument("--rays", type=int, default=360)
    ap.add_argument("--lidar-rate", type=float, default=10.0)
    ap.add_argument("--trajectory", default="circle")
    args = ap.parse_args(argv)
    sets = [f"duration={args.duration}", f"sensors.lidar.rays={args.rays}",
            f"sensors.lidar.rate={args.lidar_rate}"]
    sc = scenario.load(f"arena_{args.trajectory}", sets)
    n = round(args.duration / sc.physics_dt)
    plant = Plant(sc.plant_params(), MODEL_DIR / "arena.xml")
    plant.reset(1.0, 0.0, 1.57)
    t0 = time.process_time()
    mujoco.mj_step(plant.model, plant.data, n)
    bare = (time.process_time() - t0) / n
    onboard = Onboard(plant.model, plant.data, sc.nominal_params(), sc.control_dt,
                      sc.robot_sensors, sc.fused, 0, plant.pose(), plant.wheel_angles())
    rng = np.random.default_rng(0)
    reps = 300
    t0 = time.process_time()
    for _ in range(reps):
        scan = onboard.lidar.scan(plant.data, rng)
    t_scan = (time.process_time() - t0) / reps
    t0 = time.process_time()
    for _ in range(reps):
        onboard.ekf.correct(scan)
    t_corr = (time.process_time() - t0) / reps
    t0 = time.process_time()
    for _ in range(reps * 10):
        onboard.ekf.predict(10, 12, 0.01)
    t_pred = (time.process_time() - t0) / (reps * 10)
    out = {}
    for name, extra in (("pose EKF", ["estimator=ekf"]), ("fused", [])):
        s = scenario.load(f"arena_{args.trajectory}", [*sets, *extra])
        t0 = time.process_time()
        loop.run(s)
        out[name] = (time.process_time() - t0) / round(s.duration / s.control_dt)
    steps_per_scan = round(1.0 / (sc.robot_sensors["lidar"]["rate"] * sc.control_dt))
    print(f"arena, {args.rays} rays at {args.lidar_rate:g} Hz ({steps_per_scan} control steps "
          f"per scan), {args.duration:g} s of {args.trajectory}; CPU time")
    print(f"bare mj_step                    {1e6 * bare:8.2f} us / step   1.00x")
    print(f"lidar scan (mj_multiRay)        {1e6 * t_scan:8.1f} us / scan   "
          f"{t_scan / steps_per_scan / bare:.2f}x per step at this rate")
    print(f"fused correction (map casting)  {1e6 * t_corr:8.1f} us / scan   "
          f"{t_corr / steps_per_scan / bare:.2f}x per step at this rate")
    print(f"fused prediction                {1e6 * t_pred:8.1f} us / IMU sample")
    for name, per in out.items():
        print(f"closed loop, {name:18s} {1e6 * per:8.2f} us / step  {per / bare:5.2f}x")
    print(f"fused / pose-EKF closed loop: {out['fused'] / out['pose EKF']:.2f}x")
    return 0


if __name__ == "__main__":
    sys.exit(main())
