"""actuator.py, without a loop: the voltage mapping against the motor model of analytic.py
(eq 3.46 and its inverse), each side's clipping and counters, the torque delivered by a clipped
voltage, the torque mode, and the traction limit from the static wheel load (issue 13, mutmut).
"""

from __future__ import annotations

import math

import pytest

from twmr_mj import analytic
from twmr_mj.actuator import Actuator, traction_limit
from twmr_mj.params import RobotParams

NOM = RobotParams(gear_ratio=3.0, kt=0.2, kb=0.3, Ra=5.0, supply_voltage=20.0)
DOF_R, DOF_L = 6, 7


def _voltage_driver(**kw: object) -> tuple[Actuator, list[float], list[float], object]:
    act = Actuator(NOM, **kw)  # type: ignore[arg-type]
    ctrl = [0.0, 0.0]
    qfrc = [0.0] * 8
    return act, ctrl, qfrc, act.driver(ctrl, qfrc, DOF_R, DOF_L)


def test_voltage_is_the_motor_model_inverse() -> None:
    act = Actuator(NOM)
    for tau, w in ((0.3, 4.0), (-0.2, -6.0), (0.0, 2.5), (0.5, 0.0)):
        assert act.voltage(tau, w) == pytest.approx(analytic.motor_voltage(tau, w, NOM),
                                                    rel=1e-14, abs=1e-14)
        assert analytic.motor_torque(act.voltage(tau, w), w, NOM) == pytest.approx(tau,
                                                                                   abs=1e-13)


def test_unsaturated_step_writes_the_inverse_and_returns_the_command() -> None:
    act, ctrl, qfrc, drive = _voltage_driver()
    out = drive(0.3, -0.2, 4.0, -6.0, 9.0)  # tau_d is not applied here in voltage mode
    assert ctrl == pytest.approx([analytic.motor_voltage(0.3, 4.0, NOM),
                                  analytic.motor_voltage(-0.2, -6.0, NOM)], rel=1e-14)
    assert out == pytest.approx((0.3, -0.2, ctrl[0], ctrl[1], False), rel=1e-14)
    assert out[4] is False
    assert qfrc == [0.0] * 8
    assert (act.saturated_steps, act.saturated_right, act.saturated_left) == (0, 0, 0)


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_right_side_clipped_delivers_the_clipped_voltages_torque(sign: float) -> None:
    act, ctrl, _, drive = _voltage_driver()
    w_r, w_l = 2.0, 1.0
    tau_r, tau_l, v_r, v_l, sat = drive(sign * 5.0, 0.1, w_r, w_l, 0.0)
    assert sat is True
    assert v_r == ctrl[0] == sign * NOM.supply_voltage
    assert tau_r == pytest.approx(analytic.motor_torque(v_r, w_r, NOM), rel=1e-12)
    assert v_l == ctrl[1] == pytest.approx(analytic.motor_voltage(0.1, w_l, NOM), rel=1e-14)
    assert tau_l == pytest.approx(0.1, rel=1e-12)  # the unclipped side delivers its command
    assert (act.saturated_steps, act.saturated_right, act.saturated_left) == (1, 1, 0)


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_left_side_clipped_at_its_own_limit(sign: float) -> None:
    act, ctrl, _, drive = _voltage_driver(voltage_limit=(None, 6.0))
    assert (act.v_max_right, act.v_max_left) == (20.0, 6.0)
    tau_r, tau_l, v_r, v_l, sat = drive(0.1, sign * 1.0, 1.0, sign * 1.0, 0.0)
    assert sat is True
    assert v_l == ctrl[1] == sign * 6.0
    assert v_r == ctrl[0] == pytest.approx(analytic.motor_voltage(0.1, 1.0, NOM), rel=1e-14)
    assert tau_l == pytest.approx(analytic.motor_torque(sign * 6.0, sign * 1.0, NOM), rel=1e-12)
    assert tau_r == pytest.approx(0.1, rel=1e-12)
    assert (act.saturated_steps, act.saturated_right, act.saturated_left) == (1, 0, 1)
    drive(5.0, 5.0, 0.0, 0.0, 0.0)  # both sides: one saturated step, one more per side
    assert (act.saturated_steps, act.saturated_right, act.saturated_left) == (2, 1, 2)


def test_voltage_exactly_at_the_limit_is_not_saturated() -> None:
    act, _, _, drive = _voltage_driver()
    tau = (20.0 - NOM.kb * NOM.gear_ratio * 1.0) * NOM.gear_ratio * NOM.kt / NOM.Ra
    assert analytic.motor_voltage(tau, 1.0, NOM) == pytest.approx(20.0, rel=1e-15)
    out = drive(tau * (1 - 1e-12), -tau * (1 - 1e-12), 1.0, -1.0, 0.0)
    assert out[4] is False and act.saturated_steps == 0


def test_zero_limit_means_the_supply() -> None:
    act = Actuator(NOM, voltage_limit=(0.0, 0.0))
    assert (act.v_max_right, act.v_max_left) == (20.0, 20.0)
    act = Actuator(NOM, voltage_limit=(7.0, None))
    assert (act.v_max_right, act.v_max_left) == (7.0, 20.0)


def test_torque_mode_writes_joint_torques_plus_disturbance() -> None:
    act = Actuator(NOM, torque_mode=True, torque_limit=1.0)
    assert act.torque_mode is True and act.tau_max == 1.0
    ctrl = [0.0, 0.0]
    qfrc = [0.0] * 8
    drive = act.driver(ctrl, qfrc, DOF_R, DOF_L)
    out = drive(0.4, -0.3, 50.0, 50.0, 0.25)
    assert out == (0.4, -0.3, 0.0, 0.0, False)
    assert (qfrc[DOF_R], qfrc[DOF_L]) == pytest.approx((0.65, -0.05))
    assert ctrl == [0.0, 0.0] and qfrc[:6] == [0.0] * 6
    out = drive(1.5, 0.2, 0.0, 0.0, 0.0)
    assert out == (1.0, 0.2, 0.0, 0.0, True)
    assert (act.saturated_steps, act.saturated_right, act.saturated_left) == (1, 1, 0)
    out = drive(-0.2, -3.0, 0.0, 0.0, -0.5)
    assert out == (-0.2, -1.0, 0.0, 0.0, True)
    assert (qfrc[DOF_R], qfrc[DOF_L]) == pytest.approx((-0.7, -1.5))
    assert (act.saturated_steps, act.saturated_right, act.saturated_left) == (2, 1, 1)
    out = drive(-2.0, 2.0, 0.0, 0.0, 0.0)
    assert out == (-1.0, 1.0, 0.0, 0.0, True)
    assert (act.saturated_steps, act.saturated_right, act.saturated_left) == (3, 2, 2)
    assert drive(1.0, -1.0, 0.0, 0.0, 0.0)[4] is False  # at the limit: not clipped


def test_torque_mode_without_a_limit_never_clips() -> None:
    act = Actuator(NOM, torque_mode=True)
    assert act.tau_max == math.inf
    qfrc = [0.0] * 8
    out = act.driver([0.0, 0.0], qfrc, 0, 1)(1e6, -1e6, 0.0, 0.0, 0.0)
    assert out == (1e6, -1e6, 0.0, 0.0, False)
    assert qfrc[:2] == [1e6, -1e6]


@pytest.mark.parametrize("p", [RobotParams(), RobotParams(m=14.0, I=7.0, d=0.1, caster_x=0.3,
                                                          R=0.1)])
def test_traction_limit_from_the_static_wheel_load(p: RobotParams) -> None:
    """Moments about the caster contact: the two wheels carry m g (caster_x - d) / caster_x;
    one wheel's limit is mu times half of that, times R."""
    g, mu = 9.81, 0.8
    wheel_load = p.m * g * (p.caster_x - p.d) / p.caster_x / 2.0
    assert traction_limit(p, mu=mu) == pytest.approx(mu * wheel_load * p.R, rel=1e-14)
    assert traction_limit(p) == pytest.approx(wheel_load * p.R, rel=1e-14)
    assert traction_limit(p, g=1.62) == pytest.approx(traction_limit(p) * 1.62 / 9.81)


def test_clipping_exactly_at_and_just_past_the_limits() -> None:
    """A voltage exactly at its limit is not clipped (on either side); a weak motor's limit
    below 1 V clips to its own sign; a torque exactly at the limit is not clipped."""
    act = Actuator(NOM, voltage_limit=(0.5, 0.4))
    ctrl = [0.0, 0.0]
    drive = act.driver(ctrl, [0.0] * 8, DOF_R, DOF_L)
    emf = NOM.kb * NOM.gear_ratio
    # phi_dot chosen so that tau = 0 gives exactly the limit: V = emf phi_dot
    out = drive(0.0, 0.0, 0.5 / emf, -0.4 / emf, 0.0)
    assert ctrl == [0.5, -0.4]  # exactly: emf * (0.5 / emf) rounds back to 0.5 here
    assert out[4] is False and act.saturated_steps == 0
    out = drive(0.0, 0.0, -0.5 / emf, 0.4 / emf, 0.0)  # the other sign on each side
    assert ctrl == [-0.5, 0.4]
    assert out[4] is False and act.saturated_steps == 0
    out = drive(0.1, 0.1, 0.0, 0.0, 0.0)  # 0.83 V and 0.83 V: both clipped, positive
    assert (out[2], out[3], out[4]) == (0.5, 0.4, True)
    out = drive(-0.1, -0.1, 0.0, 0.0, 0.0)
    assert (out[2], out[3], out[4]) == (-0.5, -0.4, True)
    assert (act.saturated_steps, act.saturated_right, act.saturated_left) == (2, 2, 2)
    torque = Actuator(NOM, torque_mode=True, torque_limit=0.5)
    drive = torque.driver([0.0, 0.0], [0.0] * 8, DOF_R, DOF_L)
    assert drive(0.8, 0.8, 0.0, 0.0, 0.0) == (0.5, 0.5, 0.0, 0.0, True)
    assert drive(-0.5, -0.5, 0.0, 0.0, 0.0) == (-0.5, -0.5, 0.0, 0.0, False)
    assert drive(0.5, 0.5, 0.0, 0.0, 0.0) == (0.5, 0.5, 0.0, 0.0, False)
    assert (torque.saturated_right, torque.saturated_left) == (1, 1)

