"""The swivel caster's rolling resistance in the analytic model (issue 19): the force, its
generalised force in (v, w), and the closed-form steady states it changes.

The swivel pivot P is at (x_c, 0) in the body frame of A (x_c = ``caster_x``) and moves at

    v_P = (v, w x_c)              (body frame: v_A + w e_z x (x_c, 0); eq 3.9-3.10's v, w)

The caster wheel's contact C sits ``caster_trail`` = t behind P along the wheel's heading u:
C = P - t u. In steady motion the wheel rolls without side slip, so C's velocity is along u::

    v_C = v_P + w e_z x (C - P) = v_P - t w n,   n = e_z x u,   v_C parallel to u

Writing v_P = a u + b n gives b = t w (the caster toes in by asin(t w / |v_P|) on a turn) and
a = sqrt(|v_P|^2 - b^2) = |v_C| (> 0: the trailing caster; |v_P| >= |w| x_c > t |w| because
the trail is shorter than x_c, so a is real). Inverting (e_z x v_P = a n - b u)::

    u = (a v_P - b e_z x v_P) / |v_P|^2                                              (C0)

The rolling resistance is a force of magnitude c_rr N_c against the contact's velocity::

    F = -c_rr N_c u                                                                  (C1)

with |v_P|^2 regularised as |v_P|^2 + eps^2 (eps = ``SMOOTHING`` [m/s]) in a and in (C0), so
F goes smoothly to 0 at rest (within (eps / v)^2 / 2 of c_rr N_c above a few cm/s) and the ODE
stays integrable. Its generalised force in the body velocities (v, w) is the virtual power of F
at C: Q_v = F_x, Q_w = (C x F)_z, and C x F = (P - t u) x F = P x F (F is parallel to u)::

    Q_v = F_x,   Q_w = x_c F_y                                                      (C2)

Q enters the reduced dynamics as an extra force along the heading and an extra moment about A
(``twmr_mj.analytic.body_accelerations``: force + Q_v, moment + Q_w). Its power
Q_v v + Q_w w = F . v_C = -c_rr N_c a <= 0: it only ever takes energy out
(tests/test_caster_drag.py checks it against a finite difference of C's position).

The normal load is the static moment balance about the axle line (the drive wheels' weight
acts on it), with the contact at x = x_c - trail u_x::

    N_c = m g d / (x_c - trail u_x)                                                 (C3)

Left out (what remains different from MuJoCo, reported by ``twmr-mj validate``): the swivel
transient (the caster is taken as always aligned with v_P; MuJoCo's swings round on a reversal
or a spin start, with lateral contact forces), the load shift of acceleration (CoM height)
and the caster's own mass moving on its swivel. The ball caster has no term (frictionless).
"""

from __future__ import annotations

import math

from scipy.optimize import brentq

from twmr_mj.params import RobotParams

G = 9.81
"""Gravity [m/s^2], as MuJoCo's default."""

SMOOTHING = 1e-3
"""eps of (C1) [m/s]."""


def normal_load(p: RobotParams, u_x: float = 1.0) -> float:
    """The caster's normal load N_c = m g d / (x_c - trail u_x) [N] (C3); u_x is the body-x
    component of the caster's rolling direction (1: driving forward, the wheel trails
    behind P)."""
    return p.m * G * p.d / (p.caster_x - p.caster_trail * u_x)


def direction(v: float, w: float, p: RobotParams) -> tuple[float, float]:
    """The caster wheel's steady heading u (body frame, (C0), regularised: |u| -> 0 at rest)."""
    vx, vy = v, w * p.caster_x
    s2 = vx * vx + vy * vy + SMOOTHING * SMOOTHING
    b = p.caster_trail * w
    a = math.sqrt(max(s2 - b * b, SMOOTHING * SMOOTHING))
    return (a * vx + b * vy) / s2, (a * vy - b * vx) / s2


def drag(v: float, w: float, p: RobotParams) -> tuple[float, float]:
    """The caster's rolling resistance as generalised forces (Q_v [N], Q_w [N m]) in the body
    velocities (v [m/s], w [rad/s]) of A, (C0)-(C3); (0, 0) for the ball caster."""
    if not p.swivel or p.caster_rolling_resistance == 0.0:
        return 0.0, 0.0
    ux, uy = direction(v, w, p)
    k = p.caster_rolling_resistance * normal_load(p, ux)
    return -k * ux, -k * uy * p.caster_x


def _viscous(p: RobotParams) -> float:
    """c = N^2 (kt kb / Ra + b_m): a wheel's net torque falls by c per rad/s [N m s/rad]."""
    return p.gear_ratio**2 * (p.kt * p.kb / p.Ra + p.b_m)


def steady_straight_wheel_speed(voltage: float, p: RobotParams) -> float:
    """Steady wheel speed [rad/s] under equal voltages V with the caster's drag (forward,
    V > 0): each wheel's torque balance N kt V / Ra - c phi_dot = c_rr N_c R / 2 (half the
    drag force each), so phi_dot = (N kt V / Ra - c_rr N_c R / 2) / c, N_c at u_x = 1 (C3);
    eps of (C1) neglected (a relative 1e-7 here). The ball: the motor's own closed form."""
    drive = p.gear_ratio * p.kt * min(voltage, p.supply_voltage) / p.Ra
    load = p.caster_rolling_resistance * normal_load(p) * p.R / 2 if p.swivel else 0.0
    return (drive - load) / _viscous(p)


def spin_creep(w: float, p: RobotParams) -> float:
    """A's steady forward creep speed v [m/s] when spinning at yaw rate w with V_R + V_L = 0:
    the root of m d w^2 - 2 c v / R^2 + Q_v(v, w) = 0 (``twmr_mj.drift``'s derivation plus
    the caster's drag (C2)). Without drag (the ball) it is v = m d w^2 R^2 / (2 c)."""
    c = _viscous(p)
    free = p.m * p.d * w * w * p.R**2 / (2 * c)
    if not p.swivel or free == 0.0:
        return free

    def balance(v: float) -> float:
        return p.m * p.d * w * w - 2 * c * v / p.R**2 + drag(v, w, p)[0]

    lo, hi = (0.0, free) if free > 0 else (free, 0.0)
    return float(brentq(balance, lo, hi, xtol=1e-14, rtol=1e-12))
