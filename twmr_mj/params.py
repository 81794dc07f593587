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
* the caster: a frictionless ball (``caster = "ball"``, the default: no force in the plane,
  as the thesis's model assumes) or a swivel caster (``caster = "swivel"``): a vertical swivel
  hinge at ``caster_x``, a fork that trails the caster wheel ``caster_trail`` behind it and
  ``caster_fork_drop`` below it, a wheel of radius ``caster_radius`` on a horizontal axle,
  rolling resistance ``caster_rolling_resistance`` and swivel damping
  ``caster_swivel_damping`` (``models/twmr/README.md``, "The swivel caster"). The swivel
  parameters are validated whatever the caster, and only the swivel caster uses them.

m and I are the *whole* robot's mass and yaw inertia about the vertical axis through its
centre of mass (Table 3.1, rows 1 and 7); the chassis's share is derived from them, so changing
m or I here changes both plants.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace
from typing import Any

CASTERS = ("ball", "swivel")
"""The caster models: a frictionless ball, or a swivel caster (hinge, trail, rolling wheel)."""

SWIVEL_FIT_TOLERANCE = 1e-6
"""How far [m] a swivel caster wheel's bottom may be off the floor (rounding of the inputs)."""

CASTER_WHEEL_WIDTH = 0.02
"""A swivel caster wheel's width [m] (its inertia only): chosen."""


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
        caster: ``"ball"`` (frictionless ball at ``caster_x``, default) or ``"swivel"``.
        caster_trail: swivel caster: horizontal distance from the swivel axis back to the
            caster wheel's axle, the trail (offset) [m] (>= 0; < |caster_x - d|, or the
            contact swings past the CoM and the robot tips).
        caster_mount_height: swivel caster: height of the swivel pivot (the caster's top
            plate on the chassis) above the floor with the robot level [m].
        caster_fork_drop: swivel caster: vertical distance from the pivot down to the caster
            wheel's axle [m]; the wheel touches the floor only if caster_fork_drop +
            caster_radius = caster_mount_height (to 1 um).
        caster_mass: swivel caster: the fork and wheel together [kg], half each (inside m).
        caster_rolling_resistance: swivel caster: rolling-resistance coefficient c_rr [-]: a
            force c_rr N_c against the caster wheel's rolling (N_c its normal load), i.e. a
            torque c_rr N_c r about its axle (MuJoCo's rolling friction c_rr r [m]).
        caster_swivel_damping: swivel caster: viscous damping of the swivel bearing
            [N m s/rad].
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
    caster: str = "ball"
    caster_trail: float = 0.03
    caster_mount_height: float = 0.065
    caster_fork_drop: float = 0.04
    caster_mass: float = 0.1
    caster_rolling_resistance: float = 0.015
    caster_swivel_damping: float = 1e-4

    def __post_init__(self) -> None:
        if self.caster not in CASTERS:
            raise ParameterError(f"RobotParams.caster = {self.caster!r}: expected one of "
                                 f"{', '.join(CASTERS)}")
        for f in fields(self):
            if f.name == "caster":
                continue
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
        for name in ("b_m", "J_m", "caster_trail", "caster_mount_height", "caster_fork_drop",
                     "caster_mass", "caster_rolling_resistance", "caster_swivel_damping"):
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
        if self.caster == "swivel":
            self._check_swivel()
        if self.chassis_inertia_zz <= 0:
            raise ParameterError(
                f"RobotParams.I = {self.I}: expected > {self.I - self.chassis_inertia_zz:.4g} "
                "kg m^2 (the wheels alone have that much yaw inertia about the CoM)")

    def _check_swivel(self) -> None:
        """The swivel caster's geometry: it touches the floor, and its contact stays on the far
        side of the CoM from the axle however the caster swivels."""
        gap = self.caster_mount_height - self.caster_fork_drop - self.caster_radius
        if abs(gap) > SWIVEL_FIT_TOLERANCE:
            where = ("above the floor: the caster would not touch the floor" if gap > 0 else
                     "below the floor: the caster would lift the drive wheels off it")
            raise ParameterError(
                f"RobotParams.caster_mount_height = {self.caster_mount_height}: expected "
                f"caster_fork_drop + caster_radius = "
                f"{self.caster_fork_drop + self.caster_radius:.6g} m (the caster wheel's "
                f"bottom is {1000 * abs(gap):.3g} mm {where})")
        if self.caster_fork_drop <= 0:
            raise ParameterError(f"RobotParams.caster_fork_drop = {self.caster_fork_drop}: "
                                 "expected > 0 (the wheel hangs below its pivot)")
        if self.caster_mass <= 0:
            raise ParameterError(f"RobotParams.caster_mass = {self.caster_mass}: expected > 0 "
                                 "(a swivel caster's fork and wheel are moving bodies)")
        reach = abs(self.caster_x - self.d)
        if not self.caster_trail < reach:
            raise ParameterError(
                f"RobotParams.caster_trail = {self.caster_trail}: expected < |caster_x - d| = "
                f"{reach:.6g} m (a longer trail swings the contact past the CoM and the robot "
                "tips)")
        if not self.caster_mass < self.m - 2 * self.wheel_mass:
            raise ParameterError(f"RobotParams.caster_mass = {self.caster_mass}: expected < "
                                 f"m - 2 wheel_mass = {self.m - 2 * self.wheel_mass} kg")

    # ---- derived quantities -------------------------------------------------------------
    @property
    def swivel(self) -> bool:
        """True with the swivel caster (its fork and wheel are bodies of their own)."""
        return self.caster == "swivel"

    def swivel_parts(self) -> tuple[tuple[float, float, float, float, float, float, float], ...]:
        """The swivel caster's fork and wheel as (mass, x, y, z, Ixx, Iyy, Izz), positions in
        the chassis frame (A at wheel-centre height, the caster trailing: swivel angle 0),
        inertias about each part's own CoM [kg, m, kg m^2]. Empty for the ball.

        Fork: half of ``caster_mass``, a solid box trail x 0.03 m x drop centred between the
        pivot and the axle. Wheel: the other half, a solid disc of radius r, CASTER_WHEEL_WIDTH
        wide, its axle along y.
        """
        if not self.swivel:
            return ()
        half = 0.5 * self.caster_mass
        pz = self.caster_mount_height - self.R  # pivot, chassis frame
        a, b, c = max(self.caster_trail, 0.01), 0.03, self.caster_fork_drop
        fork = (half, self.caster_x - self.caster_trail / 2, 0.0, pz - c / 2,
                half * (b * b + c * c) / 12, half * (a * a + c * c) / 12,
                half * (a * a + b * b) / 12)
        r, w = self.caster_radius, CASTER_WHEEL_WIDTH
        diam = half * (3 * r * r + w * w) / 12
        wheel = (half, self.caster_x - self.caster_trail, 0.0, pz - c, diam, 0.5 * half * r * r,
                 diam)
        return fork, wheel

    @property
    def chassis_mass(self) -> float:
        """Chassis mass m - 2 m_w [kg] (the ball caster's in it; a swivel caster's not)."""
        if self.swivel:
            return self.m - 2 * self.wheel_mass - self.caster_mass
        return self.m - 2 * self.wheel_mass

    @property
    def chassis_com_x(self) -> float:
        """Chassis CoM ahead of the axle [m], so that the whole robot's CoM is at d (with a
        swivel caster, trailing: swivel angle 0)."""
        if self.swivel:
            parts = sum(pm * px for pm, px, *_ in self.swivel_parts())
            return (self.m * self.d - parts) / self.chassis_mass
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
        izz = self.I - self.chassis_mass * (self.chassis_com_x - self.d) ** 2 - wheels
        for pm, px, py, _, _, _, pzz in self.swivel_parts():  # (with a swivel caster)
            izz -= pzz + pm * ((px - self.d) ** 2 + py**2)
        return izz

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
