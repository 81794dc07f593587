"""MCAP recorder: every control step (1 kHz by default) to an indexed, chunked MCAP file.

The channels, their protobuf schemas (Foxglove's well-known ones and our ``twmr_mj.Frame``)
and the message times are in ``topics``; Foxglove opens every channel, rerun converts the
Foxglove ones. Metadata records ``twmr_mj.run`` (scenario as JSON) at the start and
``twmr_mj.result`` (metrics and counts) at the end.

Writing: frames are kept as rows and written as one chunk (zstd) every ``flush_every`` seconds
of simulation time (0.5 s by default, looked at every ``CHECK_EVERY`` frames) or one second of
wall time, whichever comes first, and the file object is flushed to the OS. The chunk's records
are encoded for all its rows at once (``topics.message_layouts``, ``mcap_batch.Rows``) and
compressed and written on a background thread (``mcap_batch.BatchWriter``), one chunk in flight
at most: a few microseconds per control step for its four or five messages, where ``mcap``'s
per-message writer took ~30 us (``tools/bench_recording.py`` has the measurement and the other
candidates). A process killed mid-run (SIGKILL) therefore loses at most the rows not yet in a
chunk and the chunk in flight: less than one second of simulation. The file is
written as ``<name>.partial`` and renamed onto ``<name>`` at the end (see ``paths``), so the torn
file of a killed run is the ``.partial``; ``mcap``'s ``NonSeekingReader`` reads it up to the cut.
A write that fails (a full disk, a file size limit) stops the run with one
``RecordingWriteError`` naming the file, the error and the time the file holds; the
``.partial`` is cut back to its whole chunks (``mcap_batch``) and stays, readable by
``twmr-mj replay --recover``, and the target is untouched.
Memory stays flat: the writer keeps one chunk index entry per flush (a few dozen bytes) and
nothing else that grows with the run.
"""

from __future__ import annotations

import json
import math
import struct
import time
from pathlib import Path
from typing import IO, TYPE_CHECKING, Any

import numpy as np

from twmr_mj.frames import FRAME_FIELDS
from twmr_mj.recorders.mcap_batch import BatchWriter, Rows, Stream
from twmr_mj.recorders.paths import (
    RecordingWriteError,
    check_output,
    claim,
    commit,
    partial_path,
)
from twmr_mj.recorders.topics import (
    CHANNELS,
    ENCODING,
    FRAME_FIELD_BASE,
    FRAME_SCHEMA,
    PER_FRAME,
    PRESENT,
    decode_frame,
    encode_frames,
    frame_columns,
    frame_id,
    frame_message_class,
    frame_schema_data,
    message_layouts,
    scene_update,
    schemas,
    topic,
)

if TYPE_CHECKING:
    from twmr_mj.loop import RunResult
    from twmr_mj.plant import Plant
    from twmr_mj.scenario import Scenario

__all__ = ["FLUSH_EVERY", "FLUSH_WALL", "FRAME_FIELD_BASE", "FRAME_SCHEMA", "RESULT_METADATA",
           "RUN_METADATA", "McapFile", "McapRecorder", "decode_frame", "encode_frames",
           "frame_id", "frame_message_class", "frame_schema_data", "topic"]

FLUSH_EVERY = 0.5
"""Seconds of simulation time between flushes (a killed run loses less than this plus the
chunk being written)."""
FLUSH_WALL = 1.0
"""Seconds of wall time between flushes at the latest (for runs slower than real time)."""
_NF = len(FRAME_FIELDS)
_ROW = struct.Struct(f"<{_NF}d")
_pack = _ROW.pack_into
START_ROWS = 1024
"""Rows the frame buffer holds at first (0.5 s at 1 kHz fits; it doubles when needed)."""
CHECK_EVERY = 16
"""Frames between looks at the flush clocks (a flush comes at most this many frames late:
16 ms of simulation at 1 kHz)."""
RUN_METADATA = "twmr_mj.run"
RESULT_METADATA = "twmr_mj.result"
LIBRARY = "twmr-mj"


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
        # claimed now (an exclusive lock: paths.claim), so that a second writer of this path
        # is refused before its run starts
        self.flag = flag
        self._file: IO[bytes] | None = claim(self.partial, f"{flag} {path}", buffered=False)
        self._writer: BatchWriter | None = None
        self._schemas: dict[str, int] = {}
        self.closed = False

    def recorder(self, prefix: str = "", rate: float | None = None) -> McapRecorder:
        """A Recorder for one run; its topics and frames carry ``prefix`` (empty: none)."""
        return McapRecorder(self, prefix=prefix, rate=rate)

    @property
    def writer(self) -> BatchWriter:
        if self._writer is None:
            assert self._file is not None, "writer of a closed McapFile"
            w = BatchWriter(self._file)
            w.start(profile="", library=LIBRARY)
            for name, data in schemas().items():
                self._schemas[name] = w.register_schema(name, ENCODING, data)
            self._writer = w
        return self._writer

    def channel(self, name: str, schema: str) -> int:
        return self.writer.register_channel(name, ENCODING, self._schemas[schema])

    @property
    def failed(self) -> bool:
        """A write to the file failed (nothing more is written; see ``write_error``)."""
        return self._writer is not None and self._writer.failed is not None

    def write_error(self, exc: OSError) -> RecordingWriteError:
        """The one-line error for a failed write: the file, why, and what it holds."""
        w = self._writer
        held = (f"the run up to t = {w.good_time / 1e9:.3f} s" if w is not None
                and w.good_time is not None else "no frames yet")
        why = exc.strerror or str(exc)
        return RecordingWriteError(
            f"{self.flag} {self.path}: writing the recording failed ({why}); the run stopped. "
            f"{self.partial.name} keeps {held} (`twmr-mj replay --recover {self.partial}` "
            f"reads it); {self.path.name} is untouched")

    def flush(self) -> None:
        """Write the open chunk and hand everything to the OS (survives SIGKILL, not power)."""
        if self._writer is not None:
            self._writer.flush()

    def close(self, complete: bool = True) -> None:
        """Finish the file (summary, indexes, footer); rename it into place if ``complete``.

        An incomplete recording (the run raised) stays at ``.partial``, finished and readable,
        and the target is left as it was. Idempotent.

        Raises:
            RecordingWriteError: (``complete`` only) a write failed, now or during the run;
                the ``.partial`` holds the whole chunks written before it.
        """
        if self.closed:
            return
        self.closed = True
        assert self._file is not None
        if self._writer is None:  # nothing was recorded: no file, as before the claim
            self.partial.unlink(missing_ok=True)
            self._file.close()
            self._file = None
            return
        w = self._writer
        try:
            w.finish()
            if complete and w.failed is None:  # renamed while the lock is held: no second
                commit(self.partial, self.path)  # writer in between
        finally:
            self._file.close()
            self._file = None
        if complete and w.failed is not None:
            raise self.write_error(w.failed)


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
        self._buf = bytearray(_ROW.size * START_ROWS)
        self._n = 0  # rows in _buf
        self._next_flush = 0.0
        self._wall = 0.0
        self._check_at = 1
        self._ch: dict[str, int] = {}

    # ---- Recorder protocol -------------------------------------------------------------------
    def open(self, scenario: Scenario, plant: Plant) -> None:
        try:
            self._open(scenario, plant)
        except OSError as exc:
            raise self.file.write_error(exc) from None

    def _open(self, scenario: Scenario, plant: Plant) -> None:
        f = self.file
        p = self.prefix
        w = f.writer
        self._ch = {key: f.channel(topic(p, name), schema) for key, name, schema in CHANNELS}
        w.add_metadata(RUN_METADATA, {
            "prefix": p, "scenario": json.dumps(_json_safe(scenario.as_dict())),
            "source": str(scenario.source), "frame_fields": ",".join(FRAME_FIELDS),
            "rate": "" if self.rate is None else repr(self.rate)})
        w.add_message(self._ch["scene"], 0, scene_update(scenario, plant, p).SerializeToString())
        self.messages += 1
        f.flush()  # schemas, channels and the scene are on disk before the first step
        layouts = message_layouts(p)
        self._batch = Rows([Stream(self._ch[k], layouts[k], PRESENT.get(k)) for k in PER_FRAME])
        self._n = 0
        self._next_flush = f.flush_every
        self._wall = time.perf_counter()
        self._check_at = 1

    def write(self, frame: tuple[float, ...]) -> None:
        n = self._n
        if (n + 1) * _ROW.size > len(self._buf):
            self._buf = self._buf + bytes(len(self._buf))  # twice the rows (a new object: an
            # array viewing the old one may still be alive)
        _pack(self._buf, n * _ROW.size, *frame)  # the floats to bytes now: no 44 objects kept
        self._n = n = n + 1
        if n >= self._check_at:  # the clocks every CHECK_EVERY frames, not each one
            if frame[0] >= self._next_flush or time.perf_counter() - self._wall > FLUSH_WALL:
                try:  # the chunk goes to the OS by itself (mcap_batch, in background)
                    self._drain()
                except OSError as exc:
                    raise self.file.write_error(exc) from None
                self._next_flush = frame[0] + self.file.flush_every
                self._wall = time.perf_counter()
                self._check_at = CHECK_EVERY
            else:
                self._check_at = n + CHECK_EVERY

    def close(self, result: RunResult | None) -> None:
        try:
            if self.file._writer is not None and not self.file.closed and not self.file.failed:
                try:
                    self._write_result(result)
                except OSError as exc:
                    if result is not None:  # a run that raised keeps its own error
                        raise self.file.write_error(exc) from None
        finally:
            if self._owns:
                self.file.close(complete=result is not None)

    def _write_result(self, result: RunResult | None) -> None:
        """The frames still buffered, and the result's metadata (a run that ended)."""
        self._drain()
        if result is not None:
            self.file.writer.add_metadata(RESULT_METADATA, {
                "prefix": self.prefix, "frames": str(self.frames),
                "messages": str(self.messages),
                "summary": json.dumps(_json_safe(result.summary()))})
        self.file.flush()

    # ---- writing -----------------------------------------------------------------------------
    def _drain(self) -> None:
        n = self._n
        if not n:
            return
        self._n = 0
        a = np.frombuffer(self._buf, dtype="<f8", count=n * _NF).reshape(n, _NF)
        # (frame_columns copies what the encoding reads: _buf is free again when this returns)
        self.messages += self.file.writer.write_batch(self._batch, frame_columns(a), n)
        self.frames += n
