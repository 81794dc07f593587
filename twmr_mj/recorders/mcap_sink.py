"""MCAP recorder: every control step (1 kHz by default) to an indexed, chunked MCAP file.

Channels (protobuf-encoded; Foxglove opens all of them, rerun converts the Foxglove ones)::

    /robot/transform   foxglove.FrameTransform  world -> chassis (axle midpoint A), every frame
    /reference/pose    foxglove.PoseInFrame     reference (x_r, y_r, theta_r), every frame
    /estimate/pose     foxglove.PoseInFrame     EKF estimate (x_hat, y_hat, theta_hat), every frame
    /measurement/pose  foxglove.PoseInFrame     noisy pose measurement, when one arrived
    /frame             twmr_mj.Frame            every field of ``loop.FRAME_FIELDS`` (the scalar
                                                series: errors, torques, voltages, s1 s2, ...)
    /scene             foxglove.SceneUpdate     once at t = 0: the robot's MJCF geoms
                                                (frame-locked to ``chassis``), the reference path

Foxglove has no well-known schema for a bundle of named scalars, so ``twmr_mj.Frame`` is our own
protobuf message (its FileDescriptorSet is in the file, as MCAP asks); Foxglove plots its fields
by name (``/frame.x_e``) and rerun's protobuf decoder reads it by reflection. Its field numbers
start at 16 so every tag takes two bytes: a batch of frames is then encoded with one numpy
operation instead of 42 Python attribute sets per frame (decoders accept the explicit zeros).

Times: a message's log and publish time are the simulation time in nanoseconds from the start
of the run (so Foxglove shows 1970-01-01 plus the run time; rerun reads it as a duration with
``McapReader(..., timeline_type="duration_ns")``). Metadata records ``twmr_mj.run`` (scenario
as JSON) at the start and ``twmr_mj.result`` (metrics and counts) at the end.

Writing: frames are buffered and written as one chunk (zstd) every ``flush_every`` seconds of
simulation time (0.5 s by default) or one second of wall time, whichever comes first, and the
file object is flushed to the OS. A process killed mid-run (SIGKILL) therefore loses at most the
chunk it had not flushed yet: less than one second of simulation. The file is written as
``<name>.partial`` and renamed onto ``<name>`` at the end (see ``paths``), so the torn file of a
killed run is the ``.partial``; ``mcap``'s ``NonSeekingReader`` reads it up to the cut. Memory
stays flat: the writer keeps one chunk index entry per flush (a few dozen bytes) and nothing else
that grows with the run.
"""

from __future__ import annotations

import functools
import json
import math
import time
from pathlib import Path
from typing import IO, TYPE_CHECKING, Any

import numpy as np
from foxglove_schemas_protobuf.FrameTransform_pb2 import FrameTransform
from foxglove_schemas_protobuf.LinePrimitive_pb2 import LinePrimitive
from foxglove_schemas_protobuf.PoseInFrame_pb2 import PoseInFrame
from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
from google.protobuf.message import Message
from mcap.writer import CompressionType, IndexType, Writer
from mcap_protobuf.schema import build_file_descriptor_set
from numpy.typing import NDArray

from twmr_mj.frames import FRAME_FIELDS, FRAME_INDEX
from twmr_mj.recorders import geometry
from twmr_mj.recorders.paths import check_output, commit, partial_path

if TYPE_CHECKING:
    from twmr_mj.loop import RunResult
    from twmr_mj.plant import Plant
    from twmr_mj.scenario import Scenario

FRAME_SCHEMA = "twmr_mj.Frame"
FRAME_FIELD_BASE = 16
"""Field number of FRAME_FIELDS[0]; 16..2047 all take a two-byte tag."""
FLUSH_EVERY = 0.5
"""Seconds of simulation time between flushes (a killed run loses less than this plus the
chunk being written)."""
FLUSH_WALL = 1.0
"""Seconds of wall time between flushes at the latest (for runs slower than real time)."""
RUN_METADATA = "twmr_mj.run"
RESULT_METADATA = "twmr_mj.result"
LIBRARY = "twmr-mj"

_NF = len(FRAME_FIELDS)
_I = FRAME_INDEX


def topic(prefix: str, name: str) -> str:
    """A channel's topic for a run: ``/robot/transform`` or ``/bsmc/robot/transform``."""
    return f"/{prefix}/{name}" if prefix else f"/{name}"


def frame_id(prefix: str, name: str) -> str:
    return f"{prefix}/{name}" if prefix else name


@functools.cache
def _frame_file() -> descriptor_pb2.FileDescriptorProto:
    fdp = descriptor_pb2.FileDescriptorProto(name="twmr_mj/frame.proto", package="twmr_mj",
                                             syntax="proto3")
    msg = fdp.message_type.add(name="Frame")
    for i, name in enumerate(FRAME_FIELDS):
        msg.field.add(name=name, number=FRAME_FIELD_BASE + i,
                      type=descriptor_pb2.FieldDescriptorProto.TYPE_DOUBLE,
                      label=descriptor_pb2.FieldDescriptorProto.LABEL_OPTIONAL)
    return fdp


@functools.cache
def frame_message_class() -> type[Message]:
    """The protobuf class of ``twmr_mj.Frame`` (built at run time: no protoc needed)."""
    pool = descriptor_pool.DescriptorPool()
    pool.Add(_frame_file())
    cls: type[Message] = message_factory.GetMessageClass(
        pool.FindMessageTypeByName(FRAME_SCHEMA))
    return cls


def frame_schema_data() -> bytes:
    """The FileDescriptorSet of ``twmr_mj.Frame`` (no dependencies)."""
    fds = descriptor_pb2.FileDescriptorSet()
    fds.file.add().CopyFrom(_frame_file())
    return fds.SerializeToString()


@functools.cache
def _frame_tags() -> NDArray[np.uint8]:
    tags = np.empty((_NF, 2), dtype=np.uint8)
    for i in range(_NF):
        key = ((FRAME_FIELD_BASE + i) << 3) | 1  # wire type 1: 64-bit
        tags[i] = (key & 0x7F) | 0x80, key >> 7
    return tags


def encode_frames(rows: NDArray[np.float64]) -> NDArray[np.uint8]:
    """``twmr_mj.Frame`` messages for an (n, len(FRAME_FIELDS)) array: (n, 10 * nf) bytes.

    Each field is its two-byte tag followed by the little-endian double.
    """
    n = rows.shape[0]
    out = np.empty((n, _NF, 10), dtype=np.uint8)
    out[:, :, :2] = _frame_tags()
    out[:, :, 2:] = np.ascontiguousarray(rows, dtype="<f8").view(np.uint8).reshape(n, _NF, 8)
    return out.reshape(n, _NF * 10)


def decode_frame(data: bytes) -> tuple[float, ...]:
    """A ``twmr_mj.Frame`` message as a tuple in FRAME_FIELDS order (any valid encoding)."""
    if len(data) == _NF * 10:
        raw = np.frombuffer(data, dtype=np.uint8).reshape(_NF, 10)
        if np.array_equal(raw[:, :2], _frame_tags()):
            return tuple(np.ascontiguousarray(raw[:, 2:]).view("<f8").ravel().tolist())
    msg = frame_message_class()()
    msg.ParseFromString(data)
    return tuple(float(getattr(msg, name)) for name in FRAME_FIELDS)


def _json_safe(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {str(k): _json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_safe(v) for v in value]
    return value


class McapFile:
    """One MCAP file that one or more runs (``recorder(prefix)``) write into.

    Args:
        path: the ``.mcap`` file (written as ``.partial`` and renamed by ``close``).
        force: replace an existing file (at close, in one step).
        flush_every: seconds of simulation time between chunk flushes.
        flag: the option named in path errors.

    Raises:
        OutputPathError: from ``paths.check_output``.
    """

    def __init__(self, path: str | Path, *, force: bool = False, flush_every: float = FLUSH_EVERY,
                 flag: str = "--record") -> None:
        self.path = check_output(path, force=force, flag=flag, suffixes=(".mcap",))
        self.partial = partial_path(self.path)
        self.flush_every = float(flush_every)
        self._file: IO[bytes] | None = None
        self._writer: Writer | None = None
        self._schemas: dict[str, int] = {}
        self.closed = False

    def recorder(self, prefix: str = "", rate: float | None = None) -> McapRecorder:
        """A Recorder for one run; its topics and frames carry ``prefix`` (empty: none)."""
        return McapRecorder(self, prefix=prefix, rate=rate)

    @property
    def writer(self) -> Writer:
        if self._writer is None:
            self._file = open(self.partial, "wb")  # closed in close()
            w = Writer(self._file, chunk_size=8 * 1024 * 1024, compression=CompressionType.ZSTD,
                       index_types=IndexType.ALL, enable_data_crcs=True)
            w.start(profile="", library=LIBRARY)
            for cls in (FrameTransform, PoseInFrame, SceneUpdate):
                self._schemas[cls.DESCRIPTOR.full_name] = w.register_schema(
                    cls.DESCRIPTOR.full_name, "protobuf",
                    build_file_descriptor_set(cls).SerializeToString())
            self._schemas[FRAME_SCHEMA] = w.register_schema(FRAME_SCHEMA, "protobuf",
                                                            frame_schema_data())
            self._writer = w
        return self._writer

    def channel(self, name: str, schema: str) -> int:
        return self.writer.register_channel(name, "protobuf", self._schemas[schema])

    def flush(self) -> None:
        """Write the open chunk and hand everything to the OS (survives SIGKILL, not power)."""
        if self._writer is not None:
            self._writer.flush()

    def close(self, complete: bool = True) -> None:
        """Finish the file (summary, indexes, footer); rename it into place if ``complete``.

        An incomplete recording (the run raised) stays at ``.partial``, finished and readable,
        and the target is left as it was. Idempotent.
        """
        if self.closed:
            return
        self.closed = True
        if self._writer is None:
            return
        try:
            self._writer.finish()
        finally:
            assert self._file is not None
            self._file.close()
        if complete:
            commit(self.partial, self.path)


class McapRecorder:
    """The ``Recorder`` that writes one run to an MCAP file (see the module docstring).

    Args:
        target: a path (the recorder owns the file and closes it) or a shared ``McapFile``.
        prefix: topic and frame prefix for this run (e.g. the controller in ``compare``).
        rate: frames per second (None: every control step).
        force: with a path, replace an existing file.
    """

    def __init__(self, target: str | Path | McapFile, *, prefix: str = "",
                 rate: float | None = None, force: bool = False) -> None:
        self._owns = not isinstance(target, McapFile)
        self.file = McapFile(target, force=force) if not isinstance(target, McapFile) else target
        self.prefix = prefix
        self.rate = rate
        self.frames = 0
        self.messages = 0
        self._rows: list[tuple[float, ...]] = []
        self._next_flush = 0.0
        self._wall = 0.0
        self._ch: dict[str, int] = {}

    # ---- Recorder protocol -------------------------------------------------------------------
    def open(self, scenario: Scenario, plant: Plant) -> None:
        f = self.file
        p = self.prefix
        w = f.writer
        self._ch = {
            "tf": f.channel(topic(p, "robot/transform"), "foxglove.FrameTransform"),
            "ref": f.channel(topic(p, "reference/pose"), "foxglove.PoseInFrame"),
            "est": f.channel(topic(p, "estimate/pose"), "foxglove.PoseInFrame"),
            "meas": f.channel(topic(p, "measurement/pose"), "foxglove.PoseInFrame"),
            "frame": f.channel(topic(p, "frame"), FRAME_SCHEMA),
            "scene": f.channel(topic(p, "scene"), "foxglove.SceneUpdate"),
        }
        w.add_metadata(RUN_METADATA, {
            "prefix": p, "scenario": json.dumps(_json_safe(scenario.as_dict())),
            "source": str(scenario.source), "frame_fields": ",".join(FRAME_FIELDS),
            "rate": "" if self.rate is None else repr(self.rate)})
        scene = _scene_update(scenario, plant, p)
        w.add_message(self._ch["scene"], 0, scene.SerializeToString(), 0)
        self.messages += 1
        f.flush()  # schemas, channels and the scene are on disk before the first step
        self._tf = FrameTransform(parent_frame_id="world", child_frame_id=frame_id(p, "chassis"))
        self._ref = PoseInFrame(frame_id="world")
        self._est = PoseInFrame(frame_id="world")
        self._meas = PoseInFrame(frame_id="world")
        self._rows = []
        self._next_flush = f.flush_every
        self._wall = time.perf_counter()

    def write(self, frame: tuple[float, ...]) -> None:
        self._rows.append(frame)
        if frame[0] >= self._next_flush or time.perf_counter() - self._wall > FLUSH_WALL:
            self._drain()
            self.file.flush()
            self._next_flush = frame[0] + self.file.flush_every
            self._wall = time.perf_counter()

    def close(self, result: RunResult | None) -> None:
        try:
            if self.file._writer is not None and not self.file.closed:
                self._drain()
                if result is not None:
                    self.file.writer.add_metadata(RESULT_METADATA, {
                        "prefix": self.prefix, "frames": str(self.frames),
                        "messages": str(self.messages),
                        "summary": json.dumps(_json_safe(result.summary()))})
                self.file.flush()
        finally:
            if self._owns:
                self.file.close(complete=result is not None)

    # ---- writing -----------------------------------------------------------------------------
    def _drain(self) -> None:
        rows = self._rows
        if not rows:
            return
        self._rows = []
        a = np.asarray(rows, dtype=float)
        n = a.shape[0]
        ns = np.rint(a[:, _I["t"]] * 1e9).astype(np.int64)
        sec = (ns // 1_000_000_000).tolist()
        nsec = (ns % 1_000_000_000).tolist()
        ns_l = ns.tolist()
        q_ref = geometry.yaw_quat_xyzw(a[:, _I["theta_r"]]).tolist()
        q_est = geometry.yaw_quat_xyzw(a[:, _I["theta_hat"]]).tolist()
        q_meas = geometry.yaw_quat_xyzw(a[:, _I["z_theta"]]).tolist()
        cols = a[:, [_I[k] for k in ("x", "y", "z", "qw", "qx", "qy", "qz", "x_r", "y_r", "x_hat",
                                      "y_hat", "z_x", "z_y", "new_measurement")]].tolist()
        frames = encode_frames(a)
        add = self.file.writer.add_message
        ch_tf, ch_ref, ch_est, ch_meas, ch_fr = (self._ch[k] for k in
                                                 ("tf", "ref", "est", "meas", "frame"))
        tf, ref, est, meas = self._tf, self._ref, self._est, self._meas
        tf_ts, tf_tr, tf_rot = tf.timestamp, tf.translation, tf.rotation
        ref_ts, ref_p, ref_q = ref.timestamp, ref.pose.position, ref.pose.orientation
        est_ts, est_p, est_q = est.timestamp, est.pose.position, est.pose.orientation
        meas_ts, meas_p, meas_q = meas.timestamp, meas.pose.position, meas.pose.orientation
        count = 0
        for i in range(n):
            t_ns, s, nn = ns_l[i], sec[i], nsec[i]
            x, y, z, qw, qx, qy, qz, xr, yr, xh, yh, zx, zy, new = cols[i]
            tf_ts.seconds, tf_ts.nanos = s, nn
            tf_tr.x, tf_tr.y, tf_tr.z = x, y, z
            tf_rot.x, tf_rot.y, tf_rot.z, tf_rot.w = qx, qy, qz, qw
            add(ch_tf, t_ns, tf.SerializeToString(), t_ns)
            ref_ts.seconds, ref_ts.nanos = s, nn
            ref_p.x, ref_p.y = xr, yr
            ref_q.x, ref_q.y, ref_q.z, ref_q.w = q_ref[i]
            add(ch_ref, t_ns, ref.SerializeToString(), t_ns)
            est_ts.seconds, est_ts.nanos = s, nn
            est_p.x, est_p.y = xh, yh
            est_q.x, est_q.y, est_q.z, est_q.w = q_est[i]
            add(ch_est, t_ns, est.SerializeToString(), t_ns)
            if new:
                meas_ts.seconds, meas_ts.nanos = s, nn
                meas_p.x, meas_p.y = zx, zy
                meas_q.x, meas_q.y, meas_q.z, meas_q.w = q_meas[i]
                add(ch_meas, t_ns, meas.SerializeToString(), t_ns)
                count += 1
            add(ch_fr, t_ns, frames[i].tobytes(), t_ns)
        self.frames += n
        self.messages += 4 * n + count


def _rgba(msg: Any, rgba: tuple[float, float, float, float]) -> None:
    msg.r, msg.g, msg.b, msg.a = rgba


def _scene_update(sc: Scenario, plant: Plant, prefix: str) -> SceneUpdate:
    """The robot's geoms frame-locked to the chassis frame (wheels at zero angle) and the
    reference path as a line in the world frame."""
    geo = geometry.robot_geometry(plant.model)
    update = SceneUpdate()
    robot = update.entities.add(frame_id=frame_id(prefix, "chassis"), id="robot",
                                frame_locked=True)
    for g in geo.geoms:
        if g.body == "chassis":
            pos, quat = g.pos, g.quat_wxyz
        else:
            pos, quat = geometry.compose(geo.wheel_offset[g.body], (1.0, 0.0, 0.0, 0.0),
                                         g.pos, g.quat_wxyz)
        if g.kind == "box":
            prim = robot.cubes.add()
            prim.size.x, prim.size.y, prim.size.z = (2 * s for s in g.size)
        elif g.kind == "cylinder":
            prim = robot.cylinders.add()
            prim.size.x = prim.size.y = 2 * g.size[0]
            prim.size.z = 2 * g.size[1]
            prim.bottom_scale = prim.top_scale = 1.0
        else:
            prim = robot.spheres.add()
            prim.size.x = prim.size.y = prim.size.z = 2 * g.size[0]
        prim.pose.position.x, prim.pose.position.y, prim.pose.position.z = pos
        o = prim.pose.orientation
        o.w, o.x, o.y, o.z = quat
        _rgba(prim.color, g.rgba)
    path = geometry.reference_path(sc)
    ref = update.entities.add(frame_id="world", id=frame_id(prefix, "reference_path"))
    line = ref.lines.add(type=LinePrimitive.Type.LINE_STRIP, thickness=0.01)
    line.pose.orientation.w = 1.0
    for x, y in path.tolist():
        pt = line.points.add()
        pt.x, pt.y = x, y
    _rgba(line.color, (0.95, 0.75, 0.1, 1.0))
    return update
