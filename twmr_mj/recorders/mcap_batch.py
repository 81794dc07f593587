"""An MCAP writer that takes its messages a batch (one chunk) at a time, built with numpy.

``mcap``'s own ``Writer`` builds every message record in Python (~6 us a message: four or five
messages a control step cost more than the physics). Here a batch of rows becomes one chunk in
a few dozen numpy operations: each row's Message records, messages included, are one
``protobuf_columns.Layout`` (``Rows``), encoded for all rows at once; their lengths give the
offsets of the message indexes by a cumulative sum; zstd compresses the chunk. Everything
else (header, schemas, channels, metadata, the summary with its indexes and statistics, the
footer) is written with ``mcap``'s record classes, so the file is what ``mcap``'s writer
writes: chunked, indexed, every CRC set (chunk, data section, summary).

Schemas and channels go in the data section before any chunk (MCAP allows either place), so a
chunk holds messages only and every flush is self-contained: a reader that stops at a torn
chunk has every earlier chunk whole.

A write that fails (a full disk, a file size limit: any ``OSError``) leaves the file usable:
the writer remembers the end of the last record group written whole (``good``: the header and
schemas, a metadata record, a chunk with its message indexes), writes nothing more to the data
section, and ``finish`` cuts the file back to that point (``os.ftruncate``) and tries to write
the summary behind it. Either that fits and the file is a finished MCAP of the chunks before
the failure, or it is cut back again and the file is those chunks without a summary, which a
non-seeking reader (``twmr-mj replay --recover``) reads whole. The statistics and indexes count
only what was written whole.

Record layouts (the MCAP specification): Message, opcode 0x05: channel_id u16, sequence u32,
log_time u64, publish_time u64, data; Chunk 0x06; Message Index 0x07: channel_id u16, then
(log_time u64, offset u64) pairs behind a u32 byte length. A Message record is itself a
``Layout`` (``message_record``) around the message's, so a row of records is encoded in one go.
"""

from __future__ import annotations

import struct
import zlib
from collections import defaultdict
from collections.abc import Mapping, Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from typing import IO, Any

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

from twmr_mj.recorders.protobuf_columns import Encoded, Layout

MAGIC = b"\x89MCAP0\r\n"
ZSTD_LEVEL = -1
"""zstd level of the chunks. On a 0.5 s chunk of a 1 kHz run (410 kB) measured here: level 3
(zstd's default) 3.8 us of CPU per control step, ratio 2.09; level 1 2.3 us, 2.02; level -1
1.7 us, 1.96; lz4 1.0 us, 1.64. Level -1 keeps the file within 7 % of level 3's at less than
half the CPU (``tools/bench_recording.py`` measures the writer at level 3 beside it)."""

_MESSAGE_FIXED = 2 + 4 + 8 + 8
"""A Message record's bytes before its data: channel u16, sequence u32, log and publish time."""
LOG_TIME = "log_time"
"""The column of a batch's log (and publish) times [ns]."""


def message_record(channel: int, message: Layout) -> Layout:
    """An MCAP Message record (opcode, u64 length, channel, sequence 0, log and publish time
    from column ``log_time``) around a message of layout ``message``."""
    body = (Layout().const(struct.pack("<HI", channel, 0)).u64(LOG_TIME).u64(LOG_TIME)
            .inline(message))
    return Layout().const(bytes([Opcode.MESSAGE])).sized(body, width=8)


@dataclass(frozen=True)
class Stream:
    """One channel of a batch: its id, its messages' layout, and the column telling the rows
    it has a message on (None: every row)."""

    channel: int
    message: Layout
    present: str | None = None


class Rows:
    """The Message records of one row of a batch, for every stream in order (compiled once).

    Args:
        streams: the channels of a row, in the order their records are written.
    """

    def __init__(self, streams: Sequence[Stream]) -> None:
        self.streams = tuple(streams)
        self.records = [message_record(s.channel, s.message) for s in self.streams]
        self.layout = Layout()
        for s, rec in zip(self.streams, self.records, strict=True):
            self.layout.inline(rec) if s.present is None else self.layout.optional(rec,
                                                                                    s.present)


class BatchWriter:
    """Writes an MCAP file whose messages come a chunk at a time (see the module docstring).

    A chunk's records are encoded on the caller's thread; compressing, checksumming, writing
    and flushing it to the OS happen on one background thread (zstd, zlib and file writes
    release the GIL, so on a second core they cost the simulation nothing), one chunk at a
    time: ``write_batch`` first waits for the chunk before, so at most one chunk (one flush
    interval) is ever in flight. Every other call waits for it too and then writes in order.

    Args:
        stream: a binary file open for writing, seekable (not closed here); unbuffered
            (``buffering=0``) or in memory, so that after a failed write no bytes wait in a
            buffer (``finish`` cuts the file back; see the module docstring).
        level: zstd compression level of the chunks.
        background: compress and write chunks on a background thread (False: in the call).
    """

    def __init__(self, stream: IO[bytes], *, level: int = ZSTD_LEVEL,
                 background: bool = True) -> None:
        self._out = stream
        self._zstd = zstandard.ZstdCompressor(level=level)
        self._pool = (ThreadPoolExecutor(max_workers=1, thread_name_prefix="twmr-mj mcap")
                      if background else None)
        self._pending: Future[None] | None = None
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
        self.failed: OSError | None = None
        """The first write error (None: every write went through)."""
        self.good = 0
        """Bytes of the file that are whole records (the end of the last record group)."""
        self.good_time: int | None = None
        """Log time [ns] of the last message in the file's whole chunks (None: none yet)."""
        self._good_crc = 0
        self._stopped = False  # a write failed: nothing more goes out until finish cuts back

    # ---- low level -------------------------------------------------------------------------
    def _wait(self) -> None:
        """Until the chunk in flight is on its way to the OS (re-raises its error)."""
        if self._pending is not None:
            pending, self._pending = self._pending, None
            pending.result()

    def _write(self, data: bytes) -> int:
        """Append to the data section; returns the offset written at.

        Raises:
            OSError: this write failed, or an earlier one did (nothing more is written then).
        """
        if self._stopped:
            assert self.failed is not None
            raise self.failed
        at = self._pos
        view = memoryview(data)
        try:
            while view:  # an unbuffered file may take part of it (a disk that just filled)
                n = self._out.write(view)
                view = view[n if n is not None else len(view):]
        except OSError as exc:
            self._fail(exc)
            raise
        self._crc = zlib.crc32(data, self._crc)
        self._pos += len(data)
        return at

    def _fail(self, exc: OSError) -> None:
        self.failed = self.failed or exc
        self._stopped = True

    def _whole(self) -> None:
        """What is written so far is whole records: the point ``finish`` cuts back to."""
        self.good, self._good_crc = self._pos, self._crc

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
        self._wait()
        self._write(MAGIC)
        self._write(self._record(Header(profile=profile, library=library)))
        self._whole()

    def register_schema(self, name: str, encoding: str, data: bytes) -> int:
        """A schema record; returns its id (1, 2, ...)."""
        self._wait()
        schema = Schema(id=len(self._schemas) + 1, name=name, encoding=encoding, data=data)
        self._write(self._record(schema))
        self._schemas.append(schema)
        self._whole()
        return schema.id

    def register_channel(self, topic: str, message_encoding: str, schema_id: int) -> int:
        """A channel record; returns its id (1, 2, ...)."""
        self._wait()
        channel = Channel(id=len(self._channels) + 1, topic=topic,
                          message_encoding=message_encoding, schema_id=schema_id, metadata={})
        self._write(self._record(channel))
        self._channels.append(channel)
        self._whole()
        return channel.id

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        """A metadata record (indexed in the summary)."""
        self._wait()
        rec = self._record(Metadata(name=name, metadata=data))
        at = self._write(rec)
        self._metadata_indexes.append(MetadataIndex(offset=at, length=len(rec), name=name))
        self._whole()

    def add_message(self, channel: int, log_time: int, data: bytes) -> None:
        """One message, as a chunk of its own (for the rare ones: the scene)."""
        self._chunk(struct.pack("<BQHIQQ", Opcode.MESSAGE, _MESSAGE_FIXED + len(data), channel,
                                0, log_time, log_time) + data,
                    {channel: np.array([[log_time, 0]], dtype="<u8")}, log_time, log_time)

    def write_batch(self, rows: Rows, columns: Mapping[str, NDArray[Any]], n: int) -> int:
        """One chunk of ``n`` rows: per row, each stream's message (where present).

        ``columns`` holds every column the streams' layouts name and ``log_time`` [ns], the
        time of each row (non-decreasing; the log and publish time). Returns the number of
        messages written.
        """
        if n == 0:
            return 0
        enc = rows.layout.encode(columns, n)
        t = np.asarray(columns[LOG_TIME], dtype=np.int64)
        sizes = np.empty((n, len(rows.streams)), dtype=np.int64)
        for j, (s, rec) in enumerate(zip(rows.streams, rows.records, strict=True)):
            sizes[:, j] = rec.length(enc.varint_lengths)
            if s.present is not None:
                sizes[:, j] *= np.asarray(columns[s.present], dtype=bool)
        flat = sizes.ravel()
        offsets = (np.cumsum(flat) - flat).reshape(sizes.shape)
        indexes: dict[int, NDArray[np.uint64]] = {}
        for j, s in enumerate(rows.streams):
            keep = slice(None) if s.present is None else np.asarray(columns[s.present],
                                                                    dtype=bool)
            pairs = np.column_stack([t[keep], offsets[keep, j]]).astype("<u8")
            if len(pairs):
                indexes[s.channel] = pairs
        return self._chunk(enc, indexes, int(t[0]), int(t[-1]))

    def _chunk(self, records: bytes | Encoded, indexes: Mapping[int, NDArray[np.uint64]],
               start: int, end: int) -> int:
        """A Chunk record of ``records`` (bytes, or rows still padded: packed in the
        background, where numpy's boolean indexing runs without the GIL) and its Message
        Index records ((log time, offset) pairs per channel), written and flushed to the OS in
        the background; returns the number of messages."""
        count = sum(pairs.shape[0] for pairs in indexes.values())
        self._wait()
        if self._pool is None:
            self._write_chunk(records, indexes, start, end)
        else:
            self._pending = self._pool.submit(self._write_chunk, records, indexes, start, end)
        return count

    def _write_chunk(self, rows: bytes | Encoded, indexes: Mapping[int, NDArray[np.uint64]],
                     start: int, end: int) -> None:
        records = rows if isinstance(rows, bytes) else rows.packed()
        compressed = self._zstd.compress(records)
        chunk = self._record(Chunk(message_start_time=start, message_end_time=end,
                                   uncompressed_size=len(records),
                                   uncompressed_crc=zlib.crc32(records), compression="zstd",
                                   data=compressed))
        chunk_at = self._write(chunk)
        index_at = self._pos
        index_offsets: dict[int, int] = {}
        index = bytearray()
        for channel, pairs in indexes.items():
            m = pairs.shape[0]
            index_offsets[channel] = index_at + len(index)
            index += struct.pack("<BQHI", Opcode.MESSAGE_INDEX, 2 + 4 + 16 * m, channel, 16 * m)
            index += pairs.tobytes()
        self._write(bytes(index))
        self._flush_out()
        # counted once written whole (a chunk that failed is in no index or statistic)
        for channel, pairs in indexes.items():
            self._counts[channel] += pairs.shape[0]
            self._messages += pairs.shape[0]
        self._chunks += 1
        self._start_time = start if self._start_time is None else min(self._start_time, start)
        self._end_time = max(self._end_time, end)
        self._whole()
        self.good_time = end
        self._chunk_indexes.append(ChunkIndex(
            message_start_time=start, message_end_time=end, chunk_start_offset=chunk_at,
            chunk_length=len(chunk), message_index_offsets=index_offsets,
            message_index_length=len(index), compression="zstd",
            compressed_size=len(compressed), uncompressed_size=len(records)))

    def flush(self) -> None:
        """Hand everything written to the OS (survives the process's death, not the OS's);
        a chunk is flushed by itself once written."""
        self._wait()
        self._flush_out()

    def _flush_out(self) -> None:
        if self._stopped:
            assert self.failed is not None
            raise self.failed
        try:
            self._out.flush()
        except OSError as exc:
            self._fail(exc)
            raise

    # ---- the end -----------------------------------------------------------------------------
    def finish(self) -> bool:
        """Data end (with the data section's CRC), the summary, the footer, the magic; the
        background thread ends.

        After a failed write (``failed``), the file is first cut back to its whole records
        (``good``); if the summary does not fit either, it is cut back again (see the module
        docstring). Never raises for a write error: ``failed`` holds it.

        Returns:
            True if the file is a finished MCAP (summary and footer written), False if it ends
            after its last whole chunk (readable by a non-seeking reader).
        """
        try:
            self._wait()
        except OSError:
            pass  # kept in self.failed
        finally:
            if self._pool is not None:
                self._pool.shutdown(wait=True)
        if self._stopped:
            self._cut_back()
        try:
            self._finish_summary()
        except OSError:  # kept in self.failed
            self._cut_back()
            return False
        return True

    def _cut_back(self) -> None:
        """The file cut to its whole records; the next write goes at ``good``."""
        self._out.truncate(self.good)
        self._out.seek(self.good)
        self._pos, self._crc = self.good, self._good_crc
        self._stopped = False  # the summary may be written behind it

    def _finish_summary(self) -> None:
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
        self._write(summary + footer.end() + MAGIC)
        self._flush_out()
