"""Localisation without a pose sensor: encoders + gyro predict, the lidar corrects against the
known map (issue 16). An EKF on the state s = (x [m], y [m], theta [rad], b [rad/s]), b the
gyro's z bias.

Why an EKF and not a UKF. The lidar model h_i(s) (a ray cast in the map, twmr_mj.localisation.
arena_map) is piecewise smooth with an exact analytic Jacobian (tested against finite
differences); within one scan the pose uncertainty is centimetres, far inside one wall's or one
pillar's smooth patch, where the linearisation error is second order in centimetres. A UKF
would cast 2n + 1 = 9 sigma points per beam (9x the ray casting of the update, the costly
part) and handles the one real non-smoothness, a beam whose hit jumps from a pillar to the wall
behind it, no better than the EKF: both meet it as an outlier, which the per-beam gate removes.
The prediction is linear in the noise except through theta, where the gyro keeps the heading
error to milliradians. So: EKF, with an outlier gate and a track-loss rule.

Prediction (every IMU sample, dt = 1 / imu rate; the encoder counts since the last sample give
the wheel angle increments dphi = dcount * (2 pi / counts per rev)), midpoint heading::

    ds = R (dphi_R + dphi_L) / 2,   omega = g_z - b,   theta_m = theta + omega dt / 2
    x += ds cos(theta_m),  y += ds sin(theta_m),  theta += omega dt,  b += 0

F = ds/ds' is I plus d(x, y)/d(theta, b) = ds (-sin, cos)(theta_m) * (1, -dt/2) and
d theta / d b = -dt. Process noise Q = G diag(var_ds, var_g) G^T + q_lat n n^T + var_bw e_b e_b^T
with G = d s'/d(ds, g_z), n = (-sin theta_m, cos theta_m, 0, 0) the lateral direction and::

    var_ds = R^2 q^2 / 24 + k_dist |ds|     (two wheels' quantisation, uniform within one
                                             count q, plus slip along the path per metre)
    q_lat  = k_lat |ds|                     (side slip per metre)
    var_g  = gyro white-noise std^2,        var_bw = gyro bias-walk std^2 per sample

Correction (every scan): of the lidar's rays every ``beam_stride``-th is used (beams of one scan
are treated as independent; a subset keeps them closer to that, as AMCL's ``max_beams`` does).
A beam with a return and a map hit inside the range has the innovation nu_i = r_i - h_i(s),
H_i = [dh/dx, dh/dy, dh/dtheta, 0] and variance sigma_i^2 = (range_noise h_i)^2 + floor^2.
Outlier gate: beam i is dropped when nu_i^2 / (H_i P H_i^T + sigma_i^2) > ``beam_gate`` (chi-
square 1 dof, p = 0.001: 10.83). The scan is rejected (no update) when fewer than
``min_beams`` beams, or less than ``min_accept`` of the usable ones, pass; else the accepted
beams update together (S = H P H^T + R, K = P H^T S^-1, Joseph form).

Track loss and recovery: after ``reacquire_after`` consecutive rejected scans the filter
re-initialises from the scan alone: a grid search over poses around the estimate (+/-
``search_radius`` in x and y, +/- ``search_heading`` in theta) for the lowest truncated
squared range error, then a finer grid around the best; the covariance restarts at the search
grid's resolution. Counted in ``n_reinit``.

Slip detection: wheel odometry's yaw rate omega_odo = R (dphi_R - dphi_L) / (2 L dt) against
the gyro's omega = g_z - b, averaged over ``slip_window`` IMU samples (the encoder's quantum
is 0.07 rad/s in one 5 ms sample, 0.004 rad/s over 20); |mean difference| > ``slip_threshold``
flags slip (``slip_samples`` counts flagged samples, ``slip_events`` the times it was raised).
While flagged the odometry is trusted less (k_dist and k_lat times ``slip_inflation``). A
wheel that slips along the path with its partner slipping alike (pure longitudinal slip) turns
no yaw rate and is not seen this way; the accelerometer could, and is not used (a planar
filter).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from twmr_mj.angles import wrap_angle
from twmr_mj.localisation.arena_map import ArenaMap

CHI2_1DOF_P001 = 10.827566170662733
"""scipy.stats.chi2.ppf(0.999, 1)."""

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class FusedConfig:
    """The filter's numbers (module docstring). Units: metres, radians, seconds.

    Args:
        wheel_radius, half_track: R, L of the controllers' (nominal) model [m].
        rad_per_count: one encoder count [rad].
        imu_dt: time between IMU samples [s].
        gyro_white_std: one gyro sample's white-noise std [rad/s].
        gyro_walk_std: the gyro bias change between samples, std [rad/s].
        gyro_bias_std: the initial bias std [rad/s].
        k_dist: longitudinal slip variance per metre travelled [m^2/m].
        k_lat: lateral slip variance per metre [m^2/m].
        alphas: robot-frame angles of the lidar's rays [rad].
        mount: the lidar's (x, y) in the robot frame [m].
        min_range, max_range: the lidar's [m].
        range_noise: range std / range.
        range_floor: range std added in quadrature (map and timing error) [m].
        beam_stride: use every n-th ray.
        beam_gate: per-beam NIS threshold (chi-square 1 dof).
        min_beams: fewest accepted beams for an update.
        min_accept: least accepted fraction of the usable beams for an update.
        reacquire_after: consecutive rejected scans before a re-initialisation (0 = never).
        search_radius, search_heading: the re-initialisation's search box [m], [rad].
        slip_window: IMU samples averaged by the slip detector.
        slip_threshold: |omega_odo - omega_gyro| that flags slip [rad/s].
        slip_inflation: factor on k_dist and k_lat while slip is flagged.
    """

    wheel_radius: float
    half_track: float
    rad_per_count: float
    imu_dt: float
    gyro_white_std: float
    gyro_walk_std: float
    gyro_bias_std: float
    alphas: tuple[float, ...]
    mount: tuple[float, float]
    min_range: float
    max_range: float
    range_noise: float
    k_dist: float = 1e-4
    k_lat: float = 1e-5
    range_floor: float = 0.01
    beam_stride: int = 10
    beam_gate: float = CHI2_1DOF_P001
    min_beams: int = 6
    min_accept: float = 0.5
    reacquire_after: int = 5
    search_radius: float = 1.0
    search_heading: float = 0.5
    slip_window: int = 20
    slip_threshold: float = 0.1
    slip_inflation: float = 100.0


class FusedEKF:
    """The encoder + gyro + lidar EKF (module docstring).

    Attributes:
        x: the state (4,) (x, y, theta, b).
        P: its covariance (4, 4).
        n_predict, n_scans, n_updates, n_rejected_scans, n_reinit, n_beams_used,
        n_beams_gated: counters; slip_samples, slip_events: the slip detector's;
        slip: whether slip is flagged now; nis: the last accepted scan's NIS (nan before).
    """

    def __init__(self, cfg: FusedConfig, arena: ArenaMap, x0: tuple[float, float, float],
                 P0: FloatArray | None = None) -> None:
        self.cfg = cfg
        self.map = arena
        idx = np.arange(0, len(cfg.alphas), max(1, cfg.beam_stride))
        self._idx = idx
        self._alphas = np.asarray(cfg.alphas, dtype=float)[idx]
        q = cfg.wheel_radius * cfg.rad_per_count
        self._var_quant = q * q / 24.0
        self.x = np.array([x0[0], x0[1], wrap_angle(x0[2]), 0.0])
        self.P = np.diag([1e-4, 1e-4, 3e-4, cfg.gyro_bias_std ** 2]) if P0 is None \
            else np.array(P0, dtype=float)
        self.n_predict = self.n_scans = self.n_updates = self.n_rejected_scans = 0
        self.n_reinit = self.n_beams_used = self.n_beams_gated = 0
        self.slip_samples = self.slip_events = 0
        self.slip = False
        self._consec = 0
        self._slip_buf = [0.0] * max(1, cfg.slip_window)
        self._slip_sum = 0.0
        self._slip_i = 0
        self.nis = math.nan

    @property
    def state(self) -> tuple[float, float, float]:
        """(x [m], y [m], theta [rad]) of the estimate."""
        return float(self.x[0]), float(self.x[1]), float(self.x[2])

    def covariance_terms(self) -> tuple[float, float, float, float]:
        """(P_xx, P_xy, P_yy, P_thth), as ``EKF.covariance_terms``."""
        p = self.P
        return float(p[0, 0]), float(p[0, 1]), float(p[1, 1]), float(p[2, 2])

    # ---- prediction ------------------------------------------------------------------------
    def predict(self, d_count_r: int, d_count_l: int, gyro_z: float) -> None:
        """One IMU interval: the counts since the last call and the gyro's z sample."""
        c = self.cfg
        dt = c.imu_dt
        dphi_r, dphi_l = d_count_r * c.rad_per_count, d_count_l * c.rad_per_count
        ds = 0.5 * c.wheel_radius * (dphi_r + dphi_l)
        x = self.x
        omega = gyro_z - x[3]
        # slip detector: odometry's yaw rate against the gyro's, over a window
        w_odo = c.wheel_radius * (dphi_r - dphi_l) / (2.0 * c.half_track * dt)
        diff = w_odo - omega
        buf = self._slip_buf
        j = self._slip_i % len(buf)
        self._slip_sum += diff - buf[j]
        buf[j] = diff
        self._slip_i += 1
        slipping = (self._slip_i >= len(buf)
                    and abs(self._slip_sum / len(buf)) > c.slip_threshold)
        if slipping:
            self.slip_samples += 1
            if not self.slip:
                self.slip_events += 1
        self.slip = slipping
        th_m = x[2] + 0.5 * omega * dt
        cm, sm = math.cos(th_m), math.sin(th_m)
        x[0] += ds * cm
        x[1] += ds * sm
        x[2] = wrap_angle(x[2] + omega * dt)
        # P = F P F^T + G diag(var_ds, var_g) G^T + q_lat n n^T + var_bw e_b e_b^T, written out
        # in scalars (numpy's per-call cost is most of a 4x4 product's): F's rows are
        # r0 = e0 + a e2 + c e3, r1 = e1 + b e2 + d e3, r2 = e2 - dt e3, r3 = e3
        a, b = -ds * sm, ds * cm
        cc, dd = -0.5 * dt * a, -0.5 * dt * b
        (p00, p01, p02, p03), (_, p11, p12, p13), (_, _, p22, p23), (_, _, _, p33) = \
            self.P.tolist()
        # T = F P (row i of T is r_i^T P), then M = T F^T
        t0 = (p00 + a * p02 + cc * p03, p01 + a * p12 + cc * p13, p02 + a * p22 + cc * p23,
              p03 + a * p23 + cc * p33)
        t1 = (p01 + b * p02 + dd * p03, p11 + b * p12 + dd * p13, p12 + b * p22 + dd * p23,
              p13 + b * p23 + dd * p33)
        t2 = (p02 - dt * p03, p12 - dt * p13, p22 - dt * p23, p23 - dt * p33)
        t3 = (p03, p13, p23, p33)

        def times_ft(t: tuple[float, float, float, float]) -> tuple[float, float, float,
                                                                     float]:
            return (t[0] + a * t[2] + cc * t[3], t[1] + b * t[2] + dd * t[3],
                    t[2] - dt * t[3], t[3])

        m0, m1, m2, m3 = times_ft(t0), times_ft(t1), times_ft(t2), times_ft(t3)
        infl = c.slip_inflation if slipping else 1.0
        var_ds = self._var_quant + c.k_dist * infl * abs(ds)
        var_g = c.gyro_white_std ** 2
        q_lat = c.k_lat * infl * abs(ds)
        g01, g11 = -0.5 * ds * sm * dt, 0.5 * ds * cm * dt  # G = [[cm, g01], [sm, g11], [0, dt]]
        q00 = var_ds * cm * cm + var_g * g01 * g01 + q_lat * sm * sm
        q01 = var_ds * cm * sm + var_g * g01 * g11 - q_lat * sm * cm
        q11 = var_ds * sm * sm + var_g * g11 * g11 + q_lat * cm * cm
        q02, q12, q22 = var_g * g01 * dt, var_g * g11 * dt, var_g * dt * dt
        o01 = 0.5 * (m0[1] + m1[0]) + q01
        o02 = 0.5 * (m0[2] + m2[0]) + q02
        o03 = 0.5 * (m0[3] + m3[0])
        o12 = 0.5 * (m1[2] + m2[1]) + q12
        o13 = 0.5 * (m1[3] + m3[1])
        o23 = 0.5 * (m2[3] + m3[2])
        self.P = np.array([[m0[0] + q00, o01, o02, o03],
                           [o01, m1[1] + q11, o12, o13],
                           [o02, o12, m2[2] + q22, o23],
                           [o03, o13, o23, m3[3] + c.gyro_walk_std ** 2]])
        self.n_predict += 1

    # ---- correction ------------------------------------------------------------------------
    def beams(self, ranges: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray,
                                                 FloatArray]:
        """The used beams' (measured z, predicted h, H (K, 4), variance) at the estimate,
        only those with a return and a map hit in range."""
        c = self.cfg
        z = np.asarray(ranges, dtype=float)[self._idx]
        h, h3 = self.map.expected(self.state, c.mount, self._alphas, c.max_range)
        ok = np.isfinite(z) & np.isfinite(h) & (h >= c.min_range)
        hh = np.zeros((int(ok.sum()), 4))
        hh[:, :3] = h3[ok]
        var = (c.range_noise * h[ok]) ** 2 + c.range_floor ** 2
        return z[ok], h[ok], hh, var

    def correct(self, ranges: FloatArray) -> bool:
        """Fuse one scan (all the lidar's rays, nan = no return). Returns whether it updated;
        a rejected scan counts toward a re-initialisation (module docstring)."""
        c = self.cfg
        self.n_scans += 1
        z, h, hh, var = self.beams(ranges)
        nu = z - h
        s_diag = np.einsum("ij,jk,ik->i", hh, self.P, hh) + var
        keep = nu * nu <= c.beam_gate * s_diag
        n_ok = int(keep.sum())
        self.n_beams_used += n_ok
        self.n_beams_gated += int(nu.size - n_ok)
        if n_ok < c.min_beams or n_ok < c.min_accept * max(1, nu.size):
            self.n_rejected_scans += 1
            self._consec += 1
            if c.reacquire_after and self._consec >= c.reacquire_after:
                self.reinitialise(ranges)
            return False
        self._consec = 0
        hk, nuk = hh[keep], nu[keep]
        r = np.diag(var[keep])
        s = hk @ self.P @ hk.T + r
        k = np.linalg.solve(s, hk @ self.P).T  # P H^T S^-1 (S symmetric)
        self.nis = float(nuk @ np.linalg.solve(s, nuk))
        self.x = self.x + k @ nuk
        self.x[2] = wrap_angle(self.x[2])
        gm = np.eye(4) - k @ hk
        p = gm @ self.P @ gm.T + k @ r @ k.T
        self.P = 0.5 * (p + p.T)
        self.n_updates += 1
        return True

    # ---- recovery --------------------------------------------------------------------------
    def scan_cost(self, pose: tuple[float, float, float], ranges: FloatArray) -> float:
        """Truncated squared normalised range error of the used beams at ``pose`` (each beam
        at most 9, i.e. 3 sigma; a beam with a return but no map hit, or the reverse, costs
        9): what the re-initialisation minimises."""
        c = self.cfg
        z = np.asarray(ranges, dtype=float)[self._idx]
        h, _ = self.map.expected(pose, c.mount, self._alphas, c.max_range)
        var = (c.range_noise * np.where(np.isfinite(h), h, 0.0)) ** 2 + c.range_floor ** 2
        zf, hf = np.isfinite(z), np.isfinite(h)
        e = np.where(zf & hf, (z - np.where(hf, h, 0.0)) ** 2 / var, 9.0)
        e = np.where(~zf & ~hf, 0.0, np.minimum(e, 9.0))
        return float(e.sum())

    def reinitialise(self, ranges: FloatArray) -> None:
        """Restart from the scan alone: coarse then fine grid search (module docstring)."""
        c = self.cfg
        x0, y0, th0 = self.state
        best = (math.inf, (x0, y0, th0))
        for step, rad, hstep, hrad in ((0.1, c.search_radius, 0.05, c.search_heading),
                                       (0.02, 0.1, 0.01, 0.05)):
            cx, cy, cth = best[1]
            n, nh = round(rad / step), round(hrad / hstep)
            for i in range(-n, n + 1):
                for j in range(-n, n + 1):
                    for m in range(-nh, nh + 1):
                        pose = (cx + i * step, cy + j * step, cth + m * hstep)
                        cost = self.scan_cost(pose, ranges)
                        if cost < best[0]:
                            best = (cost, pose)
        bx, by, bth = best[1]
        self.x[:3] = (bx, by, wrap_angle(bth))
        p = np.zeros((4, 4))
        p[0, 0] = p[1, 1] = 0.02 ** 2
        p[2, 2] = 0.01 ** 2
        p[3, 3] = self.P[3, 3]
        self.P = p
        self._consec = 0
        self.n_reinit += 1

    def counts(self) -> dict[str, int]:
        """The counters a run reports."""
        return {"fused_predict": self.n_predict, "lidar_scans": self.n_scans,
                "lidar_updates": self.n_updates, "lidar_rejected_scans": self.n_rejected_scans,
                "lidar_beams_used": self.n_beams_used, "lidar_beams_gated": self.n_beams_gated,
                "fused_reinit": self.n_reinit, "slip_samples": self.slip_samples,
                "slip_events": self.slip_events}
