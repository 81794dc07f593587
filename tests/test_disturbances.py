"""Disturbances, parameter change, friction and thesis-style noise, as scenario entries
applied in the MuJoCo simulation (thesis 5.3-5.4)."""

from __future__ import annotations

import math
from pathlib import Path

import mujoco
import numpy as np
import pytest

from twmr_mj import loop, scenario
from twmr_mj.plant import Plant

SHORT = ["duration=6", "controller=bsmc"]
EQ_5_4 = ["disturbances.torque.step=1.5", "disturbances.torque.step_until=5",
          "disturbances.torque.sine_amplitude=0.5", "disturbances.torque.sine_omega=2"]


class Spy:
    """A recorder that keeps the plant to look at what the loop set in MuJoCo."""

    rate = None

    def open(self, sc: scenario.Scenario, plant: Plant) -> None:
        self.plant = plant
        self.qfrc: list[tuple[float, float, float]] = []

    def write(self, frame: tuple[float, ...]) -> None:
        d = self.plant.data
        r, l_ = self.plant._wheel_qvel
        self.qfrc.append((frame[0], float(d.qfrc_applied[r]), float(d.qfrc_applied[l_])))

    def close(self, result: object) -> None:
        pass


def test_eq_5_4_torque_disturbance_reaches_both_wheels() -> None:
    spy = Spy()
    loop.run(scenario.load("circle", [*SHORT, *EQ_5_4]), recorders=[spy])
    for t, qr, ql in spy.qfrc:
        expected = 1.5 if t < 5.0 else 0.5 * math.sin(2.0 * t)
        assert qr == pytest.approx(expected) and ql == pytest.approx(expected)


def test_disturbance_degrades_tracking() -> None:
    nominal = loop.run(scenario.load("circle", SHORT)).metrics
    disturbed = loop.run(scenario.load("circle", [*SHORT, *EQ_5_4])).metrics
    assert disturbed["iae"] > 1.5 * nominal["iae"]


def test_parameter_change_goes_to_the_plant_only() -> None:
    sc = scenario.load("circle", [*SHORT, "plant_change.m=15", "plant_change.I=7.5"])
    spy = Spy()
    loop.run(sc, recorders=[spy])
    m = spy.plant.model
    total = float(sum(m.body_mass[1:]))
    assert total == pytest.approx(15.0)
    assert sc.plant_params().I == 7.5
    # the controllers keep the nominal model: the inner loop's E^-1 uses m = 10
    inner = loop.make_inner_loop(sc, loop.RobotParams())
    assert inner.model.m == 10.0  # type: ignore[attr-defined]


def test_wheel_friction_is_set_on_the_joints() -> None:
    spy = Spy()
    loop.run(scenario.load("circle", [*SHORT, "friction.right=0.1", "friction.left=0.09"]),
             recorders=[spy])
    m = spy.plant.model
    r, l_ = spy.plant._wheel_qvel
    assert (m.dof_frictionloss[r], m.dof_frictionloss[l_]) == (0.1, 0.09)


def test_force_disturbance_pushes_the_chassis() -> None:
    push = ["disturbances.force.fy=-20", "disturbances.force.fy_start=1",
            "disturbances.force.fy_end=1.5"]
    a = loop.run(scenario.load("circle", SHORT), trace_every=0.01).trace
    b = loop.run(scenario.load("circle", [*SHORT, *push]), trace_every=0.01).trace
    during = (a["t"] > 1.0) & (a["t"] < 1.6)
    assert np.abs(b["y"][during] - a["y"][during]).max() > 1e-3
    assert np.array_equal(a["y"][a["t"] < 1.0], b["y"][b["t"] < 1.0])
    _ = mujoco  # the force acts through xfrc_applied


def test_noise_power_sets_the_thesis_variance() -> None:
    sc = scenario.load("circle", ["sensors.noise_power=4e-6", "sensors.noise_sample_time=0.001"])
    assert sc.pose_noise_std == pytest.approx((math.sqrt(4e-3),) * 3)


@pytest.mark.parametrize(("text", "key"), [
    ("[disturbances.force]\nfx = -0.01\nfx_start = 12.0\nfx_end = 10.0\n", "fx_end"),
    ("[disturbances.torque]\nstep_until = -1.0\n", "step_until"),
    ("[friction]\nright = -0.1\n", "friction.right"),
    ("[sensors]\nnoise_power = -4e-6\n", "noise_power"),
    ("[plant_change]\nd = 0.5\n", "plant_change"),
    ("[plant_change]\nm = 0.5\n", "plant_change"),
    ("[plant_change]\nmass = 15.0\n", "plant_change.mass"),
])
def test_unphysical_experiments_are_refused_at_load(tmp_path: Path, text: str, key: str) -> None:
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(scenario.ScenarioError) as info:
        scenario.load(str(path))
    message = str(info.value)
    assert str(path) in message and key in message and "\n" not in message


def test_eq_5_5_slip_moves_the_chassis_by_f_dt() -> None:
    """The kinematic slip adds f dt per control step inside its window: against the same run
    without slip (true pose fed back, no noise in the way) x is identical before the window
    and 0.1 s into it differs by f x 0.1 s (to 5 %: the wheels' reaction in 0.1 s is small)."""
    slip = ["disturbances.slip.vx=-0.05", "disturbances.slip.vx_start=1",
            "disturbances.slip.vx_end=1.2"]
    base = [*SHORT, "duration=1.4", "estimator=truth"]
    a = loop.run(scenario.load("circle", base), trace_every=0.001).trace
    b = loop.run(scenario.load("circle", [*base, *slip]), trace_every=0.001).trace
    assert np.array_equal(a["x"][a["t"] <= 1.0], b["x"][b["t"] <= 1.0])
    k = int(np.argmin(np.abs(a["t"] - 1.1)))
    # 101 steps with t in [1.0, 1.1) moved it; the wheels' reaction in 0.1 s is small
    assert b["x"][k] - a["x"][k] == pytest.approx(-0.05 * 0.1, rel=0.05)
    assert not any(b["y"] != b["y"])  # finite


@pytest.mark.parametrize("name", ["square_slip", "square_shove"])
def test_eq_5_5_experiments_measurably_move_the_error(name: str) -> None:
    """Both forms of eq 5.5 raise the square's IAE by more than a 2 cm error held for 1 s
    (0.02 m s) and by more than 10 % over the nominal run (the first round's 0.1 N push moved it
    by 1e-5 %; over the study's 85 draws the slip adds 48 %, the shove 63 %)."""
    nominal = loop.run(scenario.load("square", ["controller=bsmc"])).metrics["iae"]
    disturbed = loop.run(scenario.load(name, ["controller=bsmc"]))
    added = disturbed.metrics["iae"] - nominal
    assert added > 0.02 and added > 0.1 * nominal
    assert disturbed.counts["mujoco_warnings"] == 0


def test_shove_makes_the_wheels_slip_sideways() -> None:
    """100 N for 0.2 s exceeds the 78 N the two wheels can hold sideways: the chassis skids
    (side-slip speed of decimetres per second, against ~1e-7 m/s while rolling)."""
    sc = scenario.load("square_shove", ["controller=bsmc", "duration=11"])
    tr = loop.run(sc, trace_every=0.001).trace
    t, th = tr["t"], tr["theta"]
    vx, vy = np.gradient(tr["x"], t), np.gradient(tr["y"], t)
    lateral = -np.sin(th) * vx + np.cos(th) * vy
    assert np.abs(lateral[(t > 9.0) & (t < 9.9)]).max() < 1e-4
    assert np.abs(lateral[(t > 9.9) & (t < 10.6)]).max() > 0.2


def test_gated_ekf_reacquires_after_the_slip() -> None:
    """Without re-acquisition the gate locks the EKF out after the slip (most measurements
    rejected for the rest of the run); with the default it restarts and the rejections stay
    a few per cent."""
    lit = loop.run(scenario.load("square_slip", ["controller=bsmc", "ekf.reacquire_after=0"]))
    rec = loop.run(scenario.load("square_slip", ["controller=bsmc"]))
    assert lit.counts["ekf_rejected"] > 1000 and lit.counts["ekf_reacquired"] == 0
    assert rec.counts["ekf_reacquired"] >= 1 and rec.counts["ekf_rejected"] < 300
    assert rec.metrics["ss_iae"] < 0.5 * lit.metrics["ss_iae"]
