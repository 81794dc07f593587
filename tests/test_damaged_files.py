"""Damaged files (issue 15, item 3): every damage is one clear line, exit code 2, never a
traceback, a silent restart or a mixed result.

- MCAP recordings: bytes flipped in every region of a 3 s circle recording (the opening magic,
  header, metadata, each chunk, message indexes, ``DataEnd``, every summary record, footer and
  closing magic) give "corrupt MCAP"; a file cut off gives "truncated"; ``--recover`` reads
  up to the damage.
- Tune checkpoints, gains files and scenarios, truncated or with bytes flipped, given to
  ``tune --resume``, ``--gains`` or ``scenario``; a checkpoint of another scenario, controller,
  bounds or code version.
"""

from __future__ import annotations

import struct
from pathlib import Path

import pytest

from twmr_mj import cli, loop, scenario
from twmr_mj.recorders import replay
from twmr_mj.recorders.mcap_sink import McapRecorder

MAGIC = b"\x89MCAP0\r\n"
NAMES = {1: "header", 2: "footer", 3: "schema", 4: "channel", 5: "message", 6: "chunk",
         7: "message index", 8: "chunk index", 9: "attachment", 10: "attachment index",
         11: "statistics", 12: "metadata", 13: "metadata index", 14: "summary offset",
         15: "data end"}


@pytest.fixture(scope="module")
def circle_mcap(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The recording of the issue: 3 s of the circle scenario."""
    path = tmp_path_factory.mktemp("mcap") / "circle.mcap"
    loop.run(scenario.load("circle", ["duration=3"]), recorders=[McapRecorder(path)])
    return path


def layout(data: bytes) -> list[tuple[int, str, int]]:
    """(offset, kind, length) of every record, read independently of the code under test."""
    out = []
    pos = len(MAGIC)
    while pos < len(data) - len(MAGIC):
        opcode, length = struct.unpack_from("<BQ", data, pos)
        out.append((pos, NAMES[opcode], length))
        pos += 9 + length
    assert pos == len(data) - len(MAGIC) and data.endswith(MAGIC)
    return out


def damaged(data: bytes, offset: int, width: int) -> bytes:
    bad = bytearray(data)
    for i in range(offset, min(offset + width, len(bad))):
        bad[i] ^= 0xFF
    return bytes(bad)


def damage_points(data: bytes) -> dict[str, list[int]]:
    """Offsets to damage per region: the start, middle and end of the first record of each
    kind, of every chunk, and of the closing magic."""
    points: dict[str, list[int]] = {"opening magic": [0, 5]}
    seen: set[str] = set()
    for off, kind, length in layout(data):
        if kind == "chunk" or kind not in seen:
            name = kind if kind != "chunk" else f"chunk at {off}"
            points[name] = sorted({off, off + 9 + length // 2, off + 9 + length - 1})
        seen.add(kind)
    points["closing magic"] = [len(data) - 8, len(data) - 1]
    points["issue 15's offsets"] = [2_000, 100_000]
    return points


def test_every_region_of_a_damaged_mcap_is_one_corrupt_line(circle_mcap: Path,
                                                            tmp_path: Path) -> None:
    data = circle_mcap.read_bytes()
    points = damage_points(data)
    kinds = {k.split(" at ")[0] for k in points}
    # the regions of the issue: header, chunks, index, summary (all of its record kinds)
    assert {"header", "metadata", "chunk", "message index", "data end", "schema", "channel",
            "statistics", "chunk index", "metadata index", "summary offset", "footer",
            "opening magic", "closing magic"} <= kinds, kinds
    bad = tmp_path / "bad.mcap"
    tried = 0
    for region, offsets in points.items():
        for off in offsets:
            for width in (1, 64):
                bad.write_bytes(damaged(data, off, width))
                with pytest.raises(replay.RecordingError) as err:
                    replay.open_recording(bad)
                text = str(err.value)
                assert "corrupt MCAP" in text and "\n" not in text, (region, off, width, text)
                tried += 1
    assert tried >= 100
    replay.open_recording(circle_mcap)  # the intact file still reads


@pytest.mark.parametrize("offset", [2_000, 100_000])
def test_cli_replay_of_a_damaged_mcap_exits_2_with_one_line(
        circle_mcap: Path, tmp_path: Path, offset: int,
        capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(damaged(circle_mcap.read_bytes(), offset, 64))
    out = tmp_path / "out.rrd"
    code = cli.main(["replay", str(bad), "--to", str(out)])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2
    assert len(err) == 1 and err[0].startswith("twmr-mj: error: ") and "corrupt MCAP" in err[0]
    assert not out.exists()


def test_recover_reads_a_damaged_mcap_up_to_the_damage(circle_mcap: Path,
                                                        tmp_path: Path) -> None:
    data = circle_mcap.read_bytes()
    chunks = [off for off, kind, _ in layout(data) if kind == "chunk"]
    whole = replay.open_recording(circle_mcap)
    assert whole.mcap is not None
    n = len(whole.mcap.runs[""])
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(damaged(data, chunks[3] + 500, 64))  # the fourth chunk
    with pytest.raises(replay.RecordingError, match="--recover reads the"):
        replay.open_recording(bad)
    rep = replay.open_recording(bad, recover=True)
    assert rep.mcap is not None and rep.mcap.torn
    frames = rep.mcap.runs[""]
    assert 0 < len(frames) < n and frames == whole.mcap.runs[""][: len(frames)]
    assert "recovered up to the damage" in rep.description


def test_a_cut_mcap_is_truncated_and_a_cut_summary_is_corrupt(circle_mcap: Path,
                                                               tmp_path: Path) -> None:
    data = circle_mcap.read_bytes()
    rows = layout(data)
    data_end = next(off for off, kind, _ in rows if kind == "data end")
    cut = tmp_path / "cut.mcap"
    for at in (len(data) // 3, rows[5][0] + 3, data_end):  # a killed run: no DataEnd
        cut.write_bytes(data[:at])
        with pytest.raises(replay.RecordingError, match=r"truncated MCAP.*--recover"):
            replay.open_recording(cut)
    # closed by the writer (a DataEnd), then cut in the summary: damage, not a killed run
    cut.write_bytes(data[: data_end + 20])
    with pytest.raises(replay.RecordingError, match="corrupt MCAP"):
        replay.open_recording(cut)
    assert replay.open_recording(cut, recover=True).mcap is not None
