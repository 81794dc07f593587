"""Generated blocks in a README: the text between ``<!-- NAME:begin -->`` and
``<!-- NAME:end -->`` is a command's output (``reproduce --readme``, ``validate --readme``),
so the README cannot drift from what the code measures."""

from __future__ import annotations

import re
from pathlib import Path

from twmr_mj import atomic

__all__ = ["markers", "read_block", "replace_block"]


def markers(name: str) -> tuple[str, str]:
    """The begin and end markers of block ``name``."""
    return f"<!-- {name}:begin -->", f"<!-- {name}:end -->"


def _pattern(name: str) -> re.Pattern[str]:
    begin, end = markers(name)
    return re.compile(re.escape(begin) + "\n?(.*?)\n?" + re.escape(end), re.S)


def read_block(text: str, name: str) -> str | None:
    """The content of block ``name`` in ``text`` (None when it has no such block)."""
    m = _pattern(name).search(text)
    return m.group(1) if m else None


def replace_block(readme: Path, name: str, content: str) -> None:
    """Replace block ``name`` of ``readme`` by ``content`` (written atomically).

    Raises:
        ValueError: the file has no such block (names both markers).
    """
    text = readme.read_text(encoding="utf-8")
    begin, end = markers(name)
    if read_block(text, name) is None:
        raise ValueError(f"{readme}: no {begin} ... {end} markers")
    new = _pattern(name).sub(lambda _: f"{begin}\n{content}\n{end}", text, count=1)
    atomic.write_text(readme, new)
