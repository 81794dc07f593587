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
from twmr_mj.lockstep import kernels
from twmr_mj.lockstep.vec import BoolArray, FloatArray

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
        self._qx, self._qy, self._qth = col("_qx"), col("_qy"), col("_qth")
        self._has_q = any(bool(q.any()) for q in (self._qx, self._qy, self._qth))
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
        self._fused = np.zeros(n, dtype=bool)
        # one matrix per dtype, the arrays above its rows; the kernels' argument tuples
        self._F = kernels.pack(self, kernels.EKF_FLOATS, n, np.float64)
        self._I = kernels.pack(self, kernels.EKF_INTS, n, np.int64)
        self._B = kernels.pack(self, kernels.EKF_BOOLS, n, np.bool_)
        self._prm_predict, self._prm_update = kernels.ekf_args(self._F, self._I, self._B,
                                                               bool(self._has_q), self.dt)

    @property
    def n_predict_only(self) -> np.ndarray:
        """``EKF.n_predict_only`` per simulation."""
        return self._n_po + self._pending

    def predict(self, v: FloatArray, w: FloatArray) -> None:
        """``EKF.predict(v, w, dt)`` for every simulation (eq 4.44)."""
        kernels.ekf_predict(self._prm_predict, v, w)

    def update(self, z_x: FloatArray, z_y: FloatArray, z_th: FloatArray,
               have: BoolArray) -> BoolArray:
        """``EKF.update(z_x, z_y, z_th)`` where ``have``; returns the mask of fused ones."""
        kernels.ekf_update(self._prm_update, z_x, z_y, z_th, have, self._fused)
        return self._fused
