"""Scenario files: every shipped file loads, defaults merge, ``--set`` overrides, bad input.

Library level and fast (no simulation). Each bad input must raise ``ScenarioError`` whose
message is one line naming the file, the dotted key and what was expected.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import pytest

from twmr_mj import scenario as scenario_mod
from twmr_mj.scenario import DEFAULTS, SCENARIO_DIR, Scenario, ScenarioError, load

NOMINAL = ("circle", "infinity", "spiral", "square", "stair")
SHIPPED = sorted(SCENARIO_DIR.glob("*.toml"))


def write(tmp_path: Path, text: str, name: str = "case.toml") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def assert_one_line(exc: pytest.ExceptionInfo[ScenarioError], *parts: str) -> str:
    msg = str(exc.value)
    assert "\n" not in msg and "\r" not in msg, f"message is not one line: {msg!r}"
    for part in parts:
        assert part in msg, f"{part!r} not in {msg!r}"
    return msg


# --- the shipped scenarios ----------------------------------------------------------------------


def test_the_five_nominal_scenarios_are_shipped() -> None:
    assert set(NOMINAL) <= set(scenario_mod.list_scenarios())
    assert scenario_mod.list_scenarios() == sorted(p.stem for p in SHIPPED)


@pytest.mark.parametrize("path", SHIPPED, ids=[p.stem for p in SHIPPED])
def test_every_shipped_file_loads_by_path_and_by_name(path: Path) -> None:
    by_path = load(str(path))
    by_name = load(path.stem)
    assert isinstance(by_path, Scenario)
    assert by_path == by_name
    assert Path(by_name.source) == path
    assert by_path.name == path.stem
    assert by_path.trajectory in scenario_mod.references.REFERENCES
    assert by_path.controller in scenario_mod.CONTROLLERS
    assert by_path.estimator in scenario_mod.ESTIMATORS
    assert by_path.duration > 0
    assert by_path.n_substeps >= 1
    assert len(by_path.pose_noise_std) == 3
    by_path.make_reference()  # the reference can be built


def test_infinity_keeps_its_trajectory_params() -> None:
    sc = load("infinity")
    assert dict(sc.trajectory_params) == {"rate": 0.25}


def test_scenario_is_frozen() -> None:
    sc = load("circle")
    with pytest.raises(dataclasses.FrozenInstanceError):
        sc.duration = 1.0  # type: ignore[misc]
    with pytest.raises(TypeError):
        sc.gains["bsmc"]["k_v"] = 1.0  # type: ignore[index]
    with pytest.raises(TypeError):
        sc.gains["bsmc"] = {}  # type: ignore[index]
    with pytest.raises(TypeError):
        sc.trajectory_params["radius"] = 2.0  # type: ignore[index]


# --- defaults -----------------------------------------------------------------------------------


def test_an_empty_file_is_all_defaults(tmp_path: Path) -> None:
    path = write(tmp_path, "")
    sc = load(str(path))
    assert sc.source == str(path)
    assert sc.as_dict() == DEFAULTS


def test_defaults_are_merged_into_partial_tables(tmp_path: Path) -> None:
    path = write(tmp_path, 'duration = 5\ncontroller = "bsmc"\n'
                           "[gains.bsmc]\nk_v = 7\n"
                           "[initial_offset]\ny = 0.3\n")
    sc = load(str(path))
    assert sc.duration == 5.0 and isinstance(sc.duration, float)
    assert sc.controller == "bsmc"
    # the key given, the rest of its table from DEFAULTS
    assert sc.gains["bsmc"]["k_v"] == 7.0
    for k, v in DEFAULTS["gains"]["bsmc"].items():
        if k != "k_v":
            assert sc.gains["bsmc"][k] == v
    for table in ("backstepping", "bfsmc", "pi"):
        assert dict(sc.gains[table]) == DEFAULTS["gains"][table]
    assert sc.initial_offset == (DEFAULTS["initial_offset"]["x"], 0.3,
                                 DEFAULTS["initial_offset"]["theta"])
    assert sc.trajectory == DEFAULTS["trajectory"]
    assert sc.pose_noise_std == tuple(DEFAULTS["sensors"]["pose_noise_std"])
    assert sc.max_error == DEFAULTS["limits"]["max_error"]


def test_loading_does_not_change_defaults(tmp_path: Path) -> None:
    import copy

    before = copy.deepcopy(DEFAULTS)
    path = write(tmp_path, "[gains.bsmc]\nk_v = 7\n[sensors]\npose_noise_std = [1, 1, 1]\n")
    load(str(path), ["gains.pi.kp_v=3", "timing.control_dt=0.002"])
    load("circle", ["sensors.pose_noise_std=[0.5,0.5,0.5]"])
    assert before == DEFAULTS


def test_timing_gives_the_substep_count(tmp_path: Path) -> None:
    path = write(tmp_path, "[timing]\nphysics_dt = 0.001\ncontrol_dt = 0.003\n"
                           "[sensors]\npose_rate = 100\n")
    sc = load(str(path))
    assert sc.n_substeps == 3
    assert sc.control_dt == 0.003


def test_boundary_values_are_accepted(tmp_path: Path) -> None:
    path = write(tmp_path, "seed = 0\n"
                           "[timing]\nphysics_dt = 0.001\ncontrol_dt = 0.01\n"
                           "[sensors]\npose_rate = 100\npose_noise_std = [0, 0, 0]\n"
                           "encoder_noise_std = 0\n"
                           "[gains.pi]\nki_v = 0\nki_w = 0\n"
                           "[ekf]\ngate = 0\n"
                           "[initial_offset]\nx = -1\ny = 0\ntheta = -3\n")
    sc = load(str(path))
    assert sc.pose_rate == 100.0  # == 1/control_dt is allowed
    assert sc.pose_noise_std == (0.0, 0.0, 0.0)
    assert sc.gains["pi"]["ki_v"] == 0.0
    assert sc.initial_offset == (-1.0, 0.0, -3.0)


def test_as_dict_round_trips() -> None:
    sc = load("infinity", ["seed=4"])
    assert scenario_mod.from_dict(sc.as_dict(), sc.source) == sc


# --- --set overrides ----------------------------------------------------------------------------


def test_overrides_with_toml_values() -> None:
    base = load("spiral")
    bsmc = load("spiral", ['controller="bsmc"'])  # picks up the tuned BSMC gains file
    sc = load("spiral", ["gains.bsmc.k_v=3", 'controller="bsmc"'])
    assert sc.controller == "bsmc"
    assert sc.gains["bsmc"]["k_v"] == 3.0
    assert sc.gains["bsmc"]["k_w"] == bsmc.gains["bsmc"]["k_w"]
    assert sc.trajectory == "spiral" and sc.duration == base.duration
    assert base.controller == "bfsmc"


def test_overrides_with_bare_words() -> None:
    sc = load("spiral", ["controller=bsmc", "estimator=truth", "plant = torque"])
    assert (sc.controller, sc.estimator, sc.plant) == ("bsmc", "truth", "torque")


def test_overrides_lists_numbers_and_later_wins() -> None:
    sc = load("circle", ["sensors.pose_noise_std=[0.05,0.05,0.05]", "seed=3", "duration=2",
                         "duration=4", "trajectory_params.radius=2"])
    assert sc.pose_noise_std == (0.05, 0.05, 0.05)
    assert sc.seed == 3 and isinstance(sc.seed, int)
    assert sc.duration == 4.0
    assert sc.make_reference().radius == 2.0  # type: ignore[attr-defined]


def test_override_of_a_key_the_file_sets(tmp_path: Path) -> None:
    path = write(tmp_path, "[gains.bsmc]\nk_v = 7\nk_w = 8\n")
    sc = load(str(path), ["gains.bsmc.k_v=1.5"])
    assert sc.gains["bsmc"]["k_v"] == 1.5
    assert sc.gains["bsmc"]["k_w"] == 8.0


@pytest.mark.parametrize(("override", "key", "expect"), [
    ("gains.bsmc.kv=3", "gains.bsmc.kv", "gains.bsmc.k_v"),
    ("gains.bsmc.k_v=true", "gains.bsmc.k_v", "number > 0"),
    ("gains.bsmc.k_v=-1", "gains.bsmc.k_v", "> 0"),
    ("duration=0", "duration", "> 0"),
    ("duration=inf", "duration", "finite"),
    ("duration=long", "duration", "number"),
    ("seed=1.5", "seed", "integer"),
    ("controller=nope", "controller", "bsmc, bfsmc, pi"),
    ("sensors.pose_noise_std=[1,2]", "sensors.pose_noise_std", "3"),
    ("timing.control_dt=0.0015", "timing.control_dt", "multiple"),
    ("sensors.pose_rate=5000", "sensors.pose_rate", "1/control_dt"),
    ("nosuchkey=1", "nosuchkey", "expected one of"),
])
def test_bad_overrides_are_rejected(override: str, key: str, expect: str) -> None:
    with pytest.raises(ScenarioError) as exc:
        load("spiral", [override])
    assert_one_line(exc, str(SCENARIO_DIR / "spiral.toml"), f"'{key}'", expect)


@pytest.mark.parametrize("override", ["nokey", "=3", "gains.bsmc"])
def test_override_without_key_value(override: str) -> None:
    with pytest.raises(ScenarioError) as exc:
        load("spiral", [override])
    assert_one_line(exc, "KEY=VALUE")


def test_override_into_a_non_table() -> None:
    with pytest.raises(ScenarioError) as exc:
        load("spiral", ["name.x=1"])
    assert_one_line(exc, "name")


# --- bad files ----------------------------------------------------------------------------------

BAD_FILES = [
    # (id, file text, dotted key, expectation)
    ("unknown-top-level", "speed = 3\n", "speed", "expected one of"),
    ("unknown-nested", "[gains.bsmc]\nkv = 3\n", "gains.bsmc.kv", "gains.bsmc.k_v"),
    ("unknown-table", "[gains.lqr]\nk = 3\n", "gains.lqr", "gains.bfsmc"),
    ("duration-string", 'duration = "long"\n', "duration", "a finite number > 0"),
    ("seed-float", "seed = 1.5\n", "seed", "an integer >= 0"),
    ("seed-negative", "seed = -1\n", "seed", "an integer >= 0"),
    ("seed-bool", "seed = true\n", "seed", "an integer >= 0"),
    ("gain-bool", "[gains.bsmc]\nk_v = true\n", "gains.bsmc.k_v", "a finite number > 0"),
    ("gain-negative", "[gains.bsmc]\nk_v = -2.0\n", "gains.bsmc.k_v", "a finite number > 0"),
    ("gain-zero", "[gains.backstepping]\nk1 = 0\n", "gains.backstepping.k1", "> 0"),
    ("pi-ki-negative", "[gains.pi]\nki_v = -1\n", "gains.pi.ki_v", ">= 0"),
    ("duration-zero", "duration = 0\n", "duration", "a finite number > 0"),
    ("duration-negative", "duration = -5.0\n", "duration", "a finite number > 0"),
    ("duration-inf", "duration = inf\n", "duration", "finite"),
    ("duration-nan", "duration = nan\n", "duration", "finite"),
    ("gain-inf", "[gains.bfsmc]\nk_u_v = inf\n", "gains.bfsmc.k_u_v", "finite"),
    ("offset-nan", "[initial_offset]\ntheta = nan\n", "initial_offset.theta", "finite"),
    ("offset-minus-inf", "[initial_offset]\nx = -inf\n", "initial_offset.x", "finite"),
    ("max-error-inf", "[limits]\nmax_error = inf\n", "limits.max_error", "finite"),
    ("ekf-nan", "[ekf]\nsigma_v = nan\n", "ekf.sigma_v", "finite"),
    ("control-dt-not-multiple", "[timing]\nphysics_dt = 0.001\ncontrol_dt = 0.0015\n",
     "timing.control_dt", "integer multiple of timing.physics_dt"),
    ("control-dt-below-physics", "[timing]\nphysics_dt = 0.002\ncontrol_dt = 0.001\n",
     "timing.control_dt", "integer multiple of timing.physics_dt"),
    ("physics-dt-zero", "[timing]\nphysics_dt = 0\n", "timing.physics_dt", "> 0"),
    ("pose-rate-too-high", "[sensors]\npose_rate = 2000\n", "sensors.pose_rate",
     "1/control_dt"),
    ("pose-rate-too-high-slow-control",
     "[timing]\nphysics_dt = 0.001\ncontrol_dt = 0.01\n[sensors]\npose_rate = 101\n",
     "sensors.pose_rate", "1/control_dt"),
    ("pose-rate-zero", "[sensors]\npose_rate = 0\n", "sensors.pose_rate", "> 0"),
    ("unknown-trajectory", 'trajectory = "hexagon"\n', "trajectory",
     "circle, infinity, stair, spiral, square"),
    ("trajectory-number", "trajectory = 3\n", "trajectory", "one of"),
    ("unknown-controller", 'controller = "lqr"\n', "controller", "bsmc, bfsmc, pi"),
    ("unknown-estimator", 'estimator = "ukf"\n', "estimator", "ekf, measurement, truth"),
    ("unknown-plant", 'plant = "hydraulic"\n', "plant", "voltage, torque"),
    ("negative-radius", 'trajectory = "circle"\n[trajectory_params]\nradius = -1.0\n',
     "trajectory_params", "radius"),
    ("inf-radius", 'trajectory = "circle"\n[trajectory_params]\nradius = inf\n',
     "trajectory_params", "radius"),
    ("unknown-trajectory-param", 'trajectory = "spiral"\n[trajectory_params]\nradius = 1\n',
     "trajectory_params", "radius"),
    ("trajectory-params-not-table", "trajectory_params = 3\n", "trajectory_params", "table"),
    ("table-not-table", "gains = 3\n", "gains", "table"),
    ("pose-noise-short", "[sensors]\npose_noise_std = [0.1, 0.1]\n",
     "sensors.pose_noise_std", "a list of 3 finite numbers >= 0"),
    ("pose-noise-long", "[sensors]\npose_noise_std = [0.1, 0.1, 0.1, 0.1]\n",
     "sensors.pose_noise_std", "a list of 3 finite numbers >= 0"),
    ("pose-noise-negative", "[sensors]\npose_noise_std = [0.1, -0.1, 0.1]\n",
     "sensors.pose_noise_std", "a list of 3 finite numbers >= 0"),
    ("pose-noise-scalar", "[sensors]\npose_noise_std = 0.1\n",
     "sensors.pose_noise_std", "a list of 3 finite numbers >= 0"),
    ("pose-noise-nan", "[sensors]\npose_noise_std = [0.1, nan, 0.1]\n",
     "sensors.pose_noise_std", "a list of 3 finite numbers >= 0"),
    ("pose-noise-bool", "[sensors]\npose_noise_std = [0.1, true, 0.1]\n",
     "sensors.pose_noise_std", "a list of 3 finite numbers >= 0"),
]


@pytest.mark.parametrize(("text", "key", "expect"), [c[1:] for c in BAD_FILES],
                         ids=[c[0] for c in BAD_FILES])
def test_bad_file_is_rejected(tmp_path: Path, text: str, key: str, expect: str) -> None:
    path = write(tmp_path, text)
    with pytest.raises(ScenarioError) as exc:
        load(str(path))
    msg = assert_one_line(exc, str(path), expect)
    if key == "trajectory_params":
        assert "trajectory_params" in msg
    else:
        assert f"'{key}'" in msg


def test_scenario_error_is_a_value_error(tmp_path: Path) -> None:
    """Callers catch ValueError (the CLI, the study): every way in which a scenario can be
    wrong reaches them as a one-line ScenarioError that names where and which key."""
    path = write(tmp_path, "duration = -1.0\n")
    cases = [(lambda: load(str(path)), str(path), "'duration'"),
             (lambda: load("circle", ["duration=-1"]), "(with --set)", "'duration'"),
             (lambda: scenario_mod.from_dict({"duration": -1.0}, "here"), "here", "'duration'"),
             (lambda: load("circle", ["nokey=1"]), "(with --set)", "'nokey'")]
    for call, where, key in cases:
        with pytest.raises(ValueError) as exc:
            call()
        assert type(exc.value) is ScenarioError
        assert_one_line(exc, where, key)  # type: ignore[arg-type]


@pytest.mark.parametrize("text",
                         ["duration = = 3\n", "[gains\n", 'name = "open\n', "x = 1\nx = 2\n"],
                         ids=["double-equals", "open-table", "open-string", "duplicate-key"])
def test_malformed_toml(tmp_path: Path, text: str) -> None:
    path = write(tmp_path, text)
    with pytest.raises(ScenarioError) as exc:
        load(str(path))
    assert_one_line(exc, str(path), "TOML")


def test_unreadable_bytes(tmp_path: Path) -> None:
    path = tmp_path / "latin1.toml"
    path.write_bytes(b'name = "caf\xe9"\n')
    with pytest.raises(ScenarioError) as exc:
        load(str(path))
    assert_one_line(exc, str(path))


@pytest.mark.parametrize("name", ["missing.toml", "sub/missing", "missing_dir/x.toml"])
def test_missing_file(tmp_path: Path, name: str) -> None:
    path = str(tmp_path / name)
    with pytest.raises(ScenarioError) as exc:
        load(path)
    assert_one_line(exc, path, "no such scenario file")


def test_a_folder_is_not_a_scenario_file(tmp_path: Path) -> None:
    folder = tmp_path / "d.toml"
    folder.mkdir()
    with pytest.raises(ScenarioError) as exc:
        load(str(folder))
    assert_one_line(exc, str(folder))


def test_a_name_not_in_scenarios() -> None:
    with pytest.raises(ScenarioError) as exc:
        load("hexagon")
    msg = assert_one_line(exc, "hexagon", "no scenario of that name")
    for name in NOMINAL:
        assert name in msg


def test_overrides_are_checked_after_the_file(tmp_path: Path) -> None:
    # a bad file is reported even if --set would repair it
    path = write(tmp_path, "[gains.bsmc]\nk_v = -1\n")
    with pytest.raises(ScenarioError) as exc:
        load(str(path), ["gains.bsmc.k_v=1"])
    assert_one_line(exc, str(path), "'gains.bsmc.k_v'")
    # a good file with a bad override names the file and the key
    good = write(tmp_path, "duration = 3\n", "good.toml")
    with pytest.raises(ScenarioError) as exc:
        load(str(good), ["gains.bsmc.k_v=-1"])
    assert_one_line(exc, str(good), "'gains.bsmc.k_v'", "--set")


def test_numbers_become_floats(tmp_path: Path) -> None:
    path = write(tmp_path, "duration = 3\n[gains.bsmc]\nk_v = 2\n")
    sc = load(str(path))
    assert all(isinstance(v, float) for g in sc.gains.values() for v in g.values())
    assert isinstance(sc.duration, float) and math.isfinite(sc.duration)


# --- bugs found ---------------------------------------------------------------------------------


def test_unknown_key_with_newline_is_one_line(tmp_path: Path) -> None:
    path = write(tmp_path, '"bad\\nkey" = 1\n')
    with pytest.raises(ScenarioError) as exc:
        load(str(path))
    assert_one_line(exc, str(path), "key")


def test_duration_shorter_than_control_dt_is_rejected() -> None:
    with pytest.raises(ScenarioError) as exc:
        load("circle", ["duration=0.0001"])
    assert_one_line(exc, "'duration'")
