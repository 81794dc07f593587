"""Replay a recording (``.rrd`` or ``.mcap``) into a ``RerunSession``: view, serve, convert.

- An MCAP written by ``McapRecorder`` holds every frame (``twmr_mj.Frame``) and the scenario:
  its frames are fed again through ``RerunRecorder`` at the display rate, so the replay shows
  exactly what a live run shows (robot from the MJCF geoms, paths, ellipse, time series,
  metrics, one column per run of a ``compare``).
- Any other MCAP goes through rerun's own converter (``rerun.chunk.McapReader``: Foxglove
  protobuf schemas become archetypes, other protobuf messages structs).
- An ``.rrd`` is streamed as it is, with the default layout when it is one of ours.

The kind is read from the file's first bytes, not its name (``run.mcap.partial`` works).
Problems a user can fix end in ``RecordingError``, one line: missing file, not a recording,
a corrupt file, or a truncated MCAP or .rrd (the torn file of a killed run) without
``recover``. An .rrd without rerun's footer is torn even where rerun reads it without an error
(cut at a message's end, or inside the next message's header).
An MCAP is checked in full before anything is replayed (``read_mcap``): any damaged byte of
ours is found (chunk CRCs, the data section's and the summary's CRC, the indexes against
the records), so a damaged file is never replayed half right.
"""

from __future__ import annotations

import io
import json
import math
import struct
import tempfile
import warnings
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mcap.data_stream import ReadDataStream
from mcap.exceptions import EndOfFile
from mcap.opcode import Opcode
from mcap.records import (
    Attachment,
    AttachmentIndex,
    Channel,
    Chunk,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    Message,
    MessageIndex,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
    SummaryOffset,
)
from mcap.stream_reader import get_chunk_data_stream

from twmr_mj.recorders import rrd_file
from twmr_mj.recorders.mcap_sink import (
    FRAME_SCHEMA,
    RESULT_METADATA,
    RUN_METADATA,
    decode_frame,
)
from twmr_mj.recorders.rerun_sink import DISPLAY_RATE, RerunSession

MCAP_MAGIC = b"\x89MCAP0\r\n"
RRD_MAGIC = b"RRF"


class RecordingError(ValueError):
    """A recording that cannot be replayed: one line naming the file and why."""


@dataclass
class McapContents:
    """What an MCAP holds, read once (ours: frames per run prefix)."""

    torn: bool
    messages: int
    runs: dict[str, list[tuple[float, ...]]] = field(default_factory=dict)
    scenarios: dict[str, dict[str, Any]] = field(default_factory=dict)
    summaries: dict[str, dict[str, Any]] = field(default_factory=dict)
    ours: bool = False
    damaged: str | None = None
    """With ``recover``: the damage the read stopped at in a finished file (None: a cut)."""


def kind_of(path: Path) -> str:
    """``"rrd"`` or ``"mcap"`` from the first bytes."""
    if not path.exists():
        raise RecordingError(f"{path}: no such file")
    if not path.is_file():
        raise RecordingError(f"{path}: not a file")
    with open(path, "rb") as f:
        head = f.read(8)
    if head.startswith(MCAP_MAGIC):
        return "mcap"
    if head.startswith(RRD_MAGIC):
        return "rrd"
    if len(head) == 8 and _ends_in_mcap_magic(path):
        return "mcap"  # a damaged opening magic: read_mcap says so
    if not head:
        raise RecordingError(f"{path}: empty file, not a recording")
    raise RecordingError(f"{path}: not an .rrd or .mcap recording (starts with {head[:4]!r})")


def _ends_in_mcap_magic(path: Path) -> bool:
    with open(path, "rb") as f:
        f.seek(-len(MCAP_MAGIC), 2)
        return f.read() == MCAP_MAGIC


def read_mcap(path: Path, *, recover: bool = False) -> McapContents:
    """Read an MCAP fully, checking every byte that can be checked.

    One pass front to back frames every record (opcode, length), parses it strictly (a
    record body too short for its fields is damage, not a short read), decompresses and
    checks each chunk (CRC, the uncompressed size, the records inside), checks each message
    index against the chunk before it and the data section's CRC; then the summary: its CRC,
    and its chunk, message-index and metadata offsets and statistics against the records
    actually read. A file whose footer and closing magic are there must pass all of it or is
    *corrupt*; a file that never got a summary (no ``DataEnd``: the torn file of a killed
    run) is *truncated*. ``recover`` reads either up to the first damage or the cut.

    Raises:
        RecordingError: corrupt, or truncated without ``recover`` (one line each).
    """
    scan = _McapScan(path)
    scan.run()
    out = scan.out
    if scan.damage is None:
        out.ours = bool(out.runs)
        return out
    what = f"{out.messages} message(s)" if out.messages else "nothing"
    if not scan.finished:  # never closed: a killed run's torn file
        if not recover:
            raise RecordingError(f"{path}: truncated MCAP (no footer: the recording was cut "
                                 f"off); --recover reads what was written before the cut "
                                 f"({what})")
        if out.messages == 0:
            raise RecordingError(f"{path}: truncated MCAP with no complete chunk: nothing to "
                                 "recover")
    elif not recover or out.messages == 0:
        hint = (f"; --recover reads the {what} before the damage" if out.messages else "")
        raise RecordingError(f"{path}: corrupt MCAP ({scan.damage}){hint}")
    out.torn = True
    out.damaged = scan.damage if scan.finished else None
    out.ours = bool(out.runs)
    return out


_MCAP_RECORDS: dict[int, Any] = {
    Opcode.HEADER: Header, Opcode.FOOTER: Footer, Opcode.SCHEMA: Schema,
    Opcode.CHANNEL: Channel, Opcode.CHUNK: Chunk, Opcode.MESSAGE_INDEX: MessageIndex,
    Opcode.CHUNK_INDEX: ChunkIndex, Opcode.ATTACHMENT: Attachment,
    Opcode.ATTACHMENT_INDEX: AttachmentIndex, Opcode.STATISTICS: Statistics,
    Opcode.METADATA: Metadata, Opcode.METADATA_INDEX: MetadataIndex,
    Opcode.SUMMARY_OFFSET: SummaryOffset, Opcode.DATA_END: DataEnd,
}
_MESSAGE_HEAD = struct.Struct("<HIQQ")
"""A message's channel id, sequence, log time and publish time."""
_MAX_UNCOMPRESSED = 1 << 31
"""A chunk claiming more than 2 GiB uncompressed is damage (ours are 8 MiB at most)."""


class _Damage(Exception):
    """Internal: where and why a file stops being readable."""


class _StrictStream(ReadDataStream):
    """A ``ReadDataStream`` over one record's body where a short read is an error."""

    def read(self, length: int) -> bytes:
        try:
            data = super().read(length)
        except EndOfFile:
            data = b""
        if len(data) != length:
            raise _Damage(f"a field runs past the end of its record ({length} bytes wanted, "
                          f"{len(data)} left)")
        return data


def _parse(opcode: int, body: bytes) -> Any:
    """The record of ``opcode`` from its body (None: an opcode this reader does not know)."""
    if opcode == Opcode.MESSAGE:  # the bulk of a file: unpacked directly
        if len(body) < _MESSAGE_HEAD.size:
            raise _Damage(f"a message of {len(body)} bytes, shorter than its fields")
        channel_id, sequence, log_time, publish_time = _MESSAGE_HEAD.unpack_from(body)
        return Message(channel_id=channel_id, log_time=log_time,
                       data=body[_MESSAGE_HEAD.size:], publish_time=publish_time,
                       sequence=sequence)
    if opcode == Opcode.MESSAGE_INDEX:  # one entry per message
        if len(body) < 6:
            raise _Damage(f"a message index of {len(body)} bytes, shorter than its fields")
        channel_id, n = struct.unpack_from("<HI", body)
        if n % 16 or 6 + n > len(body):
            raise _Damage(f"a message index claiming {n} bytes of entries in {len(body) - 6}")
        return MessageIndex(channel_id=channel_id,
                            records=list(struct.iter_unpack("<QQ", body[6:6 + n])))
    stream = _StrictStream(io.BytesIO(body))
    cls = _MCAP_RECORDS.get(opcode)
    return None if cls is None else cls.read(stream)


def _frames(buf: bytes) -> list[tuple[int, int, bytes]]:
    """(offset, opcode, body) of each record packed in ``buf`` (a chunk's records)."""
    out = []
    pos = 0
    while pos < len(buf):
        if pos + 9 > len(buf):
            raise _Damage(f"a record header runs past the end of the chunk at {pos}")
        opcode, length = struct.unpack_from("<BQ", buf, pos)
        if pos + 9 + length > len(buf):
            raise _Damage(f"a record of {length} bytes runs past the end of the chunk at {pos}")
        out.append((pos, opcode, buf[pos + 9: pos + 9 + length]))
        pos += 9 + length
    return out


class _McapScan:
    """One strict pass over an MCAP: fills ``out`` up to the first damage (``damage``)."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.size = path.stat().st_size
        self.out = McapContents(torn=False, messages=0)
        self.damage: str | None = None
        self.finished = False
        """The writer closed this file: it ends in a footer or the magic, or has a
        ``DataEnd`` (a torn file of a killed run has none of them)."""
        self.schemas: dict[int, Schema] = {}
        self.channels: dict[int, Channel] = {}
        self.frame_channels: dict[int, str] = {}
        self.records: dict[int, tuple[int, int]] = {}
        """offset -> (opcode, length) of every record of the file."""
        self.chunks = 0
        self.last_chunk: dict[int, tuple[int, int]] | None = None
        """message offset in the last chunk -> (channel id, log time)."""
        self.summary: list[Any] = []

    def run(self) -> None:
        with open(self.path, "rb") as f:
            if self.size >= 8 + 37:  # closed if it ends in a footer and the magic
                f.seek(self.size - 37)
                tail = f.read(37)
                self.finished = (tail[-8:] == MCAP_MAGIC
                                 or tail[:9] == struct.pack("<BQ", Opcode.FOOTER, 20))
            f.seek(0)
            if f.read(8) != MCAP_MAGIC:
                self.damage = "the opening magic bytes are damaged"
                return
            try:
                self._scan(f)
            except _Damage as exc:
                self.damage = str(exc)
            except Exception as exc:  # any failure to decode the bytes is damage
                self.damage = _why(exc)

    def _scan(self, f: Any) -> None:
        crc = zlib.crc32(MCAP_MAGIC)
        pos = 8
        footer: Footer | None = None
        data_end_at: int | None = None
        while footer is None:
            head = f.read(9)
            if len(head) < 9:
                raise _Damage(f"the file ends inside a record header at byte {pos}"
                              if head else f"the file ends at byte {pos} without a footer")
            opcode, length = struct.unpack("<BQ", head)
            if pos + 9 + length > self.size:
                raise _Damage(f"a record at byte {pos} claims {length} bytes, past the end of "
                              "the file")
            body = f.read(length)
            where = f"{_opcode_name(opcode)} record at byte {pos}"
            try:
                record = _parse(opcode, body)
            except _Damage as exc:
                raise _Damage(f"{where}: {exc}") from None
            except Exception as exc:  # undecodable fields
                raise _Damage(f"{where}: {_why(exc)}") from None
            self.records[pos] = (opcode, length)
            if data_end_at is None:
                if isinstance(record, DataEnd):
                    data_end_at = pos
                    self.finished = True
                    if record.data_section_crc not in (0, crc):
                        raise _Damage("the data section's CRC does not match (a byte before "
                                      f"byte {pos} is damaged)")
                else:
                    crc = zlib.crc32(head + body, crc)
                    self._data_record(record, where)
            elif isinstance(record, Footer):
                footer = record
                self.finished = True
            else:
                self.summary.append(record)
            pos += 9 + length
        if f.read(9) != MCAP_MAGIC:
            raise _Damage(f"the closing magic bytes after the footer at byte {pos - 29} are "
                          "damaged or followed by other bytes")
        if data_end_at is None:
            raise _Damage("a footer without a DataEnd record before it")
        self._check_summary(f, footer, pos - 29, data_end_at)

    def _data_record(self, record: Any, where: str) -> None:
        if isinstance(record, Chunk):
            self._chunk(record, where)
        elif isinstance(record, MessageIndex):
            self._message_index(record, where)
        elif isinstance(record, (Schema, Channel, Message, Metadata)):
            self._take(record, where)
        elif isinstance(record, (Footer, ChunkIndex, Statistics, SummaryOffset,
                                 MetadataIndex, AttachmentIndex)):
            raise _Damage(f"{where}: a summary record in the data section")

    def _take(self, record: Any, where: str) -> None:
        try:
            _take(record, self.schemas, self.channels, self.frame_channels, self.out)
        except Exception as exc:  # a message or metadata that does not decode
            raise _Damage(f"{where}: {_why(exc)}") from None

    def _chunk(self, chunk: Chunk, where: str) -> None:
        if chunk.uncompressed_size > _MAX_UNCOMPRESSED:
            raise _Damage(f"{where}: claims {chunk.uncompressed_size} bytes uncompressed")
        try:
            data, _ = get_chunk_data_stream(chunk, validate_crc=True)
            buf = data.read(chunk.uncompressed_size) if chunk.uncompressed_size else b""
        except Exception as exc:  # zstd/lz4 errors, CRC mismatch
            raise _Damage(f"{where}: {_why(exc)}") from None
        if len(buf) != chunk.uncompressed_size:
            raise _Damage(f"{where}: {len(buf)} bytes uncompressed, "
                          f"{chunk.uncompressed_size} claimed")
        messages: dict[int, tuple[int, int]] = {}
        for off, opcode, body in _frames(buf):
            try:
                record = _parse(opcode, body)
                if not isinstance(record, (Schema, Channel, Message)):
                    raise _Damage("not a schema, channel or message")
                if isinstance(record, Message):
                    if record.channel_id not in self.channels:
                        raise _Damage(f"a message on unknown channel {record.channel_id}")
                    messages[off] = (record.channel_id, record.log_time)
                _take(record, self.schemas, self.channels, self.frame_channels, self.out)
            except Exception as exc:  # any record that does not decode
                raise _Damage(f"{where}, {_opcode_name(opcode)} at {off} inside it: "
                              f"{_why(exc)}") from None
        self.chunks += 1
        self.last_chunk = messages

    def _message_index(self, index: MessageIndex, where: str) -> None:
        if self.last_chunk is None:
            raise _Damage(f"{where}: a message index with no chunk before it")
        entries = [(t, off) for t, off in index.records]
        indexed = {off for _, off in entries}
        actual = {off for off, (ch, _) in self.last_chunk.items() if ch == index.channel_id}
        if indexed != actual or len(entries) != len(actual) or any(
                self.last_chunk[off][1] != t for t, off in entries):
            raise _Damage(f"{where}: does not match the messages of channel "
                          f"{index.channel_id} in the chunk before it")

    def _check_summary(self, f: Any, footer: Footer, footer_at: int, data_end_at: int) -> None:
        start = footer.summary_start
        if start and not data_end_at < start <= footer_at:
            raise _Damage(f"the footer's summary start {start} is outside the summary section")
        if footer.summary_crc:
            f.seek(start or footer_at)
            covered = f.read(footer_at + 25 - (start or footer_at))
            if zlib.crc32(covered) != footer.summary_crc:
                raise _Damage("the summary's CRC does not match (a byte after the data "
                              f"section, from byte {data_end_at}, is damaged)")
        self._check_offsets(footer)

    def _check_offsets(self, footer: Footer) -> None:
        def record_at(offset: int, opcode: int, length: int | None, what: str) -> None:
            got = self.records.get(offset)
            if got is None or got[0] != opcode or (length is not None and got[1] != length):
                raise _Damage(f"the summary's {what} points at byte {offset}, where there is "
                              f"no such {_opcode_name(opcode)} record")

        chunk_offsets = set()
        for rec in self.summary:
            if isinstance(rec, ChunkIndex):
                record_at(rec.chunk_start_offset, Opcode.CHUNK, rec.chunk_length - 9,
                          "chunk index")
                chunk_offsets.add(rec.chunk_start_offset)
                for off in rec.message_index_offsets.values():
                    record_at(off, Opcode.MESSAGE_INDEX, None, "message index offset")
            elif isinstance(rec, MetadataIndex):
                record_at(rec.offset, Opcode.METADATA, rec.length - 9, "metadata index")
            elif isinstance(rec, SummaryOffset) and rec.group_length:
                record_at(rec.group_start, rec.group_opcode, None, "summary offset")
            elif isinstance(rec, Statistics):
                if (rec.message_count, rec.chunk_count) != (self.out.messages, self.chunks):
                    raise _Damage(f"the statistics ({rec.message_count} messages, "
                                  f"{rec.chunk_count} chunks) do not match the file "
                                  f"({self.out.messages}, {self.chunks})")
        if chunk_offsets and len(chunk_offsets) != self.chunks:
            raise _Damage(f"the summary indexes {len(chunk_offsets)} chunk(s), the file holds "
                          f"{self.chunks}")
        if footer.summary_offset_start:
            record_at(footer.summary_offset_start, Opcode.SUMMARY_OFFSET, None,
                      "footer's summary offset start")


def _why(exc: BaseException) -> str:
    """``Type: first line`` of an exception (the type alone when it says no more)."""
    text = _first_line(exc)
    name = type(exc).__name__
    return name if text == name else f"{name}: {text}"


def _opcode_name(opcode: int) -> str:
    try:
        return Opcode(opcode).name.lower().replace("_", " ")
    except ValueError:
        return f"unknown (opcode {opcode:#04x})"


def _take(record: Any, schemas: dict[int, Schema], channels: dict[int, Channel],
          frame_channels: dict[int, str], out: McapContents) -> None:
    if isinstance(record, Schema):
        schemas[record.id] = record
    elif isinstance(record, Channel):
        channels[record.id] = record
        schema = schemas.get(record.schema_id)
        if schema is not None and schema.name == FRAME_SCHEMA:
            topic = record.topic.strip("/")
            prefix = topic[: -len("frame")].strip("/")
            frame_channels[record.id] = prefix
            out.runs.setdefault(prefix, [])
    elif isinstance(record, Message):
        out.messages += 1
        run = frame_channels.get(record.channel_id)
        if run is not None:
            out.runs[run].append(decode_frame(record.data))
    elif isinstance(record, Metadata):
        meta = dict(record.metadata)
        prefix = meta.get("prefix", "")
        if record.name == RUN_METADATA and "scenario" in meta:
            out.scenarios[prefix] = json.loads(meta["scenario"])
        elif record.name == RESULT_METADATA and "summary" in meta:
            out.summaries[prefix] = json.loads(meta["summary"])


@dataclass
class Replay:
    """A recording opened for replay."""

    path: Path
    kind: str
    runs: tuple[str, ...] | None
    """Run prefixes when the recording is one of ours (the blueprint), else None."""
    mcap: McapContents | None = None
    description: str = ""
    chunks: list[Any] | None = field(default=None, repr=False)
    """An .rrd's chunks, read when it was opened (a torn one: up to its last whole message)."""

    def send(self, session: RerunSession, *, rate: float = DISPLAY_RATE) -> int:
        """Log the recording into ``session``; returns the frames (ours) or chunks sent."""
        if self.kind == "mcap" and self.mcap is not None and self.mcap.ours:
            return _send_ours(self, session, rate)
        if self.kind == "mcap":
            from rerun.chunk import McapReader

            try:
                stream = McapReader(self.path, recover=self.mcap is not None and self.mcap.torn)
                chunks = list(stream.stream().to_chunks())
            except (ValueError, RuntimeError) as exc:
                raise RecordingError(f"{self.path}: {exc}") from None
        else:
            chunks = self.chunks if self.chunks is not None else _read_rrd(self.path)
        session.stream.send_chunks(chunks)
        return len(chunks)


def open_recording(path: str | Path, *, recover: bool = False) -> Replay:
    """Check a recording and find out what it holds (nothing is sent yet).

    Raises:
        RecordingError: see the module docstring.
    """
    p = Path(path).expanduser()
    kind = kind_of(p)
    if kind == "mcap":
        contents = read_mcap(p, recover=recover)
        runs = tuple(contents.runs) if contents.ours else None
        n_frames = sum(len(v) for v in contents.runs.values())
        desc = (f"MCAP, {contents.messages} messages"
                + (f", {n_frames} frames of {len(contents.runs)} run(s)" if contents.ours else "")
                + ((f" (recovered up to the damage: {contents.damaged})" if contents.damaged
                    else " (recovered from a truncated file)") if contents.torn else ""))
        return Replay(p, kind, runs, contents, desc)
    try:
        chunks = _read_rrd(p)
    except (RuntimeError, ValueError) as exc:
        if isinstance(exc, RecordingError):
            raise
        keep, count, size = _whole_prefix(p)
        if keep == size or count == 0:  # nothing cut off: damaged, not torn
            raise RecordingError(f"{p}: cannot read the .rrd ({_first_line(exc)})") from None
        what = f"the .rrd is cut off after {keep} of {size} bytes"
    else:
        if rrd_file.is_finished(p):
            return _rrd_replay(p, chunks, "")
        # rerun reads a file cut at a message's end, or inside the next one's 16-byte header,
        # without an error (as a file without a footer): only the missing footer tells
        keep, count, size = _whole_prefix(p)
        what = (f"the .rrd ends after {keep} of {size} bytes without rerun's footer: cut "
                "off, or written by an older rerun")
    if not recover:
        raise RecordingError(f"{p}: {what} (a killed run's .partial?); --recover reads its "
                             f"{count} whole messages") from None
    with tempfile.TemporaryDirectory(prefix="twmr-mj-recover-") as tmp, p.open("rb") as f:
        cut = Path(tmp) / "whole.rrd"
        cut.write_bytes(f.read(keep))
        chunks = _read_rrd(cut)
    torn = f" (recovered from a cut file: {count} whole messages, {keep} of {size} bytes)"
    return _rrd_replay(p, chunks, torn)


def _whole_prefix(p: Path) -> tuple[int, int, int]:
    """(bytes, messages) of the .rrd's whole-message prefix (``rrd_file.whole_messages``)
    and the file's size in bytes."""
    with p.open("rb") as f:
        keep, count = rrd_file.whole_messages(f)
        return keep, count, f.seek(0, 2)


def _rrd_replay(p: Path, chunks: list[Any], torn: str) -> Replay:
    paths = {c.entity_path for c in chunks}
    rows = sum(c.num_rows for c in chunks)
    return Replay(p, "rrd", _our_runs(paths), None, f"rrd, {rows} rows{torn}", chunks)


def _read_rrd(p: Path) -> list[Any]:
    """Every chunk of an .rrd (raises RecordingError if it holds no recording; rerun's own
    RuntimeError/ValueError for a file it cannot read)."""
    from rerun.chunk import RrdReader

    with warnings.catch_warnings():  # "no footer/manifest" (a cut file): said by the caller
        warnings.simplefilter("ignore")
        reader = RrdReader(p)
        if not reader.recordings():
            raise RecordingError(f"{p}: the .rrd holds no recording")
        return list(reader.stream().to_chunks())


def _our_runs(paths: set[str]) -> tuple[str, ...] | None:
    """Run prefixes from entity paths ``/world/robot`` or ``/<prefix>/world/robot``."""
    runs = []
    for ep in sorted(paths):
        parts = ep.strip("/").split("/")
        if parts[-2:] == ["world", "robot"] and len(parts) <= 3:
            runs.append(parts[0] if len(parts) == 3 else "")
    return tuple(runs) or None


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return text[0] if text else type(exc).__name__


def _send_ours(rep: Replay, session: RerunSession, rate: float) -> int:
    """Feed the recorded frames through ``RerunRecorder`` again (display-rate subsample)."""
    from twmr_mj import scenario as scenario_mod
    from twmr_mj.frames import FRAME_INDEX
    from twmr_mj.plant import Plant

    assert rep.mcap is not None
    plant = Plant()
    sent = 0
    i_t = FRAME_INDEX["t"]
    for prefix, frames in rep.mcap.runs.items():
        data = rep.mcap.scenarios.get(prefix)
        if data is None:
            raise RecordingError(f"{rep.path}: run {prefix or '(single)'} has no "
                                 f"{RUN_METADATA} metadata; replay it with `rerun`")
        try:
            sc = scenario_mod.from_dict(data, where=f"{rep.path} ({RUN_METADATA})")
        except ValueError as exc:
            raise RecordingError(str(exc)) from None
        rec = session.recorder(prefix, rate=rate)
        rec.open(sc, plant)
        step = 1.0 / rate
        next_t = -math.inf
        for frame in frames:
            if frame[i_t] >= next_t - 1e-9:
                rec.write(frame)
                sent += 1
                next_t = frame[i_t] + step
        summary = rep.mcap.summaries.get(prefix)
        rec.finish(summary)
        if summary is None and frames:
            session.log_markdown(rec._e("metrics"),
                                 f"recovered {len(frames)} frames up to t = "
                                 f"{frames[-1][i_t]:.3f} s; the file was cut off before the "
                                 "run ended, so there are no metrics")
    return sent
