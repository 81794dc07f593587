"""The test helper that waits for a child's process group (tests/process_groups.py): a group
whose members have all exited is gone though they are not yet reaped (zombies), and a group
with one running member is not."""

from __future__ import annotations

import signal
import subprocess
import sys

import pytest
from process_groups import group_gone, kill_group, live_members

# A child that forks a grandchild which exits at once (never reaped by the child: a zombie
# until the child dies and init reaps it), waits for that exit without reaping it (WNOWAIT),
# says so, and sleeps.
CHILD = r"""
import os, sys, time
pid = os.fork()
if pid == 0:
    os._exit(0)
os.waitid(os.P_PID, pid, os.WEXITED | os.WNOWAIT)
print("forked", flush=True)
time.sleep(60)
"""


@pytest.mark.skipif(live_members(0) is None, reason="needs /proc")
def test_zombies_are_gone_and_a_running_member_is_not() -> None:
    proc = subprocess.Popen([sys.executable, "-c", CHILD], stdout=subprocess.PIPE, text=True,
                            start_new_session=True)
    try:
        assert proc.stdout is not None and proc.stdout.readline() == "forked\n"
        assert live_members(proc.pid) == [proc.pid]  # the grandchild is a zombie already
        assert not group_gone(proc.pid, 0.3)  # the child runs
        proc.send_signal(signal.SIGKILL)
        # the child is now a zombie too (this process, its parent, reaps it only below), and
        # the grandchild an orphan zombie: both have exited (counted as running, the group
        # would stay until the timeout)
        assert group_gone(proc.pid, 5.0)
        assert proc.poll() == -signal.SIGKILL  # reaped only now
    finally:
        kill_group(proc.pid)
        proc.wait(timeout=10)
