"""DEM-dependent section of the report (needs granucond_fmu.dem): section 5 of validation.report,
or alone `python -m validation.dem_report [-o DIR] [--markdown FILE]` (its markdown printed, its
plot into DIR; `--markdown` writes a), b) and c) as the figure blocks `dem-triggers`,
`dem-timestep` and `dem-modulus` of FILE).

The bed of `cases.dem_scene`: polydisperse copper spheres (r 0.40-0.50 mm) poured under gravity into
a box die (floor electrode at 0 V, the die walls part of the floor mesh), a lid electrode at 1 V
pressed by a servo to 0.5 N; Young's modulus softened (youngsModulusOriginal = the stiff 1.1e11 Pa).

a) re-solve triggers (skin_distance, conductance_tolerance): the electrics do not act on the
   mechanics, so every setting follows the same DEM trajectory. Sampled inside one advance, after
   the chunk crossing each ms (between communication points), the "truth" is a fresh network +
   solve of the current contacts; the Simulation's own lid current (from its last solve) is
   compared with it. Reported: the solves and the max / mean relative error of the lid current
   over samples with current.
b) DEM time step: timestep_fraction (of the Rayleigh time) 0.05 ... 0.4; the bed resistance at the
   end against the smallest step.
c) softened modulus: a 500-sphere FCC block in an insulating die pressed to 1 N (gravity off, so
   the geometry is the same for every modulus); E = 1e7, 1e8, 1e9 Pa with use_heat_conduction_area
   on (overlap scaled by (Y*/Y*_orig)^(2/3)) and off, against the stiffest affordable reference
   (E = 1e10 Pa, corrected): the bed resistance at the end of the run.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time

import numpy as np

from granucond_fmu import gallery
from granucond_fmu.electrics.system import ElectricSystem
from granucond_fmu.network.build import build_network
from granucond_fmu.errors import GranuCondError
from granucond_fmu.simulation import Simulation

from . import blocks
from .cases import dem_scene

N = 300
DURATION = 0.04


def _truth(sim):
    """Lid current [A] of a fresh network of the current contacts."""
    pairs, walls = sim.dem.contacts()
    sim.dem.update_scene()
    net = build_network(sim.scene, pairs, walls)
    st = ElectricSystem(net, ["voltage", "voltage"], solver="direct").solve(sim.values)
    return float(st.mesh_current[1])


def skin_study(settings, log=print):
    """(skin_distance, conductance_tolerance, solves, list builds, max and mean relative error
    of the lid current, seconds) per setting: one advance over DURATION, sampled after the
    chunk of DEM steps that crosses each 1 ms (`on_step`, between communication points: the
    network whose heat the particles get), against a fresh solve of the packing there."""
    rows = []
    for skin, tol in settings:
        t = time.perf_counter()
        extra = "".join(f"{k} = {v!r}\n" for k, v in (("skin_distance", skin),
                                                      ("conductance_tolerance", tol))
                        if v is not None)
        sim = Simulation(dem_scene(N, duration=DURATION, extra=extra))
        errs, marks = [], iter(1e-3 * np.arange(1, int(round(DURATION / 1e-3))))
        nxt = [next(marks, None)]

        def sample(s):
            if nxt[0] is not None and s.time >= nxt[0]:
                true = _truth(s)
                if abs(true) > 0:
                    errs.append(abs(s.probe_values()["lid.current"] - true) / abs(true))
                while nxt[0] is not None and s.time >= nxt[0]:
                    nxt[0] = next(marks, None)

        sim.advance(DURATION, on_step=sample)
        e = np.array(errs) if errs else np.array([np.nan])
        rows.append((skin, tol, sim.solves, sim.dem.n_builds, float(e.max()), float(e.mean()),
                     time.perf_counter() - t))
        log(f"  dem: skin_distance {skin!r}, conductance_tolerance {tol!r}: {sim.solves} "
            f"solves, lid current error max {e.max():.2e} mean {e.mean():.2e}")
    return rows


def fcc_die_resistance(E, correction, force=1.0, duration=0.03, n=500, solve_at_end=True,
                       vmax=0.02):
    """(R_bed [Ohm], lid force [N], contacts) of an FCC block in a die pressed to `force`
    (solve_at_end False: the network of the Simulation's own last triggered solve)."""
    import tempfile

    from granucond_fmu.geometry.packings import fcc_block
    from granucond_fmu.scene import parse_scene

    r = 0.5e-3
    x = fcc_block(n, r, 1.0, 0.0)
    lo, hi = x.min(0) - r, x.max(0) + r
    with tempfile.TemporaryDirectory() as tmp:
        csv = os.path.join(tmp, "bed.csv")
        np.savetxt(csv, np.c_[x, np.full(len(x), r)], delimiter=",", header="x,y,z,radius",
                   comments="")
        text = gallery.fcc_die_toml(csv, lo, hi, youngs_modulus=E, area_correction=correction,
                                    force=force, max_velocity=vmax, duration=duration)
        sim = Simulation(parse_scene(text))
    sim.advance(duration)
    if solve_at_end:
        sim.build()
        sim.solve()
    res = sim.result
    return (float(res.electric_resistance), abs(float(sim.dem.mesh_force("lid")[2])),
            int(len(res.network.G) + len(res.network.wG)))


def end_resistance(**kw):
    sim = Simulation(dem_scene(N, duration=DURATION, **kw))
    sim.advance(DURATION)
    sim.solve()
    return float(sim.result.electric_resistance), sim.dem.dt, abs(sim.dem.mesh_force("lid")[2])


def run(outdir, log=print) -> str:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    md = ["## 5. DEM-dependent parts", "",
          f"{N} copper spheres poured under gravity into a box die, a lid servo to 0.5 N "
          f"({DURATION} s); see validation/dem_report.py.", ""]
    t0 = time.perf_counter()
    r_min = 0.40e-3
    settings = [(1e-9, None), (1e-6, None), (1e-5, None), (1e-4, None), (None, None),
                (None, 1e-2), (None, 0.5)]
    rows = skin_study(settings, log)
    md += ["### a) re-solve triggers against solves and lid-current error", "",
           "Sampled between communication points (after the chunk of 50 DEM steps that crosses "
           "each ms, inside one advance): the network whose Joule heat the particles get. At a "
           "communication point (a probes row, an FMU step's end) the network is always the "
           "packing's (error 0).", "",
           "| skin_distance [m] | conductance_tolerance | solves | list builds | max error | "
           "mean error |", "|---|---|---|---|---|---|"]
    for skin, tol, solves, builds, emax, emean, _ in rows:
        label = f"{skin:g}" if skin is not None else f"default ({0.5 * r_min:g}, half r_min)"
        md.append(f"| {label} | {tol if tol is not None else 'default (1e-3)'} | {solves} | "
                  f"{builds} | {emax:.2e} | {emean:.2e} |")
    md += ["", "Every neighbour-list rebuild also triggers a solve (as the seed), and so does a "
           "contact conductance drifted by conductance_tolerance.", ""]
    # b) time step
    fr = [0.05, 0.1, 0.2, 0.4]
    res = [end_resistance(timestep_fraction=f) for f in fr]
    ref = res[0][0]
    md += ["### b) DEM time step against the bed resistance", "",
           "| timestep_fraction | dt [s] | R_bed [Ohm] | error vs smallest dt |",
           "|---|---|---|---|"]
    for f, (R, dt, F) in zip(fr, res):
        md.append(f"| {f} | {dt:.3g} | {R:.6g} | {abs(R - ref) / ref:.2e} |")
    log(f"  dem: time step rows {[(f, r[0]) for f, r in zip(fr, res)]}")
    # c) softened modulus
    E_ref = 1e10
    R_ref, F_ref, _ = fcc_die_resistance(E_ref, True)
    md += ["", "### c) softened Young's modulus, with and without the area correction", "",
           f"A 500-sphere FCC block (r = 0.5 mm, frictionless) in an insulating die, pressed by the "
           f"lid servo to 1 N (gravity off: the same geometry for every modulus). Reference: "
           f"E = {E_ref:g} Pa, corrected: R = {R_ref:.6g} Ohm (lid force {F_ref:.4g} N).", "",
           "| E [Pa] | correction | lid force [N] | contacts | R_bed [Ohm] | error vs reference |",
           "|---|---|---|---|---|---|"]
    pts = {True: [], False: []}
    for E in (1e7, 1e8, 1e9, E_ref):
        for corr in (True, False):
            if E == E_ref and corr:
                R, F, nc = R_ref, F_ref, _
            else:
                R, F, nc = fcc_die_resistance(E, corr)
            err = abs(R - R_ref) / R_ref
            if E != E_ref:
                pts[corr].append((E, err))
            md.append(f"| {E:g} | {'on' if corr else 'off'} | {F:.4g} | {nc} | {R:.6g} | "
                      f"{err:.2e} |")
            log(f"  dem: E {E:g} correction {corr}: R {R:.6g} Ohm, error {err:.2e}")
    md += ["", "With the area correction the softened beds give the stiff bed's resistance (the "
           "E = 1e7 Pa bed had not reached its 1 N in the run); without it the contact areas of "
           "the soft overlaps make the bed far too conductive.", ""]
    fig, ax = plt.subplots(figsize=(6, 4))
    for corr, p in pts.items():
        p = np.array(p)
        ax.loglog(p[:, 0], p[:, 1], "o-", label=f"area correction {'on' if corr else 'off'}")
    ax.set_xlabel("softened Young's modulus [Pa]")
    ax.set_ylabel("relative error of R_bed vs E = 1e10 Pa")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    path = os.path.join(outdir, "dem_softened_modulus.png")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    md += ["", f"![softened modulus]({os.path.basename(path)})", "",
           f"(section 5 took {time.perf_counter() - t0:.0f} s)", ""]
    return "\n".join(md)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m validation.dem_report",
                                description=__doc__.splitlines()[0])
    p.add_argument("-o", "--output", default=None,
                   help="folder for dem_report.md and its plot (default: a temporary folder)")
    blocks.add_markdown_option(p)
    a = p.parse_args(argv)
    names = {"dem-triggers": "a)", "dem-timestep": "b)", "dem-modulus": "c)"}
    try:
        run_info = blocks.start("dem_report", argv, a.markdown, names)
    except GranuCondError as e:
        return blocks.refuse(e)
    with tempfile.TemporaryDirectory() as tmp:
        out = a.output or tmp
        os.makedirs(out, exist_ok=True)
        md = run(out)
        if a.output:
            with open(os.path.join(out, "dem_report.md"), "w") as f:
                f.write(md)
    print(md)
    blocks.write(a.markdown, run_info, {n: blocks.section(md, h) for n, h in names.items()})
    return 0


if __name__ == "__main__":
    sys.exit(main())
