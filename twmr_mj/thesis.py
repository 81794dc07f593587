"""The thesis's published results, in one place (chapter 5's tables).

The robot's numbers (Table 3.1 and what the thesis leaves out) live in ``twmr_mj.params``;
this module holds the results the reproduction compares against: (ITAE, IAE, ISE) per
experiment and controller, Table 5.1 (nominal trajectories), 5.3 (disturbance) and 5.4
(friction). ``twmr-mj compare`` prints Table 5.1's row beside ours; ``twmr-mj reproduce`` and
the study report use them all. The improvement of eq 5.3 is ``twmr_mj.reproduce.improvement``.
"""

from __future__ import annotations

from types import MappingProxyType

__all__ = ["RESULTS", "TABLE_5_1", "Triple"]

Triple = tuple[float, float, float]
"""(ITAE [m s^2], IAE [m s], ISE [m^2 s]) as the thesis prints them."""

RESULTS: dict[str, dict[str, Triple]] = {
    # Table 5.1 (nominal)
    "circle": {"bsmc": (1.2815e-2, 1.19165e-2, 1.396e-4), "bfsmc": (7.057e-3, 5.7238e-3, 1.289e-5)},
    "infinity": {"bsmc": (3.513, 0.235, 4.589e-3), "bfsmc": (0.6206, 4.208e-2, 6.14e-5)},
    "spiral": {"bsmc": (0.398805, 0.330423, 4.05274e-2),
               "bfsmc": (6.8624e-2, 5.2625e-2, 1.0087e-3)},
    # Table 5.3 (disturbance, eq 5.4-5.5)
    "infinity_disturbed": {"bsmc": (7.129, 0.7606, 2.861e-2), "bfsmc": (1.439, 0.1353, 5.685e-4)},
    # Table 5.4 (wheel friction)
    "circle_friction": {"bsmc": (5.879, 0.3714, 1.853e-3), "bfsmc": (1.676, 0.1073, 1.861e-4)},
}
"""Experiment -> controller -> (ITAE, IAE, ISE)."""

TABLE_5_1 = MappingProxyType({k: RESULTS[k] for k in ("circle", "infinity", "spiral")})
"""Table 5.1: the nominal runs, by trajectory name."""
