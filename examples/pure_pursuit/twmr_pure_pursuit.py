"""Pure pursuit with a PI body-velocity loop: a plug-in controller for twmr-mj.

Neither part is in the thesis (its outer loop is Kanayama backstepping, eq 4.18, its inner
loops are sliding-mode controllers). This is the classic geometric tracker of mobile robotics
(Coulter, "Implementation of the Pure Pursuit Path Tracking Algorithm", CMU-RI-TR-92-01, 1992)
on a time-parameterised reference:

outer loop (``command``)
    the goal point is the reference position led by ``lookahead_time`` along the reference
    heading, p_g = p_r + T_L v_r (cos theta_r, sin theta_r). In the robot frame it is at
    (g_x, g_y); the arc through the robot and the goal has curvature kappa = 2 g_y / |g|^2.
    The speed follows the reference with a correction of the along-track error x_e (eq 4.4):
    v_c = v_r cos(theta_e) + k_x x_e, and w_c = v_c kappa. The rates v_c_dot, w_c_dot are
    backward differences over the control period.
inner loop (``torque``)
    PI on the body velocities with acceleration feed-forward, mapped to wheel torques by the
    nominal rigid-body model (eq 3.35-3.38, M_hat = diag(m, I)):

        a = v_c_dot + kp_v e_v + ki_v int e_v,   alpha = w_c_dot + kp_w e_w + ki_w int e_w
        tau_R + tau_L = R m a,                   tau_R - tau_L = R I alpha / L

    The integrals stop while the actuator saturates (conditional integration: the step's
    increment is taken back when ``notify_saturation(True)`` arrives).

twmr-mj constructs it as ``PurePursuit(dt=control_dt, model=RobotParams(), **gains)`` with the
scenario's ``[gains.pure_pursuit]`` table (installed, by its entry-point name) or
``[gains.PurePursuit]`` (by path), each key optional.
"""

from __future__ import annotations

import math
from typing import Any


class PurePursuit:
    """Pure pursuit (outer) + PI body-velocity loop (inner); gains in SI units."""

    def __init__(self, *, dt: float, model: Any, lookahead_time: float = 0.2,
                 k_x: float = 3.0, kp_v: float = 12.0, ki_v: float = 30.0, kp_w: float = 12.0,
                 ki_w: float = 30.0) -> None:
        for name, value in (("dt", dt), ("lookahead_time", lookahead_time), ("k_x", k_x),
                            ("kp_v", kp_v), ("kp_w", kp_w)):
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"PurePursuit: {name} = {value!r}: expected a number > 0")
        for name, value in (("ki_v", ki_v), ("ki_w", ki_w)):
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"PurePursuit: {name} = {value!r}: expected a number >= 0")
        self.dt, self.lookahead_time, self.k_x = dt, lookahead_time, k_x
        self.kp_v, self.ki_v, self.kp_w, self.ki_w = kp_v, ki_v, kp_w, ki_w
        self.R, self.L, self.m, self.I = model.R, model.L, model.m, model.I
        self._prev: tuple[float, float] | None = None
        self._int_v = self._int_w = 0.0
        self._last_inc = (0.0, 0.0)

    # ---- outer loop: reference + pose -> body-velocity command -----------------------------
    def command(self, x_r: float, y_r: float, th_r: float, v_r: float, w_r: float,
                v_r_dot: float, w_r_dot: float, x: float, y: float, th: float, v: float,
                w: float) -> tuple[float, float, float, float]:
        c, s = math.cos(th), math.sin(th)
        lead = self.lookahead_time * v_r
        gx_w = x_r + lead * math.cos(th_r) - x
        gy_w = y_r + lead * math.sin(th_r) - y
        g_x, g_y = c * gx_w + s * gy_w, -s * gx_w + c * gy_w  # goal in the robot frame
        x_e = c * (x_r - x) + s * (y_r - y)  # along-track error, eq 4.4
        th_e = math.remainder(th_r - th, 2 * math.pi)
        d2 = g_x * g_x + g_y * g_y
        kappa = 2.0 * g_y / d2 if d2 > 1e-12 else 0.0
        v_c = v_r * math.cos(th_e) + self.k_x * x_e
        w_c = v_c * kappa
        if self._prev is None:
            v_c_dot, w_c_dot = v_r_dot, w_r_dot
        else:
            v_c_dot = (v_c - self._prev[0]) / self.dt
            w_c_dot = (w_c - self._prev[1]) / self.dt
        self._prev = (v_c, w_c)
        return v_c, w_c, v_c_dot, w_c_dot

    # ---- inner loop: body-velocity command + odometry -> wheel torques ---------------------
    def torque(self, v_c: float, w_c: float, v_c_dot: float, w_c_dot: float, v: float,
               w: float) -> tuple[float, float]:
        e_v, e_w = v_c - v, w_c - w
        inc = (e_v * self.dt, e_w * self.dt)
        self._int_v += inc[0]
        self._int_w += inc[1]
        self._last_inc = inc
        a = v_c_dot + self.kp_v * e_v + self.ki_v * self._int_v
        alpha = w_c_dot + self.kp_w * e_w + self.ki_w * self._int_w
        total = self.R * self.m * a  # tau_R + tau_L
        diff = self.R * self.I * alpha / self.L  # tau_R - tau_L
        return 0.5 * (total + diff), 0.5 * (total - diff)

    def notify_saturation(self, saturated: bool) -> None:
        if saturated:  # conditional integration: no wind-up while the actuator is clipped
            self._int_v -= self._last_inc[0]
            self._int_w -= self._last_inc[1]
