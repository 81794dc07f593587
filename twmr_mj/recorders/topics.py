"""What the MCAP file and the live Foxglove server carry: topics, schemas, and a batch of frames
encoded as their messages (protobuf, numpy-batched: ``protobuf_columns``).

Channels of one run (``prefix`` "" for a single run, the controller in ``compare``)::

    /robot/transform   foxglove.FrameTransform  world -> chassis (axle midpoint A), every frame
    /reference/pose    foxglove.PoseInFrame     reference (x_r, y_r, theta_r), every frame
    /estimate/pose     foxglove.PoseInFrame     EKF estimate (x_hat, y_hat, theta_hat), every frame
    /measurement/pose  foxglove.PoseInFrame     noisy pose measurement, when one arrived
    /frame             twmr_mj.Frame            every field of ``loop.FRAME_FIELDS`` (the scalar
                                                series: errors, torques, voltages, s1 s2,
                                                the switching gains k_v k_w, ...)
    /scene             foxglove.SceneUpdate     once at t = 0: the robot's MJCF geoms
                                                (frame-locked to ``chassis``), the reference path

Foxglove has no well-known schema for a bundle of named scalars, so ``twmr_mj.Frame`` is our
own protobuf message (its FileDescriptorSet goes with the channel, as MCAP and the Foxglove
WebSocket protocol ask); Foxglove plots its fields by name (``/frame.x_e``) and rerun's protobuf
decoder reads it by reflection. Its field numbers start at 16 so every tag takes two bytes: a
frame is then 44 fixed 10-byte fields, encoded for a whole batch with one numpy operation.

Times: a message's log time and its ``timestamp`` are the simulation time in nanoseconds from
the start of the run (Foxglove shows 1970-01-01 plus the run time).
"""

from __future__ import annotations

import functools
from typing import TYPE_CHECKING, Any

import numpy as np
from foxglove_schemas_protobuf.FrameTransform_pb2 import FrameTransform
from foxglove_schemas_protobuf.LinePrimitive_pb2 import LinePrimitive
from foxglove_schemas_protobuf.PoseInFrame_pb2 import PoseInFrame
from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
from google.protobuf.message import Message
from mcap_protobuf.schema import build_file_descriptor_set
from numpy.typing import NDArray

from twmr_mj.frames import FRAME_FIELDS, FRAME_INDEX
from twmr_mj.recorders import geometry
from twmr_mj.recorders import protobuf_columns as pbc

if TYPE_CHECKING:
    from twmr_mj.plant import Plant
    from twmr_mj.scenario import Scenario

FRAME_SCHEMA = "twmr_mj.Frame"
FRAME_FIELD_BASE = 16
"""Field number of FRAME_FIELDS[0]; 16..2047 all take a two-byte tag."""
ENCODING = "protobuf"

CHANNELS: tuple[tuple[str, str, str], ...] = (
    ("tf", "robot/transform", "foxglove.FrameTransform"),
    ("ref", "reference/pose", "foxglove.PoseInFrame"),
    ("est", "estimate/pose", "foxglove.PoseInFrame"),
    ("meas", "measurement/pose", "foxglove.PoseInFrame"),
    ("frame", "frame", FRAME_SCHEMA),
    ("scene", "scene", "foxglove.SceneUpdate"),
)
"""(key, topic without the prefix, schema) of every channel of a run, in writing order."""
PER_FRAME = ("tf", "ref", "est", "meas", "frame")
"""The channels written from frames (``meas`` only on rows with a new measurement)."""

_NF = len(FRAME_FIELDS)
_I = FRAME_INDEX


def topic(prefix: str, name: str) -> str:
    """A channel's topic for a run: ``/robot/transform`` or ``/bsmc/robot/transform``."""
    return f"/{prefix}/{name}" if prefix else f"/{name}"


def frame_id(prefix: str, name: str) -> str:
    return f"{prefix}/{name}" if prefix else name


# ---- twmr_mj.Frame -------------------------------------------------------------------------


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
def schemas() -> dict[str, bytes]:
    """Every schema's FileDescriptorSet by schema name (protobuf encoding)."""
    out = {cls.DESCRIPTOR.full_name: build_file_descriptor_set(cls).SerializeToString()
           for cls in (FrameTransform, PoseInFrame, SceneUpdate)}
    out[FRAME_SCHEMA] = frame_schema_data()
    return out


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


# ---- a batch of frames as messages -----------------------------------------------------------


def message_layouts(prefix: str = "") -> dict[str, pbc.Layout]:
    """The layout of each per-frame channel's message (``PER_FRAME``) for a run, over the
    columns of ``frame_columns``."""
    return {
        "tf": pbc.frame_transform("world", frame_id(prefix, "chassis"), ("x", "y", "z"),
                                  ("qx", "qy", "qz", "qw")),
        "ref": pbc.pose_in_frame("world", ("x_r", "y_r", None), (None, None, "qz_r", "qw_r")),
        "est": pbc.pose_in_frame("world", ("x_hat", "y_hat", None),
                                 (None, None, "qz_hat", "qw_hat")),
        "meas": pbc.pose_in_frame("world", ("z_x", "z_y", None), (None, None, "qz_z", "qw_z")),
        "frame": pbc.Layout().doubles(FRAME_FIELD_BASE, "frames", _NF),
    }


PRESENT = {"meas": "new_measurement"}
"""The channels that have a message only on some rows, and the column saying which."""


def frame_columns(rows: NDArray[np.float64]) -> dict[str, NDArray[Any]]:
    """The columns ``message_layouts`` reads, for an (n, len(FRAME_FIELDS)) array of frames:
    every frame field by name, ``frames`` (the whole array), ``log_time`` [ns], the timestamp's
    ``sec`` / ``nsec``, and the headings as quaternions (``qz_r``, ``qw_r``, ...)."""
    a = np.ascontiguousarray(rows, dtype=float)
    cols_t = np.ascontiguousarray(a.T)
    cols: dict[str, NDArray[Any]] = {name: cols_t[i] for name, i in _I.items()}
    cols["frames"] = a
    ns = np.rint(cols["t"] * 1e9).astype(np.int64)
    cols["log_time"] = ns
    cols["sec"], cols["nsec"] = np.divmod(ns, 1_000_000_000)
    for key, name in (("r", "theta_r"), ("hat", "theta_hat"), ("z", "z_theta")):
        half = 0.5 * cols[name]
        cols[f"qz_{key}"], cols[f"qw_{key}"] = np.sin(half), np.cos(half)
    cols["new_measurement"] = cols["new_measurement"] != 0.0
    return cols


# ---- the scene -------------------------------------------------------------------------------


def _rgba(msg: Any, rgba: tuple[float, float, float, float]) -> None:
    msg.r, msg.g, msg.b, msg.a = rgba


def scene_update(sc: Scenario, plant: Plant, prefix: str) -> SceneUpdate:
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
