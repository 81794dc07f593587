"""An MCAP writer that takes its messages a batch (one chunk) at a time, built with numpy.

``mcap``'s own ``Writer`` builds every message record in Python (~6 us a message: four or five
messages a control step cost more than the physics). Here a batch of messages, already
encoded (``protobuf_columns``), becomes one chunk in a few numpy operations: the 31-byte Message
record headers as a packed structured array beside the padded message bytes, ``data[mask]``
for the records back to back, a cumulative sum for their offsets (the message indexes), zstd
for the chunk. Everything else (header, schemas, channels, metadata, the summary with its
indexes and statistics, the footer) is written with ``mcap``'s record classes, so the file is
what ``mcap``'s writer writes: chunked, indexed, every CRC set (chunk, data section, summary).

Schemas and channels go in the data section before any chunk (MCAP allows either place), so a
chunk holds messages only and every flush is self-contained: a reader that stops at a torn
chunk has every earlier chunk whole.

Record layouts: https://mcap.dev/spec (Message opcode 0x05: channel_id u16, sequence u32,
log_time u64, publish_time u64, data; Chunk 0x06; MessageIndex 0x07: channel_id u16, then
(log_time u64, offset u64) pairs behind a u32 byte length).
"""

from __future__ import annotations

import struct
import zlib
from collections import defaultdict
from collections.abc import Sequence
from dataclasses import dataclass
from typing import IO

import numpy as np
import zstandard
from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (
    Channel,
    Chunk,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    Message,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
    SummaryOffset,
)
from numpy.typing import NDArray

from twmr_mj.recorders.protobuf_columns import Encoded

MAGIC = b"\x89MCAP0\r\n"
ZSTD_LEVEL = 1
"""zstd level of the chunks: level 1 compresses this data within a few per cent of the
default 3 at about half the time (``tools/bench_recording.py`` measures the writer)."""

_HEADER = np.dtype([("op", "u1"), ("length", "<u8"), ("channel", "<u2"), ("sequence", "<u4"),
                    ("log_time", "<u8"), ("publish_time", "<u8")])
"""A Message record up to its data: opcode, record length (22 + data), channel, sequence, log
and publish time (31 bytes, packed)."""
_MESSAGE_FIXED = 22


@dataclass(frozen=True)
class Stream:
    """One channel's messages in a batch: one per row where ``present`` (None: every row)."""

    channel: int
    messages: Encoded
    present: NDArray[np.bool_] | None = None


class BatchWriter:
    """Writes an MCAP file whose messages come a chunk at a time (see the module docstring).

    Args:
        stream: a binary file open for writing (not closed here).
        level: zstd compression level of the chunks.
    """

    def __init__(self, stream: IO[bytes], *, level: int = ZSTD_LEVEL) -> None:
        self._out = stream
        self._zstd = zstandard.ZstdCompressor(level=level)
        self._pos = 0
        self._crc = 0
        self._schemas: list[Schema] = []
        self._channels: list[Channel] = []
        self._chunk_indexes: list[ChunkIndex] = []
        self._metadata_indexes: list[MetadataIndex] = []
        self._counts: dict[int, int] = defaultdict(int)
        self._messages = 0
        self._chunks = 0
        self._start_time: int | None = None
        self._end_time = 0

    # ---- low level -------------------------------------------------------------------------
    def _write(self, data: bytes) -> int:
        """Append to the data section; returns the offset written at."""
        at = self._pos
        self._out.write(data)
        self._crc = zlib.crc32(data, self._crc)
        self._pos += len(data)
        return at

    @staticmethod
    def _record(record: Header | Schema | Channel | Metadata | Chunk | DataEnd | Message
                ) -> bytes:
        b = RecordBuilder()
        record.write(b)
        out: bytes = b.end()
        return out

    # ---- the data section ------------------------------------------------------------------
    def start(self, profile: str = "", library: str = "") -> None:
        """The magic and the header."""
        self._write(MAGIC)
        self._write(self._record(Header(profile=profile, library=library)))

    def register_schema(self, name: str, encoding: str, data: bytes) -> int:
        """A schema record; returns its id (1, 2, ...)."""
        schema = Schema(id=len(self._schemas) + 1, name=name, encoding=encoding, data=data)
        self._schemas.append(schema)
        self._write(self._record(schema))
        return schema.id

    def register_channel(self, topic: str, message_encoding: str, schema_id: int) -> int:
        """A channel record; returns its id (1, 2, ...)."""
        channel = Channel(id=len(self._channels) + 1, topic=topic,
                          message_encoding=message_encoding, schema_id=schema_id, metadata={})
        self._channels.append(channel)
        self._write(self._record(channel))
        return channel.id

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        """A metadata record (indexed in the summary)."""
        rec = self._record(Metadata(name=name, metadata=data))
        at = self._write(rec)
        self._metadata_indexes.append(MetadataIndex(offset=at, length=len(rec), name=name))

    def add_message(self, channel: int, log_time: int, data: bytes) -> None:
        """One message, as a chunk of its own (for the rare ones: the scene)."""
        raw = np.frombuffer(data, dtype=np.uint8)[None, :]
        self.write_batch(np.array([log_time], dtype=np.int64),
                         [Stream(channel, Encoded(raw.copy(), np.ones_like(raw, dtype=bool)))])

    def write_batch(self, log_times: NDArray[np.int64], streams: Sequence[Stream]) -> int:
        """One chunk: per row, each stream's message (where present), in ``streams`` order.

        ``log_times`` [ns] is the time of each row, non-decreasing (log and publish time).
        Returns the number of messages written.
        """
        n = len(log_times)
        if n == 0:
            return 0
        t = np.asarray(log_times, dtype=np.uint64)
        parts: list[NDArray[np.uint8]] = []
        masks: list[NDArray[np.bool_]] = []
        sizes = np.zeros((n, len(streams)), dtype=np.int64)
        for j, s in enumerate(streams):
            lengths = s.messages.lengths
            head = np.zeros(n, dtype=_HEADER)
            head["op"] = Opcode.MESSAGE
            head["length"] = _MESSAGE_FIXED + lengths
            head["channel"] = s.channel
            head["log_time"] = t
            head["publish_time"] = t
            mask = np.ones((n, _HEADER.itemsize), dtype=bool)
            body = s.messages.mask
            if s.present is not None:
                mask &= s.present[:, None]
                body = body & s.present[:, None]
            parts += [head.view(np.uint8).reshape(n, _HEADER.itemsize), s.messages.data]
            masks += [mask, body]
            sizes[:, j] = mask[:, 0] * (_HEADER.itemsize + lengths)
        records = np.concatenate(parts, axis=1)[np.concatenate(masks, axis=1)].tobytes()
        offsets = (np.cumsum(sizes.ravel()) - sizes.ravel()).reshape(sizes.shape)
        compressed = self._zstd.compress(records)
        start, end = int(t[0]), int(t[-1])
        chunk = self._record(Chunk(message_start_time=start, message_end_time=end,
                                   uncompressed_size=len(records),
                                   uncompressed_crc=zlib.crc32(records), compression="zstd",
                                   data=compressed))
        chunk_at = self._write(chunk)
        index_at = self._pos
        index_offsets: dict[int, int] = {}
        index = bytearray()
        count = 0
        for j, s in enumerate(streams):
            rows = slice(None) if s.present is None else np.flatnonzero(s.present)
            pairs = np.empty((len(t[rows]), 2), dtype="<u8")
            pairs[:, 0] = t[rows]
            pairs[:, 1] = offsets[rows, j]
            m = pairs.shape[0]
            if m == 0:
                continue
            index_offsets[s.channel] = index_at + len(index)
            index += struct.pack("<BQHI", Opcode.MESSAGE_INDEX, 2 + 4 + 16 * m, s.channel,
                                 16 * m)
            index += pairs.tobytes()
            self._counts[s.channel] += m
            count += m
        self._write(bytes(index))
        self._chunk_indexes.append(ChunkIndex(
            message_start_time=start, message_end_time=end, chunk_start_offset=chunk_at,
            chunk_length=len(chunk), message_index_offsets=index_offsets,
            message_index_length=len(index), compression="zstd",
            compressed_size=len(compressed), uncompressed_size=len(records)))
        self._chunks += 1
        self._messages += count
        self._start_time = start if self._start_time is None else min(self._start_time, start)
        self._end_time = max(self._end_time, end)
        return count

    def flush(self) -> None:
        """Hand everything written to the OS (survives the process's death, not the OS's)."""
        self._out.flush()

    # ---- the end -----------------------------------------------------------------------------
    def finish(self) -> None:
        """Data end (with the data section's CRC), the summary, the footer, the magic."""
        self._write(self._record(DataEnd(data_section_crc=self._crc)))
        summary_start = self._pos
        b = RecordBuilder()
        offsets: list[SummaryOffset] = []

        def group(opcode: int, records: Sequence[Schema | Channel | Statistics | ChunkIndex
                                                 | MetadataIndex]) -> None:
            begin = b.count
            for r in records:
                r.write(b)
            offsets.append(SummaryOffset(group_opcode=opcode, group_start=summary_start + begin,
                                         group_length=b.count - begin))

        group(Opcode.SCHEMA, self._schemas)
        group(Opcode.CHANNEL, self._channels)
        group(Opcode.STATISTICS, [Statistics(
            message_count=self._messages, schema_count=len(self._schemas),
            channel_count=len(self._channels), attachment_count=0,
            metadata_count=len(self._metadata_indexes), chunk_count=self._chunks,
            message_start_time=self._start_time or 0, message_end_time=self._end_time,
            channel_message_counts=dict(self._counts))])
        group(Opcode.CHUNK_INDEX, self._chunk_indexes)
        group(Opcode.METADATA_INDEX, self._metadata_indexes)
        offset_start = summary_start + b.count
        for o in offsets:
            o.write(b)
        summary = b.end()
        crc = zlib.crc32(summary)
        crc = zlib.crc32(struct.pack("<BQQQ", Opcode.FOOTER, 8 + 8 + 4, summary_start,
                                     offset_start), crc)
        footer = RecordBuilder()
        Footer(summary_start=summary_start, summary_offset_start=offset_start,
               summary_crc=crc).write(footer)
        self._out.write(summary + footer.end() + MAGIC)
        self._out.flush()
