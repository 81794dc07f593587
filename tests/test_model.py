"""The MJCF robot: loads, is fully named, steps without warnings, and its file matches the
parameter defaults."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from twmr_mj import analytic
from twmr_mj.params import RobotParams
from twmr_mj.plant import MODEL_DIR, SCENE_XML, Plant, build_model


def test_scene_steps_10s_of_random_voltages_without_warnings(plant: Plant) -> None:
    rng = np.random.default_rng(1234)
    n = round(10.0 / plant.model.opt.timestep)
    for k in range(n):
        if k % 50 == 0:
            plant.set_voltage(*rng.uniform(-24, 24, size=2))
        plant.step()
    plant.check()
    assert plant.warning_count() == 0
    assert np.isfinite(plant.data.qpos).all()
    # still upright on its wheels: chassis z axis points up
    assert plant.data.xmat[plant.chassis_id][8] > 0.999


def test_every_element_is_named() -> None:
    model = mujoco.MjModel.from_xml_path(str(MODEL_DIR / "twmr.xml"))
    for kind, count in ((mujoco.mjtObj.mjOBJ_BODY, model.nbody), (mujoco.mjtObj.mjOBJ_JOINT,
                        model.njnt), (mujoco.mjtObj.mjOBJ_GEOM, model.ngeom),
                        (mujoco.mjtObj.mjOBJ_ACTUATOR, model.nu),
                        (mujoco.mjtObj.mjOBJ_SENSOR, model.nsensor)):
        start = 1 if kind == mujoco.mjtObj.mjOBJ_BODY else 0  # the world body
        for i in range(start, count):
            assert mujoco.mj_id2name(model, kind, i), f"unnamed {kind} {i}"


def test_file_numbers_equal_the_parameter_defaults() -> None:
    raw = mujoco.MjModel.from_xml_path(str(SCENE_XML))
    built = build_model(RobotParams())
    for name in ("body_mass", "body_inertia", "body_ipos", "body_pos", "geom_size", "geom_pos",
                 "dof_damping", "dof_armature", "actuator_gear", "actuator_gainprm",
                 "actuator_biasprm", "actuator_ctrlrange"):
        np.testing.assert_allclose(getattr(raw, name), getattr(built, name), rtol=1e-12,
                                   atol=1e-15, err_msg=name)


def test_actuator_force_is_the_dc_motor_model(plant: Plant) -> None:
    """MuJoCo's actuator torque at the wheel equals eq 3.46 with the gear (oracle: analytic)."""
    rng = np.random.default_rng(7)
    p = plant.params
    for _ in range(20):
        v = rng.uniform(-30, 30, size=2)  # includes voltages beyond the supply (clamped)
        plant.set_voltage(*v)
        plant.data.qvel[plant._wheel_qvel[0]] = rng.uniform(-30, 30)
        plant.data.qvel[plant._wheel_qvel[1]] = rng.uniform(-30, 30)
        mujoco.mj_forward(plant.model, plant.data)
        wr, wl = plant.wheel_speeds()
        tr, tl = plant.wheel_torques()
        assert tr == pytest.approx(analytic.motor_torque(v[0], wr, p), rel=1e-12, abs=1e-12)
        assert tl == pytest.approx(analytic.motor_torque(v[1], wl, p), rel=1e-12, abs=1e-12)
        # the voltage that gives a torque (eq 3.46 inverted) round-trips
        assert analytic.motor_torque(analytic.motor_voltage(tr, wr, p), wr, p) == pytest.approx(
            tr, abs=1e-9) or abs(analytic.motor_voltage(tr, wr, p)) >= p.supply_voltage - 1e-9


def test_sensors_read_what_the_state_says(plant: Plant) -> None:
    plant.reset(1.0, -2.0, theta=2.5)
    plant.set_voltage(10.0, 6.0)
    plant.step(500)
    mujoco.mj_forward(plant.model, plant.data)
    x, y, th = plant.pose()
    np.testing.assert_allclose(plant.sensor("pose_position")[:2], [x, y], atol=1e-12)
    q = plant.sensor("pose_orientation")
    assert math.remainder(2 * math.atan2(q[3], q[0]) - th, 2 * math.pi) == pytest.approx(
        0.0, abs=1e-6)
    np.testing.assert_allclose(plant.sensor("encoder_right_speed"), plant.wheel_speeds()[0])
    np.testing.assert_allclose(plant.sensor("encoder_left_angle"), plant.wheel_angles()[1])
    # the gyro is in the (slightly tilted) body frame; the chassis tilt is micro-radians
    assert plant.sensor("yaw_rate")[2] == pytest.approx(plant.world_velocity()[2], rel=1e-6)


def test_mass_matrix_from_mj_fullM_matches_analytic_at_any_pose(plant: Plant) -> None:
    rng = np.random.default_rng(3)
    ref = analytic.wheel_mass_matrix(plant.params)
    for _ in range(5):
        plant.reset(*rng.uniform(-3, 3, 2), theta=float(rng.uniform(-4, 4)))
        np.testing.assert_allclose(plant.reduced_mass_matrix(), ref, rtol=1e-10)


def test_dropping_the_textures_changes_no_physics() -> None:
    """build_spec drops the scene's textures (22 of a compile's 23 ms): every model field but
    the texture and material ones is byte-equal with them kept, and 2 s of random voltages
    step both models to the same state bit for bit."""
    from twmr_mj.plant import build_spec

    with_tex = build_spec(RobotParams(), textures=True).compile()
    without = build_model(RobotParams())
    assert with_tex.ntex > 0 and without.ntex == 0
    visual = ("tex_", "mat_", "ntex", "ntexdata", "name", "names", "signature")
    compared = 0
    for name in dir(with_tex):
        a = getattr(with_tex, name, None)
        if name.startswith(("_", *visual)) or not isinstance(a, np.ndarray):
            continue
        b = getattr(without, name)
        assert a.shape == b.shape and a.tobytes() == b.tobytes(), name
        compared += 1
    assert compared > 200
    for opt in ("timestep", "impratio", "integrator", "cone"):
        assert getattr(with_tex.opt, opt) == getattr(without.opt, opt)
    datas = [mujoco.MjData(m) for m in (with_tex, without)]
    rng = np.random.default_rng(7)
    for k in range(2000):
        u = rng.uniform(-24, 24, size=2) if k % 50 == 0 else None
        for m, d in zip((with_tex, without), datas, strict=True):
            if u is not None:
                d.ctrl[:] = u
            mujoco.mj_step(m, d)
    assert datas[0].qpos.tobytes() == datas[1].qpos.tobytes()
    assert datas[0].qvel.tobytes() == datas[1].qvel.tobytes()
