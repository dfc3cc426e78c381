"""The run loop of `granucond run`: advance a Simulation to its scene's end and tell the run's
observers WHEN to write; the observers (io.probes_csv, io.vtk_series, io.restart_file, or any
object with the `Observer` methods) decide HOW. The loop knows no file format.

When: a row (`Simulation.probe_values()`) every output interval, a frame (`Simulation.snapshot()`)
every VTK interval, a checkpoint (`Simulation.get_state()` with the schedule) every restart
interval and at the end. Rows and frames lie on the grids k * output_interval and
k * vtk_interval (`grid_time`), and a row and a frame are given at the end time. A scene without
[simulation] is a static bed: one row, one frame and the checkpoint.

Ctrl-C (SIGINT) and SIGTERM (what SLURM and `docker stop` send) stop the run at the next
consistent point (whole DEM steps, the re-solve checks made): the row, the frame and the
checkpoint of that moment are given, and `RunSummary.signal` says which signal it was. A run the
Simulation cannot go on with (SimulationError: a thermal runaway) gets the row, the frame and the
checkpoint of the moment it stopped, then the error is raised.

A checkpoint carries the Simulation's state and the `Schedule`: the next row, frame and
checkpoint as indices of their grids, the rows and frames given on them and the folder of the
run. `resume()` restores a Simulation from a restart file; `run(..., resume=)` continues its
schedule: in the same folder the observers are told to continue their files (cut to the rows
and frames the schedule counted), so that the folder ends as the one of an uninterrupted run,
bit for bit; in another folder they start fresh, the frames numbered on the grid.
"""

from __future__ import annotations

import math
import signal
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Protocol

from granucond_fmu.errors import GranuCondError, SimulationError
from granucond_fmu.io.restart_file import check_schedule


class Observer(Protocol):
    """What the run loop calls, in this order: on_start once (before the Simulation is
    initialized), then on_row, on_frame and on_checkpoint at their moments (t: the Simulation's
    time [s]), close once at the end (also after an error). files: the paths it writes
    (RunSummary.files lists those of every observer, in observer order)."""

    files: list

    def on_start(self, t: float, rows: int, frames: int, continued: bool) -> None:
        """rows, frames: the rows and frames the schedule counts so far (the next frame's
        number); continued: the run continues the files of its own folder (cut them to
        rows and frames), else fresh files."""

    def on_row(self, t: float, row: dict) -> None:
        """row: the probes row (name -> number, `time` first)."""

    def on_frame(self, t: float, snapshot) -> None:
        """snapshot: io.snapshot.Snapshot, the bed now."""

    def on_checkpoint(self, t: float, blob: bytes) -> None:
        """blob: the state file (io/state_file.py) to continue from, the schedule in its extra
        values under "run"."""

    def close(self) -> None:
        ...


@dataclass
class RunSummary:
    """What a run did: end time [s], rows and frames given to the observers by this run, solves,
    wall seconds, the observers' files; first and last: the probes rows at the start and at
    the end (rows_data: every row given); signal: the signal number that interrupted it
    (SIGINT, SIGTERM), None when it ran to its end."""

    time: float
    rows: int
    frames: int
    solves: int
    seconds: float
    interrupted: bool
    files: list = field(default_factory=list)
    first: dict | None = None
    last: dict | None = None
    rows_data: list = field(default_factory=list)
    signal: int | None = None


@dataclass
class Schedule:
    """When the run writes: the next row, frame and restart as indices k of their grids
    (t = k * interval [s]); rows and frames: those written on the grids so far. A restart file
    carries it (plain values), so a continued run writes on the same grids."""

    dt_out: float
    dt_vtk: float
    dt_restart: float | None
    next_out: int = 0
    next_vtk: int = 0
    next_restart: int = 1
    rows: int = 0
    frames: int = 0
    out: str | None = None  # the output folder it belongs to (resolved path)

    def plain(self) -> dict:
        return {k: getattr(self, k) for k in ("dt_out", "dt_vtk", "dt_restart", "next_out",
                                               "next_vtk", "next_restart", "rows", "frames",
                                               "out")}

    @staticmethod
    def from_plain(d, source: str) -> "Schedule":
        """The schedule of a restart file's header; GranuCondError naming the file when it is
        not one."""
        try:
            s = Schedule(**{k: d[k] for k in ("dt_out", "dt_vtk", "dt_restart", "next_out",
                                               "next_vtk", "next_restart", "rows", "frames",
                                               "out")})
            for k in ("next_out", "next_vtk", "next_restart", "rows", "frames"):
                if not (isinstance(getattr(s, k), int) and getattr(s, k) >= 0):
                    raise ValueError(k)
            for k in ("dt_out", "dt_vtk"):
                if not (isinstance(getattr(s, k), float) and getattr(s, k) > 0):
                    raise ValueError(k)
        except (KeyError, TypeError, ValueError) as e:
            raise GranuCondError(f"{source}: the run schedule of the restart file is missing or "
                                 f"malformed ({e}): not a restart file of `granucond run`") from None
        return s

    def regrid(self, dt_out, dt_vtk, dt_restart, t, eps):
        """New intervals [s] (the scene's changed): the next indices after time t [s]."""
        def after(dt):
            return int(math.floor(t / dt + 1e-9)) + 1 if t > eps else 0

        if dt_out != self.dt_out:
            self.dt_out, self.next_out = dt_out, after(dt_out)
        if dt_vtk != self.dt_vtk:
            self.dt_vtk, self.next_vtk = dt_vtk, after(dt_vtk)
        if dt_restart != self.dt_restart:
            self.dt_restart = dt_restart
            self.next_restart = after(dt_restart) if dt_restart else 1


def grid_time(k: int, dt: float) -> float:
    """The k-th point of a grid of interval dt [s]: k dt rounded to 15 significant digits, so
    that probes.csv reads 0.018, not the product's 0.018000000000000002 (the rounding moves a
    point by at most one unit in the last place of a 15-digit time; every run, continued or
    not, uses this one function, so they stop at the same times to the last bit)."""
    return float(f"{k * dt:.15g}")


def schedule_of(sim) -> Schedule:
    """The writing schedule of a fresh run of sim's scene (intervals [s] from its [simulation]:
    output_interval, default duration/100; vtk_interval, default 10 output intervals;
    restart_interval, default none: at the end only)."""
    s = sim.scene.simulation or {}
    end = sim.end_time
    dt_out = float(s.get("output_interval") or (end / 100.0 if end > 0 else 1.0))
    dt_vtk = float(s.get("vtk_interval") or 10.0 * dt_out)
    dt_restart = s.get("restart_interval")
    return Schedule(dt_out, dt_vtk, float(dt_restart) if dt_restart else None)


def end_on_grid(sched: Schedule, end: float, eps: float) -> float:
    """The time [s] the run ends at: the grid point within eps of the end time [s] when there
    is one (a longer run passes the same point, at the same time to the last bit), else the end
    time itself."""
    grids = [d for d in (sched.dt_out, sched.dt_vtk, sched.dt_restart) if d]
    near = [grid_time(k, d) for d in grids for k in (int(round(end / d)),)
            if abs(grid_time(k, d) - end) <= eps]
    return min(near) if near else end


class _Signals:
    """SIGINT and SIGTERM set a flag while the run is on (restored afterwards); the run loop
    stops at the next consistent point when it is set. Outside the main thread (where handlers
    cannot be installed) nothing is installed and Ctrl-C stays a KeyboardInterrupt."""

    def __init__(self):
        self.caught: int | None = None
        self._old = {}

    def __enter__(self):
        if threading.current_thread() is threading.main_thread():
            for s in (signal.SIGINT, signal.SIGTERM):
                self._old[s] = signal.signal(s, self._handle)
        return self

    def _handle(self, signum, frame):
        self.caught = signum

    def __call__(self) -> bool:
        return self.caught is not None

    def __exit__(self, *exc):
        for s, h in self._old.items():
            signal.signal(s, h)
        return False


def _schedule_for(sim, out: Path, resume: dict | None, eps: float) -> tuple[Schedule, bool]:
    """The schedule of this run and whether it continues the files of its own folder `out`:
    a fresh run's, or the restart file's regridded to the scene's intervals (in another folder:
    no rows yet, the frames numbered on the grid)."""
    fresh = schedule_of(sim)
    if resume is None:
        sched, same_folder = fresh, False
    else:
        sched = Schedule.from_plain((resume or {}).get("run"), str(resume.get("source",
                                                                          "restart file")))
        sched.regrid(fresh.dt_out, fresh.dt_vtk, fresh.dt_restart, sim.time, eps)
        # the folder the restart file was written for, or the one it lies in (a moved folder)
        here = out.resolve()
        same_folder = ((sched.out is not None and Path(sched.out) == here)
                       or ("source" in resume and Path(resume["source"]).resolve().parent == here))
        if not same_folder:
            sched.rows, sched.frames = 0, sched.next_vtk
    return sched, same_folder


def _progress_hook(progress):
    """The on_step of Simulation.advance that shows the time, the bed's resistance [Ohm] and the
    solves on `progress` (None: nothing shown)."""

    def on_step(sim):
        if progress is not None:
            res = sim.result
            progress.update(sim.time, resistance=(res.electric_resistance if res else None),
                            solves=sim.solves)

    return on_step


def _standing_on(sched: Schedule, t: float, eps: float) -> tuple:
    """(row, frame): t [s] for the grid row and frame of a continued run that stands on its last
    one already (written before the restart), else None."""
    row = frame = None
    if sched.next_out and abs(grid_time(sched.next_out - 1, sched.dt_out) - t) <= eps:
        row = t
    if sched.next_vtk and abs(grid_time(sched.next_vtk - 1, sched.dt_vtk) - t) <= eps:
        frame = t
    return row, frame


def run(sim, out, observers, *, progress=None, log=print, resume: dict | None = None,
        stop_note: str = "writing the row, the frame and the checkpoint of this moment"
        ) -> RunSummary:
    """Advance `sim` to its scene's end time, calling `observers` (see Observer and the module
    docstring) at the moments of its schedule; out: the run's output folder (the schedule
    records it: a continued run in the same folder continues its files). progress: an object
    with update(t, resistance=, solves=) called after each chunk of steps. resume: the extra
    values of the restart file sim was restored from (`resume()`), which hold the schedule of
    the run it continues. stop_note: what the interruption's log line says is done next."""
    end = sim.end_time
    eps = 1e-12 * max(1.0, end)
    out = Path(out)
    sched, same_folder = _schedule_for(sim, out, resume, eps)
    for o in observers:
        o.on_start(sim.time, sched.rows, sched.frames, same_folder)
    sched.out = str(out.resolve())
    t0 = time.perf_counter()
    sim.initialize()
    first = sim.probe_values()
    end_at = end_on_grid(sched, end, eps)
    rows_data = []  # the rows given by this run
    frames = 0  # the frames given by this run

    def due(k, dt):
        t = grid_time(k, dt)
        return t <= end_at + eps and sim.time >= t - eps

    def row():
        values = sim.probe_values()
        for o in observers:
            o.on_row(sim.time, values)
        rows_data.append(values)

    def frame():
        nonlocal frames
        snap = sim.snapshot()
        for o in observers:
            o.on_frame(sim.time, snap)
        frames += 1

    def checkpoint():
        blob = sim.get_state(extra={"run": sched.plain()})
        for o in observers:
            o.on_checkpoint(sim.time, blob)

    on_step = _progress_hook(progress)
    # the time of the last row and frame given (a run continued in its folder may stand on them)
    row_at, frame_at = _standing_on(sched, sim.time, eps) if same_folder else (None, None)
    failed = None  # a SimulationError that stopped the run (raised after the end is written)
    stopped = False
    caught = _Signals()
    try:
        with caught:
            while True:
                if due(sched.next_out, sched.dt_out):
                    row()
                    row_at = sim.time
                    sched.next_out += 1
                    sched.rows += 1
                if due(sched.next_vtk, sched.dt_vtk):
                    frame()
                    frame_at = sim.time
                    sched.next_vtk += 1
                    sched.frames += 1
                if sched.dt_restart and due(sched.next_restart, sched.dt_restart):
                    sched.next_restart += 1
                    checkpoint()
                if sim.time >= end_at - eps or caught():
                    break
                target = min(grid_time(sched.next_out, sched.dt_out),
                             grid_time(sched.next_vtk, sched.dt_vtk),
                             grid_time(sched.next_restart, sched.dt_restart) if sched.dt_restart
                             else math.inf, end_at)
                try:
                    if not sim.advance(target, on_step=on_step, stop=caught):
                        break
                except SimulationError as e:
                    # the run cannot go on (a thermal runaway): the row, the frame and the
                    # checkpoint of the moment it stopped are given below, as at an end
                    failed = e
                    break
            stopped = caught()
            if stopped:
                log(f"granucond: interrupted at t = {sim.time:.6g} s "
                    f"({signal.Signals(caught.caught).name}): {stop_note}")
            # the end (off every grid) or the interruption: its row and frame are off the
            # grids, not counted in the schedule (a continued run drops them and goes on)
            if row_at != sim.time:
                row()
            if frame_at != sim.time:
                frame()
            checkpoint()
            if failed is not None:
                raise failed
    finally:
        for o in observers:
            o.close()
    return RunSummary(time=sim.time, rows=len(rows_data), frames=frames, solves=sim.solves,
                      seconds=time.perf_counter() - t0, interrupted=stopped,
                      files=[f for o in observers for f in o.files], first=first,
                      last=sim.probe_values(), rows_data=rows_data,
                      signal=caught.caught if stopped else None)


def resume(sim, path) -> dict:
    """Continue `sim` from a restart file written by a run (the same scene): restores the state
    and returns what `run(..., resume=)` takes. GranuCondError (one line naming the file) for a
    file that is missing, unreadable, of another scene or version, or corrupt."""
    p = Path(path)
    if not p.is_file():
        raise GranuCondError(f"restart file not found: {p}")
    try:
        blob = p.read_bytes()
    except OSError as e:
        raise GranuCondError(f"{p}: cannot read the restart file: {e.strerror or e}") from None
    extra = sim.set_state(blob, source=str(p))  # sets sim.resumed
    if "run" not in extra:
        raise GranuCondError(f"{p}: a GranuCond state without a run schedule (an FMU state?): "
                             "not a restart file of `granucond run`")
    check_schedule(extra["run"], sim.time, sim.end_time, str(p))
    extra["source"] = str(p)
    return extra
