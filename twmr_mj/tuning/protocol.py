"""The comparison study's tuning protocol: one shared outer loop, inner loops tuned behind it.

The first round tuned each controller's whole vector (outer backstepping gains + inner loop)
on one run from one initial offset. Its BSMC-vs-BFSMC verdicts followed the outer loop: on
the spiral, swapping only the backstepping gains flipped the winner. This protocol isolates
the inner loop (DESIGN.md, "Comparisons are experiments"):

1. **Outer loop, once per trajectory.** PSO over (k1, k2, k3) (eq 4.18) with both inner loops
   at their hand-set gains, cost = the mean over both controllers and the tuning draws. Neither
   contestant's tuned gains shape it. ``OUTER_PSO_SEEDS`` PSO seeds, the best kept.
2. **Inner loops behind that frozen outer loop.** PSO over each controller's own gains only
   (BSMC: beta_v, beta_w, k_v, k_w, alpha, d = 5; BFSMC: beta_v, beta_w, k_s_v, k_sdot_v,
   k_u_v, k_s_w, k_sdot_w, k_u_w, d = 8), with a budget proportional to the search dimension:
   ``particles = d + 6`` and as many iterations as give ``EVALS_PER_DIM`` x d evaluations
   (:func:`budget`). ``INNER_PSO_SEEDS`` (three) PSO seeds per controller and trajectory; the
   best is kept and the spread across seeds (cost and gains) is written into the gains file.
3. **Cost = ITAE (the thesis's) averaged over a fixed set of draws** (:data:`TUNING_DRAWS`:
   four initial offsets, each with its own noise seed), not one run. The draws are fixed
   (not taken from the study's ``--seed``) and differ from the study's evaluation draws (a
   Latin hypercube), so the study evaluates on draws the tune never saw.
4. **Bounds.** A gain within 1 % of a bound (in log10 space, where PSO searches) is flagged in
   the gains file. Bounds that bound in the first round were widened where physics allows
   (:func:`protocol_vector`): k2's upper bound 60 -> 200 (every first-round BFSMC tune ended
   on 60; the yaw channel saturates first, which the motors, not the bound, should decide);
   BFSMC k_s_v, k_s_w 0.12-100 -> 0.01-200 (200 keeps 1.5 k_u k_s dt < 2 for k_u <= 6, the
   discrete surface's no-overshoot condition in ``gains.py`` note (c); spiral's k_s_w ended on
   0.12 and k_s_v on 100).

Files (``write_protocol_files``): ``<trajectory>_outer.toml`` (the shared backstepping gains)
and ``<trajectory>_<controller>.toml`` (the same backstepping table plus the inner gains, so a
scenario naming the file runs behind the shared outer loop), with ``[tuning]`` saying all of
the above; convergence JSON/PNG beside each.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from twmr_mj.tuning import batch
from twmr_mj.tuning.gains import GainSpec, GainVector, apply_gains, gain_vector, save_gains
from twmr_mj.tuning.tune import (
    CostSpec,
    TuneConfig,
    TuneResult,
    _json_safe,
    convergence_plot,
    source_hash,
    tune_many,
)

__all__ = [
    "EVALS_PER_DIM",
    "INNER_PSO_SEEDS",
    "OUTER_PSO_SEEDS",
    "TUNING_DRAWS",
    "ProtocolResult",
    "budget",
    "on_bound",
    "protocol_vector",
    "retune",
    "tuning_set",
    "write_protocol_files",
]

TUNING_DRAWS: tuple[tuple[float, float, float, int], ...] = (
    (0.10, -0.10, 0.20, 1001),
    (-0.10, 0.10, -0.20, 1002),
    (0.10, 0.10, -0.20, 1003),
    (-0.10, -0.10, 0.20, 1004),
)
"""(x [m], y [m], theta [rad], noise seed) of the tuning draws: the half-fraction of a 2^3
factorial at two thirds of the study's offset box (|x|, |y| <= 0.15 m, |theta| <= 0.3 rad),
so that the tune sees every sign of every offset component once against each other."""
EVALS_PER_DIM = 20
"""Swarm evaluations per searched gain, each of ``len(TUNING_DRAWS)`` runs (the first round
gave 500 single-run evaluations to 8 and to 11 gains: 62 and 45 per gain, on one draw)."""
INNER_PSO_SEEDS = (0, 1, 2)
OUTER_PSO_SEEDS = (0,)
WIDENED = {"backstepping.k2": (1.0, 200.0), "bfsmc.k_s_v": (0.01, 200.0),
           "bfsmc.k_s_w": (0.01, 200.0)}
"""Bounds widened for this protocol (module docstring, point 4)."""
BOUND_TOLERANCE = 0.01
"""A gain is "on a bound" within this fraction of its log10 range."""


def budget(dim: int, evals_per_dim: int = EVALS_PER_DIM) -> tuple[int, int]:
    """(particles, iterations) for a d-dimensional search: d + 6 particles and the iterations
    that come closest to ``evals_per_dim`` x d evaluations (at least 2). Few particles and more
    iterations: the swarm needs iterations to contract (the first round's tunes were still
    improving at 25 iterations)."""
    if dim < 1 or evals_per_dim < 1:
        raise ValueError(f"budget: dim = {dim}, evals_per_dim = {evals_per_dim}: expected >= 1")
    particles = dim + 6
    iterations = max(2, round(evals_per_dim * dim / particles))
    return particles, iterations


def protocol_vector(part: str) -> GainVector:
    """The searched vector: ``outer`` (k1, k2, k3) or a controller's inner gains only, with
    the widened bounds of :data:`WIDENED`."""
    if part == "outer":
        base = gain_vector("bsmc")
        specs: tuple[GainSpec, ...] = tuple(s for s in base.specs if s.table == "backstepping")
        vec = GainVector("outer", specs)
    else:
        full = gain_vector(part)
        vec = GainVector(part, tuple(s for s in full.specs if s.table != "backstepping"))
    widened = [replace(s, lb=WIDENED[s.key][0], ub=WIDENED[s.key][1]) if s.key in WIDENED
               else s for s in vec.specs]
    return GainVector(vec.controller, tuple(widened))


def tuning_set(base: Mapping[str, Any], draws: Sequence[tuple[float, float, float, int]]
               = TUNING_DRAWS) -> tuple[dict[str, Any], ...]:
    """The base scenario dict once per tuning draw (initial offset and noise seed set; the
    name carries the draw so per-scenario costs stay apart)."""
    out = []
    for i, (x, y, th, seed) in enumerate(draws):
        d = dict(base)
        d["initial_offset"] = {"x": x, "y": y, "theta": th}
        d["seed"] = seed
        d["name"] = f"{base['name']}/{base['controller']}#{i}"
        out.append(d)
    return tuple(out)


def on_bound(vec: GainVector, gains: Mapping[str, Mapping[str, float]],
             tolerance: float = BOUND_TOLERANCE) -> dict[str, str]:
    """The gains within ``tolerance`` of their log10 range from a bound: ``{key: "lb"|"ub"}``."""
    out: dict[str, str] = {}
    for s in vec.specs:
        v = math.log10(gains[s.table][s.name])
        lo, hi = math.log10(s.lb), math.log10(s.ub)
        if v - lo <= tolerance * (hi - lo):
            out[s.key] = "lb"
        elif hi - v <= tolerance * (hi - lo):
            out[s.key] = "ub"
    return out


@dataclass
class ProtocolResult:
    """One trajectory's tunes: the shared outer loop and each inner loop over its seeds."""

    trajectory: str
    outer: list[TuneResult]
    inner: dict[str, list[TuneResult]]
    elapsed: float
    evals_per_dim: int = EVALS_PER_DIM

    @property
    def outer_best(self) -> TuneResult:
        return min(self.outer, key=lambda r: r.best_cost)

    def inner_best(self, controller: str) -> TuneResult:
        return min(self.inner[controller], key=lambda r: r.best_cost)

    def gains(self, controller: str) -> dict[str, dict[str, float]]:
        """The gains a controller runs with: the shared backstepping table and its best inner
        tune's table (what ``TRAJECTORY_CONTROLLER.toml`` holds)."""
        return {"backstepping": dict(self.outer_best.gains["backstepping"]),
                controller: dict(self.inner_best(controller).gains[controller])}


Progress = Callable[[str], None]


def retune(names: Sequence[str], handle: batch.ExecutorHandle | Any, *,
           controllers: Sequence[str] = ("bsmc", "bfsmc"),
           evals_per_dim: int = EVALS_PER_DIM,
           inner_seeds: Sequence[int] = INNER_PSO_SEEDS,
           outer_seeds: Sequence[int] = OUTER_PSO_SEEDS,
           engine: str = "auto", workdir: Path | None = None,
           log: Progress | None = None, overrides: Sequence[str] = ()
           ) -> dict[str, ProtocolResult]:
    """Run the protocol (module docstring) for the nominal scenarios ``names``.

    All outer-loop tunes run together (:func:`~twmr_mj.tuning.tune.tune_many`), then all inner
    tunes (every trajectory x controller x PSO seed) together, so each round is one large batch.

    Args:
        names: scenario names (each one's trajectory is tuned); their own gains are replaced
            by the hand-set defaults first (the protocol starts from the same point for both).
        handle: executor.
        controllers: the inner loops.
        evals_per_dim: evaluations per searched gain.
        inner_seeds, outer_seeds: PSO seeds.
        engine: ``batch`` or ``pool``.
        workdir: checkpoints go here (one per tune; an existing one is resumed).
        log: called with a line of text per finished phase and per round.
        overrides: ``--set`` items for every base scenario (e.g. a shorter duration in tests).

    Returns:
        Per name, its :class:`ProtocolResult`.
    """
    from twmr_mj import scenario as scenario_mod

    t0 = time.perf_counter()
    bases: dict[str, dict[str, dict[str, Any]]] = {}
    for name in names:
        bases[name] = {}
        for c in controllers:
            sc = scenario_mod.load(name, [f"controller={c}", *overrides]).as_dict()
            sc["gains"] = {k: dict(v) for k, v in scenario_mod.DEFAULTS["gains"].items()}
            bases[name][c] = sc
    cost = CostSpec("itae")

    def ck(label: str) -> Path | None:
        return workdir / f"{label}.checkpoint.json" if workdir is not None else None

    def progress(event: str, info: Mapping[str, Any]) -> None:
        if event == "iteration" and log is not None:
            log(f"  round {info['iteration']}/{info['iterations']} done, "
                f"{info['elapsed']:.0f} s")

    def phase(jobs: list[tuple[str, TuneConfig]]) -> dict[str, TuneResult]:
        if workdir is not None:
            workdir.mkdir(parents=True, exist_ok=True)
        res = tune_many([c for _, c in jobs], handle, checkpoints=[ck(k) for k, _ in jobs],
                        resume=workdir is not None, progress=progress, engine=engine)
        out = dict(zip([k for k, _ in jobs], res, strict=True))
        if log is not None:
            for k, r in out.items():
                n = len(r.config.scenarios)
                log(f"{k}: {r.config.particles} particles x {r.config.iterations} iterations x "
                    f"{n} runs, best mean ITAE {r.best_cost / n:.5g} (start "
                    f"{r.default_cost / n:.5g})")
        return out

    vec = protocol_vector("outer")
    particles, iterations = budget(len(vec), evals_per_dim)
    outer = phase([(f"{name}_outer_seed{seed}", TuneConfig(
        tuple(s for c in controllers for s in tuning_set(bases[name][c])), vec, cost,
        particles, iterations, seed)) for name in names for seed in outer_seeds])
    shared = {name: min((outer[f"{name}_outer_seed{s}"] for s in outer_seeds),
                        key=lambda r: r.best_cost).gains["backstepping"] for name in names}
    jobs = []
    for name in names:
        for c in controllers:
            vec = protocol_vector(c)
            particles, iterations = budget(len(vec), evals_per_dim)
            scs = tuning_set(apply_gains(bases[name][c], {"backstepping": shared[name]}))
            jobs += [(f"{name}_{c}_seed{seed}", TuneConfig(scs, vec, cost, particles,
                                                           iterations, seed))
                     for seed in inner_seeds]
    inner = phase(jobs)
    elapsed = time.perf_counter() - t0
    return {name: ProtocolResult(
        name, [outer[f"{name}_outer_seed{s}"] for s in outer_seeds],
        {c: [inner[f"{name}_{c}_seed{s}"] for s in inner_seeds] for c in controllers},
        elapsed, evals_per_dim) for name in names}


def _spread(results: Sequence[TuneResult]) -> dict[str, Any]:
    costs = [r.best_cost / len(r.config.scenarios) for r in results]
    keys = [k for r in results[:1] for k in r.config.vector.keys]
    xs = np.log10(np.array([r.x for r in results]))
    return {"pso_seeds": [r.config.seed for r in results], "mean_itae_per_seed": costs,
            "cost_spread_pct": (100.0 * (max(costs) - min(costs)) / min(costs)
                                if min(costs) > 0 else math.nan),
            "gain_log10_range": dict(zip(keys, np.ptp(xs, axis=0).tolist(), strict=True))}


def write_protocol_files(result: ProtocolResult, out_dir: Path, command: str = ""
                         ) -> list[Path]:
    """Write ``<trajectory>_outer.toml`` and ``<trajectory>_<controller>.toml`` (+ convergence
    JSON/PNG of the kept tunes) into ``out_dir``; returns the paths."""
    import json

    out_dir.mkdir(parents=True, exist_ok=True)
    name = result.trajectory
    common = {"protocol": "shared outer loop (twmr_mj.tuning.protocol)", "cost": "itae",
              "cost_averaged_over": [list(d) for d in TUNING_DRAWS],
              "evals_per_dim": result.evals_per_dim, "source_hash": source_hash(),
              "elapsed_all_trajectories_s": round(result.elapsed, 1)}
    if command:
        common["command"] = command
    paths: list[Path] = []
    best_outer = result.outer_best
    shared = best_outer.gains["backstepping"]

    def describe(r: TuneResult, results: Sequence[TuneResult], part: str) -> dict[str, Any]:
        c = r.config
        flags = on_bound(c.vector, r.gains)
        return {**common, "part": part, "scenarios": sorted({s.split("/")[0] for s in c.names}),
                "gains_searched": list(c.vector.keys), "particles": c.particles,
                "iterations": c.iterations, "evaluations": c.particles * c.iterations,
                "runs_per_evaluation": len(c.scenarios), "kept_pso_seed": c.seed,
                "mean_itae": r.best_cost / len(c.scenarios),
                "mean_itae_start": r.default_cost / len(c.scenarios),
                "on_bound": ", ".join(f"{k} ({v})" for k, v in flags.items()) or "none",
                "spread": _spread(results),
                "bounds": {k: [lo, hi] for k, lo, hi in zip(
                    c.vector.keys, c.vector.lb.tolist(), c.vector.ub.tolist(), strict=True)}}

    def emit(stem: str, gains: Mapping[str, Mapping[str, float]], r: TuneResult,
             results: Sequence[TuneResult], part: str, comment: list[str]) -> None:
        info = describe(r, results, part)
        info["controller"] = part
        spread = info.pop("spread")
        info["spread_cost_pct"] = spread["cost_spread_pct"]
        info["spread_mean_itae_per_seed"] = spread["mean_itae_per_seed"]
        info["spread_gain_log10_range"] = spread["gain_log10_range"]
        p = out_dir / f"{stem}.toml"
        save_gains(p, gains, info, comment)
        j = out_dir / f"{stem}.convergence.json"
        j.write_text(json.dumps(_json_safe({**r.summary(), "protocol": info,
                                            "all_seeds": [x.summary() for x in results]})),
                     encoding="utf-8")
        convergence_plot(r, out_dir / f"{stem}.convergence.png")
        paths.extend([p, j, out_dir / f"{stem}.convergence.png"])

    emit(f"{name}_outer", {"backstepping": shared}, best_outer, result.outer, "outer",
         [f"Shared outer loop (backstepping, eq 4.18) for {name}: PSO over k1, k2, k3 with",
          "both inner loops at their hand-set gains, ITAE averaged over both controllers and",
          "the four tuning draws (twmr_mj.tuning.protocol)."])
    for c, results in result.inner.items():
        best = result.inner_best(c)
        emit(f"{name}_{c}", result.gains(c), best, results, c,
             [f"Gains for {c} on {name} under the shared-outer-loop protocol: the",
              f"backstepping table is {name}_outer.toml's; PSO over {c}'s own gains only,",
              f"{len(results)} PSO seeds, the best kept (twmr_mj.tuning.protocol).",
              "A scenario names this file with  gains_file." + c
              + ' = "<path relative to the scenario>"'])
    return paths


NOMINAL = ("circle", "infinity", "spiral", "square", "stair")
"""The nominal scenarios whose trajectories the protocol tunes (the chapter-5 experiments
use their trajectory's files)."""


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m twmr_mj.tuning.protocol [--out DIR] [--workdir DIR] [--workers N]
    [--evals-per-dim N] [NAME ...]``: the whole protocol, files written into ``--out``
    (default ``scenarios/tuned``)."""
    import argparse
    import sys

    from twmr_mj.scenario import SCENARIO_DIR

    ap = argparse.ArgumentParser(prog="python -m twmr_mj.tuning.protocol")
    ap.add_argument("names", nargs="*", default=list(NOMINAL))
    ap.add_argument("--out", type=Path, default=SCENARIO_DIR / "tuned")
    ap.add_argument("--workdir", type=Path, default=None)
    ap.add_argument("--workers", type=int, default=None)
    ap.add_argument("--evals-per-dim", type=int, default=EVALS_PER_DIM)
    ap.add_argument("--engine", choices=batch.ENGINES, default="auto")
    args = ap.parse_args(argv)
    command = "python -m twmr_mj.tuning.protocol " + " ".join(sys.argv[1:])

    def log(text: str) -> None:
        print(text, file=sys.stderr, flush=True)

    with batch.open_executor(args.workers) as handle:
        log(f"protocol on {handle.description}: {', '.join(args.names)}")
        results = retune(args.names, handle, evals_per_dim=args.evals_per_dim,
                         engine=args.engine, workdir=args.workdir, log=log)
    for r in results.values():
        for p in write_protocol_files(r, args.out, command):
            log(f"wrote {p}")
    log(f"done in {max(r.elapsed for r in results.values()):.0f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
