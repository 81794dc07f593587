"""The comparison study (issue 10): BSMC vs BFSMC on the same draws, verdicts from intervals.

:func:`plan_study` turns a :class:`StudyConfig` into run tasks (plain scenario dicts, the
house's :class:`~twmr_mj.tuning.batch.RunTask`): per experiment, protocol, controller and
draw of the :class:`~twmr_mj.study.design.Design`; plus the Pareto sweep of the switching
gains and the discretisation runs. :func:`run_study` hands all of them to a *runner* at once
(``Callable[[Sequence[RunTask]], list[RunOutcome]]``: the process pool, a Dask cluster, the
batched engine or a plain loop) and computes the paired comparisons.

Protocols (where the outer loop's backstepping gains k1, k2, k3 come from):

* ``shared`` (default): both inner loops behind one and the same outer loop, so a difference
  is the inner loop's. The gains are ``scenarios/tuned/<trajectory>_outer.toml``'s
  ``[gains.backstepping]`` if that file exists, else the BSMC gains file's backstepping table.
  ``outer_from="bsmc"`` / ``"bfsmc"`` gives both controllers the outer loop of that
  controller's first-round tune (``tuned/own_outer/``, where each controller's outer loop was
  tuned together with its own inner loop; else that controller's gains file): the outer loop
  that favoured one of them. Swapping it must not flip a verdict. The inner gains are each
  controller's tuned file's (the scenario's ``[gains_file]``).
* ``thesis``: each controller with its own outer loop, tuned jointly with its inner loop (the
  first round's tunes, kept in ``scenarios/tuned/own_outer/``; the scenario's own gains file
  where there is none): the thesis's protocol, reported separately and labelled as such.

Adaptive gains (``adaptive=True``, ``study --adaptive``; issue 17): each of the two loops is
also run as its adaptive twin (``absmc`` / ``abfsmc``, ``controllers.adaptive``) on the same
draws, behind the same outer loop, starting from the same (tuned) gains K0, with the law of the
scenario's ``[gains.absmc]`` / ``[gains.abfsmc]`` (``--set`` changes it); each twin is compared
with its fixed-gain base as BSMC with BFSMC are (``StudyResult.adaptive_rows``, d = adaptive -
fixed).

A run *fails* (:func:`failure`) if it stopped early, was saturated for more than half its
duration, or its steady-state peak error exceeds :data:`SS_MAX_BOUND`. Failed pairs are left
out of the intervals and counted per controller (see :mod:`twmr_mj.study.stats`).
"""

from __future__ import annotations

import copy
import math
import time
import tomllib
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from twmr_mj import scenario
from twmr_mj.names import did_you_mean
from twmr_mj.study import experiments as exps
from twmr_mj.study.design import Design, DesignError, Draw, make_design
from twmr_mj.study.stats import Comparison, StatsError, check_confidence, compare_paired
from twmr_mj.tuning.batch import RunOutcome, RunTask

__all__ = ["ADAPTIVE_PAIRS", "CONTROLLERS", "METRICS", "PROTOCOLS", "SS_MAX_BOUND", "DtRow",
           "ParetoPoint", "Runner", "StudyConfig", "StudyError", "StudyPlan", "StudyResult",
           "failure", "metric_value", "plan_study", "run_study"]

Runner = Callable[[Sequence[RunTask]], list[RunOutcome]]
"""Runs tasks, returns one outcome per task in task order (``batch.run_task``'s outcome)."""

CONTROLLERS = ("bsmc", "bfsmc")
PROTOCOLS = ("shared", "thesis")
ADAPTIVE_PAIRS = (("bsmc", "absmc"), ("bfsmc", "abfsmc"))
"""(fixed, adaptive) of ``adaptive=True``: each adaptive loop against its fixed-gain base."""

SS_MAX_BOUND = 0.05
"""Steady-state error bound [m]: a run whose peak position error over the second half of the
run (``ss_max``) exceeds 5 cm has lost the path (the nominal runs stay below 1 cm there,
the sensor noise is 2 mm); it is a failure, not a rank."""

SATURATION_FRACTION = 0.5
"""A run saturated for more than this fraction of its duration is a failure."""

METRICS: dict[str, tuple[str, str]] = {
    # name: (unit, what) in report order; only those the metrics module returns are compared
    "iae": ("m s", "IAE, whole run"),
    "itae": ("m s^2", "ITAE, whole run"),
    "ise": ("m^2 s", "ISE, whole run"),
    "reach_iae": ("m s", "IAE until the error stays inside 2 cm"),
    "settle_time_2cm": ("s", "time after which the error stays inside 2 cm"),
    "settle_time_1cm": ("s", "time after which the error stays inside 1 cm"),
    "overshoot": ("m", "peak error after first entering the 2 cm band"),
    "ss_iae": ("m s", "IAE over the second half"),
    "ss_rms": ("m", "RMS error over the second half"),
    "ss_max": ("m", "peak error over the second half"),
    "chattering": ("N m/s", "chattering index TV(tau)/T, whole run"),
    "ss_chattering": ("N m/s", "chattering index over the second half"),
    "effort": ("N^2 m^2 s", "control effort int tau^2 dt"),
    "saturation_time": ("s", "time with the actuator saturated"),
    "max_error": ("m", "peak error, whole run"),
}
"""The compared metrics (all lower-is-better) with unit and meaning."""

KEY_METRICS = ("iae", "reach_iae", "ss_iae", "chattering", "ss_chattering")
"""The metrics of the main verdict table and the forest plot (when present)."""

PARETO_FACTORS = (0.25, 0.5, 1.0, 2.0, 4.0)
"""Scales of the switching gains in the Pareto sweep (BSMC: k_v, k_w; BFSMC: k_u_v, k_u_w)."""
PARETO_GAINS = {"bsmc": ("k_v", "k_w"), "bfsmc": ("k_u_v", "k_u_w")}
CONTROL_PERIODS = (0.002, 0.001, 0.0005)
"""Control periods of the discretisation check [s]."""
DT_PHYSICS = 0.0005
"""Physics step of the discretisation runs [s]: fixed at the finest control period, so that
only the control period changes (control_dt = h is an integer multiple 4, 2, 1 of it)."""
OWN_OUTER_DIR = scenario.SCENARIO_DIR / "tuned" / "own_outer"
"""The first round's tunes: each controller's whole vector (outer + inner) on one run."""
QUICK_DURATION = 4.0
"""Run length of ``--quick`` [s]."""


class StudyError(ValueError):
    """Bad study settings (unknown experiment, protocol, too few draws): one line."""


@dataclass(frozen=True)
class StudyConfig:
    """What to run.

    Attributes:
        experiments: names (default: every available experiment).
        protocols: ``shared``, ``thesis`` or both.
        n_offsets: Latin-hypercube offsets (the zero offset comes on top).
        n_seeds: noise seeds per offset.
        seed: the study seed (every draw; the bootstrap too).
        confidence: the interval's level in (0, 1).
        overrides: ``KEY=VALUE`` applied to every scenario (after the experiment's own).
        quick: a smoke test: short runs, the smallest Pareto and discretisation sets.
        pareto: run the switching-gain sweep.
        discretisation: run the control-period check.
        outer_from: shared protocol's outer gains: ``auto`` (the ``_outer.toml`` file, else
            BSMC's), ``bsmc`` or ``bfsmc`` (the gains file of that controller).
        gains_override: per trajectory and controller, gain tables applied last
            (``{"circle": {"bsmc": {"bsmc": {"k_v": 1.0}}}}``). This is where a retune
            (``--retune``, the tuning protocol) hands its gains to the evaluation.
        n_boot: bootstrap resamples per comparison.
        adaptive: also run absmc / abfsmc on the main draws and compare each with its base
            (module docstring).
    """

    experiments: tuple[str, ...] = ()
    protocols: tuple[str, ...] = ("shared",)
    n_offsets: int = 16
    n_seeds: int = 5
    seed: int = 0
    confidence: float = 0.95
    overrides: tuple[str, ...] = ()
    quick: bool = False
    pareto: bool = True
    discretisation: bool = True
    outer_from: str = "auto"
    gains_override: Mapping[str, Mapping[str, Mapping[str, Mapping[str, float]]]] | None = None
    n_boot: int = 4000
    adaptive: bool = False

    def validate(self) -> StudyConfig:
        """The config with the default experiment list filled in; StudyError otherwise."""
        avail = exps.available(opt_in=True)  # the ground_* experiments when named (issue 16)
        names = self.experiments or tuple(exps.available())
        unknown = [n for n in names if n not in avail]
        if unknown:
            hint = did_you_mean(unknown[0], avail) if len(unknown) == 1 else ""
            raise StudyError(f"unknown experiment{'s' if len(unknown) > 1 else ''} "
                             f"{', '.join(unknown)}{hint}; expected one of {', '.join(avail)}")
        if len(set(names)) != len(names):
            raise StudyError(f"experiments {' '.join(names)}: named twice")
        bad = [p for p in self.protocols if p not in PROTOCOLS]
        if bad or not self.protocols:
            raise StudyError(f"--protocol {','.join(self.protocols)}: expected shared, thesis "
                             "or both")
        if self.outer_from not in ("auto", *CONTROLLERS):
            raise StudyError(f"outer_from {self.outer_from!r}: expected auto, bsmc or bfsmc")
        try:
            check_confidence(self.confidence)
            make_design(self.n_offsets, self.n_seeds, self.seed)
        except (StatsError, DesignError) as exc:
            raise StudyError(str(exc)) from None
        return StudyConfig(**{**self.__dict__, "experiments": tuple(names)})


# ---- building the tasks --------------------------------------------------------------------
def _scenario_doc(name: str) -> dict[str, Any]:
    path = scenario.resolve_path(name)
    return tomllib.loads(path.read_text(encoding="utf-8"))


def shared_outer(experiment: exps.StudyExperiment, trajectory: str, outer_from: str,
                 overrides: Sequence[str]) -> tuple[dict[str, float], str]:
    """The shared protocol's backstepping gains and a sentence saying where they came from."""
    if outer_from == "auto":
        outer = scenario.SCENARIO_DIR / "tuned" / f"{trajectory}_outer.toml"
        if outer.is_file():
            doc = tomllib.loads(outer.read_text(encoding="utf-8"))
            table = doc.get("gains", {}).get("backstepping")
            if not isinstance(table, dict):
                raise StudyError(f"{outer}: no [gains.backstepping] table")
            return ({k: float(v) for k, v in table.items()},
                    f"scenarios/tuned/{outer.name} [gains.backstepping]")
        outer_from = "bsmc"
    where = _scenario_doc(experiment.scenario).get("gains_file", {}).get(outer_from)
    own = OWN_OUTER_DIR / Path(where).name if where else None
    if own is not None and own.is_file():
        # that controller's first-round tune (outer and inner tuned together): the outer loop
        # that favoured it, now given to both
        doc = tomllib.loads(own.read_text(encoding="utf-8"))
        return ({k: float(v) for k, v in doc["gains"]["backstepping"].items()},
                f"{outer_from.upper()}'s first-round tune (tuned/own_outer/{own.name}) "
                "[gains.backstepping], given to both")
    sc = scenario.load(experiment.scenario, [*experiment.overrides, *overrides,
                                             f'controller="{outer_from}"'])
    src = (f"the {outer_from.upper()} gains file ({where}) [gains.backstepping]" if where
           else f"the {outer_from.upper()} scenario's backstepping gains (no gains file)")
    return dict(sc.gains["backstepping"]), src


def base_scenario(experiment: exps.StudyExperiment, protocol: str, controller: str,
                  config: StudyConfig) -> tuple[dict[str, Any], str]:
    """One controller's scenario dict of an experiment under a protocol, and the outer
    loop's source (before the draw's offset and seed are set)."""
    overrides = [*experiment.overrides, *_quick(config), *config.overrides]
    data = scenario.load(experiment.scenario,
                         [*overrides, f'controller="{controller}"']).as_dict()
    if protocol == "shared":
        gains, src = shared_outer(experiment, data["trajectory"], config.outer_from, overrides)
        data["gains"]["backstepping"] = gains
    else:
        where = _scenario_doc(experiment.scenario).get("gains_file", {}).get(controller)
        own = OWN_OUTER_DIR / Path(where).name if where else None
        if own is not None and own.is_file():
            doc = tomllib.loads(own.read_text(encoding="utf-8"))
            for table in ("backstepping", controller):
                data["gains"][table] = {k: float(v) for k, v in doc["gains"][table].items()}
            src = f"each controller's own first-round tune (tuned/own_outer/{own.name})"
        else:
            src = (f"each controller's own gains file ({where})" if where
                   else "the scenario's")
    extra = (config.gains_override or {}).get(data["trajectory"], {}).get(controller)
    for table, values in (extra or {}).items():
        data["gains"].setdefault(table, {}).update({k: float(v) for k, v in values.items()})
    if extra and "backstepping" in extra:
        src = "retuned in this study (study --retune: OUT/tuned/, shared outer loop)"
    return data, src


def _quick(config: StudyConfig) -> list[str]:
    return [f"duration={QUICK_DURATION}"] if config.quick else []


def _with_draw(base: Mapping[str, Any], draw: Draw) -> dict[str, Any]:
    data = copy.deepcopy(dict(base))
    data["initial_offset"] = dict(zip(("x", "y", "theta"), draw.offset, strict=True))
    data["seed"] = int(draw.seed)
    return data


@dataclass
class StudyPlan:
    """The tasks of a study and what they mean.

    Attributes:
        config: the validated config.
        design: the draws.
        tasks: every run (tags: ``("main", protocol, experiment, controller, draw)``,
            ``("pareto", trajectory, controller, factor, noisy, draw)``,
            ``("dt", experiment, controller, period, draw)``).
        outer_sources: protocol -> experiment -> where its outer gains came from.
        pareto_draws, dt_draws: the draws of those parts (subsets of the design).
    """

    config: StudyConfig
    design: Design
    tasks: list[RunTask]
    outer_sources: dict[str, dict[str, str]]
    pareto_draws: list[Draw] = field(default_factory=list)
    dt_draws: list[Draw] = field(default_factory=list)


def plan_study(config: StudyConfig) -> StudyPlan:
    """Validate ``config`` and build every task (every scenario validated here, before any
    run). Raises StudyError or ScenarioError (one line)."""
    config = config.validate()
    design = make_design(config.n_offsets, config.n_seeds, config.seed)
    draws = design.draws()
    tasks: list[RunTask] = []
    sources: dict[str, dict[str, str]] = {}
    shared_bases: dict[tuple[str, str], dict[str, Any]] = {}
    for protocol in config.protocols:
        sources[protocol] = {}
        for name in config.experiments:
            e = exps.get(name)
            for c in CONTROLLERS:
                base, src = base_scenario(e, protocol, c, config)
                scenario.from_dict(base, f"study {name} ({protocol}, {c})")
                sources[protocol][name] = src
                if protocol == "shared":
                    shared_bases[(name, c)] = base
                tasks += [RunTask(_with_draw(base, d), None, ("main", protocol, name, c, d.index))
                          for d in draws]
                if config.adaptive:  # its adaptive twin: the same dict (K0, outer loop, draws)
                    twin = {**copy.deepcopy(base), "controller": dict(ADAPTIVE_PAIRS)[c]}
                    scenario.from_dict(twin, f"study {name} ({protocol}, {twin['controller']})")
                    tasks += [RunTask(_with_draw(twin, d), None,
                                      ("main", protocol, name, twin["controller"], d.index))
                              for d in draws]
    nominal = [n for n in config.experiments if n in exps.NOMINAL]
    if not shared_bases and (config.pareto or config.discretisation):
        for name in nominal:
            for c in CONTROLLERS:
                shared_bases[(name, c)] = base_scenario(exps.get(name), "shared", c, config)[0]
    pareto_draws = design.subset(1, 1) if config.quick else design.subset(4, 2)
    factors = (0.5, 1.0, 2.0) if config.quick else PARETO_FACTORS
    if config.pareto:
        for name in nominal:
            for c in CONTROLLERS:
                for f in factors:
                    for noisy in (True, False):
                        base = copy.deepcopy(shared_bases[(name, c)])
                        for g in PARETO_GAINS[c]:
                            base["gains"][c][g] *= f
                        if not noisy:
                            base["sensors"]["pose_noise_std"] = [0.0, 0.0, 0.0]
                        # without noise the seed changes nothing: one seed per offset
                        ds = pareto_draws if noisy else [d for d in pareto_draws
                                                         if d.index % design.n_seeds == 0]
                        tasks += [RunTask(_with_draw(base, d), None,
                                          ("pareto", name, c, f, noisy, d.index)) for d in ds]
    dt_draws = design.subset(1, 1) if config.quick else design.subset(4, 1)
    if config.discretisation:
        for name in nominal:
            for c in CONTROLLERS:
                for h in CONTROL_PERIODS:
                    base = copy.deepcopy(shared_bases[(name, c)])
                    base["timing"] = {"physics_dt": DT_PHYSICS, "control_dt": h}
                    scenario.from_dict(base, f"study {name} (control period {h})")
                    tasks += [RunTask(_with_draw(base, d), None, ("dt", name, c, h, d.index))
                              for d in dt_draws]
    return StudyPlan(config, design, tasks, sources, pareto_draws, dt_draws)


# ---- outcomes ------------------------------------------------------------------------------
def failure(outcome: RunOutcome) -> str:
    """Why a run failed, or "" (module docstring: stopped, saturated, lost the path)."""
    if not outcome.completed:
        return f"stopped at {outcome.t_stop:.2f} s ({outcome.reason or 'early'})"
    sat = outcome.metrics.get("saturation_time", 0.0)
    if sat > SATURATION_FRACTION * outcome.duration:
        return f"saturated {sat:.1f} s of {outcome.duration:g} s"
    ss = outcome.metrics.get("ss_max", math.nan)
    if math.isfinite(ss) and ss > SS_MAX_BOUND:
        return f"steady-state error {ss:.3f} m > {SS_MAX_BOUND} m"
    return ""


def metric_value(outcome: RunOutcome, metric: str) -> float:
    """A run's metric for the comparison: a settle time that never came counts as the run's
    duration (censored at T), a reach IAE that never ended as the whole run's IAE."""
    v = float(outcome.metrics.get(metric, math.nan))
    if math.isnan(v):
        if metric.startswith("settle_time"):
            return float(outcome.duration)
        if metric == "reach_iae":
            return float(outcome.metrics.get("iae", math.nan))
    return v


@dataclass(frozen=True)
class Row:
    """One comparison row: protocol, experiment, metric and the paired statistics."""

    protocol: str
    experiment: str
    metric: str
    stats: Comparison
    pair: tuple[str, str] = CONTROLLERS
    """(first, second): d = second - first; ``stats.mean_bsmc`` / ``failures_bsmc`` are the
    first's, ``mean_bfsmc`` / ``failures_bfsmc`` the second's."""

    def as_dict(self) -> dict[str, Any]:
        """The JSON ``comparisons`` entry."""
        s = self.stats
        return {"experiment": self.experiment, "protocol": self.protocol,
                "metric": self.metric, "pair": list(self.pair), "mean_diff": s.mean_diff,
                "ci95": list(s.ci),
                "confidence": s.confidence, "ci_t": list(s.ci_t), "n": s.n,
                "n_offsets": s.n_offsets, "verdict": s.verdict,
                "rel_diff": s.rel_diff, "rel_ci": list(s.rel_ci),
                "mean_bsmc": s.mean_bsmc, "mean_bfsmc": s.mean_bfsmc,
                "failures": {"bsmc": s.failures_bsmc, "bfsmc": s.failures_bfsmc,
                             "draws": s.n_draws, "nonfinite": s.nonfinite}}


@dataclass(frozen=True)
class ParetoPoint:
    """One switching-gain scale of one controller on one trajectory (means over the draws)."""

    experiment: str
    controller: str
    factor: float
    noisy: bool
    ss_iae: float
    chattering: float
    n: int
    failed: int


@dataclass(frozen=True)
class DtRow:
    """One metric of one controller at the three control periods (mean over the draws).

    Attributes:
        values: metric at CONTROL_PERIODS (2, 1, 0.5 ms).
        change_fine: relative change from 1 to 0.5 ms.
        order: observed order p = log2(|m(2) - m(1)| / |m(1) - m(0.5)|).
        converged: |change_fine| < 2 %.
        scaling: "O(dt)" (p in [0.6, 1.5]), "O(dt^2)" (p in [1.5, 2.5]) or "-".
    """

    experiment: str
    controller: str
    metric: str
    values: tuple[float, ...]
    change_fine: float
    order: float
    converged: bool
    scaling: str


@dataclass
class StudyResult:
    """The study's outcomes and statistics (``summary()`` is the ``--json`` document)."""

    plan: StudyPlan
    outcomes: list[RunOutcome]
    rows: list[Row]
    metrics: tuple[str, ...]
    pareto: list[ParetoPoint]
    dt_rows: list[DtRow]
    elapsed: float
    runner: str = ""
    adaptive_rows: list[Row] = field(default_factory=list)
    """Adaptive against fixed gains (``StudyConfig.adaptive``), pairs of :data:`ADAPTIVE_PAIRS`."""

    @property
    def config(self) -> StudyConfig:
        return self.plan.config

    def runs_per_second(self) -> float:
        return len(self.outcomes) / self.elapsed if self.elapsed > 0 else math.nan

    def failures(self, protocol: str, experiment: str) -> dict[str, dict[str, int]]:
        """Per controller: failure reasons (first word) and their counts."""
        out: dict[str, dict[str, int]] = {c: {} for c in CONTROLLERS}
        for task, o in zip(self.plan.tasks, self.outcomes, strict=True):
            tag = task.tag
            if tag[0] == "main" and tag[1] == protocol and tag[2] == experiment:
                why = failure(o)
                if why:
                    key = why.split(" ")[0]
                    mine = out.setdefault(tag[3], {})
                    mine[key] = mine.get(key, 0) + 1
        return out

    def summary(self) -> dict[str, Any]:
        """JSON-safe (nan stays float; the CLI turns it into null)."""
        cfg = self.config
        return {
            "seed": cfg.seed, "confidence": cfg.confidence, "protocols": list(cfg.protocols),
            "experiments": list(cfg.experiments), "quick": cfg.quick,
            "design": {"offsets": self.plan.design.n_offsets, "seeds": self.plan.design.n_seeds,
                       "draws": len(self.plan.design.draws())},
            "failure_rule": {"ss_max_bound_m": SS_MAX_BOUND,
                             "saturation_fraction": SATURATION_FRACTION},
            "outer_sources": self.plan.outer_sources,
            "comparisons": [r.as_dict() for r in self.rows],
            "adaptive": cfg.adaptive,
            "adaptive_comparisons": [r.as_dict() for r in self.adaptive_rows],
            "pareto": [p.__dict__ for p in self.pareto],
            "discretisation": [{**d.__dict__, "values": list(d.values),
                                "periods": list(CONTROL_PERIODS)} for d in self.dt_rows],
            "runs": len(self.outcomes), "elapsed_s": self.elapsed,
            "runs_per_s": self.runs_per_second(), "runner": self.runner,
        }


def _mean(values: Sequence[float]) -> float:
    a = [v for v in values if math.isfinite(v)]
    return float(np.mean(a)) if a else math.nan


def analyse(plan: StudyPlan, outcomes: Sequence[RunOutcome], elapsed: float = 0.0,
            runner: str = "") -> StudyResult:
    """The statistics of a finished study (outcomes in ``plan.tasks`` order)."""
    if len(outcomes) != len(plan.tasks):
        raise StudyError(f"runner returned {len(outcomes)} outcomes for {len(plan.tasks)} "
                         "tasks")
    cfg = plan.config
    by_tag = {t.tag: o for t, o in zip(plan.tasks, outcomes, strict=True)}
    present = set.intersection(*(set(o.metrics) for o in outcomes)) if outcomes else set()
    metrics = tuple(m for m in METRICS if m in present)
    draws = plan.design.draws()
    clusters = [d.offset_index for d in draws]
    rows: list[Row] = []
    for protocol in cfg.protocols:
        for name in cfg.experiments:
            runs = {c: [by_tag[("main", protocol, name, c, d.index)] for d in draws]
                    for c in CONTROLLERS}
            failed = {c: [bool(failure(o)) for o in runs[c]] for c in CONTROLLERS}
            for metric in metrics:
                i = len(rows)
                rng = np.random.default_rng([cfg.seed, 10, i])
                s = compare_paired([metric_value(o, metric) for o in runs["bsmc"]],
                                   [metric_value(o, metric) for o in runs["bfsmc"]],
                                   clusters, rng, failed_bsmc=failed["bsmc"],
                                   failed_bfsmc=failed["bfsmc"], confidence=cfg.confidence,
                                   n_boot=cfg.n_boot)
                rows.append(Row(protocol, name, metric, s))
    adaptive_rows: list[Row] = []
    if cfg.adaptive:
        for protocol in cfg.protocols:
            for name in cfg.experiments:
                for fixed, adaptive in ADAPTIVE_PAIRS:
                    a = [by_tag[("main", protocol, name, fixed, d.index)] for d in draws]
                    b = [by_tag[("main", protocol, name, adaptive, d.index)] for d in draws]
                    for metric in metrics:
                        i = len(adaptive_rows)
                        rng = np.random.default_rng([cfg.seed, 11, i])
                        s = compare_paired(
                            [metric_value(o, metric) for o in a],
                            [metric_value(o, metric) for o in b], clusters, rng,
                            failed_bsmc=[bool(failure(o)) for o in a],
                            failed_bfsmc=[bool(failure(o)) for o in b],
                            confidence=cfg.confidence, n_boot=cfg.n_boot,
                            labels=(fixed.upper(), adaptive.upper()))
                        adaptive_rows.append(Row(protocol, name, metric, s, (fixed, adaptive)))
    pareto: list[ParetoPoint] = []
    ss_key = "ss_iae" if "ss_iae" in metrics else "iae"
    ch_key = "ss_chattering" if "ss_chattering" in metrics else "chattering"
    groups: dict[tuple[Any, ...], list[RunOutcome]] = {}
    for tag, o in by_tag.items():
        if tag[0] == "pareto":
            groups.setdefault(tag[1:5], []).append(o)
    for (name, c, f, noisy), outs in groups.items():
        ok = [o for o in outs if not failure(o)]
        pareto.append(ParetoPoint(name, c, f, noisy, _mean([o.metrics[ss_key] for o in ok]),
                                  _mean([o.metrics[ch_key] for o in ok]), len(outs),
                                  len(outs) - len(ok)))
    dt_rows: list[DtRow] = []
    dt_groups: dict[tuple[str, str], dict[float, list[RunOutcome]]] = {}
    for tag, o in by_tag.items():
        if tag[0] == "dt":
            dt_groups.setdefault((tag[1], tag[2]), {}).setdefault(tag[3], []).append(o)
    for (name, c), per in dt_groups.items():
        for metric in metrics:
            vals = tuple(_mean([metric_value(o, metric) for o in per[h]])
                         for h in CONTROL_PERIODS)
            dt_rows.append(_dt_row(name, c, metric, vals))
    return StudyResult(plan, list(outcomes), rows, metrics, pareto, dt_rows, elapsed, runner,
                       adaptive_rows)


def _dt_row(name: str, c: str, metric: str, vals: tuple[float, ...]) -> DtRow:
    m2, m1, m05 = vals
    fine = (m1 - m05) / abs(m05) if m05 else (0.0 if m1 == m05 else math.inf)
    coarse = m2 - m1
    with np.errstate(divide="ignore"):
        order = (math.log2(abs(coarse) / abs(m1 - m05))
                 if m1 != m05 and coarse != 0 and math.isfinite(coarse) else math.nan)
    scaling = ("O(dt)" if 0.6 <= order < 1.5 else "O(dt^2)" if 1.5 <= order <= 2.5 else "-")
    return DtRow(name, c, metric, vals, fine, order,
                 bool(math.isfinite(fine) and abs(fine) < 0.02), scaling)


def run_study(config: StudyConfig, runner: Runner, *, plan: StudyPlan | None = None,
              runner_name: str = "") -> StudyResult:
    """Plan (unless given), run every task through ``runner`` at once, analyse."""
    plan = plan if plan is not None else plan_study(config)
    t0 = time.perf_counter()
    outcomes = runner(plan.tasks)
    return analyse(plan, outcomes, time.perf_counter() - t0, runner_name)
