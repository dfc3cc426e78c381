"""`granucond run`: advance a scene to its end, writing what users plot and open in ParaView.

Every output interval a row of probes.csv; every VTK interval the particles (id, potential, heat
source, temperature, velocity, radius), the particle and wall contact networks (pos, ids,
electricConductance, electricCurrent) and the meshes as .vtp files with .pvd series; a restart file
at the restart interval and at the end (the electrical state included). The rows and frames lie on
the grids k * output_interval and k * vtk_interval, and a row and a frame are written at the end
time. A scene without [simulation] is a static bed: one row, one frame and the restart file.

Ctrl-C (SIGINT) and SIGTERM (what SLURM and `docker stop` send) stop the run at the next
consistent point (whole DEM steps, the re-solve checks made): the row and the VTK frame of that
moment and the restart file are written, and `RunSummary.signal` says which signal it was.

A restart file (io/state_file.py) holds the Simulation's state and the writer's schedule: the
next row, frame and restart as indices of their grids and the rows and frames written on them.
A run continued from it into the same output folder truncates probes.csv to those rows (the row
of an interruption, off the grid, and anything later go), keeps the .pvd series up to those
frames and continues them (the frame numbers go on), so that the folder ends as the one of an
uninterrupted run, bit for bit; continued into another folder, it starts fresh files there.

Restart files are written atomically: to a temporary file in the same folder, flushed and
fsynced, then renamed over the last one; a failed write (a full disk) leaves the last good restart
file as it was, removes the temporary file and stops the run with one line (GranuCondError).
"""

from __future__ import annotations

import csv
import math
import os
import re
import signal
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from granucond_fmu.errors import GranuCondError, SimulationError
from granucond_fmu.io import vtk

RESTART_NAME = "restart.granucond"
SERIES = ("particles", "particle_contacts", "wall_contacts", "meshes")
_FRAME = re.compile(r"_(\d+)\.vtp$")


@dataclass
class RunSummary:
    """What a run did: end time [s], rows and VTK frames written, solves, wall seconds, files;
    signal: the signal number that interrupted it (SIGINT, SIGTERM), None when it ran to its
    end."""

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


class Writer:
    """The output folder of a run: probes.csv, VTK series, restart file.

    resume: the Schedule of the restart file the run continues from, when it continues in this
    same folder: probes.csv is cut to its rows and the series to its frames."""

    def __init__(self, outdir, sim, *, vtk_on=True, resume: Schedule | None = None):
        self.out = Path(outdir)
        try:
            self.out.mkdir(parents=True, exist_ok=True)
            if vtk_on:
                (self.out / "vtk").mkdir(exist_ok=True)
        except OSError as e:
            raise GranuCondError(f"--out {self.out}: cannot create the output folder: "
                                 f"{e.strerror or e}") from None
        self.sim = sim
        self.vtk_on = vtk_on
        self.probes_path = self.out / "probes.csv"
        self._fh = None
        self._columns = None
        self.rows = 0
        self.frames = 0
        self.rows_data = []
        self.series = {}
        if resume is not None:
            self._continue_probes(resume.rows)
            self.frames = resume.frames
        if vtk_on:
            self.series = {name: vtk.PVDSeries(self.out / f"{name}.pvd") for name in SERIES}
            if resume is not None:
                for name, s in self.series.items():
                    self._continue_series(name, s, resume.frames)

    # --- continuing a folder --------------------------------------------------------------------
    def _continue_probes(self, rows: int):
        """Cut probes.csv to its header and first `rows` rows and append to it from there."""
        if not self.probes_path.is_file():
            return
        with open(self.probes_path, encoding="utf-8", newline="") as fh:
            lines = fh.readlines()
        if not lines:
            return
        keep = lines[: rows + 1]
        if len(keep) != len(lines):
            _atomic_write(self.probes_path, "".join(keep).encode("utf-8"))
        self._columns = next(csv.reader([lines[0]]))
        self._fh = open(self.probes_path, "a", newline="", encoding="utf-8")
        self._w = csv.writer(self._fh)

    def _continue_series(self, name, series, frames: int):
        """Keep the series' frames numbered below `frames` (drop later ones and their files)."""
        series.read()
        kept = []
        for t, part, rel in series.entries:
            m = _FRAME.search(rel)
            if m is not None and int(m.group(1)) < frames:
                kept.append((t, part, rel))
            else:
                (self.out / rel).unlink(missing_ok=True)
        if kept != series.entries:
            series.entries = kept
            series.write()
        # frames written after the restart (an interruption's) that the series no longer lists
        for p in (self.out / "vtk").glob(f"{name}_*.vtp"):
            m = _FRAME.search(p.name)
            if m is not None and int(m.group(1)) >= frames:
                p.unlink(missing_ok=True)

    # --- writing ---------------------------------------------------------------------------------
    def row(self, values: dict) -> None:
        try:
            if self._fh is None:
                self._fh = open(self.probes_path, "w", newline="", encoding="utf-8")
                self._columns = list(values)
                self._w = csv.writer(self._fh)
                self._w.writerow(self._columns)
            self._w.writerow([_fmt(values.get(c, math.nan)) for c in self._columns])
            self._fh.flush()
        except OSError as e:
            raise GranuCondError(f"{self.probes_path}: cannot write the probes row at t = "
                                 f"{self.sim.time!r} s: {e.strerror or e} (the rows before it "
                                 "are kept)") from None
        self.rows += 1
        self.rows_data.append(values)

    def frame(self) -> None:
        """One VTK frame of the current state, numbered self.frames."""
        if not self.vtk_on:
            return
        try:
            self._frame()
        except OSError as e:
            raise GranuCondError(f"{self.out}: cannot write the VTK frame {self.frames} at t = "
                                 f"{self.sim.time!r} s: {e.strerror or e}") from None
        self.frames += 1

    def _frame(self) -> None:
        sim = self.sim
        k = self.frames
        t = sim.time
        scene = sim.scene
        x = sim.dem.positions() if sim.dem is not None else np.asarray(scene.particles.x)
        n = len(x)
        cid = scene.conductivity.id
        res = sim.result
        pdata = {"id": np.arange(n, dtype=np.int64), "radius": np.asarray(scene.particles.radius)}
        pdata[f"{cid}_potential"] = (res.particle_potential if res is not None
                                     else np.full(n, np.nan))
        if scene.conductivity.enable_electric_heating:
            pdata["electricHeating"] = (res.particle_heat if res is not None and
                                        res.particle_heat is not None else np.zeros(n))
        T = sim.temperatures()
        if T is not None:
            pdata["temperature"] = T
        pdata["velocity"] = (sim.dem.velocities() if sim.dem is not None else np.zeros((n, 3)))
        name = f"vtk/particles_{k:05d}.vtp"
        vtk.write_particles(self.out / name, x, pdata)
        self.series["particles"].add(t, self.out / name)
        if res is not None:
            net, st = res.network, res.state
            xs = net.x if net.x is not None else x
            name = f"vtk/particle_contacts_{k:05d}.vtp"
            vtk.write_contact_network(
                self.out / name, xs[net.pi], xs[net.pj],
                {"ids": np.stack([net.pi, net.pj], axis=1).astype(np.int64),
                 "electricConductance": net.G, "electricCurrent": np.abs(st.current)})
            self.series["particle_contacts"].add(t, self.out / name)
            name = f"vtk/wall_contacts_{k:05d}.vtp"
            vtk.write_contact_network(
                self.out / name, xs[net.wp], net.wpos,
                {"ids": np.stack([net.wp, net.wm], axis=1).astype(np.int64),
                 "electricConductance": net.wG, "electricCurrent": np.abs(st.wall_current)})
            self.series["wall_contacts"].add(t, self.out / name)
        meshes = (sim.dem.trimeshes() if sim.dem is not None else None)
        tris = [m.triangles for m in meshes] if meshes is not None else [
            np.asarray(m.triangles) for m in scene.meshes]
        mesh_id = np.concatenate([np.full(len(tr), k2, np.int64) for k2, tr in enumerate(tris)])
        name = f"vtk/meshes_{k:05d}.vtp"
        vtk.write_mesh(self.out / name, np.concatenate(tris), {"mesh": mesh_id})
        self.series["meshes"].add(t, self.out / name)

    def restart(self, schedule: Schedule) -> Path:
        """Write the restart file (state + schedule) atomically; GranuCondError on failure, the
        last good restart file left as it was."""
        path = self.out / RESTART_NAME
        blob = self.sim.get_state(extra={"run": schedule.plain()})
        try:
            _atomic_write(path, blob)
        except OSError as e:
            raise GranuCondError(f"{path}: cannot write the restart file at t = "
                                 f"{self.sim.time!r} s: {e.strerror or e}; the last good restart "
                                 "file is kept") from None
        return path

    def close(self):
        if self._fh is not None:
            try:
                self._fh.close()
            except OSError:
                pass
            self._fh = None


def _atomic_write(path: Path, payload: bytes) -> None:
    """payload into path through a temporary file of the same folder: written, flushed, fsynced
    and renamed over path, so that path holds the old or the new content, never a part; on an
    OSError the temporary file is removed and the error raised."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        with open(tmp, "wb") as fh:
            fh.write(payload)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            tmp.unlink(missing_ok=True)
        except OSError:
            pass
        raise


def _fmt(v):
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    return repr(float(v))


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


def run(sim, outdir, *, progress=None, log=print, resume: dict | None = None) -> RunSummary:
    """Advance `sim` to its scene's end time, writing outputs into outdir (see module docstring).
    resume: the extra values of the restart file sim was restored from (`resume()`), which hold
    the schedule of the run it continues."""
    end = sim.end_time
    eps = 1e-12 * max(1.0, end)
    out = Path(outdir)
    fresh = schedule_of(sim)
    sched = fresh
    same_folder = False
    if resume is not None:
        sched = Schedule.from_plain((resume or {}).get("run"), str(resume.get("source",
                                                                          "restart file")))
        sched.regrid(fresh.dt_out, fresh.dt_vtk, fresh.dt_restart, sim.time, eps)
        # the folder the restart file was written for, or the one it lies in (a moved folder)
        here = out.resolve()
        same_folder = ((sched.out is not None and Path(sched.out) == here)
                       or ("source" in resume and Path(resume["source"]).resolve().parent == here))
    s = sim.scene.simulation or {}
    writer = Writer(out, sim, vtk_on=s.get("vtk", True), resume=sched if same_folder else None)
    sched.out = str(out.resolve())
    if resume is not None and not same_folder:
        # another folder: fresh files, the frames numbered on the grid as they would be
        sched.rows, sched.frames = 0, sched.next_vtk
        writer.frames = sched.next_vtk
    t0 = time.perf_counter()
    sim.initialize()
    first = sim.probe_values()
    grids = [d for d in (sched.dt_out, sched.dt_vtk, sched.dt_restart) if d]
    # the run ends on a grid point within eps of the end time when there is one: a longer run
    # passes the same point, at the same time to the last bit
    near = [grid_time(k, d) for d in grids for k in (int(round(end / d)),)
            if abs(grid_time(k, d) - end) <= eps]
    end_at = min(near) if near else end

    def due(k, dt):
        t = grid_time(k, dt)
        return t <= end_at + eps and sim.time >= t - eps

    def on_step(_sim):
        if progress is not None:
            res = _sim.result
            progress.update(_sim.time, resistance=(res.electric_resistance if res else None),
                            solves=_sim.solves)

    files = [writer.probes_path, writer.out / RESTART_NAME]
    if writer.vtk_on:
        files += [writer.out / f"{n}.pvd" for n in writer.series]
    row_at = frame_at = None  # the time of the last row and frame written
    failed = None  # a SimulationError that stopped the run (raised after the end is written)
    if same_folder:  # a continued run that stands on its last grid row or frame already
        if sched.next_out and \
                abs(grid_time(sched.next_out - 1, sched.dt_out) - sim.time) <= eps:
            row_at = sim.time
        if sched.next_vtk and \
                abs(grid_time(sched.next_vtk - 1, sched.dt_vtk) - sim.time) <= eps:
            frame_at = sim.time
    stopped = False
    caught = _Signals()
    try:
        with caught:
            while True:
                if due(sched.next_out, sched.dt_out):
                    writer.row(sim.probe_values())
                    row_at = sim.time
                    sched.next_out += 1
                    sched.rows += 1
                if due(sched.next_vtk, sched.dt_vtk):
                    writer.frame()
                    frame_at = sim.time
                    sched.next_vtk += 1
                    sched.frames += 1
                if sched.dt_restart and due(sched.next_restart, sched.dt_restart):
                    sched.next_restart += 1
                    writer.restart(sched)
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
                    # the run cannot go on (a thermal runaway): the row, the VTK frame and the
                    # restart file of the moment it stopped are written below, as at an end
                    failed = e
                    break
            stopped = caught()
            if stopped:
                log(f"granucond: interrupted at t = {sim.time:.6g} s "
                    f"({signal.Signals(caught.caught).name}): writing the row, the VTK frame and "
                    f"the restart file of this moment; continue with --restart "
                    f"{writer.out / RESTART_NAME}")
            # the end (off every grid) or the interruption: its row and frame are off the
            # grids, not counted in the schedule (a continued run drops them and goes on)
            if row_at != sim.time:
                writer.row(sim.probe_values())
            if frame_at != sim.time:
                writer.frame()
            writer.restart(sched)
            if failed is not None:
                raise failed
    finally:
        writer.close()
    return RunSummary(time=sim.time, rows=writer.rows, frames=writer.frames, solves=sim.solves,
                      seconds=time.perf_counter() - t0, interrupted=stopped, files=files,
                      first=first, last=sim.probe_values(), rows_data=writer.rows_data,
                      signal=caught.caught if stopped else None)


def resume(sim, path) -> dict:
    """Continue `sim` from a restart file written by `run` (the same scene): restores the state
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
    extra["source"] = str(p)
    return extra
