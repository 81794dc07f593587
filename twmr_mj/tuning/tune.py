"""PSO tuning of a controller's gain vector on one or more scenarios (``twmr-mj tune``).

Cost of a gain vector = the sum over the scenarios of one run's index (ITAE by default; IAE,
ISE or MSE selectable) plus ``effort_weight`` times the run's control effort int tau^2 dt.
Each run uses the scenario's own noise seed, so every particle sees the same noise (common
random numbers): the cost is a deterministic function of the gains. Same settings and PSO
seed, same result, on any executor.

A run that stops early (tracking error above ``limits.max_error``, non-finite state, MuJoCo
warning) is charged as if the error had stayed at that bound e_b for the rest of the run::

    ITAE += e_b (T^2 - t^2) / 2,  IAE += e_b (T - t),  ISE += e_b^2 (T - t),
    MSE = ISE / T,                effort *= T / t

so a diverging particle always costs more than one that finishes with errors below the bound,
and the penalty grows with how early it failed (the thesis's ITAE "at the end of the run"
would reward failing early).

The swarm starts with the scenario's current gains (the hand-set defaults, clipped to the
bounds) as particle 0, the rest uniform: the tuned result is never worse than the defaults on
the tuned scenarios, and ``default_cost`` in the result is the defaults' cost.

Checkpoints: after every iteration the swarm's full state (positions, velocities, personal
bests, the Generator's state), the history and the settings are written atomically to a JSON
file; :func:`tune` with ``resume=True`` continues from it exactly (the result is bit-for-bit
the one an uninterrupted tune gives). A checkpoint made with different settings or other
simulation code (``source_hash``), or whose content does not match its sha256 digest (damaged,
cut off, edited), is refused with one line: never a silent restart or a mixed result.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from twmr_mj import atomic
from twmr_mj.tuning import batch
from twmr_mj.tuning import gains as gains_mod
from twmr_mj.tuning.gains import GainVector, apply_gains, save_gains
from twmr_mj.tuning.pso import PSO, PSOError

if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = [
    "COSTS",
    "CheckpointLock",
    "CostSpec",
    "TuneConfig",
    "TuneError",
    "TuneResult",
    "check_checkpoint",
    "penalised_metrics",
    "tune",
    "tune_many",
    "write_outputs",
]

COSTS = ("itae", "iae", "ise", "mse")
COST_UNITS = {"itae": "m s^2", "iae": "m s", "ise": "m^2 s", "mse": "m^2"}
"""The unit of each cost index (Appendix C)."""
CHECKPOINT_VERSION = 2


class TuneError(ValueError):
    """Settings that cannot be tuned with (bad cost name, mismatched checkpoint): one line."""


def penalised_metrics(outcome: batch.RunOutcome) -> dict[str, float]:
    """The run's itae, iae, ise, mse and effort, extrapolated if it stopped early (module doc)."""
    m = outcome.metrics
    keys = ("itae", "iae", "ise", "effort")
    T = outcome.duration
    if outcome.completed:
        out = {k: float(m[k]) for k in keys}
        out["mse"] = float(m["mse"])
        return out
    finite = all(math.isfinite(float(m.get(k, math.nan))) for k in keys)
    t = min(max(outcome.t_stop, 0.0), T) if finite else 0.0
    base = {k: float(m[k]) if finite else 0.0 for k in keys}
    seen = float(m.get("max_error", math.nan))
    e_b = max(outcome.max_error_bound, seen if math.isfinite(seen) else 0.0)
    out = {
        "itae": base["itae"] + e_b * (T * T - t * t) / 2.0,
        "iae": base["iae"] + e_b * (T - t),
        "ise": base["ise"] + e_b * e_b * (T - t),
        "effort": base["effort"] * (T / t) if t > 0 else math.inf,
    }
    out["mse"] = out["ise"] / T
    return out


@dataclass(frozen=True)
class CostSpec:
    """Cost of one run: ``index + effort_weight * effort``.

    Attributes:
        index: one of :data:`COSTS`.
        effort_weight: weight of int tau^2 dt [per N^2 m^2 s] (>= 0).
    """

    index: str = "itae"
    effort_weight: float = 0.0

    def __post_init__(self) -> None:
        if self.index not in COSTS:
            raise TuneError(f"--cost {self.index}: unknown cost; expected one of "
                            f"{', '.join(COSTS)}")
        if not (math.isfinite(self.effort_weight) and self.effort_weight >= 0):
            raise TuneError(f"--effort-weight {self.effort_weight}: expected a finite "
                            "number >= 0")

    @property
    def label(self) -> str:
        """``"itae"`` or ``"itae + 0.01 effort"``."""
        return self.index + (f" + {self.effort_weight:g} effort" if self.effort_weight else "")

    @property
    def unit(self) -> str:
        """The cost's unit: the index's, with the effort's when it is weighted in (W is
        then read in the index's unit per N^2 m^2 s)."""
        u = COST_UNITS[self.index]
        return u if not self.effort_weight else f"{u}; W per N^2 m^2 s"

    def __call__(self, outcome: batch.RunOutcome) -> float:
        m = penalised_metrics(outcome)
        c = m[self.index]
        if self.effort_weight:
            c += self.effort_weight * m["effort"]
        return c if math.isfinite(c) else math.inf


@dataclass(frozen=True)
class TuneConfig:
    """What to tune.

    Attributes:
        scenarios: complete scenario dicts (``Scenario.as_dict()``), controller already set.
        vector: the gain vector with its bounds.
        cost: the cost of one run.
        particles: swarm size.
        iterations: swarm evaluations (the first evaluates the initial swarm).
        seed: the swarm's seed.
        start_from_current: put the scenarios' current gains in the swarm as particle 0.
        pso_options: passed to :class:`~twmr_mj.tuning.pso.PSO` (inertia, c1, c2, topology).
    """

    scenarios: tuple[Mapping[str, Any], ...]
    vector: GainVector
    cost: CostSpec = field(default_factory=CostSpec)
    particles: int = 30
    iterations: int = 30
    seed: int = 0
    start_from_current: bool = True
    pso_options: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not self.scenarios:
            raise TuneError("tune: expected at least one scenario")
        for label, v, lo in (("particles", self.particles, 2), ("iterations", self.iterations, 1),
                             ("seed", self.seed, 0)):
            if isinstance(v, bool) or not isinstance(v, int) or v < lo:
                raise TuneError(f"--{label} {v}: expected an integer >= {lo}")
        for sc in self.scenarios:
            # an "outer" vector (backstepping only) is tuned across inner loops
            if self.vector.controller != "outer" and sc["controller"] != self.vector.controller:
                raise TuneError(f"scenario {sc['name']}: controller {sc['controller']}, but "
                                f"the gain vector is {self.vector.controller}'s")

    @property
    def controller(self) -> str:
        return self.vector.controller

    @property
    def names(self) -> list[str]:
        return [str(sc["name"]) for sc in self.scenarios]

    def initial_gains(self) -> np.ndarray:
        """The first scenario's current gains as a vector (clipped into the bounds)."""
        x = self.vector.from_gains(self.scenarios[0]["gains"])
        out: np.ndarray = np.clip(x, self.vector.lb, self.vector.ub)
        return out

    def fingerprint(self) -> dict[str, Any]:
        """Everything a checkpoint must match to be resumed (not ``iterations``: a finished
        or interrupted tune may be continued for more iterations)."""
        return json.loads(json.dumps({
            "controller": self.controller, "scenarios": [dict(s) for s in self.scenarios],
            "gains": list(self.vector.keys), "lb": self.vector.lb.tolist(),
            "ub": self.vector.ub.tolist(), "cost": self.cost.index,
            "effort_weight": self.cost.effort_weight, "particles": self.particles,
            "seed": self.seed, "start_from_current": self.start_from_current,
            "pso_options": dict(self.pso_options)}))

    def tasks(self, gains_rows: Sequence[Mapping[str, Mapping[str, float]]]
              ) -> list[batch.RunTask]:
        """One task per (particle, scenario), particle-major."""
        return [batch.RunTask(apply_gains(sc, g), None, (p, s))
                for p, g in enumerate(gains_rows) for s, sc in enumerate(self.scenarios)]

    def validate_tasks(self) -> None:
        """Build and validate one task per scenario with the initial gains (before any run)."""
        from twmr_mj.scenario import from_dict

        g = self.vector.to_gains(self.initial_gains())
        for sc in self.scenarios:
            s = from_dict(apply_gains(sc, g), f"scenario {sc['name']}")
            s.plant_params()


@dataclass
class TuneResult:
    """The outcome of a tune.

    Attributes:
        config: the settings.
        gains: the best gains (nested tables: backstepping and the controller's).
        x: the best gain vector.
        best_cost: its cost (sum over the scenarios).
        best_breakdown: its cost per scenario.
        default_cost: the cost of the starting gains (nan if not in the swarm).
        default_breakdown: per scenario.
        history: best cost after each iteration.
        mean_history: mean cost of the swarm at each iteration.
        runs: simulations run (including the ones before a resume).
        elapsed: wall-clock seconds (including the ones before a resume).
        completed: False if the tune was stopped before its last iteration.
    """

    config: TuneConfig
    gains: dict[str, dict[str, float]]
    x: list[float]
    best_cost: float
    best_breakdown: dict[str, float]
    default_cost: float
    default_breakdown: dict[str, float]
    history: list[float]
    mean_history: list[float]
    runs: int
    elapsed: float
    completed: bool = True

    def summary(self) -> dict[str, Any]:
        """JSON-safe summary (also the convergence JSON)."""
        c = self.config
        return {
            "controller": c.controller, "scenarios": c.names, "cost": c.cost.label,
            "particles": c.particles, "iterations": c.iterations, "seed": c.seed,
            "runs": self.runs, "elapsed_s": self.elapsed, "completed": self.completed,
            "best_cost": self.best_cost, "best_cost_per_scenario": self.best_breakdown,
            "default_cost": self.default_cost,
            "default_cost_per_scenario": self.default_breakdown,
            "improvement_pct": (100.0 * (self.default_cost - self.best_cost) / self.default_cost
                                if self.default_cost and math.isfinite(self.default_cost)
                                else None),
            "gains": self.gains,
            "bounds": {k: [lo, hi] for k, lo, hi in zip(c.vector.keys, c.vector.lb.tolist(),
                                                         c.vector.ub.tolist(), strict=True)},
            "history": self.history, "mean_history": self.mean_history,
        }


Progress = Callable[[str, Mapping[str, Any]], None]
"""``progress(event, info)``: ``"run"`` after each run and, between them, as runs progress
(info: iteration, done (runs of the iteration done; fractional while runs are under way),
total, best),
``"iteration"`` after each iteration (info: iteration, best, mean, elapsed)."""


def _digest(body: Mapping[str, Any]) -> str:
    """sha256 of a checkpoint's content (canonical JSON): a damaged or hand-edited checkpoint
    is refused, never resumed from with some numbers changed."""
    import hashlib

    return hashlib.sha256(json.dumps(body, sort_keys=True).encode()).hexdigest()


def _read_checkpoint(path: Path, config: TuneConfig, code: str) -> dict[str, Any]:
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise TuneError(f"--resume: no checkpoint at {path}") from None
    except UnicodeDecodeError:
        raise TuneError(f"--resume: checkpoint {path} is damaged (not UTF-8 text); start "
                        "without --resume to overwrite it") from None
    except ValueError as exc:
        raise TuneError(f"--resume: checkpoint {path} is damaged or cut off (not JSON: {exc}); "
                        "start without --resume to overwrite it") from None
    except OSError as exc:
        raise TuneError(f"--resume: cannot read checkpoint {path}: {exc}") from None
    if not isinstance(doc, dict) or doc.get("kind") != "twmr-mj tune checkpoint":
        raise TuneError(f"--resume: {path} is not a twmr-mj tune checkpoint")
    if doc.get("version") != CHECKPOINT_VERSION:
        raise TuneError(f"--resume: checkpoint {path} has format version "
                        f"{doc.get('version')!r}, this twmr-mj reads {CHECKPOINT_VERSION}; "
                        "start without --resume to overwrite it")
    body = {k: v for k, v in doc.items() if k != "digest"}
    if doc.get("digest") != _digest(body):
        raise TuneError(f"--resume: checkpoint {path} is damaged (its content does not match "
                        "its digest); start without --resume to overwrite it")
    mine = config.fingerprint()
    theirs = doc.get("fingerprint", {})
    for key, value in mine.items():
        if theirs.get(key) != value:
            shown = value if key != "scenarios" else "the scenarios' contents"
            raise TuneError(f"--resume: checkpoint {path} was made with different {key} "
                            f"(now {shown}); start without --resume to overwrite it")
    if doc.get("code") != code:
        raise TuneError(f"--resume: checkpoint {path} was made by other simulation code "
                        f"(source hash {doc.get('code')}, now {code}): its costs would not "
                        "match; start without --resume to overwrite it")
    return doc


def check_checkpoint(path: Path, config: TuneConfig) -> None:
    """Refuse a checkpoint ``--resume`` could not continue from, before any worker starts.

    Raises:
        TuneError: missing, damaged, cut off, or made with other settings or code.
    """
    _read_checkpoint(path, config, source_hash())


class CheckpointLock:
    """An exclusive lock on a checkpoint (``.<name>.lock`` beside it, ``fcntl.flock``), held
    for a whole tune: a second tune given the same checkpoint (and so the same outputs) is
    refused at once instead of both writing it in turn. The kernel drops the lock when its
    holder dies, even by SIGKILL, so a killed tune never leaves a stale lock behind (the
    empty lock file stays).

    Raises:
        TuneError: on enter, when another live process holds the lock.
    """

    def __init__(self, checkpoint: Path) -> None:
        self.path = checkpoint.with_name(f".{checkpoint.name}.lock")
        self._fd: int | None = None

    def __enter__(self) -> CheckpointLock:
        import os

        try:
            import fcntl
        except ImportError:  # pragma: no cover - not POSIX: no lock
            return self
        fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o666)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(fd, 32, 0).decode(errors="replace").strip() or "?"
            os.close(fd)
            raise TuneError(f"checkpoint {self.path.with_name(self.path.name[1:-5])} is in use "
                            f"by another tune (pid {holder}); wait for it or choose another "
                            "--out") from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        self._fd = fd
        return self

    def __exit__(self, *_: object) -> None:
        import os

        if self._fd is not None:
            os.close(self._fd)  # releases the lock
            self._fd = None


def _write_json_atomic(path: Path, doc: Any) -> None:
    atomic.write_text(path, json.dumps(doc))


def tune(config: TuneConfig, handle: batch.ExecutorHandle | Any, *,
         checkpoint: Path | None = None, resume: bool = False,
         progress: Progress | None = None, engine: str = "auto") -> TuneResult:
    """Run the PSO (module docstring).

    Args:
        config: what to tune.
        handle: an :class:`~twmr_mj.tuning.batch.ExecutorHandle` or ``Executor``.
        checkpoint: JSON file written after each iteration (None: no checkpoints).
        resume: continue from ``checkpoint``.
        progress: event callback (see :data:`Progress`).
        engine: ``batch`` (each iteration's runs in lockstep chunks) or ``pool``; the same
            result either way (not part of the checkpoint's fingerprint).

    Returns:
        The best gains and the convergence history.

    Raises:
        TuneError: ``resume`` without a matching checkpoint.
        KeyboardInterrupt: Ctrl-C; the last finished iteration is in the checkpoint.
    """
    return tune_many([config], handle, checkpoints=[checkpoint], resume=resume,
                     progress=progress, engine=engine, _strict_resume=True)[0]


class _Tuner:
    """One PSO of :func:`tune_many`: its swarm, counters and checkpoint."""

    def __init__(self, config: TuneConfig, checkpoint: Path | None, resume: bool) -> None:
        self.config = config
        self.checkpoint = checkpoint
        self.code = source_hash() if checkpoint is not None else ""
        self.elapsed_before = 0.0
        self.runs = 0
        self.default_cost = math.nan
        self.default_breakdown: dict[str, float] = {}
        self.best_breakdown: dict[str, float] = {}
        vec = config.vector
        if resume:
            if checkpoint is None:
                raise TuneError("--resume: no checkpoint file given")
            doc = _read_checkpoint(checkpoint, config, self.code)
            try:
                self.pso = PSO.from_state_dict(doc["pso"])
                self.elapsed_before = float(doc["elapsed"])
                self.runs = int(doc["runs"])
                self.default_cost = float(doc["default_cost"])
                self.default_breakdown = {k: float(v)
                                          for k, v in doc["default_breakdown"].items()}
                self.best_breakdown = {k: float(v) for k, v in doc["best_breakdown"].items()}
            except (PSOError, KeyError, TypeError, ValueError, AttributeError) as exc:
                raise TuneError(f"--resume: checkpoint {checkpoint} is not a whole checkpoint "
                                f"({type(exc).__name__}: {exc})") from None
        else:
            initial = vec.to_search(config.initial_gains())[None, :] \
                if config.start_from_current else None
            self.pso = PSO(vec.search_lb, vec.search_ub, config.particles, config.seed,
                           initial=initial, **dict(config.pso_options))

    @property
    def done(self) -> bool:
        return self.pso.iteration >= self.config.iterations

    def ask(self) -> list[batch.RunTask]:
        vec = self.config.vector
        rows = [vec.to_gains(x) for x in vec.from_search(self.pso.ask())]
        return self.config.tasks(rows)

    def tell(self, outcomes: Sequence[batch.RunOutcome], elapsed: float) -> None:
        config = self.config
        names = config.names
        costs = np.zeros((config.particles, len(config.scenarios)))
        for out in outcomes:
            p, s = out.tag
            costs[p, s] = config.cost(out)
        self.runs += len(outcomes)
        per_particle = costs.sum(axis=1)
        pso = self.pso
        before = pso.gbest_cost
        pso.tell(per_particle)
        if pso.iteration == 1 and config.start_from_current:
            self.default_cost = float(per_particle[0])
            self.default_breakdown = dict(zip(names, costs[0].tolist(), strict=True))
        if pso.gbest_cost < before:
            p = int(np.argmin(np.where(np.isnan(per_particle), np.inf, per_particle)))
            self.best_breakdown = dict(zip(names, costs[p].tolist(), strict=True))
        if self.checkpoint is not None:
            body = json.loads(json.dumps({
                "version": CHECKPOINT_VERSION, "kind": "twmr-mj tune checkpoint",
                "fingerprint": config.fingerprint(), "code": self.code,
                "pso": pso.state_dict(),
                "elapsed": self.elapsed_before + elapsed, "runs": self.runs,
                "default_cost": self.default_cost, "default_breakdown": self.default_breakdown,
                "best_breakdown": self.best_breakdown}))
            _write_json_atomic(self.checkpoint, {**body, "digest": _digest(body)})

    def result(self, elapsed: float) -> TuneResult:
        vec = self.config.vector
        res = self.pso.result()
        x = vec.from_search(res.x)
        return TuneResult(
            config=self.config, gains=vec.to_gains(x), x=x.tolist(), best_cost=res.cost,
            best_breakdown=self.best_breakdown, default_cost=self.default_cost,
            default_breakdown=self.default_breakdown, history=res.history,
            mean_history=res.mean_history, runs=self.runs,
            elapsed=self.elapsed_before + elapsed)


def tune_many(configs: Sequence[TuneConfig], handle: batch.ExecutorHandle | Any, *,
              checkpoints: Sequence[Path | None] | None = None, resume: bool = False,
              progress: Progress | None = None, engine: str = "auto",
              _strict_resume: bool = False) -> list[TuneResult]:
    """Several independent PSOs stepped together: each round asks every unfinished swarm for
    its next iteration and runs all their runs in one batch (so the batch engine gets large
    lockstep chunks), then tells each swarm its costs. Each result is exactly the one
    :func:`tune` gives for that config alone (a swarm's draws come from its own Generator).

    Args:
        configs: the tunes.
        handle: executor.
        checkpoints: one JSON path (or None) per config.
        resume: continue each tune whose checkpoint exists from it (the others start).
        progress: event callback (see :data:`Progress`); with several configs, ``iteration``
            is the round and ``best`` / ``mean`` are the first unfinished config's.
        engine: ``batch`` or ``pool``.

    Returns:
        One result per config. Each ``elapsed`` is the wall time of the whole joint run.
    """
    if checkpoints is None:
        checkpoints = [None] * len(configs)
    if len(checkpoints) != len(configs):
        raise TuneError("tune_many: one checkpoint (or None) per config")
    tuners = [_Tuner(c, ck, resume and (_strict_resume or (ck is not None and ck.is_file())))
              for c, ck in zip(configs, checkpoints, strict=True)]
    t0 = time.perf_counter()
    while True:
        active = [t for t in tuners if not t.done]
        if not active:
            break
        spans: list[tuple[int, int]] = []
        tasks: list[batch.RunTask] = []
        for t in active:
            own = t.ask()
            spans.append((len(tasks), len(tasks) + len(own)))
            tasks.extend(own)
        total = len(tasks)
        done = [0]
        lead = active[0]
        it = lead.pso.iteration + 1
        best_so_far = lead.pso.gbest_cost

        def on_result(i: int, out: batch.RunOutcome, done: list[int] = done, it: int = it,
                      total: int = total, best_so_far: float = best_so_far) -> None:
            done[0] += 1
            if progress is not None:
                progress("run", {"iteration": it, "done": done[0], "total": total,
                                 "best": best_so_far})

        def on_progress(runs: float, done: list[int] = done, it: int = it,
                        total: int = total, best_so_far: float = best_so_far) -> None:
            if progress is not None:  # runs under way: the workers' shared count
                progress("run", {"iteration": it, "done": max(float(done[0]), runs),
                                 "total": total, "best": best_so_far})

        outs = batch.map_outcomes(handle, tasks, engine=engine, on_result=on_result,
                                  on_progress=None if progress is None else on_progress)
        elapsed = time.perf_counter() - t0
        for t, (a, b) in zip(active, spans, strict=True):
            t.tell(outs[a:b], elapsed)
        if progress is not None:
            progress("iteration", {"iteration": lead.pso.iteration,
                                   "iterations": lead.config.iterations,
                                   "best": lead.pso.gbest_cost,
                                   "mean": lead.pso.mean_history[-1],
                                   "elapsed": lead.elapsed_before + elapsed})
    elapsed = time.perf_counter() - t0
    return [t.result(elapsed) for t in tuners]


def source_hash() -> str:
    """A short hash of the simulation's source and the robot model, recorded in a gains file:
    tuned costs are only reproducible with the same code. Covers ``twmr_mj/**/*.py`` except
    what cannot change a run's numbers (the command line, plots, reports, recorders, the study
    package and this tuning package), and ``models/**/*.xml`` (the folder ``twmr_mj.paths``
    finds, named ``models/`` in the hash, so an editable and a wheel install hash alike)."""
    import hashlib

    from twmr_mj import paths

    root = Path(__file__).resolve().parents[1]
    skip = {"cli.py", "plots.py", "run_plots.py", "readme_block.py", "names.py", "reproduce.py",
            "validation.py"}
    h = hashlib.sha256()
    files = [(f.relative_to(root.parent).as_posix(), f) for f in sorted(root.rglob("*.py"))
             if f.name not in skip
             and f.parent.name not in ("tuning", "recorders", "study", "commands")]
    models = paths.models_dir()
    files += [("models/" + f.relative_to(models).as_posix(), f)
              for f in sorted(models.rglob("*.xml"))]
    for name, f in files:
        h.update(name.encode())
        h.update(f.read_bytes())
    return h.hexdigest()[:12]


def output_paths(out: Path) -> dict[str, Path]:
    """The files of a tune written next to the gains file ``out`` (``x.toml``)."""
    stem = out.with_suffix("") if out.suffix == ".toml" else out
    return {"gains": out, "json": Path(f"{stem}.convergence.json"),
            "png": Path(f"{stem}.convergence.png"),
            "checkpoint": Path(f"{stem}.checkpoint.json")}


def write_outputs(result: TuneResult, out: Path, command: str = "") -> list[Path]:
    """Write the gains TOML, the convergence JSON and PNG; returns the paths."""
    paths = output_paths(out)
    c = result.config
    s = result.summary()
    tuning = {
        "controller": c.controller, "scenarios": c.names, "cost": c.cost.index,
        "effort_weight": c.cost.effort_weight, "particles": c.particles,
        "iterations": c.iterations, "seed": c.seed, "runs": result.runs,
        "elapsed_s": round(result.elapsed, 1), "best_cost": result.best_cost,
        "default_cost": result.default_cost, "source_hash": source_hash(),
        "bounds": {k: v for k, v in s["bounds"].items()},
        gains_mod.DIGEST_KEY: gains_mod.gains_digest(result.gains),
    }
    if command:
        tuning["command"] = command
    budget = (f"{c.particles} particles x {c.iterations} iterations = "
              f"{c.particles * c.iterations} evaluations x {len(c.scenarios)} scenario(s), "
              f"PSO seed {c.seed}")
    comment = [f"Gains for {c.controller} found by `twmr-mj tune` on {', '.join(c.names)}",
               f"(cost {c.cost.label}, summed over the scenarios; {budget}).",
               f"Cost {result.best_cost:.6g} vs {result.default_cost:.6g} with the starting "
               "gains.",
               "A scenario names this file with  gains_file." + _file_key(c.controller)
               + ' = "<path relative to the scenario>"']
    save_gains(paths["gains"], result.gains, tuning, comment)
    _write_json_atomic(paths["json"], _json_safe(s))
    convergence_plot(result, paths["png"])
    return [paths["gains"], paths["json"], paths["png"]]


def _file_key(controller: str) -> str:
    """The ``gains_file`` key that applies a tune of ``controller``: an adaptive loop's is its
    base's (``gains_file.bsmc`` also applies the file's ``[gains.absmc]`` to an absmc run)."""
    from twmr_mj.scenario_schema import ADAPTIVE_BASE

    return ADAPTIVE_BASE.get(controller, controller)


def _json_safe(v: Any) -> Any:
    if isinstance(v, float) and not math.isfinite(v):
        return None
    if isinstance(v, dict):
        return {k: _json_safe(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_json_safe(x) for x in v]
    return v


def convergence_plot(result: TuneResult, path: Path) -> Path:
    """:func:`convergence_figure` as a PNG, written atomically."""
    from twmr_mj import plots

    return plots.save(convergence_figure(result), path)


def convergence_figure(result: TuneResult) -> Figure:
    """Best and mean swarm cost per iteration (log scale, integer iterations, the cost's
    unit); the legend below the axes."""
    from matplotlib.ticker import MaxNLocator

    from twmr_mj import plots

    c = result.config
    it = np.arange(1, len(result.history) + 1)
    fig, ax = plots.subplots(figsize=(7.5, 5.0), layout="constrained")
    ax.semilogy(it, result.history, "o-", color="#1f4e79", ms=4, lw=1.6, label="best so far")
    mean = np.array(result.mean_history, dtype=float)
    ok = np.isfinite(mean)
    ax.semilogy(it[ok], mean[ok], "^--", color="#c55a11", ms=4, lw=1.0,
                label="swarm mean (finite costs)")
    if math.isfinite(result.default_cost):
        ax.axhline(result.default_cost, color="k", ls=":", lw=1.2,
                   label=f"starting gains ({result.default_cost:.4g})")
    # the protocol's draws are named "scenario/controller#i": name each scenario once
    names = list(dict.fromkeys(n.split("/")[0].split("#")[0] for n in c.names))
    runs = f", {len(c.names)} runs summed" if len(c.names) > len(names) else ""
    ax.set(xlabel="iteration (swarm evaluation; 1 = the initial swarm)",
           ylabel=f"cost: {c.cost.label}{runs} [{c.cost.unit}] (log)",
           title=f"PSO of {c.controller}'s gains on {', '.join(names)}: {c.particles} "
                 f"particles x {len(result.history)} iterations, seed {c.seed}")
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.grid(True, which="both", alpha=0.3)
    fig.legend(*ax.get_legend_handles_labels(), loc="outside lower center", ncol=3,
               frameon=False)
    return fig
