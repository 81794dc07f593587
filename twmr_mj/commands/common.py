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

    def __init__(self, label: str) -> None:
        from twmr_mj.tuning.batch import ProgressLine

        self._bar = ProgressLine(label, 1000, unit=None)
        self.enabled = self._bar.tty

    def __call__(self, fraction: float) -> None:
        self._bar.update(round(1000 * fraction))
        if fraction >= 1.0:
            self._bar.close()


def load_scenario(args: argparse.Namespace, controller: str | None = None) -> Scenario:
    overrides = list(args.set)
    for flag, key in ((args.controller if controller is None else controller, "controller"),
                      (args.duration, "duration"), (args.seed, "seed"),
                      (args.robot, "robot")):
        if flag is not None:
            overrides.append(f"{key}={json.dumps(flag)}")
    if args.robot is not None:  # its own error line before the scenario's
        from twmr_mj import robot as robot_mod

        try:
            robot_mod.load_robot(args.robot)
        except RobotFileError as exc:
            raise UsageError(f"--robot {args.robot}: {exc}") from None
    return scenario_mod.load(args.scenario, overrides, search=args.scenario_dirs)


def add_search_option(p: argparse.ArgumentParser) -> None:
    """``--scenarios DIR``, repeatable: a user's folders of scenario files, searched in order
    before the shipped ones. Repeated rather than os.pathsep-joined: one folder per flag needs
    no splitting rule (':' is legal in POSIX names, and is the drive separator on Windows),
    completes in the shell, and reads like --set and --gains."""
    p.add_argument("--scenarios", dest="scenario_dirs", action="append", default=[],
                   metavar="DIR", help="a folder of your own scenario files, searched before "
                                       "the shipped ones (repeatable: searched in order)")


def add_run_options(p: argparse.ArgumentParser, with_controller: bool = True) -> None:
    p.add_argument("scenario", help="a name from scenarios/ or a path to a scenario file")
    if with_controller:
        p.add_argument("--controller", type=controller_arg,
                       help="bsmc, bfsmc, pi, an installed plug-in (twmr-mj list "
                            "--controllers) or package.module:Class (default: the scenario's)")
    p.add_argument("--duration", type=float, help="run length [s]")
    p.add_argument("--seed", type=int, help="seed of every random draw")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a scenario key, e.g. --set gains.bsmc.k_v=3")
    p.add_argument("--robot", metavar="FILE",
                   help="run on this robot: a robot file (.toml, twmr_mj.robot) or a shipped "
                        "one's name (twmr-mj list --robots); same as --set robot=FILE")
    add_search_option(p)
    p.add_argument("--json", action="store_true", help="print one JSON object")


def controller_arg(value: str) -> str:
    """``--controller``: a built-in, an installed plug-in or package.module:Class (checked
    here, so a bad one is argparse's one-line error, exit 2)."""
    from twmr_mj import plugins

    if plugins.is_builtin(value):
        return value
    if ":" not in value and value not in plugins.entry_points():
        raise argparse.ArgumentTypeError(
            f"invalid choice: {value!r} (choose from {', '.join(plugins.available())} "
            "or give package.module:Class)")
    try:
        plugins.resolve(value)
    except plugins.PluginError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    return value


def run_one(sc: Scenario, want_trace: bool,
             recorders: Sequence[Recorder] = ()) -> RunResult:
    from twmr_mj import loop

    progress = Progress(f"{sc.name} {sc.controller}")
    result = loop.run(sc, trace_every=0.01 if want_trace else None, progress=progress,
                      recorders=recorders, raise_on_stop=False)
    if result.message and progress.enabled:
        print(file=sys.stderr)
    return result


def format_metrics(result: RunResult) -> str:
    m = result.metrics
    c = result.counts
    sc = result.scenario
    robot = "" if sc.robot is None else f", robot {sc.robot_name} ({sc.robot.source})"
    lines = [f"scenario {sc.name} ({sc.source}): {sc.controller} + {sc.estimator}, "
             f"{sc.plant} plant, {sc.duration:g} s, seed {sc.seed}{robot}"]
    names = (("itae", "ITAE [m s^2]"), ("iae", "IAE [m s]"), ("ise", "ISE [m^2 s]"),
             ("mse", "MSE [m^2]"), ("heading_iae", "heading IAE [rad s]"),
             ("max_error", "max error [m]"), ("effort", "effort int tau^2 [N^2 m^2 s]"),
             ("chattering", "chattering TV(tau)/T [N m/s]"),
             ("saturation_time", "saturation time [s]"))
    for key, label in names:
        lines.append(f"  {label:<32} {m[key]:.6g}")
    lines.append(f"  {'EKF updates / rejected':<32} {c['ekf_updates']} / {c['ekf_rejected']}")
    lines.append(f"  {'EKF prediction-only steps':<32} {c['ekf_predict_only']}")
    if c["dropped_measurements"] or c["outliers_injected"]:
        lines.append(f"  {'pose dropouts / outliers injected':<32} "
                     f"{c['dropped_measurements']} / {c['outliers_injected']}")
    lines.append(f"  {'saturated steps right / left':<32} {c['saturated_steps_right']} / "
                 f"{c['saturated_steps_left']}")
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
