"""The cross-check suite: MuJoCo vs the analytic plant, through the library and the CLI."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path
from typing import Any

import cli_runner
import pytest

from twmr_mj import validation
from twmr_mj.params import RobotParams


@pytest.fixture(scope="module")
def precise(validation_suite: Any) -> validation.Report:
    """``validation.run_suite(model="precise")`` (shared with test_run_figures.py)."""
    return validation_suite("precise")


def test_mujoco_agrees_with_the_precise_analytic_plant(precise: validation.Report) -> None:
    failed = [c for c in precise.checks if not c.passed]
    assert not failed, "\n" + precise.table()
    names = {r.program for r in precise.programs}
    assert names == {"equal", "right<left", "right>left", "opposite", "step", "random"}


def test_section_3_2_5_motions(precise: validation.Report) -> None:
    """Equal voltages: straight; right < left: clockwise; right > left: anticlockwise;
    opposite: turning on the spot (the axle midpoint hardly moves)."""
    by = {r.program: r.mujoco for r in precise.programs}
    assert abs(by["equal"].y[-1]) < 1e-6 and by["equal"].x[-1] > 1.0
    assert by["right<left"].theta[-1] < -0.5
    assert by["right>left"].theta[-1] > 0.5
    spin = by["opposite"]
    assert abs(spin.theta[-1]) > 10.0 and max(abs(spin.x).max(), abs(spin.y).max()) < 0.2


def test_simplified_model_is_measurably_worse(validation_suite: Any) -> None:
    """The thesis's d = 0 model without wheel inertia misses the curved motions by decimetres:
    the suite must detect it (this is what makes the precise model's pass meaningful)."""
    simple = validation_suite("simplified")  # validation.run_suite(model="simplified")
    by = {r.program: r for r in simple.programs}
    assert by["right<left"].position_m > 0.05
    assert by["opposite"].heading_deg > 5.0
    assert not simple.passed


def run_cli(*args: str) -> subprocess.CompletedProcess[str]:
    """``twmr-mj validate ...`` in this process (tests/cli_runner.py)."""
    return cli_runner.run_cli(args, cwd=Path.cwd())


def test_cli_json_and_plots(tmp_path: Path, precise: validation.Report,
                            monkeypatch: pytest.MonkeyPatch) -> None:
    """``validate --json --plot``: the suite's report as JSON and its six figures. The suite
    the command runs is ``run_suite`` with its defaults, which ``precise`` has already run in
    this process: the command gets that report (its arguments checked to be the defaults)."""
    real = validation.run_suite
    calls = []

    def suite(params: Any = None, **kw: Any) -> validation.Report:
        calls.append(kw)
        if (params, kw) == (RobotParams(), {"model": "precise", "seed": 0, "timestep": None}):
            return precise
        return real(params, **kw)

    monkeypatch.setattr(validation, "run_suite", suite)
    out = run_cli("validate", "--json", "--plot", str(tmp_path / "plots"))
    assert out.returncode == 0, out.stderr
    assert len(calls) == 1
    doc = json.loads(out.stdout)
    assert doc == json.loads(json.dumps(precise.as_dict()))
    assert doc["passed"] is True
    assert {"name", "value", "bound", "pass"} <= set(doc["checks"][0])
    pngs = sorted((tmp_path / "plots").glob("*.png"))
    assert len(pngs) == 6
    assert all(p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" for p in pngs)


@pytest.mark.parametrize("args", [
    ("validate", "--param", "m=-3"),
    ("validate", "--param", "d=-0.01"),
    ("validate", "--param", "supply_voltage=0"),
    ("validate", "--param", "mass=3"),
    ("validate", "--param", "m=heavy"),
    ("validate", "--plot", "/nonexistent/folder/plots"),
])
def test_cli_bad_input_is_one_line_exit_2(args: tuple[str, ...]) -> None:
    out = run_cli(*args)
    assert out.returncode == 2
    assert out.stdout == ""
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in out.stderr
