"""Effective conductivity of periodic cells: the cubic lattices against their closed forms, and the
cost of one `effective_conductivity()` on a jammed cell (prints, never asserts; the figures of
docs/effective-conductivity.md).

    python benchmarks/homogenization.py [--particles 8000] [--markdown FILE ...]

1. SC, BCC and FCC cells of 4^3 cubic cells (R = 0.5 mm, overlap 2 um, gallery.periodic_lattice)
   with the wire law (l = a and l = d, alpha = 1), solved by `Simulation.effective_conductivity()`:
   sigma_eff / sigma_s (copper), the largest relative error of the diagonal against the closed form
   and the largest off-diagonal entry / sigma, for l = a and l = d. Block `lattices`.
2. A jammed random periodic cell (geometry.packings.jammed_periodic, packing fraction 0.65) of
   --particles spheres: the seconds of one `effective_conductivity()` (contact search, network,
   three solves) with solver direct and cg_amg, alternating, the first of each untimed (it loads
   the kernels), the iterations, and the two answers' difference; the seconds the packing took.
   Block `homogenization-cost`.
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from granucond_fmu.bench import report
from granucond_fmu.gallery import LATTICES, make_scene, periodic_lattice
from granucond_fmu.geometry.packings import jammed_periodic
from granucond_fmu.simulation import Simulation

RHO_CU = 1.7e-8  # [Ohm m] the spheres' resistivity: sigma_s = 1 / RHO_CU


def lattices() -> str:
    """Block `lattices`: a row per cubic lattice."""
    rows = []
    for kind in ("sc", "bcc", "fcc"):
        cells = []
        for central in (False, True):
            scene, s0 = periodic_lattice(kind, 4, central=central)
            e = Simulation(scene).effective_conductivity()
            diag = np.diag(e.sigma)
            off = e.sigma - np.diag(diag)
            cells.append((float(diag.mean()) * RHO_CU, float(np.abs(diag / s0 - 1).max()),
                          float(np.abs(off).max() / s0), e.n_contacts, len(scene.particles.radius)))
        (sa, ea, oa, nc, n), (sd, ed, od, _, _) = cells
        rows.append([f"{kind.upper()} (Z = {LATTICES[kind][2]})", n, nc, f"{sa:.6g}", f"{sd:.6g}",
                     f"{ea:.1e} / {ed:.1e}", f"{max(oa, od):.0e}"])
        print(" ".join(str(c) for c in rows[-1]), flush=True)
    return report.table(["lattice", "spheres", "contacts", "σ_eff/σ_s, l = a", "l = d",
                         "max rel. error of the diagonal, l = a / l = d",
                         "max off-diagonal / σ"], rows)


def cost(n: int) -> str:
    """Block `homogenization-cost`: direct against cg_amg on a jammed cell of about n spheres."""
    t = time.perf_counter()
    x, r, L = jammed_periodic(n, 0.5e-3, 0.65, 0.05, seed=1, iterations=1000)
    t_pack = time.perf_counter() - t
    out = {}
    for solver in ("direct", "cg_amg", "direct", "cg_amg"):  # alternating, the second timed
        scene = make_scene(x, r, meshes=[], solver=solver, box=([0] * 3, [L] * 3, [True] * 3))
        t = time.perf_counter()
        e = Simulation(scene).effective_conductivity()
        out[solver] = (time.perf_counter() - t, e)
    (td, ed), (ta, ea) = out["direct"], out["cg_amg"]
    diff = float(np.abs(ea.sigma - ed.sigma).max() / np.abs(ed.sigma).max())
    print(f"direct {td:.3f} s, cg_amg {ta:.3f} s ({ea.iterations} iterations), difference "
          f"{diff:.1e}, packing {t_pack:.1f} s", flush=True)
    return report.table(
        ["jammed periodic cell", "contacts", "solver", "seconds", "iterations (three fields)"],
        [[f"{len(r)} spheres", ed.n_contacts, "direct", f"{td:.3f}", "-"],
         ["", "", "cg_amg", f"{ta:.3f}", ea.iterations]]) + (
        f"\nThe two tensors differ by {diff:.1e} of the largest entry; making the packing took "
        f"{t_pack:.1f} s.\n")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--particles", type=int, default=8000,
                   help="spheres of the jammed cell of the cost figures (default 8000)")
    report.markdown_option(p, "`lattices` and `homogenization-cost`")
    a = p.parse_args(argv)
    for name in ("lattices", "homogenization-cost"):
        report.check_writable(a.markdown, name)
    run_info = report.Run()
    first = lattices()
    report.write_all(a.markdown, "lattices", run_info, first)
    run_info = report.Run(run_info.command)
    report.write_all(a.markdown, "homogenization-cost", run_info, cost(a.particles))
    return 0


if __name__ == "__main__":
    sys.exit(report.script_main(main))
