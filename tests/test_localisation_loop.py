"""The fused estimator in the closed loop (issue 16): the arena scenarios load and run, the
estimate tracks the truth with no pose sensor, the counts are reported, the batch engine
hands such runs to the pool (with one line) or refuses them, and the bad inputs of issue 16
are one line, exit 2."""

from __future__ import annotations

import contextlib
import io
import math
from pathlib import Path

import numpy as np
import pytest

from twmr_mj import cli, loop, scenario
from twmr_mj.lockstep.engine import BatchInputError, run_batch
from twmr_mj.tuning import batch

ARENA = [f"arena_{t}" for t in ("circle", "infinity", "spiral", "square", "stair")]


def test_every_arena_scenario_loads_fused_in_the_arena() -> None:
    for name in ARENA:
        sc = scenario.load(name)
        assert sc.estimator == "fused" and sc.scene == "arena" and sc.duration == 60.0
        assert scenario.from_dict(sc.as_dict(), sc.source) == sc


def test_fused_estimate_tracks_without_a_pose_sensor() -> None:
    """8 s of the circle: the estimate stays within 2 cm of the truth; the lidar corrected at
    10 Hz, the gyro predicted at 200 Hz; a pose-sensor outlier burst changes nothing (the
    fused estimate never reads the pose sensor)."""
    sets = ["duration=8"]
    res = loop.run(scenario.load("arena_circle", sets), trace_every=0.01)
    tr = res.trace
    err = np.hypot(tr["x_hat"] - tr["x"], tr["y_hat"] - tr["y"])
    assert err.max() < 0.02, err.max()
    c = res.counts
    assert c["lidar_scans"] == 79 and c["fused_predict"] == 1599
    assert c["lidar_updates"] >= 75 and c["fused_reinit"] == 0
    worse = loop.run(scenario.load("arena_circle", [*sets, "faults.outlier_probability=0.5",
                                                    "faults.outlier_size=1.0"]),
                     trace_every=0.01)
    np.testing.assert_array_equal(worse.trace["x_hat"], tr["x_hat"])


def test_fused_runs_are_seeded() -> None:
    a = loop.run(scenario.load("arena_square", ["duration=2", "seed=3"]), trace_every=0.01)
    b = loop.run(scenario.load("arena_square", ["duration=2", "seed=3"]), trace_every=0.01)
    c = loop.run(scenario.load("arena_square", ["duration=2", "seed=4"]), trace_every=0.01)
    np.testing.assert_array_equal(a.trace["x_hat"], b.trace["x_hat"])
    assert not np.array_equal(a.trace["x_hat"], c.trace["x_hat"])


def test_the_batch_engine_refuses_and_the_pool_takes_fused_runs() -> None:
    sc = scenario.load("arena_circle", ["duration=0.3"])
    with pytest.raises(BatchInputError, match="fused"):
        run_batch([sc])
    tasks = [batch.RunTask(sc.as_dict(), None, 0),
             batch.RunTask(scenario.load("circle", ["duration=0.3"]).as_dict(), None, 1)]
    err = io.StringIO()
    with contextlib.redirect_stderr(err), batch.open_executor(1) as handle:
        outs = batch.map_outcomes(handle, tasks, engine="batch")
    assert [o.completed for o in outs] == [True, True]
    lines = err.getvalue().strip().splitlines()
    assert len(lines) == 1 and "1 run(s)" in lines[0] and "pool" in lines[0]
    np.testing.assert_equal(outs[0].metrics, batch.run_task(tasks[0]).metrics)  # nan == nan


@pytest.mark.parametrize("sets, key", [
    (["sensors.imu.rate=400"], "sensors.imu.rate"),
    (["sensors.lidar.rate=3"], "sensors.lidar.rate"),
    (["sensors.lidar.rate=2000"], "sensors.lidar.rate"),
    (["sensors.lidar.rays=0"], "sensors.lidar.rays"),
    (["sensors.lidar.max_range=0"], "sensors.lidar.max_range"),
    (["sensors.lidar.max_range=-1"], "sensors.lidar.max_range"),
    (["sensors.lidar.min_range=20"], "sensors.lidar.min_range"),
    (["sensors.lidar.dropout_probability=1"], "sensors.lidar.dropout_probability"),
    (["sensors.encoder.lines=0"], "sensors.encoder.lines"),
    (["sensors.encoder.gear_ratio=0"], "sensors.encoder.gear_ratio"),
    (["scene=plain"], "estimator"),
    (["scene=forest"], "scene"),
    (["fused.beam_stride=0"], "fused.beam_stride"),
    (["fused.min_accept=1.5"], "fused.min_accept"),
])
def test_bad_sensor_input_is_one_line_exit_2(tmp_path: Path, sets: list[str], key: str) -> None:
    out_dir = tmp_path / "plots"
    stderr, stdout = io.StringIO(), io.StringIO()
    args = ["scenario", "arena_circle", "--duration", "0.01", "--plot", str(out_dir)]
    for s in sets:
        args += ["--set", s]
    with contextlib.redirect_stderr(stderr), contextlib.redirect_stdout(stdout):
        code = cli.main(args)
    err = stderr.getvalue()
    assert code == 2, err
    assert stdout.getvalue() == ""
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert key in err and "arena_circle.toml" in err
    assert not out_dir.exists()


def test_plain_scenarios_ignore_the_sensor_relations() -> None:
    """The sensors' rate checks apply only where they run: a plain scenario at 500 Hz control
    (where the default 200 Hz IMU does not fit) still loads."""
    sc = scenario.load("circle", ["timing.control_dt=0.002"])
    assert sc.estimator == "ekf" and math.isclose(sc.control_dt, 0.002)


def test_rerun_shows_the_map_the_scan_and_the_fused_ellipse(tmp_path: Path) -> None:
    """Headless: an .rrd of 2 s of the arena circle, read back: the map (static boxes and
    pillars), one lidar scan per 0.1 s with its returns placed from the estimate (within a few
    cm of a wall or pillar), and the covariance ellipse scaled by the fused filter's P."""
    from rerun.chunk import RrdReader

    from twmr_mj.localisation.arena_map import load_map
    from twmr_mj.recorders.rerun_sink import RerunSession

    path = tmp_path / "arena.rrd"
    session = RerunSession(save=path)
    res = loop.run(scenario.load("arena_circle", ["duration=2"]),
                   recorders=[session.recorder()])
    session.close()
    static = {c.entity_path for c in RrdReader(path).stream().filter(is_static=True)
              .to_chunks()}
    assert {"/world/map/boxes", "/world/map/landmarks"} <= static
    times, points = [], []
    for chunk in RrdReader(path).stream().filter(content="/world/lidar/scan",
                                                 is_static=False).to_chunks():
        if chunk.entity_path != "/world/lidar/scan":
            continue
        rb = chunk.to_record_batch()
        times += (rb.column("sim_time").cast("int64").to_numpy() * 1e-9).tolist()
        col = next(n for n in rb.schema.names if n.endswith("positions"))
        points += [np.asarray(p, dtype=float) for p in rb.column(col).to_pylist()]
    assert len(times) == res.counts["lidar_scans"] == 19
    np.testing.assert_allclose(sorted(times), 0.1 * np.arange(1, 20), atol=1e-9)
    arena = load_map()
    pts = np.vstack(points)[:, :2]
    rel = pts[:, None, :] - arena.seg_p[None]
    e = arena.seg_e
    t = np.clip(np.sum(rel * e, axis=2) / np.sum(e * e, axis=1), 0.0, 1.0)
    d_seg = np.linalg.norm(rel - t[..., None] * e[None], axis=2).min(axis=1)
    d_circ = np.abs(np.linalg.norm(pts[:, None, :] - arena.circ_c[None], axis=2)
                    - arena.circ_r).min(axis=1)
    d = np.minimum(d_seg, d_circ)
    assert np.median(d) < 0.03 and np.quantile(d, 0.99) < 0.3, (np.median(d), d.max())
    ellipse = [c for c in RrdReader(path).stream().filter(content="/world/ekf",
                                                          is_static=False).to_chunks()
               if c.entity_path == "/world/ekf"]
    assert ellipse


@pytest.mark.slow
def test_a_shove_is_flagged_as_slip_and_the_lidar_pulls_the_estimate_back() -> None:
    """arena_square_shove (100 N sideways for 0.2 s at 10 s): the wheels slip and the chassis
    turns, the odometry-gyro yaw-rate gap flags slip; 4 s later the fused estimate is back
    within 1 cm while dead reckoning on the same sensors (every scan refused) stays > 3 cm
    off (measured: 0.2 mm against 6.1 cm at 16 s)."""
    def run(extra: list[str]) -> tuple[float, dict[str, int]]:
        r = loop.run(scenario.load("arena_square_shove", ["duration=14", *extra]),
                     trace_every=0.01)
        tr = r.trace
        return float(np.hypot(tr["x_hat"][-1] - tr["x"][-1],
                              tr["y_hat"][-1] - tr["y"][-1])), r.counts

    err, counts = run([])
    assert counts["slip_events"] >= 1 and counts["slip_samples"] >= 10
    assert err < 0.01
    err_odo, counts_odo = run(["fused.min_beams=1000000", "fused.reacquire_after=0"])
    assert counts_odo["lidar_updates"] == 0 and err_odo > 0.03
    quiet = loop.run(scenario.load("arena_square", ["duration=14"]))
    assert quiet.counts["slip_events"] == 0  # no false alarm on the nominal square
