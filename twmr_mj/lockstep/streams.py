"""Sensor noise and fault draws for n simulations, laid out on the control-step grid.

Mirrors :class:`twmr_mj.loop.MeasurementStream` by *using* it: each simulation keeps its own
scalar stream (three generators spawned from its seed, drawn in blocks of 1000), so the numbers
are the scalar run's by construction. What this module adds is the layout: for a block of B
control steps starting at k0 it fills (B, n) arrays, row j for step k0 + j, so the lockstep
loop reads one contiguous row per step (no per-simulation Python in the hot path):

* ``scheduled[j, i]``: a pose measurement is due at this step (k % meas_every_i == 0);
* ``arrived[j, i]``: it is due and not lost (dropout window or dropout probability);
* ``outlier[j, i]``: it arrived displaced by the outlier draw (counted);
* ``noise[c][j, i]``: its noise (dx, dy, dtheta), outliers included;
* ``enc[c][j, i]``: encoder noise on (phi_R_dot, phi_L_dot) (zeros where the std is 0).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from twmr_mj.loop import MeasurementStream
from twmr_mj.scenario import Scenario

__all__ = ["StepStreams"]


class StepStreams:
    """Per-step noise and fault rows for n simulations (module docstring).

    Args:
        scenarios: one per simulation (seed, noise levels, faults, pose rate).
        meas_every: control steps between pose measurements, per simulation.
        block: rows per block (B).
    """

    def __init__(self, scenarios: Sequence[Scenario], meas_every: Sequence[int],
                 block: int = 1000) -> None:
        n = self.n = len(scenarios)
        self.block = block
        self.meas_every = [int(m) for m in meas_every]
        self._streams = [MeasurementStream(sc, m) for sc, m in
                         zip(scenarios, self.meas_every, strict=True)]
        self._enc_std = [sc.encoder_noise_std for sc in scenarios]
        self.has_encoder_noise = any(self._enc_std)
        self.scheduled = np.zeros((block, n), dtype=bool)
        self.arrived = np.zeros((block, n), dtype=bool)
        self.outlier = np.zeros((block, n), dtype=bool)
        self.noise = tuple(np.zeros((block, n)) for _ in range(3))
        self.enc = tuple(np.zeros((block, n)) for _ in range(2))
        self.any_scheduled: list[bool] = []
        self.any_arrived: list[bool] = []
        self.k0 = 0

    def fill(self, k0: int, rows: int, active: np.ndarray | None = None) -> None:
        """Fill rows 0..rows-1 for steps k0..k0+rows-1 (simulations not ``active`` skipped)."""
        self.k0 = k0
        self.scheduled[:] = False
        self.arrived[:] = False
        self.outlier[:] = False
        for c in self.noise:
            c[:] = 0.0
        nx, ny, nth = self.noise
        for i, (ms, every) in enumerate(zip(self._streams, self.meas_every, strict=True)):
            if active is not None and not active[i]:
                continue
            first = -k0 % every
            due = range(first, rows, every)
            if len(due):  # the block's measurements of this simulation, at once
                noise, lost, hit = ms.take(len(due))
                sl = slice(first, rows, every)
                self.scheduled[sl, i] = True
                arrived = ~lost
                self.arrived[sl, i] = arrived
                noise[lost] = 0.0  # a lost measurement leaves its row at 0, as next()'s None
                nx[sl, i], ny[sl, i], nth[sl, i] = noise[:, 0], noise[:, 1], noise[:, 2]
                self.outlier[sl, i] = hit & arrived
            if self._enc_std[i]:
                er, el = self.enc
                enc = ms.encoder_block(k0, rows)
                er[:rows, i], el[:rows, i] = enc[:, 0], enc[:, 1]
        self.any_scheduled = [bool(x) for x in np.asarray(self.scheduled.any(axis=1)).tolist()]
        self.any_arrived = [bool(x) for x in np.asarray(self.arrived.any(axis=1)).tolist()]
