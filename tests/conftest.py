"""Shared fixtures."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import pytest

from twmr_mj.params import RobotParams
from twmr_mj.plant import Plant


@pytest.fixture(scope="session")
def params() -> RobotParams:
    return RobotParams()


@pytest.fixture()
def plant(params: RobotParams) -> Plant:
    return Plant(params)


FULL_RUN_TRACE_EVERY = 0.01
"""Trace sample period of :func:`scalar_full_run`'s runs [s] (test_loop's convergence test
reads the trace; a trace recorder only observes: metrics, counts and stop reason are those of
an untraced run, bit for bit)."""


@pytest.fixture(scope="session")
def scalar_full_run() -> Callable[[str, str], Any]:
    """``get(name, controller)``: ``loop.run`` of the shipped scenario ``name`` with
    ``controller=...``, full length, traced every :data:`FULL_RUN_TRACE_EVERY` s; the
    ``RunResult`` (a run that stopped early: the one ``RunDiverged`` carries). Each run is made
    once per test process: the 15 nominal runs of test_loop's convergence test are 15 of the
    51 that test_lockstep_engine's full-duration test compares the engine with (30 s each)."""
    from twmr_mj import loop, scenario

    done: dict[tuple[str, str], Any] = {}

    def get(name: str, controller: str) -> Any:
        key = (name, controller)
        if key not in done:
            sc = scenario.load(name, [f"controller={controller}"])
            try:
                done[key] = loop.run(sc, trace_every=FULL_RUN_TRACE_EVERY)
            except loop.RunDiverged as exc:
                assert exc.result is not None
                done[key] = exc.result
        return done[key]

    return get


@pytest.fixture(scope="session")
def validation_suite() -> Callable[[str], Any]:
    """``get(model)``: ``validation.run_suite(model=model)`` with every other argument at its
    default, once per test process (the precise and the simplified suites are each read by
    tests/validation/test_cross_check.py and by test_run_figures.py's README-block test)."""
    from twmr_mj import validation

    done: dict[str, Any] = {}

    def get(model: str) -> Any:
        if model not in done:
            done[model] = validation.run_suite(model=model)  # type: ignore[arg-type]
        return done[model]

    return get


def pytest_terminal_summary(terminalreporter: pytest.TerminalReporter) -> None:
    """Print how many bad inputs the property-based suite tried and how many were clean."""
    import sys

    module = sys.modules.get("tests.test_bad_input_fuzz") or sys.modules.get(
        "test_bad_input_fuzz")
    if module is not None and module.COUNTS["tried"]:
        c = module.COUNTS
        terminalreporter.write_line(
            f"bad-input suite: {c['tried']} bad inputs tried, {c['clean']} gave a clean "
            "one-line error (exit 2, nothing written)")
