"""Figures of closed-loop runs as a control paper draws them: one or several controllers'
runs of one scenario overlaid (``scenario --plot``, ``compare --plot``, ``reproduce``).

Every figure has units, a title that says what ran (scenario, trajectory, duration,
estimator, plant, seed, controllers) and its legend off the data (below the panels,
below the axes). Controllers differ in colour *and* line style (``plots.CONTROLLER_STYLE``);
disturbance and fault windows are shaded; the limits the actuator enforces are drawn.

* ``xy``: the path in the plane against the reference, start (o) and end (square) marked;
* ``tracking``: position error e on a log axis and heading error theta_e;
* ``velocity``: v and omega against the reference's v_r and omega_r;
* ``wheels``: both wheels' torques (with the torque the supply can give at the wheel's
  speed, ``(+-V - kb N phi_dot) N kt / Ra``) and voltages (with the supply limit);
* ``sliding``: the sliding surfaces s1, s2 of the sliding-mode inner loops (eq 4.23-4.33);
* ``overview``: x-y, error, velocities, torques and voltages in one figure (the report's).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from twmr_mj import plots

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

    from twmr_mj.scenario import Scenario

Trace = Mapping[str, np.ndarray]
Runs = Mapping[str, Trace]
"""Controller name -> its run's trace (``loop.run(..., trace_every=...)``, FRAME_FIELDS)."""

__all__ = ["RunContext", "context", "overview", "sliding", "tracking", "velocity", "wheels",
           "write_all", "xy"]

WINDOW_COLORS = ("#f2c14e", "#9ecae1", "#c7e9c0", "#fdd0a2", "#dadaeb")
"""Fill colours of shaded windows, one per kind, in order of appearance."""


@dataclass(frozen=True)
class RunContext:
    """What the figures need besides the traces, from the scenario.

    Attributes:
        title: what ran, for the titles.
        duration: the scenario's run length [s] (a trace that ends before it stopped early).
        windows: (t0 [s], t1 [s], label) of every disturbance or fault window.
        notes: whole-run effects that are no window (a sine disturbance), for the titles.
        voltage_limit: (right, left) supply limit [V], or None in torque mode.
        torque_limit: |tau| bound [N m] in torque mode (inf: none).
        motor: (N, kt [N m/A], kb [V s/rad], Ra [ohm]) of the controllers' nominal model.
        reference: t [s] -> (len(t), 7) array (x_r, y_r, theta_r, v_r, omega_r, ...).
    """

    title: str
    duration: float = math.inf
    windows: tuple[tuple[float, float, str], ...] = ()
    notes: tuple[str, ...] = ()
    voltage_limit: tuple[float, float] | None = None
    torque_limit: float = math.inf
    motor: tuple[float, float, float, float] | None = None
    reference: Callable[[np.ndarray], np.ndarray] | None = field(default=None, compare=False)


def context(sc: Scenario, controllers: Sequence[str] = (), what: str = "") -> RunContext:
    """The :class:`RunContext` of a scenario (its windows, limits and reference).

    Args:
        sc: the scenario that ran (any of the controllers' loads: they share everything the
            figures read).
        controllers: the controllers overlaid, for the title.
        what: a word for the title's end (e.g. "example run").
    """
    names = " vs ".join(plots.controller_style(c)["label"] if c in plots.CONTROLLER_STYLE
                        else c for c in controllers)
    title = (f"{sc.name}: {sc.trajectory}, {sc.duration:g} s, {sc.estimator} pose, "
             f"{sc.plant} plant, seed {sc.seed}" + (f"; {names}" if names else "")
             + (f" ({what})" if what else ""))
    windows: list[tuple[float, float, str]] = []
    notes: list[str] = []
    step, until, amp, omega = sc.torque_disturbance
    if step:
        windows.append((0.0, min(until, sc.duration), f"torque step {step:g} N m (eq 5.4)"))
    if amp:
        notes.append(f"+ {amp:g} sin({omega:g} t) N m on both wheels all run")
    fx, fx0, fx1, fy, fy0, fy1 = sc.force_disturbance
    if fx:
        windows.append((fx0, fx1, f"force fx {fx:g} N"))
    if fy:
        windows.append((fy0, fy1, f"force fy {fy:g} N"))
    vx, vx0, vx1, vy, vy0, vy1 = sc.slip_disturbance
    if vx:
        windows.append((vx0, vx1, f"slip vx {vx:g} m/s (eq 5.5)"))
    if vy:
        windows.append((vy0, vy1, f"slip vy {vy:g} m/s (eq 5.5)"))
    f = sc.faults
    if f.get("dropout_end", 0.0) > f.get("dropout_start", 0.0):
        windows.append((f["dropout_start"], f["dropout_end"], "pose dropout"))
    if f.get("nan_at", 0.0) > 0:
        windows.append((f["nan_at"], sc.duration, "non-finite measurement from here"))
    p = sc.nominal_params()
    volt = None
    torque_limit = math.inf
    if sc.plant == "voltage":
        volt = (f.get("voltage_limit_right") or p.supply_voltage,
                f.get("voltage_limit_left") or p.supply_voltage)
    else:
        from twmr_mj.actuator import traction_limit

        torque_limit = traction_limit(sc.plant_params())
    ref = sc.make_reference()
    return RunContext(title, sc.duration, tuple(windows), tuple(notes), volt, torque_limit,
                      (p.gear_ratio, p.kt, p.kb, p.Ra), ref.sample_array)


# ---- drawing helpers ------------------------------------------------------------------------
def _styles(runs: Runs, ctx: RunContext) -> dict[str, dict[str, Any]]:
    """Each run's style; the label says when a run stopped before the scenario's end."""
    out = plots.styles(list(runs))
    for c, tr in runs.items():
        t = np.asarray(tr["t"])
        if t.size and t[-1] < ctx.duration - 0.05:
            out[c]["label"] = f"{out[c]['label']} (stopped at {t[-1]:.2f} s)"
    return out


def _shade(ax: Axes, ctx: RunContext, legend: bool = True) -> None:
    kinds: dict[str, str] = {}
    for t0, t1, label in ctx.windows:
        kind = label.split(" ")[0]
        color = kinds.setdefault(kind, WINDOW_COLORS[len(kinds) % len(WINDOW_COLORS)])
        ax.axvspan(t0, t1, color=color, alpha=0.45, zorder=0, lw=0,
                   label=label if legend else None)


def _line(ax: Axes, x: np.ndarray, y: np.ndarray, st: Mapping[str, Any], label: bool = True,
          **kw: Any) -> None:
    """A controller's line in its style, a little transparent so that one drawn over another
    (a dashed BFSMC over a solid BSMC) leaves the one below visible where they differ."""
    ax.plot(x, y, color=st["color"], linestyle=st["linestyle"], lw=kw.pop("lw", st["lw"]),
            alpha=kw.pop("alpha", 0.85), label=st["label"] if label else None, **kw)


def _legend_below(fig: Figure, axes: Sequence[Axes], ncol: int | None = None) -> None:
    """One legend for the figure, below the panels (off the data): every distinct label of
    ``axes``, once."""
    seen: dict[str, Any] = {}
    for ax in axes:
        for h, lab in zip(*ax.get_legend_handles_labels(), strict=True):
            seen.setdefault(lab, h)
    if seen:
        fig.legend(list(seen.values()), list(seen), loc="outside lower center",
                   ncol=ncol or min(len(seen), 5), frameon=False)


def _title(fig: Figure, ctx: RunContext, what: str) -> None:
    note = f"\n{'; '.join(ctx.notes)}" if ctx.notes else ""
    fig.suptitle(f"{what}\n{ctx.title}{note}", fontsize=10)


def _finish(fig: Figure, axes: Sequence[Axes], ncol: int | None = None) -> Figure:
    _legend_below(fig, axes, ncol)
    return fig


def _ref(ctx: RunContext, t: np.ndarray) -> np.ndarray | None:
    return ctx.reference(t) if ctx.reference is not None else None


# ---- panels ----------------------------------------------------------------------------------
def draw_xy(ax: Axes, runs: Runs, ctx: RunContext) -> None:
    """The paths of A against the reference; o start, square end, per controller."""
    st = _styles(runs, ctx)
    first = next(iter(runs.values()))
    ax.plot(first["x_r"], first["y_r"], color="0.55", lw=3.2, alpha=0.6, label="reference",
            zorder=1)
    ax.plot(first["x_r"][0], first["y_r"][0], "*", color="0.3", ms=11, zorder=4,
            label="reference start")
    for c, tr in runs.items():
        s = st[c]
        _line(ax, tr["x"], tr["y"], s, zorder=2)
        ax.plot(tr["x"][0], tr["y"][0], "o", color=s["color"], ms=7, mfc="white", mew=1.6,
                zorder=5)
        ax.plot(tr["x"][-1], tr["y"][-1], "s", color=s["color"], ms=6, zorder=5)
    ax.plot([], [], "o", color="0.2", mfc="white", mew=1.6, label="start (o)")
    ax.plot([], [], "s", color="0.2", label="end (square)")
    ax.set(xlabel="x [m]", ylabel="y [m]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, alpha=0.3)


def draw_error(ax: Axes, runs: Runs, ctx: RunContext) -> None:
    """Position error e = |p_r - p| [m] on a log axis, windows shaded."""
    _shade(ax, ctx, legend=True)
    for c, s in _styles(runs, ctx).items():
        tr = runs[c]
        _line(ax, tr["t"], np.maximum(tr["e"], 1e-6), s)
    ax.set_yscale("log")
    ax.set(xlabel="t [s]", ylabel="position error e [m] (log)")
    ax.grid(True, which="both", alpha=0.25)


def draw_heading_error(ax: Axes, runs: Runs, ctx: RunContext) -> None:
    _shade(ax, ctx)
    for c, s in _styles(runs, ctx).items():
        tr = runs[c]
        _line(ax, tr["t"], tr["theta_e"], s)
    ax.axhline(0.0, color="k", lw=0.6)
    ax.set(xlabel="t [s]", ylabel="heading error theta_e [rad]")
    ax.grid(True, alpha=0.3)


def draw_speed(ax: Axes, runs: Runs, ctx: RunContext, which: str) -> None:
    """v [m/s] or omega [rad/s] of each run against the reference's v_r / omega_r."""
    col, key, label = ((3, "v", "v [m/s]") if which == "v" else (4, "w", "omega [rad/s]"))
    _shade(ax, ctx)
    first = next(iter(runs.values()))
    ref = _ref(ctx, first["t"])
    if ref is not None:
        ax.plot(first["t"], ref[:, col], color="k", lw=1.0, linestyle=(0, (4, 2)),
                label="reference (v_r, omega_r)", zorder=3)
    for c, s in _styles(runs, ctx).items():
        tr = runs[c]
        _line(ax, tr["t"], tr[key], s)
    ax.set(xlabel="t [s]", ylabel=label)
    ax.grid(True, alpha=0.3)


def _wheel_speed(tr: Trace, side: str) -> np.ndarray:
    phi = tr[f"phi_{side}"]
    return np.gradient(phi, tr["t"]) if len(phi) > 1 else np.zeros_like(phi)


def draw_torque(ax: Axes, runs: Runs, ctx: RunContext, side: str) -> None:
    """One wheel's torque [N m], with the torque limits: in voltage mode the torque the
    supply gives at the wheel's speed (dotted, per controller), in torque mode the bound."""
    _shade(ax, ctx)
    wheel = "right" if side == "r" else "left"
    for c, s in _styles(runs, ctx).items():
        tr = runs[c]
        _line(ax, tr["t"], tr[f"tau_{side}"], s)
        if ctx.voltage_limit is not None and ctx.motor is not None:
            n, kt, kb, ra = ctx.motor
            v = ctx.voltage_limit[0 if side == "r" else 1]
            w = _wheel_speed(tr, side)
            for sign in (1, -1):
                ax.plot(tr["t"], (sign * v - kb * n * w) * n * kt / ra, color=s["color"],
                        lw=0.8, linestyle=":", alpha=0.8)
        ax.plot([], [], color="0.35", lw=0.9, linestyle=":",
                label="torque limit at the wheel's speed, from the supply (per controller)")
    if math.isfinite(ctx.torque_limit):
        for sign in (1, -1):
            ax.axhline(sign * ctx.torque_limit, color="k", lw=0.9, linestyle=":",
                       label="torque limit (traction)" if sign == 1 else None)
    lo, hi = _data_range(ax, [runs[c][f"tau_{side}"] for c in runs])
    ax.set_ylim(lo, hi)
    ax.set(xlabel="t [s]", ylabel=f"tau_{side.upper()} ({wheel} wheel) [N m]")
    ax.grid(True, alpha=0.3)


def draw_voltage(ax: Axes, runs: Runs, ctx: RunContext, side: str) -> None:
    """One wheel's armature voltage [V] with the supply limit."""
    _shade(ax, ctx)
    wheel = "right" if side == "r" else "left"
    if ctx.voltage_limit is None:
        ax.text(0.5, 0.5, "torque mode: no motor voltages (ideal torques)",
                transform=ax.transAxes, ha="center", va="center", color="0.4")
    else:
        for c, s in _styles(runs, ctx).items():
            tr = runs[c]
            _line(ax, tr["t"], tr[f"volt_{side}"], s)
        v = ctx.voltage_limit[0 if side == "r" else 1]
        for sign in (1, -1):
            ax.axhline(sign * v, color="k", lw=1.0, linestyle=(0, (6, 3)),
                       label="supply limit +-V" if sign == 1 else None)
        ax.set_ylim(-1.12 * v, 1.12 * v)
    ax.set(xlabel="t [s]", ylabel=f"V_{side.upper()} ({wheel} wheel) [V]")
    ax.grid(True, alpha=0.3)


def _data_range(ax: Axes, series: Sequence[np.ndarray]) -> tuple[float, float]:
    """The y range of the data with a margin (limit curves drawn outside it stay clipped)."""
    finite = [np.asarray(s)[np.isfinite(s)] for s in series]
    vals = np.concatenate(finite) if finite else np.empty(0)
    if vals.size == 0:
        return ax.get_ylim()
    lo, hi = float(np.min(vals)), float(np.max(vals))
    pad = 0.15 * max(hi - lo, 1e-3)
    return lo - pad, hi + pad


def _sliding_runs(runs: Runs) -> dict[str, Trace]:
    return {c: tr for c, tr in runs.items()
            if "s1" in tr and np.any(np.asarray(tr["s1"]) != 0) and np.all(
                np.isfinite(tr["s1"]))}


# ---- figures ---------------------------------------------------------------------------------
def xy(runs: Runs, ctx: RunContext) -> Figure:
    """The x-y figure alone."""
    fig, ax = plots.subplots(figsize=(7.0, 7.6), layout="constrained")
    draw_xy(ax, runs, ctx)
    _title(fig, ctx, "Path of the robot's point A in the plane")
    return _finish(fig, [ax], ncol=3)


def tracking(runs: Runs, ctx: RunContext) -> Figure:
    """Position error (log) and heading error against time."""
    fig, (a, b) = plots.subplots(2, 1, figsize=(10, 6.8), sharex=True,
                                   layout="constrained")
    draw_error(a, runs, ctx)
    a.set_xlabel("")
    draw_heading_error(b, runs, ctx)
    _title(fig, ctx, "Tracking error")
    return _finish(fig, [a, b])


def velocity(runs: Runs, ctx: RunContext) -> Figure:
    """v and omega against the reference."""
    fig, (a, b) = plots.subplots(2, 1, figsize=(10, 6.8), sharex=True,
                                   layout="constrained")
    draw_speed(a, runs, ctx, "v")
    a.set_xlabel("")
    draw_speed(b, runs, ctx, "w")
    _title(fig, ctx, "Body velocities against the reference")
    return _finish(fig, [a, b])


def wheels(runs: Runs, ctx: RunContext) -> Figure:
    """Both wheels' torques and voltages with their limits."""
    fig, ax = plots.subplots(2, 2, figsize=(13, 7.6), sharex=True, layout="constrained")
    draw_torque(ax[0, 0], runs, ctx, "r")
    draw_torque(ax[0, 1], runs, ctx, "l")
    draw_voltage(ax[1, 0], runs, ctx, "r")
    draw_voltage(ax[1, 1], runs, ctx, "l")
    for a in ax[0]:
        a.set_xlabel("")
    _title(fig, ctx, "Wheel torques and armature voltages (limits dotted / dashed)")
    return _finish(fig, list(ax.flat), ncol=4)


def sliding(runs: Runs, ctx: RunContext) -> Figure | None:
    """The sliding surfaces s1, s2 of the sliding-mode inner loops (None if none ran)."""
    have = _sliding_runs(runs)
    if not have:
        return None
    fig, (a, b) = plots.subplots(2, 1, figsize=(10, 6.8), sharex=True,
                                   layout="constrained")
    for ax, key, what in ((a, "s1", "s1 = e_v + beta_v int e_v [m/s]"),
                          (b, "s2", "s2 = e_w + beta_w int e_w [rad/s]")):
        _shade(ax, ctx, legend=ax is a)
        for c, s in _styles(runs, ctx).items():
            if c in have:
                _line(ax, have[c]["t"], have[c][key], s)
        ax.axhline(0.0, color="k", lw=0.6)
        ax.set(ylabel=what)
        ax.grid(True, alpha=0.3)
    b.set_xlabel("t [s]")
    _title(fig, ctx, "Sliding surfaces of the inner loops (eq 4.23-4.33)")
    return _finish(fig, [a, b])


def overview(runs: Runs, ctx: RunContext) -> Figure:
    """x-y, position error (log), v and omega against the reference, both wheels' torques
    and voltages with their limits, in one figure."""
    fig, ax = plots.subplots(4, 2, figsize=(13, 16), layout="constrained")
    draw_xy(ax[0, 0], runs, ctx)
    draw_error(ax[0, 1], runs, ctx)
    draw_speed(ax[1, 0], runs, ctx, "v")
    draw_speed(ax[1, 1], runs, ctx, "w")
    draw_torque(ax[2, 0], runs, ctx, "r")
    draw_torque(ax[2, 1], runs, ctx, "l")
    draw_voltage(ax[3, 0], runs, ctx, "r")
    draw_voltage(ax[3, 1], runs, ctx, "l")
    _title(fig, ctx, "Closed-loop runs")
    return _finish(fig, list(ax.flat), ncol=4)


def write_all(runs: Runs, ctx: RunContext, out_dir: Path, stem: str) -> list[Path]:
    """The figures of ``runs`` into ``out_dir``: ``STEM_xy``, ``_tracking``, ``_velocity``,
    ``_wheels`` and (when a sliding-mode loop ran) ``_sliding`` PNGs; returns the paths."""
    out_dir.mkdir(parents=True, exist_ok=True)
    with plots.style(FIGURE_RC):
        paths = [plots.save(make(runs, ctx), out_dir / f"{stem}_{kind}.png")
                 for kind, make in (("xy", xy), ("tracking", tracking), ("velocity", velocity),
                                    ("wheels", wheels))]
        fig = sliding(runs, ctx)
        s = plots.save(fig, out_dir / f"{stem}_sliding.png") if fig is not None else None
    return paths + ([s] if s is not None else [])


FIGURE_RC = {"font.size": 10, "axes.titlesize": 10, "legend.fontsize": 9,
             "axes.labelsize": 10}
"""matplotlib settings of these figures (set for them only, ``plots.style``)."""
