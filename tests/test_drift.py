"""The drift diagnostic (issue 19): its oracles, the ball's bounds, the swivel's figures, and
``twmr-mj validate --drift``."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from twmr_mj import analytic, drift
from twmr_mj.cli import main
from twmr_mj.params import RobotParams


def test_fit_circle_recovers_a_known_circle() -> None:
    rng = np.random.default_rng(0)
    t = np.linspace(0.3, 5.0, 400)
    x = 1.5 + 0.8 * np.cos(t) + rng.normal(0, 1e-4, t.size)
    y = -0.4 + 0.8 * np.sin(t) + rng.normal(0, 1e-4, t.size)
    cx, cy, r = drift.fit_circle(x, y)
    assert (cx, cy, r) == pytest.approx((1.5, -0.4, 0.8), abs=2e-5)


@pytest.mark.parametrize("changes", [{}, {"d": 0.1, "m": 14.0}, {"b_m": 0.002, "L": 0.25}])
def test_spin_creep_closed_form_is_the_analytic_models_steady_state(
        changes: dict[str, float]) -> None:
    """v = m d w^2 R^2 / (2 c) against the precise analytic model integrated to steady state
    (eq 3.32-3.34, written independently in twmr_mj.analytic) under V_R = -V_L = 6 V."""
    p = RobotParams(**changes)
    sol = solve_ivp(lambda t, s: analytic.dynamics(t, s, np.array([6.0, -6.0]), p),
                    (0.0, 80.0), np.zeros(7), method="DOP853", rtol=1e-11, atol=1e-12)
    v, w = analytic.wheel_to_body(sol.y[5, -1], sol.y[6, -1], p.R, p.L)
    assert v > 0.01
    assert v == pytest.approx(drift.spin_creep_closed_form(w, p), rel=1e-6)


def test_ball_failures_name_each_figure_over_its_bound() -> None:
    ok = {k: 0.5 * b for k, b in drift.BALL_BOUNDS.items()}
    assert drift.DriftResult("ball", ok, 0).failures() == []
    bad = {**ok, "circle_radius_rel": 2 * drift.BALL_BOUNDS["circle_radius_rel"]}
    assert drift.DriftResult("ball", bad, 0).failures() == ["circle_radius_rel"]
    assert drift.DriftResult("ball", ok, 3).failures() == ["warnings"]
    assert drift.DriftResult("swivel", bad, 0).failures() == []  # reported, not bounded


def test_validate_drift_ball_within_bounds_swivel_reported(
        capsys: pytest.CaptureFixture[str]) -> None:
    """Both casters through the CLI: the ball within every bound (with an exactly zero caster
    lateral force, the frictionless ball's oracle), the swivel caster's transient seen."""
    code = main(["validate", "--drift", "--json"])
    doc = json.loads(capsys.readouterr().out)
    assert code == 0
    ball, swivel = doc["casters"]["ball"], doc["casters"]["swivel"]
    assert ball["failures"] == [] and ball["warnings"] == 0 and swivel["warnings"] == 0
    for key, bound in drift.BALL_BOUNDS.items():
        assert ball[key] <= bound, key
    assert ball["reversal_lateral_force_n"] == 0.0
    # the swivel caster: a lateral force on reversal, drift from a turned start; its circle
    # still the kinematic one (no-slip drive wheels), its creep near its closed form
    assert swivel["reversal_lateral_force_n"] > 0.1
    assert swivel["turned_lateral_mm_per_m"] > 1.0
    assert swivel["circle_radius_rel"] < 1e-3
    assert swivel["spin_creep_rel"] < 0.1
    assert math.isfinite(swivel["reversal_heading_kick_deg"])
