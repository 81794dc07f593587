"""controllers/fuzzy.py: the bilinear lookup against scipy's RegularGridInterpolator, the
scaling and saturation of the evaluator, the sets and the table's symmetry, and the argument
checks with their messages (issue 13, written against mutmut's survivors).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.interpolate import RegularGridInterpolator

from twmr_mj.controllers import fuzzy
from twmr_mj.controllers.fuzzy import FuzzySlidingTerm, FuzzySurface

N = 31  # a small grid, built inside each test: mutmut runs a mutant only in calls made by
# a test (a surface built at import is made by the unmutated code)


def _scipy(surface: FuzzySurface, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    axis = np.linspace(-1.0, 1.0, surface.n)
    interp = RegularGridInterpolator((axis, axis), surface.table, method="linear")
    return np.asarray(interp(np.stack([np.clip(a, -1, 1), np.clip(b, -1, 1)], axis=-1)))


def test_table_is_the_exact_mamdani_on_the_grid() -> None:
    small = FuzzySurface(N)
    axis = np.linspace(-1.0, 1.0, 31)
    np.testing.assert_allclose(small.table, fuzzy.mamdani(axis[:, None], axis[None, :]),
                               rtol=0, atol=1e-15)
    assert small.table.shape == (31, 31)
    assert small.n == 31


def test_lookup_is_bilinear_interpolation_with_saturation() -> None:
    small = FuzzySurface(N)
    rng = np.random.default_rng(5)
    a = rng.uniform(-1.4, 1.4, 400)
    b = rng.uniform(-1.4, 1.4, 400)
    a[:6] = [1.0, -1.0, 1.0, 0.0, 1.3, -1.0]
    b[:6] = [1.0, -1.0, -1.0, 1.0, 0.2, 2.0]
    want = _scipy(small, a, b)
    got = np.array([small(x, y) for x, y in zip(a, b, strict=True)])
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-14)
    np.testing.assert_allclose(small.evaluate_many(a, b), want, rtol=0, atol=1e-14)
    np.testing.assert_allclose(small.evaluate_many(a[:, None], b[None, :5]),
                               _scipy(small, *np.broadcast_arrays(a[:, None], b[None, :5])),
                               rtol=0, atol=1e-14)


def test_evaluator_scales_inputs_and_output() -> None:
    small = FuzzySurface(N)
    f = small.evaluator(k_s=2.0, k_sdot=0.5, k_out=-3.0)
    for s, sd in ((0.1, 0.4), (-0.3, 1.5), (0.7, -2.5), (-0.9, -0.1)):
        want = -3.0 * _scipy(small, np.array([2.0 * s]), np.array([0.5 * sd]))[0]
        assert f(s, sd) == pytest.approx(want, abs=1e-14)
    with pytest.raises(ValueError):
        f(math.nan, 0.0)


def test_memberships_are_the_seven_triangles() -> None:
    np.testing.assert_allclose(fuzzy.memberships(0.5), [0, 0, 0, 0, 0.5, 0.5, 0], atol=1e-15)
    np.testing.assert_allclose(fuzzy.memberships(-0.9), [0.7, 0.3, 0, 0, 0, 0, 0], atol=1e-14)
    np.testing.assert_allclose(fuzzy.memberships(3.0), [0, 0, 0, 0, 0, 0, 1], atol=1e-15)
    np.testing.assert_allclose(fuzzy.memberships(-3.0), [1, 0, 0, 0, 0, 0, 0], atol=1e-15)
    x = np.linspace(-1.2, 1.2, 97)
    np.testing.assert_allclose(fuzzy.memberships(x).sum(axis=-1), 1.0, rtol=1e-14)
    assert fuzzy.memberships(np.zeros((2, 3))).shape == (2, 3, 7)
    assert fuzzy.PEAKS == pytest.approx((-1, -2 / 3, -1 / 3, 0, 1 / 3, 2 / 3, 1))
    assert fuzzy.HALF_WIDTH == pytest.approx(1 / 3)


def test_rule_table_indices_and_antisymmetry() -> None:
    t = fuzzy.rule_index_table()
    assert t.shape == (7, 7)
    assert t[0, 0] == 6 and t[6, 6] == 0 and t[3, 3] == 3 and t[0, 6] == 3  # PB, NB, Z, Z
    for i in range(7):
        for j in range(7):
            assert fuzzy.LABELS[t[i, j]] == fuzzy.RULE_TABLE[i][j]
            assert t[i, j] == 6 - t[6 - i, 6 - j]  # the printed table is antisymmetric


def test_output_bounds_and_the_sign_of_the_table() -> None:
    assert fuzzy.mamdani(-1.0, -1.0) == pytest.approx(fuzzy.FLC_OUTPUT_MAX, abs=1e-12)
    assert fuzzy.mamdani(1.0, 1.0) == pytest.approx(-8 / 9, abs=1e-12)
    assert fuzzy.mamdani(0.0, 0.0) == pytest.approx(0.0, abs=1e-15)
    assert fuzzy.SIGN_CONVENTION == -1.0


def test_sliding_term_is_minus_k_u_flc_of_the_scaled_inputs() -> None:
    small = FuzzySurface(N)
    term = FuzzySlidingTerm(2.0, 0.25, 4.0, surface=small)
    assert (term.k_s, term.k_sdot, term.k_u) == (2.0, 0.25, 4.0)
    assert term.u_max == pytest.approx(4.0 * 8 / 9)
    for s, sd in ((0.2, 1.0), (-0.1, -3.0), (0.6, -1.0)):
        want = -4.0 * _scipy(small, np.array([2.0 * s]), np.array([0.25 * sd]))[0]
        assert term(s, sd) == pytest.approx(want, abs=1e-13)
        assert term.fast(s, sd) == term(s, sd)
    assert term(0.3, 0.0) > 0 > term(-0.3, 0.0)  # the sign of s, as k tanh(s / alpha)
    assert repr(term) == "FuzzySlidingTerm(k_s=2.0, k_sdot=0.25, k_u=4.0, grid=31)"
    shared = FuzzySlidingTerm(1, 1, 1)
    assert repr(shared).endswith(f"grid={fuzzy.DEFAULT_GRID_SIZE})")
    assert type(shared.k_s) is float


def test_default_surface_is_built_once() -> None:
    assert fuzzy.default_surface() is fuzzy.default_surface()
    assert fuzzy.default_surface().n == 241


@pytest.mark.parametrize("name", ["k_s", "k_sdot", "k_u"])
@pytest.mark.parametrize("bad", [0.0, -1.0, math.inf, math.nan, True, "1"])
def test_sliding_term_gains_are_checked(name: str, bad: object) -> None:
    small = FuzzySurface(N)
    gains: dict[str, object] = {"k_s": 1.0, "k_sdot": 1.0, "k_u": 1.0}
    gains[name] = bad
    with pytest.raises(ValueError, match=rf"^{name} must be a finite real number > 0, got "
                                         rf"{bad!r}$".replace("(", r"\(")):
        FuzzySlidingTerm(**gains, surface=small)  # type: ignore[arg-type]


@pytest.mark.parametrize("n", [1, 3, 5, 6, 30, True, 31.0, "31"])
def test_grid_size_is_checked(n: object) -> None:
    with pytest.raises(ValueError,
                       match=rf"^grid size n - 1 must be a positive multiple of 3, got {n!r}$"):
        FuzzySurface(n)  # type: ignore[arg-type]


def test_smallest_grid() -> None:
    four = FuzzySurface(4)
    assert four.n == 4 and four(1.0, 1.0) == pytest.approx(fuzzy.mamdani(1.0, 1.0))


@pytest.mark.parametrize("n", [1, 12, 14, 25 + 1])
def test_skfuzzy_universe_size_is_checked(n: int) -> None:
    with pytest.raises(ValueError, match=rf"^n_points - 1 must be a positive multiple of 12, "
                                         rf"got {n}$"):
        fuzzy.build_skfuzzy_system(n)


def test_skfuzzy_evaluate_refuses_mismatched_shapes() -> None:
    with pytest.raises(ValueError, match=r"^s and s_dot shapes differ: \(2,\) vs \(3,\)$"):
        fuzzy.skfuzzy_evaluate(np.zeros(2), np.zeros(3))


def test_other_grid_sizes() -> None:
    seven = FuzzySurface(7)
    axis = np.linspace(-1.0, 1.0, 7)
    np.testing.assert_allclose(seven.table, fuzzy.mamdani(axis[:, None], axis[None, :]),
                               atol=1e-15)


def test_the_smallest_skfuzzy_system_is_the_mamdani_where_its_samples_are_exact() -> None:
    """13 samples (step 1/6): at these inputs every clipped set's kinks are samples, so
    skfuzzy's centroid is the exact one; no numpy deprecation warning gets through."""
    import warnings

    system = fuzzy.build_skfuzzy_system(13)
    s = np.array([[-1.0, 0.0], [1.0, -1.0]])
    sd = np.array([[-1.0, 0.0], [1.0, 1.0]])
    with warnings.catch_warnings():
        warnings.simplefilter("error", DeprecationWarning)
        out = fuzzy.skfuzzy_evaluate(s, sd, system)
    assert out.shape == (2, 2)
    np.testing.assert_allclose(out, [[8 / 9, 0.0], [-8 / 9, 0.0]], atol=1e-12)
    np.testing.assert_allclose(out, fuzzy.mamdani(s, sd), atol=1e-12)


def test_skfuzzy_evaluate_builds_the_default_system() -> None:
    out = fuzzy.skfuzzy_evaluate(np.array([-1.0, 0.4]), np.array([-1.0, -0.1]))
    np.testing.assert_allclose(out, fuzzy.mamdani([-1.0, 0.4], [-1.0, -0.1]), atol=3e-3)


def test_skfuzzy_evaluate_keeps_a_scalar_a_scalar() -> None:
    system = fuzzy.build_skfuzzy_system(13)
    out = fuzzy.skfuzzy_evaluate(-1.0, -1.0, system)
    assert out.shape == ()
    assert float(out) == pytest.approx(8 / 9, abs=1e-12)
