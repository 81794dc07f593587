"""Tests of the BFSMC fuzzy switching term (twmr_mj.controllers.fuzzy; eq 4.42, Table 4.1).

Measured figures are printed (``pytest -s``) and recorded with ``record_property``.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pytest

from twmr_mj.controllers.fuzzy import (
    DEFAULT_GRID_SIZE,
    FLC_OUTPUT_MAX,
    LABELS,
    RULE_TABLE,
    SIGN_CONVENTION,
    FuzzySlidingTerm,
    FuzzySurface,
    build_skfuzzy_system,
    default_surface,
    mamdani,
    memberships,
    rule_index_table,
    skfuzzy_evaluate,
)

skfuzzy_control = pytest.importorskip("skfuzzy.control")

RecordProperty = Callable[[str, object], None]


@pytest.fixture(scope="module")
def sk_system() -> object:
    """The reference skfuzzy system with its default universe (1201 samples)."""
    return build_skfuzzy_system()


@pytest.fixture(scope="module")
def surface() -> FuzzySurface:
    return default_surface()


# (a) fast evaluator vs scikit-fuzzy -------------------------------------------------------------


@pytest.mark.filterwarnings("ignore:Passing more than 2 positional:DeprecationWarning")
def test_skfuzzy_array_mode_matches_scalar_compute(sk_system: object) -> None:
    """skfuzzy 0.5's array mode (used below) gives the same numbers as scalar compute()."""
    pts = [(0.0, 0.0), (0.37, -0.81), (-1.2, 0.05), (0.9, 0.9), (-0.123, 0.456)]
    arr = skfuzzy_evaluate(np.array([p[0] for p in pts]), np.array([p[1] for p in pts]), sk_system)
    for (a, b), got in zip(pts, arr, strict=True):
        sim = skfuzzy_control.ControlSystemSimulation(sk_system)
        sim.input["s"] = a
        sim.input["s_dot"] = b
        sim.compute()
        assert got == pytest.approx(sim.output["u"], abs=1e-12)


def test_fast_evaluator_matches_skfuzzy_on_2000_random_inputs(
    surface: FuzzySurface, sk_system: object, record_property: RecordProperty
) -> None:
    rng = np.random.default_rng(20240611)
    # A margin outside [-1, 1] exercises the saturation of both evaluators.
    s = rng.uniform(-1.25, 1.25, 2000)
    s_dot = rng.uniform(-1.25, 1.25, 2000)
    ref = skfuzzy_evaluate(s, s_dot, sk_system)
    fast = np.array([surface(a, b) for a, b in zip(s.tolist(), s_dot.tolist(), strict=True)])
    err = float(np.max(np.abs(fast - ref)))
    print(f"\nfast ({surface.n}x{surface.n} grid) vs skfuzzy, 2000 points: max |err| = {err:.3e}")
    record_property("max_error_fast_vs_skfuzzy", err)
    assert err <= 0.02  # 1 % of the output range [-1, 1]
    assert err <= 5e-3  # the margin the grid size was chosen for (measured ~1.5e-3)


def test_fast_evaluator_error_vs_exact_dense(
    surface: FuzzySurface, record_property: RecordProperty
) -> None:
    """Worst case over many points against the exact Mamdani (cheap, so sample densely)."""
    rng = np.random.default_rng(7)
    s = rng.uniform(-1.0, 1.0, 100_000)
    s_dot = rng.uniform(-1.0, 1.0, 100_000)
    err = float(np.max(np.abs(surface.evaluate_many(s, s_dot) - mamdani(s, s_dot))))
    print(f"\nfast vs exact Mamdani, 100k points: max |err| = {err:.3e}")
    record_property("max_error_fast_vs_exact", err)
    assert err <= 5e-3


def test_scalar_and_vector_lookups_agree_and_hit_grid_nodes(surface: FuzzySurface) -> None:
    rng = np.random.default_rng(3)
    s = rng.uniform(-1.5, 1.5, 500)
    s_dot = rng.uniform(-1.5, 1.5, 500)
    many = surface.evaluate_many(s, s_dot)
    for a, b, m in zip(s.tolist(), s_dot.tolist(), many.tolist(), strict=True):
        assert surface(a, b) == pytest.approx(m, abs=1e-14)
    # At grid nodes the interpolation returns the exact Mamdani value.
    axis = np.linspace(-1.0, 1.0, surface.n)
    for i, j in [(0, 0), (0, surface.n - 1), (surface.n - 1, 17), (120, 120), (37, 201)]:
        exact = float(mamdani(axis[i], axis[j]))
        assert surface(float(axis[i]), float(axis[j])) == pytest.approx(exact, abs=1e-12)


# (b) exact vectorised Mamdani vs scikit-fuzzy ---------------------------------------------------


def test_exact_mamdani_matches_skfuzzy(record_property: RecordProperty) -> None:
    """To ~1e-6 with a fine skfuzzy universe (its residual error falls like step^2)."""
    system = build_skfuzzy_system(2401)
    rng = np.random.default_rng(11)
    s = rng.uniform(-1.2, 1.2, 300)
    s_dot = rng.uniform(-1.2, 1.2, 300)
    # Include grid-aligned and special points.
    s = np.concatenate([s, [0.0, -1.0, 1.0, 1 / 3, -2 / 3, 0.5]])
    s_dot = np.concatenate([s_dot, [0.0, -1.0, 1.0, 0.0, 1 / 6, -0.5]])
    err = float(np.max(np.abs(mamdani(s, s_dot) - skfuzzy_evaluate(s, s_dot, system))))
    print(f"\nexact Mamdani vs skfuzzy (2401-point universe): max |err| = {err:.3e}")
    record_property("max_error_exact_vs_skfuzzy", err)
    assert err <= 1e-6


def test_exact_mamdani_known_values() -> None:
    assert float(mamdani(0.0, 0.0)) == 0.0
    # Corners: only (NB, NB) -> PB or (PB, PB) -> NB fires; centroid of a half triangle.
    assert float(mamdani(-1.0, -1.0)) == pytest.approx(FLC_OUTPUT_MAX, abs=1e-15)
    assert float(mamdani(5.0, 7.0)) == pytest.approx(-FLC_OUTPUT_MAX, abs=1e-15)
    # (PS, Z) fires alone at full strength -> NS, a full triangle centred at -1/3.
    assert float(mamdani(1 / 3, 0.0)) == pytest.approx(-1 / 3, abs=1e-15)
    out = mamdani(np.array([[0.2, -0.4]]), np.array([[0.1], [0.3], [-0.9]]))
    assert out.shape == (3, 2)


def test_memberships_partition_of_unity() -> None:
    x = np.linspace(-1.5, 1.5, 1001)
    mu = memberships(x)
    assert mu.shape == (1001, 7)
    np.testing.assert_allclose(mu.sum(axis=1), 1.0, atol=1e-12)
    assert np.all(mu[x <= -1.0, 0] == 1.0)  # NB shoulder
    assert np.all(mu[x >= 1.0, 6] == 1.0)  # PB shoulder


# (c) rule table ---------------------------------------------------------------------------------


def test_rule_table_shape_and_labels() -> None:
    assert len(RULE_TABLE) == 7
    assert all(len(row) == 7 for row in RULE_TABLE)
    assert sum(len(row) for row in RULE_TABLE) == 49
    assert {c for row in RULE_TABLE for c in row} <= set(LABELS)
    idx = rule_index_table()
    assert idx.shape == (7, 7)


def test_rule_table_is_antisymmetric_and_zero_at_origin() -> None:
    """From the table itself: rule(-a, -b) = -rule(a, b) and rule(Z, Z) = Z."""
    idx = rule_index_table()  # 0..6 = NB..PB, so negation is k -> 6 - k
    for i in range(7):
        for j in range(7):
            assert idx[6 - i, 6 - j] == 6 - idx[i, j], (LABELS[i], LABELS[j])
    assert RULE_TABLE[3][3] == "Z"
    # The printed table also is symmetric in (s, s_dot) and non-increasing along rows and columns:
    # its output is roughly -(s + s_dot).
    assert np.array_equal(idx, idx.T)
    assert np.all(np.diff(idx, axis=0) <= 0)
    assert np.all(np.diff(idx, axis=1) <= 0)
    assert RULE_TABLE[0][0] == "PB"  # (NB, NB) -> PB: the sign note of NOTES.md


def test_surfaces_are_antisymmetric(surface: FuzzySurface) -> None:
    rng = np.random.default_rng(5)
    s = rng.uniform(-1.3, 1.3, 2000)
    s_dot = rng.uniform(-1.3, 1.3, 2000)
    np.testing.assert_allclose(mamdani(-s, -s_dot), -mamdani(s, s_dot), atol=1e-14)
    np.testing.assert_allclose(
        surface.evaluate_many(-s, -s_dot), -surface.evaluate_many(s, s_dot), atol=1e-12
    )
    assert surface(0.0, 0.0) == pytest.approx(0.0, abs=1e-15)


# (d) sign convention ----------------------------------------------------------------------------


def test_u_has_the_sign_of_s_when_s_dot_is_zero() -> None:
    term = FuzzySlidingTerm(k_s=2.0, k_sdot=0.5, k_u=3.0)
    assert SIGN_CONVENTION == -1.0
    for s in np.concatenate([np.geomspace(1e-3, 10.0, 40), -np.geomspace(1e-3, 10.0, 40)]):
        u = term(float(s), 0.0)
        assert u * s > 0.0, s
    assert term(0.0, 0.0) == pytest.approx(0.0, abs=1e-15)


def test_u_has_the_sign_of_the_combined_input_away_from_the_zero_line() -> None:
    """u has the sign of sat(k_s s) + sat(k_sdot s_dot) wherever that is not close to zero.

    (sat: clamping to [-1, 1]; on the normalised grid the exact FLC output has the sign of
    -(x + y) everywhere, and is exactly zero on x + y = 0.)
    """
    k_s, k_sd = 2.0, 0.5
    term = FuzzySlidingTerm(k_s=k_s, k_sdot=k_sd, k_u=3.0)
    rng = np.random.default_rng(9)
    checked = 0
    for _ in range(4000):
        s = float(rng.uniform(-1.0, 1.0))
        s_dot = float(rng.uniform(-4.0, 4.0))
        z = min(max(k_s * s, -1.0), 1.0) + min(max(k_sd * s_dot, -1.0), 1.0)
        if abs(z) > 0.02:  # a few grid cells away from the zero line
            assert term(s, s_dot) * z > 0.0, (s, s_dot)
            checked += 1
    assert checked > 3000
    axis = np.linspace(-1.0, 1.0, 161)
    x, y = np.meshgrid(axis, axis, indexing="ij")
    exact = mamdani(x, y)
    total = x + y
    off = np.abs(total) > 1e-9
    assert np.all(exact[off] * total[off] < 0.0)
    np.testing.assert_allclose(exact[~off], 0.0, atol=1e-12)


def _simulate_surface(
    term: Callable[[float, float], float], s0: float, dt: float, steps: int
) -> tuple[np.ndarray, np.ndarray]:
    """Closed-loop surface dynamics s_dot = -u(s, s_dot_prev), explicit Euler.

    The FLC sees the rate of the previous step, as a controller that differentiates s does.
    """
    s = s0
    s_dot_prev = 0.0
    ss = np.empty(steps)
    sds = np.empty(steps)
    for n in range(steps):
        s_dot = -term(s, s_dot_prev)
        ss[n] = s
        sds[n] = s_dot
        s += dt * s_dot
        s_dot_prev = s_dot
    return ss, sds


@pytest.mark.parametrize("s0", [-3.0, -0.8, -0.1, -0.01, 0.01, 0.1, 0.8, 3.0])
def test_closed_loop_surface_converges(s0: float) -> None:
    # v-channel-like gains: s saturates at 0.5 m/s, s_dot at 10 m/s^2, |u| <= 4.4 m/s^2.
    term = FuzzySlidingTerm(k_s=2.0, k_sdot=0.1, k_u=5.0)
    boundary = 1e-3 * max(1.0, abs(s0))
    ss, sds = _simulate_surface(term, s0, dt=1e-3, steps=3000)
    outside = np.abs(ss) > boundary
    # s * s_dot < 0 outside the boundary layer, so |s| never grows there ...
    assert np.all(ss[outside] * sds[outside] < 0.0)
    assert np.all(np.diff(np.abs(ss))[outside[:-1]] < 0.0)
    # ... and s ends inside it.
    assert abs(ss[-1]) < boundary


def test_table_as_printed_would_diverge() -> None:
    """Without the sign flip (u = +k_u FLC) |s| grows: the reason for SIGN_CONVENTION."""
    surf = default_surface()
    k_s, k_sd, k_u = 2.0, 0.1, 5.0

    def unflipped(s: float, s_dot: float) -> float:
        return k_u * surf(k_s * s, k_sd * s_dot)

    ss, _ = _simulate_surface(unflipped, 0.05, dt=1e-3, steps=1000)
    assert abs(ss[-1]) > 10 * 0.05


def test_origin_slope_and_lagged_rate_gain_limit() -> None:
    """The FLC's slope at the origin is 1.5; with a one-step-old rate, 1.5 k_u k_sdot < 1 is needed.

    Documents the constraint stated in FuzzySlidingTerm's docstring for whoever wires the loop.
    """
    h = 1e-6
    assert float(mamdani(h, 0.0) - mamdani(-h, 0.0)) / (2 * h) == pytest.approx(-1.5, abs=1e-3)
    assert float(mamdani(0.0, h) - mamdani(0.0, -h)) / (2 * h) == pytest.approx(-1.5, abs=1e-3)

    def sign_flips(k_sdot: float) -> int:
        _, sds = _simulate_surface(FuzzySlidingTerm(2.0, k_sdot, 5.0), 0.1, 1e-3, 3000)
        tail = sds[-200:]
        return int(np.count_nonzero(np.diff(np.sign(tail))))

    assert sign_flips(0.9 / 7.5) == 0  # 1.5 k_u k_sdot = 0.9
    assert sign_flips(1.5 / 7.5) > 150  # 1.5: period-2 chattering of s_dot


def test_sliding_term_scaling_and_saturation(surface: FuzzySurface) -> None:
    term = FuzzySlidingTerm(k_s=4.0, k_sdot=0.25, k_u=2.5)
    for s, s_dot in [(0.1, 0.3), (-0.2, 1.7), (0.05, -3.0)]:
        expected = -2.5 * surface(4.0 * s, 0.25 * s_dot)
        assert term(s, s_dot) == pytest.approx(expected, abs=1e-15)
    assert term.u_max == pytest.approx(2.5 * 8 / 9)
    assert term(1e6, 1e6) == pytest.approx(term.u_max, abs=1e-12)
    assert term(-math.inf, -math.inf) == pytest.approx(-term.u_max, abs=1e-12)
    assert (term.k_s, term.k_sdot, term.k_u) == (4.0, 0.25, 2.5)
    with pytest.raises(AttributeError):
        term.k_u = 1.0  # type: ignore[misc]


def test_nan_input_raises() -> None:
    term = FuzzySlidingTerm(1.0, 1.0, 1.0)
    with pytest.raises(ValueError):
        term(math.nan, 0.0)


# (e) validation ---------------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["k_s", "k_sdot", "k_u"])
@pytest.mark.parametrize("bad", [0.0, -1.0, math.nan, math.inf, -math.inf, True, "2", None])
def test_bad_gains_raise_value_error_naming_the_gain(name: str, bad: object) -> None:
    gains: dict[str, object] = {"k_s": 1.0, "k_sdot": 1.0, "k_u": 1.0}
    gains[name] = bad
    with pytest.raises(ValueError, match=rf"^{name} must be"):
        FuzzySlidingTerm(**gains)  # type: ignore[arg-type]


def test_good_gains_accept_ints_and_numpy_scalars() -> None:
    term = FuzzySlidingTerm(2, np.float64(0.5), np.int64(3))  # type: ignore[arg-type]
    assert (term.k_s, term.k_sdot, term.k_u) == (2.0, 0.5, 3.0)
    assert type(term.k_sdot) is float


@pytest.mark.parametrize("n", [0, 3, 5, 101, 2.0, True, "241"])
def test_bad_grid_size_raises(n: object) -> None:
    with pytest.raises(ValueError, match="grid size"):
        FuzzySurface(n)  # type: ignore[arg-type]


def test_bad_skfuzzy_universe_raises() -> None:
    with pytest.raises(ValueError, match="n_points"):
        build_skfuzzy_system(100)


def test_default_grid_size_fits() -> None:
    assert (DEFAULT_GRID_SIZE - 1) % 3 == 0
    assert default_surface() is default_surface()
