"""Protobuf messages for whole columns of numbers at once, encoded with numpy.

A recorder hands over hundreds of frames at a time; encoding them one message at a time in
Python (set 10 fields, ``SerializeToString``) costs about a microsecond per message, as much as
a control step's physics. Here a message type is a ``Layout``: its fields in a fixed order, each
a constant (tags, frame ids), a double (8 bytes, wire type 1), a varint (1-10 bytes, wire type
0) or a nested message (tag, one-byte length, the nested layout). ``Layout.encode`` writes every
row into a padded (n, width) byte array with a mask of the bytes in use; ``array[mask]`` is then
the messages back to back, each in canonical protobuf form except that zero-valued fields are
written out (proto3 leaves them out; every decoder reads them, and the values are the same).

Varints are the only variable-length part (a Timestamp's seconds and nanos), so a message of a
fixed layout varies by a few bytes between rows; ``Encoded.lengths`` gives each row's length.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

WIRE_VARINT = 0
WIRE_I64 = 1
WIRE_LEN = 2
MAX_VARINT = 10
"""Bytes of the longest varint (a 64-bit value)."""


def tag(field: int, wire: int) -> bytes:
    """The key of a field (field number and wire type), as the varint protobuf writes."""
    return varint_bytes((field << 3) | wire)


def varint_bytes(value: int) -> bytes:
    """One non-negative integer as a protobuf varint (for constants)."""
    if value < 0:
        raise ValueError(f"varint {value}: expected >= 0")
    out = bytearray()
    while True:
        byte = value & 0x7F
        value >>= 7
        if value:
            out.append(byte | 0x80)
        else:
            out.append(byte)
            return bytes(out)


def varints(values: NDArray[np.integer]) -> tuple[NDArray[np.uint8], NDArray[np.bool_]]:
    """Non-negative integers (< 2**63) as varints: (n, k) bytes, k the longest one's length,
    and (n, k) the bytes in use (a shorter varint leaves its tail unused).

    Byte j holds bits 7j..7j+6 and has its continuation bit set iff the value is >= 2**(7(j+1))
    (another byte follows); it is in use iff j == 0 or byte j-1 continues.
    """
    v = np.asarray(values).astype(np.int64)
    n = v.shape[0]
    k = len(varint_bytes(int(v.max()))) if n else 1
    shifts = np.arange(0, 7 * k, 7, dtype=np.int64)
    more = v[:, None] >= (np.int64(1) << (shifts + 7))
    low = ((v[:, None] >> shifts) & 0x7F).astype(np.uint8)
    out = np.bitwise_or(low, more.view(np.uint8) << np.uint8(7), dtype=np.uint8)
    used = np.ones((n, k), dtype=bool)
    used[:, 1:] = more[:, :-1]
    return out, used


@dataclass(frozen=True)
class Encoded:
    """Rows of one layout: ``data[mask]`` are the messages back to back (row order)."""

    data: NDArray[np.uint8]
    mask: NDArray[np.bool_]

    @property
    def lengths(self) -> NDArray[np.intp]:
        """Each row's message length [bytes]."""
        out: NDArray[np.intp] = self.mask.sum(axis=1)
        return out

    def messages(self) -> list[bytes]:
        """The messages as ``bytes`` (for checks and for sinks that take one at a time)."""
        flat = self.data[self.mask].tobytes()
        ends = np.cumsum(self.lengths).tolist()
        starts = [0, *ends[:-1]]
        return [flat[a:b] for a, b in zip(starts, ends, strict=True)]


Cache = dict[str, tuple[NDArray[np.uint8], NDArray[np.bool_]]]
"""Varint columns already encoded (several layouts share a timestamp's)."""


class Layout:
    """A protobuf message type with its fields in a fixed order (see the module docstring).

    Build it with ``const``, ``string``, ``double``, ``varint`` and ``message``; column names
    refer to the mapping passed to ``encode``. The first ``encode`` compiles the layout into a
    template row (every constant byte in place), the byte positions of the doubles and the
    varint slots, so a batch costs a dozen numpy calls whatever the number of fields.
    """

    def __init__(self) -> None:
        self._parts: list[tuple[str, object]] = []
        self._compiled: _Compiled | None = None

    # ---- building ------------------------------------------------------------------------
    def const(self, data: bytes) -> Layout:
        """Bytes that are the same in every row (tags, strings)."""
        self._parts.append(("const", bytes(data)))
        return self

    def string(self, field: int, text: str) -> Layout:
        """A constant string field."""
        raw = text.encode()
        return self.const(tag(field, WIRE_LEN) + varint_bytes(len(raw)) + raw)

    def double(self, field: int, column: str) -> Layout:
        """A double field whose value is ``column`` (written also when 0.0)."""
        self._parts.append(("const", tag(field, WIRE_I64)))
        self._parts.append(("double", column))
        return self

    def varint(self, field: int, column: str) -> Layout:
        """An integer field (non-negative) whose value is ``column``."""
        self._parts.append(("const", tag(field, WIRE_VARINT)))
        self._parts.append(("varint", column))
        return self

    def message(self, field: int, sub: Layout) -> Layout:
        """A nested message of layout ``sub`` (at most 127 bytes: a one-byte length)."""
        if sub.width > 127:
            raise ValueError("nested layouts are limited to 127 bytes (one-byte length)")
        self._parts.append(("const", tag(field, WIRE_LEN)))
        self._parts.append(("message", sub))
        return self

    @property
    def width(self) -> int:
        """The longest message of this layout [bytes] (the padded row width)."""
        w = 0
        for kind, arg in self._parts:
            if kind == "const":
                assert isinstance(arg, bytes)
                w += len(arg)
            elif kind == "double":
                w += 8
            elif kind == "varint":
                w += MAX_VARINT
            else:
                assert isinstance(arg, Layout)
                w += 1 + arg.width
        return w

    # ---- encoding ------------------------------------------------------------------------
    def encode(self, columns: Mapping[str, NDArray[np.generic]], n: int,
               cache: Cache | None = None) -> Encoded:
        """Encode ``n`` rows; ``columns`` maps each column name to an (n,) array; ``cache``
        keeps varint columns encoded for the next layout of the same batch."""
        c = self._compiled or self._compile()
        data = np.tile(c.template, (n, 1))
        mask = np.tile(c.fixed, (n, 1))
        for at, name in c.doubles:
            col = np.ascontiguousarray(columns[name], dtype="<f8")
            data[:, at:at + 8] = col.view(np.uint8).reshape(n, 8)
        cache = {} if cache is None else cache
        for at, name in c.varints:
            if name not in cache:
                cache[name] = varints(np.asarray(columns[name]))
            raw, used = cache[name]
            k = raw.shape[1]
            data[:, at:at + k] = raw
            mask[:, at:at + k] = used
        for at, end in c.lengths:  # innermost first: a nested length counts its own nesting
            data[:, at] = mask[:, at + 1:end].sum(axis=1).astype(np.uint8)
        return Encoded(data, mask)

    def _compile(self) -> _Compiled:
        template = np.zeros(self.width, dtype=np.uint8)
        fixed = np.zeros(self.width, dtype=bool)
        doubles: list[tuple[int, str]] = []
        var: list[tuple[int, str]] = []
        lengths: list[tuple[int, int]] = []
        self._layout_into(template, fixed, doubles, var, lengths, 0)
        self._compiled = _Compiled(template, fixed, tuple(doubles), tuple(var), tuple(lengths))
        return self._compiled

    def _layout_into(self, template: NDArray[np.uint8], fixed: NDArray[np.bool_],
                     doubles: list[tuple[int, str]], var: list[tuple[int, str]],
                     lengths: list[tuple[int, int]], at: int) -> int:
        for kind, arg in self._parts:
            if kind == "const":
                assert isinstance(arg, bytes)
                template[at:at + len(arg)] = np.frombuffer(arg, dtype=np.uint8)
                fixed[at:at + len(arg)] = True
                at += len(arg)
            elif kind == "double":
                assert isinstance(arg, str)
                doubles.append((at, arg))
                fixed[at:at + 8] = True
                at += 8
            elif kind == "varint":
                assert isinstance(arg, str)
                var.append((at, arg))
                at += MAX_VARINT
            else:
                assert isinstance(arg, Layout)
                start = at
                end = arg._layout_into(template, fixed, doubles, var, lengths, at + 1)
                if any(start < v < end for v, _ in var):
                    lengths.append((start, end))
                else:  # no varint inside: its length is a constant
                    template[start] = int(fixed[start + 1:end].sum())
                fixed[start] = True
                at = end
        return at


@dataclass(frozen=True)
class _Compiled:
    template: NDArray[np.uint8]
    fixed: NDArray[np.bool_]
    doubles: tuple[tuple[int, str], ...]
    varints: tuple[tuple[int, str], ...]
    lengths: tuple[tuple[int, int], ...]


# ---- the Foxglove types the MCAP recorder writes ---------------------------------------------


def timestamp(prefix: str = "") -> Layout:
    """google.protobuf.Timestamp from columns ``sec`` and ``nsec`` (both >= 0)."""
    return Layout().varint(1, prefix + "sec").varint(2, prefix + "nsec")


def vector3(x: str, y: str, z: str) -> Layout:
    """foxglove.Vector3 (x, y, z doubles)."""
    return Layout().double(1, x).double(2, y).double(3, z)


def quaternion(x: str, y: str, z: str, w: str) -> Layout:
    """foxglove.Quaternion (x, y, z, w doubles)."""
    return Layout().double(1, x).double(2, y).double(3, z).double(4, w)


def frame_transform(parent: str, child: str, translation: tuple[str, str, str],
                    rotation: tuple[str, str, str, str]) -> Layout:
    """foxglove.FrameTransform: timestamp (1), parent (2) and child (3) frame ids (constant),
    translation (4), rotation (5); the timestamp from columns ``sec``, ``nsec``."""
    return (Layout().message(1, timestamp()).string(2, parent).string(3, child)
            .message(4, vector3(*translation)).message(5, quaternion(*rotation)))


def pose_in_frame(frame: str, position: tuple[str, str, str],
                  orientation: tuple[str, str, str, str]) -> Layout:
    """foxglove.PoseInFrame: timestamp (1), frame id (2, constant), pose (3) = position (1),
    orientation (2); the timestamp from columns ``sec``, ``nsec``."""
    pose = Layout().message(1, vector3(*position)).message(2, quaternion(*orientation))
    return Layout().message(1, timestamp()).string(2, frame).message(3, pose)
