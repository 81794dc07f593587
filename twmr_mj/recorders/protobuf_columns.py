"""Protobuf messages (and the records around them) for whole columns of numbers, with numpy.

A recorder hands over hundreds of frames at a time; encoding them one message at a time in
Python (set 10 fields, ``SerializeToString``, then a record header) costs microseconds per
message, as much as a control step's physics. Here a message type is a ``Layout``: its bytes in
a fixed order, each part a constant (tags, frame ids, a zero), a little-endian double or
integer from a column, a varint from a column (1-10 bytes), a block of doubles from a 2D column,
or a nested layout behind its length (a one-byte protobuf length, or a u64 record length).

``Layout.encode`` fills one padded (n, width) byte array for all rows from a template (every
constant byte in place, compiled once) and a mask of the bytes in use; ``data[mask]`` is then
the messages back to back. Varints are the only variable-length part (a Timestamp's seconds and
nanos); a length is its constant part plus the varint bytes inside it, so no length is counted
byte by byte. Messages are canonical protobuf except that zero-valued fields are written out
(proto3 leaves them out; every decoder reads them, and the values are the same). A batch costs
a few dozen numpy calls whatever its number of rows.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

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
    # the thresholds 2**(7(j+1)) as uint64 (2**63 does not fit an int64)
    more = v.astype(np.uint64)[:, None] >= np.array([1 << (7 * (j + 1)) for j in range(k)],
                                                    dtype=np.uint64)
    low = ((v[:, None] >> shifts) & 0x7F).astype(np.uint8)
    out = np.bitwise_or(low, more.view(np.uint8) << np.uint8(7), dtype=np.uint8)
    used = np.ones((n, k), dtype=bool)
    used[:, 1:] = more[:, :-1]
    return out, used


@dataclass(frozen=True)
class Encoded:
    """Rows of one layout: ``data[mask]`` are the messages back to back (row order);
    ``varint_bytes[column]`` is the number of bytes each row's varint of ``column`` took."""

    data: NDArray[np.uint8]
    mask: NDArray[np.bool_]
    varint_lengths: dict[str, NDArray[np.int64]] = field(default_factory=dict)

    @property
    def lengths(self) -> NDArray[np.intp]:
        """Each row's message length [bytes] (counted: for checks)."""
        out: NDArray[np.intp] = self.mask.sum(axis=1)
        return out

    def packed(self) -> bytes:
        """The messages back to back."""
        return self.data[self.mask].tobytes()

    def messages(self) -> list[bytes]:
        """The messages one by one (for checks and for sinks that take one at a time)."""
        flat = self.packed()
        ends = np.cumsum(self.lengths).tolist()
        starts = [0, *ends[:-1]]
        return [flat[a:b] for a, b in zip(starts, ends, strict=True)]


class Layout:
    """A byte layout whose numbers come from columns (see the module docstring).

    Build it with ``const``, ``f64``, ``u64``, ``varint``, ``f64_block``, ``sized``,
    ``inline`` and ``optional`` (or the protobuf helpers ``string``, ``double``, ``zero``,
    ``integer``, ``message``, ``doubles``); column names refer to the mapping given to
    ``encode``. The first ``encode`` compiles it.
    """

    def __init__(self) -> None:
        self._parts: list[tuple[str, object]] = []
        self._plan: _Plan | None = None
        self._size: tuple[int, list[str]] | None = None

    # ---- raw parts -----------------------------------------------------------------------
    def const(self, data: bytes) -> Layout:
        """Bytes that are the same in every row."""
        self._parts.append(("const", bytes(data)))
        return self

    def f64(self, column: str) -> Layout:
        """A little-endian double from ``column``."""
        self._parts.append(("f64", column))
        return self

    def u64(self, column: str) -> Layout:
        """A little-endian unsigned 64-bit integer from ``column``."""
        self._parts.append(("u64", column))
        return self

    def varint(self, column: str) -> Layout:
        """A varint from ``column`` (non-negative integers)."""
        self._parts.append(("varint", column))
        return self

    def f64_block(self, tags: Sequence[bytes], column: str) -> Layout:
        """``len(tags)`` doubles, each after its tag (all tags of one length), from the
        (n, len(tags)) 2D ``column``: a run of double fields in one numpy operation."""
        if len({len(t) for t in tags}) != 1:
            raise ValueError("f64_block: every tag must have the same length")
        self._parts.append(("block", (tuple(bytes(t) for t in tags), column)))
        return self

    def sized(self, sub: Layout, width: int = 1, extra: int = 0) -> Layout:
        """``sub`` behind its length plus ``extra``: one byte (a protobuf length, at most 127)
        or ``width`` = 8 (a little-endian u64, as MCAP records)."""
        if width not in (1, 8):
            raise ValueError("sized: width 1 (protobuf) or 8 (u64)")
        if width == 1 and sub.width + extra > 127:
            raise ValueError("sized: a one-byte length holds at most 127")
        if sub._has("optional"):
            raise ValueError("sized: an optional part inside a length is not supported")
        self._parts.append(("sized", (sub, width, extra)))
        return self

    def inline(self, sub: Layout) -> Layout:
        """``sub``'s bytes in place."""
        self._parts.append(("inline", sub))
        return self

    def optional(self, sub: Layout, column: str) -> Layout:
        """``sub``'s bytes only on the rows where ``column`` is true."""
        self._parts.append(("optional", (sub, column)))
        return self

    # ---- protobuf fields -----------------------------------------------------------------
    def string(self, number: int, text: str) -> Layout:
        """A constant string field."""
        raw = text.encode()
        return self.const(tag(number, WIRE_LEN) + varint_bytes(len(raw)) + raw)

    def double(self, number: int, column: str) -> Layout:
        """A double field from ``column`` (written also when 0.0)."""
        return self.const(tag(number, WIRE_I64)).f64(column)

    def zero(self, number: int) -> Layout:
        """A double field that is 0.0 in every row (written out)."""
        return self.const(tag(number, WIRE_I64) + bytes(8))

    def integer(self, number: int, column: str) -> Layout:
        """A varint field (int64, int32, uint32, ... with values >= 0) from ``column``."""
        return self.const(tag(number, WIRE_VARINT)).varint(column)

    def message(self, number: int, sub: Layout) -> Layout:
        """A nested message field (at most 127 bytes)."""
        return self.const(tag(number, WIRE_LEN)).sized(sub, 1)

    def doubles(self, first: int, column: str, count: int) -> Layout:
        """``count`` double fields numbered ``first``, ``first + 1``, ... from the columns of
        the 2D ``column``."""
        return self.f64_block([tag(first + i, WIRE_I64) for i in range(count)], column)

    # ---- sizes -----------------------------------------------------------------------------
    def _has(self, kind: str) -> bool:
        for k, arg in self._parts:
            if k == kind:
                return True
            sub = arg[0] if isinstance(arg, tuple) and isinstance(arg[0], Layout) else arg
            if isinstance(sub, Layout) and sub._has(kind):
                return True
        return False

    @property
    def width(self) -> int:
        """The longest row of this layout [bytes] (the padded row width)."""
        return sum(_part_width(kind, arg) for kind, arg in self._parts)

    def length(self, varint_lengths: Mapping[str, NDArray[np.int64]]) -> NDArray[np.int64]:
        """Each row's length [bytes] (without optional parts' presence): the fixed bytes plus
        the varints' (``Encoded.varint_lengths``)."""
        fixed, cols = self._sizes()
        out = np.full(len(next(iter(varint_lengths.values()))) if varint_lengths else 0,
                      fixed, dtype=np.int64)
        for c in cols:
            out += varint_lengths[c]
        return out

    def _sizes(self) -> tuple[int, list[str]]:
        """(bytes in every row, the varint columns inside) of this layout (kept: a layout is
        not changed once encoded)."""
        if self._size is not None:
            return self._size
        fixed = 0
        cols: list[str] = []
        for kind, arg in self._parts:
            if kind == "varint":
                assert isinstance(arg, str)
                cols.append(arg)
            elif kind in ("sized", "inline", "optional"):
                sub = arg if isinstance(arg, Layout) else arg[0]  # type: ignore[index]
                assert isinstance(sub, Layout)
                f, c = sub._sizes()
                fixed += f + (arg[1] if kind == "sized" else 0)  # type: ignore[index]
                cols += c
            else:
                fixed += _part_width(kind, arg)
        if self._plan is not None:
            self._size = (fixed, cols)
        return fixed, cols

    # ---- encoding ------------------------------------------------------------------------
    def encode(self, columns: Mapping[str, NDArray[np.generic]], n: int) -> Encoded:
        """Encode ``n`` rows; ``columns`` maps each column name to an (n,) array (an (n, k)
        one for an ``f64_block``)."""
        plan = self._plan or self._compile()
        data = np.tile(plan.template, (n, 1))
        mask = np.tile(plan.fixed, (n, 1))
        # doubles through little-endian float64 views of the (unaligned) byte slots: numpy
        # copies 8-byte elements, ten times faster than the same bytes one at a time
        for at, name in plan.f64:
            data[:, at:at + 8].view("<f8")[:, 0] = columns[name]
        as_bytes: dict[str, NDArray[np.uint8]] = {}
        for at, name in plan.u64:  # the same column in every record: converted once
            if name not in as_bytes:
                col = np.ascontiguousarray(columns[name], dtype="<u8")
                as_bytes[name] = col.view(np.uint8).reshape(n, 8)
            data[:, at:at + 8] = as_bytes[name]
        for at, taglen, count, name in plan.blocks:
            field = np.dtype({"names": ["v"], "formats": ["<f8"], "offsets": [taglen],
                              "itemsize": taglen + 8})  # one (tag, double) field
            data[:, at:at + count * (taglen + 8)].view(field)["v"] = columns[name]
        encoded: dict[str, tuple[NDArray[np.uint8], NDArray[np.bool_]]] = {}
        lengths: dict[str, NDArray[np.int64]] = {}
        for at, name in plan.varints:
            if name not in encoded:
                encoded[name] = varints(np.asarray(columns[name]))
                lengths[name] = encoded[name][1].sum(axis=1)
            raw, used = encoded[name]
            k = raw.shape[1]
            data[:, at:at + k] = raw
            mask[:, at:at + k] = used
        varying: dict[tuple[str, ...], NDArray[np.int64]] = {}
        for at, width, fixed, cols in plan.lengths:
            if cols not in varying:  # every record's timestamp: summed once
                varying[cols] = np.sum([lengths[c] for c in cols], axis=0)
            total = varying[cols] + fixed
            if width == 1:
                data[:, at] = total.astype(np.uint8)
            else:
                data[:, at:at + 8] = total.astype("<u8").view(np.uint8).reshape(n, 8)
        for start, end, name in plan.optional:
            mask[:, start:end] &= np.asarray(columns[name], dtype=bool)[:, None]
        return Encoded(data, mask, lengths)

    def _compile(self) -> _Plan:
        plan = _Plan(np.zeros(self.width, dtype=np.uint8), np.zeros(self.width, dtype=bool))
        self._place(plan, 0)
        self._plan = plan
        return plan

    def _place(self, plan: _Plan, at: int) -> int:
        for kind, arg in self._parts:
            start = at
            if kind == "const":
                assert isinstance(arg, bytes)
                at += len(arg)
                plan.template[start:at] = np.frombuffer(arg, dtype=np.uint8)
                plan.fixed[start:at] = True
            elif kind in ("f64", "u64"):
                assert isinstance(arg, str)
                (plan.f64 if kind == "f64" else plan.u64).append((at, arg))
                at += 8
                plan.fixed[start:at] = True
            elif kind == "varint":
                assert isinstance(arg, str)
                plan.varints.append((at, arg))
                at += MAX_VARINT
            elif kind == "block":
                assert isinstance(arg, tuple)
                tags, name = arg
                for t in tags:
                    plan.template[at:at + len(t)] = np.frombuffer(t, dtype=np.uint8)
                    at += len(t) + 8
                plan.fixed[start:at] = True
                plan.blocks.append((start, len(tags[0]), len(tags), name))
            elif kind == "sized":
                assert isinstance(arg, tuple)
                sub, width, extra = arg
                at = sub._place(plan, at + width)
                fixed, cols = sub._sizes()
                plan.fixed[start:start + width] = True
                if cols:
                    plan.lengths.append((start, width, fixed + extra, tuple(cols)))
                else:  # no varint inside: the length is a constant
                    plan.template[start:start + width] = np.frombuffer(
                        (fixed + extra).to_bytes(width, "little"), dtype=np.uint8)
            elif kind == "inline":
                assert isinstance(arg, Layout)
                at = arg._place(plan, at)
            else:
                assert isinstance(arg, tuple)
                sub, name = arg
                at = sub._place(plan, at)
                plan.optional.append((start, at, name))
        return at


def _part_width(kind: str, arg: object) -> int:
    """The most bytes one part takes."""
    if kind == "const":
        assert isinstance(arg, bytes)
        return len(arg)
    if kind in ("f64", "u64"):
        return 8
    if kind == "varint":
        return MAX_VARINT
    if kind == "block":
        assert isinstance(arg, tuple)
        tags = arg[0]
        return len(tags) * (len(tags[0]) + 8)
    if kind == "inline":
        assert isinstance(arg, Layout)
        return arg.width
    assert isinstance(arg, tuple) and isinstance(arg[0], Layout)
    return (arg[1] if kind == "sized" else 0) + arg[0].width


@dataclass
class _Plan:
    """A compiled layout: the template row, the bytes always in use, and where each column's
    bytes go (lengths innermost first, so an outer length sees its inner one's bytes)."""

    template: NDArray[np.uint8]
    fixed: NDArray[np.bool_]
    f64: list[tuple[int, str]] = field(default_factory=list)
    u64: list[tuple[int, str]] = field(default_factory=list)
    varints: list[tuple[int, str]] = field(default_factory=list)
    blocks: list[tuple[int, int, int, str]] = field(default_factory=list)
    lengths: list[tuple[int, int, int, tuple[str, ...]]] = field(default_factory=list)
    optional: list[tuple[int, int, str]] = field(default_factory=list)


# ---- the Foxglove types the recorders write ----------------------------------------------------


def timestamp() -> Layout:
    """google.protobuf.Timestamp from columns ``sec`` and ``nsec`` (both >= 0)."""
    return Layout().integer(1, "sec").integer(2, "nsec")


def vector3(x: str | None, y: str | None, z: str | None) -> Layout:
    """foxglove.Vector3 (x, y, z doubles; None: 0.0 in every row)."""
    out = Layout()
    for i, c in enumerate((x, y, z), start=1):
        out.zero(i) if c is None else out.double(i, c)
    return out


def quaternion(x: str | None, y: str | None, z: str | None, w: str | None) -> Layout:
    """foxglove.Quaternion (x, y, z, w doubles; None: 0.0 in every row)."""
    out = Layout()
    for i, c in enumerate((x, y, z, w), start=1):
        out.zero(i) if c is None else out.double(i, c)
    return out


def frame_transform(parent: str, child: str, translation: tuple[str, str, str],
                    rotation: tuple[str, str, str, str]) -> Layout:
    """foxglove.FrameTransform: timestamp (1), parent (2) and child (3) frame ids (constant),
    translation (4), rotation (5); the timestamp from columns ``sec``, ``nsec``."""
    return (Layout().message(1, timestamp()).string(2, parent).string(3, child)
            .message(4, vector3(*translation)).message(5, quaternion(*rotation)))


def pose_in_frame(frame: str, position: tuple[str | None, str | None, str | None],
                  orientation: tuple[str | None, str | None, str | None, str | None]
                  ) -> Layout:
    """foxglove.PoseInFrame: timestamp (1), frame id (2, constant), pose (3) = position (1),
    orientation (2); the timestamp from columns ``sec``, ``nsec``."""
    pose = Layout().message(1, vector3(*position)).message(2, quaternion(*orientation))
    return Layout().message(1, timestamp()).string(2, frame).message(3, pose)
