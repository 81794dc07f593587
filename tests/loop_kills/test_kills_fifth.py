"""Kills for survivors of the first full mutation run of ``loop.py``, continued (each planted by
hand: the test fails)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from twmr_mj import loop, scenario


def _expected_blocks(seed: int, std: list[float], f: dict[str, float], dt_meas: float,
                     blocks: int) -> list[tuple[float, float, float, int] | None]:
    """The measurements as ``MeasurementStream`` documents them: blocks of 1000 from the
    seed's three spawned streams (pose noise, encoders, faults), the fault stream drawing the
    dropouts, then the outliers and their directions, each only if its probability is > 0."""
    pose_s, _, fault_s = np.random.SeedSequence(seed).spawn(3)
    pose, fault = np.random.default_rng(pose_s), np.random.default_rng(fault_s)
    out: list[tuple[float, float, float, int] | None] = []
    for b in range(blocks):
        noise = pose.standard_normal((1000, 3)) * np.asarray(std)
        t = (b * 1000 + np.arange(1000)) * dt_meas
        lost = (t >= f["dropout_start"]) & (t < f["dropout_end"])
        if f["dropout_probability"] > 0:
            lost |= fault.random(1000) < f["dropout_probability"]
        hit = np.zeros(1000, dtype=bool)
        if f["outlier_probability"] > 0:
            hit = fault.random(1000) < f["outlier_probability"]
            ang = fault.uniform(0.0, 2.0 * math.pi, 1000)
            noise[hit, 0] += f["outlier_size"] * np.cos(ang[hit])
            noise[hit, 1] += f["outlier_size"] * np.sin(ang[hit])
        out += [None if gone else (a, b_, c, int(h)) for (a, b_, c), gone, h in
                zip(noise.tolist(), lost.tolist(), hit.tolist(), strict=True)]
    return out


@pytest.mark.parametrize("faults", [
    {"outlier_probability": 0.3, "outlier_size": 0.4},
    {"dropout_probability": 0.2},
    {"dropout_probability": 0.2, "outlier_probability": 0.1, "outlier_size": 1.5,
     "dropout_start": 3.0, "dropout_end": 4.5},
], ids=["outliers only", "dropouts only", "both and a window"])
def test_the_measurements_are_the_seeds_streams(faults: dict[str, float]) -> None:
    """``MeasurementStream._refill`` 20, 35: a stream drawn for a fault whose probability is
    0 (shifting the other's draws); 51: outlier directions over [0, 3 pi)."""
    sets = ["sensors.pose_noise_std=[0.01, 0.02, 0.03]", "seed=21", "sensors.pose_rate=500"]
    sets += [f"faults.{k}={v}" for k, v in faults.items()]
    sc = scenario.load("circle", sets)
    s = loop.MeasurementStream(sc, 2)
    got = [s.next() for _ in range(2500)]
    want = _expected_blocks(21, [0.01, 0.02, 0.03], sc.faults, 0.002, 3)[:2500]
    assert got == want


def test_the_fused_runs_are_the_seeds() -> None:
    """``_onboard`` 15: the onboard sensors' noise not seeded by the scenario (None: fresh
    entropy, a different run every time)."""
    a = loop.run(scenario.load("arena_circle", ["duration=0.2", "seed=3"])).metrics
    b = loop.run(scenario.load("arena_circle", ["duration=0.2", "seed=3"])).metrics
    c = loop.run(scenario.load("arena_circle", ["duration=0.2", "seed=4"])).metrics
    assert a == b and a != c


def test_the_fused_estimator_on_the_analytic_plant_is_refused_in_so_many_words() -> None:
    """``_onboard`` 6: the message wrapped in XX."""
    with pytest.raises(ValueError) as info:
        loop.build(scenario.load("arena_circle", ["duration=0.03"]), physics="analytic")
    assert str(info.value) == "estimator 'fused' needs the MuJoCo plant (physics='mujoco')"


def test_the_analytic_plant_advances_by_its_substeps() -> None:
    """``_physics_step`` 12: the analytic plant's partial without n_substeps steps once."""
    sc = scenario.load("circle", ["timing.physics_dt=0.00025", "duration=0.01"])
    assert sc.n_substeps == 4
    p = loop.build(sc, physics="analytic")
    t0 = p.plant.data.time
    p.physics_step()
    assert p.plant.data.time - t0 == pytest.approx(0.001, abs=1e-12)
