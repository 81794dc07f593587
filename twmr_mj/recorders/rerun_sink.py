"""rerun recorder: the run in the rerun viewer (live, headless web, or an ``.rrd`` file).

``RerunSession`` owns one rerun recording stream and its sinks, any combination of

- ``save``: an ``.rrd`` file (written as ``.partial``, renamed at ``close``; see ``paths``);
- ``view``: the native viewer, spawned as its own process (needs a display; it stays open
  after the run; its gRPC server bound to 127.0.0.1, which ``rr.spawn`` does not offer);
- ``serve``: a headless gRPC server plus the web viewer, both bound to 127.0.0.1 (run by the
  ``rerun`` binary of the rerun-sdk wheel with ``--bind 127.0.0.1``: the SDK's own
  ``serve_web_viewer`` binds 0.0.0.0 and has no option to change it). The server keeps the
  data (up to ``server_memory_limit``), so a browser opened late still sees the whole run.

``session.recorder(prefix)`` gives a ``Recorder`` for one run; ``compare`` puts several runs in
one recording under prefixes (``bsmc/...``, ``bfsmc/...``) and the default blueprint lays them
out side by side.

What one run logs (timeline ``sim_time``, a duration: the simulation time):

- static, once: the robot's MJCF geoms under ``world/robot`` (chassis plate, caster) and
  ``world/robot/wheel_*`` (wheels; a spoke line, not in the MJCF, shows them turn), the whole
  reference path, the EKF ellipse outline, series names, the scenario;
- per frame: the chassis pose (``world/robot``) and wheel angles, the true and estimated paths
  (one segment per frame, drawn as trails by the 3D view's time range), the noisy measurement,
  the EKF 3-sigma covariance ellipse (a unit circle scaled and turned by its transform), the
  reference pose marker; time series of x_e y_e theta_e, e, wheel torques and voltages,
  s_1 s_2, the fuzzy/switching outputs u_1 u_2, the switching gains K_v K_w (``plots/gains``:
  the adaptive loops' K(t), constant for the fixed-gain ones), v w and their commands;
- at the end: the metrics (static, ``metrics``).

Cost: the loop hands frames at ``DISPLAY_RATE`` (50 Hz); they are kept as rows and sent every
0.1 s of wall time (or every 1000 frames) with one ``send_columns`` per entity (~0.2-0.4 ms each,
15 entities), not one ``log`` per value (40-100 us each, which at 1 kHz would cost more than the
physics). ``tools/bench_recording.py`` measures the ratio against a plain run.
"""

from __future__ import annotations

import contextlib
import ctypes
import math
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
import uuid
from collections.abc import Sequence
from pathlib import Path
from typing import IO, TYPE_CHECKING, Any
from urllib.parse import quote

import numpy as np
import rerun as rr
import rerun.blueprint as rrb
from numpy.typing import NDArray

from twmr_mj.frames import FRAME_INDEX
from twmr_mj.recorders import geometry, rrd_file
from twmr_mj.recorders.paths import (
    OutputPathError,
    RecordingWriteError,
    check_output,
    claim,
    commit,
    partial_path,
    why_write_failed,
    write_stopped_by,
)

if TYPE_CHECKING:
    from twmr_mj.loop import RunResult
    from twmr_mj.plant import Plant
    from twmr_mj.scenario import Scenario

FLUSH_WAIT = 60.0
"""Seconds ``RerunSession.close`` waits for rerun to write out what was logged."""

APP_ID = "twmr-mj"
TIMELINE = "sim_time"
DISPLAY_RATE = 50.0
"""Frames per second of simulation time sent to rerun. 50 Hz divides the 100 Hz trace and
the 1 kHz MCAP rate, so the loop builds frames only every 10th step when all three are on."""
VIEWER_GRACE = 1.0
"""Seconds a spawned viewer must stay up after it starts listening (to catch one that fails
to create its window) before the run starts."""
SEND_EVERY = 0.1
"""Seconds of wall time between ``send_columns`` batches (what a live viewer lags by)."""
MAX_BATCH = 1000
SEND_EVERY_FILE = 2.0
"""The same for a session that only saves (no viewer waits for the rows): each send costs
15 ``send_columns`` of ~0.2-0.4 ms whatever its rows, so fewer, larger ones (issue 18)."""
MAX_BATCH_FILE = 5000
PATH_Z = 0.002
"""Height of the drawn paths [m], just above the grid."""

_I = FRAME_INDEX

# series: entity name -> (frame fields, legend names, colours)
SERIES: dict[str, tuple[tuple[str, ...], tuple[str, ...], tuple[tuple[int, int, int], ...]]] = {
    "pose_error": (("x_e", "y_e", "theta_e"), ("x_e [m]", "y_e [m]", "theta_e [rad]"),
                   ((230, 80, 60), (60, 160, 230), (120, 200, 80))),
    "tracking_error": (("e",), ("e [m]",), ((240, 180, 40),)),
    "torque": (("tau_r", "tau_l"), ("tau_R [N m]", "tau_L [N m]"), ((230, 80, 60), (60, 160, 230))),
    "voltage": (("volt_r", "volt_l"), ("V_R [V]", "V_L [V]"), ((230, 80, 60), (60, 160, 230))),
    "sliding": (("s1", "s2"), ("s_1", "s_2"), ((200, 90, 200), (90, 200, 190))),
    "fuzzy": (("u1", "u2"), ("u_1", "u_2"), ((200, 90, 200), (90, 200, 190))),
    "gains": (("k_v", "k_w"), ("K_v", "K_w"), ((200, 90, 200), (90, 200, 190))),
    "speed": (("v", "v_c", "w", "w_c"), ("v [m/s]", "v_c [m/s]", "w [rad/s]", "w_c [rad/s]"),
              ((230, 80, 60), (250, 170, 150), (60, 160, 230), (160, 210, 250))),
}
SERIES_TITLES = {"pose_error": "pose errors (robot frame, eq 4.4)",
                 "tracking_error": "tracking error e", "torque": "wheel torques",
                 "voltage": "motor voltages", "sliding": "sliding surfaces",
                 "fuzzy": "fuzzy / switching outputs", "speed": "speeds and commands",
                 "gains": "switching gains K (adaptive: K(t))"}
RUN_COLOURS = ((230, 120, 40), (60, 170, 230), (140, 200, 80), (200, 90, 200))

TRUE_COLOUR = (40, 200, 120)
ESTIMATE_COLOUR = (80, 140, 255)
MEASUREMENT_COLOUR = (255, 100, 80)
MAP_COLOUR = (190, 184, 165)
LANDMARK_COLOUR = (217, 115, 38)
SCAN_COLOUR = (255, 60, 200)
"""Issue 16: the arena's walls and crates, its pillars, the lidar's returns."""
REFERENCE_COLOUR = (240, 190, 30)


class ServeError(RuntimeError):
    """The viewer or server could not start (a port in use, no display): one line."""


def entity(prefix: str, name: str) -> str:
    return f"{prefix}/{name}" if prefix else name


# ---- the session ---------------------------------------------------------------------------


class RerunSession:
    """One rerun recording and its sinks (any of save, view, serve; at least one).

    Args:
        save: ``.rrd`` file to write (checked now; written as ``.partial``, renamed at close).
        view: spawn the native viewer (needs ``DISPLAY`` or ``WAYLAND_DISPLAY``).
        serve: host gRPC + web viewer on 127.0.0.1.
        runs: the prefixes of the runs that will be logged (``("",)`` for one run), for the
            default blueprint (None: send none, let the viewer lay out what comes).
        name: the recording's name in the viewer.
        force: replace an existing ``save`` file.
        web_port, grpc_port: ports for ``serve`` (0: any free port).
        extent: (centre x, centre y, half extent) of the scene for the initial 3D camera.

    Raises:
        OutputPathError: the ``save`` path cannot be written.
        ServeError: no display for ``view``; a port in use; the server did not start.
    """

    def __init__(self, *, save: str | Path | None = None, view: bool = False,
                 serve: bool = False, runs: Sequence[str] | None = ("",),
                 name: str = "twmr-mj",
                 force: bool = False, web_port: int = 9090, grpc_port: int = 9876,
                 extent: tuple[float, float, float] | None = None,
                 server_memory_limit: str = "1GiB") -> None:
        if not (save or view or serve):
            raise ValueError("RerunSession needs at least one of save, view, serve")
        self.path = (check_output(save, force=force, flag="--save", suffixes=(".rrd",))
                     if save else None)
        self.partial = partial_path(self.path) if self.path else None
        if view and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
            raise ServeError("--view needs a display (DISPLAY is not set); use --serve to watch "
                             "in a browser, or --save FILE.rrd")
        self.runs = tuple(runs) if runs is not None else ()
        self.live = bool(view or serve)
        """A viewer watches (send often) rather than a file only."""
        self.web_url: str | None = None
        self.grpc_url: str | None = None
        self._server: subprocess.Popen[bytes] | None = None
        self._server_log: IO[bytes] | None = None
        self.closed = False
        self._claim: IO[bytes] | None = None
        sinks: list[Any] = []
        self.stream = rr.RecordingStream(APP_ID, recording_id=uuid.uuid4(), send_properties=True)
        try:
            if serve:
                self._start_server(web_port, grpc_port, server_memory_limit)
                assert self.grpc_url is not None
                sinks.append(rr.GrpcSink(self.grpc_url))
            if view:
                sinks.append(rr.GrpcSink(_spawn_viewer()))
            if self.partial is not None:  # locked against a second writer while it is ours
                self._claim = claim(self.partial, f"--save {save}")
                sinks.append(rr.FileSink(str(self.partial)))
            self.stream.set_sinks(*sinks)
            self.stream.send_recording_name(name)
            if runs is not None:
                self.stream.send_blueprint(default_blueprint(self.runs, extent),
                                           make_active=True, make_default=True)
        except BaseException:
            self._stop_server()
            if self._claim is not None:
                self._claim.close()
            raise

    def recorder(self, prefix: str = "", rate: float | None = DISPLAY_RATE) -> RerunRecorder:
        """A Recorder for one run, logged under ``prefix`` (one of ``runs``)."""
        return RerunRecorder(self, prefix=prefix, rate=rate)

    def log_markdown(self, path: str, text: str) -> None:
        """A static markdown document (e.g. the comparison table)."""
        self.stream.log(path, rr.TextDocument(text, media_type="text/markdown"), static=True)

    def close(self, complete: bool = True) -> None:
        """Flush everything; rename the ``.rrd`` into place if ``complete``. Idempotent.

        The server (``serve``) keeps running until ``shutdown``. A ``.partial`` that rerun
        could not finish (a write failed on its thread: a full disk, a file size limit; rerun
        says so on stderr) is cut back to its whole messages (``rrd_file``), readable, and kept
        as ``.partial``; the target is untouched.

        Raises:
            RecordingWriteError: (``complete`` only) the ``.rrd`` was not written whole.
        """
        if self.closed:
            return
        self.closed = True
        self._flush()
        if self.partial is not None and write_stopped_by(self.partial):
            # rerun's file sink has died on a write error (a full disk, the size limit); its
            # disconnect (and rerun's exit-time shutdown) can then wait for that thread for
            # ever: seen in 1 of 16 runs under load (rerun-sdk 0.41), so neither is called;
            # the stream's own __del__ disconnects too, so it is kept (``stuck``), and the
            # CLI ends such a process with os._exit once its error is printed
            rr.unregister_shutdown()
            _STUCK.append(self.stream)
        else:
            self.stream.disconnect()
        torn, kept = False, 0
        if self.partial is not None and not _finished_soon(self.partial):
            torn, kept = True, rrd_file.cut_to_whole_messages(self.partial)
        if complete and not torn and self.partial is not None and self.path is not None:
            commit(self.partial, self.path)
        if self._claim is not None:  # the lock goes after the rename: no writer in between
            self._claim.close()
            self._claim = None
        if complete and torn:
            raise self._write_error(kept, stuck=bool(_STUCK))

    def _flush(self, total: float = FLUSH_WAIT, step: float = 0.5) -> None:
        """Flush the stream: wait up to ``total`` seconds, in slices of ``step``, for what was
        logged to reach the file (and a viewer). Between the slices, a file that can take no
        more (``write_stopped_by``: rerun's file sink has died on a full disk or the file size
        limit) ends the wait: the flush would otherwise sit out all of ``total`` (seen in 3
        of 16 such runs, 8 side by side, rerun-sdk 0.41)."""
        end = time.monotonic() + total
        while True:
            start = time.monotonic()
            try:
                self.stream.flush(timeout_sec=step)
                return
            except RuntimeError:
                if time.monotonic() - start < 0.9 * step:
                    return  # not a timeout: a viewer that went away; the file still counts
            if self.partial is not None and write_stopped_by(self.partial):
                return
            if time.monotonic() >= end:
                return

    def _write_error(self, kept: int, stuck: bool) -> RecordingWriteError:
        assert self.partial is not None and self.path is not None
        return RecordingWriteError.with_stuck_threads(stuck,
            f"--save {self.path}: rerun could not write the whole recording "
            f"({why_write_failed(self.partial)}); {self.partial.name} keeps its first {kept} "
            f"messages, whole (`twmr-mj replay --recover {self.partial}` reads them); "
            f"{self.path.name} is untouched")

    def serve_for(self, seconds: float | None) -> None:
        """Keep serving for ``seconds`` (None: until Ctrl-C or the server exits)."""
        if self._server is None:
            return
        end = math.inf if seconds is None else time.monotonic() + seconds
        with contextlib.suppress(KeyboardInterrupt):
            while time.monotonic() < end and self._server.poll() is None:
                time.sleep(min(0.2, max(0.0, end - time.monotonic())))

    def shutdown(self) -> None:
        """Close (if not yet) and stop the server this session started."""
        if not self.closed:
            self.close(complete=False)
        self._stop_server()

    def __enter__(self) -> RerunSession:
        return self

    def __exit__(self, *exc: object) -> None:
        self.shutdown()

    # ---- the server ------------------------------------------------------------------------
    def _start_server(self, web_port: int, grpc_port: int, memory: str) -> None:
        web = _claim_port(web_port, "--web-port")
        grpc = _claim_port(grpc_port, "--grpc-port")
        if web == grpc:
            raise ServeError(f"--web-port and --grpc-port are both {web}")
        cmd = [str(_rerun_binary()), "--serve-web", "--bind", "127.0.0.1", "--port", str(grpc),
               "--web-viewer-port", str(web), "--server-memory-limit", memory]
        self._server_log = tempfile.TemporaryFile()
        self._server = subprocess.Popen(cmd, stdin=subprocess.DEVNULL,
                                        stdout=self._server_log, stderr=subprocess.STDOUT,
                                        preexec_fn=_die_with_parent)
        deadline = time.monotonic() + 20.0
        while not (_accepts(grpc) and _accepts(web)):
            if self._server.poll() is not None or time.monotonic() > deadline:
                why = self._server_tail() or "did not start within 20 s"
                self._stop_server()
                raise ServeError(f"rerun server: {why}")
            time.sleep(0.05)
        self.grpc_url = f"rerun+http://127.0.0.1:{grpc}/proxy"
        self.web_url = f"http://127.0.0.1:{web}/?url={quote(self.grpc_url, safe='')}"

    def _server_tail(self) -> str:
        if self._server_log is None:
            return ""
        self._server_log.seek(0)
        lines = [ln.strip() for ln in self._server_log.read().decode(errors="replace")
                 .splitlines() if ln.strip()]
        return lines[-1][-300:] if lines else ""

    def _stop_server(self) -> None:
        if self._server is not None:
            if self._server.poll() is None:
                self._server.terminate()
                try:
                    self._server.wait(timeout=5)
                except subprocess.TimeoutExpired:
                    self._server.kill()
                    self._server.wait(timeout=5)
            self._server = None
        if self._server_log is not None:
            self._server_log.close()
            self._server_log = None


def _spawn_viewer() -> str:
    """Start the native viewer (its own session: it stays open after the run, until the user
    closes it), its gRPC server bound to 127.0.0.1 (``rr.spawn`` binds 0.0.0.0); returns the
    URL to stream to.

    Raises:
        ServeError: the viewer exited or did not listen within 20 s (no usable display).
    """
    port = _free_port()
    log = tempfile.TemporaryFile()
    try:
        proc = subprocess.Popen([str(_rerun_binary()), "--bind", "127.0.0.1", "--port", str(port),
                                 "--hide-welcome-screen", "--expect-data-soon"],
                                stdin=subprocess.DEVNULL, stdout=log, stderr=subprocess.STDOUT,
                                start_new_session=True)
        deadline = time.monotonic() + 20.0
        alive_until = math.inf
        # it listens before it creates its window: a viewer that cannot draw (no display, a
        # GPU without the features rerun needs) exits within ~0.1 s after listening
        while time.monotonic() < alive_until:
            if alive_until == math.inf and _accepts(port):
                alive_until = time.monotonic() + VIEWER_GRACE
            if proc.poll() is not None or time.monotonic() > deadline:
                if proc.poll() is None:
                    proc.terminate()
                log.seek(0)
                lines = [ln for ln in log.read().decode(errors="replace").splitlines()
                         if "rror" in ln]
                why = (lines[-1].rsplit(": ", 1)[-1].strip()[:200] if lines
                       else "it did not start within 20 s")
                raise ServeError(f"--view: the rerun viewer failed on display {_display()}: "
                                 f"{why}; use --serve to watch in a browser")
            time.sleep(0.05)
    finally:
        log.close()
    return f"rerun+http://127.0.0.1:{port}/proxy"


_STUCK: list[Any] = []
"""Recording streams whose file sink died (see ``RerunSession.close``): never disconnected,
never collected."""


def _finished_soon(path: Path, wait: float = 2.0) -> bool:
    """True once rerun's file sink has finished ``path`` (its footer written); waits up to
    ``wait`` seconds for it (the sink's thread has ended by ``disconnect``, measured; the wait
    is a guard, paid only by a file that is torn)."""
    end = time.monotonic() + wait
    while not rrd_file.is_finished(path):
        if time.monotonic() > end:
            return False
        time.sleep(0.05)
    return True


def _display() -> str:
    return os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY") or "(none)"


def _rerun_binary() -> Path:
    """The ``rerun`` executable shipped in the rerun-sdk wheel (``rerun_cli``)."""
    import rerun_cli

    exe = Path(rerun_cli.__file__).parent / ("rerun.exe" if sys.platform == "win32" else "rerun")
    if not exe.exists():
        raise ServeError(f"the rerun binary is missing ({exe}); reinstall rerun-sdk")
    return exe


def _die_with_parent() -> None:
    """Run in the server child before exec: it gets SIGTERM when this process dies (Linux),
    so a killed run leaves no server behind."""
    if sys.platform.startswith("linux"):
        with contextlib.suppress(OSError, AttributeError):
            ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        port: int = s.getsockname()[1]
        return port


def _claim_port(port: int, flag: str) -> int:
    if port == 0:
        return _free_port()
    if not 0 < port < 65536:
        raise ServeError(f"{flag} {port}: expected a port in 1..65535 (0: any free port)")
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        try:
            s.bind(("127.0.0.1", port))
        except OSError:
            raise ServeError(f"{flag} {port}: port in use on 127.0.0.1; pick another "
                             "(0: any free port)") from None
    return port


def _accepts(port: int) -> bool:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.settimeout(0.2)
        return s.connect_ex(("127.0.0.1", port)) == 0


# ---- the blueprint -------------------------------------------------------------------------


def default_blueprint(runs: Sequence[str] = ("",),
                      extent: tuple[float, float, float] | None = None) -> rrb.Blueprint:
    """One run: the 3D scene and metrics left, the time series right. Several runs (compare):
    their 3D scenes side by side on top, the time series of all runs overlaid below."""
    trail = rrb.VisibleTimeRange(TIMELINE, start=rrb.TimeRangeBoundary.infinite(),
                                 end=rrb.TimeRangeBoundary.cursor_relative())

    def scene(prefix: str) -> rrb.Spatial3DView:
        eye = None
        if extent is not None:
            cx, cy, h = extent
            eye = rrb.EyeControls3D(position=[cx - 0.4 * h, cy - 1.6 * h, 1.5 * h],
                                    look_target=[cx, cy, 0.0], eye_up=[0.0, 0.0, 1.0])
        return rrb.Spatial3DView(origin=entity(prefix, "world"),
                                 name=f"{prefix or 'robot'}: 3D", time_ranges=trail,
                                 line_grid=rrb.LineGrid3D(visible=True, spacing=0.5),
                                 eye_controls=eye)

    def series(prefix: str, key: str) -> rrb.TimeSeriesView:
        return rrb.TimeSeriesView(origin=entity(prefix, f"plots/{key}"),
                                  name=SERIES_TITLES[key],
                                  plot_legend=rrb.PlotLegend(visible=True))

    if len(runs) == 1:
        p = runs[0]
        layout: rrb.Container = rrb.Horizontal(
            rrb.Vertical(scene(p), rrb.TextDocumentView(origin=entity(p, "metrics"),
                                                        name="metrics"),
                         row_shares=[4, 1]),
            rrb.Vertical(series(p, "pose_error"), series(p, "tracking_error"),
                         rrb.Tabs(series(p, "torque"), series(p, "voltage"), series(p, "speed")),
                         rrb.Tabs(series(p, "sliding"), series(p, "fuzzy"),
                                  series(p, "gains"))),
            column_shares=[3, 2])
    else:
        def overlay(key: str) -> rrb.TimeSeriesView:
            return rrb.TimeSeriesView(origin="/", name=f"{SERIES_TITLES[key]}: "
                                      + " vs ".join(runs),
                                      contents=[f"/{entity(p, 'plots/' + key)}" for p in runs],
                                      plot_legend=rrb.PlotLegend(visible=True))

        layout = rrb.Vertical(
            rrb.Horizontal(*(scene(p) for p in runs)),
            rrb.Horizontal(
                rrb.Vertical(overlay("tracking_error"), overlay("pose_error")),
                rrb.Tabs(overlay("torque"), overlay("voltage"), overlay("sliding"),
                         overlay("fuzzy"), overlay("gains"), overlay("speed")),
                rrb.Tabs(rrb.TextDocumentView(origin="compare", name="comparison"),
                         *(rrb.TextDocumentView(origin=entity(p, "metrics"),
                                                name=f"{p} metrics") for p in runs))),
            row_shares=[3, 2])
    return rrb.Blueprint(layout, rrb.TimePanel(timeline=TIMELINE), collapse_panels=True)


# ---- the recorder --------------------------------------------------------------------------


class RerunRecorder:
    """The ``Recorder`` that logs one run into a ``RerunSession`` (see the module docstring).

    Args:
        session: where to log.
        prefix: entity prefix of this run ("" for a single run).
        rate: frames per second of simulation time (None: every control step).
    """

    def __init__(self, session: RerunSession, *, prefix: str = "",
                 rate: float | None = DISPLAY_RATE) -> None:
        self.session = session
        self.prefix = prefix
        self.rate = rate
        self.frames = 0
        self._rows: list[tuple[float, ...]] = []
        self._sent = 0.0
        live = session.live
        self._every = SEND_EVERY if live else SEND_EVERY_FILE
        self._max_batch = MAX_BATCH if live else MAX_BATCH_FILE
        self._last_true: NDArray[np.float64] | None = None
        self._last_est: NDArray[np.float64] | None = None
        self._wheels: dict[str, tuple[float, float, float]] = {}
        self._colour: tuple[int, int, int] | None = None
        self._onboard: Any = None  # issue 16: the fused estimator's sensors (attach_onboard)
        if prefix and prefix in session.runs and len(session.runs) > 1:
            self._colour = RUN_COLOURS[session.runs.index(prefix) % len(RUN_COLOURS)]

    def _e(self, name: str) -> str:
        return entity(self.prefix, name)

    # ---- Recorder protocol -------------------------------------------------------------------
    def open(self, scenario: Scenario, plant: Plant) -> None:
        rec = self.session.stream
        e = self._e
        rec.log(e("world"), rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        geo = geometry.robot_geometry(plant.model)
        self._wheels = dict(geo.wheel_offset)
        for g in geo.geoms:
            base = "world/robot" if g.body == "chassis" else f"world/robot/{g.body}"
            w, x, y, z = g.quat_wxyz
            quat = [[x, y, z, w]]
            colour = [list(g.rgba)]
            if g.kind == "box":
                shape: Any = rr.Boxes3D(half_sizes=[g.size], centers=[g.pos], quaternions=quat,
                                        colors=colour, fill_mode="solid")
            elif g.kind == "cylinder":
                shape = rr.Cylinders3D(lengths=[2 * g.size[1]], radii=[g.size[0]],
                                       centers=[g.pos], quaternions=quat, colors=colour,
                                       fill_mode="solid")
            else:
                shape = rr.Ellipsoids3D(half_sizes=[[g.size[0]] * 3], centers=[g.pos],
                                        colors=colour, fill_mode="solid")
            rec.log(e(f"{base}/{g.name}"), shape, static=True)
        for wheel, (_, oy, _) in self._wheels.items():
            side = math.copysign(geo.wheel_half_width + 0.002, oy)
            rec.log(e(f"world/robot/{wheel}/spoke"),
                    rr.LineStrips3D([[[-geo.wheel_radius, side, 0.0],
                                      [geo.wheel_radius, side, 0.0]]], radii=0.006,
                                    colors=[(230, 230, 230)]), static=True)
        path = geometry.reference_path(scenario)
        ref3 = np.column_stack([path, np.full(len(path), PATH_Z)])
        rec.log(e("world/reference"), rr.LineStrips3D([ref3], radii=0.008,
                                                     colors=[REFERENCE_COLOUR],
                                                     labels=["reference"]), static=True)
        rec.log(e("world/reference_pose/heading"),
                rr.Arrows3D(vectors=[[0.25, 0.0, 0.0]], radii=0.01, colors=[REFERENCE_COLOUR]),
                static=True)
        circle = np.linspace(0.0, 2 * math.pi, 65)
        rec.log(e("world/ekf/ellipse_3sigma"),
                rr.LineStrips3D([np.column_stack([np.cos(circle), np.sin(circle),
                                                  np.zeros_like(circle)])],
                                radii=0.004, colors=[ESTIMATE_COLOUR]), static=True)
        rec.log(e("world/path/true"), rr.LineStrips3D.from_fields(radii=0.006,
                                                                  colors=[TRUE_COLOUR]),
                static=True)
        rec.log(e("world/path/estimate"), rr.LineStrips3D.from_fields(radii=0.004,
                                                                      colors=[ESTIMATE_COLOUR]),
                static=True)
        rec.log(e("world/measurements"), rr.Points3D.from_fields(radii=0.006,
                                                                 colors=[MEASUREMENT_COLOUR]),
                static=True)
        for key, (_, names, colours) in SERIES.items():
            shown = [f"{self.prefix} {n}" for n in names] if self.prefix else list(names)
            cols = list(colours) if self._colour is None else _shades(self._colour, len(names))
            rec.log(e(f"plots/{key}"), rr.SeriesLines(names=shown, colors=cols), static=True)
        self.session.log_markdown(e("scenario"), _scenario_markdown(scenario))
        self._rows = []
        self._last_true = self._last_est = None
        self._sent = time.perf_counter()

    def attach_onboard(self, onboard: Any) -> None:
        """Issue 16: show the arena's map (static, ``world/map``) and every lidar scan
        (``world/lidar/scan``: the returns as points, placed from the *estimated* pose, so a
        good estimate lays them on the map; sent with the frames). The covariance ellipse is
        the fused filter's (its ``covariance_terms`` feed the frames). ``onboard`` is the
        loop's :class:`twmr_mj.localisation.onboard.Onboard`; it keeps its scans for us."""
        self._onboard = onboard
        onboard.keep_scans = True
        rec, e = self.session.stream, self._e
        arena = onboard.ekf.map
        if len(arena.boxes):
            b = arena.boxes
            rec.log(e("world/map/boxes"), rr.Boxes3D(
                half_sizes=np.column_stack([b[:, 2], b[:, 3], np.full(len(b), 0.3)]),
                centers=np.column_stack([b[:, 0], b[:, 1], np.full(len(b), 0.3)]),
                quaternions=geometry.yaw_quat_xyzw(b[:, 4]), colors=[MAP_COLOUR],
                fill_mode="solid"), static=True)
        if len(arena.circ_r):
            c = arena.circ_c
            rec.log(e("world/map/landmarks"), rr.Cylinders3D(
                lengths=np.full(len(c), 0.6), radii=arena.circ_r,
                centers=np.column_stack([c, np.full(len(c), 0.3)]), colors=[LANDMARK_COLOUR],
                fill_mode="solid"), static=True)
        rec.log(e("world/lidar/scan"), rr.Points3D.from_fields(radii=0.02,
                                                               colors=[SCAN_COLOUR]),
                static=True)

    def _send_scans(self) -> None:
        """The scans kept since the last send, as one column of point batches."""
        onboard = self._onboard
        if onboard is None or not onboard.scans:
            return
        scans, onboard.scans = onboard.scans, []
        spec = onboard.lidar.spec
        angles = spec.angles
        mx, my, mz = spec.mount
        z = mz + onboard.ekf.cfg.wheel_radius
        times, batches = [], []
        for t, ranges, (x, y, th), _ in scans:
            ok = np.isfinite(ranges)
            c, s_ = math.cos(th), math.sin(th)
            ox, oy = x + c * mx - s_ * my, y + s_ * mx + c * my
            a = th + angles[ok]
            r = ranges[ok]
            batches.append(np.column_stack([ox + r * np.cos(a), oy + r * np.sin(a),
                                            np.full(r.size, z)]))
            times.append(t)
        self.session.stream.send_columns(
            self._e("world/lidar/scan"), indexes=[rr.TimeColumn(TIMELINE, duration=times)],
            columns=rr.Points3D.columns(positions=np.vstack(batches)).partition(
                [len(b) for b in batches]))

    def write(self, frame: tuple[float, ...]) -> None:
        self._rows.append(frame)
        if len(self._rows) >= self._max_batch or time.perf_counter() - self._sent > self._every:
            self._send()

    def close(self, result: RunResult | None) -> None:
        self.finish(result.summary() if result is not None else None)

    def finish(self, summary: dict[str, Any] | None) -> None:
        """Send what is left and, given the run's summary, its metrics (static)."""
        self._send()
        if summary is not None:
            self.session.log_markdown(self._e("metrics"), metrics_markdown(summary))

    # ---- sending -----------------------------------------------------------------------------
    def _send(self) -> None:
        self._send_scans()
        self._sent = time.perf_counter()
        rows = self._rows
        if not rows:
            return
        self._rows = []
        a = np.asarray(rows, dtype=float)
        n = a.shape[0]
        self.frames += n
        rec = self.session.stream
        e = self._e
        times = [rr.TimeColumn(TIMELINE, duration=a[:, _I["t"]])]

        def col(*names: str) -> NDArray[np.float64]:
            return a[:, [_I[k] for k in names]]

        def send(name: str, columns: Any) -> None:
            rec.send_columns(e(name), indexes=times, columns=columns)

        send("world/robot", rr.Transform3D.columns(translation=col("x", "y", "z"),
                                                   quaternion=col("qx", "qy", "qz", "qw")))
        for wheel, field in (("wheel_right", "phi_r"), ("wheel_left", "phi_l")):
            send(f"world/robot/{wheel}", rr.Transform3D.columns(
                translation=np.tile(self._wheels[wheel], (n, 1)),
                quaternion=geometry.wheel_quat_xyzw(a[:, _I[field]])))
        flat = np.full((n, 1), PATH_Z)
        true = np.hstack([col("x", "y"), flat])
        est = np.hstack([col("x_hat", "y_hat"), flat])
        send("world/path/true", rr.LineStrips3D.columns(strips=_segments(self._last_true, true)))
        send("world/path/estimate",
             rr.LineStrips3D.columns(strips=_segments(self._last_est, est)))
        self._last_true, self._last_est = true[-1], est[-1]
        send("world/measurements",
             rr.Points3D.columns(positions=np.hstack([col("z_x", "z_y"), flat])))
        major, minor, angle = geometry.cov_ellipse(a[:, _I["p_xx"]], a[:, _I["p_xy"]],
                                                   a[:, _I["p_yy"]])
        scale = np.column_stack([np.maximum(3 * major, 1e-6), np.maximum(3 * minor, 1e-6),
                                 np.ones(n)])
        send("world/ekf", rr.Transform3D.columns(translation=est, scale=scale,
                                                 quaternion=geometry.yaw_quat_xyzw(angle)))
        send("world/reference_pose", rr.Transform3D.columns(
            translation=np.hstack([col("x_r", "y_r"), flat]),
            quaternion=geometry.yaw_quat_xyzw(a[:, _I["theta_r"]])))
        for key, (fields, _, _) in SERIES.items():
            values = col(*fields)
            send(f"plots/{key}", rr.Scalars.columns(scalars=values.ravel())
                 .partition([len(fields)] * n))


def _shades(rgb: tuple[int, int, int], n: int) -> list[tuple[int, int, int]]:
    """``n`` shades of one run's colour (several runs overlaid: colour = run, shade = series)."""
    out = []
    for j in range(n):
        f = 1.0 - 0.5 * j / max(1, n - 1)
        out.append((round(rgb[0] * f), round(rgb[1] * f), round(rgb[2] * f)))
    return out


def _segments(last: NDArray[np.float64] | None, pts: NDArray[np.float64]
              ) -> NDArray[np.float32]:
    """(n, 2, 3) line segments from each point's predecessor (the first from ``last``);
    float32, as rerun stores positions."""
    prev = np.vstack([pts[:1] if last is None else last[None, :], pts[:-1]])
    return np.stack([prev, pts], axis=1).astype(np.float32)


def metrics_markdown(summary: dict[str, Any]) -> str:
    """A run's summary (``RunResult.summary()``) as a markdown table."""
    m = summary.get("metrics", {})
    c = summary.get("counts", {})
    head = (f"**{summary.get('scenario')}**: {summary.get('controller')} + "
            f"{summary.get('estimator')}, {summary.get('plant')} plant, "
            f"{summary.get('duration')} s, seed {summary.get('seed')}")
    if not summary.get("completed", True):
        head += f"  \nstopped: {summary.get('stop_reason')}"
    lines = [head, "", "| metric | value |", "|---|---|"]
    lines += [f"| {k} | {_fmt(v)} |" for k, v in m.items()]
    lines += [f"| {k} | {v} |" for k, v in c.items()]
    return "\n".join(lines)


def _fmt(v: Any) -> str:
    return f"{v:.6g}" if isinstance(v, float) else str(v)


def _scenario_markdown(sc: Scenario) -> str:
    return (f"**{sc.name}** ({sc.source}): {sc.description}\n\n"
            f"trajectory {sc.trajectory}, controller {sc.controller}, estimator "
            f"{sc.estimator}, plant {sc.plant}, {sc.duration:g} s, seed {sc.seed}")


__all__ = ["DISPLAY_RATE", "OutputPathError", "RerunRecorder", "RerunSession", "ServeError",
           "default_blueprint", "metrics_markdown"]
