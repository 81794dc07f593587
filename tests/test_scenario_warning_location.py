"""Where ``scenario.load``'s warnings point: at the line that called ``load`` (what Python
prints before ``ScenarioWarning:``), not inside the loader.

Not in mutmut's test selection (``[tool.mutmut]`` in pyproject.toml): mutmut's trampoline
adds frames between the caller and ``load``, so under it these tests fail on the unmutated
code too. They kill ``load`` 151 and 153 and ``_warn_if_cut`` 28 and 32 (the stacklevels) by
hand (tests/README.md).
"""

from __future__ import annotations

import inspect
import warnings
from pathlib import Path

from twmr_mj import scenario


def _located(path: Path) -> tuple[list[tuple[str, int]], int]:
    """The (file, line) of each ScenarioWarning of loading ``path``, and the line of the
    call."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        frame = inspect.currentframe()
        assert frame is not None
        line = frame.f_lineno + 1
        scenario.load(str(path))
    return ([(w.filename, w.lineno) for w in caught
             if issubclass(w.category, scenario.ScenarioWarning)], line)


def test_the_climb_warning_points_at_the_caller_of_load(tmp_path: Path) -> None:
    """36 deg is above the thesis robot's 34.8 deg: warned (load 151: stacklevel 1, the
    warning pointing at scenario.py; 153: stacklevel 3, at pytest's frame)."""
    path = tmp_path / "steep.toml"
    path.write_text("trajectory = 'circle'\n[ground.ramp]\nangle = 36\n", encoding="utf-8")
    seen, line = _located(path)
    assert seen == [(__file__, line)]


def test_the_cut_warning_points_at_the_caller_of_load(tmp_path: Path) -> None:
    """A last line with a value and no newline: warned (_warn_if_cut 28: no stacklevel, the
    warning pointing at scenario.py; 32: stacklevel 4, past the caller)."""
    path = tmp_path / "cut.toml"
    path.write_text("trajectory = 'circle'\nduration = 3", encoding="utf-8")
    seen, line = _located(path)
    assert seen == [(__file__, line)]
