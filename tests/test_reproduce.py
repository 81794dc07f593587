"""`twmr-mj reproduce`: every chapter-5 experiment, a report with the thesis's numbers beside
ours, figures, the README's headline table."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import pytest
from cli_runner import run_cli

from twmr_mj import reproduce, scenario


def test_every_chapter_5_experiment_is_in_the_study() -> None:
    """The experiments the report covers: every chapter-5 one, each an available study
    experiment (a scenario file that exists), and the EKF figure's runs."""
    names = reproduce.experiments()
    for required in ("circle", "infinity", "spiral", "square", "stair", "infinity_disturbed",
                     "circle_friction", "square_slip", "circle_noise_ekf", "circle_noise_raw"):
        assert required in names
    assert set(reproduce.EKF_CHECK) <= set(scenario.list_scenarios())
    jobs = reproduce.jobs(["circle"])
    assert {(j.controller, j.physics) for j in jobs if j.experiment == "circle"} == {
        ("bsmc", "mujoco"), ("bfsmc", "mujoco"), ("bsmc", "analytic"), ("bfsmc", "analytic")}


def test_improvement_is_eq_5_3() -> None:
    assert reproduce.improvement(1.19165e-2, 5.7238e-3) == pytest.approx(51.97, abs=0.01)
    assert reproduce.improvement(0.2, 0.3) == pytest.approx(-50.0)
    assert math.isnan(reproduce.improvement(0.0, 0.1))


@pytest.mark.slow
def test_reproduce_writes_the_report(tmp_path: Path) -> None:
    """`reproduce --quick`: the study's verdicts in the headline (from intervals, not a band),
    the thesis's numbers beside ours, a figure per experiment, the README table replaced."""
    readme = tmp_path / "README.md"
    readme.write_text(f"intro\n{reproduce.README_BEGIN}\nOLD TABLE\n{reproduce.README_END}\nend\n")
    out = subprocess.run([sys.executable, "-m", "twmr_mj.cli", "reproduce", "--quick", "--out",
                          str(tmp_path / "rep"), "--readme", str(readme)],
                         capture_output=True, text=True, timeout=900, check=False)
    assert out.returncode == 0, out.stderr
    rep = tmp_path / "rep"
    text = (rep / "report.md").read_text()
    from twmr_mj.study import experiments as exps

    for name in reproduce.experiments():
        assert f"## {exps.EXPERIMENTS[name].title}" in text
        assert (rep / f"{name}.png").read_bytes()[:4] == b"\x89PNG"
    assert "0.7606" in text and "0.3714" in text  # Table 5.3 and 5.4 values beside ours
    assert "95 % interval" in text and "within 5 %" not in text
    assert "negative: BFSMC's index is lower" in text  # the sign of every improvement figure
    assert "(BSMC - BFSMC) / BSMC x 100: positive when BFSMC's is lower" in text
    assert (rep / "circle_sliding.png").exists()  # the sliding surfaces beside the overview
    rows = [ln for ln in text.splitlines()
            if ln.startswith(("| thesis (Simulink", "| MuJoCo, study", "| analytic"))]
    assert rows and all(ln.rstrip()[:-1].rsplit("|", 1)[1].strip() for ln in rows)  # a note
    assert (rep / "chattering.png").exists() and (rep / "ekf.png").exists()
    # --quick: every run 4 s, the example runs too (their rows say so), and said at the top
    assert "with `duration=4` (`--quick`: a smoke test, not a result)" in text
    analytic = [ln for ln in text.splitlines() if ln.startswith("| analytic")]
    assert analytic and all("one run of 4 s from the scenario's start" in ln for ln in analytic)
    assert (rep / "study" / "study.json").is_file() and (rep / "study" / "report.md").is_file()
    new = readme.read_text()
    assert "OLD TABLE" not in new and "| Circle, nominal |" in new and new.endswith("end\n")
    # each row's verdict cells are verdicts of the study, one per headline metric
    row = next(line for line in new.splitlines() if line.startswith("| Circle, nominal |"))
    cells = [c.strip() for c in row.strip("|").split("|")]
    verdicts = cells[4:4 + len(reproduce.VERDICT_METRICS)]
    assert all(v.split(" (")[0] in ("BFSMC better", "BSMC better", "no difference",
                                    "both fail", "too few pairs") or "fails" in v
               for v in verdicts)
    again = run_cli(["reproduce", "--out", str(tmp_path / "rep")], cwd=tmp_path)  # in-process
    assert again.returncode == 2 and "--force" in again.stderr
    assert len(again.stderr.strip().splitlines()) == 1


def test_readme_without_markers_is_refused(tmp_path: Path) -> None:
    readme = tmp_path / "README.md"
    readme.write_text("no markers\n")
    out = run_cli(["reproduce", "--out", str(tmp_path / "rep"), "--readme", str(readme)],
                  cwd=tmp_path)
    assert out.returncode == 2 and "marker" in out.stderr
    assert not (tmp_path / "rep").exists()


def test_a_bad_scheduler_is_one_line_before_running(tmp_path: Path) -> None:
    """reproduce runs on the house's executor (a process pool, or Dask with --scheduler, as
    tune, sweep and study); a malformed address is refused before anything runs."""
    out = run_cli(["reproduce", "--out", str(tmp_path / "rep"), "--scheduler",
                   "localhost:8786"], cwd=tmp_path)
    assert out.returncode == 2, out.stderr
    assert out.stderr.strip().count("\n") == 0 and "--scheduler localhost:8786" in out.stderr
    assert not (tmp_path / "rep").exists()


class _CountingPool:
    """A local process pool (the house's) that counts what is submitted to it."""

    def __init__(self) -> None:
        from twmr_mj.tuning import batch

        self.handle = batch.open_executor(2)
        self.submitted = 0

    def submit(self, fn, *args):  # type: ignore[no-untyped-def]
        self.submitted += 1
        return self.handle.executor.submit(fn, *args)


def test_figures_on_the_pool_are_the_figures_made_here(tmp_path: Path) -> None:
    """write_figures through a process pool (as reproduce does on a local pool) writes the same
    files, byte for byte, as rendering them one after the other in this process: every figure
    is a pure function of its traces, and the figure style holds in the workers too."""
    from twmr_mj import loop
    from twmr_mj.reproduce import Job
    from twmr_mj.study import experiments as exps

    results = {}
    for name, c in (("circle", "bsmc"), ("circle", "bfsmc"), *((n, "bsmc")
                    for n in reproduce.EKF_CHECK)):
        e = exps.EXPERIMENTS.get(name)
        sc = scenario.load(e.scenario if e else name, [*(e.overrides if e else ()),
                                                       f"controller={c}", "duration=1.5"])
        results[Job(name, c, "mujoco")] = {"trace": loop.run(sc, trace_every=0.01).trace}
    here, there = tmp_path / "here", tmp_path / "there"
    here.mkdir()
    there.mkdir()
    figs_here = reproduce.write_figures(results, ["circle"], here)
    pool = _CountingPool()
    try:
        figs_there = reproduce.write_figures(results, ["circle"], there, executor=pool)
    finally:
        pool.handle.close()
    assert pool.submitted == len(reproduce.figure_items(results, ["circle"])) == 3
    assert figs_here == figs_there == {"circle": ["circle.png", "circle_sliding.png"],
                                       "chattering": ["chattering.png"], "ekf": ["ekf.png"]}
    names = sorted(p.name for p in here.iterdir())
    assert names == sorted(p.name for p in there.iterdir()) and len(names) == 4
    for n in names:
        assert (here / n).read_bytes() == (there / n).read_bytes(), n


def test_the_chattering_window_is_figure_5_38s_share_of_the_run() -> None:
    assert reproduce.chattering_window(30.0) == (20.0, 22.0)
    lo, hi = reproduce.chattering_window(4.0)
    assert (lo, hi) == pytest.approx((8.0 / 3.0, 8.0 / 3.0 + 4.0 / 15.0))
    assert reproduce.chattering_window(0.5)[1] <= 0.5
