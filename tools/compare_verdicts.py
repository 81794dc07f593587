"""Do the verdicts survive re-seeding (or another outer loop)? Compare studies' study.json files.

    python tools/compare_verdicts.py study_s0/study.json study_s1/study.json study_s2/study.json
        [--metrics iae reach_iae ss_iae chattering ss_chattering]

Prints, per (protocol, experiment, metric), each study's verdict with its mean relative
difference, marks the rows where the verdicts differ, and counts the agreements. Exit code 0
when every compared verdict agrees, 1 otherwise (2 on unreadable input).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

KEY_METRICS = ("iae", "reach_iae", "ss_iae", "chattering", "ss_chattering")


def load(path: Path) -> dict[tuple[str, str, str], dict]:
    doc = json.loads(path.read_text(encoding="utf-8"))
    return {(c["protocol"], c["experiment"], c["metric"]): c for c in doc["comparisons"]}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("files", nargs="+", type=Path)
    ap.add_argument("--metrics", nargs="+", default=list(KEY_METRICS))
    args = ap.parse_args()
    try:
        studies = [load(p) for p in args.files]
    except (OSError, ValueError, KeyError) as exc:
        print(f"compare_verdicts: {exc}", file=sys.stderr)
        return 2
    keys = [k for k in studies[0] if k[2] in args.metrics and all(k in s for s in studies)]
    agree = 0
    width = max(len(f"{k[0]} {k[1]} {k[2]}") for k in keys) if keys else 10
    print(f"{'protocol experiment metric':<{width}}  " + "  ".join(
        f"{p.parent.name or p.name:<28}" for p in args.files))
    for k in keys:
        cells = []
        for s in studies:
            c = s[k]
            rel = c.get("rel_diff")
            cells.append(f"{c['verdict']}" + (f" ({100 * rel:+.0f} %)" if rel is not None else ""))
        same = len({s[k]["verdict"] for s in studies}) == 1
        agree += same
        print(f"{' '.join(k):<{width}}  " + "  ".join(f"{x:<28}" for x in cells)
              + ("" if same else "  <-- differs"))
    print(f"\n{agree} of {len(keys)} verdicts agree across {len(studies)} studies")
    return 0 if agree == len(keys) else 1


if __name__ == "__main__":
    raise SystemExit(main())
