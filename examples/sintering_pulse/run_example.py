"""A current-driven sintering pulse with temperature-dependent resistivity against constant rho.

    python examples/sintering_pulse/run_example.py [OUTDIR]   (default: examples/sintering_pulse/out/)

A pre-compacted bed of copper spheres (a perturbed FCC block, gallery.fcc_bed) between two copper
punches that are heat baths at 300 K carries a square current pulse: I_PULSE from t = 0 to T_ON,
then 0 A until T_END (the bed cools into the punches). Two runs of the same scene:

    rho(T)     temperatureCoefficientOfResistivity = 0.0039 /K (copper) at referenceTemperature
               293.15 K, re-solved whenever a sphere's rho moved by resistivity_tolerance (1e-3)
    constant   the same copper with rho = rho(T0) = 1.745e-8 Ohm m at every temperature (both
               runs start from the same network)

Each run is sampled every SAMPLE s (current, bed resistance, maximum and mean temperature, the
energy ledger) and written as

    sintering_pulse.csv   time [s], per run: current [A], resistance [Ohm], T_max [K], T_mean [K],
                          electric energy [J], stored [J], into the punches [J], solves
    sintering_pulse.png   current, bed resistance and maximum temperature over time, both runs
"""

from __future__ import annotations

import csv
import math
import sys
import time
from pathlib import Path

import numpy as np

from granucond_fmu import gallery
from granucond_fmu.simulation import Simulation

HERE = Path(__file__).resolve().parent
OUT = HERE / "out"  # ignored by git: a run never overwrites the tracked results beside this file
N_SPHERES = 500
I_PULSE = 8000.0  # A
T_ON = 0.08  # s
T_END = 0.16  # s
SAMPLE = 1e-3  # s
T0 = 300.0  # K, initial and punch temperature
ALPHA_CU = 0.0039  # 1/K, copper
RHO_293 = gallery.RHO_CU  # Ohm m, copper at 293.15 K


def scene(coefficient: float, *, n=N_SPHERES, current=I_PULSE, t_on=T_ON, tol=1e-3):
    """The bed: copper spheres (r = 0.5 mm) between punches at T0 [K] that are the electrodes
    (floor 0 V, lid a current electrode at `current` [A] until t_on [s], then 0 A)."""
    sc = gallery.fcc_bed(n=n, enable_electric_heating=True, resistivity_tolerance=tol)
    lid = sc.mesh_by_id("lid")
    lid.voltage, lid.current = None, float(current)
    cu = sc.materials[0]
    if coefficient:
        cu.temperatureCoefficientOfResistivity = coefficient
        cu.referenceTemperature = 293.15
    else:  # the constant run starts where the rho(T) run does: rho(T0)
        cu.specificElectricalResistance = RHO_293 * (1 + ALPHA_CU * (T0 - 293.15))
    for m in sc.meshes:
        m.temperature = T0
    sc.heat_transfer = {"initial_temperature": T0, "interval": 1}
    sc.modifications = [{"time": t_on, "mesh": "lid", "current": 0.0, "voltage": None,
                         "motion": None, "solve_system": None}]
    return sc.validate()


def run(coefficient: float, *, t_end=T_END, sample=SAMPLE, log=None, **kw) -> dict:
    """Advance one scene to t_end [s], sampling every `sample` [s]; arrays of the samples."""
    sim = Simulation(scene(coefficient, **kw))
    sim.initialize()
    rec = {k: [] for k in ("time", "current", "resistance", "T_max", "T_mean", "electric",
                           "stored", "baths", "solves")}
    n = round(t_end / sample)
    t0 = time.perf_counter()
    for k in range(n + 1):
        if k:
            sim.advance(k * sample)
        row = sim.probe_values()
        e = sim.energy_balance()
        rec["time"].append(sim.time)
        rec["current"].append(row["lid.current"])
        # (V_lid - V_floor)/I while the current flows; NaN after the pulse (no current)
        rec["resistance"].append(row["electric_resistance"] if row["lid.current"] else math.nan)
        rec["T_max"].append(row["temperature_max"])
        rec["T_mean"].append(row["temperature_mean"])
        for key in ("electric", "stored", "baths"):
            rec[key].append(e[key])
        rec["solves"].append(sim.solves)
        if log is not None and k % (n // 6 or 1) == 0:
            log(f"  a = {coefficient:g}/K  t = {sim.time:.3f} s  I = {row['lid.current']:.0f} A  "
                f"R = {rec['resistance'][-1]:.4e} Ohm  T_max = {row['temperature_max']:.1f} K  "
                f"solves = {sim.solves}  ({time.perf_counter() - t0:.1f} s)")
    return {k: np.asarray(v, float) for k, v in rec.items()}


def write(out: Path, runs: dict) -> list[Path]:
    out.mkdir(parents=True, exist_ok=True)
    path = out / "sintering_pulse.csv"
    keys = ("current", "resistance", "T_max", "T_mean", "electric", "stored", "baths", "solves")
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["time"] + [f"{name}.{k}" for name in runs for k in keys])
        base = next(iter(runs.values()))
        for i in range(len(base["time"])):
            w.writerow([f"{base['time'][i]:.6g}"] + [f"{runs[name][k][i]:.8g}" for name in runs
                                                      for k in keys])
    return [path, plot(out / "sintering_pulse.png", runs)]


def plot(path: Path, runs: dict) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(3, 1, figsize=(7, 8), sharex=True)
    style = {"rho(T)": {"color": "C3"}, "constant rho": {"color": "C0", "ls": "--"}}
    for name, r in runs.items():
        t = r["time"] * 1e3
        ax[0].plot(t, r["current"], label=name, **style[name])
        ax[1].plot(t, r["resistance"] * 1e6, label=name, **style[name])
        ax[2].plot(t, r["T_max"], label=f"{name}: max", **style[name])
        ax[2].plot(t, r["T_mean"], label=f"{name}: mean", alpha=0.5, **style[name])
    ax[0].set_ylabel("current [A]")
    ax[1].set_ylabel("bed resistance [uOhm]")
    ax[2].set_ylabel("temperature [K]")
    ax[2].set_xlabel("time [ms]")
    for a in ax:
        a.grid(alpha=0.3)
        a.legend(fontsize=8)
    ax[0].set_title(f"current pulse through {N_SPHERES} copper spheres, punches at {T0:g} K")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def main(out: Path = OUT, log=print) -> dict:
    runs = {}
    for name, a in (("rho(T)", ALPHA_CU), ("constant rho", 0.0)):
        t = time.perf_counter()
        runs[name] = run(a, log=log)
        log(f"{name}: {time.perf_counter() - t:.1f} s, {int(runs[name]['solves'][-1])} solves")
    for p in write(out, runs):
        log(p)
    for name, r in runs.items():
        e = r["electric"][-1]
        gap = abs(e - r["stored"][-1] - r["baths"][-1]) / e
        k = int(np.argmax(r["T_max"]))
        r_end = r["resistance"][np.searchsorted(r["time"], T_ON - 1e-9) - 1]
        log(f"{name}: R {r['resistance'][0]:.4e} -> {r_end:.4e} Ohm at the end of the pulse, T_max {r['T_max'].max():.1f} K at t = {r['time'][k]:.3f} s, "
            f"energy {e:.4g} J (stored + punches: relative gap {gap:.1e})")
    return runs


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else OUT)
