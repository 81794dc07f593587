"""Plug-in controllers (twmr_mj.plugins): a throwaway package registered through the entry-point
group, run through the CLI; bad paths and classes are one-line errors with exit 2; the batch
engine routes plug-in tasks to the scalar loop; the Actuator against the motor model."""

from __future__ import annotations

import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from twmr_mj import analytic, loop, plugins, scenario
from twmr_mj.actuator import Actuator, traction_limit
from twmr_mj.params import RobotParams

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "pure_pursuit"

TOY = '''
class Toy:
    """A PD-ish inner loop on the nominal model (the test's throwaway plug-in)."""

    def __init__(self, *, dt, model, k_v=20.0, k_w=20.0):
        self.k_v, self.k_w, self.R, self.L = k_v, k_w, model.R, model.L
        self.m, self.I = model.m, model.I
        self.saturated = 0

    def torque(self, v_c, w_c, v_c_dot, w_c_dot, v, w):
        a = v_c_dot + self.k_v * (v_c - v)
        alpha = w_c_dot + self.k_w * (w_c - w)
        total, diff = self.R * self.m * a, self.R * self.I * alpha / self.L
        return 0.5 * (total + diff), 0.5 * (total - diff)

    def notify_saturation(self, saturated):
        self.saturated += saturated


class NoTorque:
    def __init__(self, *, dt, model):
        pass

    def notify_saturation(self, saturated):
        pass
'''


@pytest.fixture(scope="module")
def site(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A site folder holding an installed package ``toyctl`` that declares one entry point
    (what pip writes: the module and a .dist-info with METADATA and entry_points.txt)."""
    d = tmp_path_factory.mktemp("site")
    (d / "toyctl.py").write_text(TOY, encoding="utf-8")
    info = d / "toyctl-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: toyctl\nVersion: 0.1\n",
                                   encoding="utf-8")
    (info / "entry_points.txt").write_text(
        f"[{plugins.ENTRY_POINT_GROUP}]\ntoy = toyctl:Toy\n", encoding="utf-8")
    return d


def cli(*args: str, site: Path | None = None, cwd: Path) -> subprocess.CompletedProcess[str]:
    env = dict(os.environ)
    extra = [str(p) for p in (site, EXAMPLE) if p is not None]
    env["PYTHONPATH"] = os.pathsep.join([*extra, env.get("PYTHONPATH", "")])
    return subprocess.run([sys.executable, "-m", "twmr_mj.cli", *args], capture_output=True,
                          text=True, cwd=cwd, env=env, timeout=600)


def one_line_exit_2(proc: subprocess.CompletedProcess[str]) -> str:
    assert proc.returncode == 2, proc.stderr
    assert proc.stdout == ""
    lines = proc.stderr.splitlines()
    assert len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr
    return lines[0]


def test_an_installed_plugin_is_listed_and_runs_by_name(site: Path, tmp_path: Path) -> None:
    listed = cli("list", "--controllers", site=site, cwd=tmp_path)
    assert listed.returncode == 0, listed.stderr
    rows = {line.split()[0]: line for line in listed.stdout.splitlines()[1:]}
    assert list(rows)[:3] == ["bsmc", "bfsmc", "pi"]
    assert "toy" in rows and "toyctl:Toy" in rows["toy"]
    run = cli("scenario", "circle", "--duration", "2", "--controller", "toy", "--json",
              "--set", "gains.toy.k_v=15", site=site, cwd=tmp_path)
    assert run.returncode == 0, run.stderr
    import json

    doc = json.loads(run.stdout)
    assert doc["controller"] == "toy" and doc["completed"] is True
    assert 0 < doc["metrics"]["iae"] < 0.5


def test_compare_runs_installed_plugins_beside_the_builtins(site: Path, tmp_path: Path) -> None:
    proc = cli("compare", "circle", "--duration", "2", "--controller",
               "twmr_pure_pursuit:PurePursuit", site=site, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    names = [line.split(" (ours)")[0] for line in proc.stdout.splitlines() if "(ours)" in line]
    assert names == ["bsmc", "bfsmc", "pi", "toy", "twmr_pure_pursuit:PurePursuit"]


@pytest.mark.parametrize(("controller", "expect"), [
    ("no_such_pkg.mod:Ctl", ["'no_such_pkg.mod:Ctl'", "cannot import 'no_such_pkg.mod'"]),
    ("toyctl:Missing", ["'toyctl:Missing'", "no attribute 'Missing'"]),
    ("toyctl:NoTorque", ["'toyctl:NoTorque'", "does not implement the controller protocol",
                         "torque"]),
    ("nope", ["invalid choice: 'nope'", "toy"]),
])
def test_bad_controller_on_the_command_line(site: Path, tmp_path: Path, controller: str,
                                            expect: list[str]) -> None:
    line = one_line_exit_2(cli("scenario", "circle", "--controller", controller, site=site,
                               cwd=tmp_path))
    for part in expect:
        assert part in line, line


def test_bad_controller_in_a_scenario_file(site: Path, tmp_path: Path) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text('controller = "toyctl:NoTorque"\n', encoding="utf-8")
    line = one_line_exit_2(cli("scenario", str(bad), site=site, cwd=tmp_path))
    assert str(bad) in line and "'controller'" in line and "torque" in line
    gains = tmp_path / "gains.toml"
    gains.write_text('controller = "toy"\n[gains.toy]\nk_q = 1.0\n', encoding="utf-8")
    line = one_line_exit_2(cli("scenario", str(gains), site=site, cwd=tmp_path))
    assert str(gains) in line and "k_q" in line


def test_a_plugin_by_path_in_process_matches_its_own_arithmetic() -> None:
    sys.path.insert(0, str(EXAMPLE))
    try:
        sc = scenario.load("spiral", ['controller="twmr_pure_pursuit:PurePursuit"',
                                      "duration=3", "gains.PurePursuit.k_x=2.5"])
        assert dict(sc.gains["PurePursuit"]) == {"k_x": 2.5}
        a = loop.run(sc, trace_every=0.01)
        b = loop.run(sc, trace_every=0.01)
        assert a.status == "completed" and a.metrics == b.metrics  # deterministic
        assert np.all(a.trace["s1"] == 0.0)  # no surfaces: the frame fields read 0
        with pytest.raises(scenario.ScenarioError, match=r"gains\.bmsc"):  # typos still caught
            scenario.load("spiral", ["gains.bmsc.k_v=1"])
    finally:
        sys.path.remove(str(EXAMPLE))


def test_batch_engine_routes_plugin_tasks_to_the_scalar_loop() -> None:
    from twmr_mj.tuning import batch

    sys.path.insert(0, str(EXAMPLE))
    try:
        base = scenario.load("circle", ["duration=1"]).as_dict()
        tasks = [batch.RunTask({**base, "controller": c}, tag=c)
                 for c in ("bsmc", "twmr_pure_pursuit:PurePursuit", "bfsmc")]
        seen: dict[int, str] = {}
        with batch.open_executor(1) as pool:
            outs = batch.map_outcomes(pool, tasks, engine="batch",
                                      on_result=lambda i, o: seen.__setitem__(i, o.tag))
        assert [o.tag for o in outs] == [t.tag for t in tasks]
        assert seen == {i: t.tag for i, t in enumerate(tasks)}
        for task, out in zip(tasks, outs, strict=True):
            want = batch.run_task(task).metrics
            assert {k: float(v).hex() for k, v in out.metrics.items()} == \
                {k: float(v).hex() for k, v in want.items()}  # bit for bit (nan == nan)
    finally:
        sys.path.remove(str(EXAMPLE))


@pytest.mark.parametrize("phi_dot", [-40.0, 0.0, 3.3, 25.0])
@pytest.mark.parametrize("tau", [-1.5, -0.2, 0.0, 0.7, 2.5])
def test_actuator_voltage_is_the_motor_model_inverse(tau: float, phi_dot: float) -> None:
    p = RobotParams()
    act = Actuator(p)
    ctrl, qfrc = [0.0, 0.0], [0.0] * 8
    drive = act.driver(ctrl, qfrc, 6, 7)
    tau_r, tau_l, vr, vl, sat = drive(tau, -tau, phi_dot, -phi_dot, 0.0)
    assert (vr, vl) == (ctrl[0], ctrl[1])
    want_r = analytic.motor_voltage(tau, phi_dot, p)
    assert act.voltage(tau, phi_dot) == pytest.approx(want_r, rel=1e-13, abs=1e-13)
    if abs(want_r) <= p.supply_voltage:
        assert not sat and (tau_r, tau_l) == (tau, -tau)
        assert ctrl[0] == pytest.approx(want_r, rel=1e-13, abs=1e-13)
        assert ctrl[1] == pytest.approx(analytic.motor_voltage(-tau, -phi_dot, p), rel=1e-13,
                                        abs=1e-13)
    else:  # clipped to the supply; the torque reported is what that voltage delivers
        assert sat and abs(ctrl[0]) == p.supply_voltage
        assert tau_r == pytest.approx(analytic.motor_torque(ctrl[0], phi_dot, p), abs=1e-12)
        assert act.saturated_steps == 1 and act.saturated_right == 1
    assert qfrc == [0.0] * 8  # voltage mode never writes joint torques


def test_actuator_weak_motor_and_torque_mode() -> None:
    p = RobotParams()
    weak = Actuator(p, voltage_limit=(6.0, None))
    ctrl = [0.0, 0.0]
    drive = weak.driver(ctrl, [0.0] * 8, 6, 7)
    _, _, vr, vl, sat = drive(2.0, 0.01, 0.0, 0.0, 0.0)
    assert sat and vr == 6.0 and abs(vl) < p.supply_voltage
    assert (weak.saturated_right, weak.saturated_left) == (1, 0)
    lim = traction_limit(p)
    assert lim == pytest.approx(1.0 * p.m * 9.81 * (1 - p.d / p.caster_x) / 2 * p.R)
    ideal = Actuator(p, torque_mode=True, torque_limit=lim)
    qfrc = [0.0] * 8
    tau_r, tau_l, vr, vl, sat = ideal.driver([9.0, 9.0], qfrc, 6, 7)(5.0, -0.5, 1.0, 1.0, 0.1)
    assert (tau_r, tau_l, vr, vl, sat) == (lim, -0.5, 0.0, 0.0, True)
    assert qfrc[6] == lim + 0.1 and qfrc[7] == -0.5 + 0.1
    free = Actuator(p, torque_mode=True).driver([0.0, 0.0], qfrc, 6, 7)(50.0, 0.0, 0, 0, 0)
    assert free[0] == 50.0 and not free[4] and math.isinf(Actuator(p).tau_max)


def test_run_result_status_and_raise_compat() -> None:
    sc = scenario.load("spiral", ["duration=4", "faults.nan_at=1.0"])
    result = loop.run(sc, raise_on_stop=False)
    assert result.status == "stopped" and not result.completed
    assert result.t_stop == pytest.approx(1.0) and "non-finite" in result.stop_reason
    assert result.message.startswith("run stopped at t = 1.000 s: non-finite")
    with pytest.raises(loop.RunDiverged) as info:
        loop.run(sc)
    assert str(info.value) == result.message and info.value.result is not None
    assert info.value.result.metrics == result.metrics
    ok = loop.run(scenario.load("spiral", ["duration=0.5"]), raise_on_stop=False)
    assert ok.status == "completed" and ok.message == "" and ok.raise_for_status() is ok
