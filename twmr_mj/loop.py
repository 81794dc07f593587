"""The closed loop: one scenario run on the MuJoCo plant.

One control step (every ``control_dt``; time is the integer step count k, t = k control_dt)::

    reference(t) -> sensors (encoders every step; noisy pose at pose_rate)
      -> EKF predict (odometry v, w) [+ update when a pose arrives]
      -> backstepping (eq 4.18) on the estimate / measurement / true pose
      -> inner loop (BSMC | BFSMC | PI) -> wheel torques
      -> disturbances (eq 5.4 wheel torque, chassis force, eq 5.5 kinematic slip)
      -> actuator: voltage = Ra tau / (N kt) + kb N phi_dot (eq 3.46 inverted, nominal
         parameters), clipped to the supply; or, in the ideal-torque plant, torque straight to
         the wheel joints, clipped to the traction limit -> mj_step x n_substeps -> metrics

The ideal-torque plant is the thesis's setting (no motor), but a wheel still cannot pass more
torque to the floor than friction allows: mu N_w R with the static wheel load
N_w = m g (1 - d / caster_x) / 2 (39.2 N) and mu = 1, i.e. 2.94 N m. Beyond that it only spins the
wheel (and, unclipped, makes the contact solver diverge), so the torque is clipped there and
the clipping counted as saturation.

The pieces know nothing of each other; this module wires them. The inner loops get the wheel
odometry (v, w) from the encoders, as on a real robot. Every random draw comes from
``numpy.random.Generator`` streams spawned from the scenario's seed (``MeasurementStream``).
"""

from __future__ import annotations

import functools
import math
import signal
import threading
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

import mujoco
import numpy as np

from twmr_mj.analytic_plant import AnalyticPlant
from twmr_mj.angles import yaw_from_quat_wxyz
from twmr_mj.controllers.backstepping import Backstepping
from twmr_mj.controllers.fuzzy import FuzzySlidingTerm
from twmr_mj.controllers.sliding import BFSMC, BSMC, PIVelocity
from twmr_mj.estimator import EKF
from twmr_mj.metrics import MetricsAccumulator
from twmr_mj.params import RobotParams
from twmr_mj.plant import Plant
from twmr_mj.scenario import Scenario

FRAME_FIELDS = ("t", "x", "y", "theta", "x_r", "y_r", "theta_r", "x_hat", "y_hat", "theta_hat",
                "z_x", "z_y", "z_theta", "x_e", "y_e", "theta_e", "e", "tau_r", "tau_l",
                "volt_r", "volt_l", "s1", "s2", "u1", "u2", "v", "w", "v_c", "w_c",
                "z", "qw", "qx", "qy", "qz", "phi_r", "phi_l", "p_xx", "p_xy", "p_yy",
                "p_thth", "new_measurement", "saturated")
"""The fields of one frame handed to recorders, in order (SI units; pose errors in the robot
frame, eq 4.4; (z, qw..qz) the chassis body's height and orientation quaternion; p_* entries of
the EKF covariance; new_measurement 1.0 on a step where a pose measurement arrived)."""
FRAME_INDEX = {name: i for i, name in enumerate(FRAME_FIELDS)}


class Recorder(Protocol):
    """A sink for frames: the trace, the rerun logger, the MCAP writer.

    ``rate`` is the wanted frame rate [Hz] (None: every control step). The loop calls
    ``open`` before the first step, ``write`` with a tuple in ``FRAME_FIELDS`` order at that
    rate, and ``close`` exactly once at the end, also when the run stops early or is
    interrupted (so a recording is always finalised).
    """

    rate: float | None

    def open(self, scenario: Scenario, plant: Plant) -> None: ...

    def write(self, frame: tuple[float, ...]) -> None: ...

    def close(self, result: RunResult | None) -> None: ...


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
        self._enc_rows: list[list[float]] = []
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
        self._rows = [None if gone else (a, b, c, int(h)) for (a, b, c), gone, h in
                      zip(noise.tolist(), lost.tolist(), hit.tolist(), strict=True)]
        self._rows.reverse()  # pop() from the end

    def next(self) -> tuple[float, float, float, int] | None:
        """The next measurement's noise (dx, dy, dtheta, is_outlier), or None if it is lost."""
        if not self._rows:
            self._refill()
        self._i += 1
        return self._rows.pop()

    def encoder_noise(self, k: int) -> list[float]:
        """Noise on (phi_R_dot, phi_L_dot) at control step k (k increasing)."""
        j = k - self._enc_start
        if j >= self.BLOCK:
            self._enc_start = k
            j = 0
            self._enc_rows = (self._enc.standard_normal((self.BLOCK, 2))
                              * self._enc_std).tolist()
        return self._enc_rows[j]


class TraceRecorder:
    """Keeps frames in memory as columns (for plots and tests)."""

    def __init__(self, rate: float | None) -> None:
        self.rate = rate
        self.rows: list[tuple[float, ...]] = []

    def open(self, scenario: Scenario, plant: Plant) -> None:
        self.rows = []

    def write(self, frame: tuple[float, ...]) -> None:
        self.rows.append(frame)

    def close(self, result: RunResult | None) -> None:
        pass

    def columns(self) -> dict[str, np.ndarray]:
        if not self.rows:
            return {}
        return dict(zip(FRAME_FIELDS, np.array(self.rows).T, strict=True))


class RunDiverged(RuntimeError):
    """The run stopped early: non-finite state, MuJoCo warning or tracking error bound."""

    def __init__(self, t: float, reason: str, result: RunResult | None = None,
                 last_good: tuple[float, float, float] | None = None) -> None:
        super().__init__(f"run stopped at t = {t:.3f} s: {reason}")
        self.t = t
        self.reason = reason
        self.result = result
        self.last_good = last_good


INTERRUPTED = "interrupted (Ctrl-C)"
REF_BLOCK = 1000
"""Control steps per vectorised reference evaluation (bounded memory on long runs)."""


class RunInterrupted(RunDiverged):
    """Ctrl-C during a run: recorders closed, ``.result`` holds the metrics so far."""


class InnerLoop(Protocol):
    s1: float
    s2: float
    u1: float
    u2: float

    def torque(self, v_c: float, w_c: float, v_c_dot: float, w_c_dot: float, v: float,
               w: float) -> tuple[float, float]: ...

    def notify_saturation(self, saturated: bool) -> None: ...


@dataclass
class RunResult:
    """What a run produced."""

    scenario: Scenario
    metrics: dict[str, float]
    counts: dict[str, int]
    trace: dict[str, np.ndarray] = field(default_factory=dict)
    completed: bool = True
    stop_reason: str = ""

    def summary(self) -> dict[str, Any]:
        return {"scenario": self.scenario.name, "controller": self.scenario.controller,
                "estimator": self.scenario.estimator, "plant": self.scenario.plant,
                "seed": self.scenario.seed, "duration": self.scenario.duration,
                "completed": self.completed, "stop_reason": self.stop_reason,
                "metrics": self.metrics, "counts": self.counts}


def make_inner_loop(sc: Scenario, nominal: RobotParams) -> InnerLoop:
    """The scenario's inner loop on the nominal model."""
    g = sc.gains[sc.controller]
    dt = sc.control_dt
    if sc.controller == "bsmc":
        return BSMC(g["beta_v"], g["beta_w"], g["k_v"], g["k_w"], g["alpha"], dt, model=nominal)
    if sc.controller == "bfsmc":
        u1 = FuzzySlidingTerm(g["k_s_v"], g["k_sdot_v"], g["k_u_v"])
        u2 = FuzzySlidingTerm(g["k_s_w"], g["k_sdot_w"], g["k_u_w"])
        return BFSMC(g["beta_v"], g["beta_w"], u1.fast, u2.fast, dt, model=nominal)
    return _PIAdapter(PIVelocity(g["kp_v"], g["ki_v"], g["kp_w"], g["ki_w"], dt, model=nominal))


class _PIAdapter:
    """PIVelocity seen through the InnerLoop protocol (no surfaces: they read as 0)."""

    def __init__(self, pi: PIVelocity) -> None:
        self._pi = pi
        self.s1 = self.s2 = self.u1 = self.u2 = 0.0
        self.torque = pi.torque
        self.notify_saturation = pi.notify_saturation


def run(sc: Scenario, *, trace_every: float | None = None,
        progress: Callable[[float], None] | None = None,
        plant_params: RobotParams | None = None,
        recorders: Sequence[Recorder] = (),
        physics: str = "mujoco") -> RunResult:
    """Run one scenario.

    Args:
        sc: the scenario.
        trace_every: keep a time series sample every this many seconds (None: no trace).
        progress: called with the fraction done, about 100 times per run.
        plant_params: the MuJoCo plant's parameters (default: the nominal ones; the controllers
            always keep the nominal ``RobotParams()``).
        recorders: sinks that get a frame at their own rate (see ``Recorder``).
        physics: ``"mujoco"`` (default) or ``"analytic"``: the thesis-style analytic plant
            (``twmr_mj.analytic_plant``, simplified model eq 3.35-3.38, RK4), for comparison.

    Returns:
        The metrics and counts (and the trace if asked).

    Raises:
        RunDiverged: the state turned non-finite, MuJoCo warned, or the tracking error passed
            ``limits.max_error``; ``.result`` holds the metrics up to that time.
    """
    nominal = RobotParams()
    plant: Plant | AnalyticPlant
    if physics == "mujoco":
        plant = Plant(plant_params or sc.plant_params())
        physics_step = functools.partial(mujoco.mj_step, plant.model, plant.data, sc.n_substeps)
    elif physics == "analytic":
        plant = AnalyticPlant(plant_params or sc.plant_params(), "simplified", sc.physics_dt)
        physics_step = functools.partial(plant.step, sc.n_substeps)
    else:
        raise ValueError(f"physics = {physics!r}: expected mujoco or analytic")
    model, data = plant.model, plant.data
    if abs(model.opt.timestep - sc.physics_dt) > 0:
        model.opt.timestep = sc.physics_dt
    ref = sc.make_reference()
    x0r, y0r, th0r = ref.initial_pose()
    dx, dy, dth = sc.initial_offset
    plant.reset(x0r + dx, y0r + dy, th0r + dth)

    outer = Backstepping(**sc.gains["backstepping"])
    inner = make_inner_loop(sc, nominal)
    sig = sc.pose_noise_std
    ekf = EKF(sc.ekf["sigma_v"], sc.ekf["sigma_w"], max(sig[0], 1e-6), max(sig[1], 1e-6),
              max(sig[2], 1e-6), x0=plant.pose(),
              gate=sc.ekf["gate"] if sc.ekf["gate"] > 0 else None,
              reacquire_after=int(sc.ekf.get("reacquire_after", 0)))
    metrics = MetricsAccumulator(sc.control_dt, steady_from=sc.duration / 2)

    torque_mode = sc.plant == "torque"
    if torque_mode:  # ideal torques: switch the motors off, drive the joints directly
        model.actuator_gainprm[:] = 0.0
        model.actuator_biasprm[:] = 0.0
    dof_r, dof_l = plant._wheel_qvel
    model.dof_frictionloss[dof_r], model.dof_frictionloss[dof_l] = sc.friction
    td_step, td_until, td_amp, td_omega = sc.torque_disturbance
    has_torque_dist = bool(td_step or td_amp)
    fx, fx_start, fx_end, fy, fy_start, fy_end = sc.force_disturbance
    has_force = bool(fx or fy)
    slip_vx, slip_x0, slip_x1, slip_vy, slip_y0, slip_y1 = sc.slip_disturbance
    has_slip = bool(slip_vx or slip_vy)
    xfrc = data.xfrc_applied[plant.chassis_id]
    qp_wheel_r, qp_wheel_l = plant._wheel_qpos
    qp_root = plant._root_qpos
    N, kt, kb, Ra = nominal.gear_ratio, nominal.kt, nominal.kb, nominal.Ra
    faults = sc.faults
    v_max_r = faults["voltage_limit_right"] or nominal.supply_voltage
    v_max_l = faults["voltage_limit_left"] or nominal.supply_voltage
    R, L = nominal.R, nominal.L
    volt_per_torque = Ra / (N * kt)
    # the floor's traction limit only exists where there is a floor (not in the analytic plant)
    tau_max = traction_limit(nominal) if physics == "mujoco" else math.inf
    emf = kb * N

    dt = sc.control_dt
    n_steps = round(sc.duration / dt)
    meas_every = max(1, round(1.0 / (sc.pose_rate * dt)))
    enc_std = sc.encoder_noise_std
    max_error = sc.max_error
    max_error_sq = max_error * max_error
    estimator = sc.estimator
    trace = TraceRecorder(1.0 / trace_every) if trace_every else None
    sinks = [*recorders, *([trace] if trace is not None else [])]
    strides = [1 if r.rate is None else max(1, round(1.0 / (r.rate * dt))) for r in sinks]
    frame_stride = math.gcd(*strides) if sinks else 0
    if recorders and not isinstance(plant, Plant):
        raise ValueError("recorders need the MuJoCo plant (physics='mujoco')")
    for r in sinks:
        r.open(sc, plant)  # type: ignore[arg-type]  # only the trace sees the analytic plant
    progress_stride = max(1, n_steps // 100)
    measurements = MeasurementStream(sc, meas_every)
    saturated_steps = sat_right = sat_left = 0
    qpos, qvel, ctrl, qfrc = data.qpos, data.qvel, data.ctrl, data.qfrc_applied
    n_dropped = n_outliers = 0
    nan_step = round(faults["nan_at"] / dt) if faults["nan_at"] > 0 else -1
    q_good = qpos.tolist()  # the last state that was finite
    last_good: tuple[float, float, float] = plant.pose()
    half_r, r_over_2l = 0.5 * R, R / (2.0 * L)
    z = plant.pose()
    counts_meas = 0
    isfinite = math.isfinite
    cos, sin, atan2, hypot = math.cos, math.sin, math.atan2, math.hypot
    # The reference in blocks: one vectorised evaluation per REF_BLOCK steps (t = k dt exactly)
    sample_array = ref.sample_array
    block_start = 0
    ref_rows = sample_array(np.arange(0, min(REF_BLOCK, n_steps)) * dt).tolist()
    command = outer.command
    torque = inner.torque
    notify = inner.notify_saturation
    update_metrics = metrics.update
    ekf_predict, ekf_update = ekf.predict, ekf.update
    use_ekf, use_measurement = estimator == "ekf", estimator == "measurement"
    t = 0.0
    k = 0
    result: RunResult | None = None
    reason = ""
    interrupted = False
    previous_handler = None
    try:
        for k in range(n_steps):
            t = k * dt
            q = qpos.tolist()
            qv = qvel.tolist()
            x, y = q[qp_root], q[qp_root + 1]
            qw, qx, qy, qz = q[qp_root + 3], q[qp_root + 4], q[qp_root + 5], q[qp_root + 6]
            th = atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
            if k == nan_step:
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
            if use_ekf:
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
                ref_rows = sample_array(np.arange(k, min(k + REF_BLOCK, n_steps)) * dt).tolist()
            x_r, y_r, th_r, v_r, w_r, v_r_dot, w_r_dot = ref_rows[j]
            v_c, w_c, v_c_dot, w_c_dot, _, _, _ = command(x_r, y_r, th_r, v_r, w_r, v_r_dot,
                                                          w_r_dot, xh, yh, thh, v, w)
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
            # actuator
            if torque_mode:
                sat = False
                if tau_r > tau_max or tau_r < -tau_max:
                    tau_r = tau_max if tau_r > 0 else -tau_max
                    sat = True
                    sat_right += 1
                if tau_l > tau_max or tau_l < -tau_max:
                    tau_l = tau_max if tau_l > 0 else -tau_max
                    sat = True
                    sat_left += 1
                saturated_steps += sat
                qfrc[dof_r] = tau_r + tau_d
                qfrc[dof_l] = tau_l + tau_d
                vr = vl = 0.0
            else:
                vr = volt_per_torque * tau_r + emf * phr_m
                vl = volt_per_torque * tau_l + emf * phl_m
                sat = False
                if vr > v_max_r or vr < -v_max_r:
                    vr = v_max_r if vr > 0 else -v_max_r
                    sat = True
                    sat_right += 1
                if vl > v_max_l or vl < -v_max_l:
                    vl = v_max_l if vl > 0 else -v_max_l
                    sat = True
                    sat_left += 1
                ctrl[0] = vr
                ctrl[1] = vl
                if sat:
                    # the torque actually delivered (at the measured speed), for the metrics
                    tau_r = (vr - emf * phr_m) / volt_per_torque
                    tau_l = (vl - emf * phl_m) / volt_per_torque
                    saturated_steps += 1
            notify(sat)
            update_metrics(t, x, y, th, x_r, y_r, th_r, tau_r, tau_l, sat)
            if frame_stride and k % frame_stride == 0:
                xe_w, ye_w = x_r - x, y_r - y
                pc = ekf.covariance
                frame = (t, x, y, th, x_r, y_r, th_r, xh, yh, thh, z[0], z[1], z[2],
                         cos(th) * xe_w + sin(th) * ye_w, -sin(th) * xe_w + cos(th) * ye_w,
                         math.remainder(th_r - th, 2 * math.pi), hypot(xe_w, ye_w),
                         tau_r, tau_l, vr, vl, inner.s1, inner.s2, inner.u1, inner.u2,
                         v, w, v_c, w_c, q[qp_root + 2], qw, qx, qy, qz,
                         q[qp_wheel_r], q[qp_wheel_l], float(pc[0, 0]), float(pc[0, 1]),
                         float(pc[1, 1]), float(pc[2, 2]), float(have_z), float(sat))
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
            if k % 1000 == 999 and plant.warning_count():
                reason = _warning_text(plant)
                break
    except KeyboardInterrupt:
        reason = INTERRUPTED
        interrupted = True
        previous_handler = _second_interrupt_exits()
    except BaseException:
        for sink in sinks:
            sink.close(None)
        raise
    if not reason and plant.warning_count():
        reason = _warning_text(plant)
    if progress is not None:
        progress(1.0)
    result = RunResult(
        scenario=sc, metrics=metrics.result(),
        counts={"steps": k + 1 if reason else n_steps, "saturated_steps": saturated_steps,
                "ekf_updates": ekf.n_updates, "ekf_rejected": ekf.n_rejected,
                "measurements": counts_meas, "mujoco_warnings": plant.warning_count(),
                "saturated_steps_right": sat_right, "saturated_steps_left": sat_left,
                "dropped_measurements": n_dropped, "outliers_injected": n_outliers,
                "ekf_predict_only": ekf.n_predict_only,
                "ekf_reacquired": ekf.n_reacquired},
        trace=trace.columns() if trace is not None else {},
        completed=not reason, stop_reason=reason)
    for sink in sinks:
        sink.close(result)
    if previous_handler is not None:
        signal.signal(signal.SIGINT, previous_handler)
    if interrupted:
        raise RunInterrupted(t, reason, result, last_good)
    if reason:
        raise RunDiverged(t, reason, result, last_good)
    return result


def _second_interrupt_exits() -> Any:
    """After a first Ctrl-C the run winds down (recorders close); a second one ends the
    process at once (the default SIGINT action), however long that takes. Returns the
    previous handler, which the loop puts back once the recorders are closed."""
    if threading.current_thread() is not threading.main_thread():
        return None
    return signal.signal(signal.SIGINT, signal.SIG_DFL)


def _pose_of(q: list[float], a: int) -> tuple[float, float, float]:
    """(x, y, yaw) from a qpos list whose free joint starts at index a."""
    return q[a], q[a + 1], yaw_from_quat_wxyz(q[a + 3], q[a + 4], q[a + 5], q[a + 6])


def traction_limit(p: RobotParams, mu: float = 1.0, g: float = 9.81) -> float:
    """Largest wheel torque the floor can take without slip, mu N_w R [N m] (static load)."""
    return mu * p.m * g * (1.0 - p.d / p.caster_x) / 2.0 * p.R


def _warning_text(plant: Plant | AnalyticPlant) -> str:
    for i, w in enumerate(plant.data.warning):
        if w.number:
            return f"MuJoCo warning {mujoco.mjtWarning(i).name} (x{w.number})"
    return "MuJoCo warning"
