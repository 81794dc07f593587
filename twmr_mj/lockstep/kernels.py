"""Compiled per-element kernels of the lockstep engine (numba, ``nopython``).

The lockstep classes (:mod:`~twmr_mj.lockstep.controllers`, :mod:`~twmr_mj.lockstep.estimator`)
and the engine's step (:mod:`~twmr_mj.lockstep.engine`) keep their state in arrays of one
element per simulation; each hot method hands those arrays to one kernel here, which runs the
scalar formulas element by element. Why compiled: a control step for n robots was about 100
numpy calls of width n, 250-400 us of interpreter time whatever n is, against 5 us per robot
for ``mj_step``; a PSO swarm of 30 robots spent 70 % of its time there.

Layout: each stage (sense, EKF predict, update, backstepping, one inner loop, actuator) is one
loop over the simulations, its arguments unpacked once before the loop (a tuple unpacked inside
a numba loop costs a reference-count pair per array and simulation: 1-2 us per robot-step,
measured). :func:`control_step` calls the stages in the scalar loop's order, one control step
(:func:`twmr_mj.lockstep.fused.run_steps` calls it for every step of a block, with the
physics, so its arguments are unboxed once per block; about 0.23 us per robot, ``mj_step``
is about 5 us); the lockstep classes call the same stages on their own arrays, so the tests
of the classes against the scalar controllers test the engine's formulas too.

Compiled once per machine: ``cache=True`` keeps the machine code beside this file in
``__pycache__`` (or in numba's user cache folder where that is read-only); the first batch run
after an install or an edit compiles for about 30 s (2026-12-22), later processes load it in
about 1 s.

Bit-exactness with the scalar loop (``loop.run``, Python floats and ``math``):

* every formula keeps the scalar method's order of operations (the expressions are copied from
  it); numba does not reassociate or contract ``a * b + c`` into a fused multiply-add unless
  ``fastmath`` is set (it is not), so + - * / and sqrt round as CPython's do;
* ``math.cos``, ``sin``, ``atan2``, ``tanh`` and ``np.fmod`` compile to the C library's functions,
  the ones CPython's ``math`` calls (measured equal on 10^5 random inputs; the tests compare
  whole runs bit for bit). ``math.hypot`` is the exception (CPython has its own algorithm):
  :func:`hypot` ports it;
* ``error_model="numpy"``: a float division by zero gives inf/nan, as the numpy code it
  replaces did, instead of raising.

A NaN reaching the fuzzy lookup gives NaN (the table index of NaN is undefined: the kernel
checks it); the engine stops a run on a non-finite state before its controllers run, so only
the unit tests see this.
"""

from __future__ import annotations

import math

import numba
import numpy as np

__all__ = [
    "abfsmc_torque",
    "absmc_torque",
    "backstepping_command",
    "bfsmc_torque",
    "bsmc_torque",
    "ekf_predict",
    "ekf_update",
    "fuzzy_term",
    "pi_torque",
    "wrap_angle",
]

PI = math.pi
TAU = math.tau

_jit = numba.njit(cache=True, error_model="numpy", nogil=True)


@_jit
def wrap_angle(a: float) -> float:
    """``angles.wrap_angle``: fmod by the float 2 pi (exact), then one exact correction by
    2 pi (Sterbenz) into (-pi, pi]: the unique float there that differs from the input by an
    integer multiple of the float 2 pi, bit for bit what ``math.remainder`` gives."""
    a = np.fmod(a, TAU)  # exact (numba has no math.fmod)
    if a > PI:
        a -= TAU
    if a <= -PI:
        a += TAU
    return a


DBL_MIN = 2.2250738585072014e-308
"""The smallest positive normal double (C's DBL_MIN)."""


@_jit
def _two_square(a):  # type: ignore[no-untyped-def]
    """(hi, lo) with hi = fl(a * a) and hi + lo = a * a exactly (Dekker's product with
    Veltkamp's split), while a * a does not underflow; the lo of an exact product is unique,
    so an fma gives the same pair. For |a| < 1 (the scaled coordinates) it cannot overflow;
    where it underflows (a coordinate below about 1e-154 times the other) lo may not be exact,
    but it is then far below the last bit of the sum it joins (>= 1), so the norm is the same."""
    c = 134217729.0 * a  # 2^27 + 1
    a_hi = c - (c - a)
    a_lo = a - a_hi
    hi = a * a
    lo = ((a_hi * a_hi - hi) + a_hi * a_lo + a_lo * a_hi) + a_lo * a_lo
    return hi, lo


@_jit
def _norm2(x, y, m):  # type: ignore[no-untyped-def]
    """sqrt(x^2 + y^2) for finite x, y >= 0 with m = max(x, y) > 0 a normal number: CPython's
    ``vector_norm`` (Modules/mathmodule.c) for two coordinates: power-of-two scaling to
    [0.5, 1), exact squares, a Neumaier sum started at 1.0, and one differential correction
    of the square root."""
    scale = math.ldexp(1.0, -math.frexp(m)[1])
    csum, frac1, frac2 = 1.0, 0.0, 0.0
    for v in (x * scale, y * scale):
        hi, lo = _two_square(v)
        s = csum + hi
        frac2 += (csum - s) + hi  # the fast two-sum's error: |csum| >= |hi| always
        csum = s
        frac1 += lo
    h = math.sqrt(csum - 1.0 + (frac1 + frac2))
    hi, lo = _two_square(h)
    hi, lo = -hi, -lo  # the exact square of h, subtracted
    s = csum + hi
    frac2 += (csum - s) + hi
    csum = s
    frac1 += lo
    h += (csum - 1.0 + (frac1 + frac2)) / (2.0 * h)
    return h / scale


@_jit
def hypot(x: float, y: float) -> float:
    """``math.hypot(x, y)`` bit for bit: CPython computes it with its own algorithm (faithful,
    almost always correctly rounded), which differs from the C library's ``hypot`` (numba's)
    in the last bit on about 0.5 % of inputs here; the scalar loop's tracking error uses
    ``math.hypot``. Equal to it bit for bit on 1.4 x 10^6 random pairs over 1e-300..1e300 and
    on every pair of the special values (tests/test_lockstep_hypot.py)."""
    x, y = abs(x), abs(y)
    found_nan = x != x or y != y
    m = 0.0  # as CPython: the largest, NaN never taken
    if x > m:
        m = x
    if y > m:
        m = y
    if math.isinf(m):
        return m
    if found_nan:
        return math.nan
    if m == 0.0:
        return m
    if math.frexp(m)[1] < -1023:  # 2^-1024 and below: ldexp(1.0, -e) would overflow
        return DBL_MIN * _norm2(x / DBL_MIN, y / DBL_MIN, m / DBL_MIN)
    return _norm2(x, y, m)


@_jit
def hypot_into(out, xs, ys):  # type: ignore[no-untyped-def]
    """``out[i] = math.hypot(xs[i], ys[i])`` (:func:`hypot`) over 1-d float arrays [m]."""
    for i in range(out.shape[0]):
        out[i] = hypot(xs[i], ys[i])
    return out


@_jit
def _all(n):  # type: ignore[no-untyped-def]
    """(active, bad) masks that let every simulation through."""
    return np.ones(n, dtype=np.bool_), np.zeros(n, dtype=np.int64)


# ---- outer loop: Kanayama backstepping (eq 4.4-4.20) ---------------------------------------
@_jit
def _backstepping(k1, k2, k3, x_r, y_r, th_r, v_r, w_r, v_r_dot, w_r_dot, x, y, th, v, w,
                  out, active, bad):  # type: ignore[no-untyped-def]
    """``Backstepping.command`` per element: out = (v_c, w_c, v_c_dot, w_c_dot, x_e, y_e,
    theta_e) (eq 4.5-4.7, 4.13, 4.18)."""
    v_c, w_c, v_c_dot, w_c_dot, x_e, y_e, th_e = out
    for i in range(k1.shape[0]):
        if not active[i] or bad[i]:
            continue
        c = math.cos(th[i])
        s = math.sin(th[i])
        dx = x_r[i] - x[i]
        dy = y_r[i] - y[i]
        xe = c * dx + s * dy                                       # eq 4.5
        ye = c * dy - s * dx                                       # eq 4.6
        te = wrap_angle(th_r[i] - th[i])                           # eq 4.7
        ce = math.cos(te)
        se = math.sin(te)
        q = k2[i] * ye + k3[i] * se
        vr = v_r[i]
        wi = w[i]
        vrce = vr * ce
        v_c[i] = vrce + k1[i] * xe                                 # eq 4.18
        w_c[i] = w_r[i] + vr * q
        xe_dot = wi * ye + vrce - v[i]                             # eq 4.13
        vrse = vr * se
        ye_dot = vrse - wi * xe
        te_dot = w_r[i] - wi
        v_c_dot[i] = v_r_dot[i] * ce - vrse * te_dot + k1[i] * xe_dot
        w_c_dot[i] = w_r_dot[i] + v_r_dot[i] * q + vr * (k2[i] * ye_dot + k3[i] * ce * te_dot)
        x_e[i] = xe
        y_e[i] = ye
        th_e[i] = te


@_jit
def backstepping_command(k1, k2, k3, x_r, y_r, th_r, v_r, w_r, v_r_dot, w_r_dot, x, y, th,
                         v, w, out):  # type: ignore[no-untyped-def]
    """:func:`_backstepping` for every element."""
    active, bad = _all(k1.shape[0])
    _backstepping(k1, k2, k3, x_r, y_r, th_r, v_r, w_r, v_r_dot, w_r_dot, x, y, th, v, w, out,
                  active, bad)


# ---- inner loops (sliding._InnerLoop, _SlidingLoop, BSMC, BFSMC, PIVelocity) ---------------
# Each stage runs the controller's simulations lo <= i < hi of the step arrays (v_c, w_c,
# v_c_dot, w_c_dot, v, w, tau_r, tau_l) at its own index li = i - lo; ``prm`` is the lockstep
# class's ``_prm``, whose first entry is its state tuple (saturated, n_frozen, int_v, int_w,
# inc_v, inc_w, e_v, e_w, ...).
@_jit
def _fuzzy(table, nn, last, inv_step, k_s, k_sdot, k_out, s, s_dot):  # type: ignore[no-untyped-def]
    """``k_out FLC(k_s s, k_sdot s_dot)``: clamped inputs, bilinear lookup in the Table 4.1
    surface (``FuzzySurface.evaluator``'s arithmetic)."""
    x = k_s * s
    y = k_sdot * s_dot
    if x != x or y != y:
        return math.nan
    x = -1.0 if x < -1.0 else (1.0 if x > 1.0 else x)
    y = -1.0 if y < -1.0 else (1.0 if y > 1.0 else y)
    x = (x + 1.0) * inv_step
    y = (y + 1.0) * inv_step
    i = min(int(x), last)
    j = min(int(y), last)
    fx = x - i
    fy = y - j
    k = i * nn + j
    t00 = table[k]
    lo = t00 + (table[k + 1] - t00) * fy
    k += nn
    t10 = table[k]
    hi = t10 + (table[k + 1] - t10) * fy
    return k_out * (lo + (hi - lo) * fx)


@numba.njit(cache=True, error_model="numpy", nogil=True, inline="always")
def _errors(li, i, st, dt, v_c, w_c, v, w):  # type: ignore[no-untyped-def]
    """Every inner loop's first part for simulation i at its controller's index li: commit
    the previous increment unless saturated (conditional integration), e_c (eq 4.21) and the
    new rectangle-rule increment. Returns (e_v, e_w)."""
    sat, n_frozen, int_v, int_w, inc_v, inc_w, e_v, e_w = (st[0], st[1], st[2], st[3], st[4],
                                                           st[5], st[6], st[7])
    if sat[li]:
        n_frozen[li] += 1
        sat[li] = False
    else:
        int_v[li] = int_v[li] + inc_v[li]
        int_w[li] = int_w[li] + inc_w[li]
    ev = v_c[i] - v[i]
    ew = w_c[i] - w[i]
    e_v[li] = ev
    e_w[li] = ew
    inc_v[li] = ev * dt
    inc_w[li] = ew * dt
    return ev, ew


@numba.njit(cache=True, error_model="numpy", nogil=True, inline="always")
def _errors_surface(li, i, has_prev, st, dt, g, inv_dt, beta_v, beta_w, v_c, w_c, v, w):  # type: ignore[no-untyped-def]
    """The sliding loops' shared part: :func:`_errors`, then the PI surface s = e_c +
    beta int(e_c) (eq 4.23) and the filtered s_dot. Returns (e_v, e_w)."""
    int_v, int_w, s1, s2, s1_dot, s2_dot = st[2], st[3], st[8], st[9], st[10], st[11]
    ev, ew = _errors(li, i, st, dt, v_c, w_c, v, w)
    new = ev + beta_v[li] * int_v[li]
    if has_prev:
        s1_dot[li] = s1_dot[li] + g * ((new - s1[li]) * inv_dt - s1_dot[li])
    s1[li] = new
    new = ew + beta_w[li] * int_w[li]
    if has_prev:
        s2_dot[li] = s2_dot[li] + g * ((new - s2[li]) * inv_dt - s2_dot[li])
    s2[li] = new
    return ev, ew


@_jit
def _bsmc(has_prev, prm, lo, hi, v_c, w_c, v_c_dot, w_c_dot, v, w, tau_r, tau_l, active,
          bad):  # type: ignore[no-untyped-def]
    """``BSMC.torque`` (eq 4.31, u = k tanh(s / alpha), tau = E^-1 [v_c_dot + beta e_c + u],
    eq 4.29)."""
    st, dt, g, inv_dt, c_v, c_w, beta_v, beta_w, k_v, k_w, alpha = prm
    s1, s2, u1, u2 = st[8], st[9], st[12], st[13]
    for li in range(hi - lo):
        i = lo + li
        if not active[i] or bad[i]:
            continue
        ev, ew = _errors_surface(li, i, has_prev, st, dt, g, inv_dt, beta_v, beta_w, v_c, w_c,
                                 v, w)
        u1[li] = k_v[li] * math.tanh(s1[li] / alpha[li])
        u2[li] = k_w[li] * math.tanh(s2[li] / alpha[li])
        tv = c_v * (v_c_dot[i] + beta_v[li] * ev + u1[li])
        tw = c_w * (w_c_dot[i] + beta_w[li] * ew + u2[li])
        tau_r[i] = tv + tw
        tau_l[i] = tv - tw


@_jit
def _bfsmc(has_prev, prm, lo, hi, v_c, w_c, v_c_dot, w_c_dot, v, w, tau_r, tau_l, active,
           bad):  # type: ignore[no-untyped-def]
    """``BFSMC.torque`` (eq 4.42: u = -k_u FLC(k_s s, k_sdot s_dot) on both channels)."""
    st, dt, g, inv_dt, c_v, c_w, beta_v, beta_w, table, nn, last, inv_step, fv, fw = prm
    s1, s2, s1_dot, s2_dot, u1, u2 = st[8], st[9], st[10], st[11], st[12], st[13]
    ks_v, ksd_v, ko_v = fv
    ks_w, ksd_w, ko_w = fw
    for li in range(hi - lo):
        i = lo + li
        if not active[i] or bad[i]:
            continue
        ev, ew = _errors_surface(li, i, has_prev, st, dt, g, inv_dt, beta_v, beta_w, v_c, w_c,
                                 v, w)
        u1[li] = _fuzzy(table, nn, last, inv_step, ks_v[li], ksd_v[li], ko_v[li], s1[li],
                        s1_dot[li])
        u2[li] = _fuzzy(table, nn, last, inv_step, ks_w[li], ksd_w[li], ko_w[li], s2[li],
                        s2_dot[li])
        tv = c_v * (v_c_dot[i] + beta_v[li] * ev + u1[li])
        tw = c_w * (w_c_dot[i] + beta_w[li] * ew + u2[li])
        tau_r[i] = tv + tw
        tau_l[i] = tv - tw


@_jit
def _pi(prm, lo, hi, v_c, w_c, v, w, tau_r, tau_l, active, bad):  # type: ignore[no-untyped-def]
    """``PIVelocity.torque``: a = kp e_c + ki int(e_c), tau = E^-1 a."""
    st, dt, c_v, c_w, kp_v, ki_v, kp_w, ki_w = prm
    int_v, int_w = st[2], st[3]
    for li in range(hi - lo):
        i = lo + li
        if not active[i] or bad[i]:
            continue
        ev, ew = _errors(li, i, st, dt, v_c, w_c, v, w)
        tv = c_v * (kp_v[li] * ev + ki_v[li] * int_v[li])
        tw = c_w * (kp_w[li] * ew + ki_w[li] * int_w[li])
        tau_r[i] = tv + tw
        tau_l[i] = tv - tw


@_jit
def _notify(flag, lo, hi, sat):  # type: ignore[no-untyped-def]
    """The inner loop's conditional integration: was this step's torque clipped (``flag`` is
    the loop's own saturation flags, ``prm[0][0]`` of its ``*_args``: one boolean array type
    for every loop, so this compiles once, not once per loop's ``prm`` tuple type)."""
    for li in range(hi - lo):
        flag[li] = sat[lo + li]


# ---- adaptive switching gains (controllers.adaptive: Plestan et al. 2010 eq 9) -------------
# ``ad`` = (r_v, r_w, k0_v, k0_w, gamma_v, gamma_w, eps_v, eps_w, kmin_v, kmax_v, kmin_w,
# kmax_w, n_held): the pending rates, the law's constants and bounds, the held-growth count.
@_jit
def _plestan_rate(k0, s, gamma, eps):  # type: ignore[no-untyped-def]
    """``adaptive.plestan_rate``: gamma k0 |s| sign(|s| - eps) (0 on |s| = eps and for NaN)."""
    a = abs(s)
    if a > eps:
        return gamma * k0 * a
    if a < eps:
        return -gamma * k0 * a
    return 0.0


@numba.njit(cache=True, error_model="numpy", nogil=True, inline="always")
def _adapt_commit(li, saturated, ad, dt, k_v, k_w):  # type: ignore[no-untyped-def]
    """``_Adaptation.commit``: K_n = clip(K_{n-1} + r_{n-1} dt, k_min, k_max), the growth of a
    step whose torque clipped dropped (no wind-up)."""
    r_v, r_w, kmin_v, kmax_v, kmin_w, kmax_w, n_held = (ad[0], ad[1], ad[8], ad[9], ad[10],
                                                        ad[11], ad[12])
    rv = r_v[li]
    rw = r_w[li]
    if saturated and (rv > 0.0 or rw > 0.0):
        n_held[li] += 1
        rv = 0.0 if 0.0 < rv else rv  # Python's min(rv, 0.0)
        rw = 0.0 if 0.0 < rw else rw
    k = k_v[li] + rv * dt
    hi = kmax_v[li]
    lo = kmin_v[li]
    k_v[li] = hi if k > hi else (lo if k < lo else k)
    k = k_w[li] + rw * dt
    hi = kmax_w[li]
    lo = kmin_w[li]
    k_w[li] = hi if k > hi else (lo if k < lo else k)


@numba.njit(cache=True, error_model="numpy", nogil=True, inline="always")
def _adapt_pend(li, ad, s1, s2):  # type: ignore[no-untyped-def]
    """``_Adaptation.pend``: this step's rates, committed at the next."""
    ad[0][li] = _plestan_rate(ad[2][li], s1, ad[4][li], ad[6][li])
    ad[1][li] = _plestan_rate(ad[3][li], s2, ad[5][li], ad[7][li])


@_jit
def _absmc(has_prev, prm, lo, hi, v_c, w_c, v_c_dot, w_c_dot, v, w, tau_r, tau_l, active,
           bad):  # type: ignore[no-untyped-def]
    """``ABSMC.torque``: commit K_n (saturation of the last step), the surfaces, pend the
    rates, then BSMC's torque with u = K_n tanh(s / alpha) (eq 4.31)."""
    st, dt, g, inv_dt, c_v, c_w, beta_v, beta_w, k_v, k_w, alpha, ad = prm
    sat, s1, s2, u1, u2 = st[0], st[8], st[9], st[12], st[13]
    for li in range(hi - lo):
        i = lo + li
        if not active[i] or bad[i]:
            continue
        _adapt_commit(li, sat[li], ad, dt, k_v, k_w)  # before _errors consumes the flag
        ev, ew = _errors_surface(li, i, has_prev, st, dt, g, inv_dt, beta_v, beta_w, v_c, w_c,
                                 v, w)
        _adapt_pend(li, ad, s1[li], s2[li])
        u1[li] = k_v[li] * math.tanh(s1[li] / alpha[li])
        u2[li] = k_w[li] * math.tanh(s2[li] / alpha[li])
        tv = c_v * (v_c_dot[i] + beta_v[li] * ev + u1[li])
        tw = c_w * (w_c_dot[i] + beta_w[li] * ew + u2[li])
        tau_r[i] = tv + tw
        tau_l[i] = tv - tw


@_jit
def _abfsmc(has_prev, prm, lo, hi, v_c, w_c, v_c_dot, w_c_dot, v, w, tau_r, tau_l, active,
            bad):  # type: ignore[no-untyped-def]
    """``ABFSMC.torque``: as :func:`_absmc` with u_i = K_i FLC_i(k_s s, k_sdot s_dot) (unit
    output gain, eq 4.42)."""
    (st, dt, g, inv_dt, c_v, c_w, beta_v, beta_w, table, nn, last, inv_step, fv, fw, k_v, k_w,
     ad) = prm
    sat, s1, s2, s1_dot, s2_dot, u1, u2 = st[0], st[8], st[9], st[10], st[11], st[12], st[13]
    ks_v, ksd_v, ko_v = fv
    ks_w, ksd_w, ko_w = fw
    for li in range(hi - lo):
        i = lo + li
        if not active[i] or bad[i]:
            continue
        _adapt_commit(li, sat[li], ad, dt, k_v, k_w)
        ev, ew = _errors_surface(li, i, has_prev, st, dt, g, inv_dt, beta_v, beta_w, v_c, w_c,
                                 v, w)
        _adapt_pend(li, ad, s1[li], s2[li])
        u1[li] = k_v[li] * _fuzzy(table, nn, last, inv_step, ks_v[li], ksd_v[li], ko_v[li],
                                  s1[li], s1_dot[li])
        u2[li] = k_w[li] * _fuzzy(table, nn, last, inv_step, ks_w[li], ksd_w[li], ko_w[li],
                                  s2[li], s2_dot[li])
        tv = c_v * (v_c_dot[i] + beta_v[li] * ev + u1[li])
        tw = c_w * (w_c_dot[i] + beta_w[li] * ew + u2[li])
        tau_r[i] = tv + tw
        tau_l[i] = tv - tw


@_jit
def absmc_torque(has_prev, prm, v_c, w_c, v_c_dot, w_c_dot, v, w):  # type: ignore[no-untyped-def]
    """ABSMC over all of the controller's elements."""
    n = v_c.shape[0]
    lo = n - n  # an int64: a literal 0 would compile the stage once more (Literal[int])
    active, bad = _all(n)
    st = prm[0]
    _absmc(has_prev, prm, lo, n, v_c, w_c, v_c_dot, w_c_dot, v, w, st[14], st[15], active, bad)


@_jit
def abfsmc_torque(has_prev, prm, v_c, w_c, v_c_dot, w_c_dot, v, w):  # type: ignore[no-untyped-def]
    """ABFSMC over all of the controller's elements."""
    n = v_c.shape[0]
    lo = n - n  # an int64: a literal 0 would compile the stage once more (Literal[int])
    active, bad = _all(n)
    st = prm[0]
    _abfsmc(has_prev, prm, lo, n, v_c, w_c, v_c_dot, w_c_dot, v, w, st[14], st[15], active,
            bad)


@_jit
def bsmc_torque(has_prev, prm, v_c, w_c, v_c_dot, w_c_dot, v, w):  # type: ignore[no-untyped-def]
    """BSMC over all of the controller's elements (torques into its state's tau_r, tau_l)."""
    n = v_c.shape[0]
    lo = n - n  # an int64: a literal 0 would compile the stage once more (Literal[int])
    active, bad = _all(n)
    st = prm[0]
    _bsmc(has_prev, prm, lo, n, v_c, w_c, v_c_dot, w_c_dot, v, w, st[14], st[15], active, bad)


@_jit
def bfsmc_torque(has_prev, prm, v_c, w_c, v_c_dot, w_c_dot, v, w):  # type: ignore[no-untyped-def]
    """BFSMC over all of the controller's elements."""
    n = v_c.shape[0]
    lo = n - n  # an int64: a literal 0 would compile the stage once more (Literal[int])
    active, bad = _all(n)
    st = prm[0]
    _bfsmc(has_prev, prm, lo, n, v_c, w_c, v_c_dot, w_c_dot, v, w, st[14], st[15], active, bad)


@_jit
def pi_torque(prm, v_c, w_c, v, w):  # type: ignore[no-untyped-def]
    """PI over all of the controller's elements."""
    n = v_c.shape[0]
    lo = n - n  # an int64: a literal 0 would compile the stage once more (Literal[int])
    active, bad = _all(n)
    st = prm[0]
    _pi(prm, lo, n, v_c, w_c, v, w, st[8], st[9], active, bad)


@_jit
def fuzzy_term(table, nn, last, inv_step, k_s, k_sdot, k_out, s, s_dot, out):  # type: ignore[no-untyped-def]
    """``out[i] = k_out FLC(k_s s, k_sdot s_dot)`` for every element."""
    for i in range(s.shape[0]):
        out[i] = _fuzzy(table, nn, last, inv_step, k_s[i], k_sdot[i], k_out[i], s[i], s_dot[i])


# ---- the pose EKF (estimator.EKF, section 4.5) ----------------------------------------------
@_jit
def _ekf_predict(prm, v, w, active, bad):  # type: ignore[no-untyped-def]
    """``EKF.predict(v, w, dt)`` per element (eq 4.44, Jacobians eq 4.47-4.48). ``prm`` =
    (state (x, y, theta), P (p00, p01, p02, p11, p12, p22), q (q_x, q_y, q_theta), has_q,
    var_v dt^2, var_w dt^2, counters (n_predict, n_predict_only), pending, dt)."""
    s, p, q, has_q, qv, qw, cnt, pending, dt = prm
    x, y, th = s
    p00, p01, p02, p11, p12, p22 = p
    qx, qy, qth = q
    n_predict, n_po = cnt
    for i in range(x.shape[0]):
        if not active[i] or bad[i]:
            continue
        c = math.cos(th[i])
        sn = math.sin(th[i])
        vdt = v[i] * dt
        a = -(vdt * sn)
        b = vdt * c
        x[i] = x[i] + b
        y[i] = y[i] - a
        th[i] = wrap_angle(th[i] + w[i] * dt)
        o02 = p02[i]
        o12 = p12[i]
        o22 = p22[i]
        t = 2.0 * a * o02 + a * a * o22 + qv[i] * c * c
        if has_q:
            t = t + qx[i]
        p00[i] = p00[i] + t
        p01[i] = p01[i] + (a * o12 + b * o02 + a * b * o22 + qv[i] * c * sn)
        p02[i] = o02 + a * o22
        t = 2.0 * b * o12 + b * b * o22 + qv[i] * sn * sn
        if has_q:
            t = t + qy[i]
        p11[i] = p11[i] + t
        p12[i] = o12 + b * o22
        t = o22 + qw[i]
        if has_q:
            t = t + qth[i]
        p22[i] = t
        n_predict[i] += 1
        if pending[i]:
            n_po[i] += 1
        pending[i] = True


@_jit
def _ekf_update(prm, z_x, z_y, z_th, have, active, bad, fused):  # type: ignore[no-untyped-def]
    """``EKF.update(z_x, z_y, z_th)`` where ``have`` (eq 4.46, H = I, R of eq 4.50, Joseph
    form; the NIS gate and the track-loss restart); ``fused`` is set where the state took the
    measurement. ``prm`` = (state, P, R (r0, r1, r2), gate, no_gate, reacquire_after,
    counters (n_updates, n_rejected, n_consecutive_rejected, n_reacquired), nis, pending)."""
    s, p, r, gate, no_gate, reacquire, cnt, nis_out, pending = prm
    x, y, th = s
    p00, p01, p02, p11, p12, p22 = p
    r0a, r1a, r2a = r
    n_updates, n_rejected, n_consec, n_reacquired = cnt
    for k in range(x.shape[0]):
        fused[k] = False
        if not have[k] or not active[k] or bad[k]:
            continue
        pending[k] = False
        a00, a01, a02, a11, a12, a22 = p00[k], p01[k], p02[k], p11[k], p12[k], p22[k]
        r0, r1, r2 = r0a[k], r1a[k], r2a[k]
        n0 = z_x[k] - x[k]
        n1 = z_y[k] - y[k]
        n2 = wrap_angle(z_th[k] - th[k])
        s00 = a00 + r0
        s11 = a11 + r1
        s22 = a22 + r2
        c00 = s11 * s22 - a12 * a12
        c01 = a02 * a12 - a01 * s22
        c02 = a01 * a12 - a02 * s11
        c11 = s00 * s22 - a02 * a02
        c12 = a01 * a02 - s00 * a12
        c22 = s00 * s11 - a01 * a01
        inv_det = 1.0 / (s00 * c00 + a01 * c01 + a02 * c02)
        i00 = c00 * inv_det
        i01 = c01 * inv_det
        i02 = c02 * inv_det
        i11 = c11 * inv_det
        i12 = c12 * inv_det
        i22 = c22 * inv_det
        nis = (i00 * n0 * n0 + i11 * n1 * n1 + i22 * n2 * n2
               + 2.0 * (i01 * n0 * n1 + i02 * n0 * n2 + i12 * n1 * n2))
        nis_out[k] = nis
        if not (no_gate[k] or nis <= gate[k]):
            n_rejected[k] += 1
            n_consec[k] += 1
            if reacquire[k] > 0 and n_consec[k] >= reacquire[k] and math.isfinite(nis):
                # track lost: restart from the measurement (x = z, P = R)
                x[k] = z_x[k]
                y[k] = z_y[k]
                th[k] = wrap_angle(z_th[k])
                p00[k] = r0
                p11[k] = r1
                p22[k] = r2
                p01[k] = 0.0
                p02[k] = 0.0
                p12[k] = 0.0
                n_consec[k] = 0
                n_reacquired[k] += 1
                fused[k] = True
            continue
        n_consec[k] = 0
        n_updates[k] += 1
        k00 = a00 * i00 + a01 * i01 + a02 * i02
        k01 = a00 * i01 + a01 * i11 + a02 * i12
        k02 = a00 * i02 + a01 * i12 + a02 * i22
        k10 = a01 * i00 + a11 * i01 + a12 * i02
        k11 = a01 * i01 + a11 * i11 + a12 * i12
        k12 = a01 * i02 + a11 * i12 + a12 * i22
        k20 = a02 * i00 + a12 * i01 + a22 * i02
        k21 = a02 * i01 + a12 * i11 + a22 * i12
        k22 = a02 * i02 + a12 * i12 + a22 * i22
        x[k] = x[k] + (k00 * n0 + k01 * n1 + k02 * n2)  # the scalar's +=
        y[k] = y[k] + (k10 * n0 + k11 * n1 + k12 * n2)
        th[k] = wrap_angle(th[k] + k20 * n0 + k21 * n1 + k22 * n2)
        g00 = 1.0 - k00
        g11 = 1.0 - k11
        g22 = 1.0 - k22
        t00 = g00 * a00 - k01 * a01 - k02 * a02
        t01 = g00 * a01 - k01 * a11 - k02 * a12
        t02 = g00 * a02 - k01 * a12 - k02 * a22
        t10 = g11 * a01 - k10 * a00 - k12 * a02
        t11 = g11 * a11 - k10 * a01 - k12 * a12
        t12 = g11 * a12 - k10 * a02 - k12 * a22
        t20 = g22 * a02 - k20 * a00 - k21 * a01
        t21 = g22 * a12 - k20 * a01 - k21 * a11
        t22 = g22 * a22 - k20 * a02 - k21 * a12
        p00[k] = (t00 * g00 - t01 * k01 - t02 * k02
                  + k00 * r0 * k00 + k01 * r1 * k01 + k02 * r2 * k02)
        p01[k] = (t00 * -k10 + t01 * g11 - t02 * k12
                  + k00 * r0 * k10 + k01 * r1 * k11 + k02 * r2 * k12)
        p02[k] = (t00 * -k20 - t01 * k21 + t02 * g22
                  + k00 * r0 * k20 + k01 * r1 * k21 + k02 * r2 * k22)
        p11[k] = (t11 * g11 - t10 * k10 - t12 * k12
                  + k10 * r0 * k10 + k11 * r1 * k11 + k12 * r2 * k12)
        p12[k] = (t10 * -k20 - t11 * k21 + t12 * g22
                  + k10 * r0 * k20 + k11 * r1 * k21 + k12 * r2 * k22)
        p22[k] = (t22 * g22 - t20 * k20 - t21 * k21
                  + k20 * r0 * k20 + k21 * r1 * k21 + k22 * r2 * k22)
        fused[k] = True


@_jit
def ekf_predict(prm, v, w):  # type: ignore[no-untyped-def]
    """:func:`_ekf_predict` for every element."""
    active, bad = _all(v.shape[0])
    _ekf_predict(prm, v, w, active, bad)


@_jit
def ekf_update(prm, z_x, z_y, z_th, have, fused):  # type: ignore[no-untyped-def]
    """:func:`_ekf_update` for every element."""
    active, bad = _all(z_x.shape[0])
    _ekf_update(prm, z_x, z_y, z_th, have, active, bad, fused)


# ---- packed state: one matrix per dtype and owner ---------------------------------------------
# Each lockstep object keeps its per-simulation arrays as the rows of one float, one int and one
# bool matrix (the attributes are row views, :func:`pack`); the engine hands the matrices to
# :func:`control_step`, which builds the stages' argument tuples from them in compiled code. A
# compiled call unboxes every array it is given (0.1-0.3 us each): 45 arrays instead of 160.
EKF_FLOATS = ("x", "y", "th", "p00", "p01", "p02", "p11", "p12", "p22", "_r0", "_r1", "_r2",
              "_qx", "_qy", "_qth", "_qv", "_qw", "gate", "nis")
EKF_INTS = ("n_predict", "_n_po", "n_updates", "n_rejected", "_n_consec", "n_reacquired",
            "_reacquire")
EKF_BOOLS = ("_no_gate", "_pending", "_fused")
INNER_FLOATS = ("int_v", "int_w", "_inc_v", "_inc_w", "e_v", "e_w", "tau_r", "tau_l")
SLIDING_FLOATS = (*INNER_FLOATS, "s1", "s2", "s1_dot", "s2_dot", "u1", "u2", "beta_v", "beta_w")
BSMC_FLOATS = (*SLIDING_FLOATS, "k_v", "k_w", "alpha")
BFSMC_FLOATS = (*SLIDING_FLOATS, "ks_v", "ksd_v", "ko_v", "ks_w", "ksd_w", "ko_w")
PI_FLOATS = (*INNER_FLOATS, "kp_v", "ki_v", "kp_w", "ki_w")
ADAPT_FLOATS = ("r_v", "r_w", "k0_v", "k0_w", "gamma_v", "gamma_w", "eps_v", "eps_w", "kmin_v",
                "kmax_v", "kmin_w", "kmax_w")
ABSMC_FLOATS = (*BSMC_FLOATS, *ADAPT_FLOATS)
ABFSMC_FLOATS = (*SLIDING_FLOATS, "k_v", "k_w", "ks_v", "ksd_v", "ko_v", "ks_w", "ksd_w", "ko_w",
                 *ADAPT_FLOATS)
ADAPTIVE_INTS = ("n_frozen", "n_held")
INNER_INTS = ("n_frozen",)
INNER_BOOLS = ("saturated",)


def pack(obj: object, names: tuple[str, ...], n: int, dtype: type) -> np.ndarray:
    """Move ``obj``'s arrays ``names`` into the rows of one (len(names), n) matrix, in that
    order, and make the attributes views of their rows."""
    m: np.ndarray = np.empty((len(names), n), dtype=dtype)
    for row, name in enumerate(names):
        m[row] = getattr(obj, name)
        setattr(obj, name, m[row])
    return m


@_jit
def ekf_args(f, i, b, has_q, dt):  # type: ignore[no-untyped-def]
    """The EKF stages' (predict, update) argument tuples from its matrices (rows as
    :data:`EKF_FLOATS`, :data:`EKF_INTS`, :data:`EKF_BOOLS`)."""
    s = (f[0], f[1], f[2])
    p = (f[3], f[4], f[5], f[6], f[7], f[8])
    predict = (s, p, (f[12], f[13], f[14]), has_q, f[15], f[16], (i[0], i[1]), b[1], dt)
    update = (s, p, (f[9], f[10], f[11]), f[17], b[0], i[6], (i[2], i[3], i[4], i[5]), f[18],
              b[1])
    return predict, update


@_jit
def _sliding_state(f, i, b):  # type: ignore[no-untyped-def]
    return (b[0], i[0], f[0], f[1], f[2], f[3], f[4], f[5], f[8], f[9], f[10], f[11], f[12],
            f[13], f[6], f[7])


@_jit
def bsmc_args(f, i, b, dt, g, inv_dt, c_v, c_w):  # type: ignore[no-untyped-def]
    """BSMC's ``prm`` from its matrices (rows as :data:`BSMC_FLOATS`)."""
    return (_sliding_state(f, i, b), dt, g, inv_dt, c_v, c_w, f[14], f[15], f[16], f[17],
            f[18])


@_jit
def bfsmc_args(f, i, b, dt, g, inv_dt, c_v, c_w, table, nn, last, inv_step):  # type: ignore[no-untyped-def]
    """BFSMC's ``prm`` from its matrices (rows as :data:`BFSMC_FLOATS`) and the fuzzy table."""
    return (_sliding_state(f, i, b), dt, g, inv_dt, c_v, c_w, f[14], f[15], table, nn, last,
            inv_step, (f[16], f[17], f[18]), (f[19], f[20], f[21]))


@_jit
def _adaptation(f, i, at):  # type: ignore[no-untyped-def]
    """The adaptation tuple ``ad`` (rows at .. at + 11 of :data:`ADAPT_FLOATS`, n_held)."""
    return (f[at], f[at + 1], f[at + 2], f[at + 3], f[at + 4], f[at + 5], f[at + 6],
            f[at + 7], f[at + 8], f[at + 9], f[at + 10], f[at + 11], i[1])


@_jit
def absmc_args(f, i, b, dt, g, inv_dt, c_v, c_w):  # type: ignore[no-untyped-def]
    """ABSMC's ``prm`` (rows as :data:`ABSMC_FLOATS`, ints :data:`ADAPTIVE_INTS`)."""
    return (_sliding_state(f, i, b), dt, g, inv_dt, c_v, c_w, f[14], f[15], f[16], f[17],
            f[18], _adaptation(f, i, 19))


@_jit
def abfsmc_args(f, i, b, dt, g, inv_dt, c_v, c_w, table, nn, last, inv_step):  # type: ignore[no-untyped-def]
    """ABFSMC's ``prm`` (rows as :data:`ABFSMC_FLOATS`, ints :data:`ADAPTIVE_INTS`)."""
    return (_sliding_state(f, i, b), dt, g, inv_dt, c_v, c_w, f[14], f[15], table, nn, last,
            inv_step, (f[18], f[19], f[20]), (f[21], f[22], f[23]), f[16], f[17],
            _adaptation(f, i, 24))


@_jit
def pi_args(f, i, b, dt, c_v, c_w):  # type: ignore[no-untyped-def]
    """PI's ``prm`` from its matrices (rows as :data:`PI_FLOATS`)."""
    st = (b[0], i[0], f[0], f[1], f[2], f[3], f[4], f[5], f[6], f[7])
    return (st, dt, c_v, c_w, f[8], f[9], f[10], f[11])


# ---- the engine's step (engine._Chunk.run) --------------------------------------------------
@_jit
def _sense(j, plant, sense, scratch, active, bad):  # type: ignore[no-untyped-def]
    """Heading from the root quaternion (``loop``'s inline atan2), the finiteness sum
    x + y + theta + phi_dot_R + phi_dot_L (into ``fsum``; ``bad[i]`` = 1 where it is not
    finite), encoders with their noise row and odometry (eq 3.9-3.10), and the pose measurement
    where one arrives. Returns the number of non-finite simulations."""
    qpos, qvel, a, dof_r, dof_l = plant[0], plant[1], plant[5], plant[6], plant[7]
    has_enc, enc_r, enc_l, half_r, r_over_2l, have, arrived, nx, ny, nth = sense
    th, fsum, phr_m, phl_m, v, w, zx, zy, zth = (scratch[0], scratch[1], scratch[2],
                                                 scratch[3], scratch[4], scratch[5],
                                                 scratch[6], scratch[7], scratch[8])
    n_bad = 0
    for i in range(qpos.shape[0]):
        bad[i] = 0
        if not active[i]:
            continue
        qw, qx, qy, qz = qpos[i, a + 3], qpos[i, a + 4], qpos[i, a + 5], qpos[i, a + 6]
        t = math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
        th[i] = t
        x, y = qpos[i, a], qpos[i, a + 1]
        pr, pl = qvel[i, dof_r], qvel[i, dof_l]
        f = x + y + t + pr + pl
        fsum[i] = f
        if not math.isfinite(f):
            bad[i] = 1
            n_bad += 1
            continue
        if has_enc:
            pr = pr + enc_r[j, i]
            pl = pl + enc_l[j, i]
        phr_m[i] = pr
        phl_m[i] = pl
        v[i] = half_r * (pr + pl)
        w[i] = r_over_2l * (pr - pl)
        if have and arrived[j, i]:
            zx[i] = x + nx[j, i]
            zy[i] = y + ny[j, i]
            zth[i] = t + nth[j, i]
    return n_bad


@_jit
def _estimate(est, plant, scratch, ekf_state, active, bad):  # type: ignore[no-untyped-def]
    """The controllers' pose: ``est`` 0 the true pose, 1 the last measurement, 2 the EKF."""
    qpos, a = plant[0], plant[5]
    th, zx, zy, zth, xh, yh, thh = (scratch[0], scratch[6], scratch[7], scratch[8],
                                    scratch[9], scratch[10], scratch[11])
    ex, ey, eth = ekf_state
    for i in range(qpos.shape[0]):
        if not active[i] or bad[i]:
            continue
        e = est[i]
        if e == 2:
            xh[i], yh[i], thh[i] = ex[i], ey[i], eth[i]
        elif e == 1:
            xh[i], yh[i], thh[i] = zx[i], zy[i], zth[i]
        else:
            xh[i], yh[i], thh[i] = qpos[i, a], qpos[i, a + 1], th[i]


@_jit
def _actuate(j, t, plant, act, scratch, flags, ref, rows, bad):  # type: ignore[no-untyped-def]
    """Disturbances (eq 5.4 torque on both wheel joints, a force on the chassis), the actuator
    (the voltage of eq 3.46 inverted and clipped to the supply, or the ideal torque clipped to
    the traction limit) and this step's metric rows (``rows`` = (tau_r, tau_l, sat, sat_r,
    sat_l, heading, x - x_r, y - y_r), (block, n) arrays written at row j; ``ref`` the
    (7, block, n) reference). ``act`` = (has_td, td (4, n), has_force, fd (6, n), all_torque,
    any_torque, torque_mode, V / tau, back-emf constant, v_max_r, v_max_l, tau_max,
    max_err_sq); ``flags`` = (sat, sat_r, sat_l, active).

    ``bad[i]`` = 2 where (x_r - x)^2 + (y_r - y)^2 passed ``max_err_sq`` (the bound, squared);
    returns their number."""
    qpos, ctrl, qfrc, xfrc, a, dof_r, dof_l, chassis = (plant[0], plant[2], plant[3],
                                                        plant[4], plant[5], plant[6],
                                                        plant[7], plant[8])
    (has_td, td, has_force, fd, all_torque, any_torque, torque_mode, vpt, emf, v_max_r,
     v_max_l, tau_max, max_err_sq) = act
    th, phr_m, phl_m, tau_r, tau_l, tau_d = (scratch[0], scratch[2], scratch[3], scratch[12],
                                             scratch[13], scratch[14])
    sat, sat_r, sat_l, active = flags
    (row_tau_r, row_tau_l, row_sat, row_sat_r, row_sat_l, row_heading, ex, ey) = rows
    n_over = 0
    for i in range(qpos.shape[0]):
        if not active[i] or bad[i]:
            continue
        if has_td:
            td_i = td[2, i] * math.sin(td[3, i] * t)
            if t < td[1, i]:
                td_i = td[0, i]
            tau_d[i] = td_i
            if not any_torque:
                qfrc[i, dof_r] = td_i
                qfrc[i, dof_l] = td_i
        if has_force:
            xfrc[i, chassis, 0] = fd[0, i] if fd[1, i] <= t and t <= fd[2, i] else 0.0
            xfrc[i, chassis, 1] = fd[3, i] if fd[4, i] <= t and t <= fd[5, i] else 0.0
        tm = torque_mode[i]
        sr = False
        sl = False
        if not all_torque:
            er = emf * phr_m[i]
            el = emf * phl_m[i]
            vr = vpt * tau_r[i] + er
            vl = vpt * tau_l[i] + el
            vmr, vml = v_max_r[i], v_max_l[i]
            sr = abs(vr) > vmr
            sl = abs(vl) > vml
            if sr or sl:
                vr = -vmr if vr < -vmr else (vmr if vr > vmr else vr)
                vl = -vml if vl < -vml else (vml if vl > vml else vl)
            if tm:
                sr = False
                sl = False
            if sr or sl:  # the torque actually delivered (at the measured speed)
                tau_r[i] = (vr - er) / vpt
                tau_l[i] = (vl - el) / vpt
            ctrl[i, 0] = vr
            ctrl[i, 1] = vl
        s = sr or sl
        if any_torque:
            if tm:
                if abs(tau_r[i]) > tau_max:
                    sr = True
                    tau_r[i] = tau_max if tau_r[i] > 0 else -tau_max
                if abs(tau_l[i]) > tau_max:
                    sl = True
                    tau_l[i] = tau_max if tau_l[i] > 0 else -tau_max
                s = s or sr or sl
                qfrc[i, dof_r] = tau_r[i] + tau_d[i]
                qfrc[i, dof_l] = tau_l[i] + tau_d[i]
            else:
                qfrc[i, dof_r] = tau_d[i]
                qfrc[i, dof_l] = tau_d[i]
        sat[i] = s
        sat_r[i] = sr
        sat_l[i] = sl
        row_tau_r[j, i] = tau_r[i]
        row_tau_l[j, i] = tau_l[i]
        row_sat[j, i] = s
        row_sat_r[j, i] = sr
        row_sat_l[j, i] = sl
        row_heading[j, i] = ref[2, j, i] - th[i]
        dx = qpos[i, a] - ref[0, j, i]
        dy = qpos[i, a + 1] - ref[1, j, i]
        ex[j, i] = dx
        ey[j, i] = dy
        if dx * dx + dy * dy > max_err_sq[i]:
            bad[i] = 2
            n_over += 1
    return n_over


@_jit
def control_step(j, t, predict, est, plant, sense, scratch_rows, flag_rows, ekf, outer, ref,
                 slices, inner, act, rows, bad):  # type: ignore[no-untyped-def]
    """One control step of every active simulation, in the scalar loop's order: sense, EKF
    predict (if ``predict``) and update, the estimate (``est`` 0 truth, 1 measurement, 2 EKF),
    backstepping, the inner loops, actuator and metric rows, the saturation flag to the inner
    loops; at row j of the block, time ``t`` [s].

    ``scratch_rows`` (15, n) as :func:`_sense`'s scratch; ``flag_rows`` (4, n) sat, sat_r,
    sat_l, active; ``ekf`` = (F, I, B, has_q, dt) of the filter; ``outer`` the (10, n) matrix
    k1, k2, k3, v_c, w_c, v_c_dot, w_c_dot, x_e, y_e, theta_e; ``ref`` the (7, block, n)
    reference; ``slices`` = (lo, hi) of the BSMC, BFSMC, PI, ABSMC and ABFSMC simulations
    (contiguous, empty where absent); ``inner`` = (has_prev, F, I, B, scalars) of each.
    ``bad[i]`` is set to 1 where the state is not finite (that simulation stops before its
    estimator and controllers run) and to 2 where the tracking error passed its bound.
    Returns the number flagged."""
    n_bad = control_command(j, t, predict, est, plant, sense, scratch_rows, flag_rows, ekf,
                            outer, ref, bad)
    return n_bad + control_torque(j, t, plant, scratch_rows, flag_rows, outer, ref, slices,
                                  inner, act, rows, bad)


# ---- the step in two halves (twmr_mj.envs.vector: an agent acts between them) ---------------
@_jit
def control_command(j, t, predict, est, plant, sense, scratch_rows, flag_rows, ekf, outer,
                    ref, bad):  # type: ignore[no-untyped-def]
    """The first half of :func:`control_step`: sense, EKF predict and update, the estimate and
    backstepping (the command, in ``outer``'s rows 3-9). Returns the number flagged bad."""
    sr = scratch_rows
    scratch = (sr[0], sr[1], sr[2], sr[3], sr[4], sr[5], sr[6], sr[7], sr[8], sr[9], sr[10],
               sr[11], sr[12], sr[13], sr[14])
    active = flag_rows[3]
    v, w, xh, yh, thh = sr[4], sr[5], sr[9], sr[10], sr[11]
    ekf_p, ekf_u = ekf_args(ekf[0], ekf[1], ekf[2], ekf[3], ekf[4])
    n_bad = _sense(j, plant, sense, scratch, active, bad)
    if predict:
        _ekf_predict(ekf_p, v, w, active, bad)
    if sense[5]:
        _ekf_update(ekf_u, sr[6], sr[7], sr[8], sense[6][j], active, bad, ekf[2][2])
    _estimate(est, plant, scratch, ekf_p[0], active, bad)
    out = (outer[3], outer[4], outer[5], outer[6], outer[7], outer[8], outer[9])
    _backstepping(outer[0], outer[1], outer[2], ref[0, j], ref[1, j], ref[2, j], ref[3, j],
                  ref[4, j], ref[5, j], ref[6, j], xh, yh, thh, v, w, out, active, bad)
    return n_bad


@_jit
def control_torque(j, t, plant, scratch_rows, flag_rows, outer, ref, slices, inner, act, rows,
                   bad):  # type: ignore[no-untyped-def]
    """The second half of :func:`control_step`: the inner loops on the command in ``outer``,
    the actuator and metric rows, the saturation flag to the inner loops. Returns the number
    flagged bad (the tracking-error bound)."""
    sr = scratch_rows
    scratch = (sr[0], sr[1], sr[2], sr[3], sr[4], sr[5], sr[6], sr[7], sr[8], sr[9], sr[10],
               sr[11], sr[12], sr[13], sr[14])
    flags = (flag_rows[0], flag_rows[1], flag_rows[2], flag_rows[3])
    active = flags[3]
    v, w, tau_r, tau_l = sr[4], sr[5], sr[12], sr[13]
    v_c, w_c, v_c_dot, w_c_dot = outer[3], outer[4], outer[5], outer[6]
    (b_lo, b_hi), (f_lo, f_hi), (p_lo, p_hi), (ab_lo, ab_hi), (af_lo, af_hi) = slices
    ib, jf, kp, ia, ja = inner
    prm_b = bsmc_args(ib[1], ib[2], ib[3], *ib[4])
    prm_f = bfsmc_args(jf[1], jf[2], jf[3], *jf[4])
    prm_p = pi_args(kp[1], kp[2], kp[3], *kp[4])
    prm_ab = absmc_args(ia[1], ia[2], ia[3], *ia[4])
    prm_af = abfsmc_args(ja[1], ja[2], ja[3], *ja[4])
    _bsmc(ib[0], prm_b, b_lo, b_hi, v_c, w_c, v_c_dot, w_c_dot, v, w, tau_r, tau_l, active,
          bad)
    _bfsmc(jf[0], prm_f, f_lo, f_hi, v_c, w_c, v_c_dot, w_c_dot, v, w, tau_r, tau_l, active,
           bad)
    _pi(prm_p, p_lo, p_hi, v_c, w_c, v, w, tau_r, tau_l, active, bad)
    _absmc(ia[0], prm_ab, ab_lo, ab_hi, v_c, w_c, v_c_dot, w_c_dot, v, w, tau_r, tau_l, active,
           bad)
    _abfsmc(ja[0], prm_af, af_lo, af_hi, v_c, w_c, v_c_dot, w_c_dot, v, w, tau_r, tau_l,
            active, bad)
    n_bad = _actuate(j, t, plant, act, scratch, flags, ref, rows, bad)
    sat = flags[0]
    _notify(prm_b[0][0], b_lo, b_hi, sat)
    _notify(prm_f[0][0], f_lo, f_hi, sat)
    _notify(prm_p[0][0], p_lo, p_hi, sat)
    _notify(prm_ab[0][0], ab_lo, ab_hi, sat)
    _notify(prm_af[0][0], af_lo, af_hi, sat)
    return n_bad


@_jit
def running_sums(j, running, first, e, rows_tau_r, rows_tau_l, sum_e, sum_tau2, tv, prev_r,
                 prev_l):  # type: ignore[no-untyped-def]
    """``metrics.MetricsAccumulator.update``'s running IAE, effort and torque total variation
    sums (``.running``) for the simulations that ran row j, in its order: sum_e += e,
    sum_tau2 += tau_R^2 + tau_L^2, tv += |tau_R - prev_R| + |tau_L - prev_L| (not on the
    first step); ``e`` the position error of that row (``math.hypot``, computed outside)."""
    for i in range(e.shape[0]):
        if not running[i]:
            continue
        r = rows_tau_r[j, i]
        left = rows_tau_l[j, i]
        sum_e[i] = sum_e[i] + e[i]
        sum_tau2[i] = sum_tau2[i] + (r * r + left * left)
        if not first:
            tv[i] = tv[i] + (abs(r - prev_r[i]) + abs(left - prev_l[i]))
        prev_r[i] = r
        prev_l[i] = left
