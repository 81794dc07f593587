"""scenario.py: the survivors of the full run of 2026-12-22 that were first examined on
issue 13, item 2 (``from_dict``, ``load``, ``resolve_path``): what a user sees, each text
and value written out here, not taken from the loader.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from twmr_mj import scenario

CIRCLE = str(scenario.SCENARIO_DIR / "circle.toml")
BURGER = scenario.paths.models_dir() / "turtlebot3_burger.toml"


def _error(name: str, overrides: list[str] | None = None) -> str:
    with pytest.raises(scenario.ScenarioError) as info:
        scenario.load(name, overrides or [])
    return str(info.value)


def test_a_missing_toml_path_is_no_such_file_and_a_bare_file_loads_as_a_path(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A name ending in ``.toml`` is a path even without a folder: a missing one is "no such
    scenario file", not looked up by name (resolve_path 6, 8, 9); a file of the working folder
    without the suffix is read as that file, before the search path (resolve_path 6)."""
    monkeypatch.chdir(tmp_path)
    assert _error("nosuch.toml") == "nosuch.toml: no such scenario file"
    (tmp_path / "mine").write_text('name = "mine"\ntrajectory = "square"\n', encoding="utf-8")
    sc = scenario.load("mine")
    assert (sc.source, sc.name, sc.trajectory) == ("mine", "mine", "square")


def test_a_plugins_gains_table_is_checked_against_its_class_word_for_word(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """``[gains.<Class>]`` of a plug-in by path goes to its constructor's signature: a gain
    it does not take is refused, the line naming the file, the key and the class
    (from_dict 29: the table looked up under another key; 38: the message dropped)."""
    (tmp_path / "scen_third_toy.py").write_text(
        "class Toy:\n"
        "    def __init__(self, *, dt, model, k_v=20.0):\n"
        "        self.k_v = k_v\n"
        "\n"
        "    def torque(self, v_c, w_c, v_c_dot, w_c_dot, v, w):\n"
        "        return 0.0, 0.0\n"
        "\n"
        "    def notify_saturation(self, saturated):\n"
        "        pass\n", encoding="utf-8")
    monkeypatch.syspath_prepend(str(tmp_path))
    s = tmp_path / "toy.toml"
    s.write_text('trajectory = "circle"\ncontroller = "scen_third_toy:Toy"\n'
                 "[gains.Toy]\nk_q = 1.0\n", encoding="utf-8")
    assert _error(str(s)) == (
        f"{s}: key 'controller': controller 'scen_third_toy:Toy': [gains.Toy] does not fit "
        "scen_third_toy.Toy: got an unexpected keyword argument 'k_q'")
    ok = scenario.load(str(s), ["gains.Toy={ k_v = 1.5 }"])
    assert dict(ok.gains["Toy"]) == {"k_v": 1.5}


def test_a_caster_given_in_integers_is_recorded_in_floats() -> None:
    """The [caster] numbers are floats in the scenario (and so in the JSON a recording keeps,
    ``mcap_sink``), whatever the file wrote: ``mass = 1`` is recorded as 1.0, the kind stays
    its word (from_dict 301: every value kept as given)."""
    sc = scenario.load("circle", ["caster.kind=swivel", "caster.trail=0.02", "caster.mass=1"])
    assert json.dumps(sc.as_dict()["caster"]) == '{"kind": "swivel", "trail": 0.02, "mass": 1.0}'
    assert type(sc.caster["mass"]) is float


def test_a_scenario_dict_from_before_issue_16_takes_the_defaults_of_its_new_tables() -> None:
    """A scenario dict without ``scene``, ``[fused]`` and the robot's sensor tables (what a
    recording written before issue 16 holds; replay reads it with ``from_dict``) is the same
    scenario as with them at their defaults (from_dict 321, 323: ``**None`` for a missing
    sensor table; 329, 331: the same for [fused])."""
    sc = scenario.load("circle")
    d = sc.as_dict()
    del d["scene"], d["fused"]
    for k in ("encoder", "imu", "lidar"):
        del d["sensors"][k]
    back = scenario.from_dict(d, sc.source)
    assert back == sc
    assert back.scene == "plain" and dict(back.fused) == scenario.DEFAULTS["fused"]
    assert dict(back.robot_sensors["imu"]) == scenario.DEFAULTS["sensors"]["imu"]


def test_a_ground_without_a_scene_is_checked_on_the_plain_floor() -> None:
    """Without a ``scene`` key the scenario is on the plain scene, and its ramp is checked
    against that scene's floor (from_dict 345, 347, 350, 351: the check looked for the
    floor of a scene named ``None``, ``XXplainXX`` or ``PLAIN``)."""
    sc = scenario.load("ground_ramp")
    d = sc.as_dict()
    del d["scene"]
    back = scenario.from_dict(d, sc.source)
    assert back == sc and back.scene == "plain" and back.ground is not None


def test_a_bump_under_the_start_is_refused_with_the_start_pose_word_for_word(
        tmp_path: Path) -> None:
    """The circle starts at A = (1, 0) plus the default offset (-0.1, 0.1): x 0.9, y 0.1,
    heading pi/2 + 0.2; its right wheel, 0.2 m to the side, at (0.704, 0.0603), is on a 0.5 m
    bump centred on the start (from_dict 357: the offset subtracted; 368: the file's name
    dropped from the line; 373, 374: the line replaced by None)."""
    s = tmp_path / "bump.toml"
    s.write_text("trajectory = 'circle'\n[ground.bump]\nx = 0.9\ny = 0.1\nlength = 0.5\n"
                 "width = 0.5\n", encoding="utf-8")
    assert _error(str(s)) == (
        f"{s}: key 'ground.bump': the robot starts on it (a wheel or the caster at "
        "(0.704, 0.0603) m, start pose x 0.9 m, y 0.1 m); expected it clear of the start (the "
        "robot starts level on the floor)")


def test_an_adaptive_run_takes_its_law_from_the_base_controllers_gains_file(
        tmp_path: Path) -> None:
    """``controller = "absmc"`` with ``gains_file.bsmc``: the file's [gains.bsmc] and, where
    it has one, its [gains.absmc] (the law tuned with those gains) are the scenario's, the
    keys the file leaves out at their defaults (load 116, 120: the [gains.absmc] table not
    picked)."""
    (tmp_path / "g.toml").write_text("[gains.bsmc]\nk_v = 3.0\n[gains.absmc]\ngamma_v = 5.0\n",
                                     encoding="utf-8")
    s = tmp_path / "s.toml"
    s.write_text('trajectory = "circle"\ncontroller = "absmc"\n[gains_file]\nbsmc = "g.toml"\n',
                 encoding="utf-8")
    sc = scenario.load(str(s))
    assert dict(sc.gains["absmc"]) == {"gamma_v": 5.0, "gamma_w": 2.0, "eps_v": 0.02,
                                       "eps_w": 0.02, "k_min_ratio": 0.25, "k_max_ratio": 4.0}
    assert dict(sc.gains["bsmc"]) == {"beta_v": 10.0, "beta_w": 10.0, "k_v": 3.0, "k_w": 4.0,
                                      "alpha": 0.05}


def test_set_robot_records_the_files_absolute_path(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """``--set robot=FILE`` (a path of the working folder) is kept as the file's absolute
    path: what the run's header prints as the robot's source, and what loads the same from
    another folder (load 47, 48: the --set value left relative)."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "mine.toml").write_text(BURGER.read_text(encoding="utf-8"), encoding="utf-8")
    sc = scenario.load("circle", ['robot="mine.toml"'])
    assert sc.robot is not None
    assert sc.robot.source == str((tmp_path / "mine.toml").resolve())
