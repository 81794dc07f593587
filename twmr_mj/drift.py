"""Drift diagnostic (``twmr-mj validate --drift``): what the caster does to open-loop motion.

Four open-loop voltage programs on the MuJoCo robot, each measured against an oracle that does
not come from MuJoCo, for the frictionless ball and for the swivel caster (issue 19). The
ball's figures have bounds (``BALL_BOUNDS``, asserted in ``tests/test_drift.py``); the swivel
caster's are reported.

``straight``
    V_R = V_L = 6 V for 10 s from rest. Lateral drift of A from its starting heading line per
    metre travelled [mm/m] and heading change per metre [deg/m]. Oracle: 0 for both (the robot
    is mirror-symmetric about its x-z plane, and so are the programs). Again with the swivel
    caster starting turned 90 deg (``turned``): it swings round in the first centimetres and
    pushes the robot off its line, the drift at equal voltages users see; no oracle.
``circle``
    V_R = 6, V_L = 4 V for 80 s; from t = 30 s (steady: the yaw rate's time constant is
    (I + m d^2 + 2 I_w L^2/R^2) / (2 c L^2 / R^2) = 5.6 s) a least-squares circle (Kasa fit) through
    A's path. Radius against the kinematic one, rho_k = v / w = L (phi_R_dot + phi_L_dot) /
    (phi_R_dot - phi_L_dot) from the measured wheel speeds (eq 3.9-3.10: v = R (phi_R_dot +
    phi_L_dot) / 2, w = R (phi_R_dot - phi_L_dot) / (2 L); R cancels), and the drift per lap:
    the distance between the centres fitted to successive laps [mm].
``spin``
    V_R = -V_L = 6 V for 30 s (5.4 yaw time constants). "Spin in place" is not in place when
    the CoM is a distance d ahead of the axle: A creeps forward. The closed form, from the
    reduced dynamics (eq 3.32-3.34, ``twmr_mj.analytic.body_accelerations``)::

        (m + 2 I_w / R^2) v_dot - m d w^2 = (tau_R + tau_L) / R

    with the net wheel torques tau_i = N kt (V_i - kb N phi_i_dot) / Ra - N^2 b_m phi_i_dot.
    With V_R + V_L = 0 the voltages cancel in the sum: tau_R + tau_L = -c (phi_R_dot +
    phi_L_dot) = -2 c v / R, c = N^2 (kt kb / Ra + b_m) [N m s/rad]. At steady state
    (v_dot = 0)::

        m d w^2 = 2 c v / R^2    =>    v_creep = m d w^2 R^2 / (2 c)

    (the wheels must push A forward so the CoM, on a circle of radius d about A, gets its
    centripetal force m d w^2; the motors' back-EMF and b_m resist it like a viscous drag).
    A then runs on a circle of radius v_creep / w. Measured: A's forward speed v and the yaw
    rate w over the last 2 s; the figure is v against v_creep(w). MuJoCo's ball robot is 0.5 %
    under it: its soft friction lets A slip sideways at v_y ~ -1 mm/s under the spin's lateral
    load, and the CoM's centripetal balance becomes m w (w d + v_y), 0.7 % less (bound 1 %).
    With a swivel caster the caster's drag enters the same balance
    (``twmr_mj.caster.spin_creep``, its oracle); what that leaves out (the caster's own 0.1 kg
    on its circle needs a lateral contact force, ~0.15 N, whose backward part slows the creep;
    the load shift of the spin's centrifugal pitch) is the rest of the difference.
``reversal``
    V = (12, 11.5) V for 3 s, then (-12, -11.5) V for 3 s: a reversal on a nearly straight
    line (9.4 m radius; a caster exactly aligned and pushed straight back balances, an unstable
    equilibrium a real robot never sits on). Peak lateral force of the caster's contact on the
    robot, in the floor plane across the heading, after the reversal [N] (oracle for the
    ball: 0, it is frictionless), and the heading kick: the largest difference over the 3 s
    after the reversal between MuJoCo's heading change and the analytic plant's (the precise
    model, with the caster's rolling resistance for the swivel: ``twmr_mj.caster``) [deg].
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import mujoco
import numpy as np
from numpy.typing import NDArray

from twmr_mj.params import RobotParams
from twmr_mj.plant import Plant

# Bounds of the ball caster's figures (the ball adds no force in the plane: each is the
# numerical floor of MuJoCo's contact model, measured 10-100x below these).
BALL_BOUNDS: dict[str, float] = {
    "straight_lateral_mm_per_m": 0.1,
    "straight_heading_deg_per_m": 0.01,
    "turned_lateral_mm_per_m": 0.1,
    "turned_heading_deg_per_m": 0.01,
    "circle_radius_rel": 0.002,
    "circle_drift_mm_per_lap": 1.0,
    "spin_creep_rel": 0.01,
    "reversal_lateral_force_n": 1e-9,
    "reversal_heading_kick_deg": 0.05,
}

FIGURES: tuple[tuple[str, str, str], ...] = (
    ("straight_lateral_mm_per_m", "straight: lateral drift per metre", "mm/m"),
    ("straight_heading_deg_per_m", "straight: heading change per metre", "deg/m"),
    ("turned_lateral_mm_per_m", "caster turned 90 deg: lateral drift per metre", "mm/m"),
    ("turned_heading_deg_per_m", "caster turned 90 deg: heading change per metre", "deg/m"),
    ("circle_radius_m", "circle: radius (fit to A's path)", "m"),
    ("circle_kinematic_radius_m", "circle: kinematic radius L(wR+wL)/(wR-wL)", "m"),
    ("circle_radius_rel", "circle: |radius - kinematic| / kinematic", "1"),
    ("circle_drift_mm_per_lap", "circle: centre drift per lap", "mm"),
    ("spin_creep_mps", "spin: creep of A (forward speed)", "m/s"),
    ("spin_creep_closed_form_mps", "spin: closed form m d w^2 R^2/(2c) (+ caster)", "m/s"),
    ("spin_creep_rel", "spin: |creep - closed form| / closed form", "1"),
    ("reversal_lateral_force_n", "reversal: peak caster lateral force", "N"),
    ("reversal_heading_kick_deg", "reversal: heading kick vs analytic", "deg"),
)

G = 9.81


@dataclass(frozen=True)
class DriftResult:
    """One caster's figures (keys of ``FIGURES``) and the MuJoCo warnings counted."""

    caster: str
    figures: dict[str, float]
    warnings: int

    def failures(self) -> list[str]:
        """The ball's figures over their bounds (none asserted for the swivel)."""
        if self.caster != "ball":
            return []
        bad = [k for k, b in BALL_BOUNDS.items() if not self.figures[k] <= b]
        return bad + (["warnings"] if self.warnings else [])


def _run(plant: Plant, segments: list[tuple[float, float, float]],
         sample_every: int = 10, swivel_angle: float = 0.0) -> NDArray[np.float64]:
    """Drive (duration [s], V_R, V_L) segments from rest; rows t, x, y, theta (unwrapped),
    wheel_R, wheel_L, v, w sampled every ``sample_every`` steps. ``swivel_angle`` [rad]: a
    swivel caster's start (0: trailing forward; ignored for the ball)."""
    plant.reset()
    if plant.params.swivel and swivel_angle:
        m = plant.model
        plant.data.qpos[m.jnt_qposadr[m.joint("caster_swivel").id]] = swivel_angle
        mujoco.mj_forward(m, plant.data)
    dt = plant.model.opt.timestep
    rows = []
    t = 0.0
    for duration, vr, vl in segments:
        plant.set_voltage(vr, vl)
        for _ in range(round(duration / (dt * sample_every))):
            plant.step(sample_every)
            t += dt * sample_every
            x, y, th = plant.pose()
            wr, wl = plant.wheel_speeds()
            v, w = plant.body_velocity()
            rows.append((t, x, y, th, wr, wl, v, w))
    plant.check()
    a = np.array(rows)
    a[:, 3] = np.unwrap(a[:, 3])
    return a


def fit_circle(x: NDArray[np.float64], y: NDArray[np.float64]) -> tuple[float, float, float]:
    """Least-squares circle (Kasa): x^2 + y^2 + D x + E y + F = 0 -> centre, radius [m]."""
    a = np.column_stack([x, y, np.ones_like(x)])
    b = -(x * x + y * y)
    (dd, ee, ff), *_ = np.linalg.lstsq(a, b, rcond=None)
    cx, cy = -dd / 2, -ee / 2
    return float(cx), float(cy), float(math.sqrt(cx * cx + cy * cy - ff))


def straight(plant: Plant, voltage: float = 6.0, duration: float = 10.0,
             swivel_angle: float = 0.0, key: str = "straight") -> dict[str, float]:
    """Equal voltages [V] from rest: the largest lateral offset of A from its start line and
    the largest heading change, each per metre travelled (module docstring, ``straight``)."""
    a = _run(plant, [(duration, voltage, voltage)], swivel_angle=swivel_angle)
    x, y, th = a[:, 1], a[:, 2], a[:, 3]
    dist = float(np.sum(np.hypot(np.diff(x), np.diff(y))))
    return {f"{key}_lateral_mm_per_m": 1000 * float(np.abs(y).max()) / dist,
            f"{key}_heading_deg_per_m": math.degrees(float(np.abs(th).max())) / dist}


def straight_turned(plant: Plant) -> dict[str, float]:
    """``straight`` with a swivel caster starting turned 90 deg (as a turn or a spin leaves
    it): the drift a real robot shows at equal voltages. The ball: ``straight`` again."""
    return straight(plant, swivel_angle=math.pi / 2, key="turned")


def circle(plant: Plant, v_right: float = 6.0, v_left: float = 4.0, duration: float = 80.0,
           settle: float = 30.0) -> dict[str, float]:
    """Constant voltages [V]: the circle fitted to A's path after ``settle`` [s] against the
    kinematic radius from the mean wheel speeds, and the centre's drift per whole lap."""
    a = _run(plant, [(duration, v_right, v_left)])
    s = a[a[:, 0] >= settle]
    _, _, radius = fit_circle(s[:, 1], s[:, 2])
    wr, wl = float(s[:, 4].mean()), float(s[:, 5].mean())
    kin = plant.params.L * (wr + wl) / (wr - wl)
    lap = np.floor((s[:, 3] - s[0, 3]) / (2 * math.pi))
    centres = [fit_circle(s[lap == k, 1], s[lap == k, 2])[:2] for k in np.unique(lap)
               if np.count_nonzero(lap == k) > 10 and k < lap.max()]  # whole laps only
    steps = [math.dist(c0, c1) for c0, c1 in itertools.pairwise(centres)]
    return {"circle_radius_m": radius, "circle_kinematic_radius_m": kin,
            "circle_radius_rel": abs(radius - kin) / kin,
            "circle_drift_mm_per_lap": 1000 * float(np.mean(steps)) if steps else math.nan}


def spin_creep_closed_form(w: float, p: RobotParams) -> float:
    """A's steady forward creep speed when spinning at yaw rate w with V_R + V_L = 0 and no
    caster force: v = m d w^2 R^2 / (2 c), c = N^2 (kt kb / Ra + b_m) [m/s] (module
    docstring)."""
    c = p.gear_ratio**2 * (p.kt * p.kb / p.Ra + p.b_m)
    return p.m * p.d * w * w * p.R**2 / (2 * c)


def spin(plant: Plant, voltage: float = 6.0, duration: float = 30.0) -> dict[str, float]:
    """V_R = -V_L = ``voltage``: A's forward creep over the last 2 s against the closed form
    at the measured yaw rate (``twmr_mj.caster.spin_creep``: with the swivel's drag)."""
    from twmr_mj import caster

    a = _run(plant, [(duration, voltage, -voltage)])
    tail = a[a[:, 0] >= duration - 2.0]
    v, w = float(tail[:, 6].mean()), float(tail[:, 7].mean())
    closed = caster.spin_creep(w, plant.params)
    return {"spin_creep_mps": v, "spin_creep_closed_form_mps": closed,
            "spin_creep_rel": abs(v - closed) / abs(closed)}


def caster_lateral_force(plant: Plant) -> float:
    """The caster contact's force on the robot in the floor plane, perpendicular to the
    heading [N] (0 without contact; the chassis's micro-radian roll kept out)."""
    m, d = plant.model, plant.data
    name = "caster_wheel" if plant.params.swivel else "caster"
    gid = m.geom(name).id
    th = plant.pose()[2]
    y_axis = np.array([-math.sin(th), math.cos(th), 0.0])
    total = 0.0
    f = np.zeros(6)
    for i in range(d.ncon):
        con = d.contact[i]
        if gid in (con.geom[0], con.geom[1]):
            mujoco.mj_contactForce(m, d, i, f)
            world = con.frame.reshape(3, 3).T @ f[:3]
            total += float(world @ y_axis) * (1.0 if con.geom[1] == gid else -1.0)
    return total


def reversal(plant: Plant, voltage: float = 12.0, ratio: float = 11.5 / 12.0,
             half: float = 3.0) -> dict[str, float]:
    """(V, ratio V) for ``half`` [s], then reversed: the caster's peak lateral force after the
    reversal and the heading kick against the analytic plant (module docstring)."""
    from twmr_mj import validation

    def program(t: float) -> tuple[float, float]:
        s = 1.0 if t < half else -1.0
        return s * voltage, s * voltage * ratio

    plant.reset()
    dt = plant.model.opt.timestep
    n = round(2 * half / dt)
    peak = 0.0
    times, headings = [], []
    for k in range(n):
        plant.set_voltage(*program(k * dt))
        plant.step()
        if (k + 1) * dt > half:
            peak = max(peak, abs(caster_lateral_force(plant)))
        if (k + 1) % 10 == 0:
            times.append((k + 1) * dt)
            headings.append(plant.pose()[2])
    plant.check()
    t = np.array(times)
    th = np.unwrap(np.array(headings))
    prog = validation.Program("reversal", program, breaks=(half,))
    an = validation.run_analytic(plant.params, prog, 2 * half, dt, t)
    after = t >= half
    i0 = int(np.argmax(after))
    kick = (th[after] - th[i0]) - (an.theta[after] - an.theta[i0])
    return {"reversal_lateral_force_n": peak,
            "reversal_heading_kick_deg": math.degrees(float(np.abs(kick).max()))}


def run_drift(params: RobotParams | None = None,
              casters: tuple[str, ...] = ("ball", "swivel")) -> list[DriftResult]:
    """The four programs for each caster, on ``params`` (default the thesis's robot) with its
    ``caster`` set in turn."""
    base = params or RobotParams()
    out = []
    for kind in casters:
        plant = Plant(base.with_(caster=kind))
        figures: dict[str, float] = {}
        warnings = 0
        for fn in (straight, straight_turned, circle, spin, reversal):
            figures.update(fn(plant))
            warnings += plant.warning_count()
        out.append(DriftResult(kind, figures, warnings))
    return out


def table(results: list[DriftResult]) -> str:
    """The figures side by side, with the ball's bounds."""
    head = f"{'figure':<46} {'unit':>6}" + "".join(f" {r.caster:>12}" for r in results)
    lines = ["drift diagnostic: open-loop programs on MuJoCo, per caster (twmr_mj.drift)", "",
             head + f" {'ball bound':>11}"]
    for key, label, unit in FIGURES:
        row = f"{label:<46} {unit:>6}" + "".join(f" {r.figures[key]:>12.4g}" for r in results)
        bound = BALL_BOUNDS.get(key)
        lines.append(row + (f" {bound:>11.3g}" if bound is not None else ""))
    lines.append(f"{'MuJoCo warnings':<46} {'count':>6}" + "".join(f" {r.warnings:>12d}"
                                                                     for r in results))
    bad = [f for r in results for f in r.failures()]
    lines += ["", "ball within its bounds" if not bad else f"BALL OUT OF BOUNDS: {', '.join(bad)}",
              "swivel: reported, no bounds (its drift is the caster's physics, not an error)"]
    return "\n".join(lines)
