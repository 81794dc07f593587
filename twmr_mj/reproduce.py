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

import functools
import math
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
QUICK_OVERRIDES = ("duration=4",)
"""``reproduce --quick``'s overrides: 4 s runs, the study's and the example runs."""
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


def job_scenario(job: Job, extra: Sequence[str] = ()) -> scenario.Scenario:
    """The scenario of an example run: the experiment's file and overrides, the controller,
    on the analytic plant the thesis's setting (ideal torques), then ``extra`` (reproduce's
    own overrides: ``--quick``'s duration)."""
    from twmr_mj.study import experiments as exps

    e = exps.EXPERIMENTS[job.experiment] if job.experiment in exps.EXPERIMENTS else None
    name = e.scenario if e is not None else job.experiment
    overrides = [*(e.overrides if e is not None else ()), f"controller={job.controller}"]
    if job.physics == "analytic":  # the thesis's setting: ideal torques
        overrides.append(f'plant="{PHYSICS[job.physics][0]}"')
    return scenario.load(name, [*overrides, *extra])


def run_job(job: Job, extra: Sequence[str] = ()) -> dict[str, Any]:
    """One example run from the scenario's own start offset (a pure function of the job and
    ``extra``, :func:`job_scenario`'s): metrics, counts and a 10 ms trace."""
    sc = job_scenario(job, extra)
    try:
        result = loop.run(sc, trace_every=0.01, physics=job.physics)
        stop = ""
    except loop.RunInterrupted:
        raise
    except loop.RunDiverged as exc:
        assert exc.result is not None
        result, stop = exc.result, str(exc)
    return {"metrics": result.metrics, "counts": result.counts, "trace": result.trace,
            "stop": stop, "duration": sc.duration}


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


def write_figures(results: dict[Job, dict[str, Any]], names: Sequence[str], out: Path,
                  executor: Executor | None = None, extra: Sequence[str] = ()
                  ) -> dict[str, list[str]]:
    """Per experiment: the example runs on MuJoCo, BSMC and BFSMC overlaid
    (``run_plots.overview``: x-y with start and end, error on a log axis, v and omega against
    the reference, both wheels' torques and voltages with their limits, windows shaded) and
    their sliding surfaces; chattering in steady state (figure 5.38); the EKF figure.

    Each of these is a :func:`render_figure` of its own runs' traces, so ``executor`` (a
    process pool on this machine: the files are written where it runs) renders them side by
    side; without it they are rendered here, one after the other. Returns the file names by
    figure, in this order either way. ``extra``: the runs' overrides (:func:`job_scenario`).
    """
    items = figure_items(results, names)
    extra = tuple(extra)
    if executor is None:
        done = [render_figure(kind, name, traces, out, extra) for kind, name, traces in items]
    else:
        futures = [executor.submit(render_figure, kind, name, traces, out, extra)
                   for kind, name, traces in items]
        done = [f.result() for f in futures]
    return {key: files for key, files in done if files}


def figure_items(results: dict[Job, dict[str, Any]], names: Sequence[str]
                 ) -> list[tuple[str, str, dict[str, Any]]]:
    """What :func:`write_figures` renders: (kind, name, the traces it draws), kind
    ``experiment`` (traces by controller), ``chattering`` or ``ekf`` (traces by run)."""
    items: list[tuple[str, str, dict[str, Any]]] = []
    for e in names:
        tr = {c: results[Job(e, c, "mujoco")]["trace"] for c in ("bsmc", "bfsmc")}
        if all(tr.values()):
            items.append(("experiment", e, tr))
    if "circle" in names:  # figure 5.38: chattering on the circle, 2 s of steady state
        items.append(("chattering", "circle",
                      {c: results[Job("circle", c, "mujoco")]["trace"] for c in ("bsmc", "bfsmc")}))
    ekf_runs = [*EKF_CHECK, *(["circle_noise_raw"] if Job("circle_noise_raw", "bsmc", "mujoco")
                              in results else [])]
    items.append(("ekf", "ekf", {n: results[Job(n, "bsmc", "mujoco")]["trace"] for n in ekf_runs}))
    return items


def render_figure(kind: str, name: str, traces: dict[str, Any], out: Path,
                  extra: Sequence[str] = ()) -> tuple[str, list[str]]:
    """One item of :func:`figure_items` as PNG(s) in ``out``: (its key in the report, the
    file names written). A pure function of its arguments, for a worker process."""
    from twmr_mj.study.report import figure_style

    with figure_style():
        if kind == "experiment":
            return name, _experiment_figures(name, traces, out, extra)
        if kind == "chattering":
            duration = job_scenario(Job(name, "bsmc", "mujoco"), extra).duration
            return "chattering", [_chattering_figure(traces, out, duration)]
        if kind == "ekf":
            duration = job_scenario(Job(EKF_CHECK[0], "bsmc", "mujoco"), extra).duration
            return "ekf", [_ekf_figure(traces, out, duration)]
    raise ValueError(f"render_figure: unknown kind {kind!r}")


def _experiment_figures(e: str, tr: dict[str, Any], out: Path, extra: Sequence[str]
                        ) -> list[str]:
    from twmr_mj import plots, run_plots

    ctx = run_plots.context(job_scenario(Job(e, "bsmc", "mujoco"), extra), list(tr),
                            f"experiment {e}: example run from the scenario's start, MuJoCo")
    plots.save(run_plots.overview(tr, ctx), out / f"{e}.png")
    files = [f"{e}.png"]
    fig_s = run_plots.sliding(tr, ctx)
    if fig_s is not None:
        plots.save(fig_s, out / f"{e}_sliding.png")
        files.append(f"{e}_sliding.png")
    return files


def chattering_window(duration: float) -> tuple[float, float]:
    """The steady-state window of figure 5.38's comparison [s]: 20-22 s of the 30 s circle,
    the same share of a shorter run (``--quick``)."""
    lo = duration * 2.0 / 3.0
    return lo, min(duration, lo + 2.0 * duration / 30.0)


def _chattering_figure(tr: dict[str, Any], out: Path, duration: float) -> str:
    from twmr_mj import plots

    lo, hi = chattering_window(duration)
    fig, axes = plots.subplots(2, 1, figsize=(10, 6.4), sharex=True, layout="constrained")
    for ax, side, wheel in ((axes[0], "r", "right"), (axes[1], "l", "left")):
        for c in ("bsmc", "bfsmc"):
            t, st = tr[c], plots.CONTROLLER_STYLE[c]
            window = (t["t"] >= lo) & (t["t"] <= hi)
            ax.plot(t["t"][window], t[f"tau_{side}"][window], color=st["color"],
                    linestyle=st["linestyle"], lw=st["lw"], label=st["label"])
        ax.set(ylabel=f"tau_{side.upper()} ({wheel} wheel) [N m]")
    axes[1].set_xlabel("t [s]")
    fig.suptitle(f"Chattering: wheel torques in steady state, t = {lo:.3g}-{hi:.3g} s (figure "
                 f"5.38's comparison)\ncircle, {duration:g} s, EKF pose, voltage plant, seed 0; "
                 "example runs from the scenario's start (trace sampled every 10 ms)",
                 fontsize=10)
    fig.legend(*axes[0].get_legend_handles_labels(), loc="outside lower center", ncol=2,
               frameon=False)
    plots.save(fig, out / "chattering.png")
    return "chattering.png"


def _ekf_figure(runs: dict[str, Any], out: Path, duration: float) -> str:
    from twmr_mj import plots

    fig, ax = plots.subplots(1, len(runs), figsize=(5.2 * len(runs), 5.6),
                             layout="constrained", squeeze=False)
    for i, (name, t) in enumerate(runs.items()):
        a = ax[0, i]
        a.plot(t["z_x"], t["z_y"], ".", ms=1, color="0.65", label="pose measurement")
        a.plot(t["x"], t["y"], "-", color="k", lw=1.6, label="truth")
        raw = name.endswith("_raw")
        if not raw:  # on the raw run the controller's pose is the measurement itself
            a.plot(t["x_hat"], t["y_hat"], "--", color="#c00000", lw=1.1, label="EKF estimate")
        rms = float(np.sqrt(np.mean((t["x_hat"] - t["x"]) ** 2 + (t["y_hat"] - t["y"]) ** 2)))
        what = ("BSMC on the raw measurement, no EKF" if raw else "BSMC on the EKF estimate")
        a.set(xlabel="x [m]", ylabel="y [m]",
              title=f"{name}\n{what}\nRMS error of the pose it used: {1000 * rms:.3g} mm")
        a.title.set_fontsize(9)
        a.set_aspect("equal", adjustable="datalim")
        a.grid(True, alpha=0.3)
    handles: dict[str, Any] = {}
    for a in ax[0]:
        for h, lab in zip(*a.get_legend_handles_labels(), strict=True):
            handles.setdefault(lab, h)
    fig.suptitle("EKF under pose noise (section 5.3, figures 5.29-5.37): circle, "
                 f"{duration:g} s, voltage plant, seed 0", fontsize=10)
    fig.legend(list(handles.values()), list(handles), loc="outside lower center",
               ncol=len(handles), frameon=False, markerscale=6)
    plots.save(fig, out / "ekf.png")
    return "ekf.png"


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


def analytic_note(stop: str, duration: float | None = None) -> str:
    """The note of a thesis-style analytic row: one run (of ``duration`` seconds), ideal
    torques, how it ended."""
    ended = f"stopped: {stop.replace('|', '/')}" if stop else "completed"
    run = f"one run of {duration:g} s" if duration is not None else "one run"
    return (f"{run} from the scenario's start; ideal torques, no motor or supply limit "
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
             "mean relative to BSMC; negative: BFSMC's index is lower). The thesis's "
             "improvement is eq 5.3, (BSMC - BFSMC) / BSMC x 100: positive when BFSMC's is "
             "lower.", "",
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
          "thesis's numbers (its Simulink runs: one run, one start) stay beside ours.", ""]
    if cfg.overrides:
        md += [f"**Every run here, the study's and the example runs, with "
               f"{', '.join(f'`{o}`' for o in cfg.overrides)}"
               + (" (`--quick`: a smoke test, not a result).**"
                  if tuple(cfg.overrides) == QUICK_OVERRIDES else ".**"), ""]
    md += ["## Headline", "", headline_table(study), ""]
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
            note = analytic_note(res["stop"], res.get("duration"))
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
    from twmr_mj import readme_block

    readme_block.replace_block(readme, "reproduce", table)


def reproduce(out: Path, workers: int = 2, executor: Executor | None = None, *,
              names: Sequence[str] | None = None, n_offsets: int = 16, n_seeds: int = 5,
              seed: int = 0, overrides: Sequence[str] = (), engine: str = "auto",
              scheduler: str | None = None, quiet: bool = False) -> tuple[Path, str]:
    """Run the study on the chapter-5 experiments and the example runs; write the figures,
    ``report.md`` and ``study/``; returns (path of report.md, headline table).
    ``overrides`` go to the study's runs and the example runs alike (``--quick``: 4 s)."""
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
        bar = batch.ProgressLine("reproduce: example runs", len(todo), quiet=quiet)
        bar.log(f"reproduce: {len(todo)} example runs (figures, the analytic plant's rows) "
                f"on {pool.description}")
        count = [0]

        def ran(_: int, __: dict[str, Any]) -> None:
            count[0] += 1
            bar.update(count[0])

        try:
            results = dict(zip(todo, batch.map_runs(
                handle, functools.partial(run_job, extra=tuple(overrides)), todo,
                on_result=ran), strict=True))
        finally:
            bar.close()
        out.mkdir(parents=True, exist_ok=True)
        # the figures on the pool's processes when it is this machine's (they write files)
        figs = write_figures(results, names, out,
                             executor=handle.executor if handle is pool.handle
                             and handle.can_renew else None, extra=overrides)
    write_report(study, out / "study")
    text = report(study, results, figs)
    path = atomic.write_text(out / "report.md", text)
    return path, headline_table(study)
