"""The VTK frames of `granucond run` (an observer of the run loop, simulation.run_loop): every
frame is four .vtp files in vtk/, numbered k = 00000, 00001, ... and listed with their time in a
.pvd series each (what ParaView opens):

    particles_k.vtp          the spheres as vertices: id, radius [m], <id>_potential [V],
                             electricHeating [W] (with electric heating), temperature [K] (with
                             heat transfer), velocity [m/s]
    particle_contacts_k.vtp  one line per sphere-sphere contact: ids, electricConductance [S],
                             electricCurrent [A] (absolute, as the seed)   } from the first
    wall_contacts_k.vtp      one line per sphere-wall contact, to its point } solve on
    meshes_k.vtp             the triangles of every mesh where it is, cell data `mesh` (its index)

A run continued in the same folder keeps the frames numbered below the restart file's count in
the series (later ones, and their files, go) and numbers on from there; continued into another
folder it starts fresh series, numbered from the frame the grid is at.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from granucond_fmu.errors import GranuCondError
from granucond_fmu.io import vtk
from granucond_fmu.io.files import make_folder
from granucond_fmu.io.snapshot import ContactLines, Snapshot

SERIES = ("particles", "particle_contacts", "wall_contacts", "meshes")
FRAME = re.compile(r"_(\d+)\.vtp$")  # the frame number of a series file


class VTKSeries:
    """The four .pvd series of the output folder `out` and their .vtp frames in out/vtk."""

    def __init__(self, out):
        self.out = Path(out)
        self.series = {name: vtk.PVDSeries(self.out / f"{name}.pvd") for name in SERIES}
        self.files = [s.path for s in self.series.values()]
        self.frames = 0  # the number of the next frame

    def on_start(self, t: float, rows: int, frames: int, continued: bool) -> None:
        """Create out/vtk; number the frames from `frames`; a run `continued` in the folder
        keeps the frames below it."""
        make_folder(self.out)
        make_folder(self.out, self.out / "vtk")
        self.frames = frames
        if continued:
            for name, s in self.series.items():
                self._continue(name, s, frames)

    def _continue(self, name: str, series: vtk.PVDSeries, frames: int) -> None:
        """Keep the series' frames numbered below `frames` (drop later ones and their files)."""
        series.read()
        kept = []
        for t, part, rel in series.entries:
            m = FRAME.search(rel)
            if m is not None and int(m.group(1)) < frames:
                kept.append((t, part, rel))
            else:
                (self.out / rel).unlink(missing_ok=True)
        if kept != series.entries:
            series.entries = kept
            series.write()
        # frames written after the restart (an interruption's) that the series no longer lists
        for p in (self.out / "vtk").glob(f"{name}_*.vtp"):
            m = FRAME.search(p.name)
            if m is not None and int(m.group(1)) >= frames:
                p.unlink(missing_ok=True)

    def on_row(self, t: float, row: dict) -> None:
        pass

    def on_frame(self, t: float, snapshot: Snapshot) -> None:
        """Write frame number self.frames of `snapshot` at time t [s] and add it to the series;
        GranuCondError naming the folder, the frame and t when it cannot be written."""
        try:
            self._write(t, snapshot)
        except OSError as e:
            raise GranuCondError(f"{self.out}: cannot write the VTK frame {self.frames} at t = "
                                 f"{t!r} s: {e.strerror or e}") from None
        self.frames += 1

    def _write(self, t: float, s: Snapshot) -> None:
        k = self.frames
        n = s.n
        pdata = {"id": np.arange(n, dtype=np.int64), "radius": s.radius,
                 s.potential_name: s.potential}
        if s.heat is not None:
            pdata["electricHeating"] = s.heat
        if s.temperature is not None:
            pdata["temperature"] = s.temperature
        pdata["velocity"] = s.velocities
        name = f"vtk/particles_{k:05d}.vtp"
        vtk.write_particles(self.out / name, s.positions, pdata)
        self.series["particles"].add(t, self.out / name)
        for kind, lines in (("particle_contacts", s.particle_contacts),
                            ("wall_contacts", s.wall_contacts)):
            if lines is not None:
                self._write_lines(t, f"vtk/{kind}_{k:05d}.vtp", kind, lines)
        mesh_id = np.concatenate([np.full(len(tr), j, np.int64) for j, tr in enumerate(s.meshes)])
        name = f"vtk/meshes_{k:05d}.vtp"
        vtk.write_mesh(self.out / name, np.concatenate(s.meshes), {"mesh": mesh_id})
        self.series["meshes"].add(t, self.out / name)

    def _write_lines(self, t: float, name: str, kind: str, lines: ContactLines) -> None:
        vtk.write_contact_network(
            self.out / name, lines.a, lines.b,
            {"ids": lines.ids, "electricConductance": lines.conductance,
             "electricCurrent": np.abs(lines.current)})
        self.series[kind].add(t, self.out / name)

    def on_checkpoint(self, t: float, blob: bytes) -> None:
        pass

    def close(self) -> None:
        pass
