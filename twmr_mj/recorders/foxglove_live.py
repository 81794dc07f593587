"""Live in Foxglove: the run served over the Foxglove WebSocket protocol (``foxglove-sdk``).

``FoxgloveServer`` starts the SDK's WebSocket server bound to 127.0.0.1 (port 0: any free
port; ``url`` is ``ws://127.0.0.1:PORT``, ``app_url`` opens it in the Foxglove app) on a
``foxglove.Context`` of its own. ``server.recorder(prefix)`` is a ``Recorder`` for one run: it
advertises the same channels as the MCAP file (``topics.CHANNELS``, protobuf with the same
FileDescriptorSets) and sends the same messages, encoded by the same layouts
(``topics.message_layouts``), at the display rate (50 Hz by default: a viewer needs no more,
and every subscribed client gets every message). The scene (robot geoms, reference path) is
sent at the start, again to every client that subscribes to ``/scene`` later and every second
(a SceneUpdate replaces the entities of the same id), so a Foxglove app opened mid-run or
after the run still draws the robot. Messages sent while no client is subscribed are
dropped by the server (it keeps no history: connect before the run, or replay the MCAP).

Sending: frames are kept as rows and sent every ``SEND_EVERY`` seconds of wall time, each
message one ``Channel.log`` into the SDK (Rust: ~1 us a message).

``foxglove_sdk_mcap`` opens an MCAP sink on such a context: the SDK's own MCAP writer, one of
the candidates ``tools/bench_recording.py`` measures against ``mcap_batch`` (not used by the
command line: the batched writer was faster at the full control rate).
"""

from __future__ import annotations

import contextlib
import math
import threading
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import foxglove
import numpy as np
from foxglove import Channel, Context, Schema
from foxglove.websocket import ChannelView, Client, ServerListener

from twmr_mj.frames import FRAME_FIELDS
from twmr_mj.recorders.topics import (
    CHANNELS,
    ENCODING,
    PER_FRAME,
    PRESENT,
    frame_columns,
    message_layouts,
    scene_update,
    schemas,
    topic,
)

if TYPE_CHECKING:
    from foxglove.mcap import MCAPWriter

    from twmr_mj.loop import RunResult
    from twmr_mj.plant import Plant
    from twmr_mj.scenario import Scenario

HOST = "127.0.0.1"
SEND_EVERY = 0.1
"""Seconds of wall time between sends (what a live view lags by)."""
RESEND_AFTER = 0.1
"""Seconds after a client subscribes to ``/scene`` that the scene is sent to it again."""
SCENE_EVERY = 1.0
"""Seconds of wall time between repeats of every run's scene (for clients that come late)."""
LIVE_RATE = 50.0
"""Frames per second of simulation time sent live (the rerun display rate)."""


class FoxgloveServeError(RuntimeError):
    """The server could not start (a port in use): one line."""


class _Listener(ServerListener):
    """Counts subscriptions and re-sends the scenes: to a client that subscribes to a
    ``/scene`` channel (a moment later: the server calls ``on_subscribe`` before the
    subscription takes effect) and every ``SCENE_EVERY`` seconds (a subscription can also
    come with no call at all, seen about once in ten tries), so a late client draws the robot
    within a second."""

    def __init__(self) -> None:
        self.scenes: dict[int, tuple[Channel, bytes]] = {}
        self.subscribed: set[int] = set()
        self._count = 0
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._repeat, daemon=True,
                                        name="twmr-mj foxglove scenes")
        self._thread.start()

    @property
    def subscriptions(self) -> int:
        """Subscriptions seen so far (any client, any channel)."""
        return self._count

    def on_subscribe(self, client: Client, channel: ChannelView) -> None:
        with self._lock:
            self._count += 1
            self.subscribed.add(channel.id)
            scene = self.scenes.get(channel.id)
        if scene is not None:
            timer = threading.Timer(RESEND_AFTER, scene[0].log, (scene[1],), {"log_time": 0})
            timer.daemon = True
            timer.start()

    def _repeat(self) -> None:
        while not self._stop.wait(SCENE_EVERY):
            with self._lock:
                scenes = list(self.scenes.values())
            for channel, data in scenes:
                channel.log(data, log_time=0)

    def stop(self) -> None:
        self._stop.set()


class FoxgloveServer:
    """A Foxglove WebSocket server on 127.0.0.1 for one or more runs (``recorder(prefix)``).

    Args:
        port: TCP port (0: any free port).
        name: the server's name, shown by the Foxglove app.

    Raises:
        FoxgloveServeError: the port is outside 0..65535 or in use.
    """

    def __init__(self, port: int = 8765, name: str = "twmr-mj",
                 runs: Sequence[str] = ("",)) -> None:
        if not 0 <= port < 65536:
            raise FoxgloveServeError(f"--foxglove-port {port}: expected a port in 1..65535 "
                                     "(0: any free port)")
        self.context = Context()
        # every run's channels before the server listens: foxglove-sdk 0.30 advertises a
        # channel created while a client is connected a moment before it accepts
        # subscriptions to it, and rejects one sent at once ("unknown channel"; seen for
        # about one run in three with a client subscribing as soon as it sees the channels)
        self._run_channels = {prefix: make_channels(self.context, prefix) for prefix in runs}
        self._listener = _Listener()
        try:
            self._server = foxglove.start_server(name=name, host=HOST, port=port,
                                                 context=self.context,
                                                 server_listener=self._listener)
        except RuntimeError as exc:
            self._listener.stop()
            raise FoxgloveServeError(f"--foxglove-port {port}: cannot listen on {HOST} "
                                     f"({str(exc).splitlines()[0][:200]}); pick another "
                                     "(0: any free port)") from None
        self.port: int = self._server.port
        self.url = f"ws://{HOST}:{self.port}"
        self.app_url: str | None = self._server.app_url()
        self.stopped = False

    def recorder(self, prefix: str = "", rate: float | None = LIVE_RATE) -> FoxgloveRecorder:
        """A Recorder that serves one run live (topics under ``prefix``)."""
        return FoxgloveRecorder(self.context, prefix=prefix, rate=rate, listener=self._listener,
                                channels=self._run_channels.get(prefix))

    @property
    def subscriptions(self) -> int:
        """How many channels clients have subscribed to so far."""
        return len(self._listener.subscribed)

    def serve_for(self, seconds: float | None) -> None:
        """Keep serving for ``seconds`` (None: until Ctrl-C)."""
        end = math.inf if seconds is None else time.monotonic() + seconds
        with contextlib.suppress(KeyboardInterrupt):
            while time.monotonic() < end:
                time.sleep(min(0.2, max(0.0, end - time.monotonic())))

    def shutdown(self) -> None:
        """Stop the server (idempotent)."""
        if not self.stopped:
            self.stopped = True
            self._listener.stop()
            self._server.stop()

    def __enter__(self) -> FoxgloveServer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.shutdown()


def foxglove_sdk_mcap(path: str | Path) -> tuple[Context, MCAPWriter]:
    """A context whose messages the SDK's MCAP writer writes to ``path`` (zstd, single-threaded
    compression: the benchmark's candidate; the caller closes the writer)."""
    from foxglove.mcap import MCAPCompression, MCAPWriteOptions

    context = Context()
    writer = foxglove.open_mcap(path, allow_overwrite=True, context=context,
                                writer_options=MCAPWriteOptions(
                                    compression=MCAPCompression.Zstd, compression_threads=0))
    return context, writer


def make_channels(context: Context, prefix: str) -> dict[str, Channel]:
    """The channels of one run (``topics.CHANNELS``) in ``context``, by key."""
    sch = schemas()
    return {key: Channel(topic(prefix, name), message_encoding=ENCODING, context=context,
                         schema=Schema(name=schema, encoding=ENCODING, data=sch[schema]))
            for key, name, schema in CHANNELS}


class FoxgloveRecorder:
    """The ``Recorder`` that logs one run's messages into a ``foxglove.Context``.

    Args:
        context: where to log (its sinks: a WebSocket server, an MCAP writer).
        prefix: topic and frame prefix of this run.
        rate: frames per second of simulation time (None: every control step).
        listener: the server's listener (re-sends the scene to late subscribers).
        on_send: called after each send (for flushing a file sink).
    """

    def __init__(self, context: Context, *, prefix: str = "", rate: float | None = LIVE_RATE,
                 listener: _Listener | None = None, channels: dict[str, Any] | None = None,
                 on_send: Callable[[], None] | None = None) -> None:
        self.context = context
        self.prefix = prefix
        self.rate = rate
        self.frames = 0
        self.messages = 0
        self._listener = listener
        self._on_send = on_send
        self._channels: dict[str, Any] = dict(channels or {})
        self._rows: list[tuple[float, ...]] = []
        self._sent = 0.0
        self._scene = b""
        self._seen = 0
        self._layouts = message_layouts(prefix)

    def open(self, scenario: Scenario, plant: Plant) -> None:
        scene = scene_update(scenario, plant, self.prefix).SerializeToString()
        if not self._channels:
            self._channels = make_channels(self.context, self.prefix)
        if self._listener is not None:  # registered before it is logged (see _Listener)
            channel = self._channels["scene"]
            with self._listener._lock:
                self._listener.scenes[channel.id()] = (channel, scene)
        self._channels["scene"].log(scene, log_time=0)
        self._scene = scene
        self._seen = self._listener.subscriptions if self._listener is not None else 0
        self.messages += 1
        self._rows = []
        self._sent = time.perf_counter()

    def write(self, frame: tuple[float, ...]) -> None:
        self._rows.append(frame)
        if time.perf_counter() - self._sent > SEND_EVERY:
            self._send()

    def close(self, result: RunResult | None) -> None:
        self._send()

    def _send(self) -> None:
        self._sent = time.perf_counter()
        if self._listener is not None and self._listener.subscriptions != self._seen:
            self._seen = self._listener.subscriptions  # someone subscribed since: the scene
            self._channels["scene"].log(self._scene, log_time=0)  # again, from this thread
        rows = self._rows
        if not rows:
            return
        self._rows = []
        n = len(rows)
        cols = frame_columns(np.asarray(rows, dtype=float).reshape(n, len(FRAME_FIELDS)))
        times = cols["log_time"].tolist()
        for key in PER_FRAME:
            log = self._channels[key].base.log
            messages = self._layouts[key].encode(cols, n).messages()
            present = cols[PRESENT[key]].tolist() if key in PRESENT else None
            for i, (t, data) in enumerate(zip(times, messages, strict=True)):
                if present is None or present[i]:
                    log(data, t)
                    self.messages += 1
        self.frames += n
        if self._on_send is not None:
            self._on_send()
