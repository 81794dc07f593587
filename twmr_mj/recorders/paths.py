"""Output files of the recorders: checked before a run starts, written beside, renamed at the end.

A recording is written to ``<name>.partial`` in the target's own folder and renamed onto
``<name>`` (``os.replace``, atomic on one file system) only when it is complete, so:

- an existing file is never overwritten half way: with ``force`` it is replaced in one step
  at the end; without ``force`` the run does not start;
- a process killed mid-run leaves ``<name>.partial`` behind: for MCAP that is the torn file a
  non-seeking reader (or ``twmr-mj replay --recover``) reads up to the last flush; the target
  itself is untouched. A ``.partial`` left from a killed run is not silently replaced either
  (it may be the only copy of that run): the check asks for ``force`` or its removal.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import BinaryIO

from twmr_mj import atomic


class OutputPathError(ValueError):
    """An output path that cannot be written: one line naming the flag, the path and why."""


class RecordingWriteError(OSError):
    """A recording whose file could not be written during the run (a full disk, a file size
    limit): one line naming the flag, the path, why, and what the ``.partial`` keeps.

    ``stuck_threads``: a library thread (rerun's dead file sink) may block the interpreter's
    exit; the CLI then ends the process with ``os._exit`` after printing the error."""

    stuck_threads = False

    @classmethod
    def with_stuck_threads(cls, stuck: bool, message: str) -> RecordingWriteError:
        exc = cls(message)
        exc.stuck_threads = stuck
        return exc


def partial_path(path: Path) -> Path:
    """Where the recording is written until it is complete."""
    return path.with_name(path.name + ".partial")


def check_output(path: str | os.PathLike[str], *, force: bool, flag: str,
                 suffixes: Sequence[str]) -> Path:
    """Check an output path before anything runs.

    Args:
        path: the file to write.
        force: replace an existing file (at the end, in one step).
        flag: the option's name for the message (``--save``).
        suffixes: accepted file name endings (``(".rrd",)``).

    Returns:
        The path, absolute.

    Raises:
        OutputPathError: wrong suffix, missing or read-only folder, a folder where the file
            should be, or an existing file (or torn ``.partial``) without ``force``.
    """
    p = Path(path).expanduser()
    where = f"{flag} {path}"
    if not any(p.name.endswith(s) for s in suffixes):
        raise OutputPathError(f"{where}: expected a file name ending in {' or '.join(suffixes)}")
    p = p.absolute()
    folder = p.parent
    if not folder.exists():
        raise OutputPathError(f"{where}: folder {folder} does not exist")
    if not folder.is_dir():
        raise OutputPathError(f"{where}: {folder} is not a folder")
    if p.is_dir():
        raise OutputPathError(f"{where}: is a folder")
    _probe_writable(folder, where)
    if p.exists() and not force:
        raise OutputPathError(f"{where}: file exists; pass --force to replace it (the old file "
                              "stays until the new recording is complete)")
    part = partial_path(p)
    if part.exists() and _is_claimed(part):
        raise _busy(where, part)
    if part.exists() and not force:
        raise OutputPathError(f"{where}: {part.name} exists (a recording cut off by a killed "
                              "run?); recover it with `twmr-mj replay --recover`, remove it, or "
                              "pass --force")
    return p


def _probe_writable(folder: Path, where: str) -> None:
    """Create and remove a file in ``folder`` (``os.access`` says yes to root on a read-only
    folder and knows nothing of read-only mounts)."""
    try:
        fd, name = tempfile.mkstemp(dir=folder, prefix=".twmr-mj-probe-")
    except OSError as exc:
        raise OutputPathError(f"{where}: folder {folder} is not writable "
                              f"({exc.strerror or exc})") from None
    os.close(fd)
    os.unlink(name)


def write_stopped_by(path: Path) -> str | None:
    """Why writes to ``path`` must fail now, if they must: its disk is full (under 1 MiB
    free), or the process's file size limit is reached; None if neither."""
    import resource

    with contextlib.suppress(OSError):
        st = os.statvfs(path.parent)
        if st.f_bavail * st.f_frsize < 1 << 20:
            return "the disk is full"
    soft, _ = resource.getrlimit(resource.RLIMIT_FSIZE)
    with contextlib.suppress(OSError):
        if soft != resource.RLIM_INFINITY and path.stat().st_size >= soft - (1 << 20):
            return f"the file size limit of {soft} bytes was reached (ulimit -f)"
    return None


def why_write_failed(path: Path) -> str:
    """A guess at why a file another thread wrote (rerun's) is short: the disk full, or the
    process's file size limit reached; else the error rerun printed."""
    return write_stopped_by(path) or "see rerun's error above"


def claim(partial: Path, where: str, *, buffered: bool = True) -> BinaryIO:
    """Open ``partial`` for writing, locked against a second writer (``flock``, exclusive):
    two runs given the same output path (both with ``--force``, started together) would
    otherwise write one file in turns. The lock is taken before the file is emptied, so the
    loser leaves the winner's bytes alone; it is released when the file is closed (or the
    process dies: a killed run's ``.partial`` is not locked).

    Args:
        buffered: a buffered file (False: the raw file, each write a system call, so that a
            failed write leaves no bytes in a buffer to be written later).

    Returns:
        The open file, empty, positioned at 0 (keep it open while the recording is written;
        a writer that opens the path itself, such as rerun's FileSink, writes the same file).

    Raises:
        OutputPathError: another process holds the lock (one line, naming the path).
    """
    fd = os.open(partial, os.O_WRONLY | os.O_CREAT, 0o666)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        os.close(fd)
        raise _busy(where, partial) from None
    except BaseException:
        os.close(fd)
        raise
    os.ftruncate(fd, 0)
    return os.fdopen(fd, "wb") if buffered else os.fdopen(fd, "wb", buffering=0)


def _busy(where: str, partial: Path) -> OutputPathError:
    return OutputPathError(f"{where}: another process is recording to this path now "
                           f"({partial.name} is locked); wait for it or choose another path")


def _is_claimed(partial: Path) -> bool:
    """True if a live process holds :func:`claim`'s lock on ``partial``."""
    try:
        fd = os.open(partial, os.O_RDONLY)
    except OSError:
        return False
    try:
        fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
    except BlockingIOError:
        return True
    finally:
        with contextlib.suppress(OSError):
            os.close(fd)
    return False


def commit(partial: Path, final: Path) -> None:
    """Move a complete recording into place (one atomic step; replaces ``final``)."""
    atomic.commit(partial, final)
