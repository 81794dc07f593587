"""Robot files: a differential-drive robot given by its parameters, in TOML.

A robot file names the numbers of one robot (two driven wheels on one axle, a frictionless ball
caster, geared DC motors); ``load_robot`` turns it into a ``RobotParams``, the one parameter set
that both plants take their numbers from: ``twmr_mj.plant.build_spec`` writes it into the MJCF
model (``mujoco.MjSpec``, the structure of ``models/twmr/twmr.xml``), ``twmr_mj.analytic``
integrates it. So a robot file runs everywhere the thesis's robot runs: ``twmr-mj validate
--robot FILE`` (the cross-check suite), ``twmr-mj scenario NAME --robot FILE`` and a scenario's
``robot = "FILE"`` key. ``models/twmr.toml`` is the thesis's robot (equal to ``RobotParams()``),
``models/turtlebot3_burger.toml`` a ROBOTIS TurtleBot3 Burger from its published numbers;
``models/README.md`` explains both.

Keys (``[section] key``, unit, RobotParams field; ``ROBOT_KEYS`` is the one definition)::

    name, description                      text (optional)
    [body] mass                  [kg]      m: the whole robot, wheels and caster included
           yaw_inertia           [kg m^2]  I: about the vertical through the whole robot's CoM
           com_ahead_of_axle     [m]       d: CoM ahead of the axle midpoint, on the caster's
                                           side (negative with a caster behind the axle)
           chassis_com_height    [m]       chassis CoM above the axle (tipping only; optional, 0)
           chassis_tilt_inertia_ratio      chassis Ixx = Iyy = ratio * Izz, >= 0.5 (optional,
                                           0.55); only roll and pitch feel it
    [wheels] radius              [m]       R
             track               [m]       wheel separation, 2 L (centre to centre)
             mass                [kg]      one driven wheel (a solid disc)
             width               [m]       one driven wheel (its inertia about a diameter)
    [caster] x                   [m]       caster contact ahead of the axle (negative: behind);
                                           a swivel caster's swivel axis
             radius              [m]       ball radius, or a swivel caster's wheel radius
             kind                          "ball" (frictionless, default) or "swivel"
             trail               [m]       swivel: pivot to wheel axle, horizontal (optional)
             mount_height        [m]       swivel: pivot above the floor (optional)
             fork_drop           [m]       swivel: pivot to wheel axle, vertical (optional)
             mass                [kg]      swivel: fork and wheel (optional)
             rolling_resistance  [-]       swivel: rolling-resistance coefficient (optional)
             swivel_damping      [N m s/rad] swivel: swivel bearing damping (optional)
    [motor] resistance           [ohm]     Ra
            inductance           [H]       La: only 0 is modelled (optional, 0)
            torque_constant      [N m/A]   kt
            back_emf_constant    [V s/rad] kb
            gear_ratio                     N, rotor speed / wheel speed
            supply_voltage       [V]       |V| <= supply
            rotor_damping        [N m s/rad] b_m, viscous friction on the rotor (the wheel sees
                                           N^2 b_m; optional, 0)
            rotor_inertia        [kg m^2]  J_m (the wheel sees N^2 J_m; optional, 0)
    [simulation] physics_dt      [s]       the MuJoCo timestep this robot needs (optional:
                                           the scenario's, 1 ms by default). Not physics: a
                                           stiff motor (time constant ~ the step) needs less;
                                           a scenario's own timing.physics_dt still wins

Every value is checked at load; an error (``RobotFileError``, a ``ValueError``) is one line
naming the file, the key and what was expected: an unknown key, a missing one, a value that is
not a number or out of range, and the checks across keys of ``RobotParams`` (CoM between axle
and caster, wheels lighter than the robot, a yaw inertia the wheels alone do not exceed, a
physical chassis inertia).
"""

from __future__ import annotations

import math
import re
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

from twmr_mj import paths
from twmr_mj.names import did_you_mean
from twmr_mj.params import CASTERS, ParameterError, RobotParams


class RobotFileError(ValueError):
    """A robot file that cannot be used: one line naming file, key and expectation."""


@dataclass(frozen=True)
class Key:
    """One robot-file key: where it lives, the RobotParams field it sets, its rule and unit."""

    section: str
    key: str
    field: str
    unit: str
    rule: str  # "positive", "nonneg", "any", "zero"
    doc: str
    default: float | None = None  # None: required

    @property
    def path(self) -> str:
        return f"{self.section}.{self.key}"

    def to_file(self, value: float) -> float:
        """The file's value of a RobotParams field (only the track differs: 2 L)."""
        return 2.0 * value if self.field == "L" else value

    def to_field(self, value: float) -> float:
        return value / 2.0 if self.field == "L" else float(value)


ROBOT_KEYS: tuple[Key, ...] = (
    Key("body", "mass", "m", "kg", "positive", "the whole robot's mass, wheels included"),
    Key("body", "yaw_inertia", "I", "kg m^2", "positive",
        "the whole robot's yaw inertia about its CoM"),
    Key("body", "com_ahead_of_axle", "d", "m", "any",
        "CoM ahead of the axle midpoint (negative: behind, toward a rear caster)"),
    Key("body", "chassis_com_height", "chassis_com_z", "m", "any",
        "chassis CoM above the axle", 0.0),
    Key("body", "chassis_tilt_inertia_ratio", "chassis_tilt_inertia_ratio", "1", "positive",
        "chassis Ixx = Iyy = ratio * Izz", 0.55),
    Key("wheels", "radius", "R", "m", "positive", "driven-wheel radius"),
    Key("wheels", "track", "L", "m", "positive", "wheel separation, centre to centre (2 L)"),
    Key("wheels", "mass", "wheel_mass", "kg", "positive", "one driven wheel's mass"),
    Key("wheels", "width", "wheel_width", "m", "positive", "one driven wheel's width"),
    Key("caster", "x", "caster_x", "m", "any",
        "caster contact ahead of the axle (negative: behind)"),
    Key("caster", "radius", "caster_radius", "m", "positive", "caster ball radius"),
    *(Key("caster", key, f"caster_{key}", unit, "nonneg", f"swivel caster: {doc}",
          getattr(RobotParams(), f"caster_{key}"))
      for key, unit, doc in (
          ("trail", "m", "pivot to wheel axle, horizontal"),
          ("mount_height", "m", "pivot above the floor"),
          ("fork_drop", "m", "pivot to wheel axle, vertical"),
          ("mass", "kg", "fork and wheel"),
          ("rolling_resistance", "1", "rolling-resistance coefficient"),
          ("swivel_damping", "N m s/rad", "swivel bearing damping"))),
    Key("motor", "resistance", "Ra", "ohm", "positive", "armature resistance"),
    Key("motor", "inductance", "La", "H", "zero", "armature inductance (a static motor)", 0.0),
    Key("motor", "torque_constant", "kt", "N m/A", "positive", "torque constant"),
    Key("motor", "back_emf_constant", "kb", "V s/rad", "positive", "back-EMF constant"),
    Key("motor", "gear_ratio", "gear_ratio", "1", "positive", "rotor speed / wheel speed"),
    Key("motor", "supply_voltage", "supply_voltage", "V", "positive", "armature voltage limit"),
    Key("motor", "rotor_damping", "b_m", "N m s/rad", "nonneg",
        "viscous friction on the rotor", 0.0),
    Key("motor", "rotor_inertia", "J_m", "kg m^2", "nonneg", "rotor inertia", 0.0),
)
"""Every key of a robot file (module docstring), in file order."""

SIMULATION_KEYS = ("physics_dt",)
SECTIONS = (*dict.fromkeys(k.section for k in ROBOT_KEYS), "simulation")
TEXT_KEYS = ("name", "description")
CASTER_KIND = "kind"  # [caster] kind = "ball" | "swivel": RobotParams.caster, the one text key
_BY_FIELD = {k.field: k for k in ROBOT_KEYS}
assert set(_BY_FIELD) | {"caster"} == {f.name for f in fields(RobotParams)}, \
    "a RobotParams field unmapped"

_EXPECT = {"positive": "a finite number > 0", "nonneg": "a finite number >= 0",
           "any": "a finite number", "zero": "0 (only a static motor, La = 0, is modelled)"}


@dataclass(frozen=True)
class Robot:
    """A loaded robot file: its name, where it came from, and its parameters."""

    name: str
    description: str
    source: str
    params: RobotParams
    physics_dt: float | None = None


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _ok(rule: str, v: float) -> bool:
    return {"positive": v > 0, "nonneg": v >= 0, "any": True, "zero": v == 0}[rule]


def params_from_dict(data: Mapping[str, Any], where: str) -> RobotParams:
    """A robot file's content (a TOML table) checked and turned into ``RobotParams``.

    Raises:
        RobotFileError: unknown or missing keys, a wrong type or range, or a cross-key check of
            ``RobotParams`` (the message names the file's key).
    """
    for name, value in data.items():
        if name in TEXT_KEYS:
            if not isinstance(value, str):
                raise RobotFileError(f"{where}: key '{name}' = {value!r}: expected a string")
            continue
        if name not in SECTIONS:
            raise RobotFileError(f"{where}: unknown key {name!r}; expected one of "
                                 f"{', '.join((*TEXT_KEYS, *(f'[{s}]' for s in SECTIONS)))}")
        if not isinstance(value, Mapping):
            raise RobotFileError(f"{where}: key '{name}': expected a table [{name}], "
                                 f"got {value!r}")
        known = [k.key for k in ROBOT_KEYS if k.section == name] if name != "simulation" \
            else list(SIMULATION_KEYS)
        if name == "caster":
            known.append(CASTER_KIND)
        for key in value:
            if key not in known:
                raise RobotFileError(f"{where}: unknown key '{name}.{key}'; expected one of "
                                     f"{', '.join(f'{name}.{k}' for k in known)}")
    values: dict[str, Any] = {}
    kind = data.get("caster", {}).get(CASTER_KIND, "ball")
    if kind not in CASTERS:
        raise RobotFileError(f"{where}: key 'caster.{CASTER_KIND}' = {kind!r}: expected one of "
                             f"{', '.join(repr(c) for c in CASTERS)}")
    values["caster"] = kind
    for k in ROBOT_KEYS:
        table = data.get(k.section, {})
        if k.key not in table:
            if k.default is None:
                raise RobotFileError(f"{where}: key '{k.path}' is missing; expected "
                                     f"{_EXPECT[k.rule]} [{k.unit}] ({k.doc})")
            values[k.field] = k.default
            continue
        v = table[k.key]
        if not (_is_number(v) and _ok(k.rule, v)):
            raise RobotFileError(f"{where}: key '{k.path}' = {v!r}: expected {_EXPECT[k.rule]} "
                                 f"[{k.unit}] ({k.doc})")
        values[k.field] = k.to_field(v)
    try:
        return RobotParams(**values)
    except ParameterError as exc:
        raise RobotFileError(f"{where}: {_file_terms(str(exc))}") from None


def _file_terms(message: str) -> str:
    """A ``RobotParams`` message in the file's terms: 'RobotParams.R = 0: ...' -> "key
    'wheels.radius' (R) = 0: ..."."""
    def key(match: re.Match[str]) -> str:
        k = _BY_FIELD.get(match.group(1))
        return f"key '{k.path}' ({match.group(1)})" if k is not None else match.group(0)

    return re.sub(r"RobotParams\.(\w+)", key, message)


def params_to_dict(params: RobotParams, name: str = "", description: str = "") -> dict[str, Any]:
    """The robot-file table of a parameter set (``params_from_dict`` inverts it exactly)."""
    out: dict[str, Any] = {}
    if name:
        out["name"] = name
    if description:
        out["description"] = description
    for k in ROBOT_KEYS:
        if k.field.startswith("caster_") and k.field not in ("caster_x", "caster_radius") \
                and not params.swivel:
            continue  # a ball caster's file has no swivel keys (as before issue 19)
        out.setdefault(k.section, {})[k.key] = k.to_file(getattr(params, k.field))
    if params.swivel:
        out["caster"][CASTER_KIND] = params.caster
    return out


def resolve_robot(name_or_path: str, base: Path | None = None) -> Path:
    """A shipped robot's name (``models/NAME.toml``) or a path to a robot file (relative to
    ``base``, default the working folder).

    Raises:
        RobotFileError: no such file or name.
    """
    p = Path(name_or_path)
    if p.suffix == ".toml" or "/" in name_or_path or p.is_absolute():
        path = p if p.is_absolute() or base is None else base / p
        if not path.is_file():
            raise RobotFileError(f"{path}: no such robot file")
        return path
    candidate = paths.models_dir() / f"{name_or_path}.toml"
    if not candidate.is_file():
        known = list_robots()
        raise RobotFileError(f"{name_or_path}: no robot of that name"
                             f"{did_you_mean(name_or_path, known)}; expected one of "
                             f"{', '.join(known) or 'none'} or a path to a .toml file")
    return candidate


def list_robots() -> list[str]:
    """Names of the shipped robot files (``models/*.toml``)."""
    return sorted(p.stem for p in paths.models_dir().glob("*.toml"))


def load_robot(name_or_path: str, base: Path | None = None) -> Robot:
    """Read and check a robot file (a shipped name or a path).

    Raises:
        RobotFileError: missing file, not TOML, or any key wrong (module docstring).
    """
    path = resolve_robot(name_or_path, base)
    where = str(path)
    try:
        raw = tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise RobotFileError(f"{where}: not valid TOML: {exc}") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise RobotFileError(f"{where}: cannot read: {exc}") from None
    return robot_from_dict(raw, where, path.stem)


def robot_from_dict(data: Mapping[str, Any], where: str, default_name: str = "") -> Robot:
    """A ``Robot`` from a robot file's table (``load_robot`` reads the file; a scenario's inline
    ``[robot]`` table comes here directly)."""
    params = params_from_dict(data, where)
    dt = data.get("simulation", {}).get("physics_dt")
    if dt is not None and not (_is_number(dt) and dt > 0):
        raise RobotFileError(f"{where}: key 'simulation.physics_dt' = {dt!r}: expected a "
                             "finite number > 0 [s]")
    return Robot(data.get("name", default_name), data.get("description", ""), where, params,
                 None if dt is None else float(dt))


def robot_to_dict(robot: Robot) -> dict[str, Any]:
    """The robot-file table of a ``Robot`` (``robot_from_dict`` inverts it)."""
    out = params_to_dict(robot.params, robot.name, robot.description)
    if robot.physics_dt is not None:
        out["simulation"] = {"physics_dt": robot.physics_dt}
    return out


def to_mjcf(robot: Robot) -> str:
    """The MJCF scene of a robot as XML text (``build_spec`` then ``MjSpec.to_xml``), for
    reading: MuJoCo's writer prints 6 significant digits, so the plants are built from the spec
    (exact), never from this text."""
    from twmr_mj.plant import build_spec

    spec = build_spec(robot.params)
    if robot.physics_dt is not None:
        spec.option.timestep = robot.physics_dt
    spec.compile()
    xml: str = spec.to_xml()
    return xml


def summary(robot: Robot) -> str:
    """A few derived figures of a robot, for a reader to sanity-check a file."""
    p = robot.params
    lines = [f"robot {robot.name} ({robot.source})"]
    if robot.description:
        lines.append(f"  {robot.description}")
    rows = (("stall torque per wheel [N m]", p.stall_torque),
            ("no-load wheel speed [rad/s]", p.no_load_speed),
            ("no-load forward speed [m/s]", p.no_load_speed * p.R),
            ("chassis mass [kg]", p.chassis_mass),
            ("chassis CoM ahead of the axle [m]", p.chassis_com_x),
            ("chassis Izz about its CoM [kg m^2]", p.chassis_inertia_zz),
            ("wheel spin inertia [kg m^2]", p.wheel_spin_inertia),
            ("wheel viscous friction N^2 b_m [N m s/rad]", p.wheel_damping),
            ("motor damping N^2 kt kb / Ra [N m s/rad]",
             p.gear_ratio**2 * p.kt * p.kb / p.Ra))
    lines += [f"  {label:<44} {value:.6g}" for label, value in rows]
    return "\n".join(lines)
