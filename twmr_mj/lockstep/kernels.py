"""Compiled per-element kernels of the lockstep engine (numba, ``nopython``).

The lockstep classes (:mod:`~twmr_mj.lockstep.controllers`, :mod:`~twmr_mj.lockstep.estimator`)
and the engine's step (:mod:`~twmr_mj.lockstep.engine`) keep their state in arrays of one
element per simulation; each hot method hands those arrays to one kernel here, which runs the
scalar formulas element by element. Why compiled: a control step for n robots was about 100
numpy calls of width n, 250-400 us of interpreter time whatever n is, against 5 us per robot
for ``mj_step``; a PSO swarm of 30 robots spent 70 % of its time there. One kernel call costs
about 2 us.

Bit-exactness with the scalar loop (``loop.run``, Python floats and ``math``):

* every formula keeps the scalar method's order of operations (the expressions are copied from
  it); numba does not reassociate or contract ``a * b + c`` into a fused multiply-add unless
  ``fastmath`` is set (it is not), so + - * / and sqrt round as CPython's do;
* ``math.cos``, ``sin``, ``atan2``, ``tanh``, ``fmod`` compile to the C library's functions,
  the ones CPython's ``math`` calls (measured equal on 10^5 random inputs; the tests compare
  whole runs bit for bit). ``math.hypot`` is the exception (CPython has its own algorithm), so
  the tracking error stays on ``vec.math_map(math.hypot)``;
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
    """``angles.wrap_angle``: fmod by the float 2 pi, then one exact step into (-pi, pi]."""
    a = np.fmod(a, TAU)  # exact (numba has no math.fmod)
    if a > PI:
        a -= TAU
    if a <= -PI:
        a += TAU
    return a


# ---- outer loop: Kanayama backstepping (eq 4.4-4.20) ---------------------------------------
@_jit
def _backstepping_i(i, k1, k2, k3, x_r, y_r, th_r, v_r, w_r, v_r_dot, w_r_dot, x, y, th, v,
                    w, out):  # type: ignore[no-untyped-def]
    """``Backstepping.command`` for element i: out = (v_c, w_c, v_c_dot, w_c_dot, x_e, y_e,
    theta_e) arrays (eq 4.5-4.7, 4.13, 4.18); x, y, th, v, w are scalars."""
    v_c, w_c, v_c_dot, w_c_dot, x_e, y_e, th_e = out
    c = math.cos(th)
    s = math.sin(th)
    dx = x_r - x
    dy = y_r - y
    xe = c * dx + s * dy                                           # eq 4.5
    ye = c * dy - s * dx                                           # eq 4.6
    te = wrap_angle(th_r - th)                                     # eq 4.7
    ce = math.cos(te)
    se = math.sin(te)
    q = k2[i] * ye + k3[i] * se
    vrce = v_r * ce
    v_c[i] = vrce + k1[i] * xe                                     # eq 4.18
    w_c[i] = w_r + v_r * q
    xe_dot = w * ye + vrce - v                                     # eq 4.13
    vrse = v_r * se
    ye_dot = vrse - w * xe
    te_dot = w_r - w
    v_c_dot[i] = v_r_dot * ce - vrse * te_dot + k1[i] * xe_dot
    w_c_dot[i] = w_r_dot + v_r_dot * q + v_r * (k2[i] * ye_dot + k3[i] * ce * te_dot)
    x_e[i] = xe
    y_e[i] = ye
    th_e[i] = te


@_jit
def backstepping_command(k1, k2, k3, x_r, y_r, th_r, v_r, w_r, v_r_dot, w_r_dot, x, y, th,
                         v, w, out):  # type: ignore[no-untyped-def]
    """``Backstepping.command`` per element into ``out`` (see :func:`_backstepping_i`)."""
    for i in range(k1.shape[0]):
        _backstepping_i(i, k1, k2, k3, x_r[i], y_r[i], th_r[i], v_r[i], w_r[i], v_r_dot[i],
                        w_r_dot[i], x[i], y[i], th[i], v[i], w[i], out)


# ---- inner loops (sliding._InnerLoop, _SlidingLoop, BSMC, BFSMC, PIVelocity) ---------------
# Each takes (i, has_prev, prm, v_c, w_c, v_c_dot, w_c_dot, v, w) with scalar commands and
# speeds; prm is the controller's argument tuple (the lockstep class's ``_prm``) whose first
# entry is its state tuple (saturated, n_frozen, int_v, int_w, inc_v, inc_w, e_v, e_w, ...,
# tau_r, tau_l); the torques go to tau_r[i], tau_l[i].
@_jit
def _errors(i, st, v_c, w_c, v, w, dt):  # type: ignore[no-untyped-def]
    """Commit the previous increment unless saturated (conditional integration); e_c (eq
    4.21) and the new rectangle-rule increment."""
    sat, n_frozen, int_v, int_w, inc_v, inc_w, e_v, e_w = st[0], st[1], st[2], st[3], st[4], \
        st[5], st[6], st[7]
    if sat[i]:
        n_frozen[i] += 1
        sat[i] = False
    else:
        int_v[i] = int_v[i] + inc_v[i]
        int_w[i] = int_w[i] + inc_w[i]
    ev = v_c - v
    ew = w_c - w
    e_v[i] = ev
    e_w[i] = ew
    inc_v[i] = ev * dt
    inc_w[i] = ew * dt


@_jit
def _surface(i, st, has_prev, g, inv_dt, beta_v, beta_w):  # type: ignore[no-untyped-def]
    """s = e_c + beta int(e_c) (eq 4.23) and the filtered s_dot on both channels."""
    int_v, int_w, e_v, e_w, s1, s2, s1_dot, s2_dot = st[2], st[3], st[6], st[7], st[8], \
        st[9], st[10], st[11]
    new = e_v[i] + beta_v[i] * int_v[i]
    if has_prev:
        s1_dot[i] = s1_dot[i] + g * ((new - s1[i]) * inv_dt - s1_dot[i])
    s1[i] = new
    new = e_w[i] + beta_w[i] * int_w[i]
    if has_prev:
        s2_dot[i] = s2_dot[i] + g * ((new - s2[i]) * inv_dt - s2_dot[i])
    s2[i] = new


@_jit
def _wheels(i, st, c_v, c_w, a_v, a_w):  # type: ignore[no-untyped-def]
    """tau = E^-1 a (eq 4.29) into the state's tau_r, tau_l (its last two arrays)."""
    tv = c_v * a_v
    tw = c_w * a_w
    st[-2][i] = tv + tw
    st[-1][i] = tv - tw


@_jit
def _bsmc_i(i, has_prev, prm, v_c, w_c, v_c_dot, w_c_dot, v, w):  # type: ignore[no-untyped-def]
    """``BSMC.torque`` (eq 4.31, u = k tanh(s / alpha))."""
    st, dt, g, inv_dt, c_v, c_w, beta_v, beta_w, k_v, k_w, alpha = prm
    _errors(i, st, v_c, w_c, v, w, dt)
    _surface(i, st, has_prev, g, inv_dt, beta_v, beta_w)
    e_v, e_w, s1, s2, u1, u2 = st[6], st[7], st[8], st[9], st[12], st[13]
    u1[i] = k_v[i] * math.tanh(s1[i] / alpha[i])
    u2[i] = k_w[i] * math.tanh(s2[i] / alpha[i])
    _wheels(i, st, c_v, c_w, v_c_dot + beta_v[i] * e_v[i] + u1[i],
            w_c_dot + beta_w[i] * e_w[i] + u2[i])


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


@_jit
def _bfsmc_i(i, has_prev, prm, v_c, w_c, v_c_dot, w_c_dot, v, w):  # type: ignore[no-untyped-def]
    """``BFSMC.torque`` (eq 4.42); prm carries the fuzzy table and the (k_s, k_sdot, k_out)
    gain arrays of the two channels."""
    st, dt, g, inv_dt, c_v, c_w, beta_v, beta_w, table, nn, last, inv_step, fv, fw = prm
    _errors(i, st, v_c, w_c, v, w, dt)
    _surface(i, st, has_prev, g, inv_dt, beta_v, beta_w)
    e_v, e_w, s1, s2, s1_dot, s2_dot, u1, u2 = st[6], st[7], st[8], st[9], st[10], st[11], \
        st[12], st[13]
    u1[i] = _fuzzy(table, nn, last, inv_step, fv[0][i], fv[1][i], fv[2][i], s1[i], s1_dot[i])
    u2[i] = _fuzzy(table, nn, last, inv_step, fw[0][i], fw[1][i], fw[2][i], s2[i], s2_dot[i])
    _wheels(i, st, c_v, c_w, v_c_dot + beta_v[i] * e_v[i] + u1[i],
            w_c_dot + beta_w[i] * e_w[i] + u2[i])


@_jit
def _pi_i(i, has_prev, prm, v_c, w_c, v_c_dot, w_c_dot, v, w):  # type: ignore[no-untyped-def]
    """``PIVelocity.torque``: a = kp e_c + ki int(e_c), tau = E^-1 a."""
    st, dt, c_v, c_w, kp_v, ki_v, kp_w, ki_w = prm
    _errors(i, st, v_c, w_c, v, w, dt)
    e_v, e_w, int_v, int_w = st[6], st[7], st[2], st[3]
    _wheels(i, st, c_v, c_w, kp_v[i] * e_v[i] + ki_v[i] * int_v[i],
            kp_w[i] * e_w[i] + ki_w[i] * int_w[i])


@_jit
def bsmc_torque(has_prev, prm, v_c, w_c, v_c_dot, w_c_dot, v, w):  # type: ignore[no-untyped-def]
    """:func:`_bsmc_i` for every element."""
    for i in range(v_c.shape[0]):
        _bsmc_i(i, has_prev, prm, v_c[i], w_c[i], v_c_dot[i], w_c_dot[i], v[i], w[i])


@_jit
def bfsmc_torque(has_prev, prm, v_c, w_c, v_c_dot, w_c_dot, v, w):  # type: ignore[no-untyped-def]
    """:func:`_bfsmc_i` for every element."""
    for i in range(v_c.shape[0]):
        _bfsmc_i(i, has_prev, prm, v_c[i], w_c[i], v_c_dot[i], w_c_dot[i], v[i], w[i])


@_jit
def pi_torque(prm, v_c, w_c, v, w):  # type: ignore[no-untyped-def]
    """:func:`_pi_i` for every element."""
    for i in range(v_c.shape[0]):
        _pi_i(i, False, prm, v_c[i], w_c[i], 0.0, 0.0, v[i], w[i])


@_jit
def fuzzy_term(table, nn, last, inv_step, k_s, k_sdot, k_out, s, s_dot, out):  # type: ignore[no-untyped-def]
    """``out[i] = k_out FLC(k_s s, k_sdot s_dot)`` for every element."""
    for i in range(s.shape[0]):
        out[i] = _fuzzy(table, nn, last, inv_step, k_s[i], k_sdot[i], k_out[i], s[i], s_dot[i])


# ---- the pose EKF (estimator.EKF, section 4.5) ----------------------------------------------
@_jit
def ekf_predict(prm, v, w):  # type: ignore[no-untyped-def]
    """:func:`_ekf_predict_i` for every element."""
    for i in range(v.shape[0]):
        _ekf_predict_i(i, prm, v[i], w[i])


@_jit
def _ekf_predict_i(i, prm, v, w):  # type: ignore[no-untyped-def]
    """``EKF.predict(v, w, dt)`` (eq 4.44, Jacobians eq 4.47-4.48). ``prm`` = (state (x, y,
    theta), P (p00, p01, p02, p11, p12, p22), q (q_x, q_y, q_theta), has_q, var_v dt^2,
    var_w dt^2, counters (n_predict, n_predict_only), pending, dt)."""
    s, p, q, has_q, qv, qw, cnt, pending, dt = prm
    x, y, th = s
    p00, p01, p02, p11, p12, p22 = p
    qx, qy, qth = q
    n_predict, n_po = cnt
    c = math.cos(th[i])
    sn = math.sin(th[i])
    vdt = v * dt
    a = -(vdt * sn)
    b = vdt * c
    x[i] = x[i] + b
    y[i] = y[i] - a
    th[i] = wrap_angle(th[i] + w * dt)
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
def ekf_update(prm, z_x, z_y, z_th, have, fused):  # type: ignore[no-untyped-def]
    """:func:`_ekf_update_i` where ``have``; ``fused`` is set where the state took the
    measurement."""
    for k in range(z_x.shape[0]):
        fused[k] = _ekf_update_i(k, prm, z_x[k], z_y[k], z_th[k]) if have[k] else False


@_jit
def _ekf_update_i(k, prm, zx, zy, zth):  # type: ignore[no-untyped-def]
    """``EKF.update(z_x, z_y, z_th)`` (eq 4.46, H = I, R of eq 4.50, Joseph form; the NIS
    gate and the track-loss restart); True if the state took the measurement. ``prm`` =
    (state, P, R (r0, r1, r2), gate, no_gate, reacquire_after, counters (n_updates,
    n_rejected, n_consecutive_rejected, n_reacquired), nis, pending)."""
    s, p, r, gate, no_gate, reacquire, cnt, nis_out, pending = prm
    x, y, th = s
    p00, p01, p02, p11, p12, p22 = p
    r0a, r1a, r2a = r
    n_updates, n_rejected, n_consec, n_reacquired = cnt
    pending[k] = False
    a00, a01, a02, a11, a12, a22 = p00[k], p01[k], p02[k], p11[k], p12[k], p22[k]
    r0, r1, r2 = r0a[k], r1a[k], r2a[k]
    n0 = zx - x[k]
    n1 = zy - y[k]
    n2 = wrap_angle(zth - th[k])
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
            x[k] = zx
            y[k] = zy
            th[k] = wrap_angle(zth)
            p00[k] = r0
            p11[k] = r1
            p22[k] = r2
            p01[k] = 0.0
            p02[k] = 0.0
            p12[k] = 0.0
            n_consec[k] = 0
            n_reacquired[k] += 1
            return True
        return False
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
    return True



# ---- the engine's step (engine._Chunk.run) --------------------------------------------------
@_jit
def _sense_i(i, j, plant, sense, scratch):  # type: ignore[no-untyped-def]
    """Heading from the root quaternion (``loop``'s inline atan2), the finiteness sum
    x + y + theta + phi_dot_R + phi_dot_L (into ``fsum``), encoders with their noise row and
    odometry (eq 3.9-3.10), and the pose measurement if one arrives.

    ``plant`` = (qpos, qvel, ctrl, qfrc_applied, xfrc_applied, root qpos address, right and
    left wheel dof, chassis body); ``sense`` = (has_enc, enc_r, enc_l, R / 2, R / 2L, have,
    arrived, noise x, y, theta), the streams' (block, n) arrays read at row j; ``scratch`` =
    (th, fsum, phr_m, phl_m, v, w, zx, zy, zth, xh, yh, thh, tau_r, tau_l, tau_d).

    Returns False if the sum is not finite."""
    qpos, qvel, a, dof_r, dof_l = plant[0], plant[1], plant[5], plant[6], plant[7]
    has_enc, enc_r, enc_l, half_r, r_over_2l, have, arrived, nx, ny, nth = sense
    th, fsum, phr_m, phl_m, v, w, zx, zy, zth = scratch[:9]
    qw, qx, qy, qz = qpos[i, a + 3], qpos[i, a + 4], qpos[i, a + 5], qpos[i, a + 6]
    t = math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
    th[i] = t
    x, y = qpos[i, a], qpos[i, a + 1]
    pr, pl = qvel[i, dof_r], qvel[i, dof_l]
    f = x + y + t + pr + pl
    fsum[i] = f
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
    return math.isfinite(f)


@_jit
def _actuate_i(i, j, t, plant, act, scratch, flags, ref, rows):  # type: ignore[no-untyped-def]
    """Disturbances (eq 5.4 torque on both wheel joints, a force on the chassis), the actuator
    (the voltage of eq 3.46 inverted and clipped to the supply, or the ideal torque clipped to
    the traction limit) and this step's metric rows (``rows`` = (tau_r, tau_l, sat, sat_r,
    sat_l, heading, x - x_r, y - y_r), (block, n) arrays written at row j; ``ref`` the
    (7, block, n) reference). ``act`` = (has_td, td (4, n), has_force, fd (6, n),
    all_torque, any_torque, torque_mode, V / tau, back-emf constant, v_max_r, v_max_l,
    tau_max, max_err_sq); ``flags`` = (sat, sat_r, sat_l, active).

    Returns True if (x_r - x)^2 + (y_r - y)^2 passed ``max_err_sq`` (the bound, squared)."""
    qpos, ctrl, qfrc, xfrc, a, dof_r, dof_l, chassis = plant[0], plant[2], plant[3], \
        plant[4], plant[5], plant[6], plant[7], plant[8]
    (has_td, td, has_force, fd, all_torque, any_torque, torque_mode, vpt, emf, v_max_r,
     v_max_l, tau_max, max_err_sq) = act
    th, phr_m, phl_m, tau_r, tau_l, tau_d = scratch[0], scratch[2], scratch[3], scratch[12], \
        scratch[13], scratch[14]
    sat, sat_r, sat_l = flags[0], flags[1], flags[2]
    row_tau_r, row_tau_l, row_heading, ex, ey = rows[0], rows[1], rows[5], rows[6], rows[7]
    row_sat, row_sat_r, row_sat_l = rows[2], rows[3], rows[4]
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
    return dx * dx + dy * dy > max_err_sq[i]


@_jit
def _inner_i(i, kind, loc, inner, v_c, w_c, v_c_dot, w_c_dot, v, w, scratch):  # type: ignore[no-untyped-def]
    """Simulation i's inner loop (``kind`` 0 BSMC, 1 BFSMC, 2 PI at local index ``loc``;
    ``inner`` = ((has_prev, prm) of each)); its torques into scratch's tau_r, tau_l."""
    k, li = kind[i], loc[i]
    if k == 0:
        _bsmc_i(li, inner[0][0], inner[0][1], v_c, w_c, v_c_dot, w_c_dot, v, w)
        tr, tl = inner[0][1][0][-2][li], inner[0][1][0][-1][li]
    elif k == 1:
        _bfsmc_i(li, inner[1][0], inner[1][1], v_c, w_c, v_c_dot, w_c_dot, v, w)
        tr, tl = inner[1][1][0][-2][li], inner[1][1][0][-1][li]
    else:
        _pi_i(li, False, inner[2][1], v_c, w_c, v_c_dot, w_c_dot, v, w)
        tr, tl = inner[2][1][0][-2][li], inner[2][1][0][-1][li]
    scratch[12][i] = tr
    scratch[13][i] = tl


@_jit
def _notify_i(i, kind, loc, inner, saturated):  # type: ignore[no-untyped-def]
    """The inner loop's conditional integration: was this step's torque clipped."""
    k, li = kind[i], loc[i]
    if k == 0:
        inner[0][1][0][0][li] = saturated
    elif k == 1:
        inner[1][1][0][0][li] = saturated
    else:
        inner[2][1][0][0][li] = saturated


@_jit
def control_step(j, t, predict, est, plant, sense, scratch, flags, ekf_p, ekf_u, outer, ref,
                 kind, loc, inner, act, rows, bad):  # type: ignore[no-untyped-def]
    """One control step of every active simulation, in the scalar loop's order: sense, EKF
    predict (if ``predict``) and update, the estimate (``est`` 0 truth, 1 measurement, 2 EKF),
    backstepping, the inner loop, actuator and metric rows, the saturation flag to the inner
    loop, at row j of the block. ``outer`` = (k1, k2, k3, out (7 arrays)); ``ref`` the
    (7, block, n) reference; ``t`` = j's time [s].

    ``bad[i]`` is set to 1 where the state is not finite (that simulation stops before its
    estimator and controllers run) and to 2 where the tracking error passed its bound.
    Returns the number of simulations flagged."""
    active = flags[3]
    th, v, w, zx, zy, zth, xh, yh, thh = scratch[0], scratch[4], scratch[5], scratch[6], \
        scratch[7], scratch[8], scratch[9], scratch[10], scratch[11]
    qpos = plant[0]
    a = plant[5]
    have, arrived = sense[5], sense[6]
    ex, ey, eth = ekf_p[0]
    k1, k2, k3, out = outer
    n_bad = 0
    for i in range(qpos.shape[0]):
        bad[i] = 0
        if not active[i]:
            continue
        if not _sense_i(i, j, plant, sense, scratch):
            bad[i] = 1
            n_bad += 1
            continue
        if predict:
            _ekf_predict_i(i, ekf_p, v[i], w[i])
        if have and arrived[j, i]:
            _ekf_update_i(i, ekf_u, zx[i], zy[i], zth[i])
        e = est[i]
        if e == 2:
            x, y, h = ex[i], ey[i], eth[i]
        elif e == 1:
            x, y, h = zx[i], zy[i], zth[i]
        else:
            x, y, h = qpos[i, a], qpos[i, a + 1], th[i]
        xh[i] = x
        yh[i] = y
        thh[i] = h
        _backstepping_i(i, k1, k2, k3, ref[0, j, i], ref[1, j, i], ref[2, j, i], ref[3, j, i],
                        ref[4, j, i], ref[5, j, i], ref[6, j, i], x, y, h, v[i], w[i], out)
        _inner_i(i, kind, loc, inner, out[0][i], out[1][i], out[2][i], out[3][i], v[i], w[i],
                 scratch)
        if _actuate_i(i, j, t, plant, act, scratch, flags, ref, rows):
            bad[i] = 2
            n_bad += 1
        _notify_i(i, kind, loc, inner, flags[0][i])
    return n_bad
