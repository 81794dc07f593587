"""A CLI that explains itself (issue 14): --version, bare usage, descriptions, the list's
header and columns, "did you mean", messages in the user's words, output that says what its
numbers are (the initial offset, the counts, eq 5.3's sign, the reproduce notes)."""

from __future__ import annotations

import argparse
import contextlib
import io
import math
import re
from importlib import metadata
from pathlib import Path
from types import SimpleNamespace

import pytest

from twmr_mj import cli, names, reproduce


def _cli(argv: list[str]) -> tuple[int, str, str]:
    err, out = io.StringIO(), io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out):
        try:
            code = cli.main(argv)
        except SystemExit as exc:  # argparse's own exits (--version, --help, bad flags)
            code = int(exc.code or 0)
    return code, out.getvalue(), err.getvalue()


def _one_line_error(code: int, out: str, err: str) -> str:
    assert code == 2 and out == "" and "Traceback" not in err
    assert len(err.strip().splitlines()) == 1, err
    return err.strip()


# --- the parser ------------------------------------------------------------------------------


def test_version_is_the_installed_distributions() -> None:
    code, out, _ = _cli(["--version"])
    assert code == 0
    assert out == f"twmr-mj {metadata.version('twmr-mj')}\n"


def test_bare_command_prints_the_usage_and_every_command() -> None:
    code, out, err = _cli([])
    assert code == 2 and out == ""
    assert err.startswith("usage: twmr-mj")
    from twmr_mj.commands import COMMANDS

    for name in COMMANDS:
        shown = "list" if name == "listing" else name
        assert re.search(rf"^\s+{shown}\b", err, re.M), shown


def _subparsers() -> dict[str, argparse.ArgumentParser]:
    parser = cli.build_parser()
    action = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return dict(action.choices)


@pytest.mark.parametrize("command", sorted(_subparsers()))
def test_every_command_has_a_description_paragraph(command: str) -> None:
    """`twmr-mj COMMAND --help` opens with a paragraph of its own, longer than the one-line
    help of the command list."""
    sub = _subparsers()[command]
    assert sub.description is not None and len(sub.description.split()) >= 25
    code, out, _ = _cli([command, "--help"])
    assert code == 0 and sub.description.split()[0] in out


# --- list ------------------------------------------------------------------------------------


def test_list_has_a_header_and_a_long_name_widens_its_column(tmp_path: Path) -> None:
    long = "a_user_scenario_with_a_name_longer_than_any_shipped"
    (tmp_path / f"{long}.toml").write_text(
        f'name = "{long}"\ndescription = "mine"\ntrajectory = "spiral"\nduration = 2\n')
    code, out, _ = _cli(["list", "--scenarios", str(tmp_path)])
    assert code == 0
    lines = [ln for ln in out.splitlines() if not ln.startswith("#")]
    assert lines[0].split() == ["scenario", "trajectory", "duration", "description"]
    # the trajectory column starts at one offset on every row, past the longest name
    starts = {ln.index(ln.split()[1], len(ln.split()[0])) for ln in lines}
    assert len(starts) == 1 and starts.pop() >= len(long) + 2
    mine = next(ln for ln in lines if ln.startswith(long))
    assert mine.split()[1:4] == ["spiral", "2", "s"]


def test_list_controllers_and_robots_have_headers() -> None:
    code, out, _ = _cli(["list", "--controllers"])
    assert code == 0 and out.splitlines()[0].split() == ["controller", "kind"]
    code, out, _ = _cli(["list", "--robots"])
    assert code == 0 and out.splitlines()[0].split()[:2] == ["robot", "mass"]


# --- did you mean ----------------------------------------------------------------------------


def test_suggest_close_spelling_and_controller_words() -> None:
    assert names.suggest("circel", ["circle", "spiral"]) == "circle"
    assert names.suggest("hexagon", ["circle", "spiral"]) is None
    assert names.suggest("fuzzy", ["bsmc", "bfsmc", "pi"], names.CONTROLLER_WORDS) == "bfsmc"
    assert names.suggest("SMC", ["bsmc", "bfsmc", "pi"], names.CONTROLLER_WORDS) == "bsmc"
    assert names.did_you_mean("hexagon", ["circle"]) == ""
    assert names.did_you_mean("circel", ["circle"]) == " (did you mean 'circle'?)"


@pytest.mark.parametrize(("argv", "hint"), [
    (["scenario", "circel"], "did you mean 'circle'?"),
    (["scenario", "circle", "--controller", "fuzzy"], "did you mean 'bfsmc'?"),
    (["tune", "circle", "--controller", "fuzzy"], "did you mean 'bfsmc'?"),
    (["sweep", "circle", "--controllers", "bsmc,fuzzy"], "did you mean 'bfsmc'?"),
    (["scenario", "circle", "--set", "gains.bfmsc.k_v=3"], "did you mean 'gains.bfsmc'?"),
    (["scenario", "circle", "--set", "sensors.pose_rat=3"], "did you mean 'sensors.pose_rate'?"),
    (["scenario", "circle", "--robot", "turtlebot"], "did you mean 'turtlebot3_burger'?"),
    (["study", "circel"], "did you mean 'circle'?"),
    (["validate", "--param", "gear_ration=2"], "did you mean 'gear_ratio'?"),
])
def test_a_misspelled_name_gets_a_suggestion(argv: list[str], hint: str) -> None:
    line = _one_line_error(*_cli(argv))
    assert hint in line


def test_fuzzy_says_which_controller_is_the_fuzzy_one() -> None:
    line = _one_line_error(*_cli(["scenario", "circle", "--controller", "fuzzy"]))
    assert "bfsmc is the fuzzy sliding-mode controller" in line


# --- messages in the user's words --------------------------------------------------------------


def test_a_bad_flag_value_names_the_flag_not_set() -> None:
    line = _one_line_error(*_cli(["scenario", "circle", "--duration", "-1"]))
    assert "(with --duration -1)" in line and "--set" not in line
    line = _one_line_error(*_cli(["scenario", "circle", "--duration", "-1", "--set", "seed=2"]))
    assert "(with --set and --duration -1)" in line


def test_gains_of_a_controller_that_does_not_run_are_refused() -> None:
    line = _one_line_error(*_cli(["scenario", "circle", "--controller", "pi",
                                  "--set", "gains.bsmc.k_v=3"]))
    assert line.startswith("twmr-mj: error: --set gains.bsmc.k_v=3: ")
    assert "controller pi" in line and "gains.pi" in line and "--controller bsmc" in line


def test_gains_of_the_controller_that_runs_and_of_the_outer_loop_are_taken() -> None:
    from twmr_mj.commands.common import check_gain_sets, load_scenario

    args = SimpleNamespace(scenario="circle", set=["gains.bsmc.k_v=3",
                                                   "gains.backstepping.k1=2"],
                           controller="bsmc", duration=None, seed=None, robot=None,
                           scenario_dirs=[])
    sc = load_scenario(args)  # type: ignore[arg-type]
    assert sc.gains["bsmc"]["k_v"] == 3 and sc.gains["backstepping"]["k1"] == 2
    check_gain_sets(["gains.bsmc.k_v=3", "gains.pi.k_p=1"], ["bsmc", "bfsmc", "pi"])


def test_validate_param_error_names_the_flag_not_the_class() -> None:
    line = _one_line_error(*_cli(["validate", "--param", "m=-5"]))
    assert "--param m" in line and "expected > 0" in line
    assert "RobotParams" not in line


def test_plant_change_error_names_the_key_not_the_class() -> None:
    line = _one_line_error(*_cli(["scenario", "circle", "--set", "plant_change.d=0.9"]))
    assert "key 'plant_change': plant_change.d = 0.9: expected 0 < d < caster_x" in line
    assert "RobotParams" not in line


# --- output that explains itself -------------------------------------------------------------


@pytest.fixture(scope="module")
def short_run() -> object:
    from twmr_mj import loop, scenario

    return loop.run(scenario.load("circle", ["duration=0.05", "controller=\"bsmc\""]),
                    raise_on_stop=False)


def test_metrics_print_the_initial_offset_and_say_max_error_is_it(short_run: object) -> None:
    from twmr_mj.commands.common import format_metrics

    text = format_metrics(short_run)  # type: ignore[arg-type]
    x, y, th = short_run.scenario.initial_offset  # type: ignore[attr-defined]
    assert f"initial offset x {x:g} m, y {y:g} m, theta {th:g} rad" in text
    assert f"{math.hypot(x, y):.4g} m" in text
    line = next(ln for ln in text.splitlines() if "max error [m]" in ln)
    assert "(the initial offset" in line  # 0.05 s: the error has not grown past e(0)


def test_max_error_beyond_the_offset_has_no_offset_note(short_run: object) -> None:
    import dataclasses

    from twmr_mj.commands.common import format_metrics

    grown = dataclasses.replace(short_run,  # type: ignore[type-var]
                                metrics={**short_run.metrics,  # type: ignore[attr-defined]
                                         "max_error": 0.5})
    line = next(ln for ln in format_metrics(grown).splitlines() if "max error [m]" in ln)
    assert "initial offset" not in line


def test_counts_have_a_legend(short_run: object) -> None:
    from twmr_mj.commands.common import format_metrics

    text = format_metrics(short_run)  # type: ignore[arg-type]
    legend = text[text.index("legend:"):]
    for words in ("EKF updates / rejected = pose measurements fused / refused",
                  "prediction-only = control steps without a new measurement",
                  "saturated = control steps", "50 control steps of 1 ms"):
        assert words in " ".join(legend.split()), words


def _fake(controller: str, iae: float) -> SimpleNamespace:
    sc = SimpleNamespace(name="circle", estimator="ekf", plant="voltage", duration=30.0,
                         seed=0, initial_offset=(-0.1, 0.1, 0.2))
    return SimpleNamespace(scenario=sc, completed=True, metrics={
        "itae": 2 * iae, "iae": iae, "ise": iae / 10, "saturation_time": 0.0})


def test_compare_states_the_sign_of_eq_5_3_and_prints_by_it(capsys: pytest.CaptureFixture[str]
                                                            ) -> None:
    """BFSMC's IAE half of BSMC's: the row says +50, and the footnote says positive is BFSMC
    lower (better)."""
    from twmr_mj.commands import compare

    results = {"bsmc": _fake("bsmc", 0.2), "bfsmc": _fake("bfsmc", 0.1)}
    imp = [reproduce.improvement(results["bsmc"].metrics[k], results["bfsmc"].metrics[k])
           for k in ("itae", "iae", "ise")]
    compare._print_table(results, imp, None)  # type: ignore[arg-type]
    out = capsys.readouterr().out
    row = next(ln for ln in out.splitlines() if ln.startswith("improvement %"))
    assert [float(v) for v in row.split()[3:]] == [50.0, 50.0, 50.0]
    note = next(ln for ln in out.splitlines() if ln.startswith("* "))
    assert "(BSMC - BFSMC) / BSMC" in note and "> 0 BFSMC lower (better)" in note
    assert "< 0 BFSMC worse" in note
    assert "initial offset x -0.1 m, y 0.1 m" in out and "IAE [m s]" in out


def test_reproduce_notes_say_what_each_row_is() -> None:
    assert "Table 5.1: one Simulink run" in reproduce.thesis_note("Table 5.1")
    note = reproduce.study_note(80, 85, {"saturated": 3, "stopped": 2})
    assert note.startswith("mean over the 80 of 85 draws where neither failed")
    assert "2 stopped early" in note and "3 saturated > half the run" in note
    assert "no run failed" in reproduce.study_note(85, 85, {})
    assert "not ranked" in reproduce.study_note(0, 85, {"saturated": 85})
    assert "completed" in reproduce.analytic_note("")
    assert reproduce.analytic_note("", 4.0).startswith("one run of 4 s from the scenario's start")
    assert reproduce.analytic_note("").startswith("one run from the scenario's start")
    assert "no motor or supply limit" in reproduce.analytic_note("")
    assert "stopped: run stopped at t = 3 s / x" in reproduce.analytic_note(
        "run stopped at t = 3 s | x")


def test_study_table_states_its_sign_and_the_numbers_follow_it(tmp_path: Path) -> None:
    """The study's mean diff is BFSMC - BSMC (the opposite of eq 5.3): the printed line says
    so, and the printed number is the BFSMC mean minus the BSMC mean of study.json."""
    import json

    from twmr_mj.commands.study import STUDY_SIGN

    out = tmp_path / "s"
    code, text, err = _cli(["study", "circle", "--quick", "--no-pareto", "--no-discretisation",
                            "--out", str(out), "--workers", "1"])
    assert code == 0, err
    assert text.splitlines()[-1] == STUDY_SIGN
    assert "BFSMC - BSMC" in STUDY_SIGN and "below 0: BFSMC's index is lower" in STUDY_SIGN
    row = next(ln for ln in text.splitlines() if ln.split()[2:3] == ["iae"])
    comp = next(c for c in json.loads((out / "study.json").read_text())["comparisons"]
                if c["metric"] == "iae")
    assert float(row.split()[3]) == pytest.approx(comp["mean_bfsmc"] - comp["mean_bsmc"],
                                                  rel=1e-3, abs=1e-12)
