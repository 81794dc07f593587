"""The study's adaptive part (issue 17): absmc / abfsmc against their fixed-gain bases on the
same draws, their rows, the report section and the command line."""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path

import pytest
from test_study_design import _outcome

from twmr_mj.cli import main
from twmr_mj.study import core
from twmr_mj.tuning.batch import RunOutcome, RunTask

CFG = core.StudyConfig(("circle", "infinity_disturbed_rejectable"), ("shared",), 4, 2,
                       pareto=False, discretisation=False, n_boot=500, adaptive=True)


def test_the_adaptive_twins_run_the_base_s_dict_on_the_same_draws() -> None:
    plan = core.plan_study(CFG)
    main = {t.tag: t.scenario for t in plan.tasks if t.tag[0] == "main"}
    n_draws = len(plan.design.draws())
    assert len(main) == 2 * 4 * n_draws  # 2 experiments x (bsmc, bfsmc, absmc, abfsmc)
    for (_, protocol, name, c, d), sc in main.items():
        if c not in ("absmc", "abfsmc"):
            continue
        fixed = main[("main", protocol, name, dict((b, a) for a, b in core.ADAPTIVE_PAIRS)[c],
                      d)]
        assert sc["controller"] == c
        assert {k: v for k, v in sc.items() if k != "controller"} == {
            k: v for k, v in fixed.items() if k != "controller"}  # K0, outer loop, draw
    # without --adaptive: the same fixed-gain tasks, none of the twins
    plain = core.plan_study(core.StudyConfig(**{**CFG.__dict__, "adaptive": False}))
    assert [t.tag for t in plain.tasks] == [t.tag for t in plan.tasks
                                            if t.tag[3] in core.CONTROLLERS]


def _runner(effect: dict[str, float]):  # type: ignore[no-untyped-def]
    """IAE = a level set by the draw (the same for every controller) + ``effect[c]``."""

    def run(tasks: Sequence[RunTask]) -> list[RunOutcome]:
        out = []
        for t in tasks:
            sc = t.scenario
            off = sc["initial_offset"]
            level = 1.0 + 10 * abs(off["x"]) + 5 * abs(off["theta"]) + (sc["seed"] % 97) * 1e-3
            v = level + effect.get(sc["controller"], 0.0)
            out.append(_outcome(iae=v, chattering=v, ss_iae=v))
        return out

    return run


def test_rows_compare_each_twin_with_its_base() -> None:
    r = core.run_study(CFG, _runner({"absmc": -0.02, "abfsmc": 0.53, "bfsmc": 0.5}))
    rows = {(x.experiment, x.pair, x.metric): x.stats for x in r.adaptive_rows}
    assert len(rows) == 2 * 2 * len(r.metrics)
    s = rows[("circle", ("bsmc", "absmc"), "iae")]
    assert s.mean_diff == pytest.approx(-0.02) and s.verdict == "ABSMC better"
    s = rows[("circle", ("bfsmc", "abfsmc"), "iae")]
    assert s.mean_diff == pytest.approx(0.03) and s.verdict == "BFSMC better"
    # the main rows are BSMC vs BFSMC as before, unchanged by the twins
    plain = core.run_study(core.StudyConfig(**{**CFG.__dict__, "adaptive": False}),
                           _runner({"bfsmc": 0.5}))
    assert [x.stats for x in r.rows] == [x.stats for x in plain.rows]
    assert plain.adaptive_rows == []
    doc = r.summary()
    assert doc["adaptive"] is True
    assert {tuple(c["pair"]) for c in doc["adaptive_comparisons"]} == set(core.ADAPTIVE_PAIRS)


def test_cli_study_adaptive_on_the_batch_engine(tmp_path: Path,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "s"
    code = main(["study", "circle", "--quick", "--adaptive", "--no-pareto",
                 "--no-discretisation", "--set", "duration=1", "--set",
                 "gains.absmc.gamma_v=20", "--out", str(out), "--workers", "1",
                 "--engine", "batch", "--quiet"])
    assert code == 0
    printed = capsys.readouterr().out
    assert "bsmc->absmc" in printed and "bfsmc->abfsmc" in printed
    text = (out / "report.md").read_text()
    assert "## Adaptive against fixed gains (issue 17)" in text
    assert "| circle | bfsmc -> abfsmc | iae [m s] |" in text
    doc = json.loads((out / "study.json").read_text())
    assert doc["runs"] == 4 * 6
    csv = (out / "runs.csv").read_text().splitlines()
    assert sum("/absmc" in line for line in csv) == 6


def test_the_law_comes_from_the_scenario_and_set() -> None:
    cfg = core.StudyConfig(**{**CFG.__dict__, "overrides": ("gains.absmc.gamma_v=20",)})
    tasks = [t for t in core.plan_study(cfg).tasks if t.tag[3] == "absmc"]
    assert tasks and all(t.scenario["gains"]["absmc"]["gamma_v"] == 20.0 for t in tasks)
