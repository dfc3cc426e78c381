"""`granucond run`: advance a scene to its end, writing what users plot and open in ParaView.

Every output interval a row of probes.csv; every VTK interval the particles (id, potential, heat
source, temperature, velocity, radius), the particle and wall contact networks (pos, ids,
electricConductance, electricCurrent) and the meshes as .vtp files with .pvd series; a restart file
at the restart interval and at the end (the electrical state included). Ctrl-C stops cleanly: the
last row, the VTK files and the restart file are written first.
"""

from __future__ import annotations

import csv
import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from granucond_fmu.io import vtk
from granucond_fmu.errors import GranuCondError

RESTART_NAME = "restart.granucond"


@dataclass
class RunSummary:
    """What a run did: end time [s], rows and VTK frames written, solves, wall seconds, files."""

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


class Writer:
    """The output folder of a run: probes.csv, VTK series, restart file."""

    def __init__(self, outdir, sim, *, vtk_on=True):
        self.out = Path(outdir)
        self.out.mkdir(parents=True, exist_ok=True)
        self.sim = sim
        self.vtk_on = vtk_on
        self.probes_path = self.out / "probes.csv"
        self._fh = None
        self._columns = None
        self.rows = 0
        self.frames = 0
        self.rows_data = []
        if vtk_on:
            (self.out / "vtk").mkdir(exist_ok=True)
            self.series = {name: vtk.PVDSeries(self.out / f"{name}.pvd")
                           for name in ("particles", "particle_contacts", "wall_contacts",
                                        "meshes")}

    def row(self, values: dict) -> None:
        if self._fh is None:
            append = self.probes_path.exists() and self.sim.time > 0 and self.sim.resumed
            self._fh = open(self.probes_path, "a" if append else "w", newline="",
                            encoding="utf-8")
            self._columns = list(values)
            self._w = csv.writer(self._fh)
            if not append:
                self._w.writerow(self._columns)
        self._w.writerow([_fmt(values.get(c, math.nan)) for c in self._columns])
        self._fh.flush()
        self.rows += 1
        self.rows_data.append(values)

    def frame(self) -> None:
        """One VTK frame of the current state."""
        if not self.vtk_on:
            return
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
        self.frames += 1

    def restart(self) -> Path:
        path = self.out / RESTART_NAME
        tmp = path.with_suffix(".tmp")
        tmp.write_bytes(self.sim.get_state())
        tmp.replace(path)
        return path

    def close(self):
        if self._fh is not None:
            self._fh.close()
            self._fh = None


def _fmt(v):
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    return repr(float(v))


def run(sim, outdir, *, progress=None, log=print) -> RunSummary:
    """Advance `sim` to its scene's end time, writing outputs into outdir (see module docstring)."""
    s = sim.scene.simulation or {}
    end = sim.end_time
    dt_out = s.get("output_interval") or (end / 100.0 if end > 0 else 1.0)
    dt_vtk = s.get("vtk_interval") or 10.0 * dt_out
    dt_restart = s.get("restart_interval")
    writer = Writer(outdir, sim, vtk_on=s.get("vtk", True))
    t0 = time.perf_counter()
    interrupted = False
    sim.initialize()
    first = sim.probe_values()
    next_out = sim.time
    next_vtk = sim.time
    next_restart = sim.time + dt_restart if dt_restart else math.inf
    eps = 1e-12 * max(1.0, end)

    def on_step(_sim):
        if progress is not None:
            res = _sim.result
            progress.update(_sim.time, resistance=(res.electric_resistance if res else None),
                            solves=_sim.solves)

    try:
        while True:
            if sim.time >= next_out - eps:
                writer.row(sim.probe_values())
                next_out += dt_out
            if sim.time >= next_vtk - eps:
                writer.frame()
                next_vtk += dt_vtk
            if sim.time >= next_restart - eps:
                writer.restart()
                next_restart += dt_restart
            if sim.time >= end - eps:
                break
            sim.advance(min(next_out, next_vtk, next_restart, end), on_step=on_step)
    except KeyboardInterrupt:
        interrupted = True
        log("granucond: interrupted at t = %.6g s: writing what was computed" % sim.time)
        writer.row(sim.probe_values())
        writer.frame()
    finally:
        path = writer.restart()
        writer.close()
    files = [writer.probes_path, path]
    if writer.vtk_on:
        files += [writer.out / f"{n}.pvd" for n in writer.series]
    return RunSummary(time=sim.time, rows=writer.rows, frames=writer.frames, solves=sim.solves,
                      seconds=time.perf_counter() - t0, interrupted=interrupted, files=files,
                      first=first, last=sim.probe_values(), rows_data=writer.rows_data)


def resume(sim, path) -> None:
    """Continue `sim` from a restart file written by `run` (the same scene)."""
    p = Path(path)
    if not p.is_file():
        raise GranuCondError(f"restart file not found: {p}")
    sim.set_state(p.read_bytes())  # sets sim.resumed: the run appends to its probes.csv
