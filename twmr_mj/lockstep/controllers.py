"""Batched controllers: the outer and inner loops over a leading batch axis.

Mirrors :mod:`twmr_mj.controllers.backstepping` (Kanayama backstepping, eq 4.4-4.20),
:mod:`twmr_mj.controllers.sliding` (BSMC eq 4.23-4.31, BFSMC eq 4.42, the PI baseline, the
rectangle-rule integral with conditional-integration anti-windup and the filtered s_dot) and
:mod:`twmr_mj.controllers.fuzzy` (the Table 4.1 FLC by bilinear lookup). Every formula is written
in the same order of operations as the scalar method it mirrors, so each element equals the
scalar result bit for bit (``tests/test_lockstep_controllers.py``); gains are per simulation.

Equations (one element per simulation; see the scalar modules for the derivations):

* pose error, eq 4.4-4.7: ``x_e = cos(th) dx + sin(th) dy``, ``y_e = cos(th) dy - sin(th) dx``,
  ``theta_e = wrap(theta_r - theta)``;
* control law, eq 4.18: ``v_c = v_r cos(theta_e) + k1 x_e``,
  ``w_c = w_r + v_r (k2 y_e + k3 sin(theta_e))``; command derivatives from eq 4.13;
* surface, eq 4.23: ``s = e_c + beta int(e_c)``, ``e_c = v_c - v`` (eq 4.21);
* torque, eq 4.31 / 4.42: ``tau = E^-1 [v_c_dot + beta e_c + u]``, E^-1 of eq 4.29, with
  ``u = k tanh(s / alpha)`` (BSMC) or ``u = -k_u FLC(k_s s, k_sdot s_dot)`` (BFSMC);
* PI: ``a = kp e_c + ki int(e_c)``, ``tau = E^-1 a``.

Buffers are allocated once; each call overwrites the arrays it returns.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from twmr_mj.controllers.backstepping import Backstepping
from twmr_mj.controllers.fuzzy import FuzzySlidingTerm, FuzzySurface, default_surface
from twmr_mj.controllers.sliding import BFSMC, BSMC, NominalModel, PIVelocity
from twmr_mj.lockstep.vec import FloatArray, math_map, wrap_angle_

__all__ = [
    "BatchedBFSMC",
    "BatchedBSMC",
    "BatchedBackstepping",
    "BatchedFuzzyTerm",
    "BatchedPI",
]


def _col(values: Sequence[float]) -> FloatArray:
    return np.array([float(v) for v in values], dtype=np.float64)


class BatchedBackstepping:
    """:class:`~twmr_mj.controllers.backstepping.Backstepping` (eq 4.18) over n simulations.

    Args:
        k1, k2, k3: per-simulation gains (each validated by the scalar constructor).
    """

    def __init__(self, k1: Sequence[float], k2: Sequence[float], k3: Sequence[float]) -> None:
        if not len(k1) == len(k2) == len(k3):
            raise ValueError("BatchedBackstepping: k1, k2, k3 need the same length")
        for a, b, c in zip(k1, k2, k3, strict=True):
            Backstepping(a, b, c)  # the scalar checks, one message per bad gain
        self.k1, self.k2, self.k3 = _col(k1), _col(k2), _col(k3)
        n = self.n = len(self.k1)
        self._b = [np.empty(n) for _ in range(16)]
        self._mask = np.empty(n, dtype=bool)

    def command(
        self, x_r: FloatArray, y_r: FloatArray, th_r: FloatArray, v_r: FloatArray,
        w_r: FloatArray, v_r_dot: FloatArray, w_r_dot: FloatArray,
        x: FloatArray, y: FloatArray, th: FloatArray, v: FloatArray, w: FloatArray,
    ) -> tuple[FloatArray, ...]:
        """``(v_c, w_c, v_c_dot, w_c_dot, x_e, y_e, theta_e)``, as ``Backstepping.command``."""
        (c, s, dx, dy, x_e, y_e, th_e, ce, se, q, v_c, w_c, t1, t2, v_c_dot,
         w_c_dot) = self._b
        mul, add, sub = np.multiply, np.add, np.subtract
        np.cos(th, out=c)
        np.sin(th, out=s)
        sub(x_r, x, out=dx)
        sub(y_r, y, out=dy)
        mul(c, dx, out=x_e)                                          # eq 4.5
        mul(s, dy, out=t1)
        add(x_e, t1, out=x_e)
        mul(c, dy, out=y_e)                                          # eq 4.6
        mul(s, dx, out=t1)
        sub(y_e, t1, out=y_e)
        sub(th_r, th, out=th_e)                                      # eq 4.7
        wrap_angle_(th_e, self._mask)
        np.cos(th_e, out=ce)
        np.sin(th_e, out=se)
        mul(self.k2, y_e, out=q)
        mul(self.k3, se, out=t1)
        add(q, t1, out=q)
        # dx, dy are free from here on: v_r ce -> dx, v_r se -> dy
        mul(v_r, ce, out=dx)
        mul(self.k1, x_e, out=t1)
        add(dx, t1, out=v_c)                                         # eq 4.18
        mul(v_r, q, out=t1)
        add(w_r, t1, out=w_c)                                        # eq 4.18
        # x_e_dot -> t1, y_e_dot -> t2, th_e_dot -> c (eq 4.13)
        mul(w, y_e, out=t1)
        add(t1, dx, out=t1)
        sub(t1, v, out=t1)
        mul(v_r, se, out=dy)
        mul(w, x_e, out=t2)
        sub(dy, t2, out=t2)
        sub(w_r, w, out=c)
        # v_c_dot = v_r_dot ce - v_r se th_e_dot + k1 x_e_dot
        mul(v_r_dot, ce, out=v_c_dot)
        mul(dy, c, out=s)
        sub(v_c_dot, s, out=v_c_dot)
        mul(self.k1, t1, out=s)
        add(v_c_dot, s, out=v_c_dot)
        # w_c_dot = w_r_dot + v_r_dot q + v_r (k2 y_e_dot + k3 ce th_e_dot)
        mul(v_r_dot, q, out=w_c_dot)
        add(w_r_dot, w_c_dot, out=w_c_dot)
        mul(self.k2, t2, out=t2)
        mul(self.k3, ce, out=s)
        mul(s, c, out=s)
        add(t2, s, out=t2)
        mul(v_r, t2, out=t2)
        add(w_c_dot, t2, out=w_c_dot)
        return v_c, w_c, v_c_dot, w_c_dot, x_e, y_e, th_e


class _BatchedInner:
    """State shared by the inner loops (``sliding._InnerLoop``): nominal E^-1, integrals of
    e_c with the rectangle rule and conditional integration (``saturated`` freezes a step)."""

    def __init__(self, n: int, dt: float, model: NominalModel | None) -> None:
        ref = PIVelocity(1.0, 0.0, 1.0, 0.0, dt, model=model)  # the scalar E^-1 and dt check
        self.n = n
        self.dt = ref.dt
        self._c_v, self._c_w = ref._c_v, ref._c_w
        self.e_v, self.e_w = np.zeros(n), np.zeros(n)
        self.int_v, self.int_w = np.zeros(n), np.zeros(n)
        self._inc_v, self._inc_w = np.zeros(n), np.zeros(n)
        self.saturated = np.zeros(n, dtype=bool)
        self.n_frozen = np.zeros(n, dtype=np.int64)
        self._not_sat = np.empty(n, dtype=bool)
        self.tau_r, self.tau_l = np.empty(n), np.empty(n)
        self._a_v, self._a_w = np.empty(n), np.empty(n)
        self._t = np.empty(n)

    def notify_saturation(self, saturated: np.ndarray) -> None:
        """Per simulation: was the torque last returned clipped (freezes that increment)."""
        np.copyto(self.saturated, saturated)

    def _errors(self, v_c: FloatArray, w_c: FloatArray, v: FloatArray, w: FloatArray) -> None:
        """Commit the previous increment unless saturated; set e_c and the new increment."""
        sat = self.saturated
        if sat.any():
            self.n_frozen += sat
            np.logical_not(sat, out=self._not_sat)
            np.add(self.int_v, self._inc_v, out=self.int_v, where=self._not_sat)
            np.add(self.int_w, self._inc_w, out=self.int_w, where=self._not_sat)
            sat[:] = False
        else:
            np.add(self.int_v, self._inc_v, out=self.int_v)
            np.add(self.int_w, self._inc_w, out=self.int_w)
        np.subtract(v_c, v, out=self.e_v)
        np.subtract(w_c, w, out=self.e_w)
        np.multiply(self.e_v, self.dt, out=self._inc_v)
        np.multiply(self.e_w, self.dt, out=self._inc_w)

    def _to_wheels(self) -> tuple[FloatArray, FloatArray]:
        """tau = E^-1 a (eq 4.29) from the accelerations in ``_a_v``, ``_a_w``."""
        tv, tw = self._a_v, self._a_w
        np.multiply(self._c_v, tv, out=tv)
        np.multiply(self._c_w, tw, out=tw)
        np.add(tv, tw, out=self.tau_r)
        np.subtract(tv, tw, out=self.tau_l)
        return self.tau_r, self.tau_l


class _BatchedSliding(_BatchedInner):
    """``sliding._SlidingLoop``: PI surface (eq 4.23), filtered s_dot, torque (eq 4.31/4.42)."""

    def __init__(self, beta_v: Sequence[float], beta_w: Sequence[float], dt: float,
                 model: NominalModel | None, s_dot_tau: float) -> None:
        super().__init__(len(beta_v), dt, model)
        self.beta_v, self.beta_w = _col(beta_v), _col(beta_w)
        ref = BSMC(1.0, 1.0, 1.0, 1.0, 1.0, dt, model=model, s_dot_tau=s_dot_tau)
        self._g, self._inv_dt = ref._g, ref._inv_dt
        n = self.n
        self.s1, self.s2 = np.zeros(n), np.zeros(n)
        self.s1_dot, self.s2_dot = np.zeros(n), np.zeros(n)
        self.u1, self.u2 = np.zeros(n), np.zeros(n)
        self._s_new = np.empty(n)
        self._has_prev = False

    def _surface(self, v_c: FloatArray, w_c: FloatArray, v: FloatArray, w: FloatArray) -> None:
        self._errors(v_c, w_c, v, w)
        t = self._t
        for s, s_dot, e, beta, integral in ((self.s1, self.s1_dot, self.e_v, self.beta_v,
                                             self.int_v),
                                            (self.s2, self.s2_dot, self.e_w, self.beta_w,
                                             self.int_w)):
            new = self._s_new
            np.multiply(beta, integral, out=new)
            np.add(e, new, out=new)
            if self._has_prev:
                # s_dot += g ((s - s_prev) / dt - s_dot)   (s_dot_k of the sliding module)
                np.subtract(new, s, out=t)
                np.multiply(t, self._inv_dt, out=t)
                np.subtract(t, s_dot, out=t)
                np.multiply(self._g, t, out=t)
                np.add(s_dot, t, out=s_dot)
            s[:] = new
        self._has_prev = True

    def _torque(self, v_c_dot: FloatArray, w_c_dot: FloatArray) -> tuple[FloatArray, FloatArray]:
        """tau = E^-1 [v_c_dot + beta e_c + u] with u in ``u1``, ``u2``."""
        a_v, a_w = self._a_v, self._a_w
        np.multiply(self.beta_v, self.e_v, out=a_v)
        np.add(v_c_dot, a_v, out=a_v)
        np.add(a_v, self.u1, out=a_v)
        np.multiply(self.beta_w, self.e_w, out=a_w)
        np.add(w_c_dot, a_w, out=a_w)
        np.add(a_w, self.u2, out=a_w)
        return self._to_wheels()


class BatchedBSMC(_BatchedSliding):
    """:class:`~twmr_mj.controllers.sliding.BSMC` (eq 4.23-4.31) over n simulations."""

    def __init__(self, beta_v: Sequence[float], beta_w: Sequence[float], k_v: Sequence[float],
                 k_w: Sequence[float], alpha: Sequence[float], dt: float, *,
                 model: NominalModel | None = None, s_dot_tau: float = 0.005) -> None:
        for args in zip(beta_v, beta_w, k_v, k_w, alpha, strict=True):
            BSMC(*args, dt, model=model, s_dot_tau=s_dot_tau)  # the scalar checks
        super().__init__(beta_v, beta_w, dt, model, s_dot_tau)
        self.k_v, self.k_w, self.alpha = _col(k_v), _col(k_w), _col(alpha)

    def torque(self, v_c: FloatArray, w_c: FloatArray, v_c_dot: FloatArray,
               w_c_dot: FloatArray, v: FloatArray, w: FloatArray) -> tuple[FloatArray, FloatArray]:
        """``(tau_R, tau_L)`` as ``BSMC.torque`` (u = k tanh(s / alpha))."""
        self._surface(v_c, w_c, v, w)
        t = self._t
        for u, k, s in ((self.u1, self.k_v, self.s1), (self.u2, self.k_w, self.s2)):
            np.divide(s, self.alpha, out=t)
            math_map(math.tanh, t, t)
            np.multiply(k, t, out=u)
        return self._torque(v_c_dot, w_c_dot)


class BatchedFuzzyTerm:
    """:class:`~twmr_mj.controllers.fuzzy.FuzzySlidingTerm` over n simulations: the bilinear
    lookup of ``FuzzySurface.evaluator`` with per-simulation gains (eq 4.42's U_fuzzy)."""

    def __init__(self, k_s: Sequence[float], k_sdot: Sequence[float], k_u: Sequence[float],
                 surface: FuzzySurface | None = None) -> None:
        terms = [FuzzySlidingTerm(a, b, c, surface) for a, b, c in zip(k_s, k_sdot, k_u,
                                                                       strict=True)]
        flc = surface if surface is not None else default_surface()
        self._k_s = _col([t.k_s for t in terms])
        self._k_sdot = _col([t.k_sdot for t in terms])
        self._k_out = _col([t._k_out for t in terms])
        self._table = np.asarray(flc._table, dtype=np.float64)
        self._nn, self._last, self._inv_step = flc._n, flc._last, flc._inv_step
        n = len(terms)
        self._x, self._y = np.empty(n), np.empty(n)
        self._i, self._j = np.empty(n, dtype=np.intp), np.empty(n, dtype=np.intp)
        self._k = np.empty(n, dtype=np.intp)
        self._lo, self._hi, self._t = np.empty(n), np.empty(n), np.empty(n)

    def __call__(self, s: FloatArray, s_dot: FloatArray, out: FloatArray) -> FloatArray:
        """``out = k_out FLC(k_s s, k_sdot s_dot)`` (clamped inputs, bilinear lookup)."""
        x, y, i, j, k = self._x, self._y, self._i, self._j, self._k
        lo, hi, t, table, nn = self._lo, self._hi, self._t, self._table, self._nn
        for src, gain, dst, idx in ((s, self._k_s, x, i), (s_dot, self._k_sdot, y, j)):
            np.multiply(gain, src, out=dst)
            np.clip(dst, -1.0, 1.0, out=dst)
            np.add(dst, 1.0, out=dst)
            np.multiply(dst, self._inv_step, out=dst)
            idx[:] = dst  # truncation, as int()
            np.minimum(idx, self._last, out=idx)
            np.subtract(dst, idx, out=dst)  # fx, fy
        np.multiply(i, nn, out=k)
        np.add(k, j, out=k)
        # lo = t00 + (t01 - t00) fy ; hi = t10 + (t11 - t10) fy
        for dst in (lo, hi):
            np.take(table, k, out=dst)
            k += 1
            np.take(table, k, out=t)
            np.subtract(t, dst, out=t)
            np.multiply(t, y, out=t)
            np.add(dst, t, out=dst)
            k += nn - 1  # the next row of the grid
        np.subtract(hi, lo, out=hi)
        np.multiply(hi, x, out=hi)
        np.add(lo, hi, out=out)
        np.multiply(self._k_out, out, out=out)
        return out


class BatchedBFSMC(_BatchedSliding):
    """:class:`~twmr_mj.controllers.sliding.BFSMC` (eq 4.42) with the fuzzy terms of
    :class:`BatchedFuzzyTerm` on both channels, over n simulations."""

    def __init__(self, beta_v: Sequence[float], beta_w: Sequence[float], u1: BatchedFuzzyTerm,
                 u2: BatchedFuzzyTerm, dt: float, *, model: NominalModel | None = None,
                 s_dot_tau: float = 0.005) -> None:
        for bv, bw in zip(beta_v, beta_w, strict=True):
            BFSMC(bv, bw, _zero, _zero, dt, model=model,
                  s_dot_tau=s_dot_tau)
        super().__init__(beta_v, beta_w, dt, model, s_dot_tau)
        self._u1, self._u2 = u1, u2

    def torque(self, v_c: FloatArray, w_c: FloatArray, v_c_dot: FloatArray,
               w_c_dot: FloatArray, v: FloatArray, w: FloatArray) -> tuple[FloatArray, FloatArray]:
        """``(tau_R, tau_L)`` as ``BFSMC.torque``."""
        self._surface(v_c, w_c, v, w)
        self._u1(self.s1, self.s1_dot, self.u1)
        self._u2(self.s2, self.s2_dot, self.u2)
        return self._torque(v_c_dot, w_c_dot)


def _zero(s: float, s_dot: float) -> float:
    return 0.0


class BatchedPI(_BatchedInner):
    """:class:`~twmr_mj.controllers.sliding.PIVelocity` over n simulations."""

    def __init__(self, kp_v: Sequence[float], ki_v: Sequence[float], kp_w: Sequence[float],
                 ki_w: Sequence[float], dt: float, *, model: NominalModel | None = None) -> None:
        for args in zip(kp_v, ki_v, kp_w, ki_w, strict=True):
            PIVelocity(*args, dt, model=model)  # the scalar checks
        super().__init__(len(kp_v), dt, model)
        self.kp_v, self.ki_v = _col(kp_v), _col(ki_v)
        self.kp_w, self.ki_w = _col(kp_w), _col(ki_w)

    def torque(self, v_c: FloatArray, w_c: FloatArray, v_c_dot: FloatArray,
               w_c_dot: FloatArray, v: FloatArray, w: FloatArray) -> tuple[FloatArray, FloatArray]:
        """``(tau_R, tau_L)`` as ``PIVelocity.torque`` (v_c_dot, w_c_dot unused)."""
        self._errors(v_c, w_c, v, w)
        t = self._t
        for a, kp, e, ki, integral in ((self._a_v, self.kp_v, self.e_v, self.ki_v, self.int_v),
                                       (self._a_w, self.kp_w, self.e_w, self.ki_w, self.int_w)):
            np.multiply(kp, e, out=a)
            np.multiply(ki, integral, out=t)
            np.add(a, t, out=a)
        return self._to_wheels()
