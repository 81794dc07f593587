"""Recording chosen runs of a batch (issue 18, item 4): ``--record-runs`` on sweep and tune.

- the recorded file of run i is the run the batch counted: its metrics (the file's
  ``twmr_mj.result``) equal the batch engine's outcome for task i bit for bit, its frames are
  every control step of that task's scenario;
- only the chosen runs are written (none without the flag);
- bad lists and folders are one line naming the flag, exit 2, before any run.
"""

from __future__ import annotations

import json
import math
import subprocess
from pathlib import Path

import pytest
from cli_runner import run_cli
from mcap.reader import make_reader

from twmr_mj import scenario
from twmr_mj.recorders.batch_runs import RecordRunsError, RunRecorder, parse_indices
from twmr_mj.tuning import batch, sweep


def cli(*args: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    """The command in this process (``cli_runner``), its pool's processes its children."""
    return run_cli(args, cwd=cwd)


def result_of(path: Path) -> tuple[dict[str, float], int]:
    """(metrics, frames) a recording says its run had."""
    with open(path, "rb") as f:
        reader = make_reader(f)
        meta = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
        summary = reader.get_summary()
    assert summary is not None and summary.statistics is not None
    frames = next(k for c, k in summary.statistics.channel_message_counts.items()
                  if summary.channels[c].topic == "/frame")
    return json.loads(meta["twmr_mj.result"]["summary"])["metrics"], frames


def json_safe(metrics: dict[str, float]) -> dict[str, float | None]:
    """As the file stores them: NaN (a settle time never reached) as null."""
    return {k: None if isinstance(v, float) and math.isnan(v) else v for k, v in metrics.items()}


def test_parse_indices() -> None:
    assert parse_indices("0", 1) == [0]
    assert parse_indices("5, 0,2-4,3", 6) == [0, 2, 3, 4, 5]
    for text, words in (("6", "run 6 does not exist"), ("1-6", "0..5"), ("a", "expected"),
                        ("-1", "expected"), ("3-1", "backwards"), ("", "expected"),
                        ("1,,2", "expected")):
        with pytest.raises(RecordRunsError, match=words):
            parse_indices(text, 6)


def test_recorded_runs_are_the_batch_engines_runs(tmp_path: Path) -> None:
    """Run a small sweep's tasks in lockstep (the batch engine), record two of them by index:
    each file's metrics equal that task's outcome exactly, its frames are every step."""
    base = scenario.load("spiral", ["duration=0.5"]).as_dict()
    bases = {c: {**base, "controller": c} for c in ("bsmc", "bfsmc")}
    tasks = sweep.prepare_tasks(bases, sweep.make_draws(3, seed=4))
    outcomes = batch.run_chunk(tasks)  # the lockstep engine, as a worker runs a chunk
    rec = RunRecorder("1,4", len(tasks), tmp_path, "sweep")
    recorded = rec.record(tasks)
    assert [r.index for r in recorded] == [1, 4]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["sweep_run1.mcap", "sweep_run4.mcap"]
    for r in recorded:
        metrics, frames = result_of(r.path)
        assert metrics == json_safe(outcomes[r.index].metrics)  # bit for bit (JSON keeps
        assert metrics != json_safe(outcomes[r.index - 1].metrics)  # every digit); not its
        # neighbour's
        assert frames == 500 == outcomes[r.index].counts["steps"]
        assert r.result.scenario.controller == tasks[r.index].scenario["controller"]


def test_cli_sweep_records_only_the_chosen_runs(tmp_path: Path) -> None:
    (tmp_path / "rec").mkdir()
    proc = cli("sweep", "spiral", "-n", "2", "--duration", "0.3", "--workers", "1",
               "--engine", "pool", "--record-runs", "3", "--record-dir", "rec", "--json",
               "--plot", "box.png", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    doc = json.loads(proc.stdout)
    assert [p.name for p in (tmp_path / "rec").iterdir()] == ["sweep_spiral_run3.mcap"]
    assert "wrote " in proc.stderr and "run 3: spiral bfsmc" in proc.stderr
    metrics, frames = result_of(tmp_path / "rec" / "sweep_spiral_run3.mcap")
    row = doc["runs"]["bfsmc"][1]  # run 3 = draw 1 x 2 controllers + bfsmc's position 1
    assert metrics["iae"] == row["iae"] and frames == 300
    # without the flag nothing is recorded
    proc = cli("sweep", "spiral", "-n", "2", "--duration", "0.3", "--workers", "1",
               "--engine", "pool", "--plot", "box2.png", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert not list(tmp_path.glob("*.mcap")) and len(list((tmp_path / "rec").iterdir())) == 1


def test_cli_record_runs_bad_input(tmp_path: Path) -> None:
    run = ("sweep", "spiral", "-n", "2", "--duration", "0.2", "--workers", "1")
    for extra, words in ((("--record-runs", "4"), ("--record-runs 4", "4 runs")),
                         (("--record-runs", "x"), ("--record-runs x", "expected")),
                         (("--record-runs", "0", "--record-dir", "nowhere"),
                          ("--record-dir nowhere", "existing folder"))):
        proc = cli(*run, *extra, cwd=tmp_path)
        assert proc.returncode == 2, proc.stderr
        lines = proc.stderr.strip().splitlines()
        assert len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr
        assert lines[0].startswith("twmr-mj: error: ")
        for w in words:
            assert w in lines[0], (w, lines[0])
    assert not (tmp_path / "out").exists()  # a refused command leaves no default folder
    kept = tmp_path / "out" / "sweep" / "sweep_spiral_run0.mcap"  # the default --record-dir
    kept.parent.mkdir(parents=True)
    kept.write_bytes(b"keep")
    proc = cli(*run, "--record-runs", "0", cwd=tmp_path)
    assert proc.returncode == 2 and "file exists" in proc.stderr, proc.stderr
    assert kept.read_bytes() == b"keep"
    assert not list(tmp_path.rglob("*.png"))  # refused before any run


def test_cli_tune_records_the_tuned_gains(tmp_path: Path) -> None:
    proc = cli("tune", "circle", "spiral", "--controller", "bsmc", "--particles", "2",
               "--iterations", "1", "--duration", "0.2", "--workers", "1", "--out", "g.toml",
               "--record-runs", "1", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert [p.name for p in (tmp_path / "out" / "tune").glob("*.mcap")] == [
        "tune_circle+spiral_bsmc_run1.mcap"]
    assert not list(tmp_path.glob("*.mcap"))  # nothing in the current folder unasked
    assert "run 1: spiral bsmc" in proc.stderr
