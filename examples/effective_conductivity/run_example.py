"""Effective conductivity of a copper/insulator sphere mixture in a periodic cell (issue 15, item 4).

    python examples/effective_conductivity/run_example.py [OUTDIR]   (default: examples/effective_conductivity/out/)

A random dense packing of 1000 spheres (radius 0.5 mm +- 5 %) in a cube periodic along x, y and z
(`geometry.packings.jammed_periodic`: grown and relaxed soft spheres at a nominal volume fraction of
0.65, about 7 contacts per sphere). A fraction f of the spheres is copper (rho = 1.7e-8 Ohm m), the
rest an insulator (not in particle_group: its contacts carry nothing). Every sphere of a seed gets
one uniform number u and is copper when u < f, so the copper set grows with f (sigma of one seed is
then non-decreasing in f: Rayleigh monotonicity). For each cell `Simulation.effective_conductivity()`
gives the tensor sigma_eff [S/m] (three unit-field solves with periodic fluctuations, no electrodes).

1. Percolation curve: sigma_eff / sigma_Cu (the mean of the eigenvalues over the bulk conductivity
   1/rho_Cu) against f, 3 seeds, with the fraction of the copper spheres in clusters that wrap
   around the cell;
2. anisotropy under uniaxial compaction: the cell and its centres scaled affinely along z by
   (1 - eps) (no rearrangement: the contacts along z press harder and new ones close), sigma_zz /
   sigma_xx and sigma_zz, sigma_xx against eps, for the all-copper cell and for f = 0.5.

Writes percolation.csv, compaction.csv and effective_conductivity.png into OUTDIR, and the f = 0.5
cell as a scene file (cell/scene.toml, cell/particles.csv) for
`granucond solve cell/scene.toml --effective-conductivity`.
"""

from __future__ import annotations

import csv
import functools
import sys
import time
from pathlib import Path

import numpy as np

from granucond_fmu.gallery import RHO_CU, copper, make_scene
from granucond_fmu.geometry.packings import jammed_periodic
from granucond_fmu.scene import Material
from granucond_fmu.simulation import Simulation

OUT = Path(__file__).resolve().parent / "out"  # ignored by git: the tracked results stay
RADIUS = 0.5e-3  # m
SPREAD = 0.05  # relative half-width of the radius distribution
PHI = 0.65  # nominal volume fraction of the packing
N_SPHERES = 1000
FRACTIONS = (0.0, 0.1, 0.2, 0.25, 0.275, 0.3, 0.325, 0.35, 0.4, 0.5, 0.6, 0.8, 1.0)
SEEDS = (1, 2, 3)
STRAINS = (0.0, 0.005, 0.01, 0.02, 0.03, 0.04, 0.05)
COMPACTED_FRACTIONS = (1.0, 0.5)


@functools.lru_cache(maxsize=8)
def packing(n=N_SPHERES, seed=1, iterations=1000):
    """Centres (n, 3) [m], radii (n,) [m], box side L [m] and one uniform number per sphere (kept:
    the sweep, the compaction and the scene file share the packing of a seed; read-only)."""
    x, r, L = jammed_periodic(n, RADIUS, PHI, SPREAD, seed=seed, iterations=iterations)
    u = np.random.default_rng(seed + 1000).random(n)
    return x, r, L, u


def cell_scene(x, r, side, copper_mask):
    """The periodic cell [0, side] (3,) [m] with copper where copper_mask, the insulator elsewhere;
    only copper conducts (particle_group), no electrode meshes."""
    insulator = Material(name="insulator", density=2500.0, youngsModulus=6e10, poissonsRatio=0.2)
    mats = np.where(copper_mask, "copper", "insulator").astype(object)
    return make_scene(x, r, meshes=[], materials=[copper(), insulator], material=mats,
                      particle_group=["copper"], box=([0.0] * 3, list(side), [True] * 3))


def solve_cell(x, r, side, copper_mask) -> dict:
    """sigma_eff [S/m] of one cell and what goes with it."""
    if not copper_mask.any():
        return {"sigma": np.zeros((3, 3)), "wrapping": 0.0, "contacts": 0}
    e = Simulation(cell_scene(x, r, side, copper_mask)).effective_conductivity()
    return {"sigma": e.sigma, "wrapping": e.wrapping_nodes / max(e.n_nodes, 1),
            "contacts": e.n_contacts}


def sweep(n=N_SPHERES, fractions=FRACTIONS, seeds=SEEDS, iterations=1000):
    """One row per (seed, f): sigma_eff / sigma_Cu (mean eigenvalue and each diagonal entry), the
    copper fraction, the copper-copper contacts per copper sphere, the wrapping fraction."""
    rows = []
    for seed in seeds:
        x, r, L, u = packing(n, seed, iterations)
        for f in fractions:
            cu = u < f
            s = solve_cell(x, r, np.full(3, L), cu)
            sig = s["sigma"] * RHO_CU
            rows.append({"seed": seed, "f": float(f), "copper": float(cu.mean()),
                         "sigma_ratio": float(np.trace(sig) / 3), "sxx": float(sig[0, 0]),
                         "syy": float(sig[1, 1]), "szz": float(sig[2, 2]),
                         "z_copper": 2 * s["contacts"] / max(int(cu.sum()), 1),
                         "wrapping": s["wrapping"]})
    return rows


def compaction(n=N_SPHERES, seed=1, strains=STRAINS, fractions=COMPACTED_FRACTIONS,
               iterations=1000):
    """One row per (f, eps): sigma_xx, sigma_yy, sigma_zz / sigma_Cu of the cell compressed
    affinely along z by (1 - eps), and the contacts per sphere."""
    x0, r, L, u = packing(n, seed, iterations)
    rows = []
    for f in fractions:
        cu = u < f
        for eps in strains:
            x = x0.copy()
            x[:, 2] *= 1.0 - eps
            side = np.array([L, L, L * (1.0 - eps)])
            s = solve_cell(x, r, side, cu)
            sig = s["sigma"] * RHO_CU
            rows.append({"f": float(f), "eps": float(eps), "sxx": float(sig[0, 0]),
                         "syy": float(sig[1, 1]), "szz": float(sig[2, 2]),
                         "anisotropy": float(2 * sig[2, 2] / (sig[0, 0] + sig[1, 1])),
                         "z_copper": 2 * s["contacts"] / max(int(cu.sum()), 1)})
    return rows


def threshold(rows, level=1e-6):
    """The copper fraction where sigma first exceeds `level` sigma_Cu in the mean over seeds
    (interpolated linearly between the sampled fractions, in log sigma once above zero)."""
    fs = sorted({r["f"] for r in rows})
    mean = [np.mean([r["sigma_ratio"] for r in rows if r["f"] == f]) for f in fs]
    for k in range(1, len(fs)):
        if mean[k] > level >= mean[k - 1]:
            return fs[k - 1], fs[k]
    return float("nan"), float("nan")


def plot(rows, comp, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a1, a2) = plt.subplots(1, 2, figsize=(11, 4.2))
    fs = np.array(sorted({r["f"] for r in rows}))
    g = np.array([[r["sigma_ratio"] for r in rows if r["f"] == f] for f in fs])
    w = np.array([np.mean([r["wrapping"] for r in rows if r["f"] == f]) for f in fs])
    a1.semilogy(fs, np.where(g.mean(1) > 0, g.mean(1), np.nan), "o-", label="sigma_eff / sigma_Cu")
    a1.fill_between(fs, np.where(g.min(1) > 0, g.min(1), np.nan),
                    np.where(g.max(1) > 0, g.max(1), np.nan), alpha=0.25)
    a1.set_xlabel("copper fraction f (by number)")
    a1.set_ylabel("sigma_eff / sigma_Cu (mean eigenvalue)")
    a1.set_title(f"percolation, {len({r['seed'] for r in rows})} seeds of {N_SPHERES} spheres")
    a1b = a1.twinx()
    a1b.plot(fs, w, "s--", color="tab:red", label="copper in wrapping clusters")
    a1b.set_ylabel("fraction of copper in wrapping clusters", color="tab:red")
    a1b.set_ylim(0, 1.05)
    a1.grid(True, which="both", alpha=0.3)
    for f in sorted({r["f"] for r in comp}, reverse=True):
        sel = [r for r in comp if r["f"] == f]
        eps = [100 * r["eps"] for r in sel]
        a2.plot(eps, [r["anisotropy"] for r in sel], "o-", label=f"f = {f:g}: 2 s_zz/(s_xx+s_yy)")
    a2.set_xlabel("uniaxial strain along z, eps [%] (affine)")
    a2.set_ylabel("sigma_zz / sigma_xx")
    a2.set_title("anisotropy under uniaxial compaction")
    a2.grid(True, alpha=0.3)
    a2.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def write_cell(folder, n=N_SPHERES, seed=1, f=0.5, iterations=1000):
    """The f = 0.5 cell of `seed` as a scene file: folder/scene.toml and folder/particles.csv."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    x, r, L, u = packing(n, seed, iterations)
    mats = np.where(u < f, "copper", "insulator")
    with open(folder / "particles.csv", "w", encoding="utf-8") as fh:
        fh.write("x,y,z,radius,material\n")
        fh.writelines(f"{p[0]!r},{p[1]!r},{p[2]!r},{rad!r},{m}\n"
                      for p, rad, m in zip(x.tolist(), r.tolist(), mats.tolist()))
    (folder / "scene.toml").write_text(f"""# {n} spheres, copper fraction {f} (seed {seed}): examples/effective_conductivity
[[material]]
name = "copper"
specificElectricalResistance = {RHO_CU!r}

[[material]]
name = "insulator"

[[material_interaction]]
materials = ["copper", "copper"]
contactResistancePrefactor = 1.0

[particles]
file = "particles.csv"
periodic = [true, true, true]
box_lo = [0.0, 0.0, 0.0]
box_hi = [{L!r}, {L!r}, {L!r}]

[enable_electrical_conductivity]
meshes = []
particle_group = ["copper"]
""", encoding="utf-8")
    return folder / "scene.toml"


def main(outdir=None):
    out = Path(outdir) if outdir else OUT
    out.mkdir(parents=True, exist_ok=True)
    t = time.perf_counter()
    rows = sweep()
    comp = compaction()
    for name, data in (("percolation.csv", rows), ("compaction.csv", comp)):
        with open(out / name, "w", newline="") as fh:
            wr = csv.DictWriter(fh, fieldnames=list(data[0]))
            wr.writeheader()
            wr.writerows(data)
    plot(rows, comp, out / "effective_conductivity.png")
    write_cell(out / "cell")
    lo, hi = threshold(rows)
    one = [r for r in rows if r["f"] == 1.0]
    print(f"all copper: sigma_eff/sigma_Cu = {np.mean([r['sigma_ratio'] for r in one]):.4g} "
          f"({np.mean([r['z_copper'] for r in one]):.2f} contacts per sphere); sigma rises from 0 "
          f"between f = {lo:g} and {hi:g}")
    for f in COMPACTED_FRACTIONS:
        last = [r for r in comp if r["f"] == f][-1]
        print(f"f = {f:g}: sigma_zz/sigma_xx = {last['anisotropy']:.3g} at eps = "
              f"{100 * last['eps']:.0f} %")
    print(f"wrote {out}/percolation.csv, compaction.csv, effective_conductivity.png, cell/ "
          f"in {time.perf_counter() - t:.1f} s")


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else None)
