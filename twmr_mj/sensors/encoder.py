"""Wheel encoders as quantised counts.

An incremental quadrature encoder on the motor shaft counts 4 edges per line; through a gear of
ratio N the wheel turns once per N motor turns, so one wheel revolution is::

    counts_per_wheel_rev = 4 lines N,       one count = 2 pi / counts_per_wheel_rev  [rad]

Default: a 500-line optical encoder (a catalogue size of the common optical incremental
encoders, e.g. US Digital's E-series kit encoders) on the motor of ``RobotParams`` (gear N = 2),
so 4,000 counts per wheel revolution, 1.571 mrad per count, 0.118 mm of wheel travel at
R = 7.5 cm. The count is the floor of the wheel angle since the start over one count
(a counter has no noise of its own: its error is the quantisation, within one count, and it
does not accumulate: the count is the integer part of the true angle at every read).

The counter is read every control step (rate = the control rate: a hardware counter costs
nothing to read). Read from MuJoCo's ``jointpos`` sensors' quantity (``qpos`` of the wheel
joints, current after the step; the ``encoder_*_angle`` sensordata lags one physics step).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from twmr_mj.sensors import SensorError


@dataclass(frozen=True)
class EncoderSpec:
    """An incremental encoder on each motor.

    Args:
        lines: lines per motor revolution (4 counts each, quadrature) (>= 1).
        gear_ratio: motor turns per wheel turn N (> 0).
    """

    lines: int = 500
    gear_ratio: float = 2.0

    def __post_init__(self) -> None:
        if isinstance(self.lines, bool) or not isinstance(self.lines, int) or self.lines < 1:
            raise SensorError(f"encoder lines = {self.lines!r}: expected an integer >= 1")
        if not (math.isfinite(self.gear_ratio) and self.gear_ratio > 0):
            raise SensorError(f"encoder gear_ratio = {self.gear_ratio!r}: expected a number > 0")

    @property
    def counts_per_rev(self) -> float:
        """Counts per wheel revolution, 4 lines N."""
        return 4.0 * self.lines * self.gear_ratio

    @property
    def rad_per_count(self) -> float:
        """One count [rad of wheel angle]."""
        return 2.0 * math.pi / self.counts_per_rev


class QuantisedEncoders:
    """Both wheels' counters, zero at the start angles ``phi0`` = (phi_R0, phi_L0) [rad]."""

    __slots__ = ("_k", "_phi_l0", "_phi_r0", "spec")

    def __init__(self, spec: EncoderSpec, phi0: tuple[float, float] = (0.0, 0.0)) -> None:
        self.spec = spec
        self._k = 1.0 / spec.rad_per_count
        self._phi_r0, self._phi_l0 = phi0

    def counts(self, phi_r: float, phi_l: float) -> tuple[int, int]:
        """(count_R, count_L) = floor((phi - phi0) / one count) for the wheel angles [rad]."""
        k = self._k
        return (math.floor((phi_r - self._phi_r0) * k), math.floor((phi_l - self._phi_l0) * k))
