"""The study's report from a fake runner (no simulation): sections, sentences, figures."""

from __future__ import annotations

import json
from pathlib import Path

from test_study_design import fake_runner

from twmr_mj.study import core, report


def test_report_sections_sentences_and_files(tmp_path: Path) -> None:
    cfg = core.StudyConfig(("circle", "circle_noise_ekf", "circle_noise_raw", "square_slip",
                            "square"), ("shared", "thesis"), 3, 2, n_boot=300)
    result = core.run_study(cfg, fake_runner(-0.01), runner_name="fake")
    written = report.write_report(result, tmp_path, "twmr-mj study (test)")
    names = {p.name for p in written}
    assert {"forest.png", "pareto_circle.png", "pareto_square.png", "report.md", "study.json",
            "runs.csv"} <= names
    text = (tmp_path / "report.md").read_text()
    holds = report.what_holds(result, "shared", "circle")
    assert "52 % below BSMC's" in holds and "BFSMC better" in holds
    assert "the direction holds, the size does not" in holds
    assert "runs only BSMC" in report.what_holds(result, "shared", "circle_noise_ekf")
    assert "EKF claim" in report.what_holds(result, "shared", "circle_noise_raw")
    assert "Against the nominal square" in report.what_holds(result, "shared", "square_slip")
    for heading in ("## Design", "## Protocols", "## Verdicts: shared outer loop",
                    "## Verdicts: thesis protocol", "## Forest plot", "## Pareto",
                    "## Discretisation", "## Every comparison"):
        assert heading in text, heading
    assert "Converged (under 2 % from 1 to 0.5 ms)" in text
    doc = json.loads((tmp_path / "study.json").read_text())
    assert len(doc["comparisons"]) == len(result.rows)
    rows = (tmp_path / "runs.csv").read_text().splitlines()
    assert len(rows) == 1 + len(result.outcomes)
