"""Prototype (issue 11): the physics of a lockstep control step called from compiled code.

Times, in CPU seconds per robot-step, in one run on the nominal plant with
constant voltages: bare ``mujoco.mj_step`` (the floor), ``Batch.step`` from
Python once per control step (the engine's physics before the compiled loop), numba calling
``mj_step`` on one MjData per simulation, numba calling it on one shared MjData with each
simulation's integration state swapped in and out (``mj_setState`` / ``mj_getState``: the
engine's choice, ``twmr_mj.lockstep.fused``), and numba calling the C batch API ``mjb_step``
once per step.

    .venv/bin/python tools/proto_fused_physics.py [--nsim 15 128] [--steps 3000]
"""

from __future__ import annotations

import argparse
import ctypes
import time
from pathlib import Path

import llvmlite.binding as llvm
import mujoco
import numba
import numpy as np
from mujoco.batch import Batch

from twmr_mj.plant import Plant

LIB = str(Path(mujoco.__file__).parent / "libmujoco.so.4.0.1")
llvm.load_library_permanently(LIB)
_mj_step = numba.types.ExternalFunction("mj_step", numba.types.void(numba.types.intp,
                                                                     numba.types.intp))
_mjb_step = numba.types.ExternalFunction(
    "mjb_step", numba.types.intc(numba.types.intp, numba.types.intp, numba.types.intc,
                                 numba.types.intc, numba.types.intc))


@numba.njit(cache=True, nogil=True)
def loop_mj_step(models, datas, steps, substeps):  # type: ignore[no-untyped-def]
    for _ in range(steps):
        for i in range(models.shape[0]):
            for _s in range(substeps):
                _mj_step(models[i], datas[i])


_mj_getState = numba.types.ExternalFunction(
    "mj_getState", numba.types.void(numba.types.intp, numba.types.intp, numba.types.intp,
                                    numba.types.intc))
_mj_setState = numba.types.ExternalFunction(
    "mj_setState", numba.types.void(numba.types.intp, numba.types.intp, numba.types.intp,
                                    numba.types.intc))
SPEC = int(mujoco.mjtState.mjSTATE_INTEGRATION)


@numba.njit(cache=True, nogil=True)
def loop_one_data(model, data, rows, steps, substeps):  # type: ignore[no-untyped-def]
    """One MjData for all: each simulation's integration state in, mj_step, out."""
    for _ in range(steps):
        for i in range(rows.shape[0]):
            addr = rows.ctypes.data + i * rows.shape[1] * 8
            _mj_setState(model, data, addr, SPEC)
            for _s in range(substeps):
                _mj_step(model, data)
            _mj_getState(model, data, addr, SPEC)


@numba.njit(cache=True, nogil=True)
def loop_mjb_step(batch, steps, substeps):  # type: ignore[no-untyped-def]
    bad = 0
    for _ in range(steps):
        bad += _mjb_step(batch, 0, 0, substeps, 0)
    return bad


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--nsim", type=int, nargs="+", default=[15, 128])
    ap.add_argument("--steps", type=int, default=3000)
    args = ap.parse_args()
    lib = ctypes.CDLL(LIB)
    lib.mjb_makeBatch.restype = ctypes.c_void_p
    lib.mjb_makeBatch.argtypes = [ctypes.c_void_p, ctypes.c_int, ctypes.c_void_p,
                                  ctypes.c_char_p, ctypes.c_int]
    lib.mjb_deleteBatch.argtypes = [ctypes.c_void_p]
    plant = Plant()
    plant.data.ctrl[:] = (6.0, 5.0)
    mujoco.mj_forward(plant.model, plant.data)
    for n in args.nsim:
        res = {}
        # bare mj_step
        d = mujoco.MjData(plant.model)
        d.qpos[:] = plant.data.qpos
        d.ctrl[:] = (6.0, 5.0)
        c0 = time.process_time()
        for _ in range(args.steps * n // 100):
            mujoco.mj_step(plant.model, d, 100)
        res["bare mj_step"] = (time.process_time() - c0) / (args.steps * n // 100 * 100)
        # Batch.step from Python
        b = Batch(plant.model, n, 1, persistent=True)
        b.bind("qpos")[:] = plant.data.qpos
        b.bind("ctrl")[:] = (6.0, 5.0)
        b.forward()
        c0 = time.process_time()
        for _ in range(args.steps):
            b.step(nstep=1)
        res["Batch.step (Python)"] = (time.process_time() - c0) / (args.steps * n)
        # numba -> mj_step on own MjData per sim
        models = [plant.model] * n
        datas = []
        for _ in range(n):
            dd = mujoco.MjData(plant.model)
            dd.qpos[:] = plant.data.qpos
            dd.ctrl[:] = (6.0, 5.0)
            mujoco.mj_forward(plant.model, dd)
            datas.append(dd)
        ma = np.array([m._address for m in models], dtype=np.intp)
        da = np.array([x._address for x in datas], dtype=np.intp)
        loop_mj_step(ma, da, 1, 1)
        c0 = time.process_time()
        loop_mj_step(ma, da, args.steps, 1)
        res["numba -> mj_step"] = (time.process_time() - c0) / (args.steps * n)
        # numba -> one MjData, state rows swapped in and out
        one = mujoco.MjData(plant.model)
        rows = np.zeros((n, mujoco.mj_stateSize(plant.model, SPEC)))
        for i in range(n):
            mujoco.mj_getState(plant.model, datas[i], rows[i], SPEC)
        loop_one_data(plant.model._address, one._address, rows, 1, 1)
        c0 = time.process_time()
        loop_one_data(plant.model._address, one._address, rows, args.steps, 1)
        res["numba -> one MjData, state swapped"] = (time.process_time() - c0) / (args.steps * n)
        # numba -> mjb_step on a C batch
        cb = lib.mjb_makeBatch(ctypes.c_void_p(plant.model._address), n, None, None, 0)
        assert cb
        loop_mjb_step(cb, 1, 1)
        c0 = time.process_time()
        loop_mjb_step(cb, args.steps, 1)
        res["numba -> mjb_step (non-persistent)"] = (time.process_time() - c0) / (args.steps * n)
        lib.mjb_deleteBatch(ctypes.c_void_p(cb))
        floor = res["bare mj_step"]
        print(f"nsim {n}:")
        for k, v in res.items():
            print(f"  {k:<36} {v * 1e6:6.2f} us CPU / robot-step = {v / floor:.3f}x bare mj_step")


if __name__ == "__main__":
    main()
