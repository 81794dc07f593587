"""``twmr_mj/Tracking-v0``: trajectory tracking on the MuJoCo robot as a Gymnasium environment.

The environment is the scenario's closed loop (``twmr_mj.loop``: ``build`` -> ``stepper`` ->
``finish``), paused every ``action_dt`` seconds after the outer loop's command and before the
inner loop's torque. The action is held (zero-order hold) over the ``action_dt / control_dt``
control steps until the next pause. Everything else is the scenario's: reference, sensors and
noise, EKF, disturbances, plant change, friction, ground, actuator limits, ``limits.max_error``.

**Action modes** (``action=`` at ``make``), each a Box [-1, 1]^n (values outside are clipped
to it; non-finite values are refused with a ValueError):

=============  ===  =============================================================================
mode           n    what the action a sets
=============  ===  =============================================================================
``voltage``    2    the wheel voltages u_R, u_L = a * supply voltage [V] (voltage plant only);
                    the scenario's controller runs but is overridden
``torque``     2    the wheel torques tau_R, tau_L = a * ``torque_scale`` [N m], through the
                    scenario's actuator (eq 3.46 inverted, clipped to the supply)
``residual``   2    tau = tau_controller + a * ``residual_scale`` [N m]: a correction added to
                    the scenario's controller (bsmc, bfsmc, absmc, abfsmc or pi)
``gains``      5    gain scheduling: the outer loop's k1, k2, k3 (eq 4.18) and the inner loop's
                    two switching gains (BSMC k_v, k_w; BFSMC k_u_v, k_u_w) are each
                    g = g0 * gain_range ** a (g0: the scenario's gains; a = 0 is the scenario)
=============  ===  =============================================================================

**Observation** (Box, float32, unbounded; ``5 + 2 * lookahead`` values):

    [x_e, y_e, theta_e,           robot-frame pose errors, eq 4.4 [m, m, rad] (on the pose the
                                  controller sees: the scenario's estimator)
     phi_R_dot, phi_L_dot,        measured wheel speeds [rad/s] (encoders)
     x_1, y_1, ..., x_N, y_N]     the reference at t + i * lookahead_dt, i = 1..N, in the robot
                                  frame of the estimated pose [m]

**Reward** per step (the period T_a = action_dt)::

    r = -(Delta IAE + effort_weight * Delta effort + chatter_weight * Delta TV) / T_a   [m]

with IAE = int |e| dt (the true position error, Appendix C) and effort = int (tau_R^2 +
tau_L^2) dt [N^2 m^2 s] (``twmr_mj.metrics``): an episode's return times T_a is
-(IAE + effort_weight * effort) of the run. ``effort_weight`` defaults to 1e-3 1/(N^2 m)
(on the thesis's robot the effort term is then about 5 % of the IAE term); TV is the total
variation of the two wheel torques [N m] (the chattering index times the duration), its weight
``chatter_weight`` [m/(N m)] 0 by default (1e-4 makes tuned BFSMC's term about 10 % of its IAE
on the spiral). An episode that
stops early is charged ``-limits.max_error`` for every remaining period (as if the error had
stayed at the bound), so stopping early never pays.

**Termination / truncation**: terminated when the run stops (tracking error beyond
``max_error``, default 0.5 m here; a non-finite state; a MuJoCo warning); truncated when it
reaches the scenario's duration. ``info`` has ``t`` [s] and ``error`` (the true position error
[m]) at the observation; on the last step also ``metrics`` (the run's ``twmr_mj.metrics``) and
``stop_reason``.

**Seeding**: ``reset(seed=...)`` seeds ``self.np_random``; each reset draws from it the run's
noise seed (the scenario's ``seed`` for its measurement streams) and, with
``random_offset=(dx, dy, dtheta)``, an initial offset uniform in +-random_offset: same seed,
same episode. ``options`` may fix ``noise_seed`` (int) and ``initial_offset`` (3 numbers).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from twmr_mj import loop
from twmr_mj import scenario as scenario_mod
from twmr_mj.controllers.sliding import BFSMC, BSMC
from twmr_mj.references import REFERENCES

ACTIONS = ("voltage", "torque", "residual", "gains")
BASE_CONTROLLERS = ("bsmc", "bfsmc", "absmc", "abfsmc", "pi")
OPTIONS = ("noise_seed", "initial_offset")

__all__ = ["ACTIONS", "OPTIONS", "TrackingEnv"]


class TrackingEnv(gym.Env[np.ndarray, np.ndarray]):
    """The scenario's closed loop with an agent in it (module docstring).

    Args:
        scenario: a scenario name, a path to a scenario file, or a ``Scenario``.
        action: ``voltage``, ``torque``, ``residual`` or ``gains``.
        trajectory, controller, duration: shortcuts for ``--set`` overrides of those keys.
        overrides: more ``--set`` style overrides (``["disturbances.torque.step=0.5"]``).
        max_error: the termination bound [m] (``limits.max_error``; None keeps the scenario's).
        action_dt: the period of the agent [s], a multiple of the control period.
        lookahead: the number N of reference points in the observation.
        lookahead_dt: their spacing in time [s].
        effort_weight: the weight of the effort in the reward [1/(N^2 m)].
        chatter_weight: the weight of the torques' total variation in the reward [m/(N m)].
        torque_scale: the torque of a = 1 in ``torque`` mode [N m] (default: the traction
            limit mu N_w R of the ideal-torque plant, 2.94 N m on the thesis's robot).
        residual_scale: the torque of a = 1 in ``residual`` mode [N m].
        gain_range: a = +-1 multiplies a gain by gain_range^+-1 in ``gains`` mode (> 1).
        random_offset: (dx [m], dy [m], dtheta [rad]): initial offsets drawn uniform in +- these
            at each reset; None keeps the scenario's offset.
        physics: ``mujoco`` or ``analytic`` (``loop.build``).
        search: folders searched for a scenario name before the shipped ones.

    Raises:
        ValueError: an unknown action mode, a base controller the mode cannot use, a bad
            number (the message names the argument). ``ScenarioError`` (a ValueError) for an
            unknown trajectory or a bad override (naming the key).
    """

    metadata: dict[str, Any] = {"render_modes": []}  # noqa: RUF012 (gymnasium's layout)

    def __init__(self, scenario: str | scenario_mod.Scenario = "circle", *,
                 action: str = "residual", trajectory: str | None = None,
                 controller: str | None = None, duration: float | None = None,
                 overrides: Sequence[str] = (), max_error: float | None = 0.5,
                 action_dt: float = 0.01, lookahead: int = 5, lookahead_dt: float = 0.2,
                 effort_weight: float = 1e-3, chatter_weight: float = 0.0,
                 torque_scale: float | None = None,
                 residual_scale: float = 0.5, gain_range: float = 4.0,
                 random_offset: Sequence[float] | None = None, physics: str = "mujoco",
                 search: Sequence[str] = (), render_mode: str | None = None) -> None:
        if action not in ACTIONS:
            raise ValueError(f"action = {action!r}: expected one of {', '.join(ACTIONS)}")
        if trajectory is not None and trajectory not in REFERENCES:
            raise ValueError(f"trajectory = {trajectory!r}: expected one of "
                             f"{', '.join(REFERENCES)}")
        if render_mode is not None:
            raise ValueError(f"render_mode = {render_mode!r}: expected None (no rendering; "
                             "record runs with twmr-mj scenario --save)")
        self.render_mode = render_mode
        sets = [*overrides]
        for key, value in (("trajectory", trajectory), ("controller", controller),
                           ("duration", duration), ("limits.max_error", max_error)):
            if value is not None:
                sets.append(f"{key}={value}")
        if isinstance(scenario, scenario_mod.Scenario):
            base = scenario
            if sets:
                raise ValueError("overrides: give a scenario name or path to override keys of "
                                 "(a Scenario object is used as it is)")
        else:
            base = scenario_mod.load(scenario, sets, search)
        self.scenario = base
        if action in ("residual", "gains") and base.controller not in BASE_CONTROLLERS:
            raise ValueError(f"controller = {base.controller!r}: action {action!r} needs a "
                             f"built-in controller ({', '.join(BASE_CONTROLLERS)})")
        if action == "gains" and base.controller not in ("bsmc", "bfsmc"):
            raise ValueError(f"controller = {base.controller!r}: action 'gains' schedules "
                             "bsmc or bfsmc gains")
        if action == "voltage" and base.plant != "voltage":
            raise ValueError(f"action = 'voltage': the scenario's plant is {base.plant!r} "
                             "(no motors); use action='torque'")
        self.action_mode = action
        n_pause = action_dt / base.control_dt
        if not (math.isfinite(n_pause) and n_pause >= 1 - 1e-9
                and abs(n_pause - round(n_pause)) < 1e-6):
            raise ValueError(f"action_dt = {action_dt}: expected a positive multiple of the "
                             f"control period {base.control_dt} s")
        self.pause_every = round(n_pause)
        self.action_dt = self.pause_every * base.control_dt
        if isinstance(lookahead, bool) or not isinstance(lookahead, int) or lookahead < 0:
            raise ValueError(f"lookahead = {lookahead!r}: expected an integer >= 0")
        self.lookahead = lookahead
        self.lookahead_dt = _positive("lookahead_dt", lookahead_dt)
        self.effort_weight = _positive("effort_weight", effort_weight, allow_zero=True)
        self.chatter_weight = _positive("chatter_weight", chatter_weight, allow_zero=True)
        self.residual_scale = _positive("residual_scale", residual_scale)
        self.gain_range = _positive("gain_range", gain_range)
        if self.gain_range <= 1.0:
            raise ValueError(f"gain_range = {gain_range}: expected a number > 1")
        nominal = base.nominal_params()
        self.torque_scale = _positive("torque_scale", torque_scale) if torque_scale is not None \
            else loop.traction_limit(nominal)
        if random_offset is not None:
            off = np.asarray(random_offset, dtype=float)
            if off.shape != (3,) or not np.all(np.isfinite(off)) or np.any(off < 0):
                raise ValueError(f"random_offset = {random_offset!r}: expected 3 finite numbers "
                                 ">= 0 (dx [m], dy [m], dtheta [rad])")
            self.random_offset: np.ndarray | None = off
        else:
            self.random_offset = None
        if physics not in ("mujoco", "analytic"):
            raise ValueError(f"physics = {physics!r}: expected mujoco or analytic")
        self.physics = physics
        self._R, self._L = nominal.R, nominal.L
        self._ref = base.make_reference()
        n_act = 5 if action == "gains" else 2
        self.action_space = spaces.Box(-1.0, 1.0, (n_act,), dtype=np.float32)
        n_obs = 5 + 2 * lookahead
        self.observation_space = spaces.Box(-np.inf, np.inf, (n_obs,), dtype=np.float32)
        self._n_periods = math.ceil(round(base.duration / base.control_dt) / self.pause_every)
        # the lookahead points of every pause, evaluated once (t_k = k control_dt exactly)
        t_pause = np.arange(self._n_periods + 1) * self.pause_every * base.control_dt
        t_look = t_pause[:, None] + np.arange(1, lookahead + 1) * self.lookahead_dt
        rows = self._ref.sample_array(t_look.ravel()) if lookahead else np.zeros((0, 7))
        self._ahead = rows[:, :2].reshape(len(t_pause), lookahead, 2)
        self._p: loop.Pipeline | None = None
        self._gen: Any = None
        self._done = True
        self._act = [0.0, 0.0]  # what the hooks apply this period (torques, voltages, scales)
        self._seen: tuple[float, ...] = ()
        self._out: tuple[float, ...] = ()
        self._tau = (0.0, 0.0)
        self.episode_scenario: scenario_mod.Scenario | None = None

    # ---- reset -------------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None,
              options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        """A new run of the scenario (module docstring, "Seeding")."""
        super().reset(seed=seed)
        options = dict(options or {})
        unknown = sorted(set(options) - set(OPTIONS))
        if unknown:
            raise ValueError(f"options: unknown key {unknown[0]!r} (expected "
                             f"{', '.join(OPTIONS)})")
        rng = self.np_random
        noise_seed = int(rng.integers(0, 2**31 - 1))
        if "noise_seed" in options:
            noise_seed = options["noise_seed"]
            if isinstance(noise_seed, bool) or not isinstance(noise_seed, int | np.integer) \
                    or noise_seed < 0:
                raise ValueError(f"options['noise_seed'] = {noise_seed!r}: expected an integer "
                                 ">= 0")
        offset = self.scenario.initial_offset
        if self.random_offset is not None:
            d = rng.uniform(-self.random_offset, self.random_offset)
            offset = (float(d[0]), float(d[1]), float(d[2]))
        if "initial_offset" in options:
            off = np.asarray(options["initial_offset"], dtype=float)
            if off.shape != (3,) or not np.all(np.isfinite(off)):
                raise ValueError(f"options['initial_offset'] = {options['initial_offset']!r}: "
                                 "expected 3 finite numbers (dx [m], dy [m], dtheta [rad])")
            offset = (float(off[0]), float(off[1]), float(off[2]))
        sc = dataclasses.replace(self.scenario, seed=int(noise_seed),
                                 initial_offset=offset)
        self.episode_scenario = sc
        p = loop.build(sc, physics=self.physics)
        self._hook(p)
        self._p = p
        self._period = 0
        self._last = p.metrics.running
        self._gen = loop.stepper(p, self.pause_every)
        self._done = False
        try:
            self._k = next(self._gen)
        except StopIteration as stop:  # pragma: no cover (a run shorter than one step)
            raise RuntimeError(f"the run stopped before its first step: {stop.value}") from None
        return self._observation(), self._info()

    def _hook(self, p: loop.Pipeline) -> None:
        """Put the agent into the pipeline: around the command (to observe), the inner loop
        and, for voltages, the drive (to act)."""
        env = self
        command, inner, drive = p.command, p.inner, p.drive
        act = self._act = [0.0, 0.0]

        def observed_command(*args: float) -> tuple[float, ...]:
            out = command(*args)
            env._seen, env._out = args, out
            return out
        p.command = observed_command
        mode = self.action_mode
        if mode == "gains":
            self._schedule(p, command)
            return
        base_torque = inner.torque

        class Acted:
            s1 = s2 = u1 = u2 = 0.0
            notify_saturation = inner.notify_saturation

            if mode == "residual":
                @staticmethod
                def torque(*a: float) -> tuple[float, float]:
                    tr, tl = base_torque(*a)
                    return tr + act[0], tl + act[1]
            else:  # torque (voltage: the drive below replaces it)
                @staticmethod
                def torque(*a: float) -> tuple[float, float]:
                    return act[0], act[1]
        p.inner = Acted()

        if mode == "voltage":
            vpt, emf = p.actuator.volt_per_torque, p.actuator.emf

            def voltage_drive(tau_r: float, tau_l: float, phr_m: float, phl_m: float,
                              tau_d: float) -> tuple[float, float, float, float, bool]:
                # the torque whose voltage (eq 3.46 inverted) is the action's
                return drive((act[0] - emf * phr_m) / vpt, (act[1] - emf * phl_m) / vpt,
                             phr_m, phl_m, tau_d)
            p.drive = voltage_drive

    def _schedule(self, p: loop.Pipeline, command: Any) -> None:
        """Gains mode: the backstepping object behind the command, and the inner loop's
        switching gains (BFSMC's through a scale on its two fuzzy terms)."""
        backstepping = command.__self__  # the bound Backstepping.command (loop.make_controllers)
        inner = p.inner
        self._g0_outer = (backstepping.k1, backstepping.k2, backstepping.k3)
        self._backstepping = backstepping
        scale = self._act = [1.0, 1.0]
        if isinstance(inner, BSMC):
            self._g0_inner = (inner.k_v, inner.k_w)
        elif isinstance(inner, BFSMC):
            f1, f2 = inner._u1, inner._u2
            inner._u1 = lambda s, sd: scale[0] * f1(s, sd)
            inner._u2 = lambda s, sd: scale[1] * f2(s, sd)
            self._g0_inner = (1.0, 1.0)
        self._scheduled = inner

    # ---- step --------------------------------------------------------------------------------
    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Apply ``action`` for ``action_dt`` seconds (module docstring)."""
        if self._p is None or self._done:
            raise RuntimeError("step(): call reset() first" if self._p is None else
                               "step(): the episode has ended; call reset()")
        a = np.asarray(action, dtype=float)
        if a.shape != self.action_space.shape:
            raise ValueError(f"action: expected shape {self.action_space.shape}, got "
                             f"{a.shape}")
        if not np.all(np.isfinite(a)):
            raise ValueError(f"action = {a.tolist()}: expected finite numbers (non-finite "
                             "actions are refused, not clipped)")
        a = np.clip(a, -1.0, 1.0)
        self._apply(a)
        p = self._p
        reason = ""
        try:
            self._k = next(self._gen)
            ended = False
        except StopIteration as done:
            stop = done.value
            ended = True
        self._period += 1
        now = p.metrics.running
        d_iae, d_effort, d_tv = (a - b for a, b in zip(now, self._last, strict=True))
        self._last = now
        reward = -(d_iae + self.effort_weight * d_effort + self.chatter_weight * d_tv) \
            / self.action_dt
        terminated = truncated = False
        info: dict[str, Any]
        if ended:
            result = loop.finish(p, stop)
            self._done = True
            reason = result.stop_reason
            terminated = not result.completed
            truncated = result.completed
            if terminated:
                remaining = max(0, self._n_periods - self._period)
                reward -= self.episode_scenario.max_error * remaining  # type: ignore[union-attr]
            info = {**self._info(), "metrics": result.metrics, "stop_reason": reason}
        else:
            info = self._info()
        if not math.isfinite(reward):
            reward = -self.scenario.max_error * (self._n_periods - self._period + 1)
            terminated, truncated = True, False
        return self._observation(), float(reward), terminated, truncated, info

    def _apply(self, a: np.ndarray) -> None:
        mode, act = self.action_mode, self._act
        if mode == "residual":
            act[0], act[1] = float(a[0]) * self.residual_scale, float(a[1]) * self.residual_scale
        elif mode == "torque":
            act[0], act[1] = float(a[0]) * self.torque_scale, float(a[1]) * self.torque_scale
        elif mode == "voltage":
            actuator = self._p.actuator  # type: ignore[union-attr]
            act[0] = float(a[0]) * actuator.v_max_right
            act[1] = float(a[1]) * actuator.v_max_left
        else:
            f = self.gain_range ** a
            b = self._backstepping
            b.k1, b.k2, b.k3 = (g * float(x) for g, x in zip(self._g0_outer, f[:3], strict=True))
            inner = self._scheduled
            if isinstance(inner, BSMC):
                inner.k_v = self._g0_inner[0] * float(f[3])
                inner.k_w = self._g0_inner[1] * float(f[4])
            else:
                act[0], act[1] = float(f[3]), float(f[4])

    # ---- observation -------------------------------------------------------------------------
    def _observation(self) -> np.ndarray:
        """[x_e, y_e, theta_e, phi_R_dot, phi_L_dot, (x_i, y_i) for i = 1..N] (float32)."""
        seen, out = self._seen, self._out
        xh, yh, thh, v, w = seen[7], seen[8], seen[9], seen[10], seen[11]
        R, L = self._R, self._L
        obs = np.empty(5 + 2 * self.lookahead)
        obs[0:3] = out[4:7]
        obs[3] = (v + L * w) / R  # eq 3.9-3.10 inverted: the encoders' wheel speeds
        obs[4] = (v - L * w) / R
        if self.lookahead:
            rows = self._ahead[self._k // self.pause_every]
            dx, dy = rows[:, 0] - xh, rows[:, 1] - yh
            c, s = math.cos(thh), math.sin(thh)
            obs[5::2] = c * dx + s * dy
            obs[6::2] = -s * dx + c * dy
        return obs.astype(np.float32)

    def _info(self) -> dict[str, Any]:
        seen = self._seen
        x, y, _ = self._p.plant.pose()  # type: ignore[union-attr]
        return {"t": self._k * self.scenario.control_dt,
                "error": math.hypot(seen[0] - x, seen[1] - y)}

    def close(self) -> None:
        """Drop the run (no files or viewers are held)."""
        self._p = None
        self._gen = None
        self._done = True


def _positive(name: str, value: Any, *, allow_zero: bool = False) -> float:
    ok = isinstance(value, int | float) and not isinstance(value, bool) \
        and math.isfinite(value) and (value >= 0 if allow_zero else value > 0)
    if not ok:
        raise ValueError(f"{name} = {value!r}: expected a finite number "
                         f"{'>= 0' if allow_zero else '> 0'}")
    return float(value)
