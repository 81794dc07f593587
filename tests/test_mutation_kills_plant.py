"""plant.py: the named accessors against MuJoCo's own arrays and rotations worked by hand, the
spec's numbers against the parameters they come from, the switches, and the checks with their
messages (issue 13, written against mutmut's survivors).
"""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from twmr_mj import analytic
from twmr_mj.params import RobotParams
from twmr_mj.plant import PhysicsError, Plant, build_spec

P = RobotParams(J_m=2e-5, gear_ratio=2.5, caster_x=0.22, caster_radius=0.03, d=0.04)


@pytest.fixture(scope="module")
def plant() -> Plant:
    return Plant(P)


def test_reset_puts_a_at_the_pose_at_rest(plant: Plant) -> None:
    for x, y, th in ((0.3, -0.2, 0.7), (-1.0, 2.0, -2.9), (0.0, 0.0, math.pi)):
        plant.reset(x, y, th)
        px, py, pth = plant.pose()
        assert (px, py) == pytest.approx((x, y), abs=1e-15)
        assert math.remainder(pth - th, math.tau) == pytest.approx(0.0, abs=1e-12)
        q = plant.data.qpos[plant.root_qpos_adr:plant.root_qpos_adr + 7]
        assert q[2] == P.R
        np.testing.assert_allclose(q[3:], [math.cos(th / 2), 0, 0, math.sin(th / 2)], atol=1e-15)
        assert not plant.data.qvel.any() and plant.time == 0.0
    plant.reset()
    assert plant.pose() == pytest.approx((0.0, 0.0, 0.0))


def test_velocities_rotated_by_hand(plant: Plant) -> None:
    """Free joint: world-frame linear velocity, body-frame angular velocity. With a roll phi
    about the body x axis after the yaw th, the world z of R_z(th) R_x(phi) (0, wy, wz) is
    wy sin(phi) + wz cos(phi)."""
    plant.reset(0.1, 0.2, 0.6)
    a = plant.root_qpos_adr
    th, phi = 0.6, 0.3
    qz = np.array([math.cos(th / 2), 0, 0, math.sin(th / 2)])
    qx = np.array([math.cos(phi / 2), math.sin(phi / 2), 0, 0])
    q = np.empty(4)
    mujoco.mju_mulQuat(q, qz, qx)
    plant.data.qpos[a + 3:a + 7] = q
    dof = plant.model.jnt_dofadr[plant.model.joint("root").id]
    plant.data.qvel[dof:dof + 6] = (0.8, -0.5, 0.0, 0.0, 0.4, 1.1)
    xd, yd, wz = plant.world_velocity()
    assert (xd, yd) == (0.8, -0.5)
    assert wz == pytest.approx(0.4 * math.sin(phi) + 1.1 * math.cos(phi), rel=1e-12)
    fwd, w = plant.body_velocity()
    yaw = plant.pose()[2]
    assert fwd == pytest.approx(0.8 * math.cos(yaw) - 0.5 * math.sin(yaw), rel=1e-12)
    assert w == wz
    assert plant.lateral_velocity() == pytest.approx(
        analytic.lateral_velocity(0.8, -0.5, yaw), rel=1e-12)
    assert plant.lateral_velocity() == pytest.approx(-0.5 * math.cos(yaw) - 0.8 * math.sin(yaw))


def test_wheel_layout_and_readings(plant: Plant) -> None:
    m = plant.model
    assert plant.wheel_qpos_adr == (m.jnt_qposadr[m.joint("wheel_right").id],
                                    m.jnt_qposadr[m.joint("wheel_left").id])
    assert plant.wheel_dofs == (m.jnt_dofadr[m.joint("wheel_right").id],
                                m.jnt_dofadr[m.joint("wheel_left").id])
    assert plant.root_qpos_adr == m.jnt_qposadr[m.joint("root").id]
    assert plant.chassis_id == m.body("chassis").id
    plant.reset()
    qr, ql = plant.wheel_qpos_adr
    dr, dl = plant.wheel_dofs
    plant.data.qpos[qr], plant.data.qpos[ql] = 1.25, -0.5
    plant.data.qvel[dr], plant.data.qvel[dl] = 3.0, -2.0
    assert plant.wheel_angles() == (1.25, -0.5)
    assert plant.wheel_speeds() == (3.0, -2.0)
    mujoco.mj_forward(m, plant.data)
    assert plant.sensor("encoder_right_angle")[0] == pytest.approx(1.25)
    assert plant.sensor("encoder_left_speed")[0] == pytest.approx(-2.0)
    assert plant.sensor("pose_orientation").shape == (4,)


def test_motor_torques_are_the_dc_motor_model(plant: Plant) -> None:
    plant.reset()
    dr, dl = plant.wheel_dofs
    plant.data.qvel[dr], plant.data.qvel[dl] = 4.0, -3.0
    plant.set_voltage(10.0, -7.0)
    assert tuple(plant.data.ctrl) == (10.0, -7.0)
    mujoco.mj_forward(plant.model, plant.data)
    tr, tl = plant.wheel_torques()
    assert tr == pytest.approx(analytic.motor_torque(10.0, 4.0, P), rel=1e-10)
    assert tl == pytest.approx(analytic.motor_torque(-7.0, -3.0, P), rel=1e-10)
    plant.set_voltage(100.0, -100.0)  # MuJoCo clamps to the supply, like the motor model
    mujoco.mj_forward(plant.model, plant.data)
    assert plant.wheel_torques()[0] == pytest.approx(analytic.motor_torque(100.0, 4.0, P))
    assert plant.wheel_torques()[1] == pytest.approx(analytic.motor_torque(-100.0, -3.0, P))


def test_spec_takes_its_numbers_from_the_parameters() -> None:
    spec = build_spec(P)
    chassis = spec.body("chassis")
    np.testing.assert_allclose(chassis.pos, [0, 0, P.R])
    assert chassis.mass == pytest.approx(P.chassis_mass)
    np.testing.assert_allclose(chassis.ipos, [P.chassis_com_x, 0, P.chassis_com_z])
    izz = P.chassis_inertia_zz
    np.testing.assert_allclose(chassis.inertia, [0.55 * izz, 0.55 * izz, izz])
    caster = spec.geom("caster")
    np.testing.assert_allclose(caster.pos, [0.22, 0, 0.03 - P.R])
    assert caster.size[0] == 0.03
    for side, y in (("right", -P.L), ("left", P.L)):
        body = spec.body(f"wheel_{side}")
        np.testing.assert_allclose(body.pos, [0, y, 0])
        assert body.mass == P.wheel_mass
        np.testing.assert_allclose(body.inertia, [P.wheel_diameter_inertia, P.wheel_spin_inertia,
                                                  P.wheel_diameter_inertia])
        assert spec.geom(f"wheel_{side}").size[0] == P.R
        np.testing.assert_allclose(spec.geom(f"wheel_{side}_visual").size[:2],
                                   [P.R, P.wheel_width / 2])
        joint = spec.joint(f"wheel_{side}")
        assert joint.damping[0] == pytest.approx(2.5**2 * P.b_m)
        assert joint.armature == pytest.approx(2.5**2 * 2e-5)
        motor = spec.actuator(f"motor_{side}")
        assert motor.gear[0] == 2.5
        assert motor.gainprm[0] == pytest.approx(P.kt / P.Ra)
        assert motor.biasprm[2] == pytest.approx(-P.kt * P.kb / P.Ra)
        np.testing.assert_allclose(motor.ctrlrange, [-24.0, 24.0])


def test_the_wheels_sit_on_the_floor_and_the_caster_touches_it(plant: Plant) -> None:
    plant.reset()
    d = plant.data
    for side in ("right", "left"):
        assert d.xpos[plant.model.body(f"wheel_{side}").id][2] == pytest.approx(P.R)
    g = plant.model.geom("caster").id
    assert d.geom_xpos[g][2] - P.caster_radius == pytest.approx(0.0, abs=1e-12)
    assert d.geom_xpos[g][0] == pytest.approx(0.22)


def test_switches(plant: Plant) -> None:
    plant.reset()
    plant.set_wheel_friction(0.1, 0.09)
    dr, dl = plant.wheel_dofs
    assert (plant.model.dof_frictionloss[dr], plant.model.dof_frictionloss[dl]) == (0.1, 0.09)
    plant.chassis_wrench()[0] = 2.0
    assert plant.data.xfrc_applied[plant.chassis_id, 0] == 2.0
    plant.chassis_wrench()[0] = 0.0
    fresh = Plant(P)
    fresh.disable_motors()
    fresh.set_voltage(10.0, 10.0)
    mujoco.mj_forward(fresh.model, fresh.data)
    assert fresh.wheel_torques() == (0.0, 0.0)
    assert not fresh.model.actuator_biasprm.any()


def test_step_advances_time_and_check_reports(plant: Plant) -> None:
    plant.reset()
    plant.step(7)
    assert plant.time == pytest.approx(7 * plant.model.opt.timestep)
    plant.check()
    assert plant.warning_count() == 0
    plant.data.qvel[0] = math.nan
    with pytest.raises(PhysicsError, match=r"^t = 0\.0070 s: non-finite state$"):
        plant.check()
    plant.reset()
    plant.data.warning[mujoco.mjtWarning.mjWARN_BADQACC].number = 3
    plant.data.warning[mujoco.mjtWarning.mjWARN_BADQACC].lastinfo = 5
    with pytest.raises(PhysicsError, match=r"^t = 0\.0000 s: MuJoCo warning mjWARN_BADQACC "
                                           r"\(x3, info 5\)$"):
        plant.check()
    plant.data.warning[mujoco.mjtWarning.mjWARN_INERTIA].number = 2
    assert plant.warning_count() == 5
    plant.reset()
    assert plant.warning_count() == 0


def test_build_model_copies_are_independent() -> None:
    a, b = Plant(P), Plant(P)
    a.set_wheel_friction(0.5, 0.5)
    assert b.model.dof_frictionloss[b.wheel_dofs[0]] == 0.0


def test_default_parameters() -> None:
    assert Plant().params == RobotParams()


def test_heading_of_a_tilted_chassis(plant: Plant) -> None:
    """Yaw th, then a roll phi about the body x axis: the heading read is th (ZYX angles)."""
    plant.reset()
    a = plant.root_qpos_adr
    for th, phi in ((0.6, 0.3), (-2.0, -0.2)):
        qz = np.array([math.cos(th / 2), 0, 0, math.sin(th / 2)])
        qx = np.array([math.cos(phi / 2), math.sin(phi / 2), 0, 0])
        q = np.empty(4)
        mujoco.mju_mulQuat(q, qz, qx)
        plant.data.qpos[a + 3:a + 7] = q
        assert plant.pose()[2] == pytest.approx(th, abs=1e-12)


def test_step_defaults_to_one_physics_step(plant: Plant) -> None:
    plant.reset()
    plant.step()
    assert plant.time == plant.model.opt.timestep
