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


# ---- the adaptive loops (controllers.adaptive) against their scalar twins -------------------
def _adaptive_law(rng: np.random.Generator, i: int) -> dict[str, float]:
    """Per-simulation law parameters; every fourth simulation with gamma = 0 on one channel."""
    return {"gamma_v": 0.0 if i % 4 == 0 else float(rng.uniform(0.5, 200)),
            "gamma_w": float(rng.uniform(0.5, 200)), "eps_v": float(rng.uniform(0.05, 1.5)),
            "eps_w": float(rng.uniform(0.05, 1.5)), "k_min_ratio": float(rng.uniform(0.1, 1)),
            "k_max_ratio": float(rng.uniform(1, 5))}


def _drive_adaptive(batched, scalars, rng, steps=300, sat_p=0.2):  # type: ignore[no-untyped-def]
    """As _drive, and the gains in use (K_n) equal every step."""
    gains = scalars[0]._GAINS
    decayed = 0
    for _ in range(steps):
        args = [rng.uniform(-2, 2, N) for _ in range(6)]
        tr, tl = batched.torque(*args)
        sat = rng.random(N) < sat_p
        batched.notify_saturation(sat)
        for i, s in enumerate(scalars):
            want = s.torque(*(float(x[i]) for x in args))
            s.notify_saturation(bool(sat[i]))
            assert (float(tr[i]), float(tl[i])) == want, i
            assert (float(batched.k_v[i]), float(batched.k_w[i])) == (
                getattr(s, gains[0]), getattr(s, gains[1])), i
            decayed += s.adaptation.k_w < s.adaptation.k0_w
    assert batched.n_held.tolist() == [s.adaptation.n_held for s in scalars]
    assert batched.n_frozen.tolist() == [s.n_frozen for s in scalars]
    # the law moved the gains and met both bounds somewhere (the test exercises every branch)
    ad = [s.adaptation for s in scalars]
    assert any(a.k_v == a.kmax_v for a in ad) and decayed > 0
    assert sum(a.n_held for a in ad) > 0


def test_absmc_matches_scalar() -> None:
    from twmr_mj.controllers.adaptive import ABSMC
    from twmr_mj.lockstep.controllers import BatchedABSMC

    rng = _rng(6)
    g = rng.uniform(0.05, 20, (5, N))
    laws = [_adaptive_law(rng, i) for i in range(N)]

    def make(i: int) -> ABSMC:
        return ABSMC(*g[:, i].tolist(), DT, **laws[i])

    batched = BatchedABSMC([make(i) for i in range(N)])
    _drive_adaptive(batched, [make(i) for i in range(N)], rng)


def test_abfsmc_matches_scalar() -> None:
    from twmr_mj.controllers.adaptive import ABFSMC
    from twmr_mj.lockstep.controllers import BatchedABFSMC

    rng = _rng(7)
    b = rng.uniform(1, 20, (2, N))
    fv, fw = rng.uniform(0.01, 10, (2, 3, N))
    fv[1] *= 0.01
    fw[1] *= 0.01
    laws = [_adaptive_law(rng, i) for i in range(N)]

    def make(i: int) -> ABFSMC:
        return ABFSMC(b[0, i], b[1, i], fv[0, i], fv[1, i], fv[2, i], fw[0, i], fw[1, i],
                      fw[2, i], DT, **laws[i])

    batched = BatchedABFSMC([make(i) for i in range(N)])
    _drive_adaptive(batched, [make(i) for i in range(N)], rng)


def test_empty_adaptive_loops_need_dt() -> None:
    from twmr_mj.lockstep.controllers import BatchedABFSMC, BatchedABSMC

    assert BatchedABSMC([], DT).n == 0 and BatchedABFSMC([], DT).n == 0
    with pytest.raises(ValueError, match="dt"):
        BatchedABSMC([])


def test_the_classes_call_the_stages_with_an_int64_start(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """The classes' kernels (``kernels.bsmc_torque`` ...) call each inner loop's stage for
    elements 0..n with an int64 start, as the engine's ``control_torque`` does: a literal 0
    compiled every stage a second time (Literal[int](0), 0.5-1.8 s each with a cold cache).
    ``bsmc_torque`` is compiled afresh here (not loaded: a cached caller does not type its
    callees), so the stage is typed for the arguments it gets now."""
    import numba
    from numba.core import types

    from twmr_mj.lockstep import kernels

    fresh = numba.njit(error_model="numpy")(kernels.bsmc_torque.py_func)
    monkeypatch.setattr(kernels, "bsmc_torque", fresh)
    before = set(kernels._bsmc.overloads)
    rng = _rng(2)
    g = rng.uniform(0.05, 20, (5, N))
    _drive(BatchedBSMC(*g, DT), [BSMC(*col, DT) for col in g.T.tolist()], rng)
    sigs = set(kernels._bsmc.overloads) - before or set(kernels._bsmc.overloads)
    assert sigs
    for sig in sigs:
        assert not any(isinstance(t, types.Literal) for t in sig), sig
        assert sig[2] == types.int64, sig
