"""What several commands share: the user-error type, output-path checks, loading a
scenario from the run options, running one scenario with a progress bar, JSON output."""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from twmr_mj import scenario as scenario_mod
from twmr_mj.robot import RobotFileError
from twmr_mj.scenario import Scenario

if TYPE_CHECKING:
    from twmr_mj.loop import Recorder, RunResult


class UsageError(Exception):
    """A user-fixable error: printed as one line, exit code 2."""


def writable_dir(path: str, flag: str = "--plot") -> Path:
    """A folder that exists or can be created, and can be written to."""
    p = Path(path)
    parent = p if p.exists() else p.parent if str(p.parent) else Path(".")
    if p.exists() and not p.is_dir():
        raise UsageError(f"{flag} {path}: expected a folder, found a file")
    if p.exists() and not os.access(p, os.W_OK):
        raise UsageError(f"{flag} {path}: folder is not writable")
    if not parent.exists():
        raise UsageError(f"{flag} {path}: folder {parent} does not exist")
    if not os.access(parent, os.W_OK):
        raise UsageError(f"{flag} {path}: folder {parent} is not writable")
    return p


OUT_ROOT = Path("out")
"""Where a command writes when the user names no place: ``out/COMMAND/`` in the working
folder (``out/`` is git-ignored in the checkout), one folder per command."""


def default_out(command: str) -> Path:
    """The default output folder of ``command``: ``out/COMMAND``."""
    return OUT_ROOT / command


def output_dir(value: str | None, command: str, flag: str) -> Path:
    """The folder the user gave with ``flag`` (checked as :func:`writable_dir`), or the
    command's default ``out/COMMAND`` (checked up to its nearest existing folder; made when
    the first file is written)."""
    if value:
        return writable_dir(value, flag)
    target = default_out(command)
    ancestor = target
    while not ancestor.exists() and ancestor != ancestor.parent:
        ancestor = ancestor.parent
    if not ancestor.is_dir():
        raise UsageError(f"{flag}: the default output folder {target} cannot be made "
                         f"({ancestor} is a file); give {flag} with another place")
    if not os.access(ancestor, os.W_OK):
        raise UsageError(f"{flag}: the default output folder {target} cannot be made "
                         f"({ancestor} is not writable); give {flag} with another place")
    return target


def output_file(value: str | None, command: str, name: str, flag: str) -> Path:
    """The file the user gave with ``flag`` (:func:`writable_file`), or ``name`` in the
    command's default output folder (:func:`output_dir`)."""
    if value:
        return writable_file(value, flag)
    return output_dir(None, command, flag) / name


def say_default(path: Path, flag: str) -> None:
    """Name the default output folder in the output (stderr), and how to choose another."""
    print(f"twmr-mj: writing into {path}/ (the default output folder; {flag} chooses another)",
          file=sys.stderr)


def writable_file(path: str, flag: str) -> Path:
    p = Path(path)
    parent = p.parent if str(p.parent) else Path(".")
    if p.is_dir():
        raise UsageError(f"{flag} {path}: expected a file, found a folder")
    if not parent.is_dir():
        raise UsageError(f"{flag} {path}: folder {parent} does not exist")
    if not os.access(parent, os.W_OK) or (p.exists() and not os.access(p, os.W_OK)):
        raise UsageError(f"{flag} {path}: not writable")
    return p


class Progress:
    """A single run's progress (``loop.run``'s callback with the fraction done): the house's
    one progress bar, ``batch.ProgressLine``, as a percentage, on stderr when it is a
    terminal."""

    def __init__(self, label: str, quiet: bool = False) -> None:
        from twmr_mj.tuning.batch import ProgressLine

        self._bar = ProgressLine(label, 1000, unit=None, quiet=quiet)
        self.enabled = self._bar.tty

    def __call__(self, fraction: float) -> None:
        self._bar.update(round(1000 * fraction))
        if fraction >= 1.0:
            self._bar.close()


def load_scenario(args: argparse.Namespace, controller: str | None = None) -> Scenario:
    """The scenario the run options describe: the file, ``--set`` and the flags that are
    scenario keys (``--controller``, ``--duration``, ``--seed``, ``--robot``). An error names
    the flags that were given (``circle.toml (with --duration -1)``), not ``--set`` alone.

    With ``controller`` (compare runs several) that controller is run and ``--controller`` is
    not read; without it, a ``--set gains.X...`` for a controller the run does not use is an
    error (it would change nothing)."""
    overrides = list(args.set)
    given = ["--set"] if args.set else []
    for flag, key in ((args.controller if controller is None else controller, "controller"),
                      (args.duration, "duration"), (args.seed, "seed"),
                      (args.robot, "robot")):
        if flag is not None:
            overrides.append(f"{key}={json.dumps(flag)}")
            if key != "controller" or controller is None:
                given.append(f"--{key} {flag:g}" if isinstance(flag, float)
                             else f"--{key} {flag}")
    if args.robot is not None:  # its own error line before the scenario's
        from twmr_mj import robot as robot_mod

        try:
            robot_mod.load_robot(args.robot)
        except RobotFileError as exc:
            raise UsageError(f"--robot {args.robot}: {exc}") from None
    sc = scenario_mod.load(args.scenario, overrides, search=args.scenario_dirs,
                           overrides_from=" and ".join(given) or "--set")
    if controller is None:
        check_gain_sets(args.set, [sc.controller])
    return sc


OUTER_GAINS = "backstepping"
"""The gain table every controller with the thesis's outer loop reads (eq 4.18)."""


def check_gain_sets(sets: Sequence[str], controllers: Sequence[str]) -> None:
    """Refuse a ``--set gains.X.k=v`` for a controller X that the run does not use (it would
    be accepted and change nothing): X must be the outer loop's ``backstepping`` or one of
    ``controllers``' own tables (a plug-in's is its name or class name). A table that is no
    controller's is left to the scenario's validator (unknown key, with a suggestion).

    Raises:
        UsageError: naming the ``--set``, the controllers that run and the tables they read.
    """
    from twmr_mj import plugins
    from twmr_mj.scenario_schema import ADAPTIVE_BASE

    tables = {OUTER_GAINS}
    for c in controllers:
        tables.add(c)
        if c in ADAPTIVE_BASE:  # an adaptive loop reads its base's table too (K0)
            tables.add(ADAPTIVE_BASE[c])
        if not plugins.is_builtin(c):
            tables.add(c.rpartition(":")[2])
    for item in sets:
        key = item.partition("=")[0].strip()
        parts = key.split(".")
        if (parts[0] == "gains" and len(parts) >= 2 and parts[1] not in tables
                and parts[1] in plugins.available()):
            which = (f"controller {controllers[0]}, which does" if len(controllers) == 1 else
                     f"controllers {', '.join(controllers)}, which do")
            own = ", ".join(f"gains.{t}" for t in sorted(tables - {OUTER_GAINS}))
            raise UsageError(
                f"--set {item}: the run uses {which} not read gains.{parts[1]} (it would "
                f"change nothing); the gains read are {own} and the outer loop's "
                f"gains.{OUTER_GAINS}; to run {parts[1]}, give --controller {parts[1]}")


def add_search_option(p: argparse.ArgumentParser) -> None:
    """``--scenarios DIR``, repeatable: a user's folders of scenario files, searched in order
    before the shipped ones. Repeated rather than os.pathsep-joined: one folder per flag needs
    no splitting rule (':' is legal in POSIX names, and is the drive separator on Windows),
    completes in the shell, and reads like --set and --gains."""
    p.add_argument("--scenarios", dest="scenario_dirs", action="append", default=[],
                   metavar="DIR", help="a folder of your own scenario files, searched before "
                                       "the shipped ones (repeatable: searched in order)")


def add_run_options(p: argparse.ArgumentParser, with_controller: bool = True) -> None:
    # nargs="?" only so that `--plot NAME` with no scenario after it can give NAME back to the
    # scenario (resolve_plot); a missing scenario is still an error there
    p.add_argument("scenario", nargs="?",
                   help="a name from scenarios/ or a path to a scenario file (required)")
    if with_controller:
        p.add_argument("--controller", type=controller_arg,
                       help="bsmc, bfsmc, pi, an installed plug-in (twmr-mj list "
                            "--controllers) or package.module:Class (default: the scenario's)")
    p.add_argument("--duration", type=float, help="run length [s]")
    p.add_argument("--seed", type=int, help="seed of every random draw")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a scenario key, e.g. --set sensors.pose_rate=50 (a "
                        "controller's gains: --set gains.CONTROLLER.k=v for the one that runs)")
    p.add_argument("--robot", metavar="FILE",
                   help="run on this robot: a robot file (.toml, twmr_mj.robot) or a shipped "
                        "one's name (twmr-mj list --robots); same as --set robot=FILE")
    add_search_option(p)
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--quiet", action="store_true",
                   help="no progress bar (drawn only on a terminal anyway)")


def controller_arg(value: str) -> str:
    """``--controller``: a built-in, an installed plug-in or package.module:Class (checked
    here, so a bad one is argparse's one-line error, exit 2)."""
    from twmr_mj import plugins
    from twmr_mj.names import CONTROLLER_WORDS, did_you_mean

    if plugins.is_builtin(value):
        return value
    if ":" not in value and value not in plugins.entry_points():
        raise argparse.ArgumentTypeError(
            f"invalid choice: {value!r}"
            f"{did_you_mean(value, plugins.available(), CONTROLLER_WORDS)} (choose from "
            f"{', '.join(plugins.available())} or give package.module:Class; bfsmc is the "
            "fuzzy sliding-mode controller, bsmc the sliding-mode one, pi the PI baseline)")
    try:
        plugins.resolve(value)
    except plugins.PluginError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    return value


def run_one(sc: Scenario, want_trace: bool,
             recorders: Sequence[Recorder] = (), quiet: bool = False) -> RunResult:
    from twmr_mj import loop

    progress = Progress(f"{sc.name} {sc.controller}", quiet)
    result = loop.run(sc, trace_every=0.01 if want_trace else None, progress=progress,
                      recorders=recorders, raise_on_stop=False)
    if result.message and progress.enabled:
        print(file=sys.stderr)
    return result


def offset_text(sc: Scenario) -> str:
    """The start offset of a run in words: the robot's pose minus the reference's at t = 0."""
    x, y, th = sc.initial_offset
    return (f"initial offset x {x:g} m, y {y:g} m, theta {th:g} rad (position error at "
            f"t = 0: {math.hypot(x, y):.4g} m)")


COUNTS_LEGEND = (
    "legend: EKF updates / rejected = pose measurements fused / refused by the NIS gate",
    "  (an outlier or a jump); prediction-only = control steps without a new measurement",
    "  (odometry alone); saturated = control steps a wheel's voltage was clipped at its",
    "  supply limit ({steps} control steps of {dt:g} ms in the run)")
"""The legend printed under the counts of a run (``format_metrics``)."""


def format_metrics(result: RunResult) -> str:
    """A run's metrics with units, its start offset and its counts with a legend."""
    m = result.metrics
    c = result.counts
    sc = result.scenario
    robot = "" if sc.robot is None else f", robot {sc.robot_name} ({sc.robot.source})"
    lines = [f"scenario {sc.name} ({sc.source}): {sc.controller} + {sc.estimator}, "
             f"{sc.plant} plant, {sc.duration:g} s, seed {sc.seed}{robot}",
             f"  {offset_text(sc)}"]
    names = (("itae", "ITAE [m s^2]"), ("iae", "IAE [m s]"), ("ise", "ISE [m^2 s]"),
             ("mse", "MSE [m^2]"), ("heading_iae", "heading IAE [rad s]"),
             ("max_error", "max error [m]"), ("effort", "effort int tau^2 [N^2 m^2 s]"),
             ("chattering", "chattering TV(tau)/T [N m/s]"),
             ("saturation_time", "saturation time [s]"))
    e0 = math.hypot(*sc.initial_offset[:2])
    for key, label in names:
        note = ""
        if key == "max_error" and e0 > 0 and math.isclose(m[key], e0, rel_tol=1e-6):
            note = "  (the initial offset: the error never grew beyond it)"
        lines.append(f"  {label:<32} {m[key]:.6g}{note}")
    lines.append(f"  {'EKF updates / rejected':<32} {c['ekf_updates']} / {c['ekf_rejected']}")
    lines.append(f"  {'EKF prediction-only steps':<32} {c['ekf_predict_only']}")
    if c["dropped_measurements"] or c["outliers_injected"]:
        lines.append(f"  {'pose dropouts / outliers injected':<32} "
                     f"{c['dropped_measurements']} / {c['outliers_injected']}")
    lines.append(f"  {'saturated steps right / left':<32} {c['saturated_steps_right']} / "
                 f"{c['saturated_steps_left']}")
    if "lidar_scans" in c:  # issue 16: the fused estimator (its own counts; the pose EKF's
        # above ran beside it, unused)
        lines += [f"  {'lidar scans fused / rejected':<32} {c['lidar_updates']} / "
                  f"{c['lidar_rejected_scans']} (of {c['lidar_scans']})",
                  f"  {'lidar beams used / gated':<32} {c['lidar_beams_used']} / "
                  f"{c['lidar_beams_gated']}",
                  f"  {'re-initialisations':<32} {c['fused_reinit']}",
                  f"  {'slip flagged: events / samples':<32} {c['slip_events']} / "
                  f"{c['slip_samples']}"]
    t_end = sc.duration if result.completed or not math.isfinite(result.t_stop) \
        else result.t_stop
    steps = round(t_end / sc.control_dt)
    legend = [row.format(steps=steps, dt=1000 * sc.control_dt) for row in COUNTS_LEGEND]
    lines += ["  " + row for row in legend]
    if not result.completed:
        lines.append(f"  (partial: {result.stop_reason})")
    return "\n".join(lines)


def stop_code(result: RunResult) -> int:
    """Exit code of a run: 0 completed, 130 interrupted (Ctrl-C), 3 stopped early."""
    return {"completed": 0, "interrupted": 130}.get(result.status, 3)


def json_safe(value: Any) -> Any:
    """JSON without NaN/Infinity (not JSON): non-finite numbers become null."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    return value


def dumps(doc: Any) -> str:
    return json.dumps(json_safe(doc), indent=2, allow_nan=False)


def add_plot_options(p: argparse.ArgumentParser, command: str, what: str) -> None:
    """``--plot [DIR]`` and ``--plot-dir DIR``; read them back with :func:`resolve_plot`.

    ``--plot`` takes an optional folder (as it always did), which would make argparse eat a
    scenario name written right after a bare ``--plot`` (``scenario --plot circle``); when
    that leaves the command without a scenario, the value is the scenario and the figures go
    to the default folder. ``--plot-dir DIR`` names the folder with no such reading."""
    p.add_argument("--plot", metavar="DIR", nargs="?", const="",
                   help=f"write {what} as PNG into out/{command}/ (or DIR); a scenario written "
                        "right after a bare --plot is the scenario, not DIR (`--plot circle` "
                        "runs circle)")
    p.add_argument("--plot-dir", metavar="DIR",
                   help="write the figures into DIR (implies --plot; never read as a scenario)")


def resolve_plot(args: argparse.Namespace, command: str, search: Sequence[str] = ()) -> None:
    """After parsing: ``args.plot`` is None (no figures), ``""`` (the default folder) or the
    folder; ``args.scenario`` is set.

    Raises:
        UsageError: no scenario given (and none to take back from ``--plot``), or both
            ``--plot DIR`` and ``--plot-dir DIR``.
    """
    plot = args.plot
    if args.plot_dir is not None:
        if plot and args.scenario is not None:
            raise UsageError(f"--plot {plot} and --plot-dir {args.plot_dir}: give the folder "
                             "once (--plot-dir)")
        if plot:  # `--plot NAME --plot-dir DIR` without a scenario: NAME is the scenario
            args.scenario = plot
        args.plot = args.plot_dir
        plot = None
    if args.scenario is None:
        if plot and not Path(plot).is_dir():
            args.scenario, args.plot = plot, ""
        else:
            taken = f" (--plot took {plot} as its folder)" if plot else ""
            raise UsageError(f"no scenario given{taken}: twmr-mj {command} SCENARIO, a name "
                             "from `twmr-mj list` or a path to a .toml")
    elif plot and not Path(plot).exists():
        if plot in scenario_mod.list_scenarios(search):
            print(f"twmr-mj: note: --plot {plot}: the figures go into the folder {plot}/ "
                  f"({plot} is also a scenario's name; --plot-dir DIR names a folder "
                  "unambiguously)", file=sys.stderr)
