"""The study's Pareto figure (issue 14): each controller in its own colour, marker and line
style; the panels with and without pose noise apart; a point with failed runs marked and left
off the controller's line (not ranked); units on both axes; the legend off the data; a title
that says what ran."""

from __future__ import annotations

import math
from pathlib import Path
from types import SimpleNamespace

from twmr_mj import plots
from twmr_mj.study import report
from twmr_mj.study.core import ParetoPoint

FACTORS = (0.25, 0.5, 1.0, 2.0, 4.0)


def _result(failed: dict[tuple[str, float, bool], int] | None = None) -> SimpleNamespace:
    failed = failed or {}
    pts = []
    for c, base in (("bsmc", 1.0), ("bfsmc", 10.0)):
        for noisy in (True, False):
            for f in FACTORS:
                k = failed.get((c, f, noisy), 0)
                n = 6 if noisy else 3
                gone = k == n
                pts.append(ParetoPoint("circle", c, f, noisy,
                                       math.nan if gone else (6e-3 if noisy else 2e-3) / f,
                                       math.nan if gone else base * f, n, k))
    return SimpleNamespace(pareto=pts, metrics={"ss_iae": 1, "ss_chattering": 1},
                           config=SimpleNamespace(seed=7))


def _lines(ax):  # the controllers' lines (more than one point)
    return [ln for ln in ax.get_lines() if len(ln.get_xdata()) > 1]


def test_pareto_figure_has_a_panel_per_noise_case_units_and_a_title_that_says_what_ran() -> None:
    fig = report.pareto_figure(_result(), "circle")
    assert fig is not None
    axes = fig.get_axes()
    assert [ax.get_title() for ax in axes] == [w for _, w in report.PARETO_PANELS]
    for ax in axes:
        assert ax.get_xlabel().endswith("[N m/s]") and ax.get_ylabel().endswith("[m s]")
        assert ax.get_xscale() == ax.get_yscale() == "log"
        assert ax.get_legend() is None  # the one legend is the figure's, below the panels
    title = fig._suptitle.get_text()
    assert "Circle, nominal (circle)" in title and "seed 7" in title
    assert "6 draws with noise, 3 without" in title and "x0.25 to x4" in title
    legend = fig.legends[0]
    assert legend._loc in (8, "lower center") or "lower" in str(legend._loc)


def test_each_controller_is_drawn_in_its_own_colour_marker_and_line_style() -> None:
    fig = report.pareto_figure(_result(), "circle")
    assert fig is not None
    for ax in fig.get_axes():
        lines = _lines(ax)
        assert len(lines) == 2
        got = {(ln.get_color(), ln.get_marker(), ln.get_linestyle()) for ln in lines}
        want = {(plots.CONTROLLER_STYLE[c]["color"], plots.CONTROLLER_STYLE[c]["marker"],
                 plots.CONTROLLER_STYLE[c]["linestyle"]) for c in ("bsmc", "bfsmc")}
        assert got == want
        assert all(len(ln.get_xdata()) == len(FACTORS) for ln in lines)


def test_a_point_with_failed_runs_is_marked_and_not_on_the_line() -> None:
    fig = report.pareto_figure(_result({("bfsmc", 4.0, True): 2, ("bsmc", 0.25, False): 3}),
                               "circle")
    assert fig is not None
    noisy, quiet = fig.get_axes()
    bfsmc = next(ln for ln in _lines(noisy)
                 if ln.get_color() == plots.CONTROLLER_STYLE["bfsmc"]["color"])
    assert 40.0 not in list(bfsmc.get_xdata())  # x4 of BFSMC (chattering 10 x 4) left off
    assert len(bfsmc.get_xdata()) == len(FACTORS) - 1
    marks = [ln for ln in noisy.get_lines() if list(ln.get_xdata()) == [40.0]]
    assert marks and marks[0].get_markeredgecolor() == "crimson"
    assert any("2/6 failed" in t.get_text() for t in noisy.texts)
    assert "every run failed, not shown: BSMC x0.25" in quiet.get_title()
    labels = [t.get_text() for t in fig.legends[0].get_texts()]
    assert any("not ranked" in lab for lab in labels)


def test_pareto_plot_writes_the_png(tmp_path: Path) -> None:
    out = report.pareto_plot(_result(), "circle", tmp_path / "p.png")  # type: ignore[arg-type]
    assert out is not None and out.stat().st_size > 10_000
    assert report.pareto_plot(_result(), "square", tmp_path / "q.png") is None  # type: ignore[arg-type]
