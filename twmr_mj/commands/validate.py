"""``twmr-mj validate``: the MuJoCo model against the analytic Lagrange dynamics."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from typing import Any

from twmr_mj.commands.common import UsageError, dumps, writable_dir
from twmr_mj.params import RobotParams


def add_parser(sub: Any) -> None:
    """Register ``validate``."""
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
    val.add_argument("--drift", action="store_true",
                     help="run the drift diagnostic instead (straight line, circle, spin, "
                          "reversal; ball and swivel caster: twmr_mj.drift)")
    val.set_defaults(func=run)


def _params_from_sets(sets: Sequence[str], base: RobotParams | None = None) -> RobotParams:
    """RobotParams (``base``, default the thesis's) with ``name=value`` overrides from
    ``--param``."""
    known = RobotParams.__dataclass_fields__
    changes: dict[str, Any] = {}
    for item in sets:
        name, sep, value = item.partition("=")
        if not sep:
            raise UsageError(f"--param {item}: expected NAME=VALUE")
        if name not in known:
            raise UsageError(f"--param {name}: unknown parameter; expected one of "
                             f"{', '.join(known)}")
        if name == "caster":  # the one text field: ball | swivel (RobotParams checks it)
            changes[name] = value
            continue
        try:
            changes[name] = float(value)
        except ValueError:
            raise UsageError(f"--param {name}={value}: expected a number") from None
    return (base or RobotParams()).with_(**changes)


def run(args: argparse.Namespace) -> int:
    from twmr_mj import robot as robot_mod
    from twmr_mj import validation

    robot = robot_mod.load_robot(args.robot) if args.robot else None
    params = _params_from_sets(args.param, robot.params if robot else None)
    plot_dir = writable_dir(args.plot) if args.plot else None
    if robot is not None and not args.json:
        print(f"robot {robot.name} ({robot.source})")
    if args.drift:
        return _drift(params, args.json)
    report = validation.run_suite(params, model=args.model, seed=args.seed,
                                  timestep=robot.physics_dt if robot else None)
    if args.json:
        print(dumps(report.as_dict()))
    else:
        print(report.table())
    if plot_dir is not None:
        for path in validation.write_plots(report, plot_dir):
            print(f"wrote {path}", file=sys.stderr)
    return 0 if report.passed else 1


def _drift(params: RobotParams, as_json: bool) -> int:
    """``--drift``: the drift diagnostic's table (or JSON); exit 1 if the ball's bounds fail."""
    from twmr_mj import drift

    results = drift.run_drift(params)
    if as_json:
        print(dumps({"bounds": drift.BALL_BOUNDS,
                     "casters": {r.caster: {**r.figures, "warnings": r.warnings,
                                            "failures": r.failures()} for r in results}}))
    else:
        print(drift.table(results))
    return 1 if any(r.failures() for r in results) else 0
