"""references.py: every constructor argument's check (with its full message), the documented
defaults, the repr that rebuilds a reference, and the factory's messages (issue 13, mutmut).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from twmr_mj import references
from twmr_mj.references import (
    CircleReference,
    InfinityReference,
    Reference,
    SpiralReference,
    SquareReference,
    StairReference,
    TrajectoryError,
    make_reference,
)

ARGS = {
    CircleReference: ("radius", "speed", "duration"),
    InfinityReference: ("amplitude_x", "amplitude_y", "rate", "duration"),
    SpiralReference: ("initial_radius", "pitch", "speed", "duration"),
    SquareReference: ("side", "period", "blend", "duration"),
    StairReference: ("speed_x", "transition", "duration"),
}
CASES = [(cls, name) for cls, names in ARGS.items() for name in names]


@pytest.mark.parametrize(("cls", "name"), CASES, ids=[f"{c.__name__}.{n}" for c, n in CASES])
@pytest.mark.parametrize("bad", [0.0, -2.0, math.inf, math.nan])
def test_each_argument_must_be_finite_and_positive(cls: type[Reference], name: str,
                                                   bad: float) -> None:
    with pytest.raises(TrajectoryError,
                       match=rf"^{cls.__name__}\.{name} = {bad!r}: expected a finite number > 0$"):
        cls(**{name: bad})


@pytest.mark.parametrize(("cls", "name"), CASES, ids=[f"{c.__name__}.{n}" for c, n in CASES])
def test_each_argument_must_be_a_number(cls: type[Reference], name: str) -> None:
    nones = () if (cls, name) == (SquareReference, "duration") else (None,)  # None: a period
    for bad in ("1", True, *nones):
        with pytest.raises(TrajectoryError,
                           match=rf"^{cls.__name__}\.{name} = {bad!r}: expected a number$"):
            cls(**{name: bad})


@pytest.mark.parametrize(("cls", "name"), CASES, ids=[f"{c.__name__}.{n}" for c, n in CASES])
def test_each_argument_is_kept_as_a_float(cls: type[Reference], name: str) -> None:
    value = {"transition": 5, "blend": 2, "period": 40}.get(name, 3)
    ref = cls(**{name: value})
    assert type(getattr(ref, name)) is float
    assert getattr(ref, name) == value


@pytest.mark.parametrize(("cls", "defaults"), [
    (CircleReference, {"radius": 1.0, "speed": 0.5, "duration": 30.0}),
    (InfinityReference, {"amplitude_x": 1.0, "amplitude_y": 1.0, "rate": 1.0,
                         "duration": 30.0}),
    (SpiralReference, {"initial_radius": 0.5, "pitch": 0.5, "speed": 0.5, "duration": 30.0}),
    (SquareReference, {"side": 1.0, "period": 30.0, "blend": 3.0, "duration": 30.0}),
    (StairReference, {"times": (0.0, 10.0, 20.0, 30.0, 40.0),
                      "levels": (1.0, 2.0, 5.0, 7.0, 1.0), "speed_x": 0.5, "transition": 8.0,
                      "duration": 50.0}),
])
def test_documented_defaults(cls: type[Reference], defaults: dict[str, object]) -> None:
    """The module docstring's choices (section 5.2, Table C.1, Appendix A.2)."""
    assert cls().params() == defaults


def test_square_duration_is_one_period_unless_given() -> None:
    assert SquareReference(period=40.0).duration == 40.0
    assert SquareReference(period=40.0, duration=12.0).duration == 12.0


@pytest.mark.parametrize("cls", list(ARGS))
def test_repr_rebuilds_the_reference(cls: type[Reference]) -> None:
    ref = cls(duration=12.5)
    text = repr(ref)
    assert text.startswith(f"{cls.__name__}(") and "duration=12.5" in text
    assert ", " in text
    rebuilt = eval(text, vars(references))  # our own repr
    t = np.linspace(0.0, 12.5, 37)
    np.testing.assert_array_equal(rebuilt.sample_array(t), ref.sample_array(t))
    assert rebuilt.params() == ref.params()


def test_square_blend_at_most_a_quarter_period() -> None:
    SquareReference(period=20.0, blend=5.0)
    with pytest.raises(TrajectoryError,
                       match=r"^SquareReference\.blend = 5\.5: expected <= period/4 = 5\.0 s "
                             r"\(one corner blend per side\)$"):
        SquareReference(period=20.0, blend=5.5)


def test_stair_table_messages() -> None:
    with pytest.raises(TrajectoryError,
                       match=r"^StairReference: times \(2\) and levels \(1\) must be non-empty and "
                             r"of equal length$"):
        StairReference(times=(0.0, 10.0), levels=(1.0,))
    with pytest.raises(TrajectoryError, match=r"times \(0\) and levels \(0\)"):
        StairReference(times=(), levels=())
    with pytest.raises(TrajectoryError,
                       match=r"^StairReference: times \(0\.0, inf\) and levels \(1\.0, 2\.0\) "
                             r"must be finite$"):
        StairReference(times=(0.0, math.inf), levels=(1.0, 2.0))
    with pytest.raises(TrajectoryError,
                       match=r"^StairReference\.times = \(0\.0, 10\.0, 10\.0\): expected strictly "
                             r"increasing$"):
        StairReference(times=(0.0, 10.0, 10.0), levels=(1.0, 2.0, 3.0))
    with pytest.raises(TrajectoryError,
                       match=r"^StairReference\.transition = 10\.5: expected <= the smallest gap "
                             r"between table times \(10\.0 s\), so that every level is reached$"):
        StairReference(transition=10.5)
    # a transition equal to the smallest gap is allowed, and so is a one-level table
    assert StairReference(transition=10.0).transition == 10.0
    one = StairReference(times=(0.0,), levels=(3.0,), transition=100.0)
    assert one.sample(7.0).y == 3.0


def test_factory_messages() -> None:
    with pytest.raises(TrajectoryError,
                       match=r"^unknown trajectory 'spirale'; valid trajectories: circle, "
                             r"infinity, spiral, square, stair$"):
        make_reference("spirale")
    with pytest.raises(TrajectoryError,
                       match=r"^trajectory 'circle': unknown parameter\(s\) a, radiuss; valid "
                             r"parameters: radius, speed, duration$"):
        make_reference(" CIRCLE", radiuss=2.0, a=1)
    assert make_reference("Spiral", pitch=0.25).params()["pitch"] == 0.25


def test_references_default_sample_array_checks_its_times() -> None:
    class Line(Reference):
        name = "line"

        def sample(self, t: float) -> references.RefSample:
            return references.RefSample(t, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0)

    out = Line(5.0).sample_array([0.0, 2.0])
    assert out.shape == (2, 7)
    np.testing.assert_array_equal(out[:, 0], [0.0, 2.0])
    assert Line(5.0).initial_pose() == (0.0, 0.0, 0.0)
    with pytest.raises(TrajectoryError, match=r"^Line\.duration = 0: expected a finite"):
        Line(0)


def test_spiral_starts_on_the_x_axis_and_grows_one_pitch_per_turn() -> None:
    """r = r_0 + b phi with phi = 0 at the start: (r_0, 0), and +2 pi b per turn. (Not the
    defaults alone: with r_0 = pitch, a phase error of 4 pi r_0 / pitch would not show.)"""
    for r0, pitch in ((0.5, 0.5), (0.3, 0.5), (0.2, 0.7)):
        ref = SpiralReference(initial_radius=r0, pitch=pitch, speed=0.5)
        s0 = ref.sample(0.0)
        assert (s0.x, s0.y) == pytest.approx((r0, 0.0), abs=1e-15)
        assert ref.sample_array([0.0])[0, :2] == pytest.approx((r0, 0.0), abs=1e-15)
        t = np.linspace(0.0, 30.0, 30001)
        xy = ref.sample_array(t)[:, :2]
        phi = np.unwrap(np.arctan2(xy[:, 1], xy[:, 0]))
        r = np.hypot(xy[:, 0], xy[:, 1])
        np.testing.assert_allclose(r, r0 + pitch / (2 * np.pi) * phi, rtol=1e-9)


@pytest.mark.parametrize("ref", [SpiralReference(), SpiralReference(0.2, 1.5, 0.8),
                                 InfinityReference(rate=0.5), StairReference(),
                                 SquareReference()], ids=repr)
def test_supplied_rates_are_the_central_differences(ref: Reference) -> None:
    """v_dot and omega_dot against central differences of v and omega (h = 1e-4 s)."""
    h = 1e-4
    t = np.linspace(0.3, ref.duration - 0.3, 211)
    mid, up, down = ref.sample_array(t), ref.sample_array(t + h), ref.sample_array(t - h)
    for col in (5, 6):  # v_dot from v, omega_dot from omega
        fd = (up[:, col - 2] - down[:, col - 2]) / (2 * h)
        np.testing.assert_allclose(mid[:, col], fd, rtol=1e-6, atol=1e-7)


def test_times_are_converted_to_floats() -> None:
    from fractions import Fraction

    ref = CircleReference()
    np.testing.assert_array_equal(ref.sample_array([Fraction(1, 2), Fraction(3)]),
                                  ref.sample_array([0.5, 3.0]))
    with pytest.raises(ValueError, match=r"^sample_array: the times must be finite$"):
        ref.sample_array([0.0, math.inf])


def test_factory_refuses_a_name_that_is_not_a_string() -> None:
    with pytest.raises(TrajectoryError, match=r"^unknown trajectory 3; valid trajectories"):
        make_reference(3)  # type: ignore[arg-type]


def test_stair_holds_its_first_level_from_the_start_and_allows_short_gaps() -> None:
    """levels[0] holds from t = 0 (the first table time only orders the table), also when the
    last level differs from it; gaps shorter than a second are fine."""
    ref = StairReference(times=(0.0, 10.0, 20.0), levels=(1.0, 2.0, 5.0), transition=4.0)
    assert ref.sample(0.0).y == 1.0 and ref.sample(7.0).y == 1.0
    assert ref.sample(15.0).y == 2.0 and ref.sample(30.0).y == 5.0
    np.testing.assert_array_equal(ref.sample_array([0.0, 7.0, 15.0, 30.0])[:, 1],
                                  [1.0, 1.0, 2.0, 5.0])
    short = StairReference(times=(0.0, 0.5, 1.0), levels=(0.0, 0.1, 0.2), transition=0.4)
    assert short.sample(2.0).y == pytest.approx(0.2)
