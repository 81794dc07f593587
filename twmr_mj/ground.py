"""Unfamiliar ground (issue 16): a scenario's ``[ground]`` table, applied to the MuJoCo plant.

Five variants, each optional, each a sub-table of ``[ground]`` (keys and defaults:
``twmr_mj.scenario_schema``, ``ground.*``). They change the MuJoCo model only (through
``mujoco.MjSpec``, like ``plant.build_spec`` applies a RobotParams); the controllers keep the
nominal model (``Scenario.nominal_params``), so every variant is something they were not told.

* ``[ground.patch]``: a low-friction rectangle (axis-aligned, centre x, y, size length x
  width) with sliding friction ``mu``. MuJoCo combines two geoms' friction by the maximum
  unless one has the higher ``priority``, whose parameters are then taken whole (friction,
  solref, solimp, condim; ``solmix`` only weighs geoms of equal priority). The wheels have
  priority 1 (their stiff solref), so the patch gets priority 2, the wheels' solref and
  condim 3, and its mu is the contact's. The patch is a box whose top is ``PATCH_FILM``
  (0.1 mm) above the floor: the wheel then touches the patch only, never the floor plane
  through it (a flush box would give two contacts, one with the floor's mu = 1; measured:
  on the patch the wheels' only contacts are with it). Contact bits keep the caster off
  the patch (its frictionless contact must stay frictionless, and a priority-2 patch would
  give it mu): the patch collides with bit 2, which only the driven wheels carry.
* ``[ground.ramp]``: a trapezoidal hill, a convex mesh: an up-slope of ``angle`` to
  ``height``, a flat top ``top_length`` long and a down-slope, ``width`` wide, centred at
  x, y and climbing along the heading ``yaw``. On a slope the robot needs the wheel torque
  m g sin(angle) R / 2 per wheel; more than the stall torque N kt V / Ra and it cannot
  climb (:func:`climb_warning`: warned with the numbers, run anyway).
* ``[ground.bump]``: a threshold, a box ``height`` high, ``length`` along ``yaw`` and
  ``width`` across, centred at x, y: a sharp edge the wheel climbs around (its centre moves
  on a circle of radius R about the edge).
* ``[ground.payload]``: a point-like mass (a solid sphere of radius ``PAYLOAD_RADIUS`` for
  its inertia) fixed to the chassis at (x, y, z) in the chassis frame (origin the axle
  midpoint A, x forward, z up): the total mass becomes m + mass and the CoM
  (m c + mass p) / (m + mass).
* ``[ground.worn_wheel]``: one wheel's collision radius R (1 - percent / 100); its axle
  stays where it was (the chassis tilts a little toward it). Equal wheel speeds then give
  the curvature kappa = (R_R - R_L) / (L (R_R + R_L)) (from v = (R_R + R_L) phi_dot / 2,
  w = (R_R - R_L) phi_dot / (2 L)), which the controllers' odometry (both wheels R) does
  not know.

Bad input (one line, ``ScenarioError``): unknown keys and out-of-range numbers through the
schema; a patch, ramp or bump that does not lie inside the scene's floor
(:func:`floor_half_extent`: a finite floor plane's half sizes; MuJoCo's plane of size 0 is
infinite, and nothing lies outside it).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from twmr_mj.params import RobotParams

if TYPE_CHECKING:
    import mujoco

PATCH_FILM = 1e-4
"""Height of the patch's top above the floor [m]: 12x the wheels' static sink (8 um), so the
floor plane does not touch a wheel that stands on the patch."""

PATCH_CONTACT_BIT = 2
"""The contact bit the patch collides with; the driven wheels get it added, nothing else."""

PAYLOAD_RADIUS = 0.03
"""The payload's inertia is a solid sphere's of this radius [m] (2/5 m r^2)."""

GRAVITY = 9.81
"""g [m/s^2] for the stall check (the scene's opt.gravity is MuJoCo's default -9.81)."""


class GroundError(ValueError):
    """A ``[ground]`` table that cannot be built (one line, file and key named)."""


@dataclass(frozen=True)
class Patch:
    """A low-friction rectangle: centre (x, y) [m], size length (x) x width (y) [m], mu [-]."""

    x: float = 0.0
    y: float = 0.0
    length: float = 1.0
    width: float = 1.0
    mu: float = 0.1


@dataclass(frozen=True)
class Ramp:
    """A trapezoidal hill: centre (x, y) [m], climb heading yaw [rad], slope angle [deg],
    height [m], flat top top_length [m], width [m]."""

    x: float = 0.0
    y: float = 0.0
    yaw: float = 0.0
    angle: float = 5.0
    height: float = 0.05
    top_length: float = 0.5
    width: float = 1.0

    @property
    def run(self) -> float:
        """Horizontal length of one slope, height / tan(angle) [m]."""
        return self.height / math.tan(math.radians(self.angle))

    @property
    def footprint(self) -> tuple[float, float]:
        """(length along yaw, width) of the hill on the floor [m]."""
        return self.top_length + 2 * self.run, self.width


@dataclass(frozen=True)
class Bump:
    """A threshold box: centre (x, y) [m], yaw [rad], height [m], length along yaw [m],
    width across [m]."""

    x: float = 0.0
    y: float = 0.0
    yaw: float = 0.0
    height: float = 0.01
    length: float = 0.05
    width: float = 1.0


@dataclass(frozen=True)
class Payload:
    """A mass [kg] fixed at (x, y, z) [m] in the chassis frame (origin A)."""

    mass: float = 2.0
    x: float = 0.1
    y: float = 0.0
    z: float = 0.05


@dataclass(frozen=True)
class WornWheel:
    """One wheel (``right`` or ``left``) whose radius is ``percent`` % smaller."""

    side: str = "right"
    percent: float = 1.0


VARIANTS: dict[str, type] = {"patch": Patch, "ramp": Ramp, "bump": Bump, "payload": Payload,
                             "worn_wheel": WornWheel}


@dataclass(frozen=True)
class Ground:
    """The scenario's ground variants (None: absent). Hashable: part of the model cache key."""

    patch: Patch | None = None
    ramp: Ramp | None = None
    bump: Bump | None = None
    payload: Payload | None = None
    worn_wheel: WornWheel | None = None

    def as_dict(self) -> dict[str, dict[str, Any]]:
        """The ``[ground]`` table (only the variants present, every key written)."""
        return {f.name: asdict(v) for f in fields(self)
                if (v := getattr(self, f.name)) is not None}

    def wheel_radii(self, R: float) -> tuple[float, float]:
        """(R_right, R_left) of the plant [m] for the nominal radius R."""
        w = self.worn_wheel
        if w is None:
            return R, R
        worn = R * (1 - w.percent / 100)
        return (worn, R) if w.side == "right" else (R, worn)


def from_table(table: Mapping[str, Any] | None) -> Ground | None:
    """A validated (by the schema) ``[ground]`` table as a Ground; None for no table or an
    empty one. A sub-table's missing keys take the dataclass's defaults."""
    if not table:
        return None
    kwargs: dict[str, Any] = {}
    for name, cls in VARIANTS.items():
        if name in table:
            sub = table[name]
            kwargs[name] = cls(**{k: (v if isinstance(v, str) else float(v))
                                  for k, v in sub.items()})
    return Ground(**kwargs) if kwargs else None


# ---- checks against the scene and the robot --------------------------------------------------
@functools.lru_cache(maxsize=8)
def floor_half_extent(scene: Path) -> tuple[float, float] | None:
    """Half sizes (x, y) [m] of the scene's floor (the plane geom named ``floor``), None for
    an infinite plane (MuJoCo's plane of size 0) or a scene without one."""
    import mujoco

    spec = mujoco.MjSpec.from_file(str(scene))
    floor = next((g for g in spec.geoms if g.name == "floor"), None)
    if floor is None or floor.type != mujoco.mjtGeom.mjGEOM_PLANE:
        return None
    hx, hy = float(floor.size[0]), float(floor.size[1])
    if hx <= 0 or hy <= 0:
        return None
    return hx, hy


WALLS = ("wall_west", "wall_east", "wall_south", "wall_north")
"""The box geoms that bound a walled scene (models/twmr/arena.xml), by name."""


def floor_bounds(scene: Path) -> tuple[float, float, float, float] | None:
    """(x_min, x_max, y_min, y_max) [m] of where the ground may be: a finite floor plane's
    extent, else the inside of the scene's four walls (``WALLS``, box geoms: their inner
    faces), else None (an open infinite plane)."""
    half = floor_half_extent(scene)
    if half is not None:
        return -half[0], half[0], -half[1], half[1]
    import mujoco

    spec = mujoco.MjSpec.from_file(str(scene))
    walls = {g.name: g for g in spec.geoms if g.name in WALLS
             and g.type == mujoco.mjtGeom.mjGEOM_BOX}
    if len(walls) != len(WALLS):
        return None
    w, e, so, n = (walls[k] for k in WALLS)
    return (float(w.pos[0] + w.size[0]), float(e.pos[0] - e.size[0]),
            float(so.pos[1] + so.size[1]), float(n.pos[1] - n.size[1]))


def _corners(x: float, y: float, yaw: float, length: float, width: float
             ) -> list[tuple[float, float]]:
    c, s = math.cos(yaw), math.sin(yaw)
    return [(x + c * a - s * b, y + s * a + c * b)
            for a in (-length / 2, length / 2) for b in (-width / 2, width / 2)]


def check_inside(ground: Ground, bounds: tuple[float, ...] | None, where: str) -> None:
    """Every corner of the patch, ramp and bump on the floor: ``bounds`` is a floor's half
    sizes (hx, hy), |x| <= hx, |y| <= hy, or (x_min, x_max, y_min, y_max) (``floor_bounds``:
    inside an arena's walls); None: anywhere.

    Raises:
        GroundError: ``{where}: key 'ground.patch': ... outside the floor ...``.
    """
    if bounds is None:
        return
    x0, x1, y0, y1 = ((-bounds[0], bounds[0], -bounds[1], bounds[1]) if len(bounds) == 2
                      else bounds)
    items: list[tuple[str, float, float, float, float, float]] = []
    if ground.patch is not None:
        p = ground.patch
        items.append(("patch", p.x, p.y, 0.0, p.length, p.width))
    if ground.ramp is not None:
        r = ground.ramp
        items.append(("ramp", r.x, r.y, r.yaw, *r.footprint))
    if ground.bump is not None:
        b = ground.bump
        items.append(("bump", b.x, b.y, b.yaw, b.length, b.width))
    for name, x, y, yaw, length, width in items:
        for cx, cy in _corners(x, y, yaw, length, width):
            if not (x0 - 1e-12 <= cx <= x1 + 1e-12 and y0 - 1e-12 <= cy <= y1 + 1e-12):
                raise GroundError(
                    f"{where}: key 'ground.{name}': its corner ({cx:.6g}, {cy:.6g}) m lies "
                    f"outside the floor {x0:g} <= x <= {x1:g}, {y0:g} <= y <= {y1:g} m; "
                    f"expected the whole {name} on the floor")


def _inside(px: float, py: float, x: float, y: float, yaw: float, length: float,
            width: float) -> bool:
    c, s = math.cos(yaw), math.sin(yaw)
    a, b = c * (px - x) + s * (py - y), -s * (px - x) + c * (py - y)
    return abs(a) <= length / 2 and abs(b) <= width / 2


def check_start(ground: Ground, pose: tuple[float, float, float], params: RobotParams,
                where: str) -> None:
    """The robot's start (its two wheel contacts and the caster at ``pose``) off the ramp
    and the bump: the plant starts it level on the floor, which would put it inside them.

    Raises:
        GroundError: ``{where}: key 'ground.ramp': the robot starts on it ...``.
    """
    x, y, th = pose
    c, s = math.cos(th), math.sin(th)
    points = [(x - s * params.L, y + c * params.L), (x + s * params.L, y - c * params.L),
              (x + c * params.caster_x, y + s * params.caster_x)]
    items = []
    if ground.ramp is not None:
        r = ground.ramp
        items.append(("ramp", r.x, r.y, r.yaw, *r.footprint))
    if ground.bump is not None:
        b = ground.bump
        items.append(("bump", b.x, b.y, b.yaw, b.length, b.width))
    for name, gx, gy, yaw, length, width in items:
        for px, py in points:
            if _inside(px, py, gx, gy, yaw, length, width):
                raise GroundError(
                    f"{where}: key 'ground.{name}': the robot starts on it (a wheel or the "
                    f"caster at ({px:.3g}, {py:.3g}) m, start pose x {x:.3g} m, y {y:.3g} m); "
                    f"expected it clear of the start (the robot starts level on the floor)")


def climb_torque(ground: Ground, params: RobotParams) -> float:
    """Wheel torque [N m] per wheel that holds the robot on the ramp's slope at rest:
    (m + payload) g sin(angle) R / 2 (0 without a ramp)."""
    if ground.ramp is None:
        return 0.0
    mass = params.m + (ground.payload.mass if ground.payload is not None else 0.0)
    return mass * GRAVITY * math.sin(math.radians(ground.ramp.angle)) * params.R / 2


def climb_warning(ground: Ground, params: RobotParams, where: str) -> str | None:
    """One line when the ramp needs more than the stall torque N kt V / Ra per wheel (the
    robot cannot climb it, even at zero speed); None when it can. Warned, not refused: the
    run shows what happens (it stalls and rolls back: a failure the study flags)."""
    need = climb_torque(ground, params)
    stall = params.stall_torque
    if ground.ramp is None or need < stall:
        return None
    mass = params.m + (ground.payload.mass if ground.payload is not None else 0.0)
    p = params
    return (f"{where}: key 'ground.ramp.angle' = {ground.ramp.angle:g} deg: holding the robot "
            f"on it takes m g sin(angle) R / 2 = {need:.3g} N m per wheel (m = {mass:g} kg, "
            f"R = {p.R:g} m), more than the stall torque N kt V / Ra = {stall:.3g} N m "
            f"(N = {p.gear_ratio:g}, kt = {p.kt:g}, V = {p.supply_voltage:g}, "
            f"Ra = {p.Ra:g}): it cannot climb (loaded as it is; largest slope "
            f"{max_slope_deg(p, mass):.1f} deg)")


def max_slope_deg(params: RobotParams, mass: float) -> float:
    """The steepest slope [deg] the motors hold at stall: asin(2 tau_stall / (m g R))."""
    s = 2 * params.stall_torque / (mass * GRAVITY * params.R)
    return 90.0 if s >= 1 else math.degrees(math.asin(s))


# ---- the MuJoCo model ------------------------------------------------------------------------
def _yaw_quat(yaw: float) -> list[float]:
    return [math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)]


def apply(spec: mujoco.MjSpec, ground: Ground, params: RobotParams) -> None:
    """Add ``ground``'s variants to a scene spec that ``plant.build_spec`` has written
    ``params`` into (the floor, the wheels and the chassis named as in models/twmr)."""
    import mujoco

    world = spec.worldbody
    wheel = spec.geom("wheel_right")
    if ground.patch is not None:
        p = ground.patch
        g = world.add_geom()
        g.name = "ground_patch"
        g.type = mujoco.mjtGeom.mjGEOM_BOX
        depth = 0.025  # half height: the box reaches into the floor (static geoms never touch)
        g.size = [p.length / 2, p.width / 2, depth]
        g.pos = [p.x, p.y, PATCH_FILM - depth]
        g.friction = [p.mu, wheel.friction[1], wheel.friction[2]]
        g.priority = int(wheel.priority) + 1
        g.condim = 3
        g.solref = list(wheel.solref)
        g.solimp = list(wheel.solimp)
        g.contype = PATCH_CONTACT_BIT
        g.conaffinity = PATCH_CONTACT_BIT
        g.rgba = [0.55, 0.75, 0.9, 1.0]
        for side in ("right", "left"):
            w = spec.geom(f"wheel_{side}")
            w.contype = int(w.contype) | PATCH_CONTACT_BIT
    if ground.ramp is not None:
        r = ground.ramp
        half_top, foot, w2 = r.top_length / 2, r.top_length / 2 + r.run, r.width / 2
        section = [(-foot, 0.0), (-half_top, r.height), (half_top, r.height), (foot, 0.0)]
        verts = [(a, b, z) for a, z in section for b in (-w2, w2)]
        mesh = spec.add_mesh()
        mesh.name = "ground_ramp"
        mesh.uservert = np.array(verts, dtype=np.float64).ravel().tolist()
        g = world.add_geom()
        g.name = "ground_ramp"
        g.type = mujoco.mjtGeom.mjGEOM_MESH
        g.meshname = "ground_ramp"
        g.pos = [r.x, r.y, 0.0]
        g.quat = _yaw_quat(r.yaw)
        g.rgba = [0.6, 0.5, 0.4, 1.0]
    if ground.bump is not None:
        b = ground.bump
        g = world.add_geom()
        g.name = "ground_bump"
        g.type = mujoco.mjtGeom.mjGEOM_BOX
        g.size = [b.length / 2, b.width / 2, b.height / 2]
        g.pos = [b.x, b.y, b.height / 2]
        g.quat = _yaw_quat(b.yaw)
        g.rgba = [0.5, 0.5, 0.5, 1.0]
    if ground.payload is not None:
        pl = ground.payload
        body = spec.body("chassis").add_body()
        body.name = "ground_payload"
        body.pos = [pl.x, pl.y, pl.z]
        body.mass = pl.mass
        i = 0.4 * pl.mass * PAYLOAD_RADIUS**2
        body.inertia = [i, i, i]
        body.ipos = [0.0, 0.0, 0.0]  # (MjSpec's default put it at the body's pos again)
        body.iquat = [1.0, 0.0, 0.0, 0.0]
        body.explicitinertial = True
        g = body.add_geom()
        g.name = "ground_payload"
        g.type = mujoco.mjtGeom.mjGEOM_SPHERE
        g.size = [PAYLOAD_RADIUS, 0.0, 0.0]
        g.contype = 0
        g.conaffinity = 0
        g.density = 0.0
        g.group = 2
        g.rgba = [0.9, 0.6, 0.1, 1.0]
    if ground.worn_wheel is not None:
        r_right, r_left = ground.wheel_radii(params.R)
        for side, radius in (("right", r_right), ("left", r_left)):
            spec.geom(f"wheel_{side}").size = [radius, 0.0, 0.0]
            visual = spec.geom(f"wheel_{side}_visual")
            visual.size = [radius, visual.size[1], 0.0]
