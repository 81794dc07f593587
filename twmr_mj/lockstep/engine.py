"""The lockstep loop: N scenario runs stepped together in compiled code, mirroring ``loop.run``.

One control step for all simulations at once (the scalar ``loop.run`` step, same order)::

    pose from qpos (atan2 of the quaternion) -> non-finite check -> encoders (+ noise)
      -> odometry (v, w) -> pose measurement (noise, dropouts, outliers) -> EKF predict
      [+ update] -> backstepping (eq 4.18) -> inner loop per controller slice (BSMC eq 4.31,
      BFSMC eq 4.42, PI) -> disturbances (eq 5.4 torque, chassis force) -> actuator (voltage
      eq 3.46 inverted and clipped, or ideal torque clipped to the traction limit) -> metrics
      rows -> tracking-error bound -> kinematic slip -> mj_step x n_substeps per simulation

The steps of a block of 1000 run in one compiled call (``fused.run_steps``: the step above is
``kernels.control_step``, the physics MuJoCo's C ``mj_step`` on each simulation's model
values, copied into one shared MjModel (``shared_model``), its state row swapped into one
shared MjData, MuJoCo's timer clock off); per block, Python draws the noise
rows, samples the references (each reference once, ``sample_array``), folds the metrics and
checks MuJoCo's warnings.

Everything that varies per run is per simulation: gains, seeds, initial offsets, references
(simulations are sorted by controller and reference so each is a contiguous slice),
disturbances, wheel friction (``dof_frictionloss``), plant parameters (every model field in
which the run's compiled model differs from the base model is copied into its model, so each
simulation runs exactly the model the scalar path compiles, with its mjStatistic;
``mj_setConst`` is not called because the copied fields already are the compiled constants;
simulations with equal models share one), torque mode, faults, estimator and pose rate.
Simulations of one chunk share physics_dt, n_substeps and the robot; ``run_batch`` groups
the scenarios by them and runs the groups one after the other, in chunks of at most ``nsim``
(memory is flat: no traces, one chunk's buffers at a time). Which fields may differ is
``mujoco.batch.MODEL_FIELDS``'s list (the fields a ``mujoco.batch.Batch`` can expand), so the
models stay of one structure.

Runs that stop (non-finite state, tracking error over ``limits.max_error``, a MuJoCo warning,
a MuJoCo error, caught per simulation: ``fused``) are masked out and reported alone; the
others go on. Results equal ``loop.run``'s bit for bit (``tests/test_lockstep_engine.py``,
``tests/test_lockstep_fused.py``): the transcendentals numpy computes differently from
``math`` (atan2, tanh) go through the C library's, and ``math.hypot`` through
``kernels.hypot``, a port of CPython's own algorithm.
"""

from __future__ import annotations

import copy
import functools
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import mujoco
import numpy as np
from mujoco.batch import MODEL_FIELDS

from twmr_mj.angles import yaw_from_quat_wxyz
from twmr_mj.controllers.adaptive import make_adaptive
from twmr_mj.controllers.sliding import NominalModel
from twmr_mj.ground import Ground
from twmr_mj.lockstep import fused, kernels
from twmr_mj.lockstep.controllers import (
    BatchedABFSMC,
    BatchedABSMC,
    BatchedBackstepping,
    BatchedBFSMC,
    BatchedBSMC,
    BatchedFuzzyTerm,
    BatchedPI,
)
from twmr_mj.lockstep.estimator import BatchedEKF
from twmr_mj.lockstep.metrics import BatchedMetrics
from twmr_mj.lockstep.shared_model import STAT_FIELDS, physics_plan
from twmr_mj.lockstep.streams import StepStreams
from twmr_mj.loop import traction_limit
from twmr_mj.params import RobotParams
from twmr_mj.plant import build_model, compiled_model
from twmr_mj.scenario import Scenario

__all__ = ["BatchInputError", "BatchRunResult", "run_batch", "run_tasks"]

BLOCK = 1000
"""Control steps per block: reference evaluation, noise rows, metric folding (loop.REF_BLOCK)."""


class BatchInputError(ValueError):
    """Input the batch engine cannot run (one line, raised before anything runs)."""


@dataclass
class BatchRunResult:
    """One run's outcome, as ``loop.run`` reports it (no trace).

    Attributes:
        scenario: the scenario.
        metrics: ``loop.RunResult.metrics``.
        counts: ``loop.RunResult.counts``.
        completed: False if the run stopped early.
        stop_reason: why ("" if completed), the scalar loop's text.
        t_stop: simulated time reached [s] (``RunDiverged.t``; the duration if completed).
    """

    scenario: Scenario
    metrics: dict[str, float]
    counts: dict[str, int]
    completed: bool = True
    stop_reason: str = ""
    t_stop: float = 0.0
    extra: dict[str, Any] = field(default_factory=dict)


# ---- model per simulation ------------------------------------------------------------------
_FIELDS_CACHE_SIZE = 512
"""Plants whose differing fields are kept (more than a chunk holds: run_batch checks every
plant before the chunks run, which then read them again; each entry is a few small arrays)."""


@functools.lru_cache(maxsize=8)
def _field_bytes(params: RobotParams, ground: Ground | None = None
                 ) -> dict[str, tuple[tuple[int, ...], bytes]]:
    """Every array field of ``params``'s compiled model (with ``ground``): name -> (shape,
    bytes)."""
    m = compiled_model(params, ground=ground)
    out = {}
    for name in dir(m):
        a = getattr(m, name, None)
        if not name.startswith("_") and isinstance(a, np.ndarray):
            out[name] = (a.shape, a.tobytes())
    return out


@functools.lru_cache(maxsize=_FIELDS_CACHE_SIZE)
def _model_fields(base: RobotParams, other: RobotParams, ground: Ground | None = None
                  ) -> tuple[tuple[str, np.ndarray], ...]:
    """The model fields in which ``other``'s compiled model differs from ``base``'s, with
    ``other``'s values (read-only copies): one compile of ``other`` per pair, a bounded cache
    (a sweep draws a new plant per run; its controllers share it, one after the other).

    Raises BatchInputError if one of them cannot be given per-simulation values."""
    if other == base:
        return ()
    m0 = compiled_model(base, ground=ground)  # read only; ground: a scenario's [ground]
    m1 = compiled_model(other, ground=ground)
    out = []
    for name, (shape, raw) in _field_bytes(base, ground).items():
        b = getattr(m1, name)
        # equal bytes (most of the ~500 fields are), else numpy's test (NaN == NaN)
        if b.shape == shape and b.tobytes() == raw:
            continue
        a = getattr(m0, name)
        if a.shape != b.shape or not np.array_equal(a, b, equal_nan=True):
            if name not in MODEL_FIELDS or a.shape != b.shape:
                raise BatchInputError(f"plant parameters {other} change model field "
                                      f"{name!r}, which mujoco.batch cannot expand")
            value = np.array(b)
            value.flags.writeable = False
            out.append((name, value))
    for name in ("timestep", "gravity", "integrator"):
        if not np.array_equal(np.asarray(getattr(m0.opt, name)),
                              np.asarray(getattr(m1.opt, name))):
            raise BatchInputError(f"plant parameters {other} change opt.{name}")
    return tuple(out)


# ---- public API ----------------------------------------------------------------------------
def run_batch(scenarios: Sequence[Scenario], *, nthread: int = 1, nsim: int = 512,
              plant_params: RobotParams | Sequence[RobotParams | None] | None = None,
              physics: str = "mujoco",
              on_progress: Callable[[float], None] | None = None) -> list[BatchRunResult]:
    """Run scenarios in lockstep; one result per scenario, in order.

    Args:
        scenarios: the runs.
        nthread: accepted for compatibility (>= 1); the steps run on the calling thread
            (parallel work: one batch per worker process, ``--workers``).
        nsim: simulations per Batch at most (chunks of at most this many; >= 1).
        plant_params: the MuJoCo plants' parameters: one set for all, one per scenario
            (None entries: the scenario's own), or None (``Scenario.plant_params()``).
        physics: ``"mujoco"`` only (the analytic plant is a scalar-loop feature).
        on_progress: called every ``BLOCK`` control steps with the runs' worth of work done
            since the last call (a chunk of n runs over k steps reports n * BLOCK / k per
            block), for a progress bar; its sum is at most the number of scenarios.

    Raises:
        BatchInputError: nsim or nthread < 1, physics not mujoco, plant_params of the wrong
            length, or plant parameters whose model cannot share a Batch.
    """
    scs = list(scenarios)
    if isinstance(nsim, bool) or not isinstance(nsim, int) or nsim < 1:
        raise BatchInputError(f"nsim = {nsim!r}: expected an integer >= 1")
    if isinstance(nthread, bool) or not isinstance(nthread, int) or nthread < 1:
        raise BatchInputError(f"nthread = {nthread!r}: expected an integer >= 1")
    if physics != "mujoco":
        raise BatchInputError(f"physics = {physics!r}: the batch engine runs the MuJoCo plant "
                              "only; use loop.run(physics='analytic') for the analytic one")
    for sc in scs:  # issue 16: the onboard sensors and the arena are scalar-loop features
        if sc.estimator == "fused" or sc.scene != "plain":
            raise BatchInputError(f"{sc.name}: estimator = {sc.estimator!r}, scene = "
                                  f"{sc.scene!r}: the batch engine runs the pose EKF on the "
                                  "plain floor only; run it with --engine pool (loop.run)")
    if plant_params is None or isinstance(plant_params, RobotParams):
        pps = [plant_params or sc.plant_params() for sc in scs]
    else:
        given = list(plant_params)
        if len(given) != len(scs):
            raise BatchInputError(f"plant_params: {len(given)} sets for {len(scs)} scenarios")
        pps = [p or sc.plant_params() for p, sc in zip(given, scs, strict=True)]
    # groups that can share a Batch: same physics timestep, substeps and robot (the
    # controllers' nominal model and the actuator constants are per chunk), and the same
    # [ground] (its geoms and bodies change the model's structure)
    groups: dict[tuple[float, int, RobotParams, Ground | None], list[int]] = {}
    for i, sc in enumerate(scs):
        key = (sc.physics_dt, sc.n_substeps, sc.nominal_params(), sc.ground)
        groups.setdefault(key, []).append(i)
    for idx in groups.values():  # fail before anything runs
        for i in idx:
            _model_fields(pps[idx[0]], pps[i], scs[i].ground)
    results: list[BatchRunResult | None] = [None] * len(scs)
    for idx in groups.values():
        # contiguous slices per controller and reference inside a chunk
        idx = sorted(idx, key=lambda i: (scs[i].controller, _ref_key(scs[i])))
        for start in range(0, len(idx), nsim):
            part = idx[start:start + nsim]
            out = _Chunk([scs[i] for i in part], [pps[i] for i in part], pps[idx[0]],
                         nthread).run(on_progress)
            for i, r in zip(part, out, strict=True):
                results[i] = r
    return [r for r in results if r is not None]


def run_tasks(tasks: Sequence[Any], nthread: int = 1, nsim: int = 512,
              on_progress: Callable[[float], None] | None = None) -> list[Any]:
    """``[twmr_mj.tuning.batch.run_task(t) for t in tasks]`` on the batch engine.

    Each ``RunOutcome`` carries the same metrics, ``completed``, ``t_stop``, ``reason`` and
    ``counts`` as ``run_task``'s; ``wall`` is the chunk's wall time shared out per run.
    ``on_progress`` (runs' worth of work done, as in :func:`run_batch`) adds up to exactly
    ``len(tasks)`` by the return.
    """
    import os
    import resource
    import time

    from twmr_mj.scenario import from_dict
    from twmr_mj.tuning.batch import RunOutcome, _fixed_mmap_threshold

    _fixed_mmap_threshold()
    scs = [from_dict(t.scenario, f"<task {t.tag!r}>") for t in tasks]
    t0 = time.perf_counter()
    reported = [0.0]

    def count(runs: float) -> None:
        reported[0] += runs
        assert on_progress is not None
        on_progress(runs)

    res = run_batch(scs, nthread=nthread, nsim=nsim,
                    plant_params=[t.plant_params for t in tasks],
                    on_progress=None if on_progress is None else count)
    if on_progress is not None and len(tasks) > reported[0]:
        on_progress(len(tasks) - reported[0])  # the runs that ended before their last block
    wall = (time.perf_counter() - t0) / max(1, len(tasks))
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return [RunOutcome(metrics=dict(r.metrics), completed=r.completed, t_stop=float(r.t_stop),
                       duration=sc.duration, max_error_bound=sc.max_error, reason=r.stop_reason,
                       tag=t.tag, wall=wall, worker=os.getpid(), worker_peak_rss_kb=rss,
                       counts=dict(r.counts))
            for t, sc, r in zip(tasks, scs, res, strict=True)]


_EST_CODE = {"truth": 0, "measurement": 1, "ekf": 2}


def _inner_args(inners: list[tuple[Any, int, int]], first: bool) -> tuple[Any, ...]:
    """``kernels.control_step``'s ``inner``: (has_prev, F, I, B, scalars) of the BSMC, BFSMC,
    PI, ABSMC and ABFSMC loops of the chunk, an empty loop of that kind where the chunk has
    none (the kernel's argument types stay the same)."""
    by_kind = {type(inner): inner for inner, _, _ in inners}
    dt = inners[0][0].dt
    out = []
    for kind in _INNER_KINDS:
        inner = by_kind.get(kind) or _empty_inner(kind, dt)
        out.append((not first, inner._F, inner._I, inner._B, inner._scalars))
    return tuple(out)


_INNER_KINDS = (BatchedBSMC, BatchedBFSMC, BatchedPI, BatchedABSMC, BatchedABFSMC)
"""The inner loops of ``kernels.control_step``, in its ``slices`` / ``inner`` order."""


def _empty_inner(kind: type, dt: float) -> Any:
    if kind in (BatchedABSMC, BatchedABFSMC):
        return kind([], dt)
    if kind is BatchedBSMC:
        return BatchedBSMC([], [], [], [], [], dt)
    if kind is BatchedBFSMC:
        return BatchedBFSMC([], [], BatchedFuzzyTerm([], [], []), BatchedFuzzyTerm([], [], []),
                            dt)
    return BatchedPI([], [], [], [], dt)


def _ref_key(sc: Scenario) -> tuple[str, tuple[tuple[str, Any], ...]]:
    return sc.trajectory, tuple(sorted((k, repr(v)) for k, v in sc.trajectory_params.items()))


def _contiguous(values: Sequence[Any]) -> list[tuple[Any, int, int]]:
    """Runs of equal values: (value, start, end)."""
    out: list[tuple[Any, int, int]] = []
    for i, v in enumerate(values):
        if out and out[-1][0] == v:
            out[-1] = (v, out[-1][1], i + 1)
        else:
            out.append((v, i, i + 1))
    return out


def _col(values: Sequence[float]) -> np.ndarray:
    return np.array([float(v) for v in values], dtype=np.float64)


class _Chunk:
    """One chunk of compatible runs: build, step, finish."""

    def __init__(self, scs: list[Scenario], pps: list[RobotParams], base: RobotParams,
                 nthread: int) -> None:
        self.scs, self.pps = scs, pps
        self.n = len(scs)
        sc0 = scs[0]
        self.dt = dt = sc0.control_dt
        if any(sc.control_dt != dt for sc in scs):
            raise BatchInputError("scenarios of one Batch need the same control_dt")
        self.ground = ground = sc0.ground  # one per chunk (run_batch groups by it)
        model = build_model(base, ground=ground)
        if abs(model.opt.timestep - sc0.physics_dt) > 0:
            model.opt.timestep = sc0.physics_dt
        m = model
        self.a = int(m.jnt_qposadr[m.joint("root").id])
        self.dof_r, self.dof_l = (int(m.jnt_dofadr[m.joint(f"wheel_{s}").id])
                                  for s in ("right", "left"))
        self.chassis = m.body("chassis").id
        self.torque_mode = np.array([sc.plant == "torque" for sc in scs])
        # each simulation's model: the base model with the fields in which its plant's
        # compiled model differs, its wheel friction and, in torque mode, no motor gain or
        # bias; simulations whose models are equal share one (cache: a model copy each would
        # make the step slower for the memory it touches)
        models: dict[Any, mujoco.MjModel] = {}
        self.models = []
        for sc, p, tm in zip(scs, pps, self.torque_mode.tolist(), strict=True):
            fields = _model_fields(base, p, ground)
            key = (tuple((name, v.tobytes()) for name, v in fields), tuple(sc.friction), tm)
            if key not in models:
                mi = models[key] = copy.copy(model)
                for name, value in fields:
                    getattr(mi, name)[...] = value
                if fields:  # mjStatistic too: the solver's tolerance scales by meaninertia
                    own = compiled_model(p, ground=ground).stat
                    for k in STAT_FIELDS:
                        setattr(mi.stat, k, getattr(own, k))
                    mi.stat.center[:] = own.center
                mi.dof_frictionloss[self.dof_r], mi.dof_frictionloss[self.dof_l] = sc.friction
                if tm:
                    mi.actuator_gainprm[:] = 0.0
                    mi.actuator_biasprm[:] = 0.0
            self.models.append(models[key])
        # its state (mj_getState's integration state, a row of self.state) at the start pose
        # after mj_forward (as Plant.reset); one MjData steps them all, each row swapped in
        # and out (fused._physics: a per-simulation MjData made the step 1.3x dearer at 512
        # simulations, for the memory it touched)
        a = self.a
        refs = [sc.make_reference() for sc in scs]
        pose0 = []
        self.state = np.zeros((self.n, mujoco.mj_stateSize(model, fused.SPEC)))
        self.data = mujoco.MjData(model)
        for i, (sc, p, ref, mi) in enumerate(zip(scs, pps, refs, self.models, strict=True)):
            d = self.data
            mujoco.mj_resetData(mi, d)
            x0r, y0r, th0r = ref.initial_pose()
            dx, dy, dth = sc.initial_offset
            x, y, th = x0r + dx, y0r + dy, th0r + dth
            d.qpos[a:a + 3] = (x, y, p.R)
            d.qpos[a + 3:a + 7] = (math.cos(th / 2), 0.0, 0.0, math.sin(th / 2))
            mujoco.mj_forward(mi, d)
            mujoco.mj_getState(mi, d, self.state[i], fused.SPEC)
            q = d.qpos.tolist()
            pose0.append((q[a], q[a + 1], yaw_from_quat_wxyz(*q[a + 3:a + 7])))
        self.warns = np.zeros((self.n, fused.NWARN), dtype=np.int32)
        self.pose0 = pose0
        self.refs = refs
        self.n_steps = np.array([round(sc.duration / dt) for sc in scs], dtype=np.int64)

    def view(self, name: str) -> np.ndarray:
        """The (n, ...) view of MjData field ``name`` in the state rows (as Batch.bind)."""
        bit = {"qpos": mujoco.mjtState.mjSTATE_QPOS, "qvel": mujoco.mjtState.mjSTATE_QVEL,
               "ctrl": mujoco.mjtState.mjSTATE_CTRL,
               "qfrc_applied": mujoco.mjtState.mjSTATE_QFRC_APPLIED,
               "xfrc_applied": mujoco.mjtState.mjSTATE_XFRC_APPLIED}[name]
        m = self.models[0]
        start = mujoco.mj_stateSize(m, fused.SPEC & (int(bit) - 1))
        size = mujoco.mj_stateSize(m, int(bit))
        out = self.state[:, start:start + size].reshape(self.n, *getattr(self.data, name).shape)
        assert np.shares_memory(out, self.state)
        return out

    # ---- the run -------------------------------------------------------------------------
    def run(self, on_progress: Callable[[float], None] | None = None
            ) -> list[BatchRunResult]:  # the hot loop, written flat
        scs, n, dt, a = self.scs, self.n, self.dt, self.a
        dof_r, dof_l = self.dof_r, self.dof_l
        nominal = scs[0].nominal_params()  # the robot (run_batch groups by it), as loop.build
        model = NominalModel.from_params(nominal)
        # ---- controllers: backstepping over all, an inner loop per controller slice
        gb = [sc.gains["backstepping"] for sc in scs]
        outer = BatchedBackstepping([g["k1"] for g in gb], [g["k2"] for g in gb],
                                    [g["k3"] for g in gb])
        inners: list[tuple[Any, int, int]] = []
        for ctrl, lo, hi in _contiguous([sc.controller for sc in scs]):
            g = [sc.gains[ctrl] for sc in scs[lo:hi]]

            def col(key: str, g: list[Any] = g) -> list[float]:
                return [x[key] for x in g]

            inner: Any
            if ctrl == "bsmc":
                inner = BatchedBSMC(col("beta_v"), col("beta_w"), col("k_v"), col("k_w"),
                                    col("alpha"), dt, model=model)
            elif ctrl in ("absmc", "abfsmc"):  # issue 17: twins give the gains and law
                twins: Any = [make_adaptive(ctrl, sc.gains, dt, model) for sc in scs[lo:hi]]
                inner = (BatchedABSMC if ctrl == "absmc" else BatchedABFSMC)(twins)
            elif ctrl == "bfsmc":
                inner = BatchedBFSMC(col("beta_v"), col("beta_w"),
                                     BatchedFuzzyTerm(col("k_s_v"), col("k_sdot_v"),
                                                      col("k_u_v")),
                                     BatchedFuzzyTerm(col("k_s_w"), col("k_sdot_w"),
                                                      col("k_u_w")), dt, model=model)
            else:
                inner = BatchedPI(col("kp_v"), col("ki_v"), col("kp_w"), col("ki_w"), dt,
                                  model=model)
            inners.append((inner, lo, hi))
        # ---- estimator
        sig = [sc.pose_noise_std for sc in scs]
        ekf = BatchedEKF([sc.ekf["sigma_v"] for sc in scs], [sc.ekf["sigma_w"] for sc in scs],
                         [max(s[0], 1e-6) for s in sig], [max(s[1], 1e-6) for s in sig],
                         [max(s[2], 1e-6) for s in sig], np.array(self.pose0),
                         [sc.ekf["gate"] if sc.ekf["gate"] > 0 else None for sc in scs], dt,
                         [int(sc.ekf.get("reacquire_after", 0)) for sc in scs])
        est = [sc.estimator for sc in scs]
        metrics = BatchedMetrics(dt, [sc.duration / 2 for sc in scs], BLOCK)
        meas_every = [max(1, round(1.0 / (sc.pose_rate * dt))) for sc in scs]
        streams = StepStreams(scs, meas_every, BLOCK)
        # ---- actuator constants (nominal, as the loop)
        N, kt, kb, Ra = nominal.gear_ratio, nominal.kt, nominal.kb, nominal.Ra
        vpt = Ra / (N * kt)
        emf = kb * N
        tau_max = traction_limit(nominal)
        half_r, r_over_2l = 0.5 * nominal.R, nominal.R / (2.0 * nominal.L)
        v_max_r = _col([sc.faults["voltage_limit_right"] or nominal.supply_voltage for sc in scs])
        v_max_l = _col([sc.faults["voltage_limit_left"] or nominal.supply_voltage for sc in scs])
        torque_mode = self.torque_mode
        all_torque, any_torque = bool(torque_mode.all()), bool(torque_mode.any())
        # ---- disturbances
        # (k, n) rows, C-contiguous whatever n (a transpose is 'F' for n > 1 and 'C' for
        # n = 1: two layouts would compile the loop twice, see fused.run_steps_for)
        td = np.ascontiguousarray(np.array([sc.torque_disturbance for sc in scs],
                                           dtype=np.float64).T)
        has_td = bool(np.any(td[0] != 0) or np.any(td[2] != 0))
        fd = np.ascontiguousarray(np.array([sc.force_disturbance for sc in scs],
                                           dtype=np.float64).T)
        has_force = bool(np.any(fd[0] != 0) or np.any(fd[3] != 0))
        sd = np.ascontiguousarray(np.array([getattr(sc, "slip_disturbance", (0.0,) * 6)
                                            for sc in scs], dtype=np.float64).T)
        has_slip_x, has_slip_y = bool(np.any(sd[0] != 0)), bool(np.any(sd[3] != 0))
        slip_dx, slip_dy = sd[0] * dt, sd[3] * dt
        # ---- limits and bookkeeping
        max_err = _col([sc.max_error for sc in scs])
        max_err_sq = max_err * max_err
        nan_k = np.array([round(sc.faults["nan_at"] / dt) if sc.faults["nan_at"] > 0 else -1
                          for sc in scs], dtype=np.int64)
        n_steps = self.n_steps
        k_end = int(n_steps.max())
        flag_rows = np.zeros((4, n), dtype=bool)  # sat, sat_r, sat_l, active
        active = flag_rows[3]
        active[:] = True
        reason = [""] * n
        t_stop = [0.0] * n
        steps_done = n_steps.copy()
        valid = np.full(n, BLOCK, dtype=np.int64)  # metric rows per sim in this block
        cnt = {k: np.zeros(n, dtype=np.int64) for k in ("meas", "drop", "outl", "sat", "sat_r",
                                                        "sat_l")}
        # ---- the state rows' fields control_step reads and writes (views, as Batch.bind)
        qpos, qvel = self.view("qpos"), self.view("qvel")
        ctrl, qfrc, xfrc = self.view("ctrl"), self.view("qfrc_applied"), self.view("xfrc_applied")
        q_good = qpos.copy()
        ref_buf = np.zeros((7, BLOCK, n))
        ref_groups = _contiguous([_ref_key(sc) for sc in scs])
        ref_of = {key: self.refs[lo] for key, lo, _ in ref_groups}
        ref_len: dict[Any, int] = {}  # a reference's steps: the longest run of any group
        for key, lo, hi in ref_groups:  # (one group per controller shares it)
            ref_len[key] = max(ref_len.get(key, 0), int(n_steps[lo:hi].max()))
        sat_r_buf = np.zeros((BLOCK, n), dtype=bool)
        sat_l_buf = np.zeros((BLOCK, n), dtype=bool)
        ex_buf, ey_buf = np.zeros((BLOCK, n)), np.zeros((BLOCK, n))  # x - x_r, y - y_r
        # scratch
        scratch_rows = np.zeros((15, n))  # kernels._sense documents the rows
        for row, j in ((6, 0), (7, 1), (8, 2)):  # zx, zy, zth: the start pose
            scratch_rows[row] = [p[j] for p in self.pose0]
        hypot = math.hypot
        has_enc = streams.has_encoder_noise
        enc_r, enc_l = streams.enc

        def finish_block(k0: int, rows: int) -> None:
            # the position error of the block's rows (math.hypot, as the scalar loop)
            kernels.hypot_into(metrics.e[:rows].reshape(-1), ex_buf[:rows].reshape(-1),
                               ey_buf[:rows].reshape(-1))
            metrics.flush(k0, rows, valid)
            mask = np.arange(rows)[:, None] < np.minimum(valid, rows)[None, :]
            cnt["meas"] += (streams.scheduled[:rows] & mask).sum(axis=0)
            cnt["drop"] += (streams.scheduled[:rows] & ~streams.arrived[:rows] & mask).sum(0)
            cnt["outl"] += (streams.outlier[:rows] & mask).sum(axis=0)
            cnt["sat"] += (metrics.sat[:rows] & mask).sum(axis=0)
            cnt["sat_r"] += (sat_r_buf[:rows] & mask).sum(axis=0)
            cnt["sat_l"] += (sat_l_buf[:rows] & mask).sum(axis=0)

        # ---- the compiled loop's arguments (fused.run_steps, kernels.control_step)
        plant_args = (qpos, qvel, ctrl, qfrc, xfrc, a, dof_r, dof_l, self.chassis)
        nx, ny, nth = streams.noise
        sense = (has_enc, enc_r, enc_l, half_r, r_over_2l, streams.arrived, nx, ny, nth)
        act = (has_td, td, has_force, fd, all_torque, any_torque, torque_mode, float(vpt),
               float(emf), v_max_r, v_max_l, float(tau_max), max_err_sq)
        rows_buf = (metrics.tau_r, metrics.tau_l, metrics.sat, sat_r_buf, sat_l_buf,
                    metrics.heading, ex_buf, ey_buf)
        est_code = np.array([_EST_CODE[e] for e in est], dtype=np.int64)
        spans = {type(inner): (lo, hi) for inner, lo, hi in inners}
        slices = tuple(spans.get(kind, (0, 0)) for kind in _INNER_KINDS)
        inner_first = _inner_args(inners, first=True)
        for inner, _, _ in inners:  # the sliding loops' s_dot filter runs from the 2nd step
            inner._has_prev = True
        inner_later = _inner_args(inners, first=False)
        ekf_args = (ekf._F, ekf._I, ekf._B, bool(ekf._has_q), float(ekf.dt))
        bad = np.zeros(n, dtype=np.int64)
        plan = physics_plan(self.models)  # kept alive to the end: its model addresses
        phys = (plan.addresses, self.data._address, fused.warning_address(self.data),
                self.state, self.warns, scs[0].n_substeps, fused.jump_buffer(),
                fused.message_buffer(), plan.patch, fused.state_segments(plan.hot, self.data))
        events = (n_steps, nan_k, sd, has_slip_x, has_slip_y, slip_dx, slip_dy, q_good)
        stop_kind = np.zeros(n, dtype=np.int64)
        stop_k = np.zeros(n, dtype=np.int64)
        err_dx, err_dy = np.zeros(n), np.zeros(n)
        messages = np.zeros((n, fused.MSG_LEN), dtype=np.uint8)
        stops = (stop_kind, stop_k, valid, err_dx, err_dy, messages)
        done = np.zeros(n, dtype=bool)  # stops already turned into reasons

        def record_stops() -> None:
            for i in np.flatnonzero((stop_kind != 0) & ~done).tolist():
                done[i] = True
                kind, k = int(stop_kind[i]), int(stop_k[i])
                if kind == fused.STOP_FINISHED:
                    continue
                t_stop[i] = k * dt
                steps_done[i] = k + 1
                if kind == fused.STOP_NONFINITE:
                    g = q_good[i].tolist()
                    x0, y0 = g[a], g[a + 1]
                    t0 = yaw_from_quat_wxyz(*g[a + 3:a + 7])
                    reason[i] = (f"non-finite state; last good pose x = {x0:.4f} m, "
                                 f"y = {y0:.4f} m, theta = {t0:.4f} rad")
                elif kind == fused.STOP_BOUND:
                    reason[i] = (f"tracking error {hypot(err_dx[i], err_dy[i]):.3f} m passed "
                                 f"the bound limits.max_error = {scs[i].max_error} m")
                else:
                    text = bytes(messages[i]).split(b"\0", 1)[0].decode(errors="replace")
                    reason[i] = f"MuJoCo error: {text}"

        run_steps: Any = None
        with np.errstate(invalid="ignore", over="ignore", divide="ignore"), \
                fused.errors_caught(), fused.timer_off():
            for k0 in range(0, k_end, BLOCK):
                rows = min(BLOCK, k_end - k0)
                valid[:] = np.where(active, BLOCK, 0)
                streams.fill(k0, rows, active)
                for key, lo, hi in ref_groups:
                    kk = min(k0 + BLOCK, ref_len[key])
                    if kk <= k0:
                        continue
                    smp = ref_of[key].sample_array(np.arange(k0, kk) * dt)
                    ref_buf[:, :kk - k0, lo:hi] = smp.T[:, :, None]
                any_arrived = np.array(streams.any_arrived, dtype=bool)
                args = (k0, k0 + rows, k0, dt, est_code, plant_args, sense, any_arrived,
                        scratch_rows, flag_rows, ekf_args, outer._K, ref_buf, slices,
                        inner_first, inner_later, act, rows_buf, bad, phys, events, stops)
                if run_steps is None:  # one layout of the state views whatever n
                    run_steps = fused.run_steps_for(args)
                k = run_steps(*args)
                record_stops()
                if k < k0 + rows:  # no simulation left
                    finish_block(k0, rows)
                    break
                if rows == BLOCK:  # MuJoCo warnings stop a run at the end of a whole block
                    wn = self._warnings()[:, :, 1].sum(axis=1)
                    for i in np.flatnonzero((wn > 0) & active).tolist():
                        active[i] = False
                        reason[i] = self._warning_text(i)
                        t_stop[i] = (k0 + rows - 1) * dt
                        steps_done[i] = k0 + rows
                        valid[i] = rows
                finish_block(k0, rows)
                if on_progress is not None and k0 + BLOCK < k_end:
                    on_progress(n * BLOCK / k_end)
        # ---- finish
        wn_all = self._warnings()[:, :, 1].sum(axis=1)
        out: list[BatchRunResult] = []
        for i, sc in enumerate(scs):
            if not reason[i] and wn_all[i]:
                reason[i] = self._warning_text(i)
                t_stop[i] = (int(n_steps[i]) - 1) * dt
                steps_done[i] = n_steps[i]
            # the EKF's counters stay as they were when the run stopped (every stage skips
            # the simulations that are not active)
            e_counts = {"ekf_updates": int(ekf.n_updates[i]),
                        "ekf_rejected": int(ekf.n_rejected[i]),
                        "ekf_predict_only": int(ekf.n_predict_only[i]),
                        "ekf_reacquired": int(ekf.n_reacquired[i])}
            counts = {"steps": int(steps_done[i]), "saturated_steps": int(cnt["sat"][i]),
                      "ekf_updates": e_counts["ekf_updates"],
                      "ekf_rejected": e_counts["ekf_rejected"],
                      "measurements": int(cnt["meas"][i]),
                      "mujoco_warnings": int(wn_all[i]),
                      "saturated_steps_right": int(cnt["sat_r"][i]),
                      "saturated_steps_left": int(cnt["sat_l"][i]),
                      "dropped_measurements": int(cnt["drop"][i]),
                      "outliers_injected": int(cnt["outl"][i]),
                      "ekf_predict_only": e_counts["ekf_predict_only"],
                      "ekf_reacquired": e_counts["ekf_reacquired"]}
            out.append(BatchRunResult(scenario=sc, metrics=metrics.result(i), counts=counts,
                                      completed=not reason[i], stop_reason=reason[i],
                                      t_stop=t_stop[i] if reason[i] else sc.duration))
        return out

    def _warnings(self) -> np.ndarray:
        """(n, mjNWARNING, 2) MuJoCo warning stats (lastinfo, number) of each simulation."""
        return self.warns.reshape(self.n, -1, 2)

    def _warning_text(self, i: int) -> str:
        w = self._warnings()[i]
        for j in range(w.shape[0]):
            if w[j, 1]:
                return f"MuJoCo warning {mujoco.mjtWarning(j).name} (x{int(w[j, 1])})"
        return "MuJoCo warning"
