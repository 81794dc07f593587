"""Faults inside a run (issue 7): dropouts, outliers, a weak motor, a non-finite state, Ctrl-C."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import threading

import numpy as np
import pytest

from twmr_mj import loop, scenario

BASE = ["duration=8"]


def run(*extra: str) -> loop.RunResult:
    return loop.run(scenario.load("spiral", [*BASE, *extra]))


def test_dropout_window_leaves_the_ekf_predicting_and_is_counted() -> None:
    clean = run()
    gap = run("faults.dropout_start=3", "faults.dropout_end=6")
    assert gap.counts["dropped_measurements"] == 300  # 3 s at 100 Hz
    fused = lambda r: r.counts["ekf_updates"] + r.counts["ekf_rejected"]  # noqa: E731
    assert fused(gap) == fused(clean) - 300
    assert gap.counts["ekf_predict_only"] == clean.counts["ekf_predict_only"] + 300
    # dead reckoning on exact encoders over 3 s costs little
    assert gap.metrics["iae"] < 1.1 * clean.metrics["iae"]


def test_outliers_are_rejected_by_the_gate_and_counted() -> None:
    clean = run()
    bad = run("faults.outlier_probability=0.05", "faults.outlier_size=1.0")
    injected = bad.counts["outliers_injected"]
    assert injected > 20
    # 1 m against a 2 mm sensor: every outlier gated (plus the rare 3.3-sigma noise sample
    # the gate also drops, as in the clean run)
    assert injected <= bad.counts["ekf_rejected"] <= injected + clean.counts["ekf_rejected"] + 1
    assert bad.metrics["iae"] == pytest.approx(clean.metrics["iae"], rel=0.02)
    # what the gate protects is the estimate: with it the estimate stays at the sensor's mm
    # level; without it each outlier drags the estimate by K x 1 m (the steady Kalman gain K
    # is ~0.08 here: measured 8.4 cm)
    sets = [*BASE, "faults.outlier_probability=0.05", "faults.outlier_size=1.0"]
    est_error = {}
    for gate in ("16.27", "0"):
        tr = loop.run(scenario.load("spiral", [*sets, f"ekf.gate={gate}"]),
                      trace_every=0.001).trace
        est_error[gate] = float(np.max(np.hypot(tr["x_hat"] - tr["x"], tr["y_hat"] - tr["y"])))
    assert est_error["16.27"] < 0.01
    assert est_error["0"] > 0.05


def test_a_weak_motor_saturates_and_is_reported_per_wheel() -> None:
    weak = run("faults.voltage_limit_right=6")
    c = weak.counts
    assert c["saturated_steps_right"] > 10 * max(1, c["saturated_steps_left"])
    assert weak.metrics["saturation_time"] > 1.0


class Closing:
    rate = 10.0

    def __init__(self) -> None:
        self.closed: list[object] = []
        self.frames = 0

    def open(self, sc: object, plant: object) -> None:
        pass

    def write(self, frame: tuple[float, ...]) -> None:
        self.frames += 1

    def close(self, result: object) -> None:
        self.closed.append(result)


def test_non_finite_state_stops_with_time_reason_and_last_good_pose() -> None:
    sink = Closing()
    with pytest.raises(loop.RunDiverged) as info:
        loop.run(scenario.load("spiral", [*BASE, "faults.nan_at=2.5"]), recorders=[sink])
    err = info.value
    assert err.t == pytest.approx(2.5)
    assert "non-finite" in err.reason and "last good pose" in err.reason
    assert err.last_good is not None and all(map(lambda v: abs(v) < 10, err.last_good))
    assert len(sink.closed) == 1 and sink.closed[0] is err.result  # recorder finalised once
    assert err.result is not None and not err.result.completed
    assert sink.frames == 25  # 10 Hz over 2.5 s


READY_CLI = """
import sys
from twmr_mj import cli, loop

_run = loop.run


def run(sc, **kw):  # the CLI's loop.run, announcing its first control step on stderr
    outer = kw.get("progress")
    said = []

    def progress(fraction):
        if not said:
            said.append(1)
            sys.stderr.write("READY\\n")
            sys.stderr.flush()
        if outer is not None:
            outer(fraction)

    kw["progress"] = progress
    return _run(sc, **kw)


loop.run = run
sys.exit(cli.main(sys.argv[1:]))
"""
READY_TIMEOUT = 120.0
"""Seconds to wait for a child's readiness line (imports on a cold, busy machine)."""


def _default_sigint() -> None:
    """In the child before exec: Ctrl-C as a terminal gives it. A shell that starts a job in
    the background without job control (``cmd &`` in a script, nohup) leaves SIGINT ignored,
    the child inherits that, and Python then installs no KeyboardInterrupt handler at all."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _start(code: str, *args: str) -> subprocess.Popen[str]:
    return subprocess.Popen([sys.executable, "-c", code, *args], preexec_fn=_default_sigint,
                            stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def _wait_for_line(proc: subprocess.Popen[str], stream: str, want: str) -> list[str]:
    """Read the child's stdout or stderr until a line equal to want (the lines before it are
    returned); fail if the child ends or READY_TIMEOUT passes first."""
    pipe = getattr(proc, stream)
    assert pipe is not None
    seen: list[str] = []
    box: list[str] = []

    def read() -> None:
        for line in pipe:
            if line.strip() == want:
                box.append(line)
                return
            seen.append(line)

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    reader.join(READY_TIMEOUT)
    assert box, (f"no {want!r} line on {stream} within {READY_TIMEOUT} s "
                 f"(exit code {proc.poll()}): {''.join(seen)[-2000:]}")
    return seen


def _reap(proc: subprocess.Popen[str]) -> None:
    """In finally: a child that is still running (a failed test) is killed, never left."""
    if proc.poll() is None:
        proc.kill()
    proc.communicate(timeout=30)


def test_ctrl_c_prints_partial_metrics_and_exits_130() -> None:
    proc = _start(READY_CLI, "scenario", "spiral", "--duration", "3000", "--json")
    try:
        before = _wait_for_line(proc, "stderr", "READY")
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=60)
        err = "".join(before) + err
        assert proc.returncode == 130, err
        doc = json.loads(out)
        assert doc["completed"] is False and doc["stop_reason"] == loop.INTERRUPTED
        assert doc["metrics"]["iae"] > 0
        assert "Traceback" not in err
    finally:
        _reap(proc)


def test_ctrl_c_during_compare_prints_what_ran_and_exits_130() -> None:
    proc = _start(READY_CLI, "compare", "spiral", "--duration", "3000")
    try:
        before = _wait_for_line(proc, "stderr", "READY")
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=60)
        err = "".join(before) + err
        assert proc.returncode == 130, err
        assert "bsmc (ours)" in out and "(partial)" in out
        assert "bfsmc (ours)" not in out  # the remaining runs were skipped
        assert "Traceback" not in err
    finally:
        _reap(proc)


SLOW_CLOSE = """
import sys, time
from twmr_mj import loop, scenario

class SlowClose:
    rate = 10.0
    said = False
    def open(self, sc, plant): pass
    def write(self, frame):
        if not self.said:  # the first frame: the run's loop (and its Ctrl-C handling) is on
            self.said = True
            print("ready", flush=True)
    def close(self, result):
        print("closing", flush=True)
        time.sleep(30)

try:
    loop.run(scenario.load("spiral", ["duration=3000"]), recorders=[SlowClose()])
except loop.RunInterrupted:
    sys.exit(130)
"""


def test_a_second_ctrl_c_exits_at_once() -> None:
    proc = _start(SLOW_CLOSE)
    try:
        _wait_for_line(proc, "stdout", "ready")
        proc.send_signal(signal.SIGINT)  # first: the loop stops, the recorder starts closing
        _wait_for_line(proc, "stdout", "closing")
        proc.send_signal(signal.SIGINT)  # second: no waiting for the 30 s close
        proc.wait(timeout=10)
        # killed by the signal itself: a close that ran to its end would exit 130 instead
        assert proc.returncode == -signal.SIGINT
    finally:
        _reap(proc)


def test_the_sigint_handler_is_restored_after_an_interrupted_run() -> None:
    class Interrupts:
        rate = 10.0

        def open(self, sc: object, plant: object) -> None: ...

        def write(self, frame: tuple[float, ...]) -> None:
            if frame[0] >= 0.5:
                raise KeyboardInterrupt

        def close(self, result: object) -> None:
            assert signal.getsignal(signal.SIGINT) is signal.SIG_DFL  # second Ctrl-C: exit

    before = signal.getsignal(signal.SIGINT)
    with pytest.raises(loop.RunInterrupted) as info:
        loop.run(scenario.load("spiral", ["duration=5"]), recorders=[Interrupts()])
    assert info.value.t == pytest.approx(0.5)
    assert signal.getsignal(signal.SIGINT) is before
