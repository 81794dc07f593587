"""The ``twmr-mj`` command line: parses, calls the library, prints. Nothing else lives here.

Errors a user can fix (bad arguments, bad files, unphysical parameters) end in one line on
stderr and exit code 2, without a traceback and without writing anything.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, NoReturn

from twmr_mj import scenario as scenario_mod
from twmr_mj.params import ParameterError, RobotParams
from twmr_mj.robot import RobotFileError
from twmr_mj.scenario import Scenario, ScenarioError

if TYPE_CHECKING:
    from twmr_mj.loop import Recorder, RunResult
    from twmr_mj.recorders.mcap_sink import McapFile
    from twmr_mj.recorders.rerun_sink import RerunSession


class UsageError(Exception):
    """A user-fixable error: printed as one line, exit code 2."""


def _writable_dir(path: str, flag: str = "--plot") -> Path:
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


def _params_from_sets(sets: Sequence[str], base: RobotParams | None = None) -> RobotParams:
    """RobotParams (``base``, default the thesis's) with ``name=value`` overrides from
    ``--param``."""
    known = RobotParams.__dataclass_fields__
    changes: dict[str, float] = {}
    for item in sets:
        name, sep, value = item.partition("=")
        if not sep:
            raise UsageError(f"--param {item}: expected NAME=VALUE")
        if name not in known:
            raise UsageError(f"--param {name}: unknown parameter; expected one of "
                             f"{', '.join(known)}")
        try:
            changes[name] = float(value)
        except ValueError:
            raise UsageError(f"--param {name}={value}: expected a number") from None
    return (base or RobotParams()).with_(**changes)


def _cmd_validate(args: argparse.Namespace) -> int:
    from twmr_mj import robot as robot_mod
    from twmr_mj import validation

    robot = robot_mod.load_robot(args.robot) if args.robot else None
    params = _params_from_sets(args.param, robot.params if robot else None)
    plot_dir = _writable_dir(args.plot) if args.plot else None
    if robot is not None and not args.json:
        print(f"robot {robot.name} ({robot.source})")
    report = validation.run_suite(params, model=args.model, seed=args.seed,
                                  timestep=robot.physics_dt if robot else None)
    if args.json:
        print(_dumps(report.as_dict()))
    else:
        print(report.table())
    if plot_dir is not None:
        for path in validation.write_plots(report, plot_dir):
            print(f"wrote {path}", file=sys.stderr)
    return 0 if report.passed else 1


class _Progress:
    """A one-line progress bar on stderr, only when stderr is a terminal."""

    def __init__(self, label: str) -> None:
        self.label = label
        self.enabled = sys.stderr.isatty()

    def __call__(self, fraction: float) -> None:
        if self.enabled:
            n = int(30 * fraction)
            end = "\n" if fraction >= 1.0 else ""
            print(f"\r{self.label} [{'#' * n}{'.' * (30 - n)}] {100 * fraction:5.1f}%",
                  end=end, file=sys.stderr, flush=True)


def _load_scenario(args: argparse.Namespace, controller: str | None = None) -> Scenario:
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


def _add_search_option(p: argparse.ArgumentParser) -> None:
    """``--scenarios DIR``, repeatable: a user's folders of scenario files, searched in order
    before the shipped ones. Repeated rather than os.pathsep-joined: one folder per flag needs
    no splitting rule (':' is legal in POSIX names, and is the drive separator on Windows),
    completes in the shell, and reads like --set and --gains."""
    p.add_argument("--scenarios", dest="scenario_dirs", action="append", default=[],
                   metavar="DIR", help="a folder of your own scenario files, searched before "
                                       "the shipped ones (repeatable: searched in order)")


def _run_one(sc: Scenario, want_trace: bool,
             recorders: Sequence[Recorder] = ()) -> RunResult:
    from twmr_mj import loop

    progress = _Progress(f"{sc.name} {sc.controller}")
    result = loop.run(sc, trace_every=0.01 if want_trace else None, progress=progress,
                      recorders=recorders, raise_on_stop=False)
    if result.message and progress.enabled:
        print(file=sys.stderr)
    return result


def _format_metrics(result: RunResult) -> str:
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


def _stop_code(result: RunResult) -> int:
    """Exit code of a run: 0 completed, 130 interrupted (Ctrl-C), 3 stopped early."""
    return {"completed": 0, "interrupted": 130}.get(result.status, 3)


def _cmd_scenario(args: argparse.Namespace) -> int:
    from twmr_mj import plots

    sc = _load_scenario(args)
    plot_dir = _writable_dir(args.plot) if args.plot else None
    outputs = _Outputs.open(args, [sc], [""])
    with outputs:
        result = _run_one(sc, plot_dir is not None, outputs.recorders(""))
        outputs.finish()
    if args.json:
        print(_dumps(result.summary()))
    else:
        print(_format_metrics(result))
    if result.message:
        print(f"twmr-mj: {result.message}", file=sys.stderr)
    if plot_dir is not None and result.trace:
        for path in plots.run_figures(result.trace, f"{sc.name} {sc.controller}", plot_dir,
                                      f"{sc.name}_{sc.controller}"):
            print(f"wrote {path}", file=sys.stderr)
    outputs.linger()
    return _stop_code(result)


def _cmd_compare(args: argparse.Namespace) -> int:
    from twmr_mj import thesis as thesis_mod
    from twmr_mj.reproduce import improvement

    results: dict[str, RunResult] = {}
    stopped = []
    code = 0
    controllers = _compare_controllers(args.extra_controllers)
    scenarios = [_load_scenario(args, c) for c in controllers]
    outputs = _Outputs.open(args, scenarios, list(controllers))
    with outputs:
        for controller, sc in zip(controllers, scenarios, strict=True):
            results[controller] = r = _run_one(sc, False, outputs.recorders(controller))
            if r.message:
                stopped.append(f"{controller}: {r.message}")
                code = max(code, _stop_code(r))
                if code == 130:  # Ctrl-C: print what ran, skip the rest
                    break
        outputs.log_markdown("compare", _compare_markdown(results))
        outputs.finish()
    sc = next(iter(results.values())).scenario
    keys = ("itae", "iae", "ise")
    both = "bsmc" in results and "bfsmc" in results
    imp = ([improvement(results["bsmc"].metrics[k], results["bfsmc"].metrics[k]) for k in keys]
           if both else [math.nan] * 3)
    thesis = thesis_mod.TABLE_5_1.get(sc.trajectory)
    if args.json:
        doc = {"scenario": sc.name, "runs": {c: r.summary() for c, r in results.items()},
               "improvement_pct": dict(zip(keys, imp, strict=True)), "thesis": thesis}
        print(_dumps(doc))
    else:
        print(f"{sc.name}: {sc.estimator} pose, {sc.plant} plant, {sc.duration:g} s, "
              f"seed {sc.seed}  (Table 5.1 / 5.2 layout)")
        width = max(16, *(len(c) + 7 for c in results))
        print(f"{'':<{width}} {'ITAE':>11} {'IAE':>11} {'ISE':>11} {'saturated [s]':>14}")
        for c, r in results.items():
            m = r.metrics
            partial = "" if r.completed else "  (partial)"
            print(f"{c + ' (ours)':<{width}} {m['itae']:>11.4g} {m['iae']:>11.4g} "
                  f"{m['ise']:>11.4g} "
                  f"{m['saturation_time']:>14.3f}{partial}")
        print(f"{'improvement %':<{width}} {imp[0]:>11.2f} {imp[1]:>11.2f} {imp[2]:>11.2f}")
        if thesis:
            for c in ("bsmc", "bfsmc"):
                print(f"{c + ' (thesis)':<{width}} " + " ".join(f"{v:>11.4g}" for v in thesis[c]))
            timp = [improvement(b, f) for b, f in zip(thesis["bsmc"], thesis["bfsmc"],
                                                         strict=True)]
            print(f"{'thesis impr. %':<{width}} {timp[0]:>11.2f} {timp[1]:>11.2f} {timp[2]:>11.2f}")
    for line in stopped:
        print(f"twmr-mj: {line}", file=sys.stderr)
    outputs.linger()
    return code


def _compare_controllers(extra: Sequence[str]) -> list[str]:
    """The built-in inner loops, the installed plug-ins, then ``--controller`` extras."""
    from twmr_mj import plugins

    out = plugins.available()
    return out + [c for c in extra if c not in out]


def _controller_arg(value: str) -> str:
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


def _cmd_reproduce(args: argparse.Namespace) -> int:
    import time

    from twmr_mj import reproduce

    out = _writable_dir(args.out, "--out")
    if (out / "report.md").exists() and not args.force:
        raise UsageError(f"--out {args.out}: report.md exists there; use --force to replace it")
    readme = Path(args.readme) if args.readme else None
    if readme is not None:
        if not readme.is_file():
            raise UsageError(f"--readme {args.readme}: no such file")
        if reproduce.README_BEGIN not in readme.read_text(encoding="utf-8"):
            raise UsageError(f"--readme {args.readme}: no {reproduce.README_BEGIN} marker")
    if args.workers < 1:
        raise UsageError(f"--workers {args.workers}: expected >= 1")
    quick = 2 if args.quick else None
    offsets = args.offsets if args.offsets is not None else quick or 16
    seeds = args.seeds if args.seeds is not None else quick or 5
    for flag, v in (("--offsets", offsets), ("--seeds", seeds)):
        if v < 2:
            raise UsageError(f"{flag} {v}: expected an integer >= 2")
    overrides = ["duration=4"] if args.quick else []
    start = time.perf_counter()
    path, table = reproduce.reproduce(out, workers=args.workers, n_offsets=offsets,
                                      n_seeds=seeds, seed=args.seed, engine=args.engine,
                                      overrides=overrides)
    if readme is not None:
        reproduce.update_readme(readme, table)
    print(table)
    print(f"wrote {path} in {time.perf_counter() - start:.0f} s", file=sys.stderr)
    return 0


def _cmd_list(args: argparse.Namespace) -> int:
    if args.robots:
        from twmr_mj import robot as robot_mod

        for name in robot_mod.list_robots():
            r = robot_mod.load_robot(name)
            print(f"{name:<24} {r.params.m:>7.4g} kg  R {r.params.R:<6g} m  "
                  f"track {2 * r.params.L:<6g} m  {r.description}")
        return 0
    if args.controllers:
        from twmr_mj import plugins

        installed = plugins.entry_points()
        for name in plugins.available():
            where = f"plug-in {installed[name]}" if name in installed else "built-in"
            print(f"{name:<24} {where}")
        return 0
    if not args.scenario_dirs:
        for name in scenario_mod.list_scenarios():
            sc = scenario_mod.load(name)
            print(f"{name:<24} {sc.trajectory:<10} {sc.duration:>6g} s  {sc.description}")
        return 0
    # with --scenarios: each folder in lookup order; a name found earlier shadows later ones,
    # and a file that does not load is listed with its error (exit 2 at the end)
    seen: dict[str, Path] = {}
    failed = 0
    for folder, files in scenario_mod.scenario_files(args.scenario_dirs):
        print(f"# {folder}" + ("" if folder != scenario_mod.SCENARIO_DIR else " (shipped)"))
        for f in files:
            if f.stem in seen:
                print(f"{f.stem:<24} (shadowed by {seen[f.stem]})")
                continue
            seen[f.stem] = f
            try:
                sc = scenario_mod.load(str(f))
            except ScenarioError as exc:
                failed += 1
                print(f"{f.stem:<24} (does not load: {exc})")
                continue
            robot = "" if sc.robot is None else f"  [robot {sc.robot_name}]"
            print(f"{f.stem:<24} {sc.trajectory:<10} {sc.duration:>6g} s  "
                  f"{sc.description}{robot}")
    return 2 if failed else 0


def _add_run_options(p: argparse.ArgumentParser, with_controller: bool = True) -> None:
    p.add_argument("scenario", help="a name from scenarios/ or a path to a scenario file")
    if with_controller:
        p.add_argument("--controller", type=_controller_arg,
                       help="bsmc, bfsmc, pi, an installed plug-in (twmr-mj list "
                            "--controllers) or package.module:Class (default: the scenario's)")
    p.add_argument("--duration", type=float, help="run length [s]")
    p.add_argument("--seed", type=int, help="seed of every random draw")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a scenario key, e.g. --set gains.bsmc.k_v=3")
    p.add_argument("--robot", metavar="FILE",
                   help="run on this robot: a robot file (.toml, twmr_mj.robot) or a shipped "
                        "one's name (twmr-mj list --robots); same as --set robot=FILE")
    _add_search_option(p)
    p.add_argument("--json", action="store_true", help="print one JSON object")


# ---- recording and viewing (issue 6) --------------------------------------------------------


def _add_recording_options(p: argparse.ArgumentParser, replay: bool = False) -> None:
    g = p.add_argument_group("recording and viewing (rerun, MCAP; they combine)")
    g.add_argument("--view", action="store_true",
                   help="stream live to the rerun viewer (spawned; needs a display)")
    g.add_argument("--serve", action="store_true",
                   help="serve headless: gRPC server + web viewer on 127.0.0.1 (URL printed)")
    g.add_argument("--serve-wait", type=float, metavar="SECONDS",
                   help="with --serve: keep serving this long after the run (default: until "
                        "Ctrl-C; 0: exit at once)")
    g.add_argument("--web-port", type=int, default=9090,
                   help="with --serve: web viewer port (default 9090; 0: any free port)")
    g.add_argument("--grpc-port", type=int, default=9876,
                   help="with --serve: gRPC port (default 9876; 0: any free port)")
    if replay:
        g.add_argument("--to", metavar="FILE.rrd", help="convert: write the replay to FILE.rrd")
    else:
        g.add_argument("--save", metavar="FILE.rrd", help="write the rerun recording to FILE.rrd")
        g.add_argument("--record", metavar="FILE.mcap",
                       help="write every control step to FILE.mcap (Foxglove schemas, protobuf)")
        g.add_argument("--record-rate", type=float, metavar="HZ",
                       help="MCAP frames per second of simulation (default: every control step)")
    g.add_argument("--display-rate", type=float, metavar="HZ",
                   help="rerun frames per second of simulation (default 50)")
    g.add_argument("--force", action="store_true",
                   help="replace existing output files (in one step, once complete)")


def _positive_rate(value: float | None, flag: str) -> float | None:
    if value is not None and not (math.isfinite(value) and value > 0):
        raise UsageError(f"{flag} {value:g}: expected a rate > 0 [Hz]")
    return value


def _check_serve_flags(args: argparse.Namespace) -> None:
    if args.serve_wait is not None:
        if not args.serve:
            raise UsageError("--serve-wait needs --serve")
        if not (math.isfinite(args.serve_wait) and args.serve_wait >= 0):
            raise UsageError(f"--serve-wait {args.serve_wait:g}: expected seconds >= 0")


class _Outputs:
    """The recorders a command asked for, opened (every path checked) before any run.

    ``with outputs:`` closes them if the block raises (a recording cut short stays at
    ``.partial``); ``finish`` moves complete files into place; ``linger`` keeps ``--serve`` up
    as asked and then stops the server.
    """

    def __init__(self, args: argparse.Namespace, display_rate: float | None) -> None:
        self.args = args
        self.display_rate = display_rate
        self.rerun: RerunSession | None = None
        self.mcap: McapFile | None = None

    @classmethod
    def open(cls, args: argparse.Namespace, scenarios: Sequence[Scenario],
             runs: Sequence[str]) -> _Outputs:
        _check_serve_flags(args)
        self = cls(args, _positive_rate(args.display_rate, "--display-rate"))
        _positive_rate(args.record_rate, "--record-rate")
        if not (args.view or args.serve or args.save or args.record):
            return self
        from twmr_mj.recorders.paths import OutputPathError

        if args.record:  # (rerun is imported only when asked for: it alone is ~90 MB of RSS)
            from twmr_mj.recorders.mcap_sink import McapFile

            try:
                self.mcap = McapFile(args.record, force=args.force)  # opens nothing yet
            except OutputPathError as exc:
                raise UsageError(str(exc)) from None
        if args.view or args.serve or args.save:
            from twmr_mj.recorders import geometry
            from twmr_mj.recorders.rerun_sink import RerunSession, ServeError

            try:
                sc = scenarios[0]
                label = " vs ".join(runs) if len(runs) > 1 else sc.controller
                self.rerun = RerunSession(
                    save=args.save, view=args.view, serve=args.serve, runs=runs,
                    name=f"{sc.name} {label}", force=args.force, web_port=args.web_port,
                    grpc_port=args.grpc_port,
                    extent=geometry.scene_extent(geometry.reference_path(sc)))
            except (OutputPathError, ServeError) as exc:
                raise UsageError(str(exc)) from None
        if self.rerun is not None and self.rerun.web_url:
            print(f"twmr-mj: serving the web viewer at {self.rerun.web_url}", file=sys.stderr,
                  flush=True)
        return self

    def recorders(self, prefix: str) -> list[Recorder]:
        out: list[Recorder] = []
        if self.rerun is not None:
            out.append(self.rerun.recorder(prefix) if self.display_rate is None
                       else self.rerun.recorder(prefix, rate=self.display_rate))
        if self.mcap is not None:
            out.append(self.mcap.recorder(prefix, rate=self.args.record_rate))
        return out

    def log_markdown(self, path: str, text: str) -> None:
        if self.rerun is not None:
            self.rerun.log_markdown(path, text)

    def finish(self) -> None:
        for sink, path in ((self.rerun, self.args.save), (self.mcap, self.args.record)):
            if sink is not None:
                sink.close(complete=True)
                if path:
                    print(f"wrote {path}", file=sys.stderr)

    def linger(self) -> None:
        if self.rerun is None:
            return
        if self.args.serve:
            if self.args.serve_wait is None:
                print("twmr-mj: serving until Ctrl-C", file=sys.stderr, flush=True)
            self.rerun.serve_for(self.args.serve_wait)
        self.rerun.shutdown()

    def __enter__(self) -> _Outputs:
        return self

    def __exit__(self, exc_type: object, *rest: object) -> None:
        if exc_type is None:
            return
        for sink in (self.mcap, self.rerun):
            if sink is not None:
                sink.close(complete=False)
        if self.rerun is not None:
            self.rerun.shutdown()


def _compare_markdown(results: dict[str, RunResult]) -> str:
    from twmr_mj.reproduce import improvement

    keys = ("itae", "iae", "ise", "max_error", "effort", "chattering", "saturation_time")
    lines = ["| controller | " + " | ".join(keys) + " |", "|---" * (len(keys) + 1) + "|"]
    for c, r in results.items():
        lines.append(f"| {c} | " + " | ".join(f"{r.metrics.get(k, math.nan):.4g}"
                                               for k in keys) + " |")
    if "bsmc" in results and "bfsmc" in results:
        imp = [improvement(results["bsmc"].metrics[k], results["bfsmc"].metrics[k])
               for k in keys[:3]]
        lines += ["", "BFSMC improvement over BSMC (eq 5.3): "
                  + ", ".join(f"{k.upper()} {v:.2f} %" for k, v in zip(keys, imp, strict=False))]
    return "\n".join(lines)


def _cmd_replay(args: argparse.Namespace) -> int:
    from twmr_mj.recorders import replay
    from twmr_mj.recorders.paths import OutputPathError
    from twmr_mj.recorders.rerun_sink import RerunSession, ServeError

    _check_serve_flags(args)
    display = _positive_rate(args.display_rate, "--display-rate")
    view = args.view or not (args.serve or args.to)
    try:
        rep = replay.open_recording(args.file, recover=args.recover)
        session = RerunSession(save=args.to, view=view, serve=args.serve, runs=rep.runs,
                               name=f"replay of {rep.path.name}", force=args.force,
                               web_port=args.web_port, grpc_port=args.grpc_port)
    except (replay.RecordingError, OutputPathError) as exc:
        raise UsageError(str(exc)) from None
    except ServeError as exc:
        if not args.view and view:
            raise UsageError("replay opens the viewer by default, which needs a display "
                             "(DISPLAY is not set); pass --serve or --to FILE.rrd") from None
        raise UsageError(str(exc)) from None
    if session.web_url:
        print(f"twmr-mj: serving the web viewer at {session.web_url}", file=sys.stderr,
              flush=True)
    with session:
        try:
            rep.send(session, **({"rate": display} if display else {}))
        except replay.RecordingError as exc:
            raise UsageError(str(exc)) from None
        session.close(complete=True)
        print(f"twmr-mj: replayed {rep.path.name}: {rep.description}", file=sys.stderr)
        if args.to:
            print(f"wrote {args.to}", file=sys.stderr)
        if args.serve:
            if args.serve_wait is None:
                print("twmr-mj: serving until Ctrl-C", file=sys.stderr, flush=True)
            session.serve_for(args.serve_wait)
    return 0


def _add_replay_command(sub: Any) -> None:
    rep = sub.add_parser("replay", help="open a recording (.rrd or .mcap) in the viewer, or "
                                        "convert it to .rrd")
    rep.add_argument("file", help="an .rrd or .mcap recording (the kind is read from the file)")
    rep.add_argument("--recover", action="store_true",
                     help="read a truncated MCAP (a run that was killed) up to the cut")
    _add_recording_options(rep, replay=True)
    rep.set_defaults(func=_cmd_replay)


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors (exit code 2), like every other user error here."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message}\n")


def _json_safe(value: Any) -> Any:
    """JSON without NaN/Infinity (not JSON): non-finite numbers become null."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_safe(v) for v in value]
    return value


def _dumps(doc: Any) -> str:
    return json.dumps(_json_safe(doc), indent=2, allow_nan=False)


# ---- tune and sweep (issue 4): batch runs over a process pool or a Dask cluster -------------
def _batch_errors() -> tuple[type[Exception], ...]:
    from twmr_mj.tuning.batch import BatchError
    from twmr_mj.tuning.gains import GainError
    from twmr_mj.tuning.pso import PSOError
    from twmr_mj.tuning.sweep import SweepError
    from twmr_mj.tuning.tune import TuneError

    return (BatchError, GainError, PSOError, SweepError, TuneError)


def _batch_scenario(name: str, args: argparse.Namespace, controller: str) -> dict[str, Any]:
    overrides = [*args.set, f"controller={json.dumps(controller)}"]
    if args.duration is not None:
        overrides.append(f"duration={json.dumps(args.duration)}")
    return scenario_mod.load(name, overrides, search=args.scenario_dirs).as_dict()


def _open_batch_executor(args: argparse.Namespace) -> Any:
    from twmr_mj.tuning import batch

    if args.scheduler is None:
        batch.check_workers(args.workers)
    return batch.open_executor(args.workers, args.scheduler)


def _writable_file(path: str, flag: str) -> Path:
    p = Path(path)
    parent = p.parent if str(p.parent) else Path(".")
    if p.is_dir():
        raise UsageError(f"{flag} {path}: expected a file, found a folder")
    if not parent.is_dir():
        raise UsageError(f"{flag} {path}: folder {parent} does not exist")
    if not os.access(parent, os.W_OK) or (p.exists() and not os.access(p, os.W_OK)):
        raise UsageError(f"{flag} {path}: not writable")
    return p


def _cmd_tune(args: argparse.Namespace) -> int:
    try:
        return _tune(args)
    except _batch_errors() as exc:
        raise UsageError(str(exc)) from None


def _tune(args: argparse.Namespace) -> int:
    from twmr_mj.tuning import batch, gains, tune

    controller = args.controller or scenario_mod.load(args.scenarios[0], args.set,
                                                      search=args.scenario_dirs).controller
    vec = gains.gain_vector(controller)
    vec = vec.with_bounds(
        gains.parse_vector(args.lb, "lb") if args.lb else None,
        gains.parse_vector(args.ub, "ub") if args.ub else None,
        dict(gains.parse_bound(b) for b in args.bound))
    cost = tune.CostSpec(args.cost, args.effort_weight)
    bases = tuple(_batch_scenario(n, args, controller) for n in args.scenarios)
    config = tune.TuneConfig(bases, vec, cost, args.particles, args.iterations, args.seed,
                             start_from_current=not args.random_start)
    config.validate_tasks()
    engine = args.engine
    names = "+".join(config.names)
    out = _writable_file(args.out or f"{names}_{controller}.toml", "--out")
    paths = tune.output_paths(out)
    if args.resume and not paths["checkpoint"].is_file():
        raise UsageError(f"--resume: no checkpoint at {paths['checkpoint']}")
    total = args.particles * len(bases)
    with _open_batch_executor(args) as handle:
        bar = batch.ProgressLine(f"tune {names} {controller}", total * args.iterations)
        bar.log(f"tune {controller} on {names}: {len(vec)} gains, {args.particles} particles "
                f"x {args.iterations} iterations x {len(bases)} scenario(s) = "
                f"{total * args.iterations} runs, cost {cost.label}, on {handle.description}")

        def progress(event: str, info: Any) -> None:
            done = (info["iteration"] - 1) * total
            if event == "run":
                best = info["best"]
                note = (f"it {info['iteration']}/{args.iterations} best {best:.5g}"
                        if math.isfinite(best) else f"it {info['iteration']}/{args.iterations}")
                bar.update(done + info["done"], note)
            else:
                bar.update(done + total, f"it {info['iteration']}/{args.iterations} best "
                           f"{info['best']:.5g}", force=True)
                if not bar.tty:
                    bar.log(f"iteration {info['iteration']}/{args.iterations}: best "
                            f"{info['best']:.6g}, swarm mean {info['mean']:.4g}, "
                            f"{info['elapsed']:.1f} s")

        try:
            result = tune.tune(config, handle, checkpoint=paths["checkpoint"],
                               resume=args.resume, progress=progress, engine=engine)
        except KeyboardInterrupt:
            bar.close()
            print(f"twmr-mj: tune stopped; continue with --resume (checkpoint "
                  f"{paths['checkpoint']})", file=sys.stderr)
            raise
        bar.close()
    command = "twmr-mj tune " + " ".join(sys.argv[2:]) if sys.argv[1:2] == ["tune"] else ""
    written = tune.write_outputs(result, out, command)
    if args.json:
        print(_dumps(result.summary()))
    else:
        print(f"best cost {result.best_cost:.6g} ({cost.label}; starting gains "
              f"{result.default_cost:.6g}) after {result.runs} runs in {result.elapsed:.1f} s")
        for name in config.names:
            print(f"  {name:<24} {result.default_breakdown.get(name, math.nan):>11.5g} -> "
                  f"{result.best_breakdown.get(name, math.nan):.5g}")
        for table, values in result.gains.items():
            print(f"  [gains.{table}] " + ", ".join(f"{k} = {v:.4g}" for k, v in values.items()))
    for p in written:
        print(f"wrote {p}", file=sys.stderr)
    return 0


def _cmd_sweep(args: argparse.Namespace) -> int:
    try:
        return _sweep(args)
    except _batch_errors() as exc:
        raise UsageError(str(exc)) from None


def _sweep(args: argparse.Namespace) -> int:
    from twmr_mj.tuning import batch, gains, sweep

    controllers = [c.strip() for c in args.controllers.split(",") if c.strip()]
    for c in controllers:
        if c not in scenario_mod.CONTROLLERS:
            raise UsageError(f"--controllers {args.controllers}: {c!r} is not one of "
                             f"{', '.join(scenario_mod.CONTROLLERS)}")
    tuned: dict[str, dict[str, dict[str, float]]] = {}
    for path in args.gains:
        gf = gains.load_gains(path)
        if gf.controller is None:
            raise UsageError(f"--gains {path}: cannot tell which controller it is for")
        tuned[gf.controller] = gf.gains
    bases = {c: _batch_scenario(args.scenario, args, c) for c in controllers}
    for c, g in tuned.items():
        if c in bases:
            bases[c] = gains.apply_gains(bases[c], g)
    engine = args.engine
    draws = sweep.make_draws(args.draws, args.seed)
    tasks = sweep.prepare_tasks(bases, draws)
    plot = _writable_file(args.plot or f"{bases[controllers[0]]['name']}_sweep.png", "--plot")
    with _open_batch_executor(args) as handle:
        bar = batch.ProgressLine(f"sweep {args.scenario}", len(tasks))
        bar.log(f"sweep {args.scenario}: {args.draws} draws x {len(controllers)} controllers "
                f"= {len(tasks)} runs on {handle.description}")
        count = [0]

        def on_result(i: int, out: Any) -> None:
            count[0] += 1
            bar.update(count[0])

        try:
            result = sweep.run_sweep(bases, args.draws, args.seed, handle, on_result=on_result,
                                     tasks=tasks, engine=engine)
        finally:
            bar.close()
    if args.json:
        print(_dumps(result.summary()))
    else:
        print(result.table())
        for d in sweep.DISTRIBUTIONS:
            print(f"  drawn: {d.describe()}")
    print(f"wrote {sweep.box_plot(result, plot)}", file=sys.stderr)
    return 0


def _add_batch_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--duration", type=float, help="run length [s] (default: the scenario's)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a key of every scenario, e.g. --set seed=3")
    p.add_argument("--workers", type=int, help="local worker processes (default: all CPUs)")
    p.add_argument("--scheduler", metavar="tcp://HOST:PORT",
                   help="run on this Dask scheduler instead of a local process pool")
    p.add_argument("--engine", choices=("auto", "batch", "pool"), default="auto",
                   help="batch: each worker steps a chunk of runs in lockstep on mujoco.batch; "
                        "pool: one run per worker task; auto (default): batch from 64 runs "
                        "per worker on (same numbers either way)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    _add_search_option(p)


def _add_batch_commands(sub: Any) -> None:
    tn = sub.add_parser("tune", help="PSO-tune a controller's gains on one or more scenarios")
    tn.add_argument("scenarios", nargs="+", metavar="SCENARIO",
                    help="names or paths; with several, the cost is summed over them")
    tn.add_argument("--controller", choices=("bsmc", "bfsmc"),
                    help="inner loop to tune (default: the first scenario's)")
    tn.add_argument("--cost", default="itae", help="itae (default), iae, ise or mse")
    tn.add_argument("--effort-weight", type=float, default=0.0, metavar="W",
                    help="add W x control effort int tau^2 dt to the cost (default 0)")
    tn.add_argument("--particles", type=int, default=30, help="swarm size (default 30)")
    tn.add_argument("--iterations", type=int, default=30,
                    help="swarm evaluations, the first the initial swarm (default 30)")
    tn.add_argument("--seed", type=int, default=0, help="PSO seed (default 0); the runs keep "
                    "their scenario's noise seed (change it with --set seed=N)")
    tn.add_argument("--lb", metavar="V1,V2,...", help="lower bounds, one per gain")
    tn.add_argument("--ub", metavar="V1,V2,...", help="upper bounds, one per gain")
    tn.add_argument("--bound", action="append", default=[], metavar="NAME=LB:UB",
                    help="bounds of one gain, e.g. --bound k1=0.5:20")
    tn.add_argument("--random-start", action="store_true",
                    help="do not put the scenario's current gains in the initial swarm")
    tn.add_argument("--out", metavar="FILE.toml",
                    help="gains file to write (default SCENARIO_CONTROLLER.toml); the "
                         "convergence .png/.json and the checkpoint go beside it")
    tn.add_argument("--resume", action="store_true",
                    help="continue from the checkpoint beside --out")
    _add_batch_options(tn)
    tn.set_defaults(func=_cmd_tune)

    sw = sub.add_parser("sweep", help="Monte Carlo robustness: N draws of the plant, noise "
                                      "and disturbance, every controller")
    sw.add_argument("scenario", help="a name from scenarios/ or a path to a scenario file")
    sw.add_argument("-n", "--draws", type=int, default=100, help="number of draws (default 100)")
    sw.add_argument("--seed", type=int, default=0, help="seed of the draws (default 0)")
    sw.add_argument("--controllers", default="bsmc,bfsmc",
                    help="comma-separated (default bsmc,bfsmc)")
    sw.add_argument("--gains", action="append", default=[], metavar="FILE.toml",
                    help="a gains file (from tune) for its controller; repeatable")
    sw.add_argument("--plot", metavar="FILE.png",
                    help="box plot to write (default SCENARIO_sweep.png)")
    _add_batch_options(sw)
    sw.set_defaults(func=_cmd_sweep)


# ---- study (issue 10): BSMC vs BFSMC on the same draws, verdicts from intervals -------------
def _cmd_study(args: argparse.Namespace) -> int:
    from twmr_mj import study
    from twmr_mj.study import report, runner
    from twmr_mj.study.core import KEY_METRICS
    from twmr_mj.tuning.batch import BatchError

    quick = 2 if args.quick else None
    config = study.StudyConfig(
        experiments=tuple(args.experiments),
        protocols=("shared", "thesis") if args.protocol == "both" else (args.protocol,),
        n_offsets=args.offsets if args.offsets is not None else quick or 16,
        n_seeds=args.seeds if args.seeds is not None else quick or 5,
        seed=args.seed, confidence=args.confidence, overrides=tuple(args.set),
        quick=args.quick, outer_from=args.outer_from, pareto=not args.no_pareto,
        discretisation=not args.no_discretisation)
    try:
        plan = study.plan_study(config)
        out = _writable_dir(args.out, "--out")
        if out.exists() and not args.force:
            raise UsageError(f"--out {args.out}: the study folder exists; use --force to "
                             "write into it")
        engine = args.engine or "auto"
        pool = runner.PoolRunner(args.workers, args.scheduler, engine=engine)
    except (study.StudyError, BatchError, ValueError) as exc:
        if isinstance(exc, ScenarioError):
            raise
        raise UsageError(str(exc)) from None
    try:
        with pool:
            if args.retune:
                config = _retune_for_study(config, pool, out, engine)
                plan = study.plan_study(config)
            result = study.run_study(config, pool, plan=plan, runner_name=pool.description)
    except BatchError as exc:
        raise UsageError(str(exc)) from None
    command = "twmr-mj " + " ".join(sys.argv[1:]) if sys.argv[1:2] == ["study"] else ""
    written = report.write_report(result, out, command)
    if args.json:
        print(_dumps(result.summary()))
    else:
        print(f"{'protocol':<8} {'experiment':<30} {'metric':<14} {'mean diff':>11} "
              f"{'CI':>25} {'n':>4}  verdict")
        for r in result.rows:
            if r.metric in KEY_METRICS:
                s = r.stats
                print(f"{r.protocol:<8} {r.experiment:<30} {r.metric:<14} {s.mean_diff:>11.4g} "
                      f"{f'[{s.ci[0]:.3g}, {s.ci[1]:.3g}]':>25} {s.n:>4}  {s.verdict}")
    print(f"wrote {', '.join(str(p) for p in written)} ({len(result.outcomes)} runs in "
          f"{result.elapsed:.0f} s)", file=sys.stderr)
    return 0


def _retune_for_study(config: Any, pool: Any, out: Path, engine: str) -> Any:
    """``study --retune``: the shared-outer-loop tuning protocol (twmr_mj.tuning.protocol) on
    the trajectories of the study's experiments, gains files written to OUT/tuned/, and the
    evaluation run with them (StudyConfig.gains_override)."""
    import dataclasses

    from twmr_mj.study import experiments as exps
    from twmr_mj.study.core import QUICK_DURATION
    from twmr_mj.tuning import protocol

    names = sorted({scenario_mod.load(exps.get(n).scenario).trajectory
                    for n in config.validate().experiments} & set(protocol.NOMINAL))
    tuned = out / "tuned"
    print(f"retune: {', '.join(names)} (checkpoints in {tuned / 'work'}; a stopped retune "
          "continues from them)", file=sys.stderr)
    overrides = [f"duration={QUICK_DURATION}"] if config.quick else []
    results = protocol.retune(names, pool.handle, engine=engine, workdir=tuned / "work",
                              log=lambda text: print(f"retune: {text}", file=sys.stderr),
                              overrides=[*overrides, *config.overrides],
                              evals_per_dim=2 if config.quick else protocol.EVALS_PER_DIM)
    override: dict[str, dict[str, dict[str, dict[str, float]]]] = {}
    for name, r in results.items():
        protocol.write_protocol_files(r, tuned, "twmr-mj " + " ".join(sys.argv[1:]))
        override[name] = {c: r.gains(c) for c in r.inner}
    print(f"retune: wrote {tuned}/*.toml in {max(r.elapsed for r in results.values()):.0f} s; "
          "the evaluation uses them (copy them to scenarios/tuned/ to make them the default)",
          file=sys.stderr)
    return dataclasses.replace(config, gains_override=override)


def _add_study_command(sub: Any) -> None:
    st = sub.add_parser("study", help="BSMC vs BFSMC on the same draws (offsets x noise seeds):"
                                      " paired differences, intervals, verdicts, a report")
    st.add_argument("experiments", nargs="*", metavar="EXPERIMENT",
                    help="experiments to run (default: all; names in twmr_mj/study/"
                         "experiments.py)")
    st.add_argument("--out", default="study", metavar="DIR",
                    help="study folder for report.md, figures, study.json, runs.csv "
                         "(default: ./study)")
    st.add_argument("--force", action="store_true", help="write into an existing folder")
    st.add_argument("--seed", type=int, default=0, help="seed of every draw (default 0)")
    st.add_argument("--offsets", type=int, help="Latin-hypercube initial offsets besides the "
                                                "zero offset (default 16; 2 with --quick)")
    st.add_argument("--seeds", type=int, help="noise seeds per offset (default 5; 2 with "
                                              "--quick)")
    st.add_argument("--confidence", type=float, default=0.95,
                    help="level of the intervals, in (0, 1) (default 0.95)")
    st.add_argument("--protocol", choices=("shared", "thesis", "both"), default="shared",
                    help="shared outer loop (default), each its own (thesis), or both")
    st.add_argument("--outer-from", choices=("auto", "bsmc", "bfsmc"), default="auto",
                    help="shared protocol: whose outer gains both controllers get (default: "
                         "the trajectory's _outer.toml; bsmc / bfsmc: that controller's "
                         "first-round tune in tuned/own_outer/, else its gains file)")
    st.add_argument("--retune", action="store_true",
                    help="first redo the tuning (shared outer loop, inner loops behind it, 3 "
                         "PSO seeds; twmr_mj.tuning.protocol) into OUT/tuned/, then evaluate "
                         "with those gains (about an hour on 2 cores; --quick: a minute)")
    st.add_argument("--engine", choices=("auto", "batch", "pool"), default="auto",
                    help="batch: chunks of alike runs stepped in lockstep on mujoco.batch; "
                         "pool: one run per worker task; auto (default): batch from 64 runs "
                         "per worker on (same outcomes)")
    st.add_argument("--quick", action="store_true",
                    help="smoke test: 4 s runs, 2 offsets x 2 seeds, small Pareto and "
                         "discretisation sets")
    st.add_argument("--no-pareto", action="store_true",
                    help="leave out the switching-gain sweep (Pareto figures)")
    st.add_argument("--no-discretisation", action="store_true",
                    help="leave out the 2 / 1 / 0.5 ms control-period runs")
    _add_batch_options_no_duration(st)
    st.set_defaults(func=_cmd_study)


def _add_batch_options_no_duration(p: argparse.ArgumentParser) -> None:
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a key of every scenario, e.g. --set duration=10")
    p.add_argument("--workers", type=int, help="local worker processes (default: all CPUs)")
    p.add_argument("--scheduler", metavar="tcp://HOST:PORT",
                   help="run on this Dask scheduler instead of a local process pool")
    p.add_argument("--json", action="store_true", help="print one JSON object")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="twmr-mj",
        description="Trajectory tracking of a three-wheeled mobile robot on MuJoCo "
                    "(backstepping + sliding-mode / fuzzy sliding-mode control).")
    sub = parser.add_subparsers(dest="command", required=True)

    val = sub.add_parser("validate", help="cross-check the MuJoCo model against the analytic "
                                          "Lagrange dynamics")
    val.add_argument("--model", choices=["precise", "simplified"], default="precise",
                     help="analytic model to compare with: precise (d != 0, wheel inertia; "
                          "default) or the thesis's simplified one (eq 3.35-3.38)")
    val.add_argument("--json", action="store_true", help="print one JSON object")
    val.add_argument("--plot", metavar="DIR", help="write PNG overlays into DIR")
    val.add_argument("--seed", type=int, default=0, help="seed of the random voltage program")
    val.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                     help="override a robot parameter, e.g. --param m=15")
    val.add_argument("--robot", metavar="FILE",
                     help="check this robot: a robot file (.toml, twmr_mj.robot) or a shipped "
                          "one's name (default: the thesis's); --param changes it further")
    val.set_defaults(func=_cmd_validate)

    run = sub.add_parser("scenario", help="run one scenario and print its metrics")
    _add_run_options(run)
    run.add_argument("--plot", metavar="DIR", help="write the thesis's figures (PNG) into DIR")
    _add_recording_options(run)
    run.set_defaults(func=_cmd_scenario)

    cmp_ = sub.add_parser("compare", help="BSMC vs BFSMC (and the PI baseline, and every "
                                          "installed plug-in controller) on one scenario")
    _add_run_options(cmp_, with_controller=False)
    cmp_.add_argument("--controller", dest="extra_controllers", action="append", default=[],
                      type=_controller_arg, metavar="CONTROLLER",
                      help="also run this controller (package.module:Class or a plug-in's "
                           "name); repeatable")
    _add_recording_options(cmp_)
    cmp_.set_defaults(func=_cmd_compare, controller=None)
    _add_replay_command(sub)

    lst = sub.add_parser("list", help="list the scenarios (or, with --controllers, the "
                                      "controllers: built-in and installed plug-ins)")
    lst.add_argument("--controllers", action="store_true",
                     help="list the controllers instead (entry-point group "
                          "twmr_mj.controllers)")
    lst.add_argument("--robots", action="store_true",
                     help="list the shipped robot files instead (models/*.toml)")
    _add_search_option(lst)
    lst.set_defaults(func=_cmd_list)

    rep = sub.add_parser("reproduce", help="run every chapter-5 experiment, write a report")
    rep.add_argument("--out", default="reproduce", metavar="DIR",
                     help="folder for report.md and its figures (default: ./reproduce)")
    rep.add_argument("--workers", type=int, default=2, help="processes (default 2)")
    rep.add_argument("--readme", metavar="PATH",
                     help="also rewrite the headline table between the reproduce markers")
    rep.add_argument("--force", action="store_true", help="replace an existing report")
    rep.add_argument("--seed", type=int, default=0, help="seed of the study's draws (default 0)")
    rep.add_argument("--offsets", type=int, help="initial offsets besides zero (default 16)")
    rep.add_argument("--seeds", type=int, help="noise seeds per offset (default 5)")
    rep.add_argument("--engine", choices=("auto", "batch", "pool"), default="auto",
                     help="batch: lockstep chunks on mujoco.batch; pool: one run per task; auto "
                          "(default): batch from 64 runs per worker on (same numbers)")
    rep.add_argument("--quick", action="store_true",
                     help="smoke test: 4 s runs, 2 offsets x 2 seeds")
    rep.set_defaults(func=_cmd_reproduce)
    _add_batch_commands(sub)
    _add_study_command(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        code: int = args.func(args)
    except (UsageError, ParameterError, ScenarioError, RobotFileError) as exc:
        print(f"twmr-mj: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("twmr-mj: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # e.g. `twmr-mj validate | head`: the reader left, stop quietly
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 141
    return code


if __name__ == "__main__":
    sys.exit(main())
