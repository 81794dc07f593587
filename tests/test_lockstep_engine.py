"""The lockstep engine against loop.run: every scenario, all three inner loops, one batch."""

from __future__ import annotations

import math
from typing import Any

import pytest
from numba import types

from twmr_mj import loop, scenario
from twmr_mj.lockstep import BatchInputError, fused, run_batch, run_tasks
from twmr_mj.params import RobotParams
from twmr_mj.tuning.batch import RunTask, run_task

CONTROLLERS = ("bsmc", "bfsmc", "pi")
VARIANTS = (  # per-simulation differences mixed into the same batch
    ["seed=7", "initial_offset.x=0.05", "initial_offset.theta=-0.3"],
    ["estimator=truth", "plant=torque", "gains.backstepping.k1=5.0"],
    ["estimator=measurement", "sensors.pose_rate=50.0", "friction.right=0.05",
     "sensors.encoder_noise_std=0.02"],
    ["plant_change.m=13.0", "plant_change.I=6.0", "faults.voltage_limit_left=10.0",
     "faults.outlier_probability=0.2", "faults.outlier_size=0.3",
     "faults.dropout_probability=0.1"],
    ["plant_change.R=0.08", "plant_change.L=0.22", "disturbances.force.fx=5.0",
     "disturbances.force.fx_start=0.5", "disturbances.force.fx_end=1.0", "duration=1.3"],
    ["disturbances.slip.vx=0.05", "disturbances.slip.vx_start=0.5",
     "disturbances.slip.vx_end=1.2", "disturbances.slip.vy=-0.03",
     "disturbances.slip.vy_start=1.0", "disturbances.slip.vy_end=1.8",
     "disturbances.torque.step=0.3", "disturbances.torque.step_until=0.6",
     "disturbances.torque.sine_amplitude=0.2", "disturbances.torque.sine_omega=3.0"],
)


def _scalar(sc: scenario.Scenario) -> loop.RunResult:
    try:
        return loop.run(sc)
    except loop.RunDiverged as exc:
        assert exc.result is not None
        return exc.result


def _assert_same(sc: scenario.Scenario, got: object, want: loop.RunResult) -> float:
    """Equal counts, reason, and metrics; returns the largest relative metric difference."""
    assert got.counts == want.counts, sc.name  # type: ignore[attr-defined]
    assert got.stop_reason == want.stop_reason, sc.name  # type: ignore[attr-defined]
    assert got.completed == want.completed  # type: ignore[attr-defined]
    worst = 0.0
    gm = got.metrics  # type: ignore[attr-defined]
    assert gm.keys() == want.metrics.keys()
    for key, a in want.metrics.items():
        b = gm[key]
        if math.isnan(a) or math.isnan(b):
            assert math.isnan(a) and math.isnan(b), (sc.name, key, a, b)
            continue
        rel = abs(a - b) / max(abs(a), 1e-300) if a != b else 0.0
        assert rel <= 1e-9, (sc.name, sc.controller, key, a, b)
        worst = max(worst, rel)
    return worst


def _batchable() -> list[str]:
    """The shipped scenarios the engine runs: not the fused estimator's (issue 16)."""
    return [n for n in scenario.list_scenarios() if scenario.load(n).estimator != "fused"]


def _mixed(duration: float) -> list[scenario.Scenario]:
    scs = []
    for name in _batchable():
        for c in CONTROLLERS:
            scs.append(scenario.load(name, [f"controller={c}", f"duration={duration}"]))
    for i, extra in enumerate(VARIANTS):
        c = CONTROLLERS[i % 3]
        scs.append(scenario.load("circle", [f"controller={c}", "duration=2.0", *extra]))
    return scs


def test_every_scenario_one_mixed_batch_equals_scalar() -> None:
    scs = _mixed(2.0)
    res = run_batch(scs, nsim=64)
    worst = max(_assert_same(sc, r, _scalar(sc)) for sc, r in zip(scs, res, strict=True))
    assert worst == 0.0  # bit-identical (measured); the requirement is 1e-9


@pytest.mark.parametrize("controller", ["bsmc", "bfsmc"])
def test_a_chunk_of_one_run_equals_the_scalar_loop(controller: str) -> None:
    """One simulation: its (rows, 1) metric columns are contiguous, where numpy's reduce sums
    pairwise (1 ulp off the scalar loop's += before the fix; found by the issue-17 work)."""
    sc = scenario.load("circle", [f'controller="{controller}"', "duration=0.5"])
    (got,) = run_batch([sc], nsim=1)
    want = loop.run(sc)
    assert got.metrics == want.metrics


def test_a_chunk_of_one_and_a_chunk_of_many_run_one_compiled_loop() -> None:
    """The state views are contiguous for one simulation and strided for more, the
    disturbance rows a transpose: numba compiled the loop once per layout (14 s of CPU more
    in every process with a cold cache). Both chunks now run the same machine code."""
    scs = [scenario.load("square", ["duration=0.05", "disturbances.torque.step=0.1",
                                    f"controller={c}"]) for c in CONTROLLERS]
    run_batch(scs[:1], nsim=1)
    run_batch(scs, nsim=len(scs))
    assert len(fused.run_steps.overloads) == 1, fused.run_steps.signatures
    (sig,) = fused.run_steps.signatures
    plant = sig[fused.PLANT_ARG]
    assert all(t.layout == "A" for t in plant if isinstance(t, types.Array))


def test_small_chunks_give_the_same_numbers() -> None:
    scs = _mixed(1.0)[:12]
    a = run_batch(scs, nsim=5)
    b = run_batch(scs, nsim=64)
    assert [r.metrics for r in a] == [r.metrics for r in b]


def test_a_run_that_stops_mid_batch_stops_alone() -> None:
    base = ["duration=2.5"]
    scs = [scenario.load("circle", [*base, "controller=bsmc"]),
           scenario.load("circle", [*base, "faults.nan_at=0.7", "controller=pi"]),
           scenario.load("infinity", [*base, "limits.max_error=0.12"]),
           scenario.load("spiral", [*base, "faults.nan_at=1.5"]),
           scenario.load("square", [*base, "controller=pi"])]
    res = run_batch(scs)
    for sc, r in zip(scs, res, strict=True):
        want = _scalar(sc)
        _assert_same(sc, r, want)
    assert [r.completed for r in res] == [True, False, False, False, True]
    assert "non-finite" in res[1].stop_reason and "max_error" in res[2].stop_reason
    assert res[1].t_stop == pytest.approx(0.7)


def test_robot_files_share_a_call_and_equal_scalar() -> None:
    """A robot file's runs (the controllers' model and actuator constants are the robot's, its
    own physics step) go to a chunk of their own inside the same call; both equal loop.run."""
    burger = ["robot=\"turtlebot3_burger\"", "duration=1.0", "trajectory_params.radius=0.5",
              "trajectory_params.speed=0.1"]
    scs = [scenario.load("circle", [*burger, "controller=bsmc"]),
           scenario.load("circle", ["duration=1.0", "controller=bsmc"]),
           scenario.load("circle", [*burger, "controller=pi", "seed=3"]),
           scenario.load("circle", ["duration=1.0", "controller=bfsmc"])]
    assert scs[0].nominal_params() != scs[1].nominal_params()
    res = run_batch(scs)
    for sc, r in zip(scs, res, strict=True):
        assert _assert_same(sc, r, _scalar(sc)) == 0.0
    assert res[0].metrics != res[1].metrics


def test_run_tasks_equals_run_task() -> None:
    tasks = [RunTask(scenario.load("circle", ["duration=1.0", f"seed={s}"]).as_dict(),
                     plant_params=RobotParams(m=10.0 + s), tag=s) for s in range(3)]
    tasks.append(RunTask(scenario.load("stair", ["duration=1.0", "limits.max_error=0.05"])
                         .as_dict(), tag="stop"))
    got = run_tasks(tasks)
    for t, g in zip(tasks, got, strict=True):
        w = run_task(t)
        assert (g.metrics, g.completed, g.t_stop, g.reason, g.counts, g.tag) == (
            w.metrics, w.completed, w.t_stop, w.reason, w.counts, w.tag)


@pytest.mark.parametrize("kwargs, match", [
    ({"nsim": 0}, "nsim"),
    ({"nthread": 0}, "nthread"),
    ({"physics": "analytic"}, "analytic"),
    ({"plant_params": [RobotParams()] * 2}, "plant_params"),
])
def test_bad_input_is_one_line_before_running(kwargs: dict, match: str) -> None:
    sc = scenario.load("circle", ["duration=0.01"])
    with pytest.raises(BatchInputError, match=match) as info:
        run_batch([sc], **kwargs)
    assert "\n" not in str(info.value)


def test_timesteps_are_split_into_groups() -> None:
    scs = [scenario.load("circle", ["duration=0.5"]),
           scenario.load("circle", ["duration=0.5", "timing.physics_dt=0.0005"]),
           scenario.load("circle", ["duration=0.5", "timing.physics_dt=0.0005",
                                    "timing.control_dt=0.002"])]
    for sc, r in zip(scs, run_batch(scs), strict=True):
        _assert_same(sc, r, _scalar(sc))


@pytest.mark.slow
def test_full_duration_equals_scalar(scalar_full_run: Any) -> None:
    """The engine against ``loop.run`` of the same scenarios (``scalar_full_run``: each run
    once per test process, test_loop's convergence test reads the nominal ones too)."""
    keys = [(name, c) for name in _batchable() for c in CONTROLLERS]
    scs = [scenario.load(name, [f"controller={c}"]) for name, c in keys]
    res = run_batch(scs)
    worst = max(_assert_same(sc, r, scalar_full_run(*key))
                for key, sc, r in zip(keys, scs, res, strict=True))
    print(f"largest relative metric difference over {len(scs)} runs of 30 s: {worst:.3g}")


ADAPTIVE_LAWS = (  # per-simulation laws mixed into one batch with the fixed-gain loops
    [],
    ["gains.{c}.gamma_v=40.0", "gains.{c}.gamma_w=40.0", "gains.{c}.eps_v=0.005"],
    ["gains.{c}.gamma_w=0.0", "gains.{c}.k_max_ratio=1.5", "gains.{c}.k_min_ratio=0.9"],
    ["gains.{c}.gamma_v=100.0", "plant_change.m=13.0", "plant_change.I=6.0",
     "faults.voltage_limit_left=6.0", "disturbances.torque.step=0.3",
     "disturbances.torque.step_until=0.6"],
)


def test_adaptive_loops_in_a_mixed_batch_equal_scalar() -> None:
    """absmc / abfsmc (issue 17) beside bsmc / bfsmc in one batch, every scenario and four
    laws (one saturating the left wheel, so growth is held): bit for bit loop.run, counts
    included; the adaptation moved the gains (the law is exercised, not a fixed gain)."""
    scs = []
    for name in _batchable():
        for c in ("absmc", "abfsmc", "bsmc"):
            scs.append(scenario.load(name, [f"controller={c}", "duration=1.0"]))
    for i, law in enumerate(ADAPTIVE_LAWS):
        for c in ("absmc", "abfsmc"):
            scs.append(scenario.load("infinity", [f"controller={c}", "duration=1.5",
                                                  f"seed={i}", *(x.format(c=c) for x in law)]))
    res = run_batch(scs, nsim=64)
    worst = 0.0
    for sc, r in zip(scs, res, strict=True):
        worst = max(worst, _assert_same(sc, r, _scalar(sc)))
        assert r.metrics == _scalar(sc).metrics
    assert worst == 0.0
    p = loop.build(scs[-1])
    loop.finish(p, loop.steps(p))
    ad = p.inner.adaptation  # type: ignore[attr-defined]
    assert (ad.k_v, ad.k_w) != (ad.k0_v, ad.k0_w) and ad.n_held > 0


@pytest.mark.parametrize("controller", ["absmc", "abfsmc"])
def test_a_chunk_of_one_adaptive_run_equals_the_scalar_loop(controller: str) -> None:
    sc = scenario.load("square", [f'controller="{controller}"', "duration=1.0",
                                  f"gains.{controller}.gamma_v=30.0"])
    (got,) = run_batch([sc], nsim=1)
    want = loop.run(sc)
    assert (got.metrics, got.counts) == (want.metrics, want.counts)


def test_one_reference_two_controllers_the_later_group_shorter() -> None:
    """A reference is evaluated for its longest run over every group of simulations that
    shares it: with the later circle group (bsmc) shorter than the earlier one (bfsmc, 1.5 s)
    and another reference between them, the bfsmc run lost its reference after 0.5 s (found
    by the issue-17 work, where absmc / abfsmc groups came before a shorter bsmc one)."""
    scs = [scenario.load("circle", ["controller=bfsmc", "duration=1.5"]),
           scenario.load("infinity", ["controller=bfsmc", "duration=0.5"]),  # between them
           scenario.load("circle", ["controller=bsmc", "duration=0.5"])]
    for sc, r in zip(scs, run_batch(scs), strict=True):
        assert _assert_same(sc, r, _scalar(sc)) == 0.0
