"""Kills for survivors of the first full mutation run of ``loop.py``, continued (each planted by
hand: the test fails)."""

from __future__ import annotations

import pytest

from twmr_mj import loop, scenario


def test_the_reference_is_evaluated_once_per_block() -> None:
    """``stepper`` 245: ``j != REF_BLOCK`` evaluates a new block at every step (the same
    numbers, a thousand times the work: the module says one evaluation per REF_BLOCK steps)."""
    p = loop.build(scenario.load("circle", ["duration=2.5"]))
    starts: list[int] = []
    rows = p.reference_rows

    def counted(k: int) -> list[list[float]]:
        starts.append(k)
        return rows(k)

    p.reference_rows = counted
    stop = loop.steps(p)
    assert stop.reason == "" and starts == [0, 1000, 2000]


def test_progress_comes_every_hundredth_of_the_run() -> None:
    """``stepper`` 38: ``n_steps // 101``, every 4th step of 500 instead of every 5th."""
    seen: list[float] = []
    loop.run(scenario.load("circle", ["duration=0.5"]), progress=seen.append)
    assert seen == [k / 500 for k in range(0, 500, 5)] + [1.0]


def test_a_completed_run_reports_the_start_pose_as_last_good() -> None:
    """``stepper`` 57: ``last_good`` None unless the state turned non-finite (RunResult: the
    last finite pose before a non-finite stop, else the start pose)."""
    sc = scenario.load("circle", ["duration=0.02", "initial_offset.x=0.1"])
    r = loop.run(sc)
    x0, y0, th0 = sc.make_reference().initial_pose()
    dx, dy, dth = sc.initial_offset
    assert dx == 0.1
    assert r.last_good == pytest.approx((x0 + dx, y0 + dy, th0 + dth), abs=1e-12)


def test_the_onboard_scans_carry_their_time() -> None:
    """``stepper`` 233: the onboard step given t = None (the kept scans' times)."""
    sc = scenario.load("arena_circle", ["duration=0.2"])
    p = loop.build(sc)
    assert p.onboard is not None
    p.onboard.keep_scans = True
    loop.steps(p)
    every = p.onboard.lidar_every
    want = [k * sc.control_dt for k in range(1, p.n_steps) if k % every == 0]
    assert want and [s[0] for s in p.onboard.scans] == want
