"""Suggestions for a misspelled name: "did you mean ...?" in the one-line errors.

At the bottom of the house (no imports from the package): the scenario loader, the robot
files, the command line and the study all append :func:`did_you_mean` to their "unknown name"
errors. Besides close spellings (``difflib``), a few words a control engineer would type for a
built-in controller are mapped to it (:data:`CONTROLLER_WORDS`: ``fuzzy`` is ``bfsmc``).
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable, Mapping

__all__ = ["CONTROLLER_WORDS", "did_you_mean", "suggest"]

CONTROLLER_WORDS: Mapping[str, str] = {
    "fuzzy": "bfsmc", "fsmc": "bfsmc", "fuzzy_smc": "bfsmc", "bfsm": "bfsmc",
    "flc": "bfsmc", "fuzzy-smc": "bfsmc",
    "smc": "bsmc", "sliding": "bsmc", "sliding_mode": "bsmc", "sliding-mode": "bsmc",
    "bsm": "bsmc",
    "pid": "pi", "linear": "pi",
}
"""Words for the built-in controllers that are not their names: ``bfsmc`` is the backstepping
fuzzy sliding-mode controller, ``bsmc`` the backstepping sliding-mode one, ``pi`` the PI
velocity baseline."""


def suggest(word: str, choices: Iterable[str], aliases: Mapping[str, str] | None = None
            ) -> str | None:
    """The choice ``word`` most likely meant, or None.

    Args:
        word: what the user typed.
        choices: the valid names.
        aliases: other words for some choices (case-insensitive), checked first.

    Returns:
        An alias's target when ``word`` is an alias, else the closest choice by
        ``difflib`` (similarity >= 0.6, case-insensitive), else None.
    """
    options = list(choices)
    if aliases is not None:
        hit = aliases.get(word.lower())
        if hit is not None and hit in options:
            return hit
    lowered = {c.lower(): c for c in options}
    close = difflib.get_close_matches(word.lower(), list(lowered), n=1, cutoff=0.6)
    return lowered[close[0]] if close else None


def did_you_mean(word: str, choices: Iterable[str],
                 aliases: Mapping[str, str] | None = None) -> str:
    """``" (did you mean 'x'?)"`` for an error message, or ``""`` when nothing is close."""
    hit = suggest(word, choices, aliases)
    return f" (did you mean {hit!r}?)" if hit is not None else ""
