"""The swivel caster in the MuJoCo model: a body chain added to the spec by ``build_spec``.

With ``RobotParams.caster == "swivel"`` the frictionless ball geom ``caster`` is deleted and the
chassis gains (the last of its children, so the wheels keep qpos 7, 8 and qvel 6, 7)::

    chassis
      body caster_fork   at the pivot (caster_x, 0, caster_mount_height - R)
        joint caster_swivel  hinge about +z, damping caster_swivel_damping [N m s/rad]
        body caster_wheel  at (-caster_trail, 0, -caster_fork_drop) from the pivot
          joint caster_axle  hinge about +y (forward rolling is positive, as the drive wheels)
          geom caster_wheel  sphere of radius caster_radius: one contact straight below the
                             axle, condim 6: sliding mu = 1 (the lateral force that steers the
                             caster), torsion CASTER_TORSION [m], rolling c_rr r [m]

Swivel angle 0 is the wheel trailing behind the pivot (-x), the caster of a robot driving
forward. Rolling resistance is MuJoCo's rolling friction of the contact: a torque of at most
mu_roll N_c about the contact's tangent axes, so with mu_roll = c_rr r it is the torque
c_rr N_c r about the axle, i.e. a force c_rr N_c at the contact against the rolling: the
textbook rolling-resistance model (F = c_rr N, lever arm b = c_rr r), load-dependent like a
real caster's. Masses and inertias are ``RobotParams.swivel_parts`` (inside the robot's m, d
and I, so the whole robot still has Table 3.1's numbers at swivel angle 0).
"""

from __future__ import annotations

import mujoco
import numpy as np

from twmr_mj.params import CASTER_WHEEL_WIDTH, RobotParams

CASTER_SLIDING_FRICTION = 1.0
"""The caster wheel's sideways (sliding) friction coefficient [-], as the drive wheels'."""

CASTER_TORSION = 1e-4
"""Torsional friction of the caster wheel's contact [m]: a contact patch ~0.1 mm across."""

CASTER_SOLREF = (0.002, 1.0)
"""The caster wheel's contact time constant [s] and damping ratio: 2 timesteps, MuJoCo's floor
(refsafe). MuJoCo scales a contact's stiffness by the effective mass it sees, and the light
caster wheel makes that small: at the drive wheels' 4 ms the caster sank 0.16 mm under its
22 N, at 2 ms 0.04 mm (the drive wheels: 0.008 mm)."""


def _zeros_with(first: float, n: int) -> np.ndarray:
    a = np.zeros(n)
    a[0] = first
    return a


def add_swivel_caster(spec: mujoco.MjSpec, p: RobotParams) -> None:
    """Replace the ball caster of ``spec`` by the swivel caster of ``p`` (module docstring)."""
    spec.delete(spec.geom("caster"))
    chassis = spec.body("chassis")
    fork_part, wheel_part = p.swivel_parts()
    pivot_z = p.caster_mount_height - p.R
    fork = chassis.add_body(name="caster_fork", pos=[p.caster_x, 0.0, pivot_z])
    fork.explicitinertial = True
    fm, fx, _, fz, fixx, fiyy, fizz = fork_part
    fork.mass = fm
    fork.ipos = [fx - p.caster_x, 0.0, fz - pivot_z]
    fork.inertia = [fixx, fiyy, fizz]
    swivel = fork.add_joint(name="caster_swivel", type=mujoco.mjtJoint.mjJNT_HINGE,
                            axis=[0.0, 0.0, 1.0])
    swivel.damping = _zeros_with(p.caster_swivel_damping, len(swivel.damping))
    fork.add_geom(name="caster_fork_visual", type=mujoco.mjtGeom.mjGEOM_BOX,
                  size=[max(p.caster_trail, 0.01) / 2, 0.015, p.caster_fork_drop / 2],
                  pos=[-p.caster_trail / 2, 0.0, -p.caster_fork_drop / 2],
                  contype=0, conaffinity=0, group=2, density=0.0, rgba=[0.5, 0.5, 0.5, 1])
    wheel = fork.add_body(name="caster_wheel", pos=[-p.caster_trail, 0.0, -p.caster_fork_drop])
    wheel.explicitinertial = True
    wm, _, _, _, wixx, wiyy, wizz = wheel_part
    wheel.mass = wm
    wheel.ipos = [0.0, 0.0, 0.0]
    wheel.inertia = [wixx, wiyy, wizz]
    wheel.add_joint(name="caster_axle", type=mujoco.mjtJoint.mjJNT_HINGE, axis=[0.0, 1.0, 0.0])
    contact = wheel.add_geom(
        name="caster_wheel", type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[p.caster_radius, 0, 0],
        condim=6, priority=1, group=3, density=0.0, rgba=[0.7, 0.7, 0.7, 1],
        friction=[CASTER_SLIDING_FRICTION, CASTER_TORSION,
                  p.caster_rolling_resistance * p.caster_radius])
    contact.solref = list(CASTER_SOLREF)
    wheel.add_geom(name="caster_wheel_visual", type=mujoco.mjtGeom.mjGEOM_CYLINDER,
                   size=[p.caster_radius, CASTER_WHEEL_WIDTH / 2, 0],
                   quat=[np.cos(np.pi / 4), np.sin(np.pi / 4), 0.0, 0.0],
                   contype=0, conaffinity=0, group=2, density=0.0, rgba=[0.1, 0.1, 0.1, 1])
