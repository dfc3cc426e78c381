"""The bench bed: the LAMMPS anchor's settled bed (anchors/lammps/bed10k.data: 10,000 spheres,
d = 0.9-1.1 mm, periodic in x and y, on a floor at z = 0), replicated along x to any size, with the
anchor's contact law and step (in.settings: Hertz/material E = 1e8 Pa, nu = 0.3, Tsuji e = 0.5 with
LAMMPS's polynomial, Mindlin mu = 0.5, skin 0.1 mm, dt = t_R(d_min)/20). Both DEM benches stand on
it: the engine throughput (bench/dem.py) and the coupled bench (bench/dem_lammps.py).
"""

from __future__ import annotations

import os
import re
from pathlib import Path

import numpy as np

ANCHOR = Path(__file__).resolve().parents[3] / "shared" / "anchors" / "lammps"
E, NU, E_REST, MU, RHO, DMIN = 1.0e8, 0.3, 0.5, 0.5, 8900.0, 0.9e-3
SKIN = 1.0e-4


def anchor_dir() -> Path:
    for p in (Path(os.environ.get("GRANUCOND_ANCHORS", "")) / "lammps", ANCHOR,
              Path("/work/shared/anchors/lammps")):
        if (p / "bed10k.data").is_file():
            return p
    raise FileNotFoundError("bed10k.data of the LAMMPS anchor not found (set GRANUCOND_ANCHORS)")


def read_lammps_data(path):
    """(x (N, 3) [m], radius (N,) [m], density (N,), v (N, 3) [m/s], w (N, 3), box lo (3,), hi (3,))
    of a LAMMPS atom_style sphere data file, in id order."""
    text = Path(path).read_text().splitlines()
    lo, hi = np.zeros(3), np.zeros(3)
    for line in text[:30]:
        for a, ax in enumerate("xyz"):
            m = re.match(rf"\s*(\S+)\s+(\S+)\s+{ax}lo\s+{ax}hi", line)
            if m:
                lo[a], hi[a] = float(m.group(1)), float(m.group(2))
    i_atoms = next(k for k, s in enumerate(text) if s.startswith("Atoms"))
    n = int(next(s for s in text if s.strip().endswith("atoms")).split()[0])
    a = np.array([s.split()[:7] for s in text[i_atoms + 2:i_atoms + 2 + n]], float)
    order = np.argsort(a[:, 0])
    a = a[order]
    v = np.zeros((n, 6))
    iv = [k for k, s in enumerate(text) if s.startswith("Velocities")]
    if iv:
        b = np.array([s.split()[:7] for s in text[iv[0] + 2:iv[0] + 2 + n]], float)
        v = b[np.argsort(b[:, 0])][:, 1:]
    return a[:, 4:7].copy(), 0.5 * a[:, 2], a[:, 3], v[:, :3].copy(), v[:, 3:].copy(), lo, hi


def bed(rx: int):
    """The anchor bed replicated rx times along x: (x, r, v, w, lo, hi)."""
    x, r, _, v, w, lo, hi = read_lammps_data(anchor_dir() / "bed10k.data")
    L = hi[0] - lo[0]
    xs = np.concatenate([x + np.array([k * L, 0, 0]) for k in range(rx)])
    hi = hi.copy()
    hi[0] = lo[0] + rx * L
    rep = lambda a: np.concatenate([a] * rx)  # noqa: E731
    return xs, rep(r), rep(v), rep(w), lo, hi


def bench_scene(rx: int, resistivity: float | None = None):
    """(scene, DEMSettings, angular velocities (N, 3) [rad/s]) of the anchor bed replicated rx
    times, set up like the anchor's in.settings (module docstring). resistivity [Ohm m]: give the
    spheres one and make the floor an electrode, so that a network can be built (the coupled
    bench, bench/dem_lammps.py); None: the DEM alone."""
    from granucond_fmu.dem.engine import DEMSettings
    from granucond_fmu.dem.timestep import rayleigh_time
    from granucond_fmu.geometry.primitives import plate
    from granucond_fmu.scene import (ConductivitySettings, Material, MaterialInteraction, Mesh,
                                     Particles, Scene)

    x, r, v, w, lo, hi = bed(rx)
    electric = {} if resistivity is None else {"specificElectricalResistance": resistivity}
    mat = Material("bead", density=RHO, youngsModulus=E, poissonsRatio=NU, **electric)
    it = MaterialInteraction(("bead", "bead"), coefficientRestitution=E_REST,
                             coefficientFriction=MU,
                             **({} if resistivity is None else {"contactResistancePrefactor": 1.0}))
    c = 0.5 * (lo + hi)
    # the floor reaches past the periodic box so that ghost-side spheres meet it too
    floor = Mesh("floor", plate((c[0], c[1], 0.0), 2 * (hi[0] - lo[0]), 2 * (hi[1] - lo[1])),
                 "bead")
    scene = Scene([mat], [it], [floor], Particles(x, r, np.full(len(r), "bead", dtype=object)),
                  ConductivitySettings(meshes=[] if resistivity is None else ["floor"]))
    dt = float(rayleigh_time(0.5 * DMIN, RHO, E, NU)) / 20.0
    settings = DEMSettings(timestep=dt, skin=SKIN, periodic=(True, True, False), box_lo=tuple(lo),
                           box_hi=(hi[0], hi[1], hi[2]), tsuji="polynomial", velocities=v)
    return scene, settings, w
