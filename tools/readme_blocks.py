"""The README's generated blocks: every figure the README quotes from the code's output sits
between ``<!-- NAME:begin -->`` and ``<!-- NAME:end -->`` and is written by a command.

    python tools/readme_blocks.py --list                  # every block, its kind and command
    python tools/readme_blocks.py --check                 # the cheap blocks against a fresh run
    python tools/readme_blocks.py --write ekf-reacquire   # rewrite blocks (cheap or measured)
    python tools/readme_blocks.py --print study-answer    # print one block's fresh content

Two kinds (``BLOCKS``):

* **made** blocks are cheap to make again (seconds): ``--check`` makes each afresh and
  compares it with the README (exit 1 on a difference, naming the block); the tests do the
  same (``tests/test_readme_blocks.py``).
* **measured** blocks cost minutes to hours (benchmarks, the study at other seeds): their
  first line says which command measured them, on what date and machine
  (``twmr_mj.readme_block.measured_line``); ``--write NAME`` runs the command and turns its
  output into the block (``adapter``; a measured block without one is edited by hand from
  the command's output, its line kept). The tests check the line is there, that the
  command's program exists and that its arguments parse.

``validate`` and ``validate-simplified`` are written by ``twmr-mj validate --readme``,
``reproduce`` by ``twmr-mj reproduce --readme`` (tested in ``tests/test_run_figures.py`` and
``tests/test_reproduce.py``).
"""

from __future__ import annotations

import argparse
import datetime
import json
import re
import shlex
import subprocess
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
STUDY_JSON = ROOT / "reproduce" / "study" / "study.json"
SHARED = "2-core machine shared with other work: ratios from one run, noisy"
"""The machine note of a benchmark measured here."""


@dataclass(frozen=True)
class Block:
    """One generated block.

    Attributes:
        name: the block's marker name.
        command: the shell command that makes (made) or measured (measured) the block.
        make: a made block's content, made afresh (None: a measured block).
        adapter: a measured block's content from its command's stdout (None: edited by hand).
        note: a measured block's machine note.
        slow: a made block that takes more than a few seconds (the test is marked slow).
    """

    name: str
    command: str
    make: Callable[[], str] | None = None
    adapter: Callable[[str], str] | None = None
    note: str = SHARED
    slow: bool = False

    @property
    def measured(self) -> bool:
        return self.make is None


# ---- made blocks -----------------------------------------------------------------------------

def _study() -> dict:
    return json.loads(STUDY_JSON.read_text(encoding="utf-8"))


def _study_block(name: str) -> Callable[[], str]:
    """A block made from the committed study (reproduce/study/study.json), as
    ``reproduce --readme`` writes it (``twmr_mj.study.summary.readme_block``)."""
    def make() -> str:
        from twmr_mj.study import summary

        return summary.readme_block(_study(), name)

    return make


def ekf_reacquire() -> str:
    """The square slip with the literal gated EKF and with re-acquisition (two 30 s runs)."""
    from twmr_mj import loop, scenario

    parts = []
    for after in (0, 20):
        res = loop.run(scenario.load("square_slip", [f"ekf.reacquire_after={after}"]))
        c = res.counts
        parts.append(f"`reacquire_after = {after}`: {c['ekf_rejected']:,} of "
                     f"{c['ekf_updates'] + c['ekf_rejected']:,} pose measurements rejected, "
                     f"{c['ekf_reacquired']} re-acquisitions, IAE {res.metrics['iae']:.4g} m s")
    return ("`twmr-mj scenario square_slip --set ekf.reacquire_after=0` (and `=20`, the "
            "default): " + "; ".join(parts) + ".")


def shove_slip() -> str:
    """The shove's peak side-slip speed of point A (its velocity across the heading, from the
    trace at 1 ms, as tests/test_disturbances.py measures it), against rolling before it."""
    import numpy as np

    from twmr_mj import loop, scenario

    sc = scenario.load("square_shove", ["duration=11"])
    tr = loop.run(sc, trace_every=0.001).trace
    t, th = tr["t"], tr["theta"]
    vx, vy = np.gradient(tr["x"], t), np.gradient(tr["y"], t)
    lateral = np.abs(-np.sin(th) * vx + np.cos(th) * vy)
    during = lateral[(t > 9.9) & (t < 10.6)].max()
    before = lateral[(t > 9.0) & (t < 9.9)].max()
    return (f"`twmr-mj scenario square_shove` ({sc.controller}): peak side-slip speed "
            f"{during:.2f} m/s during the shove (t = 9.9-10.6 s), against {before:.1g} m/s "
            "while rolling before it.")


def pure_pursuit() -> str:
    """``compare spiral`` with the example plug-in (its metrics table)."""
    import contextlib
    import io

    sys.path.insert(0, str(ROOT / "examples" / "pure_pursuit"))
    from twmr_mj import cli

    out = io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(io.StringIO()):
        rc = cli.main(["compare", "spiral", "--controller", "twmr_pure_pursuit:PurePursuit"])
    if rc != 0:
        raise RuntimeError(f"compare spiral with the plug-in exited {rc}")
    lines = out.getvalue().splitlines()
    head = next(i for i, line in enumerate(lines) if "ITAE" in line and "IAE" in line)
    table = [lines[head]]
    for line in lines[head + 1:]:
        if not line.strip() or not re.match(r"\S", line) or "improvement" in line:
            break
        table.append(line)
    return "```\n$ twmr-mj compare spiral --controller twmr_pure_pursuit:PurePursuit\n" + \
        "\n".join(table) + "\n```"


def _rel(a: float, b: float) -> str:
    return f"{100 * (a / b - 1):+.1f} %"


def adaptive() -> str:
    """``tools/eval_adaptive.py``'s committed results (gamma 2 and 20): per experiment and
    pair, runs stopped, IAE and steady-state chattering of adaptive - fixed relative to the
    fixed loop's mean, with the 95 % t-interval."""
    rows = ["| gamma | experiment | fixed -> adaptive | stopped of 5 | IAE [95 % CI] | "
            "steady chattering [95 % CI] |", "|---|---|---|---|---|---|"]
    for gamma in (2, 20):
        path = ROOT / "tools" / f"eval_adaptive_gamma{gamma}.json"
        for r in json.loads(path.read_text(encoding="utf-8")):
            cells = []
            for key in ("iae", "ss_chattering"):
                m = r[key]
                lo, hi = m["ci95_pct"]
                cells.append(f"{m['diff_pct']:+.1f} % [{lo:+.1f}, {hi:+.1f}]")
            stop = r["stopped"]
            rows.append(f"| {gamma} | {r['experiment']} | {r['fixed']} -> {r['adaptive']} | "
                        f"{stop[r['fixed']]} -> {stop[r['adaptive']]} | {cells[0]} | "
                        f"{cells[1]} |")
    return "\n".join(rows)


def policy() -> str:
    """``tools/train_policy.py``'s committed policies: per held-out trajectory, the learned
    gains against BFSMC (IAE, chattering and effort, means over the draws)."""
    out = []
    for name in ("policy_cem.json", "policy_cem_tv.json"):
        doc = json.loads((ROOT / "tools" / name).read_text(encoding="utf-8"))
        b = doc["budget"]
        ev: dict[str, dict[str, dict]] = {}
        for r in doc["evaluation"]:
            ev.setdefault(r["trajectory"], {})[r["controller"]] = r
        cells = []
        for traj, by in ev.items():
            pol = next(v for k, v in by.items() if k.startswith("learned"))
            ref = by["bfsmc"]
            cells.append(f"{traj} IAE {_rel(pol['iae'], ref['iae'])}, chattering "
                         f"{pol['chattering'] / ref['chattering']:.3g}x, effort "
                         f"{pol['effort'] / ref['effort']:.3g}x")
        weight = doc["budget"].get("chatter_weight", 0.0)
        out.append(f"- `tools/{name}` (chattering weight {weight:g}, {b['runs']} training "
                   f"runs of {b['train_duration_s']:g} s, {b['wall_s']:.0f} s wall), against "
                   f"BFSMC on the same draws: " + "; ".join(cells))
    return "\n".join(out)


# ---- measured blocks: adapters -------------------------------------------------------------

def verbatim(stdout: str) -> str:
    """The command's output as it is (a tool that prints the block's Markdown itself)."""
    return stdout.strip()


def bench_batch(stdout: str) -> str:
    """``tools/bench_batch.py``'s ratios, as bullets.

    What it reads (issue 11's format): the per-nsim table, whose header line starts with
    ``nsim`` and holds columns named ``... / mj_step`` (cost per robot-step relative to a bare
    ``mj_step``), one row per nsim, numbers separated by spaces; and any line holding ``x its
    floor`` or ``batch engine / pool`` (the ``--end-to-end`` phases), kept as they are. Lines
    it does not recognise are left out; with no table and no phase line it refuses.
    """
    lines = stdout.splitlines()
    out = []
    head = next((i for i, line in enumerate(lines) if line.split()[:1] == ["nsim"]), None)
    if head is not None:
        cols = re.split(r"\s{2,}", lines[head].strip())
        ratio_cols = [j for j, c in enumerate(cols) if c.endswith("/ mj_step")]
        for line in lines[head + 1:]:
            cells = line.split()
            if not cells or not cells[0].isdigit() or len(cells) != len(cols):
                break
            out.append(f"- nsim {cells[0]}: " + ", ".join(
                f"{cols[j]} {cells[j]}x" for j in ratio_cols))
    out += [f"- {line.strip()}" for line in lines
            if "x its floor" in line or "batch engine / pool" in line]
    if not out:
        raise ValueError("bench_batch output: no `nsim` table and no end-to-end phase line")
    return "\n".join(out)


def compare_verdicts(stdout: str) -> str:
    """``tools/compare_verdicts.py``: its count line and the rows that differ."""
    lines = stdout.splitlines()
    count = next(line for line in lines if "verdicts agree" in line)
    differ = [re.sub(r"\s{2,}", " | ", line.replace("<-- differs", "").strip())
              for line in lines if line.rstrip().endswith("<-- differs")]
    return "\n".join([f"{count.strip()}; the rows that differ:", *[f"- {d}" for d in differ]])


BLOCKS = (
    Block("study-answer", "python tools/readme_blocks.py --write study-answer",
          _study_block("study-answer")),
    Block("study-runs", "python tools/readme_blocks.py --write study-runs",
          _study_block("study-runs")),
    Block("slip-shove", "python tools/readme_blocks.py --write slip-shove",
          _study_block("slip-shove")),
    Block("ekf-reacquire", "python tools/readme_blocks.py --write ekf-reacquire", ekf_reacquire),
    Block("shove-slip", "python tools/readme_blocks.py --write shove-slip", shove_slip),
    Block("pure-pursuit", "python tools/readme_blocks.py --write pure-pursuit", pure_pursuit),
    Block("times", "python tools/bench_commands.py single", adapter=verbatim),
    Block("batch-times", "python tools/bench_commands.py batch", adapter=verbatim),
    Block("bench-batch", "python tools/bench_batch.py --end-to-end", adapter=bench_batch),
    Block("bench-recording", "python tools/bench_recording.py"),
    Block("verdict-seeds", "python tools/compare_verdicts.py study_s0/study.json "
          "study_s1/study.json study_s2/study.json", adapter=compare_verdicts,
          note="three studies `twmr-mj study --out study_sN/ --seed N`, N = 0, 1, 2, on the "
               "2-core machine shared with other work"),
    Block("study-discretisation", "twmr-mj study --out study/",
          note="the default study with its Pareto and discretisation parts, 2-core machine "
               "shared with other work"),
    Block("adaptive", "python tools/readme_blocks.py --write adaptive", adaptive),
    Block("policy", "python tools/readme_blocks.py --write policy", policy),
)
BY_NAME = {b.name: b for b in BLOCKS}


class _Parsed(Exception):
    """Raised by the patched ``parse_args`` once a tool's arguments parsed (nothing ran)."""


def command_error(command: str) -> str | None:
    """Why ``command`` would not start (None: it would): its program does not exist, or its
    arguments do not parse. ``python tools/X.py ARGS`` runs X's ``main()`` up to its
    ``parse_args`` (patched to stop there); ``twmr-mj ARGS`` parses with the CLI's parser."""
    import contextlib
    import importlib.util
    import io
    from unittest import mock

    argv = shlex.split(command)
    if argv[:1] == ["twmr-mj"]:
        from twmr_mj import cli

        try:
            with contextlib.redirect_stderr(io.StringIO()) as err:
                cli.build_parser().parse_args(argv[1:])
        except SystemExit:
            return f"`{command}`: {err.getvalue().strip()}"
        return None
    if len(argv) < 2 or argv[0] != "python":
        return f"`{command}`: expected `python tools/X.py ...` or `twmr-mj ...`"
    path = ROOT / argv[1]
    if not path.is_file():
        return f"`{command}`: no {argv[1]}"
    spec = importlib.util.spec_from_file_location(f"_readme_tool_{path.stem}", path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    original = argparse.ArgumentParser.parse_args

    def parse_then_stop(self: argparse.ArgumentParser, *a: object, **k: object) -> None:
        original(self, *a, **k)  # type: ignore[call-overload]
        raise _Parsed

    try:
        with mock.patch.object(argparse.ArgumentParser, "parse_args", parse_then_stop), \
                mock.patch.object(sys, "argv", [str(path), *argv[2:]]), \
                contextlib.redirect_stderr(io.StringIO()) as err:
            module.main()
    except _Parsed:
        return None
    except SystemExit:
        return f"`{command}`: {err.getvalue().strip()}"
    return f"`{command}`: {argv[1]} ran without parsing arguments"


def content(block: Block) -> str:
    """A made block's content, made now; a measured block's from running its command."""
    if block.make is not None:
        return block.make()
    if block.adapter is None:
        raise SystemExit(f"readme_blocks: {block.name} is measured and edited by hand from "
                         f"`{block.command}`; keep its first line")
    from twmr_mj import readme_block

    argv = shlex.split(block.command)
    if argv[0] == "python":
        argv[0] = sys.executable
    done = subprocess.run(argv, cwd=ROOT, capture_output=True, text=True, check=False)
    if done.returncode != 0:
        raise SystemExit(f"readme_blocks: `{block.command}` exited {done.returncode}")
    line = readme_block.measured_line(block.command, datetime.date.today().isoformat(),
                                      block.note)
    return line + "\n" + block.adapter(done.stdout)


def check(readme: Path, names: list[str]) -> int:
    """Compare each made block with a fresh one; 1 when one differs or is missing."""
    from twmr_mj import readme_block

    text = readme.read_text(encoding="utf-8")
    bad = 0
    for name in names:
        block = BY_NAME[name]
        have = readme_block.read_block(text, name)
        if have is None:
            print(f"{readme}: no block {name}", file=sys.stderr)
            bad = 1
        elif block.measured:
            line = readme_block.parse_measured(have)
            problem = ("no 'Measured by' line" if line is None else
                       command_error(line[0]) or
                       (None if line[0] == block.command else
                        f"measured by `{line[0]}`, not its command `{block.command}`"))
            if problem:
                print(f"{readme}: block {name}: {problem}", file=sys.stderr)
                bad = 1
        elif have != content(block):
            print(f"{readme}: block {name} differs from `{block.command}`", file=sys.stderr)
            bad = 1
    return bad


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    g = ap.add_mutually_exclusive_group(required=True)
    g.add_argument("--list", action="store_true")
    g.add_argument("--check", nargs="*", metavar="NAME",
                   help="these blocks (default: every block but the slow ones) against a fresh "
                        "run (measured blocks: their 'Measured by' line)")
    g.add_argument("--write", nargs="+", metavar="NAME", choices=list(BY_NAME))
    g.add_argument("--print", nargs=1, metavar="NAME", choices=list(BY_NAME), dest="show")
    ap.add_argument("--readme", type=Path, default=README)
    args = ap.parse_args()
    unknown = [n for n in args.check or () if n not in BY_NAME]
    if unknown:
        ap.error(f"--check {unknown[0]}: no such block (expected one of {', '.join(BY_NAME)})")
    if args.list:
        for b in BLOCKS:
            print(f"{b.name:<22} {'measured' if b.measured else 'made':<9} {b.command}")
        return 0
    if args.show:
        print(content(BY_NAME[args.show[0]]))
        return 0
    if args.write:
        from twmr_mj import readme_block

        for name in args.write:
            readme_block.replace_block(args.readme, name, content(BY_NAME[name]))
            print(f"wrote block {name} into {args.readme}", file=sys.stderr)
        return 0
    return check(args.readme, args.check or [b.name for b in BLOCKS if not b.slow])


if __name__ == "__main__":
    raise SystemExit(main())
