"""The arena (models/twmr/arena.xml) and its map (arena_map.toml): the map file equals the
MJCF geoms, MuJoCo's ray caster and the map's agree, every thesis trajectory clears every
obstacle, and the lidar model's Jacobian matches finite differences (issue 16)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from twmr_mj.localisation.arena_map import ARENA_MAP, ArenaMap, MapError, load_map, map_from_model
from twmr_mj.params import RobotParams
from twmr_mj.plant import MODEL_DIR, Plant
from twmr_mj.references import REFERENCES, make_reference
from twmr_mj.sensors.lidar import Lidar, LidarSpec

ARENA_XML = MODEL_DIR / "arena.xml"
FOOTPRINT = 0.3
"""The robot's radius about A [m]: the chassis plate reaches x = 0.24 m, the caster 0.275 m,
the wheels' outer faces |y| = 0.215 m (models/twmr/twmr.xml)."""
CLEARANCE = 0.7
"""Room left between the robot's footprint and any obstacle on the reference path [m]:
more than the largest tracking error of the nominal runs (centimetres)."""


@pytest.fixture(scope="module")
def plant() -> Plant:
    return Plant(RobotParams(), ARENA_XML)


def test_the_map_file_is_the_mjcf_geometry(plant: Plant) -> None:
    from_file, from_xml = load_map(ARENA_MAP), map_from_model(plant.model)
    assert from_file.names == from_xml.names
    for a, b in ((from_file.seg_p, from_xml.seg_p), (from_file.seg_e, from_xml.seg_e),
                 (from_file.circ_c, from_xml.circ_c), (from_file.circ_r, from_xml.circ_r)):
        np.testing.assert_allclose(a, b, atol=1e-9)
    assert len(from_file.names) == 15  # 4 walls, 2 crates, 9 pillars


def test_mujoco_rays_equal_the_map_rays(plant: Plant) -> None:
    """mj_multiRay on the compiled arena against the map's own 2-D caster (an independent
    implementation) at random poses: same hits, same ranges."""
    lidar = Lidar(LidarSpec(), plant.model)
    arena = load_map()
    rng = np.random.default_rng(5)
    n_hits = 0
    for _ in range(20):
        x, y, th = rng.uniform([-3.5, -3.5, -math.pi], [33.5, 9.5, math.pi])
        plant.reset(x, y, th)
        r_mj = lidar.true_ranges(plant.data)
        h, _ = arena.expected((x, y, th), (0.1, 0.0), LidarSpec().angles, 12.0)
        hit = r_mj > 0
        assert np.array_equal(hit, np.isfinite(h))
        np.testing.assert_allclose(r_mj[hit], h[hit], atol=1e-9)
        n_hits += int(hit.sum())
    assert n_hits > 2000


@pytest.mark.parametrize("name", sorted(REFERENCES))
def test_every_trajectory_fits_with_margin(name: str) -> None:
    """Over 60 s (the arena scenarios' length), every reference point is at least
    FOOTPRINT + CLEARANCE from every wall, crate and pillar."""
    arena = load_map()
    ref = make_reference(name, duration=60.0)
    pts = ref.sample_array(np.linspace(0.0, 60.0, 6001))[:, :2]
    # distance to the segments
    p, e = arena.seg_p, arena.seg_e
    rel = pts[:, None, :] - p[None, :, :]
    t = np.clip(np.sum(rel * e, axis=2) / np.sum(e * e, axis=1), 0.0, 1.0)
    d_seg = np.linalg.norm(rel - t[..., None] * e[None, :, :], axis=2).min()
    d_circ = (np.linalg.norm(pts[:, None, :] - arena.circ_c[None], axis=2)
              - arena.circ_r).min()
    assert min(d_seg, d_circ) > FOOTPRINT + CLEARANCE, (name, d_seg, d_circ)
    inside = (pts[:, 0] > -4) & (pts[:, 0] < 34) & (pts[:, 1] > -4) & (pts[:, 1] < 10)
    assert inside.all()


def test_the_range_jacobian_matches_central_differences() -> None:
    """H = d h / d(x, y, theta) (arena_map's implicit-function formula) against central
    differences, at random poses, for beams whose hit stays on one obstacle within +/- step."""
    arena = load_map()
    rng = np.random.default_rng(11)
    alphas = LidarSpec().angles[::7]
    mount = (0.1, 0.03)
    step = 1e-6
    checked = 0
    for _ in range(30):
        pose = rng.uniform([-3.5, -3.5, -math.pi], [33.5, 9.5, math.pi])
        h, jac = arena.expected(tuple(pose), mount, alphas, 12.0)
        fd = np.empty_like(jac)
        origin, angles = _origin_angles(pose, mount, alphas)
        _, n0 = arena.cast(origin, angles)
        # grazing beams (cos of the incidence angle < 0.2, beyond 78 deg) are
        # left out: there d h grows as 1 / cos and a 1e-6 difference's truncation error as
        # 1 / cos^3, so the difference quotient, not the formula, is what is off
        cos_inc = -np.sum(n0 * np.stack([np.cos(angles), np.sin(angles)], axis=1), axis=1)
        same = np.isfinite(h) & (cos_inc > 0.2)
        for i in range(3):
            dp = np.zeros(3)
            dp[i] = step
            hp, _ = arena.expected(tuple(pose + dp), mount, alphas, 12.0)
            hm, _ = arena.expected(tuple(pose - dp), mount, alphas, 12.0)
            _, n_p = arena.cast(*_origin_angles(pose + dp, mount, alphas))
            _, n_m = arena.cast(*_origin_angles(pose - dp, mount, alphas))
            with np.errstate(invalid="ignore"):  # inf - inf of a beam that hits nothing
                fd[:, i] = (hp - hm) / (2 * step)  # (left out by `same` below)
            same &= np.isfinite(hp) & np.isfinite(hm)
            same &= np.all(np.isclose(n_p, n0, atol=1e-3), axis=1)
            same &= np.all(np.isclose(n_m, n0, atol=1e-3), axis=1)
        np.testing.assert_allclose(jac[same], fd[same], rtol=1e-5, atol=1e-5)
        checked += int(same.sum())
    assert checked > 1000


def _origin_angles(pose: np.ndarray, mount: tuple[float, float],
                   alphas: np.ndarray) -> tuple[tuple[float, float], np.ndarray]:
    x, y, th = pose
    c, s = math.cos(th), math.sin(th)
    return (x + c * mount[0] - s * mount[1], y + s * mount[0] + c * mount[1]), th + alphas


def test_cast_closed_forms() -> None:
    """Hand cases: a wall 2 m ahead, a pillar of radius 0.5 at 3 m, a miss, a max range."""
    arena = ArenaMap.from_shapes([("w", 5.0, 0.0, 0.1, 10.0, 0.0)], [("c", 0.0, 3.0, 0.5)])
    r, n = arena.cast((0.0, 0.0), np.array([0.0, math.pi / 2, math.pi, math.atan2(1, 4.9)]))
    assert r[0] == pytest.approx(4.9)
    np.testing.assert_allclose(n[0], [-1.0, 0.0], atol=1e-12)
    assert r[1] == pytest.approx(2.5)
    np.testing.assert_allclose(n[1], [0.0, -1.0], atol=1e-12)
    assert math.isinf(r[2]) and np.isnan(n[2]).all()
    assert r[3] == pytest.approx(math.hypot(4.9, 1.0))
    r, _ = arena.cast((0.0, 0.0), np.array([0.0]), max_range=4.0)
    assert math.isinf(r[0])


def test_a_bad_map_file_is_one_line(tmp_path: pytest.TempPathFactory) -> None:
    path = tmp_path / "m.toml"  # type: ignore[operator]
    path.write_text("[[circle]]\ncenter = [0, 0]\nradius = -1\n")
    with pytest.raises(MapError, match="radius > 0"):
        load_map(path)
    path.write_text("[[box]]\ncenter = [0, 0]\n")
    with pytest.raises(MapError, match="malformed"):
        load_map(path)
    path.write_text("")
    with pytest.raises(MapError, match="no"):
        load_map(path)
