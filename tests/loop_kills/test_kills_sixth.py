"""Kills for survivors of the first full mutation run of ``loop.py``, continued (each planted by
hand: the test fails)."""

from __future__ import annotations

import pytest

from twmr_mj import loop, scenario


def test_a_gate_below_one_is_kept() -> None:
    """``build`` 76: ``gate > 1`` drops a chi-square gate in (0, 1]."""
    p = loop.build(scenario.load("circle", ["duration=0.01", "ekf.gate=0.5"]))
    assert p.ekf.gate == 0.5


class _Sink:
    rate = None

    def open(self, sc: object, plant: object) -> None:
        pass

    def write(self, f: tuple[float, ...]) -> None:
        pass

    def close(self, result: object) -> None:
        pass


def test_the_refusals_of_the_analytic_plant_in_so_many_words() -> None:
    """``build`` 137, ``_make_plant`` 23, 25, 26: the messages wrapped in XX or upper-cased."""
    sc = scenario.load("circle", ["duration=0.01"])
    with pytest.raises(ValueError) as info:
        loop.build(sc, physics="analytic", recorders=[_Sink()])
    assert str(info.value) == "recorders need the MuJoCo plant (physics='mujoco')"
    with pytest.raises(ValueError) as info:
        loop.build(scenario.load("ground_bump", ["duration=0.01"]), physics="analytic")
    assert str(info.value) == ("a scenario with [ground] needs physics = mujoco (the analytic "
                               "plant has a flat floor)")


def test_the_ground_of_a_scenario_is_built_into_the_plant() -> None:
    """``_make_plant`` 14, 17: the scenario's [ground] not passed to the plant."""
    bump = loop.build(scenario.load("ground_bump", ["duration=0.01"])).plant
    plain = loop.build(scenario.load("circle", ["duration=0.01"])).plant
    assert bump.model.ngeom == plain.model.ngeom + 1  # the bump's box
