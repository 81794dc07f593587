"""A native vectorised ``twmr_mj/Tracking-v0``: N robots stepped together on ``mujoco.batch``.

:class:`TrackingVectorEnv` is N copies of :class:`~twmr_mj.envs.tracking.TrackingEnv` on one
``mujoco.batch.Batch``, their control loops the lockstep engine's compiled kernels
(``twmr_mj.lockstep.kernels``): the step is split where the single environment pauses, after
the outer loop's command (``kernels.control_command``) and before the inner loop's torque
(``kernels.control_torque``); the steps between two pauses are one ``control_step`` call for
all robots. With the same seeds and actions it gives what N single environments give, bit for
bit (``tests/test_env_vector.py``): observations, rewards, terminations, truncations.

What it covers (a ValueError names the rest): the ``gains`` action mode (gain scheduling, the
mode of ``tools/train_policy.py``'s policy) with a BSMC inner loop on the MuJoCo plant, every
option of ``TrackingEnv`` otherwise (scenario, overrides, action_dt, lookahead, reward weights,
random_offset); ``reset(options=...)`` is not supported.

Episodes run in lockstep: ``metadata["autoreset_mode"]`` is ``DISABLED``, so call ``reset``
when every sub-environment has ended; a sub-environment that ended earlier keeps its last
observation, reward 0 and its terminated / truncated flag until then. The final ``info`` has no
``metrics`` (the single environment's ``loop.finish`` summary): ``t`` and ``error`` per robot.

Seeding as ``gymnasium.vector.SyncVectorEnv``: ``reset(seed=s)`` seeds sub-environment i with
s + i (a list gives each its own), each drawing its noise seed and offset as ``TrackingEnv``.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from typing import Any

import mujoco
import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space
from mujoco.batch import Batch, SimulationError

from twmr_mj.controllers.sliding import NominalModel
from twmr_mj.envs.tracking import TrackingEnv
from twmr_mj.lockstep import engine, kernels
from twmr_mj.lockstep.controllers import BatchedBackstepping, BatchedBSMC
from twmr_mj.lockstep.estimator import BatchedEKF
from twmr_mj.lockstep.streams import StepStreams
from twmr_mj.loop import traction_limit

__all__ = ["TrackingVectorEnv"]

BLOCK = engine.BLOCK


class TrackingVectorEnv(VectorEnv):  # type: ignore[type-arg]
    """``num_envs`` tracking environments on one ``mujoco.batch.Batch`` (module docstring).

    Args:
        num_envs: the number of robots (>= 1).
        scenario: as :class:`TrackingEnv`.
        nthread: threads of the Batch.
        **kwargs: :class:`TrackingEnv`'s keywords (``action`` must be ``gains``, the
            controller ``bsmc``, ``physics`` ``mujoco``).

    Raises:
        ValueError: num_envs < 1, or a mode this vector form does not cover (named).
    """

    metadata: dict[str, Any] = {"autoreset_mode": AutoresetMode.DISABLED}  # noqa: RUF012

    def __init__(self, num_envs: int, scenario: Any = "circle", *, nthread: int = 1,
                 **kwargs: Any) -> None:
        if isinstance(num_envs, bool) or not isinstance(num_envs, int) or num_envs < 1:
            raise ValueError(f"num_envs = {num_envs!r}: expected an integer >= 1")
        kwargs.setdefault("action", "gains")
        self.single = env = TrackingEnv(scenario, **kwargs)  # every argument checked there
        if env.action_mode != "gains":
            raise ValueError(f"action = {env.action_mode!r}: the vector form runs 'gains' "
                             "(use gymnasium.make_vec for the other modes)")
        if env.scenario.controller != "bsmc":
            raise ValueError(f"controller = {env.scenario.controller!r}: the vector form "
                             "schedules bsmc gains")
        if env.physics != "mujoco":
            raise ValueError(f"physics = {env.physics!r}: the vector form runs on mujoco.batch")
        self.num_envs = num_envs
        self.nthread = nthread
        self.single_action_space = env.action_space
        self.single_observation_space = env.observation_space
        self.action_space = batch_space(env.action_space, num_envs)
        self.observation_space = batch_space(env.observation_space, num_envs)
        self._rngs: list[np.random.Generator] | None = None
        self._ready = False

    # ---- reset -------------------------------------------------------------------------------
    def reset(self, *, seed: int | Sequence[int | None] | None = None,
              options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        """New runs of every robot (module docstring, seeding)."""
        if options:
            raise ValueError("options: not supported by the vector form (give the single "
                             "environment's noise_seed / initial_offset there)")
        n = self.num_envs
        seeds: list[int | None]
        if seed is None:
            seeds = [None] * n
        elif isinstance(seed, int):
            seeds = [seed + i for i in range(n)]
        else:
            seeds = list(seed)
            if len(seeds) != n:
                raise ValueError(f"seed: {len(seeds)} seeds for {n} environments")
        if self._rngs is None:
            self._rngs = [seeding.np_random(s)[0] for s in seeds]
        else:
            for i, s in enumerate(seeds):
                if s is not None:
                    self._rngs[i] = seeding.np_random(s)[0]
        env = self.single
        scs = []
        for rng in self._rngs:  # TrackingEnv.reset's draws, in its order
            noise_seed = int(rng.integers(0, 2**31 - 1))
            offset = env.scenario.initial_offset
            if env.random_offset is not None:
                d = rng.uniform(-env.random_offset, env.random_offset)
                offset = (float(d[0]), float(d[1]), float(d[2]))
            scs.append(dataclasses.replace(env.scenario, seed=noise_seed,
                                           initial_offset=offset))
        self.episode_scenarios = scs
        self._build(scs)
        self._advance_to_pause()
        return self._observations(), self._infos()

    def _build(self, scs: list[Any]) -> None:
        """The lockstep engine's chunk set-up (``engine._Chunk`` and the head of its ``run``)
        for these runs."""
        pps = [sc.plant_params() for sc in scs]
        ch = engine._Chunk(scs, pps, pps[0], self.nthread)
        n, dt = ch.n, ch.dt
        self._ch = ch
        nominal = scs[0].nominal_params()
        model = NominalModel.from_params(nominal)
        gb = [sc.gains["backstepping"] for sc in scs]
        self._outer = BatchedBackstepping([g["k1"] for g in gb], [g["k2"] for g in gb],
                                          [g["k3"] for g in gb])
        g = [sc.gains["bsmc"] for sc in scs]
        self._inner = BatchedBSMC([x["beta_v"] for x in g], [x["beta_w"] for x in g],
                                  [x["k_v"] for x in g], [x["k_w"] for x in g],
                                  [x["alpha"] for x in g], dt, model=model)
        self._g0_outer = self._outer._K[0:3].copy()
        self._g0_inner = (self._inner.k_v.copy(), self._inner.k_w.copy())
        sig = [sc.pose_noise_std for sc in scs]
        self._ekf = ekf = BatchedEKF(
            [sc.ekf["sigma_v"] for sc in scs], [sc.ekf["sigma_w"] for sc in scs],
            [max(s[0], 1e-6) for s in sig], [max(s[1], 1e-6) for s in sig],
            [max(s[2], 1e-6) for s in sig], np.array(ch.pose0),
            [sc.ekf["gate"] if sc.ekf["gate"] > 0 else None for sc in scs], dt,
            [int(sc.ekf.get("reacquire_after", 0)) for sc in scs])
        meas_every = [max(1, round(1.0 / (sc.pose_rate * dt))) for sc in scs]
        self._streams = StepStreams(scs, meas_every, BLOCK)
        N, kt, kb, Ra = nominal.gear_ratio, nominal.kt, nominal.kb, nominal.Ra
        col = engine._col
        v_max_r = col([sc.faults["voltage_limit_right"] or nominal.supply_voltage for sc in scs])
        v_max_l = col([sc.faults["voltage_limit_left"] or nominal.supply_voltage for sc in scs])
        # (k, n) rows C-contiguous, as the engine's: a transpose is 'F' for n > 1, and the
        # kernels would be compiled for it as well as for the engine's layout
        td = np.ascontiguousarray(np.array([sc.torque_disturbance for sc in scs],
                                           dtype=np.float64).T)
        fd = np.ascontiguousarray(np.array([sc.force_disturbance for sc in scs],
                                           dtype=np.float64).T)
        sd = np.ascontiguousarray(np.array([sc.slip_disturbance for sc in scs],
                                           dtype=np.float64).T)
        self._slip = (sd, bool(np.any(sd[0] != 0)), bool(np.any(sd[3] != 0)), sd[0] * dt,
                      sd[3] * dt)
        max_err = col([sc.max_error for sc in scs])
        tm = ch.torque_mode
        self._act = (bool(np.any(td[0] != 0) or np.any(td[2] != 0)), td,
                     bool(np.any(fd[0] != 0) or np.any(fd[3] != 0)), fd, bool(tm.all()),
                     bool(tm.any()), tm, float(Ra / (N * kt)), float(kb * N), v_max_r,
                     v_max_l, float(traction_limit(nominal)), max_err * max_err)
        self._nan_steps: dict[int, list[int]] = {}
        for i, sc in enumerate(scs):
            if sc.faults["nan_at"] > 0:
                self._nan_steps.setdefault(round(sc.faults["nan_at"] / dt), []).append(i)
        b = self._b = _batch_of(ch, self.nthread)
        qpos, qvel = b.bind("qpos"), b.bind("qvel")
        ctrl, qfrc, xfrc = b.bind("ctrl"), b.bind("qfrc_applied"), b.bind("xfrc_applied")
        self._qpos, self._qvel = qpos, qvel
        self._plant = (qpos, qvel, ctrl, qfrc, xfrc, ch.a, ch.dof_r, ch.dof_l, ch.chassis)
        self._q_good = qpos.copy()
        self._flags = np.zeros((4, n), dtype=bool)
        self._flags[3] = True
        self._ids: np.ndarray | None = None
        self._ref_buf = np.zeros((7, BLOCK, n))
        self._rows = (np.zeros((BLOCK, n)), np.zeros((BLOCK, n)), np.zeros((BLOCK, n), bool),
                      np.zeros((BLOCK, n), bool), np.zeros((BLOCK, n), bool),
                      np.zeros((BLOCK, n)), np.zeros((BLOCK, n)), np.zeros((BLOCK, n)))
        self._scratch = np.zeros((15, n))
        for row, j in ((6, 0), (7, 1), (8, 2)):
            self._scratch[row] = [p[j] for p in ch.pose0]
        self._est = np.array([engine._EST_CODE[sc.estimator] for sc in scs], dtype=np.int64)
        self._slices = tuple((0, n) if kind is BatchedBSMC else (0, 0)
                             for kind in engine._INNER_KINDS)
        self._inners = [(self._inner, 0, n)]
        self._inner_args = engine._inner_args(self._inners, first=True)
        self._ekf_args = (ekf._F, ekf._I, ekf._B, bool(ekf._has_q), float(ekf.dt))
        self._bad = np.zeros(n, dtype=np.int64)
        self._warn_seen = np.zeros(n, dtype=np.int64)
        self._k = 0
        self._k_end = int(ch.n_steps.max())
        self._k_pause = np.zeros(n, dtype=np.int64)  # the step of each robot's last pause
        self._xr_cmd, self._yr_cmd = np.zeros(n), np.zeros(n)
        # the reward's running sums (metrics.MetricsAccumulator.running, in its order)
        self._sum_e, self._sum_tau2, self._tv = np.zeros(n), np.zeros(n), np.zeros(n)
        self._prev_r, self._prev_l = np.zeros(n), np.zeros(n)
        self._e = np.zeros(n)
        self._first = True
        self._last = (np.zeros(n), np.zeros(n), np.zeros(n))
        self._done = np.zeros(n, dtype=bool)
        self._terminated = np.zeros(n, dtype=bool)
        self._period = 0
        self._ready = True

    # ---- the step loop -----------------------------------------------------------------------
    def _sense_args(self, j: int) -> tuple[Any, ...]:
        """``kernels._sense``'s ``sense`` tuple at row j (its constant part made per block)."""
        head, tail = self._sense_parts
        return (*head, self._streams.any_arrived[j], *tail)

    def _block(self) -> int:
        """Row j of the step k in its block, refilling the block's noise and reference."""
        k = self._k
        j = k % BLOCK
        if j == 0:
            active = self._flags[3]
            s = self._streams
            s.fill(k, min(BLOCK, self._k_end - k), active)
            R, L = self.single._R, self.single._L
            self._sense_parts = ((s.has_encoder_noise, s.enc[0], s.enc[1], 0.5 * R,
                                  R / (2.0 * L)), (s.arrived, *s.noise))
            kk = min(k + BLOCK, self._k_end)
            smp = self._ch.refs[0].sample_array(np.arange(k, kk) * self._ch.dt)
            self._ref_buf[:, :kk - k, :] = smp.T[:, :, None]
        return j

    def _command(self) -> None:
        """The first half of step k (its command), for every running robot."""
        k = self._k
        j = self._block()
        self._nan_at(k)
        n_bad = kernels.control_command(
            j, k * self._ch.dt, k > 0, self._est, self._plant, self._sense_args(j),
            self._scratch, self._flags, self._ekf_args, self._outer._K, self._ref_buf,
            self._bad)
        ran = self._flags[3] & (self._bad != 1)  # their command's reference (info "error")
        self._xr_cmd[ran] = self._ref_buf[0, j, ran]
        self._yr_cmd[ran] = self._ref_buf[1, j, ran]
        if n_bad:
            self._stop_nonfinite()

    def _torque_and_physics(self) -> None:
        """The second half of step k (after an agent's action), then :meth:`_finish_step`."""
        k = self._k
        running = self._flags[3] & (self._bad != 1)
        n_bad = kernels.control_torque(
            k % BLOCK, k * self._ch.dt, self._plant, self._scratch, self._flags,
            self._outer._K, self._ref_buf, self._slices, self._inner_args, self._act,
            self._rows, self._bad)
        self._finish_step(running, n_bad)

    def _whole_step(self) -> None:
        """Step k without a pause: ``kernels.control_step`` (both halves in one call)."""
        k = self._k
        j = self._block()
        self._nan_at(k)
        running = self._flags[3].copy()
        n_bad = kernels.control_step(
            j, k * self._ch.dt, k > 0, self._est, self._plant, self._sense_args(j),
            self._scratch, self._flags, self._ekf_args, self._outer._K, self._ref_buf,
            self._slices, self._inner_args, self._act, self._rows, self._bad)
        if n_bad:
            running &= self._bad != 1
            self._stop_nonfinite()
        np.copyto(self._xr_cmd, self._ref_buf[0, j], where=running)
        np.copyto(self._yr_cmd, self._ref_buf[1, j], where=running)
        self._finish_step(running, n_bad)

    def _nan_at(self, k: int) -> None:
        for i in self._nan_steps.get(k, []):  # faults.nan_at
            if self._flags[3][i]:
                self._qvel[i, self._ch.dof_r] = math.nan

    def _stop_nonfinite(self) -> None:
        for i in np.flatnonzero(self._bad == 1).tolist():  # non-finite: stops here
            if self._flags[3][i]:
                self._stop(i)
                self._qpos[i] = self._q_good[i]
                self._qvel[i] = 0.0

    def _finish_step(self, running: np.ndarray, n_bad: int) -> None:
        """The reward's sums of step k for the robots that ran it (``metrics.update``'s
        order, elementwise: the same roundings), the tracking-error bound, the slip and the
        physics (``engine._Chunk.run``)."""
        k = self._k
        j = k % BLOCK
        dt = self._ch.dt
        if self._first:  # the s_dot filter runs from the second step (engine._Chunk.run)
            self._inner._has_prev = True
            self._inner_args = engine._inner_args(self._inners, first=False)
        e = self._e  # (the rows of robots that did not run this step are stale: skipped)
        kernels.hypot_into(e, self._rows[6][j], self._rows[7][j])
        kernels.running_sums(j, running, self._first, e, self._rows[0], self._rows[1],
                             self._sum_e, self._sum_tau2, self._tv, self._prev_r, self._prev_l)
        self._first = False
        if n_bad:
            for i in np.flatnonzero(self._bad == 2).tolist():
                if self._flags[3][i]:
                    self._stop(i)
        if not self._flags[3].any():
            return
        np.copyto(self._q_good, self._qpos)
        sd, has_x, has_y, dx, dy = self._slip
        t = k * dt
        X, Y = self._qpos[:, self._ch.a], self._qpos[:, self._ch.a + 1]
        if has_x:
            np.add(X, dx, out=X, where=(sd[1] <= t) & (t <= sd[2]) & (sd[0] != 0))
        if has_y:
            np.add(Y, dy, out=Y, where=(sd[4] <= t) & (t <= sd[5]) & (sd[3] != 0))
        b = self._b
        try:
            b.step(ids=self._ids, nstep=self.single.scenario.n_substeps)
        except SimulationError as exc:
            for i in np.asarray(exc.ids).tolist():
                if self._flags[3][i]:
                    self._stop(i)
        if k % 1000 == 999:
            wn = b.warning[:, :, 1].sum(axis=1)
            for i in np.flatnonzero((wn > self._warn_seen) & self._flags[3]).tolist():
                self._stop(i)

    def _stop(self, i: int) -> None:
        self._flags[3][i] = False
        self._terminated[i] = True
        self._ids = np.flatnonzero(self._flags[3]).astype(np.int32)

    def _advance_to_pause(self) -> None:
        """Run whole steps up to the next pause (or the end), then that pause's command."""
        pause = self.single.pause_every
        while self._k < self._k_end and self._flags[3].any():
            if self._k % pause == 0:
                self._command()
                self._k_pause[self._flags[3]] = self._k
                return
            self._whole_step()
            self._k += 1

    # ---- step --------------------------------------------------------------------------------
    def step(self, actions: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray,
                                          dict[str, Any]]:
        """Every running robot applies its action for ``action_dt`` (``TrackingEnv.step``)."""
        if not self._ready:
            raise RuntimeError("step(): call reset() first")
        if self._done.all():
            raise RuntimeError("step(): every episode has ended; call reset()")
        env = self.single
        a = np.asarray(actions, dtype=float)
        if a.shape != self.action_space.shape:
            raise ValueError(f"actions: expected shape {self.action_space.shape}, got "
                             f"{a.shape}")
        if not np.all(np.isfinite(a)):
            raise ValueError("actions: expected finite numbers (non-finite actions are "
                             "refused, not clipped)")
        a = np.clip(a, -1.0, 1.0)
        was_done = self._done.copy()
        live = self._flags[3].copy()
        factors = [env.gain_range ** a[i] for i in range(self.num_envs)]  # as TrackingEnv
        for i in np.flatnonzero(live).tolist():  # the inner loop's gains act at this torque
            f = factors[i]
            self._inner.k_v[i] = float(self._g0_inner[0][i]) * float(f[3])
            self._inner.k_w[i] = float(self._g0_inner[1][i]) * float(f[4])
        self._torque_and_physics()
        for i in np.flatnonzero(live).tolist():  # the outer loop's from the next command
            f = factors[i]
            for r in range(3):
                self._outer._K[r, i] = float(self._g0_outer[r, i]) * float(f[r])
        self._k += 1
        self._advance_to_pause()
        self._period += 1
        dt, T_a = self._ch.dt, env.action_dt
        now = (self._sum_e * dt, self._sum_tau2 * dt, self._tv)
        reward = np.zeros(self.num_envs)
        for i in np.flatnonzero(~was_done).tolist():
            d_iae, d_effort, d_tv = (float(x[i]) - float(y[i]) for x, y in
                                     zip(now, self._last, strict=True))
            reward[i] = -(d_iae + env.effort_weight * d_effort + env.chatter_weight * d_tv) \
                / T_a
        self._last = tuple(x.copy() for x in now)  # type: ignore[assignment]
        ended = ~self._flags[3] | (self._k >= self._ch.n_steps)
        terminated = self._terminated & ~was_done
        truncated = ended & ~self._terminated & ~was_done
        for i in np.flatnonzero(terminated).tolist():
            remaining = max(0, env._n_periods - self._period)
            reward[i] -= self.episode_scenarios[i].max_error * remaining
        self._done |= ended
        return (self._observations(), reward, terminated, truncated, self._infos())

    # ---- observation -------------------------------------------------------------------------
    def _observations(self) -> np.ndarray:
        """``TrackingEnv._observation`` per robot (float32)."""
        env = self.single
        K, sr = self._outer._K, self._scratch
        R, L = env._R, env._L
        out = np.empty((self.num_envs, 5 + 2 * env.lookahead), dtype=np.float32)
        for i in range(self.num_envs):
            v, w = float(sr[4, i]), float(sr[5, i])
            xh, yh, thh = float(sr[9, i]), float(sr[10, i]), float(sr[11, i])
            obs = np.empty(5 + 2 * env.lookahead)
            obs[0:3] = K[7:10, i]
            obs[3] = (v + L * w) / R
            obs[4] = (v - L * w) / R
            if env.lookahead:
                rows = env._ahead[int(self._k_pause[i]) // env.pause_every]
                dx, dy = rows[:, 0] - xh, rows[:, 1] - yh
                c, s = math.cos(thh), math.sin(thh)
                obs[5::2] = c * dx + s * dy
                obs[6::2] = -s * dx + c * dy
            out[i] = obs.astype(np.float32)
        return out

    def _infos(self) -> dict[str, Any]:
        """``TrackingEnv._info`` per robot: ``t`` of its last pause [s] and ``error`` [m], the
        distance from its last command's reference point to its position now."""
        x = self._qpos[:, self._ch.a]
        y = self._qpos[:, self._ch.a + 1]
        err = np.array([math.hypot(float(self._xr_cmd[i]) - float(x[i]),
                                   float(self._yr_cmd[i]) - float(y[i]))
                        for i in range(self.num_envs)])
        return {"t": self._k_pause * self._ch.dt, "error": err}

    def close_extras(self, **kwargs: Any) -> None:
        """Drop the Batch."""
        self._ready = False
        self._ch = None  # type: ignore[assignment]


def _batch_of(ch: Any, nthread: int) -> Batch:
    """A ``mujoco.batch.Batch`` of the chunk's simulations: each on its own model (the
    engine's ``_Chunk.models``: the plant's fields, wheel friction, torque mode), at the
    chunk's start states (``_Chunk.state``, taken after ``mj_forward`` at the start pose).
    The engine itself steps them from compiled code without a Batch (``lockstep.fused``);
    this environment steps between the agent's actions, where a Batch step is one call."""
    b = Batch(ch.models[0], ch.n, nthread, persistent=True)
    b.set_models(list(ch.models))
    b.reset(stage=mujoco.mjtStage.mjSTAGE_NONE.value)
    qpos, qvel = b.bind("qpos"), b.bind("qvel")
    qpos[:], qvel[:] = ch.view("qpos"), ch.view("qvel")
    b.forward()
    return b
