"""Scenario files: TOML, loaded into a frozen, validated ``Scenario``.

Every value is validated once, here, at load; an error names the file, the key and what was
expected, on one line (``ScenarioError``). Command-line overrides (``--set key=value``) go
through the same checks. A scenario file holds only what differs from ``DEFAULTS``; an
example with every key is ``scenarios/spiral.toml``.

Keys (units in brackets; defaults in ``DEFAULTS``)::

    name, description                       text
    trajectory                              circle | infinity | stair | spiral | square
    duration                                [s] > 0
    controller                              bsmc | bfsmc | pi | an installed plug-in's name
                                            | package.module:Class (twmr_mj.plugins)
    estimator                               ekf | measurement | truth (pose the controller uses)
    plant                                   voltage (DC motors, supply limit) | torque (ideal)
    seed                                    int >= 0, seeds every random draw of the run
    robot                                   the robot: a robot file (twmr_mj.robot), by the
                                            name of a shipped one (models/NAME.toml) or a path
                                            relative to the scenario file, or an inline table
                                            of its keys; default the thesis's robot. Its
                                            [simulation] physics_dt is the default timestep
    [trajectory_params]                     passed to the reference (see twmr_mj.references)
    [initial_offset] x, y [m], theta [rad]  robot start pose minus the reference's start pose
    [timing] physics_dt, control_dt [s]     control_dt an integer multiple of physics_dt
    [gains.backstepping] k1, k2, k3         eq 4.18
    [gains.bsmc] beta_v, beta_w, k_v, k_w, alpha                               eq 4.23-4.33
    [gains.bfsmc] beta_v, beta_w, k_s_v, k_sdot_v, k_u_v, k_s_w, k_sdot_w, k_u_w   eq 4.42
    [gains.pi] kp_v, ki_v, kp_w, ki_w        the conventional PI velocity loop
    [gains.<plug-in>] name = number, ...     a plug-in controller's keyword arguments; the
                                            table is named by its entry point or class name
    [sensors] pose_rate [Hz], pose_noise_std [m, m, rad], encoder_noise_std [rad/s]
    [ekf] sigma_v [m/s], sigma_w [rad/s], gate (NIS threshold, 0 = no gate),
          reacquire_after (restart from the measurement after this many consecutive gate
          rejections, 0 = never; see twmr_mj.estimator)
    [limits] max_error [m]                  the run stops when the tracking error passes it
    [gains_file] bsmc, bfsmc, pi            a gains TOML per controller (``twmr-mj tune``
                                            writes them), relative to the scenario file; its
                                            [gains.backstepping] and [gains.<controller>]
                                            apply when that controller runs (the scenario's
                                            own [gains.*] and --set still win)
    [sensors] noise_power, noise_sample_time   white pose noise given as the thesis does (5.3):
                                            variance = power / sample time (overrides the std)
    [disturbances.torque] step [N m], step_until [s], sine_amplitude [N m], sine_omega [rad/s]
                                            eq 5.4 on both wheels: step for t < step_until,
                                            sine_amplitude sin(sine_omega t) after
    [disturbances.force] fx, fy [N], fx_start, fx_end, fy_start, fy_end [s]
                                            a world-frame force on the chassis (a push; large
                                            and short it is a shove that makes wheels slip)
    [disturbances.slip] vx, vy [m/s], vx_start, vx_end, vy_start, vy_end [s]
                                            eq 5.5 as the thesis writes it: a velocity added
                                            to the kinematics (x_dot = v cos(theta) + f_x):
                                            the chassis position moves by (vx dt, vy dt) each
                                            control step in the window, on top of what the
                                            wheels do (a kinematic slip)
    [plant_change] m [kg], I [kg m^2], ...  RobotParams fields changed in the MuJoCo plant
                                            only; the controllers keep the nominal values
    [friction] right, left [N m]            Coulomb friction torque on each wheel (5.4.4.3)
    [faults] dropout_start, dropout_end [s]  no pose measurement in this window (the EKF
                                            predicts on odometry; counted)
             dropout_probability             each pose measurement lost with this probability
             outlier_probability, outlier_size [m]  a measurement displaced by outlier_size
                                            in a random direction (the EKF's gate should
                                            reject it; counted)
             voltage_limit_right, _left [V]  a weak motor: a lower supply limit on one side
                                            (0 = the nominal supply)
             nan_at [s]                      inject a non-finite wheel speed at this time
                                            (tests the stop path; 0 = never)
"""

from __future__ import annotations

import copy
import math
import tomllib
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any

from twmr_mj import paths, plugins, references
from twmr_mj import robot as robot_mod
from twmr_mj.params import ParameterError, RobotParams

SCENARIO_DIR = paths.scenarios_dir()

CONTROLLERS = ("bsmc", "bfsmc", "pi")
ESTIMATORS = ("ekf", "measurement", "truth")
PLANT_MODES = ("voltage", "torque")


class ScenarioError(ValueError):
    """A scenario that cannot run: one line naming file, key and expectation."""


DEFAULTS: dict[str, Any] = {
    "name": "unnamed",
    "description": "",
    "trajectory": "circle",
    "duration": 30.0,
    "controller": "bfsmc",
    "estimator": "ekf",
    "plant": "voltage",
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
    },
    "sensors": {"pose_rate": 100.0, "pose_noise_std": [0.002, 0.002, 0.002],
                "encoder_noise_std": 0.0, "noise_power": 0.0, "noise_sample_time": 0.001},
    "ekf": {"sigma_v": 0.01, "sigma_w": 0.02, "gate": 16.27, "reacquire_after": 20},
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

Check = tuple[type | tuple[type, ...], Callable[[Any], bool] | None, str]


def _pos(x: Any) -> bool:
    return bool(x > 0)


def _nonneg(x: Any) -> bool:
    return bool(x >= 0)


NUMBER = (int, float)
_POSITIVE: Check = (NUMBER, _pos, "a finite number > 0")
_NONNEG: Check = (NUMBER, _nonneg, "a finite number >= 0")
_ANY_NUMBER: Check = (NUMBER, None, "a finite number")


def _one_of(options: Sequence[str]) -> Check:
    return (str, lambda x: x in options, f"one of {', '.join(options)}")


SCHEMA: dict[str, Any] = {
    "name": (str, None, "a string"),
    "description": (str, None, "a string"),
    "trajectory": _one_of(tuple(references.REFERENCES)),
    "duration": _POSITIVE,
    "controller": (str, lambda x: x in CONTROLLERS or ":" in x or x in plugins.entry_points(),
                   f"one of {', '.join(CONTROLLERS)}, an installed plug-in controller "
                   f"({', '.join(plugins.entry_points()) or 'none installed'}) or "
                   "package.module:Class"),
    "estimator": _one_of(ESTIMATORS),
    "plant": _one_of(PLANT_MODES),
    "seed": (int, _nonneg, "an integer >= 0"),
    "robot": ((str, dict), None, "a robot file's name or path, or a table of its keys "
              "(twmr_mj.robot)"),
    "trajectory_params": "free",  # checked by the reference's own constructor
    "initial_offset": {"x": _ANY_NUMBER, "y": _ANY_NUMBER, "theta": _ANY_NUMBER},
    "timing": {"physics_dt": _POSITIVE, "control_dt": _POSITIVE},
    "gains": {
        "backstepping": {k: _POSITIVE for k in ("k1", "k2", "k3")},
        "bsmc": {k: _POSITIVE for k in ("beta_v", "beta_w", "k_v", "k_w", "alpha")},
        "bfsmc": {k: _POSITIVE for k in ("beta_v", "beta_w", "k_s_v", "k_sdot_v", "k_u_v",
                                         "k_s_w", "k_sdot_w", "k_u_w")},
        "pi": {"kp_v": _POSITIVE, "ki_v": _NONNEG, "kp_w": _POSITIVE, "ki_w": _NONNEG},
    },
    "sensors": {"pose_rate": _POSITIVE, "pose_noise_std": "vec3>=0",
                "encoder_noise_std": _NONNEG, "noise_power": _NONNEG,
                "noise_sample_time": _POSITIVE},
    "ekf": {"sigma_v": _NONNEG, "sigma_w": _NONNEG, "gate": _NONNEG,
            "reacquire_after": (int, _nonneg, "an integer >= 0 (0 = never)")},
    "limits": {"max_error": _POSITIVE},
    "gains_file": {c: (str, None, "a path to a gains TOML, relative to the scenario")
                   for c in CONTROLLERS},
    "disturbances": {
        "torque": {"step": _ANY_NUMBER, "step_until": _NONNEG,
                   "sine_amplitude": _ANY_NUMBER, "sine_omega": _NONNEG},
        "force": {"fx": _ANY_NUMBER, "fx_start": _NONNEG, "fx_end": _NONNEG,
                  "fy": _ANY_NUMBER, "fy_start": _NONNEG, "fy_end": _NONNEG},
        "slip": {"vx": _ANY_NUMBER, "vx_start": _NONNEG, "vx_end": _NONNEG,
                 "vy": _ANY_NUMBER, "vy_start": _NONNEG, "vy_end": _NONNEG},
    },
    "plant_change": {k: _POSITIVE for k in ("m", "I", "d", "R", "L", "b_m", "Ra", "kt", "kb",
                                            "wheel_mass", "supply_voltage")},
    "friction": {"right": _NONNEG, "left": _NONNEG},
    "faults": {"dropout_start": _NONNEG, "dropout_end": _NONNEG,
               "dropout_probability": (NUMBER, lambda x: 0 <= x <= 1, "a probability in [0, 1]"),
               "outlier_probability": (NUMBER, lambda x: 0 <= x <= 1, "a probability in [0, 1]"),
               "outlier_size": _NONNEG, "voltage_limit_right": _NONNEG,
               "voltage_limit_left": _NONNEG, "nan_at": _NONNEG},
}


@dataclass(frozen=True)
class Scenario:
    """A validated scenario (see module docstring for every key)."""

    source: str
    name: str
    description: str
    trajectory: str
    trajectory_params: Mapping[str, Any]
    duration: float
    controller: str
    estimator: str
    plant: str
    seed: int
    initial_offset: tuple[float, float, float]
    physics_dt: float
    control_dt: float
    n_substeps: int
    gains: Mapping[str, Mapping[str, float]]
    pose_rate: float
    pose_noise_std: tuple[float, float, float]
    encoder_noise_std: float
    ekf: Mapping[str, float]
    max_error: float
    torque_disturbance: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
    force_disturbance: tuple[float, float, float, float, float, float] = (0.0,) * 6
    slip_disturbance: tuple[float, float, float, float, float, float] = (0.0,) * 6
    plant_change: Mapping[str, float] = field(default_factory=lambda: MappingProxyType({}))
    friction: tuple[float, float] = (0.0, 0.0)
    faults: Mapping[str, float] = field(default_factory=lambda: MappingProxyType(
        dict(DEFAULTS["faults"])))
    robot: robot_mod.Robot | None = None  # None: the thesis's robot, RobotParams()

    def nominal_params(self) -> RobotParams:
        """The robot's parameters: the controllers' model (``plant_change`` not applied)."""
        return RobotParams() if self.robot is None else self.robot.params

    def plant_params(self) -> RobotParams:
        """The MuJoCo plant's parameters: nominal with ``plant_change`` applied."""
        if self.robot is None:
            return RobotParams(**dict(self.plant_change))
        return self.robot.params.with_(**dict(self.plant_change))

    @property
    def robot_name(self) -> str:
        """The robot's name (``twmr`` for the thesis's)."""
        return "twmr" if self.robot is None else self.robot.name

    def make_reference(self) -> references.Reference:
        """The scenario's reference trajectory."""
        return references.make_reference(self.trajectory, **dict(self.trajectory_params))

    def as_dict(self) -> dict[str, Any]:
        """The scenario as a plain nested dict (the TOML layout), e.g. for JSON output."""
        return {
            "name": self.name, "description": self.description, "trajectory": self.trajectory,
            "trajectory_params": dict(self.trajectory_params), "duration": self.duration,
            "controller": self.controller, "estimator": self.estimator, "plant": self.plant,
            "seed": self.seed,
            "initial_offset": dict(zip(("x", "y", "theta"), self.initial_offset, strict=True)),
            "timing": {"physics_dt": self.physics_dt, "control_dt": self.control_dt},
            "gains": {k: dict(v) for k, v in self.gains.items()},
            "sensors": {"pose_rate": self.pose_rate, "pose_noise_std": list(self.pose_noise_std),
                        "encoder_noise_std": self.encoder_noise_std,
                        # the noise is resolved into pose_noise_std at load
                        "noise_power": 0.0, "noise_sample_time": 0.001},
            "ekf": dict(self.ekf), "limits": {"max_error": self.max_error},
            "disturbances": {
                "torque": dict(zip(("step", "step_until", "sine_amplitude", "sine_omega"),
                                   self.torque_disturbance, strict=True)),
                "force": dict(zip(("fx", "fx_start", "fx_end", "fy", "fy_start", "fy_end"),
                                  self.force_disturbance, strict=True)),
                "slip": dict(zip(SLIP_KEYS, self.slip_disturbance, strict=True)),
            },
            "plant_change": dict(self.plant_change),
            "friction": {"right": self.friction[0], "left": self.friction[1]},
            "faults": dict(self.faults),
            # the thesis's robot is the default and left out (the dict is as before); another
            # goes inline, so that a worker without the file system rebuilds it
            **({} if self.robot is None else {"robot": robot_mod.robot_to_dict(self.robot)}),
        }


_REPLACED = ("trajectory_params",)
SLIP_KEYS = ("vx", "vx_start", "vx_end", "vy", "vy_start", "vy_end")


def _merge(base: dict[str, Any], over: Mapping[str, Any]) -> dict[str, Any]:
    out = copy.deepcopy(base)
    for k, v in over.items():
        if isinstance(v, Mapping) and isinstance(out.get(k), dict) and k not in _REPLACED:
            out[k] = _merge(out[k], v)
        else:
            out[k] = copy.deepcopy(v)
    return out


def _is_plugin_gains(key: str, data: Mapping[str, Any]) -> bool:
    """A ``[gains.<key>]`` table for a plug-in controller: the scenario's plug-in's key, an
    installed plug-in's name, or a class name (capitalised); lowercase typos of the built-in
    tables stay errors."""
    controller = data.get("controller")
    own = isinstance(controller, str) and not plugins.is_builtin(controller) \
        and plugins.gains_key(controller) == key
    return own or key in plugins.entry_points() or key[:1].isupper()


def _validate_scenario(data: Mapping[str, Any], where: str) -> None:
    """``_validate`` against SCHEMA, with plug-in gains tables allowed (finite numbers)."""
    gains = data.get("gains")
    if isinstance(gains, Mapping):
        extra = {k: v for k, v in gains.items()
                 if k not in SCHEMA["gains"] and _is_plugin_gains(k, data)}
        for key, table in extra.items():
            if not isinstance(table, Mapping):
                raise ScenarioError(f"{where}: key 'gains.{key}': expected a table, "
                                    f"got {table!r}")
            _validate(table, dict.fromkeys(table, _ANY_NUMBER), where, f"gains.{key}.")
        if extra:
            data = {**data, "gains": {k: v for k, v in gains.items() if k not in extra}}
    _validate(data, SCHEMA, where)


def _validate(data: Mapping[str, Any], schema: Mapping[str, Any], where: str,
              prefix: str = "") -> None:
    for key, value in data.items():
        path = f"{prefix}{key}"
        if key not in schema:
            raise ScenarioError(f"{where}: unknown key {path!r}; expected one of "
                                f"{', '.join(prefix + k for k in schema)}")
        rule = schema[key]
        if rule == "free":
            if not isinstance(value, Mapping):
                raise ScenarioError(f"{where}: key '{path}': expected a table")
            continue
        if rule == "vec3>=0":
            if (not isinstance(value, list) or len(value) != 3
                    or not all(_is_number(v) and math.isfinite(v) and v >= 0 for v in value)):
                raise ScenarioError(f"{where}: key '{path}' = {value!r}: expected a list of 3 "
                                    "finite numbers >= 0")
            continue
        if isinstance(rule, dict):
            if not isinstance(value, Mapping):
                raise ScenarioError(f"{where}: key '{path}': expected a table, got {value!r}")
            _validate(value, rule, where, f"{path}.")
            continue
        types, predicate, expect = rule
        ok = isinstance(value, types) and not isinstance(value, bool)
        if ok and types == NUMBER:
            ok = math.isfinite(value)
        if ok and predicate is not None:
            ok = predicate(value)
        if not ok:
            raise ScenarioError(f"{where}: key '{path}' = {value!r}: expected {expect}")


def _is_number(v: Any) -> bool:
    return isinstance(v, NUMBER) and not isinstance(v, bool)


def parse_override(item: str) -> tuple[str, Any]:
    """``key.sub=value`` -> (key path, TOML value; bare words are strings)."""
    key, sep, raw = item.partition("=")
    key = key.strip()
    if not sep or not key:
        raise ScenarioError(f"--set {item}: expected KEY=VALUE (e.g. gains.bsmc.k_v=3)")
    try:
        value = tomllib.loads(f"v = {raw.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw.strip()
    return key, value


def _apply_overrides(data: dict[str, Any], overrides: Sequence[str]) -> dict[str, Any]:
    out = copy.deepcopy(data)
    for item in overrides:
        key, value = parse_override(item)
        node = out
        parts = key.split(".")
        for part in parts[:-1]:
            child = node.setdefault(part, {})
            if not isinstance(child, dict):
                raise ScenarioError(f"--set {item}: '{part}' is not a table")
            node = child
        node[parts[-1]] = value
    return out


def search_path(extra: Sequence[str | Path] = ()) -> list[Path]:
    """The folders a scenario name is looked up in, first match wins: ``extra`` (a user's
    folders, ``--scenarios DIR``) in their order, then the shipped ``scenarios/``.

    Raises:
        ScenarioError: a folder of ``extra`` does not exist or is not a folder.
    """
    out = []
    for folder in extra:
        f = Path(folder)
        if not f.is_dir():
            raise ScenarioError(f"--scenarios {folder}: "
                                f"{'not a folder' if f.exists() else 'no such folder'}")
        out.append(f)
    return [*out, SCENARIO_DIR]


def resolve_path(name_or_path: str, search: Sequence[str | Path] = ()) -> Path:
    """A scenario name from the search path (``search``, then ``scenarios/``) or a path to any
    scenario file."""
    folders = search_path(search)
    p = Path(name_or_path)
    if p.suffix == ".toml" or p.exists() or "/" in name_or_path:
        if not p.is_file():
            raise ScenarioError(f"{name_or_path}: no such scenario file")
        return p
    for folder in folders:
        candidate = folder / f"{name_or_path}.toml"
        if candidate.is_file():
            return candidate
    raise ScenarioError(f"{name_or_path}: no scenario of that name; expected one of "
                        f"{', '.join(list_scenarios(search))} or a path to a .toml file")


def list_scenarios(search: Sequence[str | Path] = ()) -> list[str]:
    """Names of the scenarios on the search path (``search``, then ``scenarios/``)."""
    return sorted({p.stem for folder in search_path(search) for p in folder.glob("*.toml")})


def scenario_files(search: Sequence[str | Path] = ()) -> list[tuple[Path, list[Path]]]:
    """Each search-path folder with its scenario files, in lookup order (a name in an earlier
    folder shadows the same name later)."""
    return [(folder, sorted(folder.glob("*.toml"))) for folder in search_path(search)]


def _robot_value(value: Any, base: Path | None) -> Any:
    """A scenario's ``robot`` string made absolute (a path relative to ``base``; a shipped
    robot's name stays a name) so that it loads the same from anywhere."""
    if not isinstance(value, str):
        return value
    try:
        return str(robot_mod.resolve_robot(value, base).resolve())
    except robot_mod.RobotFileError as exc:
        raise ScenarioError(f"key 'robot': {exc}") from None


def load(name_or_path: str, overrides: Sequence[str] = (),
         search: Sequence[str | Path] = ()) -> Scenario:
    """Load, override (``--set``) and validate a scenario; a name is looked up in ``search``
    (a user's folders) before the shipped ``scenarios/``."""
    path = resolve_path(name_or_path, search)
    where = str(path)
    try:
        raw = tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{where}: not valid TOML: {exc}") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ScenarioError(f"{where}: cannot read: {exc}") from None
    _validate_scenario(raw, where)
    if "robot" in raw:  # relative to the scenario file
        raw["robot"] = _with_where(where, _robot_value, raw["robot"], path.parent)
    if overrides:
        raw = _apply_overrides(raw, overrides)
        _validate_scenario(raw, f"{where} (with --set)")
        if "robot" in raw:  # a --set robot=FILE: relative to the working folder
            raw["robot"] = _with_where(where, _robot_value, raw["robot"], None)
    base = DEFAULTS
    robot = _robot_of(raw.get("robot"), where)
    if robot is not None and robot.physics_dt is not None:  # the scenario's own timing wins
        base = _merge(base, {"timing": {"physics_dt": robot.physics_dt}})
    controller = raw.get("controller", DEFAULTS["controller"])
    gains_file = raw.get("gains_file", {}).get(controller)
    if gains_file is not None:
        base = _merge(base, {"gains": _load_gains_file(path.parent / gains_file, controller,
                                                           where)})
    data = _merge(base, {k: v for k, v in raw.items() if k != "gains_file"})
    return from_dict(data, where)


def _load_gains_file(path: Path, controller: str, where: str) -> dict[str, Any]:
    """The backstepping and ``controller`` gain tables of a tuned-gains TOML (``twmr-mj tune``
    writes them); the scenario's own ``[gains.*]`` and ``--set`` still override them."""
    key = f"gains_file.{controller}"
    try:
        doc = tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ScenarioError(f"{where}: key '{key}': no such file {path}") from None
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise ScenarioError(f"{where}: key '{key}': cannot read {path}: {exc}") from None
    gains = doc.get("gains")
    if not isinstance(gains, dict) or controller not in gains:
        raise ScenarioError(f"{where}: key '{key}': {path} has no [gains.{controller}] table")
    picked = {k: v for k, v in gains.items() if k in ("backstepping", controller)}
    _validate({"gains": picked}, SCHEMA, str(path))
    return picked


def _with_where(where: str, fn: Callable[..., Any], *args: Any) -> Any:
    try:
        return fn(*args)
    except ScenarioError as exc:
        raise ScenarioError(f"{where}: {exc}") from None


def _robot_of(value: Any, where: str) -> robot_mod.Robot | None:
    """The robot a scenario's ``robot`` value names: a file (name or path) or an inline table;
    None for no value (the thesis's robot)."""
    if value is None:
        return None
    try:
        if isinstance(value, str):
            return robot_mod.load_robot(value)
        return robot_mod.robot_from_dict(value, f"{where}: key 'robot'")
    except robot_mod.RobotFileError as exc:
        message = str(exc)
        if isinstance(value, str):  # the robot file's own line, said to be the scenario's key
            message = f"{where}: key 'robot': {message}"
        raise ScenarioError(message) from None


def from_dict(data: Mapping[str, Any], where: str = "<dict>") -> Scenario:
    """Validate a complete nested dict (defaults already merged) into a Scenario."""
    _validate_scenario(data, where)
    robot = _robot_of(data.get("robot"), where)
    nominal = RobotParams() if robot is None else robot.params
    if not plugins.is_builtin(data["controller"]):
        try:
            plugins.check_gains(data["controller"],
                                data["gains"].get(plugins.gains_key(data["controller"]), {}))
        except plugins.PluginError as exc:
            raise ScenarioError(f"{where}: key 'controller': {exc}") from None
    timing = data["timing"]
    ratio = timing["control_dt"] / timing["physics_dt"]
    n_sub = round(ratio)
    if n_sub < 1 or abs(ratio - n_sub) > 1e-9 * ratio:
        raise ScenarioError(f"{where}: key 'timing.control_dt' = {timing['control_dt']}: "
                            f"expected an integer multiple of timing.physics_dt = "
                            f"{timing['physics_dt']}")
    if data["duration"] < timing["control_dt"]:
        raise ScenarioError(f"{where}: key 'duration' = {data['duration']}: expected >= "
                            f"timing.control_dt = {timing['control_dt']} s (at least one step)")
    if data["sensors"]["pose_rate"] * timing["control_dt"] > 1 + 1e-9:
        raise ScenarioError(f"{where}: key 'sensors.pose_rate' = {data['sensors']['pose_rate']}:"
                            f" expected <= 1/control_dt = {1 / timing['control_dt']:g} Hz")
    force = data["disturbances"]["force"]
    slip = data["disturbances"]["slip"]
    for table, name, prefix in ((force, "force", "f"), (slip, "slip", "v")):
        for axis in ("x", "y"):
            start, end = table[f"{prefix}{axis}_start"], table[f"{prefix}{axis}_end"]
            if end < start:
                raise ScenarioError(f"{where}: key 'disturbances.{name}.{prefix}{axis}_end' = "
                                    f"{end}: expected >= {prefix}{axis}_start = {start} "
                                    "(a negative duration)")
    faults = data["faults"]
    if faults["dropout_end"] < faults["dropout_start"]:
        raise ScenarioError(f"{where}: key 'faults.dropout_end' = {faults['dropout_end']}: "
                            f"expected >= faults.dropout_start = {faults['dropout_start']}")
    sensors = data["sensors"]
    noise_std = [float(v) for v in sensors["pose_noise_std"]]
    if sensors["noise_power"] > 0:
        noise_std = [math.sqrt(sensors["noise_power"] / sensors["noise_sample_time"])] * 3
    try:
        nominal.with_(**dict(data["plant_change"]))
    except ParameterError as exc:
        raise ScenarioError(f"{where}: key 'plant_change': {exc}") from None
    torque = data["disturbances"]["torque"]
    scenario = Scenario(
        source=where, name=data["name"], description=data["description"],
        trajectory=data["trajectory"],
        trajectory_params=MappingProxyType(dict(data["trajectory_params"])),
        duration=float(data["duration"]), controller=data["controller"],
        estimator=data["estimator"], plant=data["plant"], seed=int(data["seed"]),
        initial_offset=(float(data["initial_offset"]["x"]), float(data["initial_offset"]["y"]),
                        float(data["initial_offset"]["theta"])),
        physics_dt=float(timing["physics_dt"]), control_dt=float(timing["control_dt"]),
        n_substeps=n_sub,
        gains=MappingProxyType({k: MappingProxyType({kk: float(vv) for kk, vv in v.items()})
                                for k, v in data["gains"].items()}),
        pose_rate=float(data["sensors"]["pose_rate"]),
        pose_noise_std=(noise_std[0], noise_std[1], noise_std[2]),
        encoder_noise_std=float(data["sensors"]["encoder_noise_std"]),
        ekf=MappingProxyType({k: int(v) if k == "reacquire_after" else float(v)
                              for k, v in data["ekf"].items()}),
        max_error=float(data["limits"]["max_error"]),
        torque_disturbance=(float(torque["step"]), float(torque["step_until"]),
                            float(torque["sine_amplitude"]), float(torque["sine_omega"])),
        force_disturbance=tuple(float(force[k]) for k in  # type: ignore[arg-type]
                                ("fx", "fx_start", "fx_end", "fy", "fy_start", "fy_end")),
        slip_disturbance=tuple(float(slip[k]) for k in SLIP_KEYS),  # type: ignore[arg-type]
        plant_change=MappingProxyType({k: float(v) for k, v in data["plant_change"].items()}),
        friction=(float(data["friction"]["right"]), float(data["friction"]["left"])),
        faults=MappingProxyType({k: float(v) for k, v in data["faults"].items()}),
        robot=robot,
    )
    try:
        scenario.make_reference()
    except (ValueError, TypeError) as exc:
        raise ScenarioError(f"{where}: key 'trajectory_params': {exc}") from None
    return scenario
