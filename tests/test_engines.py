"""Batch work on either engine (issue 11 item 3): the batch engine (lockstep chunks on
mujoco.batch) and the per-run process pool give the same outcomes, on 1 and 2 workers and on a
Dask LocalCluster; tune_many steps several swarms together and gives each the result it would
get alone; the shared-outer-loop tuning protocol's pieces."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from twmr_mj import scenario
from twmr_mj.tuning import batch, gains, protocol, sweep, tune


def _task(name: str, controller: str, seed: int, dx: float, duration: float = 0.6,
          **extra: Any) -> batch.RunTask:
    sets = [f"controller={controller}", f"duration={duration}", f"seed={seed}",
            f"initial_offset.x={dx}"] + [f"{k}={v}" for k, v in extra.items()]
    return batch.RunTask(scenario.load(name, sets).as_dict(), None, (name, controller, seed))


def _tasks() -> list[batch.RunTask]:
    out = []
    for i, (name, c) in enumerate([("circle", "bsmc"), ("spiral", "bfsmc"), ("square", "pi"),
                                   ("infinity_disturbed", "bfsmc"), ("circle_friction", "bsmc"),
                                   ("square_slip", "bsmc"), ("stair", "bfsmc")]):
        out.append(_task(name, c, i, 0.01 * i))
    # one that stops early, in the middle of the list
    out.insert(3, _task("circle", "bfsmc", 9, 0.0, **{"limits.max_error": 0.05}))
    return out


def _same(a: list[batch.RunOutcome], b: list[batch.RunOutcome]) -> None:
    assert len(a) == len(b)
    for x, y in zip(a, b, strict=True):
        np.testing.assert_equal(x.metrics, y.metrics)  # bit for bit, nan == nan
        assert (x.completed, x.t_stop, x.reason, x.tag, x.counts) == \
            (y.completed, y.t_stop, y.reason, y.tag, y.counts)


def test_chunks_cover_every_task_once() -> None:
    for n, workers, cap in [(1, 2, 256), (7, 2, 256), (1000, 2, 256), (513, 8, 100), (5, 8, 3)]:
        spans = batch.chunks(n, workers, cap)
        assert spans[0][0] == 0 and spans[-1][1] == n
        assert all(a < b for a, b in spans)
        assert all(spans[i][1] == spans[i + 1][0] for i in range(len(spans) - 1))
        sizes = [b - a for a, b in spans]
        assert max(sizes) <= cap and max(sizes) - min(sizes) <= 1
        assert len(spans) >= min(workers, n)
    assert batch.chunks(0, 2) == []


def test_weighted_chunks_balance_the_work() -> None:
    """288 runs of 30 s and 72 of 50 s (the outer tunes of five trajectories): two chunks of
    equal simulated time, not of equal count; every task once, in order."""
    w = [30.0] * 288 + [50.0] * 72
    spans = batch.weighted_chunks(w, 2)
    assert spans[0][0] == 0 and spans[-1][1] == len(w) and len(spans) == 2
    loads = [sum(w[a:b]) for a, b in spans]
    assert abs(loads[0] - loads[1]) <= 50.0
    spans = batch.weighted_chunks([1.0] * 2040, 2, 256)
    assert len(spans) == 8 and max(b - a for a, b in spans) <= 256
    assert batch.weighted_chunks([100.0, 1.0, 1.0], 2) == [(0, 1), (1, 3)]


def test_engines_agree_on_one_and_two_workers() -> None:
    tasks = _tasks()
    serial = [batch.run_task(t) for t in tasks]
    assert not serial[3].completed and "max_error" in serial[3].reason
    for workers in (1, 2):
        with batch.open_executor(workers) as handle:
            seen: list[int] = []
            on_batch = batch.map_outcomes(handle, tasks, engine="batch",
                                          on_result=lambda i, o, seen=seen: seen.append(i))
            on_pool = batch.map_outcomes(handle, tasks, engine="pool")
        assert sorted(seen) == list(range(len(tasks)))
        _same(on_batch, serial)
        _same(on_pool, serial)


def test_batch_engine_on_a_local_dask_cluster() -> None:
    distributed = pytest.importorskip("distributed")
    tasks = _tasks()[:4]
    serial = [batch.run_task(t) for t in tasks]
    with distributed.LocalCluster(host="127.0.0.1", n_workers=2, threads_per_worker=1,
                                  processes=True, dashboard_address="127.0.0.1:0") as cluster, \
            batch.open_executor(scheduler=cluster.scheduler_address) as handle:
        _same(batch.map_outcomes(handle, tasks, engine="batch"), serial)


def test_unknown_engine_is_one_line() -> None:
    with pytest.raises(batch.BatchError, match="--engine gpu: expected one of auto, batch, pool"):
        batch.map_outcomes(None, [], engine="gpu")  # type: ignore[arg-type]


def test_sweep_is_the_same_on_both_engines() -> None:
    bases = sweep.bases_for(scenario.load("circle", ["duration=0.5"]).as_dict(),
                            ["bsmc", "bfsmc"])
    with batch.open_executor(2) as handle:
        a = sweep.run_sweep(bases, 4, 7, handle, engine="batch")
        b = sweep.run_sweep(bases, 4, 7, handle, engine="pool")
    for c in bases:
        np.testing.assert_equal([o.metrics for o in a.outcomes[c]],
                                [o.metrics for o in b.outcomes[c]])


# ---- tune_many and the protocol -------------------------------------------------------------
def _config(seed: int, controller: str = "bsmc") -> tune.TuneConfig:
    base = scenario.load("circle", [f"controller={controller}", "duration=0.4"]).as_dict()
    vec = protocol.protocol_vector(controller)
    return tune.TuneConfig(protocol.tuning_set(base, protocol.TUNING_DRAWS[:2]), vec,
                           tune.CostSpec("itae"), particles=4, iterations=3, seed=seed)


def test_tune_many_equals_separate_tunes(tmp_path: Path) -> None:
    configs = [_config(0), _config(1), _config(0, "bfsmc")]
    with batch.open_executor(2) as handle:
        alone = [tune.tune(c, handle, engine="pool") for c in configs]
        together = tune.tune_many(configs, handle,
                                  checkpoints=[tmp_path / f"{i}.json" for i in range(3)])
    for a, b in zip(alone, together, strict=True):
        assert a.x == b.x and a.history == b.history and a.best_cost == b.best_cost
        assert a.runs == b.runs == 3 * 4 * 2
    assert alone[0].x != alone[1].x  # the seeds matter: the comparison above is not vacuous
    assert all((tmp_path / f"{i}.json").is_file() for i in range(3))


def test_protocol_vectors_search_only_their_part() -> None:
    outer = protocol.protocol_vector("outer")
    assert outer.keys == ("backstepping.k1", "backstepping.k2", "backstepping.k3")
    assert outer.ub[1] == 200.0  # widened from 60
    for c, n in (("bsmc", 5), ("bfsmc", 8)):
        vec = protocol.protocol_vector(c)
        assert len(vec) == n and all(k.startswith(c + ".") for k in vec.keys)
    bf = protocol.protocol_vector("bfsmc")
    assert (bf.lb[bf.index("k_s_v")], bf.ub[bf.index("k_s_w")]) == (0.01, 200.0)
    # bounds not widened stay the gains module's
    assert bf.ub[bf.index("k_u_v")] == gains.gain_vector("bfsmc").ub[
        gains.gain_vector("bfsmc").index("k_u_v")]


def test_budget_scales_with_the_dimension() -> None:
    per_dim = []
    for d in (3, 5, 8, 11):
        p, it = protocol.budget(d, 20)
        assert p == d + 6
        per_dim.append(p * it / d)
    assert max(per_dim) - min(per_dim) < 0.15 * 20  # about the same evaluations per gain
    with pytest.raises(ValueError, match="budget"):
        protocol.budget(0)


def test_tuning_set_fixes_offsets_and_seeds() -> None:
    base = scenario.load("circle", ["controller=bsmc"]).as_dict()
    scs = protocol.tuning_set(base)
    assert [(s["initial_offset"]["x"], s["initial_offset"]["y"], s["initial_offset"]["theta"],
             s["seed"]) for s in scs] == list(protocol.TUNING_DRAWS)
    assert len({s["name"] for s in scs}) == len(scs)
    # every sign of every component, and theta's sign not tied to x's or y's alone
    arr = np.array(protocol.TUNING_DRAWS)[:, :3]
    assert np.all(arr.sum(axis=0) == 0)
    assert abs(np.corrcoef(arr[:, 0], arr[:, 2])[0, 1]) < 1e-12


def test_on_bound_flags_gains_at_either_bound() -> None:
    vec = protocol.protocol_vector("bsmc")
    g = {"bsmc": {"beta_v": 50.0, "beta_w": 0.13, "k_v": 2.0, "k_w": 4.0, "alpha": 0.0101}}
    assert protocol.on_bound(vec, g) == {"bsmc.beta_v": "ub", "bsmc.beta_w": "lb",
                                         "bsmc.alpha": "lb"}
    g["bsmc"]["alpha"] = 0.05
    assert "bsmc.alpha" not in protocol.on_bound(vec, g)


def test_retune_writes_files_a_scenario_can_use(tmp_path: Path) -> None:
    """The whole protocol on a tiny budget: both controllers' files carry the one shared
    backstepping table, and a scenario naming them runs behind that outer loop."""
    with batch.open_executor(2) as handle:
        res = protocol.retune(["circle"], handle, evals_per_dim=1, inner_seeds=(0, 1),
                              overrides=["duration=0.3"], workdir=tmp_path / "wd")
    r = res["circle"]
    assert len(r.outer) == 1 and [len(r.inner[c]) for c in ("bsmc", "bfsmc")] == [2, 2]
    paths = protocol.write_protocol_files(r, tmp_path / "tuned", "test")
    files = {p.name for p in paths}
    assert {"circle_outer.toml", "circle_bsmc.toml", "circle_bfsmc.toml"} <= files
    outer = gains.load_gains(tmp_path / "tuned" / "circle_outer.toml")
    for c in ("bsmc", "bfsmc"):
        gf = gains.load_gains(tmp_path / "tuned" / f"circle_{c}.toml")
        assert gf.gains["backstepping"] == outer.gains["backstepping"]
        assert gf.controller == c and gf.tuning["kept_pso_seed"] in (0, 1)
        assert gf.tuning["mean_itae"] == min(x.best_cost for x in r.inner[c]) / 4
        assert set(gf.gains[c]) == {k.split(".")[1] for k in protocol.protocol_vector(c).keys}
    shared = r.outer_best.gains["backstepping"]
    for c in ("bsmc", "bfsmc"):  # the inner tunes ran behind the shared outer loop
        for x in r.inner[c]:
            assert all(sc["gains"]["backstepping"] == shared for sc in x.config.scenarios)
        assert r.gains(c) == {"backstepping": shared, c: r.inner_best(c).gains[c]}
    best = r.inner_best("bfsmc")
    assert all(best.best_cost <= x.best_cost for x in r.inner["bfsmc"])
    assert math.isfinite(r.outer_best.best_cost)


def test_auto_engine_picks_by_batch_size(monkeypatch: pytest.MonkeyPatch) -> None:
    """auto: the pool below AUTO_MIN_PER_WORKER runs per worker, the batch engine from there."""
    used: list[Any] = []

    def fake_map_runs(handle: Any, fn: Any, items: Any, **kw: Any) -> list[Any]:
        items = list(items)
        used.append(fn)
        if fn is batch.run_chunk:
            return [[f"run{t.tag}" for t in chunk] for chunk in items]
        return [f"run{t.tag}" for t in items]

    monkeypatch.setattr(batch, "map_runs", fake_map_runs)
    base = scenario.load("circle", ["duration=0.1"]).as_dict()

    class Handle(batch.ExecutorHandle):
        pass

    handle = Handle(None, 2, "fake")  # type: ignore[arg-type]
    few = [batch.RunTask(base, None, i) for i in range(2 * batch.AUTO_MIN_PER_WORKER - 1)]
    many = [batch.RunTask(base, None, i) for i in range(2 * batch.AUTO_MIN_PER_WORKER)]
    assert batch.map_outcomes(handle, few, engine="auto") == [f"run{i}" for i in range(len(few))]
    assert used[-1] is batch.run_task
    assert batch.map_outcomes(handle, many, engine="auto") == [f"run{i}"
                                                               for i in range(len(many))]
    assert used[-1] is batch.run_chunk


def test_auto_engine_counts_runs_not_plants() -> None:
    """A sweep draws a plant per run: one compile per plant is cheap beside the run, so auto
    picks the engine by the runs per worker alone (the kernels' compiled step)."""
    from twmr_mj import commands

    base = scenario.load("circle", ["duration=0.1"]).as_dict()
    n = 2 * batch.AUTO_MIN_PER_WORKER
    shared = [batch.RunTask(base, None, i) for i in range(n)]
    assert batch.auto_engine(shared, 2) == "batch"
    per_run = []
    for i in range(n):
        d = dict(base)
        d["plant_change"] = {"m": 10.0 + 0.01 * i}
        per_run.append(batch.RunTask(d, None, i))
    assert batch.auto_engine(per_run, 2) == "batch"
    assert batch.auto_engine(shared[: n - 1], 2) == "pool"
    assert batch.auto_engine(shared, 3) == "pool"
    # the help text names the threshold
    helps = [(Path(commands.__file__).parent / f"{m}.py").read_text(encoding="utf-8")
             for m in ("batching", "study", "reproduce")]
    assert all(f"batch from {batch.AUTO_MIN_PER_WORKER} runs" in h for h in helps)

