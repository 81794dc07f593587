"""The README's sentences on a finished study, made from its ``study.json`` (the document
:func:`twmr_mj.study.report.write_report` writes), so the README's figures are the study's.

Every number here is read from the document: the verdicts and relative differences of
``comparisons`` (BFSMC - BSMC relative to BSMC's mean, ``rel_diff``, and the interval of that
ratio, ``rel_ci``), the failure counts, and the run count and time. Nothing is computed that
the study did not compute, except the ratios of two experiments' means (:func:`raised_by`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

__all__ = ["README_BLOCKS", "answer_table", "raised_by", "readme_block", "run_time"]

ROWS = (
    ("iae", "tracking error, whole run (IAE)"),
    ("reach_iae", "reaching phase (IAE until the error stays inside 2 cm)"),
    ("ss_iae", "steady state (IAE over the second half)"),
    ("chattering", "chattering (total variation of the torque per second)"),
)
"""(metric, the row's words): the rows of :func:`answer_table`."""

WORDS = {"BFSMC better": "BFSMC lower", "BSMC better": "BSMC lower"}
"""A verdict as the table words it: the index that is lower (for every index here, lower is
better)."""


def _comparisons(doc: Mapping[str, Any], protocol: str) -> list[Mapping[str, Any]]:
    return [c for c in doc["comparisons"] if c["protocol"] == protocol]


def _pct(x: float) -> str:
    return f"{100 * x:+.1f} %"


def _span(values: Sequence[float]) -> str:
    lo, hi = min(values), max(values)
    return _pct(lo) if _pct(lo) == _pct(hi) else f"{_pct(lo)} to {_pct(hi)}"


def _group(cs: Sequence[Mapping[str, Any]]) -> str:
    """``name (rel, CI lo to hi)`` for one experiment, ``a, b, c (rel lo to hi)`` for several."""
    names = ", ".join(c["experiment"] for c in cs)
    rels = [c["rel_diff"] for c in cs if c.get("rel_diff") is not None]
    if not rels:
        return names
    if len(cs) == 1 and cs[0].get("rel_ci") and None not in cs[0]["rel_ci"]:
        lo, hi = cs[0]["rel_ci"]
        return f"{names} ({_pct(rels[0])}, CI {_pct(lo)} to {_pct(hi)})"
    return f"{names} ({_span(rels)})"


def answer_table(doc: Mapping[str, Any], protocol: str = "shared") -> str:
    """The README's verdict table: per metric of :data:`ROWS`, the experiments grouped by
    verdict with the mean paired difference BFSMC - BSMC relative to BSMC's mean (its 95 %
    interval when the group is one experiment); then the failures (counts of failed runs of
    the draws per controller). Markdown, one row per metric."""
    cs = _comparisons(doc, protocol)
    if not cs:
        raise ValueError(f"no comparisons of protocol {protocol!r}")
    n = sorted({c["n"] for c in cs if c["verdict"] != "both fail"})
    lines = ["| what | verdict, BFSMC - BSMC relative to BSMC's mean (95 % intervals, "
             f"{'/'.join(str(k) for k in n)} paired draws each) |", "|---|---|"]
    for metric, words in ROWS:
        rows = [c for c in cs if c["metric"] == metric and c["verdict"] != "both fail"]
        parts = []
        for verdict in ("no difference", "BFSMC better", "BSMC better"):
            group = [c for c in rows if c["verdict"] == verdict]
            if group:
                label = WORDS.get(verdict, verdict)
                parts.append(f"**{label}** ({len(group)}): {_group(group)}")
        lines.append(f"| {words} | {'; '.join(parts)} |")
    failed = [c for c in cs if c["metric"] == "iae" and c["verdict"] == "both fail"]
    cells = [f"{c['experiment']}: both fail (BSMC {c['failures']['bsmc']}, BFSMC "
             f"{c['failures']['bfsmc']} of {c['failures']['draws']} runs failed)" for c in failed]
    lines.append(f"| failures, not ranked | {'; '.join(cells) if cells else 'none'} |")
    return "\n".join(lines)


def _mean(doc: Mapping[str, Any], experiment: str, controller: str,
          protocol: str = "shared") -> float:
    for c in _comparisons(doc, protocol):
        if c["experiment"] == experiment and c["metric"] == "iae":
            value = c.get(f"mean_{controller}")
            if value is None or not math.isfinite(value):
                raise ValueError(f"{experiment}: no mean IAE of {controller}")
            return float(value)
    raise ValueError(f"no experiment {experiment!r} in the study")


def raised_by(doc: Mapping[str, Any], base: str, variants: Sequence[str]) -> str:
    """One sentence: how much each of ``variants`` raises experiment ``base``'s mean IAE over
    the study's draws, per controller (mean IAE of the variant / of the base - 1)."""
    parts = []
    for v in variants:
        rel = [_mean(doc, v, c) / _mean(doc, base, c) - 1 for c in ("bsmc", "bfsmc")]
        parts.append(f"{v} by {100 * rel[0]:+.1f} % (BSMC) and {100 * rel[1]:+.1f} % (BFSMC)")
    return (f"Over the study's draws they raise {base}'s mean IAE: " + "; ".join(parts) + ".")


def run_time(doc: Mapping[str, Any]) -> str:
    """One sentence: the study's run count, its time and rate as recorded in the document."""
    runs, elapsed = int(doc["runs"]), float(doc["elapsed_s"])
    return (f"{runs:,} study runs in {elapsed / 60:.1f} min ({runs / elapsed:.2f} runs/s) at "
            f"--seed {doc['seed']}, on {doc.get('runner', 'the runner recorded')}.")


README_BLOCKS = ("study-answer", "study-runs", "slip-shove")
"""The README blocks made from a study document (``reproduce --readme`` writes them with its
table; ``tools/readme_blocks.py`` makes them from ``reproduce/study/study.json``)."""


def readme_block(doc: Mapping[str, Any], name: str) -> str:
    """The content of block ``name`` of :data:`README_BLOCKS`, from ``doc``.

    Raises:
        ValueError: the study lacks what the block needs (e.g. no square_slip experiment).
        KeyError: not a block of :data:`README_BLOCKS`.
    """
    makers = {"study-answer": lambda: answer_table(doc), "study-runs": lambda: run_time(doc),
              "slip-shove": lambda: raised_by(doc, "square", ["square_slip", "square_shove"])}
    return makers[name]()
