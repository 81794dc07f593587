"""Sensors as a robot has them (issue 16), read from MuJoCo at their own rates.

* :mod:`~twmr_mj.sensors.encoder`: wheel encoders as quantised counts (counts per revolution
  and gear stated);
* :mod:`~twmr_mj.sensors.imu`: a 6-axis IMU (BMI088 figures): gyro with a bias random walk and
  white noise, accelerometer with bias and white noise;
* :mod:`~twmr_mj.sensors.lidar`: a planar lidar (RPLIDAR A1-like) cast with ``mj_multiRay``:
  range noise, min / max range, dropouts.

Each sensor has a frozen ``*Spec`` (its numbers, validated, with units) and a reader that takes
its own ``numpy.random.Generator``. Rates are integer multiples of the control period
(:func:`every`). The existing pose sensor (``sensors.pose_*``: "motion capture") stays as it is.
"""

from __future__ import annotations

import math


class SensorError(ValueError):
    """A sensor setting out of range: one line naming the setting and what was expected."""


def every(rate: float, control_dt: float, name: str) -> int:
    """Control steps per sample of a sensor at ``rate`` [Hz]: 1 / (rate control_dt), which
    must be a positive integer (to 1e-9).

    Raises:
        SensorError: the rate is not positive, above the control rate, or not a divisor of it.
    """
    if not (math.isfinite(rate) and rate > 0):
        raise SensorError(f"{name} = {rate}: expected a rate > 0 Hz")
    ratio = 1.0 / (rate * control_dt)
    n = round(ratio)
    if n < 1 or abs(ratio - n) > 1e-9 * ratio:
        raise SensorError(f"{name} = {rate:g} Hz: expected 1/control_dt = {1 / control_dt:g} Hz "
                          "divided by a whole number (a sample every n control steps)")
    return n
