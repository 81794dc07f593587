"""Array types shared by the lockstep modules (the angle wrap is ``kernels.wrap_angle`` and
the exact ``math.hypot`` is ``kernels.hypot``, both compiled).

numpy's own ``tanh``, ``arctan2``, ``hypot`` differ from ``math``'s by an ulp on 0.5-25 % of
inputs on this machine (AVX-512 builds, and CPython's own hypot algorithm); the scalar loop uses
``math``, so the batch's compiled kernels call the C library's functions, and port CPython's
hypot, and stay bit-identical. ``sin`` and ``cos`` agree (measured on 10^6 random inputs).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

TAU = math.tau
