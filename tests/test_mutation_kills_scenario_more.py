"""scenario.py: what test_mutation_kills_scenario.py left alive (issue 13, item 2): the error
texts word for word (each is written out here, not taken from the loader), the plug-in gains
tables, the robot file's relation checks.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from twmr_mj import scenario


def _error(name: str, overrides: list[str] | None = None) -> str:
    with pytest.raises(scenario.ScenarioError) as info:
        scenario.load(name, overrides or [])
    return str(info.value)


CIRCLE = str(scenario.SCENARIO_DIR / "circle.toml")


def test_a_bad_caster_value_is_named_by_the_scenarios_key_and_the_field() -> None:
    """RobotParams's message names its field (RobotParams.caster_trail); the scenario's
    says which key of [caster] that is, the field kept in brackets."""
    assert _error("circle", ["caster.kind=swivel", "caster.trail=0.5"]) == (
        f"{CIRCLE}: key 'caster': caster.trail (RobotParams.caster_trail) = 0.5: expected "
        "< |caster_x - d| = 0.2 m (a longer trail swings the contact past the CoM and the "
        "robot tips)")
    assert _error("circle", ["caster.kind=swivel", "caster.mass=0"]) == (
        f"{CIRCLE}: key 'caster': caster.mass (RobotParams.caster_mass) = 0: expected > 0 "
        "(a swivel caster's fork and wheel are moving bodies)")


def test_caster_terms_names_the_kind_for_the_bare_caster_field() -> None:
    """RobotParams.caster (no suffix) is the table's ``kind``; every occurrence is renamed."""
    assert scenario._caster_terms(
        "RobotParams.caster = 'x': expected one of ball, swivel; RobotParams.caster_mass = 2"
    ) == ("caster.kind (RobotParams.caster) = 'x': expected one of ball, swivel; "
          "caster.mass (RobotParams.caster_mass) = 2")
    assert scenario._caster_terms("RobotParams.m = 1") == "RobotParams.m = 1"


def test_as_dict_writes_the_caster_and_ground_tables_and_reads_them_back() -> None:
    """A scenario's [caster] and [ground] tables, written as the file had them (the ramp of
    ground_ramp.toml, the swivel caster set here) and read back into the same scenario."""
    sc = scenario.load("ground_ramp", ["caster.kind=swivel", "caster.trail=0.02",
                                       "caster.mass=0.2"])
    d = sc.as_dict()
    assert d["caster"] == {"kind": "swivel", "trail": 0.02, "mass": 0.2}
    assert d["ground"] == {"ramp": {"x": -1.0, "y": 0.0, "yaw": 1.5707963267948966,
                                    "angle": 5.0, "height": 0.05, "top_length": 0.3,
                                    "width": 1.2}}
    back = scenario.from_dict(d, sc.source)
    assert back == sc
    assert back.plant_params().caster == "swivel" and back.ground is not None
    plain = scenario.load("circle").as_dict()
    assert "caster" not in plain and "ground" not in plain


LOWER = '''
class toy:  # a plug-in class with a lowercase name: its table is [gains.toy]
    def __init__(self, *, dt, model, k_v=20.0):
        self.k_v = k_v

    def torque(self, v_c, w_c, v_c_dot, w_c_dot, v, w):
        return 0.0, 0.0

    def notify_saturation(self, saturated):
        pass
'''


@pytest.fixture
def lowercase_plugin(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> str:
    (tmp_path / "twmr_lowercase_plugin.py").write_text(LOWER, encoding="utf-8")
    monkeypatch.syspath_prepend(str(tmp_path))
    return "twmr_lowercase_plugin:toy"


def test_the_scenarios_own_plugin_table_is_allowed_whatever_its_case(
        lowercase_plugin: str) -> None:
    """[gains.<class>] of the scenario's own plug-in is its table even when the class name is
    lowercase (not taken for a typo of a built-in table); another lowercase table is still
    refused."""
    sc = scenario.load("circle", [f'controller="{lowercase_plugin}"', "gains.toy.k_v=15"])
    assert dict(sc.gains["toy"]) == {"k_v": 15.0}
    assert _error("circle", [f'controller="{lowercase_plugin}"', "gains.tyo.k_v=15"]) == (
        f"{CIRCLE} (with --set): unknown key 'gains.tyo'; expected one of "
        + ", ".join(f"gains.{k}" for k in scenario.TREE["gains"]))


def test_a_capitalised_table_is_a_plugins_whatever_the_controller() -> None:
    """A class name's table (capitalised) is allowed beside a built-in controller (a file
    that switches between a plug-in and a built-in keeps it); its values must be numbers."""
    sc = scenario.load("circle", ["controller=bsmc", "gains.Other.k=2"])
    assert dict(sc.gains["Other"]) == {"k": 2.0}
    assert sc.controller == "bsmc"


def test_a_bad_value_in_a_gains_file_is_named_by_that_file(tmp_path: Path) -> None:
    """The gains file's own path and key, not the scenario's (the line to edit is there)."""
    s = tmp_path / "s.toml"
    s.write_text('name = "s"\ntrajectory = "circle"\ncontroller = "bsmc"\n'
                 '[gains_file]\nbsmc = "g.toml"\n', encoding="utf-8")
    (tmp_path / "g.toml").write_text("[gains.bsmc]\nk_v = -1.0\n", encoding="utf-8")
    assert _error(str(s)) == (
        f"{tmp_path / 'g.toml'}: key 'gains.bsmc.k_v' = -1.0: expected a finite number > 0")


@pytest.mark.parametrize(("tail", "warned"), [
    ("duration = 3  # s # cut", "duration = 3"),  # the comment starts at the first '#'
    ("# max_error = 2 # cut", None),  # all comment: no value cut
])
def test_the_cut_warning_strips_the_whole_comment(tmp_path: Path, tail: str,
                                                  warned: str | None) -> None:
    import warnings

    p = tmp_path / "s.toml"
    p.write_text('name = "s"\ntrajectory = "circle"\n' + tail, encoding="utf-8")
    with warnings.catch_warnings(record=True) as seen:
        warnings.simplefilter("always")
        scenario.load(str(p))
    ours = [str(w.message) for w in seen if issubclass(w.category, scenario.ScenarioWarning)]
    assert ours == ([] if warned is None else [
        f"{p}: the last line ({warned!r}) has no newline at its end: is the file cut off? "
        "(loaded as it is)"])


BURGER = scenario.paths.models_dir() / "turtlebot3_burger.toml"


def test_set_robot_is_found_from_the_working_folder_a_files_robot_from_its_folder(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """``--set robot=FILE`` is a command-line path (the working folder's); ``robot = FILE`` in
    a scenario is relative to the scenario's folder."""
    work, sc_dir = tmp_path / "work", tmp_path / "sc"
    work.mkdir()
    sc_dir.mkdir()
    (work / "mine.toml").write_text(BURGER.read_text(encoding="utf-8"), encoding="utf-8")
    s = sc_dir / "s.toml"
    s.write_text('name = "s"\ntrajectory = "circle"\n', encoding="utf-8")
    monkeypatch.chdir(work)
    assert scenario.load(str(s), ['robot="mine.toml"']).robot_name == "turtlebot3_burger"
    (sc_dir / "in_sc.toml").write_text(BURGER.read_text(encoding="utf-8"), encoding="utf-8")
    assert _error(str(s), ['robot="in_sc.toml"']) == \
        f"{s}: key 'robot': in_sc.toml: no such robot file"
    f = sc_dir / "f.toml"
    f.write_text('name = "f"\ntrajectory = "circle"\nrobot = "in_sc.toml"\n', encoding="utf-8")
    assert scenario.load(str(f)).robot_name == "turtlebot3_burger"


def test_a_bad_robot_file_is_named_after_the_scenarios_key(tmp_path: Path) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text('name = "r"\n[body]\nmass = -1\n', encoding="utf-8")
    s = tmp_path / "s.toml"
    s.write_text('name = "s"\ntrajectory = "circle"\nrobot = "bad.toml"\n', encoding="utf-8")
    mass = ("key 'body.mass' = -1: expected a finite number > 0 [kg] (the whole robot's mass, "
            "wheels included)")
    assert _error(str(s)) == f"{s}: key 'robot': {bad}: {mass}"
    # an inline table: the scenario's key stands for the file
    assert _error("circle", ["robot={ body = { mass = -1 } }"]) == f"{CIRCLE}: key 'robot': {mass}"


def test_plant_change_is_checked_against_the_scenarios_robot() -> None:
    """m = 0.5 kg is a possible TurtleBot3 Burger (its wheels weigh 28 g each) but not the
    thesis robot (its wheels weigh 0.5 kg, more than m/2)."""
    sc = scenario.load("circle", ['robot="turtlebot3_burger"', "plant_change.m=0.5"])
    assert sc.plant_params().m == 0.5
    assert _error("circle", ["plant_change.m=0.5"]) == (
        f"{CIRCLE}: key 'plant_change': plant_change.wheel_mass = 0.5: expected < m/2 = 0.25 kg")


def test_a_plugin_without_a_gains_table_takes_its_own_defaults(lowercase_plugin: str) -> None:
    sc = scenario.load("circle", [f'controller="{lowercase_plugin}"'])
    assert sc.controller == lowercase_plugin and "toy" not in sc.gains


def test_load_errors_word_for_word(tmp_path: Path) -> None:
    import tomllib

    t = tmp_path / "t.toml"
    t.write_text('name = "s"\nduration = \n', encoding="utf-8")
    with pytest.raises(tomllib.TOMLDecodeError) as toml_error:
        tomllib.loads(t.read_text(encoding="utf-8"))
    assert _error(str(t)) == f"{t}: not valid TOML: {toml_error.value}"
    u = tmp_path / "u.toml"
    u.write_bytes(b'name = "s\xff"\n')
    with pytest.raises(UnicodeDecodeError) as decode_error:
        u.read_bytes().decode("utf-8")
    assert _error(str(u)) == f"{u}: cannot read: {decode_error.value}"
    with pytest.raises(scenario.ScenarioError) as info:
        scenario.load("circle", ["duration=-1"], overrides_from="--duration")
    assert str(info.value) == (
        f"{CIRCLE} (with --duration): key 'duration' = -1: expected a finite number > 0")
    assert _error("circle", ["trajectory_params.radius=-1"]) == (
        f"{CIRCLE}: key 'trajectory_params': CircleReference.radius = -1: expected a finite "
        "number > 0")
    assert _error("circle", ["gains.Other=3"]) == (
        f"{CIRCLE} (with --set): key 'gains.Other': expected a table, got 3")
    assert _error("circle", ['gains.Other.k="x"']) == (
        f"{CIRCLE} (with --set): key 'gains.Other.k' = 'x': expected a finite number")


def test_search_path_and_name_errors_word_for_word(tmp_path: Path) -> None:
    s = tmp_path / "s.toml"
    s.write_text('name = "s"\n', encoding="utf-8")
    for folder, why in ((tmp_path / "nope", "no such folder"), (s, "not a folder")):
        with pytest.raises(scenario.ScenarioError) as info:
            scenario.load("circle", search=[folder])
        assert str(info.value) == f"--scenarios {folder}: {why}"
    assert _error(str(tmp_path / "missing.toml")) == f"{tmp_path / 'missing.toml'}: no such " \
        "scenario file"
    known = sorted(p.stem for p in scenario.SCENARIO_DIR.glob("*.toml"))
    assert _error("circel") == ("circel: no scenario of that name (did you mean 'circle'?); "
                                f"expected one of {', '.join(known)} or a path to a .toml file")


def test_gains_file_errors_word_for_word(tmp_path: Path) -> None:
    s = tmp_path / "s.toml"
    s.write_text('name = "s"\ntrajectory = "circle"\ncontroller = "bsmc"\n'
                 '[gains_file]\nbsmc = "g.toml"\n', encoding="utf-8")
    g = tmp_path / "g.toml"
    key = f"{s}: key 'gains_file.bsmc'"
    assert _error(str(s)) == f"{key}: no such file {g}"
    g.write_text("[gains.bsmc\n", encoding="utf-8")
    import tomllib

    with pytest.raises(tomllib.TOMLDecodeError) as toml_error:
        tomllib.loads(g.read_text(encoding="utf-8"))
    assert _error(str(s)) == f"{key}: cannot read {g}: {toml_error.value}"
    g.write_text("[gains.bfsmc]\nk_u_v = 1.0\n", encoding="utf-8")
    assert _error(str(s)) == f"{key}: {g} has no [gains.bsmc] table"


def test_a_scenarios_ground_reaches_the_mujoco_model() -> None:
    """ground_worn_wheel.toml (right wheel 2 % worn) and ground_payload.toml (3 kg): the
    plant's model has the worn radius R (1 - 0.02) on the right only, and the payload body
    of 3 kg; ``Plant.ground`` is the scenario's. (plant.py's build_spec, build_model and
    Plant pass the ground and the robot's parameters on.)"""
    import mujoco

    from twmr_mj.plant import Plant, build_model, build_spec

    sc = scenario.load("ground_worn_wheel")
    p = sc.plant_params()
    plant = Plant(p, ground=sc.ground)
    assert plant.ground == sc.ground
    fresh = build_spec(p, ground=sc.ground).compile()  # not the cached compile
    for model in (plant.model, build_model(p, ground=sc.ground), fresh):
        assert model.geom("wheel_right").size[0] == pytest.approx(p.R * 0.98, rel=1e-15)
        assert model.geom("wheel_left").size[0] == p.R
    sc = scenario.load("ground_payload")
    plant = Plant(sc.plant_params(), ground=sc.ground)
    body = mujoco.mj_name2id(plant.model, mujoco.mjtObj.mjOBJ_BODY, "ground_payload")
    assert body >= 0 and plant.model.body_mass[body] == 3.0
    assert Plant(sc.plant_params()).ground is None


def test_a_ramp_beyond_the_arenas_walls_is_refused_word_for_word() -> None:
    """The arena's floor inside its walls is -4 <= x <= 34, -4 <= y <= 10 m
    (models/twmr/arena.xml); a ramp centred at x = 40 m has its first corner at
    40 - (0.5 + 2 * 0.05 / tan 5 deg) / 2 m, y = -0.5 m. The plain scene's floor is
    infinite: the same ramp is allowed there."""
    import math

    half = (0.5 + 2 * 0.05 / math.tan(math.radians(5.0))) / 2
    assert _error("circle", ["scene=arena", "ground.ramp.x=40"]) == (
        f"{CIRCLE}: key 'ground.ramp': its corner ({40 - half:.6g}, -0.5) m lies outside the "
        "floor -4 <= x <= 34, -4 <= y <= 10 m; expected the whole ramp on the floor")
    assert scenario.load("circle", ["ground.ramp.x=40"]).ground is not None


def test_from_dict_names_its_source_for_a_bad_inline_robot() -> None:
    """from_dict on its own (no file: load checks the robot before it gets there)."""
    d = scenario.load("circle").as_dict()
    d["robot"] = {"body": {"mass": -1}}
    with pytest.raises(scenario.ScenarioError) as info:
        scenario.from_dict(d, "my.toml")
    assert str(info.value) == (
        "my.toml: key 'robot': key 'body.mass' = -1: expected a finite number > 0 [kg] (the "
        "whole robot's mass, wheels included)")


def test_a_ramp_the_motors_cannot_climb_is_warned_with_its_text(tmp_path: Path) -> None:
    """``load`` warns with ``ground.climb_warning``'s line itself (scenario.load 152: the
    warning raised without its text survived CI's sample of 2026-12-22; planted by hand, this
    test fails). 36 deg is above the thesis robot's 34.8 deg (tests/test_ground.py)."""
    import warnings

    from twmr_mj import ground

    path = tmp_path / "steep.toml"
    path.write_text("trajectory = 'circle'\n[ground.ramp]\nangle = 36\n")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        sc = scenario.load(str(path))
    assert sc.ground is not None
    texts = [str(w.message) for w in caught if issubclass(w.category, scenario.ScenarioWarning)]
    want = ground.climb_warning(sc.ground, sc.plant_params(), str(path))
    assert want is not None and "cannot climb" in want
    assert texts == [want]
