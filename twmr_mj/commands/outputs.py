"""Recording and viewing (issue 6): the rerun / MCAP options and the recorders' lifecycle
(opened and checked before any run, closed on error, moved into place when complete)."""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Sequence
from typing import TYPE_CHECKING

from twmr_mj.commands.common import UsageError
from twmr_mj.scenario import Scenario

if TYPE_CHECKING:
    from twmr_mj.loop import Recorder
    from twmr_mj.recorders.foxglove_live import FoxgloveServer
    from twmr_mj.recorders.mcap_sink import McapFile
    from twmr_mj.recorders.rerun_sink import RerunSession


def add_recording_options(p: argparse.ArgumentParser, replay: bool = False) -> None:
    g = p.add_argument_group("recording and viewing (rerun, MCAP; they combine)")
    g.add_argument("--view", action="store_true",
                   help="stream live to the rerun viewer (spawned; needs a display)")
    g.add_argument("--serve", action="store_true",
                   help="serve headless: gRPC server + web viewer on 127.0.0.1 (URL printed)")
    g.add_argument("--serve-wait", type=float, metavar="SECONDS",
                   help="with --serve / --foxglove: keep serving this long after the run "
                        "(default: until Ctrl-C; 0: exit at once)")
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
        g.add_argument("--foxglove", action="store_true",
                       help="serve live to the Foxglove app: a WebSocket on 127.0.0.1 (URL "
                            "printed) with the MCAP file's topics at the display rate")
        g.add_argument("--foxglove-port", type=int, default=8765,
                       help="with --foxglove: WebSocket port (default 8765; 0: any free port)")
    g.add_argument("--display-rate", type=float, metavar="HZ",
                   help="rerun and live Foxglove frames per second of simulation (default 50)")
    g.add_argument("--force", action="store_true",
                   help="replace existing output files (in one step, once complete)")


def positive_rate(value: float | None, flag: str) -> float | None:
    if value is not None and not (math.isfinite(value) and value > 0):
        raise UsageError(f"{flag} {value:g}: expected a rate > 0 [Hz]")
    return value


def check_serve_flags(args: argparse.Namespace) -> None:
    if args.serve_wait is not None:
        if not (args.serve or getattr(args, "foxglove", False)):
            raise UsageError("--serve-wait needs --serve or --foxglove")
        if not (math.isfinite(args.serve_wait) and args.serve_wait >= 0):
            raise UsageError(f"--serve-wait {args.serve_wait:g}: expected seconds >= 0")


class Outputs:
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
        self.foxglove: FoxgloveServer | None = None

    @classmethod
    def open(cls, args: argparse.Namespace, scenarios: Sequence[Scenario],
             runs: Sequence[str]) -> Outputs:
        check_serve_flags(args)
        self = cls(args, positive_rate(args.display_rate, "--display-rate"))
        positive_rate(args.record_rate, "--record-rate")
        if not (args.view or args.serve or args.save or args.record or args.foxglove):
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
        if args.foxglove:
            from twmr_mj.recorders.foxglove_live import FoxgloveServeError, FoxgloveServer

            try:
                self.foxglove = FoxgloveServer(port=args.foxglove_port, runs=runs)
            except FoxgloveServeError as exc:
                if self.rerun is not None:
                    self.rerun.shutdown()
                raise UsageError(str(exc)) from None
            print(f"twmr-mj: serving Foxglove at {self.foxglove.url} (port "
                  f"{self.foxglove.port}; in the Foxglove app: Open connection, Foxglove "
                  f"WebSocket, or {self.foxglove.app_url})", file=sys.stderr, flush=True)
        return self

    def recorders(self, prefix: str) -> list[Recorder]:
        out: list[Recorder] = []
        if self.rerun is not None:
            out.append(self.rerun.recorder(prefix) if self.display_rate is None
                       else self.rerun.recorder(prefix, rate=self.display_rate))
        if self.mcap is not None:
            out.append(self.mcap.recorder(prefix, rate=self.args.record_rate))
        if self.foxglove is not None:
            out.append(self.foxglove.recorder(prefix) if self.display_rate is None
                       else self.foxglove.recorder(prefix, rate=self.display_rate))
        return out

    def log_markdown(self, path: str, text: str) -> None:
        if self.rerun is not None:
            self.rerun.log_markdown(path, text)

    def finish(self) -> None:
        """Close every recording; each complete one is renamed into place. A recording that
        could not be written whole does not stop the others from closing: the first error is
        raised after all are closed (``RecordingWriteError``)."""
        from twmr_mj.recorders.paths import RecordingWriteError

        failed: Exception | None = None
        for sink, path in ((self.rerun, self.args.save), (self.mcap, self.args.record)):
            if sink is not None:
                try:
                    sink.close(complete=True)
                except RecordingWriteError as exc:
                    failed = failed or exc
                    continue
                if path:
                    print(f"wrote {path}", file=sys.stderr)
        if failed is not None:
            raise failed

    def linger(self) -> None:
        """After the runs: keep ``--serve`` / ``--foxglove`` up for ``--serve-wait`` seconds
        (default: until Ctrl-C), then stop the servers."""
        serving = [s for s in (self.rerun if self.args.serve else None, self.foxglove)
                   if s is not None]
        if serving:
            if self.args.serve_wait is None:
                print("twmr-mj: serving until Ctrl-C", file=sys.stderr, flush=True)
            serving[0].serve_for(self.args.serve_wait)  # the servers run on their own
        if self.rerun is not None:
            self.rerun.shutdown()
        if self.foxglove is not None:
            self.foxglove.shutdown()

    def __enter__(self) -> Outputs:
        return self

    def __exit__(self, exc_type: object, *rest: object) -> None:
        if exc_type is None:
            return
        for sink in (self.mcap, self.rerun):
            if sink is not None:
                sink.close(complete=False)
        if self.rerun is not None:
            self.rerun.shutdown()
        if self.foxglove is not None:
            self.foxglove.shutdown()
