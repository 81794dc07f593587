"""The study's design, protocols, failure rule and analysis (no simulation: a fake runner)."""

from __future__ import annotations

import copy
import math
from collections.abc import Sequence

import numpy as np
import pytest

from twmr_mj import scenario
from twmr_mj.study import core, design, experiments
from twmr_mj.tuning.batch import RunOutcome, RunTask


# ---- design --------------------------------------------------------------------------------
def test_latin_hypercube_has_one_point_per_stratum() -> None:
    u = design.latin_hypercube(16, 3, np.random.default_rng(0))
    for j in range(3):
        assert sorted(np.floor(u[:, j] * 16).astype(int)) == list(range(16))


def test_design_zero_offset_box_and_strata() -> None:
    d = design.make_design(16, 5, seed=3)
    assert d.n_offsets == 17 and d.n_seeds == 5 and len(d.draws()) == 85
    assert np.all(d.offsets[0] == 0.0)
    for j, (lo, hi) in enumerate(design.OFFSET_BOX):
        col = d.offsets[1:, j]
        assert np.all((col >= lo) & (col < hi))
        assert sorted(np.floor((col - lo) / (hi - lo) * 16).astype(int)) == list(range(16))
    draws = d.draws()
    assert [x.offset_index for x in draws[:6]] == [0, 0, 0, 0, 0, 1]
    assert len({x.seed for x in draws}) == 85  # every draw its own noise seed


def test_same_seed_same_draws_other_seed_other_draws() -> None:
    a, b, c = (design.make_design(16, 5, s) for s in (0, 0, 1))
    assert np.array_equal(a.offsets, b.offsets) and np.array_equal(a.seeds, b.seeds)
    assert not np.allclose(a.offsets[1:], c.offsets[1:])
    assert not np.any(a.seeds == c.seeds)


@pytest.mark.parametrize(("offsets", "seeds", "seed", "flag"),
                         [(1, 5, 0, "--offsets"), (16, 1, 0, "--seeds"), (16, 5, -1, "--seed"),
                          (2.5, 5, 0, "--offsets")])
def test_design_rejects_too_few_draws(offsets: int, seeds: int, seed: int, flag: str) -> None:
    with pytest.raises(design.DesignError, match=flag):
        design.make_design(offsets, seeds, seed)


# ---- registry and protocols ----------------------------------------------------------------
def test_registry_covers_chapter_5_and_the_rejectable_variant() -> None:
    avail = experiments.available()
    for name in (*experiments.NOMINAL, "infinity_disturbed", "infinity_disturbed_rejectable",
                 "circle_friction", "circle_noise_ekf", "circle_noise_raw"):
        assert name in avail
    for name in ("square_slip", "square_shove", "square_position_disturbance"):
        assert (name in avail) == (name in scenario.list_scenarios())
    lit = scenario.load("infinity_disturbed")
    rej = scenario.load("infinity_disturbed",
                        list(experiments.EXPERIMENTS["infinity_disturbed_rejectable"].overrides))
    assert rej.torque_disturbance[0] == pytest.approx(lit.torque_disturbance[0] / 4)
    assert rej.plant_change["m"] == 12.5 and lit.plant_change["m"] == 15.0


def _main_tasks(plan: core.StudyPlan, protocol: str, name: str, c: str) -> list[RunTask]:
    return [t for t in plan.tasks if t.tag[:4] == ("main", protocol, name, c)]


def _strip(data: dict, keep_backstepping: bool) -> dict:
    d = copy.deepcopy(data)
    d.pop("controller")
    gains = d.pop("gains")
    if keep_backstepping:
        d["backstepping"] = gains["backstepping"]
    return d


def test_both_controllers_run_on_the_same_draws() -> None:
    cfg = core.StudyConfig(("circle", "spiral"), ("shared", "thesis"), 3, 2, seed=5,
                           pareto=False, discretisation=False)
    plan = core.plan_study(cfg)
    assert len(plan.tasks) == 2 * 2 * 2 * 4 * 2
    draws = plan.design.draws()
    for protocol in ("shared", "thesis"):
        for name in ("circle", "spiral"):
            tb = _main_tasks(plan, protocol, name, "bsmc")
            tf = _main_tasks(plan, protocol, name, "bfsmc")
            assert [t.tag[-1] for t in tb] == [t.tag[-1] for t in tf] == [d.index for d in draws]
            for a, b, d in zip(tb, tf, draws, strict=True):
                assert a.scenario["controller"] == "bsmc" and b.scenario["controller"] == "bfsmc"
                assert a.scenario["seed"] == b.scenario["seed"] == d.seed
                off = a.scenario["initial_offset"]
                assert (off["x"], off["y"], off["theta"]) == d.offset
                # everything but the controller and its gains is the same
                shared = protocol == "shared"
                assert _strip(a.scenario, shared) == _strip(b.scenario, shared)


def test_protocols_take_their_gains_where_they_say() -> None:
    """shared: both controllers behind spiral_outer.toml's backstepping gains with the inner
    gains tuned behind it (the scenario's gains files); thesis: each controller's first-round
    tune, outer and inner (tuned/own_outer/); outer_from=bfsmc: both behind BFSMC's first-round
    outer loop, the swap that flipped the first round's verdict."""
    import tomllib

    tuned = scenario.SCENARIO_DIR / "tuned"

    def table(path: str, name: str) -> dict[str, float]:
        doc = tomllib.loads((tuned / path).read_text())
        return {k: float(v) for k, v in doc["gains"][name].items()}

    cfg = core.StudyConfig(("spiral",), ("shared", "thesis"), 2, 2, pareto=False,
                           discretisation=False)
    plan = core.plan_study(cfg)
    shared_outer = table("spiral_outer.toml", "backstepping")
    first = {c: table(f"own_outer/spiral_{c}.toml", "backstepping") for c in core.CONTROLLERS}
    assert first["bsmc"] != first["bfsmc"] != shared_outer  # the comparison is not vacuous
    for c in core.CONTROLLERS:
        for t in _main_tasks(plan, "shared", "spiral", c):
            assert t.scenario["gains"]["backstepping"] == shared_outer
            assert t.scenario["gains"][c] == table(f"spiral_{c}.toml", c)
        for t in _main_tasks(plan, "thesis", "spiral", c):
            assert t.scenario["gains"]["backstepping"] == first[c]
            assert t.scenario["gains"][c] == table(f"own_outer/spiral_{c}.toml", c)
    assert "spiral_outer.toml" in plan.outer_sources["shared"]["spiral"]
    assert "own_outer" in plan.outer_sources["thesis"]["spiral"]
    for who in core.CONTROLLERS:
        swapped = core.plan_study(core.StudyConfig(("spiral",), ("shared",), 2, 2, pareto=False,
                                                   discretisation=False, outer_from=who))
        for c in core.CONTROLLERS:
            assert {str(t.scenario["gains"]["backstepping"]) for t in
                    _main_tasks(swapped, "shared", "spiral", c)} == {str(first[who])}
        assert who.upper() in swapped.outer_sources["shared"]["spiral"]


def test_seed_moves_every_draw_of_the_tasks() -> None:
    def offsets_and_seeds(seed: int) -> list[tuple]:
        plan = core.plan_study(core.StudyConfig(("circle",), ("shared",), 2, 2, seed=seed,
                                                pareto=False, discretisation=False))
        return [(tuple(t.scenario["initial_offset"].values()), t.scenario["seed"])
                for t in plan.tasks]

    a, b = offsets_and_seeds(0), offsets_and_seeds(1)
    assert a == offsets_and_seeds(0)
    assert all(x[1] != y[1] for x, y in zip(a, b, strict=True))
    assert all(x[0] != y[0] for x, y in zip(a, b, strict=True) if any(x[0]))


def test_config_rejects_bad_input() -> None:
    with pytest.raises(core.StudyError, match="unknown experiment nope"):
        core.plan_study(core.StudyConfig(("nope",)))
    with pytest.raises(core.StudyError, match="--offsets"):
        core.plan_study(core.StudyConfig(("circle",), n_offsets=1))
    with pytest.raises(core.StudyError, match="--seeds"):
        core.plan_study(core.StudyConfig(("circle",), n_seeds=1))
    with pytest.raises(core.StudyError, match="--confidence"):
        core.plan_study(core.StudyConfig(("circle",), confidence=1.0))
    with pytest.raises(core.StudyError, match="--protocol"):
        core.plan_study(core.StudyConfig(("circle",), protocols=("mine",)))


def test_pareto_and_discretisation_tasks() -> None:
    plan = core.plan_study(core.StudyConfig(("circle", "circle_friction"), ("shared",), 4, 2))
    pareto = [t for t in plan.tasks if t.tag[0] == "pareto"]
    dt = [t for t in plan.tasks if t.tag[0] == "dt"]
    assert {t.tag[1] for t in pareto} == {t.tag[1] for t in dt} == {"circle"}  # nominal only
    base = {c: _main_tasks(plan, "shared", "circle", c)[0].scenario["gains"][c]
            for c in core.CONTROLLERS}
    for t in pareto:
        _, _, c, f, noisy, _ = t.tag
        for g in core.PARETO_GAINS[c]:
            assert t.scenario["gains"][c][g] == pytest.approx(f * base[c][g])
        assert (t.scenario["sensors"]["pose_noise_std"] == [0.0] * 3) == (not noisy)
    for t in dt:
        assert t.scenario["timing"] == {"physics_dt": core.DT_PHYSICS, "control_dt": t.tag[3]}
    assert {t.tag[3] for t in dt} == set(core.CONTROL_PERIODS)


# ---- failures and analysis -----------------------------------------------------------------
def _outcome(completed: bool = True, sat: float = 0.0, ss_max: float = 0.001,
             duration: float = 30.0, **metrics: float) -> RunOutcome:
    m = {"iae": 0.1, "saturation_time": sat, "ss_max": ss_max, **metrics}
    return RunOutcome(m, completed, duration if completed else 3.0, duration, 2.0,
                      "" if completed else "tracking error above bound")


def test_failure_rule() -> None:
    assert core.failure(_outcome()) == ""
    assert core.failure(_outcome(completed=False)).startswith("stopped")
    assert core.failure(_outcome(sat=15.01)).startswith("saturated")
    assert core.failure(_outcome(sat=15.0)) == ""  # exactly half is not more than half
    assert core.failure(_outcome(ss_max=core.SS_MAX_BOUND + 1e-6)).startswith("steady")
    assert core.failure(_outcome(ss_max=core.SS_MAX_BOUND)) == ""
    assert core.failure(_outcome(ss_max=math.nan)) == ""


def test_censored_metrics() -> None:
    o = _outcome(settle_time_2cm=math.nan, reach_iae=math.nan, overshoot=math.nan)
    assert core.metric_value(o, "settle_time_2cm") == 30.0
    assert core.metric_value(o, "reach_iae") == 0.1
    assert math.isnan(core.metric_value(o, "overshoot"))


def fake_runner(bfsmc_effect: float = 0.0, fail: Sequence[str] = (), fail_every: int = 1):
    """Outcomes without simulation: IAE = a large level set by the offset and seed (the same
    for both controllers) + ``bfsmc_effect`` for BFSMC; ``fail`` controllers saturate in
    every ``fail_every``-th draw."""

    def run(tasks: Sequence[RunTask]) -> list[RunOutcome]:
        out = []
        for t in tasks:
            sc = t.scenario
            off = sc["initial_offset"]
            level = 1.0 + 10 * abs(off["x"]) + 5 * abs(off["theta"]) + (sc["seed"] % 97) * 1e-3
            c = sc["controller"]
            value = level + (bfsmc_effect if c == "bfsmc" else 0.0)
            draw = t.tag[-1]
            sat = 29.0 if c in fail and draw % fail_every == 0 else 0.0
            out.append(_outcome(sat=sat, iae=value, chattering=value, ss_iae=value))
        return out

    return run


def _verdicts(result: core.StudyResult, metric: str = "iae") -> dict[str, str]:
    return {r.experiment: r.stats.verdict for r in result.rows if r.metric == metric}


CFG = core.StudyConfig(("circle", "square"), ("shared",), 4, 2, pareto=False,
                       discretisation=False, n_boot=500)


def test_analysis_finds_a_planted_difference() -> None:
    better = core.run_study(CFG, fake_runner(-0.01))
    assert set(_verdicts(better).values()) == {"BFSMC better"}
    worse = core.run_study(CFG, fake_runner(+0.01))
    assert set(_verdicts(worse).values()) == {"BSMC better"}
    same = core.run_study(CFG, fake_runner(0.0))
    assert set(_verdicts(same).values()) == {"no difference"}
    row = next(r for r in better.rows if r.metric == "iae")
    assert row.stats.mean_diff == pytest.approx(-0.01)
    assert row.stats.n == 10 and row.stats.n_offsets == 5
    assert better.metrics == ("iae", "ss_iae", "ss_max", "chattering", "saturation_time")


def test_analysis_failures_are_not_ranked() -> None:
    r = core.run_study(CFG, fake_runner(-0.01, fail=("bfsmc",)))
    assert set(_verdicts(r).values()) == {"BFSMC fails (10/10)"}
    r = core.run_study(CFG, fake_runner(-0.01, fail=("bsmc", "bfsmc")))
    assert set(_verdicts(r).values()) == {"both fail"}
    r = core.run_study(CFG, fake_runner(-0.01, fail=("bsmc",), fail_every=3))
    row = next(x for x in r.rows if x.metric == "iae")
    assert row.stats.failures_bsmc == 4 and row.stats.n == 6
    assert row.stats.verdict == "BFSMC better"
    summary = r.summary()
    assert summary["comparisons"][0]["failures"] == {"bsmc": 4, "bfsmc": 0, "draws": 10,
                                                     "nonfinite": 0}
    assert r.failures("shared", "circle")["bsmc"] == {"saturated": 4}
