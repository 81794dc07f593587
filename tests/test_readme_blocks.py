"""Every figure the README quotes from the code's output sits in a generated block
(``tools/readme_blocks.py``): made blocks are made afresh here and compared; measured blocks
(benchmarks, studies at other seeds) must say which command measured them, when and on what
machine, and that command must exist and accept its arguments."""

from __future__ import annotations

import datetime
import importlib.util
import json
import sys
from pathlib import Path

import pytest

from twmr_mj import readme_block
from twmr_mj.study import summary

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
OTHER = {"validate", "validate-simplified", "reproduce"}
"""Blocks written by twmr-mj commands (tests/test_run_figures.py, tests/test_reproduce.py)."""


def _tool():
    spec = importlib.util.spec_from_file_location("readme_blocks_tool",
                                                  ROOT / "tools" / "readme_blocks.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look the module up
    spec.loader.exec_module(module)
    return module


TOOL = _tool()
TEXT = README.read_text(encoding="utf-8")
MADE = [b.name for b in TOOL.BLOCKS if not b.measured]
MEASURED = [b.name for b in TOOL.BLOCKS if b.measured]


@pytest.mark.parametrize("name", MADE)
def test_made_block_is_what_its_command_makes_now(name: str) -> None:
    have = readme_block.read_block(TEXT, name)
    assert have is not None, f"README has no {name} block"
    assert have == TOOL.content(TOOL.BY_NAME[name]), (
        f"README block {name} is stale: python tools/readme_blocks.py --write {name}")


@pytest.mark.parametrize("name", MEASURED)
def test_measured_block_names_its_command_date_and_machine(name: str) -> None:
    have = readme_block.read_block(TEXT, name)
    assert have is not None, f"README has no {name} block"
    line = readme_block.parse_measured(have)
    assert line is not None, f"block {name} does not start with a 'Measured by' line"
    command, date, note = line
    assert command == TOOL.BY_NAME[name].command
    assert datetime.date.fromisoformat(date) <= datetime.date.today()
    assert TOOL.command_error(command) is None
    assert have.split("\n", 1)[1].strip(), f"block {name} has no numbers"
    if name.startswith(("bench-", "times", "batch-times")):  # a benchmark here: say it is noisy
        assert "shared" in note and ("noisy" in note or "upper bound" in note)


def test_every_readme_block_has_a_maker() -> None:
    names = readme_block.blocks(TEXT)
    assert len(names) == len(set(names)), "a block appears twice"
    assert set(names) - OTHER == set(TOOL.BY_NAME), "README blocks and the registry differ"


@pytest.mark.parametrize("command", [
    "python tools/bench_batch.py --no-such-option",
    "python tools/bench_batch.py --nsim many",
    "python tools/no_such_tool.py",
    "twmr-mj sweep",                       # its scenario is missing
    "twmr-mj study --no-such-option",
    "make bench",
])
def test_command_error_names_what_would_not_start(command: str) -> None:
    assert TOOL.command_error(command) is not None


@pytest.mark.parametrize("command", ["python tools/bench_batch.py --end-to-end --nsim 128",
                                     "twmr-mj sweep spiral -n 3"])
def test_command_error_passes_a_good_command(command: str) -> None:
    assert TOOL.command_error(command) is None


def test_check_fails_on_a_stale_or_unsigned_block(tmp_path: Path) -> None:
    stale = tmp_path / "README.md"
    stale.write_text(TEXT.replace("1,917 of 3,000", "1,900 of 3,000"), encoding="utf-8")
    assert TOOL.check(stale, ["ekf-reacquire"]) == 1
    unsigned = tmp_path / "README2.md"
    body = readme_block.read_block(TEXT, "bench-batch")
    assert body is not None
    unsigned.write_text(TEXT.replace(body, body.split("\n", 1)[1]), encoding="utf-8")
    assert TOOL.check(unsigned, ["bench-batch"]) == 1
    assert TOOL.check(README, ["bench-batch", "ekf-reacquire"]) == 0


BENCH_BATCH_OUT = """load average 3.10
bare mj_step: 5.40 us/step = 185,185 robot-steps/s (nthread = 1, 2.0 s runs of the circle, BFSMC + EKF)
 nsim  engine steps/s  Batch.step steps/s  engine/Batch  engine cost / mj_step  Batch.step cost / mj_step
    1          60,000             170,000          2.83                   3.09                       1.09
  128         145,000             168,000          1.16                   1.28                       1.10

end to end on 2 workers (load average 3.50)
  best cost 0.123
tune 30 x 30 on batch: wall   100.0 s = 1.50x its floor 66.0 s; CPU   190.0 s = 1.45x the floor's 131.0 CPU s (target <= 1.39x: FAIL); mj_step 5.30/5.40 us wall before/after
tune: batch engine / pool (CPU): 0.63
"""  # noqa: E501 (the tool's lines as it prints them)


def test_bench_batch_adapter_keeps_the_ratios() -> None:
    out = TOOL.bench_batch(BENCH_BATCH_OUT).splitlines()
    assert out[0] == "- nsim 1: engine cost / mj_step 3.09x, Batch.step cost / mj_step 1.09x"
    assert out[1] == "- nsim 128: engine cost / mj_step 1.28x, Batch.step cost / mj_step 1.10x"
    assert out[2].startswith("- tune 30 x 30 on batch: wall") and "1.45x the floor" in out[2]
    assert out[3] == "- tune: batch engine / pool (CPU): 0.63"
    assert len(out) == 4
    with pytest.raises(ValueError, match="bench_batch output"):
        TOOL.bench_batch("something else entirely\n")


def test_compare_verdicts_adapter_keeps_the_count_and_the_differing_rows() -> None:
    stdout = ("protocol experiment metric   s0   s1\n"
              "shared circle iae            no difference (-1 %)   no difference (-1 %)\n"
              "shared spiral ss_iae  BFSMC better (-0 %)  no difference (+0 %)  <-- differs\n"
              "\n1 of 2 verdicts agree across 2 studies\n")
    out = TOOL.compare_verdicts(stdout).splitlines()
    assert out[0] == "1 of 2 verdicts agree across 2 studies; the rows that differ:"
    assert out[1:] == ["- shared spiral ss_iae | BFSMC better (-0 %) | no difference (+0 %)"]


def test_measured_line_round_trips_and_refuses_a_bad_date() -> None:
    line = readme_block.measured_line("python tools/x.py --a 1", "2026-12-16",
                                      "2-core machine (shared): noisy")
    assert readme_block.parse_measured(line + "\nnumbers") == (
        "python tools/x.py --a 1", "2026-12-16", "2-core machine (shared): noisy")
    assert readme_block.parse_measured("*Measured by `x` on 16.12.2026 (m).*") is None
    assert readme_block.parse_measured("numbers without a line") is None
    with pytest.raises(ValueError):
        readme_block.measured_line("x", "yesterday", "m")


def _c(exp: str, metric: str, verdict: str, rel: float | None, ci: list | None = None,
       bsmc: float = 1.0, bfsmc: float = 1.0, failed: tuple[int, int] = (0, 0)) -> dict:
    return {"protocol": "shared", "experiment": exp, "metric": metric, "verdict": verdict,
            "rel_diff": rel, "rel_ci": ci or [None, None], "n": 85, "mean_bsmc": bsmc,
            "mean_bfsmc": bfsmc,
            "failures": {"bsmc": failed[0], "bfsmc": failed[1], "draws": 85}}


def test_answer_table_groups_verdicts_with_the_study_s_numbers() -> None:
    doc = {"comparisons": [
        _c("a", "iae", "no difference", -0.016, [-0.05, 0.01]),
        _c("b", "iae", "no difference", 0.005, [-0.01, 0.02]),
        _c("c", "iae", "BFSMC better", -0.116, [-0.143, -0.069]),
        _c("d", "iae", "both fail", 0.2, failed=(80, 72)),
        _c("a", "chattering", "BSMC better", 5.728, [4.2, 7.4]),
    ]}
    table = summary.answer_table(doc).splitlines()
    assert table[0].endswith("85 paired draws each) |")
    assert table[2] == ("| tracking error, whole run (IAE) | **no difference** (2): a, b "
                        "(-1.6 % to +0.5 %); **BFSMC lower** (1): c (-11.6 %, CI -14.3 % to "
                        "-6.9 %) |")
    assert "**BSMC lower** (1): a (+572.8 %, CI +420.0 % to +740.0 %)" in table[5]
    assert table[-1] == ("| failures, not ranked | d: both fail (BSMC 80, BFSMC 72 of 85 runs "
                         "failed) |")
    with pytest.raises(ValueError, match="no comparisons"):
        summary.answer_table({"comparisons": []})


def test_raised_by_is_the_ratio_of_the_means() -> None:
    doc = {"comparisons": [_c("square", "iae", "no difference", 0, bsmc=0.2, bfsmc=0.1),
                           _c("slip", "iae", "no difference", 0, bsmc=0.3, bfsmc=0.1625)]}
    assert summary.raised_by(doc, "square", ["slip"]) == (
        "Over the study's draws they raise square's mean IAE: slip by +50.0 % (BSMC) and "
        "+62.5 % (BFSMC).")
    with pytest.raises(ValueError, match="no experiment"):
        summary.raised_by(doc, "square", ["shove"])


def test_reproduce_readme_writes_the_study_blocks_it_has(tmp_path: Path) -> None:
    """``reproduce --readme`` rewrites the blocks made from its study beside its table (only
    the ones the README has), from the study.json it wrote."""
    from twmr_mj.commands.reproduce import _study_blocks

    doc = json.loads((ROOT / "reproduce" / "study" / "study.json").read_text(encoding="utf-8"))
    doc["runs"] = 10
    study = tmp_path / "study.json"
    study.write_text(json.dumps(doc), encoding="utf-8")
    readme = tmp_path / "README.md"
    readme.write_text("a\n<!-- study-runs:begin -->\nOLD\n<!-- study-runs:end -->\nb\n",
                      encoding="utf-8")
    _study_blocks(readme, study)
    text = readme.read_text(encoding="utf-8")
    assert readme_block.read_block(text, "study-runs") == summary.run_time(doc)
    assert text.startswith("a\n") and text.endswith("\nb\n") and "10 study runs" in text


def test_reproduce_readme_leaves_a_block_its_study_cannot_make(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from twmr_mj.commands.reproduce import _study_blocks

    doc = json.loads((ROOT / "reproduce" / "study" / "study.json").read_text(encoding="utf-8"))
    doc["comparisons"] = [c for c in doc["comparisons"] if c["experiment"] != "square_slip"]
    study = tmp_path / "study.json"
    study.write_text(json.dumps(doc), encoding="utf-8")
    readme = tmp_path / "README.md"
    body = ("<!-- slip-shove:begin -->\nOLD\n<!-- slip-shove:end -->\n"
            "<!-- study-runs:begin -->\nOLD\n<!-- study-runs:end -->\n")
    readme.write_text(body, encoding="utf-8")
    _study_blocks(readme, study)
    text = readme.read_text(encoding="utf-8")
    assert readme_block.read_block(text, "slip-shove") == "OLD"
    assert readme_block.read_block(text, "study-runs") == summary.run_time(doc)
    assert "README block slip-shove left as it was" in capsys.readouterr().err
