"""Kills for survivors of the first full mutation run of ``loop.py``, continued (each planted by
hand: the test fails)."""

from __future__ import annotations

import math

import pytest

from twmr_mj import loop, scenario
from twmr_mj.params import RobotParams


def _offset(name: str, dx: float, dy: float, bound: float) -> loop.RunResult:
    sc = scenario.load(name, ["duration=0.05", f"initial_offset.x={dx}",
                              f"initial_offset.y={dy}", "initial_offset.theta=0",
                              f"limits.max_error={bound}"])
    return loop.run(sc, raise_on_stop=False)


@pytest.mark.parametrize("dx", [0.5, -0.5])
def test_the_error_bound_counts_an_along_track_error_of_either_sign(dx: float) -> None:
    """``stepper`` 411: ``(x_r - x) * 2`` is negative for a robot ahead in x."""
    r = _offset("circle", dx, 0.0, 0.3)
    assert r.status == "stopped" and r.t_stop == 0.0
    assert r.stop_reason == ("tracking error 0.500 m passed the bound "
                             "limits.max_error = 0.3 m")


def test_an_error_exactly_at_the_bound_does_not_stop_the_run() -> None:
    """``stepper`` 417: ``>=`` stops at an error equal to the bound (0.25 m off the circle's
    start at x = 1: 1.25 - 1 and its square are exact in binary)."""
    r = _offset("circle", 0.25, 0.0, 0.25)
    assert r.t_stop > 0.0


def test_the_error_in_the_stop_reason_is_the_distance_to_the_reference() -> None:
    """``stepper`` 424: ``hypot(x_r - x, y_r + y)`` in the text (the stair starts at y = 1)."""
    r = _offset("stair", 0.0, 0.3, 0.2)
    assert r.t_stop == 0.0
    assert r.stop_reason == ("tracking error 0.300 m passed the bound "
                             "limits.max_error = 0.2 m")


def test_a_warning_is_seen_at_the_next_thousandth_step() -> None:
    """``stepper`` 449: ``k % 1001 == 999`` looks at steps 999 and 2000, not 1999 (a warning
    that first shows after step 999)."""
    p = loop.build(scenario.load("circle", ["duration=2.5"]))
    calls: list[int] = []

    def count() -> int:
        calls.append(1)
        return 0 if len(calls) == 1 else 1

    p.plant.warning_count = count  # type: ignore[method-assign]
    p.plant.warning_text = lambda: "a planted warning"  # type: ignore[method-assign]
    stop = loop.steps(p)
    assert (stop.k, stop.reason, len(calls)) == (1999, "a planted warning", 2)


class WithGains:
    """A plug-in inner loop that has attributes called k_v and k_w of its own."""

    k_v, k_w = 5.0, 6.0
    s1 = s2 = u1 = u2 = 0.0

    def __init__(self, dt: float, model: object = None) -> None:
        self.dt = dt

    def torque(self, *args: float) -> tuple[float, float]:
        return 0.0, 0.0

    def notify_saturation(self, saturated: bool) -> None:
        pass


def test_only_bsmcs_gains_are_read_from_the_inner_loop() -> None:
    """``switching_gains`` 11: ``or`` reads any loop's k_v, k_w (the frames say NaN for a loop
    without switching gains)."""
    sc = scenario.load("circle", [f"controller={__name__}:WithGains"])
    _, inner = loop.make_controllers(sc, RobotParams())
    assert isinstance(inner, WithGains)
    got = loop.switching_gains(sc, inner)()
    assert len(got) == 2 and all(math.isnan(g) for g in got)
