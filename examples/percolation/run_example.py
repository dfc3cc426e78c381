"""Percolation of current through a conductive/insulating sphere mixture (issue 4).

    python examples/percolation/run_example.py [OUTDIR]     (default: examples/percolation/out/)

Static beds of ~2000 spheres (radius 0.5 mm) between a floor at 0 V and a lid at 1 V. A fraction
phi of the spheres is copper (conducting), the rest glass (insulating: particle_group = ["copper"]).
Two packings, each with several random seeds:

* "FCC":           a perturbed FCC lattice (spheres 0.1 % overlapping their 12 neighbours),
* "polydisperse":  the same lattice with radii varied by +-1 %, which opens about half of the
                   lattice contacts: about 6 contacts per sphere, as in a random dense packing.

For each seed every sphere gets one uniform random number u and is copper when u < phi, so the
copper set only grows with phi (the conductance of one seed is then non-decreasing in phi). Each bed
is solved with Simulation(scene).solve(). Measured per bed: the conductance G = I/V [S] (normalised
to the all-copper bed of the same packing), whether copper spans floor to lid, the fraction of the
copper spheres connected to an electrode (not floating, as reported by the solver) and the fraction
that carries current (the backbone). The threshold phi_c is where half of the seeds span.

Writes percolation.csv (one row per bed) and percolation.png.
"""

from __future__ import annotations

import csv
import sys
import time
from pathlib import Path

import numpy as np

from granucond_fmu.gallery import copper, make_scene, plate_mesh
from granucond_fmu.geometry.packings import fcc_block
from granucond_fmu.scene import Material
from granucond_fmu.simulation import Simulation

# where a run writes by default: ignored by git, so a run never overwrites the tracked results
# (percolation.csv and percolation.png beside this script, shown by its README)
OUT = Path(__file__).resolve().parent / "out"
RADIUS = 0.5e-3  # m
VOLTAGE = 1.0  # V on the lid, floor at 0 V
PHIS = (0.0, 0.1, 0.15, 0.175, 0.2, 0.225, 0.25, 0.275, 0.3, 0.325, 0.35, 0.4, 0.5, 0.6, 0.8, 1.0)
FAMILIES = {"FCC": 0.0, "polydisperse": 0.01}  # name: relative half-width of the radius spread
SEEDS = (1, 2, 3, 4, 5, 6)
N_SPHERES = 2000
SPAN_TOL = 1e-9  # a bed "spans" when G > SPAN_TOL * G(phi = 1); below it is solver round-off
CARRY_TOL = 1e-9  # a sphere "carries current" when its throughput > CARRY_TOL * the bed current


def packing(n=N_SPHERES, seed=1, polydisperse=0.0, r=RADIUS):
    """Perturbed FCC centres (N, 3) [m], radii (N,) [m], a uniform number per sphere (N,) and the
    plate heights and size [m]: the plates press 1 um into the outermost spheres."""
    x = fcc_block(n, r, 0.999, 0.3e-6, seed=seed)
    rng = np.random.default_rng(seed + 1000)
    radius = np.full(len(x), r)
    if polydisperse:
        radius *= 1.0 + rng.uniform(-polydisperse, polydisperse, len(x))
    u = rng.random(len(x))
    lo, hi = x.min(axis=0), x.max(axis=0)
    geom = dict(zlo=float(np.min(x[:, 2] - radius)) + 1e-6,
                zhi=float(np.max(x[:, 2] + radius)) - 1e-6,
                size=2.0 * float(np.max(hi - lo)) + 4 * r, center=0.5 * (lo + hi))
    return x, radius, u, geom


def mixture_scene(x, radius, conducting, geom):
    """A static scene: copper where `conducting`, glass (no resistivity) elsewhere."""
    c = geom["center"][:2]
    meshes = [plate_mesh("floor", geom["zlo"], geom["size"], center_xy=c, voltage=0.0),
              plate_mesh("lid", geom["zhi"], geom["size"], center_xy=c, voltage=VOLTAGE)]
    glass = Material(name="glass", density=2500.0, youngsModulus=6.0e10, poissonsRatio=0.22)
    mats = np.where(conducting, "copper", "glass").astype(object)
    return make_scene(x, radius, meshes=meshes, materials=[copper(), glass], material=mats,
                      particle_group=["copper"])


def solve_bed(x, radius, conducting, geom, G_ref=None):
    """Solve one mixture. Returns conductance [S], number of copper spheres, of floating ones, of
    current-carrying ones, and the mean number of copper-copper contacts per copper sphere.
    G_ref [S] (the all-copper conductance) sets the scale of "carrying current": a sphere carries
    current when its throughput exceeds CARRY_TOL * G_ref * V (default: the bed's own current);
    a bed below SPAN_TOL * G_ref spans nothing and no sphere of it carries current."""
    n_cu = int(np.count_nonzero(conducting))
    res = Simulation(mixture_scene(x, radius, conducting, geom)).solve()
    st, net = res.state, res.network
    k_lid = st.mesh_ids.index("lid")
    current = abs(float(st.mesh_current[k_lid]))
    G = current / VOLTAGE
    # throughput of each node: half the sum of |I| over its edges (+ all of its wall currents)
    thr = np.zeros(net.n_nodes)
    if len(net.G):
        a = np.abs(st.current)
        np.add.at(thr, net.ni, 0.5 * a)
        np.add.at(thr, net.nj, 0.5 * a)
    if len(net.wG):
        np.add.at(thr, net.wn, 0.5 * np.abs(st.wall_current))
    ref = current if G_ref is None else G_ref * VOLTAGE
    spans = current > (0.0 if G_ref is None else SPAN_TOL * G_ref * VOLTAGE)
    carrying = int(np.count_nonzero(thr > CARRY_TOL * ref)) if spans else 0
    z = 2.0 * len(net.G) / n_cu if n_cu else 0.0
    return G, n_cu, int(st.floating_nodes), carrying, z


def sweep(n=N_SPHERES, phis=PHIS, seeds=SEEDS, families=None, log=None):
    """All beds: a list of dicts (one per family, seed, phi), G normalised per family and seed."""
    families = FAMILIES if families is None else families
    rows = []
    for fam, poly in families.items():
        for seed in seeds:
            x, radius, u, geom = packing(n, seed, poly)
            G1 = solve_bed(x, radius, np.ones(len(x), bool), geom)[0]
            out = []
            for phi in phis:
                cond = u < phi
                G, n_cu, floating, carrying, z = solve_bed(x, radius, cond, geom, G1)
                out.append(dict(family=fam, seed=seed, phi=float(phi), n_spheres=len(x),
                                n_conducting=n_cu, phi_actual=n_cu / len(x),
                                contacts_per_copper=z, conductance=G, floating=floating,
                                carrying=carrying))
            for r in out:
                r["conductance_full"] = G1
                r["G_norm"] = r["conductance"] / G1
                r["spans"] = int(r["conductance"] > SPAN_TOL * G1)
                nc = r["n_conducting"]
                r["connected_fraction"] = (nc - r["floating"]) / nc if nc else 0.0
                r["carrying_fraction"] = r["carrying"] / nc if nc else 0.0
            rows += out
            if log:
                log(f"{fam} seed {seed}: {len(x)} spheres, "
                    f"{2 * len(pair_count(x, radius)) / len(x):.2f} contacts per sphere")
    return rows


def pair_count(x, radius):
    from granucond_fmu.geometry.contacts import pair_contacts

    return pair_contacts(x, radius).i


def threshold(rows, family):
    """phi_c: where the fraction of spanning seeds first reaches 1/2 (linear interpolation)."""
    phis = sorted({r["phi"] for r in rows if r["family"] == family})
    p = [np.mean([r["spans"] for r in rows if r["family"] == family and r["phi"] == f])
         for f in phis]
    for k in range(1, len(phis)):
        if p[k] >= 0.5 > p[k - 1]:
            return phis[k - 1] + (0.5 - p[k - 1]) * (phis[k] - phis[k - 1]) / (p[k] - p[k - 1])
    return float("nan")


def summarize(rows, family):
    phis = sorted({r["phi"] for r in rows if r["family"] == family})
    out = {k: [] for k in ("phi", "G", "G_lo", "G_hi", "span", "connected", "carrying")}
    for f in phis:
        sel = [r for r in rows if r["family"] == family and r["phi"] == f]
        g = np.array([r["G_norm"] for r in sel])
        out["phi"].append(f)
        out["G"].append(g.mean())
        out["G_lo"].append(g.min())
        out["G_hi"].append(g.max())
        out["span"].append(np.mean([r["spans"] for r in sel]))
        out["connected"].append(np.mean([r["connected_fraction"] for r in sel]))
        out["carrying"].append(np.mean([r["carrying_fraction"] for r in sel]))
    return {k: np.array(v) for k, v in out.items()}


def plot(rows, png, coordination):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4.6))
    ref = {"FCC": (0.198, "site threshold FCC 0.198"),
           "polydisperse": (0.30, "random packing, z~6: ~0.3")}
    for k, fam in enumerate(sorted({r["family"] for r in rows})):
        s = summarize(rows, fam)
        pc = threshold(rows, fam)
        col = f"C{k}"
        lab = f"{fam} (z = {coordination[fam]:.1f} contacts/sphere)"
        ax1.plot(s["phi"], s["G"], "o-", color=col, ms=4, label=lab)
        ax1.fill_between(s["phi"], s["G_lo"], s["G_hi"], color=col, alpha=0.2)
        ax2.plot(s["phi"], s["carrying"], "o-", color=col, ms=4,
                 label=f"{fam}: carrying current")
        ax2.plot(s["phi"], s["connected"], "s:", color=col, ms=3,
                 label=f"{fam}: touching an electrode (not floating)")
        ax2.plot(s["phi"], s["span"], "^--", color=col, ms=3, alpha=0.6,
                 label=f"{fam}: fraction of seeds spanning")
        for ax in (ax1, ax2):
            ax.axvline(pc, color=col, lw=1.2)
            ax.axvline(ref[fam][0], color=col, lw=0.8, ls="--", alpha=0.6)
        ax1.text(pc, 0.95 - 0.08 * k, f" $\\phi_c$ = {pc:.3f}", color=col, fontsize=9,
                 transform=ax1.get_xaxis_transform())
    ax1.plot([], [], "k-", lw=1.2, label="measured $\\phi_c$ (half the seeds span)")
    ax1.plot([], [], "k--", lw=0.8, label="reference: FCC 0.198 / random z~6 ~0.3")
    ax1.set_xlabel("conductive (copper) fraction $\\phi$ [-]")
    ax1.set_ylabel("bed conductance G / G($\\phi$ = 1) [-]")
    ax1.set_title("conductance (mean, band: min-max over seeds)")
    ax1.set_xlim(0, 1)
    ax1.set_ylim(0, 1.05)
    ax1.legend(fontsize=7.5, loc="center right")
    ax1.grid(alpha=0.3)
    ax2.set_xlabel("conductive (copper) fraction $\\phi$ [-]")
    ax2.set_ylabel("fraction of copper spheres / of seeds [-]")
    ax2.set_title("copper spheres that carry current")
    ax2.set_xlim(0, 1)
    ax2.set_ylim(0, 1.05)
    ax2.legend(fontsize=7, loc="lower right")
    ax2.grid(alpha=0.3)
    n = rows[0]["n_spheres"]
    fig.suptitle(f"Percolation in a copper/glass mixture: {n} spheres of 0.5 mm, "
                 f"{len({r['seed'] for r in rows})} seeds per $\\phi$")
    fig.tight_layout()
    fig.savefig(png, dpi=120)
    plt.close(fig)


def main(outdir=None):
    out = Path(outdir) if outdir else OUT
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    rows = sweep(log=print)
    coordination = {}
    for fam, poly in FAMILIES.items():
        x, radius, _, _ = packing(N_SPHERES, SEEDS[0], poly)
        coordination[fam] = 2 * len(pair_count(x, radius)) / len(x)
    with open(out / "percolation.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    plot(rows, out / "percolation.png", coordination)
    for fam in FAMILIES:
        s = summarize(rows, fam)
        print(f"{fam}: phi_c = {threshold(rows, fam):.3f}; G/G1 at phi = 0.5: "
              f"{s['G'][list(s['phi']).index(0.5)]:.3f}")
    print(f"wrote {out / 'percolation.csv'} and {out / 'percolation.png'} "
          f"in {time.perf_counter() - t0:.1f} s")
    return rows


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else None)
