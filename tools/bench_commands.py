"""Typical times of the README's commands, measured here: each command a fresh `twmr-mj`
process, its wall time and its CPU time (the process and its children, from
``resource.getrusage(RUSAGE_CHILDREN)``; for the sweep wall time only, since its pool's
workers are the forkserver's children, which that count misses), with the load average.

    python tools/bench_commands.py single     # scenario spiral, compare circle --plot, validate
    python tools/bench_commands.py batch      # sweep spiral -n 30 and what it implies

Prints Markdown bullets (the README's ``times`` and ``batch-times`` blocks are this output,
``python tools/readme_blocks.py --write times batch-times``). On a machine shared with other
work the wall times are upper bounds; the CPU times count only the command's own work.
``batch`` extrapolates from the sweep's measured seconds per run (start-up included, so an
upper bound for longer batches): a ``sweep -n 500`` (1,000 runs) and the README's 30 x 30
tune on three scenarios (2,700 runs).
"""

from __future__ import annotations

import argparse
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

SINGLE = (
    ("scenario spiral", ["scenario", "spiral"]),
    ("compare circle --plot", ["compare", "circle", "--plot", "{tmp}"]),
    ("validate", ["validate"]),
)
SWEEP_DRAWS = 30
"""``sweep spiral -n 30``: 60 runs of 30 s (two controllers)."""
EXTRAPOLATE = (("sweep -n 500 (1,000 runs)", 1000),
               ("the 30 x 30 tune on three scenarios (2,700 runs)", 2700))


def twmr_mj() -> str:
    """The ``twmr-mj`` script beside this interpreter (else the one on PATH)."""
    here = Path(sys.executable).parent / "twmr-mj"
    found = str(here) if here.exists() else shutil.which("twmr-mj")
    if found is None:
        raise SystemExit("bench_commands: no twmr-mj script beside the interpreter or on PATH")
    return found


def timed(argv: list[str]) -> tuple[float, float]:
    """(wall, CPU) seconds of one command run to its end (exit code 0 required)."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    done = subprocess.run(argv, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                          check=False)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if done.returncode != 0:
        raise SystemExit(f"bench_commands: {' '.join(argv)} exited {done.returncode}: "
                         f"{done.stderr.strip().splitlines()[-1:]}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu


def single(exe: str, tmp: str) -> list[str]:
    lines = []
    for label, args in SINGLE:
        wall, cpu = timed([exe, *(a.format(tmp=tmp) for a in args)])  # stderr a pipe: no bar
        lines.append(f"- `twmr-mj {label}`: {wall:.1f} s wall, {cpu:.1f} s CPU "
                     f"(load average {os.getloadavg()[0]:.1f})")
    return lines


def batch(exe: str, tmp: str) -> list[str]:
    runs = 2 * SWEEP_DRAWS
    wall, cpu = timed([exe, "sweep", "spiral", "-n", str(SWEEP_DRAWS),
                       "--plot", str(Path(tmp) / "sweep.png")])
    per_run = wall / runs
    del cpu  # the pool's workers are the forkserver's children: not in RUSAGE_CHILDREN
    lines = [f"- `twmr-mj sweep spiral -n {SWEEP_DRAWS}` ({runs} runs of 30 s, "
             f"{os.cpu_count()} cores): {wall:.1f} s wall, {runs / wall:.1f} "
             f"runs/s, {per_run:.2f} s per run with the start-up "
             f"(load average {os.getloadavg()[0]:.1f})"]
    for label, n in EXTRAPOLATE:
        lines.append(f"- at that rate {label}: about {n * per_run / 60:.0f} minutes")
    return lines


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("which", choices=("single", "batch"))
    args = ap.parse_args()
    exe = twmr_mj()
    with tempfile.TemporaryDirectory() as tmp:
        os.chdir(tmp)  # nothing lands in the caller's folder (out/ defaults included)
        lines = single(exe, tmp) if args.which == "single" else batch(exe, tmp)
    print("\n".join(lines))


if __name__ == "__main__":
    main()
