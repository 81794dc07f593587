"""Batched EKF for the robot pose: mirrors :mod:`twmr_mj.estimator` (thesis section 4.5).

One filter per simulation, stored as arrays of the state (x, y, theta) and the six distinct
entries of P. The equations and their order of operations are those of ``estimator.EKF``, so
each element equals the scalar filter bit for bit (``tests/test_lockstep_estimator.py``):

* predict, eq 4.44 with the Jacobians of eq 4.47-4.48:
  ``x += v cos(theta) dT``, ``y += v sin(theta) dT``, ``theta += w dT``,
  ``P = A P A^T + W diag(sigma_v^2, sigma_w^2) W^T + diag(q)``;
* update, eq 4.46 with H = I (R of eq 4.50): ``S = P + R``, ``K = P S^-1`` (cofactors),
  ``x += K nu`` with the theta innovation wrapped, Joseph form
  ``P = (I - K) P (I - K)^T + K R K^T``; an optional gate rejects NIS = nu^T S^-1 nu above
  its threshold (state and P unchanged).

``update`` takes a mask of the simulations that have a measurement this step; the others are
left untouched (``np.copyto(..., where=)``). The track-loss restart (``reacquire_after``
consecutive rejections: x = z, P = R) is mirrored too.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from twmr_mj.estimator import EKF
from twmr_mj.lockstep.vec import BoolArray, FloatArray, wrap_angle_

__all__ = ["BatchedEKF"]


class BatchedEKF:
    """n pose EKFs (``estimator.EKF``) in lockstep.

    Args:
        sigma_v, sigma_w, sigma_x, sigma_y, sigma_theta: per-simulation noise levels, as the
            scalar constructor (validated by it).
        x0: (n, 3) initial estimates (theta wrapped).
        gate: per-simulation NIS thresholds, None where there is no gate.
        dt: the prediction step [s] (shared).
    """

    def __init__(self, sigma_v: Sequence[float], sigma_w: Sequence[float],
                 sigma_x: Sequence[float], sigma_y: Sequence[float],
                 sigma_theta: Sequence[float], x0: np.ndarray,
                 gate: Sequence[float | None], dt: float,
                 reacquire_after: Sequence[int] | None = None) -> None:
        reacq = list(reacquire_after) if reacquire_after is not None else [0] * len(gate)
        kw = [{"reacquire_after": r} if r else {} for r in reacq]
        filters = [EKF(*args, x0=tuple(x), gate=g, **k) for *args, x, g, k in
                   zip(sigma_v, sigma_w, sigma_x, sigma_y, sigma_theta, np.asarray(x0), gate,
                       kw, strict=True)]
        n = self.n = len(filters)

        def col(name: str) -> FloatArray:
            return np.array([float(getattr(f, name)) for f in filters])

        self.x, self.y, self.th = col("_x"), col("_y"), col("_th")
        self.p00, self.p01, self.p02 = col("_p00"), col("_p01"), col("_p02")
        self.p11, self.p12, self.p22 = col("_p11"), col("_p12"), col("_p22")
        self._r0, self._r1, self._r2 = col("_r0"), col("_r1"), col("_r2")
        self._q = (col("_qx"), col("_qy"), col("_qth"))
        self._has_q = any(bool(q.any()) for q in self._q)
        self._no_gate = np.array([f.gate is None for f in filters])
        self.gate = np.array([np.inf if f.gate is None else f.gate for f in filters])
        self.dt = float(dt)
        self._qv = col("_var_v") * self.dt * self.dt  # (var_v dt) dt, as the scalar step
        self._qw = col("_var_w") * self.dt * self.dt
        self.nis = np.full(n, np.nan)
        self.n_predict = np.zeros(n, dtype=np.int64)
        self.n_updates = np.zeros(n, dtype=np.int64)
        self.n_rejected = np.zeros(n, dtype=np.int64)
        self.n_reacquired = np.zeros(n, dtype=np.int64)
        self._reacquire = np.array([int(r or 0) for r in reacq], dtype=np.int64)
        self._n_consec = np.zeros(n, dtype=np.int64)
        self._n_po = np.zeros(n, dtype=np.int64)
        self._pending = np.zeros(n, dtype=bool)
        self._b = [np.empty(n) for _ in range(8)]
        self._mask = np.empty(n, dtype=bool)

    @property
    def n_predict_only(self) -> np.ndarray:
        """``EKF.n_predict_only`` per simulation."""
        return self._n_po + self._pending

    def predict(self, v: FloatArray, w: FloatArray) -> None:
        """``EKF.predict(v, w, dt)`` for every simulation (eq 4.44)."""
        c, s, a, b, t, u, p02, p12 = self._b
        mul, add = np.multiply, np.add
        np.cos(self.th, out=c)
        np.sin(self.th, out=s)
        mul(v, self.dt, out=t)           # vdt
        mul(t, s, out=a)
        np.negative(a, out=a)            # a = -vdt s
        mul(t, c, out=b)                 # b = vdt c
        add(self.x, b, out=self.x)
        np.subtract(self.y, a, out=self.y)
        mul(w, self.dt, out=t)
        add(self.th, t, out=self.th)
        wrap_angle_(self.th, self._mask)
        p02[:] = self.p02
        p12[:] = self.p12
        p22 = self.p22
        qv = self._qv
        qx, qy, qth = self._q
        # p00 += 2 a p02 + a a p22 + qv c c + q_x
        mul(2.0, a, out=t)
        mul(t, p02, out=t)
        mul(a, a, out=u)
        mul(u, p22, out=u)
        add(t, u, out=t)
        mul(qv, c, out=u)
        mul(u, c, out=u)
        add(t, u, out=t)
        if self._has_q:
            add(t, qx, out=t)
        add(self.p00, t, out=self.p00)
        # p01 += a p12 + b p02 + a b p22 + qv c s
        mul(a, p12, out=t)
        mul(b, p02, out=u)
        add(t, u, out=t)
        mul(a, b, out=u)
        mul(u, p22, out=u)
        add(t, u, out=t)
        mul(qv, c, out=u)
        mul(u, s, out=u)
        add(t, u, out=t)
        add(self.p01, t, out=self.p01)
        # p02 = p02 + a p22
        mul(a, p22, out=t)
        add(p02, t, out=self.p02)
        # p11 += 2 b p12 + b b p22 + qv s s + q_y
        mul(2.0, b, out=t)
        mul(t, p12, out=t)
        mul(b, b, out=u)
        mul(u, p22, out=u)
        add(t, u, out=t)
        mul(qv, s, out=u)
        mul(u, s, out=u)
        add(t, u, out=t)
        if self._has_q:
            add(t, qy, out=t)
        add(self.p11, t, out=self.p11)
        # p12 = p12 + b p22
        mul(b, p22, out=t)
        add(p12, t, out=self.p12)
        # p22 = p22 + var_w dt dt + q_theta
        add(p22, self._qw, out=self.p22)
        if self._has_q:
            add(self.p22, qth, out=self.p22)
        self.n_predict += 1
        self._n_po += self._pending
        self._pending[:] = True

    def update(self, z_x: FloatArray, z_y: FloatArray, z_th: FloatArray,
               have: BoolArray) -> BoolArray:
        """``EKF.update(z_x, z_y, z_th)`` where ``have``; returns the mask of fused ones."""
        self._pending[have] = False
        p00, p01, p02 = self.p00, self.p01, self.p02
        p11, p12, p22 = self.p11, self.p12, self.p22
        r0, r1, r2 = self._r0, self._r1, self._r2
        n0 = z_x - self.x
        n1 = z_y - self.y
        n2 = z_th - self.th
        wrap_angle_(n2, self._mask)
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
        np.copyto(self.nis, nis, where=have)
        ok = (nis <= self.gate) | self._no_gate
        rejected = have & ~ok
        ok &= have
        fused = ok.copy()
        if rejected.any():
            self.n_rejected += rejected
            self._n_consec += rejected
            # track lost: restart from the measurement (x = z, P = R), as EKF.update
            re = (rejected & (self._reacquire > 0) & (self._n_consec >= self._reacquire)
                  & np.isfinite(nis))
            if re.any():
                th0 = np.array(z_th, dtype=np.float64)
                wrap_angle_(th0, self._mask)
                for dst, src in ((self.x, z_x), (self.y, z_y), (self.th, th0),
                                 (self.p00, r0), (self.p11, r1), (self.p22, r2),
                                 (self.p01, 0.0), (self.p02, 0.0), (self.p12, 0.0)):
                    np.copyto(dst, src, where=re)
                self._n_consec[re] = 0
                self.n_reacquired += re
                fused |= re
        self._n_consec[ok] = 0
        self.n_updates += ok
        if not ok.any():
            return fused
        k00 = p00 * i00 + p01 * i01 + p02 * i02
        k01 = p00 * i01 + p01 * i11 + p02 * i12
        k02 = p00 * i02 + p01 * i12 + p02 * i22
        k10 = p01 * i00 + p11 * i01 + p12 * i02
        k11 = p01 * i01 + p11 * i11 + p12 * i12
        k12 = p01 * i02 + p11 * i12 + p12 * i22
        k20 = p02 * i00 + p12 * i01 + p22 * i02
        k21 = p02 * i01 + p12 * i11 + p22 * i12
        k22 = p02 * i02 + p12 * i12 + p22 * i22
        x = self.x + (k00 * n0 + k01 * n1 + k02 * n2)  # the scalar's +=
        y = self.y + (k10 * n0 + k11 * n1 + k12 * n2)
        th = self.th + k20 * n0 + k21 * n1 + k22 * n2
        wrap_angle_(th, self._mask)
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
        q00 = (t00 * g00 - t01 * k01 - t02 * k02
               + k00 * r0 * k00 + k01 * r1 * k01 + k02 * r2 * k02)
        q01 = (t00 * -k10 + t01 * g11 - t02 * k12
               + k00 * r0 * k10 + k01 * r1 * k11 + k02 * r2 * k12)
        q02 = (t00 * -k20 - t01 * k21 + t02 * g22
               + k00 * r0 * k20 + k01 * r1 * k21 + k02 * r2 * k22)
        q11 = (t11 * g11 - t10 * k10 - t12 * k12
               + k10 * r0 * k10 + k11 * r1 * k11 + k12 * r2 * k12)
        q12 = (t10 * -k20 - t11 * k21 + t12 * g22
               + k10 * r0 * k20 + k11 * r1 * k21 + k12 * r2 * k22)
        q22 = (t22 * g22 - t20 * k20 - t21 * k21
               + k20 * r0 * k20 + k21 * r1 * k21 + k22 * r2 * k22)
        for dst, src in ((self.x, x), (self.y, y), (self.th, th), (self.p00, q00),
                         (self.p01, q01), (self.p02, q02), (self.p11, q11), (self.p12, q12),
                         (self.p22, q22)):
            np.copyto(dst, src, where=ok)
        return fused
