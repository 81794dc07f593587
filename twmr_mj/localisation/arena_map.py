"""The known 2-D map of an arena (boxes and circles) and a ray caster on it, with the range's
Jacobian for the lidar measurement model.

The map is read from a small TOML file (``models/twmr/arena_map.toml``: ``[[box]]`` with
centre, half sizes and yaw; ``[[circle]]`` with centre and radius, metres); tests check that it
equals the MJCF geoms of ``models/twmr/arena.xml`` and that MuJoCo's ray caster
(``mj_multiRay``) and :func:`ArenaMap.cast` agree.

Ray casting (2-D, a ray o + r d, d = (cos a, sin a), r > 0):

* a segment p + t e, t in [0, 1]: r = cross(p - o, e) / cross(d, e),
  t = cross(p - o, d) / cross(d, e), hit if r > 0 and 0 <= t <= 1;
* a circle |q - c| = rho: r = -b - sqrt(b^2 - (|o - c|^2 - rho^2)) with b = d . (o - c), the
  near root (the ray starts outside every obstacle).

The range of the first hit, r(o, a), has the implicit-function derivative, for the surface
normal n at the hit point (any scale; for a circle n = o + r d - c)::

    dr/do = -n / (n . d),        dr/da = -r (n . d') / (n . d),   d' = (-sin a, cos a)

With a lidar mounted at m = (m_x, m_y) in the robot frame, o = (x, y) + Rot(theta) m and
a = theta + alpha_i, so the measurement Jacobian of beam i is (:meth:`ArenaMap.cast`)::

    H_i = [dr/dx, dr/dy, dr/dtheta] = [dr/do_x, dr/do_y, dr/do . (dRot/dtheta) m + dr/da]
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from twmr_mj import paths

ARENA_MAP = paths.models_dir() / "twmr" / "arena_map.toml"

FloatArray = NDArray[np.float64]


class MapError(ValueError):
    """A map file that cannot be read: one line naming the file and what is wrong."""


@dataclass(frozen=True)
class ArenaMap:
    """Obstacles as segments (the boxes' sides) and circles, in the world frame [m].

    Attributes:
        seg_p: (S, 2) segment start points.
        seg_e: (S, 2) segment vectors (end - start).
        circ_c: (C, 2) circle centres.
        circ_r: (C,) circle radii.
        names: the obstacles' names, boxes then circles (for the tests and the viewer).
        boxes: (B, 5) the boxes as (cx, cy, hx, hy, yaw).
    """

    seg_p: FloatArray
    seg_e: FloatArray
    circ_c: FloatArray
    circ_r: FloatArray
    names: tuple[str, ...]
    boxes: FloatArray

    @classmethod
    def from_shapes(cls, boxes: list[tuple[str, float, float, float, float, float]],
                    circles: list[tuple[str, float, float, float]]) -> ArenaMap:
        """From (name, cx, cy, hx, hy, yaw) boxes and (name, cx, cy, r) circles."""
        seg_p, seg_e = [], []
        for _, cx, cy, hx, hy, yaw in boxes:
            c, s = math.cos(yaw), math.sin(yaw)
            corners = [(cx + c * u - s * v, cy + s * u + c * v)
                       for u, v in ((hx, hy), (-hx, hy), (-hx, -hy), (hx, -hy))]
            for i in range(4):
                (x0, y0), (x1, y1) = corners[i], corners[(i + 1) % 4]
                seg_p.append((x0, y0))
                seg_e.append((x1 - x0, y1 - y0))
        return cls(seg_p=np.array(seg_p, dtype=float).reshape(-1, 2),
                   seg_e=np.array(seg_e, dtype=float).reshape(-1, 2),
                   circ_c=np.array([(cx, cy) for _, cx, cy, _ in circles],
                                   dtype=float).reshape(-1, 2),
                   circ_r=np.array([r for *_, r in circles], dtype=float),
                   names=tuple(b[0] for b in boxes) + tuple(c[0] for c in circles),
                   boxes=np.array([b[1:] for b in boxes], dtype=float).reshape(-1, 5))

    def cast(self, origin: tuple[float, float], angles: FloatArray,
             max_range: float = math.inf) -> tuple[FloatArray, FloatArray]:
        """First-hit range of rays from ``origin`` at world ``angles`` [rad].

        Returns:
            (r, n): ranges (K,) [m], inf where nothing is hit within ``max_range``, and the
            unit surface normals at the hits (K, 2) (nan where no hit).
        """
        a = np.asarray(angles, dtype=float)
        d = np.stack([np.cos(a), np.sin(a)], axis=1)  # (K, 2)
        o = np.asarray(origin, dtype=float)
        best = np.full(a.shape, np.inf)
        normal = np.full((a.size, 2), np.nan)
        if len(self.seg_p):
            po = self.seg_p - o  # (S, 2)
            e = self.seg_e
            den = d[:, None, 0] * e[None, :, 1] - d[:, None, 1] * e[None, :, 0]  # cross(d, e)
            with np.errstate(divide="ignore", invalid="ignore"):
                r = (po[None, :, 0] * e[None, :, 1] - po[None, :, 1] * e[None, :, 0]) / den
                t = (po[None, :, 0] * d[:, None, 1] - po[None, :, 1] * d[:, None, 0]) / den
            ok = (den != 0) & (r > 0) & (t >= 0) & (t <= 1)
            r = np.where(ok, r, np.inf)
            j = np.argmin(r, axis=1)
            rs = r[np.arange(a.size), j]
            take = rs < best
            best = np.where(take, rs, best)
            en = np.stack([-e[j, 1], e[j, 0]], axis=1)
            en /= np.linalg.norm(en, axis=1, keepdims=True)
            normal[take] = en[take]
        if len(self.circ_c):
            oc = o - self.circ_c  # (C, 2)
            b = d @ oc.T  # (K, C)
            cc = np.sum(oc * oc, axis=1) - self.circ_r ** 2
            disc = b * b - cc[None, :]
            with np.errstate(invalid="ignore"):
                r = -b - np.sqrt(disc)
            ok = (disc >= 0) & (r > 0)
            r = np.where(ok, r, np.inf)
            j = np.argmin(r, axis=1)
            rs = r[np.arange(a.size), j]
            take = rs < best
            best = np.where(take, rs, best)
            with np.errstate(invalid="ignore"):  # a miss: inf * 0 along an axis, not taken
                hit = o + rs[:, None] * d - self.circ_c[j]
                hn = hit / self.circ_r[j][:, None]
            normal[take] = hn[take]
        best = np.where(best <= max_range, best, np.inf)
        normal[~np.isfinite(best)] = np.nan
        # face the ray (n . d < 0): a box side's normal has its winding's sign otherwise
        flip = np.sum(normal * d, axis=1) > 0
        normal[flip] = -normal[flip]
        return best, normal

    def expected(self, pose: tuple[float, float, float], mount: tuple[float, float],
                 alphas: FloatArray, max_range: float = math.inf,
                 ) -> tuple[FloatArray, FloatArray]:
        """Predicted ranges h (K,) of beams at robot-frame angles ``alphas`` from a lidar at
        ``mount`` (robot frame) on a robot at ``pose``, and their Jacobian H (K, 3) with
        respect to (x, y, theta) (module docstring). Beams with no hit: h = inf, H = nan."""
        x, y, th = pose
        c, s = math.cos(th), math.sin(th)
        mx, my = mount
        o = (x + c * mx - s * my, y + s * mx + c * my)
        do_dth = np.array([-s * mx - c * my, c * mx - s * my])
        a = th + np.asarray(alphas, dtype=float)
        r, n = self.cast(o, a, max_range)
        d = np.stack([np.cos(a), np.sin(a)], axis=1)
        dp = np.stack([-np.sin(a), np.cos(a)], axis=1)
        with np.errstate(invalid="ignore", divide="ignore"):
            nd = np.sum(n * d, axis=1)
            dr_do = -n / nd[:, None]
            dr_da = -r * np.sum(n * dp, axis=1) / nd
        h = np.empty((a.size, 3))
        h[:, 0:2] = dr_do
        h[:, 2] = dr_do @ do_dth + dr_da
        return r, h


def load_map(path: str | Path = ARENA_MAP) -> ArenaMap:
    """Read a map TOML (module docstring).

    Raises:
        MapError: the file is missing, not TOML, or an entry lacks a key or has a bad value.
    """
    p = Path(path)
    try:
        doc = tomllib.loads(p.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise MapError(f"{p}: cannot read the map: {exc}") from None
    boxes: list[tuple[str, float, float, float, float, float]] = []
    circles: list[tuple[str, float, float, float]] = []
    try:
        for i, b in enumerate(doc.get("box", [])):
            (cx, cy), (hx, hy) = b["center"], b["half"]
            vals = [float(v) for v in (cx, cy, hx, hy, b.get("yaw", 0.0))]
            if not all(math.isfinite(v) for v in vals) or hx <= 0 or hy <= 0:
                raise MapError(f"{p}: box {i}: expected finite numbers and half sizes > 0")
            boxes.append((str(b.get("name", f"box_{i}")), *vals))  # type: ignore[arg-type]
        for i, c in enumerate(doc.get("circle", [])):
            (cx, cy), r = c["center"], float(c["radius"])
            if not all(math.isfinite(v) for v in (cx, cy, r)) or r <= 0:
                raise MapError(f"{p}: circle {i}: expected finite numbers and a radius > 0")
            circles.append((str(c.get("name", f"circle_{i}")), float(cx), float(cy), r))
    except (KeyError, TypeError, ValueError) as exc:
        if isinstance(exc, MapError):
            raise
        raise MapError(f"{p}: a map entry is malformed: {exc!r}") from None
    if not boxes and not circles:
        raise MapError(f"{p}: the map has no [[box]] or [[circle]]")
    return ArenaMap.from_shapes(boxes, circles)


def map_from_model(model: object, group: int = 1) -> ArenaMap:
    """The map of a compiled MjModel's static geoms in ``group`` (boxes and cylinders, as the
    arena has them; for the test that the map file equals the MJCF)."""
    import mujoco

    m: mujoco.MjModel = model  # type: ignore[assignment]
    boxes, circles = [], []
    for g in range(m.ngeom):
        if m.geom_group[g] != group or m.geom_bodyid[g] != 0:
            continue
        name = m.geom(g).name
        cx, cy = float(m.geom_pos[g, 0]), float(m.geom_pos[g, 1])
        w, _, _, z = m.geom_quat[g]
        yaw = 2.0 * math.atan2(float(z), float(w))
        if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_BOX:
            boxes.append((name, cx, cy, float(m.geom_size[g, 0]), float(m.geom_size[g, 1]), yaw))
        elif m.geom_type[g] == mujoco.mjtGeom.mjGEOM_CYLINDER:
            circles.append((name, cx, cy, float(m.geom_size[g, 0])))
    return ArenaMap.from_shapes(boxes, circles)
