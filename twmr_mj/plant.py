"""The MuJoCo plant: loads ``models/twmr/scene.xml``, applies a RobotParams, named accessors.

The MJCF file holds the geometry; every number that ``RobotParams`` owns is written into the
spec here (``mujoco.MjSpec``) before compiling, so the MuJoCo model and the analytic model of
``twmr_mj.analytic`` take their numbers from one place.

Conventions: the chassis body's frame origin is the axle midpoint A; MuJoCo's free joint gives
A's linear velocity in the world frame and the angular velocity in the body frame; quaternions
are MuJoCo's (w, x, y, z).
"""

from __future__ import annotations

import copy
import functools
import math
from pathlib import Path
from typing import TYPE_CHECKING

import mujoco
import numpy as np
from numpy.typing import NDArray

from twmr_mj import paths
from twmr_mj.angles import yaw_from_quat_wxyz
from twmr_mj.params import RobotParams

if TYPE_CHECKING:
    from twmr_mj.ground import Ground

MODEL_DIR = paths.models_dir() / "twmr"
SCENE_XML = MODEL_DIR / "scene.xml"

WHEELS = ("right", "left")


class PhysicsError(RuntimeError):
    """The simulation produced a MuJoCo warning or a non-finite state."""


def build_spec(params: RobotParams, scene: Path = SCENE_XML, *,
               textures: bool = False, ground: Ground | None = None) -> mujoco.MjSpec:
    """The scene's spec with ``params`` applied (masses, inertias, geometry, motors).

    The scene's textures (skybox, floor checker: the Menagerie look for MuJoCo's viewer) are
    dropped unless ``textures``: nothing here renders with MuJoCo, they change no physics
    field (tests/test_plant.py steps both models bit for bit), and generating them is 22 of
    the 23 ms a compile takes (0.4 ms without), which a sweep of drawn plants or a per-run
    pool pays once per run. ``ground`` (a scenario's ``[ground]``, twmr_mj.ground) adds its
    patch, ramp, bump, payload and worn wheel last."""
    p = params
    spec = mujoco.MjSpec.from_file(str(scene))
    if not textures:
        _drop_textures(spec)
    chassis = spec.body("chassis")
    chassis.pos = [0.0, 0.0, p.R]
    chassis.mass = p.chassis_mass
    chassis.ipos = [p.chassis_com_x, 0.0, p.chassis_com_z]
    izz = p.chassis_inertia_zz
    chassis.inertia = [p.chassis_tilt_inertia_ratio * izz, p.chassis_tilt_inertia_ratio * izz, izz]
    caster = spec.geom("caster")
    caster.pos = [p.caster_x, 0.0, p.caster_radius - p.R]
    caster.size = [p.caster_radius, 0.0, 0.0]
    for side, sign in (("right", -1.0), ("left", 1.0)):
        wheel = spec.body(f"wheel_{side}")
        wheel.pos = [0.0, sign * p.L, 0.0]
        wheel.mass = p.wheel_mass
        wheel.inertia = [p.wheel_diameter_inertia, p.wheel_spin_inertia, p.wheel_diameter_inertia]
        spec.geom(f"wheel_{side}").size = [p.R, 0.0, 0.0]
        visual = spec.geom(f"wheel_{side}_visual")
        visual.size = [p.R, p.wheel_width / 2, 0.0]
        joint = spec.joint(f"wheel_{side}")
        damping = np.zeros(len(joint.damping))  # MuJoCo 4: [linear, higher-order terms]
        damping[0] = p.wheel_damping
        joint.damping = damping
        joint.armature = p.gear_ratio**2 * p.J_m
        motor = spec.actuator(f"motor_{side}")
        motor.gear = [p.gear_ratio, 0, 0, 0, 0, 0]
        gain = np.zeros(len(motor.gainprm))
        gain[0] = p.kt / p.Ra
        motor.gainprm = gain
        bias = np.zeros(len(motor.biasprm))
        bias[2] = -p.kt * p.kb / p.Ra
        motor.biasprm = bias
        motor.ctrlrange = [-p.supply_voltage, p.supply_voltage]
    if p.swivel:  # the ball geom gives way to a swivel hinge, fork and wheel (issue 19)
        from twmr_mj.swivel import add_swivel_caster

        add_swivel_caster(spec, p)
    if ground is not None:  # unfamiliar ground (issue 16): the MuJoCo plant only
        from twmr_mj.ground import apply

        apply(spec, ground, p)
    return spec


def _drop_textures(spec: mujoco.MjSpec) -> None:
    """Delete the spec's textures and the materials' references to them (colours stay)."""
    for texture in list(spec.textures):
        spec.delete(texture)
    for material in spec.materials:
        material.textures = [""] * len(material.textures)


def build_model(params: RobotParams, scene: Path = SCENE_XML,
                ground: Ground | None = None) -> mujoco.MjModel:
    """Compile the scene with ``params`` (and ``ground``) applied (a fresh model the caller
    may modify)."""
    return copy.copy(_compiled(params, scene, ground))


def compiled_model(params: RobotParams, scene: Path = SCENE_XML,
                   ground: Ground | None = None) -> mujoco.MjModel:
    """The cached compiled model for ``params``, shared: read it, never modify it (use
    :func:`build_model` for a model of your own). A copy costs a few ms; the batch engine
    reads about 500 fields of one model per drawn plant."""
    return _compiled(params, scene, ground)


@functools.lru_cache(maxsize=32)
def _compiled(params: RobotParams, scene: Path, ground: Ground | None = None) -> mujoco.MjModel:
    """One compile per parameter set and process (compiling costs ~0.4 ms without the
    textures, a copy less: it matters for PSO and sweeps that run thousands of short
    simulations)."""
    return build_spec(params, scene, ground=ground).compile()


class Plant:
    """The MuJoCo robot with named accessors (the dm_control ``Physics`` idea, small).

    Args:
        params: physical parameters applied to the MJCF model at load.
        scene: path of the scene file (default ``models/twmr/scene.xml``).
        ground: unfamiliar ground (twmr_mj.ground), None for the flat floor.
    """

    def __init__(self, params: RobotParams | None = None, scene: Path = SCENE_XML,
                 ground: Ground | None = None) -> None:
        self.params = params or RobotParams()
        self.ground = ground
        self.model = build_model(self.params, scene, ground)
        self.data = mujoco.MjData(self.model)
        m = self.model
        self._root_qpos = m.jnt_qposadr[m.joint("root").id]
        self._root_qvel = m.jnt_dofadr[m.joint("root").id]
        self._wheel_qpos = [m.jnt_qposadr[m.joint(f"wheel_{s}").id] for s in WHEELS]
        self._wheel_qvel = [m.jnt_dofadr[m.joint(f"wheel_{s}").id] for s in WHEELS]
        self._motor = [m.actuator(f"motor_{s}").id for s in WHEELS]
        self._sensor = {
            name: (m.sensor_adr[m.sensor(name).id], m.sensor_dim[m.sensor(name).id])
            for name in (
                "encoder_right_angle", "encoder_left_angle", "encoder_right_speed",
                "encoder_left_speed", "pose_position", "pose_orientation", "yaw_rate",
            )
        }
        self.chassis_id = m.body("chassis").id
        self.reset()

    # ---- state ---------------------------------------------------------------------------
    def reset(self, x: float = 0.0, y: float = 0.0, theta: float = 0.0) -> None:
        """Put A at (x, y) with heading theta, at rest on the floor."""
        mujoco.mj_resetData(self.model, self.data)
        q = self.data.qpos
        a = self._root_qpos
        q[a : a + 3] = (x, y, self.params.R)
        q[a + 3 : a + 7] = (math.cos(theta / 2), 0.0, 0.0, math.sin(theta / 2))
        mujoco.mj_forward(self.model, self.data)

    @property
    def time(self) -> float:
        """Simulation time [s]."""
        return float(self.data.time)

    def pose(self) -> tuple[float, float, float]:
        """True pose of A: (x [m], y [m], theta [rad], theta unwrapped to (-pi, pi])."""
        q = self.data.qpos
        a = self._root_qpos
        yaw = yaw_from_quat_wxyz(q[a + 3], q[a + 4], q[a + 5], q[a + 6])
        return float(q[a]), float(q[a + 1]), yaw

    def world_velocity(self) -> tuple[float, float, float]:
        """(x_dot, y_dot) of A in the world frame [m/s] and the yaw rate [rad/s]."""
        qv = self.data.qvel
        a = self._root_qvel
        q = self.data.qpos[self._root_qpos + 3 : self._root_qpos + 7]
        # Angular velocity is in the body frame: rotate to world and take z.
        w_world = np.empty(3)
        mujoco.mju_rotVecQuat(w_world, qv[a + 3 : a + 6], q)
        return float(qv[a]), float(qv[a + 1]), float(w_world[2])

    def body_velocity(self) -> tuple[float, float]:
        """(v [m/s], w [rad/s]) of A: forward speed along the heading and yaw rate (true)."""
        xd, yd, wz = self.world_velocity()
        th = self.pose()[2]
        return xd * math.cos(th) + yd * math.sin(th), wz

    def lateral_velocity(self) -> float:
        """Side-slip velocity of A (eq 3.5 at A) [m/s]."""
        xd, yd, _ = self.world_velocity()
        th = self.pose()[2]
        return yd * math.cos(th) - xd * math.sin(th)

    def wheel_angles(self) -> tuple[float, float]:
        """(phi_R, phi_L) [rad], true."""
        q = self.data.qpos
        return float(q[self._wheel_qpos[0]]), float(q[self._wheel_qpos[1]])

    def wheel_speeds(self) -> tuple[float, float]:
        """(phi_R_dot, phi_L_dot) [rad/s], true."""
        qv = self.data.qvel
        return float(qv[self._wheel_qvel[0]]), float(qv[self._wheel_qvel[1]])

    def sensor(self, name: str) -> NDArray[np.float64]:
        """A named sensor's reading (a view into ``data.sensordata``)."""
        adr, dim = self._sensor[name]
        return self.data.sensordata[adr : adr + dim]

    def wheel_torques(self) -> tuple[float, float]:
        """Motor torques at the wheels (actuator force x gear) [N m]."""
        f = self.data.actuator_force
        g = self.params.gear_ratio
        return float(f[self._motor[0]] * g), float(f[self._motor[1]] * g)

    # ---- what the run pipeline uses (``twmr_mj.plant_api.RobotPlant``, both plants) -------
    @property
    def qpos(self) -> NDArray[np.float64]:
        """``data.qpos``, live."""
        a: NDArray[np.float64] = self.data.qpos
        return a

    @property
    def qvel(self) -> NDArray[np.float64]:
        """``data.qvel``, live."""
        a: NDArray[np.float64] = self.data.qvel
        return a

    @property
    def ctrl(self) -> NDArray[np.float64]:
        """``data.ctrl`` (armature voltages [V]), live."""
        a: NDArray[np.float64] = self.data.ctrl
        return a

    @property
    def qfrc_applied(self) -> NDArray[np.float64]:
        """``data.qfrc_applied``, live."""
        a: NDArray[np.float64] = self.data.qfrc_applied
        return a

    def set_timestep(self, dt: float) -> None:
        """The physics timestep [s] (``model.opt.timestep``)."""
        self.model.opt.timestep = dt

    @property
    def root_qpos_adr(self) -> int:
        """Index of the free joint in ``qpos``: x, y, z, qw, qx, qy, qz from here."""
        return int(self._root_qpos)

    @property
    def wheel_qpos_adr(self) -> tuple[int, int]:
        """Indices of (phi_R, phi_L) in ``qpos``."""
        return int(self._wheel_qpos[0]), int(self._wheel_qpos[1])

    @property
    def wheel_dofs(self) -> tuple[int, int]:
        """Indices of (phi_R_dot, phi_L_dot) in ``qvel`` (and of the wheel joints in
        ``qfrc_applied``)."""
        return int(self._wheel_qvel[0]), int(self._wheel_qvel[1])

    def chassis_wrench(self) -> NDArray[np.float64]:
        """The chassis's applied world-frame wrench (force, torque) row, live."""
        row: NDArray[np.float64] = self.data.xfrc_applied[self.chassis_id]
        return row

    def set_wheel_friction(self, right: float, left: float) -> None:
        """Coulomb friction torque on each wheel joint [N m]."""
        self.model.dof_frictionloss[self._wheel_qvel[0]] = right
        self.model.dof_frictionloss[self._wheel_qvel[1]] = left

    def disable_motors(self) -> None:
        """Switch the DC motors off (the ideal-torque plant drives the joints directly)."""
        self.model.actuator_gainprm[:] = 0.0
        self.model.actuator_biasprm[:] = 0.0

    # ---- inputs and stepping -------------------------------------------------------------
    def set_voltage(self, v_right: float, v_left: float) -> None:
        """Armature voltages [V] (MuJoCo clamps them to +/- supply_voltage)."""
        self.data.ctrl[self._motor[0]] = v_right
        self.data.ctrl[self._motor[1]] = v_left

    def step(self, n: int = 1) -> None:
        """Advance ``n`` physics steps (call ``check`` to turn warnings into PhysicsError)."""
        mujoco.mj_step(self.model, self.data, nstep=n)

    def check(self) -> None:
        """Raise PhysicsError if MuJoCo raised a warning or the state is non-finite."""
        for i, w in enumerate(self.data.warning):
            if w.number:
                raise PhysicsError(
                    f"t = {self.time:.4f} s: MuJoCo warning {mujoco.mjtWarning(i).name} "
                    f"(x{w.number}, info {w.lastinfo})")
        if not (np.isfinite(self.data.qpos).all() and np.isfinite(self.data.qvel).all()):
            raise PhysicsError(f"t = {self.time:.4f} s: non-finite state")

    def warning_count(self) -> int:
        """Total number of MuJoCo warnings raised since the last reset."""
        return int(sum(w.number for w in self.data.warning))

    def warning_text(self) -> str:
        """The first MuJoCo warning raised, as a stop reason (``MuJoCo warning NAME (xN)``)."""
        for i, w in enumerate(self.data.warning):
            if w.number:
                return f"MuJoCo warning {mujoco.mjtWarning(i).name} (x{w.number})"
        return "MuJoCo warning"

    def reduced_mass_matrix(self) -> NDArray[np.float64]:
        """M_hat = S^T M S from MuJoCo's own mass matrix (``mj_fullM``), in wheel speeds.

        S maps the wheel speeds eta = (phi_R_dot, phi_L_dot) to MuJoCo's generalised velocity
        under rolling without slip (eq 3.25-3.26): free-joint linear velocity of A (world
        frame), angular velocity (body frame) and the two wheel hinges.
        """
        m, d = self.model, self.data
        mujoco.mj_forward(m, d)
        full = np.zeros((m.nv, m.nv))
        mujoco.mj_fullM(m, d, full)
        p = self.params
        th = self.pose()[2]
        s = np.zeros((m.nv, 2))
        a = self._root_qvel
        for col, sign in ((0, 1.0), (1, -1.0)):
            s[a, col] = p.R / 2 * math.cos(th)
            s[a + 1, col] = p.R / 2 * math.sin(th)
            s[a + 5, col] = sign * p.R / (2 * p.L)
        s[self._wheel_qvel[0], 0] = 1.0
        s[self._wheel_qvel[1], 1] = 1.0
        result: NDArray[np.float64] = s.T @ full @ s
        return result
