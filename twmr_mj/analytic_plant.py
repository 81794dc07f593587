"""The analytic plant behind the control loop's MuJoCo-shaped interface.

``twmr-mj reproduce`` runs every experiment twice: on MuJoCo and on the thesis-style analytic
plant, so a reader sees what the physics engine changes. This class lets the same loop
(``twmr_mj.loop.run(..., physics="analytic")``) drive ``twmr_mj.analytic``: it exposes the few
``MjModel`` / ``MjData`` arrays the loop reads and writes, in MuJoCo's layout, and integrates
the reduced dynamics (eq 3.32-3.38) with classical RK4 at the physics timestep.

Layout (as the MJCF robot): qpos = [x, y, z, qw, qx, qy, qz, phi_R, phi_L],
qvel = [x_dot, y_dot, z_dot, wx, wy, wz, phi_R_dot, phi_L_dot]; ``ctrl`` are armature voltages
(eq 3.47 with the gear, clipped to the supply, times ``actuator_gainprm[:, 0] > 0``, which the
loop zeroes for the ideal-torque plant), ``qfrc_applied`` adds wheel torques, ``xfrc_applied``
row 1 a world-frame force on the chassis (its component along the heading enters the v
equation; the lateral one is taken by the wheels' constraint), ``dof_frictionloss`` a Coulomb
torque on each wheel. No contact, no slip, no tipping: the thesis's idealisations.
"""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np

from twmr_mj import analytic
from twmr_mj.analytic import Model
from twmr_mj.angles import yaw_from_quat_wxyz
from twmr_mj.params import RobotParams


class AnalyticPlant:
    """The analytic robot with the MuJoCo-plant surface the control loop uses.

    Args:
        params: physical parameters.
        model: ``"simplified"`` (the thesis's d = 0, no wheel inertia; default) or
            ``"precise"``.
        timestep: physics step [s].
    """

    _root_qpos = 0
    _root_qvel = 0
    _wheel_qpos = (7, 8)
    _wheel_qvel = (6, 7)
    chassis_id = 1

    def __init__(self, params: RobotParams, model: Model = "simplified",
                 timestep: float = 0.001) -> None:
        self.params = params
        self.kind = model
        self.model = SimpleNamespace(
            opt=SimpleNamespace(timestep=timestep),
            actuator_gainprm=np.ones((2, 10)), actuator_biasprm=np.ones((2, 10)),
            dof_frictionloss=np.zeros(8))
        self.data = SimpleNamespace(
            qpos=np.zeros(9), qvel=np.zeros(8), ctrl=np.zeros(2), qfrc_applied=np.zeros(8),
            xfrc_applied=np.zeros((2, 6)), time=0.0, warning=[])
        self.reset()

    def reset(self, x: float = 0.0, y: float = 0.0, theta: float = 0.0) -> None:
        """A at (x, y), heading theta, at rest."""
        self.data.qpos[:] = (x, y, self.params.R, math.cos(theta / 2), 0, 0,
                             math.sin(theta / 2), 0, 0)
        self.data.qvel[:] = 0.0
        self.data.time = 0.0
        self._theta = theta

    def pose(self) -> tuple[float, float, float]:
        q = self.data.qpos
        return float(q[0]), float(q[1]), yaw_from_quat_wxyz(q[3], q[4], q[5], q[6])

    def warning_count(self) -> int:
        return 0

    def warning_text(self) -> str:
        return "MuJoCo warning"  # never asked: the analytic plant raises no warnings

    # ``twmr_mj.plant_api.RobotPlant``: what the run pipeline uses (as ``Plant``'s)
    @property
    def qpos(self) -> np.ndarray:
        """qpos in the MJCF robot's layout, live."""
        a: np.ndarray = self.data.qpos
        return a

    @property
    def qvel(self) -> np.ndarray:
        """qvel in the MJCF robot's layout, live."""
        a: np.ndarray = self.data.qvel
        return a

    @property
    def ctrl(self) -> np.ndarray:
        """Armature voltages [V], live."""
        a: np.ndarray = self.data.ctrl
        return a

    @property
    def qfrc_applied(self) -> np.ndarray:
        """Applied generalised forces, live (wheel torques at 6, 7)."""
        a: np.ndarray = self.data.qfrc_applied
        return a

    def set_timestep(self, dt: float) -> None:
        """The RK4 step [s]."""
        self.model.opt.timestep = dt

    root_qpos_adr = _root_qpos
    wheel_qpos_adr = _wheel_qpos
    wheel_dofs = _wheel_qvel

    def chassis_wrench(self) -> np.ndarray:
        """The chassis's applied world-frame wrench row, live (only fx, fy are used)."""
        row: np.ndarray = self.data.xfrc_applied[self.chassis_id]
        return row

    def set_wheel_friction(self, right: float, left: float) -> None:
        """Coulomb friction torque on each wheel [N m]."""
        self.model.dof_frictionloss[6], self.model.dof_frictionloss[7] = right, left

    def disable_motors(self) -> None:
        """Ideal torques: the motors' torque term is dropped (``_rhs`` reads the gain)."""
        self.model.actuator_gainprm[:] = 0.0
        self.model.actuator_biasprm[:] = 0.0

    def _rhs(self, s: list[float], volt: tuple[float, float], tau_ext: tuple[float, float],
             force: tuple[float, float]) -> list[float]:
        p = self.params
        _, _, th, _, _, phr, phl = s
        v, w = analytic.wheel_to_body(phr, phl, p.R, p.L)
        fric_r, fric_l = self.model.dof_frictionloss[6], self.model.dof_frictionloss[7]
        motors_on = self.model.actuator_gainprm[0, 0] != 0.0
        tau_r = tau_ext[0] - p.wheel_damping * phr - fric_r * _sign(phr)
        tau_l = tau_ext[1] - p.wheel_damping * phl - fric_l * _sign(phl)
        if motors_on:
            tau_r += analytic.motor_torque(volt[0], phr, p)
            tau_l += analytic.motor_torque(volt[1], phl, p)
        if p.swivel:  # the swivel caster's rolling resistance (analytic.caster_wheel_torques)
            drag_r, drag_l = analytic.caster_wheel_torques(v, w, p)
            tau_r += drag_r
            tau_l += drag_l
        # a world force F on the chassis: its component along the heading is a wheel-torque
        # pair F R / 2 each (the lateral part is held by the no-slip constraint)
        f_long = force[0] * math.cos(th) + force[1] * math.sin(th)
        tau_r += 0.5 * f_long * p.R
        tau_l += 0.5 * f_long * p.R
        v_dot, w_dot = analytic.body_accelerations(v, w, tau_r, tau_l, p, self.kind)
        phr_dot, phl_dot = analytic.body_to_wheel(v_dot, w_dot, p.R, p.L)
        return [v * math.cos(th), v * math.sin(th), w, phr, phl, phr_dot, phl_dot]

    def step(self, n: int = 1) -> None:
        """n RK4 steps with the inputs held (zero-order hold, as MuJoCo's ctrl)."""
        d = self.data
        h = self.model.opt.timestep
        volt = (float(d.ctrl[0]), float(d.ctrl[1]))
        tau_ext = (float(d.qfrc_applied[6]), float(d.qfrc_applied[7]))
        force = (float(d.xfrc_applied[1, 0]), float(d.xfrc_applied[1, 1]))
        q, qv = d.qpos, d.qvel
        s = [float(q[0]), float(q[1]), self._theta, float(q[7]), float(q[8]), float(qv[6]),
             float(qv[7])]
        for _ in range(n):
            k1 = self._rhs(s, volt, tau_ext, force)
            k2 = self._rhs([a + 0.5 * h * b for a, b in zip(s, k1, strict=True)], volt,
                           tau_ext, force)
            k3 = self._rhs([a + 0.5 * h * b for a, b in zip(s, k2, strict=True)], volt,
                           tau_ext, force)
            k4 = self._rhs([a + h * b for a, b in zip(s, k3, strict=True)], volt, tau_ext,
                           force)
            s = [a + h / 6.0 * (b1 + 2 * b2 + 2 * b3 + b4)
                 for a, b1, b2, b3, b4 in zip(s, k1, k2, k3, k4, strict=True)]
        x, y, th, phi_r, phi_l, phr, phl = s
        self._theta = th
        v, w = analytic.wheel_to_body(phr, phl, self.params.R, self.params.L)
        q[0], q[1], q[3], q[6], q[7], q[8] = x, y, math.cos(th / 2), math.sin(th / 2), phi_r, phi_l
        qv[0], qv[1], qv[5], qv[6], qv[7] = v * math.cos(th), v * math.sin(th), w, phr, phl
        d.time += n * h


def _sign(x: float) -> float:
    return 1.0 if x > 0 else -1.0 if x < 0 else 0.0
