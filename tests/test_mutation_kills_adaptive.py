"""Tests that kill mutmut's survivors in twmr_mj/controllers/adaptive.py (tests/README.md,
"Mutation testing"): the Plestan et al. 2010 adaptation law and its ABSMC / ABFSMC loops.

The oracles: the fixed-gain BSMC / BFSMC of ``sliding`` (with a zero rate the adaptive loop
is that loop, bit for bit, whatever model and filter it is given), the law's rules written
out here (growth held while the actuator clips, the floor and the ceiling), and the scenario
schema's documented defaults of [gains.absmc] / [gains.abfsmc].
"""

from __future__ import annotations

import numpy as np
import pytest

from twmr_mj.controllers.adaptive import ABFSMC, ABSMC, gain_bounds, make_adaptive, plestan_step
from twmr_mj.controllers.fuzzy import FuzzySlidingTerm
from twmr_mj.controllers.sliding import BFSMC, BSMC
from twmr_mj.params import RobotParams
from twmr_mj.scenario_schema import DEFAULTS

DT = 1e-3
BASE = {"beta_v": 5.0, "beta_w": 4.0, "k_v": 2.0, "k_w": 3.0, "alpha": 0.05}
FUZZY = {"k_s_v": 10.0, "k_sdot_v": 0.01, "k_u_v": 3.0, "k_s_w": 8.0, "k_sdot_w": 0.02,
         "k_u_w": 5.0}
OTHER = RobotParams(m=13.0, I=0.9, R=0.08, L=0.21)  # not the thesis robot
ROWS = np.random.default_rng(11).normal(0, 0.5, (300, 6)).tolist()


def _abfsmc(**kw: object) -> ABFSMC:
    return ABFSMC(BASE["beta_v"], BASE["beta_w"], *FUZZY.values(), dt=DT, **kw)  # type: ignore[arg-type]


def _bfsmc(**kw: object) -> BFSMC:
    return BFSMC(BASE["beta_v"], BASE["beta_w"],
                 FuzzySlidingTerm(FUZZY["k_s_v"], FUZZY["k_sdot_v"], FUZZY["k_u_v"]).fast,
                 FuzzySlidingTerm(FUZZY["k_s_w"], FUZZY["k_sdot_w"], FUZZY["k_u_w"]).fast, DT,
                 **kw)  # type: ignore[arg-type]


def _same_run(fixed: BSMC | BFSMC, adaptive: ABSMC | ABFSMC) -> None:
    for r in ROWS:
        assert fixed.torque(*r) == adaptive.torque(*r)
        assert (fixed.s1_dot, fixed.s2_dot) == (adaptive.s1_dot, adaptive.s2_dot)


@pytest.mark.parametrize("kw", [{"model": OTHER}, {"s_dot_tau": 0.03},
                                {"model": OTHER, "s_dot_tau": 0.0}])
def test_zero_rate_is_the_fixed_gain_loop_with_the_same_model_and_filter(
        kw: dict[str, object]) -> None:
    """The nominal model (E^-1, eq 4.31) and the s_dot filter reach the base loop."""
    zero = {"gamma_v": 0.0, "gamma_w": 0.0}
    _same_run(BSMC(**BASE, dt=DT, **kw), ABSMC(**BASE, dt=DT, **zero, **kw))  # type: ignore[arg-type]
    _same_run(_bfsmc(**kw), _abfsmc(**zero, **kw))
    # and the model matters: the thesis robot's loop gives other torques
    assert ABSMC(**BASE, dt=DT, **zero).torque(*ROWS[0]) != \
        ABSMC(**BASE, dt=DT, **zero, model=OTHER).torque(*ROWS[0])


def test_default_filter_is_the_fixed_gain_loops() -> None:
    _same_run(BSMC(**BASE, dt=DT), ABSMC(**BASE, dt=DT, gamma_v=0.0, gamma_w=0.0))


@pytest.mark.parametrize("name", ["absmc", "abfsmc"])
def test_constructor_defaults_are_the_scenarios_documented_defaults(name: str) -> None:
    want = DEFAULTS["gains"][name]
    assert set(want) == {"gamma_v", "gamma_w", "eps_v", "eps_w", "k_min_ratio", "k_max_ratio"}
    ctl = ABSMC(**BASE, dt=DT) if name == "absmc" else _abfsmc()
    ad = ctl.adaptation
    assert {k: getattr(ad, k) for k in want} == want


@pytest.mark.parametrize("name", ["absmc", "abfsmc"])
def test_make_adaptive_passes_the_law_and_the_model(name: str) -> None:
    law = {"gamma_v": 7.0, "gamma_w": 0.5, "eps_v": 0.03, "eps_w": 0.04, "k_min_ratio": 0.5,
           "k_max_ratio": 3.0}
    gains = {"bsmc": BASE, "bfsmc": FUZZY | {"beta_v": 5.0, "beta_w": 4.0}, name: law}
    ctl = make_adaptive(name, gains, DT, OTHER)
    assert {k: getattr(ctl.adaptation, k) for k in law} == law
    if name == "absmc":
        want: ABSMC | ABFSMC = ABSMC(**BASE, dt=DT, model=OTHER, **law)  # type: ignore[arg-type]
    else:
        want = _abfsmc(model=OTHER, **law)
    for r in ROWS[:50]:
        assert ctl.torque(*r) == want.torque(*r)
    with pytest.raises(ValueError, match=r"^controller = 'bsmc': expected absmc or abfsmc$"):
        make_adaptive("bsmc", gains, DT, None)


@pytest.mark.parametrize("key", ["k_u_v", "k_u_w"])
def test_abfsmc_output_gain_errors_name_it(key: str) -> None:
    kw = dict(FUZZY) | {key: 0.0}
    with pytest.raises(ValueError, match=rf"^{key} = 0\.0: expected a finite number > 0$"):
        ABFSMC(BASE["beta_v"], BASE["beta_w"], *kw.values(), dt=DT)


def _clipping(ctl: ABSMC, e_v: float, e_w: float, n: int) -> None:
    """n steps with constant velocity errors and the actuator clipping at every step: the
    surface's integral is frozen at 0 (conditional integration), so s1 = e_v, s2 = e_w."""
    for _ in range(n):
        ctl.torque(e_v, e_w, 0.0, 0.0, 0.0, 0.0)
        ctl.notify_saturation(True)
        assert (ctl.s1, ctl.s2) == (e_v, e_w)


@pytest.mark.parametrize("growing", ["v", "w"])
def test_one_growing_channel_is_held_while_clipping_the_other_decays(growing: str) -> None:
    """Growth dropped on a clipped step even when it is slow (rate 0.4 or 0.6 per s, below
    1) and only one channel grows; the other channel's decay is kept."""
    ctl = ABSMC(**BASE, dt=DT, gamma_v=2.0, gamma_w=2.0, eps_v=0.02, eps_w=0.02)
    e_out, e_in = 0.1, 0.01  # outside and inside the band |s| <= 0.02
    n = 100
    if growing == "v":
        _clipping(ctl, e_out, e_in, n)
        held, decayed, k0_d, a = ctl.k_v, ctl.k_w, BASE["k_w"], e_in
    else:
        _clipping(ctl, e_in, e_out, n)
        held, decayed, k0_d, a = ctl.k_w, ctl.k_v, BASE["k_v"], e_in
    assert held == (BASE["k_v"] if growing == "v" else BASE["k_w"])
    # the first step commits nothing (K_0 = K0), the n - 1 after it decay at 2 K0 |s|
    assert decayed == pytest.approx(k0_d - (n - 1) * 2.0 * k0_d * a * DT, rel=1e-12)
    assert ctl.adaptation.n_held == n - 1


def test_no_growth_to_hold_counts_no_held_step() -> None:
    """With a zero rate nothing grows: clipped steps are not counted as held."""
    ctl = ABSMC(**BASE, dt=DT, gamma_v=0.0, gamma_w=0.0)
    _clipping(ctl, 0.3, 0.01, 20)
    _clipping(ctl, 0.01, 0.3, 20)
    assert ctl.adaptation.n_held == 0
    assert (ctl.k_v, ctl.k_w) == (BASE["k_v"], BASE["k_w"])


def test_the_gains_decay_to_the_floor_and_stay_there() -> None:
    """Inside the band the gain decays at gamma K0 |s| (here 1 and 1.5 per s) down to
    k_min = 0.25 K0, reached after 1.5 s, and not below."""
    ctl = ABSMC(**BASE, dt=DT, gamma_v=50.0, gamma_w=50.0, eps_v=0.02, eps_w=0.02)
    _clipping(ctl, 0.01, -0.01, 1000)
    assert ctl.k_v == pytest.approx(2.0 - 999 * 1.0 * DT, rel=1e-12)
    _clipping(ctl, 0.01, -0.01, 1000)
    assert (ctl.k_v, ctl.k_w) == (0.25 * BASE["k_v"], 0.25 * BASE["k_w"])
    assert ctl.adaptation.n_held == 0  # decay is never held


def test_gain_bounds_are_the_ratios_times_k0_with_both_ends_of_the_range_allowed() -> None:
    """0 < k_min_ratio <= 1 <= k_max_ratio: the ends 1 and 1 are allowed (a gain that only
    grows, or only decays)."""
    assert gain_bounds(2.0, 0.25, 4.0) == (0.5, 8.0)
    assert gain_bounds(3.0, 1.0, 1.0) == (3.0, 3.0)
    assert gain_bounds(3.0, 1.0, 1.5) == (3.0, 4.5)


@pytest.mark.parametrize(("lo", "hi", "text"), [
    (0.0, 4.0, "k_min_ratio = 0.0: expected a finite number > 0"),
    (0.25, float("nan"), "k_max_ratio = nan: expected a finite number > 0"),
    (1.5, 4.0, "k_min_ratio = 1.5: expected a number in (0, 1] (the floor at or below the "
               "nominal gain)"),
    (0.25, 0.5, "k_max_ratio = 0.5: expected a number >= 1 (the ceiling at or above the "
                "nominal gain)"),
])
def test_gain_bounds_errors_word_for_word(lo: float, hi: float, text: str) -> None:
    with pytest.raises(ValueError) as info:
        gain_bounds(2.0, lo, hi)
    assert str(info.value) == text


@pytest.mark.parametrize(("key", "text"), [
    ("gamma_v", "gamma_v = -1.0: expected a finite number >= 0"),
    ("eps_w", "eps_w = -1.0: expected a finite number > 0"),
])
def test_adaptation_errors_name_each_argument(key: str, text: str) -> None:
    with pytest.raises(ValueError) as info:
        ABSMC(**BASE, dt=DT, **{key: -1.0})  # type: ignore[arg-type]
    assert str(info.value) == text


def test_a_slow_growth_is_held_too_when_clipped() -> None:
    """plestan_step: a rate of 0.4 per s (below 1) is dropped on a clipped step."""
    lo, hi = gain_bounds(2.0, 0.25, 4.0)
    rate = 2.0 * 2.0 * 0.1  # gamma K0 |s|, |s| = 0.1 > eps
    assert plestan_step(2.0, 2.0, 0.1, DT, 2.0, 0.02, lo, hi) == 2.0 + rate * DT
    assert plestan_step(2.0, 2.0, 0.1, DT, 2.0, 0.02, lo, hi, saturated=True) == 2.0
