"""Reference trajectories against finite differences, the thesis's definitions and each other.

Oracles:
* eq 4.3 and the supplied derivatives: central differences with step H = 2e-6 s. Their error
  is H^2/6 |f'''| (< 1e-10 here) plus rounding ~ 1e-16 |f| / H (< 2e-8 for the stair's 25 m of
  x); the worst seen is 2e-8. Where a fourth smoothstep derivative jumps (the stair's
  transition ends, where omega_r is C^2 but not C^3) the error is H |jump of omega''| / 4
  <= 1.3e-6. Tolerances: 1e-6 for eq 4.3 and 5e-6 for v_dot, omega_dot, each times
  max(1, peak of the compared quantity): far below the O(0.1) error of any wrong formula
  (e.g. Appendix C's flipped omega_r sign, or omega_dot without its -2 omega v_dot / v term).
* eq 5.1, Appendix A.2 (a port of its MATLAB ``square_trajectory``) and Table C.1 directly.
* The peaks documented in the module docstring, against finite differences of the
  position (1 ms grid) and closed forms (circle, eq 5.1), not the references' own
  v/omega columns.
* ``sample_array`` against ``sample`` row by row (the scalar form is the oracle), on dense
  grids through every blend, corner, transition and lap, whole and cut into 1000-sample
  blocks. Tolerance: 1e-12 x max(1, peak of the column). numpy's atan2 may differ from
  math.atan2 by an ulp (it does on AVX-512: numpy's own SIMD atan2), so theta can differ by
  ~1e-15, and np.cos/np.sin need not be libm's; every other operation is the same IEEE
  operation in the same order, so the stair's and square's columns other than theta (no
  trigonometric function) must be equal to the last bit.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest

from twmr_mj.references import (
    REFERENCES,
    CircleReference,
    InfinityReference,
    Reference,
    RefSample,
    SpiralReference,
    SquareReference,
    StairReference,
    TrajectoryError,
    make_reference,
)

H = 2e-6  # finite-difference step [s]

# (name, params): the defaults and a non-default set of each.
CASES: list[tuple[str, dict[str, Any]]] = [
    ("circle", {}),
    ("circle", {"radius": 2.5, "speed": 1.5, "duration": 12.0}),
    ("infinity", {}),
    ("infinity", {"amplitude_x": 2.0, "amplitude_y": 0.7, "rate": 0.4, "duration": 20.0}),
    ("stair", {}),
    ("stair", {"times": (0.0, 4.0, 9.0), "levels": (0.0, -1.0, 0.5), "speed_x": 0.8,
               "transition": 4.0, "duration": 14.0}),
    ("spiral", {}),
    ("spiral", {"initial_radius": 0.2, "pitch": 1.2, "speed": 1.0, "duration": 15.0}),
    ("square", {}),
    ("square", {"side": 2.0, "period": 20.0, "blend": 5.0, "duration": 45.0}),
]
CASE_IDS = [f"{n}-{'default' if not p else 'custom'}" for n, p in CASES]

# Peaks over the default duration, as documented in twmr_mj/references.py: v max, v min,
# |omega| max, |v_dot| max, |omega_dot| max, path acceleration max. The table is the
# documentation; the test checks it against oracles that do not use the references' own
# v/omega/v_dot/omega_dot (finite differences of the position, and closed forms for the circle
# and eq 5.1), so these numbers are not the code's output pinned.
DOCUMENTED_PEAKS = {
    "circle": (0.500, 0.500, 0.500, 0.0, 0.0, 0.250),
    "infinity": (2.236, 0.696, 5.831, 2.956, 22.40, 4.062),
    "stair": (1.715, 0.500, 0.770, 0.618, 0.898, 0.704),
    "spiral": (0.506, 0.501, 1.025, 0.002, 0.171, 0.519),
    "square": (0.133, 0.094, 1.458, 0.053, 1.952, 0.138),
}


def _table(ref: Reference, t: np.ndarray) -> np.ndarray:
    """Samples of ref at times t as an (n, 7) array (x, y, theta, v, omega, v_dot, omega_dot)."""
    return np.array([ref.sample(float(ti)) for ti in t])


def _grid(ref: Reference, n: int = 3001) -> np.ndarray:
    return np.linspace(2 * H, ref.duration, n)


@pytest.fixture(params=CASES, ids=CASE_IDS)
def ref(request: pytest.FixtureRequest) -> Reference:
    name, params = request.param
    return make_reference(name, **params)


# ---- eq 4.3 and the derivatives -----------------------------------------------------------


def _central(ref: Reference, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    s = _table(ref, t)
    d = (_table(ref, t + H) - _table(ref, t - H)) / (2 * H)
    return s, d


def _tol(values: np.ndarray, rel: float = 1e-6) -> float:
    return rel * max(1.0, float(np.max(np.abs(values))))


def test_unicycle_kinematics_eq_4_3(ref: Reference) -> None:
    """x_r_dot = v_r cos theta_r, y_r_dot = v_r sin theta_r, theta_r_dot = omega_r."""
    s, d = _central(ref, _grid(ref))
    _, _, theta, v, omega, _, _ = s.T
    for fd, model in ((d[:, 0], v * np.cos(theta)), (d[:, 1], v * np.sin(theta)),
                      (d[:, 2], omega)):
        np.testing.assert_allclose(fd, model, rtol=0, atol=_tol(model))


def test_supplied_derivatives(ref: Reference) -> None:
    """v_dot and omega_dot are the time derivatives of v and omega."""
    s, d = _central(ref, _grid(ref))
    np.testing.assert_allclose(d[:, 3], s[:, 5], rtol=0, atol=_tol(s[:, 5], 5e-6))
    np.testing.assert_allclose(d[:, 4], s[:, 6], rtol=0, atol=_tol(s[:, 6], 5e-6))


def test_theta_continuous_and_speed_positive(ref: Reference) -> None:
    """No 2 pi jumps: on a 4 ms grid |delta theta| <= max|omega| dt (+1 %); v_r > 0."""
    dt = 4e-3
    s = _table(ref, np.arange(0.0, ref.duration, dt))
    jumps = np.abs(np.diff(s[:, 2]))
    assert jumps.max() <= 1.01 * np.abs(s[:, 4]).max() * dt + 1e-12
    assert s[:, 3].min() > 0.0


def _one_sided_jump(ref: Reference, t_b: float, eps: float = 1e-8) -> np.ndarray:
    return np.abs(np.array(ref.sample(t_b + eps)) - np.array(ref.sample(t_b - eps)))


@pytest.mark.parametrize(
    ("ref_", "boundaries"),
    [
        (StairReference(), [t + s * 4.0 for t in (10.0, 20.0, 30.0, 40.0) for s in (-1, 1)]),
        (SquareReference(), [1.5] + [k * 7.5 + s * 1.5 for k in range(1, 9) for s in (-1, 1)]),
    ],
    ids=["stair", "square"],
)
def test_no_jumps_at_piece_boundaries(ref_: Reference, boundaries: list[float]) -> None:
    """All seven fields are continuous where the piecewise definition switches formula.

    Across 2e-8 s a continuous field changes by < 2e-8 x its slope (< 1e-6 here); a jump of
    omega_dot (e.g. from a quintic instead of a septic smoothstep) would be > 0.01.
    """
    for t_b in boundaries:
        assert _one_sided_jump(ref_, t_b).max() < 1e-6, t_b


def _peaks_from_velocity(t: np.ndarray, xd: np.ndarray, yd: np.ndarray, xdd: np.ndarray,
                         ydd: np.ndarray) -> np.ndarray:
    """The six peaks from the path's first and second derivatives on a uniform grid t.

    v = |p'|, theta = unwrapped atan2(y', x'); omega, v_dot and omega_dot are the numerical
    time derivatives of theta, v and omega (np.gradient, O(dt^2)), so nothing here uses the
    formulas of Appendix C that the references implement.
    """
    v = np.hypot(xd, yd)
    omega = np.gradient(np.unwrap(np.arctan2(yd, xd)), t)
    v_dot, omega_dot = np.gradient(v, t), np.gradient(omega, t)
    return np.array([v.max(), v.min(), np.abs(omega).max(), np.abs(v_dot).max(),
                     np.abs(omega_dot).max(), np.hypot(xdd, ydd).max()])


def _peaks_from_position(ref: Reference, dt: float = 1e-3, h: float = 1e-3) -> np.ndarray:
    """Peaks from the reference's position (x_r, y_r) alone, by central differences."""
    t = np.arange(h, ref.duration + 1e-9, dt)
    xy = {k: ref.sample_array(t + k * h)[:, :2] for k in (-1, 0, 1)}
    d1 = (xy[1] - xy[-1]) / (2 * h)
    d2 = (xy[1] - 2 * xy[0] + xy[-1]) / (h * h)
    return _peaks_from_velocity(t, d1[:, 0], d1[:, 1], d2[:, 0], d2[:, 1])


def _own_peaks(ref: Reference) -> np.ndarray:
    s = _table(ref, np.arange(0.0, ref.duration + 1e-9, 1e-3))
    v, omega, v_dot, omega_dot = s[:, 3:].T
    acc = np.hypot(v_dot, v * omega)  # d/dt (v e_theta) = v_dot e_theta + v omega n
    return np.array([v.max(), v.min(), np.abs(omega).max(), np.abs(v_dot).max(),
                     np.abs(omega_dot).max(), acc.max()])


def test_peak_oracles_closed_forms() -> None:
    """Circle: V, V/R, V^2/R. Eq 5.1: derivatives of (cos t, sin 2t) by hand; v max = sqrt 5."""
    c = CircleReference()
    np.testing.assert_allclose(DOCUMENTED_PEAKS["circle"],
                               (c.speed, c.speed, c.speed / c.radius, 0, 0,
                                c.speed**2 / c.radius), rtol=0, atol=1e-12)
    t = np.arange(0.0, 30.0 + 1e-9, 1e-3)
    closed = _peaks_from_velocity(t, -np.sin(t), 2 * np.cos(2 * t), -np.cos(t),
                                  -4 * np.sin(2 * t))
    assert closed[0] == pytest.approx(math.sqrt(5), abs=1e-6)
    np.testing.assert_allclose(closed, DOCUMENTED_PEAKS["infinity"], rtol=5e-3, atol=1e-3)


@pytest.mark.parametrize("name", list(DOCUMENTED_PEAKS))
def test_peaks_as_documented(name: str) -> None:
    """The docstring's peak table against finite differences of each reference's position
    (1 ms grid), and the reference's own columns against the same oracle; v_r <= 2.1 m/s
    except on eq 5.1's path."""
    ref = make_reference(name)
    oracle = _peaks_from_position(ref)
    np.testing.assert_allclose(oracle, DOCUMENTED_PEAKS[name], rtol=5e-3, atol=1e-3,
                               err_msg=name)
    np.testing.assert_allclose(_own_peaks(ref), oracle, rtol=5e-3, atol=1e-3, err_msg=name)
    if name != "infinity":
        assert oracle[0] <= 2.1


# ---- the thesis's definitions ---------------------------------------------------------------


def test_infinity_is_eq_5_1() -> None:
    ref = InfinityReference()
    t = np.random.default_rng(0).uniform(0.0, 30.0, 200)
    s = _table(ref, t)
    np.testing.assert_allclose(s[:, 0], np.cos(t), rtol=0, atol=1e-15)
    np.testing.assert_allclose(s[:, 1], np.sin(2 * t), rtol=0, atol=1e-15)
    # By hand at t = 0: x_dot = 0, y_dot = 2, x_ddot = -1, y_ddot = 0, so v = 2, theta = pi/2
    # and omega = (x_dot y_ddot - y_dot x_ddot) / v^2 = +0.5 (Appendix C's sign gives -0.5).
    s0 = ref.sample(0.0)
    assert (s0.v, s0.theta, s0.omega) == pytest.approx((2.0, math.pi / 2, 0.5), abs=1e-15)
    # Crossing point t = pi/2: v = sqrt(5) (the peak) and omega = 0.
    s1 = ref.sample(math.pi / 2)
    assert (s1.v, s1.omega) == pytest.approx((math.sqrt(5.0), 0.0), abs=1e-12)


def test_circle_counter_clockwise() -> None:
    ref = CircleReference(radius=1.5, speed=0.6)
    s = _table(ref, np.linspace(0.0, 30.0, 301))
    np.testing.assert_allclose(np.hypot(s[:, 0], s[:, 1]), 1.5, rtol=1e-14)
    np.testing.assert_allclose(s[:, 4], 0.4, rtol=1e-14)  # omega = V / R > 0
    assert ref.initial_pose() == pytest.approx((1.5, 0.0, math.pi / 2))


def _matlab_square(t: float) -> tuple[float, float, float]:
    """Appendix A.2's square_trajectory (x_ref, y_ref, theta_ref), ported line by line."""
    period = 30.0
    phase = math.fmod(t, period) / period
    side = 1.0
    if phase < 0.25:
        return side * phase / 0.25, 0.0, 0.0
    if phase < 0.5:
        return side, side * (phase - 0.25) / 0.25, math.pi / 2
    if phase < 0.75:
        return side * (1 - (phase - 0.5) / 0.25), side, math.pi
    return 0.0, side * (1 - (phase - 0.75) / 0.25), 3 * math.pi / 2


def test_square_is_appendix_a2_outside_the_corners() -> None:
    ref = SquareReference()
    assert ref.speed == pytest.approx(4.0 / 30.0)
    t = np.arange(0.0, 90.0, 0.01)
    corner_dist = np.abs(t - 7.5 * np.round(t / 7.5))
    straight = (corner_dist >= 1.5) | (t < 1.5)
    s = _table(ref, t)
    expected = np.array([_matlab_square(float(ti)) for ti in t])
    np.testing.assert_allclose(s[straight, :2], expected[straight, :2], rtol=0, atol=1e-12)
    dtheta = np.angle(np.exp(1j * (s[straight, 2] - expected[straight, 2])))
    np.testing.assert_allclose(dtheta, 0.0, atol=1e-12)
    np.testing.assert_allclose(s[straight, 3], 4.0 / 30.0, rtol=1e-14)
    # Inside the blends the path stays inside the square and cuts each corner by 0.039 m.
    assert s[:, 0].min() >= -1e-12 and s[:, 0].max() <= 1 + 1e-12
    assert s[:, 1].min() >= -1e-12 and s[:, 1].max() <= 1 + 1e-12
    near = (t > 6.0) & (t < 9.0)
    cut = np.hypot(s[near, 0] - 1.0, s[near, 1]).min()
    assert cut == pytest.approx(0.0387, abs=5e-4)
    # theta grows by 2 pi per lap (counter-clockwise)
    assert ref.sample(75.0).theta - ref.sample(45.0).theta == pytest.approx(2 * math.pi)


def test_stair_follows_table_c1() -> None:
    ref = StairReference()
    times = (0.0, 10.0, 20.0, 30.0, 40.0)
    levels = (1.0, 2.0, 5.0, 7.0, 1.0)
    t = np.arange(0.0, 50.0, 0.005)
    s = _table(ref, t)
    stair = np.array(levels)[np.searchsorted(times, t, side="right") - 1]
    plateau = np.min(np.abs(t[:, None] - np.array(times[1:])[None, :]), axis=1) >= 4.0
    np.testing.assert_allclose(s[plateau, 1], stair[plateau], rtol=0, atol=1e-12)
    np.testing.assert_allclose(s[:, 0], 0.5 * t, rtol=1e-14)
    for t_i, lo, hi in zip(times[1:], levels[:-1], levels[1:], strict=True):
        assert ref.sample(t_i).y == pytest.approx(0.5 * (lo + hi), abs=1e-12)
    # The smooth steps have the stair's time integral (symmetric smoothstep), to O(dt^2).
    assert float(np.sum(s[:, 1] - stair) * 0.005) == pytest.approx(0.0, abs=1e-3)
    assert ref.initial_pose() == (0.0, 1.0, 0.0)


def test_spiral_radius_and_speed() -> None:
    r0, pitch, speed = 0.5, 0.5, 0.5
    b = pitch / (2 * math.pi)
    ref = SpiralReference(initial_radius=r0, pitch=pitch, speed=speed)
    t = np.linspace(0.0, 30.0, 601)
    s = _table(ref, t)
    r = np.hypot(s[:, 0], s[:, 1])
    np.testing.assert_allclose(r, np.sqrt(r0**2 + 2 * b * speed * t), rtol=1e-12)
    np.testing.assert_allclose(s[:, 3], speed * np.sqrt(1 + (b / r) ** 2), rtol=1e-12)
    assert np.all(np.diff(s[:, 2]) > 0)  # heading increases (counter-clockwise, outward)
    # the polar angle phi = (r - r0) / b: 2.25 turns in 30 s
    assert (r[-1] - r0) / pitch == pytest.approx(2.25, abs=0.01)


@pytest.mark.parametrize(
    ("ref_", "turns"),
    [(CircleReference(radius=1.2, speed=0.7), 1), (InfinityReference(rate=0.8), 0),
     (SquareReference(side=1.5, period=24.0, blend=2.0), 1)],
    ids=["circle", "infinity", "square"],
)
def test_periodic(ref_: CircleReference | InfinityReference | SquareReference,
                  turns: int) -> None:
    """After one period everything repeats; theta has turned 2 pi times the winding number.

    Compared from the second lap on: the square's first corner (t = 0) is not blended.
    """
    t = np.linspace(0.0, ref_.period, 257) + ref_.period
    a = _table(ref_, t)
    b = _table(ref_, t + ref_.period)
    b[:, 2] -= 2 * math.pi * turns
    np.testing.assert_allclose(b, a, rtol=0, atol=1e-9)


# ---- API ------------------------------------------------------------------------------------


def test_registry_and_factory() -> None:
    assert set(REFERENCES) == {"circle", "infinity", "stair", "spiral", "square"}
    for name, cls in REFERENCES.items():
        ref = make_reference(name)
        assert type(ref) is cls and ref.name == name
        assert ref.duration > 0
        s = ref.sample(1.25)
        assert isinstance(s, RefSample) and all(isinstance(f, float) for f in s)
        assert ref.initial_pose() == tuple(ref.sample(0.0)[:3])
        # params() rebuilds an identical reference
        twin = make_reference(name, **ref.params())
        assert twin.sample(3.3) == ref.sample(3.3)
        assert repr(ref).startswith(cls.__name__ + "(")
    assert isinstance(make_reference("  Circle "), CircleReference)
    assert make_reference("square").duration == 30.0
    assert make_reference("stair").duration == 50.0


def test_unknown_trajectory_lists_valid_names() -> None:
    with pytest.raises(ValueError, match=r"'spirale'.*circle, infinity, spiral, square, stair"):
        make_reference("spirale")


def test_unknown_parameter_is_named() -> None:
    with pytest.raises(ValueError, match=r"radiuss.*valid parameters: radius, speed, duration"):
        make_reference("circle", radiuss=2.0)


@pytest.mark.parametrize(
    ("factory", "match"),
    [
        (lambda: CircleReference(radius=0.0), "radius"),
        (lambda: CircleReference(speed=-1.0), "speed"),
        (lambda: CircleReference(duration=math.inf), "duration"),
        (lambda: CircleReference(radius="1"), "radius"),  # type: ignore[arg-type]
        (lambda: InfinityReference(rate=math.nan), "rate"),
        (lambda: SpiralReference(pitch=0.0), "pitch"),
        (lambda: SquareReference(blend=7.6), "blend"),
        (lambda: SquareReference(period=-30.0), "period"),
        (lambda: StairReference(times=(0.0, 10.0), levels=(1.0,)), "equal length"),
        (lambda: StairReference(times=(0.0, 10.0, 10.0), levels=(1.0, 2.0, 3.0)), "increasing"),
        (lambda: StairReference(transition=10.5), "transition"),
        (lambda: StairReference(levels=(1.0, 2.0, math.nan, 7.0, 1.0)), "finite"),
    ],
)
def test_invalid_parameters(factory: Callable[[], Reference], match: str) -> None:
    with pytest.raises(TrajectoryError, match=match):
        factory()
    assert issubclass(TrajectoryError, ValueError)


# ---- sample_array (vectorised) against sample ------------------------------------------------

ARRAY_RTOL = 1e-12  # x max(1, peak of the column); see the module docstring

# More parameter sets than CASES, for the piecewise paths especially: transitions that touch
# (transition = gap), a single level, falling steps, blends that touch (blend = period / 4).
ARRAY_CASES: list[tuple[str, dict[str, Any]]] = [
    *CASES,
    ("circle", {"radius": 0.3, "speed": 2.0}),
    ("infinity", {"rate": 2.5, "duration": 10.0}),
    ("stair", {"times": (0.0, 5.0, 10.0, 15.0), "levels": (2.0, -3.0, -3.0, 4.0),
               "transition": 5.0, "duration": 22.0}),
    ("stair", {"times": (1.0,), "levels": (3.0,), "duration": 5.0}),
    ("spiral", {"initial_radius": 2.0, "pitch": 0.05, "speed": 0.3}),
    ("square", {"side": 0.5, "period": 8.0, "blend": 2.0, "duration": 30.0}),
    ("square", {"side": 3.0, "period": 40.0, "blend": 0.01, "duration": 100.0}),
]
ARRAY_IDS = [f"{n}-{i}" for i, (n, _) in enumerate(ARRAY_CASES)]


def _breakpoints(ref: Reference) -> list[float]:
    """Times where a piecewise reference switches formula, or is otherwise special."""
    if isinstance(ref, StairReference):
        half = 0.5 * ref.transition
        return [t for t_i in ref.times[1:] for t in (t_i - half, t_i, t_i + half)]
    if isinstance(ref, SquareReference):
        half = 0.5 * ref.blend
        n_corners = math.ceil(ref.duration / (ref.period / 4)) + 1
        return [0.0, half] + [c * ref.period / 4 + d for c in range(n_corners)
                              for d in (-half, 0.0, half)]
    return [0.0]


def _array_grid(ref: Reference) -> np.ndarray:
    """A dense grid over the run (and a little beyond), plus each breakpoint and its float
    neighbours, and for the square several laps."""
    end = ref.duration + 5.0
    if isinstance(ref, SquareReference):
        end = max(end, 3.5 * ref.period)
    dense = np.arange(0.0, end, 1e-3 if end <= 60.0 else 2e-3)
    # the start of the square (t in [0, T_b/2), before any blend) finely
    extra = [np.linspace(0.0, 2.0 * getattr(ref, "blend", 1.0), 2001)]
    for t_b in _breakpoints(ref):
        near = np.array([t_b + d for d in (-1e-9, -1e-12, 0.0, 1e-12, 1e-9)])
        extra += [near, np.nextafter(near, np.inf), np.nextafter(near, -np.inf)]
    t = np.concatenate([dense, *extra])
    return t[t >= 0.0]


def _assert_rows_match(ref: Reference, t: np.ndarray, got: np.ndarray) -> None:
    want = _table(ref, t)
    assert got.shape == want.shape
    for col, name in enumerate(RefSample._fields):
        tol = ARRAY_RTOL * max(1.0, float(np.max(np.abs(want[:, col]), initial=0.0)))
        np.testing.assert_allclose(got[:, col], want[:, col], rtol=0, atol=tol, err_msg=name)
    if isinstance(ref, (StairReference, SquareReference)):
        exact = [c for c in range(7) if c != 2]  # all but theta
        np.testing.assert_array_equal(got[:, exact], want[:, exact])


@pytest.fixture(params=ARRAY_CASES, ids=ARRAY_IDS)
def aref(request: pytest.FixtureRequest) -> Reference:
    name, params = request.param
    return make_reference(name, **params)


def test_sample_array_equals_sample(aref: Reference) -> None:
    """One call on the whole grid, and the grid in 1000-sample blocks (as the loop will)."""
    t = np.sort(_array_grid(aref))
    _assert_rows_match(aref, t, aref.sample_array(t))
    blocks = [aref.sample_array(b) for b in np.array_split(t, math.ceil(t.size / 1000))]
    _assert_rows_match(aref, t, np.concatenate(blocks))


def test_sample_array_unordered_and_short_blocks(aref: Reference) -> None:
    """Rows follow t in any order; single times and pairs across breakpoints."""
    t = np.random.default_rng(1).permutation(_array_grid(aref))[:5000]
    _assert_rows_match(aref, t, aref.sample_array(t))
    for t_b in _breakpoints(aref):
        for block in ([t_b], [t_b - 1e-9, t_b + 1e-9], [max(t_b - 0.3, 0.0), t_b + 0.3]):
            arr = np.array(block)
            _assert_rows_match(aref, arr, aref.sample_array(arr))


def test_sample_array_shape_and_dtype(aref: Reference) -> None:
    t = np.linspace(0.0, aref.duration, 37)
    out = aref.sample_array(t)
    assert out.shape == (37, 7) and out.dtype == np.float64 and out.flags.c_contiguous
    assert aref.sample_array(np.empty(0)).shape == (0, 7)
    assert aref.sample_array(np.empty(0)).dtype == np.float64
    # a list, or integer times, are converted
    np.testing.assert_array_equal(aref.sample_array([0, 1, 2]),
                                  aref.sample_array(np.array([0.0, 1.0, 2.0])))


@pytest.mark.parametrize("bad", [np.zeros((2, 3)), np.float64(1.0), np.array([0.0, np.nan]),
                                 np.array([np.inf])])
def test_sample_array_rejects_bad_times(bad: np.ndarray) -> None:
    for name in REFERENCES:
        with pytest.raises(ValueError, match="sample_array"):
            make_reference(name).sample_array(bad)


class _Line(Reference):
    """A reference that does not override sample_array (a straight line at 1 m/s)."""

    name = "line"

    def sample(self, t: float) -> RefSample:
        return RefSample(t, 2.0 * t, math.atan2(2.0, 1.0), math.sqrt(5.0), 0.0, 0.0, 0.0)


def test_default_sample_array_loops_over_sample() -> None:
    ref = _Line(duration=3.0)
    t = np.linspace(0.0, 3.0, 11)
    np.testing.assert_array_equal(ref.sample_array(t), _table(ref, t))
    assert ref.sample_array(np.empty(0)).shape == (0, 7)


def test_sample_keeps_returning_floats() -> None:
    """The formulas shared with sample_array still give Python floats to the scalar path."""
    for name in REFERENCES:
        s = make_reference(name).sample(3.7)
        assert all(type(f) is float for f in s), name
