"""The native vector environment (``twmr_mj.envs.vector``) against N single environments with
the same seeds and actions: observations, rewards, terminations, truncations, infos."""

from __future__ import annotations

import numpy as np
import pytest

from twmr_mj.envs.tracking import TrackingEnv
from twmr_mj.envs.vector import TrackingVectorEnv

KW = {"action": "gains", "controller": "bsmc", "duration": 0.6, "action_dt": 0.02,
      "random_offset": (0.1, 0.1, 0.2)}


def _singles(n: int, seed: int, **kw: object) -> tuple[list[TrackingEnv], list[np.ndarray]]:
    envs = [TrackingEnv("circle", **{**KW, **kw}) for _ in range(n)]  # type: ignore[arg-type]
    return envs, [e.reset(seed=seed + i)[0] for i, e in enumerate(envs)]


def _run_both(n: int, seed: int, steps: int, **kw: object) -> tuple[int, int]:
    """Both forms on the same seeds and actions; returns (terminated, truncated) counts."""
    envs, obs = _singles(n, seed, **kw)
    vec = TrackingVectorEnv(n, "circle", **{**KW, **kw})  # type: ignore[arg-type]
    vobs, _ = vec.reset(seed=seed)
    np.testing.assert_array_equal(vobs, np.array(obs))
    rng = np.random.default_rng(seed)
    done = np.zeros(n, dtype=bool)
    ends = [0, 0]
    for _ in range(steps):
        acts = rng.uniform(-1.2, 1.2, (n, 5))  # outside the box too: clipped in both
        vo, vr, vt, vtr, vi = vec.step(acts)
        for i, e in enumerate(envs):
            if done[i]:
                continue
            o, r, t, tr, info = e.step(acts[i])
            np.testing.assert_array_equal(vo[i], o)
            assert (vr[i], vt[i], vtr[i]) == (r, t, tr), i
            assert (vi["t"][i], vi["error"][i]) == (info["t"], info["error"]), i
            done[i] = t or tr
            ends[0] += t
            ends[1] += tr
        if done.all():
            break
    assert done.all()
    with pytest.raises(RuntimeError, match="ended"):
        vec.step(np.zeros((n, 5)))
    return ends[0], ends[1]


def test_equals_n_single_envs_to_the_end() -> None:
    assert _run_both(4, 11, 40) == (0, 4)


def test_a_robot_that_loses_the_path_ends_alone_as_in_its_single_env() -> None:
    # a tight error bound: some robots terminate early, the others run on (truncated)
    terminated, truncated = _run_both(4, 5, 40, max_error=0.1, chatter_weight=1e-4)
    assert terminated >= 1 and truncated >= 1


def test_modes_it_does_not_cover_are_named() -> None:
    with pytest.raises(ValueError, match="action = 'residual'"):
        TrackingVectorEnv(2, "circle", action="residual")
    with pytest.raises(ValueError, match="num_envs"):
        TrackingVectorEnv(0, "circle")
    vec = TrackingVectorEnv(2, "circle", **KW)  # type: ignore[arg-type]
    with pytest.raises(RuntimeError, match="reset"):
        vec.step(np.zeros((2, 5)))
    vec.reset(seed=0)
    with pytest.raises(ValueError, match="finite"):
        vec.step(np.full((2, 5), np.nan))
