"""Fast tests of ``loop.py``'s measurement streams, plug-in paths and fused estimator (the
mutation tests of ``loop.py``, tests/README.md). This folder is in mutmut's test selection as a
folder: mutmut drops every verdict of the functions an *edited* test file reaches (for
``loop.py``'s tests that is the whole control loop), so the tests for the survivors of a full
run go into new files here, which mutmut picks up without a change of its configuration."""

from __future__ import annotations

import math

import numpy as np
import pytest

from twmr_mj import loop, scenario
from twmr_mj.params import RobotParams


def test_pose_of_is_the_free_joints_yaw() -> None:
    th = 0.7
    q = [9.0, 1.0, 2.0, 0.3, math.cos(th / 2), 0.0, 0.0, math.sin(th / 2)]
    assert loop._pose_of(q, 1) == pytest.approx((1.0, 2.0, th), abs=1e-12)


def _noisy(extra: list[str] | None = None) -> scenario.Scenario:
    return scenario.load("circle", ["sensors.pose_noise_std=[0.01, 0.02, 0.03]", "seed=11",
                                    "sensors.encoder_noise_std=0.05",
                                    "faults.outlier_probability=0.3", "faults.outlier_size=0.4",
                                    "faults.dropout_probability=0.2", "faults.dropout_start=0.5",
                                    "faults.dropout_end=0.7", *(extra or [])])


def test_take_gives_what_next_gives_across_blocks() -> None:
    """``MeasurementStream.take`` (the batch engine's) against ``next`` one at a time, in
    pieces that cross the 1000-row blocks."""
    a, b = loop.MeasurementStream(_noisy(), 2), loop.MeasurementStream(_noisy(), 2)
    rows = [a.next() for _ in range(2600)]
    got = [b.take(n) for n in (1, 998, 3, 1200, 398)]
    noise = np.concatenate([g[0] for g in got])
    lost = np.concatenate([g[1] for g in got])
    hit = np.concatenate([g[2] for g in got])
    assert noise.shape == (2600, 3) and lost.dtype == bool and hit.dtype == bool
    assert lost.tolist() == [r is None for r in rows]
    assert 100 < lost.sum() < 1500 and hit.any()
    for i, r in enumerate(rows):
        if r is not None:
            assert tuple(noise[i]) == r[:3] and hit[i] == bool(r[3])
    assert b._i == a._i == 2600
    assert a.next() == b.next()  # and both go on alike


def test_encoder_block_gives_what_encoder_noise_gives() -> None:
    a, b = loop.MeasurementStream(_noisy(), 10), loop.MeasurementStream(_noisy(), 10)
    one = np.array([a.encoder_noise(k) for k in range(2500)])
    blocks = np.concatenate([b.encoder_block(0, 700), b.encoder_block(700, 1800)])
    np.testing.assert_array_equal(blocks, one)
    assert one.shape == (2500, 2)
    assert np.std(one) == pytest.approx(0.05, rel=0.05) and abs(np.mean(one)) < 0.005
    assert not np.array_equal(one[:1000], one[1000:2000])  # a new block, new draws


def test_the_streams_are_the_seeds_and_independent_of_the_faults() -> None:
    plain = loop.MeasurementStream(scenario.load("circle", [
        "sensors.pose_noise_std=[0.01, 0.02, 0.03]", "seed=11",
        "sensors.encoder_noise_std=0.05"]), 2)
    faulty = loop.MeasurementStream(_noisy(), 2)
    other = loop.MeasurementStream(_noisy(["seed=12"]), 2)
    n = np.array([plain.next() for _ in range(3000)])[:, :3]  # type: ignore[index]
    assert np.std(n, axis=0) == pytest.approx([0.01, 0.02, 0.03], rel=0.06)
    f = faulty.take(3000)[0]
    o = other.take(3000)[0]
    hit = np.hypot(*(f[:, :2] - n[:, :2]).T) > 1e-12
    np.testing.assert_array_equal(f[~hit, :], n[~hit, :])  # outliers only add to the noise
    np.testing.assert_array_equal(f[:, 2], n[:, 2])
    assert not np.array_equal(o, f)
    e1, e2 = plain.encoder_noise(0), faulty.encoder_noise(0)
    assert e1 == e2 and e1 != other.encoder_noise(0)


class Outer:
    """A plug-in with its own outer loop and no sliding surfaces."""

    def __init__(self, dt: float, model: object = None, gain: float = 1.0) -> None:
        self.dt, self.model, self.gain = dt, model, gain
        self.seen: list[tuple[float, ...]] = []

    def command(self, *args: float) -> tuple[float, float, float, float]:
        return self.gain, 2.0, 3.0, 4.0

    def torque(self, *args: float) -> tuple[float, float]:
        self.seen.append(args)
        return 0.0, 0.0

    def notify_saturation(self, saturated: bool) -> None:
        pass


def test_a_plug_ins_outer_loop_and_gains_are_used() -> None:
    sc = scenario.load("circle", [f"controller={__name__}:Outer", "gains.Outer.gain=2.5",
                                  "timing.control_dt=0.002", "duration=0.01"])
    command, inner = loop.make_controllers(sc, RobotParams(m=12.0))
    assert command(*range(12)) == (2.5, 2.0, 3.0, 4.0, 0.0, 0.0, 0.0)
    own = inner._inner  # type: ignore[attr-defined]
    assert isinstance(own, Outer) and own.dt == 0.002 and own.model == RobotParams(m=12.0)
    assert (inner.s1, inner.s2, inner.u1, inner.u2) == (0.0, 0.0, 0.0, 0.0)
    assert inner.torque == own.torque and inner.notify_saturation == own.notify_saturation
    p = loop.build(sc)
    loop.steps(p)
    seen = p.inner._inner.seen  # type: ignore[attr-defined]
    assert len(seen) == 5 and all(s[:4] == (2.5, 2.0, 3.0, 4.0) for s in seen)


class _OnboardSink:
    """A recorder that is shown the onboard sensors and checks the frames' estimate is the
    fused EKF's."""

    rate = None

    def __init__(self) -> None:
        self.onboard: object = None
        self.n = 0
        self.estimate: list[tuple[float, float, float]] = []

    def open(self, sc: object, plant: object) -> None:
        pass

    def attach_onboard(self, onboard: object) -> None:
        self.onboard = onboard

    def write(self, f: tuple[float, ...]) -> None:
        F = loop.FRAME_INDEX
        if self.estimate:  # (watched)
            assert f[F["x_hat"]:F["theta_hat"] + 1] == self.estimate[-1]
        assert f[F["p_xx"]:F["p_thth"] + 1] == \
            self.onboard.ekf.covariance_terms()  # type: ignore[attr-defined]
        self.n += 1

    def close(self, result: object) -> None:
        pass


def test_the_fused_estimator_runs_on_the_robots_own_sensors_in_the_arena() -> None:
    from twmr_mj.localisation.onboard import Onboard

    sc = scenario.load("arena_circle", ["duration=0.03"])
    p = loop.build(sc)
    assert isinstance(p.onboard, Onboard)
    plain = loop.build(scenario.load("circle", ["duration=0.03"]))
    assert p.plant.model.ngeom > plain.plant.model.ngeom  # the arena's walls
    assert plain.onboard is None
    sink = _OnboardSink()
    r = loop.run(sc, recorders=[sink])
    assert isinstance(sink.onboard, Onboard) and sink.n == 30
    # the frames' estimate is what the onboard step gave (a pipeline of its own, watched)
    sink2 = _OnboardSink()
    p2 = loop.build(sc, recorders=[sink2])
    sink2.onboard = p2.onboard
    step = p2.onboard.step

    def watched(*a: float) -> tuple[float, float, float]:
        sink2.estimate.append(step(*a))
        return sink2.estimate[-1]

    p2.onboard.step = watched
    loop.finish(p2, loop.steps(p2))
    assert sink2.n == 30 and len(sink2.estimate) == 30
    for key, val in sink.onboard.counts().items():  # type: ignore[attr-defined]
        assert r.counts[key] == val
    with pytest.raises(ValueError, match="estimator 'fused' needs the MuJoCo plant"):
        loop.build(scenario.load("arena_circle", ["duration=0.03"]), physics="analytic")
