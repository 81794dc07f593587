"""``twmr-mj list``: the scenarios (with ``--scenarios``, folder by folder), the
controllers, the robot files or the scenario keys (the schema's table)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from twmr_mj import scenario as scenario_mod
from twmr_mj.commands.common import add_search_option
from twmr_mj.scenario import ScenarioError


def add_parser(sub: Any) -> None:
    """Register ``list``."""
    lst = sub.add_parser("list", help="list the scenarios (or, with --controllers, the "
                                      "controllers: built-in and installed plug-ins)")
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


def run(args: argparse.Namespace) -> int:
    if args.keys:
        print_keys()
        return 0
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
