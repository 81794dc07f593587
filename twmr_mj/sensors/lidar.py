"""A planar 360-degree lidar (RPLIDAR A1-like), cast with MuJoCo's ``mj_multiRay``.

One scan: ``rays`` beams at robot-frame angles alpha_i = 2 pi i / rays, from a mount point on
the chassis (robot frame, metres above the axle midpoint A), horizontal in the chassis frame
(the rays tilt with the chassis). MuJoCo casts all of them in one ``mj_multiRay`` call against
geom group 1 only (the arena's walls and landmarks, models/twmr/arena.xml), so the robot never
sees itself. A ray returns::

    r_meas = r_true + e,  e ~ N(0, (range_noise r_true)^2)   if min_range <= r_true <= max_range
    nan                                                     otherwise, or with probability
                                                            dropout_probability (a lost return)

Numbers: the Slamtec RPLIDAR A1M8 data sheet gives a range of 0.15 - 12 m, a distance
resolution of < 1 % of the distance (< 0.5 mm under 1.5 m), 1 degree angular resolution at
5.5 Hz, a scan rate of 1 - 10 Hz and 4,000 - 8,000 samples/s. Chosen: 360 rays at 10 Hz
(3,600 samples/s, inside the sample rate; 10 Hz is its top scan rate and a divisor of the 1 kHz
control rate), the 1 % taken as one standard deviation, and 2 % dropouts (an assumption: the
data sheet gives none; a low-quality return is dropped by the driver). The scan is taken at one
instant (no motion skew within the 100 ms of a real rotation): a simplification.

Cost: ``mj_multiRay`` of 360 rays costs tens of microseconds against a 22-geom scene, once per
100 control steps; tools/bench_sensors.py measures it. The estimator uses a subset of the beams
(``twmr_mj.localisation.fused``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from twmr_mj.sensors import SensorError

ARENA_GROUP = 1
"""The geom group the lidar sees (the arena's static geoms)."""


@dataclass(frozen=True)
class LidarSpec:
    """The lidar's numbers (module docstring).

    Args:
        rays: beams per scan (>= 1).
        rate: scans per second [Hz].
        max_range: longest return [m] (> min_range).
        min_range: shortest return [m] (>= 0).
        range_noise: range std / range (>= 0).
        dropout_probability: chance a return is lost, in [0, 1).
        mount: the scan centre in the robot frame (x forward, y left, z up from A) [m].
    """

    rays: int = 360
    rate: float = 10.0
    max_range: float = 12.0
    min_range: float = 0.15
    range_noise: float = 0.01
    dropout_probability: float = 0.02
    mount: tuple[float, float, float] = (0.1, 0.0, 0.1)

    def __post_init__(self) -> None:
        if isinstance(self.rays, bool) or not isinstance(self.rays, int) or self.rays < 1:
            raise SensorError(f"lidar rays = {self.rays!r}: expected an integer >= 1")
        if not (math.isfinite(self.max_range) and self.max_range > 0):
            raise SensorError(f"lidar max_range = {self.max_range!r}: expected a range > 0 m")
        if not (math.isfinite(self.min_range) and 0 <= self.min_range < self.max_range):
            raise SensorError(f"lidar min_range = {self.min_range!r}: expected a range in "
                              f"[0, max_range = {self.max_range}) m")
        if not (math.isfinite(self.range_noise) and self.range_noise >= 0):
            raise SensorError(f"lidar range_noise = {self.range_noise!r}: expected >= 0")
        if not (0 <= self.dropout_probability < 1):
            raise SensorError(f"lidar dropout_probability = {self.dropout_probability!r}: "
                              "expected a probability in [0, 1)")

    @property
    def angles(self) -> np.ndarray:
        """The beams' robot-frame angles alpha_i = 2 pi i / rays [rad]."""
        return 2.0 * math.pi * np.arange(self.rays) / self.rays


class Lidar:
    """Scans of a MuJoCo model's chassis (``body``) at the spec's mount (module docstring)."""

    def __init__(self, spec: LidarSpec, model: mujoco.MjModel, body: str = "chassis") -> None:
        self.spec = spec
        self._model = model
        self._body = model.body(body).id
        a = spec.angles
        self._local = np.stack([np.cos(a), np.sin(a), np.zeros_like(a)], axis=1)  # (n, 3)
        self._mount = np.asarray(spec.mount, dtype=float)
        self._group = np.zeros(6, dtype=np.uint8)
        self._group[ARENA_GROUP] = 1
        self._geomid = np.zeros(spec.rays, dtype=np.int32)
        self._dist = np.zeros(spec.rays)

    def true_ranges(self, data: mujoco.MjData) -> np.ndarray:
        """Noise-free first-hit distances (rays,) [m] (-1 where nothing is hit within
        max_range), from the chassis pose in ``data`` (xpos / xmat, current after mj_step's
        kinematics: call after ``mj_kinematics`` or ``mj_forward`` if qpos changed)."""
        rot = data.xmat[self._body].reshape(3, 3)
        origin = data.xpos[self._body] + rot @ self._mount
        vec = (self._local @ rot.T).reshape(-1)
        mujoco.mj_multiRay(self._model, data, origin, vec, self._group, 1, -1, self._geomid,
                           self._dist, None, self.spec.rays, self.spec.max_range)
        # the cutoff prunes geoms by their bounding sphere: a wall that starts inside it
        # still returns hits beyond it
        return np.where(self._dist > self.spec.max_range, -1.0, self._dist)

    def scan(self, data: mujoco.MjData, rng: np.random.Generator) -> np.ndarray:
        """One noisy scan (rays,) [m], nan for no return (module docstring)."""
        s = self.spec
        r = self.true_ranges(data)
        noisy = r + rng.standard_normal(r.size) * (s.range_noise * r)
        lost = rng.random(r.size) < s.dropout_probability
        bad = (r < s.min_range) | (r > s.max_range) | lost
        return np.where(bad, np.nan, noisy)
