"""Robot files (twmr_mj.robot): the thesis's robot reproduced exactly, the TurtleBot3 Burger from
its published numbers, every key mapped to the right parameter (checked by what the simulation
does), bad files refused in one line, and the robot reaching both plants through scenarios."""

from __future__ import annotations

import contextlib
import io
import json
import math
import tomllib
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
import pytest

from twmr_mj import analytic, cli, loop, robot, scenario, validation
from twmr_mj.params import RobotParams
from twmr_mj.plant import SCENE_XML, Plant, build_model

ROOT = Path(__file__).resolve().parents[1]
THESIS = ROOT / "models" / "twmr.toml"
BURGER = ROOT / "models" / "turtlebot3_burger.toml"


def _table(path: Path = THESIS) -> dict[str, Any]:
    return tomllib.loads(path.read_text(encoding="utf-8"))


def _write(tmp_path: Path, data: dict[str, Any], name: str = "robot.toml") -> Path:
    lines = []
    for key, value in data.items():
        if not isinstance(value, dict):
            lines.append(f"{key} = {_toml(value)}")
    for key, value in data.items():
        if isinstance(value, dict):
            lines.append(f"[{key}]")
            lines += [f"{k} = {_toml(v)}" for k, v in value.items()]
    path = tmp_path / name
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


def _toml(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return '"' + v + '"'
    if isinstance(v, float) and math.isnan(v):
        return "nan"
    return repr(v)


def _with(section: str, key: str, value: Any, base: Path = THESIS) -> dict[str, Any]:
    data = _table(base)
    data[section][key] = value
    return data


# ---- the thesis's robot, exactly ------------------------------------------------------------

def test_thesis_file_is_the_default_parameter_set() -> None:
    r = robot.load_robot(str(THESIS))
    assert r.params == RobotParams()  # every field, exactly (dataclass equality of floats)
    assert r.name == "twmr" and r.physics_dt is None
    assert robot.load_robot("twmr").params == RobotParams()  # by its shipped name


def test_thesis_file_compiles_to_the_shipped_mjcf() -> None:
    """The robot file's model against twmr.xml compiled as written (no parameters applied): the
    numbers the dynamics reads are the same to within 1 ulp: twmr.xml's decimals are rounded
    (it prints the chassis's Ixx = Iyy as 2.725657534722222 where 0.55 x Izz is
    2.7256575347222225, the caster's z as -0.05 where caster_radius - R is
    -0.049999999999999996, -kt kb / Ra as -0.0153125 where it is -0.015312499999999998). Every
    run, the shipped one
    included, uses the computed values (``build_spec`` writes them), so the shipped robot and
    the robot file run bit for bit alike (next test)."""
    ours = build_model(robot.load_robot(str(THESIS)).params)
    shipped = mujoco.MjModel.from_xml_path(str(SCENE_XML))
    for name in ("body_mass", "body_ipos", "body_inertia", "body_pos", "geom_size", "geom_pos",
                 "geom_friction", "geom_solref", "actuator_gainprm", "actuator_biasprm",
                 "actuator_gear", "actuator_ctrlrange", "dof_damping", "dof_armature",
                 "jnt_axis", "opt.timestep"):
        a = ours
        b = shipped
        for part in name.split("."):
            a, b = getattr(a, part), getattr(b, part)
        np.testing.assert_array_max_ulp(np.asarray(a, dtype=float), np.asarray(b, dtype=float),
                                        maxulp=1)


def test_thesis_file_runs_a_nominal_scenario_bit_for_bit() -> None:
    base = scenario.load("spiral", ["duration=3"])
    mine = scenario.load("spiral", ["duration=3", f'robot="{THESIS}"'])
    assert mine.robot is not None and base.robot is None
    a = loop.run(base, trace_every=0.01)
    b = loop.run(mine, trace_every=0.01)
    assert a.metrics == b.metrics
    assert a.counts == b.counts
    for key in ("x", "y", "theta", "tau_r", "tau_l"):
        np.testing.assert_array_equal(a.trace[key], b.trace[key], err_msg=key)


def test_default_scenarios_as_dict_has_no_robot_key() -> None:
    """The thesis's robot stays implicit in a scenario's dict (gains files' hashes, tune
    checkpoints and the batch engine see the same dicts as before)."""
    assert "robot" not in scenario.load("circle").as_dict()


# ---- the TurtleBot3 Burger, from its published numbers ----------------------------------------

# turtlebot3_description/urdf/turtlebot3_burger.urdf.xacro (ROBOTIS-GIT/turtlebot3): link mass,
# position in base_footprint (x, z), own izz, ixx, iyy; the caster and the LDS as point masses
# (the URDF's 0.001 kg m^2 for both are placeholders, see models/README.md).
URDF = {"base_link": (8.2573504e-01, 0.0, 0.010, 2.0064271e-03, 2.2124416e-03, 2.1193702e-03),
        "caster_back_link": (0.005, -0.081, 0.010 - 0.004, 0.0, 0.0, 0.0),
        "base_scan": (0.114, -0.032, 0.010 + 0.172, 0.0, 0.0, 0.0)}
URDF_WHEEL = (2.8498940e-02, 0.080, 1.1192413e-05)  # mass, |y|, own inertia about the vertical
AXLE_Z = 0.010 + 0.023


def test_burger_body_numbers_are_the_urdf_summed() -> None:
    p = robot.load_robot(str(BURGER)).params
    wm, wy, wiz = URDF_WHEEL
    m = sum(v[0] for v in URDF.values()) + 2 * wm
    d = sum(v[0] * v[1] for v in URDF.values()) / m
    yaw = (sum(v[3] + v[0] * (v[1] - d) ** 2 for v in URDF.values())
           + 2 * (wiz + wm * (d**2 + wy**2)))
    mc = m - 2 * wm
    xc = sum(v[0] * v[1] for v in URDF.values()) / mc
    zc = sum(v[0] * (v[2] - AXLE_Z) for v in URDF.values()) / mc
    ixx = sum(v[4] + v[0] * (v[2] - AXLE_Z - zc) ** 2 for v in URDF.values())
    iyy = sum(v[5] + v[0] * ((v[2] - AXLE_Z - zc) ** 2 + (v[1] - xc) ** 2) for v in URDF.values())
    assert p.m == pytest.approx(m, rel=1e-9)
    assert p.m == pytest.approx(1.0, rel=0.01)          # the spec sheet's 1 kg
    assert p.d == pytest.approx(d, rel=1e-9)
    assert p.I == pytest.approx(yaw, rel=1e-9)
    assert p.chassis_com_z == pytest.approx(zc, rel=1e-9)
    assert p.chassis_tilt_inertia_ratio == pytest.approx((ixx + iyy) / 2 / p.chassis_inertia_zz,
                                                         rel=1e-4)
    assert (p.R, 2 * p.L, p.wheel_mass, p.wheel_width) == (0.033, 0.160, wm, 0.018)
    assert p.caster_x == -0.081 and p.d < 0  # a rear caster, the CoM just behind the axle


def test_burger_motor_reproduces_the_xl430_datasheet() -> None:
    """XL430-W250 at 11.1 V: stall 1.4 N m at 1.3 A, no load 57 rev/min, gear 258.5."""
    p = robot.load_robot("turtlebot3_burger").params
    assert p.gear_ratio == 258.5 and p.supply_voltage == 11.1
    assert p.stall_torque == pytest.approx(1.4, rel=1e-9)
    assert p.supply_voltage / p.Ra == pytest.approx(1.3, rel=1e-9)
    assert analytic.steady_state_wheel_speed(11.1, p) == pytest.approx(57 * 2 * math.pi / 60,
                                                                      rel=1e-9)
    # the e-Manual's top speed, 0.22 m/s, is at 12 V: 61 rev/min x 0.033 m = 0.211 m/s
    assert 0.19 < p.no_load_speed * p.R < 0.22


def test_burger_compiled_model_has_its_mass_com_and_yaw_inertia() -> None:
    """MuJoCo's compiled bodies re-summed: the whole robot has the file's m, d and I."""
    p = robot.load_robot("turtlebot3_burger").params
    model = build_model(p)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    robot_bodies = range(1, model.nbody)
    mass = sum(model.body_mass[b] for b in robot_bodies)
    com = sum(model.body_mass[b] * data.xipos[b] for b in robot_bodies) / mass
    izz = 0.0
    for b in robot_bodies:
        rot = data.ximat[b].reshape(3, 3)
        inertia = rot @ np.diag(model.body_inertia[b]) @ rot.T
        r = data.xipos[b] - com
        izz += inertia[2, 2] + model.body_mass[b] * (r[0] ** 2 + r[1] ** 2)
    axle = data.site_xpos[model.site("axle_center").id]
    assert mass == pytest.approx(p.m, rel=1e-12)
    assert com[0] - axle[0] == pytest.approx(p.d, abs=1e-12)
    assert izz == pytest.approx(p.I, rel=1e-10)


@pytest.mark.slow
def test_burger_passes_the_cross_check_suite() -> None:
    r = robot.load_robot("turtlebot3_burger")
    report = validation.run_suite(r.params, timestep=r.physics_dt)
    assert report.passed, report.table()
    assert report.ramp > 0 and report.timestep == 0.0002


def test_thesis_robot_needs_no_ramp_and_keeps_the_plain_programs() -> None:
    assert validation.traction_ramp(RobotParams()) == 0.0
    burger = robot.load_robot("turtlebot3_burger").params
    ramp = validation.traction_ramp(burger)
    assert ramp > 0
    programs = validation.standard_programs(0, ramp, burger.supply_voltage)
    for prog in programs:
        start = 1.0 if prog.name == "step" else 0.0
        v0 = prog.voltages(start)
        assert v0 == (0.0, 0.0)  # starts from rest
        vr, vl = prog.voltages(start + ramp / 2)  # smoothstep at its midpoint: half
        plain = next(p for p in validation.standard_programs(0) if p.name == prog.name)
        pr, pl = plain.voltages(start + ramp / 2)
        clip = burger.supply_voltage
        assert vr == pytest.approx(0.5 * max(-clip, min(clip, pr)))
        assert vl == pytest.approx(0.5 * max(-clip, min(clip, pl)))


def test_burger_tracks_a_slow_circle() -> None:
    """The thesis's controllers (and gains) on the Burger, at the robot's own time step: a 0.5 m
    circle at 0.1 m/s (its top speed is 0.2 m/s) from the default offset, converged to < 1 cm."""
    sc = scenario.load("circle", ["duration=12", 'robot="turtlebot3_burger"',
                                  "trajectory_params={radius = 0.5, speed = 0.1}"])
    assert sc.physics_dt == 0.0002 and sc.n_substeps == 5
    res = loop.run(sc, trace_every=0.5)
    assert res.completed
    e = np.asarray(res.trace["e"])
    assert e[-1] < 0.01 and res.metrics["max_error"] < 0.15
    z = np.asarray(res.trace["z"])
    assert np.all(np.abs(z - 0.033) < 0.005)  # on its wheels the whole run (no tipping)


# ---- every key reaches its parameter, and the physics sees it -------------------------------

@pytest.mark.parametrize("key", robot.ROBOT_KEYS, ids=lambda k: k.path)
def test_each_key_sets_its_own_field_and_no_other(key: robot.Key, tmp_path: Path) -> None:
    base = robot.load_robot(str(THESIS)).params
    old = _table()[key.section].get(key.key, key.default)
    assert old is not None
    new = {"La": 0.0}.get(key.field, old * 1.1 if old else 1e-4)
    if key.field == "d":
        new = 0.06
    if key.field == "La":
        pytest.skip("only La = 0 is modelled (refusal tested below)")
    p = robot.load_robot(str(_write(tmp_path, _with(key.section, key.key, new)))).params
    changed = {f for f in base.__dataclass_fields__ if getattr(p, f) != getattr(base, f)}
    assert changed == {key.field}
    assert getattr(p, key.field) == pytest.approx(new / 2 if key.field == "L" else new)


def _steady(p: RobotParams, vr: float, vl: float, seconds: float = 6.0) -> tuple[float, float]:
    """(v, w) of the MuJoCo robot after ``seconds`` under constant voltages."""
    plant = Plant(p)
    plant.set_voltage(vr, vl)
    plant.step(round(seconds / plant.model.opt.timestep))
    plant.check()
    return plant.body_velocity()


def test_wheel_radius_scales_the_forward_speed_as_the_analytic_model_says(
        tmp_path: Path) -> None:
    """Equal voltages: the wheel speed settles at kt V / (N (Ra b_m + kt kb)), whatever the
    radius, so the forward speed is R times it: 1.5 R, 1.5 times the speed."""
    big = robot.load_robot(str(_write(tmp_path, _with("wheels", "radius", 0.1125)))).params
    for p in (RobotParams(), big):
        v, w = _steady(p, 6.0, 6.0, seconds=15.0)
        assert v == pytest.approx(p.R * analytic.steady_state_wheel_speed(6.0, p), rel=2e-3)
        assert abs(w) < 1e-6
    ratio = _steady(big, 6.0, 6.0, 15.0)[0] / _steady(RobotParams(), 6.0, 6.0, 15.0)[0]
    assert ratio == pytest.approx(1.5, rel=2e-3)


def test_track_is_the_wheel_separation(tmp_path: Path) -> None:
    """Opposite voltages turn the robot: MuJoCo on the file with track 0.6 m against the
    analytic model built independently with L = 0.3 m (the CoM offset makes the robot creep
    forward as it turns, m d w^2, so the precise model is integrated, not a closed form);
    L = 0.6 (the track taken for the half track) would turn at another rate."""
    p = robot.load_robot(str(_write(tmp_path, _with("wheels", "track", 0.6)))).params
    program = validation.Program("opposite", lambda t: (6.0, -6.0))
    times = np.array([0.0, 30.0])
    rates = {}
    for half in (0.3, 0.6):
        an = validation.run_analytic(RobotParams(L=half), program, 30.0, 0.001, times)
        rates[half] = 0.075 * (an.wheel_r[-1] - an.wheel_l[-1]) / (2 * half)
    _, w = _steady(p, 6.0, -6.0, seconds=30.0)
    assert w == pytest.approx(rates[0.3], rel=2e-3)
    assert abs(rates[0.6] - rates[0.3]) > 0.1 * rates[0.3]


@pytest.mark.parametrize(("section", "key", "value"), [
    ("motor", "torque_constant", 0.1), ("motor", "back_emf_constant", 0.5),
    ("motor", "resistance", 40.0), ("motor", "gear_ratio", 3.0),
    ("motor", "rotor_damping", 2e-3), ("motor", "supply_voltage", 5.0),
])
def test_motor_keys_set_the_steady_wheel_speed(section: str, key: str, value: float,
                                               tmp_path: Path) -> None:
    """Each motor key moves MuJoCo's steady wheel speed exactly as the closed form of the
    analytic model predicts (the supply clips 6 V to 5 V)."""
    p = robot.load_robot(str(_write(tmp_path, _with(section, key, value)))).params
    plant = Plant(p)
    plant.set_voltage(6.0, 6.0)
    plant.step(25000)
    expected = analytic.steady_state_wheel_speed(6.0, p)
    nominal = analytic.steady_state_wheel_speed(6.0, RobotParams())
    assert abs(expected - nominal) > 0.02 * nominal  # the key matters here
    assert np.mean(plant.wheel_speeds()) == pytest.approx(expected, rel=2e-3)


def test_rotor_inertia_and_geometry_keys_reach_the_mjcf(tmp_path: Path) -> None:
    data = _table()
    data["motor"]["rotor_inertia"] = 1e-4
    data["caster"]["x"] = 0.3
    data["caster"]["radius"] = 0.02
    data["body"]["chassis_com_height"] = 0.05
    data["wheels"]["mass"] = 0.7
    p = robot.load_robot(str(_write(tmp_path, data))).params
    m = build_model(p)
    dof = m.jnt_dofadr[m.joint("wheel_right").id]
    assert m.dof_armature[dof] == pytest.approx(4 * 1e-4)
    caster = m.geom("caster")
    assert caster.size[0] == 0.02 and caster.pos[0] == 0.3
    assert caster.pos[2] == pytest.approx(0.02 - p.R)
    assert m.body("chassis").ipos[2] == 0.05
    assert m.body("wheel_left").mass[0] == 0.7
    assert sum(m.body_mass[1:]) == pytest.approx(p.m)


def test_to_mjcf_is_the_model_as_xml() -> None:
    """MuJoCo's XML writer prints 6 significant digits, so the written file is the model to
    1e-5 (the plants are always built from the spec, exactly; the XML is for reading)."""
    r = robot.load_robot("turtlebot3_burger")
    xml = robot.to_mjcf(r)
    compiled = mujoco.MjModel.from_xml_string(xml)
    ours = build_model(r.params)
    for name in ("body_mass", "body_inertia", "geom_size", "actuator_gainprm", "actuator_gear"):
        np.testing.assert_allclose(getattr(compiled, name), getattr(ours, name), rtol=1e-5)
    assert compiled.opt.timestep == r.physics_dt


# ---- bad files: one line naming file, key and expectation; exit 2; nothing written ------------

BAD = [
    ("unknown section", {"wheel": {"radius": 0.1}}, "'wheel'"),
    ("unknown key", {"wheels": {"diameter": 0.1}}, "wheels.diameter"),
    ("missing key", {"wheels": {"radius": None}}, "wheels.radius"),
    ("negative mass", {"body": {"mass": -1.0}}, "body.mass"),
    ("zero wheel radius", {"wheels": {"radius": 0.0}}, "wheels.radius"),
    ("zero track", {"wheels": {"track": 0.0}}, "wheels.track"),
    ("text for a number", {"motor": {"gear_ratio": "two"}}, "motor.gear_ratio"),
    ("a boolean", {"motor": {"resistance": True}}, "motor.resistance"),
    ("not finite", {"body": {"yaw_inertia": math.nan}}, "body.yaw_inertia"),
    ("inductance", {"motor": {"inductance": 1e-3}}, "motor.inductance"),
    ("yaw inertia below the wheels'", {"body": {"yaw_inertia": 0.01}}, "body.yaw_inertia"),
    ("non-physical chassis inertia", {"body": {"chassis_tilt_inertia_ratio": 0.3}},
     "body.chassis_tilt_inertia_ratio"),
    ("CoM behind the axle, caster ahead", {"body": {"com_ahead_of_axle": -0.01}},
     "body.com_ahead_of_axle"),
    ("CoM beyond the caster", {"body": {"com_ahead_of_axle": 0.3}}, "body.com_ahead_of_axle"),
    ("wheels heavier than the robot", {"wheels": {"mass": 6.0}}, "wheels.mass"),
    ("negative rotor damping", {"motor": {"rotor_damping": -1e-3}}, "motor.rotor_damping"),
    ("zero time step", {"simulation": {"physics_dt": 0.0}}, "simulation.physics_dt"),
    ("a section as a value", {"caster": 0.25}, "caster"),
]


def _bad_file(tmp_path: Path, change: dict[str, Any]) -> Path:
    data = _table()
    for section, value in change.items():
        if isinstance(value, dict):
            table = data.setdefault(section, {})
            for k, v in value.items():
                if v is None:
                    table.pop(k)
                else:
                    table[k] = v
        else:
            data[section] = value
    return _write(tmp_path, data, "bad_robot.toml")


def _cli(argv: list[str]) -> tuple[int, str, str]:
    err, out = io.StringIO(), io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out):
        code = cli.main(argv)
    return code, out.getvalue(), err.getvalue()


@pytest.mark.parametrize(("label", "change", "key"), BAD, ids=[b[0] for b in BAD])
def test_bad_robot_file_is_one_line_naming_file_and_key(
        label: str, change: dict[str, Any], key: str, tmp_path: Path) -> None:
    path = _bad_file(tmp_path, change)
    with pytest.raises(robot.RobotFileError) as info:
        robot.load_robot(str(path))
    assert str(path) in str(info.value) and key in str(info.value)
    assert "expected" in str(info.value) and "\n" not in str(info.value)
    plots = tmp_path / "plots"
    for argv in (["validate", "--robot", str(path), "--plot", str(plots)],
                 ["scenario", "circle", "--duration", "0.01", "--robot", str(path),
                  "--plot", str(plots)]):
        code, out, err = _cli(argv)
        assert code == 2, err
        assert out == "" and len(err.strip().splitlines()) == 1 and "Traceback" not in err
        assert str(path) in err and key in err
        assert not plots.exists()


def test_missing_or_unreadable_robot_file(tmp_path: Path) -> None:
    for argv, fragment in ((["validate", "--robot", str(tmp_path / "nope.toml")], "nope.toml"),
                           (["validate", "--robot", "no_such_robot"], "no_such_robot"),
                           (["scenario", "circle", "--robot", str(tmp_path / "nope.toml")],
                            "nope.toml")):
        code, out, err = _cli(argv)
        assert code == 2 and out == "" and len(err.strip().splitlines()) == 1, err
        assert fragment in err
    broken = tmp_path / "broken.toml"
    broken.write_text("[body\nmass = 1\n")
    code, _, err = _cli(["validate", "--robot", str(broken)])
    assert code == 2 and "not valid TOML" in err and str(broken) in err


# ---- robots in scenarios ----------------------------------------------------------------------

def test_scenario_robot_key_is_relative_to_the_scenario_file(tmp_path: Path) -> None:
    (tmp_path / "robots").mkdir()
    _write(tmp_path / "robots", _with("wheels", "radius", 0.08), "mine.toml")
    path = tmp_path / "s.toml"
    path.write_text('name = "s"\nrobot = "robots/mine.toml"\nduration = 1.0\n')
    sc = scenario.load(str(path))
    assert sc.robot is not None and sc.nominal_params().R == 0.08
    assert sc.plant_params().R == 0.08
    bad = tmp_path / "b.toml"
    bad.write_text('robot = "robots/none.toml"\n')
    with pytest.raises(scenario.ScenarioError, match="key 'robot'") as info:
        scenario.load(str(bad))
    assert str(bad) in str(info.value)


def test_scenario_robot_inline_table_and_as_dict_round_trip() -> None:
    sc = scenario.load("circle", ['robot="turtlebot3_burger"', "duration=1"])
    data = sc.as_dict()
    assert isinstance(data["robot"], dict)  # inline: a worker needs no file system
    again = scenario.from_dict(data)
    assert again.robot is not None and sc.robot is not None
    assert again.robot.params == sc.robot.params
    assert again.robot.physics_dt == sc.robot.physics_dt
    assert again.physics_dt == sc.physics_dt == 0.0002


def test_plant_change_applies_to_the_robot_not_the_thesis() -> None:
    sc = scenario.load("circle", ['robot="turtlebot3_burger"', "plant_change.m=1.5"])
    assert sc.plant_params().m == 1.5 and sc.nominal_params().m == pytest.approx(1.0017, rel=1e-4)
    assert sc.plant_params().R == 0.033
    with pytest.raises(scenario.ScenarioError, match="plant_change"):
        scenario.load("circle", ['robot="turtlebot3_burger"', "plant_change.m=0.02"])


def test_scenario_timing_wins_over_the_robot_time_step() -> None:
    sc = scenario.load("circle", ['robot="turtlebot3_burger"', "timing.physics_dt=0.0005"])
    assert sc.physics_dt == 0.0005 and sc.n_substeps == 2


def test_controllers_get_the_robot_as_their_nominal_model() -> None:
    sc = scenario.load("circle", ['robot="turtlebot3_burger"', "duration=0.01"])
    p = loop.build(sc)
    assert p.nominal == sc.nominal_params()
    assert p.actuator.v_max_right == 11.1
    assert isinstance(p.plant, Plant) and p.plant.params.R == 0.033


def test_sweep_of_a_robot_file_is_the_same_on_both_engines(tmp_path: Path) -> None:
    """The batch engine runs a robot file's scenarios with the robot's controllers' model
    (tests/test_lockstep_engine.py compares it with loop.run); the CLI gives the same JSON."""
    outs = []
    for engine in ("batch", "pool"):
        code, out, err = _cli(["sweep", "circle", "-n", "2", "--engine", engine, "--workers",
                               "1", "--duration", "0.5", "--set", 'robot="turtlebot3_burger"',
                               "--set", "trajectory_params.radius=0.5", "--set",
                               "trajectory_params.speed=0.1", "--json",
                               "--plot", str(tmp_path / f"{engine}.png")])
        assert code == 0, err
        data = json.loads(out)
        data.pop("elapsed_s")
        outs.append(data)
    assert outs[0] == outs[1]


def test_cli_validate_and_list_robots() -> None:
    code, out, _ = _cli(["list", "--robots"])
    assert code == 0
    names = [line.split()[0] for line in out.splitlines()[1:]]
    assert names == ["turtlebot3_burger", "twmr"]
