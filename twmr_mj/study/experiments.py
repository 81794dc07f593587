"""The study's experiments: chapter 5 as scenario files plus overrides.

An experiment is a scenario of ``scenarios/`` and a few ``--set``-style overrides; the study
runs it for both controllers on every draw of the design. ``square_slip`` and ``square_shove``
(eq 5.5 as a kinematic slip and as a real shove) join the registry when their scenario files
exist (:func:`available`).
"""

from __future__ import annotations

from dataclasses import dataclass

from twmr_mj import scenario

__all__ = ["EXPERIMENTS", "NOMINAL", "StudyExperiment", "available", "get"]


@dataclass(frozen=True)
class StudyExperiment:
    """One experiment.

    Attributes:
        name: the study's name for it.
        scenario: the scenario it runs (a name in ``scenarios/``).
        overrides: ``KEY=VALUE`` overrides on top of the scenario (the study's own draws,
            controller and gains come after them).
        title: one line for the report.
        where: where the thesis shows it.
        thesis: key of ``twmr_mj.reproduce.THESIS`` with the thesis's numbers, if any.
        claim: what the thesis claims of BSMC vs BFSMC here when it has no table ("" when it
            shows BFSMC ahead in figures; a sentence when it makes no such claim).
    """

    name: str
    scenario: str
    overrides: tuple[str, ...] = ()
    title: str = ""
    where: str = ""
    thesis: str | None = None
    claim: str = ""


NOMINAL = ("circle", "infinity", "spiral", "square", "stair")
"""The nominal experiments (one per trajectory; Pareto and discretisation run on these)."""

# The rejectable variant of Table 5.3. Measured (zero offset plus four offsets of the design
# box, tuned gains, MuJoCo, 30 s): the literal experiment saturates both motors for 27-29 s of
# 30 and both lose the path; the ideal-torque plant (`plant = "torque"`) is no way out, since
# the wheel torque is clipped at the friction limit mu N R there and 5 of 6 runs left the 2 m
# error bound (saturated up to 18 s); the torque disturbance at a quarter with the literal
# m 15 kg, I 7.5 kg m^2 still saturated 3-15 s. A quarter of the eq 5.4 disturbance (step
# 0.375 N m for 5 s, then 0.125 sin 2t) with half the parameter change (m 12.5 kg,
# I 6.25 kg m^2) kept both controllers saturated at most 2.3 s of 30 (0.3-2.3 s, as the
# nominal infinity's 0.2-1.2 s) and every run completed: that is the variant.
REJECTABLE_DISTURBANCE = (
    "disturbances.torque.step=0.375", "disturbances.torque.sine_amplitude=0.125",
    "plant_change={m = 12.5, I = 6.25}")

_ONLY_BSMC = ("The thesis runs only BSMC under this noise (its claim is the EKF's, checked under "
              "circle_noise_raw)")

_ALL: tuple[StudyExperiment, ...] = (
    StudyExperiment("circle", "circle", (), "Circle, nominal", "Table 5.1", "circle"),
    StudyExperiment("infinity", "infinity", (), "Infinity, nominal (eq 5.1 at rate 0.25)",
                    "Table 5.1", "infinity"),
    StudyExperiment("spiral", "spiral", (), "Spiral, nominal", "Table 5.1", "spiral"),
    StudyExperiment("square", "square", (), "Square, nominal", "figures 5.23-5.28"),
    StudyExperiment("stair", "stair", (), "Stair, nominal", "figures 5.13-5.16"),
    StudyExperiment("infinity_disturbed", "infinity_disturbed", (),
                    "Infinity, eq 5.4 disturbance + m, I change (literal)", "Table 5.3",
                    "infinity_disturbed"),
    StudyExperiment("infinity_disturbed_rejectable", "infinity_disturbed",
                    REJECTABLE_DISTURBANCE,
                    "Infinity, eq 5.4 disturbance at 1/4 + half the m, I change "
                    "(rejectable by the motors)", "Table 5.3 (scaled)", "infinity_disturbed"),
    StudyExperiment("circle_friction", "circle_friction", (),
                    "Circle, wheel friction 0.1 / 0.09 N m", "Table 5.4", "circle_friction"),
    StudyExperiment("circle_noise_ekf", "circle_noise_ekf", (),
                    "Circle, pose noise 4e-6 @ 1 ms, EKF", "figures 5.31-5.36", None,
                    _ONLY_BSMC),
    StudyExperiment("circle_noise_raw", "circle_noise_raw", (),
                    "Circle, pose noise 4e-6 @ 1 ms, raw measurement", "figures 5.31-5.35",
                    None, _ONLY_BSMC),
    StudyExperiment("square_position_disturbance", "square_position_disturbance", (),
                    "Square, eq 5.5 as a 0.1 N force", "figures 5.43-5.44"),
    StudyExperiment("square_slip", "square_slip", (), "Square, eq 5.5 as a kinematic slip",
                    "figures 5.43-5.44 (eq 5.5 as the thesis meant it)"),
    StudyExperiment("square_shove", "square_shove", (),
                    "Square, a lateral shove above the friction limit", "not in the thesis", None,
                    "Not in the thesis (a physical counterpart of eq 5.5)"),
)

_GROUND_CLAIM = "Not in the thesis (its future work: ground that is not ideal, issue 16)"
_GROUND: tuple[StudyExperiment, ...] = tuple(
    StudyExperiment(f"ground_{k}", f"ground_{k}", (), title, "not in the thesis", None,
                    _GROUND_CLAIM)
    for k, title in (("slip", "Circle over a low-friction patch (mu 0.02)"),
                     ("ramp", "Circle over a 5 deg, 5 cm hill"),
                     ("bump", "Circle over a 1 cm threshold"),
                     ("payload", "Circle with a 3 kg payload off-centre"),
                     ("worn_wheel", "Square with the right wheel worn 2 %")))
OPT_IN = frozenset(e.name for e in _GROUND)
"""Experiments a study runs only when named (``--experiments``): not chapter 5, so neither the
default study nor ``reproduce`` (whose analytic plant has no ground) runs them."""

EXPERIMENTS: dict[str, StudyExperiment] = {e.name: e for e in (*_ALL, *_GROUND)}
"""Every experiment the study knows, available or not (see :func:`available`)."""


def available(opt_in: bool = False) -> dict[str, StudyExperiment]:
    """The experiments whose scenario file exists, in registry order (the default study);
    with ``opt_in`` also those of :data:`OPT_IN` (which a study runs when named)."""
    present = set(scenario.list_scenarios())
    return {k: e for k, e in EXPERIMENTS.items()
            if e.scenario in present and (opt_in or k not in OPT_IN)}


def get(name: str) -> StudyExperiment:
    """An available experiment by name; ValueError (one line) naming the choices otherwise."""
    avail = available(opt_in=True)
    if name not in avail:
        raise ValueError(f"unknown experiment {name!r}; expected one of {', '.join(avail)}")
    return avail[name]
