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
* PI: ``a = kp e_c + ki int(e_c)``, ``tau = E^-1 a``;
* adaptive gains (:mod:`twmr_mj.controllers.adaptive`, Plestan et al. 2010 eq 9):
  ``K_n = clip(K_{n-1} + gamma K0 |s_{n-1}| sign(|s_{n-1}| - eps) dt, k_min, k_max)`` with the
  growth of a clipped step dropped, then BSMC's / BFSMC's torque with K_n.

Buffers are allocated once; each call overwrites the arrays it returns.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from twmr_mj.controllers.adaptive import ABFSMC, ABSMC
from twmr_mj.controllers.backstepping import Backstepping
from twmr_mj.controllers.fuzzy import FuzzySlidingTerm, FuzzySurface, default_surface
from twmr_mj.controllers.sliding import BFSMC, BSMC, NominalModel, PIVelocity
from twmr_mj.lockstep import kernels
from twmr_mj.lockstep.vec import FloatArray

__all__ = [
    "BatchedABFSMC",
    "BatchedABSMC",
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
        # k1, k2, k3 and the seven outputs as the rows of one matrix (kernels.control_step)
        self._K = np.empty((10, n))
        self._K[0], self._K[1], self._K[2] = self.k1, self.k2, self.k3
        self.k1, self.k2, self.k3 = self._K[0], self._K[1], self._K[2]
        self._b = tuple(self._K[3:])

    def command(
        self, x_r: FloatArray, y_r: FloatArray, th_r: FloatArray, v_r: FloatArray,
        w_r: FloatArray, v_r_dot: FloatArray, w_r_dot: FloatArray,
        x: FloatArray, y: FloatArray, th: FloatArray, v: FloatArray, w: FloatArray,
    ) -> tuple[FloatArray, ...]:
        """``(v_c, w_c, v_c_dot, w_c_dot, x_e, y_e, theta_e)``, as ``Backstepping.command``."""
        v_c, w_c, v_c_dot, w_c_dot, x_e, y_e, th_e = self._b
        kernels.backstepping_command(self.k1, self.k2, self.k3, x_r, y_r, th_r, v_r, w_r,
                                     v_r_dot, w_r_dot, x, y, th, v, w, self._b)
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
        self.tau_r, self.tau_l = np.empty(n), np.empty(n)

    def notify_saturation(self, saturated: np.ndarray) -> None:
        """Per simulation: was the torque last returned clipped (freezes that increment)."""
        np.copyto(self.saturated, saturated)

    def _pack(self, floats: tuple[str, ...]) -> None:
        """Move the per-simulation arrays into one matrix per dtype (``kernels.pack``)."""
        self._F = kernels.pack(self, floats, self.n, np.float64)
        self._I = kernels.pack(self, kernels.INNER_INTS, self.n, np.int64)
        self._B = kernels.pack(self, kernels.INNER_BOOLS, self.n, np.bool_)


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
        self._has_prev = False


class BatchedBSMC(_BatchedSliding):
    """:class:`~twmr_mj.controllers.sliding.BSMC` (eq 4.23-4.31) over n simulations."""

    def __init__(self, beta_v: Sequence[float], beta_w: Sequence[float], k_v: Sequence[float],
                 k_w: Sequence[float], alpha: Sequence[float], dt: float, *,
                 model: NominalModel | None = None, s_dot_tau: float = 0.005) -> None:
        for args in zip(beta_v, beta_w, k_v, k_w, alpha, strict=True):
            BSMC(*args, dt, model=model, s_dot_tau=s_dot_tau)  # the scalar checks
        super().__init__(beta_v, beta_w, dt, model, s_dot_tau)
        self.k_v, self.k_w, self.alpha = _col(k_v), _col(k_w), _col(alpha)
        self._pack(kernels.BSMC_FLOATS)
        self._scalars = (float(self.dt), float(self._g), float(self._inv_dt), float(self._c_v),
                         float(self._c_w))
        self._prm = kernels.bsmc_args(self._F, self._I, self._B, *self._scalars)

    def torque(self, v_c: FloatArray, w_c: FloatArray, v_c_dot: FloatArray,
               w_c_dot: FloatArray, v: FloatArray, w: FloatArray) -> tuple[FloatArray, FloatArray]:
        """``(tau_R, tau_L)`` as ``BSMC.torque`` (u = k tanh(s / alpha))."""
        kernels.bsmc_torque(self._has_prev, self._prm, v_c, w_c, v_c_dot, w_c_dot, v, w)
        self._has_prev = True
        return self.tau_r, self.tau_l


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
        self._gains = (self._k_s, self._k_sdot, self._k_out)
        self._table = np.ascontiguousarray(np.asarray(flc._table, dtype=np.float64).ravel())
        self._nn, self._last, self._inv_step = int(flc._n), int(flc._last), float(flc._inv_step)
        self._lookup = (self._table, self._nn, self._last, self._inv_step)

    def __call__(self, s: FloatArray, s_dot: FloatArray, out: FloatArray) -> FloatArray:
        """``out = k_out FLC(k_s s, k_sdot s_dot)`` (clamped inputs, bilinear lookup)."""
        kernels.fuzzy_term(*self._lookup, *self._gains, s, s_dot, out)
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
        if u1._lookup[1:] != u2._lookup[1:] or not np.array_equal(u1._table, u2._table):
            raise ValueError("BatchedBFSMC: both fuzzy terms need the same surface")
        self._u1, self._u2 = u1, u2
        self.ks_v, self.ksd_v, self.ko_v = u1._gains
        self.ks_w, self.ksd_w, self.ko_w = u2._gains
        self._pack(kernels.BFSMC_FLOATS)
        self._scalars = (float(self.dt), float(self._g), float(self._inv_dt), float(self._c_v),
                         float(self._c_w), *u1._lookup)
        self._prm = kernels.bfsmc_args(self._F, self._I, self._B, *self._scalars)

    def torque(self, v_c: FloatArray, w_c: FloatArray, v_c_dot: FloatArray,
               w_c_dot: FloatArray, v: FloatArray, w: FloatArray) -> tuple[FloatArray, FloatArray]:
        """``(tau_R, tau_L)`` as ``BFSMC.torque``."""
        kernels.bfsmc_torque(self._has_prev, self._prm, v_c, w_c, v_c_dot, w_c_dot, v, w)
        self._has_prev = True
        return self.tau_r, self.tau_l


def _dt(dt: float | None) -> float:
    if dt is None:
        raise ValueError("an empty batched adaptive loop needs dt")
    return dt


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
        self._pack(kernels.PI_FLOATS)
        self._scalars = (float(self.dt), float(self._c_v), float(self._c_w))
        self._prm = kernels.pi_args(self._F, self._I, self._B, *self._scalars)

    def torque(self, v_c: FloatArray, w_c: FloatArray, v_c_dot: FloatArray,
               w_c_dot: FloatArray, v: FloatArray, w: FloatArray) -> tuple[FloatArray, FloatArray]:
        """``(tau_R, tau_L)`` as ``PIVelocity.torque`` (v_c_dot, w_c_dot unused)."""
        kernels.pi_torque(self._prm, v_c, w_c, v, w)
        return self.tau_r, self.tau_l


class _BatchedAdaptive(_BatchedInner):
    """The adaptation state of ``adaptive._Adaptation`` over n simulations, copied from the
    scalar twins (one ``ABSMC`` / ``ABFSMC`` per simulation, which made every check): the
    gains in use k_v, k_w (K_n), the pending rates r_v, r_w, K0, gamma, eps and the bounds,
    and n_held. The sliding state (``_BatchedSliding``'s arrays) is laid out here from the
    twins' constants (E^-1, dt, the s_dot filter) rather than from a nominal model."""

    def __init__(self, twins: Sequence[ABSMC | ABFSMC], t0: ABSMC | ABFSMC) -> None:
        same = ("dt", "_g", "_inv_dt", "_c_v", "_c_w")
        for t in twins:
            if any(getattr(t, a) != getattr(t0, a) for a in same):
                raise ValueError("batched adaptive loop: every controller needs the same dt, "
                                 "s_dot filter and nominal model")
        self._init_state([t.beta_v for t in twins], [t.beta_w for t in twins], t0)
        ads = [t.adaptation for t in twins]
        self.k_v, self.k_w = _col([a.k0_v for a in ads]), _col([a.k0_w for a in ads])
        self.r_v, self.r_w = np.zeros(self.n), np.zeros(self.n)
        for name in ("k0_v", "k0_w", "gamma_v", "gamma_w", "eps_v", "eps_w", "kmin_v",
                     "kmax_v", "kmin_w", "kmax_w"):
            setattr(self, name, _col([getattr(a, name) for a in ads]))
        self.n_held = np.zeros(self.n, dtype=np.int64)

    def _init_state(self, beta_v: list[float], beta_w: list[float], t0: ABSMC | ABFSMC) -> None:
        n = len(beta_v)
        self.n = n
        self.dt = t0.dt
        self._c_v, self._c_w = t0._c_v, t0._c_w
        self._g, self._inv_dt = t0._g, t0._inv_dt
        self.beta_v, self.beta_w = _col(beta_v), _col(beta_w)
        for name in ("e_v", "e_w", "int_v", "int_w", "_inc_v", "_inc_w", "s1", "s2", "s1_dot",
                     "s2_dot", "u1", "u2"):
            setattr(self, name, np.zeros(n))
        self.saturated = np.zeros(n, dtype=bool)
        self.n_frozen = np.zeros(n, dtype=np.int64)
        self.tau_r, self.tau_l = np.empty(n), np.empty(n)
        self._has_prev = False

    def _pack_adaptive(self, floats: tuple[str, ...]) -> None:
        self._F = kernels.pack(self, floats, self.n, np.float64)
        self._I = kernels.pack(self, kernels.ADAPTIVE_INTS, self.n, np.int64)
        self._B = kernels.pack(self, kernels.INNER_BOOLS, self.n, np.bool_)


class BatchedABSMC(_BatchedAdaptive):
    """:class:`~twmr_mj.controllers.adaptive.ABSMC` over n simulations (one scalar twin per
    simulation gives its gains and law); ``k_v``, ``k_w`` are the gains in use (K_n)."""

    def __init__(self, twins: Sequence[ABSMC], dt: float | None = None) -> None:
        """``twins``: one scalar ABSMC per simulation; none (an empty loop) needs ``dt``."""
        super().__init__(twins, twins[0] if twins else ABSMC(1.0, 1.0, 1.0, 1.0, 1.0,
                                                             _dt(dt)))
        self.alpha = _col([t.alpha for t in twins])
        self._pack_adaptive(kernels.ABSMC_FLOATS)
        self._scalars = (float(self.dt), float(self._g), float(self._inv_dt), float(self._c_v),
                         float(self._c_w))
        self._prm = kernels.absmc_args(self._F, self._I, self._B, *self._scalars)

    def torque(self, v_c: FloatArray, w_c: FloatArray, v_c_dot: FloatArray,
               w_c_dot: FloatArray, v: FloatArray, w: FloatArray) -> tuple[FloatArray, FloatArray]:
        """``(tau_R, tau_L)`` as ``ABSMC.torque``."""
        kernels.absmc_torque(self._has_prev, self._prm, v_c, w_c, v_c_dot, w_c_dot, v, w)
        self._has_prev = True
        return self.tau_r, self.tau_l


class BatchedABFSMC(_BatchedAdaptive):
    """:class:`~twmr_mj.controllers.adaptive.ABFSMC` over n simulations (scalar twins as
    :class:`BatchedABSMC`); ``k_v``, ``k_w`` are the fuzzy output gains in use (K_n)."""

    def __init__(self, twins: Sequence[ABFSMC], dt: float | None = None) -> None:
        """``twins``: one scalar ABFSMC per simulation; none (an empty loop) needs ``dt``."""
        t0 = twins[0] if twins else ABFSMC(1.0, 1.0, 1.0, 0.01, 1.0, 1.0, 0.01, 1.0, _dt(dt))
        super().__init__(twins, t0)
        t1, t2 = [t.terms[0] for t in twins], [t.terms[1] for t in twins]
        flc = t0.terms[0]._flc
        u1 = BatchedFuzzyTerm([t.k_s for t in t1], [t.k_sdot for t in t1], [1.0] * self.n,
                              flc)
        u2 = BatchedFuzzyTerm([t.k_s for t in t2], [t.k_sdot for t in t2], [1.0] * self.n,
                              flc)
        if any(t._flc is not flc for t in (*t1, *t2)):
            raise ValueError("BatchedABFSMC: every fuzzy term needs the same surface")
        self.ks_v, self.ksd_v, self.ko_v = u1._gains
        self.ks_w, self.ksd_w, self.ko_w = u2._gains
        self._pack_adaptive(kernels.ABFSMC_FLOATS)
        self._scalars = (float(self.dt), float(self._g), float(self._inv_dt), float(self._c_v),
                         float(self._c_w), *u1._lookup)
        self._prm = kernels.abfsmc_args(self._F, self._I, self._B, *self._scalars)

    def torque(self, v_c: FloatArray, w_c: FloatArray, v_c_dot: FloatArray,
               w_c_dot: FloatArray, v: FloatArray, w: FloatArray) -> tuple[FloatArray, FloatArray]:
        """``(tau_R, tau_L)`` as ``ABFSMC.torque``."""
        kernels.abfsmc_torque(self._has_prev, self._prm, v_c, w_c, v_c_dot, w_c_dot, v, w)
        self._has_prev = True
        return self.tau_r, self.tau_l
