"""The actuator mapping that runs, and the recorded frames, against independent models.

The closed loop is robust enough to hide a wrong voltage mapping (a dropped back-EMF
feed-forward still tracks), so these tests look at what the loop writes to ``data.ctrl`` at each
step, not at the tracking it achieves:

- the voltage equals the motor model's inverse ``analytic.motor_voltage`` (eq 3.46 inverted) at
  the wheel speed the loop measured, and MuJoCo's actuator, evaluated on a copy of the data,
  delivers the torque the frame reports (eq 3.46 forward);
- the batched engine writes the same ``ctrl`` as the scalar loop, step by step;
- the frame's robot-frame errors equal eq 4.4 computed here from the frame's poses.
"""

from __future__ import annotations

import copy
import math
from typing import Any

import mujoco
import numpy as np
import pytest

from twmr_mj import analytic, loop, scenario
from twmr_mj.lockstep import fused, run_batch
from twmr_mj.params import RobotParams

NOMINAL = RobotParams()
F = loop.FRAME_INDEX


class _CtrlSpy:
    """A recorder that, at every frame, also keeps the plant's ctrl, its wheel speeds and the
    wheel torques MuJoCo's actuators deliver for that ctrl (mj_forward on a copy)."""

    rate = None

    def __init__(self) -> None:
        self.rows: list[tuple[tuple[float, ...], list[float], tuple[float, float],
                              tuple[float, float]]] = []
        self._plant = None

    def open(self, sc: scenario.Scenario, plant: object) -> None:
        self._plant = plant

    def write(self, frame: tuple[float, ...]) -> None:
        p = self._plant
        assert p is not None
        d = copy.copy(p.data)
        mujoco.mj_forward(p.model, d)
        g = NOMINAL.gear_ratio
        delivered = (float(d.actuator_force[0] * g), float(d.actuator_force[1] * g))
        self.rows.append((frame, p.data.ctrl.tolist(), p.wheel_speeds(), delivered))

    def close(self, result: object) -> None:
        pass


def _spy_run(overrides: list[str]) -> _CtrlSpy:
    sc = scenario.load("circle", ["controller=bsmc", "duration=1.0",
                                  "sensors.encoder_noise_std=0.0", *overrides])
    spy = _CtrlSpy()
    loop.run(sc, recorders=[spy])
    return spy


@pytest.mark.parametrize(("lim_r", "lim_l"), [(NOMINAL.supply_voltage, NOMINAL.supply_voltage),
                                              (6.0, NOMINAL.supply_voltage)])
def test_ctrl_is_the_motor_model_inverse_and_delivers_the_frame_torque(lim_r: float,
                                                                        lim_l: float) -> None:
    spy = _spy_run([f"faults.voltage_limit_right={lim_r}", f"faults.voltage_limit_left={lim_l}"])
    emf_seen = 0.0
    n_sat = n_free = 0
    for frame, ctrl, (phr, phl), (dr, dl) in spy.rows:
        tau_r, tau_l = frame[F["tau_r"]], frame[F["tau_l"]]
        assert (ctrl[0], ctrl[1]) == (frame[F["volt_r"]], frame[F["volt_l"]])
        # the torque reported (commanded, or delivered when clipped) is what the motor model
        # gives for this voltage at this speed (eq 3.46), and what MuJoCo's actuator delivers
        assert analytic.motor_torque(ctrl[0], phr, NOMINAL) == pytest.approx(tau_r, abs=1e-9)
        assert analytic.motor_torque(ctrl[1], phl, NOMINAL) == pytest.approx(tau_l, abs=1e-9)
        assert dr == pytest.approx(tau_r, abs=1e-9)
        assert dl == pytest.approx(tau_l, abs=1e-9)
        # and the voltage is the motor model's inverse at the measured speed (when clipped,
        # tau is the delivered torque, so this holds too)
        assert ctrl[0] == pytest.approx(analytic.motor_voltage(tau_r, phr, NOMINAL), abs=1e-9)
        assert ctrl[1] == pytest.approx(analytic.motor_voltage(tau_l, phl, NOMINAL), abs=1e-9)
        if frame[F["saturated"]]:
            n_sat += 1
            assert abs(ctrl[0]) == lim_r or abs(ctrl[1]) == lim_l
        else:
            n_free += 1
            assert abs(ctrl[0]) < lim_r and abs(ctrl[1]) < lim_l
        emf_seen = max(emf_seen, NOMINAL.kb * NOMINAL.gear_ratio * min(abs(phr), abs(phl)))
    # the back-EMF term is large enough on both wheels that dropping it would show
    assert emf_seen > 0.5
    assert n_sat > 0 and (n_free > 20 or lim_r < lim_l)


def test_lockstep_writes_the_scalar_loops_ctrl_step_by_step(
        monkeypatch: pytest.MonkeyPatch) -> None:
    overrides = ["controller=bsmc", "duration=1.0", "sensors.encoder_noise_std=0.0"]
    scs = [scenario.load("circle", overrides),
           scenario.load("circle", [*overrides, "faults.voltage_limit_right=6.0"])]
    want = []
    for sc in scs:
        spy = _CtrlSpy()
        loop.run(sc, recorders=[spy])
        want.append(np.array([c for _, c, _, _ in spy.rows]))
    seen: list[np.ndarray] = []
    run_steps_for = fused.run_steps_for

    def stepwise_for(args: tuple[Any, ...]) -> Any:
        run_steps = run_steps_for(args)

        def stepwise(k_from: int, k_to: int, k0: int, dt: float, est: Any, plant: Any,
                     *rest: Any) -> int:
            """The compiled loop one step per call, the ctrl rows read after each (before
            the next step's control writes them)."""
            for k in range(k_from, k_to):
                end = run_steps(k, k + 1, k0, dt, est, plant, *rest)
                seen.append(np.array(plant[2], copy=True))
                if end <= k:
                    return int(end)
            return k_to

        return stepwise

    monkeypatch.setattr(fused, "run_steps_for", stepwise_for)
    results = run_batch(scs)
    assert all(r.completed for r in results)
    got = np.array(seen)  # (steps, nsim, nu)
    assert got.shape[0] == want[0].shape[0]
    for i in range(len(scs)):
        np.testing.assert_allclose(got[:, i, :], want[i], rtol=0, atol=1e-9)


def test_frame_errors_are_eq_4_4_from_the_poses() -> None:
    sc = scenario.load("square", ["duration=4.0", "initial_offset.x=0.1",
                                  "initial_offset.y=-0.15", "initial_offset.theta=0.4"])
    tr = loop.run(sc, trace_every=0.02).trace
    x, y, th = tr["x"], tr["y"], tr["theta"]
    dx, dy = tr["x_r"] - x, tr["y_r"] - y
    # eq 4.4: [x_e, y_e, theta_e] = R(theta)^T [x_r - x, y_r - y, theta_r - theta]
    rot_t = np.stack([np.stack([np.cos(th), np.sin(th)], -1),
                      np.stack([-np.sin(th), np.cos(th)], -1)], -2)  # (n, 2, 2)
    xe, ye = np.einsum("nij,nj->ni", rot_t, np.stack([dx, dy], -1)).T
    np.testing.assert_allclose(tr["x_e"], xe, rtol=0, atol=1e-12)
    np.testing.assert_allclose(tr["y_e"], ye, rtol=0, atol=1e-12)
    the = np.angle(np.exp(1j * (tr["theta_r"] - th)))
    np.testing.assert_allclose(tr["theta_e"], the, rtol=0, atol=1e-12)
    np.testing.assert_allclose(tr["e"], np.hypot(xe, ye), rtol=0, atol=1e-12)
    # the offset is not trivial: y_e is far above the tolerance
    assert np.abs(tr["y_e"]).max() > 0.05
    assert math.isclose(tr["e"][0], math.hypot(0.1, 0.15), abs_tol=1e-9)
