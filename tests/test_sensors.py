"""The robot's sensors (twmr_mj.sensors, issue 16): rates, encoder quantisation, the IMU's
noise model and the lidar's noise, range limits and dropouts, against closed forms and
sample statistics."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest
from scipy import stats

from twmr_mj.params import RobotParams
from twmr_mj.plant import MODEL_DIR, Plant
from twmr_mj.sensors import SensorError, every
from twmr_mj.sensors.encoder import EncoderSpec, QuantisedEncoders
from twmr_mj.sensors.imu import Imu, ImuSpec
from twmr_mj.sensors.lidar import Lidar, LidarSpec


def test_every_is_a_whole_number_of_control_steps() -> None:
    assert every(200.0, 0.001, "r") == 5
    assert every(10.0, 0.001, "r") == 100
    assert every(1000.0, 0.001, "r") == 1
    for bad in (400.0, 3000.0, 0.0, -1.0, math.nan):
        with pytest.raises(SensorError, match="r ="):
            every(bad, 0.001, "r")


def test_encoder_counts_are_the_floor_of_the_angle() -> None:
    spec = EncoderSpec()
    assert spec.counts_per_rev == 4000  # 500 lines x 4 edges x gear 2
    assert spec.rad_per_count == pytest.approx(2 * math.pi / 4000)
    enc = QuantisedEncoders(spec, (0.3, -0.2))
    rng = np.random.default_rng(1)
    for phi_r, phi_l in rng.uniform(-50, 50, (200, 2)):
        cr, cl = enc.counts(phi_r, phi_l)
        for c, phi, phi0 in ((cr, phi_r, 0.3), (cl, phi_l, -0.2)):
            assert isinstance(c, int)
            err = (phi - phi0) - c * spec.rad_per_count
            assert 0.0 <= err < spec.rad_per_count
    with pytest.raises(SensorError, match="lines"):
        EncoderSpec(lines=0)
    with pytest.raises(SensorError, match="gear_ratio"):
        EncoderSpec(gear_ratio=-1.0)


def test_gyro_white_noise_and_bias_walk_have_their_stated_variance() -> None:
    """Sample std of the white part = N_g sqrt(f_s); the bias after n samples has variance
    b0^2 + n B_g^2 / f_s (chi-square tests over many independent IMUs)."""
    spec = ImuSpec(gyro_bias_walk=0.0)
    rng = np.random.default_rng(2)
    imu = Imu(spec, rng)
    g = np.array([imu.read(np.zeros(3))[0] for _ in range(4000)]) - imu.bias
    assert np.std(g) == pytest.approx(spec.gyro_white_std, rel=0.03)
    assert spec.gyro_white_std == pytest.approx(0.014 * math.pi / 180 * math.sqrt(200))
    spec = ImuSpec(gyro_bias_walk=1e-3, gyro_bias_std=1e-3, rate=100.0)
    n, runs = 400, 300
    ends = []
    for run in range(runs):
        imu = Imu(spec, np.random.default_rng(100 + run))
        for _ in range(n):
            imu.read(np.zeros(3))
        ends.append(imu.bias)
    var = spec.gyro_bias_std ** 2 + n * spec.gyro_bias_walk ** 2 / spec.rate
    ss = float(np.sum(np.square(ends)) / var)  # chi-square with 3 runs dof
    lo, hi = stats.chi2.ppf([0.001, 0.999], 3 * runs)
    assert lo < ss < hi, (ss, lo, hi)


def test_the_imu_is_seeded() -> None:
    a = Imu(ImuSpec(), np.random.default_rng(7))
    b = Imu(ImuSpec(), np.random.default_rng(7))
    for _ in range(600):  # past one block of draws
        ga, fa = a.read(np.ones(3), np.zeros(3))
        gb, fb = b.read(np.ones(3), np.zeros(3))
        assert np.array_equal(ga, gb) and fa is not None and fb is not None
        assert np.array_equal(fa, fb)


def test_imu_reads_mujocos_gyro_and_accelerometer() -> None:
    """In the arena model the gyro's z is the chassis yaw rate and the accelerometer reads +g
    on z at rest (one physics step late: sensors are evaluated before the integration)."""
    plant = Plant(RobotParams(), MODEL_DIR / "arena.xml")
    plant.set_voltage(6.0, -6.0)  # spin in place
    mujoco.mj_step(plant.model, plant.data, 400)
    wz = plant.world_velocity()[2]
    gyro = plant.data.sensor("yaw_rate").data
    assert gyro[2] == pytest.approx(wz, rel=1e-2)
    assert abs(wz) > 0.1
    plant.reset()
    mujoco.mj_step(plant.model, plant.data, 300)
    acc = plant.data.sensor("imu_accel").data
    np.testing.assert_allclose(acc, [0.0, 0.0, 9.81], atol=1e-2)


def test_lidar_noise_range_limits_and_dropouts() -> None:
    plant = Plant(RobotParams(), MODEL_DIR / "arena.xml")
    plant.reset(1.0, 0.0, 0.3)
    spec = LidarSpec(dropout_probability=0.1)
    lidar = Lidar(spec, plant.model)
    true = lidar.true_ranges(plant.data)
    rng = np.random.default_rng(3)
    scans = np.array([lidar.scan(plant.data, rng) for _ in range(200)])
    hit = true > 0
    assert (true[hit] <= spec.max_range).all() and not hit.all()  # some rays out of range
    assert np.isnan(scans[:, ~hit]).all()
    lost = np.isnan(scans[:, hit]).mean()
    assert lost == pytest.approx(0.1, abs=0.01)
    rel = (scans[:, hit] - true[hit]) / true[hit]
    assert np.nanstd(rel) == pytest.approx(spec.range_noise, rel=0.03)
    assert abs(np.nanmean(rel)) < 3 * spec.range_noise / math.sqrt(np.isfinite(rel).sum())
    short = Lidar(LidarSpec(min_range=5.0), plant.model)
    s = short.scan(plant.data, rng)
    assert np.isnan(s[(true > 0) & (true < 5.0)]).all()


@pytest.mark.parametrize("kw, match", [({"rays": 0}, "rays"), ({"max_range": 0.0}, "max_range"),
                                       ({"min_range": 20.0}, "min_range"),
                                       ({"dropout_probability": 1.0}, "dropout"),
                                       ({"range_noise": -0.1}, "range_noise")])
def test_bad_lidar_specs_say_which(kw: dict[str, float], match: str) -> None:
    with pytest.raises(SensorError, match=match):
        LidarSpec(**kw)  # type: ignore[arg-type]
