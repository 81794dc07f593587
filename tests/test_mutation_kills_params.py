"""params.py: every validation bound on both sides, and the derived numbers from physics.

Written against mutmut's survivors (issue 13): each check is exercised just inside and just
outside its bound, with the message naming the field; the derived quantities are checked
against independent oracles (a numerical integral of the wheel's inertia, the composite-body
sums, the motor model of analytic.py), not against the formulas of params.py.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from twmr_mj import analytic
from twmr_mj.params import ParameterError, RobotParams

POSITIVE = ("m", "I", "R", "L", "Ra", "kt", "kb", "gear_ratio", "supply_voltage",
            "wheel_mass", "wheel_width", "caster_radius")


@pytest.mark.parametrize("name", POSITIVE)
def test_every_positive_field_refuses_zero_and_names_itself(name: str) -> None:
    with pytest.raises(ParameterError, match=rf"^RobotParams\.{name} = 0\.0: expected > 0$"):
        RobotParams(**{name: 0.0})


@pytest.mark.parametrize("name", ["b_m", "J_m"])
def test_friction_and_rotor_inertia_may_be_zero_not_negative(name: str) -> None:
    assert getattr(RobotParams(**{name: 0.0}), name) == 0.0
    with pytest.raises(ParameterError, match=rf"^RobotParams\.{name} = -1e-06: expected >= 0$"):
        RobotParams(**{name: -1e-6})


@pytest.mark.parametrize("value", ["10", None, [1.0], True, False])
def test_a_non_number_is_refused_as_such(value: object) -> None:
    with pytest.raises(ParameterError,
                       match=rf"^RobotParams\.m: expected a number, got {value!r}".replace(
                           "[", r"\[").replace("]", r"\]")):
        RobotParams(m=value)  # type: ignore[arg-type]


@pytest.mark.parametrize("value", [math.inf, -math.inf, math.nan])
def test_a_non_finite_number_is_refused(value: float) -> None:
    with pytest.raises(ParameterError,
                       match=rf"^RobotParams\.kt: expected a finite number, got {value}$"):
        RobotParams(kt=value)


def test_an_int_is_a_number() -> None:
    assert RobotParams(m=12, I=6).m == 12


def test_la_must_be_zero() -> None:
    with pytest.raises(ParameterError, match=r"^RobotParams\.La = 1e-05: expected 0 \(the motor "
                                             r"model is static, eq 3\.45\)$"):
        RobotParams(La=1e-5)
    with pytest.raises(ParameterError, match="La"):
        RobotParams(La=-1e-5)


def test_com_between_axle_and_front_caster() -> None:
    RobotParams(d=1e-6)
    RobotParams(d=0.25 - 1e-6)
    for bad in (0.0, 0.25, -0.01):
        with pytest.raises(ParameterError,
                           match=rf"^RobotParams\.d = {bad}: expected 0 < d < caster_x = 0\.25 m "
                                 r"\(CoM on or behind the axle tips the robot onto its tail; "
                                 r"beyond the caster, onto its nose\)$"):
            RobotParams(d=bad)


def test_com_between_axle_and_rear_caster() -> None:
    """A caster behind the axle (caster_x < 0) wants the CoM behind the axle too."""
    RobotParams(caster_x=-0.25, d=-1e-6)
    RobotParams(caster_x=-0.25, d=-0.25 + 1e-6)
    for bad in (0.0, -0.25, 0.05, -0.3):
        with pytest.raises(ParameterError,
                           match=rf"^RobotParams\.d = {bad}: expected caster_x = -0\.25 < d < 0 m "
                                 r"with the caster behind the axle \(CoM on or ahead of the axle "
                                 r"tips the robot onto its nose; beyond the caster, onto its "
                                 r"tail\)$"):
            RobotParams(caster_x=-0.25, d=bad)


def test_caster_on_the_axle_is_refused() -> None:
    with pytest.raises(ParameterError, match=r"0 < d < caster_x = 0\.0 m"):
        RobotParams(caster_x=0.0, d=0.05)


def test_wheels_lighter_than_the_robot() -> None:
    assert RobotParams(wheel_mass=3.4).chassis_mass == pytest.approx(3.2)
    with pytest.raises(ParameterError,
                       match=r"^RobotParams\.wheel_mass = 5\.0: expected < m/2 = 5\.0 kg$"):
        RobotParams(wheel_mass=5.0)


def test_tilt_inertia_ratio_bound() -> None:
    assert RobotParams(chassis_tilt_inertia_ratio=0.5).chassis_tilt_inertia_ratio == 0.5
    with pytest.raises(ParameterError,
                       match=r"^RobotParams\.chassis_tilt_inertia_ratio = 0\.499: expected >= 0\.5 "
                             r"\(Ixx \+ Iyy >= Izz for a real body\)$"):
        RobotParams(chassis_tilt_inertia_ratio=0.499)


def _wheels_yaw_inertia_about_com(p: RobotParams) -> float:
    """Both wheels' yaw inertia about the robot's CoM, by a numerical volume integral of two
    solid discs (radius R, width w) at (0, +-L), the CoM at (d, 0) (independent oracle)."""
    n = 200
    r = (np.arange(n) + 0.5) / n * p.R
    phi = (np.arange(n) + 0.5) / n * 2 * np.pi
    y = (np.arange(20) + 0.5) / 20 * p.wheel_width - p.wheel_width / 2
    rr, pp, yy = np.meshgrid(r, phi, y, indexing="ij")
    dv = rr * (p.R / n) * (2 * np.pi / n) * (p.wheel_width / 20)  # cylindrical volume element
    rho = p.wheel_mass / (np.pi * p.R**2 * p.wheel_width)
    x = rr * np.cos(pp)  # the disc's axis is y: points at (x, y, z) = (r cos, y, r sin)
    total = 0.0
    for side in (1.0, -1.0):
        total += float(np.sum(rho * dv * ((x - p.d) ** 2 + (yy + side * p.L) ** 2)))
    return total


@pytest.mark.parametrize("p", [RobotParams(), RobotParams(wheel_mass=1.2, R=0.1, L=0.25,
                                                          wheel_width=0.05, d=0.1)])
def test_chassis_share_makes_the_whole_robot_table_3_1(p: RobotParams) -> None:
    """Chassis plus two wheels: mass m, CoM d ahead of the axle, yaw inertia I about the CoM."""
    assert p.chassis_mass + 2 * p.wheel_mass == pytest.approx(p.m, rel=1e-14)
    com = (p.chassis_mass * p.chassis_com_x + 2 * p.wheel_mass * 0.0) / p.m
    assert com == pytest.approx(p.d, rel=1e-12)
    yaw = (p.chassis_inertia_zz + p.chassis_mass * (p.chassis_com_x - p.d) ** 2
           + _wheels_yaw_inertia_about_com(p))
    assert yaw == pytest.approx(p.I, rel=1e-5)


def test_wheel_inertias_of_a_solid_disc_by_integration() -> None:
    p = RobotParams(wheel_mass=0.8, R=0.1, wheel_width=0.04)
    n = 2000
    r = (np.arange(n) + 0.5) / n * p.R
    rho = p.wheel_mass / (np.pi * p.R**2 * p.wheel_width)
    spin = float(np.sum(rho * 2 * np.pi * r * (p.R / n) * p.wheel_width * r**2))
    assert p.wheel_spin_inertia == pytest.approx(spin, rel=1e-6)
    # about a diameter through the centre: the yaw integral with d = L = 0
    centred = p.with_(d=1e-12, L=1e-12)
    assert p.wheel_diameter_inertia == pytest.approx(
        _wheels_yaw_inertia_about_com(centred) / 2, rel=1e-3)  # midpoint rule


def test_rotor_inertia_is_seen_through_the_gear_squared() -> None:
    """Kinetic energy: a rotor spinning N times faster stores N^2 J_m w^2 / 2."""
    base = RobotParams(gear_ratio=3.0)
    geared = base.with_(J_m=1e-4)
    w = 2.0
    energy = 0.5 * base.wheel_spin_inertia * w**2 + 0.5 * 1e-4 * (3.0 * w) ** 2
    assert 0.5 * geared.wheel_inertia_effective * w**2 == pytest.approx(energy, rel=1e-14)


def test_wheel_damping_is_the_rotor_friction_through_the_gear() -> None:
    """Power: rotor friction b_m (N w)^2 is the wheel's damping times w^2."""
    p = RobotParams(gear_ratio=3.0, b_m=0.01)
    w = 1.7
    assert p.wheel_damping * w * w == pytest.approx(0.01 * (3.0 * w) ** 2, rel=1e-14)


@pytest.mark.parametrize("p", [RobotParams(), RobotParams.thesis_table_3_1(),
                               RobotParams(gear_ratio=3.0, kt=0.2, kb=0.25, Ra=4.0)])
def test_stall_torque_and_no_load_speed_from_the_motor_model(p: RobotParams) -> None:
    assert p.stall_torque == pytest.approx(analytic.motor_torque(p.supply_voltage, 0.0, p),
                                           rel=1e-14)
    assert analytic.motor_torque(p.supply_voltage, p.no_load_speed, p) == pytest.approx(
        0.0, abs=1e-12)
    assert analytic.motor_torque(p.supply_voltage, 0.9 * p.no_load_speed, p) > 0


def test_with_copies_changes_and_validates() -> None:
    p = RobotParams()
    q = p.with_(m=12.0, I=6.0)
    assert (q.m, q.I, q.d) == (12.0, 6.0, p.d)
    assert p.m == 10.0
    with pytest.raises(ParameterError, match=r"RobotParams\.m = -1\.0"):
        p.with_(m=-1.0)


def test_thesis_table_3_1_is_the_table_otherwise() -> None:
    lit = RobotParams.thesis_table_3_1()
    assert (lit.m, lit.I, lit.d, lit.R, lit.L, lit.Ra, lit.kt, lit.kb) == (
        10.0, 5.0, 0.05, 0.075, 0.20, 8.0, 0.35, 0.35)
    assert lit.stall_torque == pytest.approx(1 * 0.35 * 12 / 8)


def test_yaw_inertia_must_exceed_what_the_wheels_have() -> None:
    """The bound of I is the wheels' yaw inertia about the CoM (plus the chassis's offset
    term), found here by the volume integral; just above it a small chassis inertia is fine."""
    p = RobotParams()
    wheels = _wheels_yaw_inertia_about_com(p)
    offset = p.chassis_mass * (p.chassis_com_x - p.d) ** 2
    small = RobotParams(I=wheels + offset + 0.5)
    assert small.chassis_inertia_zz == pytest.approx(0.5, rel=1e-4)
    with pytest.raises(ParameterError) as info:
        RobotParams(I=0.01)
    msg = str(info.value)
    assert msg.startswith("RobotParams.I = 0.01: expected > ")
    assert msg.endswith(" kg m^2 (the wheels alone have that much yaw inertia about the CoM)")
    bound = float(msg.split("expected > ")[1].split(" ")[0])
    assert bound == pytest.approx(wheels + offset, rel=1e-3)


@pytest.mark.parametrize(("fork_drop", "text"), [
    (0.5, "0.525 m (the caster wheel's bottom is 460 mm below the floor: the caster would lift "
          "the drive wheels off it)"),
    (0.02, "0.045 m (the caster wheel's bottom is 20 mm above the floor: the caster would not "
           "touch the floor)"),
])
def test_swivel_mount_height_error_gives_the_gap_in_mm(fork_drop: float, text: str) -> None:
    """mount_height 0.065 m against fork_drop + radius 0.025 m: the wheel's bottom sits
    |0.065 - fork_drop - 0.025| below or above the floor (CI's sample, _check_swivel 17)."""
    with pytest.raises(ParameterError) as info:
        RobotParams(caster="swivel", caster_fork_drop=fork_drop)
    assert str(info.value) == ("RobotParams.caster_mount_height = 0.065: expected "
                               f"caster_fork_drop + caster_radius = {text}")
