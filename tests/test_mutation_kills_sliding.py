"""controllers/sliding.py: three control steps worked by hand from eq 4.21-4.31 and the module's
discrete-time rules (rectangle-rule integral, conditional integration, filtered s_dot), and the
argument checks with their messages (issue 13, written against mutmut's survivors).
"""

from __future__ import annotations

import math

import pytest

from twmr_mj.controllers import sliding
from twmr_mj.controllers.sliding import BFSMC, BSMC, NominalModel, PIVelocity
from twmr_mj.params import RobotParams

# nominal model m = 10, I = 5, R = 0.075, L = 0.2: E^-1 = (R/2) [[m, I/L], [m, -I/L]]
C_V = 0.075 / 2 * 10      # 0.375
C_W = 0.075 / 2 * 5 / 0.2  # 0.9375
DT, TAU = 0.01, 0.02
G = DT / (TAU + DT)
BV, BW, KV, KW, ALPHA = 2.0, 3.0, 1.5, 2.5, 0.4

STEPS = [  # (v_c, w_c, v_c_dot, w_c_dot, v, w)
    (0.5, 0.2, 0.1, -0.05, 0.3, 0.1),
    (0.5, 0.2, 0.1, -0.05, 0.35, 0.05),
    (0.6, 0.1, 0.0, 0.2, 0.4, 0.12),
]


def _by_hand(saturated_after: set[int], u: str = "tanh") -> list[dict[str, float]]:
    """The module docstring's recursions, step by step."""
    out = []
    int_v = int_w = 0.0
    inc_v = inc_w = 0.0
    s_prev: tuple[float, float] | None = None
    sd1 = sd2 = 0.0
    frozen = 0
    for k, (vc, wc, vcd, wcd, v, w) in enumerate(STEPS):
        if k - 1 in saturated_after:
            frozen += 1
        else:
            int_v += inc_v
            int_w += inc_w
        e_v, e_w = vc - v, wc - w
        inc_v, inc_w = e_v * DT, e_w * DT
        s1, s2 = e_v + BV * int_v, e_w + BW * int_w
        if s_prev is not None:
            sd1 += G * ((s1 - s_prev[0]) / DT - sd1)
            sd2 += G * ((s2 - s_prev[1]) / DT - sd2)
        s_prev = (s1, s2)
        if u == "tanh":
            u1, u2 = KV * math.tanh(s1 / ALPHA), KW * math.tanh(s2 / ALPHA)
        else:  # the BFSMC test's terms
            u1, u2 = 3.0 * s1 + 0.5 * sd1, 2.0 * s2 - 0.25 * sd2
        a_v = vcd + BV * e_v + u1
        a_w = wcd + BW * e_w + u2
        out.append(dict(tau_r=C_V * a_v + C_W * a_w, tau_l=C_V * a_v - C_W * a_w, s1=s1, s2=s2,
                        s1_dot=sd1, s2_dot=sd2, e_v=e_v, e_w=e_w, u1=u1, u2=u2,
                        integral_v=int_v, integral_w=int_w, n_frozen=frozen))
    return out


def _check(ctrl: BSMC | BFSMC, saturated_after: set[int], u: str = "tanh") -> None:
    for k, (step, want) in enumerate(zip(STEPS, _by_hand(saturated_after, u), strict=True)):
        tau = ctrl.torque(*step)
        assert tau == pytest.approx((want["tau_r"], want["tau_l"]), rel=1e-12, abs=1e-15)
        for name in ("s1", "s2", "s1_dot", "s2_dot", "e_v", "e_w", "u1", "u2", "integral_v",
                     "integral_w", "n_frozen"):
            assert getattr(ctrl, name) == pytest.approx(want[name], rel=1e-12, abs=1e-15), name
        ctrl.notify_saturation(k in saturated_after)


@pytest.mark.parametrize("saturated_after", [set(), {0}, {1}])
def test_bsmc_three_steps_by_hand(saturated_after: set[int]) -> None:
    _check(BSMC(BV, BW, KV, KW, ALPHA, DT, s_dot_tau=TAU), saturated_after)


def test_bsmc_with_the_thesis_parameters_as_model() -> None:
    for model in (None, RobotParams(), NominalModel(10.0, 5.0, 0.075, 0.2)):
        _check(BSMC(BV, BW, KV, KW, ALPHA, DT, s_dot_tau=TAU, model=model), set())


def test_bfsmc_three_steps_by_hand() -> None:
    seen: list[tuple[float, float]] = []

    def u1(s: float, sd: float) -> float:
        seen.append((s, sd))
        return 3.0 * s + 0.5 * sd

    def u2(s: float, sd: float) -> float:
        return 2.0 * s - 0.25 * sd

    ctrl = BFSMC(BV, BW, u1, u2, DT, s_dot_tau=TAU)
    _check(ctrl, {1}, u="linear")
    assert [s for s, _ in seen] == pytest.approx([w["s1"] for w in _by_hand({1}, "linear")])


def test_default_s_dot_filter_is_5_ms() -> None:
    for ctrl in (BSMC(BV, BW, KV, KW, ALPHA, DT),
                 BFSMC(BV, BW, lambda s, sd: s, lambda s, sd: s, DT)):
        assert ctrl.s_dot_tau == 0.005
        ctrl.torque(1.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        ctrl.torque(1.0, 0.0, 0.0, 0.0, 0.5, 0.0)  # s1: 1 -> 0.5 + BV * 1 * DT
        s_rate = (0.5 + BV * DT - 1.0) / DT
        assert ctrl.s1_dot == pytest.approx(DT / (0.005 + DT) * s_rate, rel=1e-12)


def test_reset_forgets_everything() -> None:
    ctrl = BSMC(BV, BW, KV, KW, ALPHA, DT, s_dot_tau=TAU)
    for step in STEPS:
        ctrl.torque(*step)
        ctrl.notify_saturation(True)
    ctrl.reset()
    for name in ("s1", "s2", "s1_dot", "s2_dot", "e_v", "e_w", "u1", "u2", "integral_v",
                 "integral_w", "n_frozen"):
        assert getattr(ctrl, name) == 0.0, name
    _check(ctrl, set())  # and behaves as new: no pending increment, no saturation, no s_prev


def test_pi_velocity_steps_by_hand() -> None:
    kp_v, ki_v, kp_w, ki_w = 4.0, 2.0, 5.0, 3.0
    ctrl = PIVelocity(kp_v, ki_v, kp_w, ki_w, DT)
    int_v = int_w = 0.0
    sat = {1}
    frozen = 0
    for k, (vc, wc, _, _, v, w) in enumerate(STEPS):
        if k > 0:
            if k - 1 in sat:
                frozen += 1
            else:
                int_v += (STEPS[k - 1][0] - STEPS[k - 1][4]) * DT
                int_w += (STEPS[k - 1][1] - STEPS[k - 1][5]) * DT
        a_v = kp_v * (vc - v) + ki_v * int_v
        a_w = kp_w * (wc - w) + ki_w * int_w
        tau = ctrl.torque(vc, wc, 9.0, -9.0, v, w)  # v_c_dot, w_c_dot unused
        assert tau == pytest.approx((C_V * a_v + C_W * a_w, C_V * a_v - C_W * a_w), rel=1e-12)
        assert (ctrl.integral_v, ctrl.integral_w, ctrl.n_frozen) == pytest.approx(
            (int_v, int_w, frozen), rel=1e-12, abs=1e-15)
        ctrl.notify_saturation(k in sat)
    PIVelocity(1.0, 0.0, 1.0, 0.0, DT)  # ki may be zero


def test_matrices_are_eq_3_38_and_4_29() -> None:
    p = NominalModel(12.0, 4.0, 0.1, 0.25)
    (a, b), (c, d) = sliding.input_matrix(p)
    assert (a, b, c, d) == pytest.approx((1 / (0.1 * 12), 1 / (0.1 * 12), 0.25 / (0.1 * 4),
                                          -0.25 / (0.1 * 4)), rel=1e-14)
    (e, f), (g, h) = sliding.inverse_input_matrix(p)
    assert (e, f, g, h) == pytest.approx((0.05 * 12, 0.05 * 4 / 0.25, 0.05 * 12,
                                          -0.05 * 4 / 0.25), rel=1e-14)
    assert sliding.input_matrix() == sliding.input_matrix(RobotParams())
    assert sliding.inverse_input_matrix(None) == sliding.inverse_input_matrix(RobotParams())


def test_nominal_model_from_params_takes_m_i_r_l() -> None:
    p = RobotParams(m=12.0, I=6.0, R=0.1, L=0.25)
    assert NominalModel.from_params(p) == NominalModel(12.0, 6.0, 0.1, 0.25)


@pytest.mark.parametrize("field", ["m", "I", "R", "L"])
def test_nominal_model_fields_are_checked(field: str) -> None:
    args = dict(m=10.0, I=5.0, R=0.075, L=0.2)
    args[field] = 0.0
    with pytest.raises(ValueError, match=rf"^NominalModel\.{field} = 0\.0: expected a finite "
                                         r"number > 0$"):
        NominalModel(**args)


def test_model_of_another_type_is_refused() -> None:
    with pytest.raises(TypeError, match=r"^model: expected NominalModel, RobotParams or None, "
                                        r"got 'heavy'$"):
        BSMC(BV, BW, KV, KW, ALPHA, DT, model="heavy")  # type: ignore[arg-type]


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"beta_v": 0.0}, r"^beta_v = 0\.0: expected a finite number > 0$"),
    ({"beta_w": -1.0}, r"^beta_w = -1\.0: expected a finite number > 0$"),
    ({"k_v": math.inf}, r"^k_v = inf: expected a finite number > 0$"),
    ({"k_w": math.nan}, r"^k_w = nan: expected a finite number > 0$"),
    ({"alpha": 0}, r"^alpha = 0: expected a finite number > 0$"),
    ({"dt": 0.0}, r"^dt = 0\.0: expected a finite number > 0$"),
    ({"s_dot_tau": -0.001}, r"^s_dot_tau = -0\.001: expected a finite number >= 0$"),
    ({"k_v": True}, r"^k_v = True: expected a number$"),
    ({"alpha": "0.4"}, r"^alpha = '0\.4': expected a number$"),
])
def test_bsmc_arguments_are_checked(kwargs: dict[str, object], message: str) -> None:
    args: dict[str, object] = dict(beta_v=BV, beta_w=BW, k_v=KV, k_w=KW, alpha=ALPHA, dt=DT)
    args.update(kwargs)
    with pytest.raises(ValueError, match=message):
        BSMC(**args)  # type: ignore[arg-type]


def test_zero_filter_time_is_the_raw_difference_and_values_are_floats() -> None:
    ctrl = BSMC(2, 3, 1, 1, 1, 1, s_dot_tau=0)
    assert all(type(getattr(ctrl, n)) is float
               for n in ("beta_v", "beta_w", "k_v", "k_w", "alpha", "dt", "s_dot_tau"))
    ctrl.torque(1.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    ctrl.torque(1.0, 0.0, 0.0, 0.0, 0.5, 0.0)
    assert ctrl.s1_dot == pytest.approx((0.5 + 2 * 1.0 - 1.0) / 1.0, rel=1e-14)


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"kp_v": 0.0}, r"^kp_v = 0\.0: expected a finite number > 0$"),
    ({"kp_w": 0.0}, r"^kp_w = 0\.0: expected a finite number > 0$"),
    ({"ki_v": -1.0}, r"^ki_v = -1\.0: expected a finite number >= 0$"),
    ({"ki_w": -1.0}, r"^ki_w = -1\.0: expected a finite number >= 0$"),
])
def test_pi_arguments_are_checked(kwargs: dict[str, float], message: str) -> None:
    args = dict(kp_v=1.0, ki_v=1.0, kp_w=1.0, ki_w=1.0, dt=DT)
    args.update(kwargs)
    with pytest.raises(ValueError, match=message):
        PIVelocity(**args)


def test_bfsmc_names_the_term_that_is_not_callable() -> None:
    with pytest.raises(TypeError, match=r"^u2: expected a callable \(s, s_dot\) -> float, "
                                        r"got 3$"):
        BFSMC(BV, BW, lambda s, sd: s, 3, DT)  # type: ignore[arg-type]
    with pytest.raises(TypeError, match=r"^u1: expected a callable"):
        BFSMC(BV, BW, None, lambda s, sd: s, DT)  # type: ignore[arg-type]


def test_the_torque_map_is_the_given_models_inverse() -> None:
    """tau = E^-1 a with the *given* nominal model: for the same step the acceleration a is
    the same, and each model maps it through its own (R/2) [[m, I/L], [m, -I/L]]."""
    heavy = NominalModel(12.0, 4.0, 0.1, 0.25)
    cv, cw = 0.05 * 12.0, 0.05 * 4.0 / 0.25
    makers = [
        lambda model: BSMC(BV, BW, KV, KW, ALPHA, DT, model=model),
        lambda model: BFSMC(BV, BW, lambda s, sd: 2 * s, lambda s, sd: s, DT, model=model),
        lambda model: PIVelocity(1.0, 0.5, 2.0, 0.5, DT, model=model),
    ]
    for make in makers:
        base, other = make(None), make(heavy)
        assert other.model == heavy
        for step in STEPS:
            tr, tl = base.torque(*step)
            a_v, a_w = (tr + tl) / (2 * C_V), (tr - tl) / (2 * C_W)
            assert other.torque(*step) == pytest.approx((cv * a_v + cw * a_w, cv * a_v - cw * a_w),
                                                        rel=1e-12)


@pytest.mark.parametrize("make", [
    lambda: BSMC(BV, BW, KV, KW, ALPHA, DT),
    lambda: PIVelocity(1.0, 0.5, 2.0, 0.5, DT),
], ids=["bsmc", "pi"])
def test_one_saturated_step_freezes_one_increment_only(make: object) -> None:
    """notify_saturation(True) once, then no more calls ("not saturated"): only that step's
    increment is dropped; each later saturation is counted again."""
    ctrl = make()  # type: ignore[operator]
    ctrl.torque(1.0, 0.5, 0.0, 0.0, 0.0, 0.0)  # e = (1, 0.5)
    ctrl.notify_saturation(True)
    for _ in range(3):
        ctrl.torque(1.0, 0.5, 0.0, 0.0, 0.0, 0.0)
    # increments of steps 2 and 3 committed (step 4's is pending), step 1's dropped
    assert (ctrl.integral_v, ctrl.integral_w) == pytest.approx((2 * DT, 2 * 0.5 * DT))
    assert ctrl.n_frozen == 1
    ctrl.notify_saturation(True)
    ctrl.torque(1.0, 0.5, 0.0, 0.0, 0.0, 0.0)
    assert ctrl.n_frozen == 2
    assert ctrl.integral_v == pytest.approx(2 * DT)
