"""Live in Foxglove (issue 18): the run served over the Foxglove WebSocket protocol, checked by a
headless client (``websockets``) that subscribes like the Foxglove app and decodes what comes.

- the server listens on 127.0.0.1 only, on the port it reports (0: a free one);
- it advertises the MCAP file's channels (same topics, schemas, protobuf encoding);
- a subscribed client gets every frame of the display rate, each message decoding to the
  simulated values (FrameTransform, PoseInFrame, twmr_mj.Frame bit for bit), the measurement
  only where one arrived, the scene at the start and again to a client subscribing late;
- the command line: ``--foxglove`` prints the port, serves during the run and ``--serve-wait``
  seconds after it, then exits by itself; the live messages are byte for byte the MCAP file's
  at the same times; a bad or busy port is one line, exit 2.

Every server is stopped by the test (``finally``) and every client read has a timeout.
"""

from __future__ import annotations

import base64
import json
import os
import re
import socket
import struct
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from foxglove_schemas_protobuf.FrameTransform_pb2 import FrameTransform
from foxglove_schemas_protobuf.PoseInFrame_pb2 import PoseInFrame
from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate
from mcap.reader import make_reader

from twmr_mj import loop, scenario
from twmr_mj.frames import FRAME_INDEX, TraceRecorder
from twmr_mj.recorders import topics
from twmr_mj.recorders.foxglove_live import FoxgloveServer
from twmr_mj.recorders.mcap_sink import decode_frame

websockets_sync = pytest.importorskip("websockets.sync.client")

ROOT = Path(__file__).resolve().parents[1]
IX = FRAME_INDEX
SUBPROTOCOLS = ["foxglove.sdk.v1", "foxglove.websocket.v1"]
MESSAGE_DATA = 0x01


def short(duration: float, *sets: str) -> scenario.Scenario:
    return scenario.load("spiral", [f"duration={duration}", *sets])


class Client:
    """A Foxglove WebSocket client on 127.0.0.1: reads the advertisements, subscribes to
    every channel, collects message data per topic in a thread (every read times out)."""

    def __init__(self, port: int, timeout: float = 20.0) -> None:
        # legacy=True: a connection held by the object, closed by close() (websockets 17)
        self.ws = websockets_sync.connect(f"ws://127.0.0.1:{port}", subprotocols=SUBPROTOCOLS,
                                          open_timeout=timeout, close_timeout=2, legacy=True)
        self.channels: dict[int, dict[str, Any]] = {}
        self.by_sub: dict[int, str] = {}
        self.messages: dict[str, list[tuple[int, bytes]]] = {}
        self.server_info: dict[str, Any] = {}
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.deadline = time.monotonic() + timeout

    def advertised(self, count: int) -> dict[str, dict[str, Any]]:
        """Wait for ``count`` advertised channels; returns them by topic."""
        while len(self.channels) < count and time.monotonic() < self.deadline:
            self._handle(self.ws.recv(timeout=max(0.1, self.deadline - time.monotonic())))
        return {c["topic"]: c for c in self.channels.values()}

    def subscribe(self, topic_names: list[str] | None = None) -> None:
        self._send_subscribe([cid for cid, ch in self.channels.items()
                              if topic_names is None or ch["topic"] in topic_names])
        self._thread = threading.Thread(target=self._read, daemon=True)
        self._thread.start()

    def _send_subscribe(self, channel_ids: list[int]) -> None:
        subs = []
        for cid in channel_ids:
            sid = len(self.by_sub) + 1
            self.by_sub[sid] = self.channels[cid]["topic"]
            subs.append({"id": sid, "channelId": cid})
        self.ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))

    def count(self, scene: bool = False) -> int:
        """Messages so far (the scene, repeated every second, only if ``scene``)."""
        with self._lock:
            return sum(len(v) for k, v in self.messages.items() if scene or k != "/scene")

    def wait_quiet(self, settle: float = 1.0) -> None:
        """Until no message came for ``settle`` seconds (or the deadline)."""
        last, seen = time.monotonic(), -1
        while time.monotonic() < self.deadline:
            n = self.count()
            if n != seen:
                seen, last = n, time.monotonic()
            elif time.monotonic() - last > settle:
                return
            time.sleep(0.05)

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5)
        self.ws.close()

    def _read(self) -> None:
        while not self._stop.is_set() and time.monotonic() < self.deadline:
            try:
                self._handle(self.ws.recv(timeout=0.2))
            except TimeoutError:
                continue
            except Exception:  # the server went away
                return

    def _handle(self, msg: str | bytes) -> None:
        if isinstance(msg, str):
            doc = json.loads(msg)
            if doc["op"] == "serverInfo":
                self.server_info = doc
            elif doc["op"] == "advertise":
                for ch in doc["channels"]:
                    self.channels[ch["id"]] = ch
            return
        if msg[0] == MESSAGE_DATA:
            sid, t = struct.unpack_from("<IQ", msg, 1)
            with self._lock:
                self.messages.setdefault(self.by_sub[sid], []).append((t, bytes(msg[13:])))


def listening_ips(port: int, pid: int | None = None) -> set[str]:
    psutil = pytest.importorskip("psutil")
    conns = psutil.Process(pid).net_connections(kind="inet")
    return {c.laddr.ip for c in conns if c.status == psutil.CONN_LISTEN and c.laddr.port == port}


def test_live_server_streams_the_run_on_loopback_only() -> None:
    server = FoxgloveServer(port=0)
    client = None
    try:
        assert server.url == f"ws://127.0.0.1:{server.port}" and server.port > 0
        ips = listening_ips(server.port)
        print(f"foxglove server listening on {sorted(ips)} port {server.port}")
        assert ips == {"127.0.0.1"}
        rec = server.recorder(rate=50.0)
        sc = short(1.0, "sensors.pose_rate=20")  # a measurement on every other live frame
        # the channels are advertised when the run opens: open it, then subscribe, then run
        trace = TraceRecorder(50.0)
        pipe = loop.build(sc, recorders=[rec, trace])
        for sink in pipe.sinks:
            sink.open(sc, pipe.plant)  # type: ignore[arg-type]
        client = Client(server.port)
        chans = client.advertised(len(topics.CHANNELS))
        assert set(chans) == {topics.topic("", name) for _, name, _ in topics.CHANNELS}
        for key, name, schema in topics.CHANNELS:
            ch = chans[topics.topic("", name)]
            assert (ch["encoding"], ch["schemaName"], ch["schemaEncoding"]) == (
                "protobuf", schema, "protobuf")
            assert base64.b64decode(ch["schema"]) == topics.schemas()[schema], key
        client.subscribe()
        deadline = time.monotonic() + 10
        while server.subscriptions < len(topics.CHANNELS) and time.monotonic() < deadline:
            time.sleep(0.02)
        assert server.subscriptions == len(topics.CHANNELS)
        result = loop.finish(pipe, loop.steps(pipe))
        assert result.completed
        client.wait_quiet()
        got = client.messages
    finally:
        if client is not None:
            client.close()
        server.shutdown()
    rows = np.array(trace.rows)
    n = len(rows)
    assert n == 50
    n_meas = int(rows[:, IX["new_measurement"]].sum())
    counts = {t: len(v) for t, v in got.items()}
    print(f"live messages per topic: {counts}")
    assert counts.pop("/scene") >= 1  # at the start (and once a second)
    assert counts == {"/robot/transform": n, "/reference/pose": n, "/estimate/pose": n,
                      "/measurement/pose": n_meas, "/frame": n}
    ns = np.rint(rows[:, IX["t"]] * 1e9).astype(np.int64)
    frames = np.array([decode_frame(d) for _, d in got["/frame"]])
    np.testing.assert_array_equal(frames, rows)  # bit for bit, in order
    for k, (t, data) in enumerate(got["/robot/transform"]):
        tf = FrameTransform.FromString(data)
        assert t == ns[k] == tf.timestamp.seconds * 10**9 + tf.timestamp.nanos
        assert (tf.translation.x, tf.translation.y, tf.translation.z) == tuple(
            rows[k, [IX["x"], IX["y"], IX["z"]]])
        assert (tf.rotation.w, tf.rotation.x, tf.rotation.y, tf.rotation.z) == tuple(
            rows[k, [IX["qw"], IX["qx"], IX["qy"], IX["qz"]]])
        assert (tf.parent_frame_id, tf.child_frame_id) == ("world", "chassis")
    for k, (_, data) in enumerate(got["/estimate/pose"]):
        est = PoseInFrame.FromString(data)
        assert (est.pose.position.x, est.pose.position.y) == (rows[k, IX["x_hat"]],
                                                              rows[k, IX["y_hat"]])
        yaw = 2 * np.arctan2(est.pose.orientation.z, est.pose.orientation.w)
        assert abs(np.remainder(yaw - rows[k, IX["theta_hat"]] + np.pi, 2 * np.pi) - np.pi) \
            < 1e-12
    meas_t = [t for t, _ in got["/measurement/pose"]]
    assert meas_t == ns[rows[:, IX["new_measurement"]] == 1.0].tolist()
    scene = SceneUpdate.FromString(got["/scene"][0][1])
    assert {e.id for e in scene.entities} == {"robot", "reference_path"}


def test_a_late_client_gets_the_scene() -> None:
    server = FoxgloveServer(port=0)
    client = None
    try:
        loop.run(short(0.2), recorders=[server.recorder()])
        client = Client(server.port)
        client.advertised(len(topics.CHANNELS))
        client.subscribe(["/scene"])
        deadline = time.monotonic() + 10
        while not client.count(scene=True) and time.monotonic() < deadline:
            time.sleep(0.05)
        got = client.messages
    finally:
        if client is not None:
            client.close()
        server.shutdown()
    assert list(got) == ["/scene"] and len(got["/scene"]) >= 1
    assert SceneUpdate.FromString(got["/scene"][0][1]).entities[0].frame_id == "chassis"


def _cli(*args: str, cwd: Path) -> subprocess.Popen[str]:
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    return subprocess.Popen([sys.executable, "-m", "twmr_mj.cli", *args], cwd=cwd, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def test_cli_foxglove_serves_the_mcap_files_messages_then_exits(tmp_path: Path) -> None:
    """``--foxglove --record``: a client connected during the run gets, on every topic, the
    very bytes the MCAP file holds at those times; the process exits after --serve-wait."""
    proc = _cli("scenario", "spiral", "--duration", "3", "--record", "run.mcap", "--foxglove",
                "--foxglove-port", "0", "--serve-wait", "2", "--json", cwd=tmp_path)
    client = None
    try:
        assert proc.stderr is not None
        line = ""
        deadline = time.monotonic() + 60
        while "serving Foxglove" not in line and time.monotonic() < deadline:
            line = proc.stderr.readline()
            if not line and proc.poll() is not None:
                break
        match = re.search(r"ws://127\.0\.0\.1:(\d+)", line)
        assert match, line
        port = int(match.group(1))
        assert listening_ips(port, proc.pid) == {"127.0.0.1"}
        client = Client(port, timeout=60)
        client.advertised(len(topics.CHANNELS))
        client.subscribe()
        out, err = proc.communicate(timeout=120)
        client.wait_quiet(0.5)
        got = client.messages
    finally:
        if client is not None:
            client.close()
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=10)
    assert proc.returncode == 0, err
    json.loads(out)
    assert got.get("/frame"), "no live frames arrived"
    with open(tmp_path / "run.mcap", "rb") as f:
        recorded = {(ch.topic, msg.log_time): msg.data
                    for _, ch, msg in make_reader(f).iter_messages()}
    compared = 0
    for name, msgs in got.items():
        for t, data in msgs:
            assert recorded[(name, t)] == data, (name, t)
            compared += 1
    print(f"{compared} live messages equal the MCAP file's; topics {sorted(got)}")
    assert len(got["/frame"]) >= 10
    assert set(got) == {topics.topic("", name) for _, name, _ in topics.CHANNELS}, err


def test_cli_foxglove_bad_ports(tmp_path: Path) -> None:
    for port, words in (("70000", ("--foxglove-port 70000", "1..65535")),
                        ("busy", ("--foxglove-port", "in use"))):
        holder = None
        if port == "busy":
            holder = socket.socket()
            holder.bind(("127.0.0.1", 0))
            holder.listen()
            port = str(holder.getsockname()[1])
        try:
            proc = _cli("scenario", "spiral", "--duration", "0.2", "--foxglove",
                        "--foxglove-port", port, cwd=tmp_path)
            _, err = proc.communicate(timeout=60)
        finally:
            if holder is not None:
                holder.close()
        assert proc.returncode == 2, err
        lines = err.strip().splitlines()
        assert len(lines) == 1 and "Traceback" not in err, err
        assert lines[0].startswith("twmr-mj: error: "), lines[0]
        for w in words:
            assert w in lines[0], (w, lines[0])


def test_cli_foxglove_with_serve_prints_both_and_exits(tmp_path: Path) -> None:
    proc = _cli("scenario", "spiral", "--duration", "0.3", "--serve", "--web-port", "0",
                "--grpc-port", "0", "--foxglove", "--foxglove-port", "0", "--serve-wait", "0",
                "--json", cwd=tmp_path)
    try:
        out, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=10)
    assert proc.returncode == 0, err
    assert "serving the web viewer at http://127.0.0.1:" in err
    assert re.search(r"serving Foxglove at ws://127\.0\.0\.1:\d+", err), err
    json.loads(out)
