"""The numpy-batched encoders (issue 18) against protobuf's own decoder and MCAP's readers.

- varints: every length boundary (2**7k - 1, 2**7k) against ``varint_bytes`` and protobuf;
- the Foxglove layouts: random rows (zeros, negative, huge, tiny values, timestamps across
  every varint length) decode with protobuf to exactly the numbers given, and re-encoded by
  protobuf they decode to the same message;
- the batched MCAP writer: per channel, the message index (seeking reader, by topic) and the
  file order (non-seeking reader) give the same messages, an optional channel only on its
  rows, statistics equal to what was written.
"""

from __future__ import annotations

import io
import struct
import zlib
from pathlib import Path

import numpy as np
import pytest
import zstandard
from foxglove_schemas_protobuf.FrameTransform_pb2 import FrameTransform
from foxglove_schemas_protobuf.PoseInFrame_pb2 import PoseInFrame
from google.protobuf.internal.decoder import _DecodeVarint
from mcap.reader import NonSeekingReader, make_reader

from twmr_mj.frames import FRAME_FIELDS
from twmr_mj.recorders import protobuf_columns as pbc
from twmr_mj.recorders import topics
from twmr_mj.recorders.mcap_batch import BatchWriter, Rows, Stream

BOUNDARIES = sorted({0, 1, *(2**(7 * k) + d for k in range(1, 9) for d in (-1, 0, 1)),
                     999_999_999, 2**62, 2**63 - 1})


def test_varints_at_every_length_boundary() -> None:
    values = np.array(BOUNDARIES, dtype=np.int64)
    raw, used = pbc.varints(values)
    for v, row, mask in zip(BOUNDARIES, raw, used, strict=True):
        data = row[mask].tobytes()
        assert data == pbc.varint_bytes(v), v
        assert _DecodeVarint(data, 0) == (v, len(data)), v
    assert used.sum(axis=1).tolist() == [len(pbc.varint_bytes(v)) for v in BOUNDARIES]


def _rows(rng: np.random.Generator, n: int) -> dict[str, np.ndarray]:
    vals = rng.normal(size=(n, 12)) * 10.0 ** rng.integers(-300, 300, (n, 12))
    vals[rng.random((n, 12)) < 0.2] = 0.0
    vals[0] = -0.0
    ns = rng.integers(0, 5_000 * 10**9, n)
    edge = [b % (5_000 * 10**9) for b in BOUNDARIES[:20]][:n]
    ns[:len(edge)] = edge
    cols = {k: vals[:, i] for i, k in enumerate("x y z qx qy qz qw a b c d e".split())}
    cols["sec"], cols["nsec"] = np.divmod(ns, 10**9)
    return cols


def test_frame_transform_layout_decodes_to_the_columns() -> None:
    rng = np.random.default_rng(18)
    n = 300
    cols = _rows(rng, n)
    layout = pbc.frame_transform("world", "bsmc/chassis", ("x", "y", "z"),
                                 ("qx", "qy", "qz", "qw"))
    enc = layout.encode(cols, n)
    msgs = enc.messages()
    canonical = 0
    assert enc.lengths.tolist() == layout.length(enc.varint_lengths).tolist()
    for i, data in enumerate(msgs):
        tf = FrameTransform.FromString(data)
        assert (tf.timestamp.seconds, tf.timestamp.nanos) == (cols["sec"][i], cols["nsec"][i])
        assert (tf.parent_frame_id, tf.child_frame_id) == ("world", "bsmc/chassis")
        got = (tf.translation.x, tf.translation.y, tf.translation.z, tf.rotation.x,
               tf.rotation.y, tf.rotation.z, tf.rotation.w)
        want = tuple(cols[k][i] for k in ("x", "y", "z", "qx", "qy", "qz", "qw"))
        assert np.array_equal(np.array(got), np.array(want))  # -0.0 == 0.0, every bit else
        # protobuf's own encoding of the same message decodes to the same message, and
        # with no zero field to write out (proto3 leaves them out) it is the same bytes
        assert FrameTransform.FromString(tf.SerializeToString()) == tf
        if all(w != 0.0 for w in want) and cols["sec"][i] and cols["nsec"][i]:
            assert data == tf.SerializeToString()
            canonical += 1
    assert canonical > 50


def test_pose_in_frame_layout_and_zero_fields() -> None:
    rng = np.random.default_rng(5)
    n = 200
    cols = _rows(rng, n)
    layout = pbc.pose_in_frame("world", ("a", "b", None), (None, None, "c", "d"))
    for i, data in enumerate(layout.encode(cols, n).messages()):
        p = PoseInFrame.FromString(data)
        assert p.frame_id == "world"
        assert p.timestamp.seconds * 10**9 + p.timestamp.nanos == (
            cols["sec"][i] * 10**9 + cols["nsec"][i])
        assert (p.pose.position.x, p.pose.position.y, p.pose.position.z) == (
            cols["a"][i], cols["b"][i], 0.0)
        assert (p.pose.orientation.x, p.pose.orientation.y, p.pose.orientation.z,
                p.pose.orientation.w) == (0.0, 0.0, cols["c"][i], cols["d"][i])


def test_frame_layout_is_encode_frames() -> None:
    rng = np.random.default_rng(2)
    a = rng.normal(size=(50, len(FRAME_FIELDS)))
    layout = topics.message_layouts("")["frame"]
    enc = layout.encode({"frames": a}, 50)
    assert enc.packed() == topics.encode_frames(a).tobytes()
    cls = topics.frame_message_class()
    msg = cls.FromString(enc.messages()[7])
    assert tuple(getattr(msg, f) for f in FRAME_FIELDS) == tuple(a[7])


def test_layout_rejects_what_it_cannot_encode() -> None:
    big = pbc.Layout().f64_block([pbc.tag(1, pbc.WIRE_I64)] * 20, "v")
    with pytest.raises(ValueError, match="127"):
        pbc.Layout().message(1, big)
    with pytest.raises(ValueError, match="same length"):
        pbc.Layout().f64_block([b"\x09", b"\x81\x01"], "v")
    with pytest.raises(ValueError, match="optional"):
        pbc.Layout().sized(pbc.Layout().optional(pbc.Layout().f64("x"), "p"))


def test_batch_writer_indexes_and_file_order_agree() -> None:
    rng = np.random.default_rng(9)
    out = io.BytesIO()
    w = BatchWriter(out)
    w.start(library="test")
    sid = w.register_schema("foxglove.FrameTransform", "protobuf",
                            topics.schemas()["foxglove.FrameTransform"])
    a_ch = w.register_channel("/a", "protobuf", sid)
    b_ch = w.register_channel("/b", "protobuf", sid)
    layout = pbc.frame_transform("world", "c", ("x", "y", "z"), ("qx", "qy", "qz", "qw"))
    rows = Rows([Stream(a_ch, layout), Stream(b_ch, layout, "present")])
    w.add_message(a_ch, 0, b"")
    sent: dict[str, list[tuple[int, bytes]]] = {"/a": [(0, b"")], "/b": []}
    t0 = 0
    for n in (1, 7, 300):
        cols = _rows(rng, n)
        ns = t0 + np.arange(1, n + 1, dtype=np.int64) * 1_000_003
        t0 = int(ns[-1])
        cols["log_time"] = ns
        cols["present"] = rng.random(n) < 0.3
        assert w.write_batch(rows, cols, n) == n + int(cols["present"].sum())
        msgs = layout.encode(cols, n).messages()
        sent["/a"] += list(zip(ns.tolist(), msgs, strict=True))
        sent["/b"] += [(t, m) for t, m, p in zip(ns.tolist(), msgs, cols["present"],
                                                 strict=True) if p]
    w.finish()
    data = out.getvalue()
    reader = make_reader(io.BytesIO(data))
    summary = reader.get_summary()
    assert summary is not None and summary.statistics is not None
    assert summary.statistics.message_count == sum(len(v) for v in sent.values())
    assert summary.statistics.chunk_count == 4
    for name, want in sent.items():
        by_index = [(m.log_time, m.data) for _, _, m in
                    make_reader(io.BytesIO(data)).iter_messages(topics=[name])]
        assert by_index == want, name
        in_file = [(m.log_time, m.data) for _, c, m in
                   NonSeekingReader(io.BytesIO(data)).iter_messages() if c.topic == name]
        assert in_file == want, name
    # the indexes themselves (mcap's readers read whole chunks and do not need them; Foxglove's
    # indexed reader does): each chunk index points at its chunk and at message index records
    # whose (log time, offset) pairs point at Message records of that channel and time
    topic_of = {c.id: c.topic for c in summary.channels.values()}
    indexed: dict[str, list[tuple[int, bytes]]] = {"/a": [], "/b": []}
    for ci in summary.chunk_indexes:
        op, _ = struct.unpack_from("<BQ", data, ci.chunk_start_offset)
        assert op == 0x06
        chunk = read_chunk(data, ci.chunk_start_offset)
        assert len(chunk) == ci.uncompressed_size
        for channel, at in ci.message_index_offsets.items():
            op, _, ch, size = struct.unpack_from("<BQHI", data, at)
            assert (op, ch) == (0x07, channel)
            pairs = np.frombuffer(data, dtype="<u8", count=size // 8,
                                  offset=at + 15).reshape(-1, 2)
            for t, off in pairs.tolist():
                op, length, ch, _, log_time, _ = struct.unpack_from("<BQHIQQ", chunk, off)
                assert (op, ch, log_time) == (0x05, channel, t)
                indexed[topic_of[channel]].append((t, chunk[off + 31:off + 9 + length]))
    assert indexed == sent


def read_chunk(data: bytes, at: int) -> bytes:
    """The records of the Chunk record at ``at``, decompressed."""
    _, _, _, _, size, crc = struct.unpack_from("<BQQQQI", data, at)
    pos = at + 37
    (clen,) = struct.unpack_from("<I", data, pos)
    compression = data[pos + 4:pos + 4 + clen].decode()
    pos += 4 + clen
    (rlen,) = struct.unpack_from("<Q", data, pos)
    raw = data[pos + 8:pos + 8 + rlen]
    out = zstandard.ZstdDecompressor().decompress(raw, max_output_size=size) \
        if compression == "zstd" else raw
    assert zlib.crc32(out) == crc
    return out


def test_mcap_recorder_buffer_grows_past_its_first_size(tmp_path: Path) -> None:
    """A flush interval longer than the frame buffer's first 1024 rows (a slow run, or
    ``flush_every`` raised): the buffer grows and every frame still reads back exactly."""
    from twmr_mj import loop, scenario
    from twmr_mj.frames import TraceRecorder
    from twmr_mj.recorders.mcap_sink import START_ROWS, McapFile, decode_frame

    f = McapFile(tmp_path / "long.mcap", flush_every=3.0)
    trace = TraceRecorder(None)
    loop.run(scenario.load("spiral", ["duration=2.5"]), recorders=[f.recorder(), trace])
    f.close()
    assert len(trace.rows) == 2500 > 2 * START_ROWS
    with open(tmp_path / "long.mcap", "rb") as fh:
        frames = [decode_frame(m.data) for _, c, m in make_reader(fh).iter_messages(
            topics=["/frame"], log_time_order=True)]
    assert frames == trace.rows
