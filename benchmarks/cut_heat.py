"""What cutting time into communication steps costs and changes on a moving bed (prints, never
asserts).

    python benchmarks/cut_heat.py [--pieces 1,120,12000] [--scene SCENE.toml] [--json]

The scene (default: the built-in default scene, the compaction die) is advanced to its duration in
N equal pieces, as a host stepping an FMU at duration / N would (each piece's end a communication
point, where the network of the packing there is solved when the DEM has stepped). Per N, in one
process: the solves, the DEM steps (the same for every N: the DEM does not see the cut), the Joule
heat [J] from the energy ledger, the mean and maximum temperature [K], the end resistance [Ohm] and
the wall time [s], with the heat's relative difference from the first N. A communication point's
solve is reported and feeds no heat (simulation/resolve.py), so the heat is the same for every N
to rounding: a difference beyond a few ulps is a defect, not the hold's error. A short advance of the scene first, not reported, loads (or compiles) the numba
kernels, so that no row's wall time holds the compiling.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

from granucond_fmu.bench import report


def run(scene_path, pieces: int) -> dict:
    """One advance of the scene in `pieces` equal pieces; its figures."""
    from granucond_fmu.gallery import default_scene
    from granucond_fmu.scene import load_scene
    from granucond_fmu.simulation import Simulation

    sim = Simulation(load_scene(scene_path) if scene_path else default_scene())
    sim.initialize()
    t0 = time.perf_counter()
    end = sim.end_time
    for k in range(1, pieces + 1):
        sim.advance(end * k / pieces)
    e = sim.energy_balance()
    mean, hottest = sim.temperature_stats()
    return {"pieces": pieces, "solves": sim.solves, "dem_steps": sim.dem.steps,
            "joule_heat_J": e["joule_heat"], "T_mean_K": mean, "T_max_K": hottest,
            "R_end_Ohm": float(sim.result.electric_resistance),
            "seconds": time.perf_counter() - t0}


def warm_up(scene_path) -> None:
    """Three quarters of the scene's duration (the default scene's lid touches the powder before)
    in a Simulation of its own: every kernel the rows use is
    loaded or compiled before the first row is timed."""
    from granucond_fmu.gallery import default_scene
    from granucond_fmu.scene import load_scene
    from granucond_fmu.simulation import Simulation

    sim = Simulation(load_scene(scene_path) if scene_path else default_scene())
    sim.initialize()
    sim.advance(0.75 * sim.end_time)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--pieces", default="1,120,12000",
                   help="comma-separated numbers of equal pieces (default 1,120,12000)")
    p.add_argument("--scene", default=None, help="a moving scene (default: the default scene)")
    p.add_argument("--json", action="store_true", help="print the rows as JSON")
    report.markdown_option(p, "`cut-heat`")
    a = p.parse_args(argv)
    report.check_writable(a.markdown, "cut-heat")
    run_info = report.Run()
    rows = []
    warm_up(a.scene)
    print(f"# load average {os.getloadavg()[0]:.1f}, {os.cpu_count()} CPUs")
    for n in (int(x) for x in a.pieces.split(",")):
        r = run(a.scene, n)
        r["heat_vs_first"] = (r["joule_heat_J"] / rows[0]["joule_heat_J"] - 1.0) if rows else 0.0
        rows.append(r)
        if not a.json:
            print(f"pieces {n:6d}: {r['solves']:6d} solves, {r['dem_steps']} DEM steps, Joule heat "
                  f"{r['joule_heat_J']:.6g} J ({r['heat_vs_first']:+.2e}), T mean/max "
                  f"{r['T_mean_K']:.4f}/{r['T_max_K']:.4f} K, R {r['R_end_Ohm']:.6g} Ohm, "
                  f"{r['seconds']:.1f} s", flush=True)
    print(f"# load average {os.getloadavg()[0]:.1f}")
    report.write_all(a.markdown, "cut-heat", run_info, report.table(
        ["pieces", "solves", "DEM steps", "Joule heat J", "vs one piece", "T mean / max K",
         "R at the end Ohm", "wall s"],
        [[r["pieces"], r["solves"], r["dem_steps"], f"{r['joule_heat_J']:.6g}",
          f"{r['heat_vs_first']:+.2e}", f"{r['T_mean_K']:.4f} / {r['T_max_K']:.4f}",
          f"{r['R_end_Ohm']:.6g}", f"{r['seconds']:.1f}"] for r in rows]))
    if a.json:
        print(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(report.script_main(main))
