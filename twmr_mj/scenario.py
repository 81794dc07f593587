"""Scenario files: TOML, loaded into a frozen, validated ``Scenario``.

Every value is validated once, here, at load; an error names the file, the key and what was
expected, on one line (``ScenarioError``). Command-line overrides (``--set key=value``) go
through the same checks. A scenario file holds only what differs from ``DEFAULTS``; an
example with every key is ``scenarios/spiral.toml``.

Every key, with its type, range, default, unit and meaning, is in one table: ``SCHEMA`` in
:mod:`twmr_mj.scenario_schema` (``DEFAULTS`` and the validator are made from it);
``twmr-mj list --keys`` prints it. Besides the keys of ``SCHEMA``, ``[gains.<plug-in>]`` holds a
plug-in controller's keyword arguments (numbers), named by its entry point or class name.
"""

from __future__ import annotations

import copy
import math
import re
import tomllib
import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any

from twmr_mj import ground as ground_mod
from twmr_mj import paths, plugins, references
from twmr_mj import robot as robot_mod
from twmr_mj import scenario_schema as schema
from twmr_mj.checks import NUMBER
from twmr_mj.names import did_you_mean
from twmr_mj.params import ParameterError, RobotParams
from twmr_mj.scenario_schema import (
    CONTROLLERS,
    DEFAULTS,
    ESTIMATORS,
    PLANT_MODES,
    SCHEMA,
    TREE,
    ScenarioError,
    ScenarioWarning,
    validate,
)

SCENARIO_DIR = paths.scenarios_dir()
ROBOT_SENSOR_TABLES = ("encoder", "imu", "lidar")

__all__ = ["CONTROLLERS", "DEFAULTS", "ESTIMATORS", "NUMBER", "PLANT_MODES", "SCENARIO_DIR",
           "SCHEMA", "Scenario", "ScenarioError", "from_dict", "list_scenarios", "load",
           "parse_override", "resolve_path", "scenario_files", "search_path"]


@dataclass(frozen=True)
class Scenario:
    """A validated scenario (every key: ``SCHEMA`` in twmr_mj.scenario_schema)."""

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
    caster: Mapping[str, Any] = field(default_factory=lambda: MappingProxyType({}))
    # issue 16: the world and the robot's own sensors / the fused estimator (twmr_mj.sensors,
    # twmr_mj.localisation); robot_sensors holds the tables encoder, imu, lidar
    scene: str = "plain"
    robot_sensors: Mapping[str, Mapping[str, float]] = field(default_factory=lambda: (
        MappingProxyType({k: MappingProxyType(dict(DEFAULTS["sensors"][k]))
                          for k in ROBOT_SENSOR_TABLES})))
    fused: Mapping[str, float] = field(default_factory=lambda: MappingProxyType(
        dict(DEFAULTS["fused"])))

    @property
    def uses_robot_sensors(self) -> bool:
        """The arena or the fused estimator: the issue-16 keys matter (and are in as_dict)."""
        return self.scene != "plain" or self.estimator == "fused"

    ground: ground_mod.Ground | None = None  # [ground] (issue 16): the MuJoCo plant only

    def nominal_params(self) -> RobotParams:
        """The robot's parameters: the controllers' model (``plant_change`` not applied), with
        the scenario's ``[caster]`` (the controllers use none of its numbers)."""
        base = RobotParams() if self.robot is None else self.robot.params
        return base.with_(**caster_fields(self.caster)) if self.caster else base

    def plant_params(self) -> RobotParams:
        """The MuJoCo plant's parameters: nominal with ``plant_change`` applied."""
        return self.nominal_params().with_(**dict(self.plant_change))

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
                        "noise_power": 0.0, "noise_sample_time": 0.001,
                        **{k: dict(v) for k, v in self.robot_sensors.items()}},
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
            **({"caster": dict(self.caster)} if self.caster else {}),  # as before without one
            # issue 16: the world, the robot's own sensors and the fused estimator
            "scene": self.scene, "fused": dict(self.fused),
            **({"ground": self.ground.as_dict()} if self.ground else {}),  # (issue 16)
        }


_REPLACED = ("trajectory_params",)


def caster_fields(caster: Mapping[str, Any]) -> dict[str, Any]:
    """A scenario's ``[caster]`` table as RobotParams fields: kind -> caster, trail ->
    caster_trail, ..."""
    return {"caster" if k == "kind" else f"caster_{k}": v for k, v in caster.items()}


def _caster_terms(message: str) -> str:
    """'RobotParams.caster_trail = ...' -> 'caster.trail (RobotParams.caster_trail) = ...'."""
    import re

    return re.sub(r"RobotParams\.caster_?(\w*)",
                  lambda m: f"caster.{m.group(1) or 'kind'} ({m.group(0)})", message)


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
    """``validate`` against the schema, with plug-in gains tables allowed (finite numbers)."""
    gains = data.get("gains")
    if isinstance(gains, Mapping):
        extra = {k: v for k, v in gains.items()
                 if k not in TREE["gains"] and _is_plugin_gains(k, data)}
        for key, table in extra.items():
            if not isinstance(table, Mapping):
                raise ScenarioError(f"{where}: key 'gains.{key}': expected a table, "
                                    f"got {table!r}")
            validate(table, dict.fromkeys(table, schema.ANY_NUMBER), where, f"gains.{key}.")
        if extra:
            data = {**data, "gains": {k: v for k, v in gains.items() if k not in extra}}
    validate(data, TREE, where)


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
    known = list_scenarios(search)
    raise ScenarioError(f"{name_or_path}: no scenario of that name"
                        f"{did_you_mean(name_or_path, known)}; expected one of "
                        f"{', '.join(known)} or a path to a .toml file")


def list_scenarios(search: Sequence[str | Path] = ()) -> list[str]:
    """Names of the scenarios on the search path (``search``, then ``scenarios/``)."""
    return sorted({p.stem for folder in search_path(search) for p in folder.glob("*.toml")})


def scenario_files(search: Sequence[str | Path] = ()) -> list[tuple[Path, list[Path]]]:
    """Each search-path folder with its scenario files, in lookup order (a name in an earlier
    folder shadows the same name later)."""
    return [(folder, sorted(folder.glob("*.toml"))) for folder in search_path(search)]


def _robot_value(value: Any, base: Path | None) -> Any:
    """A scenario's ``robot`` string as the absolute path of the robot file it names (a path
    relative to ``base``, or a shipped robot's name, which resolves to its file under
    ``models/``), so that it loads the same from anywhere."""
    if not isinstance(value, str):
        return value
    try:
        return str(robot_mod.resolve_robot(value, base).resolve())
    except robot_mod.RobotFileError as exc:
        raise ScenarioError(f"key 'robot': {exc}") from None


def load(name_or_path: str, overrides: Sequence[str] = (),
         search: Sequence[str | Path] = (), *, overrides_from: str = "--set") -> Scenario:
    """Load, override (``--set``) and validate a scenario; a name is looked up in ``search``
    (a user's folders) before the shipped ``scenarios/``. ``overrides_from`` names where the
    overrides came from in an error (``--set``, or the flags the command line turned into
    overrides, e.g. ``--duration -1``)."""
    path = resolve_path(name_or_path, search)
    where = str(path)
    try:
        text = path.read_text(encoding="utf-8")
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{where}: not valid TOML: {exc}") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ScenarioError(f"{where}: cannot read: {exc}") from None
    _validate_scenario(raw, where)
    if "robot" in raw:  # relative to the scenario file
        raw["robot"] = _with_where(where, _robot_value, raw["robot"], path.parent)
    if overrides:
        raw = _apply_overrides(raw, overrides)
        _validate_scenario(raw, f"{where} (with {overrides_from})")
        if "robot" in raw:  # a --set robot=FILE: relative to the working folder
            raw["robot"] = _with_where(where, _robot_value, raw["robot"], None)
    base = DEFAULTS
    robot = _robot_of(raw.get("robot"), where)
    if robot is not None and robot.physics_dt is not None:  # the scenario's own timing wins
        base = _merge(base, {"timing": {"physics_dt": robot.physics_dt}})
    controller = raw.get("controller", DEFAULTS["controller"])
    tuned_as = schema.ADAPTIVE_BASE.get(controller, controller)  # absmc starts from bsmc's
    gains_file = raw.get("gains_file", {}).get(tuned_as)
    if gains_file is not None:
        base = _merge(base, {"gains": _load_gains_file(path.parent / gains_file, tuned_as,
                                                           where, also=controller)})
    data = _merge(base, {k: v for k, v in raw.items() if k != "gains_file"})
    loaded = from_dict(data, where)
    _warn_if_cut(text, where)  # only for a file that loads: a refused one gets one line
    if loaded.ground is not None:  # a ramp the motors cannot climb: warned, run anyway
        climb = ground_mod.climb_warning(loaded.ground, loaded.plant_params(), where)
        if climb is not None:
            warnings.warn(ScenarioWarning(climb), stacklevel=2)
    return loaded


def _warn_if_cut(text: str, where: str) -> None:
    """Warn (:class:`ScenarioWarning`) when a scenario file's last line has no newline and
    holds a value: what a file cut off mid-line looks like (``duration = 30`` cut to
    ``duration = 3`` is valid TOML). A hand-written file has no digest, so this is a warning,
    not a refusal (some editors write no final newline); a file cut at a line boundary cannot
    be told from a shorter one. Tuned-gains files carry a digest and are refused instead."""
    if not text or text.endswith("\n"):
        return
    last = text.rsplit("\n", 1)[-1].split("#", 1)[0].strip()
    if "=" in last:
        warnings.warn(ScenarioWarning(
            f"{where}: the last line ({last!r}) has no newline at its end: is the file cut "
            "off? (loaded as it is)"), stacklevel=3)  # the caller of load


def _load_gains_file(path: Path, controller: str, where: str, also: str = "") -> dict[str, Any]:
    """The backstepping and ``controller`` gain tables of a tuned-gains TOML (``twmr-mj tune``
    writes them), and the ``also`` table where the file has one (an adaptive loop's law, tuned
    with its base's gains: ``gains_file.bsmc`` of an absmc run); the scenario's own
    ``[gains.*]`` and ``--set`` still override them."""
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
    picked = {k: v for k, v in gains.items() if k in ("backstepping", controller, also)}
    validate({"gains": picked}, TREE, str(path))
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


def _numbers(table: Mapping[str, Any]) -> dict[str, float]:
    """A table of numbers with its integers kept as ints (counts) and the rest as floats."""
    return {k: v if isinstance(v, int) else float(v) for k, v in table.items()}


def _ground_of(table: Mapping[str, Any] | None, scene_name: str, where: str
               ) -> ground_mod.Ground | None:
    """The ``[ground]`` table as a Ground, checked against the floor of the scenario's scene
    (``scene.xml``, an infinite plane, or the arena's finite floor)."""
    ground = ground_mod.from_table(table)
    if ground is not None:
        stem = "scene" if scene_name == "plain" else scene_name
        scene = paths.models_dir() / "twmr" / f"{stem}.xml"
        try:
            ground_mod.check_inside(ground, ground_mod.floor_bounds(scene), where)
        except ground_mod.GroundError as exc:
            raise ScenarioError(str(exc)) from None
    return ground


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
    n_sub = schema.check_relations(data, where)
    timing = data["timing"]
    sensors = data["sensors"]
    noise_std = [float(v) for v in sensors["pose_noise_std"]]
    if sensors["noise_power"] > 0:
        noise_std = [math.sqrt(sensors["noise_power"] / sensors["noise_sample_time"])] * 3
    caster = dict(data.get("caster", {}))
    try:
        nominal = nominal.with_(**caster_fields(caster))
    except ParameterError as exc:
        raise ScenarioError(f"{where}: key 'caster': {_caster_terms(str(exc))}") from None
    try:
        nominal.with_(**dict(data["plant_change"]))
    except ParameterError as exc:  # named by the file's key, not by the dataclass's field
        text = re.sub(r"RobotParams\.(\w+)", r"plant_change.\1", str(exc))
        raise ScenarioError(f"{where}: key 'plant_change': {text}") from None
    torque = data["disturbances"]["torque"]
    force = data["disturbances"]["force"]
    slip = data["disturbances"]["slip"]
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
        caster=MappingProxyType({k: v if k == "kind" else float(v) for k, v in caster.items()}),
        scene=str(data.get("scene", "plain")),
        robot_sensors=MappingProxyType({
            k: MappingProxyType(_numbers({**DEFAULTS["sensors"][k], **sensors.get(k, {})}))
            for k in ROBOT_SENSOR_TABLES}),
        fused=MappingProxyType(_numbers({**DEFAULTS["fused"], **data.get("fused", {})})),
        ground=_ground_of(data.get("ground"), str(data.get("scene", "plain")), where),
    )
    try:
        ref = scenario.make_reference()
    except (ValueError, TypeError) as exc:
        raise ScenarioError(f"{where}: key 'trajectory_params': {exc}") from None
    if scenario.ground is not None:  # the start clear of a ramp or bump (issue 16)
        pose = tuple(r + o for r, o in zip(ref.initial_pose(), scenario.initial_offset,
                                           strict=True))
        try:
            ground_mod.check_start(scenario.ground, pose,  # type: ignore[arg-type]
                                   scenario.plant_params(), where)
        except ground_mod.GroundError as exc:
            raise ScenarioError(str(exc)) from None
    return scenario
