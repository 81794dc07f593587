"""The Gymnasium environment ``twmr_mj/Tracking-v0`` (``twmr_mj.envs``): the API checker, the
loop it runs (bit for bit ``loop.run`` at a zero residual), its observation and reward against
independent computations, seeding, the action modes, bad input and the vector form."""

from __future__ import annotations

import math
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import twmr_mj.envs
from twmr_mj import loop, scenario
from twmr_mj.envs.tracking import TrackingEnv

ID = twmr_mj.envs.ENV_ID


def _episode(env: gym.Env, action: np.ndarray | None = None,
             rng: np.random.Generator | None = None) -> tuple[list[np.ndarray], list[float],
                                                                dict]:
    obs, info = [], {}
    rewards: list[float] = []
    while True:
        a = action if rng is None else rng.uniform(-1, 1, env.action_space.shape)
        o, r, term, trunc, info = env.step(a)
        obs.append(o)
        rewards.append(r)
        if term or trunc:
            return obs, rewards, info


@pytest.mark.parametrize("mode", ["residual", "torque", "voltage", "gains"])
def test_check_env_passes(mode: str) -> None:
    env = gym.make(ID, scenario="circle", action=mode, duration=0.3)
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*infinity.*")  # unbounded observations
        check_env(env.unwrapped)


@pytest.mark.parametrize("mode", ["residual", "gains"])
def test_a_neutral_action_is_the_scenarios_closed_loop_bit_for_bit(mode: str) -> None:
    """The env runs the loop's pipeline: a zero residual (gains x 1) gives ``loop.run``'s
    metrics to the last bit, on a run with EKF, noise and a disturbance."""
    sets = ["duration=2", "limits.max_error=0.5", "disturbances.torque.step=0.2",
            "disturbances.torque.step_until=1"]
    sc = scenario.load("spiral", sets)
    env = TrackingEnv("spiral", action=mode, overrides=sets[2:], duration=2.0)
    env.reset(options={"noise_seed": sc.seed})
    _, rewards, info = _episode(env, np.zeros(env.action_space.shape))
    want = loop.run(sc).metrics
    assert {k: float(v).hex() for k, v in info["metrics"].items()} == \
        {k: float(v).hex() for k, v in want.items()}
    assert len(rewards) == 200


def test_reward_sums_to_the_runs_iae_effort_and_chattering() -> None:
    env = TrackingEnv("circle", duration=1.0, effort_weight=0.01, chatter_weight=1e-3,
                      action_dt=0.02)
    env.reset(seed=4)
    _, rewards, info = _episode(env, rng=np.random.default_rng(0))
    m = info["metrics"]
    want = m["iae"] + 0.01 * m["effort"] + 1e-3 * m["chattering"] * m["duration"]
    assert sum(rewards) * 0.02 == pytest.approx(-want, rel=1e-12)


def test_an_early_stop_is_charged_the_bound_for_the_rest_of_the_run() -> None:
    env = TrackingEnv("circle", action="torque", duration=2.0, max_error=0.3)
    env.reset(seed=0)
    _, rewards, info = _episode(env, np.zeros(2))
    assert "limits.max_error = 0.3" in info["stop_reason"]
    m = info["metrics"]
    n = len(rewards)
    assert n < 200
    assert sum(rewards) == pytest.approx(
        -(m["iae"] + 1e-3 * m["effort"]) / 0.01 - 0.3 * (200 - n), rel=1e-12)


def test_observation_against_eq_4_4_and_the_reference() -> None:
    """With the true pose (estimator = truth, no encoder noise) the observation is eq 4.4's
    errors, the wheel joints' speeds and the reference ahead in the robot frame."""
    env = TrackingEnv("spiral", overrides=["estimator=truth"], duration=1.0, lookahead=3,
                      lookahead_dt=0.1)
    obs, _ = env.reset(seed=2)
    ref = scenario.load("spiral").make_reference()
    rng = np.random.default_rng(1)
    for _ in range(30):
        p = env._p
        assert p is not None
        x, y, th = p.plant.pose()
        t = env._k * 0.001
        rows = ref.sample_array(np.array([t, t + 0.1, t + 0.2, t + 0.3]))
        xr, yr, thr = rows[0, :3]
        x_e = math.cos(th) * (xr - x) + math.sin(th) * (yr - y)
        y_e = -math.sin(th) * (xr - x) + math.cos(th) * (yr - y)
        th_e = math.remainder(thr - th, 2 * math.pi)
        dof_r, dof_l = p.plant.wheel_dofs
        want = [x_e, y_e, th_e, p.plant.qvel[dof_r], p.plant.qvel[dof_l]]
        for xi, yi in rows[1:, :2]:
            want += [math.cos(th) * (xi - x) + math.sin(th) * (yi - y),
                     -math.sin(th) * (xi - x) + math.cos(th) * (yi - y)]
        np.testing.assert_allclose(obs, np.array(want, dtype=np.float32), rtol=2e-6, atol=2e-6)
        obs, *_ = env.step(rng.uniform(-1, 1, 2))


def test_same_seed_same_episode_and_another_seed_another() -> None:
    def run(seed: int) -> np.ndarray:
        env = TrackingEnv("circle", duration=0.5, random_offset=(0.1, 0.1, 0.2))
        first, _ = env.reset(seed=seed)
        obs, _, _ = _episode(env, rng=np.random.default_rng(seed))
        return np.array([first, *obs])

    a, b, c = run(5), run(5), run(6)
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a[0], c[0])
    env = TrackingEnv("circle", duration=0.5, random_offset=(0.1, 0.1, 0.2))
    env.reset(seed=5)
    offset = env.episode_scenario.initial_offset  # type: ignore[union-attr]
    assert all(abs(o) <= r for o, r in zip(offset, (0.1, 0.1, 0.2), strict=True))
    env.reset(seed=5, options={"initial_offset": [0.0, 0.05, 0.0], "noise_seed": 9})
    assert env.episode_scenario.initial_offset == (0.0, 0.05, 0.0)  # type: ignore[union-attr]
    assert env.episode_scenario.seed == 9  # type: ignore[union-attr]
    seeds = set()
    for seed in (5, 6, 5):
        env.reset(seed=seed)
        seeds.add(env.episode_scenario.seed)  # type: ignore[union-attr]
    assert len(seeds) == 2  # the noise seed is drawn from the reset's seed


def test_action_modes_apply_what_they_say() -> None:
    env = TrackingEnv("circle", action="voltage", duration=0.5)
    env.reset(seed=0)
    env.step(np.array([0.5, -0.25]))
    p = env._p
    assert p is not None
    np.testing.assert_allclose(p.plant.ctrl[:2], [12.0, -6.0], rtol=1e-12)
    # torque mode on the ideal-torque plant: the wheel joints get a * torque_scale
    env = TrackingEnv("circle", action="torque", overrides=["plant=torque"], duration=0.5,
                      torque_scale=2.0)
    env.reset(seed=0)
    env.step(np.array([0.3, 2.0]))  # 2.0 is clipped to 1
    p = env._p
    assert p is not None
    dof_r, dof_l = p.plant.wheel_dofs
    np.testing.assert_allclose([p.plant.qfrc_applied[dof_r], p.plant.qfrc_applied[dof_l]],
                               [0.6, 2.0], rtol=1e-12)
    # gains: a = (1, -1, 0, 0.5, 0) scales k1 by 4, k2 by 1/4, k_v by 2
    env = TrackingEnv("circle", action="gains", controller="bsmc", duration=0.5)
    env.reset(seed=0)
    g = scenario.load("circle", ["controller=bsmc"]).gains
    env.step(np.array([1.0, -1.0, 0.0, 0.5, 0.0]))
    b = env._backstepping
    assert (b.k1, b.k2, b.k3) == pytest.approx((4 * g["backstepping"]["k1"],
                                                g["backstepping"]["k2"] / 4,
                                                g["backstepping"]["k3"]))
    assert env._scheduled.k_v == pytest.approx(2 * g["bsmc"]["k_v"])  # type: ignore[union-attr]


def test_residual_moves_the_torque_by_the_scaled_action() -> None:
    """One control step per action on the ideal-torque plant: from the same state the wheel
    torques differ by exactly the action times residual_scale."""
    envs = [TrackingEnv("circle", duration=0.5, residual_scale=0.4, action_dt=0.001,
                        overrides=["plant=torque"]) for _ in range(2)]
    for env in envs:
        env.reset(seed=1, options={"initial_offset": [0.0, 0.0, 0.0]})
        for _ in range(300):  # past the start, where the torques are clipped
            env.step(np.zeros(2))
    envs[0].step(np.zeros(2))
    envs[1].step(np.array([0.5, -1.0]))
    taus = []
    for env in envs:
        p = env._p
        assert p is not None
        dof_r, dof_l = p.plant.wheel_dofs
        taus.append(np.array([p.plant.qfrc_applied[dof_r], p.plant.qfrc_applied[dof_l]]))
    assert envs[1]._p.actuator.saturated_steps == envs[0]._p.actuator.saturated_steps  # type: ignore[union-attr]
    np.testing.assert_allclose(taus[1] - taus[0], [0.2, -0.4], rtol=1e-9)


@pytest.mark.parametrize(("kwargs", "text"), [
    ({"action": "velocity"}, "action = 'velocity': expected one of voltage, torque, residual"),
    ({"trajectory": "zigzag"}, "trajectory = 'zigzag': expected one of"),
    ({"action_dt": 0.0015}, "action_dt = 0.0015: expected a positive multiple"),
    ({"action": "voltage", "overrides": ["plant=torque"]}, "the scenario's plant is 'torque'"),
    ({"action": "gains", "controller": "pi"}, "action 'gains' schedules bsmc or bfsmc"),
    ({"random_offset": (0.1, 0.1)}, "random_offset = "),
    ({"lookahead": -1}, "lookahead = -1"),
    ({"gain_range": 1.0}, "gain_range = 1.0: expected a number > 1"),
    ({"overrides": ["gains.bsmc.k_v=-1"]}, "gains.bsmc.k_v"),
])
def test_bad_arguments_are_one_line_naming_them(kwargs: dict, text: str) -> None:
    with pytest.raises(ValueError, match=None) as err:
        TrackingEnv("circle", **kwargs)
    assert text in str(err.value) and "\n" not in str(err.value)


def test_bad_actions_and_calls() -> None:
    env = TrackingEnv("circle", duration=0.02)
    with pytest.raises(RuntimeError, match=r"step\(\): call reset\(\) first"):
        env.step(np.zeros(2))
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"expected finite numbers .*refused, not clipped"):
        env.step(np.array([math.nan, 0.0]))
    with pytest.raises(ValueError, match=r"action: expected shape \(2,\)"):
        env.step(np.zeros(3))
    with pytest.raises(ValueError, match="options: unknown key 'offset'"):
        env.reset(options={"offset": 1})
    with pytest.raises(ValueError, match=r"options\['noise_seed'\]"):
        env.reset(options={"noise_seed": -2})
    env.reset(seed=0)
    _episode(env, np.zeros(2))
    with pytest.raises(RuntimeError, match="the episode has ended"):
        env.step(np.zeros(2))


def test_sync_vector_env_runs_robots_side_by_side_and_autoresets() -> None:
    vec = gym.make_vec(ID, num_envs=3, vectorization_mode="sync", scenario="circle",
                       duration=0.1, random_offset=(0.1, 0.1, 0.1))
    obs1, _ = vec.reset(seed=11)
    obs2, _ = vec.reset(seed=11)
    np.testing.assert_array_equal(obs1, obs2)
    assert obs1.shape == (3, 15) and len({tuple(o) for o in obs1.tolist()}) == 3
    done_seen = False
    for _ in range(12):  # 10 steps per episode, then the next-step autoreset
        obs, rew, _, trunc, _ = vec.step(np.zeros((3, 2), np.float32))
        assert obs.shape == (3, 15) and rew.shape == (3,)
        done_seen |= bool(np.all(trunc))
    assert done_seen
    vec.close()
