"""Performance indices (Appendix C, eq 5.2) against closed forms and scipy quadrature.

The accumulator uses the left-rectangle rule on t_k = k dt, k = 0..N-1, T = N dt. Oracles:
* e constant or linear in t: closed-form integrals, with the rule's exact error
  (f(T) - f(0)) dt / 2 for a linear integrand and the bound (f(T) - f(0)) dt for a monotone one;
  and the exact finite sums (to rounding, rtol 1e-12).
* random smooth signals: the identity left rule = trapezoid(f_0..f_N) - (f_N - f_0) dt / 2
  (scipy.integrate.trapezoid; to rounding) and scipy.integrate.quad of the continuous
  signal within the rule's bound dt * total variation.
* the chattering index of known square waves: 2 A per flip, summed over both wheels, / T.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pytest
from scipy import integrate

from twmr_mj.metrics import METRIC_KEYS, MetricsAccumulator

DT = 1e-3
N = 2000
T = N * DT


def _run(
    ex: Callable[[float], float],
    ey: Callable[[float], float] = lambda t: 0.0,
    eth: Callable[[float], float] = lambda t: 0.0,
    tau_r: Callable[[int], float] = lambda k: 0.0,
    tau_l: Callable[[int], float] = lambda k: 0.0,
    sat: Callable[[int], bool] = lambda k: False,
    n: int = N,
    dt: float = DT,
    t0: float = 0.0,
) -> dict[str, float]:
    """Feed n steps whose error components are ex(t), ey(t), heading error eth(t)."""
    acc = MetricsAccumulator(dt)
    for k in range(n):
        t = t0 + k * dt
        # reference on a circle, robot offset by (ex, ey) from it
        x_r, y_r, theta_r = math.cos(t), math.sin(t), t + math.pi / 2
        acc.update(t, x_r + ex(t), y_r + ey(t), theta_r - eth(t), x_r, y_r, theta_r,
                   tau_r(k), tau_l(k), sat(k))
    assert acc.n_steps == n
    return acc.result()


def test_keys_exactly() -> None:
    keys = ("itae", "iae", "ise", "mse", "heading_iae", "max_error", "effort", "chattering",
            "saturation_time", "duration", "settle_time_2cm", "settle_time_1cm", "reach_iae",
            "overshoot", "ss_iae", "ss_rms", "ss_max", "ss_chattering")
    assert tuple(_run(lambda t: 0.1).keys()) == keys == METRIC_KEYS


def test_constant_error() -> None:
    """e = c: ITAE = c T^2/2, IAE = c T, ISE = c^2 T, MSE = c^2, max = c."""
    c = 0.037
    alpha = 0.7  # the error vector's direction does not matter
    r = _run(lambda t: c * math.cos(alpha), lambda t: c * math.sin(alpha))
    # exact rectangle sums
    assert r["itae"] == pytest.approx(c * DT**2 * N * (N - 1) / 2, rel=1e-12)
    assert r["iae"] == pytest.approx(c * T, rel=1e-12)
    assert r["ise"] == pytest.approx(c * c * T, rel=1e-12)
    assert r["mse"] == pytest.approx(c * c, rel=1e-12)
    assert r["max_error"] == pytest.approx(c, rel=1e-12)
    assert r["duration"] == pytest.approx(T, rel=1e-15)
    # closed form: the left rule misses exactly c T dt / 2 of ITAE (integrand c t)
    assert c * T**2 / 2 - r["itae"] == pytest.approx(c * T * DT / 2, rel=1e-9)


def test_linear_error() -> None:
    """e = a t: IAE = a T^2/2, ITAE = a T^3/3, ISE = a^2 T^3/3, MSE = a^2 T^2/3."""
    a = 0.05
    r = _run(lambda t: a * t)
    k = np.arange(N, dtype=float)
    assert r["iae"] == pytest.approx(a * DT**2 * k.sum(), rel=1e-12)
    assert r["itae"] == pytest.approx(a * DT**3 * (k**2).sum(), rel=1e-12)
    assert r["ise"] == pytest.approx(a**2 * DT**3 * (k**2).sum(), rel=1e-12)
    # closed forms, within the left rule's bound (f(T) - f(0)) dt for increasing f
    for key, exact, f_t in (
        ("iae", a * T**2 / 2, a * T),
        ("itae", a * T**3 / 3, a * T * T),
        ("ise", a**2 * T**3 / 3, (a * T) ** 2),
    ):
        assert 0 < exact - r[key] <= f_t * DT, key
    # linear integrand: the error is exactly (f(T) - f(0)) dt / 2
    assert a * T**2 / 2 - r["iae"] == pytest.approx(a * T * DT / 2, rel=1e-9)
    assert r["mse"] == pytest.approx(r["ise"] / T, rel=1e-12)
    assert r["max_error"] == pytest.approx(a * (N - 1) * DT, rel=1e-12)


class _Signal:
    """A random sum of 4 sines, |f| <= 4 scale, frequencies 0.2-5 Hz; scalar and vector forms."""

    def __init__(self, rng: np.random.Generator, scale: float) -> None:
        self.amp = rng.uniform(-scale, scale, 4)
        self.omega = 2 * np.pi * rng.uniform(0.2, 5.0, 4)
        self.phase = rng.uniform(0, 2 * np.pi, 4)
        self._terms = list(zip(self.amp.tolist(), self.omega.tolist(), self.phase.tolist(),
                               strict=True))

    def __call__(self, t: float) -> float:
        return sum(a * math.sin(w * t + p) for a, w, p in self._terms)

    def vec(self, t: np.ndarray) -> np.ndarray:
        return np.sin(t[:, None] * self.omega + self.phase) @ self.amp


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_random_signals_against_scipy(seed: int) -> None:
    rng = np.random.default_rng(seed)
    ex, ey = _Signal(rng, 0.05), _Signal(rng, 0.05)
    eth = _Signal(rng, 1.5)  # reaches beyond pi: the wrap matters
    fr, fl = _Signal(rng, 1.0), _Signal(rng, 1.0)
    r = _run(ex, ey, eth, lambda k: fr(k * DT), lambda k: fl(k * DT))

    def wrapped(t: np.ndarray) -> np.ndarray:
        return np.abs(np.remainder(eth.vec(t) + np.pi, 2 * np.pi) - np.pi)

    def e(t: np.ndarray) -> np.ndarray:
        return np.hypot(ex.vec(t), ey.vec(t))

    integrands: dict[str, Callable[[np.ndarray], np.ndarray]] = {
        "iae": e,
        "itae": lambda t: t * e(t),
        "ise": lambda t: e(t) ** 2,
        "heading_iae": wrapped,
        "effort": lambda t: fr.vec(t) ** 2 + fl.vec(t) ** 2,
    }
    t_grid = np.arange(N + 1) * DT
    t_dense = np.linspace(0.0, T, 20 * N + 1)
    for key, f in integrands.items():
        samples = f(t_grid)
        trap = integrate.trapezoid(samples, t_grid)
        # exact identity between the two rules on the same samples
        assert r[key] == pytest.approx(trap - (samples[-1] - samples[0]) * DT / 2,
                                       rel=1e-10, abs=1e-14), key
        exact, _ = integrate.quad(lambda t, f=f: float(f(np.array([t]))[0]), 0.0, T,
                                  limit=400, epsabs=1e-12, epsrel=1e-12)
        total_variation = float(np.abs(np.diff(f(t_dense))).sum())
        assert abs(r[key] - exact) <= DT * total_variation + 1e-12, key
        # smooth f: the error is ~ (f(T) - f(0)) dt / 2 <= dt TV / 2 (the bound is not vacuous)
        assert abs(r[key] - exact) < 0.5 * DT * total_variation + 1e-12, key
    assert r["mse"] == pytest.approx(r["ise"] / T, rel=1e-12)


def test_heading_error_is_wrapped() -> None:
    """theta_r = pi - 0.1 vs theta = -pi + 0.1 is 0.2 rad apart, not 2 pi - 0.2."""
    acc = MetricsAccumulator(DT)
    for k in range(N):
        acc.update(k * DT, 0.0, 0.0, -math.pi + 0.1, 0.0, 0.0, math.pi - 0.1, 0.0, 0.0, False)
    assert acc.result()["heading_iae"] == pytest.approx(0.2 * T, rel=1e-9)
    # unwrapped reference heading (several laps) vs a wrapped robot heading
    acc.reset()
    for k in range(N):
        acc.update(k * DT, 0.0, 0.0, 0.1, 0.0, 0.0, 10 * math.pi + 0.4, 0.0, 0.0, False)
    assert acc.result()["heading_iae"] == pytest.approx(0.3 * T, rel=1e-9)


def test_chattering_of_square_waves() -> None:
    """tau_R flips +-A every step, tau_L is a 10 Hz square wave of amplitude B."""
    amp_r, amp_l, half = 0.3, 1.1, 50  # tau_L flips every 50 steps (10 Hz at 1 ms)
    n = 1000
    r = _run(lambda t: 0.0, tau_r=lambda k: amp_r * (-1) ** k,
             tau_l=lambda k: amp_l if (k // half) % 2 == 0 else -amp_l, n=n)
    flips_l = (n - 1) // half
    expected = (2 * amp_r * (n - 1) + 2 * amp_l * flips_l) / (n * DT)
    assert r["chattering"] == pytest.approx(expected, rel=1e-12)
    # ~ 4 A f per wheel for long runs: 4 * 0.3 * 500 + 4 * 1.1 * 10 = 644 N m/s
    assert r["chattering"] == pytest.approx(4 * amp_r * 500 + 4 * amp_l * 10, rel=5e-3)
    # the effort of the square waves is (A^2 + B^2) T
    assert r["effort"] == pytest.approx((amp_r**2 + amp_l**2) * n * DT, rel=1e-12)


def test_constant_torque_has_no_chattering() -> None:
    r = _run(lambda t: 0.0, tau_r=lambda k: 1.5, tau_l=lambda k: -0.5)
    assert r["chattering"] == 0.0
    assert r["effort"] == pytest.approx((1.5**2 + 0.5**2) * T, rel=1e-12)


def test_saturation_time_counts_steps() -> None:
    r = _run(lambda t: 0.0, sat=lambda k: 100 <= k < 350 or k == 1999)
    assert r["saturation_time"] == pytest.approx(251 * DT, rel=1e-12)


def test_itae_uses_the_given_time() -> None:
    """A run that starts at t0 weights |e| by the absolute time t0 + k dt."""
    c, t0 = 0.02, 5.0
    r = _run(lambda t: c, t0=t0)
    assert r["itae"] == pytest.approx(c * DT * (N * t0 + DT * N * (N - 1) / 2), rel=1e-12)
    assert r["duration"] == pytest.approx(T)


def test_empty_and_non_finite() -> None:
    r = MetricsAccumulator(DT).result()
    assert r["duration"] == 0.0 and r["iae"] == 0.0 and r["itae"] == 0.0
    assert math.isnan(r["mse"]) and math.isnan(r["chattering"])
    acc = MetricsAccumulator(DT)
    acc.update(0.0, 0.1, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, False)
    acc.update(DT, math.nan, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, False)
    r = acc.result()
    assert math.isnan(r["iae"]) and math.isnan(r["max_error"])
    # a non-finite error says nothing about settling (not "settled at dt")
    assert math.isnan(r["settle_time_2cm"]) and math.isnan(r["settle_time_1cm"])
    assert math.isnan(r["reach_iae"])


@pytest.mark.parametrize("dt", [0.0, -1e-3, math.nan, math.inf, True, "0.001"])
def test_invalid_dt(dt: object) -> None:
    with pytest.raises(ValueError, match="dt"):
        MetricsAccumulator(dt)  # type: ignore[arg-type]


# ---- reaching phase and steady state ------------------------------------------------------
def _feed(e: Callable[[float], float], n: int = N, dt: float = DT,
          steady_from: float | None = T / 2,
          tau: Callable[[int], float] = lambda k: 0.0) -> dict[str, float]:
    """n steps with a pure x error e(t) (the reference at the origin), torque tau(k) on the
    right wheel."""
    acc = MetricsAccumulator(dt, steady_from=steady_from)
    for k in range(n):
        t = k * dt
        acc.update(t, e(t), 0.0, 0.0, 0.0, 0.0, 0.0, tau(k), 0.0, False)
    return acc.result()


def test_settle_times_of_an_exponential_decay() -> None:
    """e = c exp(-t/tau): it enters the band b for good at t_b = tau ln(c/b); the rule's
    sample grid finds the first sample at or after it, so 0 <= found - t_b < dt. The IAE up
    to the 2 cm settle time is c tau (1 - exp(-t_2/tau)) within the left rule's dt c bound."""
    c, tau = 0.1, 0.3
    r = _feed(lambda t: c * math.exp(-t / tau))
    for key, band in (("settle_time_2cm", 0.02), ("settle_time_1cm", 0.01)):
        exact = tau * math.log(c / band)
        assert 0.0 <= r[key] - exact < DT, key
    t2 = r["settle_time_2cm"]
    assert r["reach_iae"] == pytest.approx(c * tau * (1 - math.exp(-t2 / tau)), abs=c * DT)
    assert r["settle_time_1cm"] > r["settle_time_2cm"]
    # monotone decay: after it first enters the band the peak is the entry value itself
    assert 0.019 < r["overshoot"] <= 0.02


def test_overshoot_is_the_peak_after_first_entry() -> None:
    """Down to 5 mm by t = 0.5 s, then a bump of 3 cm at t = 1 s, back to 5 mm: overshoot =
    3 cm, and the 2 cm settle time is after the bump, not the first entry."""
    def e(t: float) -> float:
        if t < 0.5:
            return 0.1 - (0.1 - 0.005) * t / 0.5
        return 0.005 + 0.025 * math.exp(-((t - 1.0) / 0.05) ** 2)
    r = _feed(e)
    assert r["overshoot"] == pytest.approx(0.03, abs=1e-6)
    # the bump leaves the 2 cm band until 1 + 0.05 sqrt(ln(25/15))
    exit_t = 1.0 + 0.05 * math.sqrt(math.log(0.025 / 0.015))
    assert 0.0 <= r["settle_time_2cm"] - exit_t < DT
    assert r["max_error"] == pytest.approx(0.1)


def test_never_settled_and_never_left() -> None:
    r = _feed(lambda t: 0.05)
    assert math.isnan(r["settle_time_2cm"]) and math.isnan(r["settle_time_1cm"])
    assert math.isnan(r["reach_iae"]) and math.isnan(r["overshoot"])
    r = _feed(lambda t: 0.004)
    assert r["settle_time_2cm"] == 0.0 and r["settle_time_1cm"] == 0.0
    assert r["reach_iae"] == 0.0
    assert r["overshoot"] == pytest.approx(0.004)
    # inside the 2 cm band, outside the 1 cm band, to the end
    r = _feed(lambda t: 0.015)
    assert r["settle_time_2cm"] == 0.0 and math.isnan(r["settle_time_1cm"])


def test_steady_state_window_against_closed_forms() -> None:
    """e = a + b sin(2 pi f t) on [T/2, T) with whole periods: int = a T/2, RMS =
    sqrt(a^2 + b^2/2), max = a + b; a large transient before T/2 changes none of them."""
    a, b, f = 0.003, 0.001, 5.0  # 5 periods in the 1 s window

    def e(t: float) -> float:
        return 0.5 if t < T / 2 else a + b * math.sin(2 * math.pi * f * t)
    r = _feed(e)
    assert r["ss_iae"] == pytest.approx(a * T / 2, rel=1e-9)
    assert r["ss_rms"] == pytest.approx(math.sqrt(a * a + b * b / 2), rel=1e-9)
    assert r["ss_max"] == pytest.approx(a + b, rel=1e-4)
    assert r["iae"] > 100 * r["ss_iae"]


def test_steady_state_chattering_counts_only_the_window() -> None:
    """A square wave of amplitude A, flipping every sample, only in the second half: the
    whole-run index is half the steady one (the first half adds nothing but time), and the
    window's index is 2 A per step over dt."""
    amp = 0.2

    def tau(k: int) -> float:
        return amp * (1 if k % 2 else -1) if k >= N // 2 else 0.0
    r = _feed(lambda t: 0.0, tau=tau)
    assert r["ss_chattering"] == pytest.approx(2 * amp * (N // 2 - 1) / (N // 2 * DT))
    # the jump from 0 into the wave at the window's start is not counted in the window
    assert r["chattering"] == pytest.approx((2 * amp * (N // 2 - 1) + amp) / T)


def test_steady_state_absent() -> None:
    r = _feed(lambda t: 0.01, steady_from=None)
    assert all(math.isnan(r[k]) for k in ("ss_iae", "ss_rms", "ss_max", "ss_chattering"))
    r = _feed(lambda t: 0.01, n=100, steady_from=1.0)  # stopped before the window
    assert math.isnan(r["ss_iae"]) and math.isnan(r["ss_rms"])
    with pytest.raises(ValueError, match="steady_from"):
        MetricsAccumulator(DT, steady_from=-1.0)
    with pytest.raises(ValueError, match="steady_from"):
        MetricsAccumulator(DT, steady_from=math.nan)


def test_band_edges_count_as_inside() -> None:
    """The bands are closed: e = 2 cm (exactly, hypot(0.02, 0)) is inside the 2 cm band, e =
    1 cm inside the 1 cm band."""
    r = _feed(lambda t: 0.02)
    assert r["settle_time_2cm"] == 0.0 and r["reach_iae"] == 0.0
    assert r["overshoot"] == 0.02  # entered the 2 cm band at the first sample
    assert math.isnan(r["settle_time_1cm"])
    r = _feed(lambda t: 0.01)
    assert r["settle_time_1cm"] == 0.0 and r["settle_time_2cm"] == 0.0


def test_out_of_the_band_only_at_the_first_sample() -> None:
    """Out at k = 0 only: settled from the next sample, t = dt (not 0, "never left")."""
    r = _feed(lambda t: 0.05 if t == 0.0 else 0.001)
    assert r["settle_time_2cm"] == DT and r["settle_time_1cm"] == DT
    assert r["reach_iae"] == pytest.approx(0.05 * DT)


def test_steady_state_from_zero_is_the_whole_run() -> None:
    """steady_from = 0 is valid: the window is the whole run; 0.5 s starts it at step 500."""
    def e(t: float) -> float:
        return 0.01 + 0.005 * math.sin(7 * t)
    r = _feed(e, steady_from=0.0)
    assert r["ss_iae"] == r["iae"] and r["ss_max"] == r["max_error"]
    r = _feed(e, steady_from=0.5)
    want = sum(e(k * DT) for k in range(500, N)) * DT
    assert r["ss_iae"] == pytest.approx(want, rel=1e-12)


def test_steady_state_chattering_of_both_wheels_over_a_short_window() -> None:
    """Square waves on both wheels (amplitudes A and B, opposite phases) in a 0.5 s window:
    the window's index is 2 (A + B) per step over dt, and it is per second of the window
    (a 1 s window would not tell a division by its length from a product)."""
    a_r, a_l = 0.2, 0.05
    acc = MetricsAccumulator(DT, steady_from=1.5)
    for k in range(N):
        sign = 1 if k % 2 else -1
        acc.update(k * DT, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, a_r * sign, -a_l * sign, False)
    r = acc.result()
    n_w = N - 1500
    assert r["ss_chattering"] == pytest.approx(2 * (a_r + a_l) * (n_w - 1) / (n_w * DT),
                                               rel=1e-12)


@pytest.mark.parametrize("bad", [-1.0, math.nan, math.inf, True, "1.0"])
def test_invalid_steady_from(bad: object) -> None:
    with pytest.raises(ValueError, match=r"^MetricsAccumulator.steady_from = .*: expected a "
                                         r"finite number >= 0 \[s\] or None$"):
        MetricsAccumulator(DT, steady_from=bad)  # type: ignore[arg-type]
