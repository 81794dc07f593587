"""The robot's onboard localisation as the loop runs it: the sensors at their own rates feeding
the fused EKF (``estimator = "fused"``, issue 16).

Every control step k (period control_dt) the loop calls :meth:`Onboard.step` with the wheel
angles; inside:

* encoders: counted every control step (twmr_mj.sensors.encoder);
* IMU: every ``imu_every`` steps a gyro sample from MuJoCo's ``yaw_rate`` gyro (and the
  accelerometer's ``imu_accel``) with the IMU's noise (twmr_mj.sensors.imu); the EKF predicts
  with the counts since the previous sample and the gyro's z;
* lidar: every ``lidar_every`` steps a scan (twmr_mj.sensors.lidar) and an EKF correction.

Random draws: two streams spawned from the scenario's seed apart from the loop's three
(``SeedSequence(seed).spawn(5)[3:]``), so the pose-sensor draws are the same with or without
the onboard sensors. The estimate starts at the true start pose (as the pose EKF does) with
P0 = diag(1 cm^2, 1 cm^2, (1 deg)^2, b0_g^2).
"""

from __future__ import annotations

import math
from typing import Any

import mujoco
import numpy as np

from twmr_mj.angles import wrap_angle
from twmr_mj.localisation.arena_map import ARENA_MAP, ArenaMap, load_map
from twmr_mj.localisation.fused import FusedConfig, FusedEKF
from twmr_mj.params import RobotParams
from twmr_mj.sensors import every
from twmr_mj.sensors.encoder import EncoderSpec, QuantisedEncoders
from twmr_mj.sensors.imu import Imu, ImuSpec
from twmr_mj.sensors.lidar import Lidar, LidarSpec

INT_KEYS = ("beam_stride", "min_beams", "reacquire_after", "slip_window")
"""The ``[fused]`` keys that are counts."""


def specs(robot_sensors: Any) -> tuple[EncoderSpec, ImuSpec, LidarSpec]:
    """The sensors' specs from a scenario's ``robot_sensors`` tables."""
    e, i, li = (dict(robot_sensors[k]) for k in ("encoder", "imu", "lidar"))
    return (EncoderSpec(lines=int(e["lines"]), gear_ratio=float(e["gear_ratio"])),
            ImuSpec(**{k: float(v) for k, v in i.items()}),
            LidarSpec(rays=int(li["rays"]), rate=float(li["rate"]),
                      max_range=float(li["max_range"]), min_range=float(li["min_range"]),
                      range_noise=float(li["range_noise"]),
                      dropout_probability=float(li["dropout_probability"])))


class Onboard:
    """Sensors + fused EKF of one run (module docstring).

    Args:
        model, data: the MuJoCo plant's (the arena scene).
        nominal: the controllers' model (R, L for the odometry).
        control_dt: the control period [s].
        robot_sensors, fused: the scenario's tables.
        seed: the scenario's seed.
        start: the true start pose (x, y, theta), the estimate's start.
        wheel0: the wheel angles at the start [rad].
        arena: the map (default: models/twmr/arena_map.toml).
        keep_scans: keep every scan's (t, ranges) and estimate for the viewer.
    """

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData, nominal: RobotParams,
                 control_dt: float, robot_sensors: Any, fused: Any, seed: int,
                 start: tuple[float, float, float], wheel0: tuple[float, float],
                 arena: ArenaMap | None = None, keep_scans: bool = False) -> None:
        enc, imu, lid = specs(robot_sensors)
        self.imu_every = every(imu.rate, control_dt, "sensors.imu.rate")
        self.lidar_every = every(lid.rate, control_dt, "sensors.lidar.rate")
        self.encoders = QuantisedEncoders(enc, wheel0)
        s_imu, s_lidar = (np.random.default_rng(s)
                          for s in np.random.SeedSequence(seed).spawn(5)[3:])
        self.imu = Imu(imu, s_imu)
        self._lidar_rng = s_lidar
        self.lidar = Lidar(lid, model)
        self._data = data
        gyro = model.sensor("yaw_rate")
        self._gyro = int(model.sensor_adr[gyro.id])
        try:
            acc = model.sensor("imu_accel")
            self._acc: int | None = int(model.sensor_adr[acc.id])
        except KeyError:
            self._acc = None
        f: dict[str, Any] = {k: (int(v) if k in INT_KEYS else float(v))
                             for k, v in dict(fused).items()}
        cfg = FusedConfig(
            wheel_radius=nominal.R, half_track=nominal.L, rad_per_count=enc.rad_per_count,
            imu_dt=self.imu_every * control_dt, gyro_white_std=imu.gyro_white_std,
            gyro_walk_std=imu.gyro_walk_std, gyro_bias_std=max(imu.gyro_bias_std, 1e-6),
            alphas=tuple(lid.angles.tolist()), mount=(lid.mount[0], lid.mount[1]),
            min_range=lid.min_range, max_range=lid.max_range,
            range_noise=lid.range_noise,
            **f)
        p0 = np.diag([1e-4, 1e-4, (math.pi / 180) ** 2, cfg.gyro_bias_std ** 2])
        self.ekf = FusedEKF(cfg, arena or load_map(ARENA_MAP), start, p0)
        self._last = (0, 0)
        self._omega = 0.0  # the last gyro z sample [rad/s]
        self._v = 0.0  # the speed over the last IMU interval, from the counts [m/s]
        self._k_imu = 0  # the control step of the last IMU sample
        self._dt = control_dt
        self._half_r_rpc = 0.5 * nominal.R * enc.rad_per_count
        self.keep_scans = keep_scans
        self.scans: list[tuple[float, np.ndarray, tuple[float, float, float],
                               np.ndarray]] = []
        self.last_scan: np.ndarray | None = None
        self.accel: np.ndarray | None = None

    def step(self, k: int, t: float, phi_r: float, phi_l: float) -> tuple[float, float, float]:
        """Control step k at time t with the wheel angles [rad]: the estimate (x, y, theta).

        Between two IMU samples the filter's mean is carried forward at the speed of the last
        IMU interval (its counts over its length) and the last gyro rate, the same midpoint
        step as the prediction (the covariance is not carried): the controllers then see a
        pose that moves every control step, not a staircase at the IMU rate. Measured on
        10 s (BFSMC), the torque's chattering TV(tau)/T [N m/s], square / circle: 335 / - on
        the staircase, 65 / 81 carried on the raw counts (one count is 0.118 mm, 4 counts per
        control step at 0.5 m/s: the quantisation reaches the controller), 40 / 39 at the
        interval's speed (kept); 12 / 12 with the pose EKF on exact wheel speeds."""
        ekf = self.ekf
        cr, cl = self.encoders.counts(phi_r, phi_l)
        lr, ll = self._last
        if k and k % self.imu_every == 0:
            self._last = (cr, cl)
            sd = self._data.sensordata
            a = self._gyro
            force = None if self._acc is None else np.array(sd[self._acc:self._acc + 3])
            gyro, self.accel = self.imu.read(np.array(sd[a:a + 3]), force)
            self._omega = float(gyro[2])
            self._v = self._half_r_rpc * ((cr - lr) + (cl - ll)) / (self._dt * (k - self._k_imu))
            self._k_imu = k
            ekf.predict(cr - lr, cl - ll, self._omega)
            lr, ll = cr, cl
        if k and k % self.lidar_every == 0:
            ranges = self.lidar.scan(self._data, self._lidar_rng)
            ekf.correct(ranges)
            self.last_scan = ranges
            if self.keep_scans:
                self.scans.append((t, ranges, ekf.state, ekf.P[:3, :3].copy()))
        x = ekf.x
        xh, yh, th = float(x[0]), float(x[1]), float(x[2])
        if k != self._k_imu:  # carry the mean to this step
            ds = self._v * (k - self._k_imu) * self._dt
            dth = (self._omega - float(x[3])) * (k - self._k_imu) * self._dt
            th_m = th + 0.5 * dth
            xh += ds * math.cos(th_m)
            yh += ds * math.sin(th_m)
            th += dth
            if not -math.pi < th <= math.pi:
                th = wrap_angle(th)
        return xh, yh, th

    def counts(self) -> dict[str, int]:
        """The run's counters (the EKF's, ``FusedEKF.counts``)."""
        return self.ekf.counts()
