"""reproduce.py's verdicts: eq 5.3 and the words and cells of the headline table, from fake
study rows (no run), against the rules as the docstrings state them and Table 5.1's numbers
typed in here (issue 13, written against mutmut's survivors)."""

from __future__ import annotations

import math
from types import SimpleNamespace

import pytest

from twmr_mj import reproduce
from twmr_mj.study.stats import BETTER, BOTH_FAIL, FAILS, NO_DIFFERENCE, TOO_FEW

# Table 5.1, circle, IAE: BSMC 1.19165e-2, BFSMC 5.7238e-3 -> eq 5.3: 51.967 %
CIRCLE_IMPROVEMENT = 100 * (1.19165e-2 - 5.7238e-3) / 1.19165e-2


def _study(experiment: str, verdict: str, rel_diff: float = -0.3, mean_diff: float = -0.01,
           metric: str = "iae", protocol: str = "shared") -> SimpleNamespace:
    stats = SimpleNamespace(verdict=verdict, rel_diff=rel_diff, mean_diff=mean_diff)
    row = SimpleNamespace(protocol=protocol, experiment=experiment, metric=metric, stats=stats)
    return SimpleNamespace(rows=[row])


def test_improvement_is_eq_5_3() -> None:
    assert reproduce.improvement(1.19165e-2, 5.7238e-3) == pytest.approx(CIRCLE_IMPROVEMENT,
                                                                         rel=1e-14)
    assert reproduce.improvement(2.0, 3.0) == pytest.approx(-50.0)
    assert reproduce.improvement(4.0, 1.0) == pytest.approx(75.0)
    assert math.isnan(reproduce.improvement(0.0, 1.0))


@pytest.mark.parametrize(("verdict", "failed"), [
    (BETTER["bfsmc"], False), (BETTER["bsmc"], False), (NO_DIFFERENCE, False),
    (BOTH_FAIL, True), (TOO_FEW, True), (FAILS.format(controller="BSMC", k=2, n=6), True),
])
def test_failed_is_every_verdict_that_is_not_a_ranking(verdict: str, failed: bool) -> None:
    assert reproduce._failed(verdict) is failed


@pytest.mark.parametrize(("rel_diff", "words"), [
    (-0.30, "holds"),                             # 30 % >= half the thesis's 52 %
    (-CIRCLE_IMPROVEMENT / 200, "holds"),        # exactly half: the size holds
    (-0.995 * CIRCLE_IMPROVEMENT / 200, "direction holds, size does not"),  # just under half
    (-0.20, "direction holds, size does not"),   # 20 % < 26 %
    (-0.01, "direction holds, size does not"),
])
def test_short_holds_compares_the_size_with_half_the_thesis(rel_diff: float, words: str) -> None:
    study = _study("circle", BETTER["bfsmc"], rel_diff=rel_diff)
    assert reproduce._short_holds(study, "shared", "circle") == words


@pytest.mark.parametrize(("verdict", "words"), [
    (BETTER["bsmc"], "reversed"), (NO_DIFFERENCE, "does not hold (no difference)"),
    (BOTH_FAIL, "cannot be judged (failures)"), (TOO_FEW, "cannot be judged (failures)"),
])
def test_short_holds_other_verdicts(verdict: str, words: str) -> None:
    assert reproduce._short_holds(_study("circle", verdict), "shared", "circle") == words


def test_short_holds_without_thesis_numbers_or_without_a_claim() -> None:
    # the square has no table: BFSMC better holds whatever its size
    assert reproduce._short_holds(_study("square", BETTER["bfsmc"], rel_diff=-0.001),
                                  "shared", "square") == "holds"
    # the EKF runs make no BSMC-vs-BFSMC claim
    for verdict in (BETTER["bfsmc"], BETTER["bsmc"], NO_DIFFERENCE):
        assert reproduce._short_holds(_study("circle_noise_ekf", verdict), "shared",
                                      "circle_noise_ekf") == "no claim to check"
    # no row for that protocol, experiment or metric: nothing to say
    assert reproduce._short_holds(_study("circle", BETTER["bfsmc"], protocol="per_controller"),
                                  "shared", "circle") == ""
    assert reproduce._short_holds(_study("circle", BETTER["bfsmc"], metric="itae"),
                                  "shared", "circle") == ""


def test_cell_gives_the_verdict_and_the_relative_difference() -> None:
    cell = reproduce._cell(_study("circle", BETTER["bfsmc"], rel_diff=-0.3123), "shared",
                           "circle", "iae")
    assert cell == "BFSMC better (-31.2 %)"
    cell = reproduce._cell(_study("circle", BETTER["bsmc"], rel_diff=0.05), "shared", "circle",
                           "iae")
    assert cell == "BSMC better (+5.0 %)"
    assert reproduce._cell(_study("circle", NO_DIFFERENCE, rel_diff=0.0), "shared", "circle",
                           "iae") == "no difference (+0.0 %)"


def test_cell_of_a_failure_or_without_a_mean_is_the_verdict_alone() -> None:
    assert reproduce._cell(_study("circle", BOTH_FAIL), "shared", "circle", "iae") == BOTH_FAIL
    assert reproduce._cell(_study("circle", BETTER["bfsmc"], mean_diff=math.nan), "shared",
                           "circle", "iae") == BETTER["bfsmc"]
    assert reproduce._cell(_study("circle", BETTER["bfsmc"], mean_diff=math.inf), "shared",
                           "circle", "iae") == BETTER["bfsmc"]
    assert reproduce._cell(_study("circle", BETTER["bfsmc"]), "shared", "circle", "ss_iae") == ""
