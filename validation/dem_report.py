"""DEM-dependent section of the report (needs granucond_fmu.dem; run from validation.report).

A loose perturbed FCC block (spacing 1.005 x diameter: no initial overlaps) of copper spheres,
Young's modulus softened to E_soft (youngsModulusOriginal = the stiff 1.1e11 Pa), is compacted by
the lid moving down at constant velocity (gravity off, see GRAVITY); floor 0 V, lid 1 V.

a) skin_distance: positions are recorded every `every` steps; the electric "truth" is a fresh
   network + solve at every record. For each skin distance s, a solve is redone only when a sphere
   has moved more than s since the last solve (ARCHITECTURE.md); between solves the last mesh
   current is kept. Reported: number of solves and max / mean relative error of the lid current
   over the records where the truth is non-zero.
b) DEM time step: the same compaction with dt_fraction (of the Rayleigh time) 0.05 ... 0.4; the bed
   resistance at the end against the smallest dt.
c) softened modulus: the lid as a servo at a target force; E = 1e8, 1e9 Pa against the stiff
   1.1e11 Pa reference, with use_heat_conduction_area on (overlap scaled by (Y*/Y*_orig)^(2/3))
   and off; the bed resistance at the end of the run against the stiff reference.
"""

from __future__ import annotations

import os
import time

import numpy as np

from granucond_fmu import gallery
from granucond_fmu.electrics import ElectricSystem
from granucond_fmu.network import build_network

E_STIFF = 1.1e11
# no gravity: under gravity the loose block falls ~0.5 mm in 10 ms and the lid never catches it
# within the run (measured: lid current 0 A throughout); the lid compresses the block on the floor
GRAVITY = (0.0, 0.0, 0.0)


def loose_bed(n=300, seed=3, E=1e8, correction=True):
    sc = gallery.fcc_bed(n, spacing_ratio=1.005, jitter=2e-6, polydisperse=0.0, seed=seed)
    # the lid starts just above the top spheres (fcc_bed presses it 1 um in)
    lid = sc.mesh_by_id("lid")
    lid.triangles = lid.triangles.copy()
    lid.triangles[..., 2] += 2e-6
    for m in sc.materials:
        m.youngsModulusOriginal = E_STIFF
        m.youngsModulus = E
    sc.conductivity.use_heat_conduction_area = correction
    return sc


def solve_current(sc, dem):
    pairs, walls = dem.contacts()
    net = build_network(sc, pairs, walls)
    st = ElectricSystem(net, ["voltage", "voltage"], solver="direct").solve([0.0, 1.0])
    return float(st.mesh_current[1]), st


def compaction(sc, dt_fraction=0.1, velocity=0.01, steps=4000, every=10, record=True):
    from granucond_fmu.dem import DEM, DEMSettings, MeshMotion

    dem = DEM(sc, DEMSettings(dt_fraction=dt_fraction, gravity=GRAVITY),
              motions={"lid": MeshMotion("velocity", velocity=(0.0, 0.0, -velocity))})
    rec = []
    done = 0
    while done < steps:
        dem.step(every)
        done += every
        if record:
            pairs, walls = dem.contacts()
            rec.append((dem.positions().copy(), pairs, walls))
    return dem, rec


def skin_study(sc, rec, skins):
    truth = []
    for x, pairs, walls in rec:
        net = build_network(sc, pairs, walls)
        truth.append(float(ElectricSystem(net, ["voltage", "voltage"], solver="direct")
                           .solve([0.0, 1.0]).mesh_current[1]))
    truth = np.array(truth)
    rows = []
    for s in skins:
        last_x, last_i, solves, err = None, 0.0, 0, []
        for (x, _p, _w), it in zip(rec, truth):
            if last_x is None or np.max(np.linalg.norm(x - last_x, axis=1)) > s:
                last_x, last_i, solves = x, it, solves + 1
            if it != 0:
                err.append(abs(last_i - it) / abs(it))
        rows.append(dict(skin=s, solves=solves, records=len(rec),
                         max_err=max(err) if err else 0.0,
                         mean_err=float(np.mean(err)) if err else 0.0))
    return truth, rows


def run(outdir, log=print) -> str:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    md = ["## 5. DEM-dependent parts", "",
          "Loose FCC block of 300 copper spheres (r = 0.5 mm, spacing 1.005 d), compacted by the lid "
          "at 0.01 m/s, gravity off; E softened to 1e8 Pa unless stated. granucond_fmu.dem is "
          "another engineer's draft: these figures are as good as it is. There are no side walls: "
          "under the lid the block spreads sideways, so the lid current rises, peaks and falls "
          "during the run (a moving network is what the skin study needs).", ""]
    # a) skin distance
    t = time.perf_counter()
    sc = loose_bed()
    dem, rec = compaction(sc, steps=4000, every=10)
    r = sc.particles.radius.mean()
    skins = [0.0, 1e-4 * r, 1e-3 * r, 1e-2 * r, 0.05 * r, 0.1 * r]
    truth, rows = skin_study(sc, rec, skins)
    log(f"  skin study: {len(rec)} records, {time.perf_counter() - t:.1f} s; lid current from "
        f"{truth[0]:.3g} to {truth[-1]:.3g} A")
    md += ["### skin_distance against solves and mesh-current error", "",
           f"{len(rec)} records (every 10 steps, dt = {dem.dt:.3g} s); truth: a fresh solve at "
           f"every record; lid current at the end {truth[-1]:.4g} A.", "",
           "| skin_distance [m] | skin / r | solves | max rel. error of I_lid | mean rel. error |",
           "|---|---|---|---|---|"]
    md += [f"| {q['skin']:.2e} | {q['skin'] / r:.0e} | {q['solves']} | {q['max_err']:.2e} | "
           f"{q['mean_err']:.2e} |" for q in rows]
    md.append("")
    fig, ax = plt.subplots(figsize=(5.5, 4))
    ax.loglog([max(q["solves"], 1) for q in rows], [max(q["max_err"], 1e-17) for q in rows], "o-",
              label="max")
    ax.loglog([max(q["solves"], 1) for q in rows], [max(q["mean_err"], 1e-17) for q in rows], "x--",
              label="mean")
    for q in rows:
        ax.annotate(f"{q['skin'] / r:.0e} r", (max(q["solves"], 1), max(q["max_err"], 1e-17)),
                    fontsize=7)
    ax.set_xlabel("electric solves")
    ax.set_ylabel("relative error of the lid current")
    ax.legend()
    ax.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    fig.savefig(os.path.join(outdir, "dem_skin.png"), dpi=110)
    plt.close(fig)
    md += ["![skin](dem_skin.png)", ""]

    # b) time step
    t = time.perf_counter()
    res = []
    sim_time = 4000 * dem.dt  # the same lid travel for every dt
    for frac in (0.05, 0.1, 0.2, 0.4):
        sc = loose_bed()
        from granucond_fmu.dem import DEM, DEMSettings, MeshMotion

        d = DEM(sc, DEMSettings(dt_fraction=frac, gravity=GRAVITY),
                motions={"lid": MeshMotion("velocity", velocity=(0.0, 0.0, -0.01))})
        d.step(int(round(sim_time / d.dt)))
        i, st = solve_current(sc, d)
        res.append((frac, d.dt, 1.0 / i if i else np.inf))
    Rref = res[0][2]
    log(f"  time-step study: {time.perf_counter() - t:.1f} s")
    md += ["### DEM time step against the bed resistance", "",
           f"Same lid travel ({sim_time * 0.01 * 1e6:.1f} um); reference: dt_fraction 0.05.", "",
           "| dt_fraction | dt [s] | R_bed [Ohm] | rel. error to the smallest dt |", "|---|---|---|---|"]
    md += [f"| {f} | {dt:.3g} | {R:.6g} | {abs(R - Rref) / Rref:.2e} |" for f, dt, R in res]
    md.append("")

    # c) softened modulus, servo at a target force
    t = time.perf_counter()
    out = []
    from granucond_fmu.dem import DEM, DEMSettings, MeshMotion

    F = 2.0  # N on the lid
    sim_t = 0.003  # s of servo pressing
    for E, corr in ((E_STIFF, True), (1e9, True), (1e9, False), (1e8, True), (1e8, False)):
        sc = loose_bed(E=E, correction=corr)
        d = DEM(sc, DEMSettings(dt_fraction=0.1, gravity=GRAVITY),
                motions={"lid": MeshMotion("servo", direction=(0, 0, -1), target_force=F,
                                           max_velocity=0.05)})
        nsteps = int(round(sim_t / d.dt))
        d.step(nsteps)
        i, st = solve_current(sc, d)
        fz = float(abs(d.mesh_force("lid")[2]))
        out.append((E, corr, nsteps, fz, 1.0 / i if i else np.inf))
        log(f"    E {E:.1e} correction {corr}: {nsteps} steps, lid force {fz:.3g} N, "
            f"R {out[-1][-1]:.4g} Ohm")
    Rs = out[0][-1]
    log(f"  modulus study: {time.perf_counter() - t:.1f} s")
    md += ["### Softened Young's modulus with and without the area correction", "",
           f"Lid servo at {F} N for {sim_t} s of simulated time; reference: E = 1.1e11 Pa. "
           "The lid force at the end shows whether the servo has settled.", "",
           "| E [Pa] | use_heat_conduction_area | steps | lid force [N] | R_bed [Ohm] | "
           "rel. error to stiff |", "|---|---|---|---|---|---|"]
    md += [f"| {E:.1e} | {'yes' if c else 'no'} | {n} | {fz:.3g} | {R:.6g} | "
           f"{abs(R - Rs) / Rs:.2e} |" for E, c, n, fz, R in out]
    unsettled = [E for E, c, n, fz, R in out if not fz >= 0.5 * F]
    if unsettled:
        md += ["", f"**Not meaningful yet:** the servo did not bring the lid force near {F} N "
               f"within the run for E = {', '.join(f'{e:.0e}' for e in sorted(set(unsettled)))} Pa "
               "(force at the end in the table), so these resistances are not at equal load and "
               "the comparison with the stiff reference says nothing about the area correction. "
               "Needs a settled servo (longer runs or a tuned gain) from the DEM."]
    md += ["", "Not done yet: the servo-overshoot hard case (a servo whose lid overshoots the "
           "target force: the network must be rebuilt and solved through the overshoot without "
           "a stale solve), and packings settled by the DEM in the cross-check table.", ""]
    return "\n".join(md)
