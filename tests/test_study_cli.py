"""`twmr-mj study` end to end (short runs) and its bad-input cases."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from twmr_mj.cli import main
from twmr_mj.study import stats

KEYS = {"experiment", "protocol", "metric", "mean_diff", "ci95", "n", "verdict", "failures"}


def test_study_end_to_end_json_and_report(tmp_path: Path,
                                          capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "s"
    code = main(["study", "circle", "square", "--quick", "--offsets", "2", "--seeds", "2",
                 "--set", "duration=2", "--out", str(out), "--json", "--workers", "2",
                 "--protocol", "both", "--seed", "4"])
    assert code == 0
    doc = json.loads(capsys.readouterr().out)
    comps = doc["comparisons"]
    assert {c["experiment"] for c in comps} == {"circle", "square"}
    assert {c["protocol"] for c in comps} == {"shared", "thesis"}
    for c in comps:
        assert KEYS <= set(c)
        assert c["n"] + c["failures"]["nonfinite"] <= 6 and c["failures"]["draws"] == 6
        if c["ci95"][0] is not None:
            assert c["ci95"][0] <= c["mean_diff"] <= c["ci95"][1]
        assert c["verdict"] in ("BFSMC better", "BSMC better", "no difference", "both fail",
                                "too few pairs") or "fails (" in c["verdict"]
        # and it is the verdict of this row's interval and failures (not merely a verdict)
        lo, hi = (math.nan if b is None else b for b in c["ci95"])
        f = c["failures"]
        assert c["verdict"] == stats.verdict((lo, hi), f["bsmc"], f["bfsmc"], f["draws"]), c
    assert {"iae", "chattering"} <= {c["metric"] for c in comps}
    assert doc["design"] == {"offsets": 3, "seeds": 2, "draws": 6} and doc["seed"] == 4
    # 2 experiments x 2 protocols x 6 draws x 2 controllers + Pareto 2 x 3 x 2 x 2 + dt 2 x 3 x 2
    assert doc["runs"] == 48 + 24 + 12
    for name in ("report.md", "study.json", "runs.csv", "forest.png", "pareto_circle.png",
                 "pareto_square.png"):
        assert (out / name).is_file(), name
    text = (out / "report.md").read_text()
    assert "## Verdicts: shared outer loop" in text and "## Verdicts: thesis protocol" in text
    assert "## Discretisation" in text and "What holds of the thesis" in text
    assert json.loads((out / "study.json").read_text())["comparisons"] == comps
    # the folder exists now: refused without --force (exit 2, one line)
    code = main(["study", "circle", "--quick", "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and "--force" in err


@pytest.mark.parametrize(("args", "needle"), [
    (["nope"], "unknown experiment nope"),
    (["circle", "nope", "other"], "unknown experiments nope, other"),
    (["circle", "--offsets", "1"], "--offsets 1"),
    (["circle", "--seeds", "1"], "--seeds 1"),
    (["circle", "--confidence", "1"], "--confidence"),
    (["circle", "--confidence", "0"], "--confidence"),
    (["circle", "--confidence", "-0.5"], "--confidence"),
    (["circle", "--workers", "0"], "--workers 0"),
    (["circle", "--set", "duration=-1"], "duration"),
    (["circle", "--engine", "warp"], "--engine"),
    (["circle", "--scheduler", "nonsense"], "--scheduler nonsense"),
    (["circle", "--scheduler", "tcp://127.0.0.1:1"], "cannot reach"),
])
def test_bad_input_one_line_exit_2_nothing_written(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], args: list[str],
        needle: str) -> None:
    out = tmp_path / "s"
    code = main(["study", *args, "--quick", "--out", str(out)]) if "--engine" not in args \
        else _argparse_code(["study", *args, "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 2
    assert err.count("\n") == 1, err
    assert needle in err
    assert not out.exists()


def _argparse_code(argv: list[str]) -> int:
    with pytest.raises(SystemExit) as exc:
        main(argv)
    return int(exc.value.code or 0)


def test_batch_engine_gives_the_pool_outcomes() -> None:
    from twmr_mj.study import core, runner

    plan = core.plan_study(core.StudyConfig(("circle",), ("shared",), 2, 2, quick=True,
                                            overrides=("duration=1",), pareto=False,
                                            discretisation=False))
    with runner.PoolRunner(2, engine="batch", quiet=True) as run:
        got = run(plan.tasks)
    ref = runner.serial_runner(plan.tasks)
    assert [o.tag for o in got] == [t.tag for t in plan.tasks]
    for a, b in zip(got, ref, strict=True):
        assert a.completed == b.completed
        assert a.metrics == pytest.approx(b.metrics, rel=1e-9, abs=1e-12, nan_ok=True)


def test_study_without_pareto_and_discretisation(tmp_path: Path,
                                                 capsys: pytest.CaptureFixture[str]) -> None:
    code = main(["study", "circle", "--quick", "--set", "duration=1", "--out",
                 str(tmp_path / "s"), "--json", "--no-pareto", "--no-discretisation",
                 "--engine", "pool", "--workers", "1"])
    doc = json.loads(capsys.readouterr().out)
    assert code == 0 and doc["runs"] == 12 and doc["pareto"] == [] == doc["discretisation"]


def test_retune_then_evaluate_with_the_retuned_gains(tmp_path: Path,
                                                     capsys: pytest.CaptureFixture[str]) -> None:
    """`study --retune` runs the tuning protocol (tiny budget with --quick) into OUT/tuned/ and
    the evaluation's scenarios carry exactly those gains: one backstepping table for both."""
    import tomllib

    out = tmp_path / "s"
    code = main(["study", "circle", "--quick", "--retune", "--set", "duration=0.5", "--out",
                 str(out), "--json", "--no-pareto", "--no-discretisation", "--workers", "2"])
    assert code == 0
    json.loads(capsys.readouterr().out)
    tuned = {c: tomllib.loads((out / "tuned" / f"circle_{c}.toml").read_text())["gains"]
             for c in ("bsmc", "bfsmc", "outer")}
    assert tuned["bsmc"]["backstepping"] == tuned["bfsmc"]["backstepping"] == \
        tuned["outer"]["backstepping"]
    assert "retuned in this study" in (out / "report.md").read_text()
    import csv

    with (out / "runs.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert rows and {r["tag"].split("/")[-1] for r in rows} == {"bsmc", "bfsmc"}
