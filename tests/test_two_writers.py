"""Two processes, one recording path (issue 15, item 4): the first claims ``<name>.partial``
(an exclusive ``flock``), the second refuses in one line before it runs and leaves the first's
bytes alone; a ``.partial`` whose writer died is not locked and gets the usual "cut off" line.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from twmr_mj import cli
from twmr_mj.recorders import paths

HOLDER = """
import sys, time
from pathlib import Path
from twmr_mj.recorders.paths import claim
f = claim(Path(sys.argv[1]), "holder")
f.write(b"the winner's bytes")
f.flush()
print("ready", flush=True)
time.sleep(60)
"""


@pytest.fixture(params=[(".rrd", "--save"), (".mcap", "--record")], ids=["save", "record"])
def holder(tmp_path: Path, request: pytest.FixtureRequest):  # type: ignore[no-untyped-def]
    """A child process that holds the claim on run.rrd.partial or run.mcap.partial (killed in
    finally); yields (target, partial, child, flag)."""
    suffix, flag = request.param
    target = tmp_path / f"run{suffix}"
    part = paths.partial_path(target)
    child = subprocess.Popen([sys.executable, "-c", HOLDER, str(part)], stdout=subprocess.PIPE,
                             text=True, start_new_session=True)
    try:
        assert child.stdout is not None
        assert child.stdout.readline().strip() == "ready"  # waits for the lock, not a sleep
        yield target, part, child, flag
    finally:
        if child.poll() is None:
            os.killpg(child.pid, signal.SIGKILL)
        child.wait(timeout=10)


def test_a_second_writer_refuses_and_leaves_the_first_ones_bytes(
        holder: tuple[Path, Path, subprocess.Popen[str], str],
        capsys: pytest.CaptureFixture[str]) -> None:
    target, part, _, flag = holder
    with pytest.raises(paths.OutputPathError, match=r"another process is recording"):
        paths.claim(part, f"{flag} {target.name}")
    for force in ([], ["--force"]):  # refused before the run, with or without --force
        code = cli.main(["scenario", "circle", "--duration", "0.1", flag, str(target),
                         *force])
        err = capsys.readouterr().err.strip().splitlines()
        assert code == 2 and len(err) == 1, err
        assert "another process is recording to this path now" in err[0], err
    assert part.read_bytes() == b"the winner's bytes"
    assert not target.exists()


def test_the_partial_of_a_killed_writer_is_not_locked(
        holder: tuple[Path, Path, subprocess.Popen[str], str],
        capsys: pytest.CaptureFixture[str]) -> None:
    target, part, child, flag = holder
    os.killpg(child.pid, signal.SIGKILL)
    child.wait(timeout=10)
    code = cli.main(["scenario", "circle", "--duration", "0.1", flag, str(target)])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "cut off by a killed run" in err[0], err
    code = cli.main(["scenario", "circle", "--duration", "0.1", flag, str(target),
                     "--force"])
    assert code == 0 and target.exists() and not part.exists()
    with open(target, "rb") as fh:  # the new recording, not the killed one's bytes
        assert fh.read(4) != b"the "
