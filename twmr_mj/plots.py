"""The thesis's figures for a run (matplotlib, Agg, PNG): x-y path, pose and pose error vs
time, wheel torques and voltages; and ``subplots``, how every figure of the package is made.

Figures go through matplotlib's object API (``matplotlib.figure.Figure`` on its own
``FigureCanvasAgg``): no ``matplotlib.use()``, no pyplot figure registry, so writing a PNG
from the library leaves a user's notebook backend and open figures alone, and a figure needs
no ``close`` (it is freed with its last reference).
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

import numpy as np

if TYPE_CHECKING:
    from matplotlib.figure import Figure


def subplots(*args: Any, figsize: tuple[float, float] | None = None,
             layout: Literal["constrained", "compressed", "tight"] | None = None,
             **kwargs: Any) -> tuple[Figure, Any]:
    """``pyplot.subplots`` without pyplot: a new ``Figure`` on an Agg canvas and its axes
    (``Figure.subplots(*args, **kwargs)``); ``layout="constrained"`` lays out titles and
    legends placed ``"outside ..."`` of the axes."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize, layout=layout)
    FigureCanvasAgg(fig)
    return fig, fig.subplots(*args, **kwargs)


@contextlib.contextmanager
def style(rc: Mapping[str, Any]) -> Iterator[None]:
    """matplotlib settings for the figures made inside (``matplotlib.rc_context``: restored
    on exit, never left in a user's session)."""
    import matplotlib

    with matplotlib.rc_context(dict(rc)):  # type: ignore[arg-type]  # keys checked at run time
        yield


CONTROLLER_STYLE: dict[str, dict[str, Any]] = {
    # colour AND line style AND marker per controller: apart in colour, in grey print and for
    # colour-blind readers; the solid line is drawn wider so a dashed one on top leaves it seen
    "bsmc": {"linestyle": "-", "marker": "o", "color": "#1f4e79", "label": "BSMC", "lw": 1.7},
    "bfsmc": {"linestyle": "--", "marker": "^", "color": "#c55a11", "label": "BFSMC",
              "lw": 1.3},
    "pi": {"linestyle": "-.", "marker": "s", "color": "#2e7d32", "label": "PI", "lw": 1.2},
}
"""The house's style per built-in controller (every figure with controllers in it)."""
_MORE_STYLES = (("#6a1b9a", ":", "D"), ("#00838f", (0, (5, 1, 1, 1)), "v"),
                ("#ad1457", (0, (1, 1)), "P"), ("#4e342e", (0, (8, 2)), "X"))


def controller_style(name: str, index: int = 0) -> dict[str, Any]:
    """Line style of a controller: the built-ins' fixed ones, others (plug-ins) by their
    position among the non-built-ins (``index``), each distinct in colour and dash."""
    if name in CONTROLLER_STYLE:
        return dict(CONTROLLER_STYLE[name])
    color, ls, marker = _MORE_STYLES[index % len(_MORE_STYLES)]
    return {"linestyle": ls, "marker": marker, "color": color, "label": name, "lw": 1.2}


def styles(names: Sequence[str]) -> dict[str, dict[str, Any]]:
    """``controller_style`` for each of ``names`` (plug-ins numbered in order)."""
    out, k = {}, 0
    for n in names:
        out[n] = controller_style(n, k)
        k += n not in CONTROLLER_STYLE
    return out


def save(fig: Figure, path: Path, dpi: int = 110) -> Path:
    """Render ``fig`` as PNG in memory and write it atomically (``twmr_mj.atomic``): a reader
    never sees half a figure, an error leaves the old file."""
    import io

    from twmr_mj import atomic

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    return atomic.write_bytes(path, buf.getvalue())


def pose_figure(trace: dict[str, np.ndarray], title: str, path: Path) -> Path:
    """Pose and pose error against time (the thesis's figures of a single run): x, y, theta
    with their references; x_e, y_e, theta_e in the robot frame (eq 4.4)."""
    t = trace["t"]
    fig, axes = subplots(3, 2, figsize=(11, 7), sharex=True)
    for row, (name, ref, unit) in enumerate((("x", "x_r", "m"), ("y", "y_r", "m"),
                                             ("theta", "theta_r", "rad"))):
        ref_v = trace[ref] if name != "theta" else np.unwrap(trace[ref])
        val = trace[name] if name != "theta" else np.unwrap(trace[name])
        axes[row, 0].plot(t, ref_v, "k--", lw=1.0, label="reference")
        axes[row, 0].plot(t, val, "-", color="#1f4e79", lw=1.3, label="robot")
        axes[row, 0].set_ylabel(f"{name} [{unit}]")
        axes[row, 0].grid(True, alpha=0.3)
    axes[0, 0].legend(loc="upper left", bbox_to_anchor=(0.0, 1.32), ncol=2, frameon=False)
    for row, (name, unit) in enumerate((("x_e", "m"), ("y_e", "m"), ("theta_e", "rad"))):
        axes[row, 1].plot(t, trace[name], "-", color="#c00000", lw=1.1)
        axes[row, 1].axhline(0.0, color="k", lw=0.6)
        axes[row, 1].set_ylabel(f"{name} [{unit}]")
        axes[row, 1].grid(True, alpha=0.3)
    axes[2, 0].set_xlabel("t [s]")
    axes[2, 1].set_xlabel("t [s]")
    fig.suptitle(f"{title}: pose and pose error (robot frame, eq 4.4)")
    fig.tight_layout()
    return save(fig, path)
