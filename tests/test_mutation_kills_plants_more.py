"""plant.py and analytic_plant.py: what the first kill files left alive (issue 13, item 2):
the plant protocol's timestep and warning text on both plants, and Coulomb friction on a wheel
at rest.
"""

from __future__ import annotations

import math

import mujoco
import pytest

from twmr_mj.analytic_plant import AnalyticPlant
from twmr_mj.params import RobotParams
from twmr_mj.plant import Plant

P = RobotParams()


@pytest.mark.parametrize("make", [Plant, AnalyticPlant])
def test_set_timestep_is_the_step_the_plant_integrates(make: type) -> None:
    plant = make(P)
    plant.reset()
    plant.set_timestep(0.0025)
    assert plant.model.opt.timestep == 0.0025
    plant.step(4)
    assert plant.data.time == pytest.approx(0.01, abs=1e-15)


def test_warning_text_names_the_first_warning_mujoco_raised() -> None:
    plant = Plant(P)
    plant.reset()
    assert plant.warning_text() == "MuJoCo warning"  # nothing raised: the bare reason
    plant.data.qpos[0] = math.nan
    plant.step(1)  # MuJoCo counts mjWARN_BADQPOS and resets the state
    assert plant.data.warning[mujoco.mjtWarning.mjWARN_BADQPOS].number == 1
    assert plant.warning_text() == "MuJoCo warning mjWARN_BADQPOS (x1)"
    # a second kind with a higher index and a larger count: the first in MuJoCo's order
    plant.data.warning[mujoco.mjtWarning.mjWARN_BADCTRL].number = 4
    assert int(mujoco.mjtWarning.mjWARN_BADCTRL) > int(mujoco.mjtWarning.mjWARN_BADQPOS)
    assert plant.warning_text() == "MuJoCo warning mjWARN_BADQPOS (x1)"
    plant.data.warning[mujoco.mjtWarning.mjWARN_BADQPOS].number = 0
    assert plant.warning_text() == "MuJoCo warning mjWARN_BADCTRL (x4)"


def test_analytic_plant_warning_text_is_the_mujoco_plants_with_nothing_raised() -> None:
    """The analytic plant raises no warnings; asked anyway, it gives the MuJoCo plant's text
    for that case, so a stop reason reads the same on both engines."""
    fresh = Plant(P)
    fresh.reset()
    assert AnalyticPlant(P).warning_text() == fresh.warning_text() == "MuJoCo warning"
    assert AnalyticPlant(P).warning_count() == fresh.warning_count() == 0


@pytest.mark.parametrize("kind", ["simplified", "precise"])
def test_coulomb_friction_on_wheels_at_rest_does_nothing(kind: str) -> None:
    """With no torque, Coulomb friction on a wheel at rest is zero (the static friction needed
    is 0, inside [-f, f]): the robot stays where it is, bit for bit. A friction of -f or +f at
    phi_dot = 0 instead would cancel in RK4's velocity update (the stages alternate in sign)
    but not in its position update, which creeps by h^2 f / (6 I) per step."""
    plant = AnalyticPlant(P, kind, timestep=0.001)
    plant.reset(0.3, -0.2, 0.4)
    plant.disable_motors()
    plant.set_wheel_friction(0.4, 0.25)
    before = plant.data.qpos.copy()
    plant.step(200)
    assert plant.data.qpos.tolist() == before.tolist()
    assert not plant.data.qvel.any()


def test_compiled_model_is_compiled_for_its_arguments_and_shared() -> None:
    """Each argument reaches the shared, cached model (checked against the arguments
    themselves: the mass added, the arena's walls, the payload body), and every call with
    the same arguments returns the same object. (Not against a fresh ``build_spec`` compile:
    under mutmut the cache was filled by the unmutated code, so that comparison would fail
    for any change to the spec, whether a test could see it or not.)"""
    from twmr_mj.ground import Ground, Payload
    from twmr_mj.plant import MODEL_DIR, SCENE_XML, compiled_model

    base = compiled_model(P)
    assert compiled_model(P) is base and compiled_model(P, SCENE_XML, None) is base
    heavy = compiled_model(P.with_(m=P.m + 1.5))
    assert sum(heavy.body_mass) == pytest.approx(sum(base.body_mass) + 1.5, rel=1e-12)
    arena = compiled_model(P, MODEL_DIR / "arena.xml")
    assert arena.ngeom > base.ngeom  # the arena's walls
    loaded = compiled_model(P, SCENE_XML, Ground(payload=Payload(mass=0.7)))
    body = mujoco.mj_name2id(loaded, mujoco.mjtObj.mjOBJ_BODY, "ground_payload")
    assert body >= 0 and loaded.body_mass[body] == 0.7
    assert mujoco.mj_name2id(base, mujoco.mjtObj.mjOBJ_BODY, "ground_payload") == -1


def test_build_spec_drops_the_scenes_textures_unless_asked() -> None:
    """scene.xml has two textures (the skybox and the floor checker, read from the file
    here); the spec is built without them by default, with them on request."""
    from twmr_mj.plant import SCENE_XML, build_spec

    in_file = mujoco.MjSpec.from_file(str(SCENE_XML))
    assert len(in_file.textures) == 2
    assert len(build_spec(P).textures) == 0
    assert build_spec(P).compile().ntex == 0
    assert len(build_spec(P, textures=True).textures) == 2


def test_a_swivel_caster_robots_spec_has_the_swivel_in_place_of_the_ball() -> None:
    """caster = "swivel": the ball geom is gone, the fork hangs at caster_x on a vertical
    hinge, the wheel at the trail behind it (values of this test's parameters)."""
    from twmr_mj.plant import build_spec

    p = P.with_(caster="swivel", caster_trail=0.025)
    m = build_spec(p).compile()
    ball = build_spec(P).compile()
    assert mujoco.mj_name2id(ball, mujoco.mjtObj.mjOBJ_GEOM, "caster") >= 0
    assert mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "caster") == -1
    fork = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "caster_fork")
    wheel = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "caster_wheel")
    swivel = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "caster_swivel")
    assert fork >= 0 and wheel >= 0 and swivel >= 0
    assert m.body_pos[fork][0] == pytest.approx(p.caster_x, abs=1e-15)
    assert m.body_pos[wheel][0] == pytest.approx(-0.025, abs=1e-15)
    assert m.jnt_axis[swivel].tolist() == [0.0, 0.0, 1.0]
    assert m.nbody == ball.nbody + 2


def test_swivel_caster_drag_sets_the_steady_straight_speed_of_its_closed_form() -> None:
    """Equal voltages V: each wheel settles where N kt V / Ra - c phi_dot = c_rr N_c R / 2
    (``caster.steady_straight_wheel_speed``, the torque balance with half the caster's
    rolling-resistance force per wheel); 0.2 rad/s slower than on the ball caster. The
    transient decays with a time constant of about 0.44 s (10 s of RK4 at 10 ms leave ~1e-9);
    the closed form neglects the eps of (C1), a relative 4e-8 here: 3e-7 rad/s."""
    from twmr_mj import caster

    speeds = {}
    for kind_of_caster in ("ball", "swivel"):
        p = P.with_(caster=kind_of_caster)
        plant = AnalyticPlant(p, "simplified", timestep=0.01)
        plant.reset()
        plant.data.ctrl[:] = 6.0
        plant.step(1000)
        want = caster.steady_straight_wheel_speed(6.0, p)
        assert plant.data.qvel[6] == pytest.approx(want, abs=1e-6)
        assert plant.data.qvel[7] == plant.data.qvel[6]
        speeds[kind_of_caster] = want
    assert speeds["ball"] - speeds["swivel"] == pytest.approx(0.1983, abs=1e-4)
