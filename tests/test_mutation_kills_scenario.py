"""Tests written against surviving mutants of scenario.py (issue 13; tests/README.md).

Each checks a value against one computed independently here (the thesis's noise formula, the
exact warning text, a round trip), not against the loader's own output."""

from __future__ import annotations

import math
import warnings
from pathlib import Path

import pytest

from twmr_mj import scenario
from twmr_mj.scenario_schema import DEFAULTS


def test_noise_power_gives_every_axis_sqrt_of_power_over_sample_time() -> None:
    """Thesis 5.3: a white noise of power P sampled every Ts has variance P / Ts; any P > 0
    (here 0.5, below 1) replaces pose_noise_std on all three axes."""
    sc = scenario.load("circle", ["sensors.noise_power=2e-6", "sensors.noise_sample_time=0.002"])
    assert sc.pose_noise_std == (math.sqrt(1e-3),) * 3
    sc = scenario.load("circle", ["sensors.noise_power=0.5"])
    assert sc.pose_noise_std == (math.sqrt(0.5 / 0.001),) * 3


def test_pose_noise_std_keeps_each_axis() -> None:
    sc = scenario.load("circle", ["sensors.pose_noise_std=[0.01, 0.02, 0.03]"])
    assert sc.pose_noise_std == (0.01, 0.02, 0.03)


def test_from_dict_names_the_dict_when_no_file_is_given() -> None:
    data = scenario.load("circle").as_dict()
    data["duration"] = -1.0
    with pytest.raises(scenario.ScenarioError, match=r"^<dict>: key 'duration'"):
        scenario.from_dict(data)


def test_as_dict_round_trips_every_field() -> None:
    """as_dict -> from_dict gives the same scenario, with fields that differ per entry (a swap
    of two entries, or a dropped one, shows)."""
    over = ["initial_offset.x=0.1", "initial_offset.y=-0.2", "initial_offset.theta=0.3",
            "friction.right=0.05", "friction.left=0.02",
            "disturbances.torque.step=0.1", "disturbances.torque.step_until=2.0",
            "disturbances.torque.sine_amplitude=0.3", "disturbances.torque.sine_omega=2.0",
            "disturbances.force.fx=1.0", "disturbances.force.fx_start=0.5",
            "disturbances.force.fx_end=1.5", "disturbances.force.fy=-1.0",
            "disturbances.force.fy_start=0.7", "disturbances.force.fy_end=1.9",
            "disturbances.slip.vx=0.01", "disturbances.slip.vx_start=0.2",
            "disturbances.slip.vx_end=0.4", "disturbances.slip.vy=0.02",
            "disturbances.slip.vy_start=0.6", "disturbances.slip.vy_end=0.8"]
    sc = scenario.load("circle", over)
    d = sc.as_dict()
    assert d["initial_offset"] == {"x": 0.1, "y": -0.2, "theta": 0.3}
    assert d["friction"] == {"right": 0.05, "left": 0.02}
    assert d["disturbances"]["torque"] == {"step": 0.1, "step_until": 2.0,
                                           "sine_amplitude": 0.3, "sine_omega": 2.0}
    assert d["disturbances"]["force"] == {"fx": 1.0, "fx_start": 0.5, "fx_end": 1.5,
                                          "fy": -1.0, "fy_start": 0.7, "fy_end": 1.9}
    assert d["disturbances"]["slip"] == {"vx": 0.01, "vx_start": 0.2, "vx_end": 0.4,
                                         "vy": 0.02, "vy_start": 0.6, "vy_end": 0.8}
    back = scenario.from_dict(d, sc.source)
    assert back == sc


def test_a_robot_file_goes_into_as_dict_and_back() -> None:
    sc = scenario.load("circle", ['robot="turtlebot3_burger"'])
    assert sc.robot is not None
    d = sc.as_dict()
    assert "robot" in d
    back = scenario.from_dict(d, sc.source)
    assert back.robot is not None and back.robot.params == sc.robot.params
    assert back.nominal_params() == sc.nominal_params() != scenario.load("circle").nominal_params()
    assert "robot" not in scenario.load("circle").as_dict()


def test_loading_with_overrides_leaves_the_defaults_alone() -> None:
    """_merge and the overrides copy deeply: a --set in one load, or an edit of one result,
    never reaches DEFAULTS or the next load."""
    k_v = DEFAULTS["gains"]["bsmc"]["k_v"]
    scenario.load("circle", ["gains.bsmc.k_v=7.5", "trajectory_params.radius=3.0"])
    d = scenario.load("circle").as_dict()
    d["gains"]["bsmc"]["k_v"] = 99.0
    assert DEFAULTS["gains"]["bsmc"]["k_v"] == k_v
    assert scenario.load("circle").gains["bsmc"]["k_v"] == k_v


@pytest.mark.parametrize(("tail", "warned"), [
    ("duration = 3", "duration = 3"),
    ("duration = 3  # s", "duration = 3"),
    ("[limits]", None),
    ("# max_error = 2", None),
    ("duration = 3\n", None),
])
def test_the_cut_warning_names_the_file_and_the_line_exactly(
        tmp_path: Path, tail: str, warned: str | None) -> None:
    p = tmp_path / "s.toml"
    p.write_text('name = "s"\ntrajectory = "circle"\n' + tail)
    with warnings.catch_warnings(record=True) as seen:
        warnings.simplefilter("always")
        scenario.load(str(p))
    ours = [w for w in seen if issubclass(w.category, scenario.ScenarioWarning)]
    if warned is None:
        assert ours == []
    else:
        assert len(ours) == 1
        assert str(ours[0].message) == (
            f"{p}: the last line ({warned!r}) has no newline at its end: is the file cut "
            "off? (loaded as it is)")


def test_an_empty_file_loads_the_defaults_without_a_warning(tmp_path: Path) -> None:
    p = tmp_path / "empty.toml"
    p.write_text("")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        sc = scenario.load(str(p))
    assert sc.duration == DEFAULTS["duration"]


def test_a_dict_without_a_scene_is_on_the_plain_floor() -> None:
    """``from_dict`` 310 (CI's sample, after issue 16): the scene's default lost, so a dict
    written before there were scenes (no "scene" key) got the scene "None"."""
    d = scenario.load("circle").as_dict()
    d.pop("scene")
    assert scenario.from_dict(d).scene == "plain"
