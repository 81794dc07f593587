"""Unfamiliar ground (issue 16, twmr_mj.ground): each variant against a closed form, and the
controllers' model untouched.

Oracles: the contact force's tangential / normal ratio against mu (a slipping wheel sits on
the friction cone), the rolling robot's acceleration on a slope against m g sin(theta) /
m_eff, the wheel centre's path over a step edge against the circle of radius R about the
edge, total mass and CoM against the mass-weighted mean, and the open-loop curvature of a
worn wheel against the unicycle kinematics with two radii.
"""

from __future__ import annotations

import contextlib
import io
import math
import warnings
from pathlib import Path

import mujoco
import numpy as np
import pytest

from twmr_mj import cli, ground, loop, scenario
from twmr_mj.ground import Bump, Ground, Patch, Payload, Ramp, WornWheel
from twmr_mj.params import RobotParams
from twmr_mj.plant import Plant, build_model

P = RobotParams()


def _contact_pairs(m: mujoco.MjModel, d: mujoco.MjData) -> set[tuple[str, str]]:
    return {tuple(sorted((m.geom(c.geom1).name, m.geom(c.geom2).name)))  # type: ignore[misc]
            for c in d.contact[:d.ncon]}


# ---- the patch -------------------------------------------------------------------------------
def _spin_on_patch(mu: float | None, volts: float = 8.0, t: float = 0.3
                   ) -> tuple[Plant, list[tuple[float, float]]]:
    """The robot on a 4 x 4 m patch (or the bare floor: mu None) under 8 V (24 V lifts the
    caster: 4.2 N m of reaction against m g d = 4.9); the (tangential, normal) force of each
    wheel contact at the end."""
    g = None if mu is None else Ground(patch=Patch(0.0, 0.0, 4.0, 4.0, mu))
    plant = Plant(P, ground=g)
    plant.reset()
    if mu is not None:  # on the patch's top, not 0.1 mm into it
        plant.data.qpos[2] += ground.PATCH_FILM
    plant.set_voltage(volts, volts)
    plant.step(round(t / plant.model.opt.timestep))
    m, d = plant.model, plant.data
    out = []
    f = np.zeros(6)
    for i, c in enumerate(d.contact[:d.ncon]):
        names = {m.geom(c.geom1).name, m.geom(c.geom2).name}
        if names & {"wheel_right", "wheel_left"}:
            mujoco.mj_contactForce(m, d, i, f)
            out.append((math.hypot(f[1], f[2]), f[0]))
    return plant, out


def test_patch_contact_takes_the_patch_friction() -> None:
    plant, _ = _spin_on_patch(0.1, t=0.01)
    m, d = plant.model, plant.data
    pairs = _contact_pairs(m, d)
    assert ("ground_patch", "wheel_right") in pairs and ("ground_patch", "wheel_left") in pairs
    assert not any("floor" in p and ("wheel_right" in p or "wheel_left" in p) for p in pairs)
    for c in d.contact[:d.ncon]:
        if "ground_patch" in (m.geom(c.geom1).name, m.geom(c.geom2).name):
            assert c.friction[0] == pytest.approx(0.1)
    # the caster never touches the patch (a priority-2 patch would give it friction)
    assert not any("caster" in p and "ground_patch" in p for p in pairs)


def test_traction_saturates_at_mu_n_on_the_patch() -> None:
    """8 V on mu = 0.1 (0.7 N m per wheel at stall, the patch holds 0.29): the wheels spin
    faster than the robot moves and each contact force lies on the cone |f_t| = mu f_n; on
    the floor (mu = 1) it stays inside."""
    plant, forces = _spin_on_patch(0.1)
    v, _ = plant.body_velocity()
    wr, wl = plant.wheel_speeds()
    assert wr * P.R > 1.5 * v and wl * P.R > 1.5 * v  # slipping
    assert len(forces) == 2
    for ft, fn in forces:
        assert fn > 30.0  # the wheel load, about m g (1 - d / caster_x) / 2 = 39 N
        assert ft / fn == pytest.approx(0.1, rel=0.01)
    plant, forces = _spin_on_patch(None)
    v, _ = plant.body_velocity()
    wr, _ = plant.wheel_speeds()
    assert wr * P.R == pytest.approx(v, rel=0.01)  # rolling
    assert all(ft / fn < 0.5 for ft, fn in forces)


# ---- the ramp --------------------------------------------------------------------------------
SLOPE = 10.0  # deg


def _on_slope(motors: bool) -> Plant:
    """The robot halfway up a long 10 deg slope, facing uphill (+x), level on it, at rest."""
    r = Ramp(x=0.0, y=0.0, yaw=0.0, angle=SLOPE, height=0.6, top_length=0.5, width=2.0)
    plant = Plant(P, ground=Ground(ramp=r))
    if not motors:
        plant.disable_motors()
    th = math.radians(SLOPE)
    foot = -(r.top_length / 2 + r.run)
    x = foot + r.run / 2  # halfway up, the caster (0.25 m ahead) still on the slope
    plant.reset(x=x)
    q = plant.data.qpos
    q[2] = (x - foot) * math.tan(th) + P.R / math.cos(th)
    q[3:7] = (math.cos(-th / 2), 0.0, math.sin(-th / 2), 0.0)  # nose up by theta
    mujoco.mj_forward(plant.model, plant.data)
    return plant


def _slope_acceleration(plant: Plant, t0: float = 0.05, t1: float = 0.25) -> float:
    """Least-squares slope of the speed along the incline over [t0, t1] [m/s^2]."""
    dt = plant.model.opt.timestep
    th = math.radians(SLOPE)
    ts, vs = [], []
    for k in range(round(t1 / dt)):
        plant.step()
        if (k + 1) * dt >= t0:
            xd, _, _ = plant.world_velocity()
            ts.append(plant.time)
            vs.append(xd / math.cos(th) if abs(th) < 1.5 else xd)
    return float(np.polyfit(ts, vs, 1)[0])


def test_rolling_down_the_slope_is_m_g_sin_theta_over_the_rolling_mass() -> None:
    """Motors off: m_eff a = -m g sin(theta), m_eff = m + 2 (I_w + N^2 J_m) / R^2."""
    a = _slope_acceleration(_on_slope(motors=False))
    m_eff = P.m + 2 * P.wheel_inertia_effective / P.R**2
    expect = -P.m * 9.81 * math.sin(math.radians(SLOPE)) / m_eff
    assert a == pytest.approx(expect, rel=0.02)


def test_the_holding_voltage_keeps_the_robot_still_on_the_slope() -> None:
    """V = Ra tau / (N kt) with tau = m g sin(theta) R / 2 per wheel: the robot stays."""
    plant = _on_slope(motors=True)
    tau = P.m * 9.81 * math.sin(math.radians(SLOPE)) * P.R / 2
    volts = P.Ra * tau / (P.gear_ratio * P.kt)
    plant.set_voltage(volts, volts)
    a = _slope_acceleration(plant)
    assert abs(a) < 0.02 * 9.81 * math.sin(math.radians(SLOPE))
    # half the voltage: it rolls back at about half the free acceleration
    plant = _on_slope(motors=True)
    plant.set_voltage(volts / 2, volts / 2)
    assert _slope_acceleration(plant, 0.02, 0.06) < -0.3


def test_the_ramp_top_is_at_its_height() -> None:
    r = Ramp(x=0.0, y=0.0, yaw=0.7, angle=8.0, height=0.04, top_length=1.0, width=2.0)
    plant = Plant(P, ground=Ground(ramp=r))
    plant.reset()
    plant.data.qpos[2] = P.R + r.height + 1e-3
    plant.step(500)
    assert plant.data.qpos[2] == pytest.approx(P.R + r.height, abs=5e-5)
    assert ("ground_ramp", "wheel_right") in _contact_pairs(plant.model, plant.data)


# ---- the bump --------------------------------------------------------------------------------
def test_the_wheel_centre_climbs_the_edge_on_a_circle_of_radius_r() -> None:
    """Driven slowly (0.1 m/s, a wheel-speed loop) at a 1 cm threshold across both wheels:
    A's height is max(R, h + sqrt(R^2 - (x_e - x)^2)) while it climbs the edge x_e."""
    h, x_edge = 0.01, 0.3
    bump = Bump(x=x_edge + 0.1, y=0.0, yaw=0.0, height=h, length=0.2, width=1.5)
    plant = Plant(P, ground=Ground(bump=bump))
    plant.reset()
    dt = plant.model.opt.timestep
    w_ref = 0.1 / P.R
    errs, zmax = [], 0.0
    for _ in range(round(4.0 / dt)):
        wr, wl = plant.wheel_speeds()
        vr = P.kb * P.gear_ratio * w_ref + 20.0 * (w_ref - wr)
        vl = P.kb * P.gear_ratio * w_ref + 20.0 * (w_ref - wl)
        plant.set_voltage(vr, vl)
        plant.step()
        x, z = plant.data.qpos[0], plant.data.qpos[2]
        zmax = max(zmax, z)
        if x_edge - P.R < x < x_edge - 1e-3:
            expect = max(P.R, h + math.sqrt(P.R**2 - (x_edge - x) ** 2))
            errs.append(z - expect)
    plant.check()
    assert len(errs) > 100
    assert max(abs(e) for e in errs) < 3e-4  # the soft contact's sink and the climb's lag
    assert zmax == pytest.approx(P.R + h, abs=3e-4)  # on top


# ---- the payload -----------------------------------------------------------------------------
def test_payload_total_mass_and_com() -> None:
    pl = Payload(mass=3.0, x=0.15, y=0.05, z=0.08)
    nominal, loaded = Plant(P), Plant(P, ground=Ground(payload=pl))
    com = []
    for plant in (nominal, loaded):
        plant.reset()
        cid = plant.chassis_id
        com.append((float(plant.model.body_subtreemass[cid]), plant.data.subtree_com[cid].copy()))
    (m0, c0), (m1, c1) = com
    assert m0 == pytest.approx(P.m)
    assert m1 == pytest.approx(P.m + pl.mass)
    a = np.array([0.0, 0.0, P.R])  # A in the world at reset
    expect = (m0 * c0 + pl.mass * (a + np.array([pl.x, pl.y, pl.z]))) / (m0 + pl.mass)
    np.testing.assert_allclose(c1, expect, atol=1e-12)
    assert c0[0] == pytest.approx(P.d)  # the nominal CoM at d ahead of A


# ---- the worn wheel --------------------------------------------------------------------------
@pytest.mark.parametrize("side", ["right", "left"])
def test_worn_wheel_curvature_of_equal_voltages(side: str) -> None:
    """Equal voltages (straight on the nominal robot), steady state: kappa = w / v equals the
    kinematics of two radii (R_R phi_R - R_L phi_L) / (L (R_R phi_R + R_L phi_L)).

    The wheel speeds are not equal: the CoM d ahead of the axle needs the centripetal force
    m v^2 kappa from the wheels' side forces at the axle, whose moment about the CoM the
    wheels' drive forces F_i = tau_i / R_i balance, L (F_R - F_L) = d m v^2 kappa, with the
    motor's tau_i = N kt (V - kb N phi_i) / Ra - N^2 b_m phi_i. So |kappa| is below the
    equal-speed (R_R - R_L) / (L (R_R + R_L)) (measured: 0.0378 against 0.0505 1/m at 2 %)."""
    g = Ground(worn_wheel=WornWheel(side=side, percent=2.0))
    rr, rl = g.wheel_radii(P.R)
    plant = Plant(P, ground=g)
    plant.reset()
    volts = 6.0
    plant.set_voltage(volts, volts)
    plant.step(60000)  # the yaw settles over ~10 s (I = 5 kg m^2 against the motors)
    v, w = plant.body_velocity()
    pr, pl = plant.wheel_speeds()
    kappa = w / v
    kappa_kin = (rr * pr - rl * pl) / (P.L * (rr * pr + rl * pl))
    assert kappa == pytest.approx(kappa_kin, rel=2e-3)
    equal_speed = (rr - rl) / (P.L * (rr + rl))
    assert 0.5 * abs(equal_speed) < abs(kappa) < abs(equal_speed)
    assert (w < 0) == (side == "right")  # a smaller right wheel turns the robot right
    n = P.gear_ratio
    tau = [n * P.kt * (volts - P.kb * n * phi) / P.Ra - n**2 * P.b_m * phi for phi in (pr, pl)]
    moment = P.L * (tau[0] / rr - tau[1] / rl)
    assert moment == pytest.approx(P.d * P.m * v**2 * kappa, rel=0.05)


# ---- scenario, controllers, engines ----------------------------------------------------------
GROUND_TOML = """
name = "g"
trajectory = "circle"
duration = 0.2
[ground.patch]
x = -1.0
mu = 0.05
[ground.payload]
mass = 1.0
[ground.worn_wheel]
side = "left"
"""


def _write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "g.toml"
    path.write_text(text)
    return path


def test_scenario_ground_table_defaults_and_round_trip(tmp_path: Path) -> None:
    sc = scenario.load(str(_write(tmp_path, GROUND_TOML)))
    assert sc.ground == Ground(patch=Patch(x=-1.0, mu=0.05), payload=Payload(mass=1.0),
                               worn_wheel=WornWheel(side="left"))
    again = scenario.from_dict(scenario._merge(scenario.DEFAULTS, sc.as_dict()))
    assert again.ground == sc.ground
    plain = scenario.load(str(_write(tmp_path, "trajectory = 'circle'\n")))
    assert plain.ground is None and "ground" not in plain.as_dict()


def test_ground_changes_the_plant_never_the_controllers_model(tmp_path: Path) -> None:
    sc = scenario.load(str(_write(tmp_path, GROUND_TOML)))
    flat = scenario.load(str(_write(tmp_path, GROUND_TOML.split("[ground.patch]")[0])))
    p, p0 = loop.build(sc), loop.build(flat)
    assert p.nominal == p0.nominal == RobotParams()
    assert sc.nominal_params() == flat.nominal_params()
    assert sc.plant_params() == flat.plant_params()
    m, m0 = p.plant.model, p0.plant.model  # type: ignore[attr-defined]
    assert m.ngeom == m0.ngeom + 2 and m.nbody == m0.nbody + 1  # the patch, the payload
    r = loop.run(sc)
    assert r.status == "completed" or r.metrics["duration"] > 0


def test_ground_runs_only_on_the_mujoco_plant(tmp_path: Path) -> None:
    sc = scenario.load(str(_write(tmp_path, GROUND_TOML)))
    with pytest.raises(ValueError, match=r"\[ground\] needs physics = mujoco"):
        loop.build(sc, physics="analytic")


def test_the_batch_engine_runs_ground_bit_for_bit() -> None:
    """Every ground scenario (8 s: past the feature at ~4-6 s) in one run_batch call with the
    flat circle and square: run_batch groups them by [ground] (one Batch each: a different
    model structure) and each run equals the scalar loop's bit for bit."""
    import json

    from twmr_mj.lockstep import run_batch
    from twmr_mj.tuning import batch

    names = ["circle", "square", *(f"ground_{k}" for k in
                                   ("slip", "ramp", "bump", "payload", "worn_wheel"))]
    scs = [scenario.load(n, [f"controller={c}", "duration=8.0"])
           for n in names for c in ("bsmc", "pi")]
    # a drawn plant on the patch: its per-simulation fields (the wheel geoms' radius, indexed
    # after the patch geom) come from the model with the ground
    scs.append(scenario.load("ground_slip", ["duration=8.0", "plant_change.R=0.076"]))
    res = run_batch(scs, nsim=64)
    for sc, r in zip(scs, res, strict=True):
        ref = loop.run(sc, raise_on_stop=False)
        assert json.dumps(r.metrics) == json.dumps(ref.metrics), (sc.name, sc.controller)
        assert r.counts == ref.counts, sc.name
    by = {(sc.name, sc.controller): r.metrics["ss_max"] for sc, r in zip(scs, res, strict=True)}
    assert by[("ground_slip", "bsmc")] > 10 * by[("circle", "bsmc")]  # not the flat model
    task = batch.RunTask(scenario=scs[4].as_dict(), tag="g")
    assert batch._builtin_controller(task)  # the batch path of tuning.batch takes it
    with batch.open_executor(1, None) as ex:
        out = batch._map_outcomes(ex, [task], engine="batch")
    assert json.dumps(out[0].metrics) == json.dumps(batch.run_task(task).metrics)


# ---- bad input -------------------------------------------------------------------------------
def _cli(path: Path) -> tuple[int, str]:
    err, out = io.StringIO(), io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out):
        code = cli.main(["scenario", str(path), "--duration", "0.01"])
    assert code == 0 or out.getvalue() == ""
    return code, err.getvalue()


@pytest.mark.parametrize(("table", "key"), [
    ("[ground.bump]\nheight = -0.01\n", "ground.bump.height"),
    ("[ground.ramp]\nheight = 0\n", "ground.ramp.height"),
    ("[ground.ramp]\nangle = 90\n", "ground.ramp.angle"),
    ("[ground.patch]\ncolour = 1\n", "ground.patch.colour"),
    ("[ground.puddle]\nmu = 0.1\n", "ground.puddle"),
    ("[ground.worn_wheel]\nside = \"front\"\n", "ground.worn_wheel.side"),
    ("[ground.worn_wheel]\npercent = 60\n", "ground.worn_wheel.percent"),
    ("[ground.patch]\nmu = -0.1\n", "ground.patch.mu"),
])
def test_bad_ground_is_one_line_exit_2(tmp_path: Path, table: str, key: str) -> None:
    path = _write(tmp_path, "trajectory = 'circle'\n" + table)
    code, err = _cli(path)
    assert code == 2, err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert str(path) in err and key in err


def test_patch_outside_a_finite_floor_is_refused(tmp_path: Path,
                                                 monkeypatch: pytest.MonkeyPatch) -> None:
    scene = tmp_path / "scene.xml"
    scene.write_text('<mujoco><worldbody><geom name="floor" type="plane" size="3 2 0.05"/>'
                     '</worldbody></mujoco>')
    assert ground.floor_half_extent(scene) == (3.0, 2.0)
    inside = Ground(patch=Patch(x=2.0, y=1.0, length=2.0, width=2.0))
    ground.check_inside(inside, (3.0, 2.0), "f")
    with pytest.raises(ground.GroundError, match=r"'ground.patch'.*outside the floor"):
        ground.check_inside(Ground(patch=Patch(x=2.5, length=2.0)), (3.0, 2.0), "f")
    with pytest.raises(ground.GroundError, match=r"'ground\.ramp'"):  # rotated corners count
        ground.check_inside(Ground(ramp=Ramp(y=1.5, yaw=math.pi / 2, width=0.2)),
                            (3.0, 2.0), "f")
    ground.check_inside(Ground(patch=Patch(x=1e6)), None, "f")  # an infinite plane
    from twmr_mj.paths import models_dir
    assert ground.floor_half_extent(models_dir() / "twmr" / "scene.xml") is None
    # through the CLI, with the scene's floor made finite
    monkeypatch.setattr(ground, "floor_half_extent", lambda _scene: (3.0, 2.0))
    path = _write(tmp_path, "trajectory = 'circle'\n[ground.patch]\nx = 2.5\nlength = 2\n")
    code, err = _cli(path)
    assert code == 2 and len(err.strip().splitlines()) == 1
    assert str(path) in err and "ground.patch" in err and "outside the floor" in err


def test_in_the_arena_the_ground_must_lie_inside_its_walls(tmp_path: Path) -> None:
    """The arena (issue 16a) has an infinite floor plane: the bound is its four walls' inner
    faces, x in [-4, 34], y in [-4, 10] (models/twmr/arena.xml)."""
    from twmr_mj.paths import models_dir

    assert ground.floor_bounds(models_dir() / "twmr" / "arena.xml") == pytest.approx(
        (-4.0, 34.0, -4.0, 10.0))
    assert ground.floor_bounds(models_dir() / "twmr" / "scene.xml") is None
    patch = "[ground.patch]\nlength = 1\nwidth = 1\nmu = 0.1\n"
    for x, y, ok in ((33.4, 9.4, True), (33.6, 0.0, False), (0.0, -3.6, False),
                     (-3.4, 9.4, True)):
        path = _write(tmp_path, f"trajectory = 'circle'\nscene = 'arena'\nestimator = 'fused'\n"
                                f"{patch}x = {x}\ny = {y}\n")
        code, err = _cli(path)
        if ok:
            assert "outside the floor" not in err, err
        else:
            assert code == 2 and len(err.strip().splitlines()) == 1, err
            assert "ground.patch" in err and "outside the floor" in err


def test_a_slope_beyond_the_stall_torque_is_warned_with_the_numbers(tmp_path: Path) -> None:
    """asin(2 N kt V / (Ra m g R)) = asin(2 * 2.1 / (10 * 9.81 * 0.075)) = 34.8 deg."""
    expect = math.degrees(math.asin(2 * P.stall_torque / (P.m * 9.81 * P.R)))
    assert ground.max_slope_deg(P, P.m) == pytest.approx(expect)
    assert expect == pytest.approx(34.8, abs=0.05)
    steep = _write(tmp_path, "trajectory = 'circle'\n[ground.ramp]\nangle = 36\n")
    with pytest.warns(scenario.ScenarioWarning, match=r"2\.1 N m.*cannot climb.*34\.8 deg"):
        sc = scenario.load(str(steep))
    assert sc.ground is not None and sc.ground.ramp is not None  # run anyway
    ok = _write(tmp_path, "trajectory = 'circle'\n[ground.ramp]\nangle = 34\n")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        scenario.load(str(ok))
    # a payload adds to the mass to hold: 30 deg holds 10 kg, not 13 kg
    loaded = _write(tmp_path, "trajectory = 'circle'\n[ground.ramp]\nangle = 30\n"
                              "[ground.payload]\nmass = 3\n")
    with pytest.warns(scenario.ScenarioWarning, match="m = 13 kg"):
        scenario.load(str(loaded))
    code, err = _cli(steep)
    assert code == 0, err
    assert "cannot climb" in err


def test_build_model_caches_per_ground() -> None:
    g = Ground(bump=Bump())
    assert build_model(P, ground=g).ngeom == build_model(P).ngeom + 1


def test_ground_experiments_are_in_the_study_when_named() -> None:
    from twmr_mj import reproduce
    from twmr_mj.study import core
    from twmr_mj.study import experiments as exps

    default = core.StudyConfig(n_offsets=2, n_seeds=2).validate().experiments
    assert not set(default) & exps.OPT_IN  # neither the default study nor reproduce
    assert not set(reproduce.experiments()) & exps.OPT_IN
    assert set(exps.available(opt_in=True)) >= exps.OPT_IN == {
        f"ground_{k}" for k in ("slip", "ramp", "bump", "payload", "worn_wheel")}
    plan = core.plan_study(core.StudyConfig(experiments=("ground_bump",), n_offsets=2,
                                            n_seeds=2, quick=True, pareto=False,
                                            discretisation=False))
    assert len(plan.tasks) == 2 * len(plan.design.draws())  # both controllers, same draws
    assert all(t.scenario["ground"]["bump"]["height"] == 0.01 for t in plan.tasks)
    by_c = {c: [(t.scenario["seed"], t.scenario["initial_offset"]) for t in plan.tasks
                if t.tag[3] == c] for c in ("bsmc", "bfsmc")}
    assert by_c["bsmc"] == by_c["bfsmc"]


def test_eval_ground_slip_flags_a_synthetic_trace() -> None:
    """tools/eval_ground.py's slip check: wheel odometry against the true motion."""
    import importlib.util

    path = Path(__file__).resolve().parents[1] / "tools" / "eval_ground.py"
    spec = importlib.util.spec_from_file_location("eval_ground", path)
    assert spec is not None and spec.loader is not None
    tool = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(tool)
    dt, v, th = 0.01, 0.5, 0.3
    t = np.arange(0, 1.0 + dt / 2, dt)
    s = v * t
    lat = np.where(t > 0.8, 0.05 * (np.minimum(t, 0.9) - 0.8), 0.0)  # side slip 0.8-0.9 s
    x, y = s * math.cos(th) - lat * math.sin(th), s * math.sin(th) + lat * math.cos(th)
    spin = np.where(t > 0.4, np.minimum(t, 0.6) - 0.4, 0.0) * v  # the wheels 2x in 0.4-0.6 s
    phi = (s + spin) / P.R
    trace = {"t": t, "x": x, "y": y, "theta": np.full_like(t, th), "phi_r": phi,
             "phi_l": phi}
    out = tool.slip_flags(trace, P, 0.05, 0.02, 0.2)
    assert out["slip_s"] == pytest.approx(0.3)
    assert out["slip_first"] == pytest.approx(0.41) and out["slip_last"] == pytest.approx(0.9)
    trace["phi_r"] = s / P.R  # both wheels true: nothing flagged but the side slip
    trace["phi_l"] = s / P.R
    out = tool.slip_flags(trace, P, 0.05, 0.02, 0.2)
    assert out["slip_s"] == pytest.approx(0.1) and out["slip_first"] == pytest.approx(0.81)
    trace["phi_r"] = (s + 0.5 * spin) / P.R  # one wheel ahead: a yaw-rate slip too
    assert tool.slip_flags(trace, P, 1.0, 1.0, 0.2)["slip_s"] == pytest.approx(0.2)


def test_a_ramp_or_bump_under_the_start_is_refused(tmp_path: Path) -> None:
    """The circle starts at A = (1, 0) + offset (-0.1, 0.1) = (0.9, 0.1), heading pi/2 + 0.2:
    wheels 0.2 m to either side of A, the caster 0.25 m ahead."""
    for table, key in (("[ground.bump]\nx = 0.9\ny = 0.1\nlength = 0.5\nwidth = 0.5\n",
                        "ground.bump"),
                       ("[ground.ramp]\nx = 1.1\n", "ground.ramp")):
        path = _write(tmp_path, "trajectory = 'circle'\n" + table)
        code, err = _cli(path)
        assert code == 2, err
        assert len(err.strip().splitlines()) == 1 and key in err and "starts on it" in err
    # a 0.3 m bump under A, between the wheels and behind the caster: clear
    scenario.load(str(_write(tmp_path, "trajectory = 'circle'\n[ground.bump]\nx = 0.9\n"
                                       "y = 0.1\nlength = 0.3\nwidth = 0.3\n")))
    th = 0.4
    caster = (P.caster_x * math.cos(th), P.caster_x * math.sin(th))
    for dx, dy in ((0.0, 0.0), (-math.sin(th) * P.L, math.cos(th) * P.L),
                   (math.sin(th) * P.L, -math.cos(th) * P.L), caster):
        small = Ground(bump=Bump(x=dx, y=dy, length=0.02, width=0.02))
        if (dx, dy) == (0.0, 0.0):
            ground.check_start(small, (0.0, 0.0, th), P, "f")
        else:
            with pytest.raises(ground.GroundError, match="starts on it"):
                ground.check_start(small, (0.0, 0.0, th), P, "f")
    # a long thin threshold: across the wheels' line it is under them, turned it is not
    sill = Bump(x=0.0, y=0.0, yaw=0.0, length=1.0, width=0.02)  # along x
    with pytest.raises(ground.GroundError, match="starts on it"):
        ground.check_start(Ground(bump=sill), (0.0, 0.0, math.pi / 2), P, "f")  # wheels on x
    turned = Bump(x=0.1, y=0.0, yaw=math.pi / 2, length=1.0, width=0.02)  # along y at x 0.1
    ground.check_start(Ground(bump=turned), (0.0, 0.0, math.pi / 2), P, "f")
    with pytest.raises(ground.GroundError, match="starts on it"):  # the caster at (0, 0.25)
        ground.check_start(Ground(bump=Bump(x=0.0, y=0.25, yaw=0.3, length=0.05,
                                            width=0.02)), (0.0, 0.0, math.pi / 2), P, "f")
    # turned 45 deg: the sill along x = y lies under both wheels of a robot heading 135 deg
    diagonal = Bump(x=0.0, y=0.0, yaw=math.pi / 4, length=0.45, width=0.02)
    with pytest.raises(ground.GroundError, match="starts on it"):
        ground.check_start(Ground(bump=diagonal), (0.0, 0.0, 3 * math.pi / 4), P, "f")
    ground.check_start(Ground(bump=diagonal), (0.0, 0.0, math.pi / 4), P, "f")  # along it


def test_compare_runs_a_ground_scenario() -> None:
    err, out = io.StringIO(), io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out):
        code = cli.main(["compare", "ground_slip", "--duration", "0.05"])
    assert code == 0, err.getvalue()
    text = out.getvalue()
    assert "ground_slip" in text
    assert all(f"{c} (ours)" in text for c in ("bsmc", "bfsmc", "pi"))
