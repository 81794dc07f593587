"""Robot-steps per second: the lockstep engine against bare Batch.step and bare mj_step.

For nsim = 1, 32, 128, 512 (one thread unless --nthread), runs the circle scenario (BFSMC + EKF,
the default closed loop) on ``twmr_mj.lockstep.run_batch`` with one chunk of nsim runs, and
times ``Batch.step`` alone on the same model (no Python control) and a bare single-model
``mujoco.mj_step`` loop. Prints simulated robot-steps per second and the cost per robot-step
relative to bare mj_step (issue 11's target: <= 1.3 at nsim >= 128 on one core).

    .venv/bin/python tools/bench_batch.py [--duration 2] [--nthread 1] [--nsim 1 32 128 512]
"""

from __future__ import annotations

import argparse
import time

import mujoco
from mujoco.batch import Batch

from twmr_mj import scenario
from twmr_mj.lockstep import run_batch
from twmr_mj.plant import Plant


def bare_mj_step(steps: int) -> float:
    """Seconds per mj_step on one MjData (robot driven at a constant voltage)."""
    plant = Plant()
    plant.data.ctrl[:] = (6.0, 5.0)
    mujoco.mj_step(plant.model, plant.data, 100)
    t0 = time.perf_counter()
    for _ in range(steps // 100):
        mujoco.mj_step(plant.model, plant.data, 100)
    return (time.perf_counter() - t0) / (steps // 100 * 100)


def bare_batch_step(nsim: int, steps: int, nthread: int) -> float:
    """Seconds per robot-step of Batch.step(nstep=1) called once per step (no control)."""
    plant = Plant()
    b = Batch(plant.model, nsim, nthread, persistent=True)
    b.bind("qpos")[:] = plant.data.qpos
    b.bind("ctrl")[:] = (6.0, 5.0)
    b.forward()
    t0 = time.perf_counter()
    for _ in range(steps):
        b.step(nstep=1)
    return (time.perf_counter() - t0) / (steps * nsim)


def engine(nsim: int, duration: float, nthread: int) -> float:
    """Seconds per robot-step of the closed loop on the lockstep engine."""
    scs = [scenario.load("circle", [f"duration={duration}", f"seed={i}"]) for i in range(nsim)]
    run_batch(scs[:1], nsim=1)  # warm the per-process caches (compiled model, fuzzy table)
    t0 = time.perf_counter()
    run_batch(scs, nthread=nthread, nsim=nsim)
    wall = time.perf_counter() - t0
    return wall / (nsim * round(duration / scs[0].control_dt))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=2.0, help="simulated seconds per run")
    ap.add_argument("--nthread", type=int, default=1)
    ap.add_argument("--nsim", type=int, nargs="+", default=[1, 32, 128, 512])
    args = ap.parse_args()
    steps = round(args.duration / 0.001)
    mj = bare_mj_step(20_000)
    print(f"bare mj_step: {mj * 1e6:.2f} us/step = {1 / mj:,.0f} robot-steps/s "
          f"(nthread = {args.nthread}, {args.duration} s runs of the circle, BFSMC + EKF)")
    print(f"{'nsim':>5} {'engine steps/s':>15} {'Batch.step steps/s':>19} {'engine/Batch':>13} "
          f"{'engine cost / mj_step':>22} {'Batch.step cost / mj_step':>26}")
    for n in args.nsim:
        bs = bare_batch_step(n, max(200, steps // 4), args.nthread)
        en = engine(n, args.duration, args.nthread)
        print(f"{n:>5} {1 / en:>15,.0f} {1 / bs:>19,.0f} {en / bs:>13.2f} {en / mj:>22.2f} "
              f"{bs / mj:>26.2f}")


if __name__ == "__main__":
    main()
