"""Fast tests of ``loop.py``, so that all its mutants can be run (tests/README.md, "Mutation
testing"): short runs against numbers the batch engine also gives (``loop_cases.py``), one
control step's wiring watched from inside (what goes into and comes out of every piece,
against the pieces' own answers and closed forms) and the small functions one by one."""

from __future__ import annotations

import math
import signal
import threading
from typing import Any

import numpy as np
import pytest

from tests import loop_cases
from twmr_mj import loop, scenario
from twmr_mj.actuator import traction_limit
from twmr_mj.controllers.sliding import NominalModel
from twmr_mj.params import RobotParams
from twmr_mj.plant import Plant

F = loop.FRAME_INDEX
GOLDEN = loop_cases.load()


@pytest.mark.parametrize("case", sorted(loop_cases.CASES))
def test_a_short_run_gives_the_numbers_both_engines_give(case: str) -> None:
    name, sets = loop_cases.CASES[case]
    r = loop.run(scenario.load(name, sets), raise_on_stop=False)
    assert loop_cases.differences(loop_cases.summary(r), GOLDEN[case]) == []


# ---- one control step, watched ---------------------------------------------------------------


class _Watch:
    """A recorder that checks every frame against the pipeline's pieces at that moment, and
    wrappers around the command, the torque, the drive and the physics step that keep what
    went in and came out."""

    def __init__(self, p: loop.Pipeline, rate: float | None) -> None:
        self.rate = rate
        self.p = p
        sc = p.sc
        self.ref = sc.make_reference()
        self.noise = loop.MeasurementStream(sc, p.meas_every)  # the same draws, independently
        self.z = p.plant.pose()
        self.k = -1
        self.frames: list[int] = []
        self.closed: list[object] = []
        self.cmd: tuple[tuple[float, ...], tuple[float, ...]] | None = None
        self.tq: tuple[tuple[float, ...], tuple[float, float]] | None = None
        self.drv: tuple[tuple[float, ...], tuple[Any, ...]] | None = None
        self.slipped: list[tuple[float, float]] = []
        command, torque, drive, physics = p.command, p.inner.torque, p.drive, p.physics_step

        def watched_command(*a: float) -> tuple[float, ...]:
            self._new_step()
            self.cmd = (a, command(*a))
            return self.cmd[1]

        def watched_torque(*a: float) -> tuple[float, float]:
            out = torque(*a)
            self.tq = (a, out)
            return out

        def watched_drive(*a: float) -> tuple[Any, ...]:
            self.drv = (a, drive(*a))
            return self.drv[1]

        def watched_physics() -> None:
            q = p.plant.qpos
            a = p.plant.root_qpos_adr
            self.slipped.append((float(q[a]), float(q[a + 1])))
            physics()

        p.command = watched_command
        p.inner = _Through(p.inner, watched_torque)  # type: ignore[assignment]
        p.drive = watched_drive
        p.physics_step = watched_physics

    def _new_step(self) -> None:
        """The step's truth, as the loop should see it (the command is called once a step)."""
        self.k += 1
        p, k = self.p, self.k
        sc, plant = p.sc, p.plant
        dt = sc.control_dt
        self.t = k * dt
        self.pose = plant.pose()
        phr, phl = plant.wheel_speeds()
        if sc.encoder_noise_std:
            en = self.noise.encoder_noise(k)
            phr, phl = phr + en[0], phl + en[1]
        self.ph = (phr, phl)
        R, L = p.nominal.R, p.nominal.L
        self.vw = (R / 2 * (phr + phl), R / (2 * L) * (phr - phl))
        self.new_z = False
        if k % p.meas_every == 0:
            n = self.noise.next()
            if n is not None:
                self.z = (self.pose[0] + n[0], self.pose[1] + n[1], self.pose[2] + n[2])
                self.new_z = True
        if sc.estimator == "ekf":
            self.est = p.ekf.state
        elif sc.estimator == "measurement":
            self.est = self.z
        else:
            self.est = self.pose
        s = self.ref.sample(self.t)
        self.r = (s.x, s.y, s.theta, s.v, s.omega, s.v_dot, s.omega_dot)
        step, until, amp, omega = sc.torque_disturbance
        self.tau_d = (step if self.t < until else amp * math.sin(omega * self.t)) \
            if (step or amp) else 0.0

    def open(self, sc: object, plant: object) -> None:
        pass

    def close(self, result: object) -> None:
        self.closed.append(result)

    def write(self, f: tuple[float, ...]) -> None:
        p, k = self.p, self.k
        sc, plant = p.sc, p.plant
        assert self.cmd is not None and self.tq is not None and self.drv is not None
        self.frames.append(k)
        ap = pytest.approx
        assert f[F["t"]] == self.t
        assert (f[F["x"]], f[F["y"]], f[F["theta"]]) == ap(self.pose, abs=1e-12)
        assert f[F["x_r"]:F["theta_r"] + 1] == ap(self.r[:3], rel=1e-12, abs=1e-12)
        assert f[F["x_hat"]:F["theta_hat"] + 1] == ap(self.est, rel=1e-12, abs=1e-12)
        assert f[F["z_x"]:F["z_theta"] + 1] == ap(self.z, rel=1e-12, abs=1e-12)
        x, y, th = self.pose
        ex, ey = self.r[0] - x, self.r[1] - y
        assert f[F["x_e"]] == ap(math.cos(th) * ex + math.sin(th) * ey, abs=1e-12)  # eq 4.4
        assert f[F["y_e"]] == ap(-math.sin(th) * ex + math.cos(th) * ey, abs=1e-12)
        e_th = (self.r[2] - th + math.pi) % (2 * math.pi) - math.pi
        assert f[F["theta_e"]] == ap(e_th, abs=1e-9)
        assert f[F["e"]] == ap(math.hypot(ex, ey), abs=1e-12)
        # the outer loop saw the reference, the estimate and the odometry
        a, out = self.cmd
        assert a[:7] == ap(self.r, rel=1e-12, abs=1e-12)
        assert a[7:10] == ap(self.est, rel=1e-12, abs=1e-12)
        assert a[10:] == ap(self.vw, rel=1e-12, abs=1e-12)
        assert (f[F["v"]], f[F["w"]]) == ap(self.vw, rel=1e-12, abs=1e-12)
        assert (f[F["v_c"]], f[F["w_c"]]) == out[:2]
        # the inner loop got the command and the odometry; the drive its torque
        ta, tau = self.tq
        assert ta == (*out[:4], *a[10:])
        da, dout = self.drv
        assert da[:2] == tau and da[2:4] == ap(self.ph, rel=1e-12, abs=1e-12)
        assert da[4] == ap(self.tau_d, abs=1e-15)
        assert (f[F["tau_r"]], f[F["tau_l"]], f[F["volt_r"]], f[F["volt_l"]]) == dout[:4]
        assert f[F["saturated"]] == (1.0 if dout[4] else 0.0)
        if sc.plant == "voltage":
            assert (f[F["volt_r"]], f[F["volt_l"]]) == tuple(plant.ctrl)
        dof_r, dof_l = plant.wheel_dofs
        if sc.torque_disturbance[0] or sc.torque_disturbance[2]:
            extra = dout[:2] if sc.plant == "torque" else (0.0, 0.0)
            assert plant.qfrc_applied[dof_r] == ap(self.tau_d + extra[0], abs=1e-12)
            assert plant.qfrc_applied[dof_l] == ap(self.tau_d + extra[1], abs=1e-12)
        fx, fx0, fx1, fy, fy0, fy1 = sc.force_disturbance
        wrench = plant.chassis_wrench()
        assert wrench[0] == (fx if fx0 <= self.t <= fx1 else 0.0)
        assert wrench[1] == (fy if fy0 <= self.t <= fy1 else 0.0)
        inner = p.inner
        assert f[F["s1"]:F["u2"] + 1] == (inner.s1, inner.s2, inner.u1, inner.u2)
        q, ra = plant.qpos, plant.root_qpos_adr
        assert f[F["z"]:F["qz"] + 1] == tuple(q[ra + 2:ra + 7])
        wr, wl = plant.wheel_qpos_adr
        assert (f[F["phi_r"]], f[F["phi_l"]]) == (q[wr], q[wl])
        assert f[F["p_xx"]:F["p_thth"] + 1] == p.ekf.covariance_terms()
        assert f[F["new_measurement"]] == (1.0 if self.new_z else 0.0)
        gains = loop.switching_gains(sc, inner)()
        np.testing.assert_array_equal(f[F["k_v"]:F["k_w"] + 1], gains)
        assert len(f) == len(loop.FRAME_FIELDS)


class _Through:
    """An inner loop seen through: its own attributes, but ``torque`` watched."""

    def __init__(self, inner: Any, torque: Any) -> None:
        self.__dict__["_inner"] = inner
        self.__dict__["torque"] = torque

    def __getattr__(self, name: str) -> Any:
        return getattr(self.__dict__["_inner"], name)


WATCHED = {
    "ekf, encoders, dropouts, torque and force": ("circle", [
        "duration=0.06", "controller=bsmc", "sensors.encoder_noise_std=0.05",
        "sensors.pose_rate=200", "faults.dropout_probability=0.3", "seed=3",
        "disturbances.torque.step=0.2", "disturbances.torque.step_until=0.02",
        "disturbances.torque.sine_amplitude=0.1", "disturbances.torque.sine_omega=40.0",
        "disturbances.force.fx=2.0", "disturbances.force.fx_start=0.01",
        "disturbances.force.fx_end=0.03", "disturbances.force.fy=-1.0",
        "disturbances.force.fy_start=0.02", "disturbances.force.fy_end=0.04",
        "disturbances.slip.vx=0.5", "disturbances.slip.vx_start=0.01",
        "disturbances.slip.vx_end=0.03", "disturbances.slip.vy=-0.4",
        "disturbances.slip.vy_start=0.02", "disturbances.slip.vy_end=0.05"]),
    "measurement, torque plant, bfsmc": ("infinity", [
        "duration=0.05", "controller=bfsmc", "estimator=measurement", "plant=torque",
        "sensors.pose_rate=500", "sensors.pose_noise_std=[0.01, 0.02, 0.03]",
        "disturbances.torque.step=0.2", "disturbances.torque.step_until=0.02",
        "disturbances.force.fx=1.5", "disturbances.force.fx_start=0.02",
        "disturbances.force.fx_end=0.03"]),
    "sine torque, lateral force": ("circle", [
        "duration=0.04", "controller=bsmc", "disturbances.torque.sine_amplitude=0.3",
        "disturbances.torque.sine_omega=50.0", "disturbances.force.fy=2.0",
        "disturbances.force.fy_start=0.01", "disturbances.force.fy_end=0.02"]),
    "truth, pi": ("spiral", ["duration=0.05", "controller=pi", "estimator=truth"]),
    "absmc": ("square", ["duration=0.05", "controller=absmc"]),
}


@pytest.mark.parametrize("case", sorted(WATCHED))
def test_every_frame_is_the_steps_own_numbers(case: str) -> None:
    name, sets = WATCHED[case]
    sc = scenario.load(name, sets)
    p = loop.build(sc, recorders=[])
    w = _Watch(p, None)
    p.sinks.append(w)  # type: ignore[arg-type]
    p.strides.append(1)
    stop = loop.steps(p)
    assert stop.reason == "" and stop.k == p.n_steps - 1
    assert w.frames == list(range(p.n_steps))
    assert len(w.slipped) == p.n_steps  # one physics step (of n_substeps) per control step
    r = loop.finish(p, stop)
    assert w.closed == [r]


@pytest.mark.parametrize("sets", [
    WATCHED["ekf, encoders, dropouts, torque and force"][1],
    ["duration=0.03", "disturbances.slip.vx=0.3", "disturbances.slip.vx_start=0.01",
     "disturbances.slip.vx_end=0.02"],
    ["duration=0.03", "disturbances.slip.vy=0.3", "disturbances.slip.vy_start=0.005",
     "disturbances.slip.vy_end=0.02"]], ids=["both", "x only", "y only"])
def test_the_slip_moves_the_chassis_by_its_speed_in_its_window_only(sets: list[str]) -> None:
    sc = scenario.load("circle", sets)
    p = loop.build(sc)
    seen: list[tuple[int, float, float]] = []
    physics = p.physics_step
    a = p.plant.root_qpos_adr
    before: list[tuple[float, float]] = []

    def cmd(*args: float, command: Any = p.command) -> tuple[float, ...]:
        before.append((float(p.plant.qpos[a]), float(p.plant.qpos[a + 1])))
        return command(*args)  # type: ignore[no-any-return]

    def step() -> None:
        k = len(seen)
        seen.append((k, float(p.plant.qpos[a]), float(p.plant.qpos[a + 1])))
        physics()

    p.command, p.physics_step = cmd, step
    loop.steps(p)
    dt = sc.control_dt
    vx, x0, x1, vy, y0, y1 = sc.slip_disturbance
    for k, x, y in seen:
        bx, by = before[k]
        t = k * dt
        assert x - bx == pytest.approx(vx * dt if x0 <= t <= x1 else 0.0, abs=1e-15)
        assert y - by == pytest.approx(vy * dt if y0 <= t <= y1 else 0.0, abs=1e-15)


class _Sink:
    def __init__(self, rate: float | None) -> None:
        self.rate = rate
        self.ts: list[float] = []
        self.closed: list[object] = []

    def open(self, sc: object, plant: object) -> None:
        pass

    def write(self, f: tuple[float, ...]) -> None:
        self.ts.append(f[0])

    def close(self, result: object) -> None:
        self.closed.append(result)


def test_each_sink_gets_the_frames_at_its_own_rate() -> None:
    """Two sinks at 500 Hz and 200 Hz (every 2nd and 5th step), one at every step."""
    a, b, c = _Sink(500.0), _Sink(200.0), _Sink(None)
    r = loop.run(scenario.load("circle", ["duration=0.02"]), recorders=[a, b, c])
    dt = 0.001
    assert a.ts == [k * dt for k in range(0, 20, 2)]
    assert b.ts == [k * dt for k in range(0, 20, 5)]
    assert c.ts == [k * dt for k in range(20)]
    assert a.closed == b.closed == c.closed == [r]


def test_one_sink_at_a_slower_rate_gets_its_frames_only() -> None:
    a = _Sink(250.0)
    tr = loop.run(scenario.load("circle", ["duration=0.02"]), recorders=[a],
                  trace_every=0.004)
    assert a.ts == [k * 0.001 for k in range(0, 20, 4)]
    np.testing.assert_array_equal(tr.trace["t"], a.ts)


def test_a_sink_is_closed_without_a_result_when_the_run_raises() -> None:
    a = _Sink(None)

    def progress(f: float) -> None:
        if f > 0:
            raise RuntimeError("a broken progress bar")

    with pytest.raises(RuntimeError, match="broken progress"):
        loop.run(scenario.load("circle", ["duration=0.05"]), recorders=[a], progress=progress)
    assert a.closed == [None] and a.ts


def test_progress_is_reported_about_a_hundred_times_then_one() -> None:
    seen: list[float] = []
    loop.run(scenario.load("circle", ["duration=0.25"]), progress=seen.append)
    assert seen == [k / 250 for k in range(0, 250, 2)] + [1.0]
    short: list[float] = []
    loop.run(scenario.load("circle", ["duration=0.05"]), progress=short.append)
    assert short == [k / 50 for k in range(50)] + [1.0]  # stride max(1, 50 // 100)


def test_a_stopped_run_raises_or_returns_its_result() -> None:
    sc = scenario.load("circle", ["duration=0.3", "controller=pi", "faults.nan_at=0.2"])
    with pytest.raises(loop.RunDiverged) as info:
        loop.run(sc)
    exc = info.value
    assert not isinstance(exc, loop.RunInterrupted)
    assert exc.t == pytest.approx(0.2) and exc.reason.startswith("non-finite state; last good")
    assert str(exc) == f"run stopped at t = 0.200 s: {exc.reason}"
    assert exc.result is not None and exc.result.status == "stopped"
    assert exc.last_good == exc.result.last_good
    assert exc.result.counts["steps"] == 201
    r = loop.run(sc, raise_on_stop=False)
    assert r.message == str(exc) and r.status == "stopped" and not r.completed
    assert r.t_stop == exc.t and not r.interrupted
    x, y, th = r.last_good  # type: ignore[misc]
    assert r.stop_reason == (f"non-finite state; last good pose x = {x:.4f} m, "
                             f"y = {y:.4f} m, theta = {th:.4f} rad")


def test_a_completed_run_has_no_message_and_raises_nothing() -> None:
    r = loop.run(scenario.load("circle", ["duration=0.02"]), raise_on_stop=False)
    assert r.raise_for_status() is r
    assert (r.status, r.completed, r.stop_reason, r.message, r.t_stop) == (
        "completed", True, "", "", 0.02)
    assert r.counts["steps"] == 20 and not r.interrupted
    s = r.summary()
    assert s == {"scenario": "circle", "controller": "bfsmc", "estimator": "ekf",
                 "plant": "voltage", "seed": r.scenario.seed, "duration": 0.02,
                 "completed": True, "stop_reason": "", "metrics": r.metrics,
                 "counts": r.counts}


def test_raise_for_status_raises_the_kind_of_stop() -> None:
    sc = scenario.load("circle", ["duration=0.02"])
    r = loop.RunResult(sc, {}, {}, completed=False, stop_reason="why", status="interrupted",
                       t_stop=1.5, last_good=(1.0, 2.0, 3.0))
    with pytest.raises(loop.RunInterrupted) as info:
        r.raise_for_status()
    assert (info.value.t, info.value.reason, info.value.result, info.value.last_good) == (
        1.5, "why", r, (1.0, 2.0, 3.0))
    assert r.interrupted and r.message == "run stopped at t = 1.500 s: why"
    r.status = "stopped"
    with pytest.raises(loop.RunDiverged) as info2:
        r.raise_for_status()
    assert type(info2.value) is loop.RunDiverged
    assert (info2.value.t, info2.value.reason, info2.value.result,
            info2.value.last_good) == (1.5, "why", r, (1.0, 2.0, 3.0))
    assert not r.interrupted


def test_the_counts_of_a_run_are_its_pieces() -> None:
    sc = scenario.load(*loop_cases.CASES["absmc_faults"])
    p = loop.build(sc)
    stop = loop.steps(p)
    r = loop.finish(p, stop)
    act, ekf = p.actuator, p.ekf
    assert r.counts == {
        "steps": 300, "saturated_steps": act.saturated_steps, "ekf_updates": ekf.n_updates,
        "ekf_rejected": ekf.n_rejected, "measurements": 60, "mujoco_warnings": 0,
        "saturated_steps_right": act.saturated_right,
        "saturated_steps_left": act.saturated_left,
        "dropped_measurements": stop.n_dropped, "outliers_injected": stop.n_outliers,
        "ekf_predict_only": ekf.n_predict_only, "ekf_reacquired": ekf.n_reacquired}
    assert stop.n_dropped > 0 and stop.n_outliers > 0
    s = loop.MeasurementStream(sc, p.meas_every)
    rows = [s.next() for _ in range(60)]
    assert stop.n_dropped == sum(r is None for r in rows)
    assert stop.n_outliers == sum(r[3] for r in rows if r is not None)
    assert r.metrics == p.metrics.result() and r.trace == {}
    assert r.t_stop == 0.3 and r.last_good == stop.last_good


def test_a_mujoco_warning_at_the_end_stops_the_run() -> None:
    p = loop.build(scenario.load("circle", ["duration=0.02"]))
    stop = loop.steps(p)
    p.plant.warning_count = lambda: 2  # type: ignore[method-assign]
    p.plant.warning_text = lambda: "planted"  # type: ignore[method-assign]
    r = loop.finish(p, stop)
    assert (r.status, r.stop_reason, r.completed, r.counts["mujoco_warnings"]) == (
        "stopped", "planted", False, 2)
    assert r.counts["steps"] == stop.k + 1 == 20 and r.t_stop == stop.t


def test_an_interrupted_run_restores_the_interrupt_handler() -> None:
    before = signal.getsignal(signal.SIGINT)
    calls: list[float] = []

    def progress(f: float) -> None:
        calls.append(f)
        if len(calls) == 2:
            raise KeyboardInterrupt
        if f == 1.0:  # finish: a second Ctrl-C would end the process now
            calls.append(-1.0 if signal.getsignal(signal.SIGINT) is signal.SIG_DFL else -2.0)

    with pytest.raises(loop.RunInterrupted) as info:
        loop.run(scenario.load("circle", ["duration=0.3"]), progress=progress)
    r = info.value.result
    assert r is not None and r.status == "interrupted" and r.interrupted
    assert r.counts["steps"] == r.counts["steps"] and r.stop_reason == loop.INTERRUPTED
    assert calls[-2:] == [1.0, -1.0]
    assert signal.getsignal(signal.SIGINT) is before


def test_the_second_interrupt_handler_only_on_the_main_thread() -> None:
    before = signal.getsignal(signal.SIGINT)
    got: list[object] = []
    th = threading.Thread(target=lambda: got.append(loop._second_interrupt_exits()))
    th.start()
    th.join()
    assert got == [None] and signal.getsignal(signal.SIGINT) is before
    try:
        assert loop._second_interrupt_exits() is before
        assert signal.getsignal(signal.SIGINT) is signal.SIG_DFL
    finally:
        signal.signal(signal.SIGINT, before)


# ---- build -----------------------------------------------------------------------------------


def test_build_wires_the_scenario() -> None:
    sc = scenario.load("circle", ["duration=0.05", "sensors.pose_rate=250",
                                  "timing.physics_dt=0.0005", "ekf.gate=9.0",
                                  "ekf.sigma_v=0.3", "ekf.sigma_w=0.4",
                                  "initial_offset.x=0.1", "initial_offset.y=-0.2",
                                  "initial_offset.theta=0.3", "friction.right=0.07",
                                  "friction.left=0.02"])
    p = loop.build(sc)
    x0, y0, th0 = sc.make_reference().initial_pose()
    assert p.plant.pose() == pytest.approx((x0 + 0.1, y0 - 0.2, th0 + 0.3), abs=1e-12)
    assert p.ekf.state == pytest.approx(p.plant.pose(), abs=1e-12)
    assert p.ekf.gate == 9.0
    assert (p.n_steps, p.meas_every) == (50, 4)
    assert isinstance(p.plant, Plant) and p.plant.model.opt.timestep == 0.0005
    assert p.sinks == [] and p.strides == [] and p.trace is None and p.progress is None
    assert p.onboard is None and p.nominal == sc.nominal_params()
    assert p.actuator.tau_max == traction_limit(p.nominal) and not p.actuator.torque_mode
    m = p.plant.model
    np.testing.assert_allclose(m.dof_frictionloss[list(p.plant.wheel_dofs)], [0.07, 0.02])
    rows = p.reference_rows(0)
    assert len(rows) == 50
    ref = sc.make_reference()
    for k in (0, 17, 49):
        s = ref.sample(k * 0.001)
        assert rows[k] == pytest.approx([s.x, s.y, s.theta, s.v, s.omega, s.v_dot, s.omega_dot],
                                        rel=1e-12, abs=1e-12)


def test_the_reference_rows_come_in_blocks_up_to_the_end() -> None:
    sc = scenario.load("circle", ["duration=1.5"])
    p = loop.build(sc)
    assert len(p.reference_rows(0)) == loop.REF_BLOCK
    tail = p.reference_rows(1000)
    assert len(tail) == 500
    s = sc.make_reference().sample(1.0)
    assert tail[0][:3] == pytest.approx([s.x, s.y, s.theta], rel=1e-12, abs=1e-12)


def test_build_without_noise_or_gate_and_with_a_trace() -> None:
    sc = scenario.load("circle", ["duration=0.05", "sensors.pose_noise_std=[0, 0, 0]",
                                  "ekf.gate=0", 'plant="torque"', "sensors.pose_rate=1000"])
    p = loop.build(sc, trace_every=0.01)
    assert (p.ekf._r0, p.ekf._r1, p.ekf._r2) == (1e-12, 1e-12, 1e-12)
    assert p.ekf.gate is None
    assert p.meas_every == 1 and p.strides == [10] and p.sinks == [p.trace]
    assert p.actuator.torque_mode and p.plant.model.actuator_gainprm[:, 0].tolist() == [0, 0]


def test_the_analytic_plant_has_no_traction_limit_and_no_recorders() -> None:
    sc = scenario.load("circle", ["duration=0.05", "timing.physics_dt=0.0005"])
    p = loop.build(sc, physics="analytic")
    assert p.actuator.tau_max == math.inf and p.plant.model.opt.timestep == 0.0005
    with pytest.raises(ValueError, match="recorders need the MuJoCo plant"):
        loop.build(sc, physics="analytic", recorders=[_Sink(None)])
    with pytest.raises(ValueError, match="physics = 'bullet': expected mujoco or analytic"):
        loop.build(sc, physics="bullet")
    ground = scenario.load("ground_bump", ["duration=0.05"])
    with pytest.raises(ValueError, match=r"\[ground\] needs physics = mujoco"):
        loop.build(ground, physics="analytic")


def test_plant_params_are_the_plants_and_the_controllers_keep_the_nominal() -> None:
    sc = scenario.load("circle", ["duration=0.05"])
    heavy = RobotParams(m=13.0)
    p = loop.build(sc, plant_params=heavy)
    assert p.plant.params == heavy and p.nominal == RobotParams()
    changed = scenario.load("circle", ["duration=0.05", "plant_change.m=14.0"])
    assert loop.build(changed).plant.params.m == 14.0


def test_the_arena_scene_is_loaded_for_an_arena_scenario() -> None:
    assert loop._scene_path("arena").name == "arena.xml"
    assert loop._scene_path("arena").is_file()


# ---- controllers -----------------------------------------------------------------------------


def test_switching_gains_per_inner_loop() -> None:
    for name, want in (("bfsmc", None), ("pi", (math.nan, math.nan))):
        sc = scenario.load("circle", [f"controller={name}"])
        _, inner = loop.make_controllers(sc, RobotParams())
        got = loop.switching_gains(sc, inner)()
        if want is None:
            want = (sc.gains["bfsmc"]["k_u_v"], sc.gains["bfsmc"]["k_u_w"])
            assert got == want
        else:
            assert all(math.isnan(g) for g in got) and len(got) == 2
    sc = scenario.load("circle", ["controller=bsmc"])
    _, inner = loop.make_controllers(sc, RobotParams())
    gains = loop.switching_gains(sc, inner)
    assert gains() == (sc.gains["bsmc"]["k_v"], sc.gains["bsmc"]["k_w"])
    inner.k_v, inner.k_w = 7.0, 8.0  # type: ignore[attr-defined]
    assert gains() == (7.0, 8.0)  # read live
    sc = scenario.load("circle", ["controller=absmc"])
    _, inner = loop.make_controllers(sc, RobotParams())
    ad = inner.adaptation  # type: ignore[attr-defined]
    gains = loop.switching_gains(sc, inner)
    assert gains() == (ad.k_v, ad.k_w)
    ad.k_v, ad.k_w = 3.0, 4.0
    assert gains() == (3.0, 4.0)


def test_make_controllers_passes_the_scenarios_gains() -> None:
    sc = scenario.load("circle", ["controller=bsmc", "timing.control_dt=0.002"])
    command, inner = loop.make_controllers(sc, RobotParams())
    g = sc.gains["bsmc"]
    got = (inner.beta_v, inner.beta_w, inner.k_v, inner.k_w, inner.alpha,  # type: ignore
           inner.dt)  # type: ignore[attr-defined]
    assert got == (g["beta_v"], g["beta_w"], g["k_v"], g["k_w"], g["alpha"], 0.002)
    b = command.__self__  # type: ignore[attr-defined]
    for key, val in sc.gains["backstepping"].items():
        assert getattr(b, key) == val
    heavy = RobotParams(m=13.0, I=1.2)
    assert loop.make_inner_loop(sc, heavy).k_v == g["k_v"]  # type: ignore[attr-defined]
    assert loop.make_inner_loop(sc, heavy).model == \
        NominalModel.from_params(heavy)  # type: ignore[attr-defined]


def test_the_pi_loop_is_surfaceless_and_passes_through() -> None:
    sc = scenario.load("circle", ["controller=pi"])
    _, inner = loop.make_controllers(sc, RobotParams())
    assert (inner.s1, inner.s2, inner.u1, inner.u2) == (0.0, 0.0, 0.0, 0.0)
    pi = inner._inner  # type: ignore[attr-defined]
    g = sc.gains["pi"]
    assert (pi.kp_v, pi.ki_v, pi.kp_w, pi.ki_w) == (g["kp_v"], g["ki_v"], g["kp_w"], g["ki_w"])
    assert inner.torque == pi.torque and inner.notify_saturation == pi.notify_saturation
