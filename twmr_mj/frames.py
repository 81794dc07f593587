"""Frame types: what a run hands to its recorders (no MuJoCo, no controllers imported).

A frame is a tuple of floats in ``FRAME_FIELDS`` order. Recorders (``twmr_mj.recorders``) and
replay tools import this module, not the loop, so that reading a recording does not load the
physics engine and every controller.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Protocol

import numpy as np

if TYPE_CHECKING:
    from twmr_mj.loop import RunResult
    from twmr_mj.plant import Plant
    from twmr_mj.scenario import Scenario

FRAME_FIELDS = ("t", "x", "y", "theta", "x_r", "y_r", "theta_r", "x_hat", "y_hat", "theta_hat",
                "z_x", "z_y", "z_theta", "x_e", "y_e", "theta_e", "e", "tau_r", "tau_l",
                "volt_r", "volt_l", "s1", "s2", "u1", "u2", "v", "w", "v_c", "w_c",
                "z", "qw", "qx", "qy", "qz", "phi_r", "phi_l", "p_xx", "p_xy", "p_yy",
                "p_thth", "new_measurement", "saturated", "k_v", "k_w")
"""The fields of one frame handed to recorders, in order (SI units; pose errors in the robot
frame, eq 4.4; (z, qw..qz) the chassis body's height and orientation quaternion; p_* entries of
the EKF covariance; new_measurement 1.0 on a step where a pose measurement arrived; k_v, k_w
the switching gain of each channel used this step: BSMC's k_v, k_w [m/s^2, rad/s^2], BFSMC's
output gains k_u_v, k_u_w, the adaptive loops' K_n (``controllers.adaptive``: they change every
step), NaN for an inner loop without one (PI, plug-ins))."""
FRAME_INDEX = {name: i for i, name in enumerate(FRAME_FIELDS)}


class Recorder(Protocol):
    """A sink for frames: the trace, the rerun logger, the MCAP writer.

    ``rate`` is the wanted frame rate [Hz] (None: every control step). The loop calls
    ``open`` before the first step, ``write`` with a tuple in ``FRAME_FIELDS`` order at that
    rate, and ``close`` exactly once at the end, also when the run stops early or is
    interrupted (so a recording is always finalised).
    """

    rate: float | None

    def open(self, scenario: Scenario, plant: Plant) -> None: ...

    def write(self, frame: tuple[float, ...]) -> None: ...

    def close(self, result: RunResult | None) -> None: ...


class TraceRecorder:
    """Keeps frames in memory as columns (for plots and tests)."""

    def __init__(self, rate: float | None) -> None:
        self.rate = rate
        self.rows: list[tuple[float, ...]] = []

    def open(self, scenario: Scenario, plant: Plant) -> None:
        self.rows = []

    def write(self, frame: tuple[float, ...]) -> None:
        self.rows.append(frame)

    def close(self, result: RunResult | None) -> None:
        pass

    def columns(self) -> dict[str, np.ndarray]:
        if not self.rows:
            return {}
        return dict(zip(FRAME_FIELDS, np.array(self.rows).T, strict=True))
