"""Atomic file writes: the one definition every writer of a finished file uses.

A reader (or a second run, or a user's editor) sees either the old file or the complete new
one, never half of it: the content goes to a temporary file in the target's own folder (a
rename is atomic only within one file system), is flushed to disk (``os.fsync``), then renamed
over the target with ``os.replace``. On any error the temporary file is removed and the target
is untouched; the exception propagates unchanged (an ``OSError`` of a failed write gets the
target as its ``filename``), so each caller keeps its own messages.

``commit`` is the last step alone, for files written over time (the recorders'
``<name>.partial``, ``twmr_mj.recorders.paths``).
"""

from __future__ import annotations

import contextlib
import os
import secrets
from pathlib import Path

__all__ = ["commit", "write_bytes", "write_text"]


def write_bytes(path: str | os.PathLike[str], data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically (temporary file, fsync, ``os.replace``).

    Args:
        path: the target; its folder must exist.
        data: the whole content.

    Returns:
        The target path.

    Raises:
        OSError: the folder is missing or not writable, the disk is full, ...; the target is
            unchanged and no temporary file is left.
    """
    target = Path(path)
    fd, name = _create_temp(target)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(name, target)
    except BaseException as exc:
        with contextlib.suppress(OSError):
            os.unlink(name)
        if isinstance(exc, OSError) and exc.filename is None:
            exc.filename = str(target)  # a failed write() names no file: the target's name
        raise
    return target


def write_text(path: str | os.PathLike[str], text: str, encoding: str = "utf-8") -> Path:
    """Write ``text`` to ``path`` atomically (``write_bytes`` of the encoded text; newlines are
    written as given, as ``Path.write_text`` does on POSIX)."""
    return write_bytes(path, text.encode(encoding))


def _create_temp(target: Path) -> tuple[int, str]:
    """A new file beside ``target``, opened for writing, with the mode a plain ``open`` gives
    (0o666 less the umask; ``tempfile.mkstemp`` would make it 0o600)."""
    flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_BINARY", 0)
    for _ in range(100):
        name = str(target.parent / f".{target.name}.{secrets.token_hex(4)}.tmp")
        try:
            return os.open(name, flags, 0o666), name
        except FileExistsError:
            continue
    raise FileExistsError(f"{target}: no free temporary name beside it")


def commit(partial: str | os.PathLike[str], final: str | os.PathLike[str]) -> None:
    """Move a complete file into place in one step (fsync, then ``os.replace`` over ``final``)."""
    with open(partial, "rb") as fh:
        os.fsync(fh.fileno())
    os.replace(partial, final)
