"""One atomic write (twmr_mj.atomic) and figures without pyplot (twmr_mj.plots)."""

from __future__ import annotations

import os
import stat
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from twmr_mj import atomic


def test_write_text_replaces_and_leaves_no_temporary(tmp_path: Path) -> None:
    target = tmp_path / "g.toml"
    target.write_text("old\n", encoding="utf-8")
    assert atomic.write_text(target, "new = 1\n") == target
    assert target.read_text(encoding="utf-8") == "new = 1\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["g.toml"]


def test_write_bytes_mode_is_a_plain_open(tmp_path: Path) -> None:
    """0o666 less the umask, as Path.write_text gives (tempfile.mkstemp would give 0o600)."""
    umask = os.umask(0o022)
    os.umask(umask)
    p = atomic.write_bytes(tmp_path / "a.bin", b"\x00\x01")
    assert stat.S_IMODE(p.stat().st_mode) == 0o666 & ~umask
    assert p.read_bytes() == b"\x00\x01"


def test_error_keeps_the_target_and_removes_the_temporary(tmp_path: Path) -> None:
    target = tmp_path / "report.md"
    target.write_text("kept", encoding="utf-8")
    with pytest.raises(TypeError):
        atomic.write_bytes(target, None)  # type: ignore[arg-type]
    assert target.read_text(encoding="utf-8") == "kept"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["report.md"]
    with pytest.raises(FileNotFoundError):
        atomic.write_text(tmp_path / "missing" / "x.json", "{}")


def test_commit_moves_a_partial_file(tmp_path: Path) -> None:
    part, final = tmp_path / "a.mcap.partial", tmp_path / "a.mcap"
    part.write_bytes(b"abc")
    final.write_bytes(b"old")
    atomic.commit(part, final)
    assert final.read_bytes() == b"abc" and not part.exists()


def _trace(n: int = 50) -> dict[str, np.ndarray]:
    from twmr_mj.frames import FRAME_FIELDS

    t = np.linspace(0.0, 1.0, n)
    return {**{k: np.sin(t + i) for i, k in enumerate(FRAME_FIELDS)}, "t": t}


def test_run_figures_leave_pyplot_and_the_backend_alone(tmp_path: Path) -> None:
    """In a fresh interpreter: the figures are written, pyplot is never imported, the
    backend a user chose stays, and the study's style does not outlive its figures."""
    code = f"""
import sys, matplotlib
matplotlib.use("svg")
import numpy as np
from pathlib import Path
from tests.test_atomic_figures import _trace
from twmr_mj import plots, run_plots, scenario
from twmr_mj.study.report import figure_style
before = dict(matplotlib.rcParams)
ctx = run_plots.context(scenario.load("circle"), ["bsmc"])
paths = run_plots.write_all({{"bsmc": _trace()}}, ctx, Path({str(tmp_path)!r}), "run")
paths.append(plots.pose_figure(_trace(), "t", Path({str(tmp_path)!r}) / "run_pose.png"))
with figure_style():
    fig, ax = plots.subplots(figsize=(3, 2))
    ax.plot([0, 1], [0, 1])
    fig.savefig(Path({str(tmp_path)!r}) / "styled.png")
assert all(p.stat().st_size > 1000 for p in paths), paths
assert matplotlib.get_backend() == "svg", matplotlib.get_backend()
assert "matplotlib.pyplot" not in sys.modules
assert dict(matplotlib.rcParams) == before
print(len(paths))
"""
    root = Path(__file__).resolve().parents[1]
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         cwd=root, check=False)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "6"  # xy, tracking, velocity, wheels, sliding, pose
    assert (tmp_path / "styled.png").stat().st_size > 500
