"""The tuner SIGKILLed (issue 15, item 2): the checkpoint on disk is always a whole, valid one,
``--resume`` continues, and the final result is bit for bit the uninterrupted tune's.

A tiny tune (3 particles x 8 iterations, 3 s runs, one worker) in a child process is killed
at several points: in the middle of a checkpoint write (half the bytes in the temporary file),
after the write but before its fsync and rename, right after the rename, and by a SIGKILL from
outside at a random moment after the first iteration line. The kills inside the write come
from a wrapper that patches the child's ``twmr_mj.atomic`` (test only: the product has no
hook). Every child is started in its own session and its whole group is killed in
``finally``. The pool's worker and forkserver must be gone within 10 s of the tuner's death
(``batch._worker_init``: an orphaned worker exits).
"""

from __future__ import annotations

import json
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest
from process_groups import group_gone, kill_group

from twmr_mj import scenario
from twmr_mj.tuning import gains, tune

ROOT = Path(__file__).resolve().parents[1]
ITERATIONS = 8
DURATION = "3.0"
"""Simulated seconds per run: long enough (about 0.1 s of wall time per iteration on an idle
machine) that the remaining iterations outlast the random kill window of 0.2 s."""
TUNE = ["tune", "circle", "--controller", "bfsmc", "--duration", DURATION, "--particles", "3",
        "--iterations", str(ITERATIONS), "--workers", "1", "--out", "t_bfsmc.toml"]

# The child: the CLI, with atomic.write_bytes wrapped so that the Nth checkpoint write of this
# process dies at the phase named by TWMR_TEST_KILL = "N:write|fsync|replace".
WRAPPER = r"""
import os, signal, sys
from pathlib import Path
from twmr_mj import atomic, cli

spec = os.environ.get("TWMR_TEST_KILL")
if spec:
    n, phase = spec.split(":")
    seen = [0]
    real_write, real_fsync, real_replace = atomic.write_bytes, os.fsync, os.replace

    def die(*_):
        os.kill(os.getpid(), signal.SIGKILL)

    def write_bytes(path, data):
        if not str(path).endswith(".checkpoint.json"):
            return real_write(path, data)
        seen[0] += 1
        if seen[0] != int(n):
            return real_write(path, data)
        if phase == "write":  # what a kill in the middle of fh.write leaves
            fd, _ = atomic._create_temp(Path(path))
            os.write(fd, data[: len(data) // 2])
            die()
        if phase == "fsync":
            os.fsync = die
        if phase == "replace":
            def replace_then_die(a, b):
                real_replace(a, b)
                die()
            os.replace = replace_then_die
        return real_write(path, data)

    atomic.write_bytes = write_bytes
sys.exit(cli.main(sys.argv[1:]))
"""


def _env(kill: str | None = None) -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(ROOT), env.get("PYTHONPATH", "")) if p)
    env["MPLBACKEND"] = "Agg"
    env.pop("TWMR_TEST_KILL", None)
    if kill:
        env["TWMR_TEST_KILL"] = kill
    return env


def _run(cwd: Path, *extra: str, kill: str | None = None, kill_after: float | None = None
         ) -> tuple[int, str, str]:
    """One tune child; ``kill_after``: SIGKILL it that long after its first iteration line
    (the readiness line: that iteration is checkpointed)."""
    proc = subprocess.Popen([sys.executable, "-c", WRAPPER, *TUNE, *extra], cwd=cwd,
                            env=_env(kill), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, start_new_session=True)
    try:
        if kill_after is None:
            proc.wait(timeout=60)
            assert group_gone(proc.pid, 10.0), "a tuner's workers outlived it"
            out, err = proc.communicate(timeout=30)
            return proc.returncode, out, err
        assert proc.stderr is not None
        lines = []
        deadline = time.monotonic() + 60
        for line in proc.stderr:  # readiness: the first iteration is done and checkpointed
            lines.append(line)
            if line.startswith("iteration ") or time.monotonic() > deadline:
                break
        assert any(x.startswith("iteration ") for x in lines), lines
        time.sleep(kill_after)
        os.kill(proc.pid, signal.SIGKILL)  # the tuner alone, as the OOM killer would
        proc.wait(timeout=30)
        assert group_gone(proc.pid, 10.0), "the killed tuner's workers outlived it"
        out, err = proc.communicate(timeout=30)
        return proc.returncode, out, "".join(lines) + err
    finally:
        kill_group(proc.pid)
        proc.wait(timeout=10)


def _config() -> tune.TuneConfig:
    sc = scenario.load("circle", ['controller="bfsmc"', f"duration={DURATION}"]).as_dict()
    return tune.TuneConfig((sc,), gains.gain_vector("bfsmc"), particles=3,
                           iterations=ITERATIONS, seed=0)


def _whole(ck: Path) -> int:
    """The checkpoint is a whole, valid one (digest, settings, code): its iteration."""
    tune.check_checkpoint(ck, _config())
    return int(json.loads(ck.read_text())["pso"]["iteration"])


@pytest.mark.slow
def test_a_tuner_killed_anywhere_resumes_to_the_uninterrupted_result(tmp_path: Path) -> None:
    straight_dir, work = tmp_path / "straight", tmp_path / "killed"
    straight_dir.mkdir()
    work.mkdir()
    code, out, err = _run(straight_dir, "--json")
    assert code == 0, err
    straight = json.loads(out)
    ck = work / "t_bfsmc.checkpoint.json"
    kills: list[tuple[str, int]] = []

    def killed(*extra: str, **how: Any) -> int:
        code, _, err = _run(work, *extra, **how)
        assert code == -signal.SIGKILL, (code, err)
        assert "Traceback" not in err
        it = _whole(ck)
        kills.append((str(how), it))
        return it

    # the second checkpoint write dies half way: the first one stays, whole
    assert killed(kill="2:write") == 1
    # written but not yet synced and renamed: the previous one stays
    assert killed("--resume", kill="1:fsync") == 1
    # renamed, then killed at once: the new one is whole
    assert killed("--resume", kill="2:replace") == 3
    # from outside, at a random moment of the next iterations
    it = killed("--resume", kill_after=random.Random(15).uniform(0.0, 0.2))
    assert 4 <= it < ITERATIONS
    code, out, err = _run(work, "--resume", "--json")
    assert code == 0, err
    resumed = json.loads(out)
    for key in ("gains", "history", "mean_history", "best_cost", "default_cost", "runs"):
        assert resumed[key] == straight[key], key
    assert len(kills) == 4


def test_a_second_tune_on_the_same_checkpoint_is_refused(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Issue 15, item 4: one tune holds the checkpoint (and its outputs); a second is refused
    in one line, the first is not disturbed, and a SIGKILL of the holder frees it."""
    from twmr_mj import cli

    argv = [a if a != str(ITERATIONS) else "200" for a in TUNE]
    proc = subprocess.Popen([sys.executable, "-m", "twmr_mj.cli", *argv], cwd=tmp_path,
                            env=_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, start_new_session=True)
    out = str(tmp_path / "t_bfsmc.toml")
    try:
        assert proc.stderr is not None
        for line in proc.stderr:  # readiness: the first iteration is checkpointed
            if line.startswith("iteration "):
                break
        second = [*argv[:-1], out]
        code = cli.main([*second, "--resume"])
        err = capsys.readouterr().err.strip().splitlines()
        assert code == 2 and len(err) == 1 and "in use by another tune" in err[0], err
        assert proc.poll() is None  # the first one runs on
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
        assert group_gone(proc.pid, 10.0)
    finally:
        kill_group(proc.pid)
        proc.wait(timeout=10)
        proc.communicate(timeout=10)
    ck = tmp_path / "t_bfsmc.checkpoint.json"
    done = _whole(ck)
    # the holder is dead: its lock went with it; resuming for as many iterations as it did
    resumed = [*second[: second.index("--iterations") + 1], str(done),
               *second[second.index("--iterations") + 2:], "--resume"]
    assert cli.main(resumed) == 0
