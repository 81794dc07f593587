"""``twmr-mj validate``: the MuJoCo model against the analytic Lagrange dynamics."""

from __future__ import annotations

import argparse
import re
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from twmr_mj.commands.common import UsageError, dumps, output_dir, say_default
from twmr_mj.names import did_you_mean
from twmr_mj.params import ParameterError, RobotParams

DESCRIPTION = """\
Cross-check the MuJoCo model against the analytic Lagrange dynamics: both driven by the same
six 10 s open-loop voltage programs; position, heading, wheel-speed and side-slip differences
against their bounds, the reduced mass matrix and the steady wheel speed. Exit 0 when every
check passes, 1 when one fails. --plot writes per program the two paths, the difference on a
log axis with its bound, and the voltages."""


def add_parser(sub: Any) -> None:
    """Register ``validate``."""
    val = sub.add_parser("validate", description=DESCRIPTION,
                         help="cross-check the MuJoCo model against the analytic Lagrange dynamics")
    val.add_argument("--model", choices=["precise", "simplified"], default="precise",
                     help="analytic model to compare with: precise (d != 0, wheel inertia; "
                          "default) or the thesis's simplified one (eq 3.35-3.38)")
    val.add_argument("--json", action="store_true", help="print one JSON object")
    val.add_argument("--plot", metavar="DIR", nargs="?", const="",
                     help="write per program the paths, their difference (log axis, with its "
                          "bound) and the voltages as PNG into DIR (default: out/validate/)")
    val.add_argument("--seed", type=int, default=0, help="seed of the random voltage program")
    val.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                     help="override a robot parameter, e.g. --param m=15")
    val.add_argument("--robot", metavar="FILE",
                     help="check this robot: a robot file (.toml, twmr_mj.robot) or a shipped "
                          "one's name (default: the thesis's); --param changes it further")
    val.add_argument("--drift", action="store_true",
                     help="run the drift diagnostic instead (straight line, circle, spin, "
                          "reversal; ball and swivel caster: twmr_mj.drift)")
    val.add_argument("--readme", metavar="PATH",
                     help="also rewrite the summary between the <!-- validate:begin --> and "
                          "<!-- validate:end --> markers of PATH (validate-simplified with "
                          "--model simplified): the README's numbers")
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
            raise UsageError(f"--param {name}: unknown parameter{did_you_mean(name, known)}; "
                             f"expected one of {', '.join(known)}")
        if name == "caster":  # the one text field: ball | swivel (RobotParams checks it)
            changes[name] = value
            continue
        try:
            changes[name] = float(value)
        except ValueError:
            raise UsageError(f"--param {name}={value}: expected a number") from None
    try:
        return (base or RobotParams()).with_(**changes)
    except ParameterError as exc:  # in the user's words: --param NAME, not the class's field
        raise UsageError(_PARAM_FIELD.sub(r"--param \1", str(exc))) from None


_PARAM_FIELD = re.compile(r"RobotParams\.(\w+)")
"""A parameter named as the dataclass's field in ``ParameterError`` messages."""


def readme_name(model: str) -> str:
    """The README block ``validate --readme`` writes: ``validate`` for the precise model,
    ``validate-simplified`` for the thesis's simplified one."""
    return "validate" if model == "precise" else f"validate-{model}"


def run(args: argparse.Namespace) -> int:
    from twmr_mj import readme_block, validation
    from twmr_mj import robot as robot_mod

    readme = Path(args.readme) if args.readme else None
    block = readme_name(args.model)
    if readme is not None:
        if not readme.is_file():
            raise UsageError(f"--readme {args.readme}: no such file")
        if readme_block.read_block(readme.read_text(encoding="utf-8"), block) is None:
            raise UsageError(f"--readme {args.readme}: no {readme_block.markers(block)[0]} "
                             "marker")
    robot = robot_mod.load_robot(args.robot) if args.robot else None
    params = _params_from_sets(args.param, robot.params if robot else None)
    plot_dir = output_dir(args.plot, "validate", "--plot") if args.plot is not None else None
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
        if not args.plot:
            say_default(plot_dir, "--plot DIR")
        for path in validation.write_plots(report, plot_dir, params.supply_voltage):
            print(f"wrote {path}", file=sys.stderr)
    if readme is not None:
        readme_block.replace_block(readme, block, report.summary())
        print(f"wrote the summary into {readme}", file=sys.stderr)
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
