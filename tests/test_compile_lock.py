"""Processes that compile the engine's loop on a cold cache do it one at a time
(``fused.compile_lock``: a flock in numba's cache folder), so the next one loads what the
first wrote instead of compiling it again."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from twmr_mj.lockstep import fused

ROOT = Path(__file__).resolve().parents[1]

HOLDER = r"""
import sys, time
from twmr_mj.lockstep import fused
with fused.compile_lock(fused.run_steps):
    print("locked", flush=True)
    time.sleep(float(sys.argv[1]))
"""


@pytest.mark.skipif(sys.platform == "win32", reason="flock is POSIX")
def test_a_second_process_waits_for_the_first_to_finish_compiling() -> None:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(ROOT), env.get("PYTHONPATH", "")) if p)
    hold = 1.0
    proc = subprocess.Popen([sys.executable, "-c", HOLDER, str(hold)], env=env,
                            stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout is not None and proc.stdout.readline() == "locked\n"
        t0 = time.monotonic()
        with fused.compile_lock(fused.run_steps):
            waited = time.monotonic() - t0
        assert waited > 0.5 * hold  # until the holder let go
    finally:
        proc.kill()
        proc.wait(timeout=10)
    lock = Path(fused.run_steps._cache._cache_path) / fused.COMPILE_LOCK
    assert lock.is_file()  # beside numba's cache of the loop


def test_a_compiled_loop_is_returned_without_the_lock(monkeypatch: pytest.MonkeyPatch) -> None:
    """Once this process has the loop for these argument types, ``compiled_for`` hands it out
    without waiting for another process's compile (it may hold the lock for 30 s)."""
    calls = []

    class Fake:
        def __init__(self) -> None:
            self.overloads: dict = {}
            self._cache = fused.run_steps._cache

        def compile(self, sig: tuple) -> str:
            calls.append(sig)
            self.overloads[sig] = type("C", (), {"entry_point": "entry"})()
            return "entry"

    fake = Fake()
    args = (1, 2.0, (fused.np.zeros((1, 3)),))
    assert fused.compiled_for(fake, args, 2) == "entry"

    def no_lock(kernel: object) -> None:
        raise AssertionError("took the lock")

    monkeypatch.setattr(fused, "compile_lock", no_lock)
    assert fused.compiled_for(fake, args, 2) == "entry"
    assert len(calls) == 1
    (sig,) = calls
    assert sig[2][0].layout == "A"
