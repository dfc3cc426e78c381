"""The restart file of `granucond run` (an observer of the run loop, simulation.run_loop): the
state file (io/state_file.py) the loop hands it at the restart interval and at the end, written as
out/restart.granucond.

Written atomically: to a temporary file in the same folder, flushed and fsynced, then renamed
over the last one; a failed write (a full disk) leaves the last good restart file as it was,
removes the temporary file and stops the run with one line (GranuCondError).

`check_schedule` checks the run schedule a restart file carries against the time it was saved at,
before a run continues from it: every interval finite and > 0, every count an integer >= 0, the
next row, frame and checkpoint on their grids within one interval after the time (the run loop
writes each grid point it reaches before the checkpoint), the time within the run's duration.
"""

from __future__ import annotations

import math
from pathlib import Path

from granucond_fmu.errors import GranuCondError
from granucond_fmu.io.files import atomic_write, make_folder
from granucond_fmu.io.state_file import refuse

NAME = "restart.granucond"
# the run loop's time resolution (run_loop.run: eps = 1e-12 max(1 s, end)): a grid point within it
# of the time is due; the grid's own rounding (run_loop.grid_time: 15 significant digits, at most
# 5e-15 relative) lies well within it
RESOLUTION = 1e-12
# (interval, next index, count) of the schedule's grids: rows, frames, checkpoints
_GRIDS = (("dt_out", "next_out", "rows"), ("dt_vtk", "next_vtk", "frames"),
          ("dt_restart", "next_restart", None))


def check_schedule(run, t: float, end: float, source: str) -> None:
    """Refuse (StateError "<source>: extra.run.<key> = <value>: <why>") the run schedule `run`
    (plain values of run_loop.Schedule) of a restart file saved at time t [s], continued by a
    run of end time `end` [s]: an interval that is not finite and > 0 (dt_restart may be None:
    no restart grid), a next index or count that is not an integer >= 0, more rows or frames
    than grid points passed, a next grid point k dt not in (t, t + dt] (to the resolution), a
    time beyond the end; an output folder (out) that is not a path (None: unknown)."""
    if not isinstance(run, dict):
        return  # (no schedule: resume refuses the file as not a restart file)
    eps = RESOLUTION * max(1.0, end, t)
    if t > end + eps:
        raise refuse(source, "sim.time", t, f"after the end of the run, duration = {end!r} s "
                     "(a continued run goes on from its time: raise [simulation] duration)")
    folder = run.get("out")
    if folder is not None and not (isinstance(folder, str) and folder and "\0" not in folder):
        raise refuse(source, "extra.run.out", folder, "not the path of an output folder")
    for dt_key, next_key, count_key in _GRIDS:
        dt, k = run.get(dt_key), run.get(next_key)
        for key, x in ((next_key, k), (count_key, run.get(count_key))):
            if key is not None and (isinstance(x, bool) or not isinstance(x, int) or x < 0):
                raise refuse(source, f"extra.run.{key}", x, "not an integer >= 0")
        if dt is None and dt_key == "dt_restart":
            continue
        if (isinstance(dt, bool) or not isinstance(dt, (int, float)) or not math.isfinite(dt)
                or dt <= 0):
            raise refuse(source, f"extra.run.{dt_key}", dt, "not an interval [s] > 0")
        if count_key is not None and run[count_key] > k:
            raise refuse(source, f"extra.run.{count_key}", run[count_key],
                         f"more than the {k} points of its grid before {next_key}")
        at = k * dt if k < 2 ** 1000 else math.inf  # (a larger int overflows the product)
        if not t - eps < at <= t + dt + eps:
            raise refuse(source, f"extra.run.{next_key}", k,
                         f"its grid point {k} x {dt!r} s = {at!r} s is not within one interval "
                         f"after the time saved, t = {t!r} s")


class RestartFile:
    """out/restart.granucond, replaced whole at every checkpoint."""

    def __init__(self, out):
        self.out = Path(out)
        self.path = self.out / NAME
        self.files = [self.path]

    def on_start(self, t: float, rows: int, frames: int, continued: bool) -> None:
        make_folder(self.out)

    def on_row(self, t: float, row: dict) -> None:
        pass

    def on_frame(self, t: float, snapshot) -> None:
        pass

    def on_checkpoint(self, t: float, blob: bytes) -> None:
        """Write the state `blob` of time t [s]; GranuCondError naming the file and t when it
        cannot be written, the last good restart file left as it was."""
        try:
            atomic_write(self.path, blob)
        except OSError as e:
            raise GranuCondError(f"{self.path}: cannot write the restart file at t = {t!r} s: "
                                 f"{e.strerror or e}; the last good restart file is kept") from None

    def close(self) -> None:
        pass
