"""Robot-steps per second: the lockstep engine against bare Batch.step and bare mj_step.

For nsim = 1, 32, 128, 512 (one thread unless --nthread), runs the circle scenario (BFSMC + EKF,
the default closed loop) on ``twmr_mj.lockstep.run_batch`` with one chunk of nsim runs, and
times ``Batch.step`` alone on the same model (no Python control) and a bare single-model
``mujoco.mj_step`` loop. Prints simulated robot-steps per second and the cost per robot-step
relative to bare mj_step (issue 11's target: <= 1.3 at nsim >= 128 on one core).

    .venv/bin/python tools/bench_batch.py [--duration 2] [--nthread 1] [--nsim 1 32 128 512]
        [--end-to-end] [--memory]

``--end-to-end`` adds, on 2 workers: the 30 x 30 PSO tune of the circle (BFSMC, 900 runs of
30 s) and a 1,000-draw Monte Carlo sweep of the spiral (both controllers, 2,000 runs), each on
the batch engine and on the per-run process pool (``--phases`` picks), each as a ratio to the
physics floor (its runs' steps of bare mj_step over 2 cores) measured around it: in wall time,
and in CPU time (this process and its workers, read with psutil), which another process's load
on a shared machine does not inflate (contention for caches still does, a little). Targets
(issue 11) as ratios to the floor: tune 100 s / 72 s = 1.39x, sweep 180 s / 159 s = 1.13x.
Each phase also prints its CPU ratio to the stricter floor of mj_step with MuJoCo's timer
clock off (``fused.timer_off``: the bindings' clock callback is 7-10 % of a bare step, and the
engine steps without it).
``--shared-model`` times the physics alone, each drawn plant on its own model against the
engine's one shared model (``twmr_mj.lockstep.shared_model``). ``--memory`` runs 10,000 short
runs through the engine in chunks and prints the process's resident memory every 1,000 runs.
"""

from __future__ import annotations

import argparse
import os
import resource
import tempfile
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import mujoco
from mujoco.batch import Batch

from twmr_mj import scenario
from twmr_mj.lockstep import run_batch
from twmr_mj.plant import Plant

PHASES = ("tune-batch", "tune-pool", "sweep-batch", "sweep-pool")
TUNE_TARGET = 100 / 72
"""Issue 11: the 30 x 30 tune in 100 s where its physics floor is 72 s (2 cores, 5.3 us per
mj_step): 1.39x the floor. A ratio holds on a shared machine; an absolute time does not."""
SWEEP_TARGET = 180 / (2000 * 30_000 * 5.3e-6 / 2)
"""The 1,000-draw spiral sweep (2,000 runs of 30 s) in 180 s: 1.13x its 159 s floor."""


def bare_batch_step(nsim: int, steps: int, nthread: int,
                    plants: Sequence[Plant] = ()) -> tuple[float, float]:
    """(wall, CPU) seconds per robot-step of Batch.step(nstep=1) called once per step (no
    control), simulation i on ``plants[i % len(plants)]``'s model when given (the runs' own
    models: the engine's floor once the physics is batched), else on the nominal plant."""
    base = plants[0] if plants else Plant()
    b = Batch(base.model, nsim, nthread, persistent=True)
    if plants:
        b.set_models([plants[i % len(plants)].model for i in range(nsim)])
    b.bind("qpos")[:] = base.data.qpos
    b.bind("ctrl")[:] = (6.0, 5.0)
    b.forward()
    w0, c0 = time.perf_counter(), time.process_time()
    for _ in range(steps):
        b.step(nstep=1)
    n = steps * nsim
    return (time.perf_counter() - w0) / n, (time.process_time() - c0) / n


def engine(nsim: int, duration: float, nthread: int) -> tuple[float, float]:
    """(wall, CPU) seconds per robot-step of the closed loop on the lockstep engine."""
    scs = [scenario.load("circle", [f"duration={duration}", f"seed={i}"]) for i in range(nsim)]
    run_batch(scs[:1], nsim=1)  # warm the per-process caches (compiled model, fuzzy table)
    t0, c0 = time.perf_counter(), time.process_time()
    run_batch(scs, nthread=nthread, nsim=nsim)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    n = nsim * round(duration / scs[0].control_dt)
    return wall / n, cpu / n


def _rss_mb() -> float:
    with open("/proc/self/status", encoding="ascii") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    return float("nan")


def memory(n_runs: int = 10_000, chunk: int = 256) -> None:
    """Resident memory of this process while n_runs 0.2 s runs go through the engine."""
    from twmr_mj.lockstep import run_tasks
    from twmr_mj.tuning.batch import RunTask

    base = scenario.load("circle", ["duration=0.2"]).as_dict()
    print(f"\nmemory: {n_runs:,} runs of 0.2 s in chunks of {chunk}")
    done, first = 0, None
    while done < n_runs:
        tasks = []
        for i in range(done, min(done + chunk, n_runs)):
            d = dict(base)
            d["seed"] = i
            tasks.append(RunTask(d, None, i))
        run_tasks(tasks)
        done += len(tasks)
        if done % 1024 < chunk or done == n_runs:
            rss = _rss_mb()
            first = first or rss
            print(f"  {done:>6,} runs: VmRSS {rss:7.1f} MB ({rss - first:+.1f} MB)")


def _cpu() -> float:
    """CPU seconds used so far by this process."""
    me = resource.getrusage(resource.RUSAGE_SELF)
    return me.ru_utime + me.ru_stime


def _workers_cpu() -> float:
    """CPU seconds used so far by this process's descendants (the forkserver and the pool's
    workers, which are the forkserver's children, not ours: read them before the pool closes)."""
    import psutil  # in the test extra

    total = 0.0
    for p in psutil.Process().children(recursive=True):
        try:
            t = p.cpu_times()
        except psutil.NoSuchProcess:
            continue
        total += t.user + t.system
    return total


def _mj_cpu(plants: Sequence[Plant] = (), steps: int = 20_000,
            timer: bool = True) -> tuple[float, float]:
    """(wall, CPU) seconds per bare mj_step, measured now, averaged over ``plants`` (the
    runs' own models, e.g. drawn masses and wheel friction: a frictionloss row makes the
    constraint solver, and so mj_step, dearer) or the nominal plant. ``timer=False``: with
    MuJoCo's timer clock off (``fused.timer_off``, as the engine steps), the stricter floor."""
    if not timer:
        from twmr_mj.lockstep import fused

        with fused.timer_off():
            return _mj_cpu(plants, steps)
    plants = list(plants) or [Plant()]
    per = max(100, steps // len(plants) // 100 * 100)
    wall = cpu = 0.0
    for plant in plants:
        plant.data.ctrl[:] = (6.0, 5.0)
        mujoco.mj_step(plant.model, plant.data, 100)
        w0, c0 = time.perf_counter(), time.process_time()
        for _ in range(per // 100):
            mujoco.mj_step(plant.model, plant.data, 100)
        wall += time.perf_counter() - w0
        cpu += time.process_time() - c0
    n = per * len(plants)
    return wall / n, cpu / n


def _drawn_plants(bases: Any, n_draws: int, seed: int, sample: int = 20) -> list[Plant]:
    """The MuJoCo plants of the first ``sample`` of a sweep's draws, built as the loop builds
    them (drawn parameters, timestep, wheel friction): the sweep's own physics floor."""
    from twmr_mj.scenario import from_dict
    from twmr_mj.tuning import sweep

    base = next(iter(bases.values()))
    plants = []
    for draw in sweep.make_draws(n_draws, seed)[:sample]:
        sc = from_dict(sweep.scenario_for_draw(base, draw), "bench draw")
        plant = Plant(sc.plant_params())
        plant.set_timestep(sc.physics_dt)
        plant.set_wheel_friction(*sc.friction)
        plants.append(plant)
    return plants


def _phase(label: str, robot_steps: float, workers: int, target: float,
           fn: Callable[[], float], plants: Sequence[Plant] = ()) -> tuple[float, float]:
    """Run fn (it returns its workers' CPU seconds); print its wall and CPU time against the
    physics floor of robot_steps bare
    mj_steps (of ``plants``, the runs' own models, when given), with mj_step timed just before
    and after (a shared machine's load changes by the
    minute: the wall ratio uses the floor measured around the phase, the CPU ratio counts
    only the work done, which other processes' load does not inflate)."""
    w_before, c_before = _mj_cpu(plants)
    strict_before = _mj_cpu(plants, timer=False)[1]
    cpu0, kids0, t0 = _cpu(), _workers_cpu(), time.perf_counter()
    kids = fn()
    wall, cpu = time.perf_counter() - t0, _cpu() - cpu0 + kids - kids0
    w_after, c_after = _mj_cpu(plants)
    strict_after = _mj_cpu(plants, timer=False)[1]
    floor_wall = robot_steps * (w_before + w_after) / 2 / workers
    floor_cpu = robot_steps * (c_before + c_after) / 2
    strict_cpu = robot_steps * (strict_before + strict_after) / 2
    ratio = cpu / floor_cpu
    print(f"{label}: wall {wall:7.1f} s = {wall / floor_wall:.2f}x its floor {floor_wall:.1f} s; "
          f"CPU {cpu:7.1f} s = {ratio:.2f}x the floor's {floor_cpu:.1f} CPU s (target "
          f"<= {target:.2f}x: {'PASS' if ratio <= target else 'FAIL'}); mj_step "
          f"{w_before * 1e6:.2f}/{w_after * 1e6:.2f} us wall before/after\n"
          f"  against mj_step with MuJoCo's timer clock off (the engine steps so): "
          f"{cpu / strict_cpu:.2f}x {strict_cpu:.1f} CPU s ({strict_before * 1e6:.2f}/"
          f"{strict_after * 1e6:.2f} us before/after, {c_before * 1e6:.2f}/"
          f"{c_after * 1e6:.2f} us with it)")
    return wall, cpu


def shared_model(n: int = 128, steps: int = 300, repeats: int = 3) -> None:
    """The engine's physics alone, on n of the spiral sweep's drawn plants, in CPU us per
    robot-step: ``fused._physics`` round the simulations once per step, each on its own
    MjModel (the engine before ``lockstep/shared_model.py``) and on the shared one
    (``physics_plan``: each one's differing bytes copied in), against bare mj_step on the same
    plants, with MuJoCo's timer clock off throughout (as the engine steps). Min of
    ``repeats``, the variants alternating."""
    import numba
    import numpy as np

    from twmr_mj.lockstep import fused
    from twmr_mj.lockstep.shared_model import physics_plan
    from twmr_mj.tuning import sweep

    @numba.njit(nogil=True)
    def rounds(models, data, warn, state, warns, jmp, patch, segs, steps):  # type: ignore
        for _ in range(steps):
            for i in range(models.shape[0]):
                fused._physics(i, models, data, warn, state, warns, 1, jmp, patch, segs)

    spiral = scenario.load("spiral").as_dict()
    plants = _drawn_plants(sweep.bases_for(spiral, ["bsmc", "bfsmc"]), n, 0, sample=n)
    models = [p.model for p in plants]
    data = mujoco.MjData(models[0])
    start = np.zeros((n, mujoco.mj_stateSize(models[0], fused.SPEC)))
    for i, p in enumerate(plants):
        p.data.ctrl[:] = (6.0, 5.0)
        mujoco.mj_getState(p.model, p.data, start[i], fused.SPEC)
    plan = physics_plan(models)
    segs = fused.state_segments(plan.hot, data)
    own = (np.array([m._address for m in models], dtype=np.intp),
           (np.full(n, -1, dtype=np.int64), *plan.patch[1:]), np.zeros((0, 3), dtype=np.int64))
    shared = (plan.addresses, plan.patch, segs)

    def cpu_of(addresses: np.ndarray, patch: Any, seg: np.ndarray, k: int) -> float:
        state, warns = start.copy(), np.zeros((n, fused.NWARN), dtype=np.int32)
        c0 = time.process_time()
        rounds(addresses, data._address, fused.warning_address(data), state, warns,
               fused.jump_buffer(), patch, seg, k)
        return (time.process_time() - c0) / (k * n)

    best: dict[str, float] = {}
    with fused.errors_caught(), fused.timer_off():
        cpu_of(*own, 2)
        cpu_of(*shared, 2)
        for _ in range(repeats):
            for name, args in (("own models", own), ("shared model", shared)):
                best[name] = min(best.get(name, 1.0), cpu_of(*args, steps))
            best["bare mj_step"] = min(best.get("bare mj_step", 1.0),
                                       _mj_cpu(plants, steps * n)[1])
    print(f"\nphysics alone on {n} drawn plants ({steps} steps, min of {repeats}, timer clock "
          "off), CPU us per robot-step:")
    for name, v in best.items():
        print(f"  {name:>13}: {v * 1e6:6.2f} = {v / best['bare mj_step']:.2f}x bare mj_step")


def end_to_end(phases: Sequence[str], workers: int = 2) -> None:
    """The 30 x 30 tune and the 1,000-draw sweep on the chosen engines, against the floor."""
    from twmr_mj.tuning import batch, gains, sweep, tune

    base = scenario.load("circle", ["controller=bfsmc"]).as_dict()
    vec = gains.gain_vector("bfsmc")
    print(f"\nend to end on {workers} workers (load average {os.getloadavg()[0]:.2f})")
    cpus = {}
    for engine_name in ("batch", "pool"):
        if f"tune-{engine_name}" not in phases:
            continue
        config = tune.TuneConfig((base,), vec, particles=30, iterations=30, seed=0)

        def run_tune(engine_name: str = engine_name, config: Any = config) -> float:
            with batch.open_executor(workers) as handle, tempfile.TemporaryDirectory() as tmp:
                res = tune.tune(config, handle, checkpoint=Path(tmp) / "ck.json",
                                engine=engine_name)
                kids = _workers_cpu()
            print(f"  best cost {res.best_cost:.6g}")
            return kids

        _, cpus[f"tune-{engine_name}"] = _phase(f"tune 30 x 30 on {engine_name:>5}",
                                                900 * 30_000, workers, TUNE_TARGET, run_tune)
    spiral = scenario.load("spiral").as_dict()
    bases = sweep.bases_for(spiral, ["bsmc", "bfsmc"])
    drawn = _drawn_plants(bases, 1000, 0)
    if any(f"sweep-{e}" in phases for e in ("batch", "pool")):
        nominal, drawn_cost = _mj_cpu()[1], _mj_cpu(drawn)[1]
        batched = bare_batch_step(128, 500, 1, drawn)[1]
        print(f"  sweep floor: mj_step on 20 of its drawn plants {drawn_cost * 1e6:.2f} us CPU, "
              f"nominal plant {nominal * 1e6:.2f} us ({drawn_cost / nominal:.2f}x); bare "
              f"Batch.step of 128 on the drawn plants {batched * 1e6:.2f} us "
              f"({batched / drawn_cost:.2f}x the floor; the engine calls mj_step itself, on each "
              "run's own model, since the compiled loop: its floor is mj_step's)")
    for engine_name in ("batch", "pool"):
        if f"sweep-{engine_name}" not in phases:
            continue

        def run_sweep(engine_name: str = engine_name) -> float:
            with batch.open_executor(workers) as handle:
                sweep.run_sweep(bases, 1000, 0, handle, engine=engine_name)
                return _workers_cpu()

        _, cpus[f"sweep-{engine_name}"] = _phase(
            f"sweep spiral -n 1000 (2,000 runs) on {engine_name:>5}",
            2000 * round(spiral["duration"] / 0.001), workers, SWEEP_TARGET, run_sweep,
            drawn)
    for kind in ("tune", "sweep"):
        if f"{kind}-batch" in cpus and f"{kind}-pool" in cpus:
            print(f"{kind}: batch engine / pool (CPU): "
                  f"{cpus[f'{kind}-batch'] / cpus[f'{kind}-pool']:.2f}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=2.0, help="simulated seconds per run")
    ap.add_argument("--nthread", type=int, default=1)
    ap.add_argument("--nsim", type=int, nargs="+", default=[1, 32, 128, 512])
    ap.add_argument("--end-to-end", action="store_true")
    ap.add_argument("--phases", nargs="+", default=list(PHASES), choices=PHASES,
                    help="the end-to-end phases to run")
    ap.add_argument("--memory", action="store_true")
    ap.add_argument("--shared-model", action="store_true",
                    help="the physics alone: each run on its own model against one shared one")
    args = ap.parse_args()
    if args.shared_model:
        shared_model()
        return
    print(f"load average {os.getloadavg()[0]:.2f}")
    steps = round(args.duration / 0.001)
    mj = _mj_cpu()[1]
    print(f"bare mj_step: {mj * 1e6:.2f} us CPU/step = {1 / mj:,.0f} robot-steps per CPU s "
          f"(nthread = {args.nthread}, {args.duration} s runs of the circle, BFSMC + EKF); "
          "steps per CPU second and CPU cost ratios (a shared machine's load does not "
          "inflate them)")
    print(f"{'nsim':>5} {'engine steps/s':>15} {'Batch.step steps/s':>19} {'engine/Batch':>13} "
          f"{'engine cost / mj_step':>22} {'Batch.step cost / mj_step':>26}")
    for n in args.nsim:
        bs = bare_batch_step(n, max(200, steps // 4), args.nthread)[1]
        en = engine(n, args.duration, args.nthread)[1]
        mj_now = (mj + _mj_cpu()[1]) / 2  # the floor around this row
        print(f"{n:>5} {1 / en:>15,.0f} {1 / bs:>19,.0f} {en / bs:>13.2f} "
              f"{en / mj_now:>22.2f} {bs / mj_now:>26.2f}")
        mj = mj_now
    if args.memory:
        memory()
    if args.end_to_end:
        end_to_end(args.phases)


if __name__ == "__main__":
    main()
