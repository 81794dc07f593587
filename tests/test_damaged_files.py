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

import concurrent.futures as cf
import json
import struct
from pathlib import Path
from typing import Any

import pytest

from twmr_mj import cli, loop, scenario
from twmr_mj.recorders import replay
from twmr_mj.recorders.mcap_sink import McapRecorder
from twmr_mj.tuning import batch, gains, tune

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


# ---- tune checkpoints and gains files --------------------------------------------------------
def _scenario(name: str = "circle", controller: str = "bfsmc") -> dict[str, Any]:
    return scenario.load(name, [f'controller="{controller}"', "duration=0.3"]).as_dict()


def _config(sc: dict[str, Any] | None = None, vector: Any = None) -> tune.TuneConfig:
    return tune.TuneConfig((sc or _scenario(),), vector or gains.gain_vector("bfsmc"),
                           particles=3, iterations=2, seed=1)


@pytest.fixture(scope="module")
def threads() -> Any:
    with cf.ThreadPoolExecutor(1) as ex:
        yield batch.ExecutorHandle(ex, 1, "threads")


@pytest.fixture(scope="module")
def tuned(tmp_path_factory: pytest.TempPathFactory, threads: Any) -> tuple[Path, Path]:
    """A whole checkpoint and the gains file of one tiny tune."""
    folder = tmp_path_factory.mktemp("tune")
    ck = folder / "t.checkpoint.json"
    res = tune.tune(_config(), threads, checkpoint=ck)
    written = tune.write_outputs(res, folder / "t_bfsmc.toml")
    return ck, written[0]


def _resume(ck: Path, threads: Any, config: tune.TuneConfig | None = None) -> str:
    with pytest.raises(tune.TuneError) as err:
        tune.tune(config or _config(), threads, checkpoint=ck, resume=True)
    text = str(err.value)
    assert "\n" not in text and text.startswith("--resume: "), text
    return text


def test_a_damaged_checkpoint_is_refused_in_one_line(tuned: tuple[Path, Path], threads: Any,
                                                     tmp_path: Path) -> None:
    good = tuned[0].read_bytes()
    ck = tmp_path / "ck.json"
    ck.write_bytes(good)
    assert tune.tune(_config(), threads, checkpoint=ck, resume=True).runs == 6  # whole: resumes
    cases = {f"cut at {n}": good[:n] for n in (0, 1, len(good) // 3, len(good) * 2 // 3,
                                               len(good) - 1)}
    digits = [i for i, b in enumerate(good) if chr(b).isdigit()]
    for i in (digits[len(digits) // 4], digits[len(digits) // 2], digits[-3]):
        bad = bytearray(good)
        bad[i] = ord("7") if bad[i] != ord("7") else ord("3")  # still valid JSON
        cases[f"digit {i}"] = bytes(bad)
    cases["not UTF-8"] = b"\xff\xfe" + good[2:]
    cases["a list"] = b"[1, 2]"
    doc = json.loads(good)
    cases["version 1"] = json.dumps({**doc, "version": 1}).encode()
    del doc["pso"]
    cases["no swarm"] = json.dumps(doc).encode()
    for label, content in cases.items():
        ck.write_bytes(content)
        text = _resume(ck, threads)
        assert any(w in text for w in ("damaged", "cut off", "not a twmr-mj tune checkpoint",
                                       "format version")), (label, text)


def test_a_checkpoint_of_other_settings_or_code_is_refused(
        tuned: tuple[Path, Path], threads: Any, monkeypatch: pytest.MonkeyPatch) -> None:
    ck = tuned[0]
    assert "different scenarios" in _resume(ck, threads, _config(_scenario("spiral")))
    bsmc = _config(_scenario(controller="bsmc"), gains.gain_vector("bsmc"))
    assert "different controller" in _resume(ck, threads, bsmc)
    narrow = gains.gain_vector("bfsmc").with_bounds(bounds={"backstepping.k1": (1.0, 9.0)})
    assert "different lb" in _resume(ck, threads, _config(vector=narrow))
    monkeypatch.setattr(tune, "source_hash", lambda: "0123456789ab")
    assert "other simulation code" in _resume(ck, threads)


def test_cli_tune_resume_of_a_damaged_checkpoint_exits_2(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "c_bfsmc.toml"
    (tmp_path / "c_bfsmc.checkpoint.json").write_text('{"version": 2, "kind": "twmr-mj tu')
    code = cli.main(["tune", "circle", "--controller", "bfsmc", "--duration", "0.3",
                     "--particles", "3", "--iterations", "2", "--workers", "1", "--out",
                     str(out), "--resume"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "damaged or cut off" in err[0], err
    assert not out.exists()


def test_a_cut_or_damaged_gains_file_never_loads_other_gains(
        tuned: tuple[Path, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    text = tuned[1].read_text()
    whole = gains.load_gains(tuned[1]).gains
    assert gains.DIGEST_KEY in text
    p = tmp_path / "g.toml"
    refused = 0
    ends = [i for i, ch in enumerate(text) if ch == "\n"]
    cuts = sorted({*range(0, len(text), 5), *ends, *(i + 1 for i in ends), *(i - 1 for i in ends)})
    for n in cuts:  # refused, or the same gains (a cut final newline)
        p.write_text(text[:n])
        try:
            assert gains.load_gains(p).gains == whole, n
        except scenario.ScenarioError as exc:
            assert "\n" not in str(exc)
            refused += 1
    assert refused >= len(cuts) - 2
    at = text.index("[gains.bfsmc]")
    at += text[at:].index("= ") + 2  # the first digit of bfsmc's first gain
    damaged_text = text[:at] + ("1" if text[at] != "1" else "2") + text[at + 1:]
    p.write_text(damaged_text)
    with pytest.raises(scenario.ScenarioError, match=r"do not match tuning\.gains_sha256"):
        gains.load_gains(p)
    code = cli.main(["sweep", "circle", "-n", "2", "--duration", "0.2", "--gains", str(p)])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "gains_sha256" in err[0], err


def test_a_scenario_cut_mid_line_is_refused_or_warned_never_silent(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A hand-written scenario has no digest: cut at every byte, it is refused in one line
    (not TOML, or a value the schema rejects), or loads with a ScenarioWarning when its last
    line holds a value without a newline (``duration = 30`` cut to ``duration = 3``), or is a
    cut at a line boundary (indistinguishable from a shorter file: the one case that loads
    silently, named in the docstring of scenario._warn_if_cut)."""
    import warnings

    text = ('# a scenario of its own (no gains_file paths to resolve)\nname = "cut"\n'
            'trajectory = "spiral"\ncontroller = "bsmc"\nduration = 30\n\n[limits]\n'
            'max_error = 1.5\n')  # "duration = 3" and "max_error = 1" are valid values
    p = tmp_path / "cut.toml"
    refused = warned = silent = 0
    for n in range(1, len(text)):
        p.write_text(text[:n])
        with warnings.catch_warnings(record=True) as seen:
            warnings.simplefilter("always")
            try:
                scenario.load(str(p))
            except scenario.ScenarioError as exc:
                assert "\n" not in str(exc) and str(p) in str(exc)
                refused += 1
                continue
        ours = [w for w in seen if issubclass(w.category, scenario.ScenarioWarning)]
        if text[n - 1] == "\n" or not text[:n].rsplit("\n", 1)[-1].split("#")[0].count("="):
            assert not ours, (n, text[:n][-40:])
            silent += 1
        else:
            assert len(ours) == 1 and "cut off" in str(ours[0].message), (n, text[:n][-40:])
            warned += 1
    assert refused > 0 and warned > 0 and silent > 0
    cut = text.index("duration = 30") + len("duration = 3")
    p.write_text(text[:cut])  # "duration = 30" cut to "duration = 3": loads, with one line
    code = cli.main(["scenario", str(p), "--duration", "0.05"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 0 and len(err) == 1, err
    assert err[0].startswith("twmr-mj: warning: ") and "'duration = 3'" in err[0], err
