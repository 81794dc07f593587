"""What both recorders draw, taken from the MuJoCo model and the scenario (no rerun, no MCAP).

- ``robot_geometry``: the robot's visible geoms (chassis plate, wheels, caster) in their body
  frames, straight from the compiled ``MjModel``; collision-only proxies (geom group 3, the
  wheels' contact spheres) and the world's geoms (the floor) are left out.
- ``reference_path``: the scenario's reference, sampled for a static line.
- ``cov_ellipse``: the EKF position covariance as an ellipse (semi-axes and angle).
- ``yaw_quat_xyzw``: a heading as a quaternion about z, in rerun/Foxglove order (x, y, z, w);
  MuJoCo's own order is (w, x, y, z).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np
from numpy.typing import NDArray

from twmr_mj.scenario import Scenario

ROBOT_BODIES = ("chassis", "wheel_right", "wheel_left")
"""The bodies drawn, each one frame: the chassis (frame origin = axle midpoint A) and the two
wheels (children of the chassis, turning about their y axis by phi_R, phi_L)."""
WHEEL_BODIES = ("wheel_right", "wheel_left")
COLLISION_ONLY_GROUP = 3

_KINDS = {int(mujoco.mjtGeom.mjGEOM_BOX): "box", int(mujoco.mjtGeom.mjGEOM_CYLINDER): "cylinder",
          int(mujoco.mjtGeom.mjGEOM_SPHERE): "sphere"}


@dataclass(frozen=True)
class GeomShape:
    """One visible geom in its body's frame.

    ``size`` is MuJoCo's: box half sizes; cylinder (radius, half length, -) with the axis along
    the geom's local z; sphere (radius, -, -). ``quat_wxyz`` is MuJoCo's order.
    """

    name: str
    body: str
    kind: str
    size: tuple[float, float, float]
    pos: tuple[float, float, float]
    quat_wxyz: tuple[float, float, float, float]
    rgba: tuple[float, float, float, float]


@dataclass(frozen=True)
class RobotGeometry:
    """The robot as drawn: geoms per body and where the wheel frames sit on the chassis."""

    geoms: tuple[GeomShape, ...]
    wheel_offset: dict[str, tuple[float, float, float]]
    wheel_radius: float
    wheel_half_width: float


def robot_geometry(model: mujoco.MjModel) -> RobotGeometry:
    """The visible geoms of the chassis and wheel bodies (box, cylinder, sphere only).

    Raises:
        ValueError: a robot body is missing or a visible geom has a type not drawn here.
    """
    ids = {}
    for name in ROBOT_BODIES:
        try:
            ids[model.body(name).id] = name
        except KeyError:
            raise ValueError(f"the model has no body named {name!r}") from None
    geoms = []
    wheel_r, wheel_hw = 0.0, 0.0
    for g in range(model.ngeom):
        body = ids.get(int(model.geom_bodyid[g]))
        if body is None or int(model.geom_group[g]) == COLLISION_ONLY_GROUP:
            continue
        kind = _KINDS.get(int(model.geom_type[g]))
        name = model.geom(g).name or f"geom{g}"
        if kind is None:
            raise ValueError(f"geom {name!r}: type {mujoco.mjtGeom(model.geom_type[g]).name} "
                             "is not drawn (box, cylinder, sphere only)")
        size = model.geom_size[g]
        if body in WHEEL_BODIES and kind == "cylinder":
            wheel_r, wheel_hw = float(size[0]), float(size[1])
        geoms.append(GeomShape(
            name=name, body=body, kind=kind,
            size=(float(size[0]), float(size[1]), float(size[2])),
            pos=tuple(float(v) for v in model.geom_pos[g]),  # type: ignore[arg-type]
            quat_wxyz=tuple(float(v) for v in model.geom_quat[g]),  # type: ignore[arg-type]
            rgba=tuple(float(v) for v in model.geom_rgba[g])))  # type: ignore[arg-type]
    offsets = {name: tuple(float(v) for v in model.body_pos[model.body(name).id])
               for name in WHEEL_BODIES}
    return RobotGeometry(tuple(geoms), offsets, wheel_r, wheel_hw)  # type: ignore[arg-type]


def reference_path(sc: Scenario, max_points: int = 4000) -> NDArray[np.float64]:
    """The reference position over the run, (n, 2) [m], at most ``max_points`` samples."""
    ref = sc.make_reference()
    n = max(2, min(max_points, round(sc.duration / 0.01) + 1))
    # the vectorised sampler the loop runs on (one call: 4000 ``sample`` calls took ~40 ms,
    # 6 % of a 30 s run, in every recorder's ``open``)
    out: NDArray[np.float64] = np.ascontiguousarray(
        ref.sample_array(np.linspace(0.0, sc.duration, n))[:, :2], dtype=float)
    return out


def cov_ellipse(p_xx: NDArray[np.float64], p_xy: NDArray[np.float64],
                p_yy: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64],
                                                    NDArray[np.float64]]:
    """Standard deviations along the principal axes and the major axis angle [rad].

    For the symmetric 2x2 covariance [[p_xx, p_xy], [p_xy, p_yy]]: eigenvalues
    m +- r with m = (p_xx + p_yy)/2, r = sqrt(((p_xx - p_yy)/2)^2 + p_xy^2), major axis at
    0.5 atan2(2 p_xy, p_xx - p_yy). Negative round-off is clipped to 0.
    """
    m = 0.5 * (p_xx + p_yy)
    r = np.hypot(0.5 * (p_xx - p_yy), p_xy)
    major = np.sqrt(np.clip(m + r, 0.0, None))
    minor = np.sqrt(np.clip(m - r, 0.0, None))
    return major, minor, 0.5 * np.arctan2(2.0 * p_xy, p_xx - p_yy)


def yaw_quat_xyzw(theta: NDArray[np.float64]) -> NDArray[np.float64]:
    """Rotations about z by ``theta`` as (n, 4) quaternions in (x, y, z, w) order."""
    half = 0.5 * np.asarray(theta, dtype=float)
    z = np.zeros_like(half)
    return np.stack([z, z, np.sin(half), np.cos(half)], axis=-1)


def wheel_quat_xyzw(phi: NDArray[np.float64]) -> NDArray[np.float64]:
    """Rotations about y by the wheel angle ``phi`` as (n, 4) quaternions (x, y, z, w)."""
    half = 0.5 * np.asarray(phi, dtype=float)
    z = np.zeros_like(half)
    return np.stack([z, np.sin(half), z, np.cos(half)], axis=-1)


def compose(pos_a: tuple[float, float, float], quat_a: tuple[float, float, float, float],
            pos_b: tuple[float, float, float], quat_b: tuple[float, float, float, float],
            ) -> tuple[tuple[float, float, float], tuple[float, float, float, float]]:
    """Frame b given in frame a, expressed in a's parent (MuJoCo wxyz quaternions)."""
    p = np.zeros(3)
    mujoco.mju_rotVecQuat(p, np.asarray(pos_b, dtype=float), np.asarray(quat_a, dtype=float))
    q = np.zeros(4)
    mujoco.mju_mulQuat(q, np.asarray(quat_a, dtype=float), np.asarray(quat_b, dtype=float))
    pos = (pos_a[0] + p[0], pos_a[1] + p[1], pos_a[2] + p[2])
    return pos, (float(q[0]), float(q[1]), float(q[2]), float(q[3]))


def scene_extent(path: NDArray[np.float64]) -> tuple[float, float, float]:
    """Centre (x, y) and half extent [m] of a path, for a camera that sees all of it."""
    lo, hi = path.min(axis=0), path.max(axis=0)
    half = max(0.5, 0.5 * float(math.hypot(*(hi - lo))))
    return float(0.5 * (lo[0] + hi[0])), float(0.5 * (lo[1] + hi[1])), half
