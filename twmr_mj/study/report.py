"""The study's report: Markdown, figures, the JSON summary and every run's metrics as CSV.

Files written into the study folder by :func:`write_report`:

* ``report.md``: design, failure rule, protocols; a verdict table per protocol (key metrics)
  and the full table; a sentence per experiment on what holds of the thesis's numbers; the
  Pareto and discretisation sections;
* ``forest.png``: the relative paired differences (BFSMC - BSMC) / BSMC with their intervals,
  one panel per key metric, both protocols;
* ``pareto_<trajectory>.png``: steady-state IAE against the chattering index as the switching
  gains are scaled, with and without pose noise;
* ``study.json`` (the ``--json`` document) and ``runs.csv`` (one line per run).
"""

from __future__ import annotations

import contextlib
import csv
import functools
import json
import math
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeVar, cast

from twmr_mj import atomic, plots
from twmr_mj.study import experiments as exps
from twmr_mj.study.core import (
    CONTROL_PERIODS,
    CONTROLLERS,
    DT_PHYSICS,
    KEY_METRICS,
    METRICS,
    PARETO_GAINS,
    SATURATION_FRACTION,
    SS_MAX_BOUND,
    Row,
    StudyResult,
    failure,
)
from twmr_mj.study.stats import BETTER, NO_DIFFERENCE

if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = ["json_safe", "write_report"]

_F = TypeVar("_F", bound=Callable[..., Any])

STYLE = plots.CONTROLLER_STYLE  # controller: line style, marker, colour (the house's)
PROTOCOL_STYLE = {"shared": {"marker": "o", "color": "black"},
                  "thesis": {"marker": "s", "color": "0.55"}}
PROTOCOL_LABEL = {"shared": "shared outer loop (inner loops compared)",
                  "thesis": "thesis protocol (each its own tuned outer loop)"}


def json_safe(value: Any) -> Any:
    """Non-finite floats -> None, tuples -> lists (JSON has no NaN)."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {str(k): json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    return value


def _g(v: float, digits: int = 4) -> str:
    return "-" if not math.isfinite(v) else f"{v:.{digits}g}"


def _pct(v: float) -> str:
    return "-" if not math.isfinite(v) else f"{100 * v:+.1f}"


def _ci(ci: Sequence[float]) -> str:
    return "-" if not all(math.isfinite(c) for c in ci) else f"[{ci[0]:.3g}, {ci[1]:.3g}]"


def _verdict_cell(v: str) -> str:
    return f"**{v}**" if v in BETTER.values() else v


def _table(rows: Sequence[Row], metrics: Sequence[str]) -> list[str]:
    out = ["| experiment | metric | BSMC mean | BFSMC mean | mean diff | CI (cluster "
           "bootstrap) | CI (t, offsets) | rel. diff % | n | verdict | failures BSMC / BFSMC |",
           "|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        if r.metric not in metrics:
            continue
        s = r.stats
        unit = METRICS[r.metric][0]
        out.append(f"| {r.experiment} | {r.metric} [{unit}] | {_g(s.mean_bsmc)} | "
                   f"{_g(s.mean_bfsmc)} | {_g(s.mean_diff, 3)} | {_ci(s.ci)} | {_ci(s.ci_t)} | "
                   f"{_pct(s.rel_diff)} | {s.n} | {_verdict_cell(s.verdict)} | "
                   f"{s.failures_bsmc}/{s.n_draws} / {s.failures_bfsmc}/{s.n_draws} |")
    return out


def _adaptive_table(rows: Sequence[Row], metrics: Sequence[str]) -> list[str]:
    """Adaptive against fixed gains: one line per experiment, loop and metric."""
    out = ["| experiment | loop (fixed -> adaptive) | metric | fixed mean | adaptive mean | "
           "mean diff | CI (cluster bootstrap) | rel. diff % | rel. CI % | n | verdict | "
           "failures fixed / adaptive |", "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        if r.metric not in metrics:
            continue
        s = r.stats
        rel_ci = ("-" if not all(math.isfinite(c) for c in s.rel_ci)
                  else f"[{100 * s.rel_ci[0]:+.1f}, {100 * s.rel_ci[1]:+.1f}]")
        out.append(f"| {r.experiment} | {r.pair[0]} -> {r.pair[1]} | {r.metric} "
                   f"[{METRICS[r.metric][0]}] | {_g(s.mean_bsmc)} | {_g(s.mean_bfsmc)} | "
                   f"{_g(s.mean_diff, 3)} | {_ci(s.ci)} | {_pct(s.rel_diff)} | {rel_ci} | "
                   f"{s.n} | {_adaptive_verdict(s.verdict)} | "
                   f"{s.failures_bsmc}/{s.n_draws} / {s.failures_bfsmc}/{s.n_draws} |")
    return out


def _adaptive_verdict(v: str) -> str:
    return f"**{v}**" if v.endswith(" better") else v


def _adaptive_section(result: StudyResult) -> list[str]:
    if not result.adaptive_rows:
        return []
    conf = f"{100 * result.config.confidence:g} %"
    key = [m for m in KEY_METRICS if m in result.metrics]
    md = ["## Adaptive against fixed gains (issue 17)", "",
          "Each inner loop against its adaptive twin (ABSMC, ABFSMC: the switching gains "
          "adapted by Plestan et al. 2010's law, twmr_mj/controllers/adaptive.py) on the same "
          "draws, behind the same outer loop, starting from the same gains K0. Mean paired "
          f"difference adaptive - fixed with its {conf} interval; below 0: the adaptive loop's "
          "index is lower.", ""]
    for protocol in result.config.protocols:
        rows = [r for r in result.adaptive_rows if r.protocol == protocol]
        md += [f"### {PROTOCOL_LABEL[protocol]}", "", *_adaptive_table(rows, key), ""]
    return md


def _row(result: StudyResult, protocol: str, experiment: str, metric: str) -> Row | None:
    for r in result.rows:
        if (r.protocol, r.experiment, r.metric) == (protocol, experiment, metric):
            return r
    return None


def _mean_metric(result: StudyResult, protocol: str, experiment: str, controller: str,
                 metric: str) -> float:
    vals = [o.metrics.get(metric, math.nan) for t, o in zip(result.plan.tasks, result.outcomes,
                                                            strict=True)
            if t.tag[:4] == ("main", protocol, experiment, controller)]
    vals = [v for v in vals if math.isfinite(v)]
    return sum(vals) / len(vals) if vals else math.nan


def what_holds(result: StudyResult, protocol: str, experiment: str) -> str:
    """One sentence on the thesis's claim for this experiment against the study's interval."""
    from twmr_mj.reproduce import THESIS, improvement

    e = exps.EXPERIMENTS[experiment]
    r = _row(result, protocol, experiment, "iae")
    if r is None:
        return ""
    s = r.stats
    ours = (f"here BFSMC - BSMC = {_pct(s.rel_diff)} % of BSMC's IAE "
            f"(CI {_pct(s.rel_ci[0])} to {_pct(s.rel_ci[1])} %, n = {s.n}): {s.verdict}")
    if e.thesis and e.thesis in THESIS:
        th = THESIS[e.thesis]
        imp = improvement(th["bsmc"][1], th["bfsmc"][1])
        claim = f"The thesis ({e.where}) has BFSMC's IAE {imp:.0f} % below BSMC's"
    elif e.claim:
        claim = e.claim
    else:
        claim = f"The thesis ({e.where}) shows BFSMC ahead in figures only"
    if e.claim:
        holds = "the thesis makes no BSMC-vs-BFSMC claim to check"
    elif s.verdict == BETTER["bfsmc"]:
        holds = "the direction holds"
        if e.thesis and e.thesis in THESIS and -100 * s.rel_diff < 0.5 * imp:
            holds += ", the size does not (less than half the thesis's)"
    elif s.verdict == BETTER["bsmc"]:
        holds = "it is reversed"
    elif s.verdict == NO_DIFFERENCE:
        holds = "it does not hold (no difference the interval can resolve)"
    else:
        holds = "it cannot be judged (failures)"
    text = f"{claim}; {ours}; {holds}."
    nominal = result.plan.config.experiments
    traj = e.scenario.split("_")[0]
    if experiment != traj and traj in nominal:
        parts = []
        for c in CONTROLLERS:
            d = _mean_metric(result, protocol, experiment, c, "iae")
            n0 = _mean_metric(result, protocol, traj, c, "iae")
            if math.isfinite(d) and math.isfinite(n0) and n0:
                parts.append(f"{c.upper()} {_g(n0, 3)} -> {_g(d, 3)} m s ({_pct(d / n0 - 1)} %)")
        if parts:
            text += f" Against the nominal {traj} (same draws), mean IAE: " + ", ".join(parts)
            text += "."
    if experiment == "circle_noise_raw" and "circle_noise_ekf" in nominal:
        raw = _mean_metric(result, protocol, "circle_noise_raw", "bsmc", "iae")
        ekf = _mean_metric(result, protocol, "circle_noise_ekf", "bsmc", "iae")
        if math.isfinite(raw) and math.isfinite(ekf) and raw:
            text += (f" The thesis's EKF claim (figures 5.35-5.36): BSMC's mean IAE is "
                     f"{_g(ekf, 3)} m s on the EKF estimate against {_g(raw, 3)} m s on the raw "
                     f"measurement ({_pct(ekf / raw - 1)} %).")
    return text


# ---- figures --------------------------------------------------------------------------------
FIGURE_RC = {"font.size": 10, "axes.grid": True, "grid.alpha": 0.3, "legend.fontsize": 9}
"""The study's and the reproduction report's figure style (set for their figures only)."""


def figure_style() -> contextlib.AbstractContextManager[None]:
    """``FIGURE_RC`` for the figures made inside (restored on exit)."""
    return plots.style(FIGURE_RC)


def _styled(fn: _F) -> _F:
    """Make ``fn``'s figures in ``figure_style()``."""
    @functools.wraps(fn)
    def styled(*args: Any, **kwargs: Any) -> Any:
        with figure_style():
            return fn(*args, **kwargs)
    return cast(_F, styled)


@_styled
def forest_plot(result: StudyResult, path: Path) -> Path | None:
    """Relative paired differences with their intervals, one panel per key metric."""
    metrics = [m for m in KEY_METRICS if m in result.metrics]
    if not metrics:
        return None
    names = list(result.config.experiments)
    protocols = list(result.config.protocols)
    ncols = min(3, len(metrics))
    nrows = -(-len(metrics) // ncols)
    fig, grid = plots.subplots(nrows, ncols, figsize=(4.2 * ncols + 1.8,
                                                    (0.36 * len(names) + 1.3) * nrows + 0.6),
                             sharey=True, squeeze=False)
    axes = [a for row in grid for a in row]
    for ax in axes[len(metrics):]:
        ax.set_visible(False)
    for ax, metric in zip(axes[:len(metrics)], metrics, strict=True):
        for k, protocol in enumerate(protocols):
            st = PROTOCOL_STYLE[protocol]
            shift = (k - (len(protocols) - 1) / 2) * 0.25
            for i, name in enumerate(names):
                r = _row(result, protocol, name, metric)
                if r is None:
                    continue
                s = r.stats
                y = i + shift
                if not math.isfinite(s.rel_diff) or s.verdict not in (
                        *BETTER.values(), NO_DIFFERENCE):
                    ax.text(0, y, s.verdict, fontsize=7, ha="center", va="center",
                            color="crimson")
                    continue
                lo, hi = (100 * v for v in s.rel_ci)
                filled = s.verdict != NO_DIFFERENCE
                ax.plot([lo, hi], [y, y], color=st["color"], lw=1.3, solid_capstyle="butt")
                ax.plot([lo, lo, hi, hi], [y - 0.08, y + 0.08, y - 0.08, y + 0.08], "|",
                        color=st["color"], ms=5)
                ax.plot(100 * s.rel_diff, y, st["marker"], color=st["color"], ms=5.5,
                        mfc=st["color"] if filled else "white",
                        label=PROTOCOL_LABEL[protocol] if i == 0 else None)
        ax.axvline(0, color="k", lw=0.8)
        ax.set_xlabel(f"(BFSMC - BSMC) / BSMC [%]\n{metric} [{METRICS[metric][0]}]")
        ax.set_title(METRICS[metric][1], fontsize=9)
        lo_x, hi_x = ax.get_xlim()
        span = max(hi_x - lo_x, 10.0)
        ax.set_xlim(min(lo_x, -0.08 * span), max(hi_x, 0.08 * span))
    for row in grid:
        row[0].set_yticks(range(len(names)), names)
    axes[0].set_ylim(len(names) - 0.5, -0.5)
    handles, labels = axes[0].get_legend_handles_labels()
    conf = f"{100 * result.config.confidence:g}"
    fig.suptitle(f"Paired differences, {conf} % cluster-bootstrap intervals (left of 0: BFSMC "
                 "better; open marker: interval contains 0)", fontsize=10)
    if handles:
        fig.legend(handles, labels, loc="lower center", ncol=len(handles), frameon=False)
    fig.tight_layout(rect=(0, 0.06 if handles else 0, 1, 0.95))
    return plots.save(fig, path, dpi=120)


PARETO_PANELS = ((True, "with pose noise (the experiment's sensors, EKF)"),
                 (False, "without pose noise"))
"""(noisy, the panel's title): one panel each, side by side (their error levels differ by
several times, so one shared axis would squeeze both)."""


def _pareto_title(result: StudyResult, experiment: str, pts: Sequence[Any]) -> str:
    """What ran: the experiment's title, the scaled gains and factors, the draws per point,
    the seed and the outer loop."""
    try:
        title = exps.get(experiment).title or experiment
    except (KeyError, ValueError):
        title = experiment
    factors = sorted({p.factor for p in pts})
    n_noisy = max((p.n for p in pts if p.noisy), default=0)
    n_quiet = max((p.n for p in pts if not p.noisy), default=0)
    gains = "; ".join(f"{STYLE[c]['label']} {', '.join(PARETO_GAINS[c])}" for c in CONTROLLERS)
    return (f"{title} ({experiment}): steady state against chattering, switching gains scaled "
            f"x{factors[0]:g} to x{factors[-1]:g} (x1 = tuned; {gains})\n"
            f"each point the mean over {n_noisy} draws with noise, {n_quiet} without, "
            f"seed {result.config.seed}, shared outer loop; a point with failed runs is "
            "marked, not ranked")


@_styled
def pareto_plot(result: StudyResult, experiment: str, path: Path) -> Path | None:
    """:func:`pareto_figure` saved to ``path`` (None: the study has no such points)."""
    fig = pareto_figure(result, experiment)
    return None if fig is None else plots.save(fig, path, dpi=120)


def pareto_figure(result: StudyResult, experiment: str) -> Figure | None:
    """Steady-state IAE against the chattering index as the switching gains are scaled, per
    controller in its colour, marker and line style (``plots.CONTROLLER_STYLE``), one panel
    with the experiment's pose noise and one without; the tuned gains (x1) drawn larger, the
    end factors labelled. A point where some of its runs failed (stopped, saturated most of
    the run or off the path: the study's failure rule) is a mean over the others only: it is
    drawn hollow in red with "k/n failed" and left off the controller's line, so it is not
    read as a trade-off; a factor whose runs all failed is listed under the panel. Log axes:
    steady-state IAE [m s] (eq C.2 over the second half of the run), chattering index
    [N m/s] (the torques' total variation per second)."""
    pts = [p for p in result.pareto if p.experiment == experiment]
    if not pts:
        return None
    ss_key = "ss_iae" if "ss_iae" in result.metrics else "iae"
    ch_key = "ss_chattering" if "ss_chattering" in result.metrics else "chattering"
    panels = [(noisy, words) for noisy, words in PARETO_PANELS
              if any(p.noisy == noisy for p in pts)]
    fig, axes = plots.subplots(1, len(panels), figsize=(5.4 * len(panels) + 0.6, 5.0),
                               squeeze=False, layout="constrained")
    ends = (min(p.factor for p in pts), max(p.factor for p in pts))
    any_failed = [False]
    for ax, (noisy, words) in zip(axes[0], panels, strict=True):
        lost: list[str] = []
        for c in CONTROLLERS:
            st = STYLE[c]
            row = sorted((p for p in pts if p.controller == c and p.noisy == noisy),
                         key=lambda p: p.factor)
            shown = [p for p in row if math.isfinite(p.ss_iae) and math.isfinite(p.chattering)]
            lost += [f"{st['label']} x{p.factor:g}" for p in row if p not in shown]
            ok = [p for p in shown if not p.failed]
            if ok:
                ax.plot([p.chattering for p in ok], [p.ss_iae for p in ok],
                        linestyle=st["linestyle"], marker=st["marker"], color=st["color"],
                        lw=st["lw"], ms=6, alpha=0.9,
                        label=f"{st['label']} ({' and '.join(PARETO_GAINS[c])} scaled)")
            for p in shown:
                if p.factor == 1.0 and not p.failed:
                    ax.plot(p.chattering, p.ss_iae, st["marker"], color=st["color"], ms=11,
                            mec="black", mew=1.2, zorder=3)
                if p.failed:
                    ax.plot(p.chattering, p.ss_iae, st["marker"], mfc="white", mec="crimson",
                            mew=1.5, ms=8, zorder=3)
                    any_failed[0] = True
                if p.failed or p.factor in ends or p.factor == 1.0:
                    text = f"x{p.factor:g}" + (f" ({p.failed}/{p.n} failed)" if p.failed else "")
                    low = p.factor == ends[0] and not p.failed  # below left, clear of the x1 mark
                    ax.annotate(text, (p.chattering, p.ss_iae), fontsize=8,
                                xytext=(-4, -11) if low else (5, 4), textcoords="offset points",
                                ha="right" if low else "left",
                                color="crimson" if p.failed else st["color"])
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.margins(x=0.1, y=0.1)
        ax.set_xlabel(f"chattering index {ch_key} [N m/s]")
        ax.set_ylabel(f"steady-state IAE {ss_key} [m s]")
        ax.set_title(words, fontsize=10)
        if lost:  # in the panel's title: off the data, and it cannot be missed
            ax.set_title(f"{words}\nevery run failed, not shown: {', '.join(lost)}",
                         fontsize=10, color="crimson")
    from matplotlib.lines import Line2D

    seen: dict[str, Any] = {}
    for ax in axes[0]:
        for h, lab in zip(*ax.get_legend_handles_labels(), strict=True):
            seen.setdefault(lab, h)
    seen["x1: the tuned gains (large, black edge)"] = Line2D(
        [], [], linestyle="none", marker="o", ms=10, mfc="lightgrey", mec="black", mew=1.2)
    if any_failed[0]:
        seen["some runs failed: mean of the rest, not ranked"] = Line2D(
            [], [], linestyle="none", marker="o", ms=8, mfc="white", mec="crimson", mew=1.5)
    fig.legend(list(seen.values()), list(seen), loc="outside lower center",
               ncol=2, frameon=False, fontsize=9)
    fig.suptitle(_pareto_title(result, experiment, pts), fontsize=10)
    return fig


# ---- the report -----------------------------------------------------------------------------
def _dt_section(result: StudyResult) -> list[str]:
    if not result.dt_rows:
        return []
    shown = [m for m in (*KEY_METRICS, "itae", "ise", "ss_rms", "settle_time_2cm")
             if m in result.metrics]
    md = ["## Discretisation (issue 10 item 7)", "",
          f"The nominal experiments at control periods "
          f"{', '.join(f'{1000 * h:g}' for h in CONTROL_PERIODS)} ms, physics step fixed at "
          f"{1000 * DT_PHYSICS:g} ms (control_dt an integer multiple 4, 2, 1 of it), so only the "
          "control period changes; shared outer loop; mean over "
          f"{len(result.plan.dt_draws)} draws (zero offset first). *Converged*: the change "
          "from 1 to 0.5 ms is below 2 %. *Order* p = log2(|m(2) - m(1)| / |m(1) - m(0.5)|): "
          "p near 1 is an O(dt) floor (halving the period halves the change).", "",
          "| experiment | controller | metric | 2 ms | 1 ms | 0.5 ms | change 1 -> 0.5 ms % "
          "| order p | converged | scales like |", "|---|---|---|---|---|---|---|---|---|---|"]
    for d in result.dt_rows:
        if d.metric not in shown:
            continue
        md.append(f"| {d.experiment} | {d.controller.upper()} | {d.metric} | "
                  + " | ".join(_g(v) for v in d.values)
                  + f" | {_pct(d.change_fine)} | {_g(d.order, 2)} | "
                  f"{'yes' if d.converged else '**no**'} | {d.scaling} |")
    conv: dict[str, list[bool]] = {}
    odt: dict[str, int] = {}
    for d in result.dt_rows:
        conv.setdefault(d.metric, []).append(d.converged)
        odt[d.metric] = odt.get(d.metric, 0) + (d.scaling == "O(dt)")
    ok = [m for m, v in conv.items() if all(v)]
    not_ok = [m for m, v in conv.items() if not all(v)]
    floor = [f"{m} ({odt[m]} of {len(conv[m])} rows)" for m in conv if odt.get(m)]
    md += ["", f"Converged (under 2 % from 1 to 0.5 ms) in every experiment and controller: "
           f"{', '.join(ok) or 'none'}. Not converged somewhere: {', '.join(not_ok) or 'none'}. "
           f"Scaling like O(dt), an O(dt) floor from the sampled control (zero-order hold) and "
           f"the left-rectangle quadrature: {', '.join(floor) or 'none'}.", ""]
    return md


def report_text(result: StudyResult, figures: dict[str, str], command: str = "") -> str:
    """The Markdown report."""
    cfg = result.config
    design = result.plan.design
    conf = f"{100 * cfg.confidence:g} %"
    md = ["# BSMC vs BFSMC: the comparison study (issue 10)", "",
          f"Generated by `{command or 'twmr-mj study'}`"
          + (" (**quick mode: short runs, a smoke test, not a result**)" if cfg.quick else "")
          + ".", "",
          "## Design", "",
          f"- Draws: the zero offset plus a Latin hypercube of {design.n_offsets - 1} initial "
          "offsets (x, y in [-0.15, 0.15] m, theta in [-0.3, 0.3] rad), each with "
          f"{design.n_seeds} noise seeds: {len(design.draws())} draws per experiment, all from "
          f"one generator seeded with `--seed {cfg.seed}`. Both controllers run on the same "
          "draws.",
          f"- Statistic: the paired difference d = BFSMC - BSMC per draw; mean with a {conf} "
          "cluster-bootstrap interval (offsets resampled with all their seeds, "
          f"{cfg.n_boot} resamples, widened by sqrt(K/(K-1))) and the t-interval of the "
          "per-offset means beside it. Every metric is lower-is-better: an interval below 0 "
          "says BFSMC better, above 0 BSMC better, containing 0 no difference.",
          f"- Failure (not a rank): a run that stopped early, was saturated more than "
          f"{100 * SATURATION_FRACTION:g} % of its duration, or whose peak error over the "
          f"second half exceeds {100 * SS_MAX_BOUND:g} cm. Pairs with a failed run are left "
          "out of the interval and counted; a controller failing in more than half the draws "
          "is not ranked (\"<controller> fails (k/n)\", \"both fail\").",
          "- Settle times that never came count as the run's duration (censored); a reach IAE "
          "that never ended is the whole run's IAE.",
          f"- Runs: {len(result.outcomes)} in {result.elapsed:.0f} s "
          f"({result.runs_per_second():.1f} runs/s) on {result.runner or 'the given runner'}.",
          ""]
    md += ["## Protocols", ""]
    for protocol in cfg.protocols:
        srcs = result.plan.outer_sources.get(protocol, {})
        md.append(f"- **{protocol}**: {PROTOCOL_LABEL[protocol]}. Outer-loop gains from: "
                  + "; ".join(f"{k}: {v}" for k, v in srcs.items()) + ".")
    md.append("")
    key = [m for m in KEY_METRICS if m in result.metrics]
    for protocol in cfg.protocols:
        rows = [r for r in result.rows if r.protocol == protocol]
        md += [f"## Verdicts: {PROTOCOL_LABEL[protocol]}", "",
               "Reaching phase, steady state and chattering (mean paired difference BFSMC - "
               f"BSMC with its {conf} interval).", "", *_table(rows, key), ""]
        md += ["### What holds of the thesis", ""]
        md += [f"- **{name}**: {what_holds(result, protocol, name)}" for name in cfg.experiments]
        md += [""]
        fails = []
        for name in cfg.experiments:
            f = result.failures(protocol, name)
            if any(f.values()):
                fails.append(f"- {name}: " + "; ".join(
                    f"{c.upper()} " + ", ".join(f"{k} {v}" for k, v in f[c].items())
                    for c in CONTROLLERS if f[c]))
        if fails:
            md += ["Failed runs by reason:", "", *fails, ""]
    if "forest" in figures:
        md += ["## Forest plot", "", f"![forest]({figures['forest']})", ""]
    pareto = [k for k in figures if k.startswith("pareto_")]
    if pareto:
        md += ["## Pareto: steady-state IAE against chattering (issue 10 item 6)", "",
               "Each controller's switching gains scaled together (BSMC: k_v, k_w; BFSMC: "
               "k_u_v, k_u_w; x1 is the tuned point), shared outer loop, with the scenario's "
               "pose noise (filled markers) and without (open markers); mean over "
               f"{len(result.plan.pareto_draws)} draws with noise (one seed each without). A "
               "point down and to the left of the other controller's front is better in both.",
               ""]
        md += [f"![{k}]({figures[k]})" for k in pareto] + [""]
    md += _adaptive_section(result)
    md += _dt_section(result)
    md += ["## Every comparison", "", *(line for protocol in cfg.protocols for line in (
        f"### {PROTOCOL_LABEL[protocol]}", "",
        *_table([r for r in result.rows if r.protocol == protocol], result.metrics), ""))]
    md += ["Metrics: " + "; ".join(f"`{m}` {METRICS[m][1]} [{METRICS[m][0]}]"
                                   for m in result.metrics) + ".", ""]
    return "\n".join(md)


def write_runs_csv(result: StudyResult, path: Path) -> Path:
    """One line per run: its tag, draw, completion, failure and every metric."""
    keys = sorted({k for o in result.outcomes for k in o.metrics})
    draws = result.plan.design.draws()
    with path.open("w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(["part", "tag", "draw", "offset_x", "offset_y", "offset_theta", "seed",
                    "completed", "failure", *keys])
        for t, o in zip(result.plan.tasks, result.outcomes, strict=True):
            d = draws[t.tag[-1]]
            w.writerow([t.tag[0], "/".join(str(x) for x in t.tag[1:-1]), d.index, *d.offset,
                        d.seed, o.completed, failure(o), *(o.metrics.get(k, "") for k in keys)])
    return path


def write_report(result: StudyResult, out: Path, command: str = "") -> list[Path]:
    """Write the report, figures, JSON and CSV into ``out`` (created); returns the paths."""
    out.mkdir(parents=True, exist_ok=True)
    written: list[Path] = []
    figures: dict[str, str] = {}
    p = forest_plot(result, out / "forest.png")
    if p:
        figures["forest"] = p.name
        written.append(p)
    for name in dict.fromkeys(pt.experiment for pt in result.pareto):
        p = pareto_plot(result, name, out / f"pareto_{name}.png")
        if p:
            figures[f"pareto_{name}"] = p.name
            written.append(p)
    md = out / "report.md"
    atomic.write_text(md, report_text(result, figures, command))
    js = out / "study.json"
    js.write_text(json.dumps(json_safe({**result.summary(), "design_draws":
                                        result.plan.design.as_dict()}), indent=2,
                             allow_nan=False), encoding="utf-8")
    written += [md, js, write_runs_csv(result, out / "runs.csv")]
    return written
