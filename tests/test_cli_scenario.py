"""The ``twmr-mj`` commands scenario, compare and list: what they print, write and exit with.

Every run is short (a few simulated seconds), in a scratch folder with absolute paths, so the
tests do not depend on the working directory. The commands run in this process
(``cli_runner.run_cli``: the output captured at the file descriptors, the exit code
``sys.exit(main())``'s); the spiral JSON run is a child ``python -m twmr_mj.cli``, the
entry point as a user starts it.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
from cli_runner import run_cli

ROOT = Path(__file__).resolve().parents[1]
NOMINAL = ("circle", "infinity", "spiral", "square", "stair")
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
NOISY = "sensors.pose_noise_std=[0.05,0.05,0.05]"
# Thesis Table 5.1, circle (ITAE, IAE, ISE), as printed with 4 significant digits.
THESIS_CIRCLE = {"bsmc": (1.2815e-2, 1.19165e-2, 1.396e-4),
                 "bfsmc": (7.057e-3, 5.7238e-3, 1.289e-5)}


def cli(*args: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    """The command in this process (``cli_runner``)."""
    return run_cli(args, cwd=cwd)


def cli_process(*args: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    """The command as a child process, the way a user starts it."""
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(ROOT), env.get("PYTHONPATH", "")) if p)
    env["MPLBACKEND"] = "Agg"
    return subprocess.run([sys.executable, "-m", "twmr_mj.cli", *args], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=120, check=False)


def strict_json(text: str) -> Any:
    """Parse RFC 8259 JSON: NaN / Infinity are not JSON."""

    def reject(token: str) -> Any:
        raise ValueError(f"not JSON: {token}")

    return json.loads(text, parse_constant=reject)


def assert_metrics(metrics: dict[str, Any]) -> None:
    for key in ("itae", "iae", "ise", "mse"):
        value = metrics[key]
        assert isinstance(value, (int, float)) and not isinstance(value, bool), key
        assert math.isfinite(value) and value >= 0, (key, value)


def assert_user_error(proc: subprocess.CompletedProcess[str]) -> str:
    assert proc.returncode == 2, (proc.returncode, proc.stderr)
    assert proc.stdout == ""
    assert "Traceback" not in proc.stderr
    lines = proc.stderr.splitlines()
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith("twmr-mj: error: "), lines[0]
    return lines[0]


@pytest.fixture(scope="module")
def scratch(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("cli")


@pytest.fixture(scope="module")
def spiral_json(scratch: Path) -> subprocess.CompletedProcess[str]:
    return cli_process("scenario", "spiral", "--duration", "3", "--json", cwd=scratch)


@pytest.fixture(scope="module")
def compare_text(scratch: Path) -> subprocess.CompletedProcess[str]:
    return cli("compare", "circle", "--duration", "3", cwd=scratch)


@pytest.fixture(scope="module")
def compare_json(scratch: Path) -> subprocess.CompletedProcess[str]:
    return cli("compare", "circle", "--duration", "3", "--json", cwd=scratch)


# --- scenario -----------------------------------------------------------------------------------


def test_scenario_json(spiral_json: subprocess.CompletedProcess[str]) -> None:
    assert spiral_json.returncode == 0, spiral_json.stderr
    assert "Traceback" not in spiral_json.stderr
    doc = strict_json(spiral_json.stdout)  # one object: the whole of stdout parses
    assert isinstance(doc, dict)
    assert doc["scenario"] == "spiral"
    assert doc["controller"] == "bfsmc"
    assert doc["duration"] == 3.0
    assert doc["completed"] is True
    assert doc["stop_reason"] == ""
    assert_metrics(doc["metrics"])
    assert doc["metrics"]["itae"] > 0  # the robot starts 0.14 m off the reference
    assert doc["counts"]["steps"] == 3000


def test_scenario_text(scratch: Path) -> None:
    proc = cli("scenario", "circle", "--duration", "1", "--controller", "bsmc", cwd=scratch)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.startswith("scenario circle (")
    assert "bsmc + ekf" in proc.stdout
    for label in ("ITAE", "IAE", "ISE", "MSE"):
        assert label in proc.stdout


def test_scenario_plot_writes_pngs(tmp_path: Path) -> None:
    out = tmp_path / "figures"  # does not exist yet: its parent does
    proc = cli("scenario", "circle", "--duration", "1", "--plot", str(out), cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    pngs = sorted(out.glob("*.png"))
    assert pngs, list(out.iterdir())
    for png in pngs:
        assert png.read_bytes()[:8] == PNG_SIGNATURE, png
        assert png.stat().st_size > 1000
        assert f"wrote {png}" in proc.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["figures"]


# --- list ---------------------------------------------------------------------------------------


def test_list(scratch: Path) -> None:
    proc = cli("list", cwd=scratch)
    assert proc.returncode == 0, proc.stderr
    names = [line.split()[0] for line in proc.stdout.splitlines() if line.strip()]
    assert set(NOMINAL) <= set(names)
    assert len(names) == len(set(names))


# --- compare ------------------------------------------------------------------------------------


def _rows(text: str) -> dict[str, list[float]]:
    rows = {}
    for line in text.splitlines():
        for label in ("bsmc (ours)", "bfsmc (ours)", "pi (ours)", "improvement %",
                      "bsmc (thesis)", "bfsmc (thesis)", "thesis impr. %"):
            if line.startswith(label):
                rows[label] = [float(v) for v in line[len(label):].split() if v != "*"]
    return rows


def test_compare_text(compare_text: subprocess.CompletedProcess[str]) -> None:
    assert compare_text.returncode == 0, compare_text.stderr
    rows = _rows(compare_text.stdout)
    assert set(rows) == {"bsmc (ours)", "bfsmc (ours)", "pi (ours)", "improvement %",
                         "bsmc (thesis)", "bfsmc (thesis)", "thesis impr. %"}
    for c in ("bsmc", "bfsmc", "pi"):
        assert len(rows[f"{c} (ours)"]) == 4  # ITAE IAE ISE saturated
        assert all(math.isfinite(v) and v >= 0 for v in rows[f"{c} (ours)"])
    for c in ("bsmc", "bfsmc"):
        assert rows[f"{c} (thesis)"] == pytest.approx(THESIS_CIRCLE[c], rel=1e-3)
    b, f = rows["bsmc (ours)"], rows["bfsmc (ours)"]
    assert rows["improvement %"] == pytest.approx(
        [100 * (b[i] - f[i]) / b[i] for i in range(3)], rel=0.02, abs=0.05)
    tb, tf = THESIS_CIRCLE["bsmc"], THESIS_CIRCLE["bfsmc"]
    assert rows["thesis impr. %"] == pytest.approx(
        [100 * (tb[i] - tf[i]) / tb[i] for i in range(3)], abs=0.01)


def test_compare_json(compare_json: subprocess.CompletedProcess[str],
                      compare_text: subprocess.CompletedProcess[str]) -> None:
    assert compare_json.returncode == 0, compare_json.stderr
    doc = strict_json(compare_json.stdout)
    assert doc["scenario"] == "circle"
    assert set(doc["runs"]) == {"bsmc", "bfsmc", "pi"}
    for c, run in doc["runs"].items():
        assert run["controller"] == c
        assert run["duration"] == 3.0
        assert run["completed"] is True
        assert_metrics(run["metrics"])
    imp = doc["improvement_pct"]
    for key in ("itae", "iae", "ise"):
        b = doc["runs"]["bsmc"]["metrics"][key]
        f = doc["runs"]["bfsmc"]["metrics"][key]
        assert imp[key] == pytest.approx(100 * (b - f) / b)
    assert doc["thesis"] == {c: list(v) for c, v in THESIS_CIRCLE.items()}
    # the text and the JSON report the same runs (deterministic)
    rows = _rows(compare_text.stdout)
    for c in ("bsmc", "bfsmc", "pi"):
        m = doc["runs"][c]["metrics"]
        assert rows[f"{c} (ours)"][:3] == pytest.approx([m["itae"], m["iae"], m["ise"]],
                                                         rel=1e-3)


# --- user errors: exit 2, one line, nothing written ---------------------------------------------


def _bad_file(tmp_path: Path, kind: str) -> str:
    text = {"negative-gain": "[gains.bsmc]\nk_v = -1.0\n",
            "unknown-key": "[gains.bsmc]\nkv = 1.0\n"}[kind]
    path = tmp_path / f"{kind}.toml"
    path.write_text(text, encoding="utf-8")
    return str(path)


@pytest.mark.parametrize(("command", "args", "expect"), [
    ("scenario", ["@negative-gain"], ["@negative-gain", "'gains.bsmc.k_v'", "> 0"]),
    ("scenario", ["@unknown-key"], ["@unknown-key", "'gains.bsmc.kv'", "gains.bsmc.k_v"]),
    ("scenario", ["circle", "--set", "duration=0"], ["circle.toml", "'duration'", "> 0"]),
    ("scenario", ["circle", "--duration", "0"], ["'duration'", "> 0"]),
    ("scenario", ["circle", "--seed", "-1"], ["'seed'", ">= 0"]),
    ("scenario", ["circle", "--set", "gains.bsmc.kv=3"], ["'gains.bsmc.kv'"]),
    ("scenario", ["circle", "--set", "nokeyvalue"], ["KEY=VALUE"]),
    ("scenario", ["@missing"], ["@missing", "no such scenario file"]),
    ("scenario", ["hexagon"], ["hexagon", "circle"]),
    ("compare", ["@negative-gain"], ["@negative-gain", "'gains.bsmc.k_v'"]),
    ("compare", ["circle", "--set", "duration=0"], ["'duration'"]),
    ("compare", ["@missing"], ["@missing"]),
])
def test_user_error(tmp_path: Path, command: str, args: list[str], expect: list[str]) -> None:
    def subst(s: str) -> str:
        if s == "@missing":
            return str(tmp_path / "missing.toml")
        if s.startswith("@"):
            return _bad_file(tmp_path, s[1:])
        return s

    argv = [subst(a) for a in args]
    before = sorted(p.name for p in tmp_path.iterdir())
    plot = ["--plot", str(tmp_path / "plots")] if command == "scenario" else []
    proc = cli(command, *argv, "--json", *plot, cwd=tmp_path)
    line = assert_user_error(proc)
    for part in expect:
        assert subst(part) in line, (part, line)
    assert sorted(p.name for p in tmp_path.iterdir()) == before  # nothing written


def test_unknown_controller_is_argparse_exit_2(tmp_path: Path) -> None:
    proc = cli("scenario", "circle", "--controller", "nope", "--plot", str(tmp_path / "plots"),
               cwd=tmp_path)
    assert proc.returncode == 2
    assert proc.stdout == ""
    assert "Traceback" not in proc.stderr
    assert "invalid choice: 'nope'" in proc.stderr.splitlines()[-1]
    assert list(tmp_path.iterdir()) == []


def test_unknown_controller_is_one_line(tmp_path: Path) -> None:
    proc = cli("scenario", "circle", "--controller", "nope", cwd=tmp_path)
    assert proc.returncode == 2
    assert len(proc.stderr.splitlines()) == 1, proc.stderr


@pytest.mark.parametrize("where", ["/nonexistent/x", "@tmp/missing/x"])
def test_plot_into_a_missing_folder(tmp_path: Path, where: str) -> None:
    target = Path(where.replace("@tmp", str(tmp_path)))
    assert not target.parent.exists()
    proc = cli("scenario", "circle", "--duration", "1", "--plot", str(target), cwd=tmp_path)
    line = assert_user_error(proc)
    assert str(target) in line and "does not exist" in line
    assert not target.parent.exists()
    assert list(tmp_path.iterdir()) == []


def test_plot_onto_a_file(tmp_path: Path) -> None:
    target = tmp_path / "afile"
    target.write_text("x", encoding="utf-8")
    proc = cli("scenario", "circle", "--duration", "1", "--plot", str(target), cwd=tmp_path)
    line = assert_user_error(proc)
    assert "afile" in line
    assert target.read_text(encoding="utf-8") == "x"
    assert [p.name for p in tmp_path.iterdir()] == ["afile"]


# --- a run that passes limits.max_error ---------------------------------------------------------


def test_run_stops_at_max_error_json(scratch: Path) -> None:
    proc = cli("scenario", "circle", "--duration", "2", "--set", "limits.max_error=0.01",
               "--json", cwd=scratch)
    assert proc.returncode == 3, proc.stderr
    assert "Traceback" not in proc.stderr
    lines = proc.stderr.splitlines()
    assert len(lines) == 1, proc.stderr
    assert "t = " in lines[0]
    assert "limits.max_error" in lines[0] and "tracking error" in lines[0]
    doc = strict_json(proc.stdout)
    assert doc["completed"] is False
    assert "limits.max_error" in doc["stop_reason"]
    assert doc["counts"]["steps"] < 2000


def test_run_stops_at_max_error_text(scratch: Path) -> None:
    proc = cli("scenario", "circle", "--duration", "2", "--set", "limits.max_error=0.01",
               cwd=scratch)
    assert proc.returncode == 3, proc.stderr
    assert "t = " in proc.stderr and "max_error" in proc.stderr
    assert "ITAE" in proc.stdout


def test_run_that_stays_within_max_error_completes(scratch: Path) -> None:
    proc = cli("scenario", "circle", "--duration", "1", "--set", "limits.max_error=0.5",
               "--json", cwd=scratch)
    assert proc.returncode == 0, proc.stderr
    assert strict_json(proc.stdout)["completed"] is True


def test_compare_stops_at_max_error(scratch: Path) -> None:
    proc = cli("compare", "circle", "--duration", "1", "--set", "limits.max_error=0.01",
               cwd=scratch)
    assert proc.returncode == 3, proc.stderr
    assert "Traceback" not in proc.stderr
    lines = proc.stderr.splitlines()
    assert [line.split(":")[1].strip() for line in lines] == ["bsmc", "bfsmc", "pi"]
    assert all("t = " in line for line in lines)


def test_compare_stopped_json_is_strict_json(scratch: Path) -> None:
    proc = cli("compare", "circle", "--duration", "1", "--set", "limits.max_error=0.01",
               "--json", cwd=scratch)
    assert proc.returncode == 3
    doc = strict_json(proc.stdout)
    assert all(r["completed"] is False for r in doc["runs"].values())


# --- determinism --------------------------------------------------------------------------------


def _noisy_metrics(scratch: Path, seed: int) -> dict[str, float]:
    proc = cli("scenario", "circle", "--duration", "2", "--seed", str(seed), "--set", NOISY,
               "--json", cwd=scratch)
    assert proc.returncode == 0, proc.stderr
    doc = strict_json(proc.stdout)
    assert doc["seed"] == seed
    metrics: dict[str, float] = doc["metrics"]
    return metrics


def test_same_seed_same_metrics_other_seed_other_metrics(scratch: Path) -> None:
    a = _noisy_metrics(scratch, 7)
    b = _noisy_metrics(scratch, 7)
    c = _noisy_metrics(scratch, 8)
    assert_metrics(a)
    assert a == b  # bit for bit
    assert a != c
    assert a["iae"] != c["iae"]
