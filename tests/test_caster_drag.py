"""The swivel caster's rolling resistance in the analytic model (issue 19, twmr_mj.caster):
its power against a finite difference of the contact's position, its direction along the
contact's velocity, the closed-form steady states against the integrated dynamics, and
MuJoCo's rolling friction against the same closed form."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from twmr_mj import analytic, caster, validation
from twmr_mj.params import RobotParams
from twmr_mj.plant import Plant

SWIVEL = RobotParams(caster="swivel")


def contact_world(x: float, y: float, th: float, u_body: tuple[float, float],
                  p: RobotParams) -> np.ndarray:
    """World position of the caster contact C = P - trail u (u held in the body frame)."""
    cx, cy = p.caster_x - p.caster_trail * u_body[0], -p.caster_trail * u_body[1]
    return np.array([x + cx * math.cos(th) - cy * math.sin(th),
                     y + cx * math.sin(th) + cy * math.cos(th)])


@pytest.mark.parametrize("params", [SWIVEL, SWIVEL.with_(caster_x=-0.3, d=-0.05,
                                                          caster_trail=0.05)])
def test_power_is_the_force_times_a_finite_difference_of_the_contact_velocity(
        params: RobotParams) -> None:
    """Q_v v + Q_w w (eq C2) equals F . v_C with v_C a central difference of C's world position
    along the unicycle motion (eq 3.15), and F is antiparallel to v_C (eq C0: the wheel rolls
    along its contact's velocity): 50 random states, front and rear casters."""
    rng = np.random.default_rng(5)
    h = 1e-6
    for _ in range(50):
        v, w = rng.uniform(-1.5, 1.5), rng.uniform(-4, 4)
        x, y, th = rng.uniform(-2, 2), rng.uniform(-2, 2), rng.uniform(-math.pi, math.pi)
        u = caster.direction(v, w, params)
        c1 = contact_world(x + v * math.cos(th) * h, y + v * math.sin(th) * h, th + w * h, u,
                           params)
        c0 = contact_world(x - v * math.cos(th) * h, y - v * math.sin(th) * h, th - w * h, u,
                           params)
        v_c = (c1 - c0) / (2 * h)
        mag = params.caster_rolling_resistance * caster.normal_load(params, u[0])
        f_world = -mag * np.array([u[0] * math.cos(th) - u[1] * math.sin(th),
                                   u[0] * math.sin(th) + u[1] * math.cos(th)])
        q_v, q_w = caster.drag(v, w, params)
        assert q_v * v + q_w * w == pytest.approx(float(f_world @ v_c), rel=1e-6, abs=1e-9)
        assert q_v * v + q_w * w < 0  # it only takes energy out
        cos = float(f_world @ v_c) / (np.linalg.norm(f_world) * np.linalg.norm(v_c))
        assert cos == pytest.approx(-1.0, abs=1e-9)
        # a unit vector but for the regularisation (eps / |v_P|)^2 of eq C1
        speed2 = v * v + (w * params.caster_x) ** 2
        assert abs(1.0 - math.hypot(*u)) <= caster.SMOOTHING**2 / speed2


def test_the_ball_and_a_switched_off_term_are_the_plain_dynamics() -> None:
    rng = np.random.default_rng(2)
    for _ in range(10):
        s = rng.uniform(-3, 3, 7)
        u = rng.uniform(-24, 24, 2)
        plain = analytic.dynamics(0.0, s, u, RobotParams())
        assert analytic.dynamics(0.0, s, u, SWIVEL, caster_drag=False).tobytes() == \
            plain.tobytes()
        assert not np.array_equal(analytic.dynamics(0.0, s, u, SWIVEL), plain)
    assert caster.drag(0.7, 1.0, RobotParams()) == (0.0, 0.0)


def _steady(p: RobotParams, volts: tuple[float, float], t_end: float) -> np.ndarray:
    sol = solve_ivp(lambda t, s: analytic.dynamics(t, s, np.array(volts), p), (0.0, t_end),
                    np.zeros(7), method="DOP853", rtol=1e-11, atol=1e-12)
    return np.asarray(sol.y[:, -1])


@pytest.mark.parametrize("changes", [{}, {"caster_rolling_resistance": 0.04},
                                     {"caster_trail": 0.1, "m": 14.0}])
def test_straight_steady_speed_is_the_torque_balance(changes: dict[str, float]) -> None:
    """phi_dot = (N kt V / Ra - c_rr N_c R / 2) / c against the integrated dynamics."""
    p = SWIVEL.with_(**changes)
    s = _steady(p, (6.0, 6.0), 20.0)
    expected = caster.steady_straight_wheel_speed(6.0, p)
    assert s[5] == pytest.approx(expected, rel=1e-6)
    assert expected < analytic.steady_state_wheel_speed(6.0, p)  # the drag slows it


def test_spin_creep_with_drag_is_the_integrated_steady_state() -> None:
    s = _steady(SWIVEL, (6.0, -6.0), 80.0)
    v, w = analytic.wheel_to_body(s[5], s[6], SWIVEL.R, SWIVEL.L)
    assert v == pytest.approx(caster.spin_creep(w, SWIVEL), rel=1e-6)


def test_mujoco_rolling_friction_is_the_closed_form_drag() -> None:
    """MuJoCo's steady wheel speed with the swivel caster (its rolling friction c_rr r on the
    contact) equals the torque balance with the drag c_rr N_c to 0.1 % (the drag moves it
    2 %), for two coefficients."""
    for c_rr in (0.015, 0.03):
        p = SWIVEL.with_(caster_rolling_resistance=c_rr)
        no_drag = analytic.steady_state_wheel_speed(6.0, p)
        with_drag = caster.steady_straight_wheel_speed(6.0, p)
        assert (no_drag - with_drag) / no_drag > 0.015
        assert validation.steady_speed_error(Plant(p)) < 1e-3
