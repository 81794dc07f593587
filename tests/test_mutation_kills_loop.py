"""Tests for what mutmut's sample of ``loop.py`` left alive (tests/README.md): each names the
mutant it kills. Short runs and the pipeline's own parts, so they stay cheap enough for the
mutant runs."""

from __future__ import annotations

import math

import numpy as np
import pytest

from twmr_mj import loop, scenario
from twmr_mj.controllers.sliding import NominalModel
from twmr_mj.params import RobotParams


def test_a_control_step_advances_the_plant_by_its_substeps() -> None:
    """``_physics_step`` 8: the partial without ``n_substeps`` steps MuJoCo once."""
    sc = scenario.load("circle", ["timing.physics_dt=0.00025", "timing.control_dt=0.001",
                                  "duration=0.01"])
    assert sc.n_substeps == 4
    p = loop.build(sc)
    t0 = p.plant.data.time
    p.physics_step()
    assert p.plant.data.time - t0 == pytest.approx(4 * 0.00025, abs=1e-12)


def test_the_ekf_measurement_noise_is_the_scenarios_per_axis() -> None:
    """``build`` 61: sigma_y taken from theta's noise (R = diag(sx^2, sy^2, sth^2), eq 4.47)."""
    sc = scenario.load("circle", ["sensors.pose_noise_std=[0.01, 0.02, 0.03]",
                                  "duration=0.01"])
    ekf = loop.build(sc).ekf
    assert (ekf._p00, ekf._p11, ekf._p22) == pytest.approx((1e-4, 4e-4, 9e-4), rel=1e-12)


@pytest.mark.parametrize("controller", ["bsmc", "bfsmc", "pi"])
def test_every_inner_loop_runs_on_the_robots_nominal_model(controller: str) -> None:
    """``make_controllers`` 114: the PI loop built on the default robot, not the nominal one
    (the same for the thesis robot; a heavier robot tells them apart)."""
    sc = scenario.load("circle", [f"controller={controller}"])
    heavy = RobotParams(m=13.0, I=1.2)
    _, inner = loop.make_controllers(sc, heavy)
    ctl = getattr(inner, "_inner", inner)  # PI sits in _Surfaceless
    assert ctl.model == NominalModel.from_params(heavy)
    assert ctl.model != NominalModel.from_params(RobotParams())


def test_stepper_pauses_at_every_nth_step_only() -> None:
    """``stepper`` 257: ``k % n != 0`` pauses everywhere else."""
    p = loop.build(scenario.load("circle", ["duration=0.05"]))
    gen = loop.stepper(p, pause_every=10)
    seen = []
    try:
        while True:
            seen.append(next(gen))
    except StopIteration:
        pass
    assert seen == [0, 10, 20, 30, 40]


@pytest.mark.parametrize("dy", [0.5, -0.5])
def test_the_error_bound_counts_a_lateral_error_of_either_sign(dy: float) -> None:
    """``stepper`` 394: ``(y_r - y) ** 3`` is negative for a robot left of the path, so the
    bound never fires there."""
    sc = scenario.load("circle", ["duration=0.05", "initial_offset.x=0", "initial_offset.theta=0",
                                  f"initial_offset.y={dy}", "limits.max_error=0.3"])
    r = loop.run(sc, raise_on_stop=False)
    assert r.status == "stopped" and r.t_stop == 0.0
    assert "passed the bound limits.max_error = 0.3 m" in r.stop_reason


def test_mujoco_warnings_are_looked_at_every_thousand_steps() -> None:
    """``stepper`` 428: looking at every step but the 1000th stops at once."""
    p = loop.build(scenario.load("circle", ["duration=2"]))
    p.plant.warning_count = lambda: 1  # type: ignore[method-assign]
    p.plant.warning_text = lambda: "a planted warning"  # type: ignore[method-assign]
    stop = loop.steps(p)
    assert (stop.k, stop.reason) == (999, "a planted warning")


def test_ctrl_c_inside_the_loop_says_so() -> None:
    """``stepper`` 432: the reason of a KeyboardInterrupt lost (None)."""
    calls = []

    def progress(f: float) -> None:
        calls.append(f)
        if len(calls) == 3:
            raise KeyboardInterrupt

    r = loop.run(scenario.load("circle", ["duration=1"]), progress=progress,
                 raise_on_stop=False)
    assert r.status == "interrupted" and r.stop_reason == loop.INTERRUPTED
    assert 0.0 < r.t_stop < 1.0
    assert r.message.endswith(loop.INTERRUPTED)


def test_an_outlier_is_added_to_the_measurement_noise() -> None:
    """``MeasurementStream._refill`` 59: the outlier replaces the y noise instead of adding to
    it. Same seed with and without outliers: the difference is the outlier vector, of length
    outlier_size exactly, on both axes."""
    base = ["sensors.pose_noise_std=[0.01, 0.01, 0.01]", "seed=4"]
    on = [*base, "faults.outlier_probability=0.2", "faults.outlier_size=0.5"]
    s0 = loop.MeasurementStream(scenario.load("circle", base), 10)
    s1 = loop.MeasurementStream(scenario.load("circle", on), 10)
    a = np.array([s0.next()[:3] for _ in range(400)])  # type: ignore[index]
    rows = [s1.next() for _ in range(400)]
    b = np.array([r[:3] for r in rows])  # type: ignore[index]
    hit = np.array([r[3] for r in rows], dtype=bool)  # type: ignore[index]
    assert 40 < hit.sum() < 120
    d = b - a
    np.testing.assert_allclose(np.hypot(d[hit, 0], d[hit, 1]), 0.5, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(d[~hit], 0.0)
    np.testing.assert_array_equal(d[:, 2], 0.0)  # outliers move the position only


def test_next_gives_the_blocks_rows_in_order() -> None:
    """``MeasurementStream.next`` 3: the measurement index run backwards (its times, which
    place the dropout window, go negative)."""
    sc = scenario.load("circle", ["faults.dropout_start=0.2", "faults.dropout_end=0.3"])
    s = loop.MeasurementStream(sc, 10)  # a measurement every 10 ms
    lost = [s.next() is None for _ in range(50)]
    assert [i for i, gone in enumerate(lost) if gone] == list(range(20, 30))
    assert s._i == 50


def test_a_results_summary_names_its_controller() -> None:
    """``RunResult.summary`` 3: the key "controller" misspelled (no test read it)."""
    r = loop.run(scenario.load("circle", ["duration=0.01", "controller=pi"]))
    s = r.summary()
    assert (s["scenario"], s["controller"], s["estimator"]) == ("circle", "pi", "ekf")
    assert s["duration"] == 0.01 and s["completed"] is True
    assert math.isfinite(s["metrics"]["itae"])


# ---- a second sample (seed 14), drawn after the tests above: its survivors -------------------


def test_the_analytic_plant_steps_by_its_substeps() -> None:
    """``_physics_step`` 11: the analytic plant's partial without its step function."""
    sc = scenario.load("circle", ["timing.physics_dt=0.0005", "duration=0.01"])
    p = loop.build(sc, physics="analytic")
    p.plant.ctrl[:] = 6.0  # both motors driven: the robot moves off
    before = p.plant.pose()
    p.physics_step()
    assert p.plant.pose() != before


def test_a_plug_in_outer_loop_reports_no_robot_frame_errors() -> None:
    """``_seven`` 3: the padded x_e (recorded in the frames) 1 instead of 0."""
    cmd = loop._seven(lambda *args: (1.0, 2.0, 3.0, 4.0, 9.0))
    assert cmd(*range(12)) == (1.0, 2.0, 3.0, 4.0, 0.0, 0.0, 0.0)


class WithSurfaces:
    """A plug-in inner loop with its own sliding surfaces (s1, s2, u1, u2)."""

    s1 = s2 = u1 = u2 = 0.5

    def __init__(self, dt: float, model: object = None) -> None:
        self.dt = dt

    def torque(self, *args: float) -> tuple[float, float]:
        return 0.0, 0.0

    def notify_saturation(self, saturated: bool) -> None:
        pass


def test_a_plug_ins_own_surfaces_are_seen() -> None:
    """``make_controllers`` 149: a plug-in with s1..u2 wrapped as surfaceless anyway."""
    sc = scenario.load("circle", [f"controller={__name__}:WithSurfaces"])
    _, inner = loop.make_controllers(sc, RobotParams())
    assert isinstance(inner, WithSurfaces)


@pytest.mark.parametrize(("name", "cls"), [("absmc", "ABSMC"), ("abfsmc", "ABFSMC")])
def test_both_adaptive_loops_are_built_as_such(name: str, cls: str) -> None:
    """``make_controllers`` 87: abfsmc misspelled falls through to the plug-in branch."""
    _, inner = loop.make_controllers(scenario.load("circle", [f"controller={name}"]),
                                     RobotParams())
    assert type(inner).__name__ == cls


def test_a_state_non_finite_at_the_first_step_reports_the_start_pose() -> None:
    """``stepper`` 56: no last good state before the first step (its pose is the start)."""
    sc = scenario.load("circle", ["duration=0.1", "faults.nan_at=0.0004"])
    r = loop.run(sc, raise_on_stop=False)
    assert r.status == "stopped" and r.t_stop == 0.0 and "non-finite" in r.stop_reason
    x0, y0, th0 = sc.make_reference().initial_pose()
    dx, dy, dth = sc.initial_offset
    assert r.last_good == pytest.approx((x0 + dx, y0 + dy, th0 + dth), abs=1e-9)


def test_outliers_point_every_way() -> None:
    """``MeasurementStream._refill`` 50: outlier angles in [0, 2/pi) instead of [0, 2 pi)."""
    on = ["faults.outlier_probability=0.5", "faults.outlier_size=1.0", "seed=2",
          "sensors.pose_noise_std=[0, 0, 0]"]
    s = loop.MeasurementStream(scenario.load("circle", on), 10)
    rows = [r for r in (s.next() for _ in range(400)) if r is not None and r[3]]
    ang = np.arctan2([r[1] for r in rows], [r[0] for r in rows])
    counts = np.histogram(ang, bins=4, range=(-math.pi, math.pi))[0]
    assert len(rows) > 150 and counts.min() > 0.15 * len(rows)  # every quadrant
