"""Benchmark: ``twmr_mj/Tracking-v0`` steps per second against the plain closed loop, measured
in the same run (ratios; interleaved repeats, best kept).

    python tools/bench_env.py [--scenario spiral] [--duration 10] [--repeats 3]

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
    args = ap.parse_args()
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
