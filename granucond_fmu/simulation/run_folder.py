"""The output folder of `granucond run`: the run loop (run_loop.run) with the writers of
probes.csv (io.probes_csv), the VTK series (io.vtk_series, unless [simulation] vtk = false) and
the restart file (io.restart_file) as its observers. What `granucond run` and `--restart` do,
for the CLI, the tests and the examples alike."""

from __future__ import annotations

from pathlib import Path

from granucond_fmu.io.probes_csv import ProbesCSV
from granucond_fmu.io.restart_file import NAME as RESTART_NAME
from granucond_fmu.io.restart_file import RestartFile
from granucond_fmu.io.vtk_series import VTKSeries
from granucond_fmu.scene.schema import SIMULATION
from granucond_fmu.simulation import run_loop


def folder_observers(sim, outdir) -> list:
    """The writers of a run's output folder: probes.csv, the restart file and (with
    [simulation] vtk, the default) the VTK series, in that order (RunSummary.files' order)."""
    observers = [ProbesCSV(outdir), RestartFile(outdir)]
    if (sim.scene.simulation or {}).get("vtk", SIMULATION["vtk"].default):
        observers.append(VTKSeries(outdir))
    return observers


def run_folder(sim, outdir, *, progress=None, log=print,
               resume: dict | None = None) -> run_loop.RunSummary:
    """Advance `sim` to its end writing probes.csv, the VTK series and restart.granucond into
    `outdir` (run_loop.run; resume: what run_loop.resume returned for the restart file sim was
    restored from). RunSummary.files: probes.csv first, the restart file, the .pvd series."""
    out = Path(outdir)
    note = ("writing the row, the VTK frame and the restart file of this moment; continue with "
            f"--restart {out / RESTART_NAME}")
    return run_loop.run(sim, out, folder_observers(sim, out), progress=progress, log=log,
                        resume=resume, stop_note=note)
