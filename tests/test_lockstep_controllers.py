"""Batched controllers against their scalar twins on random inputs: bit for bit."""

from __future__ import annotations

import math

import numpy as np
import pytest

from twmr_mj.angles import wrap_angle
from twmr_mj.controllers.backstepping import Backstepping
from twmr_mj.controllers.fuzzy import FuzzySlidingTerm
from twmr_mj.controllers.sliding import BFSMC, BSMC, PIVelocity
from twmr_mj.lockstep.controllers import (
    BatchedBackstepping,
    BatchedBFSMC,
    BatchedBSMC,
    BatchedFuzzyTerm,
    BatchedPI,
)
from twmr_mj.lockstep.kernels import wrap_angle as compiled_wrap

N = 64
DT = 0.001


def _rng(seed: int = 0) -> np.random.Generator:
    return np.random.default_rng(seed)


def test_wrap_angle_matches_scalar() -> None:
    rng = _rng()
    a = np.concatenate([rng.uniform(-50, 50, 5000), [math.pi, -math.pi, 0.0, 3 * math.pi,
                                                   -3 * math.pi, 2 * math.pi]])
    want = np.array([wrap_angle(x) for x in a.tolist()])
    got = np.array([compiled_wrap(x) for x in a.tolist()])
    assert np.array_equal(got, want)


def test_backstepping_matches_scalar() -> None:
    rng = _rng(1)
    k1, k2, k3 = rng.uniform(0.5, 10, (3, N))
    batched = BatchedBackstepping(k1, k2, k3)
    scalars = [Backstepping(a, b, c) for a, b, c in zip(k1, k2, k3, strict=True)]
    for _ in range(20):
        args = [rng.uniform(-3, 3, N) for _ in range(12)]
        args[2] = rng.uniform(-20, 20, N)  # unwrapped reference heading
        got = batched.command(*args)
        for i, s in enumerate(scalars):
            want = s.command(*(float(x[i]) for x in args))
            assert [float(g[i]) for g in got] == list(want)


def _drive(batched, scalars, rng, steps=200, sat_p=0.2):  # type: ignore[no-untyped-def]
    for _ in range(steps):
        args = [rng.uniform(-2, 2, N) for _ in range(6)]
        tr, tl = batched.torque(*args)
        sat = rng.random(N) < sat_p
        batched.notify_saturation(sat)
        for i, s in enumerate(scalars):
            want = s.torque(*(float(x[i]) for x in args))
            s.notify_saturation(bool(sat[i]))
            assert (float(tr[i]), float(tl[i])) == want, i


def test_bsmc_matches_scalar() -> None:
    rng = _rng(2)
    g = rng.uniform(0.05, 20, (5, N))
    batched = BatchedBSMC(*g, DT)
    scalars = [BSMC(*col, DT) for col in g.T.tolist()]
    _drive(batched, scalars, rng)
    assert batched.n_frozen.tolist() == [s.n_frozen for s in scalars]


def test_fuzzy_term_matches_scalar() -> None:
    rng = _rng(3)
    gains = rng.uniform(0.01, 20, (3, N))
    term = BatchedFuzzyTerm(*gains)
    scalars = [FuzzySlidingTerm(*col) for col in gains.T.tolist()]
    out = np.empty(N)
    for scale in (0.01, 0.3, 5.0):  # inside the universe, near its edge, saturated
        s, sd = rng.normal(0, scale, (2, N))
        term(s, sd, out)
        assert out.tolist() == [f(a, b) for f, a, b in zip(scalars, s.tolist(), sd.tolist(),
                                                           strict=True)]


def test_bfsmc_matches_scalar() -> None:
    rng = _rng(4)
    b = rng.uniform(1, 20, (2, N))
    fv, fw = rng.uniform(0.01, 10, (2, 3, N))
    batched = BatchedBFSMC(*b, BatchedFuzzyTerm(*fv), BatchedFuzzyTerm(*fw), DT)
    scalars = [BFSMC(b[0, i], b[1, i], FuzzySlidingTerm(*fv[:, i]).fast,
                     FuzzySlidingTerm(*fw[:, i]).fast, DT) for i in range(N)]
    _drive(batched, scalars, rng)


def test_pi_matches_scalar() -> None:
    rng = _rng(5)
    g = rng.uniform(0.0, 50, (4, N)) + 0.1
    batched = BatchedPI(*g, DT)
    scalars = [PIVelocity(*col, DT) for col in g.T.tolist()]
    _drive(batched, scalars, rng)


def test_bad_gain_names_it() -> None:
    with pytest.raises(ValueError, match="k2"):
        BatchedBackstepping([1.0], [-1.0], [1.0])
