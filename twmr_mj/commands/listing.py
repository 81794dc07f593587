"""``twmr-mj list``: the scenarios (with ``--scenarios``, folder by folder), the
controllers, the robot files or the scenario keys (the schema's table)."""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from twmr_mj import scenario as scenario_mod
from twmr_mj.commands.common import add_search_option
from twmr_mj.scenario import Scenario, ScenarioError

DESCRIPTION = """\
List what there is to run: the scenarios (name, trajectory, duration, description; with
--scenarios DIR each folder in lookup order and what it shadows), the controllers
(--controllers), the robot files (--robots) or every key a scenario file may hold with its
type, default, unit and range (--keys)."""


def add_parser(sub: Any) -> None:
    """Register ``list``."""
    lst = sub.add_parser(
        "list", description=DESCRIPTION,
        help="list the scenarios (or, with --controllers, the controllers: built-in and "
             "installed plug-ins)")
    lst.add_argument("--controllers", action="store_true",
                     help="list the controllers instead (entry-point group "
                          "twmr_mj.controllers)")
    lst.add_argument("--robots", action="store_true",
                     help="list the shipped robot files instead (models/*.toml)")
    lst.add_argument("--keys", action="store_true",
                     help="list the keys a scenario file may hold instead: key, type, default, "
                          "unit, range and meaning (twmr_mj.scenario_schema)")
    add_search_option(lst)
    lst.set_defaults(func=run)


SCENARIO_HEADER = ("scenario", "trajectory", "duration", "description")
"""The columns of the scenario list."""


def table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> list[str]:
    """Lines of a plain table: a header, then the rows; every column but the last as wide
    as its widest cell (a long name widens its column instead of overflowing it)."""
    widths = [max(len(r[i]) for r in (header, *rows)) for i in range(len(header) - 1)]
    return ["  ".join(f"{c:<{w}}" for c, w in zip(r[:-1], widths, strict=True)) + "  " + r[-1]
            for r in (header, *rows)]


def _scenario_row(name: str, sc: Scenario, robot: str = "") -> tuple[str, str, str, str]:
    return (name, sc.trajectory, f"{sc.duration:g} s", sc.description + robot)


def run(args: argparse.Namespace) -> int:
    if args.keys:
        print_keys()
        return 0
    if args.robots:
        from twmr_mj import robot as robot_mod

        robots = [(name, robot_mod.load_robot(name)) for name in robot_mod.list_robots()]
        print("\n".join(table(("robot", "mass", "wheel R", "track", "description"),
                              [(name, f"{r.params.m:.4g} kg", f"{r.params.R:g} m",
                                f"{2 * r.params.L:g} m", r.description) for name, r in robots])))
        return 0
    if args.controllers:
        from twmr_mj import plugins

        installed = plugins.entry_points()
        print("\n".join(table(("controller", "kind"), [
            (name, f"plug-in {installed[name]}" if name in installed else "built-in")
            for name in plugins.available()])))
        return 0
    if not args.scenario_dirs:
        rows = [_scenario_row(name, scenario_mod.load(name))
                for name in scenario_mod.list_scenarios()]
        print("\n".join(table(SCENARIO_HEADER, rows)))
        return 0
    # with --scenarios: each folder in lookup order; a name found earlier shadows later ones,
    # and a file that does not load is listed with its error (exit 2 at the end)
    seen: dict[str, Path] = {}
    failed = 0
    lines: list[tuple[str, ...]] = []  # ("#", folder) or a row
    for folder, files in scenario_mod.scenario_files(args.scenario_dirs):
        lines.append(("#", f"# {folder}" + ("" if folder != scenario_mod.SCENARIO_DIR
                                             else " (shipped)")))
        for f in files:
            if f.stem in seen:
                lines.append((f.stem, "-", "-", f"(shadowed by {seen[f.stem]})"))
                continue
            seen[f.stem] = f
            try:
                sc = scenario_mod.load(str(f))
            except ScenarioError as exc:
                failed += 1
                lines.append((f.stem, "-", "-", f"(does not load: {exc})"))
                continue
            robot = "" if sc.robot is None else f"  [robot {sc.robot_name}]"
            lines.append(_scenario_row(f.stem, sc, robot))
    cells = [r for r in lines if r[0] != "#"]
    formatted = iter(table(SCENARIO_HEADER, cells))
    print(next(formatted))
    for line in lines:
        print(line[1] if line[0] == "#" else next(formatted))
    return 2 if failed else 0


def print_keys() -> None:
    """The schema's table, one key a line (key, type, default, unit, range, meaning; ``-`` is
    no unit), each table's keys under a ``[table]`` line that says what the table is."""
    from twmr_mj import scenario_schema

    rows = list(scenario_schema.key_rows())
    header = ("key", "type", "default", "unit", "range", "meaning")
    values = [header, *(r for r in rows if not r[0].startswith("["))]
    widths = [max(len(r[i]) for r in values) for i in range(5)]
    for row in [header, *rows]:
        if row[0].startswith("["):
            print(f"{row[0]}  {row[5]}")
        else:
            print("  ".join(f"{c:<{w}}" for c, w in zip(row[:5], widths, strict=True))
                  + "  " + row[5])
