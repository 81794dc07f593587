"""Recorders (issue 6): every recording is read back and checked against the simulation.

- rerun ``.rrd`` (``rerun.chunk.RrdReader``): poses equal the simulated ones (to float32, how
  rerun stores positions), one row per frame handed to the recorder, the blueprint and metrics;
- MCAP (``mcap``'s indexed reader, ``NonSeekingReader`` for a torn file, rerun's converter):
  every frame exactly, message counts per channel equal the run's, Foxglove messages decode;
- a process SIGKILLed while recording leaves a torn ``.partial`` whose messages reach to within
  one second (of simulation time) of the kill;
- bad input: one line, exit code 2, an existing file never overwritten half way.

No display, no network: servers bind 127.0.0.1 and are stopped by the test.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import threading
import time
import urllib.request
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from cli_runner import run_cli
from foxglove_schemas_protobuf.FrameTransform_pb2 import FrameTransform
from foxglove_schemas_protobuf.PoseInFrame_pb2 import PoseInFrame
from mcap.reader import NonSeekingReader, make_reader
from rerun.chunk import McapReader, RrdReader

from twmr_mj import loop, scenario
from twmr_mj.loop import FRAME_FIELDS, FRAME_INDEX, TraceRecorder
from twmr_mj.recorders import replay
from twmr_mj.recorders.mcap_sink import (
    McapFile,
    McapRecorder,
    decode_frame,
    encode_frames,
    frame_message_class,
)
from twmr_mj.recorders.paths import OutputPathError, partial_path
from twmr_mj.recorders.rerun_sink import RerunSession

ROOT = Path(__file__).resolve().parents[1]
IX = FRAME_INDEX
F32 = {"rtol": 1e-6, "atol": 1e-6}  # rerun keeps positions and quaternions as float32


def short(duration: float = 2.0, **over: Any) -> scenario.Scenario:
    sets = [f"duration={duration}", *(f"{k}={json.dumps(v)}" for k, v in over.items())]
    return scenario.load("spiral", sets)


def cli(*args: str, cwd: Path, env: dict[str, str] | None = None
        ) -> subprocess.CompletedProcess[str]:
    """The command in this process (``cli_runner``: output at the file descriptors, the exit
    code ``sys.exit(main())``'s)."""
    return run_cli(args, cwd=cwd, env=env)


def cli_process(*args: str, cwd: Path, env: dict[str, str] | None = None,
                timeout: float = 120) -> subprocess.CompletedProcess[str]:
    """The command as a child process (a server it starts ends with it)."""
    e = dict(os.environ if env is None else env)
    e["PYTHONPATH"] = os.pathsep.join(p for p in (str(ROOT), e.get("PYTHONPATH", "")) if p)
    return subprocess.run([sys.executable, "-m", "twmr_mj.cli", *args], cwd=cwd, env=e,
                          capture_output=True, text=True, timeout=timeout, check=False)


def assert_user_error(proc: subprocess.CompletedProcess[str], *words: str) -> str:
    assert proc.returncode == 2, (proc.returncode, proc.stderr)
    assert "Traceback" not in proc.stderr
    lines = proc.stderr.splitlines()
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith("twmr-mj: error: "), lines[0]
    for w in words:
        assert w in lines[0], (w, lines[0])
    return lines[0]


# ---- reading recordings back ---------------------------------------------------------------


def rrd_columns(path: Path, entity: str) -> dict[str, np.ndarray]:
    """The temporal rows of one entity: ``sim_time`` [s] and each component as an array."""
    out: dict[str, list[Any]] = {}
    for chunk in RrdReader(path).stream().filter(content=entity, is_static=False).to_chunks():
        if chunk.entity_path != entity:
            continue
        rb = chunk.to_record_batch()
        for name in rb.schema.names:
            if name == "sim_time":
                out.setdefault(name, []).extend(
                    (rb.column(name).cast("int64").to_numpy() * 1e-9).tolist())
            elif ":" in name:
                out.setdefault(name, []).extend(rb.column(name).to_pylist())
    order = np.argsort(out["sim_time"], kind="stable")
    return {k: np.asarray(v, dtype=float).reshape(len(v), -1)[order] if k != "sim_time"
            else np.asarray(v)[order] for k, v in out.items()}


def rrd_static_paths(path: Path) -> set[str]:
    return {c.entity_path for c in RrdReader(path).stream().filter(is_static=True).to_chunks()}


def mcap_messages(path: Path) -> dict[str, list[tuple[int, bytes]]]:
    out: dict[str, list[tuple[int, bytes]]] = {}
    with open(path, "rb") as f:
        for _, channel, msg in make_reader(f).iter_messages(log_time_order=True):
            out.setdefault(channel.topic, []).append((msg.log_time, msg.data))
    return out


# ---- rerun ---------------------------------------------------------------------------------


def test_rrd_poses_and_counts_match_the_run(tmp_path: Path) -> None:
    sc = short(3.0)
    path = tmp_path / "run.rrd"
    session = RerunSession(save=path)
    rec = session.recorder()
    trace = TraceRecorder(rec.rate)  # the same frames the recorder got: the oracle
    result = loop.run(sc, recorders=[rec, trace])
    session.close()
    assert path.exists() and not partial_path(path).exists()
    sim = trace.columns()
    n = len(sim["t"])
    assert n == rec.frames == round(3.0 * 50)

    robot = rrd_columns(path, "/world/robot")
    assert robot["sim_time"] == pytest.approx(sim["t"], abs=1e-9)
    np.testing.assert_allclose(robot["Transform3D:translation"],
                               np.column_stack([sim["x"], sim["y"], sim["z"]]), **F32)
    np.testing.assert_allclose(robot["Transform3D:quaternion"],
                               np.column_stack([sim["qx"], sim["qy"], sim["qz"], sim["qw"]]),
                               **F32)
    ekf = rrd_columns(path, "/world/ekf")
    np.testing.assert_allclose(ekf["Transform3D:translation"][:, :2],
                               np.column_stack([sim["x_hat"], sim["y_hat"]]), **F32)
    meas = rrd_columns(path, "/world/measurements")
    np.testing.assert_allclose(meas["Points3D:positions"][:, :2],
                               np.column_stack([sim["z_x"], sim["z_y"]]), **F32)
    errors = rrd_columns(path, "/plots/pose_error")
    np.testing.assert_allclose(errors["Scalars:scalars"],
                               np.column_stack([sim["x_e"], sim["y_e"], sim["theta_e"]]))
    for ent in ("/world/robot/wheel_right", "/world/robot/wheel_left", "/world/path/true",
                "/world/path/estimate", "/world/reference_pose", "/plots/tracking_error",
                "/plots/torque", "/plots/voltage", "/plots/sliding", "/plots/fuzzy"):
        assert len(rrd_columns(path, ent)["sim_time"]) == n, ent
    static = rrd_static_paths(path)
    for ent in ("/world/robot/chassis_plate", "/world/robot/caster", "/world/reference",
                "/world/robot/wheel_right/wheel_right_visual", "/metrics", "/scenario"):
        assert ent in static, ent
    reader = RrdReader(path)
    assert len(reader.recordings()) == 1 and len(reader.blueprints()) == 1
    assert result.completed


def test_rrd_geometry_is_the_mjcf(tmp_path: Path) -> None:
    from twmr_mj.plant import Plant

    path = tmp_path / "geo.rrd"
    session = RerunSession(save=path)
    loop.run(short(0.1), recorders=[session.recorder()])
    session.close()
    model = Plant().model
    plate = model.geom("chassis_plate")
    got = {c.entity_path: c.to_record_batch() for c in RrdReader(path).stream()
           .filter(is_static=True).to_chunks()}
    box = got["/world/robot/chassis_plate"]
    np.testing.assert_allclose(box.column("Boxes3D:half_sizes").to_pylist()[0][0],
                               plate.size, rtol=1e-6)
    np.testing.assert_allclose(box.column("Boxes3D:centers").to_pylist()[0][0], plate.pos,
                               rtol=1e-6)
    cyl = got["/world/robot/wheel_left/wheel_left_visual"]
    wheel = model.geom("wheel_left_visual")
    assert cyl.column("Cylinders3D:radii").to_pylist()[0][0] == pytest.approx(wheel.size[0])
    assert cyl.column("Cylinders3D:lengths").to_pylist()[0][0] == pytest.approx(
        2 * wheel.size[1])
    assert "/world/robot/wheel_right" not in got  # collision-only sphere (group 3) left out


# ---- MCAP ----------------------------------------------------------------------------------


def test_mcap_every_frame_and_counts_match_the_run(tmp_path: Path) -> None:
    sc = short(2.0)
    path = tmp_path / "run.mcap"
    rec = McapRecorder(path)
    trace = TraceRecorder(None)
    result = loop.run(sc, recorders=[rec, trace])
    assert path.exists() and not partial_path(path).exists()
    n = len(trace.rows)
    assert n == rec.frames == 2000
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None and summary.statistics is not None
    counts = {summary.channels[c].topic: k
              for c, k in summary.statistics.channel_message_counts.items()}
    n_meas = int(sum(row[IX["new_measurement"]] for row in trace.rows))
    assert n_meas == result.counts["measurements"] - result.counts.get("dropped_measurements", 0)
    assert counts == {"/robot/transform": n, "/reference/pose": n, "/estimate/pose": n,
                      "/measurement/pose": n_meas, "/frame": n, "/scene": 1}
    assert summary.statistics.message_count == rec.messages
    assert len(summary.chunk_indexes) >= 4  # chunked (a flush every 0.5 s of sim time)
    assert all(ci.message_index_offsets for ci in summary.chunk_indexes)  # indexed

    msgs = mcap_messages(path)
    frames = np.array([decode_frame(d) for _, d in msgs["/frame"]])
    np.testing.assert_array_equal(frames, np.array(trace.rows))  # bit for bit
    times = np.array([t for t, _ in msgs["/frame"]])
    np.testing.assert_array_equal(times, np.rint(frames[:, IX["t"]] * 1e9).astype(np.int64))
    for k in (0, 777, n - 1):
        row = trace.rows[k]
        tf = FrameTransform.FromString(msgs["/robot/transform"][k][1])
        assert (tf.translation.x, tf.translation.y, tf.translation.z) == (
            row[IX["x"]], row[IX["y"]], row[IX["z"]])
        assert (tf.rotation.w, tf.rotation.x, tf.rotation.y, tf.rotation.z) == (
            row[IX["qw"]], row[IX["qx"]], row[IX["qy"]], row[IX["qz"]])
        assert tf.parent_frame_id == "world" and tf.child_frame_id == "chassis"
        assert tf.timestamp.seconds * 10**9 + tf.timestamp.nanos == msgs["/frame"][k][0]
        ref = PoseInFrame.FromString(msgs["/reference/pose"][k][1])
        assert (ref.pose.position.x, ref.pose.position.y) == (row[IX["x_r"]], row[IX["y_r"]])
        yaw = 2 * np.arctan2(ref.pose.orientation.z, ref.pose.orientation.w)
        assert np.remainder(yaw - row[IX["theta_r"]] + np.pi, 2 * np.pi) - np.pi == (
            pytest.approx(0.0, abs=1e-12))
        est = PoseInFrame.FromString(msgs["/estimate/pose"][k][1])
        assert (est.pose.position.x, est.pose.position.y) == (row[IX["x_hat"]], row[IX["y_hat"]])
    with open(path, "rb") as f:
        meta = {m.name: dict(m.metadata) for m in make_reader(f).iter_metadata()}
    got = json.loads(meta["twmr_mj.result"]["summary"])
    assert got["metrics"]["itae"] == result.metrics["itae"]
    assert json.loads(meta["twmr_mj.run"]["scenario"])["duration"] == 2.0


def test_frame_encoding_is_protobuf() -> None:
    rng = np.random.default_rng(1)
    rows = rng.normal(size=(5, len(FRAME_FIELDS))) * 10.0 ** rng.integers(-9, 9, (5, 1))
    rows[0] = 0.0
    cls = frame_message_class()
    for row, data in zip(rows, encode_frames(rows), strict=True):
        msg = cls.FromString(data.tobytes())
        assert tuple(getattr(msg, f) for f in FRAME_FIELDS) == tuple(row)
        assert decode_frame(data.tobytes()) == tuple(row)
        # and a frame encoded by protobuf itself (zeros omitted) decodes the same
        assert decode_frame(cls(**dict(zip(FRAME_FIELDS, row, strict=True)))
                            .SerializeToString()) == tuple(row)


def test_rerun_converts_the_mcap(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    trace = TraceRecorder(None)
    loop.run(short(1.0), recorders=[McapRecorder(path), trace])
    sim = np.array(trace.rows)
    rows: dict[str, list[Any]] = {}
    reader = McapReader(path, timeline_type="duration_ns")
    for chunk in reader.stream().filter(content="/robot/transform", is_static=False).to_chunks():
        rb = chunk.to_record_batch()
        rows.setdefault("t", []).extend(rb.column("message_log_time").cast("int64").to_pylist())
        rows.setdefault("xyz", []).extend(rb.column("Transform3D:translation").to_pylist())
    order = np.argsort(rows["t"])
    xyz = np.array(rows["xyz"], dtype=float).reshape(-1, 3)[order]
    assert len(xyz) == len(sim)
    np.testing.assert_allclose(xyz, sim[:, [IX["x"], IX["y"], IX["z"]]], **F32)
    poses = [c for c in McapReader(path, timeline_type="duration_ns").stream()
             .filter(content="/estimate/pose", is_static=False).to_chunks()]
    assert sum(c.num_rows for c in poses) == len(sim)
    assert any("InstancePoses3D:translations" in c.to_record_batch().schema.names
               for c in poses)


def test_mcap_kill_minus_nine_keeps_all_but_the_last_second(tmp_path: Path) -> None:
    """SIGKILL a recording process after ~2 s; the torn .partial reads (non-seeking) up to
    within 1 s of simulation time of the last time the process reported."""
    path = tmp_path / "killed.mcap"
    driver = tmp_path / "driver.py"
    driver.write_text(textwrap.dedent(f"""
        import sys
        from twmr_mj import loop, scenario
        from twmr_mj.recorders.mcap_sink import McapRecorder

        class Report:  # prints the simulation time every 0.05 s of it
            rate = 20.0
            def open(self, sc, plant): pass
            def write(self, frame): print(frame[0], flush=True)
            def close(self, result): pass

        sc = scenario.load("spiral", ["duration=600"])
        loop.run(sc, recorders=[McapRecorder({str(path)!r}), Report()])
    """))
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    proc = subprocess.Popen([sys.executable, str(driver)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=env)
    seen: list[float] = []

    def read() -> None:
        assert proc.stdout is not None
        for line in proc.stdout:
            seen.append(float(line))

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    try:
        deadline = time.monotonic() + 60
        while not seen and time.monotonic() < deadline and proc.poll() is None:
            time.sleep(0.05)
        assert seen, proc.stderr.read() if proc.stderr else "no output"
        time.sleep(2.0)
        t_seen = seen[-1]  # the process was at least this far when killed
        os.kill(proc.pid, signal.SIGKILL)
    finally:
        proc.kill()
        proc.wait(timeout=10)
        reader.join(timeout=5)
    assert proc.returncode == -signal.SIGKILL
    torn = partial_path(path)
    assert torn.exists() and not path.exists()
    last = -1.0
    n = 0
    with open(torn, "rb") as f:
        try:
            for _, channel, msg in NonSeekingReader(f).iter_messages(log_time_order=False):
                if channel.topic == "/frame":
                    frame = decode_frame(msg.data)
                    assert frame[IX["t"]] == pytest.approx(msg.log_time * 1e-9, abs=1e-9)
                    last = max(last, frame[IX["t"]])
                    n += 1
        except Exception as exc:  # the cut: a truncated record at the end
            assert type(exc).__name__ in ("EndOfFile", "RecordLengthLimitExceeded",
                                          "McapError", "ValueError", "error"), exc
    print(f"killed at t >= {t_seen:.3f} s of simulation; recovered {n} frames up to "
          f"t = {last:.3f} s")
    assert t_seen > 1.0, t_seen
    assert last >= t_seen - 1.0, (last, t_seen)
    assert n == round(last / 0.001) + 1  # every control step up to there, none missing
    # and replay reads it with --recover only
    with pytest.raises(replay.RecordingError, match="truncated MCAP"):
        replay.open_recording(torn)
    rep = replay.open_recording(torn, recover=True)
    assert rep.mcap is not None and len(rep.mcap.runs[""]) == n


# ---- an existing file is never overwritten half way ----------------------------------------


class _Boom:
    rate = None

    def open(self, sc: Any, plant: Any) -> None:
        pass

    def write(self, frame: tuple[float, ...]) -> None:
        if frame[0] >= 0.7:
            raise RuntimeError("boom")

    def close(self, result: Any) -> None:
        pass


def test_a_run_that_fails_leaves_the_old_file_alone(tmp_path: Path) -> None:
    old_rrd, old_mcap = tmp_path / "run.rrd", tmp_path / "run.mcap"
    old_rrd.write_bytes(b"old rrd")
    old_mcap.write_bytes(b"old mcap")
    with pytest.raises(OutputPathError, match="file exists"):
        McapRecorder(old_mcap)
    with pytest.raises(OutputPathError, match="file exists"):
        RerunSession(save=old_rrd)
    session = RerunSession(save=old_rrd, force=True)
    mcap = McapRecorder(old_mcap, force=True)
    with pytest.raises(RuntimeError, match="boom"):
        loop.run(short(2.0), recorders=[session.recorder(), mcap, _Boom()])
    session.close(complete=False)
    assert old_rrd.read_bytes() == b"old rrd" and old_mcap.read_bytes() == b"old mcap"
    # the cut-short recordings stay beside them, finished and readable
    with open(partial_path(old_mcap), "rb") as f:
        assert make_reader(f).get_summary() is not None
    assert RrdReader(partial_path(old_rrd)).recordings()
    # a good run with force replaces both in one step
    for p in (partial_path(old_rrd), partial_path(old_mcap)):
        p.unlink()
    session = RerunSession(save=old_rrd, force=True)
    loop.run(short(0.5), recorders=[session.recorder(), McapRecorder(old_mcap, force=True)])
    session.close()
    assert RrdReader(old_rrd).recordings()
    with open(old_mcap, "rb") as f:
        assert make_reader(f).get_summary() is not None


# ---- serving -------------------------------------------------------------------------------


def test_serve_binds_loopback_and_stops(tmp_path: Path) -> None:
    psutil = pytest.importorskip("psutil")
    session = RerunSession(serve=True, save=tmp_path / "s.rrd", web_port=0, grpc_port=0)
    try:
        assert session.web_url is not None and session.web_url.startswith("http://127.0.0.1:")
        assert session.grpc_url is not None and "127.0.0.1" in session.grpc_url
        loop.run(short(0.5), recorders=[session.recorder()])
        session.close()
        with urllib.request.urlopen(session.web_url, timeout=10) as page:
            assert page.status == 200 and b"<html" in page.read(2000).lower()
        server = session._server
        assert server is not None
        listening = [c for c in psutil.Process(server.pid).net_connections(kind="inet")
                     if c.status == psutil.CONN_LISTEN]
        assert len(listening) >= 2
        assert {c.laddr.ip for c in listening} == {"127.0.0.1"}
    finally:
        session.shutdown()
    assert server.poll() is not None
    assert len(rrd_columns(tmp_path / "s.rrd", "/world/robot")["sim_time"]) == 25


def test_cli_serve_prints_the_url_and_exits_when_asked(tmp_path: Path) -> None:
    proc = cli_process("scenario", "spiral", "--duration", "0.5", "--serve", "--serve-wait",
                       "0", "--web-port", "0", "--grpc-port", "0", "--json", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "serving the web viewer at http://127.0.0.1:" in proc.stderr
    json.loads(proc.stdout)


# ---- the CLI: save, record, compare, replay ------------------------------------------------


def test_cli_save_record_and_replay(tmp_path: Path) -> None:
    proc = cli("scenario", "spiral", "--duration", "1", "--save", "a.rrd", "--record", "a.mcap",
               cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "wrote a.rrd" in proc.stderr and "wrote a.mcap" in proc.stderr
    assert len(rrd_columns(tmp_path / "a.rrd", "/world/robot")["sim_time"]) == 50
    msgs = mcap_messages(tmp_path / "a.mcap")
    assert len(msgs["/frame"]) == 1000
    # replay the MCAP into an .rrd: the same robot poses at the display rate
    proc = cli("replay", "a.mcap", "--to", "b.rrd", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    a = rrd_columns(tmp_path / "a.rrd", "/world/robot")
    b = rrd_columns(tmp_path / "b.rrd", "/world/robot")
    np.testing.assert_array_equal(a["sim_time"], b["sim_time"])
    np.testing.assert_array_equal(a["Transform3D:translation"], b["Transform3D:translation"])
    assert "/metrics" in rrd_static_paths(tmp_path / "b.rrd")
    # replay the .rrd (re-save): same rows
    proc = cli("replay", "a.rrd", "--to", "c.rrd", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    c = rrd_columns(tmp_path / "c.rrd", "/world/robot")
    np.testing.assert_array_equal(a["Transform3D:translation"], c["Transform3D:translation"])


def test_cli_compare_in_one_recording(tmp_path: Path) -> None:
    proc = cli("compare", "spiral", "--duration", "1", "--save", "cmp.rrd", "--record",
               "cmp.mcap", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    for run in ("bsmc", "bfsmc", "pi"):
        assert len(rrd_columns(tmp_path / "cmp.rrd", f"/{run}/world/robot")["sim_time"]) == 50
    assert "/compare" in rrd_static_paths(tmp_path / "cmp.rrd")
    msgs = mcap_messages(tmp_path / "cmp.mcap")
    for run in ("bsmc", "bfsmc", "pi"):
        assert len(msgs[f"/{run}/frame"]) == 1000
        tf = FrameTransform.FromString(msgs[f"/{run}/robot/transform"][0][1])
        assert tf.child_frame_id == f"{run}/chassis"
    rep = replay.open_recording(tmp_path / "cmp.mcap")
    assert rep.runs == ("bsmc", "bfsmc", "pi")
    assert replay.open_recording(tmp_path / "cmp.rrd").runs == ("bfsmc", "bsmc", "pi")


# ---- bad input -----------------------------------------------------------------------------


def test_cli_bad_output_paths(tmp_path: Path) -> None:
    run = ("scenario", "spiral", "--duration", "0.2")
    assert_user_error(cli(*run, "--save", "nowhere/a.rrd", cwd=tmp_path), "does not exist")
    assert_user_error(cli(*run, "--record", "/proc/a.mcap", cwd=tmp_path), "not writable")
    assert_user_error(cli(*run, "--save", "a.mcap", cwd=tmp_path), "ending in .rrd")
    assert_user_error(cli(*run, "--record", "a.rrd", cwd=tmp_path), "ending in .mcap")
    (tmp_path / "dir.rrd").mkdir()
    assert_user_error(cli(*run, "--save", "dir.rrd", cwd=tmp_path), "is a folder")
    for name in ("old.rrd", "old.mcap"):
        (tmp_path / name).write_bytes(b"precious")
    flag = {"old.rrd": "--save", "old.mcap": "--record"}
    for name, f in flag.items():
        assert_user_error(cli(*run, f, name, cwd=tmp_path), "--force")
        assert (tmp_path / name).read_bytes() == b"precious"
    (tmp_path / "torn.mcap.partial").write_bytes(b"torn")
    assert_user_error(cli(*run, "--record", "torn.mcap", cwd=tmp_path), "--recover")
    proc = cli(*run, "--save", "old.rrd", "--record", "old.mcap", "--force", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert RrdReader(tmp_path / "old.rrd").recordings()
    assert len(mcap_messages(tmp_path / "old.mcap")["/frame"]) == 200


def _root_cannot_write(folder: Path) -> bool:
    try:
        (folder / ".twmr-mj-test-probe").touch()
    except OSError:
        return True
    (folder / ".twmr-mj-test-probe").unlink()
    return False


@pytest.mark.parametrize("kind", ["chmod", "sysfs"])
def test_cli_read_only_folder(tmp_path: Path, kind: str) -> None:
    """A folder the process cannot write: a chmod 555 one (only for a normal user: root writes
    there), and sysfs's top folder /sys, where no one, root included, can create a file (so
    this runs in CI, which runs as root)."""
    if kind == "chmod":
        if os.geteuid() == 0:
            pytest.skip("root writes into chmod 555 folders (the sysfs case covers root)")
        ro = tmp_path / "ro"
        ro.mkdir()
        ro.chmod(0o555)
    else:
        ro = Path("/sys")
        if not ro.is_dir() or not _root_cannot_write(ro):
            pytest.skip("no sysfs at /sys that refuses new files")
    try:
        for flag, name in (("--save", "a.rrd"), ("--record", "a.mcap")):
            assert_user_error(cli("scenario", "spiral", "--duration", "0.2", flag,
                                  str(ro / name), cwd=tmp_path), flag, "not writable")
            assert not (ro / name).exists()
    finally:
        if kind == "chmod":
            ro.chmod(0o755)


def test_cli_bad_flags(tmp_path: Path) -> None:
    run = ("scenario", "spiral", "--duration", "0.2")
    assert_user_error(cli(*run, "--serve-wait", "1", cwd=tmp_path), "--serve")
    assert_user_error(cli(*run, "--save", "a.rrd", "--display-rate", "0", cwd=tmp_path),
                      "--display-rate")
    assert_user_error(cli(*run, "--record", "a.mcap", "--record-rate", "-5", cwd=tmp_path),
                      "--record-rate")
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    assert_user_error(cli(*run, "--view", cwd=tmp_path, env=env), "display")
    assert_user_error(cli(*run, "--serve", "--web-port", "70000", cwd=tmp_path), "--web-port")
    assert not list(tmp_path.iterdir())  # nothing written


def test_cli_replay_bad_recordings(tmp_path: Path) -> None:
    proc = cli("scenario", "spiral", "--duration", "1", "--save", "ok.rrd", "--record",
               "ok.mcap", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    mcap_bytes = (tmp_path / "ok.mcap").read_bytes()
    rrd_bytes = (tmp_path / "ok.rrd").read_bytes()
    (tmp_path / "torn.mcap").write_bytes(mcap_bytes[: len(mcap_bytes) * 2 // 3])
    (tmp_path / "torn.rrd").write_bytes(rrd_bytes[: len(rrd_bytes) // 2])
    (tmp_path / "junk.mcap").write_bytes(b"not a recording at all")
    (tmp_path / "empty.rrd").write_bytes(b"")
    bad = bytearray(mcap_bytes)
    bad[len(bad) // 3: len(bad) // 3 + 64] = b"\xff" * 64  # damage inside a chunk
    (tmp_path / "bad.mcap").write_bytes(bytes(bad))
    to = ("--to", "out.rrd")
    assert_user_error(cli("replay", "torn.mcap", *to, cwd=tmp_path), "truncated", "--recover")
    assert_user_error(cli("replay", "torn.rrd", *to, cwd=tmp_path), "cut off", "--recover")
    assert_user_error(cli("replay", "junk.mcap", *to, cwd=tmp_path), "not an .rrd or .mcap")
    assert_user_error(cli("replay", "empty.rrd", *to, cwd=tmp_path), "empty")
    assert_user_error(cli("replay", "missing.mcap", *to, cwd=tmp_path), "no such file")
    assert_user_error(cli("replay", "bad.mcap", *to, cwd=tmp_path), "corrupt")
    assert not (tmp_path / "out.rrd").exists()
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    assert_user_error(cli("replay", "ok.rrd", cwd=tmp_path, env=env), "display")
    proc = cli("replay", "torn.mcap", "--recover", *to, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "recovered" in proc.stderr
    (tmp_path / "exists.rrd").write_bytes(b"keep")
    assert_user_error(cli("replay", "ok.mcap", "--to", "exists.rrd", cwd=tmp_path), "--force")
    assert (tmp_path / "exists.rrd").read_bytes() == b"keep"


def test_mcap_file_shared_by_runs_closes_once(tmp_path: Path) -> None:
    f = McapFile(tmp_path / "two.mcap")
    loop.run(short(0.3), recorders=[f.recorder("a")])
    loop.run(short(0.3), recorders=[f.recorder("b")])
    f.close()
    f.close()
    msgs = mcap_messages(tmp_path / "two.mcap")
    assert len(msgs["/a/frame"]) == len(msgs["/b/frame"]) == 300


def test_replay_a_foreign_mcap_through_rerun(tmp_path: Path) -> None:
    """An MCAP not written by us goes through rerun's converter (Foxglove -> archetypes)."""
    from mcap_protobuf.writer import Writer

    path = tmp_path / "foreign.mcap"
    with open(path, "wb") as f:
        writer = Writer(f)
        for k in range(20):
            tf = FrameTransform(parent_frame_id="map", child_frame_id="base")
            tf.translation.x = 0.1 * k
            tf.rotation.w = 1.0
            writer.write_message("/tf", tf, log_time=k * 10**8, publish_time=k * 10**8)
        writer.finish()
    rep = replay.open_recording(path)
    assert rep.runs is None and rep.mcap is not None and not rep.mcap.ours
    session = RerunSession(save=tmp_path / "foreign.rrd", runs=rep.runs)
    rep.send(session)
    session.close()
    rows = [c for c in RrdReader(tmp_path / "foreign.rrd").stream()
            .filter(content="/tf", is_static=False).to_chunks()]
    xs = sorted(x[0][0] for c in rows
                for x in c.to_record_batch().column("Transform3D:translation").to_pylist())
    assert xs == pytest.approx([0.1 * k for k in range(20)], abs=1e-6)
