"""Helpers for tests that start a child in its own session (``start_new_session=True``): wait
until its whole process group is gone, and kill what is left of it."""

from __future__ import annotations

import contextlib
import os
import signal
import time


def group_gone(pgid: int, timeout: float) -> bool:
    """True once no process is left in the group (the forkserver exits soon after its
    parent, when it sees its pipe close); False after ``timeout`` seconds."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            os.killpg(pgid, 0)
        except ProcessLookupError:
            return True
        time.sleep(0.05)
    return False


def kill_group(pgid: int) -> None:
    """SIGKILL what is left of a child's session (its pool worker, the forkserver)."""
    with contextlib.suppress(ProcessLookupError):
        os.killpg(pgid, signal.SIGKILL)
