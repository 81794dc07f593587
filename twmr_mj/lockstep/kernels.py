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
def backstepping_command(k1, k2, k3, x_r, y_r, th_r, v_r, w_r, v_r_dot, w_r_dot, x, y, th,
                         v, w, v_c, w_c, v_c_dot, w_c_dot, x_e, y_e, th_e):  # type: ignore[no-untyped-def]
    """``Backstepping.command`` per element; writes v_c, w_c, their derivatives and the pose
    error (eq 4.5-4.7, 4.13, 4.18)."""
    for i in range(k1.shape[0]):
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
        vrce = vr * ce
        v_c[i] = vrce + k1[i] * xe                                 # eq 4.18
        w_c[i] = w_r[i] + vr * q
        wi = w[i]
        xe_dot = wi * ye + vrce - v[i]                             # eq 4.13
        vrse = vr * se
        ye_dot = vrse - wi * xe
        te_dot = w_r[i] - wi
        v_c_dot[i] = v_r_dot[i] * ce - vrse * te_dot + k1[i] * xe_dot
        w_c_dot[i] = (w_r_dot[i] + v_r_dot[i] * q
                      + vr * (k2[i] * ye_dot + k3[i] * ce * te_dot))
        x_e[i] = xe
        y_e[i] = ye
        th_e[i] = te


# ---- inner loops (sliding._InnerLoop, _SlidingLoop, BSMC, BFSMC, PIVelocity) ---------------
@_jit
def _errors(i, sat, n_frozen, int_v, int_w, inc_v, inc_w, e_v, e_w, v_c, w_c, v, w, dt):  # type: ignore[no-untyped-def]
    """Commit the previous increment unless saturated (conditional integration); e_c (eq
    4.21) and the new rectangle-rule increment."""
    if sat[i]:
        n_frozen[i] += 1
        sat[i] = False
    else:
        int_v[i] = int_v[i] + inc_v[i]
        int_w[i] = int_w[i] + inc_w[i]
    ev = v_c[i] - v[i]
    ew = w_c[i] - w[i]
    e_v[i] = ev
    e_w[i] = ew
    inc_v[i] = ev * dt
    inc_w[i] = ew * dt


@_jit
def _surface(i, has_prev, g, inv_dt, beta_v, beta_w, int_v, int_w, e_v, e_w, s1, s2, s1_dot,
             s2_dot):  # type: ignore[no-untyped-def]
    """s = e_c + beta int(e_c) (eq 4.23) and the filtered s_dot on both channels."""
    new = e_v[i] + beta_v[i] * int_v[i]
    if has_prev:
        s1_dot[i] = s1_dot[i] + g * ((new - s1[i]) * inv_dt - s1_dot[i])
    s1[i] = new
    new = e_w[i] + beta_w[i] * int_w[i]
    if has_prev:
        s2_dot[i] = s2_dot[i] + g * ((new - s2[i]) * inv_dt - s2_dot[i])
    s2[i] = new


@_jit
def _wheels(i, c_v, c_w, a_v, a_w, tau_r, tau_l):  # type: ignore[no-untyped-def]
    """tau = E^-1 a (eq 4.29)."""
    tv = c_v * a_v
    tw = c_w * a_w
    tau_r[i] = tv + tw
    tau_l[i] = tv - tw


@_jit
def bsmc_torque(st, has_prev, dt, g, inv_dt, c_v, c_w, beta_v, beta_w, k_v, k_w, alpha,
                v_c, w_c, v_c_dot, w_c_dot, v, w):  # type: ignore[no-untyped-def]
    """``BSMC.torque`` per element (eq 4.31, u = k tanh(s / alpha)); ``st`` is the state
    tuple of :class:`~twmr_mj.lockstep.controllers._BatchedSliding`."""
    (sat, n_frozen, int_v, int_w, inc_v, inc_w, e_v, e_w, s1, s2, s1_dot, s2_dot, u1, u2,
     tau_r, tau_l) = st
    for i in range(beta_v.shape[0]):
        _errors(i, sat, n_frozen, int_v, int_w, inc_v, inc_w, e_v, e_w, v_c, w_c, v, w, dt)
        _surface(i, has_prev, g, inv_dt, beta_v, beta_w, int_v, int_w, e_v, e_w, s1, s2,
                 s1_dot, s2_dot)
        u1[i] = k_v[i] * math.tanh(s1[i] / alpha[i])
        u2[i] = k_w[i] * math.tanh(s2[i] / alpha[i])
        _wheels(i, c_v, c_w, v_c_dot[i] + beta_v[i] * e_v[i] + u1[i],
                w_c_dot[i] + beta_w[i] * e_w[i] + u2[i], tau_r, tau_l)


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
def bfsmc_torque(st, has_prev, dt, g, inv_dt, c_v, c_w, beta_v, beta_w, table, nn, last,
                 inv_step, fv, fw, v_c, w_c, v_c_dot, w_c_dot, v, w):  # type: ignore[no-untyped-def]
    """``BFSMC.torque`` per element (eq 4.42); ``fv``, ``fw`` are the (k_s, k_sdot, k_out)
    gain arrays of the two fuzzy terms."""
    (sat, n_frozen, int_v, int_w, inc_v, inc_w, e_v, e_w, s1, s2, s1_dot, s2_dot, u1, u2,
     tau_r, tau_l) = st
    ks_v, ksd_v, ko_v = fv
    ks_w, ksd_w, ko_w = fw
    for i in range(beta_v.shape[0]):
        _errors(i, sat, n_frozen, int_v, int_w, inc_v, inc_w, e_v, e_w, v_c, w_c, v, w, dt)
        _surface(i, has_prev, g, inv_dt, beta_v, beta_w, int_v, int_w, e_v, e_w, s1, s2,
                 s1_dot, s2_dot)
        u1[i] = _fuzzy(table, nn, last, inv_step, ks_v[i], ksd_v[i], ko_v[i], s1[i], s1_dot[i])
        u2[i] = _fuzzy(table, nn, last, inv_step, ks_w[i], ksd_w[i], ko_w[i], s2[i], s2_dot[i])
        _wheels(i, c_v, c_w, v_c_dot[i] + beta_v[i] * e_v[i] + u1[i],
                w_c_dot[i] + beta_w[i] * e_w[i] + u2[i], tau_r, tau_l)


@_jit
def fuzzy_term(table, nn, last, inv_step, k_s, k_sdot, k_out, s, s_dot, out):  # type: ignore[no-untyped-def]
    """``out[i] = k_out FLC(k_s s, k_sdot s_dot)`` for every element."""
    for i in range(s.shape[0]):
        out[i] = _fuzzy(table, nn, last, inv_step, k_s[i], k_sdot[i], k_out[i], s[i], s_dot[i])


@_jit
def pi_torque(st, dt, c_v, c_w, kp_v, ki_v, kp_w, ki_w, v_c, w_c, v, w):  # type: ignore[no-untyped-def]
    """``PIVelocity.torque`` per element: a = kp e_c + ki int(e_c), tau = E^-1 a."""
    sat, n_frozen, int_v, int_w, inc_v, inc_w, e_v, e_w, tau_r, tau_l = st
    for i in range(kp_v.shape[0]):
        _errors(i, sat, n_frozen, int_v, int_w, inc_v, inc_w, e_v, e_w, v_c, w_c, v, w, dt)
        _wheels(i, c_v, c_w, kp_v[i] * e_v[i] + ki_v[i] * int_v[i],
                kp_w[i] * e_w[i] + ki_w[i] * int_w[i], tau_r, tau_l)


# ---- the pose EKF (estimator.EKF, section 4.5) ----------------------------------------------
@_jit
def ekf_predict(s, p, q, has_q, qv, qw, cnt, pending, v, w, dt):  # type: ignore[no-untyped-def]
    """``EKF.predict(v, w, dt)`` per element (eq 4.44, Jacobians eq 4.47-4.48).

    ``s`` = (x, y, theta) arrays, ``p`` = (p00, p01, p02, p11, p12, p22), ``q`` = (q_x, q_y,
    q_theta), ``cnt`` = (n_predict, n_predict_only)."""
    x, y, th = s
    p00, p01, p02, p11, p12, p22 = p
    qx, qy, qth = q
    n_predict, n_po = cnt
    for i in range(x.shape[0]):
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
def ekf_update(s, p, r, gate, no_gate, reacquire, cnt, nis_out, pending, z_x, z_y, z_th,
               have, fused):  # type: ignore[no-untyped-def]
    """``EKF.update(z_x, z_y, z_th)`` where ``have`` (eq 4.46, H = I, R of eq 4.50, Joseph
    form; the NIS gate and the track-loss restart). ``cnt`` = (n_updates, n_rejected,
    n_consecutive_rejected, n_reacquired); ``fused`` is set where the state took the
    measurement."""
    x, y, th = s
    p00, p01, p02, p11, p12, p22 = p
    r0a, r1a, r2a = r
    n_updates, n_rejected, n_consec, n_reacquired = cnt
    for k in range(x.shape[0]):
        fused[k] = False
        if not have[k]:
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
        fused[k] = True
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



# ---- the engine's step (engine._Chunk.run) --------------------------------------------------
@_jit
def sense(qpos, qvel, a, dof_r, dof_l, has_enc, enc_r, enc_l, half_r, r_over_2l, th, fsum,
          phr_m, phl_m, v, w, have, arrived, nx, ny, nth, zx, zy, zth):  # type: ignore[no-untyped-def]
    """Heading from the root quaternion (``loop``'s inline atan2), the finiteness sum
    x + y + theta + phi_dot_R + phi_dot_L per simulation (into ``fsum``), encoders with their
    noise row and odometry (eq 3.9-3.10), and the pose measurement where one arrives.

    Returns True if every simulation's sum is finite."""
    finite = True
    for i in range(qpos.shape[0]):
        qw, qx, qy, qz = qpos[i, a + 3], qpos[i, a + 4], qpos[i, a + 5], qpos[i, a + 6]
        t = math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
        th[i] = t
        x, y = qpos[i, a], qpos[i, a + 1]
        pr, pl = qvel[i, dof_r], qvel[i, dof_l]
        f = x + y + t + pr + pl
        fsum[i] = f
        if not math.isfinite(f):
            finite = False
        if has_enc:
            pr = pr + enc_r[i]
            pl = pl + enc_l[i]
        phr_m[i] = pr
        phl_m[i] = pl
        v[i] = half_r * (pr + pl)
        w[i] = r_over_2l * (pr - pl)
        if have and arrived[i]:
            zx[i] = x + nx[i]
            zy[i] = y + ny[i]
            zth[i] = t + nth[i]
    return finite


@_jit
def actuate(t, qpos, a, dof_r, dof_l, chassis, ctrl, qfrc, xfrc, has_td, td, has_force, fd,
            all_torque, any_torque, torque_mode, vpt, emf, v_max_r, v_max_l, tau_max,
            phr_m, phl_m, tau_r, tau_l, tau_d, sat, sat_r, sat_l, th, x_r, y_r, th_r,
            row_tau_r, row_tau_l, row_sat, row_sat_r, row_sat_l, row_heading, ex, ey, active,
            max_err_sq):  # type: ignore[no-untyped-def]
    """Disturbances (eq 5.4 torque on both wheel joints, a force on the chassis), the actuator
    (the voltage of eq 3.46 inverted and clipped to the supply, or the ideal torque clipped to
    the traction limit) and this step's metric rows; ``ex``, ``ey`` get x - x_r, y - y_r.

    Returns True if an active simulation's (x_r - x)^2 + (y_r - y)^2 passed its
    ``max_err_sq`` (the tracking-error bound, squared)."""
    over = False
    for i in range(qpos.shape[0]):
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
        row_tau_r[i] = tau_r[i]
        row_tau_l[i] = tau_l[i]
        row_sat[i] = s
        row_sat_r[i] = sr
        row_sat_l[i] = sl
        row_heading[i] = th_r[i] - th[i]
        dx = qpos[i, a] - x_r[i]
        dy = qpos[i, a + 1] - y_r[i]
        ex[i] = dx
        ey[i] = dy
        if active[i] and dx * dx + dy * dy > max_err_sq[i]:
            over = True
    return over
