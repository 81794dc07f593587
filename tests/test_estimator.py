"""Tests of the pose EKF (eq 4.43-4.50)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.stats import chi2

from twmr_mj.estimator import CHI2_3DOF_P001, EKF, motion_jacobians, motion_model

SIG_NAMES = ("sigma_v", "sigma_w", "sigma_x", "sigma_y", "sigma_theta")
SIG = (0.05, 0.04, 0.02, 0.03, 0.025)


def _wrap(a: float) -> float:
    return math.atan2(math.sin(a), math.cos(a))


class NumpyEKF:
    """Reference implementation of the same equations with numpy matrices (not unrolled)."""

    def __init__(self, sigma_v: float, sigma_w: float, sigma_x: float, sigma_y: float,
                 sigma_theta: float, q: tuple[float, float, float], x0: np.ndarray,
                 p0: np.ndarray) -> None:
        self.sigma_u = np.diag([sigma_v**2, sigma_w**2])
        self.r = np.diag([sigma_x**2, sigma_y**2, sigma_theta**2])
        self.q0 = np.diag(q)
        self.x = np.array(x0, dtype=float)
        self.p = np.array(p0, dtype=float)

    def predict(self, v: float, w: float, dt: float) -> None:
        th = self.x[2]
        a = np.array([[1, 0, -v * math.sin(th) * dt], [0, 1, v * math.cos(th) * dt], [0, 0, 1]])
        wj = np.array([[math.cos(th) * dt, 0], [math.sin(th) * dt, 0], [0, dt]])
        self.x = self.x + np.array([v * math.cos(th) * dt, v * math.sin(th) * dt, w * dt])
        self.x[2] = _wrap(self.x[2])
        self.p = a @ self.p @ a.T + wj @ self.sigma_u @ wj.T + self.q0

    def update(self, z: np.ndarray) -> float:
        nu = np.asarray(z, dtype=float) - self.x
        nu[2] = _wrap(nu[2])
        s = self.p + self.r
        k = self.p @ np.linalg.inv(s)
        self.x = self.x + k @ nu
        self.x[2] = _wrap(self.x[2])
        g = np.eye(3) - k
        self.p = g @ self.p @ g.T + k @ self.r @ k.T
        return float(nu @ np.linalg.solve(s, nu))


# ---- model and Jacobians ---------------------------------------------------------------------
def test_jacobians_match_central_differences() -> None:
    rng = np.random.default_rng(3)
    h = 1e-6
    for _ in range(50):
        x = rng.uniform([-3, -3, -4], [3, 3, 4])
        u = rng.uniform([-1, -2], [1, 2])
        dt = float(rng.uniform(1e-3, 0.1))
        a, w = motion_jacobians(x, u, dt)
        fd_a = np.column_stack([
            (motion_model(x + h * e, u, dt) - motion_model(x - h * e, u, dt)) / (2 * h)
            for e in np.eye(3)])
        fd_w = np.column_stack([
            (motion_model(x, u + h * e, dt) - motion_model(x, u - h * e, dt)) / (2 * h)
            for e in np.eye(2)])
        np.testing.assert_allclose(a, fd_a, atol=1e-9)
        np.testing.assert_allclose(w, fd_w, atol=1e-9)
    assert w[2, 1] == pytest.approx(dt)  # eq 4.48 prints 1 here


def test_predict_follows_eq_4_44() -> None:
    ekf = EKF(*SIG, x0=(1.0, -0.5, 0.3))
    ekf.predict(0.8, -0.4, 0.01)
    np.testing.assert_allclose(ekf.state, motion_model((1.0, -0.5, 0.3), (0.8, -0.4), 0.01),
                               rtol=1e-15)


# ---- scalar implementation vs numpy reference ------------------------------------------------
@pytest.mark.parametrize("q", [(0.0, 0.0, 0.0), (1e-7, 2e-7, 3e-7)])
def test_scalar_filter_equals_numpy_reference(q: tuple[float, float, float]) -> None:
    rng = np.random.default_rng(11)
    x0 = np.array([0.3, -0.2, 3.0])
    m = rng.normal(size=(3, 3))
    p0 = 1e-3 * (m @ m.T + 0.1 * np.eye(3))  # correlated, not diagonal
    ekf = EKF(*SIG, q_x=q[0], q_y=q[1], q_theta=q[2], x0=x0, P0=p0, gate=None)
    ref = NumpyEKF(*SIG, q=q, x0=x0, p0=p0)
    for k in range(3000):
        v, w = rng.uniform(-1.5, 1.5), rng.uniform(-3, 3)
        dt = float(rng.choice([1e-3, 5e-3, 2e-2]))
        ekf.predict(v, w, dt)
        ref.predict(v, w, dt)
        if k % 3 == 0:
            z = ref.x + rng.normal(0, 0.05, 3)
            z[2] += 2 * math.pi * rng.integers(-2, 3)  # any branch
            assert ekf.update(*z)
            nis = ref.update(z)
            assert ekf.nis == pytest.approx(nis, rel=1e-10)
        np.testing.assert_allclose(ekf.state[:2], ref.x[:2], rtol=0, atol=1e-12)
        assert abs(_wrap(ekf.state[2] - ref.x[2])) < 1e-12
        np.testing.assert_allclose(ekf.covariance, ref.p, rtol=1e-12,
                                   atol=1e-12 * np.abs(ref.p).max())


def test_covariance_stays_symmetric_positive_definite() -> None:
    """A long run with random inputs, rates and dropouts, including a near-exact sensor."""
    rng = np.random.default_rng(5)
    for sig_meas in (0.02, 1e-7):
        ekf = EKF(0.05, 0.05, sig_meas, sig_meas, sig_meas, q_x=1e-12, gate=None)
        for _ in range(20000):
            ekf.predict(rng.uniform(-2, 2), rng.uniform(-4, 4), float(rng.uniform(1e-4, 0.05)))
            if rng.random() < 0.3:
                x, y, th = ekf.state
                ekf.update(*(np.array([x, y, th]) + rng.normal(0, 3 * sig_meas, 3)))
            p = ekf.covariance
            assert np.array_equal(p, p.T)
        eig = np.linalg.eigvalsh(p)
        assert eig.min() > 0, eig
        assert np.all(np.isfinite(p))


def test_state_covariance_accessors_and_counters() -> None:
    p0 = np.diag([1e-2, 2e-2, 3e-2])
    ekf = EKF(*SIG, x0=(1.0, 2.0, 7.0), P0=p0)
    assert ekf.state == pytest.approx((1.0, 2.0, 7.0 - 2 * math.pi))
    np.testing.assert_array_equal(ekf.covariance, p0)
    ekf.covariance[0, 0] = 99.0  # a copy
    assert ekf.covariance[0, 0] == 1e-2
    assert math.isnan(ekf.nis)
    assert (ekf.n_predict, ekf.n_updates, ekf.n_rejected, ekf.n_predict_only) == (0, 0, 0, 0)
    default = EKF(*SIG)
    np.testing.assert_allclose(np.diag(default.covariance), [0.02**2, 0.03**2, 0.025**2])


# ---- consistency -----------------------------------------------------------------------------
NEES_SIG = (0.2, 0.2, 0.02, 0.03, 0.025)  # odometry noise large enough to matter between fixes
NEES_Q = (1e-7, 1e-7, 1e-7)


def _nees_runs(n_runs: int, told_scale: float = 1.0, steps: int = 400, dt: float = 0.01,
               every: int = 10) -> np.ndarray:
    """NEES per run and step.

    Truth: the discrete model of eq 4.44 driven by inputs that differ from the filter's
    odometry by white noise of covariance diag(sigma_v^2, sigma_w^2), plus state noise
    diag(q); measurements with covariance R, every ``every`` steps; initial error ~ N(0, P0).
    The filter is told every standard deviation (odometry, state noise, measurement, P0)
    multiplied by ``told_scale`` (1 = matched).
    """
    sv, sw, sx, sy, sth = NEES_SIG
    p0 = np.diag([sx**2, sy**2, sth**2])
    c = told_scale
    nees = np.empty((n_runs, steps))
    for run in range(n_runs):
        rng = np.random.default_rng(1000 + run)
        truth = np.array([0.0, 0.0, 0.2]) + rng.multivariate_normal(np.zeros(3), p0)
        ekf = EKF(sv * c, sw * c, sx * c, sy * c, sth * c, q_x=NEES_Q[0] * c**2,
                  q_y=NEES_Q[1] * c**2, q_theta=NEES_Q[2] * c**2, x0=(0.0, 0.0, 0.2),
                  P0=p0 * c**2, gate=None)
        n_u = rng.normal(size=(steps, 2)) * [sv, sw]
        n_q = rng.normal(size=(steps, 3)) * np.sqrt(NEES_Q)
        n_z = rng.normal(size=(steps, 3)) * [sx, sy, sth]
        for k in range(steps):
            t = k * dt
            v, w = 0.6 + 0.3 * math.sin(t), 0.8 * math.cos(0.5 * t)
            truth = motion_model(truth, (v + n_u[k, 0], w + n_u[k, 1]), dt) + n_q[k]
            ekf.predict(v, w, dt)
            if k % every == every - 1:
                assert ekf.update(*(truth + n_z[k]))
            x, y, th = ekf.state
            err = np.array([truth[0] - x, truth[1] - y, _wrap(truth[2] - th)])
            nees[run, k] = err @ np.linalg.solve(ekf.covariance, err)
    return nees


def _fraction_inside(nees: np.ndarray) -> tuple[float, float, float, float]:
    n_runs = nees.shape[0]
    anees = nees.mean(axis=0)  # N * ANEES ~ chi2(3 N) for a consistent filter
    lo, hi = chi2.ppf([0.025, 0.975], 3 * n_runs) / n_runs
    return float(np.mean((anees >= lo) & (anees <= hi))), float(anees.mean()), lo, hi


def test_nees_inside_95_percent_chi_square_bounds() -> None:
    inside, mean, lo, hi = _fraction_inside(_nees_runs(50))
    assert inside > 0.9, (inside, lo, hi)
    assert lo < mean < hi


@pytest.mark.parametrize("told_scale", [0.5, 2.0], ids=["overconfident", "underconfident"])
def test_nees_detects_an_inconsistent_filter(told_scale: float) -> None:
    """The consistency test can fail: a filter told half or twice the true noise levels."""
    inside, mean, lo, hi = _fraction_inside(_nees_runs(50, told_scale, steps=200))
    assert inside < 0.2, (inside, mean)
    assert not lo < mean < hi


# ---- gate, dropouts, wrapping ----------------------------------------------------------------
def test_gate_rejects_gross_outlier_and_counts_it() -> None:
    ekf = EKF(*SIG, x0=(1.0, 1.0, 0.0))
    ekf.predict(0.5, 0.1, 0.01)
    state, p = ekf.state, ekf.covariance
    x, y, th = state
    assert ekf.update(x + 1.0, y - 0.5, th) is False  # 1 m off with sigma = 2 cm
    assert ekf.n_rejected == 1 and ekf.n_updates == 0
    assert ekf.nis > CHI2_3DOF_P001
    assert ekf.state == state
    np.testing.assert_array_equal(ekf.covariance, p)
    assert ekf.update(x + 0.01, y - 0.01, th + 0.01) is True
    assert ekf.n_rejected == 1 and ekf.n_updates == 1
    assert ekf.nis < CHI2_3DOF_P001
    ungated = EKF(*SIG, x0=(1.0, 1.0, 0.0), gate=None)
    assert ungated.update(2.0, 0.5, 0.0) is True
    with pytest.raises(ValueError, match="gate"):
        EKF(*SIG, gate=-1.0)
    assert CHI2_3DOF_P001 == pytest.approx(chi2.ppf(0.999, 3), rel=1e-12)


def test_dropouts_leave_the_filter_predicting_and_are_counted() -> None:
    ekf = EKF(*SIG, x0=(0.0, 0.0, 0.0))
    dead_reckoning = np.zeros(3)
    traces = []
    for k in range(100):
        ekf.predict(0.5, 0.2, 0.01)
        dead_reckoning = motion_model(dead_reckoning, (0.5, 0.2), 0.01)
        if k < 20:
            x, y, th = ekf.state
            ekf.update(x, y, th)
            dead_reckoning = np.array(ekf.state)
        else:  # a 80-step dropout
            traces.append(np.trace(ekf.covariance))
            np.testing.assert_allclose(ekf.state, dead_reckoning, atol=1e-14)
    assert ekf.n_predict == 100 and ekf.n_updates == 20
    assert ekf.n_predict_only == 80
    assert np.all(np.diff(traces) > 0)  # uncertainty grows while no measurement arrives
    x, y, th = ekf.state
    ekf.update(x, y, th)
    assert ekf.n_predict_only == 79  # the last prediction got its measurement after all
    ekf.predict(0.5, 0.2, 0.01)
    ekf.predict(0.5, 0.2, 0.01)
    assert ekf.n_predict_only == 81  # two more without one


def test_slow_sensor_rate() -> None:
    """Measurements every 10th step: 9 of 10 steps are prediction only."""
    ekf = EKF(*SIG)
    for k in range(1000):
        ekf.predict(0.3, 0.0, 0.001)
        if k % 10 == 9:
            ekf.update(*ekf.state)
    assert (ekf.n_updates, ekf.n_predict_only) == (100, 900)


def test_theta_innovation_is_wrapped() -> None:
    ekf = EKF(*SIG, x0=(0.0, 0.0, math.pi - 0.01), gate=CHI2_3DOF_P001)
    assert ekf.update(0.0, 0.0, -math.pi + 0.01)  # 0.02 rad away across the branch cut
    th = ekf.state[2]
    assert -math.pi < th <= math.pi
    assert abs(_wrap(th - math.pi)) < 0.01  # moved towards the measurement, not by -2 pi
    assert ekf.nis < 1.0


@pytest.mark.parametrize("name", SIG_NAMES)
@pytest.mark.parametrize("bad", [-1.0, math.nan, math.inf])
def test_noise_parameters_are_validated(name: str, bad: float) -> None:
    args = list(SIG)
    args[SIG_NAMES.index(name)] = bad
    with pytest.raises(ValueError, match=name):
        EKF(*args)


def test_p0_is_validated() -> None:
    with pytest.raises(ValueError, match="positive definite"):
        EKF(*SIG, P0=np.diag([1.0, 1.0, -1.0]))
    with pytest.raises(ValueError, match="symmetric"):
        EKF(*SIG, P0=[[1.0, 0.5, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
    with pytest.raises(ValueError, match="x0"):
        EKF(*SIG, x0=(0.0, 0.0))


# ---- re-acquisition after track loss ---------------------------------------------------------
def test_reacquire_restarts_from_the_measurement_after_n_consecutive_rejections() -> None:
    """A jump of 0.3 m (a shove the odometry did not see): with reacquire_after = 4 the first
    three measurements are rejected, the fourth restarts the filter at z with P = R; without
    it every measurement is rejected for ever."""
    z = (1.3, 0.2, 0.1)
    lit = EKF(*SIG, x0=(1.0, 0.2, 0.1))
    rec = EKF(*SIG, x0=(1.0, 0.2, 0.1), reacquire_after=4)
    for i in range(4):
        for f in (lit, rec):
            f.predict(0.0, 0.0, 0.01)
        assert lit.update(*z) is False
        assert rec.update(*z) is (i == 3)
    assert lit.n_rejected == 4 and lit.state == pytest.approx((1.0, 0.2, 0.1))
    assert rec.n_reacquired == 1 and rec.n_rejected == 4 and rec.n_updates == 0
    assert rec.state == z
    assert np.array_equal(rec.covariance, np.diag(np.square(SIG[2:])))
    # back on track: the next measurement is gated normally again and fused
    rec.predict(0.0, 0.0, 0.01)
    assert rec.update(1.3005, 0.2, 0.1) is True


def test_reacquire_counts_only_consecutive_rejections() -> None:
    """Isolated outliers (rejected) between good measurements never add up to a restart."""
    ekf = EKF(*SIG, x0=(0.0, 0.0, 0.0), reacquire_after=2)
    for _ in range(20):
        ekf.predict(0.0, 0.0, 0.01)
        assert ekf.update(5.0, 5.0, 0.0) is False  # an outlier
        ekf.predict(0.0, 0.0, 0.01)
        assert ekf.update(0.0, 0.0, 0.0) is True
    assert ekf.n_reacquired == 0 and ekf.n_rejected == 20
    with pytest.raises(ValueError, match="reacquire_after"):
        EKF(*SIG, reacquire_after=-1)
    with pytest.raises(ValueError, match="reacquire_after"):
        EKF(*SIG, reacquire_after=2.5)  # type: ignore[arg-type]
