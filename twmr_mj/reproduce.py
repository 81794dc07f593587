"""``twmr-mj reproduce``: the thesis's chapter 5 on the physics engine, as a Markdown report.

Every experiment of chapter 5 is a scenario file in ``scenarios/``. Each is run with BSMC and
BFSMC on the MuJoCo robot (DC motors, supply limit, contact) and on the thesis-style analytic
plant (eq 3.35-3.38, ideal torques, no limits: how the thesis simulated), so the report shows
what the physics engine changes. Tables put our numbers beside the thesis's (Tables 5.1-5.4)
with the improvement of eq 5.3, and say in words where the result confirms the thesis and where
it does not. Runs are independent and go through a process pool.
"""

from __future__ import annotations

import math
import re
from collections.abc import Sequence
from concurrent.futures import Executor, ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from twmr_mj import loop, scenario

Triple = tuple[float, float, float]

# Thesis values (ITAE, IAE, ISE): Table 5.1 (nominal), 5.3 (disturbance), 5.4 (friction).
THESIS: dict[str, dict[str, Triple]] = {
    "circle": {"bsmc": (1.2815e-2, 1.19165e-2, 1.396e-4), "bfsmc": (7.057e-3, 5.7238e-3, 1.289e-5)},
    "infinity": {"bsmc": (3.513, 0.235, 4.589e-3), "bfsmc": (0.6206, 4.208e-2, 6.14e-5)},
    "spiral": {"bsmc": (0.398805, 0.330423, 4.05274e-2),
               "bfsmc": (6.8624e-2, 5.2625e-2, 1.0087e-3)},
    "infinity_disturbed": {"bsmc": (7.129, 0.7606, 2.861e-2), "bfsmc": (1.439, 0.1353, 5.685e-4)},
    "circle_friction": {"bsmc": (5.879, 0.3714, 1.853e-3), "bfsmc": (1.676, 0.1073, 1.861e-4)},
}


@dataclass(frozen=True)
class Experiment:
    """One row of the report: a scenario and where the thesis shows it."""

    scenario: str
    title: str
    where: str


EXPERIMENTS = (
    Experiment("circle", "Circle, nominal", "Table 5.1, figures 5.1-5.6"),
    Experiment("infinity", "Infinity, nominal (eq 5.1 at rate 0.25)", "Table 5.1, fig 5.39"),
    Experiment("spiral", "Spiral, nominal", "Table 5.1, figures 5.17-5.22, 5.40"),
    Experiment("square", "Square, nominal", "figures 5.23-5.28"),
    Experiment("stair", "Stair, nominal", "figures 5.13-5.16"),
    Experiment("infinity_disturbed", "Infinity with eq 5.4 disturbance and m, I change",
               "Table 5.3, figure 5.42"),
    Experiment("square_slip", "Square with eq 5.5 position disturbance (kinematic slip)",
               "figures 5.43-5.44"),
    Experiment("circle_friction", "Circle with wheel friction 0.1 / 0.09 N m",
               "Table 5.4, figure 5.45"),
)
NOISE = ("circle_noise_ekf", "circle_noise_raw", "circle_no_noise_ekf")
PHYSICS = {"mujoco": ("voltage", "MuJoCo, DC motors"),
           "analytic": ("torque", "analytic thesis-style plant, ideal torques")}
KEYS = ("itae", "iae", "ise")


@dataclass(frozen=True)
class Job:
    scenario: str
    controller: str
    physics: str


def run_job(job: Job) -> dict[str, Any]:
    """One run (a pure function of the job): metrics, counts and a 10 ms trace."""
    overrides = [f"controller={job.controller}"]
    if job.physics == "analytic":  # the thesis's setting: ideal torques
        overrides.append(f'plant="{PHYSICS[job.physics][0]}"')
    sc = scenario.load(job.scenario, overrides)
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


def jobs() -> list[Job]:
    out = [Job(e.scenario, c, p) for e in EXPERIMENTS for p in PHYSICS for c in ("bsmc", "bfsmc")]
    out += [Job(name, "bsmc", "mujoco") for name in NOISE]
    return out


def improvement(bsmc: float, bfsmc: float) -> float:
    """Eq 5.3: (P_BSMC - P_BFSMC) / P_BSMC x 100 [%]."""
    return 100.0 * (bsmc - bfsmc) / bsmc if bsmc else math.nan


def verdict(ours: float, thesis: float | None) -> str:
    """Plain words on the IAE improvement of BFSMC over BSMC."""
    if ours >= 5.0:
        word = "BFSMC better"
    elif ours <= -5.0:
        word = "BSMC better"
    else:
        word = "no real difference (within 5 %)"
    if thesis is None:
        return word
    return (f"{word}; the thesis's {thesis:.0f} % is "
            f"{'confirmed' if ours >= 0.5 * thesis else 'not confirmed'}")


def _fmt(v: float) -> str:
    return f"{v:.4g}"


def write_figures(results: dict[Job, dict[str, Any]], out: Path) -> dict[str, list[str]]:
    """x-y paths, pose errors and torques per experiment; chattering (fig 5.38); EKF."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figs: dict[str, list[str]] = {}
    for e in EXPERIMENTS:
        names = []
        tr = {c: results[Job(e.scenario, c, "mujoco")]["trace"] for c in ("bsmc", "bfsmc")}
        fig, ax = plt.subplots(1, 3, figsize=(15, 4.3))
        ax[0].plot(tr["bsmc"]["x_r"], tr["bsmc"]["y_r"], "k--", lw=1.5, label="reference")
        for c, col in (("bsmc", "C0"), ("bfsmc", "C1")):
            t = tr[c]
            ax[0].plot(t["x"], t["y"], col, lw=1, label=c.upper())
            ax[1].plot(t["t"], t["e"], col, lw=1, label=c.upper())
            ax[2].plot(t["t"], t["tau_r"], col, lw=0.8, label=f"{c.upper()} tau_R")
        ax[0].set(xlabel="x [m]", ylabel="y [m]", title=f"{e.title}: x-y")
        ax[0].axis("equal")
        ax[0].legend(fontsize=8)
        ax[1].set(xlabel="t [s]", ylabel="e [m]", title="tracking error", yscale="log")
        ax[1].legend(fontsize=8)
        ax[2].set(xlabel="t [s]", ylabel="tau_R [N m]", title="right wheel torque")
        ax[2].legend(fontsize=8)
        fig.tight_layout()
        name = f"{e.scenario}.png"
        fig.savefig(out / name, dpi=100)
        plt.close(fig)
        names.append(name)
        figs[e.scenario] = names
    # figure 5.38: chattering on the circle, a 2 s window in steady state
    fig, ax = plt.subplots(figsize=(9, 3.5))
    for c, col in (("bsmc", "C0"), ("bfsmc", "C1")):
        t = results[Job("circle", c, "mujoco")]["trace"]
        window = (t["t"] >= 20) & (t["t"] <= 22)
        ax.plot(t["t"][window], t["tau_r"][window], col, lw=1, label=f"{c.upper()} tau_R")
    ax.set(xlabel="t [s]", ylabel="tau_R [N m]", title="circle: torque in steady state "
           "(figure 5.38's comparison)")
    ax.legend()
    fig.tight_layout()
    fig.savefig(out / "chattering.png", dpi=100)
    plt.close(fig)
    figs["chattering"] = ["chattering.png"]
    # figures 5.29-5.34: EKF estimate vs truth vs measurement
    fig, ax = plt.subplots(1, 2, figsize=(12, 4.5))
    for i, name in enumerate(("circle_noise_ekf", "circle_no_noise_ekf")):
        t = results[Job(name, "bsmc", "mujoco")]["trace"]
        ax[i].plot(t["z_x"], t["z_y"], ".", ms=1, color="0.7", label="measurement")
        ax[i].plot(t["x"], t["y"], "k-", lw=1.5, label="truth")
        ax[i].plot(t["x_hat"], t["y_hat"], "C3--", lw=1, label="EKF estimate")
        ax[i].set(xlabel="x [m]", ylabel="y [m]", title=name)
        ax[i].axis("equal")
        ax[i].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "ekf.png", dpi=100)
    plt.close(fig)
    figs["ekf"] = ["ekf.png"]
    return figs


def headline_table(results: dict[Job, dict[str, Any]]) -> str:
    """The README's table: IAE of both controllers, ours (MuJoCo) vs the thesis."""
    lines = ["| experiment | BSMC IAE | BFSMC IAE | improvement % | thesis BSMC IAE | "
             "thesis BFSMC IAE | thesis improvement % |", "|---|---|---|---|---|---|---|"]
    for e in EXPERIMENTS:
        b = results[Job(e.scenario, "bsmc", "mujoco")]["metrics"]["iae"]
        f = results[Job(e.scenario, "bfsmc", "mujoco")]["metrics"]["iae"]
        th = THESIS.get(e.scenario)
        tcols = (f"{_fmt(th['bsmc'][1])} | {_fmt(th['bfsmc'][1])} | "
                 f"{improvement(th['bsmc'][1], th['bfsmc'][1]):.1f}" if th else " | | ")
        lines.append(f"| {e.title} | {_fmt(b)} | {_fmt(f)} | {improvement(b, f):.1f} | "
                     f"{tcols} |")
    return "\n".join(lines)


def report(results: dict[Job, dict[str, Any]], figs: dict[str, list[str]]) -> str:
    """The Markdown report."""
    md = ["# twmr-mj: the thesis's chapter 5 on a physics engine", "",
          "Generated by `twmr-mj reproduce`. Each experiment runs BSMC and BFSMC with the gains",
          "its scenario file names, on the MuJoCo robot (DC motors with a 24 V supply, contact)",
          "and on the thesis-style analytic plant (eq 3.35-3.38, ideal torques, no limits).",
          "Improvement is eq 5.3 on the metric, (P_BSMC - P_BFSMC) / P_BSMC x 100.", ""]
    for e in EXPERIMENTS:
        md += [f"## {e.title}", "", f"Scenario `scenarios/{e.scenario}.toml`; thesis: {e.where}.",
               "", "| plant | controller | ITAE | IAE | ISE | saturated [s] | note |",
               "|---|---|---|---|---|---|---|"]
        th = THESIS.get(e.scenario)
        if th:
            for c in ("bsmc", "bfsmc"):
                md.append(f"| thesis (Simulink) | {c.upper()} | "
                          + " | ".join(_fmt(v) for v in th[c]) + " | | |")
        iae_imp: dict[str, float] = {}
        for phys, (_, label) in PHYSICS.items():
            runs = {c: results[Job(e.scenario, c, phys)] for c in ("bsmc", "bfsmc")}
            for c, r in runs.items():
                m = r["metrics"]
                note = r["stop"].replace("|", "/") if r["stop"] else ""
                md.append(f"| {label} | {c.upper()} | {_fmt(m['itae'])} | {_fmt(m['iae'])} | "
                          f"{_fmt(m['ise'])} | {m['saturation_time']:.2f} | {note} |")
            imps = [improvement(runs["bsmc"]["metrics"][k], runs["bfsmc"]["metrics"][k])
                    for k in KEYS]
            iae_imp[phys] = imps[1]
            md.append(f"| {label} | improvement % | {imps[0]:.1f} | {imps[1]:.1f} | "
                      f"{imps[2]:.1f} | | |")
        thesis_imp = improvement(th["bsmc"][1], th["bfsmc"][1]) if th else None
        md += ["", f"On MuJoCo: {verdict(iae_imp['mujoco'], thesis_imp)}. "
               f"On the thesis-style plant: {verdict(iae_imp['analytic'], thesis_imp)}.", ""]
        md += [f"![{e.scenario}]({name})" for name in figs[e.scenario]] + [""]
    md += ["## Chattering (figure 5.38)", "",
           "| controller | chattering TV(tau)/T [N m/s] | effort [N^2 m^2 s] |", "|---|---|---|"]
    for c in ("bsmc", "bfsmc"):
        m = results[Job("circle", c, "mujoco")]["metrics"]
        md.append(f"| {c.upper()} | {m['chattering']:.4g} | {m['effort']:.4g} |")
    md += ["", "![chattering](chattering.png)", ""]
    md += ["## EKF under noise (section 5.3, figures 5.29-5.37)", "",
           "Pose noise of power 4e-6 at 1 ms (std 0.063 m / rad), a measurement every 1 ms, "
           "BSMC on the estimate or on the raw measurement.", "",
           "| scenario | pose used | RMS position error of what the controller sees [m] | "
           "IAE [m s] |", "|---|---|---|---|"]
    for name in NOISE:
        r = results[Job(name, "bsmc", "mujoco")]
        t = r["trace"]
        seen = ("x_hat", "y_hat") if "ekf" in name else ("z_x", "z_y")
        rms = float(np.sqrt(np.mean((t[seen[0]] - t["x"]) ** 2 + (t[seen[1]] - t["y"]) ** 2)))
        rms_meas = float(np.sqrt(np.mean((t["z_x"] - t["x"]) ** 2 + (t["z_y"] - t["y"]) ** 2)))
        md.append(f"| {name} | {'EKF' if 'ekf' in name else 'raw'} | {rms:.4g} "
                  f"(raw measurement: {rms_meas:.4g}) | {_fmt(r['metrics']['iae'])} |")
    md += ["", "![ekf](ekf.png)", "", "## Headline (README)", "", headline_table(results), ""]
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
    tmp = readme.with_suffix(".md.tmp")
    tmp.write_text(new, encoding="utf-8")
    tmp.replace(readme)


def reproduce(out: Path, workers: int = 2, executor: Executor | None = None,
              only: Sequence[Job] | None = None) -> tuple[Path, str]:
    """Run every job, write figures and ``report.md`` into ``out``; returns (path, table)."""
    todo = list(only) if only is not None else jobs()
    own = executor is None
    pool = executor or ProcessPoolExecutor(max_workers=workers)
    try:
        results = dict(zip(todo, pool.map(run_job, todo), strict=True))
    finally:
        if own:
            pool.shutdown(cancel_futures=True)
    out.mkdir(parents=True, exist_ok=True)
    figs = write_figures(results, out)
    text = report(results, figs)
    tmp = out / "report.md.tmp"
    tmp.write_text(text, encoding="utf-8")
    path = out / "report.md"
    tmp.replace(path)
    return path, headline_table(results)
