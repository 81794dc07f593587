"""Array helpers shared by the lockstep modules: array types and exact transcendentals (the
angle wrap is ``kernels.wrap_angle``, compiled).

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

TAU = math.tau



def math_map(fn: Callable[..., float], out: FloatArray, *args: FloatArray) -> FloatArray:
    """``out[i] = fn(args[0][i], ...)`` with the ``math`` function fn (bit-exact to the scalar
    path); about 60 ns per element."""
    out[:] = list(map(fn, *(a.tolist() for a in args)))
    return out
