"""A disk that fills during ``--record`` / ``--save`` (issue 15, item 3): one clear line, exit
code 1, the target untouched, and the ``.partial`` readable (whole chunks / whole messages).

Three ways to fill it: a stream with a byte budget (the MCAP writer's cut-back, in process); a
child with a file size limit (``RLIMIT_FSIZE``: Python ignores SIGXFSZ, so writes fail with
EFBIG), which runs anywhere; and a small tmpfs (ENOSPC, the real thing), where the machine lets
the test mount one (root with CAP_SYS_ADMIN; skipped otherwise).
"""

from __future__ import annotations

import errno
import io
import os
import re
import resource
import struct
import subprocess
import sys
import warnings
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from mcap.exceptions import EndOfFile
from mcap.reader import NonSeekingReader, make_reader

from twmr_mj.recorders import rrd_file
from twmr_mj.recorders.mcap_batch import BatchWriter

TWMR = [sys.executable, "-m", "twmr_mj.cli"]


# ---- the MCAP writer's cut-back, in memory ------------------------------------------------


class Budget(io.BytesIO):
    """A file that holds at most ``limit`` bytes: a write across the limit writes what fits
    (a short write, as a disk that just filled gives), the next one fails with ENOSPC."""

    def __init__(self, limit: int) -> None:
        super().__init__()
        self.limit = limit

    def write(self, data: bytes) -> int:  # type: ignore[override]
        room = self.limit - self.tell()
        if room <= 0:
            raise OSError(errno.ENOSPC, "No space left on device")
        return super().write(bytes(memoryview(data)[:room]))


def _write(out: io.BytesIO, n_chunks: int, payload: int = 4000, background: bool = False
           ) -> tuple[BatchWriter, int, OSError | None, bool]:
    """A writer with one schema and channel, ``n_chunks`` single-message chunks of ``payload``
    random bytes (times 1..n ms); returns (writer, chunks accepted before an error, the
    error, finish's result)."""
    w = BatchWriter(out, background=background)
    w.start(library="test")
    ch = w.register_channel("/x", "raw", w.register_schema("s", "raw", b""))
    rng = np.random.default_rng(5)
    done, err = 0, None
    try:
        for k in range(1, n_chunks + 1):
            w.add_message(ch, k * 1_000_000, rng.bytes(payload))
            done = k
    except OSError as exc:
        err = exc
    return w, done, err, w.finish()


def _times(data: bytes, seeking: bool) -> list[int]:
    """Message times, read with the indexed reader, or a non-seeking one up to the cut (as
    ``replay --recover`` does)."""
    f = io.BytesIO(data)
    if seeking:
        return [m.log_time for _, _, m in make_reader(f).iter_messages()]
    out: list[int] = []
    try:
        for _, _, m in NonSeekingReader(f).iter_messages(log_time_order=False):
            out.append(m.log_time)
    except EndOfFile:  # the cut: every record before it was whole
        pass
    return out


def test_unlimited_file_is_the_reference() -> None:
    out = io.BytesIO()
    w, done, err, finished = _write(out, 10)
    assert (done, err, finished, w.failed) == (10, None, True, None)
    assert _times(out.getvalue(), seeking=True) == [k * 1_000_000 for k in range(1, 11)]


@pytest.mark.parametrize("background", [False, True], ids=["inline", "background"])
def test_a_full_disk_mid_chunk_leaves_a_finished_file_of_the_whole_chunks(
        background: bool) -> None:
    ref = io.BytesIO()
    _write(ref, 10)
    size = len(ref.getvalue())
    # room for about 6.5 chunks and the summary after the cut (the summary of 6 chunks is
    # smaller than the half chunk cut off)
    out = Budget(size * 65 // 100)
    w, done, err, finished = _write(out, 10, background=background)
    assert err is not None and err.errno == errno.ENOSPC and done < 10
    assert isinstance(w.failed, OSError) and w.failed.errno == errno.ENOSPC
    assert finished  # the summary fitted behind the whole chunks
    times = _times(out.getvalue(), seeking=True)
    assert times == [k * 1_000_000 for k in range(1, len(times) + 1)] and 5 <= len(times) < 10
    assert len(times) <= done  # accepted, then lost with the failure: at most the one in flight
    assert w.good_time == times[-1]
    summary = make_reader(io.BytesIO(out.getvalue())).get_summary()
    assert summary is not None and summary.statistics is not None
    assert summary.statistics.message_count == len(times)  # the failed chunk is not counted
    assert len(summary.chunk_indexes) == summary.statistics.chunk_count == len(times)
    assert summary.statistics.message_end_time == times[-1]


def test_no_room_for_the_summary_leaves_the_whole_chunks_for_a_non_seeking_reader() -> None:
    ref = io.BytesIO()
    rw = _write(ref, 10)[0]
    six = rw._chunk_indexes[5]
    end6 = six.chunk_start_offset + six.chunk_length + six.message_index_length
    out = Budget(end6 + 60)  # 6 whole chunks, 60 bytes of the 7th: no room for a summary
    w, _, err, finished = _write(out, 10)
    assert err is not None and not finished
    data = out.getvalue()
    assert len(data) == w.good  # cut back to the end of the last whole chunk
    times = _times(data, seeking=False)
    assert times == [k * 1_000_000 for k in range(1, 7)]
    assert w.good_time == times[-1]


def test_after_a_failed_write_nothing_more_is_written() -> None:
    out = Budget(6000)  # the header and one 4000-byte chunk; the second one fails
    w = BatchWriter(out, background=False)
    w.start(library="test")
    ch = w.register_channel("/x", "raw", w.register_schema("s", "raw", b""))
    rng = np.random.default_rng(1)  # incompressible
    w.add_message(ch, 1, rng.bytes(4000))
    with pytest.raises(OSError):
        w.add_message(ch, 2, rng.bytes(4000))
    before = out.getvalue()
    out.limit = 10**9  # room again: still nothing goes out until finish cuts back
    with pytest.raises(OSError):
        w.add_message(ch, 3, bytes(10))
    with pytest.raises(OSError):
        w.add_metadata("m", {"a": "b"})
    assert out.getvalue() == before
    assert w.finish()  # cut back to the first chunk, then the summary behind it
    assert _times(out.getvalue(), seeking=True) == [1]


# ---- the CLI in a child with a file size limit -----------------------------------------------


def _limited(limit: int) -> object:
    def set_limit() -> None:
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, resource.RLIM_INFINITY))
    return set_limit


def _run(args: list[str], cwd: Path, limit: int) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "MPLBACKEND": "Agg"}
    return subprocess.run([*TWMR, *args], cwd=cwd, capture_output=True, text=True, env=env,
                          preexec_fn=_limited(limit), timeout=300)  # type: ignore[arg-type]


def _error_line(proc: subprocess.CompletedProcess[str]) -> str:
    assert proc.returncode == 1, proc.stderr
    assert "Traceback" not in proc.stderr, proc.stderr
    ours = [ln for ln in proc.stderr.splitlines() if ln.startswith("twmr-mj: error:")]
    assert len(ours) == 1, proc.stderr
    return ours[0]


def _frames_until(part: Path) -> float:
    """The last frame time [s] an .mcap.partial holds, read as ``replay --recover`` does."""
    from twmr_mj.recorders.replay import read_mcap

    contents = read_mcap(part, recover=True)
    (frames,) = contents.runs.values()
    return float(frames[-1][0])


def test_record_into_a_file_size_limit(tmp_path: Path) -> None:
    proc = _run(["scenario", "circle", "--duration", "10", "--record", "run.mcap"],
                tmp_path, 1_000_000)
    line = _error_line(proc)
    assert "--record" in line and "run.mcap" in line and "File too large" in line
    assert not (tmp_path / "run.mcap").exists()
    part = tmp_path / "run.mcap.partial"
    assert part.stat().st_size <= 1_000_000
    held = float(re.search(r"up to t = ([0-9.]+) s", line).group(1))  # type: ignore[union-attr]
    assert 0.4 < held < 10.0
    assert _frames_until(part) == pytest.approx(held, abs=1.5e-3)  # what the line says


def test_save_into_a_file_size_limit(tmp_path: Path) -> None:
    proc = _run(["scenario", "circle", "--duration", "10", "--save", "run.rrd"],
                tmp_path, 300_000)
    line = _error_line(proc)
    assert "--save" in line and "run.rrd" in line and "file size limit" in line
    assert not (tmp_path / "run.rrd").exists()
    part = tmp_path / "run.rrd.partial"
    kept = int(re.search(r"keeps its first (\d+) messages", line).group(1))  # type: ignore[union-attr]
    with part.open("rb") as f:
        assert rrd_file.whole_messages(f) == (part.stat().st_size, kept)
    assert not rrd_file.is_finished(part)
    assert _rrd_rows(part) > 0  # rerun reads it
    # the command the line names reads it; replay without --recover calls it cut off
    assert "`twmr-mj replay --recover " in line
    from twmr_mj.recorders import replay

    with pytest.raises(replay.RecordingError, match="--recover"):
        replay.open_recording(part)
    assert replay.open_recording(part, recover=True).chunks


def test_a_recording_that_fits_is_unchanged(tmp_path: Path) -> None:
    proc = _run(["scenario", "circle", "--duration", "1", "--save", "run.rrd", "--record",
                 "run.mcap"], tmp_path, 50_000_000)
    assert proc.returncode == 0, proc.stderr
    assert rrd_file.is_finished(tmp_path / "run.rrd")
    assert _frames_until(tmp_path / "run.mcap") == pytest.approx(1.0, abs=1.5e-3)


def test_a_figure_into_a_file_size_limit(tmp_path: Path) -> None:
    proc = _run(["scenario", "circle", "--duration", "1", "--plot", "figs"], tmp_path, 20_000)
    line = _error_line(proc)
    assert "File too large" in line and "figs" in line
    left = [p.name for p in (tmp_path / "figs").iterdir()] if (tmp_path / "figs").exists() else []
    assert not [n for n in left if n.startswith(".")], left  # no temporary file left behind


def _rrd_rows(path: Path) -> int:
    from rerun.chunk import RrdReader

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return sum(c.num_rows for c in RrdReader(path).stream().to_chunks())


# ---- .rrd: finished, torn, cut back -----------------------------------------------------------


def test_rrd_layout_and_cut_back(tmp_path: Path) -> None:
    full = tmp_path / "full.rrd"
    proc = _run(["scenario", "circle", "--duration", "2", "--save", str(full)], tmp_path,
                50_000_000)
    assert proc.returncode == 0, proc.stderr
    data = full.read_bytes()
    assert rrd_file.is_finished(full)
    with full.open("rb") as f:
        keep, count = rrd_file.whole_messages(f)
    # the layout rrd_file assumes: header, messages, an end message (kind 0), a 32-byte trailer
    assert data[:4] == rrd_file.STREAM_MAGIC and keep == len(data) - 32 and count > 10
    kinds, pos = [], 12
    while pos < keep:
        kind, length = struct.unpack_from("<QQ", data, pos)
        kinds.append(kind)
        pos += 16 + length
    assert kinds[-1] == 0 and 0 not in kinds[:-1] and pos == keep
    rows = _rrd_rows(full)
    for cut in (len(data) // 3, len(data) - 20, len(data) - 1):
        torn = tmp_path / f"torn{cut}.rrd"
        torn.write_bytes(data[:cut])
        assert not rrd_file.is_finished(torn)
        kept = rrd_file.cut_to_whole_messages(torn)
        assert 0 < kept <= count
        assert 0 < _rrd_rows(torn) <= rows
    empty = tmp_path / "empty.rrd"
    empty.write_bytes(b"RRF")
    assert rrd_file.cut_to_whole_messages(empty) == 0 and empty.read_bytes() == b""


def test_replay_recover_reads_a_torn_rrd(tmp_path: Path) -> None:
    full = tmp_path / "full.rrd"
    assert _run(["scenario", "circle", "--duration", "2", "--save", str(full)], tmp_path,
                50_000_000).returncode == 0
    torn = tmp_path / "torn.rrd"
    torn.write_bytes(full.read_bytes()[:full.stat().st_size // 2])
    plain = _run(["replay", str(torn), "--to", str(tmp_path / "a.rrd")], tmp_path, 50_000_000)
    assert plain.returncode == 2 and "--recover" in plain.stderr and "Traceback" not in plain.stderr
    rec = _run(["replay", str(torn), "--recover", "--to", str(tmp_path / "b.rrd")], tmp_path,
               50_000_000)
    assert rec.returncode == 0, rec.stderr
    assert "recovered from a cut file" in rec.stderr
    assert 0 < _rrd_rows(tmp_path / "b.rrd") < _rrd_rows(full)


def test_an_rrd_cut_where_rerun_reads_it_whole_is_still_torn(tmp_path: Path) -> None:
    """rerun reads a file cut at a message's end, or less than a 16-byte message header past
    it, without an error (as a file without a footer): replay must still call it cut off and
    want --recover, never replay it as the whole recording (a torn test file landed there in
    about 1 of 100 cuts at half the size). Every such cut of one message boundary, and a
    finished file's neighbours: the last byte of its trailer gone, the whole file."""
    from twmr_mj.recorders import replay

    full = tmp_path / "full.rrd"
    assert _run(["scenario", "circle", "--duration", "1", "--save", str(full)], tmp_path,
                50_000_000).returncode == 0
    data = full.read_bytes()
    keep, count = rrd_file.whole_messages(io.BytesIO(data[: len(data) // 2]))
    assert 0 < keep < len(data) // 2 and count > 2
    cut = tmp_path / "cut.rrd"
    for n in [*range(keep, keep + 16), len(data) - 1]:
        cut.write_bytes(data[:n])
        with pytest.raises(replay.RecordingError, match=r"--recover reads its \d+ whole") as e:
            replay.open_recording(cut)
        assert "\n" not in str(e.value) and f"of {n} bytes" in str(e.value), n
        rep = replay.open_recording(cut, recover=True)
        assert "recovered from a cut file" in rep.description and rep.chunks, n
        assert 0 < sum(c.num_rows for c in rep.chunks) <= _rrd_rows(full)
    whole = replay.open_recording(full)
    assert whole.description == f"rrd, {_rrd_rows(full)} rows"


# ---- a real full disk (tmpfs), where the machine allows a mount -------------------------------


@pytest.fixture
def small_disk(tmp_path: Path) -> Iterator[Path]:
    mnt = tmp_path / "disk"
    mnt.mkdir()
    try:
        made = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=1m", "tmpfs", str(mnt)],
                              capture_output=True, timeout=10)
    except (OSError, subprocess.TimeoutExpired):
        pytest.skip("cannot run mount here")
    if made.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here ({made.stderr.decode().strip()[:80]})")
    try:
        yield mnt
    finally:
        subprocess.run(["umount", "-l", str(mnt)], capture_output=True, timeout=10)


def test_record_and_save_onto_a_full_disk(small_disk: Path) -> None:
    proc = _run(["scenario", "circle", "--duration", "20", "--record", "run.mcap"], small_disk,
                resource.RLIM_INFINITY)
    line = _error_line(proc)
    assert "No space left on device" in line
    part = small_disk / "run.mcap.partial"
    assert not (small_disk / "run.mcap").exists() and _frames_until(part) > 0.4
    part.unlink()
    proc = _run(["scenario", "circle", "--duration", "90", "--save", "run.rrd"], small_disk,
                resource.RLIM_INFINITY)
    line = _error_line(proc)
    assert "the disk is full" in line
    assert not (small_disk / "run.rrd").exists()
    assert _rrd_rows(small_disk / "run.rrd.partial") > 0


# ---- closing a session whose file sink has died ------------------------------------------------


class _Stream:
    """A recording stream whose flush times out after its timeout (as rerun's does when its
    file sink has died) or fails at once (``fail_at_once``: a viewer that went away)."""

    def __init__(self, fail_at_once: bool = False) -> None:
        self.calls, self.fail_at_once = 0, fail_at_once

    def flush(self, *, timeout_sec: float) -> None:
        import time

        self.calls += 1
        if not self.fail_at_once:
            time.sleep(timeout_sec)
        raise RuntimeError("flush timed out" if not self.fail_at_once else "disconnected")


@pytest.mark.parametrize(("stopped", "fail_at_once", "calls"), [
    (True, False, (1, 1)),    # the file can take no more: one slice, not the whole wait
    (False, False, (2, 6)),   # a slow file: slices until the wait is over (1.0 s / 0.2 s)
    (False, True, (1, 1)),    # not a timeout: given up at once, as before
])
def test_close_does_not_wait_out_a_flush_into_a_full_file(
        stopped: bool, fail_at_once: bool, calls: tuple[int, int], tmp_path: Path,
        monkeypatch: pytest.MonkeyPatch) -> None:
    """``RerunSession._flush``: 2 of 8 `--save` runs into a file size limit, side by side, sat
    out rerun's whole 60 s flush before their error line; the wait now ends when the file can
    take no more (``write_stopped_by``)."""
    from twmr_mj.recorders import rerun_sink

    monkeypatch.setattr(rerun_sink, "write_stopped_by",
                        lambda p: "the disk is full" if stopped else None)
    session = object.__new__(rerun_sink.RerunSession)
    session.stream = _Stream(fail_at_once)  # type: ignore[assignment]
    session.partial = tmp_path / "run.rrd.partial"
    session._flush(total=1.0, step=0.2)
    assert calls[0] <= session.stream.calls <= calls[1]  # type: ignore[attr-defined]
