"""tune.penalised_metrics: a run that stops at t < T is charged as if the error stayed at the
bound e_b until T. The oracle is the integral itself (scipy quad), at a t and T where the
ITAE, IAE and ISE charges all differ (T = 10, t = 4: ITAE 42 e_b, IAE 6 e_b)."""

from __future__ import annotations

import math

import pytest
from scipy.integrate import quad

from twmr_mj.tuning import batch, tune

BASE = {"itae": 1.5, "iae": 0.7, "ise": 0.02, "mse": 0.005, "effort": 3.0, "max_error": 0.15}


def _outcome(metrics: dict[str, float], completed: bool, t_stop: float, duration: float,
             bound: float) -> batch.RunOutcome:
    return batch.RunOutcome(dict(metrics), completed, t_stop, duration, bound)


def _charge(e_b: float, t: float, T: float) -> dict[str, float]:
    """The rest of the run at a constant error e_b, integrated numerically."""
    return {"itae": quad(lambda s: s * e_b, t, T)[0], "iae": quad(lambda s: e_b, t, T)[0],
            "ise": quad(lambda s: e_b * e_b, t, T)[0]}


@pytest.mark.parametrize(("seen", "bound"), [(0.15, 0.2), (0.3, 0.2)],
                         ids=["bound-larger", "seen-larger"])
def test_a_stopped_run_is_charged_the_integral_to_the_end(seen: float, bound: float) -> None:
    T, t = 10.0, 4.0
    out = _outcome({**BASE, "max_error": seen}, False, t, T, bound)
    m = tune.penalised_metrics(out)
    e_b = max(seen, bound)
    want = _charge(e_b, t, T)
    for k in ("itae", "iae", "ise"):
        assert m[k] == pytest.approx(BASE[k] + want[k], rel=1e-12), k
    # the three charges really differ here (so a swapped formula cannot pass)
    assert len({round(want[k], 9) for k in want}) == 3
    assert m["itae"] == pytest.approx(BASE["itae"] + e_b * 42.0, rel=1e-12)
    assert m["mse"] == pytest.approx(m["ise"] / T, rel=1e-12)
    assert m["effort"] == pytest.approx(BASE["effort"] * T / t, rel=1e-12)


def test_a_run_with_non_finite_metrics_is_charged_from_zero() -> None:
    T = 6.0
    out = _outcome({**BASE, "iae": math.nan, "max_error": math.nan}, False, 2.5, T, 0.25)
    m = tune.penalised_metrics(out)
    want = _charge(0.25, 0.0, T)
    for k in ("itae", "iae", "ise"):
        assert m[k] == pytest.approx(want[k], rel=1e-12), k
    assert m["effort"] == math.inf
    assert m["mse"] == pytest.approx(0.25**2, rel=1e-12)


def test_a_completed_run_is_not_charged() -> None:
    out = _outcome(BASE, True, 10.0, 10.0, 0.2)
    assert tune.penalised_metrics(out) == {k: BASE[k] for k in
                                           ("itae", "iae", "ise", "effort", "mse")}


def test_t_stop_is_clamped_to_the_run() -> None:
    T = 5.0
    late = tune.penalised_metrics(_outcome(BASE, False, 7.0, T, 0.2))
    assert late["itae"] == BASE["itae"] and late["iae"] == BASE["iae"]
    early = tune.penalised_metrics(_outcome(BASE, False, -1.0, T, 0.2))
    assert early["itae"] == pytest.approx(BASE["itae"] + 0.2 * T * T / 2, rel=1e-12)
    assert early["effort"] == math.inf
