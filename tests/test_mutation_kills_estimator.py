"""estimator.py: argument checks on both sides of each bound (with the messages), the gate's
boundary, the restart rule's edge cases and the counters, against the equations (issue 13,
written against mutmut's survivors; the filter's algebra is checked in test_estimator.py).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from twmr_mj.estimator import CHI2_3DOF_P001, EKF, motion_jacobians, motion_model

SIG = (0.05, 0.04, 0.02, 0.03, 0.025)
NAMES = ("sigma_v", "sigma_w", "sigma_x", "sigma_y", "sigma_theta")


def test_chi_square_quantile() -> None:
    from scipy.stats import chi2

    assert chi2.ppf(0.999, 3) == pytest.approx(CHI2_3DOF_P001, rel=1e-12)
    assert EKF(*SIG).gate == CHI2_3DOF_P001


@pytest.mark.parametrize("i", range(5))
def test_noise_checks_and_messages(i: int) -> None:
    name = NAMES[i]
    may_be_zero = i < 2
    args = list(SIG)
    args[i] = 0.0
    if may_be_zero:
        EKF(*args)
    else:
        with pytest.raises(ValueError, match=rf"^EKF {name} = 0\.0: expected a finite number "
                                             r"> 0$"):
            EKF(*args)
    bound = ">= 0" if may_be_zero else "> 0"
    args[i] = -0.5
    with pytest.raises(ValueError, match=rf"^EKF {name} = -0\.5: expected a finite number "
                                         rf"{bound}$"):
        EKF(*args)
    for bad in (True, "0.1", None):
        args[i] = bad  # type: ignore[call-overload]
        with pytest.raises(ValueError, match=rf"^EKF {name} = {bad!r}: expected a number$"):
            EKF(*args)


@pytest.mark.parametrize("name", ["q_x", "q_y", "q_theta"])
def test_state_noise_checks(name: str) -> None:
    EKF(*SIG, **{name: 0.0})
    with pytest.raises(ValueError, match=rf"^EKF {name} = -1e-06: expected a finite number "
                                         r">= 0$"):
        EKF(*SIG, **{name: -1e-6})


def test_gate_checks() -> None:
    assert EKF(*SIG, gate=None).gate is None
    assert EKF(*SIG, gate=3).gate == 3.0
    with pytest.raises(ValueError, match=r"^EKF gate = 0\.0: expected a finite number > 0$"):
        EKF(*SIG, gate=0.0)


def test_reacquire_checks() -> None:
    for bad in (-1, True, 2.5, "3"):
        with pytest.raises(ValueError, match=rf"^EKF reacquire_after = {bad!r}: expected an "
                                             r"integer >= 0 or None$"):
            EKF(*SIG, reacquire_after=bad)  # type: ignore[arg-type]


@pytest.mark.parametrize("n", [None, 0])
def test_no_restart_with_none_or_zero(n: int | None) -> None:
    ekf = EKF(*SIG, reacquire_after=n)
    for _ in range(5):
        assert ekf.update(3.0, 0.0, 0.0) is False
    assert ekf.n_reacquired == 0 and ekf.state == (0.0, 0.0, 0.0)


def test_restart_after_one_rejection_and_never_on_a_nan() -> None:
    ekf = EKF(*SIG, reacquire_after=1)
    assert ekf.update(3.0, 1.0, 4.0) is True  # rejected, and restarted from z at once
    assert ekf.state == pytest.approx((3.0, 1.0, 4.0 - 2 * math.pi))
    assert (ekf.n_rejected, ekf.n_reacquired, ekf.n_updates) == (1, 1, 0)
    assert ekf.update(math.nan, 1.0, 0.0) is False  # a nan NIS is rejected, no restart
    assert math.isnan(ekf.nis)
    assert (ekf.n_rejected, ekf.n_reacquired) == (2, 1)


def test_gate_boundary_nis_equal_to_the_gate_is_accepted() -> None:
    """nu = (a, 0, 0) gives NIS = a^2 / (P00 + R00) = a^2 / (2 sigma_x^2) at the start."""
    s00 = 2 * SIG[2] ** 2
    a = math.sqrt(4.0 * s00)
    ekf = EKF(*SIG, gate=4.0)
    assert ekf.update(a, 0.0, 0.0) is True
    assert ekf.nis == pytest.approx(4.0, rel=1e-12)
    ekf = EKF(*SIG, gate=4.0 * (1 - 1e-9))
    assert ekf.update(a, 0.0, 0.0) is False
    assert ekf.n_rejected == 1
    ekf = EKF(*SIG, gate=None)
    assert ekf.update(100.0, 0.0, 0.0) is True


def test_first_update_with_p0_equal_r_halves_the_innovation() -> None:
    """P0 = R: K = P (P + R)^-1 = I/2, so x = z/2 and P = R/2 (closed form)."""
    ekf = EKF(*SIG)
    assert np.array_equal(ekf.covariance, np.diag(np.square(SIG[2:])))
    assert ekf.update(0.02, -0.04, 0.01) is True
    assert ekf.state == pytest.approx((0.01, -0.02, 0.005), rel=1e-12)
    np.testing.assert_allclose(ekf.covariance, np.diag(np.square(SIG[2:])) / 2, rtol=1e-12)
    nis = 0.02**2 / (2 * SIG[2] ** 2) + 0.04**2 / (2 * SIG[3] ** 2) + 0.01**2 / (2 * SIG[4] ** 2)
    assert ekf.nis == pytest.approx(nis, rel=1e-12)


def test_counters_and_predict_only() -> None:
    ekf = EKF(*SIG)
    assert math.isnan(ekf.nis)
    assert (ekf.n_predict, ekf.n_updates, ekf.n_rejected, ekf.n_predict_only) == (0, 0, 0, 0)
    ekf.predict(0.1, 0.0, 0.01)
    assert ekf.n_predict_only == 1  # pending until a measurement arrives
    ekf.update(0.001, 0.0, 0.0)
    assert ekf.n_predict_only == 0
    for _ in range(3):
        ekf.predict(0.1, 0.0, 0.01)
    assert (ekf.n_predict, ekf.n_predict_only) == (4, 3)
    ekf.update(0.004, 0.0, 0.0)
    assert (ekf.n_predict_only, ekf.n_updates) == (2, 2)
    ekf.reset((1.0, 2.0, 7.0))
    assert (ekf.n_predict, ekf.n_updates, ekf.n_predict_only) == (0, 0, 0)
    assert ekf.state == pytest.approx((1.0, 2.0, 7.0 - 2 * math.pi))
    assert math.isnan(ekf.nis)


def test_predict_wraps_theta_and_grows_p_along_the_heading() -> None:
    ekf = EKF(0.1, 0.2, *SIG[2:], q_x=1e-4, q_y=2e-4, q_theta=3e-4,
              x0=(0.0, 0.0, math.pi - 0.01), P0=np.eye(3) * 1e-6)
    ekf.predict(0.5, 2.0, 0.01)
    th0 = math.pi - 0.01
    x, y, th = ekf.state
    assert (x, y) == pytest.approx((0.5 * math.cos(th0) * 0.01, 0.5 * math.sin(th0) * 0.01))
    assert th == pytest.approx(th0 + 0.02 - 2 * math.pi, rel=1e-12)
    a, w = motion_jacobians((0.0, 0.0, th0), (0.5, 2.0), 0.01)
    want = (a @ (np.eye(3) * 1e-6) @ a.T + w @ np.diag([0.01, 0.04]) @ w.T
            + np.diag([1e-4, 2e-4, 3e-4]))
    np.testing.assert_allclose(ekf.covariance, want, rtol=1e-12, atol=1e-18)


def test_motion_model_is_eq_4_44() -> None:
    np.testing.assert_allclose(motion_model((1.0, 2.0, math.pi / 2), (3.0, 0.5), 0.1),
                               (1.0, 2.3, math.pi / 2 + 0.05), atol=1e-15)


def test_reset_validates_x0_and_p0() -> None:
    ekf = EKF(*SIG)
    for bad in ((0.0, 0.0), (0.0, math.nan, 0.0)):
        with pytest.raises(ValueError, match=r"^EKF x0 = .*: expected 3 finite numbers "
                                             r"\(x, y, theta\)$"):
            ekf.reset(bad)
    with pytest.raises(ValueError, match=r"^EKF P0: expected a finite 3x3 matrix$"):
        ekf.reset((0, 0, 0), np.eye(2))
    with pytest.raises(ValueError, match=r"^EKF P0: expected a finite 3x3 matrix$"):
        ekf.reset((0, 0, 0), np.diag([1.0, math.inf, 1.0]))
    with pytest.raises(ValueError, match=r"^EKF P0: expected a symmetric matrix$"):
        ekf.reset((0, 0, 0), [[1.0, 1e-9, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
    with pytest.raises(ValueError, match=r"^EKF P0: expected a positive definite matrix$"):
        ekf.reset((0, 0, 0), np.diag([1.0, 0.0, 1.0]))
    ekf.reset((0, 0, 0), np.diag([1.0, 2.0, 3.0]))
    np.testing.assert_array_equal(ekf.covariance, np.diag([1.0, 2.0, 3.0]))


def test_each_restart_needs_n_fresh_rejections_and_is_counted() -> None:
    ekf = EKF(*SIG, reacquire_after=2)
    far = [(3.0, 0.0, 0.0), (0.0, 3.0, 0.0)]
    for k, z in enumerate(far):
        assert ekf.update(*z) is False  # first rejection
        assert ekf.update(*z) is True   # second: restart at z
        assert ekf.state == z and ekf.n_reacquired == k + 1
    assert ekf.n_rejected == 4


def test_an_update_across_the_branch_cut_wraps_the_estimate() -> None:
    ekf = EKF(*SIG, x0=(0.0, 0.0, math.pi - 0.001))
    assert ekf.update(0.0, 0.0, -math.pi + 0.01)  # innovation +0.011 rad, K = 1/2
    assert ekf.state[2] == pytest.approx(-math.pi + 0.0045, abs=1e-12)


def test_symmetry_is_checked_to_1e_12_relative() -> None:
    ekf = EKF(*SIG)
    for p01, p10 in ((0.5, 0.5 + 1e-8), (0.5, 0.4999)):
        p0 = np.array([[1.0, p01, 0.0], [p10, 1.0, 0.0], [0.0, 0.0, 1.0]])
        with pytest.raises(ValueError, match="symmetric"):
            ekf.reset((0, 0, 0), p0)
    ekf.reset((0, 0, 0), [[1.0, 0.5, 0.0], [0.5 * (1 + 1e-13), 1.0, 0.0], [0.0, 0.0, 1.0]])


def test_without_state_noise_p_grows_by_the_odometry_noise_only() -> None:
    """Default q_x = q_y = q_theta = 0: P = A P A^T + W diag(sigma_v^2, sigma_w^2) W^T."""
    ekf = EKF(*SIG, x0=(0.0, 0.0, 0.4))
    p0 = ekf.covariance
    ekf.predict(0.5, 0.3, 0.02)
    a, w = motion_jacobians((0.0, 0.0, 0.4), (0.5, 0.3), 0.02)
    want = a @ p0 @ a.T + w @ np.diag([SIG[0] ** 2, SIG[1] ** 2]) @ w.T
    np.testing.assert_allclose(ekf.covariance, want, rtol=1e-12, atol=1e-18)
