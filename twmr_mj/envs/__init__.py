"""Gymnasium environments on the twmr-mj closed loop (issue 17; needs the ``gym`` extra).

Importing this package registers ``twmr_mj/Tracking-v0`` (entry point
``twmr_mj.envs.tracking:TrackingEnv``)::

    import gymnasium as gym
    import twmr_mj.envs  # noqa: F401  (registers)
    env = gym.make("twmr_mj/Tracking-v0", scenario="spiral", action="residual")
    # or, without the import: gym.make("twmr_mj.envs:twmr_mj/Tracking-v0", ...)
    vec = gym.make_vec("twmr_mj/Tracking-v0", num_envs=4, vectorization_mode="sync")
    # native: N robots on one mujoco.batch.Batch (gains mode, bsmc; twmr_mj.envs.vector)
    from twmr_mj.envs.vector import TrackingVectorEnv
    vec = TrackingVectorEnv(16, "spiral", action="gains", controller="bsmc")

Every keyword of :class:`~twmr_mj.envs.tracking.TrackingEnv` passes through ``make``.
"""

from __future__ import annotations

import gymnasium

ENV_ID = "twmr_mj/Tracking-v0"

if ENV_ID not in gymnasium.registry:
    # the episode ends with the scenario (truncated at its duration): no TimeLimit wrapper
    gymnasium.register(id=ENV_ID, entry_point="twmr_mj.envs.tracking:TrackingEnv",
                       disable_env_checker=False)

__all__ = ["ENV_ID"]
