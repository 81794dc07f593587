"""``--plot [DIR]`` beside the scenario positional (issue 14): a scenario name right after a
bare ``--plot`` is the scenario, not the folder; ``--plot DIR`` after the scenario still names
the folder; ``--plot-dir DIR`` names it with no such reading; a missing scenario is one line,
exit 2."""

from __future__ import annotations

from pathlib import Path

import pytest

from twmr_mj import cli

SHORT = ["--duration", "0.2"]


def _pngs(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.glob("*.png"))


@pytest.fixture(autouse=True)
def _in_tmp(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)


def test_a_scenario_after_a_bare_plot_is_the_scenario(tmp_path: Path,
                                                      capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(["scenario", "--plot", "circle", *SHORT]) == 0
    assert capsys.readouterr().out.startswith("scenario circle ")
    assert "circle_bfsmc_xy.png" in _pngs(tmp_path / "out" / "scenario")
    assert not (tmp_path / "circle").exists()


def test_plot_dir_after_the_scenario_still_names_the_folder(tmp_path: Path) -> None:
    assert cli.main(["scenario", "circle", "--plot", "figs", *SHORT]) == 0
    assert "circle_bfsmc_xy.png" in _pngs(tmp_path / "figs")
    assert not (tmp_path / "out").exists()


def test_plot_dir_option_names_the_folder(tmp_path: Path) -> None:
    assert cli.main(["scenario", "--plot-dir", "figs", "circle", *SHORT]) == 0
    assert "circle_bfsmc_pose.png" in _pngs(tmp_path / "figs")


def test_a_folder_named_like_a_scenario_gets_a_note(tmp_path: Path,
                                                    capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(["scenario", "circle", "--plot", "spiral", *SHORT]) == 0
    assert "note: --plot spiral: the figures go into the folder spiral/" in capsys.readouterr().err
    assert _pngs(tmp_path / "spiral")


@pytest.mark.parametrize("argv, message", [
    (["scenario"], "no scenario given: twmr-mj scenario SCENARIO"),
    (["scenario", "--plot"], "no scenario given: twmr-mj scenario SCENARIO"),
    (["compare", "--plot", "existing"], "no scenario given (--plot took existing as its folder)"),
    (["scenario", "circle", "--plot", "a", "--plot-dir", "b"], "give the folder once"),
])
def test_no_scenario_or_two_folders_is_one_line(tmp_path: Path, argv: list[str], message: str,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / "existing").mkdir()
    assert cli.main([*argv, *SHORT]) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert not (tmp_path / "out").exists() and not (tmp_path / "a").exists()


def test_compare_takes_its_scenario_back_from_plot(tmp_path: Path) -> None:
    assert cli.main(["compare", "--plot", "circle", *SHORT]) == 0
    assert "circle_compare_xy.png" in _pngs(tmp_path / "out" / "compare")


def test_help_says_how_plot_reads_what_follows(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit):
        cli.main(["scenario", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "a scenario written right after a bare --plot is the scenario, not DIR" in text
    assert "--plot-dir DIR" in text
