"""Generated blocks in a README: the text between ``<!-- NAME:begin -->`` and
``<!-- NAME:end -->`` is a command's output (``reproduce --readme``, ``validate --readme``),
so the README cannot drift from what the code measures."""

from __future__ import annotations

import re
from pathlib import Path

from twmr_mj import atomic

__all__ = ["blocks", "markers", "measured_line", "parse_measured", "read_block", "replace_block"]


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


# ---- measured blocks -----------------------------------------------------------------------
# A block whose numbers cost too much to make again in a test (benchmarks, the study) starts
# with one line saying which command measured them, on what date and machine:
#     *Measured by `python tools/bench_batch.py --end-to-end` on 2026-12-16 (NOTE).*
# ``tools/readme_blocks.py`` writes it; a test checks that the line is there, that the
# command's program exists and that it accepts the arguments.

_MEASURED = re.compile(r"\*Measured by `(?P<command>[^`]+)` on (?P<date>\d{4}-\d{2}-\d{2})"
                       r" \((?P<note>[^)]*(?:\([^)]*\)[^)]*)*)\)\.\*")


def measured_line(command: str, date: str, note: str) -> str:
    """The first line of a measured block (``date`` as YYYY-MM-DD, ``note`` the machine)."""
    line = f"*Measured by `{command}` on {date} ({note}).*"
    if _MEASURED.fullmatch(line) is None:
        raise ValueError(f"not a measured line: {line}")
    return line


def parse_measured(content: str) -> tuple[str, str, str] | None:
    """(command, date, note) of a measured block's first line; None when it has none."""
    first = content.split("\n", 1)[0].strip()
    m = _MEASURED.fullmatch(first)
    return (m["command"], m["date"], m["note"]) if m else None


def blocks(text: str) -> list[str]:
    """The names of every block in ``text``, in order (``<!-- NAME:begin -->``)."""
    return re.findall(r"<!-- ([\w-]+):begin -->", text)
