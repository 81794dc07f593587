"""``kernels.hypot``, the compiled port of CPython's ``math.hypot``, against ``math.hypot``
itself (the oracle: the scalar loop's tracking error is ``math.hypot``), bit for bit, and
against exact rational arithmetic for its accuracy."""

from __future__ import annotations

import math
from fractions import Fraction

import numpy as np
import pytest

from twmr_mj.lockstep import kernels

SPECIAL = [0.0, -0.0, 5e-324, -5e-324, 1e-320, 1e-310, 1.5e-308, 2.2250738585072014e-308,
           3e-308, 1e-300, 0.1, 1.0, 3.0, 4.0, 1e300, 1.7976931348623157e308, -1e308,
           math.inf, -math.inf, math.nan]


def _same(a: float, b: float) -> bool:
    """Equal bit for bit (NaN as NaN, and the sign of zero)."""
    if math.isnan(a) or math.isnan(b):
        return math.isnan(a) and math.isnan(b)
    return a == b and math.copysign(1.0, a) == math.copysign(1.0, b)


@pytest.mark.parametrize("x", SPECIAL)
def test_special_values_are_math_hypots(x: float) -> None:
    """Zeros, subnormals (both scaling paths: largest coordinate below 2^-1023 and just above),
    the largest double (no overflow), infinities over NaN, NaN."""
    for y in SPECIAL:
        assert _same(kernels.hypot(x, y), math.hypot(x, y)), (x, y)


@pytest.mark.parametrize("decade", [-300, -150, -8, 0, 8, 150, 300])
def test_random_pairs_equal_math_hypot_bit_for_bit(decade: int) -> None:
    """2 x 10^5 pairs per decade, the smaller coordinate 10^-20..10^2 times the larger one and
    of either sign; the C library's hypot differs from math.hypot on about 0.5 % of such pairs
    (checked here too, so the test would notice a port that just called it)."""
    rng = np.random.default_rng(decade + 1000)
    n = 200_000
    xs = rng.standard_normal(n) * 10.0 ** decade
    ys = xs * rng.random(n) * 10.0 ** rng.integers(-20, 3, n) * rng.choice([-1.0, 1.0], n)
    out = np.empty(n)
    kernels.hypot_into(out, xs, ys)
    expected = np.fromiter(map(math.hypot, xs.tolist(), ys.tolist()), float, n)
    assert np.array_equal(out.view(np.int64), expected.view(np.int64))
    assert (np.hypot(xs, ys) != expected).sum() > 0  # the libm value is not the oracle's


def test_hypot_is_within_one_ulp_of_the_exact_root() -> None:
    """Faithful rounding, against exact rational arithmetic: (h - ulp)^2 < x^2 + y^2 < (h +
    ulp)^2 for 2,000 random pairs (an independent check of the algorithm, not of the port)."""
    rng = np.random.default_rng(7)
    for x, y in rng.standard_normal((2000, 2)) * 10.0 ** rng.integers(-5, 5, (2000, 1)):
        h = kernels.hypot(float(x), float(y))
        exact = Fraction(float(x)) ** 2 + Fraction(float(y)) ** 2
        lo, hi = Fraction(math.nextafter(h, 0.0)), Fraction(math.nextafter(h, math.inf))
        assert lo * lo < exact < hi * hi
