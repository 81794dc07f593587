"""Gain vectors, gains files, batch execution (process pool and Dask), tune and sweep.

Runs here are short (0.3-1 s of simulated time) so the whole module stays quick; the Dask
cluster is a ``LocalCluster`` on 127.0.0.1.
"""

from __future__ import annotations

import concurrent.futures as cf
import json
import math
import os
import pickle
import signal
import socket
import subprocess
import sys
import time
import tomllib
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from process_groups import group_gone

from twmr_mj import cli, loop, scenario
from twmr_mj.scenario import ScenarioError
from twmr_mj.tuning import batch, gains, sweep, tune

ROOT = Path(__file__).resolve().parents[1]


def short(name: str = "circle", controller: str = "bfsmc", duration: float = 0.5,
          **extra: Any) -> dict[str, Any]:
    sets = [f'controller="{controller}"', f"duration={duration}"]
    sets += [f"{k}={json.dumps(v)}" for k, v in extra.items()]
    return scenario.load(name, sets).as_dict()


@pytest.fixture(scope="module")
def pool() -> Any:
    with batch.open_executor(2) as handle:
        yield handle


@pytest.fixture()
def threads() -> Any:
    with cf.ThreadPoolExecutor(2) as ex:
        yield batch.ExecutorHandle(ex, 2, "threads")


# ---- gain vectors ---------------------------------------------------------------------------
@pytest.mark.parametrize(("controller", "n"), [("bsmc", 8), ("bfsmc", 11)])
def test_gain_vector_covers_the_controller_and_the_outer_loop(controller: str, n: int) -> None:
    vec = gains.gain_vector(controller)
    assert len(vec) == n
    defaults = scenario.DEFAULTS["gains"]
    expect = [f"backstepping.{k}" for k in defaults["backstepping"]]
    expect += [f"{controller}.{k}" for k in defaults[controller]]
    assert sorted(vec.keys) == sorted(expect)
    x = vec.from_gains(defaults)
    assert np.all(vec.lb <= x) and np.all(x <= vec.ub), "hand-set gains inside the bounds"
    assert vec.to_gains(x) == {"backstepping": defaults["backstepping"],
                               controller: defaults[controller]}
    z = vec.to_search(x)
    assert np.allclose(vec.from_search(z), x, rtol=1e-14)
    for s in vec.specs:
        assert s.unit and ":" in s.thesis  # every bound says where it comes from


def test_bfsmc_bounds_respect_the_fuzzy_chattering_limit() -> None:
    vec = gains.gain_vector("bfsmc")
    ub = dict(zip(vec.keys, vec.ub, strict=True))
    for ch in ("v", "w"):
        assert 1.5 * ub[f"bfsmc.k_u_{ch}"] * ub[f"bfsmc.k_sdot_{ch}"] < 1.0


def test_gain_vector_bounds_errors() -> None:
    vec = gains.gain_vector("bsmc")
    with pytest.raises(gains.GainError, match=r"bsmc has 8 gains .* got 3 values"):
        vec.with_bounds(lb=[1, 2, 3])
    with pytest.raises(gains.GainError, match=r"backstepping\.k1: lb = 5 is not below ub = 1"):
        vec.with_bounds(bounds={"k1": (5, 1)})
    with pytest.raises(gains.GainError, match="bounds > 0"):
        vec.with_bounds(bounds={"alpha": (0, 1)})
    with pytest.raises(gains.GainError, match="not a gain of bsmc"):
        vec.with_bounds(bounds={"k_s_v": (1, 2)})
    with pytest.raises(gains.GainError, match="got 2 values"):
        vec.to_gains([1.0, 2.0])
    with pytest.raises(gains.GainError, match="no gain vector"):
        gains.gain_vector("pi")
    narrowed = vec.with_bounds(bounds={"bsmc.alpha": (0.02, 0.5)})
    assert narrowed.specs[-1].lb == 0.02 and vec.specs[-1].lb == 0.01
    assert gains.parse_bound("k1=0.5:20") == ("k1", (0.5, 20.0))
    assert gains.parse_vector("[55 35, 0.0001]", "lb") == [55.0, 35.0, 0.0001]
    with pytest.raises(gains.GainError):
        gains.parse_bound("k1=0.5")


# ---- gains files ----------------------------------------------------------------------------
def test_gains_file_round_trip_bit_for_bit(tmp_path: Path) -> None:
    g = {"backstepping": {"k1": 3.0000000000000004, "k2": 1e-05, "k3": 12.345678901234567},
         "bsmc": {"beta_v": 0.1 + 0.2, "beta_w": 7.0, "k_v": 2.0, "k_w": 4.0, "alpha": 0.05}}
    path = gains.save_gains(tmp_path / "g.toml", g,
                            {"controller": "bsmc", "bounds": {"backstepping.k1": [0.5, 20.0]}},
                            ["a comment"])
    gf = gains.load_gains(path)
    assert gf.gains == g and gf.controller == "bsmc"
    assert gf.tuning["bounds"] == {"backstepping.k1": [0.5, 20.0]}
    # a scenario built with the file's gains uses exactly them
    sc = scenario.from_dict(gains.apply_gains(short(controller="bsmc"), gf.gains))
    assert dict(sc.gains["bsmc"]) == g["bsmc"]


@pytest.mark.parametrize(("text", "match"), [
    ("[gains.backstepping]\nk1 = -1\n", "gains.backstepping.k1' = -1"),
    ("[gains.bsmc]\nkv = 1\n", "unknown key 'gains.bsmc.kv'"),
    ("[gains.fancy]\nk = 1\n", "unknown key 'gains.fancy'"),
    ("k1 = 3\n", "unknown key 'k1'"),
    ("[tuning]\nx = 1\n", "at least one"),
    ("[gains\n", "not valid TOML"),
])
def test_bad_gains_files(tmp_path: Path, text: str, match: str) -> None:
    p = tmp_path / "bad.toml"
    p.write_text(text)
    with pytest.raises(ScenarioError, match=match):
        gains.load_gains(p)
    with pytest.raises(ScenarioError, match="no such gains file"):
        gains.load_gains(tmp_path / "missing.toml")


# ---- batch ----------------------------------------------------------------------------------
def _square(x: int) -> int:
    time.sleep(0.001 * (x % 3))
    return x * x


def test_map_runs_keeps_order_with_a_small_window(threads: batch.ExecutorHandle) -> None:
    seen: list[int] = []
    out = batch.map_runs(threads, _square, range(50), window=3,
                         on_result=lambda i, r: seen.append(i))
    assert out == [x * x for x in range(50)]
    assert sorted(seen) == list(range(50))


def test_run_task_matches_a_direct_run_and_pickles(pool: batch.ExecutorHandle) -> None:
    data = short(duration=0.4)
    task = batch.RunTask(data, None, "t")
    assert pickle.loads(pickle.dumps(task)) == task
    direct = loop.run(scenario.from_dict(data)).metrics
    [remote] = batch.map_runs(pool, batch.run_task, [task])
    np.testing.assert_equal(remote.metrics, direct)  # nan (a 0.4 s run never settles) == nan
    assert remote.completed and remote.tag == "t"
    assert remote.worker != os.getpid() and remote.worker_peak_rss_kb > 0
    np.testing.assert_equal(pickle.loads(pickle.dumps(remote)).metrics, remote.metrics)


def test_a_stopped_run_is_charged_for_the_rest_of_the_run() -> None:
    data = short(duration=2.0)
    data["limits"]["max_error"] = 0.05  # the 0.14 m initial offset passes it at once
    out = batch.run_task(batch.RunTask(data))
    assert not out.completed and out.t_stop < 0.1 and "max_error" in out.reason
    m = tune.penalised_metrics(out)
    T, t, e_b = 2.0, out.t_stop, max(0.05, out.metrics["max_error"])
    assert m["iae"] == pytest.approx(out.metrics["iae"] + e_b * (T - t))
    assert m["itae"] == pytest.approx(out.metrics["itae"] + e_b * (T * T - t * t) / 2)
    ok = batch.run_task(batch.RunTask(short(duration=2.0)))
    assert ok.completed and tune.penalised_metrics(ok)["itae"] == ok.metrics["itae"]
    assert m["itae"] > tune.penalised_metrics(ok)["itae"]


def test_cost_spec() -> None:
    out = batch.RunOutcome({"itae": 1.0, "iae": 2.0, "ise": 3.0, "mse": 4.0, "effort": 10.0,
                            "max_error": 0.1}, True, 1.0, 1.0, 2.0)
    assert tune.CostSpec("iae")(out) == 2.0
    assert tune.CostSpec("itae", 0.5)(out) == 6.0
    assert tune.CostSpec("ise", 0.1).label == "ise + 0.1 effort"
    with pytest.raises(tune.TuneError, match="unknown cost; expected one of itae, iae"):
        tune.CostSpec("itea")


# ---- the Dask path gives the pool's numbers -------------------------------------------------
def test_sweep_on_a_local_dask_cluster_equals_the_process_pool(pool: batch.ExecutorHandle
                                                                ) -> None:
    distributed = pytest.importorskip("distributed")
    bases = sweep.bases_for(short(duration=0.5), ["bsmc", "bfsmc"])
    on_pool = sweep.run_sweep(bases, 5, 42, pool)
    with distributed.LocalCluster(host="127.0.0.1", n_workers=2, threads_per_worker=1,
                                  processes=True, dashboard_address="127.0.0.1:0") as cluster, \
            batch.open_executor(scheduler=cluster.scheduler_address) as dask_handle:
        assert dask_handle.description.startswith("dask tcp://127.0.0.1:")
        on_dask = sweep.run_sweep(bases, 5, 42, dask_handle)
    for c in ("bsmc", "bfsmc"):
        a = [o.metrics for o in on_pool.outcomes[c]]
        b = [o.metrics for o in on_dask.outcomes[c]]
        np.testing.assert_equal(a, b)  # bit for bit (nan == nan: short runs never settle)
    np.testing.assert_equal(on_pool.stats(), on_dask.stats())
    assert on_pool.draws == on_dask.draws


# ---- sweep ----------------------------------------------------------------------------------
def test_draws_are_seeded_and_applied_as_scenario_keys() -> None:
    a, b, c = sweep.make_draws(4, 1), sweep.make_draws(4, 1), sweep.make_draws(4, 2)
    assert a == b and a != c
    base = short()
    data = sweep.scenario_for_draw(base, a[0])
    sc = scenario.from_dict(data)
    assert sc.plant_params().m == a[0]["plant_change.m"]
    assert sc.plant_params().I == a[0]["plant_change.I"]
    assert sc.friction == (a[0]["friction.right"], a[0]["friction.left"])
    assert sc.seed == a[0]["seed"]
    assert sc.torque_disturbance[2] == a[0]["disturbances.torque.sine_amplitude"]
    assert sc.torque_disturbance[3] == sweep.SINE_OMEGA
    assert sc.pose_noise_std[0] == pytest.approx(0.002 * a[0]["pose_noise_scale"])
    for d in sweep.DISTRIBUTIONS:
        for draw in a:
            assert d.low <= draw[d.key] <= d.high
    with pytest.raises(sweep.SweepError):
        sweep.make_draws(0, 1)


def test_sweep_stats_and_box_plot(tmp_path: Path, threads: batch.ExecutorHandle) -> None:
    bases = sweep.bases_for(short(duration=0.3), ["bsmc", "bfsmc"])
    res = sweep.run_sweep(bases, 6, 0, threads)
    stats = res.stats()
    for c in ("bsmc", "bfsmc"):
        iae = res.values(c, "iae")
        assert stats[c]["iae"]["median"] == pytest.approx(float(np.median(iae)))
        assert stats[c]["iae"]["p95"] == pytest.approx(float(np.percentile(iae, 95)))
        assert stats[c]["runs"] == 6
    assert "IAE median" in res.table()
    png = sweep.box_plot(res, tmp_path / "box.png")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    json.dumps(res.summary(), allow_nan=False)


# ---- tune -----------------------------------------------------------------------------------
def _config(particles: int = 4, iterations: int = 3, **kw: Any) -> tune.TuneConfig:
    scs = (short(duration=0.4), short("spiral", duration=0.4))
    return tune.TuneConfig(scs, gains.gain_vector("bfsmc"), particles=particles,
                           iterations=iterations, seed=5, **kw)


def test_tune_is_deterministic_and_its_best_gains_reproduce_the_best_cost(
        threads: batch.ExecutorHandle) -> None:
    a = tune.tune(_config(), threads)
    b = tune.tune(_config(), threads)
    assert a.gains == b.gains and a.history == b.history
    assert a.runs == 4 * 3 * 2
    assert a.best_cost <= a.default_cost and a.history[0] <= a.default_cost
    # the cost is a pure function of the gains: rerunning the best gains gives the best cost
    total = 0.0
    for sc in _config().scenarios:
        out = batch.run_task(batch.RunTask(gains.apply_gains(sc, a.gains)))
        total += tune.CostSpec()(out)
    assert total == pytest.approx(a.best_cost, rel=0, abs=1e-15)
    assert sum(a.best_breakdown.values()) == pytest.approx(a.best_cost)


def test_tune_checkpoint_and_resume_equal_an_uninterrupted_tune(
        tmp_path: Path, threads: batch.ExecutorHandle) -> None:
    straight = tune.tune(_config(iterations=4), threads)
    ck = tmp_path / "ck.json"

    def stop_after_two(event: str, info: Any) -> None:
        if event == "iteration" and info["iteration"] == 2:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        tune.tune(_config(iterations=4), threads, checkpoint=ck, progress=stop_after_two)
    assert json.loads(ck.read_text())["pso"]["iteration"] == 2
    resumed = tune.tune(_config(iterations=4), threads, checkpoint=ck, resume=True)
    assert resumed.gains == straight.gains
    assert resumed.history == straight.history
    assert resumed.default_cost == straight.default_cost
    assert resumed.runs == straight.runs
    with pytest.raises(tune.TuneError, match="different particles"):
        tune.tune(_config(particles=5, iterations=4), threads, checkpoint=ck, resume=True)
    with pytest.raises(tune.TuneError, match="no checkpoint"):
        tune.tune(_config(), threads, checkpoint=tmp_path / "none.json", resume=True)


def test_write_outputs(tmp_path: Path, threads: batch.ExecutorHandle) -> None:
    res = tune.tune(_config(iterations=2), threads)
    paths = tune.write_outputs(res, tmp_path / "t_bfsmc.toml")
    gf = gains.load_gains(paths[0])
    assert gf.gains == res.gains and gf.controller == "bfsmc"
    assert gf.tuning["particles"] == 4 and gf.tuning["scenarios"] == ["circle", "spiral"]
    doc = json.loads(paths[1].read_text())
    assert doc["history"] == res.history and doc["best_cost"] == res.best_cost
    assert paths[2].read_bytes()[:4] == b"\x89PNG"


# ---- command line: bad input exits 2 before any run ----------------------------------------
def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


BAD_TUNE = [
    (["--cost", "itea"], "unknown cost"),
    (["--bound", "k1=5:1"], "lb = 5 is not below ub = 1"),
    (["--lb", "55,35,0.0001,0.2,0.13,0.12,0.11,0.1,0.4"], "has 11 gains"),
    (["--ub", "1,2"], "has 11 gains"),
    (["--bound", "nope=1:2"], "not a gain of bfsmc"),
    (["--effort-weight", "-1"], "effort-weight"),
    (["--particles", "1"], "particles"),
    (["--workers", "0"], "--workers 0"),
    (["--scheduler", "localhost:8786"], "tcp://HOST:PORT"),
    (["--scheduler", "tcp://127.0.0.1:{port}"], "cannot reach the scheduler"),
    (["--resume"], "no checkpoint"),
    (["--set", "gains.bfsmc.k_u_v=-3"], "gains.bfsmc.k_u_v"),
]
BAD_SWEEP = [
    (["--controllers", "bsmc,fuzzy"], "'fuzzy' is not one of"),
    (["-n", "0"], "-n 0"),
    (["--scheduler", "tcp://127.0.0.1:{port}"], "cannot reach the scheduler"),
    (["--gains", "{missing}"], "no such gains file"),
    (["--workers", "-2"], "--workers -2"),
]


@pytest.mark.parametrize(("command", "args", "match"),
                         [("tune", a, m) for a, m in BAD_TUNE]
                         + [("sweep", a, m) for a, m in BAD_SWEEP])
def test_bad_input_exits_2_before_any_run(command: str, args: list[str], match: str,
                                          tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                          capsys: pytest.CaptureFixture[str]) -> None:
    def no_runs(*_: Any, **__: Any) -> Any:
        raise AssertionError("a run was started")

    monkeypatch.setattr(batch, "map_runs", no_runs)
    monkeypatch.chdir(tmp_path)
    args = [a.format(port=_free_port(), missing=tmp_path / "missing.toml") for a in args]
    argv = [command, "circle", "--duration", "0.2", *args]
    if command == "tune":
        argv += ["--controller", "bfsmc"]
    code = cli.main(argv)
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2
    assert len(err) == 1 and err[0].startswith("twmr-mj: error: ") and match in err[0], err
    assert list(tmp_path.iterdir()) == []  # nothing written


def test_cli_tune_and_sweep_end_to_end(tmp_path: Path, capsys: pytest.CaptureFixture[str]
                                       ) -> None:
    out = tmp_path / "c_bsmc.toml"
    code = cli.main(["tune", "circle", "square", "--controller", "bsmc", "--duration", "0.3",
                     "--particles", "3", "--iterations", "2", "--workers", "2", "--out",
                     str(out), "--json"])
    assert code == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["runs"] == 12 and doc["scenarios"] == ["circle", "square"]
    for suffix in (".toml", ".convergence.json", ".convergence.png", ".checkpoint.json"):
        assert (tmp_path / f"c_bsmc{suffix}").is_file()
    tuned = tomllib.loads(out.read_text())
    assert tuned["gains"]["bsmc"] == doc["gains"]["bsmc"]
    # resume of a finished tune runs nothing and writes the same gains
    assert cli.main(["tune", "circle", "square", "--controller", "bsmc", "--duration", "0.3",
                     "--particles", "3", "--iterations", "2", "--out", str(out),
                     "--resume", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["gains"] == doc["gains"]
    png = tmp_path / "box.png"
    code = cli.main(["sweep", "circle", "-n", "3", "--duration", "0.3", "--gains", str(out),
                     "--plot", str(png), "--workers", "2"])
    text = capsys.readouterr().out
    assert code == 0 and "bsmc" in text and "bfsmc" in text and "IAE median" in text
    assert png.read_bytes()[:4] == b"\x89PNG"


def _env() -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(ROOT), env.get("PYTHONPATH", "")) if p)
    env["MPLBACKEND"] = "Agg"
    return env


@pytest.mark.slow
def test_ctrl_c_stops_a_tune_cleanly_and_resume_finishes_it(tmp_path: Path) -> None:
    out = tmp_path / "s_bfsmc.toml"
    argv = [sys.executable, "-m", "twmr_mj.cli", "tune", "circle", "--controller", "bfsmc",
            "--duration", "0.5", "--particles", "4", "--iterations", "40", "--workers", "2",
            "--out", str(out)]
    def default_sigint() -> None:  # a background shell job would leave SIGINT ignored
        signal.signal(signal.SIGINT, signal.SIG_DFL)

    proc = subprocess.Popen(argv, cwd=tmp_path, env=_env(), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True,
                            preexec_fn=default_sigint)
    ck = tmp_path / "s_bfsmc.checkpoint.json"
    deadline = time.monotonic() + 60
    while not ck.exists() and time.monotonic() < deadline:
        time.sleep(0.1)
    time.sleep(0.3)
    os.killpg(proc.pid, signal.SIGINT)  # what a terminal's Ctrl-C does: the whole group
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "Traceback" not in err and "--resume" in err and "interrupted" in err
    done = json.loads(ck.read_text())["pso"]["iteration"]
    assert 1 <= done < 40
    assert group_gone(proc.pid, 10.0), "a process of the tune outlived it"
    resumed = subprocess.run([*argv, "--resume", "--json"], cwd=tmp_path, env=_env(),
                             capture_output=True, text=True, timeout=300, check=True)
    straight = subprocess.run([*argv, "--out", str(tmp_path / "x.toml"), "--json"],
                              cwd=tmp_path, env=_env(), capture_output=True, text=True,
                              timeout=300, check=True)
    a, b = json.loads(resumed.stdout), json.loads(straight.stdout)
    assert a["gains"] == b["gains"] and a["history"] == b["history"]
    assert math.isfinite(a["best_cost"])
