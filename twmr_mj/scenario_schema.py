"""The scenario schema: every key of a scenario file in one table, ``SCHEMA``.

Each entry is a :class:`Key`: its dotted path, its rule (a :class:`twmr_mj.checks.Rule`: type
and range, with the text an error gives), its default, its unit and its documentation.
Everything else is made from the table:

* ``DEFAULTS``, the nested dict a scenario file's keys are merged into;
* ``TREE``, the nested lookup the validator walks (:func:`validate`), with the key order of
  ``SCHEMA`` (the order an "unknown key" error lists them in);
* the key documentation: :func:`key_rows`, printed by ``twmr-mj list --keys``.

A table (``[timing]``) is an entry of its own (rule :data:`TABLE`, unit ``-``), placed before
its keys; ``trajectory_params`` is a free table (:data:`FREE_TABLE`: checked by the
reference's own constructor). A key without a default (``robot``, ``gains_file.*``,
``plant_change.*``) is left out of ``DEFAULTS``. Unitless values have the unit ``-``.

The checks that relate two keys (``control_dt`` a multiple of ``physics_dt``, a window's end
after its start, ...) are :func:`check_relations`; they are said in those keys' docs too.

Plain dataclasses, not pydantic or msgspec: the rules are a type and a bound, the error text of
every key is fixed (tests pin it; pydantic's and msgspec's would have to be translated back),
``bool`` must not pass for a number and NaN/inf never, and the schema is read as data (for
defaults, docs and the bad-input tests) more than it is used to parse.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from twmr_mj import plugins, references
from twmr_mj.checks import (
    ANY_NUMBER,
    FREE_TABLE,
    NONNEG,
    NUMBER,
    POSITIVE,
    PROBABILITY,
    TABLE,
    TEXT,
    VEC3_NONNEG,
    Rule,
    integer,
    number,
    one_of,
)
from twmr_mj.names import suggest
from twmr_mj.params import CASTERS

CONTROLLERS = ("bsmc", "bfsmc", "pi", "absmc", "abfsmc")
ESTIMATORS = ("ekf", "measurement", "truth", "fused")
SCENES = ("plain", "arena")
PLANT_MODES = ("voltage", "torque")

UNITLESS = "-"


class ScenarioError(ValueError):
    """A scenario that cannot run: one line naming file, key and expectation."""


class ScenarioWarning(UserWarning):
    """A scenario that loads but looks damaged (a file cut off mid-line): the CLI prints it as
    one ``twmr-mj: warning:`` line on stderr and goes on."""


class _Absent:
    """The default of a key that has none (left out of ``DEFAULTS``)."""

    def __repr__(self) -> str:
        return "ABSENT"


ABSENT: Any = _Absent()


def _controller_expect() -> str:
    return (f"one of {', '.join(CONTROLLERS)}, an installed plug-in controller "
            f"({', '.join(plugins.entry_points()) or 'none installed'}) or package.module:Class")


CONTROLLER = Rule("string", str, _controller_expect,
                  lambda x: x in CONTROLLERS or ":" in x or x in plugins.entry_points(),
                  " | ".join(CONTROLLERS) + " | plug-in | module:Class")
ROBOT = Rule("string|table", (str, dict),
             "a robot file's name or path, or a table of its keys (twmr_mj.robot)")
GAINS_FILE = Rule("string", str, "a path to a gains TOML, relative to the scenario")


@dataclass(frozen=True)
class Key:
    """One key of a scenario file.

    Attributes:
        path: dotted, as in ``--set`` (``gains.bsmc.k_v``).
        rule: type and range (:class:`Rule`); :data:`TABLE` for a table of keys.
        default: the value when the file does not give it; :data:`ABSENT` for none.
        unit: SI unit (``s``, ``m``, ``rad/s``, ``N m``), ``-`` for none.
        doc: what it is, with the thesis's equation where there is one.
    """

    path: str
    rule: Rule
    default: Any
    unit: str
    doc: str


def _t(path: str, doc: str, default: Any = ABSENT) -> Key:
    return Key(path, TABLE, default, UNITLESS, doc)


def _pos(path: str, default: float, unit: str, doc: str) -> Key:
    return Key(path, POSITIVE, default, unit, doc)


def _nonneg(path: str, default: float, unit: str, doc: str) -> Key:
    return Key(path, NONNEG, default, unit, doc)


def _any(path: str, default: float, unit: str, doc: str) -> Key:
    return Key(path, ANY_NUMBER, default, unit, doc)


def _adaptive(c: str, base: str, gain: str) -> tuple[Key, ...]:
    """[gains.absmc] / [gains.abfsmc]: the Plestan adaptation law (controllers/adaptive.py) on
    top of the base controller's own table, whose gains are the starting point K0."""
    return (
        _t(f"gains.{c}", f"{base} with the adaptive switching gain of Plestan et al. 2010: "
                         f"dK/dt = gamma K0 |s| sign(|s| - eps), K in [k_min_ratio, "
                         f"k_max_ratio] K0; K0 and the other gains from [gains.{base}]"),
        _nonneg(f"gains.{c}.gamma_v", 2.0, "1/m", f"relative adaptation rate of {gain}_v "
                "(0 = fixed gain)"),
        _nonneg(f"gains.{c}.gamma_w", 2.0, "1/rad", f"relative adaptation rate of {gain}_w"),
        _pos(f"gains.{c}.eps_v", 0.02, "m/s", "band |s1| <= eps_v inside which the gain decays"),
        _pos(f"gains.{c}.eps_w", 0.02, "rad/s", "band |s2| <= eps_w inside which the gain decays"),
        Key(f"gains.{c}.k_min_ratio", _RATIO_MIN, 0.25, UNITLESS, "gain floor / K0"),
        Key(f"gains.{c}.k_max_ratio", number(at_least=1.0), 4.0, UNITLESS, "gain ceiling / K0"),
    )


_RATIO_MIN = Rule("number", NUMBER, "a number in (0, 1]", lambda x: bool(0 < x <= 1), "(0, 1]")
_ADAPTIVE = (*_adaptive("absmc", "bsmc", "k"), *_adaptive("abfsmc", "bfsmc", "k_u"))

# ---- issue 16: the robot's own sensors and the fused localisation (twmr_mj.sensors,
# twmr_mj.localisation); the defaults are the sensors' spec defaults, whose docstrings cite them
_INT1 = integer(at_least=1)
_ROBOT_SENSORS: tuple[Key, ...] = (
    _t("sensors.encoder", "wheel encoders as quantised counts (twmr_mj.sensors.encoder): "
                          "4 lines gear_ratio counts per wheel revolution"),
    Key("sensors.encoder.lines", _INT1, 500, UNITLESS, "encoder lines per motor revolution"),
    _pos("sensors.encoder.gear_ratio", 2.0, UNITLESS, "motor turns per wheel turn"),
    _t("sensors.imu", "6-axis IMU, BMI088 figures (twmr_mj.sensors.imu)"),
    _pos("sensors.imu.rate", 200.0, "Hz", "output data rate: 1/control_dt divided by a whole "
                                          "number"),
    _nonneg("sensors.imu.gyro_noise_density", 2.443460952792061e-4, "rad/s/Hz^1/2",
            "gyro white noise density"),
    _nonneg("sensors.imu.gyro_bias_std", 8.726646259971648e-4, "rad/s",
            "std of the gyro's turn-on bias"),
    _nonneg("sensors.imu.gyro_bias_walk", 4e-5, "rad/s^2/Hz^1/2", "gyro bias random walk"),
    _nonneg("sensors.imu.accel_noise_density", 1.569064e-3, "m/s^2/Hz^1/2",
            "accelerometer white noise density"),
    _nonneg("sensors.imu.accel_bias_std", 0.04903325, "m/s^2", "accelerometer bias std"),
    _t("sensors.lidar", "planar 360-degree lidar, RPLIDAR A1-like (twmr_mj.sensors.lidar); "
                        "needs scene = \"arena\""),
    Key("sensors.lidar.rays", _INT1, 360, UNITLESS, "rays per scan"),
    _pos("sensors.lidar.rate", 10.0, "Hz", "scans per second: 1/control_dt divided by a whole "
                                           "number"),
    _pos("sensors.lidar.max_range", 12.0, "m", "longest return"),
    _nonneg("sensors.lidar.min_range", 0.15, "m", "shortest return; < max_range"),
    _nonneg("sensors.lidar.range_noise", 0.01, UNITLESS, "range std / range"),
    Key("sensors.lidar.dropout_probability", PROBABILITY, 0.02, UNITLESS,
        "chance a return is lost; < 1"),
)
_FUSED: tuple[Key, ...] = (
    _t("fused", "the encoder + gyro + lidar EKF of estimator = \"fused\" "
                "(twmr_mj.localisation.fused)"),
    _nonneg("fused.k_dist", 1e-4, "m^2/m", "longitudinal slip variance per metre"),
    _nonneg("fused.k_lat", 1e-5, "m^2/m", "lateral slip variance per metre"),
    _nonneg("fused.range_floor", 0.01, "m", "range std added to the lidar's (map, timing)"),
    Key("fused.beam_stride", _INT1, 10, UNITLESS, "use every n-th lidar ray"),
    _pos("fused.beam_gate", 10.827566170662733, UNITLESS,
         "per-beam NIS gate (chi-square 1 dof; 10.83 = p 0.001)"),
    Key("fused.min_beams", _INT1, 6, UNITLESS, "fewest accepted beams for an update"),
    Key("fused.min_accept", PROBABILITY, 0.5, UNITLESS,
        "least accepted fraction of the usable beams for an update"),
    Key("fused.reacquire_after", integer(note="(0 = never)"), 5, UNITLESS,
        "re-initialise from the scan after this many consecutive rejected scans"),
    _pos("fused.search_radius", 1.0, "m", "the re-initialisation's search box, x and y"),
    _pos("fused.search_heading", 0.5, "rad", "the re-initialisation's search in theta"),
    Key("fused.slip_window", _INT1, 20, UNITLESS, "IMU samples the slip detector averages"),
    _pos("fused.slip_threshold", 0.1, "rad/s", "odometry-gyro yaw-rate gap that flags slip"),
    Key("fused.slip_inflation", number(at_least=1.0), 100.0, UNITLESS,
        "odometry noise factor while slip is flagged"),
)
ADAPTIVE_BASE = {"absmc": "bsmc", "abfsmc": "bfsmc"}
"""The adaptive controllers' base: its [gains.<base>] table (and gains file) gives K0."""

_ANGLE = Rule("number", NUMBER, "a number in (0, 90) deg", lambda x: bool(0 < x < 90),
              "(0, 90)")
_PERCENT = Rule("number", NUMBER, "a number in (0, 50) %", lambda x: bool(0 < x < 50), "(0, 50)")


def _ground_keys() -> tuple[Key, ...]:
    """[ground.*] (issue 16, twmr_mj.ground): every key optional, its default in brackets
    (twmr_mj.ground's dataclasses)."""
    def k(path: str, rule: Rule, unit: str, doc: str) -> Key:
        return Key(f"ground.{path}", rule, ABSENT, unit, doc)

    return (
        _t("ground", "unfamiliar ground (issue 16, twmr_mj.ground): changes the MuJoCo plant "
                     "only, the controllers keep the nominal model; each variant optional"),
        _t("ground.patch", "a low-friction rectangle (axis-aligned; the driven wheels slip)"),
        k("patch.x", ANY_NUMBER, "m", "centre x [0]"),
        k("patch.y", ANY_NUMBER, "m", "centre y [0]"),
        k("patch.length", POSITIVE, "m", "size along x [1]; inside the scene's floor"),
        k("patch.width", POSITIVE, "m", "size along y [1]"),
        k("patch.mu", NONNEG, UNITLESS, "sliding friction of the wheel contact [0.1]"),
        _t("ground.ramp", "a trapezoidal hill: up-slope, flat top, down-slope"),
        k("ramp.x", ANY_NUMBER, "m", "centre x [0]"),
        k("ramp.y", ANY_NUMBER, "m", "centre y [0]"),
        k("ramp.yaw", ANY_NUMBER, "rad", "heading it climbs along [0]"),
        k("ramp.angle", _ANGLE, "deg", "slope; steeper than the stall torque holds is warned "
                                       "(run anyway) [5]"),
        k("ramp.height", POSITIVE, "m", "height of the flat top [0.05]"),
        k("ramp.top_length", NONNEG, "m", "length of the flat top [0.5]"),
        k("ramp.width", POSITIVE, "m", "width across [1]"),
        _t("ground.bump", "a threshold: a box with a sharp edge"),
        k("bump.x", ANY_NUMBER, "m", "centre x [0]"),
        k("bump.y", ANY_NUMBER, "m", "centre y [0]"),
        k("bump.yaw", ANY_NUMBER, "rad", "heading of its length [0]"),
        k("bump.height", POSITIVE, "m", "height [0.01]"),
        k("bump.length", POSITIVE, "m", "length along yaw [0.05]"),
        k("bump.width", POSITIVE, "m", "width across [1]"),
        _t("ground.payload", "a mass fixed to the chassis (shifts the CoM)"),
        k("payload.mass", POSITIVE, "kg", "mass [2]"),
        k("payload.x", ANY_NUMBER, "m", "position ahead of the axle midpoint A [0.1]"),
        k("payload.y", ANY_NUMBER, "m", "position to the left of A [0]"),
        k("payload.z", ANY_NUMBER, "m", "height above A [0.05]"),
        _t("ground.worn_wheel", "one wheel's radius smaller by a percentage"),
        k("worn_wheel.side", one_of(("right", "left")), UNITLESS, "which wheel [right]"),
        k("worn_wheel.percent", _PERCENT, "%", "radius R (1 - percent / 100) [1]"),
    )


_GROUND = _ground_keys()

SCHEMA: tuple[Key, ...] = (
    Key("name", TEXT, "unnamed", UNITLESS, "the scenario's name"),
    Key("description", TEXT, "", UNITLESS, "one line on what it shows"),
    Key("trajectory", one_of(tuple(references.REFERENCES)), "circle", UNITLESS,
        "the reference trajectory (twmr_mj.references)"),
    Key("duration", POSITIVE, 30.0, "s", "length of the run; at least one control step"),
    Key("controller", CONTROLLER, "bfsmc", UNITLESS,
        "the inner loop: a built-in, an installed plug-in's name or package.module:Class "
        "(twmr_mj.plugins)"),
    Key("estimator", one_of(ESTIMATORS), "ekf", UNITLESS, "the pose the controller uses"),
    Key("plant", one_of(PLANT_MODES), "voltage", UNITLESS,
        "voltage: DC motors with the supply limit; torque: ideal wheel torques"),
    Key("scene", one_of(SCENES), "plain", UNITLESS,
        "plain: the open floor (models/twmr/scene.xml); arena: the walled hall with the "
        "lidar's map (models/twmr/arena.xml, arena_map.toml)"),
    Key("seed", integer(), 0, UNITLESS, "seeds every random draw of the run"),
    Key("robot", ROBOT, ABSENT, UNITLESS,
        "a robot file (twmr_mj.robot) by the name of a shipped one (models/NAME.toml) or a "
        "path relative to the scenario, or an inline table of its keys; default the thesis's "
        "robot, whose [simulation] physics_dt is then the default timestep"),
    Key("trajectory_params", FREE_TABLE, {}, UNITLESS,
        "passed to the reference's constructor, which checks them (twmr_mj.references)"),
    _t("initial_offset", "the robot's start pose minus the reference's start pose"),
    _any("initial_offset.x", -0.1, "m", "start offset in x"),
    _any("initial_offset.y", 0.1, "m", "start offset in y"),
    _any("initial_offset.theta", 0.2, "rad", "start offset in heading"),
    _t("timing", "physics and control periods"),
    _pos("timing.physics_dt", 0.001, "s", "MuJoCo's timestep"),
    _pos("timing.control_dt", 0.001, "s",
         "control period: an integer multiple of physics_dt"),
    _t("gains", "controller gains, a table per controller; [gains.<plug-in>] holds a plug-in "
                "controller's keyword arguments (numbers), named by its entry point or class"),
    _t("gains.backstepping", "the Kanayama outer loop, eq 4.18"),
    _pos("gains.backstepping.k1", 3.0, "1/s", "v_c = v_r cos(theta_e) + k1 x_e"),
    _pos("gains.backstepping.k2", 10.0, "1/m^2", "w_c = w_r + v_r (k2 y_e + k3 sin(theta_e))"),
    _pos("gains.backstepping.k3", 4.0, "1/m", "w_c = w_r + v_r (k2 y_e + k3 sin(theta_e))"),
    _t("gains.bsmc", "backstepping sliding mode, eq 4.23-4.33: u = k tanh(s/alpha)"),
    _pos("gains.bsmc.beta_v", 10.0, "1/s", "surface integral gain, v channel (eq 4.23)"),
    _pos("gains.bsmc.beta_w", 10.0, "1/s", "surface integral gain, w channel"),
    _pos("gains.bsmc.k_v", 2.0, "m/s^2", "switching gain, v channel"),
    _pos("gains.bsmc.k_w", 4.0, "rad/s^2", "switching gain, w channel"),
    _pos("gains.bsmc.alpha", 0.05, "m/s, rad/s", "boundary-layer width of tanh(s/alpha) "
                                                "(the unit of s)"),
    _t("gains.bfsmc", "backstepping fuzzy sliding mode, eq 4.42: u = k_u FLC(k_s s, k_sdot s_dot)"),
    _pos("gains.bfsmc.beta_v", 10.0, "1/s", "surface integral gain, v channel"),
    _pos("gains.bfsmc.beta_w", 10.0, "1/s", "surface integral gain, w channel"),
    _pos("gains.bfsmc.k_s_v", 10.0, "s/m", "fuzzy input scaling of s, v channel"),
    _pos("gains.bfsmc.k_sdot_v", 0.01, "s^2/m", "fuzzy input scaling of s_dot, v channel"),
    _pos("gains.bfsmc.k_u_v", 3.0, "m/s^2", "fuzzy output scaling, v channel"),
    _pos("gains.bfsmc.k_s_w", 10.0, "s/rad", "fuzzy input scaling of s, w channel"),
    _pos("gains.bfsmc.k_sdot_w", 0.01, "s^2/rad", "fuzzy input scaling of s_dot, w channel"),
    _pos("gains.bfsmc.k_u_w", 5.0, "rad/s^2", "fuzzy output scaling, w channel"),
    _t("gains.pi", "the conventional PI velocity loop"),
    _pos("gains.pi.kp_v", 20.0, "1/s", "proportional gain, v channel"),
    _nonneg("gains.pi.ki_v", 100.0, "1/s^2", "integral gain, v channel"),
    _pos("gains.pi.kp_w", 20.0, "1/s", "proportional gain, w channel"),
    _nonneg("gains.pi.ki_w", 100.0, "1/s^2", "integral gain, w channel"),
    *_ADAPTIVE,
    _t("sensors", "the pose measurement and the wheel encoders"),
    _pos("sensors.pose_rate", 100.0, "Hz", "pose measurement rate; <= 1/control_dt"),
    Key("sensors.pose_noise_std", VEC3_NONNEG, [0.002, 0.002, 0.002], "m, m, rad",
        "white pose noise std of x, y, theta"),
    _nonneg("sensors.encoder_noise_std", 0.0, "rad/s", "white wheel-speed noise std"),
    _nonneg("sensors.noise_power", 0.0, "m^2 s",
            "pose noise as the thesis gives it (5.3): variance = power / sample time; "
            "> 0 overrides pose_noise_std"),
    _pos("sensors.noise_sample_time", 0.001, "s", "the sample time of noise_power"),
    *_ROBOT_SENSORS,
    _t("ekf", "the pose estimator (twmr_mj.estimator)"),
    _nonneg("ekf.sigma_v", 0.01, "m/s", "process noise std of the speed"),
    _nonneg("ekf.sigma_w", 0.02, "rad/s", "process noise std of the turn rate"),
    _nonneg("ekf.gate", 16.27, UNITLESS, "NIS gate threshold (chi-square, 3 dof); 0 = no gate"),
    Key("ekf.reacquire_after", integer(note="(0 = never)"), 20, UNITLESS,
        "restart from the measurement after this many consecutive gate rejections; 0 = never"),
    *_FUSED,
    _t("limits", "when a run stops"),
    _pos("limits.max_error", 2.0, "m", "the run stops when the tracking error passes it"),
    _t("gains_file", "a gains TOML per controller (twmr-mj tune writes them), relative to the "
                     "scenario; its [gains.backstepping] and [gains.<controller>] apply when that "
                     "controller runs (the scenario's own [gains.*] and --set still win)"),
    *(Key(f"gains_file.{c}", GAINS_FILE, ABSENT, UNITLESS, f"the gains file for {c}")
      for c in CONTROLLERS if c not in ADAPTIVE_BASE),  # absmc uses gains_file.bsmc
    _t("disturbances", "disturbances of chapter 5"),
    _t("disturbances.torque", "eq 5.4 on both wheels: step for t < step_until, "
                              "sine_amplitude sin(sine_omega t) after"),
    _any("disturbances.torque.step", 0.0, "N m", "step torque"),
    _nonneg("disturbances.torque.step_until", 0.0, "s", "end of the step"),
    _any("disturbances.torque.sine_amplitude", 0.0, "N m", "sine torque amplitude"),
    _nonneg("disturbances.torque.sine_omega", 0.0, "rad/s", "sine torque frequency"),
    _t("disturbances.force", "a world-frame force on the chassis (a push; large and short it is "
                             "a shove that makes wheels slip)"),
    _any("disturbances.force.fx", 0.0, "N", "force in x"),
    _nonneg("disturbances.force.fx_start", 0.0, "s", "fx on from this time"),
    _nonneg("disturbances.force.fx_end", 0.0, "s", "fx off at this time; >= fx_start"),
    _any("disturbances.force.fy", 0.0, "N", "force in y"),
    _nonneg("disturbances.force.fy_start", 0.0, "s", "fy on from this time"),
    _nonneg("disturbances.force.fy_end", 0.0, "s", "fy off at this time; >= fy_start"),
    _t("disturbances.slip", "eq 5.5 as the thesis writes it, a velocity added to the kinematics "
                            "(x_dot = v cos(theta) + f_x): the chassis moves by (vx dt, vy dt) "
                            "each control step in the window, on top of what the wheels do"),
    _any("disturbances.slip.vx", 0.0, "m/s", "slip velocity in x"),
    _nonneg("disturbances.slip.vx_start", 0.0, "s", "vx on from this time"),
    _nonneg("disturbances.slip.vx_end", 0.0, "s", "vx off at this time; >= vx_start"),
    _any("disturbances.slip.vy", 0.0, "m/s", "slip velocity in y"),
    _nonneg("disturbances.slip.vy_start", 0.0, "s", "vy on from this time"),
    _nonneg("disturbances.slip.vy_end", 0.0, "s", "vy off at this time; >= vy_start"),
    _t("plant_change", "RobotParams fields changed in the MuJoCo plant only; the controllers "
                       "keep the nominal values", {}),
    *(Key(f"plant_change.{k}", POSITIVE, ABSENT, unit, doc) for k, unit, doc in (
        ("m", "kg", "total mass"), ("I", "kg m^2", "yaw moment of inertia"),
        ("d", "m", "CoM distance ahead of the wheel axle"), ("R", "m", "wheel radius"),
        ("L", "m", "half track"), ("b_m", "N m s/rad", "viscous friction on the motor rotor"),
        ("Ra", "ohm", "armature resistance"), ("kt", "N m/A", "motor torque constant"),
        ("kb", "V s/rad", "motor back-EMF constant"), ("wheel_mass", "kg", "one wheel's mass"),
        ("supply_voltage", "V", "armature voltage limit"))),
    _t("caster", "the robot's caster (issue 19; models/twmr/README.md): every key defaults to "
                 "the robot's own (the thesis's: a frictionless ball; its swivel numbers in "
                 "brackets); the MuJoCo plant builds it, the analytic one adds its rolling "
                 "resistance, the controllers never see it"),
    Key("caster.kind", one_of(CASTERS), ABSENT, UNITLESS,
        "ball (frictionless) or swivel (hinge, trail, rolling wheel) [ball]"),
    *(Key(f"caster.{k}", NONNEG, ABSENT, unit, doc) for k, unit, doc in (
        ("trail", "m", "swivel: pivot to wheel axle, horizontal; < |caster_x - d| [0.03]"),
        ("mount_height", "m", "swivel: pivot above the floor; = fork_drop + the wheel radius "
                              "[0.065]"),
        ("fork_drop", "m", "swivel: pivot to wheel axle, vertical [0.04]"),
        ("mass", "kg", "swivel: fork and wheel, inside the robot's mass [0.1]"),
        ("rolling_resistance", UNITLESS, "swivel: rolling-resistance coefficient c_rr [0.015]"),
        ("swivel_damping", "N m s/rad", "swivel: swivel bearing damping [1e-4]"))),
    *_GROUND,
    _t("friction", "Coulomb friction torque on each wheel (5.4.4.3)"),
    _nonneg("friction.right", 0.0, "N m", "right wheel"),
    _nonneg("friction.left", 0.0, "N m", "left wheel"),
    _t("faults", "injected faults"),
    _nonneg("faults.dropout_start", 0.0, "s",
            "no pose measurement from here (the EKF predicts on odometry; counted)"),
    _nonneg("faults.dropout_end", 0.0, "s", "end of the dropout; >= dropout_start"),
    Key("faults.dropout_probability", PROBABILITY, 0.0, UNITLESS,
        "each pose measurement lost with this probability"),
    Key("faults.outlier_probability", PROBABILITY, 0.0, UNITLESS,
        "each pose measurement displaced by outlier_size with this probability"),
    _nonneg("faults.outlier_size", 0.0, "m",
            "an outlier's displacement, in a random direction (the EKF's gate should reject "
            "it; counted)"),
    _nonneg("faults.voltage_limit_right", 0.0, "V",
            "a weak motor: a lower supply limit on the right (0 = the nominal supply)"),
    _nonneg("faults.voltage_limit_left", 0.0, "V", "the same on the left"),
    _nonneg("faults.nan_at", 0.0, "s",
            "inject a non-finite wheel speed at this time (tests the stop path; 0 = never)"),
)


def _build_tree(schema: Sequence[Key]) -> dict[str, Any]:
    """The nested lookup: a table's keys as a dict (in ``schema`` order), a value as its Key."""
    tree: dict[str, Any] = {}
    for key in schema:
        *parents, name = key.path.split(".")
        node = tree
        for part in parents:
            node = node[part]  # a table is declared before its keys
            if not isinstance(node, dict):
                raise TypeError(f"{key.path}: {part} is not a table")
        node[name] = {} if key.rule.kind == "table" else key
    return tree


def _build_defaults(schema: Sequence[Key]) -> dict[str, Any]:
    """The nested defaults, in ``schema`` order: a table appears when a key of it has a default
    (or its own default is ``{}``, as ``plant_change``'s)."""
    out: dict[str, Any] = {}
    for key in schema:
        if key.default is ABSENT:
            continue
        *parents, name = key.path.split(".")
        node = out
        for part in parents:
            node = node.setdefault(part, {})
        node.setdefault(name, _copy(key.default))
    return out


def _copy(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _copy(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_copy(v) for v in value]
    return value


TREE: dict[str, Any] = _build_tree(SCHEMA)
DEFAULTS: dict[str, Any] = _build_defaults(SCHEMA)


def validate(data: Mapping[str, Any], tree: Mapping[str, Any], where: str,
             prefix: str = "") -> None:
    """Check every key of ``data`` against ``tree`` (a table of :data:`TREE`, or any nested
    dict of Keys and Rules); the first bad key raises.

    Raises:
        ScenarioError: ``{where}: unknown key ...`` or ``{where}: key '...' ...: expected ...``.
    """
    for key, value in data.items():
        path = f"{prefix}{key}"
        if key not in tree:
            hint = suggest(key, list(tree))  # the last part only: the prefix is shared
            raise ScenarioError(f"{where}: unknown key {path!r}"
                                f"{'' if hint is None else f' (did you mean {prefix + hint!r}?)'}"
                                f"; expected one of {', '.join(prefix + k for k in tree)}")
        entry = tree[key]
        if isinstance(entry, dict):
            if not isinstance(value, Mapping):
                raise ScenarioError(f"{where}: {TABLE.error(path, value)}")
            validate(value, entry, where, f"{path}.")
            continue
        rule = entry.rule if isinstance(entry, Key) else entry
        if not rule.accepts(value):
            raise ScenarioError(f"{where}: {rule.error(path, value)}")


def check_relations(data: Mapping[str, Any], where: str) -> int:
    """The checks between keys of a complete scenario dict (defaults merged, every key valid on
    its own), in a fixed order; returns the substep count control_dt / physics_dt.

    Raises:
        ScenarioError: the first relation that does not hold, naming the later key.
    """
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
    for name, prefix in (("force", "f"), ("slip", "v")):
        table = data["disturbances"][name]
        for axis in ("x", "y"):
            start, end = table[f"{prefix}{axis}_start"], table[f"{prefix}{axis}_end"]
            if end < start:
                raise ScenarioError(f"{where}: key 'disturbances.{name}.{prefix}{axis}_end' = "
                                    f"{end}: expected >= {prefix}{axis}_start = {start} "
                                    "(a negative duration)")
    _check_robot_sensors(data, where)
    faults = data["faults"]
    if faults["dropout_end"] < faults["dropout_start"]:
        raise ScenarioError(f"{where}: key 'faults.dropout_end' = {faults['dropout_end']}: "
                            f"expected >= faults.dropout_start = {faults['dropout_start']}")
    return n_sub


def _check_robot_sensors(data: Mapping[str, Any], where: str) -> None:
    """Issue 16's relations: the IMU's and the lidar's rates divide the control rate, the
    lidar's min_range is below its max_range, the fused estimator runs in the arena. Checked
    only where the sensors run (estimator fused or scene arena): a plain scenario with another
    control period keeps loading."""
    if data.get("estimator") != "fused" and data.get("scene", "plain") == "plain":
        return
    control_dt = data["timing"]["control_dt"]
    sensors = data["sensors"]
    for name in ("imu", "lidar"):
        rate = sensors.get(name, DEFAULTS["sensors"][name])["rate"]
        ratio = 1.0 / (rate * control_dt)
        if round(ratio) < 1 or abs(ratio - round(ratio)) > 1e-9 * ratio:
            raise ScenarioError(f"{where}: key 'sensors.{name}.rate' = {rate}: expected "
                                f"1/control_dt = {1 / control_dt:g} Hz divided by a whole "
                                "number (a sample every n control steps)")
    lidar = sensors.get("lidar", DEFAULTS["sensors"]["lidar"])
    if lidar["min_range"] >= lidar["max_range"]:
        raise ScenarioError(f"{where}: key 'sensors.lidar.min_range' = {lidar['min_range']}: "
                            f"expected < sensors.lidar.max_range = {lidar['max_range']} m")
    if lidar["dropout_probability"] >= 1:
        raise ScenarioError(f"{where}: key 'sensors.lidar.dropout_probability' = "
                            f"{lidar['dropout_probability']}: expected < 1 (every return lost)")
    if data.get("estimator") == "fused" and data.get("scene", "plain") != "arena":
        raise ScenarioError(f"{where}: key 'estimator' = \"fused\": expected scene = "
                            "\"arena\" (the lidar needs the arena's map)")


def key_rows() -> Iterator[tuple[str, str, str, str, str, str]]:
    """The documentation of every key: (key, type, default, unit, range, doc), in SCHEMA
    order; a table's row has its doc only (``[timing]``)."""
    for key in SCHEMA:
        if key.rule.kind == "table":
            yield (f"[{key.path}]", "", "", "", "", key.doc)
            continue
        default = "(none)" if key.default is ABSENT else _show(key.default)
        yield (key.path, key.rule.type_name, default, key.unit, key.rule.range, key.doc)


def _show(value: Any) -> str:
    if isinstance(value, str):
        return f'"{value}"'
    if isinstance(value, dict):
        return "{}" if not value else repr(value)
    return repr(value)


def leaf_keys() -> tuple[Key, ...]:
    """The keys that hold values (every key but the tables)."""
    return tuple(k for k in SCHEMA if k.rule.kind != "table")
