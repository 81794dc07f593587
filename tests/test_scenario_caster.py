"""A scenario chooses the caster (issue 19): the ``[caster]`` table, declared in the schema,
reaching the MuJoCo plant, round-tripping, refused with one line naming the key."""

from __future__ import annotations

from pathlib import Path

import pytest

from twmr_mj import loop, scenario, scenario_schema
from twmr_mj.cli import main
from twmr_mj.params import RobotParams
from twmr_mj.scenario import ScenarioError


def test_schema_declares_every_caster_key_with_type_unit_and_range() -> None:
    keys = {k.path: k for k in scenario_schema.SCHEMA if k.path.startswith("caster")}
    assert set(keys) == {"caster", "caster.kind", "caster.trail", "caster.mount_height",
                         "caster.fork_drop", "caster.mass", "caster.rolling_resistance",
                         "caster.swivel_damping"}
    assert keys["caster.kind"].rule.accepts("swivel") and not keys["caster.kind"].rule.accepts(
        "omni")
    assert keys["caster.trail"].unit == "m" and keys["caster.swivel_damping"].unit == \
        "N m s/rad"
    assert not keys["caster.rolling_resistance"].rule.accepts(-0.01)
    # every key's default is the robot's own (the thesis's: the ball), said in its doc
    assert "caster" not in scenario_schema.DEFAULTS


def test_no_caster_table_is_the_scenario_as_before() -> None:
    sc = scenario.load("circle")
    assert sc.plant_params() == RobotParams() == sc.nominal_params()
    assert "caster" not in sc.as_dict()


def test_a_swivel_caster_reaches_the_plant_and_round_trips() -> None:
    sc = scenario.load("circle", ['caster.kind="swivel"', "caster.trail=0.05",
                                  "caster.rolling_resistance=0.02", "plant_change.m=11.0"])
    p = sc.plant_params()
    assert (p.caster, p.caster_trail, p.caster_rolling_resistance, p.m) == \
        ("swivel", 0.05, 0.02, 11.0)
    assert sc.nominal_params().caster == "swivel" and sc.nominal_params().m == 10.0
    assert sc.as_dict()["caster"] == {"kind": "swivel", "trail": 0.05,
                                      "rolling_resistance": 0.02}
    assert scenario.from_dict(sc.as_dict(), "again") == sc.__class__(
        **{**sc.__dict__, "source": "again"})


def test_the_swivel_caster_changes_a_closed_loop_run() -> None:
    """Same scenario, 2 s, ball vs swivel: the runs differ (the plant was built with it) and
    both complete without MuJoCo warnings."""
    runs = [loop.run(scenario.load("circle", ["duration=2.0", "controller=\"bsmc\"", *extra]))
            for extra in ([], ['caster.kind="swivel"'])]
    assert all(r.completed and r.counts["mujoco_warnings"] == 0 for r in runs)
    assert runs[0].metrics["iae"] != runs[1].metrics["iae"]


@pytest.mark.parametrize(("override", "expected"), [
    ("caster.trail=-0.01", "key 'caster.trail' = -0.01"),
    ('caster.kind="omni"', "key 'caster.kind'"),
    ("caster.mount_height=0.09", "caster.mount_height (RobotParams.caster_mount_height)"),
])
def test_bad_caster_keys_are_one_line_naming_the_key(override: str, expected: str) -> None:
    with pytest.raises(ScenarioError) as info:
        scenario.load("circle", ['caster.kind="swivel"', override])
    assert expected in str(info.value) and "\n" not in str(info.value)


def test_bad_caster_in_the_cli_exits_2_with_one_line(
        capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    code = main(["scenario", "circle", "--duration", "0.1", "--set", 'caster.kind="swivel"',
                 "--set", "caster.mount_height=0.09"])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1
    assert "caster.mount_height" in err and "not touch the floor" in err


def test_the_study_takes_the_swivel_caster_as_a_plant_variant() -> None:
    """``twmr-mj study --set caster.kind='"swivel"'``: every planned run carries the caster
    (planning only; the runs are the scenario's)."""
    from twmr_mj.study import core

    cfg = core.StudyConfig(experiments=("circle",), overrides=('caster.kind="swivel"',),
                           quick=True, pareto=False, discretisation=False).validate()
    tasks = core.plan_study(cfg).tasks
    assert tasks and all(t.scenario["caster"] == {"kind": "swivel"} for t in tasks)
    assert scenario.from_dict(tasks[0].scenario, "task").plant_params().caster == "swivel"
