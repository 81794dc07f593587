"""The actuator: wheel torques from the inner loop -> what the plant takes.

Two plant modes (the scenario's ``plant`` key):

``voltage`` (DC motors)
    the armature voltage that gives the commanded wheel torque at the measured wheel speed,
    eq 3.46 inverted with the back-EMF feed-forward on the nominal parameters::

        V = Ra / (N kt) tau + kb N phi_dot

    clipped to the supply (or to a weak motor's lower limit, ``faults.voltage_limit_*``). When
    a voltage is clipped, the torque reported (to the metrics and the frames) is the one the
    clipped voltage delivers at that speed, ``(V - kb N phi_dot) N kt / Ra``.
``torque`` (ideal torques, the thesis's setting)
    the torque goes straight to the wheel joints, clipped to the floor's traction limit
    (``traction_limit``; infinite on the analytic plant, which has no floor).

The per-step function is built once per run by ``Actuator.driver`` (a closure over the
constants: it runs at the control rate) and is the only place this arithmetic lives.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Protocol

from twmr_mj.params import RobotParams


class Writable(Protocol):
    """A live input array (``data.ctrl``, ``data.qfrc_applied``, a list in tests)."""

    def __setitem__(self, index: int, value: float, /) -> None: ...


Drive = Callable[[float, float, float, float, float],
                 tuple[float, float, float, float, bool]]
"""``drive(tau_r, tau_l, phi_r_dot, phi_l_dot, tau_d) -> (tau_r, tau_l, V_r, V_l, saturated)``:
writes the plant's input and returns the torques delivered (clipped), the voltages (0 in torque
mode) and whether either side saturated. ``tau_d`` is the wheel disturbance torque (eq 5.4),
added to the joint torque in torque mode (in voltage mode it is applied by the loop)."""


def traction_limit(p: RobotParams, mu: float = 1.0, g: float = 9.81) -> float:
    """Largest wheel torque the floor can take without slip, mu N_w R [N m] (static load)."""
    return mu * p.m * g * (1.0 - p.d / p.caster_x) / 2.0 * p.R


class Actuator:
    """Voltage mapping and limits on the controllers' nominal model.

    Args:
        nominal: the parameters the mapping uses (the controllers' model, not the plant's).
        torque_mode: ideal torques to the joints instead of motor voltages.
        voltage_limit: (right, left) supply limits [V]; 0 or None = the nominal supply.
        torque_limit: |tau| bound in torque mode [N m] (``math.inf``: none).
    """

    def __init__(self, nominal: RobotParams, *, torque_mode: bool = False,
                 voltage_limit: tuple[float | None, float | None] = (None, None),
                 torque_limit: float = math.inf) -> None:
        N, kt, kb, Ra = nominal.gear_ratio, nominal.kt, nominal.kb, nominal.Ra
        self.torque_mode = torque_mode
        self.volt_per_torque = Ra / (N * kt)
        self.emf = kb * N
        self.v_max_right = voltage_limit[0] or nominal.supply_voltage
        self.v_max_left = voltage_limit[1] or nominal.supply_voltage
        self.tau_max = torque_limit
        self._n = [0, 0, 0]  # saturated steps: either side, right, left

    @property
    def saturated_steps(self) -> int:
        return self._n[0]

    @property
    def saturated_right(self) -> int:
        return self._n[1]

    @property
    def saturated_left(self) -> int:
        return self._n[2]

    def voltage(self, tau: float, phi_dot: float) -> float:
        """Eq 3.46 inverted for one wheel, unclipped [V] (the driver's arithmetic)."""
        return self.volt_per_torque * tau + self.emf * phi_dot

    def driver(self, ctrl: Writable, qfrc: Writable, dof_r: int,
               dof_l: int) -> Drive:
        """The per-step function writing ``ctrl`` (voltages) or ``qfrc[dof_*]`` (torques)."""
        n = self._n
        if self.torque_mode:
            tau_max = self.tau_max

            def drive_torque(tau_r: float, tau_l: float, phr_m: float, phl_m: float,
                             tau_d: float) -> tuple[float, float, float, float, bool]:
                sat = False
                if tau_r > tau_max or tau_r < -tau_max:
                    tau_r = tau_max if tau_r > 0 else -tau_max
                    sat = True
                    n[1] += 1
                if tau_l > tau_max or tau_l < -tau_max:
                    tau_l = tau_max if tau_l > 0 else -tau_max
                    sat = True
                    n[2] += 1
                n[0] += sat
                qfrc[dof_r] = tau_r + tau_d
                qfrc[dof_l] = tau_l + tau_d
                return tau_r, tau_l, 0.0, 0.0, sat

            return drive_torque
        volt_per_torque, emf = self.volt_per_torque, self.emf
        v_max_r, v_max_l = self.v_max_right, self.v_max_left

        def drive_voltage(tau_r: float, tau_l: float, phr_m: float, phl_m: float,
                          tau_d: float) -> tuple[float, float, float, float, bool]:
            vr = volt_per_torque * tau_r + emf * phr_m
            vl = volt_per_torque * tau_l + emf * phl_m
            sat = False
            if vr > v_max_r or vr < -v_max_r:
                vr = v_max_r if vr > 0 else -v_max_r
                sat = True
                n[1] += 1
            if vl > v_max_l or vl < -v_max_l:
                vl = v_max_l if vl > 0 else -v_max_l
                sat = True
                n[2] += 1
            ctrl[0] = vr
            ctrl[1] = vl
            if sat:
                # the torque actually delivered (at the measured speed), for the metrics
                tau_r = (vr - emf * phr_m) / volt_per_torque
                tau_l = (vl - emf * phl_m) / volt_per_torque
                n[0] += 1
            return tau_r, tau_l, vr, vl, sat

        return drive_voltage
