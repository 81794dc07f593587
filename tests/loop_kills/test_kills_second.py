"""Kills for survivors of the first full mutation run of ``loop.py`` (tests/README.md): each
test names the mutants it kills (planted by hand, the test fails)."""

from __future__ import annotations

import math
import signal

import pytest

from twmr_mj import loop, scenario
from twmr_mj.angles import yaw_from_quat_wxyz
from twmr_mj.params import RobotParams


def test_pose_of_reads_all_four_quaternion_entries() -> None:
    """``_pose_of`` 13, 14: q[a + 4] (qx) read from elsewhere; qx matters once qy != 0."""
    w, x, y, z = 0.8, 0.3, -0.4, 0.33
    n = math.sqrt(w * w + x * x + y * y + z * z)
    q = [9.0, 1.0, 2.0, 0.3, w / n, x / n, y / n, z / n, 7.0]
    yaw = math.atan2(2 * (w * z + x * y) / n**2, 1 - 2 * (y * y + z * z) / n**2)
    assert loop._pose_of(q, 1) == pytest.approx((1.0, 2.0, yaw), abs=1e-12)
    assert yaw_from_quat_wxyz(w / n, 0.0, y / n, z / n) != pytest.approx(yaw, abs=1e-3)


class _Opened:
    rate = None

    def __init__(self) -> None:
        self.opened: list[tuple[object, object]] = []
        self.handler_at_close: list[object] = []

    def open(self, sc: object, plant: object) -> None:
        self.opened.append((sc, plant))

    def write(self, f: tuple[float, ...]) -> None:
        pass

    def close(self, result: object) -> None:
        self.handler_at_close.append(signal.getsignal(signal.SIGINT))


def test_run_opens_the_sinks_on_the_scenario_and_the_plant_of_plant_params() -> None:
    """``run`` 8, 14: ``plant_params`` not passed on to ``build``; 17: the sinks opened
    without the scenario."""
    sc = scenario.load("circle", ["duration=0.01"])
    heavy = RobotParams(m=13.0)
    sink = _Opened()
    loop.run(sc, plant_params=heavy, recorders=[sink])
    ((got_sc, plant),) = sink.opened
    assert got_sc is sc
    assert plant.params == heavy  # type: ignore[attr-defined]


def test_a_run_that_was_not_interrupted_keeps_its_interrupt_handler_while_closing() -> None:
    """``finish`` 5: the second-Ctrl-C handler (SIGINT's default action) installed for every
    run, so a Ctrl-C while the sinks of a completed run close would end the process."""
    sink = _Opened()
    before = signal.getsignal(signal.SIGINT)
    loop.run(scenario.load("circle", ["duration=0.01"]), recorders=[sink])
    assert sink.handler_at_close == [before] and before is not signal.SIG_DFL
