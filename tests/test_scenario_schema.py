"""The scenario schema (twmr_mj.scenario_schema): one table gives every key's type, range,
default, unit and meaning; DEFAULTS, the validator and ``twmr-mj list --keys`` are made from it.

The oracle for the defaults is a literal copy of the hand-written ``DEFAULTS`` that
``scenario.py`` had before the schema (pasted before the change).
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import re
from pathlib import Path
from typing import Any

import pytest

from twmr_mj import checks, cli, scenario, scenario_schema
from twmr_mj.scenario import ScenarioError, load
from twmr_mj.scenario_schema import ABSENT, SCHEMA, TREE, UNITLESS, Key, leaf_keys

# scenario.py's DEFAULTS as written by hand before the schema (commit 8dfc07c), verbatim
TODAY_DEFAULTS: dict[str, Any] = {
    "name": "unnamed",
    "description": "",
    "trajectory": "circle",
    "duration": 30.0,
    "controller": "bfsmc",
    "estimator": "ekf",
    "plant": "voltage",
    "scene": "plain",  # issue 16: the arena is models/twmr/arena.xml
    "seed": 0,
    "trajectory_params": {},
    "initial_offset": {"x": -0.1, "y": 0.1, "theta": 0.2},
    "timing": {"physics_dt": 0.001, "control_dt": 0.001},
    "gains": {
        "backstepping": {"k1": 3.0, "k2": 10.0, "k3": 4.0},
        "bsmc": {"beta_v": 10.0, "beta_w": 10.0, "k_v": 2.0, "k_w": 4.0, "alpha": 0.05},
        "bfsmc": {"beta_v": 10.0, "beta_w": 10.0, "k_s_v": 10.0, "k_sdot_v": 0.01,
                  "k_u_v": 3.0, "k_s_w": 10.0, "k_sdot_w": 0.01, "k_u_w": 5.0},
        "pi": {"kp_v": 20.0, "ki_v": 100.0, "kp_w": 20.0, "ki_w": 100.0},
        # issue 17: the adaptation laws on top of [gains.bsmc] / [gains.bfsmc]
        **{c: {"gamma_v": 2.0, "gamma_w": 2.0, "eps_v": 0.02, "eps_w": 0.02,
               "k_min_ratio": 0.25, "k_max_ratio": 4.0} for c in ("absmc", "abfsmc")},
    },
    "sensors": {"pose_rate": 100.0, "pose_noise_std": [0.002, 0.002, 0.002],
                "encoder_noise_std": 0.0, "noise_power": 0.0, "noise_sample_time": 0.001,
                # issue 16: the robot's own sensors (twmr_mj.sensors)
                "encoder": {"lines": 500, "gear_ratio": 2.0},
                "imu": {"rate": 200.0, "gyro_noise_density": 0.014 * math.pi / 180,
                        "gyro_bias_std": 0.05 * math.pi / 180, "gyro_bias_walk": 4e-5,
                        "accel_noise_density": 160e-6 * 9.80665,
                        "accel_bias_std": 5e-3 * 9.80665},
                "lidar": {"rays": 360, "rate": 10.0, "max_range": 12.0, "min_range": 0.15,
                          "range_noise": 0.01, "dropout_probability": 0.02}},
    "ekf": {"sigma_v": 0.01, "sigma_w": 0.02, "gate": 16.27, "reacquire_after": 20},
    # issue 16: the fused estimator (twmr_mj.localisation.fused)
    "fused": {"k_dist": 1e-4, "k_lat": 1e-5, "range_floor": 0.01, "beam_stride": 10,
              "beam_gate": 10.827566170662733, "min_beams": 6, "min_accept": 0.5,
              "reacquire_after": 5, "search_radius": 1.0, "search_heading": 0.5,
              "slip_window": 20, "slip_threshold": 0.1, "slip_inflation": 100.0},
    "limits": {"max_error": 2.0},
    "disturbances": {
        "torque": {"step": 0.0, "step_until": 0.0, "sine_amplitude": 0.0, "sine_omega": 0.0},
        "force": {"fx": 0.0, "fx_start": 0.0, "fx_end": 0.0,
                  "fy": 0.0, "fy_start": 0.0, "fy_end": 0.0},
        "slip": {"vx": 0.0, "vx_start": 0.0, "vx_end": 0.0,
                 "vy": 0.0, "vy_start": 0.0, "vy_end": 0.0},
    },
    "plant_change": {},
    "friction": {"right": 0.0, "left": 0.0},
    "faults": {"dropout_start": 0.0, "dropout_end": 0.0, "dropout_probability": 0.0,
               "outlier_probability": 0.0, "outlier_size": 0.0, "voltage_limit_right": 0.0,
               "voltage_limit_left": 0.0, "nan_at": 0.0},
}

# the words a unit may be made of (SI and the thesis's); "1/s", "N m/A", "m, m, rad" ...
UNIT_WORDS = {"s", "m", "rad", "Hz", "N", "kg", "V", "A", "ohm",
              "deg", "%"}  # ground.ramp.angle, ground.worn_wheel.percent (issue 16)


def _types(value: Any) -> Any:
    """The value's shape with the type of every leaf (0 == 0.0, but an int default is not a
    float one)."""
    if isinstance(value, dict):
        return {k: _types(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_types(v) for v in value]
    return type(value).__name__


# --- defaults ------------------------------------------------------------------------------------


def test_generated_defaults_are_todays_defaults() -> None:
    assert scenario_schema.DEFAULTS == TODAY_DEFAULTS
    assert _types(scenario_schema.DEFAULTS) == _types(TODAY_DEFAULTS)
    # the same key order too (what json.dumps of DEFAULTS gives, sorted or not)
    assert json.dumps(scenario_schema.DEFAULTS) == json.dumps(TODAY_DEFAULTS)
    assert scenario.DEFAULTS is scenario_schema.DEFAULTS


def test_an_empty_scenario_is_the_defaults_with_their_types(tmp_path: Path) -> None:
    path = tmp_path / "empty.toml"
    path.write_text("", encoding="utf-8")
    out = load(str(path)).as_dict()
    assert out == TODAY_DEFAULTS
    assert _types(out) == _types(TODAY_DEFAULTS)


def test_every_default_passes_its_own_rule() -> None:
    for key in leaf_keys():
        if key.default is not ABSENT:
            assert key.rule.accepts(key.default), key.path


# --- the table itself ----------------------------------------------------------------------------


def test_every_key_has_a_unit_and_a_doc() -> None:
    for key in SCHEMA:
        assert key.doc.strip() and "\n" not in key.doc, key.path
        assert key.unit, f"{key.path}: no unit (UNITLESS for none)"
        if key.unit == UNITLESS:
            continue
        words = set(re.split(r"[\s,/^0-9]+", key.unit)) - {""}
        assert words <= UNIT_WORDS, f"{key.path}: unit {key.unit!r}"
    # numbers with a physical meaning say their unit; the unitless ones are these, on purpose
    unitless_numbers = {k.path for k in leaf_keys()
                        if k.rule.type_name == "number" and k.unit == UNITLESS}
    assert unitless_numbers == {"ekf.gate", "faults.dropout_probability",
                                "faults.outlier_probability", "caster.rolling_resistance",
                                "ground.patch.mu",
                                *(f"gains.{c}.k_{b}_ratio" for c in ("absmc", "abfsmc")
                                  for b in ("min", "max")),
                                # issue 16: ratios, probabilities and a chi-square threshold
                                "sensors.encoder.gear_ratio", "sensors.lidar.range_noise",
                                "sensors.lidar.dropout_probability", "fused.beam_gate",
                                "fused.min_accept", "fused.slip_inflation"}


def test_paths_are_unique_and_tables_come_before_their_keys() -> None:
    paths = [k.path for k in SCHEMA]
    assert len(paths) == len(set(paths))
    tables = set()
    for key in SCHEMA:
        parent = key.path.rpartition(".")[0]
        assert not parent or parent in tables, f"{key.path}: table {parent} not declared before"
        if key.rule.kind == "table":
            tables.add(key.path)
    # the validator's lookup has every key where its path says
    for key in leaf_keys():
        node: Any = TREE
        for part in key.path.split("."):
            node = node[part]
        assert node is key


def test_the_unknown_key_message_lists_keys_in_schema_order(tmp_path: Path) -> None:
    path = tmp_path / "case.toml"
    path.write_text("[gains.bsmc]\nzz = 1\n", encoding="utf-8")
    with pytest.raises(ScenarioError) as exc:
        load(str(path))
    keys = [k.path for k in SCHEMA if k.path.startswith("gains.bsmc.")]
    assert str(exc.value) == (f"{path}: unknown key 'gains.bsmc.zz'; expected one of "
                              f"{', '.join(keys)}")


# --- the validator: every ranged key, just outside its range ------------------------------------


def _outside(key: Key) -> list[Any]:
    """Values just outside the key's range (and the range's forms, each known here)."""
    rng = key.rule.range
    if rng == "> 0":
        return [0.0, -1e-9, -1.0]
    if rng == ">= 0":
        if key.rule.type_name == "integer":
            return [-1]
        return [-1e-9, -1.0]
    if rng == "[0, 1]":
        return [-1e-9, 1.000001]
    if rng == "(0, 1]":
        return [0.0, -1e-9, 1.000001]
    if rng == ">= 1":
        return [1 - 1e-9, 0.0]
    if rng == ">= 0 each":
        return [[0.0, 0.0, -1e-9], [0.1, 0.1]]
    if rng in ("(0, 90)", "(0, 50)"):  # ground.ramp.angle [deg], ground.worn_wheel.percent
        top = float(rng[4:-1])
        return [0.0, -1e-9, top, top + 1e-6]
    if " | " in rng:  # one of some words
        return ["no_such_word"]
    raise AssertionError(f"{key.path}: range {rng!r} has no test here")


def _inside(key: Key) -> list[Any]:
    """Values at the edge of the range, which the rule accepts."""
    rng = key.rule.range
    return {"> 0": [1e-9], ">= 0": [0] if key.rule.type_name == "integer" else [0.0],
            "[0, 1]": [0.0, 1.0], ">= 0 each": [[0.0, 0.0, 0.0]]}.get(rng, [])


RANGED = [k for k in leaf_keys() if k.rule.range not in ("", "any")]


def _toml(value: Any) -> str:
    return json.dumps(value) if not isinstance(value, float) else repr(value)


def _file_for(tmp_path: Path, key: Key, value: Any) -> Path:
    *table, name = key.path.split(".")
    text = (f"[{'.'.join(table)}]\n" if table else "") + f"{name} = {_toml(value)}\n"
    path = tmp_path / "bad.toml"
    path.write_text(text, encoding="utf-8")
    return path


def test_there_are_ranged_keys_of_every_kind() -> None:
    ranges = {k.rule.range for k in RANGED}
    assert {"> 0", ">= 0", "[0, 1]", ">= 0 each"} <= ranges
    assert len(RANGED) > 60


@pytest.mark.parametrize("key", RANGED, ids=[k.path for k in RANGED])
def test_out_of_range_is_rejected_naming_file_and_key(key: Key, tmp_path: Path) -> None:
    for value in _outside(key):
        assert not key.rule.accepts(value), (key.path, value)
        path = _file_for(tmp_path, key, value)
        expected = f"key '{key.path}' = {value!r}: expected {key.rule.expectation()}"
        with pytest.raises(ScenarioError) as exc:
            load(str(path))
        assert str(exc.value) == f"{path}: {expected}"
        # through --set the same check, said to be with --set
        empty = tmp_path / "empty.toml"
        empty.write_text("", encoding="utf-8")
        with pytest.raises(ScenarioError) as exc:
            load(str(empty), [f"{key.path}={_toml(value)}"])
        assert str(exc.value) == f"{empty} (with --set): {expected}"
    for value in _inside(key):
        assert key.rule.accepts(value), (key.path, value)


@pytest.mark.parametrize("key", RANGED[::7], ids=[k.path for k in RANGED[::7]])
def test_out_of_range_through_the_cli_is_one_line_exit_2(key: Key, tmp_path: Path) -> None:
    path = _file_for(tmp_path, key, _outside(key)[0])
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()) as out:
        code = cli.main(["scenario", str(path), "--duration", "0.01"])
    assert code == 2 and out.getvalue() == ""
    lines = err.getvalue().strip().splitlines()
    assert len(lines) == 1 and str(path) in lines[0] and f"'{key.path}'" in lines[0]


def test_numbers_must_be_finite_and_not_bool() -> None:
    for key in leaf_keys():
        if key.rule.type_name in ("number", "integer"):
            for value in (math.nan, math.inf, -math.inf, True, "1"):
                assert not key.rule.accepts(value), (key.path, value)


# --- the listing ---------------------------------------------------------------------------------


def test_list_keys_prints_every_key_with_type_default_unit_range_and_doc() -> None:
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        assert cli.main(["list", "--keys"]) == 0
    lines = out.getvalue().splitlines()
    assert lines[0].split() == ["key", "type", "default", "unit", "range", "meaning"]
    by_key = {line.split()[0]: line for line in lines[1:]}
    assert len(by_key) == len(SCHEMA) == len(lines) - 1
    for key in SCHEMA:
        if key.rule.kind == "table":
            assert by_key[f"[{key.path}]"] == f"[{key.path}]  {key.doc}"
            continue
        line = by_key[key.path]
        assert line.endswith(key.doc)
        for part in (key.rule.type_name, key.unit, key.rule.range):
            assert f"  {part}" in line, (key.path, part)
        if key.default is not ABSENT and not isinstance(key.default, str):
            assert f"  {key.default!r}" in line, key.path


# --- Scenario and as_dict against the schema ----------------------------------------------------


def _changed(key: Key) -> Any:
    """A value for every key with a default, inside its range, unlike the default, and such
    that the checks between keys hold (windows start 1 s, end 2 s; control_dt 4 physics_dt)."""
    special = {"timing.physics_dt": 0.0005, "timing.control_dt": 0.002,
               "sensors.pose_rate": 50.0, "sensors.pose_noise_std": [0.1, 0.2, 0.3],
               "trajectory": "spiral", "controller": "bsmc", "estimator": "truth",
               "plant": "torque", "seed": 7, "ekf.reacquire_after": 3, "name": "changed",
               "description": "every key changed",
               # issue 16: a scene word; sensor rates that divide the 500 Hz control rate
               "scene": "arena", "sensors.imu.rate": 100.0, "sensors.lidar.rate": 5.0}
    if key.path in special:
        return special[key.path]
    if key.path.endswith("_start"):
        return 1.0
    if key.path.endswith("_end"):
        return 2.0
    if key.rule.range == "[0, 1]":
        return 0.25
    if key.rule.range == "(0, 1]":
        return 0.5
    if key.rule.type_name == "integer":  # issue 16's counts (ray stride, lines, ...)
        return key.default + 1
    return key.default + 1.5


def test_every_key_reaches_the_scenario_and_as_dict_round_trips(tmp_path: Path) -> None:
    """Each key with a default, set to another value, comes back from ``as_dict`` where the
    schema puts it (the noise power pair is resolved into pose_noise_std at load, so it is left
    at its defaults), and ``from_dict(as_dict())`` is the same scenario."""
    skip = {"sensors.noise_power", "sensors.noise_sample_time", "trajectory_params"}
    keys = [k for k in leaf_keys() if k.default is not ABSENT and k.path not in skip]
    expected = json.loads(json.dumps(TODAY_DEFAULTS))
    overrides = []
    for key in keys:
        value = _changed(key)
        assert value != key.default and key.rule.accepts(value), key.path
        overrides.append(f"{key.path}={_toml(value)}")
        *table, name = key.path.split(".")
        node = expected
        for part in table:
            node = node[part]
        node[name] = value
    expected["plant_change"] = {"m": 11.0}
    overrides.append("plant_change.m=11.0")
    empty = tmp_path / "empty.toml"
    empty.write_text("", encoding="utf-8")
    sc = load(str(empty), overrides)
    assert sc.as_dict() == expected
    assert _types(sc.as_dict()) == _types(expected)
    assert scenario.from_dict(sc.as_dict(), sc.source) == sc


# --- the rules, one helper for every module -------------------------------------------------------


def test_the_rules_module_is_a_bottom_floor() -> None:
    """twmr_mj.checks imports nothing of the package, so that any module (references, the
    estimator, the controllers) can check a value with the schema's rules without a cycle."""
    import ast

    tree = ast.parse(Path(checks.__file__).read_text(encoding="utf-8"))
    imported = {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)}
    imported |= {a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
    assert not {m for m in imported if m and m.startswith("twmr_mj")}


def test_require_gives_the_scenario_wording() -> None:
    assert checks.POSITIVE.require(2.5, "Circle.radius") == 2.5
    for value, rule in ((0.0, checks.POSITIVE), (-1, checks.NONNEG), (math.nan, checks.ANY_NUMBER),
                        (True, checks.POSITIVE), (1.5, checks.PROBABILITY)):
        with pytest.raises(KeyError) as exc:
            rule.require(value, "x.y", KeyError)
        assert exc.value.args[0] == f"x.y = {value!r}: expected {rule.expectation()}"
    assert checks.POSITIVE.expectation() == "a finite number > 0"
    assert checks.NONNEG.expectation() == "a finite number >= 0"
    assert checks.integer(note="(0 = never)").expectation() == "an integer >= 0 (0 = never)"
    assert checks.one_of(("a", "b")).expectation() == "one of a, b"
