"""``twmr-mj replay``: open a recording (.rrd or .mcap) in the viewer, or convert it."""

from __future__ import annotations

import argparse
import sys
from typing import Any

from twmr_mj.commands.common import UsageError
from twmr_mj.commands.outputs import add_recording_options, check_serve_flags, positive_rate

DESCRIPTION = """\
Open a recording written by --save (.rrd) or --record (.mcap) in the rerun viewer, serve it
headless, or convert an .mcap to .rrd (--to). A torn file (a killed run's .partial, or one
cut short by a full disk) is read with --recover: an .mcap up to its last complete chunk, an
.rrd up to its last whole message."""


def add_parser(sub: Any) -> None:
    """Register ``replay``."""
    rep = sub.add_parser(
        "replay", description=DESCRIPTION,
        help="open a recording (.rrd or .mcap) in the viewer, or convert it to .rrd")
    rep.add_argument("file", help="an .rrd or .mcap recording (the kind is read from the file)")
    rep.add_argument("--recover", action="store_true",
                     help="read a truncated .mcap or .rrd (a killed run, a full disk) up to "
                          "the cut")
    add_recording_options(rep, replay=True)
    rep.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from twmr_mj.recorders import replay
    from twmr_mj.recorders.paths import OutputPathError
    from twmr_mj.recorders.rerun_sink import RerunSession, ServeError

    check_serve_flags(args)
    display = positive_rate(args.display_rate, "--display-rate")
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
