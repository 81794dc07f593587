"""Benchmark: what recording costs (issues 6 and 18), ratios measured in one run:

    python tools/bench_recording.py [--scenario spiral] [--repeats 3] [--long 600]

1. A 30 s run, every case interleaved, best of ``--repeats`` (noise only ever adds time), as
   wall time and CPU time (``time.process_time``: every thread of the process) against a plain
   run: ``--save`` (rerun .rrd at the default 50 Hz display rate, file closed and renamed);
   ``--record`` (MCAP) at every control step (1 kHz) and at 100 Hz. Targets: ``--save`` at most
   +10 %, ``--record`` at 1 kHz at most 1.5x.
2. The candidates for the MCAP writer at 1 kHz, measured beside them: the writer of
   ``--before`` (``mcap``'s per-message ``Writer``, loaded from that git revision), the
   foxglove-sdk's MCAP sink fed with the same numpy-encoded messages (``Channel.log`` per
   message, Rust underneath), and the batched writer at zstd level 3 instead of -1.
   CPU time counts every thread (rerun's and the MCAP writer's background threads too); on a
   shared machine wall time moves with the neighbours' load, CPU time much less.
3. Peak RSS (``resource.getrusage(RUSAGE_CHILDREN).ru_maxrss`` in a wrapper process whose only
   child is the ``twmr-mj`` command), wall time and file size of a ``--long``-second
   (10-minute) simulated run: plain, ``--save``, ``--record`` at 1 kHz and at 100 Hz.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from types import ModuleType
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from twmr_mj import loop, scenario  # noqa: E402
from twmr_mj.recorders.mcap_sink import McapFile, McapRecorder  # noqa: E402
from twmr_mj.recorders.rerun_sink import DISPLAY_RATE, RerunSession  # noqa: E402

WRAPPER = """
import json, resource, subprocess, sys, time
t = time.perf_counter()
rc = subprocess.run(sys.argv[1:], stdout=subprocess.DEVNULL).returncode
wall = time.perf_counter() - t
print(json.dumps({"rc": rc, "wall": wall,
                  "peak_rss_mb": resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024}))
"""
BEFORE = "4c1bbb7"
"""The revision whose MCAP writer was mcap's per-message Writer (main before issue 18)."""


def legacy_mcap(rev: str) -> ModuleType | None:
    """``twmr_mj/recorders/mcap_sink.py`` as it was at ``rev`` (None: not a git checkout)."""
    try:
        src = subprocess.run(["git", "-C", str(ROOT), "show",
                              f"{rev}:twmr_mj/recorders/mcap_sink.py"],
                             capture_output=True, text=True, check=True).stdout
    except (OSError, subprocess.CalledProcessError):
        return None
    spec = importlib.util.spec_from_loader("legacy_mcap_sink", loader=None)
    assert spec is not None
    mod = importlib.util.module_from_spec(spec)
    exec(compile(src, f"{rev}:mcap_sink.py", "exec"), mod.__dict__)
    return mod


def cases(sc: scenario.Scenario, folder: Path, before: str
          ) -> dict[str, tuple[str, Callable[[], Any], Path | None]]:
    """label, run, output file of every case."""
    out: dict[str, tuple[str, Callable[[], Any], Path | None]] = {}

    def plain() -> None:
        loop.run(sc)

    def save() -> None:
        session = RerunSession(save=folder / "save.rrd", force=True)
        loop.run(sc, recorders=[session.recorder()])
        session.close()

    def record(rate: float | None, name: str) -> Callable[[], None]:
        def run() -> None:
            loop.run(sc, recorders=[McapRecorder(folder / name, rate=rate, force=True)])
        return run

    out["plain"] = ("plain run", plain, None)
    out["save"] = (f"--save (rerun, {DISPLAY_RATE:g} Hz)", save, folder / "save.rrd")
    out["record"] = ("--record (MCAP, 1 kHz)", record(None, "r1k.mcap"), folder / "r1k.mcap")
    out["record100"] = ("--record --record-rate 100", record(100.0, "r100.mcap"),
                        folder / "r100.mcap")

    legacy = legacy_mcap(before)
    if legacy is not None:
        def old() -> None:
            loop.run(sc, recorders=[legacy.McapRecorder(folder / "old.mcap", force=True)])
        out["legacy"] = (f"  {before}: mcap's Writer, per message", old, folder / "old.mcap")

    try:
        from twmr_mj.recorders.foxglove_live import FoxgloveRecorder, foxglove_sdk_mcap
    except ImportError:
        pass
    else:
        def sdk() -> None:
            path = folder / "sdk.mcap"
            path.unlink(missing_ok=True)
            context, writer = foxglove_sdk_mcap(path)
            loop.run(sc, recorders=[FoxgloveRecorder(context, rate=None,
                                                     on_send=writer.flush)])
            writer.close()
        out["sdk"] = ("  foxglove-sdk MCAP sink, per message", sdk, folder / "sdk.mcap")

    try:  # (absent before issue 18: the script also runs on an older checkout)
        from twmr_mj.recorders import mcap_batch
    except ImportError:
        return out

    def level3() -> None:
        f = McapFile(folder / "l3.mcap", force=True)
        writer = f.writer
        writer._zstd = mcap_batch.zstandard.ZstdCompressor(level=3)
        loop.run(sc, recorders=[f.recorder()])
        f.close()
    out["level3"] = (f"  batched, zstd level 3 (not {mcap_batch.ZSTD_LEVEL})", level3,
                     folder / "l3.mcap")
    return out


def timed(runs: dict[str, tuple[str, Callable[[], Any], Path | None]], repeats: int
          ) -> dict[str, tuple[float, float, float]]:
    """Best (wall, process CPU, this thread's CPU) of each case [s]."""
    best = {k: (float("inf"),) * 3 for k in runs}
    runs["plain"][1]()  # warm up: compiled model cache, fuzzy tables, imports
    for _ in range(repeats):
        for key, (_, fn, _) in runs.items():
            w, c, m = time.perf_counter(), time.process_time(), time.thread_time()
            fn()
            got = (time.perf_counter() - w, time.process_time() - c, time.thread_time() - m)
            best[key] = tuple(min(a, b) for a, b in zip(best[key], got, strict=True))
    return best


def peak_rss(args: list[str], cwd: Path) -> dict[str, float]:
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    cmd = [sys.executable, "-c", WRAPPER, sys.executable, "-m", "twmr_mj.cli", *args]
    out = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, check=True)
    doc: dict[str, float] = json.loads(out.stdout)
    if doc["rc"] != 0:
        raise RuntimeError(f"{' '.join(args)}: exit code {doc['rc']}")
    return doc


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--scenario", default="spiral")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--long", type=float, default=600.0, help="simulated seconds (default 600)")
    ap.add_argument("--before", default=BEFORE, help="git revision of the old MCAP writer")
    ap.add_argument("--skip-rss", action="store_true")
    args = ap.parse_args()

    sc = scenario.load(args.scenario, ["duration=30"])
    with tempfile.TemporaryDirectory(prefix="twmr-bench-") as tmp:
        folder = Path(tmp)
        runs = cases(sc, folder, args.before)
        best = timed(runs, args.repeats)
        n = round(sc.duration / sc.control_dt)
        print(f"{sc.name} {sc.controller} + {sc.estimator}, {sc.duration:g} s simulated at "
              f"{1 / sc.control_dt:g} Hz ({n} steps), best of {args.repeats}; ratios to the "
              "plain run")
        print(f"{'case':<40} {'wall':>7} {'ratio':>6} {'CPU':>7} {'ratio':>6} "
              f"{'thread':>7} {'ratio':>6} {'file':>8}")
        w0, c0, m0 = best["plain"]
        for key, (label, _, path) in runs.items():
            w, c, m = best[key]
            size = f"{path.stat().st_size / 1e6:.1f} MB" if path is not None else ""
            print(f"{label:<40} {w:6.3f}s {w / w0:5.2f}x {c:6.3f}s {c / c0:5.2f}x "
                  f"{m:6.3f}s {m / m0:5.2f}x {size:>8}")
            if key == "record100":
                print("candidates for the writer (1 kHz):")
        print("(CPU: every thread of the process; thread: the simulation's own thread, what a "
              "run takes with a core free for the writers' background threads)")
        for key, label, limit in (("save", "--save", 1.10), ("record", "--record 1 kHz", 1.5)):
            w, c, m = (a / b for a, b in zip(best[key], best["plain"], strict=True))
            print(f"target {label} <= x{limit:g}: wall x{w:.2f}, CPU x{c:.2f}, thread x{m:.2f} "
                  f"({'met' if c <= limit else 'NOT met'} in CPU)")

        if args.skip_rss:
            return
        dur = f"{args.long:g}"
        base = ["scenario", args.scenario, "--json", "--duration", dur]
        long_cases = (("plain", [], None), ("--save", ["--save", "l.rrd"], "l.rrd"),
                      ("--record 1 kHz", ["--record", "l1k.mcap"], "l1k.mcap"),
                      ("--record 100 Hz", ["--record", "l100.mcap", "--record-rate", "100"],
                       "l100.mcap"))
        print(f"\n{dur} s simulated, each a fresh `twmr-mj scenario` process:")
        print(f"{'case':<18} {'peak RSS':>9} {'wall':>8} {'ratio':>6} {'file':>9}")
        plain_wall = None
        for label, extra, name in long_cases:
            doc = peak_rss([*base, *extra], folder)
            plain_wall = plain_wall or doc["wall"]
            size = f"{(folder / name).stat().st_size / 1e6:.0f} MB" if name else ""
            print(f"{label:<18} {doc['peak_rss_mb']:7.1f}MB {doc['wall']:7.1f}s "
                  f"{doc['wall'] / plain_wall:5.2f}x {size:>9}")


if __name__ == "__main__":
    main()
