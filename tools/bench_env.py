"""Benchmark: ``twmr_mj/Tracking-v0`` steps per second against the plain closed loop, measured
in the same run (ratios; interleaved repeats, best kept).

    python tools/bench_env.py [--scenario spiral] [--duration 10] [--repeats 3]
    python tools/bench_env.py --vector 4 16 64 [--duration 5]

With ``--vector N ...`` instead: the native vector environment (``twmr_mj.envs.vector``,
N robots on one mujoco.batch.Batch, gains mode, BSMC, action every 10 ms, zero action) against
N single environments stepped one after the other on the same seeds, in CPU time
(``time.process_time``) in the same run: env steps per CPU second and their ratio.

Rows: ``loop.run`` (the closed loop, BFSMC + EKF); the env in residual mode with a zero action
at action_dt = 10 ms and 1 ms (the agent every control step), with a linear policy's numpy
arithmetic per step (what tools/train_policy.py runs); and gymnasium's SyncVectorEnv of 4.
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable

import gymnasium as gym
import numpy as np

import twmr_mj.envs
from twmr_mj import loop, scenario
from twmr_mj.envs.tracking import TrackingEnv
from twmr_mj.envs.vector import TrackingVectorEnv


def _runners(singles: list[TrackingEnv], vec: TrackingVectorEnv
             ) -> tuple[Callable[[], int], Callable[[], int]]:
    """One episode of each single env in turn, and one of the vector env: env steps."""
    n = vec.num_envs
    a1, an = np.zeros(5), np.zeros((n, 5))

    def run_singles() -> int:
        steps = 0
        for i, e in enumerate(singles):
            e.reset(seed=i)
            while True:
                _, _, t, tr, _ = e.step(a1)
                steps += 1
                if t or tr:
                    break
        return steps

    def run_vector() -> int:
        vec.reset(seed=0)
        steps = 0
        done = np.zeros(n, dtype=bool)
        while not done.all():
            _, _, t, tr, _ = vec.step(an)
            steps += int((~done).sum())
            done |= t | tr
        return steps

    return run_singles, run_vector


def vector_rows(name: str, duration: float, sizes: list[int], repeats: int) -> None:
    """N single environments against the native vector form, CPU time, best of repeats."""
    kw = {"action": "gains", "controller": "bsmc", "duration": duration, "action_dt": 0.01}
    print(f"{name}, gains mode, bsmc, {duration:g} s episodes, agent every 10 ms; CPU time")
    print(f"{'N':>5s} {'N single envs [steps/s]':>24s} {'vector env [steps/s]':>21s} "
          f"{'ratio':>6s}")
    for n in sizes:
        singles = [TrackingEnv(name, **kw) for _ in range(n)]
        vec = TrackingVectorEnv(n, name, **kw)
        run_singles, run_vector = _runners(singles, vec)
        an = np.zeros((n, 5))
        best = {"s": float("inf"), "v": float("inf")}
        counts = {}
        vec.reset(seed=0)  # compile / warm up outside the timing
        vec.step(an)
        for _ in range(repeats):
            for key, fn in (("s", run_singles), ("v", run_vector)):
                t0 = time.process_time()
                counts[key] = fn()
                best[key] = min(best[key], time.process_time() - t0)
        assert counts["s"] == counts["v"], counts
        rs, rv = counts["s"] / best["s"], counts["v"] / best["v"]
        print(f"{n:>5d} {rs:>24.0f} {rv:>21.0f} {rv / rs:>6.2f}")


def _episode(env: gym.Env, policy: Callable[[np.ndarray], np.ndarray]) -> int:
    obs, _ = env.reset(seed=0)
    n = 0
    while True:
        obs, _, term, trunc, _ = env.step(policy(obs))
        n += 1
        if term or trunc:
            return n


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--scenario", default="spiral")
    ap.add_argument("--duration", type=float, default=10.0)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--vector", type=int, nargs="+", metavar="N",
                    help="the native vector env of N robots against N single envs")
    args = ap.parse_args()
    if args.vector:
        vector_rows(args.scenario, args.duration, args.vector, args.repeats)
        return
    sets = [f"duration={args.duration}", "limits.max_error=0.5"]
    sc = scenario.load(args.scenario, sets)
    n_ctrl = round(sc.duration / sc.control_dt)
    zero = np.zeros(2, dtype=np.float32)
    w = np.random.default_rng(0).normal(0, 0.01, (2, 15))

    def linear(obs: np.ndarray) -> np.ndarray:
        return np.tanh(w @ obs)

    env10 = TrackingEnv(args.scenario, duration=args.duration, action_dt=0.01)
    env1 = TrackingEnv(args.scenario, duration=args.duration, action_dt=0.001)
    vec = gym.make_vec(twmr_mj.envs.ENV_ID, num_envs=4, vectorization_mode="sync",
                       scenario=args.scenario, duration=args.duration)

    def vec_run() -> int:
        vec.reset(seed=0)
        a = np.zeros((4, 2), np.float32)
        n = round(sc.duration / 0.01)
        for _ in range(n):
            vec.step(a)
        return 4 * n

    cases: dict[str, Callable[[], int]] = {
        "loop.run (closed loop)": lambda: (loop.run(sc), 0)[1],
        "env, 10 ms, zero action": lambda: _episode(env10, lambda o: zero),
        "env, 10 ms, linear policy": lambda: _episode(env10, linear),
        "env, 1 ms, zero action": lambda: _episode(env1, lambda o: zero),
        "env, 1 ms, linear policy": lambda: _episode(env1, linear),
        "SyncVectorEnv x4, 10 ms": vec_run,
    }
    best = dict.fromkeys(cases, float("inf"))
    steps = dict.fromkeys(cases, 0)
    for _ in range(args.repeats):
        for name, fn in cases.items():
            t0 = time.perf_counter()
            steps[name] = fn()
            best[name] = min(best[name], time.perf_counter() - t0)
    base = n_ctrl / best["loop.run (closed loop)"]
    print(f"{sc.name}, {sc.controller} + {sc.estimator}, {sc.duration:g} s at "
          f"{1 / sc.control_dt:g} Hz ({n_ctrl} control steps per run)")
    print(f"{'':28s} {'control steps/s':>16s} {'ratio to loop':>14s} {'env steps/s':>12s}")
    for name in cases:
        ctrl = (4 * n_ctrl if name.startswith("Sync") else n_ctrl) / best[name]
        env_steps = "" if name.startswith("loop") else f"{steps[name] / best[name]:12.0f}"
        print(f"{name:28s} {ctrl:16.0f} {ctrl / base:14.2f} {env_steps}")
    vec.close()


if __name__ == "__main__":
    main()
