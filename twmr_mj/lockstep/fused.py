"""The lockstep loop's control steps and physics in one compiled call per block.

:func:`run_steps` runs control steps ``k_from <= k < k_to`` of every active simulation without
returning to Python: per step the events the Python loop handled (a run's duration ending,
the ``faults.nan_at`` NaN, the stops on a non-finite state and on the tracking-error bound),
one :func:`kernels.control_step` (unchanged: the same stages the classes' tests test), the
kinematic slip, and ``n_substeps`` calls to MuJoCo's C ``mj_step`` per simulation on its
model (the base model with the fields its plant changes: one shared ``mjModel`` into which
:func:`load_fields` copies the bytes that differ, ``shared_model``) and one shared
``mjData``, into which the simulation's state row (``mj_getState``'s integration state:
time, qpos, qvel, warm start, ctrl, applied forces) and warning counters are loaded before its
step and saved after it, as a non-persistent ``mujoco.batch.Batch`` does (the step depends on
nothing else: bit-identical to one MjData per simulation, which MuJoCo documents for its
batch and the tests check against the scalar loop). The engine calls it once per block of
1000 steps; what stays in Python is per block: noise rows, reference rows, metric folding,
the MuJoCo warning check, stop texts.

Why: with ``Batch.step`` and ``control_step`` called from Python every step, a step paid
about 8 us of Python loop body, 5 us of argument unboxing and ``Batch.step``'s own overhead
(1.1-1.3x a bare ``mj_step``); called from here, on one hot MjData, ``mj_step`` costs
1.04-1.09x a bare one at 128-512 simulations (one MjData per simulation: 1.13-1.32x, the
memory it touches), measured by ``tools/proto_fused_physics.py``.

The control arrays ``control_step`` reads and writes (qpos, qvel, ctrl, qfrc_applied,
xfrc_applied) are views of the state rows, as ``Batch.bind`` gives them.

MuJoCo errors (``mju_error``): the Python bindings turn them into exceptions; a bare C call
would end the process (MuJoCo's default handler prints the message and exits). While
:func:`errors_caught` is active, MuJoCo's global error handler is a compiled callback that
copies the message and ``longjmp``s back to the ``_setjmp`` in :func:`_guarded_step`
(declared ``returns_twice`` so LLVM keeps that frame valid; the pattern the bindings
themselves use), so the failing simulation stops with "MuJoCo error: <message>" and the
others go on, as with ``SimulationError``. One jump buffer per process, so one compiled loop
at a time per process (:func:`errors_caught` holds a lock).
"""

from __future__ import annotations

import contextlib
import ctypes
import functools
import math
import os
import tempfile
import threading
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import llvmlite.binding as llvm
import mujoco
import numba
import numpy as np
from llvmlite import ir
from numba import types
from numba.core import cgutils
from numba.extending import intrinsic

from twmr_mj.lockstep import kernels

__all__ = ["COMPILE_LOCK", "NWARN", "SPEC", "STOP_BOUND", "STOP_ERROR", "STOP_FINISHED",
           "STOP_NONFINITE", "compile_lock", "compiled_for", "errors_caught", "jump_buffer",
           "load_fields", "message_buffer", "run_steps", "run_steps_for", "state_segments",
           "timer_off", "warning_address"]

LIB = str(Path(mujoco.__file__).parent / f"libmujoco.so.{mujoco.__version__}")
llvm.load_library_permanently(LIB)  # before any cached kernel that calls into it is loaded

STOP_NONFINITE, STOP_BOUND, STOP_ERROR, STOP_FINISHED = 1, 2, 3, 4
"""``stop_kind`` codes: non-finite state, tracking-error bound, MuJoCo error, duration."""

MSG_LEN = 512
"""Bytes kept of a MuJoCo error message (with its NUL)."""

# void mj_step(const mjModel*, mjData*): pointers passed as integers (same registers, x86-64
# and aarch64 calling conventions)
_mj_step = types.ExternalFunction("mj_step", types.void(types.intp, types.intp))
_longjmp = types.ExternalFunction("longjmp", types.void(types.intp, types.intc))
_mj_resetData = types.ExternalFunction("mj_resetData", types.void(types.intp, types.intp))
# void mj_getState(const mjModel*, const mjData*, mjtNum* state, int sig), mj_setState alike
_mj_getState = types.ExternalFunction(
    "mj_getState", types.void(types.intp, types.intp, types.intp, types.intc))
_mj_setState = types.ExternalFunction(
    "mj_setState", types.void(types.intp, types.intp, types.intp, types.intc))
SPEC = int(mujoco.mjtState.mjSTATE_INTEGRATION)
"""The state a simulation's row holds (mj_getState order): what mj_step's result depends on."""
NWARN = 2 * int(mujoco.mjtWarning.mjNWARNING)
"""int32s of mjData.warning: (lastinfo, number) per warning."""

# the process's jump buffer (glibc's jmp_buf is 200 bytes on x86-64) and the message buffer
_JMP = np.zeros(128, dtype=np.int64)
_MSG = np.zeros(MSG_LEN, dtype=np.uint8)


@intrinsic
def _f64_ptr(typingctx, addr):  # type: ignore[no-untyped-def]
    """The address ``addr`` (an integer) as a float64 pointer."""
    sig = types.CPointer(types.float64)(addr)

    def codegen(context, builder, signature, args):  # type: ignore[no-untyped-def]
        return builder.inttoptr(args[0], context.get_value_type(types.CPointer(types.float64)))

    return sig, codegen


@intrinsic
def _u8_ptr(typingctx, addr):  # type: ignore[no-untyped-def]
    """The address ``addr`` (an integer) as a uint8 pointer."""
    sig = types.CPointer(types.uint8)(addr)

    def codegen(context, builder, signature, args):  # type: ignore[no-untyped-def]
        return builder.inttoptr(args[0], context.get_value_type(types.CPointer(types.uint8)))

    return sig, codegen


@intrinsic
def _setjmp(typingctx, addr):  # type: ignore[no-untyped-def]
    """C ``_setjmp(addr)``, declared ``returns_twice``."""
    sig = types.intc(addr)

    def codegen(context, builder, signature, args):  # type: ignore[no-untyped-def]
        i8p = ir.IntType(8).as_pointer()
        fn = cgutils.get_or_insert_function(builder.module, ir.FunctionType(ir.IntType(32),
                                                                            [i8p]), "_setjmp")
        fn.attributes.add("returns_twice")
        return builder.call(fn, [builder.inttoptr(args[0], i8p)])

    return sig, codegen


_jit = numba.njit(cache=True, error_model="numpy", nogil=True)


@_jit
def _guarded_step(m, d, nstep, jmp):  # type: ignore[no-untyped-def]
    """``nstep`` mj_step calls; 1 if MuJoCo raised an error (the handler jumped back here)."""
    if _setjmp(jmp) != 0:
        return 1
    for _ in range(nstep):
        _mj_step(m, d)
    return 0


@functools.cache
def _handler() -> Any:
    """The compiled error callback (not cached on disk: it holds this process's buffers'
    addresses)."""
    jmp, msg_addr = _JMP.ctypes.data, _MSG.ctypes.data

    @numba.cfunc(types.void(types.CPointer(types.uint8)))
    def on_error(msg):  # type: ignore[no-untyped-def]
        buf = _u8_ptr(msg_addr)
        i = 0
        while i < MSG_LEN - 1 and msg[i] != 0:
            buf[i] = msg[i]
            i += 1
        buf[i] = 0
        _longjmp(jmp, 1)

    return on_error


def jump_buffer() -> int:
    """The address of this process's jump buffer (``run_steps``'s ``phys``)."""
    return int(_JMP.ctypes.data)


def message_buffer() -> int:
    """The address of the buffer the error callback copies MuJoCo's message into."""
    return int(_MSG.ctypes.data)


_LOCK = threading.Lock()
"""One compiled loop per process at a time: the jump buffer and MuJoCo's handler are
process-wide (threads of one process, e.g. a threaded Dask worker, take turns)."""


@contextlib.contextmanager
def errors_caught() -> Iterator[None]:
    """MuJoCo's global error handler is :func:`_handler`'s callback inside the block (the
    bindings' own calls set a thread-local handler, which takes precedence), one thread of
    the process at a time."""
    cb = _handler()
    with _LOCK:
        slot = ctypes.c_void_p.in_dll(ctypes.CDLL(LIB), "mju_user_error")
        old = slot.value
        slot.value = cb.address
        try:
            yield
        finally:
            slot.value = old


@contextlib.contextmanager
def timer_off() -> Iterator[None]:
    """MuJoCo's ``mjcb_time`` is NULL inside the block, so ``mj_step`` reads no clock.

    The bindings set it to a callback of theirs (``mujoco.get_mjcb_time()`` still says None)
    that ``mj_step`` calls at each of its stages for ``mjData.timer``: about 30 clock reads
    per step, 7-10 % of a step of this robot (``tools/bench_batch.py``'s ``mj_step without
    the timer``). Nothing here reads the timers; the physics does not depend on them."""
    slot = ctypes.c_void_p.in_dll(ctypes.CDLL(LIB), "mjcb_time")
    old = slot.value
    slot.value = None
    try:
        yield
    finally:
        slot.value = old


def warning_address(data: mujoco.MjData) -> int:
    """The address of ``data.warning`` (mjWarningStat[mjNWARNING]: int lastinfo, number)."""
    return int(data.warning.lastinfo.ctypes.data)


@intrinsic
def _i32_ptr(typingctx, addr):  # type: ignore[no-untyped-def]
    """The address ``addr`` (an integer) as an int32 pointer."""
    sig = types.CPointer(types.int32)(addr)

    def codegen(context, builder, signature, args):  # type: ignore[no-untyped-def]
        return builder.inttoptr(args[0], context.get_value_type(types.CPointer(types.int32)))

    return sig, codegen


@intrinsic
def _memcpy(typingctx, dst, src, nbytes):  # type: ignore[no-untyped-def]
    """C ``memcpy(dst, src, nbytes)`` on addresses given as integers (LLVM's intrinsic)."""
    sig = types.void(dst, src, nbytes)

    def codegen(context, builder, signature, args):  # type: ignore[no-untyped-def]
        i8p = ir.IntType(8).as_pointer()
        cgutils.raw_memcpy(builder, builder.inttoptr(args[0], i8p),
                           builder.inttoptr(args[1], i8p), args[2], 1)
        return context.get_dummy_value()

    return sig, codegen


@_jit
def load_fields(g, patch):  # type: ignore[no-untyped-def]
    """Group ``g``'s model values into the shared model (``patch``, :func:`run_steps`'s),
    unless they are the ones it holds."""
    _group, loaded, dst, off, size, values = patch
    if loaded[0] == g:
        return
    src = values.ctypes.data + g * values.shape[1]
    for f in range(dst.shape[0]):
        _memcpy(dst[f], src + off[f], size[f])
    loaded[0] = g


_STATE_ARRAYS = {"QPOS": "qpos", "QVEL": "qvel", "ACT": "act", "WARMSTART": "qacc_warmstart",
                 "CTRL": "ctrl", "QFRC_APPLIED": "qfrc_applied",
                 "XFRC_APPLIED": "xfrc_applied", "MOCAP_POS": "mocap_pos",
                 "MOCAP_QUAT": "mocap_quat", "USERDATA": "userdata", "PLUGIN": "plugin_state"}
"""mjData's float64 array of each mjtState element (``mj_stateElemPtr``'s), by element name."""


def state_segments(model: mujoco.MjModel, data: mujoco.MjData) -> np.ndarray:
    """(S, 3) int64: for each non-empty element of the SPEC state, (its address in ``data``,
    its byte offset in a state row, its bytes), so that a row goes in and out of ``data`` by
    S memcpy (:func:`_physics`) instead of ``mj_setState``/``mj_getState``, whose per-element
    size and pointer lookups were 3.5 % of the engine's time (perf, the spiral sweep).

    ``time`` is the double before ``energy`` in mjData (mujoco.h); an element the table
    does not know, or a copy that does not give exactly what ``mj_getState`` and
    ``mj_setState`` give on random rows, and the result is empty: the caller then keeps
    MuJoCo's functions."""
    empty = np.zeros((0, 3), dtype=np.int64)
    elements = sorted((int(getattr(mujoco.mjtState, f"mjSTATE_{name}")), name)
                      for name in [*_STATE_ARRAYS, "TIME", "HISTORY", "EQ_ACTIVE", "PLASTIC"])
    if sum(bit for bit, _ in elements) != SPEC:
        return empty  # SPEC has an element this table does not know
    segs = []
    at = 0
    for bit, name in elements:
        n = mujoco.mj_stateSize(model, bit)
        if n == 0:
            continue
        if name == "TIME":
            addr = int(data.energy.ctypes.data) - 8
        elif name in _STATE_ARRAYS:
            addr = int(getattr(data, _STATE_ARRAYS[name]).ctypes.data)
        else:
            return empty  # an element stored other than as mjtNum (eq_active) or unknown
        segs.append((addr, at * 8, n * 8))
        at += n
    size = mujoco.mj_stateSize(model, SPEC)
    if at != size:
        return empty
    out = np.array(segs, dtype=np.int64)
    rng = np.random.default_rng(0)
    row, got = rng.standard_normal(size), np.zeros(size)
    mujoco.mj_setState(model, data, row, SPEC)  # MuJoCo's in, ours out
    for addr, off, nbytes in segs:
        ctypes.memmove(got.ctypes.data + off, addr, nbytes)
    ok = np.array_equal(got, row)
    row = rng.standard_normal(size)  # ours in, MuJoCo's out
    for addr, off, nbytes in segs:
        ctypes.memmove(addr, row.ctypes.data + off, nbytes)
    mujoco.mj_getState(model, data, got, SPEC)
    ok = ok and np.array_equal(got, row)
    mujoco.mj_resetData(model, data)
    return out if ok else empty


@_jit
def _rows_in(segs, row):  # type: ignore[no-untyped-def]
    for s in range(segs.shape[0]):
        _memcpy(segs[s, 0], row + segs[s, 1], segs[s, 2])


@_jit
def _rows_out(segs, row):  # type: ignore[no-untyped-def]
    for s in range(segs.shape[0]):
        _memcpy(row + segs[s, 1], segs[s, 0], segs[s, 2])


@_jit
def _physics(i, models, data, warn_addr, state, warns, nstep, jmp, patch,
             segs):  # type: ignore[no-untyped-def]
    """Simulation i's model values (when it runs on the shared model), state row and warning
    counters into the shared MjModel and MjData, ``nstep`` mj_step on its model, and back; 1
    on a MuJoCo error (the row keeps the state before the step; the MjData, whose stack the
    error left unbalanced, is reset). ``segs``: :func:`state_segments`' (empty: MuJoCo's
    mj_setState / mj_getState move the row)."""
    row = state.ctypes.data + i * state.shape[1] * 8
    m = models[i]
    g = patch[0][i]
    if g >= 0:
        load_fields(g, patch)
    direct = segs.shape[0] > 0
    if direct:
        _rows_in(segs, row)
    else:
        _mj_setState(m, data, row, SPEC)
    w = _i32_ptr(warn_addr)
    for c in range(warns.shape[1]):
        w[c] = warns[i, c]
    if _guarded_step(m, data, nstep, jmp):
        _mj_resetData(m, data)
        return 1
    if direct:
        _rows_out(segs, row)
    else:
        _mj_getState(m, data, row, SPEC)
    for c in range(warns.shape[1]):
        warns[i, c] = w[c]
    return 0


@_jit
def run_steps(k_from, k_to, k0, dt, est, plant, sense, any_arrived, scratch_rows, flag_rows,
              ekf, outer, ref, slices, inner_first, inner, act, rows, bad, phys, events,
              stops):  # type: ignore[no-untyped-def]
    """Control steps k_from <= k < k_to (rows k - k0 of the block) of the engine's loop.

    ``plant``, ``scratch_rows``, ``flag_rows``, ``ekf``, ``outer``, ``ref``, ``slices``,
    ``act``, ``rows``, ``bad``: :func:`kernels.control_step`'s; ``sense`` its ``sense``
    without the per-step ``have`` flag, which is ``any_arrived[j]``; ``inner_first`` the
    inner loops' arguments for step 0 (no s_dot yet), ``inner`` for the later steps.
    ``phys`` = (mjModel addresses (n,), the shared mjData's address, its warning array's
    (:func:`warning_address`), the state rows (n, mj_stateSize(SPEC)) of which ``plant``'s qpos
    ... xfrc_applied are views, the warning counters (n, NWARN) int32, n_substeps, jump buffer
    address, message buffer address, ``patch``, ``segs``). ``patch`` = (group (n,) int64: the
    row of ``values`` simulation i's model takes, its mjModel address then the shared model's,
    or -1 for a model of its own; loaded (1,) int64, the group the shared model holds; dst (F,)
    intp, off, size (F,) int64: the byte ranges of the shared model that differ between groups
    and their offsets in a row; values (G, B) uint8), as ``shared_model.physics_plan`` builds
    it; ``segs``, :func:`state_segments`'). ``events`` = (n_steps (n,), nan_k (n,) the step of
    the NaN fault or -1, slip (6, n) as ``Scenario.slip_disturbance``, has_slip_x, has_slip_y,
    slip_dx, slip_dy (n,) [m per step], q_good (n, nq) the last finite qpos). ``stops`` =
    (stop_kind, stop_k, valid (n,), err_dx, err_dy (n,) x_r - x, y_r - y at a bound stop,
    messages (n, MSG_LEN) uint8). Returns the step at which it ended: k_to, or the step at which
    no simulation was left.
    """
    qpos, qvel, a, dof_r = plant[0], plant[1], plant[5], plant[6]
    active = flag_rows[3]
    models, data, warn_addr, state, warns, nstep, jmp, msg_addr, patch, segs = phys
    n_steps, nan_k, sd, has_slip_x, has_slip_y, slip_dx, slip_dy, q_good = events
    stop_kind, stop_k, valid, err_dx, err_dy, messages = stops
    has_enc, enc_r, enc_l, half_r, r_over_2l, arrived, nx, ny, nth = sense
    n = qpos.shape[0]
    nq = qpos.shape[1]
    for k in range(k_from, k_to):
        j = k - k0
        t = k * dt
        left = 0
        for i in range(n):
            if active[i] and n_steps[i] == k:  # a run of a shorter duration ends here
                active[i] = False
                valid[i] = j
                stop_kind[i] = STOP_FINISHED
                stop_k[i] = k
            if active[i]:
                left += 1
                if nan_k[i] == k:
                    qvel[i, dof_r] = math.nan
        if left == 0:
            return k
        step_sense = (has_enc, enc_r, enc_l, half_r, r_over_2l, any_arrived[j], arrived, nx,
                      ny, nth)
        # ``predict`` a bool computed, not the constants False / True: numba would type those
        # as two literals and compile control_step (and control_command) once for each, and a
        # third time for the plain bool of envs.vector's call
        predict = k != 0
        if k == 0:
            n_bad = kernels.control_step(j, t, predict, est, plant, step_sense, scratch_rows,
                                         flag_rows, ekf, outer, ref, slices, inner_first, act,
                                         rows, bad)
        else:
            n_bad = kernels.control_step(j, t, predict, est, plant, step_sense, scratch_rows,
                                         flag_rows, ekf, outer, ref, slices, inner, act, rows,
                                         bad)
        if n_bad:
            left = 0
            for i in range(n):
                if bad[i] == 1:  # non-finite state: back to the last finite one
                    active[i] = False
                    stop_kind[i] = STOP_NONFINITE
                    stop_k[i] = k
                    valid[i] = j
                    for c in range(nq):
                        qpos[i, c] = q_good[i, c]
                    qvel[i] = 0.0
                elif bad[i] == 2:  # the tracking-error bound
                    active[i] = False
                    stop_kind[i] = STOP_BOUND
                    stop_k[i] = k
                    valid[i] = j + 1
                    err_dx[i] = ref[0, j, i] - qpos[i, a]
                    err_dy[i] = ref[1, j, i] - qpos[i, a + 1]
                if active[i]:
                    left += 1
            if left == 0:
                return k
        for i in range(n):
            if not active[i]:
                continue
            for c in range(nq):
                q_good[i, c] = qpos[i, c]
            # kinematic slip: the chassis moves by (vx dt, vy dt) inside its window
            if has_slip_x and sd[1, i] <= t and t <= sd[2, i] and sd[0, i] != 0:
                qpos[i, a] = qpos[i, a] + slip_dx[i]
            if has_slip_y and sd[4, i] <= t and t <= sd[5, i] and sd[3, i] != 0:
                qpos[i, a + 1] = qpos[i, a + 1] + slip_dy[i]
            if _physics(i, models, data, warn_addr, state, warns, nstep, jmp, patch, segs):
                active[i] = False
                stop_kind[i] = STOP_ERROR
                stop_k[i] = k
                valid[i] = j + 1
                src = _u8_ptr(msg_addr)
                for c in range(messages.shape[1]):
                    messages[i, c] = src[c]
    return k_to


PLANT_ARG = 5
"""The index of ``plant`` in :func:`run_steps`' arguments."""


def _any_layout(ty: types.Type) -> types.Type:
    """``ty`` with its arrays typed ``'A'`` (any strides), tuples element by element."""
    if isinstance(ty, types.Array):
        return ty.copy(layout="A")
    if isinstance(ty, types.BaseTuple):
        return types.Tuple([_any_layout(t) for t in ty])  # type: ignore[attr-defined]
    return ty


COMPILE_LOCK = "twmr_mj-compile.lock"
"""The lock file in the kernels' cache folder (:func:`compile_lock`)."""


@contextlib.contextmanager
def compile_lock(kernel: Any) -> Iterator[None]:
    """Hold the machine's lock on compiling ``kernel`` (an advisory ``flock`` on
    :data:`COMPILE_LOCK` in numba's cache folder of the kernel): processes that start a batch
    together on a cold cache (a pool's workers, a Dask cluster's, pytest-xdist's) compile it
    one at a time, and the next one loads what the first wrote (about 1 s) instead of
    compiling it again (about 30 s of CPU). Without ``fcntl`` or a writable folder there is
    no lock."""
    try:
        import fcntl
    except ImportError:  # pragma: no cover - not POSIX
        yield
        return
    folder = Path(getattr(getattr(kernel, "_cache", None), "_cache_path", None)
                  or tempfile.gettempdir())
    try:
        folder.mkdir(parents=True, exist_ok=True)
        fd = os.open(folder / COMPILE_LOCK, os.O_RDWR | os.O_CREAT, 0o666)
    except OSError:  # a folder this user cannot write: compile without the lock
        yield
        return
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        yield
    finally:
        os.close(fd)  # and with it the lock


def compiled_for(kernel: Any, args: tuple[Any, ...], plant_arg: int) -> Any:
    """``kernel`` (a numba dispatcher) compiled, or loaded from the cache, for ``args`` with
    the state views in ``args[plant_arg]`` typed ``'A'`` whatever their strides; call the
    result with arguments of the types of ``args`` only (it is the compiled entry point: it
    does not check them). A compile holds :func:`compile_lock`.

    Why: the views of qpos ... xfrc_applied in the (n, state) rows are strided for n > 1 and
    contiguous for n = 1, and numba compiles a function once per argument layout: a chunk of
    one simulation (a timestep group of one, a sweep's last chunk) compiled the whole loop a
    second time, about 15 s of CPU more in every process with a cold cache (measured
    2026-12-22: 27.8 s for n = 1, then 14.2 s for n = 2; now 30 s, then 0). An ``'A'`` array
    is indexed through its strides, so a contiguous one passes as it is."""
    sig = [numba.typeof(a) for a in args]
    sig[plant_arg] = _any_layout(sig[plant_arg])
    done = kernel.overloads.get(tuple(sig))
    if done is not None:
        return done.entry_point
    with compile_lock(kernel):
        return kernel.compile(tuple(sig))


def run_steps_for(args: tuple[Any, ...]) -> Any:
    """:func:`run_steps` for ``args`` (:func:`compiled_for`: one layout of the state views)."""
    return compiled_for(run_steps, args, PLANT_ARG)
