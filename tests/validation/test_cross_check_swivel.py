"""The cross-check with the swivel caster (issue 19): the analytic rolling-resistance term is
what keeps MuJoCo and the analytic plant together; what is left is reported."""

from __future__ import annotations

import functools

import pytest

from twmr_mj import analytic, validation
from twmr_mj.params import RobotParams
from twmr_mj.plant import Plant

SWIVEL = RobotParams(caster="swivel")


@pytest.mark.slow
def test_the_drag_term_closes_the_straight_line_gap(monkeypatch: pytest.MonkeyPatch) -> None:
    """The equal-voltage program: 0.14 cm apart after 10 s with the term (the load shift of
    acceleration is the rest), 14 cm without it."""
    plant = Plant(SWIVEL)
    equal = validation.standard_programs()[0]
    with_term = validation.compare_program(plant, equal)
    assert with_term.position_m < 0.005
    assert with_term.wheel_speed_rel < 0.005
    assert with_term.warnings == 0
    monkeypatch.setattr(analytic, "dynamics",
                        functools.partial(analytic.dynamics, caster_drag=False))
    without = validation.compare_program(plant, equal)
    assert without.position_m > 20 * with_term.position_m


@pytest.mark.slow
def test_suite_with_the_swivel_caster_reports_it() -> None:
    report = validation.run_suite(SWIVEL)
    assert report.caster == "swivel" and report.as_dict()["caster"] == "swivel"
    assert "swivel caster" in report.table()
    by_name = {c.name: c for c in report.checks}
    assert by_name["steady wheel speed vs closed form (6 V)"].passed  # the drag's closed form
    assert by_name["M_hat (mj_fullM) vs analytic, rel. Frobenius"].passed
    assert all(r.warnings == 0 for r in report.programs)
    assert "caster" not in validation.Report("precise", [], []).as_dict()  # the ball's as before
