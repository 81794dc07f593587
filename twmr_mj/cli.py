"""The ``twmr-mj`` command line: parses, calls the library, prints. Nothing else lives here.

Each command is a module of ``twmr_mj.commands`` (its options and the calls into the library);
this module assembles the parser and handles the errors every command shares. Errors a user
can fix (bad arguments, bad files, unphysical parameters) end in one line on stderr and exit
code 2, without a traceback and without writing anything. An output that cannot be written
while a command runs (a full disk, a file size limit, a quota) ends in one line and exit
code 1: a recording says what its ``.partial`` keeps (``RecordingWriteError``); any other file
is named with the system's reason.
"""

from __future__ import annotations

import argparse
import errno
import importlib
import os
import sys
import warnings
from collections.abc import Sequence
from typing import NoReturn

from twmr_mj.commands import COMMANDS
from twmr_mj.commands.common import UsageError
from twmr_mj.params import ParameterError
from twmr_mj.recorders.paths import RecordingWriteError
from twmr_mj.robot import RobotFileError
from twmr_mj.scenario import ScenarioError
from twmr_mj.scenario_schema import ScenarioWarning

__all__ = ["UsageError", "build_parser", "main"]


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors (exit code 2), like every other user error here."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message}\n")


def version() -> str:
    """The installed distribution's version (its metadata), else the package's."""
    from importlib import metadata

    try:
        return metadata.version("twmr-mj")
    except metadata.PackageNotFoundError:
        from twmr_mj import __version__

        return __version__


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="twmr-mj",
        description="Trajectory tracking of a three-wheeled mobile robot on MuJoCo "
                    "(backstepping + sliding-mode / fuzzy sliding-mode control).",
        epilog="Start with `twmr-mj list` (the scenarios) and `twmr-mj scenario spiral`; "
               "`twmr-mj COMMAND --help` explains a command.")
    parser.add_argument("--version", action="version", version=f"twmr-mj {version()}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for name in COMMANDS:
        importlib.import_module(f"twmr_mj.commands.{name}").add_parser(sub)
    return parser


def _one_line_warning(message: Warning | str, category: type[Warning], filename: str,
                      lineno: int, file: object = None, line: str | None = None) -> None:
    """Warnings raised for the user (:class:`ScenarioWarning`) as one line on stderr; any other
    in Python's own format."""
    if issubclass(category, ScenarioWarning):
        print(f"twmr-mj: warning: {message}", file=sys.stderr)
    else:
        sys.stderr.write(warnings.formatwarning(message, category, filename, lineno, line))


_DISK_FULL = frozenset({errno.ENOSPC, errno.EFBIG, errno.EDQUOT})
"""Write errors of a full disk, a file size limit (RLIMIT_FSIZE; Python ignores SIGXFSZ, so
the write fails instead of the process dying) and a quota."""


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:  # bare `twmr-mj`: what it can do, not an error without usage
        parser.print_help(sys.stderr)
        return 2
    try:
        with warnings.catch_warnings():
            warnings.showwarning = _one_line_warning
            code: int = args.func(args)
    except (UsageError, ParameterError, ScenarioError, RobotFileError) as exc:
        print(f"twmr-mj: error: {exc}", file=sys.stderr)
        return 2
    except RecordingWriteError as exc:
        print(f"twmr-mj: error: {exc}", file=sys.stderr)
        if exc.stuck_threads:  # rerun's dead file sink would hang the exit (rerun_sink)
            sys.stdout.flush()
            sys.stderr.flush()
            os._exit(1)
        return 1
    except BrokenPipeError:  # e.g. `twmr-mj validate | head`: the reader left, stop quietly
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 141
    except OSError as exc:  # after BrokenPipeError, an OSError too
        if exc.errno not in _DISK_FULL:
            raise
        where = f"writing {exc.filename}" if exc.filename else "writing an output"
        print(f"twmr-mj: error: {where}: {exc.strerror}; that file was not replaced (each "
              "output is written whole or not at all)", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("twmr-mj: interrupted", file=sys.stderr)
        return 130
    return code


if __name__ == "__main__":
    sys.exit(main())
