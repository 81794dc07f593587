"""The closed loop on the MuJoCo plant: every scenario converges from its initial offset,
runs are deterministic, limits stop a run with the time and the reason."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from twmr_mj import loop, scenario

NOMINAL = ("circle", "infinity", "spiral", "square", "stair")


@pytest.mark.slow
@pytest.mark.parametrize("name", NOMINAL)
@pytest.mark.parametrize("controller", ["bsmc", "bfsmc", "pi"])
def test_every_scenario_converges_from_its_offset(name: str, controller: str,
                                                 scalar_full_run: Any) -> None:
    sc = scenario.load(name, [f"controller={controller}"])
    result = scalar_full_run(name, controller)  # loop.run(sc, trace_every=0.01), shared
    assert result.trace["t"][1] - result.trace["t"][0] == pytest.approx(0.01)
    e, t = result.trace["e"], result.trace["t"]
    assert e[0] == pytest.approx(math.hypot(*sc.initial_offset[:2]), abs=1e-3)
    tail = t > t[-1] - 5.0
    # onto the reference: within 3 mm over the last 5 s (pose noise is 2 mm, 100 Hz)
    assert e[tail].max() < 3e-3, f"max error over the last 5 s: {e[tail].max():.4f} m"
    assert result.counts["mujoco_warnings"] == 0
    assert result.completed


def test_same_seed_same_numbers_different_seed_different_numbers() -> None:
    noisy = ["duration=3", "sensors.pose_noise_std=[0.02, 0.02, 0.02]"]
    a = loop.run(scenario.load("spiral", [*noisy, "seed=5"])).metrics
    b = loop.run(scenario.load("spiral", [*noisy, "seed=5"])).metrics
    c = loop.run(scenario.load("spiral", [*noisy, "seed=6"])).metrics
    assert a == b  # bit-identical
    assert a["iae"] != c["iae"]


def test_tracking_error_bound_stops_the_run_with_time_and_reason() -> None:
    sc = scenario.load("circle", ["limits.max_error=0.05", "initial_offset.x=-0.2"])
    with pytest.raises(loop.RunDiverged) as info:
        loop.run(sc)
    assert info.value.t == 0.0
    assert "limits.max_error" in info.value.reason
    assert info.value.result is not None and not info.value.result.completed


def test_saturation_is_counted_and_the_ideal_torque_plant_runs() -> None:
    far = loop.run(scenario.load("circle", ["duration=3", "initial_offset.x=-1.0"]))
    assert far.counts["saturated_steps"] > 0
    assert far.metrics["saturation_time"] == pytest.approx(far.counts["saturated_steps"] * 1e-3)
    ideal = loop.run(scenario.load("circle", ["duration=5", 'plant="torque"'])).metrics
    voltage = loop.run(scenario.load("circle", ["duration=5"])).metrics
    assert ideal["iae"] < 1.0 and voltage["iae"] < 1.0
    assert ideal != voltage


def test_ekf_beats_the_raw_measurement_under_noise() -> None:
    """Under thesis-size noise (std 0.063 m = sqrt(4e-6 / 1e-3)) the estimate is closer to the
    truth than the measurement."""
    std = math.sqrt(4e-6 / 1e-3)
    sets = ["duration=10", f"sensors.pose_noise_std=[{std}, {std}, {std}]",
            "sensors.pose_rate=1000", "controller=bsmc"]
    result = loop.run(scenario.load("circle", sets), trace_every=0.001)
    tr = result.trace
    est = np.hypot(tr["x_hat"] - tr["x"], tr["y_hat"] - tr["y"])
    meas = np.hypot(tr["z_x"] - tr["x"], tr["z_y"] - tr["y"])
    rms_est, rms_meas = np.sqrt(np.mean(est**2)), np.sqrt(np.mean(meas**2))
    assert rms_est < 0.5 * rms_meas, (rms_est, rms_meas)


def test_estimator_modes_agree_without_noise() -> None:
    quiet = ["duration=4", "sensors.pose_noise_std=[0, 0, 0]"]
    iae = {m: loop.run(scenario.load("circle", [*quiet, f"estimator={m}"])).metrics["iae"]
           for m in ("truth", "measurement", "ekf")}
    assert iae["truth"] == pytest.approx(iae["ekf"], rel=0.05)
    assert iae["truth"] == pytest.approx(iae["measurement"], rel=0.05)
