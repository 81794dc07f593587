"""The fused encoder + gyro + lidar EKF (twmr_mj.localisation.fused, issue 16): against an
independent numpy implementation, consistency (NEES over seeds inside its chi-square bounds,
and a negative control that must fail), the outlier gate, slip detection and the recovery
from a lost track."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.stats import chi2

from twmr_mj.localisation.arena_map import load_map
from twmr_mj.localisation.fused import CHI2_1DOF_P001, FusedConfig, FusedEKF

ARENA = load_map()
ALPHAS = tuple((2 * math.pi * np.arange(90) / 90).tolist())
RPC = 1e-7  # a fine encoder for the synthetic runs: quantisation negligible (rad per count)


def _cfg(**kw: float) -> FusedConfig:
    base = dict(wheel_radius=0.075, half_track=0.2, rad_per_count=RPC, imu_dt=0.01,
                gyro_white_std=3e-3, gyro_walk_std=2e-4, gyro_bias_std=5e-3, alphas=ALPHAS,
                mount=(0.1, 0.0), min_range=0.15, max_range=12.0, range_noise=0.01,
                k_dist=1e-4, k_lat=2e-5, range_floor=0.01, beam_stride=3, slip_window=20,
                slip_threshold=0.1)
    base.update(kw)
    return FusedConfig(**base)  # type: ignore[arg-type]


def _wrap(a: float) -> float:
    return math.atan2(math.sin(a), math.cos(a))


# ---- the numpy reference ---------------------------------------------------------------------
class Reference:
    """The same filter written another way: F and G by central differences of the motion
    function, the scan fused one beam at a time (sequential scalar updates with the prior's
    linearisation, equal to the batch update), the covariance in the simple form."""

    def __init__(self, cfg: FusedConfig, x0: np.ndarray, p0: np.ndarray) -> None:
        self.c = cfg
        self.x = x0.astype(float).copy()
        self.p = p0.astype(float).copy()

    def _f(self, s: np.ndarray, ds: float, g: float) -> np.ndarray:
        dt = self.c.imu_dt
        om = g - s[3]
        tm = s[2] + 0.5 * om * dt
        return np.array([s[0] + ds * math.cos(tm), s[1] + ds * math.sin(tm), s[2] + om * dt,
                         s[3]])

    def predict(self, dcr: int, dcl: int, g: float) -> None:
        c, h = self.c, 1e-6
        ds = 0.5 * c.wheel_radius * (dcr + dcl) * c.rad_per_count
        f = np.column_stack([(self._f(self.x + h * e, ds, g) - self._f(self.x - h * e, ds, g))
                             / (2 * h) for e in np.eye(4)])
        gu = np.column_stack([(self._f(self.x, ds + h, g) - self._f(self.x, ds - h, g)) / (2 * h),
                              (self._f(self.x, ds, g + h) - self._f(self.x, ds, g - h)) / (2 * h)])
        tm = self.x[2] + 0.5 * (g - self.x[3]) * c.imu_dt
        q = c.wheel_radius * c.rad_per_count
        var_ds = q * q / 24 + c.k_dist * abs(ds)
        lat = np.array([-math.sin(tm), math.cos(tm), 0, 0])
        self.x = self._f(self.x, ds, g)
        self.x[2] = _wrap(self.x[2])
        self.p = (f @ self.p @ f.T + gu @ np.diag([var_ds, c.gyro_white_std ** 2]) @ gu.T
                  + c.k_lat * abs(ds) * np.outer(lat, lat)
                  + np.diag([0, 0, 0, c.gyro_walk_std ** 2]))

    def correct(self, ranges: np.ndarray) -> bool:
        c = self.c
        idx = np.arange(0, len(c.alphas), c.beam_stride)
        z = ranges[idx]
        al = np.asarray(c.alphas)[idx]
        h, jac = ARENA.expected(tuple(self.x[:3]), c.mount, al, c.max_range)
        x0, p = self.x.copy(), self.p.copy()
        rows = []
        for i in range(len(idx)):
            if not (np.isfinite(z[i]) and np.isfinite(h[i]) and h[i] >= c.min_range):
                continue
            hi = np.append(jac[i], 0.0)
            var = (c.range_noise * h[i]) ** 2 + c.range_floor ** 2
            if (z[i] - h[i]) ** 2 / (hi @ p @ hi + var) <= c.beam_gate:
                rows.append((z[i] - h[i], hi, var))
        n_valid = sum(1 for i in range(len(idx)) if np.isfinite(z[i]) and np.isfinite(h[i])
                      and h[i] >= c.min_range)
        if len(rows) < c.min_beams or len(rows) < c.min_accept * max(1, n_valid):
            return False
        x = x0.copy()
        for nu0, hi, var in rows:
            nu = nu0 - hi @ (x - x0)
            s = hi @ p @ hi + var
            k = p @ hi / s
            x = x + k * nu
            p = p - np.outer(k, hi @ p)
        x[2] = _wrap(x[2])
        self.x, self.p = x, p
        return True


# ---- a synthetic world: the truth moves as the filter's model says, with its noises ----------
def _world(seed: int, steps: int, told: float = 1.0, scan_every: int = 10,
           cfg: FusedConfig | None = None, kidnap_at: int = -1,
           ) -> tuple[np.ndarray, FusedEKF, list[np.ndarray]]:
    """Run the filter against a truth drawn from its own model; ``told`` scales every noise
    std the filter is told (1 = matched). Returns (NEES after each scan, filter, errors)."""
    rng = np.random.default_rng(seed)
    c = cfg or _cfg()
    told_cfg = _cfg(gyro_white_std=c.gyro_white_std * told, gyro_walk_std=c.gyro_walk_std * told,
                    gyro_bias_std=c.gyro_bias_std * told, k_dist=c.k_dist * told ** 2,
                    k_lat=c.k_lat * told ** 2, range_noise=c.range_noise * told,
                    range_floor=c.range_floor * told, reacquire_after=c.reacquire_after)
    p0 = np.diag([0.02 ** 2, 0.02 ** 2, 0.01 ** 2, c.gyro_bias_std ** 2])
    truth = np.array([1.0, 0.5, 0.3, 0.0]) + rng.multivariate_normal(np.zeros(4), p0)
    ekf = FusedEKF(told_cfg, ARENA, (1.0, 0.5, 0.3), p0 * told ** 2)
    dt = c.imu_dt
    nees, errs = [], []
    for k in range(steps):
        t = k * dt
        v, w = 0.5, 0.5 * math.cos(0.2 * t)
        ds_odo = v * dt
        e_s = rng.normal() * math.sqrt(c.k_dist * abs(ds_odo))
        e_l = rng.normal() * math.sqrt(c.k_lat * abs(ds_odo))
        tm = truth[2] + 0.5 * w * dt
        truth[0] += (ds_odo + e_s) * math.cos(tm) - e_l * math.sin(tm)
        truth[1] += (ds_odo + e_s) * math.sin(tm) + e_l * math.cos(tm)
        truth[2] += w * dt
        gyro = w + truth[3] + rng.normal() * c.gyro_white_std
        truth[3] += rng.normal() * c.gyro_walk_std
        dphi = ds_odo / c.wheel_radius  # both wheels alike: the yaw is the gyro's
        dphi_r = dphi + w * dt * c.half_track / c.wheel_radius
        dphi_l = dphi - w * dt * c.half_track / c.wheel_radius
        ekf.predict(round(dphi_r / RPC), round(dphi_l / RPC), gyro)
        if k == kidnap_at:
            truth[0] += 0.5
            truth[1] -= 0.3
        if k % scan_every == scan_every - 1:
            h, _ = ARENA.expected(tuple(truth[:3]), c.mount, np.asarray(c.alphas), c.max_range)
            hf = np.where(np.isfinite(h), h, np.nan)
            z = hf + rng.standard_normal(h.size) * np.sqrt((c.range_noise * hf) ** 2
                                                           + c.range_floor ** 2)
            ekf.correct(z)
            err = truth - ekf.x
            err[2] = _wrap(err[2])
            nees.append(float(err @ np.linalg.solve(ekf.P, err)))
            errs.append(err)
    return np.array(nees), ekf, errs


def test_filter_equals_the_numpy_reference() -> None:
    cfg = _cfg(slip_threshold=1e9)  # the random counts turn; the slip detector is tested apart
    rng = np.random.default_rng(4)
    x0 = np.array([1.0, 0.5, 0.3, 0.0])
    p0 = np.diag([1e-3, 1e-3, 1e-3, 1e-5])
    ekf = FusedEKF(cfg, ARENA, (1.0, 0.5, 0.3), p0)
    ref = Reference(cfg, x0, p0)
    truth = np.array([1.02, 0.48, 0.31])
    accepted = 0
    for k in range(300):
        dcr, dcl = (int(v) for v in rng.integers(40000, 80000, 2))
        g = float(rng.normal(0.2, 0.05))
        ekf.predict(dcr, dcl, g)
        ref.predict(dcr, dcl, g)
        if k % 10 == 9:
            truth = ekf.x[:3] + rng.normal(0, [0.01, 0.01, 0.005])
            h, _ = ARENA.expected(tuple(truth), cfg.mount, np.asarray(cfg.alphas), 12.0)
            z = h + rng.normal(0, 0.01, h.size)
            z[rng.random(h.size) < 0.1] += 1.0  # outliers for the gate
            ranges = np.where(np.isfinite(h), z, np.nan)
            a, b = ekf.correct(ranges), ref.correct(ranges)
            assert a == b
            accepted += a
        np.testing.assert_allclose(ekf.x, ref.x, atol=1e-9)
        np.testing.assert_allclose(ekf.P, ref.p, rtol=1e-6, atol=1e-13)
    assert accepted >= 25
    assert ekf.n_beams_gated > 0


def _anees(told: float, runs: int = 30, steps: int = 1500) -> tuple[float, float, float, float]:
    nees = np.array([_world(500 + r, steps, told)[0] for r in range(runs)])
    anees = nees.mean(axis=0)  # runs * ANEES ~ chi2(4 runs) for a consistent filter
    lo, hi = chi2.ppf([0.025, 0.975], 4 * runs) / runs
    return float(np.mean((anees >= lo) & (anees <= hi))), float(anees.mean()), lo, hi


def test_nees_inside_its_chi_square_bounds() -> None:
    """30 seeds x 15 s (150 scans each): the average NEES of the 4-state filter after each
    scan inside the two-sided 95 % bounds of chi2(4 N) / N most of the time, its mean too."""
    inside, mean, lo, hi = _anees(1.0)
    assert inside > 0.85, (inside, mean, lo, hi)
    assert lo < mean < hi, (mean, lo, hi)


def test_nees_fails_for_an_overconfident_filter() -> None:
    """Negative control: told 0.4 x every noise std, the same test must fail."""
    inside, mean, _, hi = _anees(0.4, steps=600)
    assert inside < 0.3, (inside, mean)
    assert mean > hi


def test_slip_is_flagged_when_odometry_and_gyro_disagree() -> None:
    cfg = _cfg(slip_window=10, slip_threshold=0.1)
    ekf = FusedEKF(cfg, ARENA, (1.0, 0.5, 0.0))
    per = round(0.5 * 0.01 / 0.075 / RPC)  # 0.5 m/s straight ahead, both wheels
    for _ in range(100):
        ekf.predict(per, per, 0.0)  # agree: no slip
    assert ekf.slip_samples == 0 and not ekf.slip
    turn = round(0.3 * 0.01 * 0.2 / 0.075 / RPC)  # odometry says 0.3 rad/s, gyro says 0
    p_before = ekf.P[0, 0]
    for _ in range(50):
        ekf.predict(per + turn, per - turn, 0.0)
    assert ekf.slip and ekf.slip_events == 1
    # the window's mean gap is 0.3 j / 10 after j such samples: past 0.1 from j = 4 on
    assert ekf.slip_samples == 50 - 4 + 1
    assert ekf.P[0, 0] - p_before > 50 * cfg.k_dist * 0.005 * 10  # odometry trusted less
    for _ in range(30):
        ekf.predict(per, per, 0.0)
    assert not ekf.slip and ekf.slip_events == 1
    assert ekf.slip_samples == 47 + 6  # 0.3 (10 - m) / 10 > 0.1 for m = 1 .. 6 agreeing ones


def test_a_lost_track_is_recovered_by_reinitialisation() -> None:
    """The truth jumps 0.58 m (a kidnap) at 5 s: the gated scans are rejected, after
    reacquire_after of them the filter re-initialises from the scan and tracks again."""
    cfg = _cfg(reacquire_after=3)
    _, ekf, errs = _world(9, 1500, cfg=cfg, kidnap_at=500)
    assert ekf.n_reinit == 1
    assert ekf.n_rejected_scans >= 3
    pos = [math.hypot(e[0], e[1]) for e in errs]
    assert max(pos[40:49]) < 0.05  # before the kidnap
    assert min(pos[50:52]) > 0.4  # lost
    assert max(pos[60:]) < 0.05  # found again


def test_without_recovery_the_track_stays_lost() -> None:
    """The control: the same kidnap with reacquire_after = 0 never recovers."""
    _, ekf, errs = _world(9, 1500, cfg=_cfg(reacquire_after=0), kidnap_at=500)
    assert ekf.n_reinit == 0
    assert min(math.hypot(e[0], e[1]) for e in errs[60:]) > 0.3


def test_gate_constant() -> None:
    assert CHI2_1DOF_P001 == pytest.approx(chi2.ppf(0.999, 1), rel=1e-12)


def test_the_gate_counts_the_prior_uncertainty() -> None:
    """The per-beam gate is nu^2 <= gate (H P H^T + sigma^2): a filter 50 cm off with a prior
    std of 50 cm takes a noise-free scan (each beam's |nu| is many sigma_r but inside the
    prior's spread) and halves its error at least; a +2 m return is still gated."""
    cfg = _cfg()
    p0 = np.diag([0.5 ** 2, 0.5 ** 2, 0.02 ** 2, 1e-6])
    truth = (1.4, 0.2, 0.3)
    ekf = FusedEKF(cfg, ARENA, (1.0, 0.5, 0.3), p0)
    h, _ = ARENA.expected(truth, cfg.mount, np.asarray(cfg.alphas), cfg.max_range)
    z = np.where(np.isfinite(h), h, np.nan)
    first = next(i for i in range(0, len(z), cfg.beam_stride) if np.isfinite(z[i]))
    z[first] += 2.0  # a used beam (every beam_stride-th) with a return
    assert ekf.correct(z)
    assert ekf.n_beams_gated == 1
    # one linearised step from 50 cm leaves 21 cm (measured: the beams' hits move between
    # obstacles over such a shift; an iterated update would go further, the EKF does not
    # iterate; in the loop the estimate never starts this far off)
    err = math.hypot(ekf.x[0] - truth[0], ekf.x[1] - truth[1])
    assert err < 0.5 * math.hypot(0.4, 0.3), err  # half the start error at least
