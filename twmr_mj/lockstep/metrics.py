"""Batched performance indices: mirrors :class:`twmr_mj.metrics.MetricsAccumulator`.

The indices are those of section 5.4 and Appendix C (ITAE, IAE, ISE, MSE eq 5.2, heading IAE,
max error, effort, chattering, saturation time) plus the reaching-phase and steady-state ones
of ``twmr_mj.metrics`` (settle times into the 2 cm / 1 cm bands, IAE until then, overshoot,
steady-state IAE / RMS / peak / chattering over t >= T_s); definitions and units are in that
module's docstring. The left-rectangle quadrature on the control grid is the same.

The hot loop only stores each step's samples in a row of (B, n) buffers: the position error
e (``math.hypot``), the heading difference theta_r - theta, the two wheel torques and the
saturation flag. ``flush`` folds a block into the running sums. Every running sum is added
row by row in step order (``np.add.reduce`` over axis 0 of a C-ordered array, with the sum so
far as row 0, adds sequentially, as the scalar ``+=`` does; with one simulation the column is
contiguous and reduce would sum it pairwise, so ``np.add.accumulate`` does it), so each total
equals the scalar accumulator's bit for bit. ``result(i)`` writes simulation i's state into a scalar
``MetricsAccumulator`` and returns *its* ``result()``: the final formulas are shared, not copied.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from twmr_mj.lockstep.vec import TAU, FloatArray
from twmr_mj.metrics import MetricsAccumulator

__all__ = ["BatchedMetrics"]

_BAND2, _BAND1 = 0.02, 0.01  # metrics.SETTLE_BANDS, inline there as here


class BatchedMetrics:
    """n metric accumulators fed a block of steps at a time.

    Args:
        dt: control period [s] (shared).
        steady_from: per-simulation start of the steady-state window T_s [s] (or None).
        block: rows per block B.
    """

    _FLOATS = ("_sum_e", "_sum_te", "_sum_e2", "_sum_heading", "_sum_tau2", "_tv", "_max_e",
               "_prev_r", "_prev_l", "_iae_out2", "_peak2", "_ss_sum_e", "_ss_sum_e2",
               "_ss_max", "_ss_tv")
    _INTS = ("_n", "_n_sat", "_last_out2", "_last_out1", "_ss_n")
    _BOOLS = ("_first", "_entered2")

    def __init__(self, dt: float, steady_from: Sequence[float | None], block: int = 1000
                 ) -> None:
        self._acc = [MetricsAccumulator(dt, steady_from=s) for s in steady_from]
        n = self.n = len(self._acc)
        self.dt = self._acc[0].dt if n else float(dt)
        known = {*self._FLOATS, *self._INTS, *self._BOOLS, "dt", "_k_ss"}
        missing = [s for s in MetricsAccumulator.__slots__ if s not in known]
        if missing:  # the scalar accumulator grew state this mirror does not keep
            raise RuntimeError(f"lockstep metrics do not mirror MetricsAccumulator {missing}")
        self.state: dict[str, np.ndarray] = {}
        for name in self._FLOATS:
            self.state[name] = np.array([float(getattr(a, name)) for a in self._acc])
        for name in self._INTS:
            self.state[name] = np.array([int(getattr(a, name)) for a in self._acc],
                                        dtype=np.int64)
        for name in self._BOOLS:
            self.state[name] = np.array([bool(getattr(a, name)) for a in self._acc])
        self._k_ss = np.array([a._k_ss for a in self._acc], dtype=np.int64)
        self.block = block
        # the hot loop writes row j of these
        self.e = np.zeros((block, n))
        self.heading = np.zeros((block, n))
        self.tau_r = np.zeros((block, n))
        self.tau_l = np.zeros((block, n))
        self.sat = np.zeros((block, n), dtype=bool)
        self._w = np.zeros((block + 1, n))

    def _seq_sum(self, name: str, contrib: FloatArray, rows: int) -> None:
        """state[name] += contrib[0] + contrib[1] + ... (sequentially, as the scalar)."""
        w = self._w
        w[0] = self.state[name]
        w[1:rows + 1] = contrib[:rows]
        if w.shape[1] == 1:  # one column is contiguous: reduce would sum it pairwise
            self.state[name][0] = np.add.accumulate(w[:rows + 1, 0])[-1]
        else:
            np.add.reduce(w[:rows + 1], axis=0, out=self.state[name])

    def flush(self, k0: int, rows: int, valid: np.ndarray) -> None:
        """Fold rows 0..rows-1 (steps k0..) in; ``valid[i]`` = rows that count for sim i."""
        if rows == 0:
            return
        st = self.state
        nvalid = np.minimum(np.asarray(valid, dtype=np.int64), rows)
        rr = np.arange(rows)
        mask = rr[:, None] < nvalid[None, :]          # (rows, n): the step was taken
        all_valid = bool(mask.all())
        k = (k0 + rr)[:, None]
        e = self.e[:rows]
        if not all_valid:
            e = np.where(mask, e, 0.0)
        t = (k * self.dt).astype(np.float64)          # t_k = k dt, as the loop
        hd = np.abs(np.fmod(self.heading[:rows], TAU))
        hd = np.minimum(hd, TAU - hd)                 # |remainder(h, 2 pi)|, exactly
        tr, tl = self.tau_r[:rows], self.tau_l[:rows]
        tau2 = tr * tr + tl * tl
        prev_r = np.vstack([st["_prev_r"][None, :], tr[:-1]])
        prev_l = np.vstack([st["_prev_l"][None, :], tl[:-1]])
        d = np.abs(tr - prev_r) + np.abs(tl - prev_l)  # the variation step k adds
        first_row = (k == 0)                          # the first sample adds no variation
        if not all_valid:
            hd = np.where(mask, hd, 0.0)
            tau2 = np.where(mask, tau2, 0.0)
        dv = np.where(mask & ~first_row, d, 0.0)
        # reaching phase (before the sums move: iae_out2 needs the running sum_e per row)
        w = self._w
        w[0] = st["_sum_e"]
        w[1:rows + 1] = e
        cum = np.add.accumulate(w[:rows + 1], axis=0)[1:]  # sum_e after each row
        for band, last_name in ((_BAND1, "_last_out1"), (_BAND2, "_last_out2")):
            out = (e > band) & mask
            last_row = np.where(out, rr[:, None], -1).max(axis=0)
            hit = last_row >= 0
            if hit.any():
                st[last_name][hit] = k0 + last_row[hit]
                if last_name == "_last_out2":
                    st["_iae_out2"][hit] = cum[last_row[hit], np.flatnonzero(hit)]
        inside = (e <= _BAND2) & mask
        entered_before = st["_entered2"].copy()
        entry_row = np.where(inside.any(axis=0), inside.argmax(axis=0), rows)
        counts = (rr[:, None] >= entry_row[None, :]) | entered_before[None, :]
        peak_rows = np.where(counts & mask, e, 0.0).max(axis=0)
        st["_entered2"] |= entry_row < rows
        np.fmax(st["_peak2"], np.where(st["_entered2"], peak_rows, 0.0), out=st["_peak2"])
        # steady state: k >= k_ss (variation for k > k_ss)
        kss = self._k_ss[None, :]
        in_ss = (kss >= 0) & (k >= kss) & mask
        if in_ss.any():
            e_ss = np.where(in_ss, e, 0.0)
            st["_ss_n"] += in_ss.sum(axis=0)
            self._seq_sum("_ss_sum_e", e_ss, rows)
            self._seq_sum("_ss_sum_e2", e_ss * e_ss, rows)
            np.fmax(st["_ss_max"], e_ss.max(axis=0), out=st["_ss_max"])
            self._seq_sum("_ss_tv", np.where(in_ss & (k > kss), d, 0.0), rows)
        # the whole-run sums
        self._seq_sum("_sum_e", e, rows)
        self._seq_sum("_sum_te", t * e, rows)
        self._seq_sum("_sum_e2", e * e, rows)
        self._seq_sum("_sum_heading", hd, rows)
        self._seq_sum("_sum_tau2", tau2, rows)
        self._seq_sum("_tv", dv, rows)
        np.fmax(st["_max_e"], e.max(axis=0), out=st["_max_e"])
        st["_n_sat"] += (self.sat[:rows] & mask).sum(axis=0)
        took = nvalid > 0
        st["_n"] += nvalid
        st["_first"] &= ~took
        last = np.maximum(nvalid - 1, 0)
        cols = np.arange(self.n)
        st["_prev_r"] = np.where(took, tr[last, cols], st["_prev_r"])
        st["_prev_l"] = np.where(took, tl[last, cols], st["_prev_l"])

    def accumulator(self, i: int) -> MetricsAccumulator:
        """Simulation i's state as a scalar ``MetricsAccumulator``."""
        acc = self._acc[i]
        st = self.state
        for name in self._FLOATS:
            setattr(acc, name, float(st[name][i]))
        for name in self._INTS:
            setattr(acc, name, int(st[name][i]))
        for name in self._BOOLS:
            setattr(acc, name, bool(st[name][i]))
        return acc

    def result(self, i: int) -> dict[str, float]:
        """``MetricsAccumulator.result()`` of simulation i."""
        return self.accumulator(i).result()
