"""The adaptive switching gain (Plestan et al. 2010 eq 9, ``twmr_mj.controllers.adaptive``):
the law against a closed form and scipy's solve_ivp, its bounds and anti-windup, the
controllers' use of it, and the scenario wiring (absmc / abfsmc)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from twmr_mj import loop, plugins, scenario
from twmr_mj.controllers.adaptive import (
    ABFSMC,
    ABSMC,
    gain_bounds,
    plestan_rate,
    plestan_step,
)
from twmr_mj.controllers.fuzzy import FuzzySlidingTerm
from twmr_mj.controllers.sliding import BFSMC, BSMC

DT = 1e-3
BASE = {"beta_v": 5.0, "beta_w": 4.0, "k_v": 2.0, "k_w": 3.0, "alpha": 0.05}
FUZZY = {"k_s_v": 10.0, "k_sdot_v": 0.01, "k_u_v": 3.0, "k_s_w": 8.0, "k_sdot_w": 0.02,
         "k_u_w": 5.0}


def _iterate(s: np.ndarray, k0: float, dt: float, gamma: float, eps: float,
             lo: float = 0.0, hi: float = math.inf) -> np.ndarray:
    k = [k0]
    for sn in s[:-1]:
        k.append(plestan_step(k[-1], k0, float(sn), dt, gamma, eps, lo, hi))
    return np.array(k)


@pytest.mark.parametrize(("a", "sign"), [(0.3, 1.0), (0.01, -1.0), (0.02, 0.0)])
def test_constant_surface_gives_the_closed_form_ramp_and_stops_at_the_bound(
        a: float, sign: float) -> None:
    """|s| = a constant: K(t) = clip(K0 + sign(a - eps) gamma K0 a t, k_min, k_max)."""
    k0, gamma, eps = 2.0, 10.0, 0.02
    lo, hi = gain_bounds(k0, 0.25, 4.0)
    n = 20_000
    t = np.arange(n) * DT
    k = _iterate(np.full(n, -a), k0, DT, gamma, eps, lo, hi)  # the sign of s is irrelevant
    want = np.clip(k0 + sign * gamma * k0 * a * t, lo, hi)
    np.testing.assert_allclose(k, want, rtol=1e-9, atol=1e-12)
    assert k[-1] == (hi if sign > 0 else lo if sign < 0 else k0)


def test_law_matches_solve_ivp_for_a_prescribed_surface_and_converges_at_first_order() -> None:
    """s(t) = 0.05 sin(3 t) + 0.01 crosses the band |s| <= eps back and forth; inside the
    bounds the forward-Euler gain equals the ODE's solution to O(dt)."""
    k0, gamma, eps = 1.0, 4.0, 0.03

    def s_of(t: np.ndarray | float) -> np.ndarray | float:
        return 0.05 * np.sin(3.0 * t) + 0.01

    def rhs(t: float, k: np.ndarray) -> list[float]:
        a = abs(float(s_of(t)))
        return [gamma * k0 * a * float(np.sign(a - eps))]

    T = 4.0
    ref = solve_ivp(rhs, (0.0, T), [k0], method="LSODA", rtol=1e-11, atol=1e-13,
                    dense_output=True, max_step=1e-3)
    errs = []
    for dt in (1e-3, 5e-4):
        t = np.arange(round(T / dt) + 1) * dt
        k = _iterate(np.asarray(s_of(t)), k0, dt, gamma, eps)
        errs.append(float(np.max(np.abs(k - ref.sol(t)[0]))))
    assert errs[0] < 5e-4  # O(dt): about dt times the rate's jumps at the band edge
    assert 1.6 < errs[0] / errs[1] < 2.4  # first order


def test_rate_is_zero_on_the_band_edge_and_odd_in_nothing() -> None:
    assert plestan_rate(2.0, 0.02, 3.0, 0.02) == 0.0
    assert plestan_rate(2.0, -0.5, 3.0, 0.02) == plestan_rate(2.0, 0.5, 3.0, 0.02) == 3.0
    assert plestan_rate(2.0, 0.01, 3.0, 0.02) == pytest.approx(-0.06)


def test_saturated_steps_do_not_grow_the_gain_but_still_decay() -> None:
    """No wind-up: with the actuator clipping, growth is discarded, decay kept."""
    lo, hi = gain_bounds(2.0, 0.25, 4.0)
    assert plestan_step(2.0, 2.0, 0.5, DT, 3.0, 0.02, lo, hi, saturated=True) == 2.0
    assert plestan_step(2.0, 2.0, 0.01, DT, 3.0, 0.02, lo, hi, saturated=True) < 2.0
    ctl = ABSMC(**BASE, dt=DT, gamma_v=50.0, gamma_w=50.0)
    for _ in range(200):  # a big, persistent velocity error with every step clipped
        ctl.torque(1.0, 1.0, 0.0, 0.0, 0.0, 0.0)
        ctl.notify_saturation(True)
    assert (ctl.k_v, ctl.k_w) == (BASE["k_v"], BASE["k_w"])
    assert ctl.adaptation.n_held == 199
    for _ in range(200):  # the same without clipping: the gains grow to the ceiling
        ctl.torque(1.0, 1.0, 0.0, 0.0, 0.0, 0.0)
    assert ctl.k_v == 4.0 * BASE["k_v"] and ctl.k_w == 4.0 * BASE["k_w"]


@pytest.mark.parametrize("cls", ["absmc", "abfsmc"])
def test_controllers_apply_the_law_to_their_own_surface_within_bounds(cls: str) -> None:
    """K_{n+1} = plestan_step(K_n, K0, s_n): the gain trajectory equals the law applied to
    the controller's logged surface, stays in [k_min, k_max], and the switching term is
    K_n times the fixed-gain term."""
    rng = np.random.default_rng(7)
    ad = {"gamma_v": 30.0, "gamma_w": 20.0, "eps_v": 0.05, "eps_w": 0.1,
          "k_min_ratio": 0.5, "k_max_ratio": 2.0}
    if cls == "absmc":
        ctl: ABSMC | ABFSMC = ABSMC(**BASE, dt=DT, **ad)
        k0 = (BASE["k_v"], BASE["k_w"])
    else:
        ctl = ABFSMC(BASE["beta_v"], BASE["beta_w"], *FUZZY.values(), dt=DT, **ad)
        k0 = (FUZZY["k_u_v"], FUZZY["k_u_w"])
    ks, ss, us = [], [], []
    v = w = 0.0
    for n in range(3000):
        v_c, w_c = 0.3 * math.sin(n * 3e-3), 0.8 * math.cos(n * 2e-3)
        tau = ctl.torque(v_c, w_c, 0.0, 0.0, v, w)
        ks.append((ctl.adaptation.k_v, ctl.adaptation.k_w))
        # the gains in use are published on the controller, each channel on its own name
        published = (ctl.k_v, ctl.k_w) if isinstance(ctl, ABSMC) else (ctl.k_u_v, ctl.k_u_w)
        assert published == ks[-1], n
        ss.append((ctl.s1, ctl.s2, ctl.s1_dot, ctl.s2_dot))
        us.append((ctl.u1, ctl.u2))
        v += DT * 0.5 * (tau[0] + tau[1]) + rng.normal(0, 0.002)  # a crude, noisy plant
        w += DT * 2.0 * (tau[0] - tau[1]) + rng.normal(0, 0.004)
    k = np.array(ks)
    s = np.array(ss)
    for ch in (0, 1):
        lo, hi = gain_bounds(k0[ch], 0.5, 2.0)
        g, e = (ad["gamma_v"], ad["eps_v"]) if ch == 0 else (ad["gamma_w"], ad["eps_w"])
        want = [plestan_step(k[n, ch], k0[ch], s[n, ch], DT, g, e, lo, hi)
                for n in range(len(k) - 1)]
        np.testing.assert_array_equal(k[1:, ch], want)
        assert lo <= k[:, ch].min() and k[:, ch].max() <= hi
        assert k[:, ch].max() > k0[ch] * 1.05 or k[:, ch].min() < k0[ch] * 0.95  # it moved
    if cls == "absmc":
        al = BASE["alpha"]
        u_want = np.array([(kv * math.tanh(a / al), kw * math.tanh(b / al))
                           for (kv, kw), (a, b, _, _) in zip(ks, ss, strict=True)])
    else:
        f1 = FuzzySlidingTerm(FUZZY["k_s_v"], FUZZY["k_sdot_v"], 1.0).fast
        f2 = FuzzySlidingTerm(FUZZY["k_s_w"], FUZZY["k_sdot_w"], 1.0).fast
        u_want = np.array([(kv * f1(a, c), kw * f2(b, d))
                           for (kv, kw), (a, b, c, d) in zip(ks, ss, strict=True)])
    np.testing.assert_array_equal(np.array(us), u_want)


def test_zero_rate_is_the_fixed_gain_controller_bit_for_bit() -> None:
    rng = np.random.default_rng(3)
    rows = rng.normal(0, 0.5, (500, 6)).tolist()
    pairs = [
        (BSMC(**BASE, dt=DT), ABSMC(**BASE, dt=DT, gamma_v=0.0, gamma_w=0.0)),
        (BFSMC(BASE["beta_v"], BASE["beta_w"],
               FuzzySlidingTerm(FUZZY["k_s_v"], FUZZY["k_sdot_v"], FUZZY["k_u_v"]).fast,
               FuzzySlidingTerm(FUZZY["k_s_w"], FUZZY["k_sdot_w"], FUZZY["k_u_w"]).fast, DT),
         ABFSMC(BASE["beta_v"], BASE["beta_w"], *FUZZY.values(), dt=DT, gamma_v=0.0,
                gamma_w=0.0)),
    ]
    for fixed, adaptive in pairs:
        for i, r in enumerate(rows):
            assert fixed.torque(*r) == adaptive.torque(*r)
            fixed.notify_saturation(i % 7 == 0)
            adaptive.notify_saturation(i % 7 == 0)


def test_reset_returns_the_gains_to_k0() -> None:
    ctl = ABSMC(**BASE, dt=DT, gamma_v=50.0)
    for _ in range(100):
        ctl.torque(1.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    assert ctl.k_v > BASE["k_v"]
    ctl.reset()
    assert (ctl.k_v, ctl.adaptation.k_v, ctl.s1) == (BASE["k_v"], BASE["k_v"], 0.0)


@pytest.mark.parametrize(("key", "value", "text"), [
    ("k_min_ratio", 1.5, "k_min_ratio = 1.5: expected a number in (0, 1]"),
    ("k_max_ratio", 0.5, "k_max_ratio = 0.5: expected a number >= 1"),
    ("eps_v", 0.0, "eps_v = 0.0: expected a finite number > 0"),
    ("gamma_w", -1.0, "gamma_w = -1.0: expected a finite number >= 0"),
])
def test_bad_adaptation_gains_name_the_argument(key: str, value: float, text: str) -> None:
    with pytest.raises(ValueError, match=text.replace("(", r"\(").replace(")", r"\)")):
        ABSMC(**BASE, dt=DT, **{key: value})


def test_scenario_bad_ratio_is_one_line_naming_the_key() -> None:
    with pytest.raises(scenario.ScenarioError, match=r"gains\.absmc\.k_min_ratio"):
        scenario.load("circle", ["controller=absmc", "gains.absmc.k_min_ratio=2"])


@pytest.mark.parametrize(("adaptive", "base"), [("absmc", "bsmc"), ("abfsmc", "bfsmc")])
def test_adaptive_scenarios_start_from_the_base_controllers_tuned_gains(
        adaptive: str, base: str) -> None:
    """``controller = "absmc"`` in spiral.toml takes K0 from gains_file.bsmc (the PSO gains);
    on the loop the run completes and its gain has moved."""
    fixed = scenario.load("spiral", [f"controller={base}"])
    sc = scenario.load("spiral", [f"controller={adaptive}", "duration=2"])
    assert sc.gains[base] == fixed.gains[base] != scenario.DEFAULTS["gains"][base]
    assert sc.gains["backstepping"] == fixed.gains["backstepping"]
    p = loop.build(sc)
    assert type(p.inner).__name__ == adaptive.upper()
    stop = loop.steps(p)
    assert loop.finish(p, stop).completed
    k0 = p.inner.adaptation.k0_v  # type: ignore[attr-defined]
    assert p.inner.adaptation.k_v != k0  # type: ignore[attr-defined]


def test_adaptive_controllers_run_on_the_batch_engine_in_batch_work() -> None:
    """tune / sweep / study hand absmc / abfsmc to the lockstep engine (its compiled copies,
    lockstep.controllers.BatchedABSMC / BatchedABFSMC), with the scalar loop's numbers."""
    from twmr_mj.tuning import batch

    assert all(plugins.is_builtin(c) and plugins.on_batch_engine(c)
               for c in ("absmc", "abfsmc"))
    base = scenario.load("circle", ["duration=0.5"]).as_dict()
    tasks = [batch.RunTask({**base, "controller": c}, tag=c)
             for c in ("bsmc", "absmc", "bsmc", "abfsmc")]
    with batch.open_executor(1) as pool:
        outs = batch.map_outcomes(pool, tasks, engine="batch")
    for task, out in zip(tasks, outs, strict=True):
        want = batch.run_task(task).metrics
        assert {k: float(v).hex() for k, v in out.metrics.items()} == \
            {k: float(v).hex() for k, v in want.items()}
