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
a corrupt file, or a truncated MCAP (the torn file of a killed run) without ``recover``.
"""

from __future__ import annotations

import json
import math
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.records import Channel, Message, Metadata, Schema
from mcap.stream_reader import StreamReader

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
    if not head:
        raise RecordingError(f"{path}: empty file, not a recording")
    raise RecordingError(f"{path}: not an .rrd or .mcap recording (starts with {head[:4]!r})")


def read_mcap(path: Path, *, recover: bool = False) -> McapContents:
    """Read an MCAP fully (indexed if intact; front to back up to the cut if ``recover``).

    Raises:
        RecordingError: corrupt, or truncated without ``recover``.
    """
    torn = False
    try:
        with open(path, "rb") as f:
            summary = make_reader(f).get_summary()
        if summary is None:
            torn = True
    except (McapError, ValueError, OSError, EOFError):
        torn = True
    out = McapContents(torn=torn, messages=0)
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    frame_channels: dict[int, str] = {}
    error: Exception | None = None
    with open(path, "rb") as f:
        try:
            for record in StreamReader(f, validate_crcs=True).records:
                _take(record, schemas, channels, frame_channels, out)
        except (McapError, ValueError, EOFError, KeyError) as exc:
            error = exc
    if error is not None and not torn:
        raise RecordingError(f"{path}: corrupt MCAP ({type(error).__name__}: {error})")
    if torn and not recover:
        what = f"{out.messages} message(s)" if out.messages else "no complete chunk"
        raise RecordingError(f"{path}: truncated MCAP (no footer: the recording was cut off); "
                             f"--recover reads what was written before the cut ({what})")
    if torn and out.messages == 0:
        raise RecordingError(f"{path}: truncated MCAP with no complete chunk: nothing to recover")
    out.ours = bool(out.runs)
    return out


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
            from rerun.chunk import RrdReader

            chunks = list(RrdReader(self.path).stream().to_chunks())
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
                + (" (recovered from a truncated file)" if contents.torn else ""))
        return Replay(p, kind, runs, contents, desc)
    from rerun.chunk import RrdReader

    try:
        with warnings.catch_warnings():  # "no footer/manifest": said below if it matters
            warnings.simplefilter("ignore")
            reader = RrdReader(p)
        if not reader.recordings():
            raise RecordingError(f"{p}: the .rrd holds no recording")
        paths: set[str] = set()
        rows = 0
        for chunk in reader.stream().to_chunks():
            paths.add(chunk.entity_path)
            rows += chunk.num_rows
    except (RuntimeError, ValueError) as exc:
        if isinstance(exc, RecordingError):
            raise
        raise RecordingError(f"{p}: cannot read the .rrd ({_first_line(exc)})") from None
    return Replay(p, kind, _our_runs(paths), None, f"rrd, {rows} rows")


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
