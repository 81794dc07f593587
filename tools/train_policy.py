"""Train a gain-scheduling policy in ``twmr_mj/Tracking-v0`` with a numpy cross-entropy method,
then evaluate it beside the fixed-gain controllers on trajectories it did not train on.

    python tools/train_policy.py --out policy.json            # train (a few CPU minutes), evaluate
    python tools/train_policy.py --policy policy.json --eval-only

**Policy** (linear in features, tanh-squashed, ``gains`` action mode on BFSMC): with the
observation o (``twmr_mj.envs.tracking``)::

    phi = [1, |x_e| / 0.05 m, |y_e| / 0.05 m, |theta_e| / 0.1 rad, y_2 / 0.2 m]  (clipped to +-3)
    a   = tanh(W phi),  W: 5 x 5                        (a = 0: the scenario's tuned gains)

so each of k1, k2, k3, k_u_v, k_u_w is the tuned gain times gain_range^a, scheduled on the
size of the errors and on the reference's turn ahead (y_2: the lateral position of the
reference 0.4 s ahead in the robot frame). W = 0 is exactly the tuned BFSMC.

**Training** (CEM, every draw from ``numpy.random.default_rng(seed)``): a Gaussian over W,
mean 0, std ``--sigma``; each generation samples ``--population`` W, scores each by the sum
of episode returns on the training trajectories (each from 2 initial offsets, the same for
every candidate of a generation), keeps the best ``--elite``, refits mean and std (std floor
0.02), and keeps the best mean seen (scored on the same draws). The return is the env's reward
(-(IAE + 1e-3 effort + chatter_weight TV) / T_a), so CEM minimises the IAE with a small
effort charge (and, with ``--chatter-weight``, a charge on the torques' total variation).

**Evaluation**: the held-out trajectories at their full duration, from the zero offset and
``--eval-offsets`` Latin-hypercube offsets (|x|, |y| <= 0.1 m, |theta| <= 0.2 rad), each with
its own noise seed; the same draws for BSMC, BFSMC (fixed, tuned gains), the adaptive ABSMC
and ABFSMC, and the learned policy. Each row: mean IAE, reaching IAE, steady-state IAE,
chattering, effort over the draws, and the runs that stopped.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.stats import qmc

from twmr_mj.envs.tracking import TrackingEnv

N_FEATURES = 5
N_GAINS = 5
TRAIN = ("circle", "square")
HELD_OUT = ("spiral", "infinity", "stair")
KEYS = ("iae", "reach_iae", "ss_iae", "chattering", "effort")


def features(obs: np.ndarray) -> np.ndarray:
    """phi of the module docstring (lookahead point 2 is obs[8])."""
    phi = np.array([1.0, abs(obs[0]) / 0.05, abs(obs[1]) / 0.05, abs(obs[2]) / 0.1,
                    obs[8] / 0.2])
    return np.clip(phi, -3.0, 3.0)


def policy(w: np.ndarray) -> Callable[[np.ndarray], np.ndarray]:
    """a = tanh(W phi(o))."""
    def act(obs: np.ndarray) -> np.ndarray:
        return np.tanh(w @ features(obs))
    return act


@dataclass(frozen=True)
class Draw:
    offset: tuple[float, float, float]
    noise_seed: int


def episode(env: TrackingEnv, act: Callable[[np.ndarray], np.ndarray], draw: Draw
            ) -> tuple[float, dict[str, float], bool]:
    """(return, metrics, completed) of one run from ``draw``."""
    obs, _ = env.reset(seed=0, options={"initial_offset": list(draw.offset),
                                        "noise_seed": draw.noise_seed})
    total = 0.0
    while True:
        obs, r, term, trunc, info = env.step(act(obs))
        total += r
        if term or trunc:
            return total, info["metrics"], not term


def make_env(trajectory: str, controller: str, action: str, duration: float | None,
             gain_range: float, chatter_weight: float = 0.0) -> TrackingEnv:
    return TrackingEnv(trajectory, action=action, controller=controller, duration=duration,
                       max_error=0.5, gain_range=gain_range, action_dt=0.01,
                       chatter_weight=chatter_weight)


def draws(n: int, rng: np.random.Generator, scale: Sequence[float]) -> list[Draw]:
    """The zero offset and n Latin-hypercube offsets in +-scale, each with a noise seed."""
    out = [Draw((0.0, 0.0, 0.0), int(rng.integers(2**31 - 1)))]
    if n:
        u = qmc.LatinHypercube(d=3, seed=rng).random(n)
        for row in (2 * u - 1) * np.asarray(scale):
            out.append(Draw((float(row[0]), float(row[1]), float(row[2])),
                            int(rng.integers(2**31 - 1))))
    return out


def train(args: argparse.Namespace) -> tuple[np.ndarray, dict[str, float]]:
    rng = np.random.default_rng(args.seed)
    envs = [make_env(t, "bfsmc", "gains", args.train_duration, args.gain_range,
                     args.chatter_weight) for t in TRAIN]
    mean = np.zeros((N_GAINS, N_FEATURES))
    std = np.full_like(mean, args.sigma)
    best_w, best_score = mean.copy(), -math.inf
    runs = 0
    t0 = time.perf_counter()

    def score(w: np.ndarray, gen_draws: list[Draw]) -> float:
        nonlocal runs
        total = 0.0
        for env in envs:
            for d in gen_draws:
                total += episode(env, policy(w), d)[0]
                runs += 1
        return total

    for g in range(args.generations):
        gen_draws = draws(1, rng, (0.1, 0.1, 0.2))
        cands = mean + std * rng.standard_normal((args.population, *mean.shape))
        scores = np.array([score(w, gen_draws) for w in cands])
        m_score = score(mean, gen_draws)
        zero_score = score(np.zeros_like(mean), gen_draws)
        if m_score - zero_score > best_score:  # improvement over the tuned gains, same draws
            best_score, best_w = m_score - zero_score, mean.copy()
        elite = cands[np.argsort(scores)[-args.elite:]]
        mean = elite.mean(axis=0)
        std = np.maximum(elite.std(axis=0), 0.02)
        print(f"gen {g:2d}: best {scores.max():9.2f} mean-policy {m_score:9.2f} tuned "
              f"{zero_score:9.2f}  (runs {runs}, {time.perf_counter() - t0:5.0f} s)",
              flush=True)
    budget = {"runs": runs, "wall_s": time.perf_counter() - t0,
              "chatter_weight": args.chatter_weight,
              "train_duration_s": args.train_duration, "generations": args.generations,
              "population": args.population}
    return best_w, budget


def evaluate(w: np.ndarray, args: argparse.Namespace) -> list[dict]:
    rng = np.random.default_rng(args.seed + 1000)
    ds = draws(args.eval_offsets, rng, (0.1, 0.1, 0.2))
    rows = []
    for traj in HELD_OUT:
        entries: list[tuple[str, str, str, Callable[[np.ndarray], np.ndarray]]] = [
            ("bsmc", "bsmc", "residual", lambda o: np.zeros(2)),
            ("bfsmc", "bfsmc", "residual", lambda o: np.zeros(2)),
            ("absmc", "absmc", "residual", lambda o: np.zeros(2)),
            ("abfsmc", "abfsmc", "residual", lambda o: np.zeros(2)),
            ("learned (bfsmc gains)", "bfsmc", "gains", policy(w)),
        ]
        for label, controller, action, act in entries:
            env = make_env(traj, controller, action, None, args.gain_range)
            ms, stopped = [], 0
            for d in ds:
                _, m, ok = episode(env, act, d)
                stopped += not ok
                ms.append([m[k] for k in KEYS])
            arr = np.array(ms)
            rows.append({"trajectory": traj, "controller": label, "n": len(ds),
                         "stopped": stopped,
                         **{k: float(np.nanmean(arr[:, i])) for i, k in enumerate(KEYS)}})
            print(f"{traj:9s} {label:22s} " + " ".join(f"{rows[-1][k]:9.4g}" for k in KEYS)
                  + f"  stopped {stopped}/{len(ds)}", flush=True)
    return rows


def table(rows: list[dict]) -> str:
    head = "| trajectory | controller | IAE [m s] | reaching IAE | steady IAE | chattering " \
           "[N m/s] | effort [N^2 m^2 s] | stopped |"
    lines = [head, "|---" * 8 + "|"]
    for r in rows:
        lines.append(f"| {r['trajectory']} | {r['controller']} | {r['iae']:.4g} | "
                     f"{r['reach_iae']:.4g} | {r['ss_iae']:.4g} | {r['chattering']:.4g} | "
                     f"{r['effort']:.4g} | {r['stopped']}/{r['n']} |")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--out", type=Path, default=Path("policy.json"))
    ap.add_argument("--policy", type=Path, help="evaluate this policy (with --eval-only)")
    ap.add_argument("--eval-only", action="store_true")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--generations", type=int, default=8)
    ap.add_argument("--population", type=int, default=12)
    ap.add_argument("--elite", type=int, default=3)
    ap.add_argument("--sigma", type=float, default=0.3)
    ap.add_argument("--gain-range", type=float, default=4.0)
    ap.add_argument("--train-duration", type=float, default=8.0)
    ap.add_argument("--eval-offsets", type=int, default=4)
    ap.add_argument("--chatter-weight", type=float, default=0.0,
                    help="the env's chatter_weight in training (evaluation: the metrics)")
    args = ap.parse_args()
    if args.eval_only:
        if args.policy is None:
            ap.error("--eval-only needs --policy FILE")
        doc = json.loads(args.policy.read_text(encoding="utf-8"))
        w, budget = np.array(doc["W"]), doc["budget"]
    else:
        w, budget = train(args)
    rows = evaluate(w, args)
    print(f"\ntraining budget: {budget}\n")
    print(table(rows))
    if not args.eval_only:
        args.out.write_text(json.dumps({"W": w.tolist(), "budget": budget, "features":
                                        "[1, |x_e|/0.05, |y_e|/0.05, |theta_e|/0.1, y_2/0.2]",
                                        "gain_range": args.gain_range, "train": TRAIN,
                                        "evaluation": rows}, indent=1) + "\n",
                            encoding="utf-8")


if __name__ == "__main__":
    main()
