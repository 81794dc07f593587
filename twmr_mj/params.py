"""The robot's parameter set: the single source of numbers for the MuJoCo and analytic plants.

Table 3.1 of the thesis gives m, I, d, R, L, Ra, La, kt, kb and b_m. It leaves out what a
physical plant also needs; those are chosen here and justified in ``models/twmr/README.md``:

* ``gear_ratio`` N = 2 and ``supply_voltage`` 24 V: with kt = 0.35 N m/A and Ra = 8 ohm a
  direct drive at 12 V stalls at 0.525 N m per wheel, less than the thesis's own 1.5 N m
  disturbance (eq 5.4). With N = 2 and 24 V the stall torque is 2.1 N m per wheel and the
  no-load speed 34.3 rad/s (2.57 m/s), above the infinity trajectory's 2.06 m/s peak.
* ``b_m`` acts on the motor rotor (eq 3.43), so the wheel sees N^2 b_m. Table 3.1's 0.5 N m s/rad
  would cost 0.5 * 4 * 27 = 54 N m at 2 m/s, 26x the stall torque: not a motor of this size.
  We read the table's figure as 0.5 mN m s/rad (5e-4), typical of motors with kt = 0.35;
  ``RobotParams(b_m=0.5)`` reproduces the table literally.
* wheel mass, wheel width, caster position and radius, and the chassis's two horizontal
  principal moments (which Table 3.1 does not give) are geometry of our model.

m and I are the *whole* robot's mass and yaw inertia about the vertical axis through its
centre of mass (Table 3.1, rows 1 and 7); the chassis's share is derived from them, so changing
m or I here changes both plants.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace
from typing import Any


class ParameterError(ValueError):
    """A parameter set that is not physical. The message names the field and the range."""


@dataclass(frozen=True)
class RobotParams:
    """Physical parameters of the differential-drive robot (SI units throughout).

    Attributes:
        m: total mass, wheels and caster included [kg] (Table 3.1: 10).
        I: total yaw moment of inertia about the vertical axis through the CoM [kg m^2] (5).
        d: CoM distance ahead of the wheel axle [m] (Table 3.1 'A': 0.05); on the caster's
            side of the axle, between it and the caster (negative with a rear caster).
        R: driven-wheel radius [m] (0.075).
        L: half track, wheel to axis of symmetry [m] (0.20).
        Ra: armature resistance [ohm] (8).
        La: armature inductance [H] (0; only La = 0 is modelled, as in eq 3.45).
        kt: motor torque constant [N m/A] (0.35).
        kb: motor back-EMF constant [V s/rad] (0.35).
        b_m: viscous friction on the motor rotor [N m s/rad] (see module docstring).
        J_m: rotor inertia [kg m^2] (not in the thesis; 0 by default).
        gear_ratio: N, rotor speed / wheel speed (eq 3.42).
        supply_voltage: armature voltage limit |V| <= supply_voltage [V].
        wheel_mass: mass of one driven wheel [kg] (a solid disc).
        wheel_width: width of a driven wheel [m] (enters its vertical-axis inertia).
        caster_x: distance of the caster contact ahead of the axle [m] (negative: behind).
        caster_radius: radius of the frictionless ball caster [m].
        chassis_com_z: chassis CoM height above the axle [m] (tipping only).
        chassis_tilt_inertia_ratio: chassis Ixx = Iyy = ratio * Izz (>= 0.5 for a real body).
    """

    m: float = 10.0
    I: float = 5.0  # noqa: E741  (the thesis's name)
    d: float = 0.05
    R: float = 0.075
    L: float = 0.20
    Ra: float = 8.0
    La: float = 0.0
    kt: float = 0.35
    kb: float = 0.35
    b_m: float = 5e-4
    J_m: float = 0.0
    gear_ratio: float = 2.0
    supply_voltage: float = 24.0
    wheel_mass: float = 0.5
    wheel_width: float = 0.03
    caster_x: float = 0.25
    caster_radius: float = 0.025
    chassis_com_z: float = 0.03
    chassis_tilt_inertia_ratio: float = 0.55

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if not isinstance(value, (int, float)) or isinstance(value, bool):
                raise ParameterError(f"RobotParams.{f.name}: expected a number, got {value!r}")
            if not math.isfinite(value):
                raise ParameterError(f"RobotParams.{f.name}: expected a finite number, got {value}")
        positive = ("m", "I", "R", "L", "Ra", "kt", "kb", "gear_ratio", "supply_voltage",
                    "wheel_mass", "wheel_width", "caster_radius")
        for name in positive:
            if getattr(self, name) <= 0:
                raise ParameterError(
                    f"RobotParams.{name} = {getattr(self, name)}: expected > 0")
        for name in ("b_m", "J_m"):
            if getattr(self, name) < 0:
                raise ParameterError(
                    f"RobotParams.{name} = {getattr(self, name)}: expected >= 0")
        if self.La != 0:
            raise ParameterError(
                f"RobotParams.La = {self.La}: expected 0 (the motor model is static, eq 3.45)")
        if self.caster_x < 0:  # a rear caster (TurtleBot3): the CoM must be behind the axle
            if not self.caster_x < self.d < 0:
                raise ParameterError(
                    f"RobotParams.d = {self.d}: expected caster_x = {self.caster_x} < d < 0 m "
                    "with the caster behind the axle (CoM on or ahead of the axle tips the "
                    "robot onto its nose; beyond the caster, onto its tail)")
        elif not 0 < self.d < self.caster_x:
            raise ParameterError(
                f"RobotParams.d = {self.d}: expected 0 < d < caster_x = {self.caster_x} m "
                "(CoM on or behind the axle tips the robot onto its tail; beyond the caster, "
                "onto its nose)")
        if not 2 * self.wheel_mass < self.m:
            raise ParameterError(
                f"RobotParams.wheel_mass = {self.wheel_mass}: expected < m/2 = {self.m / 2} kg")
        if self.chassis_tilt_inertia_ratio < 0.5:
            raise ParameterError(
                f"RobotParams.chassis_tilt_inertia_ratio = {self.chassis_tilt_inertia_ratio}: "
                "expected >= 0.5 (Ixx + Iyy >= Izz for a real body)")
        if self.chassis_inertia_zz <= 0:
            raise ParameterError(
                f"RobotParams.I = {self.I}: expected > {self.I - self.chassis_inertia_zz:.4g} "
                "kg m^2 (the wheels alone have that much yaw inertia about the CoM)")

    # ---- derived quantities -------------------------------------------------------------
    @property
    def chassis_mass(self) -> float:
        """Chassis (with caster) mass m - 2 m_w [kg]."""
        return self.m - 2 * self.wheel_mass

    @property
    def chassis_com_x(self) -> float:
        """Chassis CoM ahead of the axle [m], so that the whole robot's CoM is at d."""
        return self.m * self.d / self.chassis_mass

    @property
    def wheel_spin_inertia(self) -> float:
        """Wheel inertia about its axle, solid disc m_w R^2 / 2 [kg m^2]."""
        return 0.5 * self.wheel_mass * self.R**2

    @property
    def wheel_diameter_inertia(self) -> float:
        """Wheel inertia about a diameter, solid disc m_w (3 R^2 + w^2) / 12 [kg m^2]."""
        return self.wheel_mass * (3 * self.R**2 + self.wheel_width**2) / 12

    @property
    def chassis_inertia_zz(self) -> float:
        """Chassis yaw inertia about its own CoM so that the whole robot has I about its CoM.

        I = Izz_c + m_c (x_c - d)^2 + 2 (I_w,diam + m_w (d^2 + L^2))   (parallel-axis theorem)
        """
        wheels = 2 * (self.wheel_diameter_inertia + self.wheel_mass * (self.d**2 + self.L**2))
        return self.I - self.chassis_mass * (self.chassis_com_x - self.d) ** 2 - wheels

    @property
    def wheel_inertia_effective(self) -> float:
        """Inertia about one wheel axle seen by the wheel: I_w + N^2 J_m [kg m^2]."""
        return self.wheel_spin_inertia + self.gear_ratio**2 * self.J_m

    @property
    def wheel_damping(self) -> float:
        """Viscous friction seen at the wheel, N^2 b_m [N m s/rad] (b_m acts on the rotor)."""
        return self.gear_ratio**2 * self.b_m

    @property
    def stall_torque(self) -> float:
        """Wheel torque at zero speed and full supply, N kt V / Ra [N m]."""
        return self.gear_ratio * self.kt * self.supply_voltage / self.Ra

    @property
    def no_load_speed(self) -> float:
        """Wheel speed at full supply and no load, V / (kb N) [rad/s] (b_m neglected)."""
        return self.supply_voltage / (self.kb * self.gear_ratio)

    def with_(self, **changes: Any) -> RobotParams:
        """A copy with some fields changed (validated again)."""
        return replace(self, **changes)

    @classmethod
    def thesis_table_3_1(cls) -> RobotParams:
        """Table 3.1 taken literally: b_m = 0.5 N m s/rad on the rotor, direct drive, 12 V."""
        return cls(b_m=0.5, gear_ratio=1.0, supply_voltage=12.0)
