"""The swivel caster (issue 19): built into the MuJoCo model only when chosen, with the robot's
totals kept, the static load of a moment balance, warning-free under random voltages and
reversals, and its bad geometry refused naming the field."""

from __future__ import annotations

import math
import re

import mujoco
import numpy as np
import pytest

from tests.test_params import composite
from twmr_mj.cli import main
from twmr_mj.params import ParameterError, RobotParams
from twmr_mj.plant import Plant, build_model

SWIVEL = RobotParams(caster="swivel")
G = 9.81


def swivel_angle(plant: Plant) -> float:
    m = plant.model
    return float(plant.data.qpos[m.jnt_qposadr[m.joint("caster_swivel").id]])


def caster_contact(plant: Plant, geom: str) -> np.ndarray:
    """The caster's contact force in the contact frame (normal first) [N]; zeros if none."""
    m, d = plant.model, plant.data
    gid = m.geom(geom).id
    out = np.zeros(6)
    for i in range(d.ncon):
        if gid in (d.contact[i].geom[0], d.contact[i].geom[1]):
            mujoco.mj_contactForce(m, d, i, out)
    return out


def test_the_ball_stays_the_default_and_its_model_is_unchanged() -> None:
    """The default builds no swivel bodies; a RobotParams with swivel numbers changed but the
    ball chosen compiles to the same model, field for field."""
    ball = build_model(RobotParams())
    assert RobotParams().caster == "ball"
    assert ball.nbody == 4 and ball.nq == 9 and ball.nv == 8
    other = build_model(RobotParams(caster_trail=0.05, caster_rolling_resistance=0.03))
    for name in dir(ball):
        a = getattr(ball, name)
        if not name.startswith("_") and isinstance(a, np.ndarray):
            assert a.tobytes() == getattr(other, name).tobytes(), name


def test_swivel_model_keeps_the_wheel_layout_and_names_every_part() -> None:
    m = build_model(SWIVEL)
    assert m.jnt_qposadr[m.joint("wheel_right").id] == 7
    assert m.jnt_dofadr[m.joint("wheel_left").id] == 7
    for name in ("caster_fork", "caster_wheel"):
        assert m.body(name).id > 0
    for name in ("caster_swivel", "caster_axle"):
        assert m.joint(name).id >= 0
    assert m.dof_damping[m.jnt_dofadr[m.joint("caster_swivel").id]] == SWIVEL.caster_swivel_damping
    with pytest.raises(KeyError):
        m.geom("caster")  # the ball is gone
    for i in range(m.ngeom):
        assert m.geom(i).name
    gid = m.geom("caster_wheel").id
    assert m.geom_friction[gid][2] == pytest.approx(
        SWIVEL.caster_rolling_resistance * SWIVEL.caster_radius)


@pytest.mark.parametrize("changes", [{}, {"caster_trail": 0.06, "caster_mass": 0.4},
                                     {"d": 0.1, "caster_x": 0.3}])
def test_swivel_robot_has_the_table_3_1_totals(changes: dict[str, float]) -> None:
    """m, d, I of the whole robot (summed from MuJoCo's bodies) at swivel angle 0."""
    p = SWIVEL.with_(**changes)
    plant = Plant(p)
    plant.reset(0.3, -0.2, theta=0.7)
    mass, com, izz = composite(plant)
    assert mass == pytest.approx(p.m, rel=1e-12)
    assert com[0] == pytest.approx(p.d, abs=1e-12)
    assert com[1] == pytest.approx(0.0, abs=1e-12)
    assert izz == pytest.approx(p.I, rel=1e-10)


def test_the_wheel_trails_the_pivot_and_carries_the_moment_balance_load() -> None:
    """At rest the caster wheel touches the floor trail behind the pivot, and carries
    N_c = m g d / (caster_x - trail) (moments about the axle; the drive wheels' weight acts at
    the axle), within 0.5 %."""
    plant = Plant(SWIVEL)
    plant.step(1000)
    plant.check()
    m, d = plant.model, plant.data
    bid = m.body("caster_wheel").id
    local = d.xmat[plant.chassis_id].reshape(3, 3).T @ (d.xpos[bid] - d.xpos[plant.chassis_id])
    assert local[0] == pytest.approx(SWIVEL.caster_x - SWIVEL.caster_trail, abs=1e-4)
    assert d.xpos[bid][2] == pytest.approx(SWIVEL.caster_radius, abs=1e-4)
    load = caster_contact(plant, "caster_wheel")[0]
    expected = SWIVEL.m * G * SWIVEL.d / (SWIVEL.caster_x - SWIVEL.caster_trail)
    assert load == pytest.approx(expected, rel=5e-3)


def test_random_voltages_for_10s_without_warnings() -> None:
    plant = Plant(SWIVEL)
    rng = np.random.default_rng(1234)
    for _ in range(200):
        plant.set_voltage(*rng.uniform(-24, 24, size=2))
        plant.step(50)
    plant.check()
    assert plant.warning_count() == 0
    assert plant.data.xmat[plant.chassis_id][8] > 0.999  # upright


def test_reversals_flip_the_caster_to_trail_the_motion_without_warnings() -> None:
    """Forward, the wheel trails behind the pivot (angle 0); after each reversal it swings
    round to trail the backward motion (angle pi), and back: 6 reversals. Nearly straight (a
    9.4 m radius): a caster exactly aligned and pushed straight back is balanced (unstable:
    in this noise-free model it flips only when rounding grows), as a real one never is."""
    plant = Plant(SWIVEL)
    for k in range(6):
        v = 12.0 if k % 2 == 0 else -12.0
        plant.set_voltage(v, v * 11.5 / 12)
        plant.step(1500)
        plant.check()
        c = math.cos(swivel_angle(plant))
        assert (c > 0.99) if v > 0 else (c < -0.99), (k, c)
    assert plant.warning_count() == 0
    assert plant.data.xmat[plant.chassis_id][8] > 0.999


@pytest.mark.parametrize(("change", "field"), [
    ({"caster_trail": -0.01}, "caster_trail"),
    ({"caster_rolling_resistance": -0.01}, "caster_rolling_resistance"),
    ({"caster_swivel_damping": -1e-3}, "caster_swivel_damping"),
    ({"caster_mount_height": 0.08}, "caster_mount_height"),   # wheel 15 mm in the air
    ({"caster_mount_height": 0.05}, "caster_mount_height"),   # wheel 15 mm into the floor
    ({"caster_trail": 0.25}, "caster_trail"),                 # contact swings past the CoM
    ({"caster": "omni"}, "caster"),
])
def test_bad_swivel_geometry_is_refused_naming_the_field(change: dict[str, object],
                                                        field: str) -> None:
    with pytest.raises(ParameterError, match=rf"RobotParams\.{field} ="):
        SWIVEL.with_(**change)


def test_bad_swivel_value_in_the_cli_is_one_line_exit_2(
        capsys: pytest.CaptureFixture[str]) -> None:
    code = main(["validate", "--param", "caster=swivel", "--param", "caster_mount_height=0.09"])
    err = capsys.readouterr().err
    assert code == 2
    assert err.count("\n") == 1 and "caster_mount_height" in err and "not touch" in err


def test_a_robot_file_names_the_swivel_caster_and_round_trips() -> None:
    from twmr_mj import robot

    table = robot.params_to_dict(SWIVEL.with_(caster_trail=0.05))
    assert table["caster"]["kind"] == "swivel" and table["caster"]["trail"] == 0.05
    assert robot.params_from_dict(table, "x.toml") == SWIVEL.with_(caster_trail=0.05)
    assert "trail" not in robot.params_to_dict(RobotParams())["caster"]  # a ball's is as before
    table["caster"]["kind"] = "omni"
    with pytest.raises(robot.RobotFileError, match=re.escape("x.toml: key 'caster.kind' = 'omni'")):
        robot.params_from_dict(table, "x.toml")
    table["caster"].update(kind="swivel", trail=-0.01)
    with pytest.raises(robot.RobotFileError, match=re.escape("x.toml: key 'caster.trail' = -0.01")):
        robot.params_from_dict(table, "x.toml")
