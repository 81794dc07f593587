"""Default outputs (issue 14): a command that is given no place writes into its own folder
``out/COMMAND/``, names it in its output, and puts nothing else in the working folder."""

from __future__ import annotations

import contextlib
import io
from pathlib import Path

import pytest

from twmr_mj import cli
from twmr_mj.commands.common import OUT_ROOT, default_out, output_dir


def _cli(argv: list[str]) -> tuple[int, str, str]:
    err, out = io.StringIO(), io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out):
        code = cli.main(argv)
    return code, out.getvalue(), err.getvalue()


def _files(root: Path) -> set[str]:
    return {p.relative_to(root).as_posix() for p in root.rglob("*") if p.is_file()}


def test_the_default_folder_is_out_command() -> None:
    assert OUT_ROOT == Path("out")  # git-ignored in the checkout (.gitignore: out/)
    assert default_out("sweep") == Path("out/sweep")
    assert output_dir(None, "study", "--out") == Path("out/study")
    gitignore = (Path(__file__).resolve().parents[1] / ".gitignore").read_text().split()
    assert "out/" in gitignore


def test_scenario_plot_without_a_folder_goes_to_out_scenario(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    code, _, err = _cli(["scenario", "circle", "--duration", "0.05", "--controller", "bsmc",
                         "--plot"])
    assert code == 0, err
    files = _files(tmp_path)
    assert files and all(f.startswith("out/scenario/circle_bsmc_") for f in files), files
    assert "writing into out/scenario/ (the default output folder" in err


def test_sweep_and_tune_default_into_their_folders(tmp_path: Path,
                                                   monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    code, _, err = _cli(["sweep", "circle", "-n", "1", "--duration", "0.05", "--workers", "1",
                         "--controllers", "bsmc"])
    assert code == 0, err
    assert _files(tmp_path) == {"out/sweep/circle_sweep.png"}
    assert "writing into out/sweep/" in err
    code, _, err = _cli(["tune", "circle", "--controller", "bsmc", "--particles", "2",
                         "--iterations", "1", "--duration", "0.05", "--workers", "1"])
    assert code == 0, err
    tuned = {f for f in _files(tmp_path) if not f.startswith("out/sweep/")}
    assert tuned and all(f.startswith(("out/tune/circle_bsmc", "out/tune/.circle_bsmc"))
                         for f in tuned), tuned
    assert "out/tune/circle_bsmc.toml" in tuned and "writing into out/tune/" in err


@pytest.mark.parametrize(("argv", "made"), [
    (["reproduce", "--quick"], "out/reproduce/report.md"),
    (["study", "--quick"], "out/study/x"),
])
def test_existing_default_output_is_named_and_kept(argv: list[str], made: str, tmp_path: Path,
                                                   monkeypatch: pytest.MonkeyPatch) -> None:
    """reproduce and study default to out/reproduce and out/study: an earlier output there is
    refused (exit 2) by its path, before any run."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / made).parent.mkdir(parents=True)
    (tmp_path / made).write_text("earlier")
    code, out, err = _cli(argv)
    assert code == 2 and out == ""
    assert f"--out {Path(made).parent}: " in err and "--force" in err
    assert _files(tmp_path) == {made}


def test_a_default_folder_that_cannot_be_made_is_one_line(tmp_path: Path,
                                                          monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    (tmp_path / "out").write_text("a file where the folder would go")
    code, out, err = _cli(["scenario", "circle", "--duration", "0.05", "--plot"])
    assert code == 2 and out == "" and len(err.strip().splitlines()) == 1
    assert "default output folder out/scenario cannot be made" in err
    assert _files(tmp_path) == {"out"}
