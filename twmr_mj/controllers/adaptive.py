"""Adaptive switching gains for the sliding-mode inner loops (beyond the thesis, issue 17).

The thesis's BSMC and BFSMC keep their switching gain fixed (PSO-tuned for one trajectory and
one robot). Here the gain of each channel follows the first adaptation law of

    F. Plestan, Y. Shtessel, V. Bregeault, A. Poznyak, "New methodologies for adaptive
    sliding mode control", International Journal of Control 83(9), 1907-1919, 2010
    (doi:10.1080/00207179.2010.501385), section 3, eq (9)-(10):

    dK/dt = Kbar |s| sign(|s| - eps)   if K > mu,      dK/dt = mu   if K <= mu,

i.e. the gain grows (at a rate proportional to |s|) while the surface is outside the band
|s| <= eps and decays inside it, so it settles at the smallest value that keeps the surface in
the band instead of at a worst-case bound (less chattering for the same tracking).

**Stability (Plestan et al. 2010, Theorem 1).** For a surface with dynamics
s_dot = Psi(x, t) + Gamma(x, t) u, |Psi| <= Psi_M, 0 < Gamma_m <= Gamma <= Gamma_M (bounds that
exist but need not be known), u = -K sign(s) and the law above with Kbar > 0, eps > 0, mu > 0,
the gain K stays bounded (K <= K* for some K*) and a real sliding mode |s| <= delta is reached
in finite time, with delta = sqrt(eps^2 + Psi_M^2 / (Kbar Gamma_m)). Here, on the nominal
plant, s_dot = -u (``twmr_mj.controllers.sliding``, Gamma = 1) and Psi is what the nominal
E^-1 misses (m, I change, disturbance torque, d != 0, wheel inertia). The loops use
u = K tanh(s / alpha) (BSMC) or K FLC(...) (BFSMC), a boundary-layer version of K sign(s):
inside |s| < alpha the term is no longer discontinuous, so the theorem's finite-time claim
holds only up to the boundary layer (choose eps >= about alpha for BSMC; the band is then
reached, and the ultimate bound is the larger of the two).

**Choices of this implementation (documented, each tested):**

* Kbar = gamma K0 with K0 the table's (e.g. PSO-tuned) gain: ``gamma`` [1/m, 1/rad]
  is a relative rate, so one value fits gains that differ by 50x between trajectories:
  dK/dt = gamma K0 |s| sign(|s| - eps).
* **Bounded gain, projection**: K is clipped to [k_min, k_max] = [k_min_ratio K0,
  k_max_ratio K0] (0 < k_min_ratio <= 1 <= k_max_ratio). The floor k_min replaces the
  mu branch (with k_min > 0 the law's K > mu holds throughout, and the decay stops at the
  floor); the ceiling is not in the paper, whose K* depends on bounds that do not hold when
  the motors saturate. With both, k_min <= K <= k_max at every step whatever s does.
* **No wind-up**: while the actuator clips (``notify_saturation(True)``), more gain cannot
  produce more torque, so the growth of that step is discarded (the decay is kept), in the
  same way the surface's integral is frozen (conditional integration, ``sliding``).
* **Discrete time**: forward Euler on the control grid, with the increment of step n
  committed at step n + 1 (when the saturation of step n is known)::

      r_n     = gamma K0 |s_n| sign(|s_n| - eps)          (0 if r_n > 0 and step n clipped)
      K_{n+1} = min(k_max, max(k_min, K_n + r_n dt))

  Step n uses K_n; K_0 = K0. ``reset`` returns K to K0.

Both channels (v, w) adapt independently, each with its own gamma and eps.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

from twmr_mj.controllers.fuzzy import FuzzySlidingTerm
from twmr_mj.controllers.sliding import BSMC, NominalModel, _check, _SlidingLoop
from twmr_mj.params import RobotParams

__all__ = ["ABFSMC", "ABSMC", "gain_bounds", "make_adaptive", "plestan_rate", "plestan_step"]


def plestan_rate(k0: float, s: float, gamma: float, eps: float) -> float:
    """dK/dt of Plestan et al. 2010 eq (9), Kbar = gamma k0: gamma k0 |s| sign(|s| - eps).

    Args:
        k0: the nominal gain K0 [unit of K].
        s: the sliding variable [unit of s].
        gamma: relative adaptation rate [1/(unit of s · s)].
        eps: half-width of the band |s| <= eps in which the gain decays [unit of s].

    Returns:
        dK/dt [unit of K per s]; 0 exactly on |s| = eps.
    """
    a = abs(s)
    if a > eps:
        return gamma * k0 * a
    if a < eps:
        return -gamma * k0 * a
    return 0.0


def plestan_step(k: float, k0: float, s: float, dt: float, gamma: float, eps: float,
                 k_min: float, k_max: float, saturated: bool = False) -> float:
    """One forward-Euler step of the law with projection onto [k_min, k_max] (module
    docstring); with ``saturated`` a growing step is discarded (no wind-up)."""
    r = plestan_rate(k0, s, gamma, eps)
    if saturated and r > 0.0:
        r = 0.0
    k = k + r * dt
    return k_max if k > k_max else k_min if k < k_min else k


def gain_bounds(k0: float, k_min_ratio: float, k_max_ratio: float) -> tuple[float, float]:
    """(k_min, k_max) = (k_min_ratio k0, k_max_ratio k0), checked: 0 < k_min_ratio <= 1 <=
    k_max_ratio.

    Raises:
        ValueError: a ratio out of range (the message names it).
    """
    lo = _check("k_min_ratio", k_min_ratio)
    hi = _check("k_max_ratio", k_max_ratio)
    if lo > 1.0:
        raise ValueError(f"k_min_ratio = {k_min_ratio}: expected a number in (0, 1] "
                         "(the floor at or below the nominal gain)")
    if hi < 1.0:
        raise ValueError(f"k_max_ratio = {k_max_ratio}: expected a number >= 1 "
                         "(the ceiling at or above the nominal gain)")
    return lo * k0, hi * k0


class _Adaptation:
    """The two channels' gains and their pending increments (shared by ABSMC / ABFSMC)."""

    __slots__ = ("eps_v", "eps_w", "gamma_v", "gamma_w", "k0_v", "k0_w", "k_max_ratio",
                 "k_min_ratio", "k_v", "k_w", "kmax_v", "kmax_w", "kmin_v", "kmin_w", "n_held",
                 "r_v", "r_w")

    def __init__(self, k0_v: float, k0_w: float, gamma_v: float, gamma_w: float,
                 eps_v: float, eps_w: float, k_min_ratio: float, k_max_ratio: float) -> None:
        self.k0_v, self.k0_w = k0_v, k0_w
        self.gamma_v = _check("gamma_v", gamma_v, allow_zero=True)
        self.gamma_w = _check("gamma_w", gamma_w, allow_zero=True)
        self.eps_v = _check("eps_v", eps_v)
        self.eps_w = _check("eps_w", eps_w)
        self.k_min_ratio, self.k_max_ratio = k_min_ratio, k_max_ratio
        self.kmin_v, self.kmax_v = gain_bounds(k0_v, k_min_ratio, k_max_ratio)
        self.kmin_w, self.kmax_w = gain_bounds(k0_w, k_min_ratio, k_max_ratio)
        self.reset()

    def reset(self) -> None:
        self.k_v, self.k_w = self.k0_v, self.k0_w
        self.r_v = self.r_w = 0.0
        self.n_held = 0

    def commit(self, dt: float, saturated: bool) -> None:
        """K_n from K_{n-1} and the pending rates of step n-1 (growth dropped if it clipped)."""
        r_v, r_w = self.r_v, self.r_w
        if saturated and (r_v > 0.0 or r_w > 0.0):
            self.n_held += 1
            r_v = min(r_v, 0.0)
            r_w = min(r_w, 0.0)
        k = self.k_v + r_v * dt
        self.k_v = self.kmax_v if k > self.kmax_v else self.kmin_v if k < self.kmin_v else k
        k = self.k_w + r_w * dt
        self.k_w = self.kmax_w if k > self.kmax_w else self.kmin_w if k < self.kmin_w else k

    def pend(self, s1: float, s2: float) -> None:
        """The rates of this step (committed at the next)."""
        self.r_v = plestan_rate(self.k0_v, s1, self.gamma_v, self.eps_v)
        self.r_w = plestan_rate(self.k0_w, s2, self.gamma_w, self.eps_w)


_ADAPT_DOC = """
        gamma_v, gamma_w: relative adaptation rates [1/m, 1/rad] (>= 0;
            0 = the fixed-gain loop): dK/dt = gamma K0 |s| sign(|s| - eps).
        eps_v, eps_w: the band |s| <= eps inside which the gain decays [m/s, rad/s] (> 0).
        k_min_ratio, k_max_ratio: the gain's bounds as multiples of K0
            (0 < k_min_ratio <= 1 <= k_max_ratio)."""


class _Adaptive(_SlidingLoop):
    """What ABSMC and ABFSMC share: the adaptation state ``_ad`` (set by the subclass, which
    holds its slot), its reset, and the step's gain update before the surfaces. ``_GAINS``
    names the two attributes that hold the gains in use."""

    __slots__ = ()
    _GAINS: tuple[str, str]
    _ad: _Adaptation

    @property
    def adaptation(self) -> _Adaptation:
        """The adaptation state (gains, bounds, rates)."""
        return self._ad

    def reset(self) -> None:
        """Forget all history; the gains return to K0."""
        super().reset()
        if hasattr(self, "_ad"):
            self._ad.reset()
            self._publish()

    def _publish(self) -> None:
        setattr(self, self._GAINS[0], self._ad.k_v)
        setattr(self, self._GAINS[1], self._ad.k_w)

    def _adapt(self, v_c: float, w_c: float, v: float, w: float) -> _Adaptation:
        """K_n from the last step's surfaces (growth held while saturated), published, then
        this step's surfaces, pended for the next step; returns the adaptation."""
        ad = self._ad
        ad.commit(self.dt, self._saturated)  # before _surface consumes the flag
        self._publish()
        self._surface(v_c, w_c, v, w)
        ad.pend(self.s1, self.s2)
        return ad


class ABSMC(_Adaptive, BSMC):
    """BSMC (eq 4.31) with Plestan-adapted switching gains k_v(t), k_w(t) (module docstring).

    Args:
        beta_v, beta_w, alpha, dt, model, s_dot_tau: as :class:`BSMC`.
        k_v, k_w: the nominal (initial) switching gains K0 [m/s^2, rad/s^2] (> 0).
    """ + _ADAPT_DOC + """

    Attributes:
        k_v, k_w: the gains in use this step (K_n), bounded by ``kmin_*``, ``kmax_*``.
        n_held: steps whose gain growth was discarded because the actuator clipped.
        (and those of :class:`BSMC`)

    Raises:
        ValueError: a gain out of range (the message names it).
    """

    __slots__ = ("_ad",)
    _GAINS = ("k_v", "k_w")

    def __init__(
        self, beta_v: float, beta_w: float, k_v: float, k_w: float, alpha: float, dt: float,
        *, gamma_v: float = 2.0, gamma_w: float = 2.0, eps_v: float = 0.02,
        eps_w: float = 0.02, k_min_ratio: float = 0.25, k_max_ratio: float = 4.0,
        model: NominalModel | RobotParams | None = None, s_dot_tau: float = 0.005,
    ) -> None:
        super().__init__(beta_v, beta_w, k_v, k_w, alpha, dt, model=model, s_dot_tau=s_dot_tau)
        self._ad = _Adaptation(self.k_v, self.k_w, gamma_v, gamma_w, eps_v, eps_w,
                               k_min_ratio, k_max_ratio)

    def torque(
        self, v_c: float, w_c: float, v_c_dot: float, w_c_dot: float, v: float, w: float,
    ) -> tuple[float, float]:
        """One control step (arguments and result as :meth:`BSMC.torque`) with K_n."""
        ad = self._adapt(v_c, w_c, v, w)
        alpha = self.alpha
        return self._torque(
            v_c_dot, w_c_dot,
            ad.k_v * math.tanh(self.s1 / alpha), ad.k_w * math.tanh(self.s2 / alpha),
        )


class ABFSMC(_Adaptive):
    """BFSMC (eq 4.42) with Plestan-adapted fuzzy output gains k_u_v(t), k_u_w(t).

    u_i = K_i(t) FLC_i(k_s s_i, k_sdot s_i_dot) with ``FuzzySlidingTerm(k_s, k_sdot, 1)``:
    the output scaling k_u of Table 4.1's FLC is the switching gain that adapts.

    Args:
        beta_v, beta_w, dt, model, s_dot_tau: as :class:`BSMC`.
        k_s_v, k_sdot_v, k_s_w, k_sdot_w: the fuzzy input scalings (``FuzzySlidingTerm``).
        k_u_v, k_u_w: the nominal (initial) output gains K0 [m/s^2, rad/s^2] (> 0).
    """ + _ADAPT_DOC + """

    Attributes:
        k_u_v, k_u_w: the gains in use this step; ``n_held`` as :class:`ABSMC`.
        terms: the two channels' ``FuzzySlidingTerm(k_s, k_sdot, 1)`` (unit output gain).

    Raises:
        ValueError: a gain out of range (the message names it).
    """

    __slots__ = ("_ad", "_f1", "_f2", "k_u_v", "k_u_w", "terms")
    _GAINS = ("k_u_v", "k_u_w")

    def __init__(
        self, beta_v: float, beta_w: float, k_s_v: float, k_sdot_v: float, k_u_v: float,
        k_s_w: float, k_sdot_w: float, k_u_w: float, dt: float, *, gamma_v: float = 2.0,
        gamma_w: float = 2.0, eps_v: float = 0.02, eps_w: float = 0.02,
        k_min_ratio: float = 0.25, k_max_ratio: float = 4.0,
        model: NominalModel | RobotParams | None = None, s_dot_tau: float = 0.005,
    ) -> None:
        super().__init__(beta_v, beta_w, dt, model, s_dot_tau)
        self.k_u_v = _check("k_u_v", k_u_v)
        self.k_u_w = _check("k_u_w", k_u_w)
        self.terms = (FuzzySlidingTerm(k_s_v, k_sdot_v, 1.0),
                      FuzzySlidingTerm(k_s_w, k_sdot_w, 1.0))  # unit output: K_i(t) scales
        self._f1, self._f2 = self.terms[0].fast, self.terms[1].fast
        self._ad = _Adaptation(self.k_u_v, self.k_u_w, gamma_v, gamma_w, eps_v, eps_w,
                               k_min_ratio, k_max_ratio)

    def torque(
        self, v_c: float, w_c: float, v_c_dot: float, w_c_dot: float, v: float, w: float,
    ) -> tuple[float, float]:
        """One control step (arguments and result as :meth:`BSMC.torque`), eq 4.42 with K_n."""
        ad = self._adapt(v_c, w_c, v, w)
        return self._torque(
            v_c_dot, w_c_dot,
            ad.k_v * self._f1(self.s1, self.s1_dot), ad.k_w * self._f2(self.s2, self.s2_dot),
        )


def make_adaptive(name: str, gains: Mapping[str, Mapping[str, float]], dt: float,
                  model: NominalModel | RobotParams | None) -> ABSMC | ABFSMC:
    """``absmc`` / ``abfsmc`` from a scenario's gain tables: the base controller's
    ([gains.bsmc] / [gains.bfsmc], K0 and the rest) and the adaptation's ([gains.<name>])."""
    base = {"absmc": "bsmc", "abfsmc": "bfsmc"}.get(name)
    if base is None:
        raise ValueError(f"controller = {name!r}: expected absmc or abfsmc")
    g, a = dict(gains[base]), dict(gains[name])
    if name == "absmc":
        return ABSMC(g["beta_v"], g["beta_w"], g["k_v"], g["k_w"], g["alpha"], dt, model=model,
                     **a)
    return ABFSMC(g["beta_v"], g["beta_w"], g["k_s_v"], g["k_sdot_v"], g["k_u_v"], g["k_s_w"],
                  g["k_sdot_w"], g["k_u_w"], dt, model=model, **a)
