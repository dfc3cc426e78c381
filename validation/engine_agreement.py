"""Engine agreement (issue 12, item 4): the die pressed by its servo, run by GranuCond's DEM and by
LAMMPS, several insertion seeds each.

    python -m validation.engine_agreement --size ci --seeds 5 --out out/engines
    python -m validation.engine_agreement --size default --seeds 4 --out out/engines

(seeds 2026, 2027, ...; a seed whose random insertion jams is skipped and said so)

size "default": the default scene (granucond_fmu/data/default_scene.toml: 2000 copper spheres
poured into a 5 mm die, the lid servo to 40 kPa from t = 0.04 s, 0.12 s); "ci": the same die
narrowed to a 2.5 mm radius with 250 spheres (the lid from 12.5 mm, servo to 40 kPa from 0.03 s,
0.09 s), under 2 minutes for 3 seeds with both engines on a 2-core machine.

Per run (seed s = insertion seed; the same inserted packing for both engines): the bed resistance
R [Ohm] against the lid pressure P = lid force / die area [Pa] while the lid loads the bed (every
output interval), and at the end, averaged over the last quarter of the servo's time (it holds the
pressure): R, the lid force [N] and the packing fraction (sphere volume / (die cross-section x lid
height)). Printed: each engine's mean and seed scatter (sample standard deviation) and the engine
difference |mean_lammps - mean_granucond|; they agree when the difference is at most the larger
seed scatter. The network check: the final LAMMPS packing's contacts (engine lammps) and the
built-in DEM's search of the same positions give identical networks. Plot: R(P) of every run and
the end values per seed (PNG in --out).
"""

from __future__ import annotations

import argparse
import json
import math
import platform
import time
from pathlib import Path

import numpy as np

from granucond_fmu.scene import parse_scene
from granucond_fmu.simulation import Simulation

DEFAULT_TOML = Path(__file__).resolve().parents[1] / "granucond_fmu" / "data" / "default_scene.toml"
METRICS = ("resistance", "lid_force", "packing_fraction")


def scene_text(size: str, seed: int, engine: str, rolling: bool = True) -> str:
    """The scene file text of the study: size "default" | "ci", insertion seed, engine; rolling
    False: without rolling resistance (coefficientRollingFriction 0, where both engines have the
    same contact law; with it LAMMPS's `rolling sds` stands in for EPSD2, see lammps_setup)."""
    t = DEFAULT_TOML.read_text()
    if not rolling:
        t = t.replace("coefficientRollingFriction = 0.05", "coefficientRollingFriction = 0.0")
    t = t.replace("seed = 2026", f"seed = {int(seed)}\nengine = \"{engine}\"")
    t = t.replace("vtk_interval = 0.01        # s", "vtk = false")
    if size == "ci":
        for a, b in (("duration = 0.12 ", "duration = 0.09 "),
                     ("radius = 0.005\n", "radius = 0.0025\n"),
                     ("radius = 0.0046\n", "radius = 0.0021\n"),
                     ("z1 = 0.018\n", "z1 = 0.012\n"),
                     ("count = 2000\n", "count = 250\n"),
                     ("center = [0.0, 0.0, 0.0185]", "center = [0.0, 0.0, 0.0125]"),
                     ("size = [0.011, 0.011]", "size = [0.006, 0.006]"),
                     ("area = 7.854e-5 ", f"area = {math.pi * 0.0025 ** 2!r} "),
                     ("start = 0.04 ", "start = 0.03 ")):
            if a not in t:
                raise ValueError(f"the default scene changed: {a!r} not found")
            t = t.replace(a, b)
    elif size != "default":
        raise ValueError(f"size must be 'default' or 'ci', got {size!r}")
    return t


def run_one(size: str, seed: int, engine: str, rolling: bool = True) -> dict:
    """One run: the probes every output interval and the end values (see the module docstring)."""
    sc = parse_scene(scene_text(size, seed, engine, rolling))
    sim = Simulation(sc)
    die = sc.mesh_by_id("die")
    tri = np.asarray(die.triangles)
    R_die = float(np.hypot(tri[:, :, 0], tri[:, :, 1]).max())
    N = len(np.unique(np.round(np.arctan2(tri[:, :, 1], tri[:, :, 0]).ravel(), 9)))
    area = 0.5 * N * R_die ** 2 * math.sin(2 * math.pi / N)  # the 48-gon's (= LAMMPS's circle)
    v_spheres = float((4.0 / 3.0 * math.pi * np.asarray(sc.particles.radius) ** 3).sum())
    start = float(sc.mesh_by_id("lid").motion["start"])
    end = sc.simulation["duration"]
    dt_out = sc.simulation["output_interval"]
    t0 = time.perf_counter()
    sim.initialize()
    rows = []
    for k in range(1, round(end / dt_out) + 1):
        sim.advance(k * dt_out)
        p = sim.probe_values()
        rows.append((p["time"], p["lid.fz"], p["lid.z"], p["electric_resistance"]))
    wall = time.perf_counter() - t0
    a = np.array(rows)
    hold = a[:, 0] >= end - 0.25 * (end - start) - 1e-12  # 1e-12 s: far above the clocks' eps t
    out = {"engine": engine, "seed": seed, "seconds": wall, "steps": sim.dem.steps,
           "time": a[:, 0].tolist(), "pressure": (a[:, 1] / area).tolist(),
           "R_t": a[:, 3].tolist(),
           "resistance": float(np.nanmean(a[hold, 3])), "lid_force": float(a[hold, 1].mean()),
           "packing_fraction": float(np.mean(v_spheres / (area * a[hold, 2]))),
           "target_pressure": float(sc.mesh_by_id("lid").motion["target_pressure"])}
    if engine == "lammps":
        out["network_identical"] = network_identical(sim, size, seed, rolling)
    return out


def network_identical(sim, size: str, seed: int, rolling: bool = True) -> str | bool:
    """Are the network of the LAMMPS run's contacts and that of the built-in DEM's search of the
    same positions (its meshes at the same offsets) identical, edge for edge and conductance for
    conductance? True, or a text naming what differs."""
    from granucond_fmu.dem import DEM, DEMSettings
    from granucond_fmu.network.build import build_network

    pairs, walls = sim.dem.contacts()
    sim.dem.update_scene()
    n1 = build_network(sim.scene, pairs, walls)
    sc = parse_scene(scene_text(size, seed, "granucond", rolling))
    sc.particles.x = sim.dem.positions()
    for m in sc.meshes:
        m.motion = None
    d = DEM(sc, DEMSettings(skin=sim.dem.skin))
    for k, m in enumerate(sc.meshes):
        d.meshes.offset[k] = sim.dem.mesh_displacement(m.id)
    p2, w2 = d.contacts()
    n2 = build_network(sc, p2, w2)
    differ = [k for k in ("pi", "pj", "G", "wp", "wm", "wG")
              if not np.array_equal(getattr(n1, k), getattr(n2, k))]
    return True if not differ else "differ in " + ", ".join(differ)


def summarize(runs: list) -> dict:
    """Per metric: each engine's mean and seed scatter (sample std), the engine difference and
    whether it is within the larger scatter."""
    out = {}
    for m in METRICS:
        row = {}
        for e in ("granucond", "lammps"):
            v = np.array([r[m] for r in runs if r["engine"] == e])
            row[e] = {"mean": float(v.mean()), "scatter": float(v.std(ddof=1)) if len(v) > 1
                      else math.nan, "values": v.tolist()}
        diff = abs(row["lammps"]["mean"] - row["granucond"]["mean"])
        row["difference"] = diff
        row["agree"] = bool(diff <= max(row["lammps"]["scatter"], row["granucond"]["scatter"]))
        out[m] = row
    return out


def plot(runs: list, summary: dict, path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 4, figsize=(16, 4))
    colors = {"granucond": "tab:blue", "lammps": "tab:red"}
    for r in runs:
        P, R = np.array(r["pressure"]), np.array(r["R_t"])
        k = (P > 0) & np.isfinite(R)
        ax[0].loglog(P[k], R[k], "-", color=colors[r["engine"]], alpha=0.7, lw=1,
                     label=r["engine"] if r["seed"] == runs[0]["seed"] else None)
    ax[0].set_xlabel("lid pressure P [Pa]")
    ax[0].set_ylabel("bed resistance R [Ohm]")
    ax[0].legend()
    for i, (m, unit) in enumerate(zip(METRICS, ("Ohm", "N", "-"))):
        a = ax[i + 1]
        for j, e in enumerate(("granucond", "lammps")):
            v = summary[m][e]["values"]
            a.plot(np.full(len(v), j) + np.linspace(-0.1, 0.1, len(v)), v, "o", color=colors[e])
            a.errorbar(j + 0.25, summary[m][e]["mean"], yerr=summary[m][e]["scatter"], fmt="s",
                       color=colors[e], capsize=4)
        a.set_xticks([0, 1], ["granucond", "lammps"])
        a.set_xlim(-0.5, 1.5)
        a.set_title(f"{m} [{unit}] (end)")
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def study(size: str = "ci", seeds=(2026, 2027, 2028), out: Path | None = None, log=print,
          rolling: bool = True) -> dict:
    """Run both engines for every seed; returns {"runs", "summary", "machine"}; with `out`,
    writes engine_agreement_<size>[_norolling].json and .png there."""
    from granucond_fmu.errors import SceneError

    runs = []
    for s in seeds:
        try:
            parse_scene(scene_text(size, s, "granucond", rolling))
        except SceneError as err:  # a random insertion that jams: not a run of either engine
            log(f"{size} seed {s}: skipped, {err}")
            continue
        for e in ("granucond", "lammps"):
            r = run_one(size, s, e, rolling)
            runs.append(r)
            log(f"{size} seed {s} {e:9s}: R = {r['resistance']:.5g} Ohm, lid force "
                f"{r['lid_force']:.5g} N, packing fraction {r['packing_fraction']:.4f} "
                f"({r['steps']} steps, {r['seconds']:.1f} s)"
                + (f", network identical to the built-in search: {r['network_identical']}"
                   if "network_identical" in r else ""))
    summary = summarize(runs)
    for m in METRICS:
        row = summary[m]
        g, la = row["granucond"], row["lammps"]
        log(f"{m:17s} granucond {g['mean']:.5g} +- {g['scatter']:.2g}   lammps {la['mean']:.5g}"
            f" +- {la['scatter']:.2g}   difference {row['difference']:.2g} "
            f"({'within' if row['agree'] else 'OUTSIDE'} the seed scatter)")
    res = {"runs": runs, "summary": summary,
           "machine": f"{platform.node()} {platform.machine()} {platform.processor()}".strip()}
    if out is not None:
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        name = f"engine_agreement_{size}" + ("" if rolling else "_norolling")
        (out / f"{name}.json").write_text(json.dumps(res, indent=1))
        what = "" if rolling else " without rolling resistance"
        used = sorted({r["seed"] for r in runs})
        plot(runs, summary, out / f"{name}.png",
             f"die '{size}'{what}: both engines, seeds {used}")
        log(f"wrote {out / f'{name}.png'}")
    return res


def main(argv=None):
    p = argparse.ArgumentParser(prog="python -m validation.engine_agreement", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--size", choices=("ci", "default"), default="ci")
    p.add_argument("--seeds", type=int, default=3, help="number of insertion seeds")
    p.add_argument("--first-seed", type=int, default=2026,
                   help="the first of them (2026: the default scene's own)")
    p.add_argument("--out", default="out/engine_agreement")
    p.add_argument("--no-rolling", action="store_true",
                   help="coefficientRollingFriction 0 (the same contact law in both engines)")
    a = p.parse_args(argv)
    from granucond_fmu.dem import lammps_runtime

    why = lammps_runtime.available()
    if why is not None:
        raise SystemExit(why)
    study(a.size, tuple(range(a.first_seed, a.first_seed + a.seeds)), Path(a.out),
          rolling=not a.no_rolling)


if __name__ == "__main__":
    main()
