"""Kills for survivors of the first full mutation run of ``loop.py``, continued (each planted by
hand: the test fails)."""

from __future__ import annotations

from tests.test_mutation_kills_loop_units import _Sink
from twmr_mj import loop, scenario


def test_a_sink_at_the_control_rate_or_faster_gets_every_step() -> None:
    """``build`` 221: ``max(2, ...)`` gives a 1000 Hz sink every second step only."""
    a, b = _Sink(1000.0), _Sink(5000.0)
    loop.run(scenario.load("circle", ["duration=0.01"]), recorders=[a, b])
    assert a.ts == b.ts == [k * 0.001 for k in range(10)]
