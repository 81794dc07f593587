"""tuning/tune.py's cost: CostSpec's checks, label and value, and the early-stop charge for
each index, against the integrals of the module docstring done by scipy (issue 13, mutmut).
"""

from __future__ import annotations

import math

import pytest
from scipy.integrate import quad

from twmr_mj.tuning import batch, tune

M = {"itae": 1.5, "iae": 0.7, "ise": 0.02, "mse": 0.004, "effort": 3.0, "max_error": 0.1}


def _out(completed: bool = True, t_stop: float = 5.0, duration: float = 5.0,
         bound: float = 0.2, **metrics: float) -> batch.RunOutcome:
    return batch.RunOutcome({**M, **metrics}, completed, t_stop, duration, bound)


def test_default_cost_is_itae_without_effort() -> None:
    spec = tune.CostSpec()
    assert (spec.index, spec.effort_weight, spec.label) == ("itae", 0.0, "itae")
    assert spec(_out()) == 1.5
    assert tune.COSTS == ("itae", "iae", "ise", "mse")


@pytest.mark.parametrize("index", ["itae", "iae", "ise", "mse"])
def test_each_index_of_a_completed_run(index: str) -> None:
    assert tune.CostSpec(index)(_out()) == M[index]
    assert tune.CostSpec(index, 0.5)(_out()) == pytest.approx(M[index] + 0.5 * 3.0, rel=1e-14)


@pytest.mark.parametrize("index", ["itae", "iae", "ise", "mse"])
def test_each_index_of_a_stopped_run_is_charged_to_the_end(index: str) -> None:
    T, t, e_b = 8.0, 3.0, 0.2
    charge = {"itae": quad(lambda s: s * e_b, t, T)[0], "iae": e_b * (T - t),
              "ise": quad(lambda s: e_b * e_b, t, T)[0]}
    charge["mse"] = charge["ise"] / T
    base = dict(M, mse=M["ise"] / T)
    cost = tune.CostSpec(index, 0.25)(_out(False, t, T, e_b))
    assert cost == pytest.approx(base[index] + charge[index] + 0.25 * 3.0 * T / t, rel=1e-12)


def test_label_names_the_effort_weight() -> None:
    assert tune.CostSpec("ise", 0.01).label == "ise + 0.01 effort"
    assert tune.CostSpec("iae", 2.5).label == "iae + 2.5 effort"


def test_non_finite_cost_is_infinite() -> None:
    assert tune.CostSpec("itae", 1.0)(_out(False, 0.0, 5.0)) == math.inf  # effort *= T / 0
    assert tune.CostSpec("itae")(_out(itae=math.nan)) == math.inf
    assert tune.CostSpec("iae")(_out(iae=-math.inf)) == math.inf
    # without an effort weight the infinite effort of an instant stop is not charged
    assert tune.CostSpec("iae")(_out(False, 0.0, 5.0, 0.2)) == pytest.approx(0.7 + 0.2 * 5.0)


@pytest.mark.parametrize("bad", ["IAE", "itae2", ""])
def test_unknown_index_is_refused(bad: str) -> None:
    with pytest.raises(tune.TuneError, match=rf"^--cost {bad}: unknown cost; expected one of "
                                             r"itae, iae, ise, mse$"):
        tune.CostSpec(bad)


@pytest.mark.parametrize("bad", [-0.1, math.inf, math.nan])
def test_effort_weight_must_be_finite_and_not_negative(bad: float) -> None:
    with pytest.raises(tune.TuneError, match=rf"^--effort-weight {bad}: expected a finite "
                                             r"number >= 0$"):
        tune.CostSpec("itae", bad)
    assert tune.CostSpec("itae", 0).effort_weight == 0


def test_penalty_uses_the_larger_of_the_bound_and_the_error_seen() -> None:
    T, t = 6.0, 2.0
    low = tune.penalised_metrics(_out(False, t, T, 0.3, max_error=0.1))
    high = tune.penalised_metrics(_out(False, t, T, 0.3, max_error=0.5))
    assert low["iae"] == pytest.approx(0.7 + 0.3 * (T - t), rel=1e-14)
    assert high["iae"] == pytest.approx(0.7 + 0.5 * (T - t), rel=1e-14)
    no_error = tune.penalised_metrics(_out(False, t, T, 0.3, max_error=math.nan))
    assert no_error["iae"] == pytest.approx(0.7 + 0.3 * (T - t), rel=1e-14)
    stopped_at_end = tune.penalised_metrics(_out(False, T, T, 0.3))
    assert stopped_at_end == pytest.approx({"itae": 1.5, "iae": 0.7, "ise": 0.02,
                                            "effort": 3.0, "mse": 0.02 / T})


def test_completed_run_values_are_floats() -> None:
    out = tune.penalised_metrics(batch.RunOutcome({k: round(v * 10) for k, v in M.items()},
                                                  True, 5.0, 5.0, 0.2))
    assert all(type(v) is float for v in out.values())
    assert set(out) == {"itae", "iae", "ise", "mse", "effort"}


def test_a_stopped_run_with_missing_metrics_is_charged_from_zero() -> None:
    T, e_b = 4.0, 0.25
    metrics = {"itae": 1.0, "iae": 0.5, "ise": 0.1}  # no effort, no max_error
    m = tune.penalised_metrics(batch.RunOutcome(metrics, False, 2.0, T, e_b))
    assert m["iae"] == pytest.approx(e_b * T, rel=1e-14)
    assert m["itae"] == pytest.approx(e_b * T * T / 2, rel=1e-14)
    assert m["effort"] == math.inf
    full = {**metrics, "effort": 2.0}  # finite, but no max_error: the bound is e_b
    m = tune.penalised_metrics(batch.RunOutcome(full, False, 2.0, T, e_b))
    assert m["iae"] == pytest.approx(0.5 + e_b * 2.0, rel=1e-14)


def test_effort_is_scaled_for_a_stop_within_the_first_second() -> None:
    m = tune.penalised_metrics(_out(False, 0.5, 5.0, 0.2))
    assert m["effort"] == pytest.approx(3.0 * 5.0 / 0.5, rel=1e-14)
