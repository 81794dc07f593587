"""The in-process CLI runner of the tests (tests/cli_runner.py) gives what a child process
gives: the same exit code, stdout and stderr, output written from C at the file descriptors
included, and it leaves this process's folder, environment and streams as they were."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
from cli_runner import run_cli

ROOT = Path(__file__).resolve().parents[1]


def _child(args: list[str], cwd: Path) -> subprocess.CompletedProcess[str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(ROOT), env.get("PYTHONPATH", "")) if p)
    return subprocess.run([sys.executable, "-m", "twmr_mj.cli", *args], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=120, check=False)


@pytest.mark.parametrize("args", [
    ["scenario", "nope"],                                    # a user error: one line, 2
    ["scenario", "circle", "--duration", "abc"],             # argparse's usage error, 2
    ["scenario", "circle", "--duration", "0.05", "--json"],  # a run: JSON on stdout, 0
    ["list"],
    [],                                                      # bare: the help on stderr, 2
])
def test_same_as_a_child_process(args: list[str], tmp_path: Path) -> None:
    here = run_cli(args, cwd=tmp_path)
    child = _child(args, tmp_path)
    assert (here.returncode, here.stdout, here.stderr) == (
        child.returncode, child.stdout, child.stderr)


def test_output_from_c_is_captured_and_everything_is_put_back(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from twmr_mj import cli

    seen = {}

    def fake_main(argv: list[str]) -> int:
        seen["cwd"], seen["env"] = Path.cwd(), os.environ.get("TWMR_TEST_RUNNER")
        print("from python")
        os.write(1, b"from C\n")  # what a library writes below sys.stdout
        os.write(2, b"a warning from C\n")
        print("to stderr", file=sys.stderr)
        return 7

    monkeypatch.setattr(cli, "main", fake_main)
    cwd, env, stdout = Path.cwd(), dict(os.environ), sys.stdout
    got = run_cli(["x"], cwd=tmp_path, env={**os.environ, "TWMR_TEST_RUNNER": "1"})
    assert got.returncode == 7
    # (in either order: a child's stdout into a pipe is block-buffered too)
    assert sorted(got.stdout.splitlines()) == ["from C", "from python"]
    assert sorted(got.stderr.splitlines()) == ["a warning from C", "to stderr"]
    assert seen == {"cwd": tmp_path, "env": "1"}
    assert (Path.cwd(), dict(os.environ), sys.stdout) == (cwd, env, stdout)


def test_an_exception_that_escapes_main_is_raised_here(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A child would print its traceback (the tests assert there is none); here it fails the
    test where it is raised, and the streams are put back."""
    from twmr_mj import cli

    def broken(argv: list[str]) -> int:
        raise RuntimeError("a bug")

    monkeypatch.setattr(cli, "main", broken)
    stdout, cwd = sys.stdout, Path.cwd()
    with pytest.raises(RuntimeError, match="a bug"):
        run_cli(["x"], cwd=tmp_path)
    assert (sys.stdout, Path.cwd()) == (stdout, cwd)
