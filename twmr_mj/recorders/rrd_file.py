"""The ``.rrd`` file rerun's ``FileSink`` writes: is it finished, and cutting a torn one back.

rerun writes the file on its own thread; when a write fails (a full disk, a file size limit)
it logs an error on stderr and stops writing, and nothing reaches Python. The file is then
torn in the middle of a message, and rerun's reader refuses the whole file ("message payload
exceeds file size"). So the recorder checks the file after rerun has closed it, and cuts a
torn one back to its last whole message, which rerun reads (as a file without a footer).

Layout (rerun-sdk 0.41, as read from the files it writes; ``tests/test_disk_full.py`` checks
both against the installed rerun): a 12-byte stream header (``b"RRF2"``, 4 bytes of version,
4 of options), then messages, each a 16-byte header (kind: u64, payload length: u64, little
endian) and its payload; kind 0 ends the stream, its payload the footer's manifest, and a
finished file ends with a 32-byte trailer whose last 12 bytes are ``b"RRF2FOOT"`` and 4 more.
"""

from __future__ import annotations

import os
import struct
from pathlib import Path
from typing import BinaryIO

__all__ = ["STREAM_MAGIC", "cut_to_whole_messages", "is_finished", "whole_messages"]

STREAM_MAGIC = b"RRF2"
FOOTER_MAGIC = b"RRF2FOOT"
_STREAM_HEADER = 12
_MESSAGE_HEADER = struct.Struct("<QQ")
_TRAILER = len(FOOTER_MAGIC) + 4


def is_finished(path: str | os.PathLike[str]) -> bool:
    """True if ``path`` is an ``.rrd`` that rerun finished (stream header and footer)."""
    p = Path(path)
    try:
        size = p.stat().st_size
        if size < _STREAM_HEADER + _TRAILER:
            return False
        with p.open("rb") as f:
            head = f.read(len(STREAM_MAGIC))
            f.seek(size - _TRAILER)
            tail = f.read(len(FOOTER_MAGIC))
    except OSError:
        return False
    return head == STREAM_MAGIC and tail == FOOTER_MAGIC


def whole_messages(f: BinaryIO) -> tuple[int, int]:
    """(bytes, messages) of the file's prefix that is whole messages, from the stream header
    on (0, 0 if the stream header itself is missing); the end-of-stream message counts. Reads
    the message headers only (seeking past the payloads)."""
    size = f.seek(0, os.SEEK_END)
    f.seek(0)
    if size < _STREAM_HEADER or f.read(len(STREAM_MAGIC)) != STREAM_MAGIC:
        return 0, 0
    pos, count = _STREAM_HEADER, 0
    while pos + _MESSAGE_HEADER.size <= size:
        f.seek(pos)
        kind, length = _MESSAGE_HEADER.unpack(f.read(_MESSAGE_HEADER.size))
        end = pos + _MESSAGE_HEADER.size + length
        if end > size:
            break
        pos, count = end, count + 1
        if kind == 0:
            break
    return pos, count


def cut_to_whole_messages(path: str | os.PathLike[str]) -> int:
    """Cut a torn ``.rrd`` back to its last whole message (in place).

    Returns:
        The number of whole messages kept (0: not even the stream header; the file is left
        empty then).
    """
    with Path(path).open("r+b") as f:
        keep, count = whole_messages(f)
        f.truncate(keep)
    return count
