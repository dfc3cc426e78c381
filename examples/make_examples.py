"""Write the seed's two examples (enable_electrical_conductivity manual page) as scene files.

    python examples/make_examples.py [OUTDIR]      (default: the directory of this script)

Writes OUTDIR/seed_voltage/ and OUTDIR/seed_current/, each with floor.stl, lid.stl (ASCII STL),
particles.csv (a perturbed FCC bed of 500 copper spheres of radius 0.5 mm) and scene.toml:

    seed_voltage: floor voltage 0.0, lid voltage 100.0
    seed_current: floor voltage 0.0, lid current 1e-5 A

The plates press 1 um into the outer layers of spheres (+- the 0.3 um jitter of the centres).
Deterministic: the same files on every run.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from granucond_fmu.geometry.primitives import plate
from granucond_fmu.geometry.packings import fcc_block
from granucond_fmu.geometry.stl import write_stl

RADIUS = 0.5e-3  # m
PRESS = 1e-6  # m, plate overlap with the outer layers

SCENE = """\
# The seed's example: {what}
#   mesh id floor file meshes/floor.stl voltage 0.0
#   mesh id lid file meshes/lid.stl {lid_seed}
#   enable_electrical_conductivity id conductivity meshes {{floor,lid}}
# A perturbed FCC bed of {n} copper spheres of radius 0.5 mm; written by examples/make_examples.py.

[[material]]
name = "copper"
density = 8900.0
youngsModulus = 1.1e11
poissonsRatio = 0.34
specificElectricalResistance = 1.7e-8
thermalConductivity = 400.0
thermalCapacity = 385.0

[[material_interaction]]
materials = ["copper", "copper"]
contactResistancePrefactor = 1.0
electricHeatingPrefactor = 1.0
coefficientRestitution = 0.5
coefficientFriction = 0.5

[[mesh]]
id = "floor"
file = "floor.stl"
material = "copper"
voltage = 0.0

[[mesh]]
id = "lid"
file = "lid.stl"
material = "copper"
{lid_toml}

[particles]
file = "particles.csv"
material = "copper"

[enable_electrical_conductivity]
id = "conductivity"
meshes = ["floor", "lid"]

[[calculate]]
id = "R_bed"
type = "electric_resistance"
meshes = ["lid", "floor"]
"""

EXAMPLES = {
    "seed_voltage": ("voltage boundary condition on both meshes", "voltage 100.0",
                     "voltage = 100.0"),
    "seed_current": ("current boundary on the lid, voltage boundary on the floor", "current 1e-5",
                     "current = 1e-5"),
}


def bed():
    x = fcc_block(500, RADIUS, spacing_ratio=0.999, jitter=0.3e-6, seed=1)
    r = np.full(len(x), RADIUS)
    return x, r


def write(outdir: Path) -> list[Path]:
    x, r = bed()
    lo, hi = x.min(axis=0), x.max(axis=0)
    c = 0.5 * (lo + hi)
    size = 2.0 * float(np.max(hi - lo)) + 4 * RADIUS
    z_floor = float(np.min(x[:, 2] - r)) + PRESS
    z_lid = float(np.max(x[:, 2] + r)) - PRESS
    written = []
    for name, (what, lid_seed, lid_toml) in EXAMPLES.items():
        d = outdir / name
        d.mkdir(parents=True, exist_ok=True)
        write_stl(d / "floor.stl", plate((c[0], c[1], z_floor), size, size, "z"), binary=False,
                  name="floor")
        write_stl(d / "lid.stl", plate((c[0], c[1], z_lid), size, size, "z", flip=True),
                  binary=False, name="lid")
        np.savetxt(d / "particles.csv", np.column_stack([x, r]), delimiter=",",
                   header="x,y,z,radius", comments="", fmt="%.12g")
        (d / "scene.toml").write_text(SCENE.format(what=what, lid_seed=lid_seed, n=len(x),
                                                   lid_toml=lid_toml), encoding="utf-8")
        written += [d / "floor.stl", d / "lid.stl", d / "particles.csv", d / "scene.toml"]
    return written


if __name__ == "__main__":
    out = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(__file__).resolve().parent
    for p in write(out):
        print(p)
