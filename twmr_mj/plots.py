"""The thesis's figures for a run (matplotlib, Agg, PNG): x-y path, pose and pose error vs
time, wheel torques and voltages; and ``subplots``, how every figure of the package is made.

Figures go through matplotlib's object API (``matplotlib.figure.Figure`` on its own
``FigureCanvasAgg``): no ``matplotlib.use()``, no pyplot figure registry, so writing a PNG
from the library leaves a user's notebook backend and open figures alone, and a figure needs
no ``close`` (it is freed with its last reference).
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from matplotlib.figure import Figure


def subplots(*args: Any, figsize: tuple[float, float] | None = None,
             **kwargs: Any) -> tuple[Figure, Any]:
    """``pyplot.subplots`` without pyplot: a new ``Figure`` on an Agg canvas and its axes
    (``Figure.subplots(*args, **kwargs)``)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize)
    FigureCanvasAgg(fig)
    return fig, fig.subplots(*args, **kwargs)


@contextlib.contextmanager
def style(rc: Mapping[str, Any]) -> Iterator[None]:
    """matplotlib settings for the figures made inside (``matplotlib.rc_context``: restored
    on exit, never left in a user's session)."""
    import matplotlib

    with matplotlib.rc_context(dict(rc)):  # type: ignore[arg-type]  # keys checked at run time
        yield


def run_figures(trace: dict[str, np.ndarray], title: str, out_dir: Path,
                stem: str) -> list[Path]:
    """Write the figures of one run's trace into ``out_dir``; returns the paths."""
    out_dir.mkdir(parents=True, exist_ok=True)
    t = trace["t"]
    paths: list[Path] = []

    fig, ax = subplots(figsize=(6, 6))
    ax.plot(trace["x_r"], trace["y_r"], "k--", lw=1.5, label="reference")
    ax.plot(trace["x"], trace["y"], "C0-", lw=1.2, label="robot (true)")
    ax.plot(trace["x_hat"], trace["y_hat"], "C1:", lw=1.0, label="estimate")
    ax.set(xlabel="x [m]", ylabel="y [m]", title=f"{title}: x-y path")
    ax.axis("equal")
    ax.legend()
    paths.append(_save(fig, out_dir / f"{stem}_xy.png"))

    fig, axes = subplots(3, 2, figsize=(11, 7), sharex=True)
    for row, (name, ref, unit) in enumerate((("x", "x_r", "m"), ("y", "y_r", "m"),
                                             ("theta", "theta_r", "rad"))):
        ref_v = trace[ref] if name != "theta" else np.unwrap(trace[ref])
        val = trace[name] if name != "theta" else np.unwrap(trace[name])
        axes[row, 0].plot(t, ref_v, "k--", label="reference")
        axes[row, 0].plot(t, val, "C0-", label="robot")
        axes[row, 0].set_ylabel(f"{name} [{unit}]")
    axes[0, 0].legend()
    for row, (name, unit) in enumerate((("x_e", "m"), ("y_e", "m"), ("theta_e", "rad"))):
        axes[row, 1].plot(t, trace[name], "C3-")
        axes[row, 1].set_ylabel(f"{name} [{unit}]")
    axes[2, 0].set_xlabel("t [s]")
    axes[2, 1].set_xlabel("t [s]")
    fig.suptitle(f"{title}: pose and pose error (robot frame, eq 4.4)")
    paths.append(_save(fig, out_dir / f"{stem}_pose.png"))

    fig, (ax_t, ax_v) = subplots(2, 1, figsize=(10, 6), sharex=True)
    ax_t.plot(t, trace["tau_r"], label="tau_R")
    ax_t.plot(t, trace["tau_l"], label="tau_L")
    ax_t.set(ylabel="wheel torque [N m]", title=f"{title}: control effort")
    ax_t.legend()
    ax_v.plot(t, trace["volt_r"], label="V_R")
    ax_v.plot(t, trace["volt_l"], label="V_L")
    ax_v.set(xlabel="t [s]", ylabel="armature voltage [V]")
    ax_v.legend()
    paths.append(_save(fig, out_dir / f"{stem}_torque.png"))
    return paths


def _save(fig: Figure, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    return path
