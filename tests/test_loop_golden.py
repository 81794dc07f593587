"""The numbers of ``tests/loop_cases.py``'s short runs (``loop_golden.json``) are those of
both engines: the batch engine (``twmr_mj.lockstep``, the second implementation of the control
step) gives them too. ``tests/test_mutation_kills_loop_units.py`` holds ``loop.run`` to them
without paying for the batch engine (its compiled loop takes minutes to build on a clean
checkout, which the mutation runs of ``loop.py`` could not afford)."""

from __future__ import annotations

from tests import loop_cases
from twmr_mj import scenario
from twmr_mj.lockstep import run_batch


def test_the_batch_engine_gives_the_golden_numbers() -> None:
    golden = loop_cases.load()
    assert sorted(golden) == sorted(loop_cases.CASES)
    scs = [scenario.load(name, sets) for name, sets in loop_cases.CASES.values()]
    for key, r in zip(loop_cases.CASES, run_batch(scs, nsim=64), strict=True):
        assert loop_cases.differences(loop_cases.summary(r), golden[key]) == [], key
