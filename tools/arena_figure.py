"""The arena's map with the five thesis trajectories (60 s each) and one lidar scan placed from
the fused estimate, 30 s into arena_spiral (issue 16). Writes tools/arena.png.

    python tools/arena_figure.py [--out tools/arena.png]
"""

from __future__ import annotations

import argparse
import math
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.patches import Circle, Rectangle


def main(argv: list[str] | None = None) -> int:
    from twmr_mj import loop, scenario
    from twmr_mj.localisation.arena_map import load_map
    from twmr_mj.references import REFERENCES, make_reference

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default="tools/arena.png")
    args = ap.parse_args(argv)
    arena = load_map()
    fig, ax = plt.subplots(figsize=(12, 5))
    for cx, cy, hx, hy, _ in arena.boxes:
        ax.add_patch(Rectangle((cx - hx, cy - hy), 2 * hx, 2 * hy, color="0.55"))
    for (cx, cy), r in zip(arena.circ_c, arena.circ_r, strict=True):
        ax.add_patch(Circle((cx, cy), r, color="tab:orange"))
    for name in sorted(REFERENCES):
        ref = make_reference(name, duration=60.0, **({"rate": 0.25} if name == "infinity"
                                                      else {}))
        p = ref.sample_array(np.linspace(0, 60, 3001))
        ax.plot(p[:, 0], p[:, 1], lw=1.2, label=name)
    p = loop.build(scenario.load("arena_spiral", ["duration=30"]))
    stop = loop.steps(p)
    loop.finish(p, stop)
    onboard = p.onboard
    x, y, th = onboard.ekf.state
    spec = onboard.lidar.spec
    ranges = onboard.last_scan
    ok = np.isfinite(ranges)
    ox = x + math.cos(th) * spec.mount[0]
    oy = y + math.sin(th) * spec.mount[0]
    a = th + spec.angles[ok]
    ax.scatter(ox + ranges[ok] * np.cos(a), oy + ranges[ok] * np.sin(a), s=3, c="magenta",
               label="lidar returns at 30 s (arena_spiral, from the fused estimate)", zorder=5)
    ax.plot([ox], [oy], "k^", ms=6, zorder=6)
    ax.set_aspect("equal")
    ax.set_xlim(-5, 35)
    ax.set_ylim(-5, 11)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title("arena (models/twmr/arena.xml): walls, crates, pillars; reference paths "
                 "over 60 s")
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.12), fontsize=7, ncol=6)
    fig.tight_layout()
    fig.savefig(args.out, dpi=110)
    print(args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
