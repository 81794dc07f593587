"""Recording chosen runs of a batch (tune, sweep, study) by index: ``--record-runs 0,5,10-12``.

A batch never records by default: a sweep of 500 runs at 1 kHz would write 7 GB. The batch
engine (``twmr_mj.lockstep``) steps many runs at once and has no recorder hook, and a pool
worker may run on another machine; so a chosen run is run again here, after the batch, on the
scalar loop (``loop.run``) with the same scenario (gains, seed and drawn plant in it) and plant
parameters, with an ``McapRecorder``. The scalar loop and the batch engine give the same
numbers bit for bit (``tests/test_lockstep_*.py``, ``tests/test_engines.py``), so the recording
is the run the batch counted: its metrics (the file's ``twmr_mj.result``) equal the batch's.

Files: ``DIR/STEM_run<index>.mcap``, every path checked before the batch starts.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from twmr_mj.recorders.paths import OutputPathError, check_output

if TYPE_CHECKING:
    from twmr_mj.loop import RunResult
    from twmr_mj.tuning.batch import RunTask

FLAG = "--record-runs"
_ITEM = re.compile(r"^(\d+)(?:-(\d+))?$")


class RecordRunsError(ValueError):
    """A bad ``--record-runs`` list or folder: one line naming the flag and the expectation."""


def parse_indices(text: str, n: int, flag: str = FLAG) -> list[int]:
    """``"0,5,10-12"`` -> [0, 5, 10, 11, 12] (sorted, no repeats), each < ``n``.

    Raises:
        RecordRunsError: not a comma-separated list of indices and ranges, a range that runs
            backwards, or an index >= n (the batch's number of runs).
    """
    out: set[int] = set()
    for item in (s.strip() for s in text.split(",")):
        m = _ITEM.match(item)
        if not m:
            raise RecordRunsError(f"{flag} {text}: expected run indices like 0,5,10-12 "
                                  f"(integers >= 0), got {item!r}")
        lo, hi = int(m.group(1)), int(m.group(2) or m.group(1))
        if hi < lo:
            raise RecordRunsError(f"{flag} {text}: range {item} runs backwards")
        if hi >= n:
            raise RecordRunsError(f"{flag} {text}: run {hi} does not exist (this batch has "
                                  f"{n} runs, 0..{n - 1})")
        out.update(range(lo, hi + 1))
    return sorted(out)


@dataclass(frozen=True)
class Recorded:
    """One recorded run: its index in the batch, the file, and the re-run's result."""

    index: int
    path: Path
    result: RunResult


class RunRecorder:
    """The chosen runs of a batch and where they go (checked at construction).

    Args:
        text: the ``--record-runs`` list.
        n: the batch's number of runs.
        folder: where the files go (must exist).
        stem: file name stem (``sweep_spiral`` gives ``sweep_spiral_run5.mcap``).
        force: replace existing files.

    Raises:
        RecordRunsError: a bad list or an output path that cannot be written.
    """

    def __init__(self, text: str, n: int, folder: str | Path, stem: str, *,
                 force: bool = False) -> None:
        self.indices = parse_indices(text, n)
        folder = Path(folder)
        if not folder.is_dir():
            raise RecordRunsError(f"--record-dir {folder}: expected an existing folder")
        try:
            self.paths = {i: check_output(folder / f"{stem}_run{i}.mcap", force=force,
                                          flag=FLAG, suffixes=(".mcap",))
                          for i in self.indices}
        except OutputPathError as exc:
            raise RecordRunsError(str(exc)) from None

    def record(self, tasks: Sequence[RunTask]) -> list[Recorded]:
        """Run each chosen task again on the scalar loop, recording it to its file."""
        from twmr_mj import loop
        from twmr_mj.recorders.mcap_sink import McapRecorder
        from twmr_mj.scenario import from_dict

        out = []
        for i in self.indices:
            task = tasks[i]
            sc = from_dict(task.scenario, f"<run {i} {task.tag!r}>")
            rec = McapRecorder(self.paths[i], force=True)  # checked (force or absent) above
            result = loop.run(sc, plant_params=task.plant_params, recorders=[rec],
                              raise_on_stop=False)
            out.append(Recorded(i, self.paths[i], result))
        return out
