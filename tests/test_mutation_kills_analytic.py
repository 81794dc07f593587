"""analytic.py: the motor model's limits and inverse, the kinematic rows of the state derivative,
the side-slip velocity and the model-name check, against closed forms (issue 13, mutmut).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from twmr_mj import analytic
from twmr_mj.params import RobotParams

P = RobotParams()
ODD = RobotParams(gear_ratio=3.0, kt=0.2, kb=0.3, Ra=5.0, supply_voltage=20.0, b_m=2e-3)


@pytest.mark.parametrize("p", [P, ODD])
def test_motor_torque_is_eq_3_46_and_clips_the_voltage_to_the_supply(p: RobotParams) -> None:
    n, kt, kb, ra, vs = p.gear_ratio, p.kt, p.kb, p.Ra, p.supply_voltage
    for volt, w in ((5.0, 3.0), (-7.0, -2.0), (0.0, 4.0)):
        assert analytic.motor_torque(volt, w, p) == pytest.approx(
            n * kt * (volt - kb * n * w) / ra, rel=1e-14, abs=1e-14)
    for volt in (vs + 0.5, 3 * vs):
        assert analytic.motor_torque(volt, 1.0, p) == pytest.approx(
            n * kt * (vs - kb * n) / ra, rel=1e-14)
        assert analytic.motor_torque(-volt, 1.0, p) == pytest.approx(
            n * kt * (-vs - kb * n) / ra, rel=1e-14)
    assert analytic.motor_torque(vs, 0.0, p) == pytest.approx(n * kt * vs / ra, rel=1e-14)


@pytest.mark.parametrize("p", [P, ODD])
def test_motor_voltage_inverts_the_motor_model(p: RobotParams) -> None:
    for tau, w in ((0.4, 2.0), (-0.3, 5.0), (0.0, -3.0), (1.1, 0.0)):
        volt = analytic.motor_voltage(tau, w, p)
        assert abs(volt) < p.supply_voltage
        assert analytic.motor_torque(volt, w, p) == pytest.approx(tau, abs=1e-13)
    # not clipped: a torque beyond the stall torque needs more than the supply
    big = analytic.motor_voltage(3 * p.stall_torque, 0.0, p)
    assert big == pytest.approx(3 * p.supply_voltage, rel=1e-14)


@pytest.mark.parametrize("p", [P, ODD])
def test_steady_state_speed_balances_motor_and_friction(p: RobotParams) -> None:
    for volt in (6.0, -4.0):
        w = analytic.steady_state_wheel_speed(volt, p)
        assert analytic.motor_torque(volt, w, p) == pytest.approx(p.wheel_damping * w, rel=1e-12)
    w_max = analytic.steady_state_wheel_speed(p.supply_voltage, p)
    assert analytic.steady_state_wheel_speed(p.supply_voltage + 5, p) == pytest.approx(w_max)
    assert analytic.steady_state_wheel_speed(-p.supply_voltage - 5, p) == pytest.approx(-w_max)
    assert analytic.motor_torque(p.supply_voltage, w_max, p) == pytest.approx(
        p.wheel_damping * w_max, rel=1e-12)


def test_lateral_velocity_is_the_side_slip() -> None:
    for th in (0.0, 0.7, -2.5, math.pi / 2):
        c, s = math.cos(th), math.sin(th)
        assert analytic.lateral_velocity(1.3 * c, 1.3 * s, th) == pytest.approx(0.0, abs=1e-15)
        # a velocity of 0.4 m/s to the robot's left (+90 deg from the heading)
        assert analytic.lateral_velocity(-0.4 * s, 0.4 * c, th) == pytest.approx(0.4, rel=1e-14)


def test_unicycle_is_eq_3_15() -> None:
    assert analytic.unicycle(math.pi / 3, 2.0, -0.5) == pytest.approx((1.0, math.sqrt(3), -0.5))


@pytest.mark.parametrize("model", ["precise", "simplified"])
def test_state_derivative_kinematic_rows(model: analytic.Model) -> None:
    """Rows 0-4 of the derivative: eq 3.14 from the state's wheel speeds; rows 5-6 the wheel
    accelerations of the body accelerations (eq 3.9-3.10 inverted)."""
    p = RobotParams(J_m=1e-5)
    th, phr, phl = 0.9, 7.0, 3.0
    state = np.array([0.3, -0.2, th, 1.0, 2.0, phr, phl])
    u = np.array([10.0, -4.0])
    out = analytic.dynamics(0.0, state, u, p, model)
    v = p.R * (phr + phl) / 2
    w = p.R * (phr - phl) / (2 * p.L)
    np.testing.assert_allclose(out[:5], [v * math.cos(th), v * math.sin(th), w, phr, phl],
                               rtol=1e-14)
    tau = [analytic.motor_torque(u[i], state[5 + i], p) - p.wheel_damping * state[5 + i]
           for i in range(2)]
    vd, wd = analytic.body_accelerations(v, w, tau[0], tau[1], p, model)
    np.testing.assert_allclose(out[5:], [(vd + p.L * wd) / p.R, (vd - p.L * wd) / p.R],
                               rtol=1e-12)


def test_precise_mass_matrix_is_the_kinetic_energy() -> None:
    """1/2 eta^T M eta = the kinetic energy of the chassis + two spinning wheels, summed here
    from the composite quantities (translation of the CoM, yaw about it, wheel spin)."""
    p = RobotParams(J_m=3e-5)
    m_hat = analytic.wheel_mass_matrix(p, "precise")
    for phr, phl in ((4.0, 1.0), (-2.0, 3.0)):
        v = p.R * (phr + phl) / 2
        w = p.R * (phr - phl) / (2 * p.L)
        # CoM d ahead of A: its velocity (v, d w) in the body frame
        ke = 0.5 * p.m * (v * v + (p.d * w) ** 2) + 0.5 * p.I * w * w
        ke += 0.5 * p.wheel_inertia_effective * (phr * phr + phl * phl)
        eta = np.array([phr, phl])
        assert 0.5 * eta @ m_hat @ eta == pytest.approx(ke, rel=1e-12)


def test_wheel_jacobian_maps_wheel_speeds_to_body_velocities() -> None:
    t = analytic.wheel_jacobian(ODD)
    for phr, phl in ((4.0, 1.0), (-2.0, 3.0)):
        np.testing.assert_allclose(t @ [phr, phl], analytic.wheel_to_body(phr, phl, ODD.R, ODD.L),
                                   rtol=1e-14)


def test_unknown_model_names_the_choices_everywhere() -> None:
    for call in (lambda: analytic.body_mass_matrix(P, "exact"),  # type: ignore[arg-type]
                 lambda: analytic.body_accelerations(0, 0, 0, 0, P, "exact"),  # type: ignore
                 lambda: analytic.dynamics(0, np.zeros(7), np.zeros(2), P, "exact")):  # type: ignore
        with pytest.raises(ValueError,
                           match=r"^model = 'exact': expected one of precise, simplified$"):
            call()


def test_the_default_model_is_the_precise_one() -> None:
    """With d > 0 the two models differ (the d w^2 term): the default must be "precise"."""
    args = (0.3, 2.0, 0.4, -0.1)
    precise = analytic.body_accelerations(*args, P, "precise")
    assert analytic.body_accelerations(*args, P) == precise
    assert precise != analytic.body_accelerations(*args, P, "simplified")
    np.testing.assert_array_equal(analytic.body_mass_matrix(P),
                                  analytic.body_mass_matrix(P, "precise"))
    np.testing.assert_array_equal(analytic.wheel_mass_matrix(P),
                                  analytic.wheel_mass_matrix(P, "precise"))
    s = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 5.0, -5.0])
    np.testing.assert_array_equal(analytic.dynamics(0.0, s, np.zeros(2), P),
                                  analytic.dynamics(0.0, s, np.zeros(2), P, "precise"))
