"""The command line's layout: one module per command (twmr_mj.commands), cli.py assembles."""

from __future__ import annotations

import importlib
import tomllib
from pathlib import Path

from twmr_mj import cli
from twmr_mj.commands import COMMANDS

ROOT = Path(__file__).resolve().parents[1]
SHARED = {"__init__", "common", "outputs", "batching"}


def test_every_command_module_is_registered_and_has_add_parser_and_run() -> None:
    folder = ROOT / "twmr_mj" / "commands"
    modules = {p.stem for p in folder.glob("*.py")} - SHARED
    assert modules == set(COMMANDS)
    for name in COMMANDS:
        mod = importlib.import_module(f"twmr_mj.commands.{name}")
        assert callable(mod.add_parser) and callable(mod.run), name


def test_parser_lists_the_commands_in_order() -> None:
    parser = cli.build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    assert list(sub.choices) == ["validate", "scenario", "compare", "replay", "list",
                                 "reproduce", "tune", "sweep", "study"]


def test_every_package_ships_in_the_wheel() -> None:
    """A subpackage missing from pyproject's list works editable and breaks the wheel."""
    listed = set(tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
                 ["packages"])
    found = {".".join(p.parent.relative_to(ROOT).parts)
             for p in (ROOT / "twmr_mj").rglob("__init__.py")}
    assert found <= listed
