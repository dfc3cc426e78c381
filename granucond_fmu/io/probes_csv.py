"""probes.csv of `granucond run`: one row per output moment (time [s], the electrodes' voltages [V]
and currents [A], the meshes' forces [N] and heights [m], the bed's resistance [Ohm], Joule power
[W], temperatures [K], solves), written as an observer of the run loop (simulation.run_loop).

The columns are those of the first row written; integers are written as integers, every other
value as the shortest text that reads back as the same float (repr), so a value survives a round
trip to the last bit. Each row is flushed as it is written: an interrupted or failed run leaves
the rows before. A run continued in the same folder cuts the file to the rows the restart file
counted (the row of an interruption, off the output grid, and anything later go) and appends to
it from there, so that the folder ends as the one of an uninterrupted run, byte for byte.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np

from granucond_fmu.errors import GranuCondError
from granucond_fmu.io.files import atomic_write, make_folder

NAME = "probes.csv"


class ProbesCSV:
    """The probes.csv of the output folder `out` (a run-loop observer; frames and checkpoints
    are not its business)."""

    def __init__(self, out):
        self.out = Path(out)
        self.path = self.out / NAME
        self.files = [self.path]
        self._fh = None
        self._w = None
        self._columns = None

    def on_start(self, t: float, rows: int, frames: int, continued: bool) -> None:
        """Create the folder; a run `continued` in it keeps the header and the first `rows`
        rows and appends from there (a fresh run writes the file anew at its first row)."""
        make_folder(self.out)
        if continued:
            self._continue(rows)

    def _continue(self, rows: int) -> None:
        if not self.path.is_file():
            return
        with open(self.path, encoding="utf-8", newline="") as fh:
            lines = fh.readlines()
        if not lines:
            return
        keep = lines[: rows + 1]
        if len(keep) != len(lines):
            atomic_write(self.path, "".join(keep).encode("utf-8"))
        self._columns = next(csv.reader([lines[0]]))
        self._fh = open(self.path, "a", newline="", encoding="utf-8")
        self._w = csv.writer(self._fh)

    def on_row(self, t: float, row: dict) -> None:
        """Append `row` (the first one fixes the columns; a missing column is written NaN);
        GranuCondError naming the file and time t [s] when it cannot be written."""
        try:
            if self._fh is None:
                self._fh = open(self.path, "w", newline="", encoding="utf-8")
                self._columns = list(row)
                self._w = csv.writer(self._fh)
                self._w.writerow(self._columns)
            self._w.writerow([format_value(row.get(c, math.nan)) for c in self._columns])
            self._fh.flush()
        except OSError as e:
            raise GranuCondError(f"{self.path}: cannot write the probes row at t = {t!r} s: "
                                 f"{e.strerror or e} (the rows before it are kept)") from None

    def on_frame(self, t: float, snapshot) -> None:
        pass

    def on_checkpoint(self, t: float, blob: bytes) -> None:
        pass

    def close(self) -> None:
        if self._fh is not None:
            try:
                self._fh.close()
            except OSError:
                pass
            self._fh = None


def format_value(v) -> str:
    """The text of one probes.csv value: an integer as such, anything else as repr(float)."""
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    return repr(float(v))
