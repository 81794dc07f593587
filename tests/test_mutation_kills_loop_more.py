"""Tests for the survivors of the full mutation run of ``loop.py`` (tests/README.md): each
names the mutants it kills. (A file of its own: mutmut drops the verdicts of the functions an
edited test file reaches, so the kill tests go into the file the first full run did not use.)"""

from __future__ import annotations

import math

import pytest

from twmr_mj import loop


def test_pose_of_is_the_free_joints_yaw() -> None:
    th = 0.7
    q = [9.0, 1.0, 2.0, 0.3, math.cos(th / 2), 0.0, 0.0, math.sin(th / 2)]
    assert loop._pose_of(q, 1) == pytest.approx((1.0, 2.0, th), abs=1e-12)
