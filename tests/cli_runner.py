"""``twmr-mj`` run inside the test process, returned as a child's ``CompletedProcess``.

A child ``python -m twmr_mj.cli`` costs 0.5-1 s of CPU before it does anything (the
interpreter, numpy, MuJoCo, rerun or matplotlib imported again); the tests of what a command
prints, writes and exits with made about 110 of them (measured 2026-12-22: 38 s of CPU in
test_recorders.py and test_cli_scenario.py). Here the command is ``cli.main(args)`` in the
working folder ``cwd`` with the environment ``env``, and its output is captured at the file
descriptors: what Python prints and what a library writes to fd 1 / 2 from C or Rust, as
a child's pipes would have it. ``returncode`` is what ``sys.exit(main())`` would exit with
(argparse's ``SystemExit`` included); an exception that escapes ``main`` is a child's
traceback: it fails the test where it is raised.

What needs a process of its own stays a child (``subprocess``): signals (Ctrl-C, SIGKILL),
a file size limit or a full disk (SIGXFSZ; the CLI's ``os._exit`` when rerun's sink is
stuck), a fresh interpreter's imports and exit (atexit, threads left running), another
``sys.path`` (plug-ins).
"""

from __future__ import annotations

import contextlib
import io
import os
import subprocess
import sys
import tempfile
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path


@contextlib.contextmanager
def _environment(env: Mapping[str, str] | None) -> Iterator[None]:
    if env is None:
        yield
        return
    saved = dict(os.environ)
    os.environ.clear()
    os.environ.update(env)
    try:
        yield
    finally:
        os.environ.clear()
        os.environ.update(saved)


@contextlib.contextmanager
def _captured_fds() -> Iterator[tuple[io.BufferedRandom, io.BufferedRandom]]:
    """fd 1 and 2 (and sys.stdout / sys.stderr on them) into two temporary files."""
    out = tempfile.TemporaryFile()
    err = tempfile.TemporaryFile()
    sys.stdout.flush()
    sys.stderr.flush()
    saved_fds = os.dup(1), os.dup(2)
    saved_std = sys.stdout, sys.stderr
    os.dup2(out.fileno(), 1)
    os.dup2(err.fileno(), 2)
    sys.stdout = open(1, "w", encoding="utf-8", closefd=False)
    sys.stderr = open(2, "w", encoding="utf-8", closefd=False)
    try:
        yield out, err
    finally:
        sys.stdout.close()  # flushes (closefd=False: the descriptor stays)
        sys.stderr.close()
        sys.stdout, sys.stderr = saved_std
        os.dup2(saved_fds[0], 1)
        os.dup2(saved_fds[1], 2)
        os.close(saved_fds[0])
        os.close(saved_fds[1])


def run_cli(args: Sequence[str], *, cwd: Path | str,
            env: Mapping[str, str] | None = None) -> subprocess.CompletedProcess[str]:
    """``twmr-mj *args`` in ``cwd`` (environment ``env``, default this one), in-process."""
    from twmr_mj import cli

    argv = [str(a) for a in args]
    with _environment(env), contextlib.chdir(cwd), _captured_fds() as (out, err):
        try:
            code = cli.main(argv)
        except SystemExit as exc:  # argparse: usage errors and --help
            code = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
            if isinstance(exc.code, str):
                print(exc.code, file=sys.stderr)
    texts = []
    for f in (out, err):
        f.seek(0)
        texts.append(f.read().decode("utf-8", errors="replace"))
        f.close()
    return subprocess.CompletedProcess(["twmr-mj", *argv], code, texts[0], texts[1])
