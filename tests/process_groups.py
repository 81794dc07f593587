"""Helpers for tests that start a child in its own session (``start_new_session=True``): wait
until its whole process group is gone, and kill what is left of it."""

from __future__ import annotations

import contextlib
import os
import signal
import time
from pathlib import Path

PROC = Path("/proc")


def live_members(pgid: int) -> list[int] | None:
    """The pids of group ``pgid`` that still run: every member but the zombies (a process that
    has exited and waits for its parent to reap it; an orphan's parent is init, which here
    reaps about every 2 s: measured, a tune's forkserver and resource tracker sat 1.3-2 s as
    zombies after the tune exited). None where there is no /proc to read."""
    if not (PROC / "self" / "stat").is_file():
        return None
    pids = []
    for entry in PROC.iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
        except OSError:  # gone while we looked
            continue
        # "pid (comm) state ppid pgrp ...": comm may hold spaces and parentheses
        fields = stat[stat.rindex(")") + 2:].split()
        if int(fields[2]) == pgid and fields[0] != "Z":
            pids.append(int(entry.name))
    return pids


def group_gone(pgid: int, timeout: float) -> bool:
    """True once no process of the group runs (zombies are done: they have exited; the
    forkserver exits soon after its parent, when it sees its pipe close); False after
    ``timeout`` seconds."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        live = live_members(pgid)
        if live is not None and not live:
            return True
        if live is None:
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
