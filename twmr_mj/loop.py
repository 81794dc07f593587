"""The closed loop: one scenario run, as build -> step -> finish.

``build`` turns a scenario into the wired pieces (``Pipeline``: plant, reference, controllers,
estimator, actuator, measurement streams, sinks); ``steps`` is the hot control loop over them;
``finish`` closes the sinks and returns a ``RunResult`` whose ``status`` says how the run ended
(completed / stopped with a reason / interrupted). ``run`` does the three; by default it still
raises ``RunDiverged`` / ``RunInterrupted`` for a run that did not complete (``raise_on_stop=
False`` returns the result instead). The dm_control Physics / Task / Environment split is the
model: the pieces know nothing of each other, this module wires them.

One control step (every ``control_dt``; time is the integer step count k, t = k control_dt)::

    reference(t) -> sensors (encoders every step; noisy pose at pose_rate)
      -> EKF predict (odometry v, w) [+ update when a pose arrives]
      -> outer loop: backstepping (eq 4.18) on the estimate / measurement / true pose
         (or a plug-in's own ``command``, ``twmr_mj.plugins``)
      -> inner loop (BSMC | BFSMC | PI | plug-in) -> wheel torques
      -> disturbances (eq 5.4 wheel torque, chassis force, eq 5.5 kinematic slip)
      -> actuator (``twmr_mj.actuator``): voltage = Ra tau / (N kt) + kb N phi_dot (eq 3.46
         inverted, nominal parameters), clipped to the supply; or, in the ideal-torque plant,
         torque straight to the wheel joints, clipped to the traction limit
      -> mj_step x n_substeps -> metrics, frames

The ideal-torque plant is the thesis's setting (no motor), but a wheel still cannot pass more
torque to the floor than friction allows: mu N_w R with the static wheel load
N_w = m g (1 - d / caster_x) / 2 (39.2 N) and mu = 1, i.e. 2.94 N m. Beyond that it only spins the
wheel (and, unclipped, makes the contact solver diverge), so the torque is clipped there and
the clipping counted as saturation.

The inner loops get the wheel odometry (v, w) from the encoders, as on a real robot. Every
random draw comes from ``numpy.random.Generator`` streams spawned from the scenario's seed
(``MeasurementStream``). ``twmr_mj.lockstep.engine`` is this loop's batched twin: a change of
the step's semantics must be made there too (tests/test_lockstep_*.py compare them).
"""

from __future__ import annotations

import functools
import math
import signal
import threading
from collections.abc import Callable, Generator, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

import mujoco
import numpy as np

from twmr_mj import plugins
from twmr_mj.actuator import Actuator, Drive, traction_limit
from twmr_mj.analytic_plant import AnalyticPlant
from twmr_mj.angles import yaw_from_quat_wxyz
from twmr_mj.controllers.adaptive import make_adaptive
from twmr_mj.controllers.backstepping import Backstepping
from twmr_mj.controllers.fuzzy import FuzzySlidingTerm
from twmr_mj.controllers.sliding import BFSMC, BSMC, PIVelocity
from twmr_mj.estimator import EKF
from twmr_mj.frames import FRAME_FIELDS, FRAME_INDEX, Recorder, TraceRecorder
from twmr_mj.metrics import MetricsAccumulator
from twmr_mj.params import RobotParams
from twmr_mj.plant import SCENE_XML, Plant
from twmr_mj.plant_api import RobotPlant
from twmr_mj.plugins import InnerLoop
from twmr_mj.scenario import Scenario

__all__ = ["FRAME_FIELDS", "FRAME_INDEX", "INTERRUPTED", "Actuator", "InnerLoop",
           "MeasurementStream", "Pipeline", "Recorder", "RobotParams", "RunDiverged",
           "RunInterrupted", "RunResult", "TraceRecorder", "build", "finish", "make_controllers",
           "make_inner_loop", "run", "stepper", "steps", "traction_limit"]

Status = Literal["completed", "stopped", "interrupted"]
INTERRUPTED = "interrupted (Ctrl-C)"
"""The stop reason of an interrupted run (``RunResult.status`` is ``"interrupted"``)."""
TWO_PI = 2.0 * math.pi
REF_BLOCK = 1000
"""Control steps per vectorised reference evaluation (bounded memory on long runs)."""


class MeasurementStream:
    """Sensor noise and sensor faults, drawn in blocks so memory stays flat on long runs.

    Three independent streams spawned from the scenario's seed (``SeedSequence.spawn``): pose
    noise, encoder noise, faults. Same seed, same numbers; a fault setting does not change
    the noise draws.
    """

    BLOCK = 1000

    def __init__(self, sc: Scenario, meas_every: int) -> None:
        seeds = np.random.SeedSequence(sc.seed).spawn(3)
        self._pose, self._enc, self._fault = (np.random.default_rng(s) for s in seeds)
        self._std = np.asarray(sc.pose_noise_std)
        self._enc_std = sc.encoder_noise_std
        self._faults = sc.faults
        self._meas_dt = meas_every * sc.control_dt
        self._i = 0  # measurement index
        self._rows: list[tuple[float, float, float, int] | None] = []
        self._pos = 0  # the next row of the block
        self._block: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        self._enc_rows: list[list[float]] = []
        self._enc_block = np.zeros((0, 2))
        self._enc_start = -self.BLOCK

    def _refill(self) -> None:
        n, f = self.BLOCK, self._faults
        noise = self._pose.standard_normal((n, 3)) * self._std
        t = (self._i + np.arange(n)) * self._meas_dt
        lost = (t >= f["dropout_start"]) & (t < f["dropout_end"])
        if f["dropout_probability"] > 0:
            lost |= self._fault.random(n) < f["dropout_probability"]
        hit = np.zeros(n, dtype=bool)
        if f["outlier_probability"] > 0:
            hit = self._fault.random(n) < f["outlier_probability"]
            ang = self._fault.uniform(0, 2 * math.pi, n)
            noise[hit, 0] += f["outlier_size"] * np.cos(ang[hit])
            noise[hit, 1] += f["outlier_size"] * np.sin(ang[hit])
        self._block = (noise, lost, hit)
        self._rows = []  # the block as Python rows, built by the first next() that reads it
        self._pos = 0

    def next(self) -> tuple[float, float, float, int] | None:
        """The next measurement's noise (dx, dy, dtheta, is_outlier), or None if it is lost."""
        if self._pos >= self.BLOCK or self._block is None:
            self._refill()
        if not self._rows:  # the scalar loop's rows; the batch engine reads the arrays (take)
            assert self._block is not None  # set by _refill
            noise, lost, hit = self._block
            self._rows = [None if gone else (a, b, c, int(h)) for (a, b, c), gone, h in
                          zip(noise.tolist(), lost.tolist(), hit.tolist(), strict=True)]
        self._i += 1
        self._pos += 1
        return self._rows[self._pos - 1]

    def take(self, count: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The next ``count`` measurements at once, as ``count`` calls of :meth:`next` give
        them: noise (count, 3) [m, m, rad] (rows of lost ones included, unused), lost (count,)
        and outlier (count,) flags. For the batch engine, which lays them out per block."""
        noise = np.empty((count, 3))
        lost = np.empty(count, dtype=bool)
        hit = np.empty(count, dtype=bool)
        done = 0
        while done < count:
            if self._pos >= self.BLOCK or self._block is None:
                self._refill()
            assert self._block is not None  # set by the first _refill
            b_noise, b_lost, b_hit = self._block
            m = min(count - done, self.BLOCK - self._pos)
            sl = slice(self._pos, self._pos + m)
            noise[done:done + m] = b_noise[sl]
            lost[done:done + m] = b_lost[sl]
            hit[done:done + m] = b_hit[sl]
            done += m
            self._pos += m
            self._i += m
        return noise, lost, hit

    def encoder_noise(self, k: int) -> list[float]:
        """Noise on (phi_R_dot, phi_L_dot) at control step k (k increasing)."""
        j = k - self._enc_start
        if j >= self.BLOCK:
            self._refill_encoder(k)
            j = 0
        return self._enc_rows[j]

    def encoder_block(self, k0: int, rows: int) -> np.ndarray:
        """The encoder noise of steps k0 .. k0 + rows - 1, (rows, 2) [rad/s]: what
        :meth:`encoder_noise` gives for each of them, called in turn (for the batch engine)."""
        out = np.empty((rows, 2))
        done = 0
        while done < rows:
            k = k0 + done
            j = k - self._enc_start
            if j >= self.BLOCK:
                self._refill_encoder(k)
                j = 0
            m = min(rows - done, self.BLOCK - j)
            out[done:done + m] = self._enc_block[j:j + m]
            done += m
        return out

    def _refill_encoder(self, k: int) -> None:
        self._enc_start = k
        self._enc_block = self._enc.standard_normal((self.BLOCK, 2)) * self._enc_std
        self._enc_rows = self._enc_block.tolist()


class RunDiverged(RuntimeError):
    """The run stopped early: non-finite state, MuJoCo warning or tracking error bound."""

    def __init__(self, t: float, reason: str, result: RunResult | None = None,
                 last_good: tuple[float, float, float] | None = None) -> None:
        super().__init__(f"run stopped at t = {t:.3f} s: {reason}")
        self.t = t
        self.reason = reason
        self.result = result
        self.last_good = last_good


class RunInterrupted(RunDiverged):
    """Ctrl-C during a run: recorders closed, ``.result`` holds the metrics so far."""


@dataclass
class RunResult:
    """What a run produced.

    ``status``: ``"completed"``, ``"stopped"`` (``stop_reason`` says why: non-finite state,
    MuJoCo warning, tracking error bound) or ``"interrupted"`` (Ctrl-C). ``t_stop`` is the
    simulated time reached, ``last_good`` the last finite pose seen before a non-finite stop
    (else the start pose).
    """

    scenario: Scenario
    metrics: dict[str, float]
    counts: dict[str, int]
    trace: dict[str, np.ndarray] = field(default_factory=dict)
    completed: bool = True
    stop_reason: str = ""
    status: Status = "completed"
    t_stop: float = math.nan
    last_good: tuple[float, float, float] | None = None

    @property
    def interrupted(self) -> bool:
        return self.status == "interrupted"

    @property
    def message(self) -> str:
        """``run stopped at t = ... s: reason`` (the exception text), or "" if completed."""
        return "" if self.completed else f"run stopped at t = {self.t_stop:.3f} s: " \
            f"{self.stop_reason}"

    def raise_for_status(self) -> RunResult:
        """Self if completed; else raise ``RunInterrupted`` / ``RunDiverged`` (the
        behaviour of ``run``'s default)."""
        if self.status == "interrupted":
            raise RunInterrupted(self.t_stop, self.stop_reason, self, self.last_good)
        if self.status == "stopped":
            raise RunDiverged(self.t_stop, self.stop_reason, self, self.last_good)
        return self

    def summary(self) -> dict[str, Any]:
        return {"scenario": self.scenario.name, "controller": self.scenario.controller,
                "estimator": self.scenario.estimator, "plant": self.scenario.plant,
                "seed": self.scenario.seed, "duration": self.scenario.duration,
                "completed": self.completed, "stop_reason": self.stop_reason,
                "metrics": self.metrics, "counts": self.counts}


# ---- build -----------------------------------------------------------------------------------
def make_inner_loop(sc: Scenario, nominal: RobotParams) -> InnerLoop:
    """The scenario's inner loop on the nominal model."""
    return make_controllers(sc, nominal)[1]


Command = Callable[..., tuple[float, ...]]
"""``command(x_r, y_r, th_r, v_r, w_r, v_r_dot, w_r_dot, x, y, th, v, w)`` -> (v_c, w_c,
v_c_dot, w_c_dot, ...): the outer loop (backstepping, eq 4.18, or a plug-in's)."""


def make_controllers(sc: Scenario, nominal: RobotParams) -> tuple[Command, InnerLoop]:
    """The scenario's outer loop command and inner loop, on the nominal model."""
    g = sc.gains.get(sc.controller, {})
    dt = sc.control_dt
    command: Command = Backstepping(**sc.gains["backstepping"]).command
    inner: Any
    if sc.controller == "bsmc":
        inner = BSMC(g["beta_v"], g["beta_w"], g["k_v"], g["k_w"], g["alpha"], dt,
                     model=nominal)
    elif sc.controller == "bfsmc":
        u1 = FuzzySlidingTerm(g["k_s_v"], g["k_sdot_v"], g["k_u_v"])
        u2 = FuzzySlidingTerm(g["k_s_w"], g["k_sdot_w"], g["k_u_w"])
        inner = BFSMC(g["beta_v"], g["beta_w"], u1.fast, u2.fast, dt, model=nominal)
    elif sc.controller in ("absmc", "abfsmc"):  # issue 17: base gains + adaptation law
        inner = make_adaptive(sc.controller, sc.gains, dt, nominal)
    elif sc.controller == "pi":
        inner = _Surfaceless(PIVelocity(g["kp_v"], g["ki_v"], g["kp_w"], g["ki_w"], dt,
                                        model=nominal))
    else:
        key = plugins.gains_key(sc.controller)
        ctl = plugins.make(sc.controller, sc.gains.get(key, {}), dt, nominal)
        if isinstance(ctl, plugins.OuterLoop):
            command = _seven(ctl.command)

        inner = ctl if all(hasattr(ctl, a) for a in ("s1", "s2", "u1", "u2")) \
            else _Surfaceless(ctl)
    return command, inner


def _seven(own: Command) -> Command:
    """A plug-in's (v_c, w_c, v_c_dot, w_c_dot) command padded to the 7 values the loop
    unpacks (backstepping's also gives the robot-frame errors)."""
    def command(*args: float) -> tuple[float, ...]:
        v_c, w_c, v_c_dot, w_c_dot = own(*args)[:4]
        return v_c, w_c, v_c_dot, w_c_dot, 0.0, 0.0, 0.0
    return command


def switching_gains(sc: Scenario, inner: Any) -> Callable[[], tuple[float, float]]:
    """The frame's ``k_v``, ``k_w`` (``frames.FRAME_FIELDS``): a function giving the switching
    gain of each channel in use, read after the step's torque. The adaptive loops publish K_n
    there (their ``adaptation``), BSMC's gains are read live (a gain-scheduling agent changes
    them, ``twmr_mj.envs``), BFSMC's are the scenario's output gains k_u_v, k_u_w; NaN for a
    loop without switching gains."""
    ad = getattr(inner, "adaptation", None)
    if ad is not None:
        return lambda: (ad.k_v, ad.k_w)
    if sc.controller == "bsmc" and hasattr(inner, "k_v"):  # (an agent's wrapper has none)
        return lambda: (inner.k_v, inner.k_w)
    fixed = ((float(sc.gains["bfsmc"]["k_u_v"]), float(sc.gains["bfsmc"]["k_u_w"]))
             if sc.controller == "bfsmc" else (math.nan, math.nan))
    return lambda: fixed


class _Surfaceless:
    """An inner loop without sliding surfaces seen through the frame fields (they read 0)."""

    def __init__(self, inner: Any) -> None:
        self._inner = inner
        self.s1 = self.s2 = self.u1 = self.u2 = 0.0
        self.torque = inner.torque
        self.notify_saturation = inner.notify_saturation


@dataclass
class Pipeline:
    """Everything one run's control loop needs, wired by ``build`` (nothing here is hot)."""

    sc: Scenario
    nominal: RobotParams
    plant: RobotPlant
    physics_step: Callable[[], None]
    reference_rows: Callable[[int], list[list[float]]]
    command: Command
    inner: InnerLoop
    ekf: EKF
    metrics: MetricsAccumulator
    actuator: Actuator
    drive: Drive
    measurements: MeasurementStream
    sinks: list[Recorder]
    strides: list[int]
    trace: TraceRecorder | None
    progress: Callable[[float], None] | None
    n_steps: int
    meas_every: int
    onboard: Any = None  # issue 16: twmr_mj.localisation.onboard.Onboard for estimator "fused"


def build(sc: Scenario, *, trace_every: float | None = None,
          progress: Callable[[float], None] | None = None,
          plant_params: RobotParams | None = None, recorders: Sequence[Recorder] = (),
          physics: str = "mujoco") -> Pipeline:
    """Wire one run (the arguments are ``run``'s); the plant is reset to the start pose."""
    nominal = sc.nominal_params()  # RobotParams() unless the scenario names a robot file
    plant = _make_plant(sc, plant_params or sc.plant_params(), physics)
    ref = sc.make_reference()
    x0r, y0r, th0r = ref.initial_pose()
    dx, dy, dth = sc.initial_offset
    plant.reset(x0r + dx, y0r + dy, th0r + dth)
    command, inner = make_controllers(sc, nominal)
    sig = sc.pose_noise_std
    ekf = EKF(sc.ekf["sigma_v"], sc.ekf["sigma_w"], max(sig[0], 1e-6), max(sig[1], 1e-6),
              max(sig[2], 1e-6), x0=plant.pose(),
              gate=sc.ekf["gate"] if sc.ekf["gate"] > 0 else None,
              reacquire_after=int(sc.ekf.get("reacquire_after", 0)))
    torque_mode = sc.plant == "torque"
    if torque_mode:  # ideal torques: switch the motors off, drive the joints directly
        plant.disable_motors()
    plant.set_wheel_friction(*sc.friction)
    faults = sc.faults
    # the floor's traction limit only exists where there is a floor (not in the analytic plant)
    actuator = Actuator(nominal, torque_mode=torque_mode,
                        voltage_limit=(faults["voltage_limit_right"],
                                       faults["voltage_limit_left"]),
                        torque_limit=traction_limit(nominal) if physics == "mujoco"
                        else math.inf)
    dof_r, dof_l = plant.wheel_dofs
    dt = sc.control_dt
    n_steps = round(sc.duration / dt)
    meas_every = max(1, round(1.0 / (sc.pose_rate * dt)))
    trace = TraceRecorder(1.0 / trace_every) if trace_every else None
    sinks = [*recorders, *([trace] if trace is not None else [])]
    if recorders and not isinstance(plant, Plant):
        raise ValueError("recorders need the MuJoCo plant (physics='mujoco')")
    sample_array = ref.sample_array

    def reference_rows(k: int) -> list[list[float]]:  # REF_BLOCK rows from step k, t = k dt
        rows: list[list[float]] = sample_array(np.arange(k, min(k + REF_BLOCK, n_steps))
                                               * dt).tolist()
        return rows

    return Pipeline(
        sc=sc, nominal=nominal, plant=plant, physics_step=_physics_step(sc, plant),
        reference_rows=reference_rows, command=command, inner=inner, ekf=ekf,
        metrics=MetricsAccumulator(sc.control_dt, steady_from=sc.duration / 2),
        actuator=actuator,
        drive=actuator.driver(plant.ctrl, plant.qfrc_applied, dof_r, dof_l),
        measurements=MeasurementStream(sc, meas_every), sinks=sinks,
        strides=[1 if r.rate is None else max(1, round(1.0 / (r.rate * dt))) for r in sinks],
        trace=trace, progress=progress, n_steps=n_steps, meas_every=meas_every,
        onboard=_onboard(sc, plant, nominal))


def _onboard(sc: Scenario, plant: RobotPlant, nominal: RobotParams) -> Any:
    """The robot's own sensors and the fused EKF (issue 16), for ``estimator = "fused"``."""
    if sc.estimator != "fused":
        return None
    if not isinstance(plant, Plant):
        raise ValueError("estimator 'fused' needs the MuJoCo plant (physics='mujoco')")
    from twmr_mj.localisation.onboard import Onboard

    return Onboard(plant.model, plant.data, nominal, sc.control_dt, sc.robot_sensors,
                   sc.fused, sc.seed, plant.pose(), plant.wheel_angles())


def _make_plant(sc: Scenario, params: RobotParams, physics: str) -> RobotPlant:
    plant: RobotPlant
    if physics == "mujoco":
        # the scene (issue 16: plain or arena) and [ground] (issue 16): this plant only
        scene = SCENE_XML if sc.scene == "plain" else _scene_path(sc.scene)
        plant = Plant(params, scene, ground=sc.ground)
    elif physics == "analytic":
        if sc.ground is not None:
            raise ValueError("a scenario with [ground] needs physics = mujoco (the analytic "
                             "plant has a flat floor)")
        plant = AnalyticPlant(params, "simplified", sc.physics_dt)
    else:
        raise ValueError(f"physics = {physics!r}: expected mujoco or analytic")
    plant.set_timestep(sc.physics_dt)
    return plant


def _scene_path(scene: str) -> Any:
    """models/twmr/<scene>.xml (issue 16: ``arena``)."""
    from twmr_mj.plant import MODEL_DIR

    return MODEL_DIR / f"{scene}.xml"


def _physics_step(sc: Scenario, plant: RobotPlant) -> Callable[[], None]:
    """n_substeps physics steps, as one call without arguments."""
    if isinstance(plant, Plant):
        return functools.partial(mujoco.mj_step, plant.model, plant.data, sc.n_substeps)
    return functools.partial(plant.step, sc.n_substeps)


# ---- step ------------------------------------------------------------------------------------
@dataclass
class _Stop:
    """How ``steps`` ended: the last step index k, its time, and a reason ("" = completed)."""

    k: int
    t: float
    reason: str
    interrupted: bool
    last_good: tuple[float, float, float]
    n_measurements: int
    n_dropped: int
    n_outliers: int


def steps(p: Pipeline) -> _Stop:
    """The control loop (hot: everything is a local, the step body is written out)."""
    try:
        next(stepper(p))
    except StopIteration as done:
        stop: _Stop = done.value
        return stop
    raise AssertionError("stepper(p) without pause_every yields nothing")  # pragma: no cover


def stepper(p: Pipeline, pause_every: int = 0) -> Generator[int, None, _Stop]:
    """The control loop as a generator: ``steps`` runs it through; with ``pause_every = n``
    it yields the step index k at every n-th control step, after the outer loop's command
    and before the inner loop's torque (where a learning environment observes and acts,
    ``twmr_mj.envs``), and returns the ``_Stop`` when the run ends."""
    sc, plant = p.sc, p.plant
    dof_r, dof_l = plant.wheel_dofs
    td_step, td_until, td_amp, td_omega = sc.torque_disturbance
    has_torque_dist = bool(td_step or td_amp)
    fx, fx_start, fx_end, fy, fy_start, fy_end = sc.force_disturbance
    has_force = bool(fx or fy)
    slip_vx, slip_x0, slip_x1, slip_vy, slip_y0, slip_y1 = sc.slip_disturbance
    has_slip = bool(slip_vx or slip_vy)
    xfrc = plant.chassis_wrench()
    qp_root = plant.root_qpos_adr
    R, L = p.nominal.R, p.nominal.L  # odometry on the controllers' model
    dt = sc.control_dt
    n_steps, meas_every = p.n_steps, p.meas_every
    enc_std = sc.encoder_noise_std
    max_error = sc.max_error
    max_error_sq = max_error * max_error
    sinks, strides = p.sinks, p.strides
    frame_stride = math.gcd(*strides) if sinks else 0
    progress = p.progress
    progress_stride = max(1, n_steps // 100)
    measurements = p.measurements
    # The encoders and the pose are qvel / qpos, not MuJoCo's sensors (encoder_*_speed,
    # pose_*): mj_step evaluates the sensors before it integrates, so after the step
    # sensordata lags qpos / qvel by one physics step (measured: 0.16 rad/s on a wheel, 1e-6 m).
    # Current sensors need mj_step split into mj_step1 (sensors) / mj_step2, which gives the
    # same state bit for bit but two more binding calls per control step, a second mj_step1
    # after the slip disturbance moves qpos, and nothing to read on the analytic plant.
    qpos, qvel, qfrc = plant.qpos, plant.qvel, plant.qfrc_applied
    n_dropped = n_outliers = 0
    nan_step = round(sc.faults["nan_at"] / dt) if sc.faults["nan_at"] > 0 else -1
    q_good = qpos.tolist()  # the last state that was finite
    last_good: tuple[float, float, float] = plant.pose()
    half_r, r_over_2l = 0.5 * R, R / (2.0 * L)
    z = plant.pose()
    counts_meas = 0
    isfinite = math.isfinite
    atan2, hypot, sin, cos, remainder = math.atan2, math.hypot, math.sin, math.cos, \
        math.remainder
    wheel_r, wheel_l = plant.wheel_qpos_adr
    covariance_terms = p.ekf.covariance_terms
    onboard = p.onboard  # issue 16: the fused estimator's sensors and EKF, or None
    onboard_step = onboard.step if onboard is not None else None
    if onboard is not None:
        covariance_terms = onboard.ekf.covariance_terms
    single_sink = len(sinks) == 1 and strides[0] == frame_stride
    write_one = sinks[0].write if sinks else _no_sink
    surfaces: Any = p.inner  # s1 s2 u1 u2: every inner loop has them (make_controllers)
    gains_now = switching_gains(sc, p.inner)  # the frame's k_v, k_w
    # The reference in blocks: one vectorised evaluation per REF_BLOCK steps (t = k dt exactly)
    reference_rows = p.reference_rows
    block_start = 0
    ref_rows = reference_rows(0)
    command, inner, drive, physics_step = p.command, p.inner, p.drive, p.physics_step
    torque = inner.torque
    notify = inner.notify_saturation
    update_metrics = p.metrics.update
    ekf = p.ekf
    ekf_predict, ekf_update = ekf.predict, ekf.update
    use_ekf, use_measurement = sc.estimator == "ekf", sc.estimator == "measurement"
    warning_count = plant.warning_count
    t = 0.0
    k = 0
    reason = ""
    interrupted = False
    try:
        for k in range(n_steps):
            t = k * dt
            q = qpos.tolist()
            qv = qvel.tolist()
            x, y = q[qp_root], q[qp_root + 1]
            qw, qx, qy, qz = q[qp_root + 3], q[qp_root + 4], q[qp_root + 5], q[qp_root + 6]
            th = atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
            if k == nan_step:  # faults.nan_at: a non-finite wheel speed (tests the stop path)
                qvel[dof_r] = math.nan
                qv = qvel.tolist()
            if not isfinite(x + y + th + qv[dof_r] + qv[dof_l]):  # NaN and inf propagate
                last_good = _pose_of(q_good, qp_root)
                reason = (f"non-finite state; last good pose x = {last_good[0]:.4f} m, "
                          f"y = {last_good[1]:.4f} m, theta = {last_good[2]:.4f} rad")
                break
            q_good = q
            phr, phl = qv[dof_r], qv[dof_l]
            if enc_std:
                en = measurements.encoder_noise(k)
                phr_m, phl_m = phr + en[0], phl + en[1]
            else:
                phr_m, phl_m = phr, phl
            v = half_r * (phr_m + phl_m)  # eq 3.9-3.10 from the encoders
            w = r_over_2l * (phr_m - phl_m)
            # sensors and estimator
            have_z = k % meas_every == 0
            if have_z:
                counts_meas += 1
                n = measurements.next()
                if n is None:  # a dropout
                    have_z = False
                    n_dropped += 1
                else:
                    z = (x + n[0], y + n[1], th + n[2])
                    n_outliers += n[3]
            if k:
                ekf_predict(v, w, dt)
            if have_z:
                ekf_update(z[0], z[1], z[2])
            if onboard_step is not None:
                xh, yh, thh = onboard_step(k, t, q[wheel_r], q[wheel_l])
            elif use_ekf:
                xh, yh, thh = ekf.state
            elif use_measurement:
                xh, yh, thh = z
            else:
                xh, yh, thh = x, y, th
            # reference and controllers
            j = k - block_start
            if j == REF_BLOCK:
                block_start = k
                j = 0
                ref_rows = reference_rows(k)
            x_r, y_r, th_r, v_r, w_r, v_r_dot, w_r_dot = ref_rows[j]
            v_c, w_c, v_c_dot, w_c_dot, _, _, _ = command(x_r, y_r, th_r, v_r, w_r, v_r_dot,
                                                          w_r_dot, xh, yh, thh, v, w)
            if pause_every and k % pause_every == 0:
                yield k
            tau_r, tau_l = torque(v_c, w_c, v_c_dot, w_c_dot, v, w)
            # disturbances (eq 5.4 on both wheel joints; eq 5.5 on the chassis)
            if has_torque_dist:
                tau_d = td_step if t < td_until else td_amp * sin(td_omega * t)
                qfrc[dof_r] = tau_d
                qfrc[dof_l] = tau_d
            else:
                tau_d = 0.0
            if has_force:
                xfrc[0] = fx if fx_start <= t <= fx_end else 0.0
                xfrc[1] = fy if fy_start <= t <= fy_end else 0.0
            tau_r, tau_l, vr, vl, sat = drive(tau_r, tau_l, phr_m, phl_m, tau_d)
            notify(sat)
            update_metrics(t, x, y, th, x_r, y_r, th_r, tau_r, tau_l, sat)
            if frame_stride and k % frame_stride == 0:
                # one frame in FRAME_FIELDS order, written out here (a call with its ~30
                # arguments cost more than the tuple); eq 4.4 errors in the robot frame
                c_th, s_th = cos(th), sin(th)
                xe_w, ye_w = x_r - x, y_r - y
                frame = (t, x, y, th, x_r, y_r, th_r, xh, yh, thh, z[0], z[1], z[2],
                         c_th * xe_w + s_th * ye_w, c_th * ye_w - s_th * xe_w,
                         remainder(th_r - th, TWO_PI), hypot(xe_w, ye_w),
                         tau_r, tau_l, vr, vl, surfaces.s1, surfaces.s2, surfaces.u1,
                         surfaces.u2,
                         v, w, v_c, w_c, q[qp_root + 2], q[qp_root + 3], q[qp_root + 4],
                         q[qp_root + 5], q[qp_root + 6], q[wheel_r], q[wheel_l],
                         *covariance_terms(), 1.0 if have_z else 0.0, 1.0 if sat else 0.0,
                         *gains_now())
                if single_sink:
                    write_one(frame)
                else:
                    for sink, stride in zip(sinks, strides, strict=True):
                        if k % stride == 0:
                            sink.write(frame)
            if (x_r - x) ** 2 + (y_r - y) ** 2 > max_error_sq:
                reason = (f"tracking error {hypot(x_r - x, y_r - y):.3f} m passed the bound "
                          f"limits.max_error = {max_error} m")
                break
            if has_slip:  # eq 5.5 as a kinematic slip: the chassis moves by f dt on top
                if slip_vx and slip_x0 <= t <= slip_x1:
                    qpos[qp_root] += slip_vx * dt
                if slip_vy and slip_y0 <= t <= slip_y1:
                    qpos[qp_root + 1] += slip_vy * dt
            physics_step()
            if progress is not None and k % progress_stride == 0:
                progress(k / n_steps)
            if k % 1000 == 999 and warning_count():
                reason = plant.warning_text()
                break
    except KeyboardInterrupt:
        reason = INTERRUPTED
        interrupted = True
    return _Stop(k, t, reason, interrupted, last_good, counts_meas, n_dropped, n_outliers)


# ---- finish ----------------------------------------------------------------------------------
def finish(p: Pipeline, stop: _Stop) -> RunResult:
    """Close the sinks (once, with the result) and say how the run ended."""
    plant, ekf, act = p.plant, p.ekf, p.actuator
    reason = stop.reason
    previous_handler = _second_interrupt_exits() if stop.interrupted else None
    if not reason and plant.warning_count():
        reason = plant.warning_text()
    if p.progress is not None:
        p.progress(1.0)
    status: Status = "interrupted" if stop.interrupted else "stopped" if reason else "completed"
    result = RunResult(
        scenario=p.sc, metrics=p.metrics.result(),
        counts={"steps": stop.k + 1 if reason else p.n_steps,
                "saturated_steps": act.saturated_steps,
                "ekf_updates": ekf.n_updates, "ekf_rejected": ekf.n_rejected,
                "measurements": stop.n_measurements, "mujoco_warnings": plant.warning_count(),
                "saturated_steps_right": act.saturated_right,
                "saturated_steps_left": act.saturated_left,
                "dropped_measurements": stop.n_dropped, "outliers_injected": stop.n_outliers,
                "ekf_predict_only": ekf.n_predict_only,
                "ekf_reacquired": ekf.n_reacquired,
                **(p.onboard.counts() if p.onboard is not None else {})},
        trace=p.trace.columns() if p.trace is not None else {},
        completed=not reason, stop_reason=reason, status=status,
        t_stop=stop.t if reason else p.sc.duration, last_good=stop.last_good)
    for sink in p.sinks:
        sink.close(result)
    if previous_handler is not None:
        signal.signal(signal.SIGINT, previous_handler)
    return result


def run(sc: Scenario, *, trace_every: float | None = None,
        progress: Callable[[float], None] | None = None,
        plant_params: RobotParams | None = None,
        recorders: Sequence[Recorder] = (),
        physics: str = "mujoco", raise_on_stop: bool = True) -> RunResult:
    """Run one scenario: ``build``, ``steps``, ``finish``.

    Args:
        sc: the scenario.
        trace_every: keep a time series sample every this many seconds (None: no trace).
        progress: called with the fraction done, about 100 times per run.
        plant_params: the MuJoCo plant's parameters (default: the nominal ones; the controllers
            always keep the nominal ``sc.nominal_params()``: the scenario's robot, by default
            the thesis's ``RobotParams()``).
        recorders: sinks that get a frame at their own rate (see ``Recorder``).
        physics: ``"mujoco"`` (default) or ``"analytic"``: the thesis-style analytic plant
            (``twmr_mj.analytic_plant``, simplified model eq 3.35-3.38, RK4), for comparison.
        raise_on_stop: raise for a run that did not complete (default, as before); False
            returns the ``RunResult`` whatever its ``status``.

    Returns:
        The metrics and counts (and the trace if asked), with ``status``.

    Raises:
        RunDiverged: (``raise_on_stop``) the state turned non-finite, MuJoCo warned, or the
            tracking error passed ``limits.max_error``; ``.result`` holds the metrics up to
            that time. ``RunInterrupted`` (a subclass) after Ctrl-C.
    """
    p = build(sc, trace_every=trace_every, progress=progress, plant_params=plant_params,
              recorders=recorders, physics=physics)
    for r in p.sinks:
        r.open(sc, p.plant)  # type: ignore[arg-type]  # only the trace sees the analytic plant
    if p.onboard is not None:  # issue 16: a sink that shows the lidar and the map
        for r in p.sinks:
            if hasattr(r, "attach_onboard"):
                r.attach_onboard(p.onboard)
    try:
        stop = steps(p)
    except BaseException:
        for sink in p.sinks:
            sink.close(None)
        raise
    result = finish(p, stop)
    return result.raise_for_status() if raise_on_stop else result


def _second_interrupt_exits() -> Any:
    """After a first Ctrl-C the run winds down (recorders close); a second one ends the
    process at once (the default SIGINT action), however long that takes. Returns the
    previous handler, which the loop puts back once the recorders are closed."""
    if threading.current_thread() is not threading.main_thread():
        return None
    return signal.signal(signal.SIGINT, signal.SIG_DFL)


def _no_sink(frame: tuple[float, ...]) -> None:
    """Where frames would go in a run without recorders (never called: frame_stride is 0)."""


def _pose_of(q: list[float], a: int) -> tuple[float, float, float]:
    """(x, y, yaw) from a qpos list whose free joint starts at index a."""
    return q[a], q[a + 1], yaw_from_quat_wxyz(q[a + 3], q[a + 4], q[a + 5], q[a + 6])

