"""Kills for survivors of the first full mutation run of ``loop.py``, continued (each planted by
hand: the test fails)."""

from __future__ import annotations

import pytest

from twmr_mj import loop, scenario
from twmr_mj.controllers.sliding import NominalModel
from twmr_mj.params import RobotParams


@pytest.mark.parametrize("name", ["absmc", "abfsmc"])
def test_the_adaptive_loops_run_on_the_robots_nominal_model(name: str) -> None:
    """``make_controllers`` 93: the adaptive loop built without the nominal model (the
    thesis robot's then; a heavier robot tells them apart)."""
    heavy = RobotParams(m=13.0, I=1.2)
    _, inner = loop.make_controllers(scenario.load("circle", [f"controller={name}"]), heavy)
    assert inner.model == NominalModel.from_params(heavy)  # type: ignore[attr-defined]
