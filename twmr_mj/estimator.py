"""Extended Kalman filter for the robot pose (x, y, theta) (thesis section 4.5, eq 4.43-4.50).

Model (eq 4.44, forward Euler of the unicycle eq 3.15), inputs u = (v, w) from wheel odometry::

    x_k = x_{k-1} + v cos(theta_{k-1}) dT
    y_k = y_{k-1} + v sin(theta_{k-1}) dT
    theta_k = theta_{k-1} + w dT

Jacobians (eq 4.47, 4.48), evaluated at the previous estimate::

    A = df/dx = [[1, 0, -v sin(theta) dT],        W = df/du = [[cos(theta) dT, 0 ],
                 [0, 1,  v cos(theta) dT],                     [sin(theta) dT, 0 ],
                 [0, 0,  1              ]]                     [0,             dT]]

(eq 4.48 prints 1 in W's last entry; d(theta + w dT)/dw = dT.)

Process noise. The thesis writes Q = diag(sigma_vel^2, sigma_vel^2, sigma_w^2) on the state
(eq 4.49) although the named noises act on the inputs, through the 3x2 W. The choice made
here keeps both readings::

    Q_k = W diag(sigma_v^2, sigma_w^2) W^T + diag(q_x, q_y, q_theta)

* sigma_v [m/s], sigma_w [rad/s]: standard deviations of the odometry's velocity samples,
  white from one prediction step to the next (so position variance grows by
  sigma_v^2 dT^2 per step, along the heading only);
* q_x, q_y [m^2], q_theta [rad^2]: an additional per-step state noise (slip, model error),
  default 0. The thesis's literal eq 4.49 is sigma_v = sigma_w = 0 with
  (q_x, q_y, q_theta) = (sigma_vel^2, sigma_vel^2, sigma_w^2).

Measurement (eq 4.46 with H = I, V = I): a noisy pose z = (x, y, theta) + n,
R = diag(sigma_x^2, sigma_y^2, sigma_theta^2) (eq 4.50). The theta innovation is wrapped to
(-pi, pi], and so is the estimated theta.

Update (H = I)::

    S = P + R,  K = P S^-1,  x += K nu,  P = (I - K) P (I - K)^T + K R K^T   (Joseph form)

The Joseph form keeps P symmetric positive definite under round-off; P is stored as its six
distinct entries, so it is symmetric by construction. An optional Mahalanobis gate rejects a
measurement whose NIS = nu^T S^-1 nu exceeds a chi-square (3 dof) threshold (default 16.27,
p = 0.001). A gated filter that has lost track (a real slip or shove moves the robot, the
odometry does not see it, and the innovation grows past the gate) rejects every later
measurement and never recovers: measured on the square with eq 5.5's 2 cm slip, 1,917 of
3,000 measurements rejected and the robot 2-3 cm off the path for the rest of the run. The
re-acquisition rule (``reacquire_after`` = n) is the usual track-loss remedy: after n
consecutive rejections the filter restarts from the measurement, x = z, P = R (counted in
``n_reacquired``). n = 0 (or None) keeps the literal gate.

Timing: call :meth:`predict` every control step and :meth:`update` whenever a pose
measurement arrives (any rate, with dropouts); the filter does not know the rate. The
per-step methods use scalar :mod:`math` only, with the 3x3 algebra unrolled.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from twmr_mj.angles import wrap_angle as _wrap_angle

Vector = Sequence[float] | NDArray[np.float64]
"""A short vector of floats: a sequence or a 1-D array."""

#: chi-square 3 dof quantile for p = 0.001 (scipy.stats.chi2.ppf(0.999, 3) = 16.2662).
CHI2_3DOF_P001 = 16.266236196238129

_PI = math.pi




def _check(name: str, value: float, *, allow_zero: bool) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError(f"EKF {name} = {value!r}: expected a number")
    ok = value >= 0 if allow_zero else value > 0
    if not (math.isfinite(value) and ok):
        raise ValueError(
            f"EKF {name} = {value}: expected a finite number {'>= 0' if allow_zero else '> 0'}")
    return float(value)


def motion_model(state: Vector, u: Vector, dt: float) -> NDArray[np.float64]:
    """f(x, u) of eq 4.44 (theta not wrapped), for tests and offline use.

    Args:
        state: (x [m], y [m], theta [rad]).
        u: (v [m/s], w [rad/s]).
        dt: step [s].

    Returns:
        The next state as an array of shape (3,).
    """
    x, y, th = (float(c) for c in state)
    v, w = (float(c) for c in u)
    return np.array([x + v * math.cos(th) * dt, y + v * math.sin(th) * dt, th + w * dt])


def motion_jacobians(
    state: Vector, u: Vector, dt: float,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Jacobians A = df/dx (eq 4.47, 3x3) and W = df/du (eq 4.48 corrected, 3x2)."""
    th = float(state[2])
    v = float(u[0])
    c = math.cos(th)
    s = math.sin(th)
    a = np.array([[1.0, 0.0, -v * s * dt], [0.0, 1.0, v * c * dt], [0.0, 0.0, 1.0]])
    w = np.array([[c * dt, 0.0], [s * dt, 0.0], [0.0, dt]])
    return a, w


class EKF:
    """Pose EKF with odometry inputs and a pose measurement (eq 4.43-4.50).

    Args:
        sigma_v: std of the odometry linear velocity [m/s] (>= 0).
        sigma_w: std of the odometry angular velocity [rad/s] (>= 0).
        sigma_x: std of the measured x [m] (> 0).
        sigma_y: std of the measured y [m] (> 0).
        sigma_theta: std of the measured theta [rad] (> 0).
        q_x: extra per-step state noise variance on x [m^2] (>= 0).
        q_y: extra per-step state noise variance on y [m^2] (>= 0).
        q_theta: extra per-step state noise variance on theta [rad^2] (>= 0).
        x0: initial estimate (x [m], y [m], theta [rad]).
        P0: initial covariance, 3x3 symmetric positive definite; default
            diag(sigma_x^2, sigma_y^2, sigma_theta^2) (one measurement's worth).
        gate: NIS threshold of the Mahalanobis gate, or None for no gate (> 0).
        reacquire_after: restart from the measurement after this many consecutive gate
            rejections (an int >= 1), or None / 0 for never.

    Attributes:
        n_predict: number of :meth:`predict` calls.
        n_updates: number of accepted measurements.
        n_rejected: number of measurements rejected by the gate (the ones that triggered a
            restart included).
        n_reacquired: number of restarts from a measurement after consecutive rejections.
        nis: NIS of the last :meth:`update` call, accepted or rejected (nan before any).

    Raises:
        ValueError: a noise parameter, P0 or gate out of range (the message names it).
    """

    __slots__ = (
        "_n_consec", "_n_po", "_p00", "_p01", "_p02", "_p11", "_p12", "_p22", "_pending", "_qth",
        "_qx", "_qy", "_r0", "_r1", "_r2", "_reacquire", "_th", "_var_v", "_var_w", "_x", "_y",
        "gate", "n_predict", "n_reacquired", "n_rejected", "n_updates", "nis",
    )

    def __init__(
        self,
        sigma_v: float, sigma_w: float,
        sigma_x: float, sigma_y: float, sigma_theta: float,
        *,
        q_x: float = 0.0, q_y: float = 0.0, q_theta: float = 0.0,
        x0: Vector = (0.0, 0.0, 0.0),
        P0: Sequence[Sequence[float]] | NDArray[np.float64] | None = None,
        gate: float | None = CHI2_3DOF_P001,
        reacquire_after: int | None = None,
    ) -> None:
        self._var_v = _check("sigma_v", sigma_v, allow_zero=True) ** 2
        self._var_w = _check("sigma_w", sigma_w, allow_zero=True) ** 2
        self._r0 = _check("sigma_x", sigma_x, allow_zero=False) ** 2
        self._r1 = _check("sigma_y", sigma_y, allow_zero=False) ** 2
        self._r2 = _check("sigma_theta", sigma_theta, allow_zero=False) ** 2
        self._qx = _check("q_x", q_x, allow_zero=True)
        self._qy = _check("q_y", q_y, allow_zero=True)
        self._qth = _check("q_theta", q_theta, allow_zero=True)
        self.gate = None if gate is None else _check("gate", gate, allow_zero=False)
        if reacquire_after is not None and (isinstance(reacquire_after, bool) or not
                                            isinstance(reacquire_after, int)
                                            or reacquire_after < 0):
            raise ValueError(f"EKF reacquire_after = {reacquire_after!r}: expected an integer "
                             ">= 0 or None")
        self._reacquire = reacquire_after or 0
        self.reset(x0, P0)

    # ---- state ---------------------------------------------------------------------------
    def reset(
        self,
        x0: Vector = (0.0, 0.0, 0.0),
        P0: Sequence[Sequence[float]] | NDArray[np.float64] | None = None,
    ) -> None:
        """Set the estimate and covariance and zero the counters.

        Args:
            x0: (x [m], y [m], theta [rad]); theta is wrapped.
            P0: 3x3 symmetric positive definite covariance, or None for diag(R).

        Raises:
            ValueError: x0 not 3 finite numbers, or P0 not 3x3 symmetric positive definite.
        """
        xa = np.asarray(x0, dtype=float)
        if xa.shape != (3,) or not np.all(np.isfinite(xa)):
            raise ValueError(f"EKF x0 = {x0!r}: expected 3 finite numbers (x, y, theta)")
        if P0 is None:
            p = np.diag([self._r0, self._r1, self._r2])
        else:
            p = np.array(P0, dtype=float)
            if p.shape != (3, 3) or not np.all(np.isfinite(p)):
                raise ValueError("EKF P0: expected a finite 3x3 matrix")
            if not np.allclose(p, p.T, rtol=1e-12, atol=0.0):
                raise ValueError("EKF P0: expected a symmetric matrix")
            if np.linalg.eigvalsh(p).min() <= 0:
                raise ValueError("EKF P0: expected a positive definite matrix")
        self._x, self._y = float(xa[0]), float(xa[1])
        self._th = _wrap_angle(float(xa[2]))
        self._p00, self._p01, self._p02 = float(p[0, 0]), float(p[0, 1]), float(p[0, 2])
        self._p11, self._p12, self._p22 = float(p[1, 1]), float(p[1, 2]), float(p[2, 2])
        self.n_predict = 0
        self.n_updates = 0
        self.n_rejected = 0
        self.n_reacquired = 0
        self._n_consec = 0
        self._n_po = 0
        self._pending = False
        self.nis = math.nan

    @property
    def state(self) -> tuple[float, float, float]:
        """The estimate (x [m], y [m], theta [rad], theta in (-pi, pi])."""
        return (self._x, self._y, self._th)

    @property
    def covariance(self) -> NDArray[np.float64]:
        """A copy of P as a 3x3 array [m^2, m rad, rad^2]."""
        return np.array([
            [self._p00, self._p01, self._p02],
            [self._p01, self._p11, self._p12],
            [self._p02, self._p12, self._p22],
        ])

    def covariance_terms(self) -> tuple[float, float, float, float]:
        """(P_xx, P_xy, P_yy, P_thth) [m^2, m^2, m^2, rad^2]: the entries a recorder's frame
        carries, without building the 3x3 array (called every control step when recording)."""
        return self._p00, self._p01, self._p11, self._p22

    @property
    def n_predict_only(self) -> int:
        """Number of predictions not followed by any measurement before the next prediction.

        Counts dropouts and the steps between measurements of a slower sensor; the last
        prediction counts as soon as it is made, until an update arrives for it.
        """
        return self._n_po + (1 if self._pending else 0)

    # ---- per-step ------------------------------------------------------------------------
    def predict(self, v: float, w: float, dt: float) -> None:
        """Propagate the estimate and covariance one step (eq 4.44, P = A P A^T + Q_k).

        Args:
            v: odometry linear velocity [m/s].
            w: odometry angular velocity [rad/s].
            dt: step [s].
        """
        th = self._th
        c = math.cos(th)
        s = math.sin(th)
        vdt = v * dt
        a = -vdt * s   # A[0, 2]
        b = vdt * c    # A[1, 2]
        self._x += b
        self._y -= a
        th += w * dt
        if not -_PI < th <= _PI:
            th = _wrap_angle(th)
        self._th = th
        p02 = self._p02
        p12 = self._p12
        p22 = self._p22
        qv = self._var_v * dt * dt
        # A P A^T with A = I + [a, b, 0]^T e_3^T, plus W diag(var_v, var_w) W^T + diag(q).
        self._p00 += 2.0 * a * p02 + a * a * p22 + qv * c * c + self._qx
        self._p01 += a * p12 + b * p02 + a * b * p22 + qv * c * s
        self._p02 = p02 + a * p22
        self._p11 += 2.0 * b * p12 + b * b * p22 + qv * s * s + self._qy
        self._p12 = p12 + b * p22
        self._p22 = p22 + self._var_w * dt * dt + self._qth
        self.n_predict += 1
        if self._pending:
            self._n_po += 1
        self._pending = True

    def update(self, z_x: float, z_y: float, z_th: float) -> bool:
        """Fuse a pose measurement (eq 4.46, H = I), Joseph-form covariance update.

        Args:
            z_x: measured x [m].
            z_y: measured y [m].
            z_th: measured theta [rad] (any branch; the innovation is wrapped).

        Returns:
            True if the measurement was fused, False if the gate rejected it (state and P
            unchanged, ``n_rejected`` incremented).
        """
        self._pending = False
        p00 = self._p00
        p01 = self._p01
        p02 = self._p02
        p11 = self._p11
        p12 = self._p12
        p22 = self._p22
        r0 = self._r0
        r1 = self._r1
        r2 = self._r2
        n0 = z_x - self._x
        n1 = z_y - self._y
        n2 = z_th - self._th
        if not -_PI < n2 <= _PI:
            n2 = _wrap_angle(n2)
        # S = P + R and its inverse by cofactors (S symmetric).
        s00 = p00 + r0
        s11 = p11 + r1
        s22 = p22 + r2
        c00 = s11 * s22 - p12 * p12
        c01 = p02 * p12 - p01 * s22
        c02 = p01 * p12 - p02 * s11
        c11 = s00 * s22 - p02 * p02
        c12 = p01 * p02 - s00 * p12
        c22 = s00 * s11 - p01 * p01
        inv_det = 1.0 / (s00 * c00 + p01 * c01 + p02 * c02)
        i00 = c00 * inv_det
        i01 = c01 * inv_det
        i02 = c02 * inv_det
        i11 = c11 * inv_det
        i12 = c12 * inv_det
        i22 = c22 * inv_det
        nis = (i00 * n0 * n0 + i11 * n1 * n1 + i22 * n2 * n2
               + 2.0 * (i01 * n0 * n1 + i02 * n0 * n2 + i12 * n1 * n2))
        self.nis = nis
        gate = self.gate
        if gate is not None and not nis <= gate:  # also rejects a nan NIS
            self.n_rejected += 1
            self._n_consec += 1
            if self._reacquire and self._n_consec >= self._reacquire and math.isfinite(nis):
                # track lost: restart from the measurement (x = z, P = R)
                self._x, self._y, self._th = z_x, z_y, _wrap_angle(z_th)
                self._p00, self._p11, self._p22 = r0, r1, r2
                self._p01 = self._p02 = self._p12 = 0.0
                self._n_consec = 0
                self.n_reacquired += 1
                return True
            return False
        self._n_consec = 0
        # K = P S^-1 (3x3, not symmetric).
        k00 = p00 * i00 + p01 * i01 + p02 * i02
        k01 = p00 * i01 + p01 * i11 + p02 * i12
        k02 = p00 * i02 + p01 * i12 + p02 * i22
        k10 = p01 * i00 + p11 * i01 + p12 * i02
        k11 = p01 * i01 + p11 * i11 + p12 * i12
        k12 = p01 * i02 + p11 * i12 + p12 * i22
        k20 = p02 * i00 + p12 * i01 + p22 * i02
        k21 = p02 * i01 + p12 * i11 + p22 * i12
        k22 = p02 * i02 + p12 * i12 + p22 * i22
        self._x += k00 * n0 + k01 * n1 + k02 * n2
        self._y += k10 * n0 + k11 * n1 + k12 * n2
        th = self._th + k20 * n0 + k21 * n1 + k22 * n2
        if not -_PI < th <= _PI:
            th = _wrap_angle(th)
        self._th = th
        # Joseph form: P = G P G^T + K R K^T with G = I - K. T = G P first (row i of T).
        g00 = 1.0 - k00
        g11 = 1.0 - k11
        g22 = 1.0 - k22
        t00 = g00 * p00 - k01 * p01 - k02 * p02
        t01 = g00 * p01 - k01 * p11 - k02 * p12
        t02 = g00 * p02 - k01 * p12 - k02 * p22
        t10 = g11 * p01 - k10 * p00 - k12 * p02
        t11 = g11 * p11 - k10 * p01 - k12 * p12
        t12 = g11 * p12 - k10 * p02 - k12 * p22
        t20 = g22 * p02 - k20 * p00 - k21 * p01
        t21 = g22 * p12 - k20 * p01 - k21 * p11
        t22 = g22 * p22 - k20 * p02 - k21 * p12
        # (T G^T)_ij = sum_l T_il G_jl, G_jj = g_jj, G_jl = -k_jl (l != j).
        self._p00 = (t00 * g00 - t01 * k01 - t02 * k02
                     + k00 * r0 * k00 + k01 * r1 * k01 + k02 * r2 * k02)
        self._p01 = (t00 * -k10 + t01 * g11 - t02 * k12
                     + k00 * r0 * k10 + k01 * r1 * k11 + k02 * r2 * k12)
        self._p02 = (t00 * -k20 - t01 * k21 + t02 * g22
                     + k00 * r0 * k20 + k01 * r1 * k21 + k02 * r2 * k22)
        self._p11 = (t11 * g11 - t10 * k10 - t12 * k12
                     + k10 * r0 * k10 + k11 * r1 * k11 + k12 * r2 * k12)
        self._p12 = (t10 * -k20 - t11 * k21 + t12 * g22
                     + k10 * r0 * k20 + k11 * r1 * k21 + k12 * r2 * k22)
        self._p22 = (t22 * g22 - t20 * k20 - t21 * k21
                     + k20 * r0 * k20 + k21 * r1 * k21 + k22 * r2 * k22)
        self.n_updates += 1
        return True
