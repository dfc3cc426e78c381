"""The restart file of `granucond run` (an observer of the run loop, simulation.run_loop): the
state file (io/state_file.py) the loop hands it at the restart interval and at the end, written as
out/restart.granucond.

Written atomically: to a temporary file in the same folder, flushed and fsynced, then renamed
over the last one; a failed write (a full disk) leaves the last good restart file as it was,
removes the temporary file and stops the run with one line (GranuCondError).
"""

from __future__ import annotations

from pathlib import Path

from granucond_fmu.errors import GranuCondError
from granucond_fmu.io.files import atomic_write, make_folder

NAME = "restart.granucond"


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
