"""The analytic plant: kinematics, reduced Lagrange dynamics and DC motors as pure functions.

Everything here is a pure function of plain floats / numpy arrays and a ``RobotParams``, in the
``f(t, x, u, params)`` shape of python-control, integrable with ``scipy.integrate.solve_ivp``.

Two dynamic models (``model=`` argument):

``"precise"``
    the reduced Lagrange dynamics (eq 3.20-3.34) with the CoM a distance d ahead of the axle and
    the wheels' spin inertia I_w (plus N^2 J_m of the rotor). In body velocities (v, w) of the
    axle midpoint A:

        (m + 2 I_w / R^2) v_dot - m d w^2                 = (tau_R + tau_L) / R
        (I + m d^2 + 2 I_w L^2 / R^2) w_dot + m d v w     = L (tau_R - tau_L) / R

    with m, I the whole robot's mass and yaw inertia about its CoM (Table 3.1). The d-terms are
    the V_hat(q, q_dot) eta of eq 3.32-3.34 that vanish for d = 0.
``"simplified"``
    the thesis's nominal model, eq 3.35-3.38: M_hat = diag(m, I), B_hat = (1/R)[[1, 1], [L, -L]],
    v_dot = E tau with E = M_hat^-1 B_hat (d = 0, no wheel inertia). The controllers are
    designed on it.

Both include the same DC motors (eq 3.46-3.47 with the gear of eq 3.41-3.42) and the same
rotor viscous friction b_m (eq 3.43, seen as N^2 b_m at the wheel), so that comparing them
isolates what d and the wheel inertia change.

State vector of ``dynamics``: ``[x, y, theta, phi_R, phi_L, phi_R_dot, phi_L_dot]`` (position
of A [m], heading [rad], wheel angles [rad], wheel speeds [rad/s]); input ``[V_R, V_L]`` [V].
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from twmr_mj.params import RobotParams

Model = Literal["precise", "simplified"]
MODELS: tuple[Model, ...] = ("precise", "simplified")

STATE_NAMES = ("x", "y", "theta", "phi_R", "phi_L", "phi_R_dot", "phi_L_dot")


# ---- kinematics ------------------------------------------------------------------------------
def wheel_to_body(phi_r_dot: float, phi_l_dot: float, R: float, L: float) -> tuple[float, float]:
    """Body velocities from wheel speeds, eq 3.9-3.10: (v [m/s], w [rad/s])."""
    return R * (phi_r_dot + phi_l_dot) / 2.0, R * (phi_r_dot - phi_l_dot) / (2.0 * L)


def body_to_wheel(v: float, w: float, R: float, L: float) -> tuple[float, float]:
    """Wheel speeds from body velocities (inverse of eq 3.9-3.10): (phi_R_dot, phi_L_dot)."""
    return (v + L * w) / R, (v - L * w) / R


def forward_kinematics(
    theta: float, phi_r_dot: float, phi_l_dot: float, R: float, L: float
) -> tuple[float, float, float]:
    """Pose rates of A from wheel speeds, eq 3.14: (x_dot, y_dot, theta_dot)."""
    v, w = wheel_to_body(phi_r_dot, phi_l_dot, R, L)
    return unicycle(theta, v, w)


def unicycle(theta: float, v: float, w: float) -> tuple[float, float, float]:
    """Unicycle kinematics, eq 3.15: (x_dot, y_dot, theta_dot) = (v cos th, v sin th, w)."""
    return v * math.cos(theta), v * math.sin(theta), w


def lateral_velocity(x_dot: float, y_dot: float, theta: float) -> float:
    """Side-slip velocity of the axle midpoint A, eq 3.5 at A [m/s] (zero for pure rolling):

    y_dot_A cos(theta) - x_dot_A sin(theta).
    """
    return y_dot * math.cos(theta) - x_dot * math.sin(theta)


# ---- DC motor --------------------------------------------------------------------------------
def motor_torque(voltage: float, phi_dot: float, p: RobotParams) -> float:
    """Wheel torque of one geared DC motor, eq 3.41-3.42 and 3.46 [N m].

    tau = N kt (V - kb N phi_dot) / Ra, with V clipped to the supply (|V| <= supply_voltage).
    """
    v = min(max(voltage, -p.supply_voltage), p.supply_voltage)
    return p.gear_ratio * p.kt * (v - p.kb * p.gear_ratio * phi_dot) / p.Ra


def motor_voltage(torque: float, phi_dot: float, p: RobotParams) -> float:
    """Armature voltage that gives a wheel torque at a wheel speed (eq 3.46 inverted) [V].

    V = Ra tau / (N kt) + kb N phi_dot; not clipped (the caller applies the supply limit).
    """
    return p.Ra * torque / (p.gear_ratio * p.kt) + p.kb * p.gear_ratio * phi_dot


def steady_state_wheel_speed(voltage: float, p: RobotParams) -> float:
    """Wheel speed in straight motion under a constant equal voltage on both motors [rad/s].

    At steady state the motor torque balances the rotor friction, N kt (V - kb N w)/Ra = N^2 b_m w:
    w = kt V / (N (Ra b_m + kt kb)). Independent of mass, inertia and d.
    """
    v = min(max(voltage, -p.supply_voltage), p.supply_voltage)
    return p.kt * v / (p.gear_ratio * (p.Ra * p.b_m + p.kt * p.kb))


# ---- reduced dynamics ------------------------------------------------------------------------
def body_mass_matrix(p: RobotParams, model: Model = "precise") -> NDArray[np.float64]:
    """Reduced mass matrix in body velocities (v, w), the M_hat of eq 3.33/3.37 (2x2)."""
    if model == "simplified":
        return np.diag([p.m, p.I])
    _check_model(model)
    iw = p.wheel_inertia_effective
    return np.diag([p.m + 2 * iw / p.R**2, p.I + p.m * p.d**2 + 2 * iw * p.L**2 / p.R**2])


def wheel_jacobian(p: RobotParams) -> NDArray[np.float64]:
    """T with (v, w) = T (phi_R_dot, phi_L_dot), eq 3.9-3.10."""
    return np.array([[p.R / 2, p.R / 2], [p.R / (2 * p.L), -p.R / (2 * p.L)]])


def wheel_mass_matrix(p: RobotParams, model: Model = "precise") -> NDArray[np.float64]:
    """Reduced mass matrix in wheel speeds, M_hat = S^T M S of eq 3.34 (2x2) [kg m^2].

    Equal to T^T M_v T with T the wheel Jacobian; in these coordinates B_hat = identity, so
    M_hat eta_dot + V_hat eta = tau.
    """
    t = wheel_jacobian(p)
    return t.T @ body_mass_matrix(p, model) @ t


def input_matrix_E(p: RobotParams) -> NDArray[np.float64]:
    """E = M_hat^-1 B_hat of the simplified model, eq 3.38: (v_dot, w_dot) = E (tau_R, tau_L)."""
    b_hat = np.array([[1.0, 1.0], [p.L, -p.L]]) / p.R
    e = np.asarray(np.linalg.solve(body_mass_matrix(p, "simplified"), b_hat), dtype=np.float64)
    return e


def body_accelerations(
    v: float, w: float, tau_r: float, tau_l: float, p: RobotParams, model: Model = "precise"
) -> tuple[float, float]:
    """(v_dot, w_dot) from net wheel torques (motor minus friction), eq 3.32-3.33 / 3.36."""
    force = (tau_r + tau_l) / p.R
    moment = p.L * (tau_r - tau_l) / p.R
    if model == "simplified":
        return force / p.m, moment / p.I
    _check_model(model)
    iw = p.wheel_inertia_effective
    m_v = p.m + 2 * iw / p.R**2
    m_w = p.I + p.m * p.d**2 + 2 * iw * p.L**2 / p.R**2
    return (force + p.m * p.d * w * w) / m_v, (moment - p.m * p.d * v * w) / m_w


def caster_wheel_torques(v: float, w: float, p: RobotParams) -> tuple[float, float]:
    """The swivel caster's rolling resistance as the wheel-torque pair it is equivalent to
    [N m]: its generalised force (Q_v, Q_w) of ``twmr_mj.caster.drag`` (eq C2) enters the
    reduced dynamics as (tau_R + tau_L) / R = Q_v and L (tau_R - tau_L) / R = Q_w, so
    tau_R,L = R (Q_v +- Q_w / L) / 2. (0, 0) for the ball caster."""
    from twmr_mj import caster

    q_v, q_w = caster.drag(v, w, p)
    return 0.5 * p.R * (q_v + q_w / p.L), 0.5 * p.R * (q_v - q_w / p.L)


def dynamics(
    t: float, state: NDArray[np.float64], u: NDArray[np.float64], p: RobotParams,
    model: Model = "precise", caster_drag: bool | None = None,
) -> NDArray[np.float64]:
    """State derivative of the analytic plant driven by armature voltages.

    Args:
        t: time [s] (unused; the plant is time invariant).
        state: ``[x, y, theta, phi_R, phi_L, phi_R_dot, phi_L_dot]`` (see module docstring).
        u: armature voltages ``[V_R, V_L]`` [V], clipped to the supply.
        p: parameters.
        model: ``"precise"`` or ``"simplified"``.
        caster_drag: add the swivel caster's rolling resistance (``caster_wheel_torques``,
            issue 19); None: with the swivel caster (``p.caster == "swivel"``), not the ball.

    Returns:
        d(state)/dt, same layout.
    """
    theta, phr, phl = state[2], state[5], state[6]
    v, w = wheel_to_body(phr, phl, p.R, p.L)
    tau_r = motor_torque(float(u[0]), phr, p) - p.wheel_damping * phr
    tau_l = motor_torque(float(u[1]), phl, p) - p.wheel_damping * phl
    if p.swivel if caster_drag is None else caster_drag:
        drag_r, drag_l = caster_wheel_torques(v, w, p)
        tau_r += drag_r
        tau_l += drag_l
    v_dot, w_dot = body_accelerations(v, w, tau_r, tau_l, p, model)
    phr_dot, phl_dot = body_to_wheel(v_dot, w_dot, p.R, p.L)
    return np.array([v * math.cos(theta), v * math.sin(theta), w, phr, phl, phr_dot, phl_dot])


def _check_model(model: str) -> None:
    if model not in MODELS:
        raise ValueError(f"model = {model!r}: expected one of {', '.join(MODELS)}")
