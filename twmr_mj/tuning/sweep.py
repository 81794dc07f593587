"""Monte Carlo robustness sweep (``twmr-mj sweep``).

N draws of the plant and the run's randomness, each run once per controller (the same draws
for every controller: a paired comparison). All draws come from one
``numpy.random.Generator(seed)`` in a fixed order (draw by draw, parameter by parameter as
listed in :data:`DISTRIBUTIONS`), so the same seed gives the same draws on any executor.

Every drawn quantity is a scenario key, so a draw is a set of scenario overrides and a run is
still a pure function of its scenario (nothing else travels to the workers). Distributions
(``U(a, b)`` uniform; nominal values in brackets)::

    plant_change.m                 U(8, 15) kg            [10]  thesis eq 5.4 goes to 15
    plant_change.I                 U(4, 7.5) kg m^2       [5]   eq 5.4 goes to 7.5
    plant_change.b_m               U(1e-4, 5e-3) N m s/rad [5e-4] viscous, on the motor rotor
                                                          (x N^2 = 4 at the wheel)
    friction.right, friction.left  U(0, 0.15) N m each    [0]   Coulomb, thesis 5.4.4.3 uses
                                                          0.1 and 0.09
    disturbances.torque.sine_amplitude  U(0, 0.5) N m     [0]   eq 5.4's 0.5 sin(2 t) on both
                                                          wheels (sine_omega = 2 rad/s)
    pose_noise_scale               U(0.5, 2)              [1]   multiplies sensors.pose_noise_std
    seed                           integer in [0, 2^31)         the run's noise seed

The controllers keep their nominal model (the plant change is unknown to them). The nominal
motor's 2.1 N m stall torque bounds what any controller can reject; the drawn disturbance and
friction stay below a quarter of it.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from twmr_mj.tuning import batch
from twmr_mj.tuning.gains import apply_gains
from twmr_mj.tuning.tune import penalised_metrics

__all__ = ["DISTRIBUTIONS", "Distribution", "SweepError", "SweepResult", "box_plot",
           "make_draws", "run_sweep", "scenario_for_draw"]


class SweepError(ValueError):
    """Bad sweep settings: one line."""


@dataclass(frozen=True)
class Distribution:
    """One swept quantity.

    Attributes:
        key: the scenario key it sets (dotted), or ``pose_noise_scale`` / ``seed``.
        kind: ``uniform`` (low, high) or ``integer`` (low <= k < high).
        low, high: the range.
        unit: its unit.
        note: where the range comes from.
    """

    key: str
    kind: str
    low: float
    high: float
    unit: str = ""
    note: str = ""

    def draw(self, rng: np.random.Generator) -> float | int:
        if self.kind == "uniform":
            return float(rng.uniform(self.low, self.high))
        if self.kind == "integer":
            return int(rng.integers(int(self.low), int(self.high)))
        raise SweepError(f"distribution {self.key}: unknown kind {self.kind!r}")

    def describe(self) -> str:
        if self.kind == "integer":
            return f"{self.key}: integer in [{int(self.low)}, {int(self.high)})"
        return f"{self.key}: U({self.low:g}, {self.high:g}) {self.unit}".rstrip()


DISTRIBUTIONS: tuple[Distribution, ...] = (
    Distribution("plant_change.m", "uniform", 8.0, 15.0, "kg", "eq 5.4: 10 -> 15"),
    Distribution("plant_change.I", "uniform", 4.0, 7.5, "kg m^2", "eq 5.4: 5 -> 7.5"),
    Distribution("plant_change.b_m", "uniform", 1e-4, 5e-3, "N m s/rad", "rotor viscous"),
    Distribution("friction.right", "uniform", 0.0, 0.15, "N m", "5.4.4.3: 0.1"),
    Distribution("friction.left", "uniform", 0.0, 0.15, "N m", "5.4.4.3: 0.09"),
    Distribution("disturbances.torque.sine_amplitude", "uniform", 0.0, 0.5, "N m",
                 "eq 5.4: 0.5 sin(2t)"),
    Distribution("pose_noise_scale", "uniform", 0.5, 2.0, "x", "x sensors.pose_noise_std"),
    Distribution("seed", "integer", 0, 2**31, "", "the run's noise seed"),
)
SINE_OMEGA = 2.0  # rad/s, eq 5.4


def make_draws(n: int, seed: int,
               distributions: Sequence[Distribution] = DISTRIBUTIONS) -> list[dict[str, Any]]:
    """``n`` draws (dicts key -> value), all from ``default_rng(seed)`` in a fixed order."""
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise SweepError(f"-n {n}: expected an integer >= 1")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise SweepError(f"--seed {seed}: expected an integer >= 0")
    rng = np.random.default_rng(seed)
    return [{d.key: d.draw(rng) for d in distributions} for _ in range(n)]


def _set(data: dict[str, Any], dotted: str, value: Any) -> None:
    node = data
    parts = dotted.split(".")
    for p in parts[:-1]:
        node = node.setdefault(p, {})
    node[parts[-1]] = value


def scenario_for_draw(base: Mapping[str, Any], draw: Mapping[str, Any]) -> dict[str, Any]:
    """The scenario dict of one draw (``base`` in ``Scenario.as_dict()`` layout)."""
    data = copy.deepcopy(dict(base))
    for key, value in draw.items():
        if key == "pose_noise_scale":
            data["sensors"]["pose_noise_std"] = [float(value) * s
                                                 for s in data["sensors"]["pose_noise_std"]]
        elif key == "seed":
            data["seed"] = int(value)
        else:
            _set(data, key, value)
            torque = data.get("disturbances", {}).get("torque", {})
            if key == "disturbances.torque.sine_amplitude" and not torque.get("sine_omega"):
                torque["sine_omega"] = SINE_OMEGA
    return data


@dataclass
class SweepResult:
    """Outcomes of a sweep.

    Attributes:
        scenario: the base scenario's name.
        controllers: in order.
        draws: the draws (same for every controller).
        outcomes: per controller, one outcome per draw (in draw order).
        seed: the draws' seed.
        elapsed: wall-clock seconds.
    """

    scenario: str
    controllers: list[str]
    draws: list[dict[str, Any]]
    outcomes: dict[str, list[batch.RunOutcome]]
    seed: int
    elapsed: float = 0.0
    metrics: tuple[str, ...] = ("iae", "itae")
    _values: dict[str, dict[str, list[float]]] = field(default_factory=dict, repr=False)

    def values(self, controller: str, metric: str) -> list[float]:
        """Per-draw values (runs that stopped early extrapolated as in tuning)."""
        cache = self._values.setdefault(controller, {})
        if metric not in cache:
            cache[metric] = [penalised_metrics(o)[metric] for o in self.outcomes[controller]]
        return cache[metric]

    def stopped(self, controller: str) -> int:
        """Runs of ``controller`` that stopped early."""
        return sum(not o.completed for o in self.outcomes[controller])

    def stats(self) -> dict[str, dict[str, Any]]:
        """Per controller: median and 95th percentile of each metric, and the stopped count."""
        out: dict[str, dict[str, Any]] = {}
        for c in self.controllers:
            row: dict[str, Any] = {"runs": len(self.outcomes[c]), "stopped": self.stopped(c)}
            for m in self.metrics:
                v = self.values(c, m)
                row[m] = {"median": batch.percentile(v, 50), "p95": batch.percentile(v, 95)}
            out[c] = row
        return out

    def summary(self) -> dict[str, Any]:
        """JSON-safe summary (stats, distributions, the per-draw values)."""
        return {"scenario": self.scenario, "seed": self.seed, "n": len(self.draws),
                "elapsed_s": self.elapsed, "controllers": self.controllers,
                "distributions": [d.describe() for d in DISTRIBUTIONS],
                "stats": self.stats(),
                "runs": {c: [{"draw": i, **{m: self.values(c, m)[i] for m in self.metrics},
                              "completed": o.completed}
                             for i, o in enumerate(self.outcomes[c])]
                         for c in self.controllers},
                "draws": self.draws}

    def table(self) -> str:
        """The printed table: median and p95 of IAE and ITAE per controller."""
        lines = [f"{self.scenario}: {len(self.draws)} draws x {len(self.controllers)} "
                 f"controllers, seed {self.seed}  (runs that stopped early count with the "
                 "error at its bound for the rest of the run)",
                 f"{'controller':<12} {'IAE median':>11} {'IAE p95':>11} {'ITAE median':>12} "
                 f"{'ITAE p95':>11} {'stopped':>8}"]
        for c, row in self.stats().items():
            lines.append(f"{c:<12} {row['iae']['median']:>11.4g} {row['iae']['p95']:>11.4g} "
                         f"{row['itae']['median']:>12.4g} {row['itae']['p95']:>11.4g} "
                         f"{row['stopped']:>5}/{row['runs']}")
        lines.append("units: IAE [m s], ITAE [m s^2]; median and p95 (95th percentile) over the "
                     "draws; stopped: runs that ended early / runs")
        return "\n".join(lines)


def prepare_tasks(bases: Mapping[str, Mapping[str, Any]], draws: Sequence[Mapping[str, Any]]
                  ) -> list[batch.RunTask]:
    """One task per (draw, controller), draw-major; every scenario validated here (before
    any run: a draw that makes an invalid plant is an error now, not in a worker)."""
    from twmr_mj.scenario import from_dict

    tasks = []
    for i, draw in enumerate(draws):
        for c, base in bases.items():
            data = scenario_for_draw(base, draw)
            from_dict(data, f"sweep draw {i} ({c})").plant_params()
            tasks.append(batch.RunTask(data, None, (c, i)))
    return tasks


def run_sweep(bases: Mapping[str, Mapping[str, Any]], n: int, seed: int,
              handle: batch.ExecutorHandle | Any, *,
              on_result: Callable[[int, batch.RunOutcome], None] | None = None,
              tasks: Sequence[batch.RunTask] | None = None,
              engine: str = "auto",
              on_progress: Callable[[float], None] | None = None) -> SweepResult:
    """Run the sweep.

    Args:
        bases: per controller, its base scenario dict (controller and gains set).
        n: number of draws.
        seed: seed of the draws.
        handle: executor.
        on_result: progress callback ``(index, outcome)``.
        on_progress: called with the runs' worth of work done as runs progress
            (``batch.map_outcomes``).
        tasks: the tasks from :func:`prepare_tasks` if already built (validated).
        engine: ``batch`` (lockstep chunks) or ``pool`` (one run per worker task); the same
            numbers either way.

    Returns:
        The outcomes, per controller in draw order.
    """
    import time

    draws = make_draws(n, seed)
    if tasks is None:
        tasks = prepare_tasks(bases, draws)
    t0 = time.perf_counter()
    outs = batch.map_outcomes(handle, tasks, engine=engine, on_result=on_result,
                              on_progress=on_progress)
    per: dict[str, list[batch.RunOutcome]] = {c: [] for c in bases}
    for o in outs:
        per[o.tag[0]].append(o)
    name = str(next(iter(bases.values()))["name"])
    return SweepResult(name, list(bases), draws, per, seed, time.perf_counter() - t0)


def bases_for(base: Mapping[str, Any], controllers: Sequence[str],
              gains: Mapping[str, Mapping[str, Mapping[str, float]]] | None = None
              ) -> dict[str, dict[str, Any]]:
    """Per controller: ``base`` with that controller and, if given, its gains applied."""
    out: dict[str, dict[str, Any]] = {}
    for c in controllers:
        data = copy.deepcopy(dict(base))
        data["controller"] = c
        if gains and c in gains:
            data = apply_gains(data, gains[c])
        out[c] = data
    return out


def box_plot(result: SweepResult, path: Path) -> Path:
    """IAE and ITAE per controller as box plots in the controllers' colours (whiskers at the
    5th/95th percentile; log scale when the values span more than a decade), the runs that
    stopped counted under each box, what was drawn in the title."""
    from twmr_mj import plots

    st = plots.styles(result.controllers)
    fig, axes = plots.subplots(1, len(result.metrics), figsize=(4.8 * len(result.metrics), 5.0),
                               layout="constrained")
    for ax, m in zip(np.atleast_1d(axes), result.metrics, strict=True):
        data = [[v for v in result.values(c, m) if math.isfinite(v)]
                for c in result.controllers]
        box = ax.boxplot(data, whis=(5, 95), showfliers=True, patch_artist=True,
                         medianprops={"color": "k", "lw": 1.5})
        for patch, c in zip(box["boxes"], result.controllers, strict=True):
            patch.set(facecolor=st[c]["color"], alpha=0.35, edgecolor=st[c]["color"],
                      linestyle=st[c]["linestyle"], lw=1.4)
        stopped = [result.stopped(c) for c in result.controllers]
        ax.set_xticks(range(1, len(result.controllers) + 1),
                      [f"{st[c]['label']}\n{k} stopped" if k else st[c]["label"]
                       for c, k in zip(result.controllers, stopped, strict=True)])
        unit = {"iae": "m s", "itae": "m s^2"}.get(m, "")
        flat = [v for row in data for v in row if v > 0]
        wide = bool(flat) and max(flat) > 10 * min(flat)  # log scale only for a wide spread
        ax.set(ylabel=f"{m.upper()} [{unit}]" + (" (log)" if wide else ""),
               yscale="log" if wide else "linear",
               title=f"{m.upper()} over {len(result.draws)} draws")
        ax.grid(True, axis="y", which="both", alpha=0.3)
    drawn = ", ".join(d.key.removeprefix("plant_change.").removeprefix("disturbances.torque.")
                      for d in DISTRIBUTIONS if d.key != "seed")
    fig.suptitle(f"Monte Carlo sweep: {result.scenario}, {len(result.draws)} draws (seed "
                 f"{result.seed}); whiskers 5-95 %\ndrawn: {drawn} and the noise seed",
                 fontsize=10)
    return plots.save(fig, path)
