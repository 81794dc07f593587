"""The plant interface the run pipeline uses: one protocol both plants implement.

``twmr_mj.plant.Plant`` (MuJoCo) and ``twmr_mj.analytic_plant.AnalyticPlant`` (the thesis-style
reduced model) satisfy ``RobotPlant`` structurally; ``twmr_mj.loop`` is written against it and
never against ``MjModel`` / ``MjData``. The hot step reads and writes a few live arrays
(``qpos``, ``qvel``, ``ctrl``, ``qfrc_applied``) in the MJCF robot's layout, found through the
index accessors (``root_qpos_adr``, ``wheel_qpos_adr``, ``wheel_dofs``): one ``tolist()`` per
array and step is what keeps the Python loop fast, so they stay arrays rather than a method
call per value. This module imports neither MuJoCo nor numpy at run time.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Protocol

if TYPE_CHECKING:
    import numpy as np
    from numpy.typing import NDArray

    from twmr_mj.params import RobotParams


class RobotPlant(Protocol):
    """A plant the control loop can drive (named accessors; the arrays are live views)."""

    @property
    def params(self) -> RobotParams:
        """The physical parameters the plant was built with."""
        ...

    @property
    def qpos(self) -> NDArray[np.float64]:
        """Generalised positions, live: the free joint (x, y, z, qw, qx, qy, qz) from
        ``root_qpos_adr``, the wheel angles at ``wheel_qpos_adr``."""
        ...

    @property
    def qvel(self) -> NDArray[np.float64]:
        """Generalised velocities, live: the wheel speeds at ``wheel_dofs``."""
        ...

    @property
    def ctrl(self) -> NDArray[np.float64]:
        """Armature voltages [V] (right, left), live."""
        ...

    @property
    def qfrc_applied(self) -> NDArray[np.float64]:
        """Applied generalised forces, live (wheel torques [N m] at ``wheel_dofs``)."""
        ...

    @property
    def root_qpos_adr(self) -> int:
        """Index of the free joint in ``qpos``."""
        ...

    @property
    def wheel_qpos_adr(self) -> tuple[int, int]:
        """Indices of (phi_R, phi_L) in ``qpos``."""
        ...

    @property
    def wheel_dofs(self) -> tuple[int, int]:
        """Indices of (phi_R_dot, phi_L_dot) in ``qvel`` and ``qfrc_applied``."""
        ...

    def reset(self, x: float = 0.0, y: float = 0.0, theta: float = 0.0) -> None:
        """Put A at (x, y) with heading theta, at rest."""
        ...

    def pose(self) -> tuple[float, float, float]:
        """True pose of A: (x [m], y [m], theta [rad])."""
        ...

    def step(self, n: int = 1) -> None:
        """Advance ``n`` physics steps with the inputs held."""
        ...

    def set_timestep(self, dt: float) -> None:
        """The physics timestep [s]."""
        ...

    def chassis_wrench(self) -> NDArray[np.float64]:
        """The chassis's applied world-frame wrench (force, torque) row, live."""
        ...

    def set_wheel_friction(self, right: float, left: float) -> None:
        """Coulomb friction torque on each wheel joint [N m]."""
        ...

    def disable_motors(self) -> None:
        """Switch the DC motors off (ideal torques drive the joints directly)."""
        ...

    def warning_count(self) -> int:
        """Physics warnings since the last reset (always 0 for the analytic plant)."""
        ...

    def warning_text(self) -> str:
        """The first warning's name and count, as a stop reason."""
        ...
