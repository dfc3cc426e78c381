"""Compaction curve of a copper powder: bed resistance against lid force (issue 4).

    python examples/compaction/run_example.py [OUTDIR]     (default: examples/compaction/out/)

Runs scene.toml (600 copper spheres poured into a die, a lid servo stepping through 5, 10, 20, 40
and 80 kPa by [[modify]] entries) through granucond_fmu.simulation.Simulation, takes the settled
resistance and lid force at the end of each hold (the mean over its last quarter) and writes

    compaction.csv   one row per hold: target pressure [Pa], target force [N], lid force [N],
                     measured pressure [Pa], resistance [Ohm] (mean and relative spread over the
                     averaging window), lid height [m], copper-copper and wall contacts
    compaction.png   R against F on log-log axes with the Hertz line R ~ F^(-1/3) through the
                     first hold and the least-squares exponent.
"""

from __future__ import annotations

import copy
import csv
import math
import sys
import time
from pathlib import Path

import numpy as np

from granucond_fmu.scene import load_scene
from granucond_fmu.simulation import Simulation

HERE = Path(__file__).resolve().parent
SCENE = HERE / "scene.toml"
# where a run writes by default: ignored by git, so a run never overwrites the tracked results
# (compaction.csv and compaction.png beside this script are the ones examples/compaction/README.md
# shows)
OUT = HERE / "out"
LID = "lid"
SAMPLE = 5e-4  # s between samples of the lid force and the resistance
SETTLE_FRACTION = 0.25  # the settled value: the mean over the last quarter of a hold


def holds(scene, mesh=LID):
    """The servo holds of `mesh`: a list of (t_start, t_end, target_pressure [Pa], area [m^2]) from
    its [mesh.motion] (from its start) and the [[modify]] entries that replace its motion."""
    m = scene.mesh_by_id(mesh).motion
    steps = [(m["start"], m["target_pressure"], m["area"])]
    for mod in scene.modifications:
        if mod.get("mesh") == mesh and mod.get("motion") is not None:
            mm = mod["motion"]
            steps.append((mod["time"], mm["target_pressure"], mm["area"]))
    # a motion that repeats the target of the next one (a change of servo speed) is no hold
    steps = [s for k, s in enumerate(steps) if k + 1 == len(steps) or s[1] != steps[k + 1][1]]
    end = float(scene.simulation["duration"])
    return [(t0, steps[k + 1][0] if k + 1 < len(steps) else end, p, a)
            for k, (t0, p, a) in enumerate(steps)]


def small_scene(n_particles=200, hold=0.01, pressures=(2e4, 8e4), path=SCENE):
    """A shortened variant of scene.toml for tests: the lowest n_particles spheres (still loose),
    the lid moved down to 0.5 mm above them and started at once with the servo of the last
    [[modify]] at 0.25 m/s (the spheres settle by ~3 mm), the first hold until 3 hold [s] (approach and settling), then holds of
    `hold` [s] at the other `pressures` [Pa]."""
    scene = load_scene(path)
    p = scene.particles
    keep = np.sort(np.argsort(p.x[:, 2])[:n_particles])
    p.x, p.radius, p.material = p.x[keep].copy(), p.radius[keep].copy(), p.material[keep].copy()
    if p.body is not None:
        p.body = p.body[keep].copy()
    lid = scene.mesh_by_id(LID)
    top = float(np.max(p.x[:, 2] + p.radius)) + 0.5e-3
    lid.triangles = lid.triangles.copy()
    lid.triangles[:, :, 2] += top - float(lid.triangles[:, :, 2].mean())
    template = [m for m in scene.modifications if m.get("mesh") == LID][-1]
    lid.motion = dict(template["motion"], start=0.0, target_pressure=pressures[0],
                      max_velocity=0.25)
    t_first = 3 * hold  # the lid has reached the bed and settled on it by then
    mods = []
    for k, pr in enumerate(pressures[1:]):
        m = copy.deepcopy(template)
        m["time"] = t_first + k * hold
        m["motion"]["target_pressure"] = pr
        mods.append(m)
    scene.modifications = mods
    scene.simulation = dict(scene.simulation, duration=t_first + (len(pressures) - 1) * hold,
                            output_interval=hold / 10)
    return scene


def run_compaction(scene, sample=SAMPLE, settle_fraction=SETTLE_FRACTION, fresh=True, log=None):
    """Advance the scene to its end, sampling every `sample` [s]. Returns (samples, settled): the
    samples as a dict of arrays (time [s], force [N], R [Ohm], lid z [m]) and one dict per hold
    with the means over the last `settle_fraction` of the hold. With `fresh`, every sample builds
    the network from the contacts of that instant and solves it (sim.build(); sim.solve()), so the
    resistance never lags the DEM by up to the skin_distance re-solve trigger."""
    sim = Simulation(scene)
    sim.initialize()
    end = sim.end_time
    rec = {"time": [], "force": [], "R": [], "z": [], "pairs": [], "walls": []}
    t = 0.0
    while t < end - 1e-12:
        t = min(t + sample, end)
        sim.advance(t)
        if fresh and sim.solve_enabled:
            sim.build()
            sim.solve()
        row = sim.probe_values()
        net = sim.result.network if sim.result is not None else None
        rec["time"].append(row["time"])
        rec["force"].append(abs(row[f"{LID}.fz"]))
        rec["R"].append(row["electric_resistance"])
        rec["z"].append(row[f"{LID}.z"])
        rec["pairs"].append(len(net.G) if net is not None else 0)
        rec["walls"].append(len(net.wG) if net is not None else 0)
        if log is not None and abs(t / (end / 10) - round(t / (end / 10))) < 1e-9:
            log(f"t = {t:.3f} s  F = {rec['force'][-1]:.4g} N  R = {rec['R'][-1]:.4g} Ohm  "
                f"solves = {sim.solves}")
    rec = {k: np.asarray(v, float) for k, v in rec.items()}
    settled = []
    for t0, t1, p, area in holds(scene):
        w = (rec["time"] > t1 - settle_fraction * (t1 - t0) - 1e-12) & (rec["time"] <= t1 + 1e-12)
        F, R = rec["force"][w], rec["R"][w]
        settled.append(dict(target_pressure=p, target_force=p * area, force=float(F.mean()),
                            pressure=float(F.mean() / area), resistance=float(R.mean()),
                            resistance_spread=float(np.ptp(R) / R.mean()),
                            force_spread=float(np.ptp(F) / F.mean()),
                            lid_z=float(rec["z"][w].mean()),
                            pair_contacts=float(rec["pairs"][w].mean()),
                            wall_contacts=float(rec["walls"][w].mean()),
                            t_start=t0, t_end=t1))
    return rec, settled


def fit_exponent(settled):
    """Least-squares slope of log R against log F over the holds."""
    F = np.array([s["force"] for s in settled])
    R = np.array([s["resistance"] for s in settled])
    ok = np.isfinite(R) & (R > 0) & (F > 0)
    if ok.sum() < 2:
        return math.nan
    return float(np.polyfit(np.log(F[ok]), np.log(R[ok]), 1)[0])


def plot(rec, settled, png, runtime=None):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    F = np.array([s["force"] for s in settled])
    R = np.array([s["resistance"] for s in settled])
    n = fit_exponent(settled)
    fig, ax = plt.subplots(figsize=(6.6, 5.0))
    ok = np.isfinite(rec["R"]) & (rec["force"] > 0.5 * F.min())
    ax.loglog(rec["force"][ok], rec["R"][ok], ".", color="0.7", ms=2,
              label="samples every 0.5 ms (servo transients)")
    ax.loglog(F, R, "o", color="C0", ms=7, label="settled: end of each hold")
    for s in settled:
        ax.annotate(f"{s['target_pressure'] / 1e3:g} kPa", (s["force"], s["resistance"]),
                    textcoords="offset points", xytext=(6, 6), fontsize=8)
    xs = np.geomspace(F.min() / 1.3, F.max() * 1.3, 50)
    ax.loglog(xs, R[0] * (xs / F[0]) ** (-1.0 / 3.0), "--", color="C3",
              label="Hertz, fixed contacts: R ~ F$^{-1/3}$ (through the first hold)")
    c = np.exp(np.mean(np.log(R) - n * np.log(F)))
    ax.loglog(xs, c * xs ** n, "-", color="C0", lw=1,
              label=f"least squares: R ~ F$^{{{n:.3f}}}$")
    ax.set_xlabel(f"lid force F [N]  (die area {settled[0]['target_force'] / settled[0]['target_pressure'] * 1e6:.1f} mm$^2$)")
    ax.set_ylabel("bed resistance R [Ohm]")
    ax.set_title("Compaction of 600 copper spheres (r = 0.30-0.36 mm)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8, loc="lower left")
    if runtime is not None:
        ax.text(0.99, 0.99, f"run time {runtime:.0f} s", transform=ax.transAxes, ha="right",
                va="top", fontsize=7, color="0.4")
    fig.tight_layout()
    fig.savefig(png, dpi=120)
    plt.close(fig)


def main(outdir=None):
    out = Path(outdir) if outdir else OUT
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    rec, settled = run_compaction(load_scene(SCENE), log=print)
    runtime = time.perf_counter() - t0
    with open(out / "compaction.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(settled[0]))
        w.writeheader()
        w.writerows(settled)
    plot(rec, settled, out / "compaction.png", runtime)
    for s in settled:
        print(f"{s['target_pressure'] / 1e3:5.0f} kPa: F = {s['force']:.4f} N "
              f"(target {s['target_force']:.4f}), R = {s['resistance']:.4e} Ohm "
              f"(spread {100 * s['resistance_spread']:.1f} %), {s['pair_contacts']:.0f} contacts, "
              f"lid at {1e3 * s['lid_z']:.3f} mm")
    print(f"exponent: R ~ F^{fit_exponent(settled):.3f} (Hertz with fixed contacts: -1/3); "
          f"run time {runtime:.1f} s; wrote {out / 'compaction.csv'}, {out / 'compaction.png'}")
    return settled


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else None)
