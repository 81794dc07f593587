"""``twmr-mj reproduce``: the thesis's chapter 5 on the physics engine, rebuilt on the study.

Every chapter-5 experiment is a study experiment (``twmr_mj.study.experiments``: a scenario
file plus overrides). The verdicts come from the comparison study (``twmr_mj.study``): both
inner loops behind one shared outer loop, on the same draws (the zero offset plus a Latin
hypercube of initial offsets, each with several noise seeds), the mean paired difference
BFSMC - BSMC with a 95 % interval, failures flagged and never ranked, reaching phase and steady
state apart. The thesis's own numbers (Tables 5.1-5.4) stay beside ours, with a sentence per
experiment on what holds.

Beside the statistics, one example run per experiment and controller from the scenario's own
start offset, on the MuJoCo robot and on the thesis-style analytic plant (eq 3.35-3.38, ideal
torques, no limits: how the thesis simulated), gives the figures (x-y path, error, torques) and
a one-run row for the analytic plant, labelled as one run.

Files: ``report.md`` and its figures, and the study's own report, JSON and CSV in ``study/``.
"""

from __future__ import annotations

import math
import re
from collections.abc import Sequence
from concurrent.futures import Executor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from twmr_mj import atomic, loop, scenario, thesis

THESIS = thesis.RESULTS
"""The thesis's (ITAE, IAE, ISE), Tables 5.1, 5.3, 5.4 (``twmr_mj.thesis``)."""
PHYSICS = {"mujoco": ("voltage", "MuJoCo, DC motors"),
           "analytic": ("torque", "analytic thesis-style plant, ideal torques")}
KEYS = ("itae", "iae", "ise")
VERDICT_METRICS = (("iae", "IAE"), ("reach_iae", "reaching IAE"), ("ss_iae", "steady IAE"),
                   ("chattering", "chattering"))
"""The headline's verdict columns: whole-run IAE, reaching phase, steady state, chattering."""
EKF_CHECK = ("circle_noise_ekf", "circle_no_noise_ekf")
"""The example runs of the EKF figure (BSMC on the estimate, with and without pose noise)."""


def improvement(bsmc: float, bfsmc: float) -> float:
    """Eq 5.3: (P_BSMC - P_BFSMC) / P_BSMC x 100 [%]."""
    return 100.0 * (bsmc - bfsmc) / bsmc if bsmc else math.nan


@dataclass(frozen=True)
class Job:
    """One example run: a study experiment, a controller, a plant."""

    experiment: str
    controller: str
    physics: str


def run_job(job: Job) -> dict[str, Any]:
    """One example run from the scenario's own start offset (a pure function of the job):
    metrics, counts and a 10 ms trace."""
    from twmr_mj.study import experiments as exps

    e = exps.EXPERIMENTS[job.experiment] if job.experiment in exps.EXPERIMENTS else None
    name = e.scenario if e is not None else job.experiment
    overrides = [*(e.overrides if e is not None else ()), f"controller={job.controller}"]
    if job.physics == "analytic":  # the thesis's setting: ideal torques
        overrides.append(f'plant="{PHYSICS[job.physics][0]}"')
    sc = scenario.load(name, overrides)
    try:
        result = loop.run(sc, trace_every=0.01, physics=job.physics)
        stop = ""
    except loop.RunInterrupted:
        raise
    except loop.RunDiverged as exc:
        assert exc.result is not None
        result, stop = exc.result, str(exc)
    return {"metrics": result.metrics, "counts": result.counts, "trace": result.trace,
            "stop": stop}


def experiments() -> list[str]:
    """The chapter-5 experiments: every available study experiment."""
    from twmr_mj.study import experiments as exps

    return list(exps.available())


def jobs(names: Sequence[str] | None = None) -> list[Job]:
    """The example runs: every experiment x controller x plant, and the EKF figure's runs."""
    names = list(names) if names is not None else experiments()
    out = [Job(e, c, p) for e in names for p in PHYSICS for c in ("bsmc", "bfsmc")]
    out += [Job(name, "bsmc", "mujoco") for name in EKF_CHECK
            if Job(name, "bsmc", "mujoco") not in out]
    return out


def _fmt(v: float) -> str:
    return f"{v:.4g}" if math.isfinite(v) else "-"


def write_figures(results: dict[Job, dict[str, Any]], names: Sequence[str], out: Path
                  ) -> dict[str, list[str]]:
    """Per experiment: x-y paths, tracking error and both wheel torques of the example runs
    on MuJoCo (BSMC solid, BFSMC dashed, start and end marked); chattering in steady state
    (figure 5.38); the EKF figure."""
    from twmr_mj.study.report import figure_style

    with figure_style():
        return _write_figures(results, names, out)


def _write_figures(results: dict[Job, dict[str, Any]], names: Sequence[str], out: Path
                   ) -> dict[str, list[str]]:
    from twmr_mj.plots import subplots
    from twmr_mj.study.report import STYLE

    figs: dict[str, list[str]] = {}
    for e in names:
        tr = {c: results[Job(e, c, "mujoco")]["trace"] for c in ("bsmc", "bfsmc")}
        if not all(tr.values()):
            continue
        fig, ax = subplots(1, 3, figsize=(15, 4.4))
        ref = tr["bsmc"]
        ax[0].plot(ref["x_r"], ref["y_r"], color="0.6", lw=3, label="reference", zorder=1)
        for c in ("bsmc", "bfsmc"):
            t, st = tr[c], STYLE[c]
            kw = {"color": st["color"], "linestyle": st["linestyle"], "label": st["label"]}
            ax[0].plot(t["x"], t["y"], lw=1.2, zorder=2, **kw)
            ax[0].plot(t["x"][0], t["y"][0], marker="o", color=st["color"], ms=6)
            ax[0].plot(t["x"][-1], t["y"][-1], marker="s", color=st["color"], ms=6)
            ax[1].semilogy(t["t"], np.maximum(t["e"], 1e-6), lw=1, **kw)
            ax[2].plot(t["t"], t["tau_r"], lw=0.8, **{**kw, "label": f"{st['label']} tau_R"})
            ax[2].plot(t["t"], t["tau_l"], lw=0.8, alpha=0.5,
                       **{**kw, "label": f"{st['label']} tau_L"})
        ax[0].set(xlabel="x [m]", ylabel="y [m]", title=f"{e}: x-y (o start, s end)")
        ax[0].axis("equal")
        ax[1].set(xlabel="t [s]", ylabel="position error e [m]", title="tracking error")
        ax[2].set(xlabel="t [s]", ylabel="wheel torque [N m]", title="wheel torques")
        for a in ax:
            a.legend(loc="best")
        fig.tight_layout()
        name = f"{e}.png"
        fig.savefig(out / name, dpi=110)
        figs[e] = [name]
    if "circle" in names:  # figure 5.38: chattering on the circle, 2 s of steady state
        fig, ax = subplots(figsize=(9, 3.6))
        for c in ("bsmc", "bfsmc"):
            t, st = results[Job("circle", c, "mujoco")]["trace"], STYLE[c]
            window = (t["t"] >= 20) & (t["t"] <= 22)
            ax.plot(t["t"][window], t["tau_r"][window], color=st["color"],
                    linestyle=st["linestyle"], lw=1, label=f"{st['label']} tau_R")
        ax.set(xlabel="t [s]", ylabel="tau_R [N m]",
               title="circle: right wheel torque in steady state (figure 5.38's comparison)")
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0))
        fig.tight_layout()
        fig.savefig(out / "chattering.png", dpi=110)
        figs["chattering"] = ["chattering.png"]
    fig, ax = subplots(1, 2, figsize=(12, 4.6))
    for i, name in enumerate(EKF_CHECK):
        t = results[Job(name, "bsmc", "mujoco")]["trace"]
        ax[i].plot(t["z_x"], t["z_y"], ".", ms=1, color="0.7", label="measurement")
        ax[i].plot(t["x"], t["y"], "k-", lw=1.5, label="truth")
        ax[i].plot(t["x_hat"], t["y_hat"], "--", color="#c00000", lw=1, label="EKF estimate")
        ax[i].set(xlabel="x [m]", ylabel="y [m]", title=name)
        ax[i].axis("equal")
        ax[i].legend(loc="upper right")
    fig.tight_layout()
    fig.savefig(out / "ekf.png", dpi=110)
    figs["ekf"] = ["ekf.png"]
    return figs


def thesis_note(where: str) -> str:
    """The note of a thesis row: where its numbers are and what they are."""
    return (f"{where}: one Simulink run from one start; no reaching, steady-state or "
            "chattering numbers published")


def study_note(n_pairs: int, n_draws: int, fails: dict[str, int]) -> str:
    """The note of a study row: what the means are over, and the failures by reason
    (``StudyResult.failures``: stopped / saturated > half the run / steady error > 5 cm)."""
    text = f"mean over the {n_pairs} of {n_draws} draws where neither failed"
    if n_pairs == 0:
        text = f"no valid pair of {n_draws} draws: not ranked"
    words = {"stopped": "stopped early", "saturated": "saturated > half the run",
             "steady-state": "steady error > 5 cm"}
    if fails:
        text += "; failed: " + ", ".join(f"{k} {words.get(why, why)}"
                                         for why, k in sorted(fails.items()))
    else:
        text += "; no run failed"
    return text


def analytic_note(stop: str) -> str:
    """The note of a thesis-style analytic row: one run, ideal torques, how it ended."""
    ended = f"stopped: {stop.replace('|', '/')}" if stop else "completed"
    return ("one run from the scenario's start; ideal torques, no motor or supply limit "
            f"(saturated [s] is 0 by construction); {ended}")


def _short_holds(study: Any, protocol: str, experiment: str) -> str:
    """A few words: does the thesis's claim hold here (from the IAE interval)?"""
    from twmr_mj.study import experiments as exps
    from twmr_mj.study.report import _row
    from twmr_mj.study.stats import BETTER, NO_DIFFERENCE

    e = exps.EXPERIMENTS[experiment]
    r = _row(study, protocol, experiment, "iae")
    if r is None:
        return ""
    v = r.stats.verdict
    if e.claim:
        return "no claim to check"
    if v == BETTER["bfsmc"]:
        if e.thesis in THESIS:
            th = THESIS[str(e.thesis)]
            if -100 * r.stats.rel_diff < 0.5 * improvement(th["bsmc"][1], th["bfsmc"][1]):
                return "direction holds, size does not"
        return "holds"
    if v == BETTER["bsmc"]:
        return "reversed"
    if v == NO_DIFFERENCE:
        return "does not hold (no difference)"
    return "cannot be judged (failures)"


def _cell(study: Any, protocol: str, experiment: str, metric: str) -> str:
    from twmr_mj.study.report import _row

    r = _row(study, protocol, experiment, metric)
    if r is None:
        return ""
    s = r.stats
    if _failed(s.verdict) or not math.isfinite(s.mean_diff):
        return s.verdict  # a failure is not a rank: no numbers beside it
    return f"{s.verdict} ({100 * s.rel_diff:+.1f} %)"


def _failed(verdict: str) -> bool:
    """A verdict that is not a ranking (a failure or too few pairs): not better, not equal."""
    from twmr_mj.study.stats import BETTER, NO_DIFFERENCE

    return verdict not in (*BETTER.values(), NO_DIFFERENCE)


def headline_table(study: Any, protocol: str = "shared") -> str:
    """The README's table: means over the draws, the IAE interval, the verdicts, the thesis."""
    from twmr_mj.study import experiments as exps
    from twmr_mj.study.report import _row

    d = study.plan.design
    lines = [f"Shared outer loop; {len(d.draws())} draws per experiment (zero offset + "
             f"{d.n_offsets - 1} offsets, x {d.n_seeds} noise seeds), the same for both; verdicts "
             "from the 95 % interval of the paired difference BFSMC - BSMC (in brackets: its "
             "mean relative to BSMC).", "",
             "| experiment | BSMC IAE | BFSMC IAE | BFSMC - BSMC [95 % CI] | "
             + " | ".join(label for _, label in VERDICT_METRICS)
             + " | thesis improvement % | thesis claim |",
             "|---|---|---|---|" + "---|" * len(VERDICT_METRICS) + "---|---|"]
    for name in study.config.experiments:
        e = exps.EXPERIMENTS[name]
        r = _row(study, protocol, name, "iae")
        if r is None:
            continue
        s = r.stats
        failed = _failed(s.verdict)
        ci = (f"{s.mean_diff:+.3g} [{s.ci[0]:+.3g}, {s.ci[1]:+.3g}]"
              if math.isfinite(s.mean_diff) and not failed else "-")
        th = THESIS.get(e.thesis or "")
        imp = f"{improvement(th['bsmc'][1], th['bfsmc'][1]):.1f}" if th else ""
        cells = [_cell(study, protocol, name, m) for m, _ in VERDICT_METRICS]
        means = ("-", "-") if failed else (_fmt(s.mean_bsmc), _fmt(s.mean_bfsmc))
        lines.append(f"| {e.title} | {means[0]} | {means[1]} | {ci} | "
                     + " | ".join(cells) + f" | {imp} | {_short_holds(study, protocol, name)} |")
    return "\n".join(lines)


def report(study: Any, results: dict[Job, dict[str, Any]], figs: dict[str, list[str]]) -> str:
    """The Markdown report."""
    from twmr_mj.study import experiments as exps
    from twmr_mj.study.report import _row, what_holds

    cfg = study.config
    md = ["# twmr-mj: the thesis's chapter 5 on a physics engine", "",
          "Generated by `twmr-mj reproduce`, on the comparison study (`twmr_mj.study`; its own "
          "report, JSON and per-run CSV are in `study/`). Per experiment both inner loops run "
          "behind one shared outer loop on the same draws; the verdicts come from the 95 % "
          "interval of the paired difference BFSMC - BSMC, failures are flagged and never "
          "ranked, and the reaching phase and the steady state are compared apart. The "
          "thesis's numbers (its Simulink runs: one run, one start) stay beside ours.", "",
          "## Headline", "", headline_table(study), ""]
    for name in cfg.experiments:
        e = exps.EXPERIMENTS[name]
        md += [f"## {e.title}", "", f"Experiment `{name}` (scenario `scenarios/{e.scenario}."
               f"toml`{', with ' + ', '.join(e.overrides) if e.overrides else ''}); thesis: "
               f"{e.where}.", "", what_holds(study, "shared", name), "",
               "| source | controller | ITAE | IAE | ISE | reaching IAE | steady IAE | "
               "chattering [N m/s] | saturated [s] | note |",
               "|---|---|---|---|---|---|---|---|---|---|"]
        th = THESIS.get(e.thesis or "")
        if th:
            for c in ("bsmc", "bfsmc"):
                md.append(f"| thesis (Simulink, one run) | {c.upper()} | "
                          + " | ".join(_fmt(v) for v in th[c])
                          + f" | | | | | {thesis_note(e.where)} |")
        n_draws = len(study.plan.design.draws())
        fails_by = study.failures("shared", name)
        for c in ("bsmc", "bfsmc"):
            vals = []
            for m in ("itae", "iae", "ise", "reach_iae", "ss_iae", "chattering",
                      "saturation_time"):
                r = _row(study, "shared", name, m)
                vals.append(_fmt(getattr(r.stats, f"mean_{c}")) if r else "-")
            r = _row(study, "shared", name, "iae")
            note = study_note(r.stats.n if r else 0, n_draws, fails_by.get(c, {}))
            md.append(f"| MuJoCo, study | {c.upper()} | " + " | ".join(vals) + f" | {note} |")
        for c in ("bsmc", "bfsmc"):
            res = results.get(Job(name, c, "analytic"))
            if res is None:
                continue
            m = res["metrics"]
            note = analytic_note(res["stop"])
            md.append(f"| {PHYSICS['analytic'][1]}, one run | {c.upper()} | "
                      + " | ".join(_fmt(m.get(k, math.nan)) for k in
                                   ("itae", "iae", "ise", "reach_iae", "ss_iae", "chattering",
                                    "saturation_time")) + f" | {note} |")
        a = {c: results.get(Job(name, c, "analytic")) for c in ("bsmc", "bfsmc")}
        if all(a.values()):
            ia = improvement(a["bsmc"]["metrics"]["iae"], a["bfsmc"]["metrics"]["iae"])  # type: ignore[index]
            md += ["", f"On the thesis-style plant (one run from the scenario's start): "
                   f"BFSMC's IAE improvement over BSMC (eq 5.3) is {ia:+.1f} % (one run, no "
                   "interval; positive: BFSMC lower)."]
        md += [""] + [f"![{name}]({f})" for f in figs.get(name, [])] + [""]
    if "chattering" in figs:
        md += ["## Chattering (figure 5.38)", "",
               "Example runs on the circle; the study's chattering verdicts are in the headline "
               "and `study/report.md` (whole run and steady state apart).", "",
               "![chattering](chattering.png)", ""]
    md += ["## EKF under noise (section 5.3, figures 5.29-5.37)", "",
           "Example runs, BSMC on the EKF estimate; the study compares the estimate against the "
           "raw measurement over all draws (see the circle_noise_raw section).", "",
           "| run | RMS error of the EKF estimate [m] | RMS error of the raw measurement [m] |",
           "|---|---|---|"]
    for name in EKF_CHECK:
        t = results[Job(name, "bsmc", "mujoco")]["trace"]
        rms = float(np.sqrt(np.mean((t["x_hat"] - t["x"]) ** 2 + (t["y_hat"] - t["y"]) ** 2)))
        raw = float(np.sqrt(np.mean((t["z_x"] - t["x"]) ** 2 + (t["z_y"] - t["y"]) ** 2)))
        md.append(f"| {name} | {rms:.4g} | {raw:.4g} |")
    md += ["", "![ekf](ekf.png)", ""]
    return "\n".join(md)


README_BEGIN = "<!-- reproduce:begin -->"
README_END = "<!-- reproduce:end -->"


def update_readme(readme: Path, table: str) -> None:
    """Replace the table between the reproduce markers in the README (written atomically)."""
    text = readme.read_text(encoding="utf-8")
    pattern = re.compile(re.escape(README_BEGIN) + ".*?" + re.escape(README_END), re.S)
    if not pattern.search(text):
        raise ValueError(f"{readme}: no {README_BEGIN} ... {README_END} markers")
    new = pattern.sub(lambda _: f"{README_BEGIN}\n{table}\n{README_END}", text)
    atomic.write_text(readme, new)


def reproduce(out: Path, workers: int = 2, executor: Executor | None = None, *,
              names: Sequence[str] | None = None, n_offsets: int = 16, n_seeds: int = 5,
              seed: int = 0, overrides: Sequence[str] = (), engine: str = "auto",
              scheduler: str | None = None, quiet: bool = False) -> tuple[Path, str]:
    """Run the study on the chapter-5 experiments and the example runs; write the figures,
    ``report.md`` and ``study/``; returns (path of report.md, headline table)."""
    from twmr_mj.study import core, runner
    from twmr_mj.study.report import write_report
    from twmr_mj.tuning import batch

    names = list(names) if names is not None else experiments()
    config = core.StudyConfig(experiments=tuple(names), protocols=("shared",),
                              n_offsets=n_offsets, n_seeds=n_seeds, seed=seed,
                              overrides=tuple(overrides), pareto=False, discretisation=False)
    plan = core.plan_study(config)
    with runner.PoolRunner(workers, scheduler, engine=engine, label="reproduce: study",
                           quiet=quiet) as pool:
        study = core.run_study(config, pool, plan=plan, runner_name=pool.description)
        todo = jobs(names)
        handle = pool.handle if executor is None else executor
        assert handle is not None
        results = dict(zip(todo, batch.map_runs(handle, run_job, todo), strict=True))
    out.mkdir(parents=True, exist_ok=True)
    write_report(study, out / "study")
    figs = write_figures(results, names, out)
    text = report(study, results, figs)
    path = atomic.write_text(out / "report.md", text)
    return path, headline_table(study)
