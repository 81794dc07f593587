"""Cross-check suite: the MuJoCo robot against the analytic Lagrange plant.

Both plants are driven open loop by the same armature-voltage programs for 10 s: the four of
thesis section 3.2.5 (equal; right < left; right > left; opposite), a step, and a band-limited
random program. For each the suite reports the final position and heading difference, the
largest wheel-speed difference relative to the run's peak wheel speed, and the RMS side-slip
velocity of the axle midpoint (the nonholonomic constraint, eq 3.5 at A). It also compares the
reduced mass matrix M_hat = S^T M S built from MuJoCo's ``mj_fullM`` with the analytic one, and
the steady wheel speed under a constant voltage with the motor model's closed form.

The analytic model assumes rolling without slip. A robot whose motors can accelerate it faster
than the floor's friction allows (a TurtleBot3's servos: 80 m/s^2 against 9 m/s^2 from a voltage
step) would spin its wheels on a step, and MuJoCo would rightly differ; for such a robot the
programs start (and the step program steps) along a smooth ramp of ``traction_ramp(params)``
seconds, so the no-slip acceleration stays within half the traction limit. The thesis's robot
needs none (0 s): its programs are the plain ones.

MuJoCo holds ``data.ctrl`` constant over each 1 ms step; the analytic plant is integrated
with ``solve_ivp`` (DOP853, rtol 1e-10) on the program delayed by half a step (the mean delay
of the hold), split at the step program's switching time.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray
from scipy.integrate import solve_ivp

from twmr_mj import analytic
from twmr_mj.analytic import Model
from twmr_mj.params import RobotParams
from twmr_mj.plant import Plant

if TYPE_CHECKING:
    from matplotlib.figure import Figure

VoltageProgram = Callable[[float], tuple[float, float]]

# Bounds of issue 2 ("must show").
BOUND_POSITION_M = 0.01
BOUND_HEADING_DEG = 1.0
BOUND_WHEEL_SPEED_REL = 0.01
BOUND_SLIP_RMS_MPS = 0.001
BOUND_MASS_MATRIX_REL = 0.005
BOUND_STEADY_SPEED_REL = 0.001


@dataclass(frozen=True)
class Program:
    """A named open-loop voltage program (V_R(t), V_L(t)) [V] and its switching times [s]."""

    name: str
    voltages: VoltageProgram
    breaks: tuple[float, ...] = ()
    description: str = ""
    """The voltages in words, for titles (e.g. ``V_R = 4 V, V_L = 6 V``)."""


def band_limited_random(seed: int, amplitude: float = 12.0, f_max: float = 1.0,
                        n_tones: int = 12) -> VoltageProgram:
    """A seeded band-limited random program: a sum of n_tones sines below f_max [Hz] per wheel,
    scaled so each wheel's peak over 10 s is at most ``amplitude`` [V]."""
    rng = np.random.default_rng(seed)
    freqs = rng.uniform(0.05, f_max, size=(2, n_tones))
    phases = rng.uniform(0, 2 * math.pi, size=(2, n_tones))
    weights = rng.uniform(0.2, 1.0, size=(2, n_tones))
    weights *= amplitude / weights.sum(axis=1, keepdims=True)
    offset = np.array([amplitude / 3, amplitude / 3])  # keep it moving mostly forward
    fr, ph, wt = freqs.tolist(), phases.tolist(), weights.tolist()

    def program(t: float) -> tuple[float, float]:
        out = []
        for i in range(2):
            s = sum(w * math.sin(2 * math.pi * f * t + p)
                    for f, p, w in zip(fr[i], ph[i], wt[i], strict=True))
            out.append(float(np.clip(offset[i] + s, -amplitude, amplitude)))
        return out[0], out[1]

    return program


def standard_programs(seed: int = 0, ramp: float = 0.0,
                      supply: float = math.inf) -> list[Program]:
    """The six programs: section 3.2.5's four, a step, a band-limited random one.

    Args:
        seed: seed of the random program.
        ramp: > 0: every program starts along a linear ramp of this many seconds, and the step
            program ramps from its step time (``traction_ramp``); 0: the plain programs.
        supply: with a ramp, the voltages are clipped to +/- supply before it is applied (so
            that the clip does not put a kink into the ramp).
    """
    plain = [
        Program("equal", lambda t: (6.0, 6.0), description="V_R = V_L = 6 V"),
        Program("right<left", lambda t: (4.0, 6.0), description="V_R = 4 V, V_L = 6 V"),
        Program("right>left", lambda t: (6.0, 4.0), description="V_R = 6 V, V_L = 4 V"),
        Program("opposite", lambda t: (6.0, -6.0), description="V_R = 6 V, V_L = -6 V"),
        Program("step", lambda t: (0.0, 0.0) if t < 1.0 else (12.0, 9.0), breaks=(1.0,),
                description="0 V, then from t = 1 s V_R = 12 V, V_L = 9 V"),
        Program("random", band_limited_random(seed),
                description=f"band-limited random (< 1 Hz, |V| <= 12 V, seed {seed})"),
    ]
    if ramp <= 0:
        return plain
    return [_ramped(p, ramp, supply) for p in plain]


def _ramped(program: Program, ramp: float, supply: float) -> Program:
    """``program`` scaled by a smoothstep from 0 to 1 over ``ramp`` seconds after its start t0
    (0, or the step time): 3 u^2 - 2 u^3 with u = (t - t0) / ramp, so that neither the
    voltage nor its rate jumps (a kink excites the chassis's pitch on its contacts)."""
    start = program.breaks[0] if program.name == "step" else 0.0
    inner = program.voltages

    def voltages(t: float) -> tuple[float, float]:
        u = min(1.0, max(0.0, (t - start) / ramp))
        k = u * u * (3.0 - 2.0 * u)  # smoothstep: no jump in the acceleration either
        vr, vl = inner(t)
        return (k * min(max(vr, -supply), supply), k * min(max(vl, -supply), supply))

    return Program(program.name, voltages, (*program.breaks, start + ramp),
                   f"{program.description}, ramped in over {ramp:.3g} s")


def traction_ramp(p: RobotParams, mu: float = 1.0, g: float = 9.81,
                  largest_step: float = 12.0) -> float:
    """Ramp time [s] that keeps the standard programs within half the wheels' traction.

    A voltage step dV from rest asks for a0 = 2 N kt dV / (Ra R M) of acceleration at once (M =
    m + 2 I_w / R^2, the no-slip mass); the wheels carry m g (1 - d / caster_x) and hold mu times
    that. If a0 is within half of it, no ramp (0). Else a smoothstep of T = 3 v / a_allow, with v
    the steady speed change of the step, peaks at 1.5 v / T = a_allow / 2: a quarter of the
    traction limit.
    """
    dv = min(largest_step, p.supply_voltage)
    mass = p.m + 2 * p.wheel_inertia_effective / p.R**2
    a0 = 2 * p.gear_ratio * p.kt * dv / (p.Ra * p.R * mass)
    a_allow = 0.5 * mu * g * (1.0 - p.d / p.caster_x)
    if a0 <= a_allow:
        return 0.0
    speed = p.R * analytic.steady_state_wheel_speed(dv, p)
    return 3.0 * speed / a_allow


@dataclass
class Trace:
    """Sampled trajectories of one plant: time, pose of A, wheel speeds."""

    t: NDArray[np.float64]
    x: NDArray[np.float64]
    y: NDArray[np.float64]
    theta: NDArray[np.float64]
    wheel_r: NDArray[np.float64]
    wheel_l: NDArray[np.float64]


@dataclass
class ProgramResult:
    """Differences between MuJoCo and the analytic plant for one program."""

    program: str
    position_m: float
    heading_deg: float
    wheel_speed_rel: float
    slip_rms_mps: float
    warnings: int
    mujoco: Trace = field(repr=False)
    analytic: Trace = field(repr=False)
    volts: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 2)), repr=False)
    """(V_R, V_L) [V] of the program at the traces' sample times."""
    description: str = ""
    """The program's voltages in words."""


@dataclass(frozen=True)
class Check:
    """One line of the report: measured value against its bound."""

    name: str
    value: float
    bound: float
    unit: str

    @property
    def passed(self) -> bool:
        return bool(self.value <= self.bound)

    @property
    def margin(self) -> float:
        """bound / measured: how many times the bound the value stays under (inf for a
        measured 0; below 1 the check fails)."""
        return self.bound / self.value if self.value > 0 else math.inf

    def as_dict(self) -> dict[str, object]:
        d = asdict(self)
        d["pass"] = self.passed
        return d


def run_mujoco(plant: Plant, program: Program, duration: float,
               sample_every: int = 10) -> tuple[Trace, float]:
    """Drive the MuJoCo plant open loop; returns the trace and the RMS side slip [m/s]."""
    plant.reset()
    dt = plant.model.opt.timestep
    n = round(duration / dt)
    rows = []
    slip_sq = 0.0
    for k in range(n + 1):
        if k % sample_every == 0:
            x, y, th = plant.pose()
            wr, wl = plant.wheel_speeds()
            rows.append((k * dt, x, y, th, wr, wl))
        if k == n:
            break
        plant.set_voltage(*program.voltages(k * dt))
        plant.step()
        slip_sq += plant.lateral_velocity() ** 2
    plant.check()
    a = np.array(rows)
    a[:, 3] = np.unwrap(a[:, 3])
    return Trace(*a.T), math.sqrt(slip_sq / n)


def run_analytic(p: RobotParams, program: Program, duration: float, dt: float,
                 sample_times: NDArray[np.float64], model: Model = "precise") -> Trace:
    """Integrate the analytic plant under the zero-order-held program."""

    def rhs(t: float, s: NDArray[np.float64]) -> NDArray[np.float64]:
        # MuJoCo holds each sample for one step: a delay of dt/2 on average.
        return analytic.dynamics(t, s, np.array(program.voltages(t - dt / 2)), p, model)

    edges = [0.0, *[b for b in program.breaks if 0 < b < duration], duration]
    state = np.zeros(7)
    ts, ys = [], []
    for t0, t1 in itertools.pairwise(edges):
        last = t1 == duration
        inside = sample_times[(sample_times >= t0) & ((sample_times < t1) | last)]
        t_eval = np.unique(np.append(inside, t1))
        sol = solve_ivp(rhs, (t0, t1), state, method="DOP853", rtol=1e-10, atol=1e-12,
                        t_eval=t_eval)
        if not sol.success:
            raise RuntimeError(f"solve_ivp failed on program {program.name}: {sol.message}")
        state = sol.y[:, -1]
        keep = np.isin(sol.t, inside)
        ts.append(sol.t[keep])
        ys.append(sol.y[:, keep])
    t = np.concatenate(ts)
    y = np.concatenate(ys, axis=1)
    return Trace(t, y[0], y[1], y[2], y[5], y[6])


def compare_program(plant: Plant, program: Program, duration: float = 10.0,
                    model: Model = "precise") -> ProgramResult:
    """Run one program on both plants and measure their differences."""
    mj, slip = run_mujoco(plant, program, duration)
    an = run_analytic(plant.params, program, duration, plant.model.opt.timestep, mj.t, model)
    pos = math.hypot(mj.x[-1] - an.x[-1], mj.y[-1] - an.y[-1])
    heading = abs(math.degrees(math.remainder(mj.theta[-1] - an.theta[-1], 2 * math.pi)))
    peak = max(np.abs(an.wheel_r).max(), np.abs(an.wheel_l).max())
    dw = max(np.abs(mj.wheel_r - an.wheel_r).max(), np.abs(mj.wheel_l - an.wheel_l).max())
    volts = np.array([program.voltages(float(t)) for t in mj.t], dtype=np.float64)
    return ProgramResult(program.name, pos, heading, float(dw / peak), slip,
                         plant.warning_count(), mj, an, volts, program.description)


def mass_matrix_error(plant: Plant, model: Model = "precise", n_poses: int = 8,
                      seed: int = 0) -> float:
    """Largest relative Frobenius difference of M_hat (MuJoCo vs analytic) over random poses."""
    rng = np.random.default_rng(seed)
    ref = analytic.wheel_mass_matrix(plant.params, model)
    worst = 0.0
    for _ in range(n_poses):
        x, y = rng.uniform(-2, 2, size=2)
        plant.reset(float(x), float(y), theta=float(rng.uniform(-math.pi, math.pi)))
        m_hat = plant.reduced_mass_matrix()
        worst = max(worst, float(np.linalg.norm(m_hat - ref) / np.linalg.norm(ref)))
    plant.reset()
    return worst


def steady_speed_error(plant: Plant, voltage: float = 6.0, duration: float = 10.0) -> float:
    """Relative difference of MuJoCo's final wheel speed under equal constant voltages and the
    motor model's closed form ``analytic.steady_state_wheel_speed``."""
    prog = Program("steady", lambda t: (voltage, voltage))
    trace, _ = run_mujoco(plant, prog, duration, sample_every=1000)
    if plant.params.swivel:  # with the caster's rolling resistance (twmr_mj.caster)
        from twmr_mj import caster

        expected = caster.steady_straight_wheel_speed(voltage, plant.params)
    else:
        expected = analytic.steady_state_wheel_speed(voltage, plant.params)
    measured = 0.5 * (trace.wheel_r[-1] + trace.wheel_l[-1])
    return abs(measured - expected) / abs(expected)


@dataclass
class Report:
    """The suite's results."""

    model: str
    checks: list[Check]
    programs: list[ProgramResult]
    ramp: float = 0.0
    timestep: float = 0.001
    caster: str = "ball"

    @property
    def passed(self) -> bool:
        return all(c.passed for c in self.checks)

    def as_dict(self) -> dict[str, object]:
        return {
            "model": self.model,
            "passed": self.passed,
            "ramp_s": self.ramp,
            "timestep_s": self.timestep,
            "checks": [c.as_dict() for c in self.checks],
            **({} if self.caster == "ball" else {"caster": self.caster}),
        }

    def table(self) -> str:
        lines = [f"MuJoCo vs analytic ({self.model} model), 10 s open-loop voltage programs"
                 + (f", {self.caster} caster (analytic: with its rolling resistance)"
                    if self.caster != "ball" else "")
                 + (f" (ramped in over {self.ramp:.3g} s to keep traction)" if self.ramp else "")
                 + (f", MuJoCo step {1000 * self.timestep:g} ms" if self.timestep != 0.001
                    else ""),
                 "",
                 f"{'program':<12} {'pos [cm]':>9} {'head [deg]':>11} {'wheel [%]':>10} "
                 f"{'slip RMS [mm/s]':>16}"]
        for r in self.programs:
            lines.append(f"{r.program:<12} {100 * r.position_m:>9.4f} {r.heading_deg:>11.4f} "
                         f"{100 * r.wheel_speed_rel:>10.4f} {1000 * r.slip_rms_mps:>16.4f}")
        lines += ["", f"{'check':<44} {'measured':>12} {'bound':>10} {'margin':>8}  result"]
        for c in self.checks:
            margin = f"{c.margin:.3g}x" if math.isfinite(c.margin) else "-"
            lines.append(f"{c.name:<44} {c.value:>12.4g} {c.bound:>10.4g} {margin:>8}  "
                         f"{'pass' if c.passed else 'FAIL'}  [{c.unit}]")
        lines += ["", "margin = bound / measured (- : measured 0)", "",
                  "all checks pass" if self.passed else "SOME CHECKS FAIL", "",
                  self.summary()]
        return "\n".join(lines)

    def summary(self) -> str:
        """A paragraph on the whole suite, in the README's words (``validate --readme``
        writes it there): the largest difference of each kind and the smallest margin."""
        def worst(kind: str) -> Check:
            return max((c for c in self.checks if kind in c.name), key=lambda c: c.value)

        pos, head = worst("final position"), worst("final heading")
        wheel, slip = worst("wheel speed difference"), worst("side-slip")
        mass = next(c for c in self.checks if c.name.startswith("M_hat"))
        tight = min(self.checks, key=lambda c: c.margin)
        verdict = ("every check passes" if self.passed else
                   f"{sum(not c.passed for c in self.checks)} checks FAIL")
        where = lambda c: c.name.split(":")[0]  # noqa: E731  (the program of a check)
        near = min(self.programs, key=lambda r: r.position_m)
        straight = min(self.programs, key=lambda r: r.heading_deg)
        return (f"Against the {self.model} model {verdict}; the smallest margin (bound / "
                f"measured) is {tight.margin:.2g}x ({tight.name}: {_si(tight)} against "
                f"{_si(tight, tight.bound)}). The final positions differ by "
                f"{_si(pos, near.position_m)} ({near.program}) to {_si(pos)} ({where(pos)}), "
                f"the headings by {straight.heading_deg:.2g} deg ({straight.program}) to "
                f"{head.value:.2g} deg ({where(head)}); largest wheel-speed difference "
                f"{100 * wheel.value:.2g} % of the peak ({where(wheel)}), side slip "
                f"{_si(slip)} RMS ({where(slip)}), M_hat to {mass.value:.1g}.")


def _si(check: Check, value: float | None = None) -> str:
    """A check's value (or ``value``) in the unit a reader expects: mm, mm/s, or as is."""
    v = check.value if value is None else value
    if check.unit == "m":
        return f"{1000 * v:.3g} mm" if abs(v) < 0.1 else f"{v:.3g} m"
    if check.unit == "m/s":
        return f"{1000 * v:.3g} mm/s"
    if check.unit == "1":
        return f"{v:.3g}"
    return f"{v:.3g} {check.unit}"


def run_suite(params: RobotParams | None = None, model: Model = "precise",
              seed: int = 0, duration: float = 10.0, timestep: float | None = None) -> Report:
    """Run every program and check; ``model`` selects the analytic model compared against,
    ``timestep`` the MuJoCo physics step [s] (default: the model's, 1 ms)."""
    plant = Plant(params or RobotParams())
    if timestep is not None:
        plant.model.opt.timestep = timestep
    ramp = traction_ramp(plant.params)
    results = [compare_program(plant, prog, duration, model)
               for prog in standard_programs(seed, ramp, plant.params.supply_voltage)]
    checks: list[Check] = []
    for r in results:
        checks += [
            Check(f"{r.program}: final position difference", r.position_m, BOUND_POSITION_M, "m"),
            Check(f"{r.program}: final heading difference", r.heading_deg, BOUND_HEADING_DEG,
                  "deg"),
            Check(f"{r.program}: wheel speed difference / peak", r.wheel_speed_rel,
                  BOUND_WHEEL_SPEED_REL, "1"),
            Check(f"{r.program}: side-slip RMS (eq 3.5 at A)", r.slip_rms_mps,
                  BOUND_SLIP_RMS_MPS, "m/s"),
            Check(f"{r.program}: MuJoCo warnings", float(r.warnings), 0.0, "count"),
        ]
    checks.append(Check("M_hat (mj_fullM) vs analytic, rel. Frobenius",
                        mass_matrix_error(plant, model), BOUND_MASS_MATRIX_REL, "1"))
    checks.append(Check("steady wheel speed vs closed form (6 V)", steady_speed_error(plant),
                        BOUND_STEADY_SPEED_REL, "1"))
    return Report(model, checks, results, ramp, float(plant.model.opt.timestep),
                  plant.params.caster)


def write_plots(report: Report, out_dir: Path, supply: float | None = None) -> list[Path]:
    """One PNG per program: the two paths of A, the voltage program (with the supply limit
    ``supply`` [V], if given), their distance against time on a log axis with the position
    bound, and the wheel-speed difference relative to the peak (log, with its bound).

    MuJoCo and the analytic model agree to about a millimetre, so an overlay alone shows one
    line: the difference panels are what the figure is for.
    """
    from twmr_mj import plots

    out_dir.mkdir(parents=True, exist_ok=True)
    paths = []
    for r in report.programs:
        slug = r.program.replace("<", "_lt_").replace(">", "_gt_")
        paths.append(plots.save(program_figure(report, r, supply),
                                out_dir / f"validate_{report.model}_{slug}.png"))
    return paths


def program_figure(report: Report, r: ProgramResult, supply: float | None = None) -> Figure:
    """The figure of one program (:func:`write_plots`)."""
    from twmr_mj import plots

    mj, an = r.mujoco, r.analytic
    fig, ax = plots.subplots(2, 2, figsize=(12, 8.6), layout="constrained")
    a_xy, a_v, a_pos, a_w = ax[0, 0], ax[0, 1], ax[1, 0], ax[1, 1]
    a_xy.plot(an.x, an.y, "-", color="0.45", lw=3.0, alpha=0.55,
              label=f"analytic ({report.model} model)")
    a_xy.plot(mj.x, mj.y, "--", color="#c55a11", lw=1.3, label="MuJoCo")
    a_xy.plot(mj.x[0], mj.y[0], "o", color="k", mfc="white", ms=7, label="start")
    a_xy.plot(an.x[-1], an.y[-1], "s", color="0.45", ms=7, label="end (analytic)")
    a_xy.plot(mj.x[-1], mj.y[-1], "x", color="#c55a11", ms=8, mew=2, label="end (MuJoCo)")
    a_xy.set(xlabel="x [m]", ylabel="y [m]",
             title="path of A" + (" (the curves overlap: their difference is below)"
                                  if r.position_m < BOUND_POSITION_M else ""))
    a_xy.set_aspect("equal", adjustable="datalim")
    if r.volts.size:
        a_v.plot(mj.t, r.volts[:, 0], "-", color="#1f4e79", lw=1.6, label="V_R (right)")
        a_v.plot(mj.t, r.volts[:, 1], "--", color="#2e7d32", lw=1.4, label="V_L (left)")
    if supply is not None:
        for sign in (1, -1):
            a_v.axhline(sign * supply, color="k", lw=0.9, linestyle=(0, (6, 3)),
                        label="supply limit +-V" if sign == 1 else None)
    a_v.set(xlabel="t [s]", ylabel="armature voltage [V]",
            title="voltage program (the same on both plants)")
    dist = np.hypot(mj.x - an.x, mj.y - an.y)
    a_pos.semilogy(mj.t, np.maximum(dist, 1e-7), "-", color="#1f4e79", lw=1.4,
                   label="|p_MuJoCo - p_analytic|")
    a_pos.axhline(BOUND_POSITION_M, color="crimson", lw=1.2, linestyle=(0, (6, 3)),
                  label=f"bound {1000 * BOUND_POSITION_M:g} mm (on the final value)")
    a_pos.set(xlabel="t [s]", ylabel="position difference [m] (log)",
              title=f"position: final {1000 * r.position_m:.3g} mm; heading: final "
                    f"{r.heading_deg:.2g} deg")
    peak = max(float(np.abs(an.wheel_r).max()), float(np.abs(an.wheel_l).max()), 1e-12)
    for side, w_mj, w_an, style, color in (
            ("right", mj.wheel_r, an.wheel_r, "-", "#1f4e79"),
            ("left", mj.wheel_l, an.wheel_l, "--", "#2e7d32")):
        a_w.semilogy(mj.t, np.maximum(np.abs(w_mj - w_an) / peak, 1e-6), style,
                     color=color, lw=1.3, label=f"{side} wheel")
    a_w.axhline(BOUND_WHEEL_SPEED_REL, color="crimson", lw=1.2, linestyle=(0, (6, 3)),
                label=f"bound {100 * BOUND_WHEEL_SPEED_REL:g} % (on the largest value)")
    a_w.set(xlabel="t [s]", ylabel="|wheel speed difference| / peak [1] (log)",
            title=f"wheel speed: largest {100 * r.wheel_speed_rel:.2g} % of the peak "
                  f"{peak:.3g} rad/s")
    for a in ax.flat:
        a.grid(True, which="both", alpha=0.25)
    for a in (a_v, a_pos, a_w):
        a.legend(loc="lower right", fontsize=8, framealpha=0.9)
    a_xy.legend(loc="upper center", bbox_to_anchor=(0.5, -0.13), ncol=3, fontsize=8,
                frameon=False)
    fig.suptitle(f"MuJoCo against the analytic Lagrange plant ({report.model} model): "
                 f"program {r.program}, {r.description}\n10 s open loop, MuJoCo step "
                 f"{1000 * report.timestep:g} ms; side-slip RMS {1000 * r.slip_rms_mps:.3g}"
                 " mm/s", fontsize=10)
    return fig
