"""The scenario search path: ``--scenarios DIR`` (repeatable) puts a user's folders of scenario
files before the shipped ones, on every command that takes a scenario name; ``list`` shows them;
a folder that does not exist is one line naming it, exit 2, nothing written."""

from __future__ import annotations

import contextlib
import io
from pathlib import Path

import pytest

from twmr_mj import cli, scenario

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "turtlebot3"


def _cli(argv: list[str]) -> tuple[int, str, str]:
    err, out = io.StringIO(), io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out):
        code = cli.main(argv)
    return code, out.getvalue(), err.getvalue()


def _scenario(folder: Path, name: str, description: str, extra: str = "") -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"{name}.toml"
    path.write_text(f'name = "{name}"\ndescription = "{description}"\ntrajectory = "circle"\n'
                    f"duration = 0.05\n{extra}", encoding="utf-8")
    return path


@pytest.fixture
def folders(tmp_path: Path) -> tuple[Path, Path]:
    first, second = tmp_path / "first", tmp_path / "second"
    _scenario(first, "mine", "first's mine")
    _scenario(first, "circle", "first's circle")  # shadows the shipped circle
    _scenario(second, "mine", "second's mine")
    _scenario(second, "only_second", "second only")
    return first, second


def test_user_folders_come_first_in_their_order(folders: tuple[Path, Path]) -> None:
    first, second = folders
    search = [first, second]
    assert scenario.load("mine", search=search).description == "first's mine"
    assert scenario.load("mine", search=[second, first]).description == "second's mine"
    assert scenario.load("only_second", search=search).source == str(second / "only_second.toml")
    assert scenario.load("circle", search=search).description == "first's circle"
    assert scenario.load("spiral", search=search).source == str(scenario.SCENARIO_DIR /
                                                                "spiral.toml")
    assert scenario.load("circle").description != "first's circle"  # no search path: shipped
    names = scenario.list_scenarios(search)
    assert {"mine", "only_second", "circle", "spiral"} <= set(names)
    assert names == sorted(set(names))


def test_unknown_name_lists_the_search_path_names(folders: tuple[Path, Path]) -> None:
    with pytest.raises(scenario.ScenarioError, match="only_second"):
        scenario.load("nothing_like_it", search=list(folders))


def test_cli_runs_a_user_scenario_by_name(folders: tuple[Path, Path]) -> None:
    first, second = folders
    code, out, err = _cli(["scenario", "only_second", "--scenarios", str(first),
                           "--scenarios", str(second)])
    assert code == 0, err
    assert str(second / "only_second.toml") in out
    code, out, err = _cli(["compare", "mine", "--scenarios", str(second)])
    assert code == 0, err
    assert out.startswith("mine:")


def test_list_shows_each_folder_and_what_is_shadowed(folders: tuple[Path, Path]) -> None:
    first, second = folders
    code, out, err = _cli(["list", "--scenarios", str(first), "--scenarios", str(second)])
    assert code == 0, err
    lines = out.splitlines()
    heads = [i for i, line in enumerate(lines) if line.startswith("# ")]
    assert [lines[i] for i in heads] == [f"# {first}", f"# {second}",
                                         f"# {scenario.SCENARIO_DIR} (shipped)"]
    section = {lines[i][2:].removesuffix(" (shipped)"): lines[i + 1:j]
               for i, j in zip(heads, [*heads[1:], len(lines)], strict=True)}
    assert [ln.split()[0] for ln in section[str(first)]] == ["circle", "mine"]
    assert any(ln.startswith("mine") and f"shadowed by {first / 'mine.toml'}" in ln
               for ln in section[str(second)])
    shipped = section[str(scenario.SCENARIO_DIR)]
    assert any(ln.startswith("circle") and "shadowed" in ln for ln in shipped)
    assert any(ln.startswith("spiral") and "shadowed" not in ln for ln in shipped)


def test_list_reports_a_broken_user_file_and_exits_2(tmp_path: Path) -> None:
    _scenario(tmp_path, "good", "fine")
    (tmp_path / "bad.toml").write_text('trajectory = "hexagon"\n')
    code, out, _ = _cli(["list", "--scenarios", str(tmp_path)])
    assert code == 2
    bad = [ln for ln in out.splitlines() if ln.startswith("bad")]
    assert len(bad) == 1 and "does not load" in bad[0] and "trajectory" in bad[0]
    assert any(ln.startswith("good") for ln in out.splitlines())


def test_list_without_search_path_is_unchanged() -> None:
    code, out, _ = _cli(["list"])
    assert code == 0
    header, *rows = out.splitlines()
    assert header.split() == ["scenario", "trajectory", "duration", "description"]
    assert [ln.split()[0] for ln in rows] == scenario.list_scenarios()
    assert not any(ln.startswith("#") for ln in out.splitlines())


@pytest.mark.parametrize("argv", [
    ["scenario", "circle", "--plot", "{out}"],
    ["compare", "circle"],
    ["list"],
    ["tune", "circle", "--controller", "bsmc", "--particles", "2", "--iterations", "1",
     "--out", "{out}/g.toml"],
    ["sweep", "circle", "-n", "1", "--plot", "{out}/s.png"],
], ids=lambda a: a[0])
def test_missing_search_folder_is_one_line_exit_2(argv: list[str], tmp_path: Path) -> None:
    out_dir = tmp_path / "out"
    missing = tmp_path / "no_such_folder"
    args = [a.replace("{out}", str(out_dir)) for a in argv]
    code, out, err = _cli([*args, "--scenarios", str(missing)])
    assert code == 2, err
    assert out == "" and len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert str(missing) in err and "no such folder" in err
    assert not out_dir.exists()


def test_a_file_is_not_a_search_folder(tmp_path: Path) -> None:
    f = tmp_path / "file.toml"
    f.write_text("")
    code, _, err = _cli(["scenario", "circle", "--scenarios", str(f)])
    assert code == 2 and "not a folder" in err and str(f) in err


def test_user_scenario_gains_file_and_robot_are_relative_to_it(tmp_path: Path) -> None:
    (tmp_path / "gains").mkdir()
    (tmp_path / "gains" / "g.toml").write_text("[gains.bsmc]\nk_v = 7.5\n")
    _scenario(tmp_path, "rel", "relative paths",
              'controller = "bsmc"\nrobot = "../robot/r.toml"\n'
              '[gains_file]\nbsmc = "gains/g.toml"\n')
    (tmp_path.parent / "robot").mkdir(exist_ok=True)
    robot_text = (ROOT / "models" / "twmr.toml").read_text().replace("radius = 0.075",
                                                                     "radius = 0.08")
    (tmp_path.parent / "robot" / "r.toml").write_text(robot_text)
    sc = scenario.load("rel", search=[tmp_path])
    assert sc.gains["bsmc"]["k_v"] == 7.5
    assert sc.nominal_params().R == 0.08


def test_shipped_example_folder_runs_on_the_burger() -> None:
    sc = scenario.load("turtlebot3_circle", ["duration=1"], search=[EXAMPLE])
    assert sc.robot_name == "turtlebot3_burger" and sc.physics_dt == 0.0002
    code, out, err = _cli(["scenario", "turtlebot3_circle", "--duration", "1",
                           "--scenarios", str(EXAMPLE)])
    assert code == 0, err
    assert "robot turtlebot3_burger" in out
