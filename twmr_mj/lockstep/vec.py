"""Array helpers shared by the lockstep modules: the angle wrap and exact transcendentals.

* :func:`wrap_angle_` is ``twmr_mj.angles.wrap_angle`` over an array, in place: ``fmod`` by the
  float 2 pi (exact), then one exact correction by 2 pi (Sterbenz) into (-pi, pi]. The result
  is the unique float in (-pi, pi] that differs from the input by an integer multiple of the
  float 2 pi, i.e. bit for bit what ``math.remainder`` plus the -pi -> pi map gives.
* :func:`math_map` evaluates a ``math`` function element by element. numpy's own ``tanh``,
  ``arctan2``, ``hypot`` differ from ``math``'s (glibc's) by an ulp on 0.6-25 % of inputs on this
  machine (AVX-512 builds); the scalar loop uses ``math``, so the batch uses it too and stays
  bit-identical. ``sin`` and ``cos`` agree (measured on 10^6 random inputs) and stay numpy.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

PI = math.pi
TAU = math.tau


def wrap_angle_(a: FloatArray, mask: BoolArray) -> FloatArray:
    """Wrap ``a`` to (-pi, pi] in place (``mask`` a scratch bool array of a's shape)."""
    np.fmod(a, TAU, out=a)
    np.greater(a, PI, out=mask)
    np.subtract(a, TAU, out=a, where=mask)
    np.less_equal(a, -PI, out=mask)
    np.add(a, TAU, out=a, where=mask)
    return a


def math_map(fn: Callable[..., float], out: FloatArray, *args: FloatArray) -> FloatArray:
    """``out[i] = fn(args[0][i], ...)`` with the ``math`` function fn (bit-exact to the scalar
    path); about 60 ns per element."""
    out[:] = list(map(fn, *(a.tolist() for a in args)))
    return out
