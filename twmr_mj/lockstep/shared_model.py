"""One MjModel for a chunk's simulations, each simulation's values copied in before its step.

A sweep draws a plant per run, so a chunk of 128 runs had up to 128 models of about 20 KB of
buffer each, and ``mj_step`` went round them once per control step: their memory did not
stay in the core's 512 KB L2 cache, and the physics cost 1.3-1.4x the same steps on one model
(``tools/bench_batch.py --shared-model``). Here the simulations whose models differ only in
array fields and ``mjStatistic`` share one model (``hot``), and before simulation i steps,
:func:`twmr_mj.lockstep.fused.load_fields` copies the bytes in which its model differs from
the others' (a few hundred: masses, inertias, the constants ``mj_setConst`` derives from
them, wheel friction) into it. The values in the shared model are then exactly those of the
simulation's own model, so the step is the same, bit for bit.

A model that differs in ``mjOption`` (the integrator, the solver) keeps its own mjModel.
"""

from __future__ import annotations

import copy
import ctypes
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np

__all__ = ["STAT_FIELDS", "PhysicsPlan", "physics_plan"]

_OPT = tuple(k for k in dir(mujoco.MjOption) if not k.startswith("_"))
"""mjOption's fields, as the bindings name them."""
STAT_FIELDS = ("meaninertia", "meanmass", "meansize", "extent")
"""mjStatistic's scalars, in its order; ``center[3]`` follows them."""
_STAT_BYTES = 7 * 8
_GAP = 16
"""Differing byte ranges closer than this are copied as one."""


@dataclass
class PhysicsPlan:
    """What ``fused.run_steps`` needs of the chunk's models.

    Attributes:
        hot: the shared model (a copy: the chunk's own models stay as they are).
        addresses: (n,) each simulation's mjModel address (``hot``'s for a shared one).
        patch: ``fused.run_steps``' ``patch`` tuple (group, loaded, dst, off, size, values).
        models: the chunk's models, kept alive while their addresses are in use.
    """

    hot: mujoco.MjModel
    addresses: np.ndarray
    patch: tuple[np.ndarray, ...]
    models: Sequence[mujoco.MjModel]

    @property
    def n_bytes(self) -> int:
        """Bytes copied into the shared model when another group's values go in."""
        return int(self.patch[4].sum())


def _opt_equal(a: mujoco.MjModel, b: mujoco.MjModel) -> bool:
    return all(np.array_equal(getattr(a.opt, k), getattr(b.opt, k)) for k in _OPT)


def _stat_bytes(m: mujoco.MjModel) -> np.ndarray:
    vals = [float(getattr(m.stat, k)) for k in STAT_FIELDS] + [float(c) for c in m.stat.center]
    return np.frombuffer(np.array(vals, dtype=np.float64).tobytes(), dtype=np.uint8)


def _stat_address(m: mujoco.MjModel) -> int | None:
    """The address of ``m.stat`` (``center`` follows the four scalars), or None when the
    bindings' layout is not that (then a model that differs in it keeps its own)."""
    addr = int(m.stat.center.ctypes.data) - len(STAT_FIELDS) * 8
    raw = np.frombuffer(ctypes.string_at(addr, _STAT_BYTES), dtype=np.uint8)
    return addr if np.array_equal(raw, _stat_bytes(m)) else None


def _buffer_layout(m: mujoco.MjModel) -> tuple[str, int]:
    """(the array field at the start of the model's buffer, the bytes from its start to the
    end of the array field that ends last)."""
    spans = []
    for name in dir(m):
        a = getattr(m, name, None)
        if not name.startswith("_") and isinstance(a, np.ndarray) and a.nbytes:
            spans.append((int(a.ctypes.data), int(a.ctypes.data) + a.nbytes, name))
    first = min(spans)
    return first[2], max(s[1] for s in spans) - first[0]


def _buffer(m: mujoco.MjModel, first: str, span: int) -> np.ndarray:
    return np.frombuffer(ctypes.string_at(getattr(m, first).ctypes.data, span), dtype=np.uint8)


def _ranges(mask: np.ndarray) -> list[tuple[int, int]]:
    """[start, end) of the runs of True in ``mask``, runs closer than _GAP bytes merged."""
    idx = np.flatnonzero(mask)
    if idx.size == 0:
        return []
    breaks = np.flatnonzero(np.diff(idx) > _GAP)
    starts = np.concatenate(([idx[0]], idx[breaks + 1]))
    ends = np.concatenate((idx[breaks], [idx[-1]])) + 1
    return list(zip(starts.tolist(), ends.tolist(), strict=True))


def physics_plan(models: Sequence[mujoco.MjModel]) -> PhysicsPlan:
    """The shared model and the byte ranges each simulation's model puts in it.

    ``models[i]`` is simulation i's model (equal models may be one object); all of one
    structure (copies of one compiled model, fields changed in place).
    """
    distinct: dict[int, int] = {}
    for m in models:
        distinct.setdefault(id(m), len(distinct))
    uniq = list({id(m): m for m in models}.values())
    hot = copy.copy(uniq[0])
    first, span = _buffer_layout(hot)
    stat_at = _stat_address(hot)
    rows: list[np.ndarray] = []
    group_of: dict[int, int] = {}
    for u, m in enumerate(uniq):
        ok = (_opt_equal(m, hot) and _buffer_layout(m)[1] == span if u else True)
        stat = _stat_bytes(m)
        if ok and stat_at is None and not np.array_equal(stat, _stat_bytes(hot)):
            ok = False
        if ok:
            group_of[u] = len(rows)
            rows.append(np.concatenate((_buffer(m, first, span), stat)))
    table = np.array(rows)
    differs = (table != table[0]).any(axis=0)
    dst: list[int] = []
    off: list[int] = []
    size: list[int] = []
    cols: list[np.ndarray] = []
    at = 0
    base = int(getattr(hot, first).ctypes.data)
    for lo, hi, start in ((0, span, base), (span, span + _STAT_BYTES, (stat_at or 0) - span)):
        for a, b in _ranges(differs[lo:hi]):
            dst.append(start + lo + a)
            off.append(at)
            size.append(b - a)
            cols.append(table[:, lo + a:lo + b])
            at += b - a
    values = (np.ascontiguousarray(np.concatenate(cols, axis=1)) if cols
              else np.zeros((len(rows), 0), dtype=np.uint8))
    group = np.array([group_of.get(distinct[id(m)], -1) for m in models], dtype=np.int64)
    addresses = np.array([hot._address if g >= 0 else m._address
                          for g, m in zip(group.tolist(), models, strict=True)], dtype=np.intp)
    patch: tuple[Any, ...] = (group, np.zeros(1, dtype=np.int64), np.array(dst, dtype=np.intp),
                              np.array(off, dtype=np.int64), np.array(size, dtype=np.int64),
                              values)
    return PhysicsPlan(hot, addresses, patch, list(models))
