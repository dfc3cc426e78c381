"""The parallel and serial numba builds of one kernel source (geometry/builds.py): a small scene
calls, and so compiles, only the serial builds (a cold numba cache compiles parallel builds about
1.6x slower), and both builds give the same numbers, bit for bit."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np

from granucond_fmu.geometry import builds, mesh_contacts, neighbors
from granucond_fmu.geometry.packings import fcc_block
from granucond_fmu.geometry.primitives import plate
from granucond_fmu.network import assembly, electrical_contact
from granucond_fmu.thermal import conduction

ROOT = Path(__file__).resolve().parents[2]

# (module, its kernel compared here, by its key in builds.BUILDS: "<module>.<function>")
TWINS = [(mesh_contacts, "_contact_pass"), (neighbors, "_pair_pass"),
         (assembly, "_sort_merge"), (electrical_contact, "_pair_laws"),
         (electrical_contact, "_pair_contact_points"), (conduction, "_pair_conductance")]


def test_a_small_scene_compiles_no_parallel_build():
    """The seed's 500-sphere bed solved, and the default scene's 2000 spheres stepped 27 times,
    in a fresh process: no parallel build of a size-dispatched kernel is called (compiled or
    loaded). Before, every one of them was compiled parallel whatever the size."""
    code = f"""
import sys
sys.path.insert(0, {str(ROOT)!r})
from granucond_fmu.gallery import write_seed_example, default_scene
from granucond_fmu.scene import load_scene
from granucond_fmu.simulation import Simulation
from granucond_fmu.geometry import mesh_contacts, neighbors
from granucond_fmu.network import assembly, electrical_contact
from granucond_fmu.thermal import conduction
from granucond_fmu.dem import walls
from granucond_fmu.geometry.builds import BUILDS
import tempfile, pathlib
d = pathlib.Path(tempfile.mkdtemp())
write_seed_example(d, "seed_voltage")
Simulation(load_scene(d / "scene.toml")).solve()
sim = Simulation(default_scene())
sim.advance(2e-4)  # about 27 DEM steps
for m, name in [(mesh_contacts, "_contact_pass"), (neighbors, "_pair_pass"),
                (assembly, "_sort_merge"), (electrical_contact, "_pair_laws"),
                (conduction, "_pair_conductance"), (walls, "_cand_pass")]:
    par, ser = BUILDS[m.__name__ + "." + name]
    print(name, len(par.signatures), len(ser.signatures))
"""
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    counts = {ln.split()[0]: (int(ln.split()[1]), int(ln.split()[2]))
              for ln in r.stdout.splitlines()}
    assert len(counts) == 6
    for name, (par, ser) in counts.items():
        assert par == 0, f"{name}: the parallel build was called on a small scene"
    assert counts["_contact_pass"][1] == 1 and counts["_pair_pass"][1] == 1


def test_by_size_threshold():
    assert builds.by_size(builds.PARALLEL_MIN - 1, "par", "ser") == "ser"
    assert builds.by_size(builds.PARALLEL_MIN, "par", "ser") == "par"


def test_parallel_and_serial_builds_agree_bit_for_bit():
    """Sphere pairs, mesh contacts, conductances and the Laplacian's row sort from both builds of
    each kernel on one packing of 5000 spheres (above PARALLEL_MIN)."""
    r = 0.5e-3
    x = fcc_block(5000, r, 0.999, 0.3e-6, seed=4)
    rad = np.full(len(x), r)
    assert len(x) >= builds.PARALLEL_MIN
    saved = {(m, n): builds.BUILDS[f"{m.__name__}.{n}"] for m, n in TWINS}
    out = {}
    try:
        for which in ("parallel", "serial"):
            for m, n in TWINS:  # route every by_size call of the module to one build
                setattr(m, "by_size", (lambda n_, p, s: p) if which == "parallel"
                        else (lambda n_, p, s: s))
            i, j, d = neighbors.sphere_pairs(x, rad, 0.0)
            zlo = float(x[:, 2].min()) - r + 1e-6
            tri = plate((float(x[:, 0].mean()), float(x[:, 1].mean()), zlo), 0.1, 0.1, n=4)
            mc = mesh_contacts.sphere_mesh_contacts(x, rad, mesh_contacts.TriMesh(tri))
            mat = np.zeros(len(x), np.int64)
            one = np.ones((1, 1))
            G = electrical_contact.pair_conductances(i, j, d, rad, mat, one, 1.7e-8 * one, one,
                                                     False, False)
            P = electrical_contact.pair_contact_points(i, j, d, x, rad)
            H = conduction.pair_conductance(i, j, d, rad, mat, 400.0 * one, one, False)
            A = assembly.laplacian(len(x), i, j, G)
            out[which] = (i, j, d, mc.particle, mc.triangle, mc.point, mc.distance, G, P, H,
                          A.indptr, A.indices, A.data)
    finally:
        for m, _ in TWINS:
            setattr(m, "by_size", builds.by_size)
        assert all(builds.BUILDS[f"{m.__name__}.{n}"] is f for (m, n), f in saved.items())
        assert all(m.by_size is builds.by_size for m, _ in TWINS)  # the routing undone
    assert len(out["parallel"][0]) > 10_000 and len(out["parallel"][3]) > 100
    for a, b in zip(out["parallel"], out["serial"]):
        assert a.dtype == b.dtype and np.array_equal(a, b)
