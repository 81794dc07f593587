"""Tests of the Kanayama backstepping outer loop (eq 4.4-4.20)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from twmr_mj.controllers.backstepping import Backstepping, BacksteppingCommand, _wrap_angle

GAINS = (2.0, 8.0, 3.0)


def _angdiff(a: float, b: float) -> float:
    return math.atan2(math.sin(a - b), math.cos(a - b))


# ---- the error transform and the law ---------------------------------------------------------
def test_error_transform_matches_numpy_rotation() -> None:
    rng = np.random.default_rng(1)
    ctl = Backstepping(*GAINS)
    for _ in range(200):
        x_r, y_r, x, y = rng.uniform(-5, 5, 4)
        th_r, th = rng.uniform(-10, 10, 2)
        rot = np.array([[math.cos(th), math.sin(th), 0.0],
                        [-math.sin(th), math.cos(th), 0.0],
                        [0.0, 0.0, 1.0]])                         # eq 4.4
        expected = rot @ np.array([x_r - x, y_r - y, th_r - th])
        out = ctl.command(x_r, y_r, th_r, 0.3, 0.1, 0.0, 0.0, x, y, th, 0.2, 0.0)
        assert out.x_e == pytest.approx(expected[0], abs=1e-12)
        assert out.y_e == pytest.approx(expected[1], abs=1e-12)
        assert -math.pi < out.theta_e <= math.pi
        assert _angdiff(out.theta_e, expected[2]) == pytest.approx(0.0, abs=1e-12)


def test_control_law_eq_4_18() -> None:
    k1, k2, k3 = GAINS
    ctl = Backstepping(k1, k2, k3)
    v_c, w_c, _, _, x_e, y_e, th_e = ctl.command(1.0, 2.0, 0.7, 0.5, -0.2, 0.0, 0.0,
                                                 0.8, 2.3, 0.2, 0.4, 0.1)
    assert v_c == pytest.approx(0.5 * math.cos(th_e) + k1 * x_e, rel=1e-14)
    assert w_c == pytest.approx(-0.2 + 0.5 * (k2 * y_e + k3 * math.sin(th_e)), rel=1e-14)


def test_zero_error_gives_the_reference_velocities() -> None:
    ctl = Backstepping(*GAINS)
    out = ctl.command(1.0, -2.0, 0.4, 0.7, 0.3, 0.05, -0.02, 1.0, -2.0, 0.4, 0.7, 0.3)
    assert isinstance(out, BacksteppingCommand)
    assert out.v_c == pytest.approx(0.7, abs=1e-15)
    assert out.w_c == pytest.approx(0.3, abs=1e-15)
    # With the robot already at (v_r, w_r) the error stays zero: the command's derivative is the
    # reference's.
    assert out.v_c_dot == pytest.approx(0.05, abs=1e-15)
    assert out.w_c_dot == pytest.approx(-0.02, abs=1e-15)
    assert (out.x_e, out.y_e, out.theta_e) == (0.0, 0.0, 0.0)


def test_heading_error_is_wrapped_to_half_open_interval() -> None:
    ctl = Backstepping(*GAINS)
    assert ctl.command(0, 0, 3 * math.pi, 0, 0, 0, 0, 0, 0, 0.0, 0, 0).theta_e == math.pi
    assert ctl.command(0, 0, -math.pi, 0, 0, 0, 0, 0, 0, 0.0, 0, 0).theta_e == math.pi
    assert ctl.command(0, 0, 0.1, 0, 0, 0, 0, 0, 0, 2 * math.pi, 0, 0).theta_e == pytest.approx(
        0.1, abs=1e-12)
    for a in np.linspace(-20, 20, 401):
        r = _wrap_angle(float(a))
        assert -math.pi < r <= math.pi
        assert _angdiff(r, float(a)) == pytest.approx(0.0, abs=1e-12)


@pytest.mark.parametrize("name", ["k1", "k2", "k3"])
@pytest.mark.parametrize("bad", [0.0, -1.0, math.inf, math.nan])
def test_gains_are_validated(name: str, bad: float) -> None:
    gains = dict(zip(("k1", "k2", "k3"), GAINS, strict=True))
    gains[name] = bad
    with pytest.raises(ValueError, match=rf"^Backstepping gain {name} = .*expected a finite "
                                         "number > 0$"):
        Backstepping(**gains)


def test_gain_type_is_validated() -> None:
    with pytest.raises(ValueError, match=r"^Backstepping gain k1 = True: expected a number$"):
        Backstepping(True, 1.0, 1.0)


def test_small_positive_gains_are_accepted() -> None:
    """Any finite gain > 0 is valid, including those below 1."""
    bs = Backstepping(0.5, 1e-3, 1.0)
    assert (bs.k1, bs.k2, bs.k3) == (0.5, 1e-3, 1.0)


# ---- closed loop on a unicycle ---------------------------------------------------------------
def _reference_rates(t: float) -> tuple[float, float, float, float]:
    """A smooth reference with time-varying speed and turn rate: (v_r, w_r, v_r_dot, w_r_dot)."""
    return (0.5 + 0.2 * math.sin(t), 0.4 + 0.3 * math.cos(0.7 * t),
            0.2 * math.cos(t), -0.21 * math.sin(0.7 * t))


def _lag(t: float, lagging: bool) -> tuple[float, float]:
    """Velocity tracking error of an imperfect inner loop (zero for the ideal closed loop)."""
    if not lagging:
        return 0.0, 0.0
    return 0.1 * math.sin(3.0 * t), -0.2 * math.cos(2.0 * t)


def _simulate(ctl: Backstepping, lagging: bool, t_end: float = 8.0):
    def rhs(t: float, q: np.ndarray) -> list[float]:
        x_r, y_r, th_r, x, y, th = q
        v_r, w_r, _, _ = _reference_rates(t)
        dv, dw = _lag(t, lagging)
        out = ctl.command(x_r, y_r, th_r, v_r, w_r, 0.0, 0.0, x, y, th, 0.0, 0.0)
        v = out.v_c + dv
        w = out.w_c + dw
        return [v_r * math.cos(th_r), v_r * math.sin(th_r), w_r,
                v * math.cos(th), v * math.sin(th), w]

    q0 = [0.0, 0.0, 0.0, -0.4, 0.3, 0.5]
    return solve_ivp(rhs, (0.0, t_end), q0, method="DOP853", rtol=1e-12, atol=1e-12,
                     dense_output=True)


@pytest.mark.parametrize("lagging", [False, True], ids=["ideal-inner-loop", "lagging-inner-loop"])
def test_command_derivatives_match_finite_differences(lagging: bool) -> None:
    """v_c_dot, w_c_dot (from eq 4.13 with the robot's actual v, w) vs central differences.

    With a lagging inner loop the robot's (v, w) differ from (v_c, w_c): the test then also
    checks that the derivative uses the measured velocities, not the commanded ones.
    """
    ctl = Backstepping(*GAINS)
    sol = _simulate(ctl, lagging)
    assert sol.success

    def command_at(t: float, use_rates: bool = True) -> BacksteppingCommand:
        x_r, y_r, th_r, x, y, th = sol.sol(t)
        v_r, w_r, v_r_dot, w_r_dot = _reference_rates(t)
        first = ctl.command(x_r, y_r, th_r, v_r, w_r, 0.0, 0.0, x, y, th, 0.0, 0.0)
        dv, dw = _lag(t, lagging)
        v, w = first.v_c + dv, first.w_c + dw
        return ctl.command(x_r, y_r, th_r, v_r, w_r, v_r_dot, w_r_dot, x, y, th, v, w)

    h = 1e-4
    worst = 0.0
    for t in np.linspace(0.2, 7.8, 40):
        c = command_at(t)
        fd_v = (command_at(t + h).v_c - command_at(t - h).v_c) / (2 * h)
        fd_w = (command_at(t + h).w_c - command_at(t - h).w_c) / (2 * h)
        assert c.v_c_dot == pytest.approx(fd_v, rel=1e-6, abs=1e-6), t
        assert c.w_c_dot == pytest.approx(fd_w, rel=1e-6, abs=1e-6), t
        worst = max(worst, abs(c.v_c_dot), abs(c.w_c_dot))
    assert worst > 0.1  # the comparison is not trivially between zeros


def _circle_closed_loop(t_end: float = 12.0):
    """The ideal closed loop (v, w) = (v_c, w_c) on a circle of radius 1 m at 0.5 rad/s."""
    rho, omega = 1.0, 0.5
    ctl = Backstepping(*GAINS)

    def ref(t: float) -> tuple[float, float, float, float, float]:
        th_r = omega * t + math.pi / 2
        return rho * math.cos(omega * t), rho * math.sin(omega * t), th_r, rho * omega, omega

    def rhs(t: float, q: np.ndarray) -> list[float]:
        x, y, th = q
        x_r, y_r, th_r, v_r, w_r = ref(t)
        out = ctl.command(x_r, y_r, th_r, v_r, w_r, 0.0, 0.0, x, y, th, 0.0, 0.0)
        return [out.v_c * math.cos(th), out.v_c * math.sin(th), out.w_c]

    sol = solve_ivp(rhs, (0.0, t_end), [1.6, -0.5, 2.2], method="DOP853", rtol=1e-11,
                    atol=1e-12, dense_output=True)
    return ctl, ref, sol


def test_lyapunov_function_non_increasing_when_v_r_positive() -> None:
    """V(t) of eq 4.14 along the closed loop on a circle: non-increasing, and its rate is the
    corrected eq 4.20 (NOTES): V_dot = -k1 x_e^2 - (k3/k2) v_r sin^2(theta_e)."""
    ctl, ref, sol = _circle_closed_loop()
    assert sol.success
    ts = np.linspace(0.0, 12.0, 2401)
    vs, rates = [], []
    for t in ts:
        x, y, th = sol.sol(t)
        x_r, y_r, th_r, v_r, w_r = ref(float(t))
        assert v_r > 0
        out = ctl.command(x_r, y_r, th_r, v_r, w_r, 0.0, 0.0, x, y, th, 0.0, 0.0)
        vs.append(ctl.lyapunov(out.x_e, out.y_e, out.theta_e))
        rates.append(ctl.lyapunov_rate(out.x_e, out.theta_e, v_r))
    v_arr = np.array(vs)
    assert np.all(np.diff(v_arr) <= 1e-10)
    assert v_arr[-1] < 1e-3 * v_arr[0]
    fd = np.gradient(v_arr, ts)
    np.testing.assert_allclose(fd[5:-5], np.array(rates)[5:-5], atol=2e-4 * abs(fd).max())


def test_lyapunov_rate_can_be_positive_when_v_r_negative() -> None:
    """The caveat of the corrected eq 4.20: with v_r < 0 and x_e = 0, V_dot > 0."""
    ctl = Backstepping(*GAINS)
    assert ctl.lyapunov_rate(0.0, 0.5, -0.3) > 0
    assert ctl.lyapunov_rate(0.0, 0.5, 0.3) < 0


def test_wrap_of_non_finite_is_nan() -> None:
    assert math.isnan(_wrap_angle(math.inf))
    assert math.isnan(_wrap_angle(math.nan))
