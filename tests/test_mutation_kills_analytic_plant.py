"""analytic_plant.py: the MuJoCo-shaped arrays it exposes, and its response to each input the
loop writes (wheel torques, a world force, Coulomb friction, voltages off) against closed-form
solutions of the simplified model (issue 13, written against mutmut's survivors).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from twmr_mj.analytic_plant import AnalyticPlant
from twmr_mj.params import RobotParams

P = RobotParams(b_m=0.0)
T = 0.5  # s of simulation: 500 RK4 steps


def _plant(theta: float = 0.0, p: RobotParams = P) -> AnalyticPlant:
    plant = AnalyticPlant(p, "simplified", timestep=0.001)
    plant.reset(0.2, -0.1, theta)
    plant.disable_motors()
    return plant


def _v_w(plant: AnalyticPlant) -> tuple[float, float]:
    qv = plant.data.qvel
    th = plant.pose()[2]
    return qv[0] * math.cos(th) + qv[1] * math.sin(th), qv[5]


def test_layout_after_reset() -> None:
    plant = AnalyticPlant(P)
    assert plant.kind == "simplified" and plant.model.opt.timestep == 0.001
    plant.reset(1.0, 2.0, 0.8)
    np.testing.assert_allclose(plant.data.qpos, [1.0, 2.0, P.R, math.cos(0.4), 0, 0,
                                                 math.sin(0.4), 0, 0], atol=1e-15)
    assert not plant.data.qvel.any() and plant.data.time == 0.0
    assert plant.pose() == pytest.approx((1.0, 2.0, 0.8))
    assert (plant.root_qpos_adr, plant.wheel_qpos_adr, plant.wheel_dofs) == (0, (7, 8), (6, 7))
    assert plant.chassis_id == 1 and plant.warning_count() == 0
    assert plant.data.qfrc_applied.shape == (8,) and plant.data.xfrc_applied.shape == (2, 6)
    assert plant.data.ctrl.shape == (2,)
    assert plant.model.actuator_gainprm[0, 0] == 1.0
    plant.chassis_wrench()[1] = 3.0
    assert plant.data.xfrc_applied[1, 1] == 3.0


def test_equal_wheel_torques_accelerate_along_the_heading() -> None:
    """m v_dot = 2 tau / R: v = 2 tau t / (m R), x = v t / 2 along theta."""
    th, tau = 0.7, 0.3
    plant = _plant(th)
    plant.data.qfrc_applied[6] = plant.data.qfrc_applied[7] = tau
    plant.step(500)
    assert plant.data.time == pytest.approx(T)
    v = 2 * tau * T / (P.m * P.R)
    v_now, w_now = _v_w(plant)
    assert v_now == pytest.approx(v, rel=1e-10) and w_now == pytest.approx(0.0, abs=1e-14)
    x, y, theta = plant.pose()
    d = v * T / 2
    assert (x, y) == pytest.approx((0.2 + d * math.cos(th), -0.1 + d * math.sin(th)), rel=1e-10)
    assert theta == pytest.approx(th, abs=1e-13)
    qv = plant.data.qvel
    assert (qv[0], qv[1]) == pytest.approx((v * math.cos(th), v * math.sin(th)), rel=1e-10)
    assert (qv[6], qv[7]) == pytest.approx((v / P.R, v / P.R), rel=1e-10)
    assert (plant.data.qpos[7], plant.data.qpos[8]) == pytest.approx((v * T / 2 / P.R,) * 2,
                                                                     rel=1e-10)


def test_opposite_wheel_torques_turn() -> None:
    """I w_dot = 2 L tau / R: theta = L tau t^2 / (R I)."""
    tau = 0.2
    plant = _plant(0.3)
    plant.data.qfrc_applied[6], plant.data.qfrc_applied[7] = tau, -tau
    plant.step(500)
    w = 2 * P.L * tau * T / (P.R * P.I)
    assert _v_w(plant)[1] == pytest.approx(w, rel=1e-10)
    assert plant.pose()[2] == pytest.approx(0.3 + w * T / 2, rel=1e-10)
    assert plant.pose()[:2] == pytest.approx((0.2, -0.1), abs=1e-12)
    qv = plant.data.qvel
    assert (qv[6], qv[7]) == pytest.approx((w * P.L / P.R, -w * P.L / P.R), rel=1e-10)


@pytest.mark.parametrize("th", [0.0, 1.1, -2.3])
def test_a_world_force_acts_through_its_component_along_the_heading(th: float) -> None:
    fx, fy = 2.0, -1.5
    plant = _plant(th)
    plant.data.xfrc_applied[1, 0], plant.data.xfrc_applied[1, 1] = fx, fy
    plant.step(500)
    f_long = fx * math.cos(th) + fy * math.sin(th)
    assert _v_w(plant)[0] == pytest.approx(f_long * T / P.m, rel=1e-10)
    assert _v_w(plant)[1] == pytest.approx(0.0, abs=1e-13)


def test_coulomb_friction_brakes_and_does_nothing_at_rest() -> None:
    """Both wheels spinning forward at v0 / R with friction f each: m v_dot = -2 f / R."""
    f, v0 = 0.05, 0.4
    plant = _plant()
    plant.set_wheel_friction(f, f)
    assert tuple(plant.model.dof_frictionloss[6:8]) == (f, f)
    plant.data.qvel[6] = plant.data.qvel[7] = v0 / P.R
    plant.step(500)
    assert _v_w(plant)[0] == pytest.approx(v0 - 2 * f * T / (P.m * P.R), rel=1e-10)
    back = _plant()
    back.set_wheel_friction(f, 0.0)  # right wheel only, spinning backwards: pushes forward
    back.data.qvel[6] = back.data.qvel[7] = -v0 / P.R
    back.step(500)
    assert _v_w(back)[0] == pytest.approx(-v0 + f * T / (P.m * P.R), rel=1e-9)
    still = _plant()
    still.set_wheel_friction(f, f)
    still.step(50)
    assert not still.data.qvel.any()


def test_voltages_drive_only_while_the_motors_are_on() -> None:
    on = AnalyticPlant(P, "simplified")
    on.data.ctrl[:] = (12.0, 12.0)
    on.step(10)
    off = _plant()
    off.data.ctrl[:] = (12.0, 12.0)
    off.step(10)
    assert on.data.qvel[6] > 0 and not off.data.qvel.any()
    assert not off.model.actuator_biasprm.any()


def test_viscous_friction_on_the_wheels() -> None:
    """Motors off, wheels at v0 / R: m v_dot = -2 c v / R^2, v = v0 exp(-2 c t / (m R^2))."""
    p = RobotParams(b_m=0.05)
    plant = _plant(p=p)
    v0 = 0.4
    plant.data.qvel[6] = plant.data.qvel[7] = v0 / p.R
    plant.step(500)
    k = 2 * p.wheel_damping / (p.m * p.R**2)
    assert _v_w(plant)[0] == pytest.approx(v0 * math.exp(-k * T), rel=1e-10)


def test_arrays_have_mujocos_sizes() -> None:
    """The robot's MJCF sizes: nq = 9, nv = 8, nu = 2 (mjNGAIN = mjNBIAS = 10), two bodies
    with applied wrenches (world and chassis)."""
    plant = AnalyticPlant(P)
    assert plant.data.qpos.shape == (9,) and plant.data.qvel.shape == (8,)
    assert plant.model.dof_frictionloss.shape == (8,)
    assert plant.model.actuator_gainprm.shape == (2, 10)
    assert plant.model.actuator_biasprm.shape == (2, 10)


def test_steps_in_several_calls_continue_the_motion() -> None:
    """Opposite torques, in two calls of 250 steps: phi_R = -phi_L = L^2 tau t^2 / (R^2 I),
    and the time adds up."""
    tau = 0.2
    plant = _plant(0.3)
    plant.data.qfrc_applied[6], plant.data.qfrc_applied[7] = tau, -tau
    plant.step(250)
    plant.step(250)
    assert plant.data.time == pytest.approx(T)
    phi = P.L**2 * tau * T**2 / (P.R**2 * P.I)
    assert (plant.data.qpos[7], plant.data.qpos[8]) == pytest.approx((phi, -phi), rel=1e-10)
    w = 2 * P.L * tau * T / (P.R * P.I)
    assert plant.pose()[2] == pytest.approx(0.3 + w * T / 2, rel=1e-10)
    assert (plant.data.qvel[6], plant.data.qvel[7]) == pytest.approx(
        (w * P.L / P.R, -w * P.L / P.R), rel=1e-10)


def test_coulomb_friction_at_a_low_wheel_speed() -> None:
    """Below 1 rad/s too: m v_dot = -2 f / R until the wheels stop."""
    f, v0 = 0.01, 0.03  # 0.4 rad/s
    plant = _plant()
    plant.set_wheel_friction(f, f)
    plant.data.qvel[6] = plant.data.qvel[7] = v0 / P.R
    plant.step(100)
    assert _v_w(plant)[0] == pytest.approx(v0 - 2 * f * 0.1 / (P.m * P.R), rel=1e-9)


def test_set_timestep() -> None:
    plant = _plant()
    plant.set_timestep(0.002)
    plant.step(3)
    assert plant.model.opt.timestep == 0.002 and plant.data.time == pytest.approx(0.006)


def test_defaults_start_at_the_origin_and_step_once() -> None:
    plant = AnalyticPlant(P)
    assert plant.pose() == (0.0, 0.0, 0.0)
    plant.reset(1.0, 1.0, 1.0)
    plant.reset()
    assert plant.pose() == (0.0, 0.0, 0.0)
    plant.step()
    assert plant.data.time == 0.001
