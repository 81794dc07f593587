"""A 6-axis IMU: gyro and accelerometer, read from MuJoCo's ``gyro`` (``yaw_rate``) and
``accelerometer`` (``imu_accel``, models/twmr/arena.xml) sensors at the IMU's own rate.

Noise model (the continuous-time model of IMU calibration tools, e.g. Kalibr's "IMU noise
model"; sampled at f_s = rate, dt_s = 1 / f_s)::

    gyro_k  = omega_k + b_k + n_k,     n_k ~ N(0, N_g^2 f_s)          (white, rad/s)
    b_{k+1} = b_k + w_k,               w_k ~ N(0, B_g^2 dt_s)          (bias random walk)
    b_0     ~ N(0, b0_g^2)                                             (turn-on bias left after
                                                                        a standstill calibration)
    accel_k = f_k + b_a + m_k,         m_k ~ N(0, N_a^2 f_s),  b_a ~ N(0, b0_a^2) per axis

Numbers (defaults) for a Bosch BMI088 (data sheet BST-BMI088-DS001):

* gyro noise density N_g = 0.014 deg/s/sqrt(Hz) = 2.44e-4 rad/s/sqrt(Hz) (data sheet; the
  same figure as Bosch's BMG160 gyro core); output data rate 200 Hz (one of its ODR settings,
  100/200/400/1000/2000 Hz; 200 Hz divides the 1 kHz control rate, 400 Hz does not);
* gyro zero-rate offset +/-1 deg/s (data sheet) before calibration; the turn-on bias left after
  averaging a standstill b0_g = 0.05 deg/s = 8.7e-4 rad/s: an assumption;
* gyro bias random walk B_g = 4e-5 rad/s^2/sqrt(Hz): not in the data sheet (it gives a bias
  stability, not a random walk); an assumption of the size consumer MEMS gyros are modelled
  with;
* accelerometer noise density N_a = 160 ug/sqrt(Hz) = 1.57e-3 m/s^2/sqrt(Hz) (data sheet, as
  recalled here, not re-checked); accelerometer bias b0_a = 5 mg = 0.049 m/s^2 after
  calibration: an assumption.

The gyro measures the body-frame angular velocity; on a flat floor its z axis is the yaw rate
the estimator uses. The accelerometer's specific force (+g on z at rest) is modelled and
reported; the planar estimator does not use it. MuJoCo evaluates sensors inside ``mj_step``
before it integrates, so a read after the step is one physics step (1 ms) old: the IMU's
latency here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from twmr_mj.sensors import SensorError

DEG = math.pi / 180.0
G = 9.80665


@dataclass(frozen=True)
class ImuSpec:
    """The IMU's numbers (module docstring; units in the names' docs).

    Args:
        rate: output data rate [Hz].
        gyro_noise_density: N_g [rad/s/sqrt(Hz)] (>= 0).
        gyro_bias_std: b0_g, std of the turn-on bias [rad/s] (>= 0).
        gyro_bias_walk: B_g [rad/s^2/sqrt(Hz)] (>= 0).
        accel_noise_density: N_a [m/s^2/sqrt(Hz)] (>= 0).
        accel_bias_std: b0_a per axis [m/s^2] (>= 0).
    """

    rate: float = 200.0
    gyro_noise_density: float = 0.014 * DEG
    gyro_bias_std: float = 0.05 * DEG
    gyro_bias_walk: float = 4e-5
    accel_noise_density: float = 160e-6 * G
    accel_bias_std: float = 5e-3 * G

    def __post_init__(self) -> None:
        for name in ("rate", "gyro_noise_density", "gyro_bias_std", "gyro_bias_walk",
                     "accel_noise_density", "accel_bias_std"):
            v = getattr(self, name)
            ok = v > 0 if name == "rate" else v >= 0
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (
                    math.isfinite(v) and ok):
                raise SensorError(f"imu {name} = {v!r}: expected a finite number "
                                  f"{'> 0' if name == 'rate' else '>= 0'}")

    @property
    def gyro_white_std(self) -> float:
        """Std of one gyro sample's white noise, N_g sqrt(f_s) [rad/s]."""
        return self.gyro_noise_density * math.sqrt(self.rate)

    @property
    def gyro_walk_std(self) -> float:
        """Std of the bias change between two samples, B_g sqrt(1 / f_s) [rad/s]."""
        return self.gyro_bias_walk / math.sqrt(self.rate)


class Imu:
    """One IMU; ``read`` is called at its rate with the true body rates and specific force.

    Attributes:
        bias: the gyro's current bias (3,) [rad/s] (the truth, for tests and the NEES).
    """

    BLOCK = 512

    def __init__(self, spec: ImuSpec, rng: np.random.Generator) -> None:
        self.spec = spec
        self._rng = rng
        self.bias = rng.standard_normal(3) * spec.gyro_bias_std
        self.accel_bias = rng.standard_normal(3) * spec.accel_bias_std
        self._sw, self._sb = spec.gyro_white_std, spec.gyro_walk_std
        self._sa = spec.accel_noise_density * math.sqrt(spec.rate)
        self._block = np.zeros((0, 9))
        self._i = 0

    def read(self, omega: np.ndarray, specific_force: np.ndarray | None = None,
             ) -> tuple[np.ndarray, np.ndarray | None]:
        """(gyro (3,) [rad/s], accel (3,) [m/s^2] or None) for the true body angular velocity
        and specific force; then the bias takes one random-walk step."""
        if self._i >= len(self._block):
            self._block = self._rng.standard_normal((self.BLOCK, 9))
            self._i = 0
        row = self._block[self._i]
        self._i += 1
        gyro = omega + self.bias + row[0:3] * self._sw
        self.bias = self.bias + row[3:6] * self._sb
        acc = None if specific_force is None else \
            specific_force + self.accel_bias + row[6:9] * self._sa
        return gyro, acc
