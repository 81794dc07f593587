"""Figures as a control paper draws them (issue 14): the runs overlaid with distinct colour and
line style, start and end marked, the error on a log axis, both wheels' torques and voltages
with their limits, v and omega against the reference, windows shaded, legends off the data,
titles that say what ran; validate's difference panels; tune's convergence plot; every PNG
written atomically. The figures are inspected as matplotlib objects (no display)."""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest

from twmr_mj import plots, run_plots, scenario
from twmr_mj.frames import FRAME_FIELDS


def _trace(shift: float = 0.0, n: int = 301, duration: float = 30.0) -> dict[str, np.ndarray]:
    t = np.linspace(0.0, duration, n)
    tr = {k: np.sin(0.3 * t + i + shift) for i, k in enumerate(FRAME_FIELDS)}
    tr["t"] = t
    tr["e"] = 0.1 * np.exp(-t / 3) + 1e-4
    tr["phi_r"], tr["phi_l"] = 5 * t, 4 * t
    tr["volt_r"], tr["volt_l"] = 20 * np.sin(t), -20 * np.sin(t)
    return tr


@pytest.fixture(scope="module")
def shove() -> run_plots.RunContext:
    sc = scenario.load("square_shove")
    return run_plots.context(sc, ["bsmc", "bfsmc", "pi"], "compare")


@pytest.fixture(scope="module")
def runs() -> dict[str, dict[str, np.ndarray]]:
    out = {"bsmc": _trace(0.0), "bfsmc": _trace(0.1), "pi": _trace(0.2)}
    out["pi"]["s1"] = np.zeros_like(out["pi"]["s1"])  # the PI loop has no sliding surface
    out["pi"]["s2"] = np.zeros_like(out["pi"]["s2"])
    return out


def _controller_lines(ax: Any) -> dict[str, Any]:
    return {line.get_label(): line for line in ax.get_lines()
            if line.get_label() in ("BSMC", "BFSMC", "PI")}


def _renderer(fig: Any) -> Any:
    fig.canvas.draw()
    return fig.canvas.get_renderer()


def test_controllers_differ_in_colour_and_line_style(runs: Any, shove: Any) -> None:
    fig = run_plots.tracking(runs, shove)
    lines = _controller_lines(fig.axes[0])
    assert set(lines) == {"BSMC", "BFSMC", "PI"}
    colours = {lab: line.get_color() for lab, line in lines.items()}
    dashes = {lab: str(line.get_linestyle()) for lab, line in lines.items()}
    assert len(set(colours.values())) == 3 and len(set(dashes.values())) == 3
    assert lines["BSMC"].get_linewidth() > lines["BFSMC"].get_linewidth()  # solid below shows


def test_plugin_styles_are_distinct_from_the_builtins() -> None:
    st = plots.styles(["bsmc", "bfsmc", "pi", "a:A", "b:B"])
    pairs = {(s["color"], str(s["linestyle"])) for s in st.values()}
    assert len(pairs) == 5 and len({s["color"] for s in st.values()}) == 5


def test_xy_marks_start_and_end_of_every_run(runs: Any, shove: Any) -> None:
    fig = run_plots.xy(runs, shove)
    ax = fig.axes[0]
    for c, tr in runs.items():
        colour = plots.controller_style(c)["color"]
        marks = {line.get_marker(): line for line in ax.get_lines()
                 if line.get_color() == colour and line.get_marker() in ("o", "s")}
        assert set(marks) == {"o", "s"}, c
        assert marks["o"].get_xdata()[0] == tr["x"][0] and marks["o"].get_ydata()[0] == tr["y"][0]
        assert marks["s"].get_xdata()[0] == tr["x"][-1]
    assert any(line.get_label() == "reference" for line in ax.get_lines())


def test_legends_are_off_the_data(runs: Any, shove: Any) -> None:
    """One figure legend per figure, outside every axes' box (no axes legend on the data)."""
    for make in (run_plots.xy, run_plots.tracking, run_plots.velocity, run_plots.wheels,
                 run_plots.sliding, run_plots.overview):
        fig = make(runs, shove)
        assert fig is not None
        renderer = _renderer(fig)
        assert len(fig.legends) == 1, make.__name__
        assert all(ax.get_legend() is None for ax in fig.axes), make.__name__
        box = fig.legends[0].get_window_extent(renderer)
        for ax in fig.axes:
            assert not box.overlaps(ax.get_window_extent(renderer)), make.__name__
        assert fig.legends[0].get_texts()[0].get_fontsize() >= 8


def test_tracking_error_is_on_a_log_axis(runs: Any, shove: Any) -> None:
    fig = run_plots.tracking(runs, shove)
    assert fig.axes[0].get_yscale() == "log"
    assert "[m]" in fig.axes[0].get_ylabel() and "[rad]" in fig.axes[1].get_ylabel()


def test_disturbance_window_is_shaded(runs: Any, shove: Any) -> None:
    """square_shove pushes 100 N along x for 0.2 s from t = 10 s: every time panel shades it."""
    assert shove.windows == ((10.0, 10.2, "force fx 100 N"),)
    fig = run_plots.tracking(runs, shove)
    for ax in fig.axes:
        spans = [p for p in ax.patches if p.get_label() == "force fx 100 N"
                 or p.get_x() == pytest.approx(10.0)]
        assert spans, ax.get_ylabel()
        x0, x1 = spans[0].get_x(), spans[0].get_x() + spans[0].get_width()
        assert (x0, x1) == pytest.approx((10.0, 10.2))


def test_wheels_show_both_wheels_with_their_limits(runs: Any, shove: Any) -> None:
    fig = run_plots.wheels(runs, shove)
    labels = [ax.get_ylabel() for ax in fig.axes]
    assert labels == ["tau_R (right wheel) [N m]", "tau_L (left wheel) [N m]",
                      "V_R (right wheel) [V]", "V_L (left wheel) [V]"]
    supply = scenario.load("square_shove").nominal_params().supply_voltage
    for ax in fig.axes[2:]:
        flat = {round(float(line.get_ydata()[0]), 9) for line in ax.get_lines()
                if len(set(np.asarray(line.get_ydata(), dtype=float))) == 1}
        assert {supply, -supply} <= flat, ax.get_ylabel()
    n, kt, kb, ra = shove.motor
    tr = runs["bsmc"]
    w = np.gradient(tr["phi_r"], tr["t"])
    want = (supply - kb * n * w) * n * kt / ra
    assert any(np.allclose(line.get_ydata(), want) for line in fig.axes[0].get_lines())


def test_velocities_are_drawn_against_the_reference(runs: Any, shove: Any) -> None:
    fig = run_plots.velocity(runs, shove)
    ref = scenario.load("square_shove").make_reference().sample_array(runs["bsmc"]["t"])
    for ax, col in zip(fig.axes, (3, 4), strict=True):
        refs = [line for line in ax.get_lines() if line.get_label().startswith("reference")]
        assert len(refs) == 1 and np.allclose(refs[0].get_ydata(), ref[:, col])
    assert fig.axes[0].get_ylabel() == "v [m/s]" and fig.axes[1].get_ylabel() == "omega [rad/s]"


def test_sliding_surfaces_leave_out_a_loop_without_one(runs: Any, shove: Any) -> None:
    fig = run_plots.sliding(runs, shove)
    assert fig is not None
    assert set(_controller_lines(fig.axes[0])) == {"BSMC", "BFSMC"}
    assert run_plots.sliding({"pi": runs["pi"]}, shove) is None


def test_titles_say_what_ran(runs: Any, shove: Any) -> None:
    fig = run_plots.wheels(runs, shove)
    title = fig._suptitle.get_text()
    for words in ("square_shove", "square", "30 s", "ekf pose", "voltage plant", "seed 0",
                  "BSMC vs BFSMC vs PI"):
        assert words in title, words


def test_a_run_that_stopped_says_so_in_the_legend(runs: Any, shove: Any) -> None:
    short = {**runs, "bfsmc": {k: v[:100] for k, v in runs["bfsmc"].items()}}
    fig = run_plots.tracking(short, shove)
    labels = [t.get_text() for t in fig.legends[0].get_texts()]
    assert "BFSMC (stopped at 9.90 s)" in labels and "BSMC" in labels


def test_sine_disturbance_is_named_in_the_title() -> None:
    ctx = run_plots.context(scenario.load("infinity_disturbed"), ["bsmc"])
    assert ctx.windows[0][:2] == (0.0, 5.0) and "torque step 1.5 N m" in ctx.windows[0][2]
    assert ctx.notes == ("+ 0.5 sin(2 t) N m on both wheels all run",)


def test_figures_are_written_atomically(runs: Any, shove: Any, tmp_path: Path,
                                        monkeypatch: pytest.MonkeyPatch) -> None:
    from twmr_mj import atomic

    written: list[Path] = []
    real = atomic.write_bytes

    def spy(path: Any, data: bytes) -> Path:
        written.append(Path(path))
        return real(path, data)

    monkeypatch.setattr(atomic, "write_bytes", spy)
    paths = run_plots.write_all(runs, shove, tmp_path, "square_shove_compare")
    assert [p.name for p in paths] == [f"square_shove_compare_{k}.png" for k in
                                       ("xy", "tracking", "velocity", "wheels", "sliding")]
    assert written == paths
    assert all(p.read_bytes()[:4] == b"\x89PNG" for p in paths)
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(p.name for p in paths)


# --- validate and tune --------------------------------------------------------------------------


@pytest.fixture(scope="module")
def suite() -> Any:
    from twmr_mj import validation

    return validation.run_suite(duration=2.0)


def test_validate_figure_shows_the_difference_on_a_log_axis_with_its_bound(suite: Any) -> None:
    from twmr_mj import validation

    r = next(p for p in suite.programs if p.program == "step")
    fig = validation.program_figure(suite, r, supply=24.0)
    _xy, volts, pos, wheel = fig.axes
    assert pos.get_yscale() == "log" and wheel.get_yscale() == "log"
    bound = [line for line in pos.get_lines() if line.get_label().startswith("bound")]
    assert len(bound) == 1 and bound[0].get_ydata()[0] == validation.BOUND_POSITION_M
    dist = np.hypot(r.mujoco.x - r.analytic.x, r.mujoco.y - r.analytic.y)
    assert np.allclose(pos.get_lines()[0].get_ydata(), np.maximum(dist, 1e-7))
    vr = next(line for line in volts.get_lines() if line.get_label() == "V_R (right)")
    assert vr.get_ydata()[0] == 0.0 and vr.get_ydata()[-1] == 12.0  # the step program
    assert "V_R = 12 V, V_L = 9 V" in fig._suptitle.get_text()


def test_validate_summary_names_the_largest_differences_and_the_margin(suite: Any) -> None:
    text = suite.summary()
    pos = max((c for c in suite.checks if "final position" in c.name), key=lambda c: c.value)
    assert f"to {1000 * pos.value:.3g} mm ({pos.name.split(':')[0]})" in text
    tight = min(suite.checks, key=lambda c: c.margin)
    assert tight.margin == tight.bound / tight.value
    assert f"smallest margin (bound / measured) is {tight.margin:.2g}x" in text


@pytest.mark.parametrize("model", ["precise", "simplified"])
def test_readme_validate_block_is_the_command_s_output(model: str,
                                                        validation_suite: Any) -> None:
    """The README's numbers of the cross-check come from `validate --readme`: a fresh run
    writes the same paragraph (the README cannot drift from the code)."""
    from twmr_mj import readme_block
    from twmr_mj.commands.validate import readme_name

    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text(encoding="utf-8")
    block = readme_block.read_block(readme, readme_name(model))
    assert block == validation_suite(model).summary()  # validation.run_suite(model=model)


def test_tune_convergence_has_integer_iterations_and_the_cost_unit() -> None:
    from twmr_mj.tuning import tune

    cfg = SimpleNamespace(names=["circle"], cost=tune.CostSpec("iae"), controller="bsmc",
                          particles=6, seed=0)
    result = SimpleNamespace(config=cfg, history=[0.3, 0.2, 0.15, 0.15],
                             mean_history=[0.5, 0.4, 0.3, 0.2], default_cost=0.3)
    fig = tune.convergence_figure(result)  # type: ignore[arg-type]
    ax = fig.axes[0]
    _renderer(fig)
    ticks = [t for t in ax.get_xticks() if 1 <= t <= 4]
    assert ticks and all(float(t).is_integer() for t in ticks)
    assert "[m s]" in ax.get_ylabel() and ax.get_yscale() == "log"
    assert len(fig.legends) == 1 and ax.get_legend() is None


def test_validate_readme_rewrites_its_block_only(tmp_path: Path) -> None:
    import contextlib
    import io

    from twmr_mj import cli

    readme = tmp_path / "README.md"
    readme.write_text("intro\n<!-- validate:begin -->\nOLD\n<!-- validate:end -->\n"
                      "<!-- reproduce:begin -->\nTABLE\n<!-- reproduce:end -->\nend\n")
    err = io.StringIO()
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(err):
        assert cli.main(["validate", "--readme", str(readme)]) == 0
    text = readme.read_text()
    assert "OLD" not in text and "Against the precise model every check passes" in text
    assert text.startswith("intro\n<!-- validate:begin -->\nAgainst")
    assert "<!-- reproduce:begin -->\nTABLE\n<!-- reproduce:end -->\nend\n" in text
    bare = tmp_path / "bare.md"
    bare.write_text("no markers\n")
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(err):
        assert cli.main(["validate", "--model", "simplified", "--readme", str(bare)]) == 2
    assert "no <!-- validate-simplified:begin --> marker" in err.getvalue()
    assert bare.read_text() == "no markers\n"


def test_sweep_box_plot_colours_controllers_and_counts_the_stopped(tmp_path: Path,
                                                                   monkeypatch: pytest.MonkeyPatch
                                                                   ) -> None:
    from twmr_mj.tuning import sweep

    def outcome(iae: float, completed: bool = True) -> SimpleNamespace:
        return SimpleNamespace(completed=completed, iae=iae)

    result = sweep.SweepResult("circle", ["bsmc", "bfsmc"], [{}] * 3, {
        "bsmc": [outcome(0.1), outcome(0.2), outcome(0.3)],
        "bfsmc": [outcome(0.1), outcome(0.2, completed=False), outcome(0.3)]}, seed=4)
    monkeypatch.setattr(sweep, "penalised_metrics",
                        lambda o: {"iae": o.iae, "itae": 2 * o.iae})
    saved: list[Any] = []
    monkeypatch.setattr(plots, "save", lambda fig, path, dpi=110: saved.append(fig) or path)
    sweep.box_plot(result, tmp_path / "s.png")
    fig = saved[0]
    ax = fig.axes[0]
    assert [t.get_text() for t in ax.get_xticklabels()] == ["BSMC", "BFSMC\n1 stopped"]
    faces = [p.get_facecolor()[:3] for p in ax.patches]
    import matplotlib.colors as mcolors

    assert faces == [mcolors.to_rgb(plots.CONTROLLER_STYLE[c]["color"]) for c in ("bsmc",
                                                                                 "bfsmc")]
    assert "3 draws (seed 4)" in fig._suptitle.get_text() and "friction.right" in \
        fig._suptitle.get_text()


def test_sweep_table_states_its_units() -> None:
    from twmr_mj.tuning import sweep

    result = sweep.SweepResult("circle", ["bsmc"], [{}], {"bsmc": []}, seed=0)
    result._values["bsmc"] = {"iae": [0.1], "itae": [0.2]}
    assert result.table().splitlines()[-1].startswith("units: IAE [m s], ITAE [m s^2]")
