"""Mutation testing of chosen modules with mutmut 3.10, within a time budget; score per module.

    python tools/mutation.py [MODULE ...] [--budget SECONDS] [--max-children 1] [--diffs]
    python tools/mutation.py --sample N --seed S [--floor PCT] [MODULE ...]

MODULE is a path (``twmr_mj/controllers/sliding.py``), a dotted name
(``twmr_mj.controllers.sliding``) or a short name (``sliding``, ``controllers/sliding``);
the default is every module of :data:`TARGETS` (the modules that carry the thesis and the
physics). Each must be in ``only_mutate`` of ``[tool.mutmut]`` in ``pyproject.toml``, which
also names the unit tests that are run against the mutants (tests/README.md). For reproduce.py
and tuning/tune.py only the functions in scope are counted: the verdicts and the tuning cost.

Full mode (no ``--sample``): runs every mutant of the modules and prints killed / all per
module, counted on *all* the modules' mutants (a mutant the budget left unchecked counts as
not killed, and the table says how many there are). Then the survivors' names, with
``--diffs`` their diffs. ``--resume`` runs only the mutants not killed before (no verdict yet,
survived, no test reached them): to go on where a budget stopped, or to recheck the survivors
after adding tests. (mutmut
itself drops verdicts when ``[tool.mutmut]`` or an existing test file changes; those show as
"not checked" afterwards, and the next ``--resume`` runs them.)

Sampled mode: ``--sample N --seed S`` draws N mutants of the modules with
``random.Random(S)`` from their sorted names (same seed and same source, same sample), runs
exactly those (again, whatever an earlier run said) and prints the score of the sample;
``--floor PCT`` exits with code 1 and one line on stderr when it is below PCT percent. CI runs
this (``.ci/run``).

How it drives mutmut (read in mutmut 3.10's ``__main__.py``): ``mutmut run NAME ...`` runs
exactly the named mutants (names or fnmatch globs), re-running those that have a verdict;
``mutmut run`` without names would run every unchecked mutant of every module in
``only_mutate``. So the names are needed before the run: the mutants are generated first, by
the same steps ``mutmut run`` starts with (copy the source to ``mutants/``, write the mutated
files and their ``.meta`` files, in which every mutant has its exit code, None until run), and
read from the ``.meta`` files. Exit codes 1 and 3 are kills (a test failed), 36 and SIGXCPU
timeouts (counted as killed: the mutant made the tests hang), 37 caught by the type checker;
0 survived, 33 no test reaches it, None not checked. When the budget ends, mutmut gets SIGINT,
which makes it stop its workers; the verdicts it has saved stay.

Exit codes: 0 done, 1 sampled score below ``--floor``, 2 a usage error or mutmut failed.
"""

from __future__ import annotations

import argparse
import fnmatch
import json
import os
import random
import signal
import subprocess
import sys
import time
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MUTANTS = ROOT / "mutants"
MUTMUT = [sys.executable, "-c", "from mutmut.__main__ import cli; cli()"]

TARGETS: dict[str, tuple[str, ...]] = {
    "twmr_mj/params.py": (),
    "twmr_mj/analytic.py": (),
    "twmr_mj/analytic_plant.py": (),
    "twmr_mj/plant.py": (),
    "twmr_mj/references.py": (),
    "twmr_mj/controllers/backstepping.py": (),
    "twmr_mj/controllers/sliding.py": (),
    "twmr_mj/controllers/adaptive.py": (),
    "twmr_mj/controllers/fuzzy.py": (),
    "twmr_mj/estimator.py": (),
    "twmr_mj/metrics.py": (),
    "twmr_mj/actuator.py": (),
    "twmr_mj/angles.py": (),
    "twmr_mj/scenario.py": (),
    "twmr_mj/loop.py": (),
    "twmr_mj/reproduce.py": ("x_improvement", "x__short_holds", "x__cell", "x__failed"),
    "twmr_mj/tuning/tune.py": ("x_penalised_metrics", "xǁCostSpecǁ*"),
}
"""Module -> the functions counted (mutmut's mangled names, fnmatch globs; empty: all)."""

KILLED = {1, 3, 36, 37, 24, -24, 152, 255}
"""mutmut exit codes of a detected mutant: a test failed (1, 3), a timeout (36, SIGXCPU),
the type checker (37)."""

STATUS = {0: "survived", 33: "no tests", 5: "no tests", 34: "skipped", None: "not checked",
          2: "interrupted", -11: "segfault", -9: "segfault"}

GENERATE = """
import os
import mutmut.__main__ as mm
from mutmut.mutation.trampoline import set_mutant_under_test
set_mutant_under_test("mutant_generation")
mm.config()
os.makedirs(mm.get_mutants_dir(), exist_ok=True)
mm.copy_src_dir()
mm.copy_also_copy_files()
mm.setup_source_paths()
mm.store_lines_covered_by_tests()
stats = mm.create_mutants({children})
print(f"generated: {{stats.mutated}} files mutated, {{stats.unmodified}} unchanged")
"""
"""The first steps of mutmut 3.10's ``_run`` (``__main__.py``), up to the mutants' .meta files."""


class MutationError(RuntimeError):
    """Bad arguments or a mutmut run that failed: one line."""


@dataclass
class Module:
    """One target module: its path, mutmut's dotted prefix, the functions counted."""

    path: str
    scope: tuple[str, ...] = ()
    codes: dict[str, int | None] = field(default_factory=dict)

    @property
    def dotted(self) -> str:
        return self.path.removesuffix(".py").replace("/", ".")

    def owns(self, key: str) -> bool:
        """Is this mutant name one of this module's counted mutants?"""
        prefix = self.dotted + "."
        if not key.startswith(prefix):
            return False
        func = key[len(prefix):].partition("__mutmut_")[0]
        return not self.scope or any(fnmatch.fnmatchcase(func, p) for p in self.scope)

    def load(self) -> None:
        meta = MUTANTS / (self.path + ".meta")
        try:
            codes = json.loads(meta.read_text(encoding="utf-8"))["exit_code_by_key"]
        except (OSError, ValueError, KeyError) as exc:
            raise MutationError(f"{meta}: no mutants ({exc})") from exc
        self.codes = {k: v for k, v in codes.items() if self.owns(k)}


def only_mutate() -> list[str]:
    doc = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))
    return list(doc["tool"]["mutmut"]["only_mutate"])


def resolve(names: list[str]) -> list[Module]:
    """Module arguments to target modules (paths, dotted or short names)."""
    configured = only_mutate()
    if not names:
        return [Module(p, s) for p, s in TARGETS.items()]
    out = []
    for name in names:
        cand = name.replace(".", "/").removesuffix("/py") if not name.endswith(".py") else name
        cand = cand.removesuffix(".py") + ".py"
        matches = [p for p in configured if p == cand or p.endswith("/" + cand)]
        if len(matches) != 1:
            raise MutationError(
                f"module {name!r}: expected one of only_mutate in pyproject.toml "
                f"({', '.join(configured)}); {len(matches)} match")
        out.append(Module(matches[0], TARGETS.get(matches[0], ())))
    return out


def generate(children: int, log: Path) -> None:
    """Write the mutants and their .meta files (no test is run)."""
    with log.open("a", encoding="utf-8") as f:
        r = subprocess.run([sys.executable, "-c", GENERATE.format(children=children)],
                           cwd=ROOT, stdout=f, stderr=subprocess.STDOUT, check=False)
    if r.returncode != 0:
        raise MutationError(f"generating the mutants failed (exit {r.returncode}); see {log}")


def run_mutmut(names: list[str], children: int, deadline: float, log: Path,
               verbose: bool) -> bool:
    """``mutmut run`` on the named mutants until done or the deadline; True if it finished."""
    if not names:
        return True
    cmd = [*MUTMUT, "run", "--max-children", str(children), *names]
    with log.open("a", encoding="utf-8") as f:
        proc = subprocess.Popen(cmd, cwd=ROOT, stdout=None if verbose else f,
                                stderr=subprocess.STDOUT if not verbose else None,
                                start_new_session=True)
        try:
            code = proc.wait(timeout=max(deadline - time.monotonic(), 1.0))
        except subprocess.TimeoutExpired:
            _stop(proc)
            return False
        finally:
            if proc.poll() is None:  # interrupted (Ctrl-C, SIGTERM): stop mutmut too
                _stop(proc)
    if code != 0:
        raise MutationError(f"mutmut run failed (exit {code}); see {log}")
    return True


def _stop(proc: subprocess.Popen[bytes]) -> None:
    """SIGINT to mutmut's process group (it stops its workers and keeps the verdicts it has),
    SIGKILL after 60 s."""
    try:
        os.killpg(proc.pid, signal.SIGINT)
        proc.wait(timeout=60)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
    except ProcessLookupError:
        pass
    for pid in _group_members(proc.pid):  # forked workers left behind
        try:
            os.kill(pid, signal.SIGKILL)
        except ProcessLookupError:
            pass


def _group_members(pgid: int) -> list[int]:
    out = []
    for d in Path("/proc").glob("[0-9]*"):
        try:
            if os.getpgid(int(d.name)) == pgid:
                out.append(int(d.name))
        except (ProcessLookupError, PermissionError, ValueError):
            continue
    return out


def status(code: int | None) -> str:
    return "killed" if code in KILLED else STATUS.get(code, f"exit {code}")


def table(rows: list[tuple[str, dict[str, int | None]]]) -> str:
    """Markdown table: module, mutants, killed, survived, not checked, other, score."""
    lines = ["| module | mutants | killed | survived | not checked | other | score |",
             "|---|---:|---:|---:|---:|---:|---:|"]
    tot = [0, 0, 0, 0, 0]
    for name, codes in rows:
        n = len(codes)
        k = sum(status(c) == "killed" for c in codes.values())
        s = sum(status(c) == "survived" for c in codes.values())
        u = sum(c is None for c in codes.values())
        o = n - k - s - u
        for i, v in enumerate((n, k, s, u, o)):
            tot[i] += v
        lines.append(f"| {name} | {n} | {k} | {s} | {u} | {o} | {pct(k, n)} |")
    if len(rows) > 1:
        lines.append(f"| all | {tot[0]} | {tot[1]} | {tot[2]} | {tot[3]} | {tot[4]} | "
                     f"{pct(tot[1], tot[0])} |")
    return "\n".join(lines)


def pct(k: int, n: int) -> str:
    return f"{100 * k / n:.1f} %" if n else "-"


def show(name: str) -> str:
    r = subprocess.run([*MUTMUT, "show", name], cwd=ROOT, capture_output=True, text=True,
                       check=False)
    return r.stdout.rstrip()


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("modules", nargs="*", help="module paths or names (default: the thesis's)")
    ap.add_argument("--budget", type=float, default=1800.0,
                    help="wall-time budget in seconds, generation included (default 1800)")
    ap.add_argument("--max-children", type=int, default=1, help="mutmut workers (default 1)")
    ap.add_argument("--resume", action="store_true",
                    help="full mode: run only the mutants not killed before")
    ap.add_argument("--sample", type=int, help="run a sample of N mutants across the modules")
    ap.add_argument("--seed", type=int, default=0, help="seed of the sample (default 0)")
    ap.add_argument("--floor", type=float, help="exit 1 when the sampled score is below PCT %%")
    ap.add_argument("--diffs", action="store_true", help="print the survivors' diffs")
    ap.add_argument("--verbose", action="store_true", help="show mutmut's own output")
    args = ap.parse_args(argv)
    try:
        if args.sample is not None and args.sample < 1:
            raise MutationError(f"--sample {args.sample}: expected >= 1")
        if args.floor is not None and args.sample is None:
            raise MutationError("--floor applies to a sampled run: give --sample N")
        if args.budget <= 0 or args.max_children < 1:
            raise MutationError("--budget and --max-children: expected > 0")
        return _main(args)
    except MutationError as exc:
        print(f"mutation: {exc}", file=sys.stderr)
        return 2


def _terminate(signum: int, frame: object) -> None:
    """SIGTERM / SIGHUP: leave through the ``finally`` that stops mutmut's process group."""
    raise SystemExit(128 + signum)


def _main(args: argparse.Namespace) -> int:
    signal.signal(signal.SIGTERM, _terminate)
    signal.signal(signal.SIGHUP, _terminate)
    start = time.monotonic()
    deadline = start + args.budget
    modules = resolve(args.modules)
    MUTANTS.mkdir(exist_ok=True)
    log = MUTANTS / "mutation-tool.log"
    log.write_text("", encoding="utf-8")
    generate(args.max_children, log)
    for m in modules:
        m.load()
    every = sorted(k for m in modules for k in m.codes)
    if args.sample is not None:
        chosen = random.Random(args.seed).sample(every, min(args.sample, len(every)))
        names = sorted(chosen)
    elif args.resume:
        names = [k for m in modules for k, c in m.codes.items() if status(c) != "killed"]
    else:
        names = every
    finished = run_mutmut(names, args.max_children, deadline, log, args.verbose)
    for m in modules:
        m.load()
    elapsed = time.monotonic() - start
    if args.sample is not None:
        return _report_sample(args, modules, set(names), finished, elapsed)
    print(table([(m.path, m.codes) for m in modules]))
    print(f"\n{len(names)} mutants run in {elapsed:.0f} s"
          + ("" if finished else f" (budget of {args.budget:.0f} s reached: run again)"))
    survivors = [k for m in modules for k, c in sorted(m.codes.items())
                 if c is not None and status(c) != "killed"]
    if survivors:
        print(f"\nnot killed ({len(survivors)}):")
        for k in survivors:
            code = next(m.codes[k] for m in modules if k in m.codes)
            print(f"  {k}  [{status(code)}]")
            if args.diffs:
                print("    " + show(k).replace("\n", "\n    "))
    return 0


def _report_sample(args: argparse.Namespace, modules: list[Module], names: set[str],
                   finished: bool, elapsed: float) -> int:
    rows = [(m.path, {k: c for k, c in m.codes.items() if k in names}) for m in modules]
    print(table([r for r in rows if r[1]]))
    codes = {k: c for _, r in rows for k, c in r.items()}
    killed = sum(status(c) == "killed" for c in codes.values())
    score = 100 * killed / len(codes)
    print(f"\nsample of {len(codes)} mutants (seed {args.seed}), {elapsed:.0f} s: "
          f"{killed} killed, score {score:.1f} %"
          + ("" if finished else f" (budget of {args.budget:.0f} s reached)"))
    for k, c in sorted(codes.items()):
        if status(c) != "killed":
            print(f"  {k}  [{status(c)}]")
            if args.diffs:
                print("    " + show(k).replace("\n", "\n    "))
    if args.floor is not None and score < args.floor:
        print(f"mutation: sampled score {score:.1f} % ({killed}/{len(codes)}, seed {args.seed}) "
              f"is below the floor of {args.floor:g} %", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
