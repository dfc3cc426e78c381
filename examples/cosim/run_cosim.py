"""Co-simulate the granular bed (GranuCond.fmu) with a power-electronics FMU and plot the result.

    python examples/cosim/run_cosim.py [--h STEP] [--t-end T] [--out DIR]   (default examples/cosim/out/)

Two FMUs in one process, coupled by a hand-written fmpy master, Gauss-Seidel: the source gets
the bed's port conductance Y_lid_lid and gives the terminal voltage; the bed gets that voltage and
answers with its current at once (direct feedthrough, O(k^2) on an unchanged network); the source
gets the current; both step.

* capacitor_discharge.png: a 500 F bank at 0.2 V discharges through 20 uOhm into the bed
  (examples/cosim/bed.toml: 500 copper spheres with heat transfer, the floor a 293.15 K bath).
  The port conductance makes the discharge implicit: the bank voltage decays exactly over a step,
  whatever the step size. Voltage and current decay as the charge drains; the bed heats.
* pwm_source.png: a 200 Hz PWM source of 50 mV, duty 0.3, drives the same bed.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
# where a run writes by default: ignored by git, so a run never overwrites the tracked PNGs beside
# this script (the figures fmu_src/README.md describes)
OUT = HERE / "out"
sys.path.insert(0, str(ROOT / "fmu_src"))
import testing  # noqa: E402  (fmu_src/testing.py: build_once, Slave)


def build_source(folder) -> Path:
    from pythonfmu import FmuBuilder

    return Path(FmuBuilder.build_FMU(HERE / "granucond_example_power_electronics.py",
                                     dest=Path(folder) / "PowerElectronics.fmu"))


def cosimulate(bed_fmu, source_fmu, mode, t_end, h, **source_params):
    """Run both FMUs to t_end with communication step h; returns a dict of time series."""
    bed = testing.Slave(bed_fmu, f"bed{mode}")
    src = testing.Slave(source_fmu, f"source{mode}")
    rows = {k: [] for k in ("t", "V", "V_c", "I", "R", "P", "T_mean", "T_max", "E")}
    try:
        bed.init(scene_file=str(HERE / "bed.toml"))
        src.init(mode=mode, **source_params)
        t = 0.0
        while True:
            src.set(G=bed["Y_lid_lid"])  # the bed's dI/dV: the source solves the port at once
            bed.set(**{"lid.voltage": src["V"]})
            I = bed["lid.current"]
            src.set(I=I)
            for k, v in (("t", t), ("V", src["V"]), ("V_c", src["V_c"]), ("I", I),
                         ("R", bed["electric_resistance"]), ("P", bed["joule_power"]),
                         ("T_mean", bed["temperature_mean"]), ("T_max", bed["temperature_max"]),
                         ("E", src["E"])):
                rows[k].append(v)
            if t >= t_end - 1e-12:
                break
            bed.step(h)
            src.step(h)
            t += h
        errors = bed.errors() + src.errors()
        if errors:
            raise RuntimeError("\n".join(errors))
    finally:
        bed.close()
        src.close()
    return rows


def plot(rows, title, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = [1e3 * x for x in rows["t"]]
    fig, ax = plt.subplots(3, 1, figsize=(7, 8), sharex=True)
    ax[0].plot(t, [1e3 * v for v in rows["V"]], label="terminal V (lid)")
    if any(rows["V_c"]):
        ax[0].plot(t, [1e3 * v for v in rows["V_c"]], "--", label="bank V_c")
    ax[0].set_ylabel("voltage [mV]")
    ax[0].legend(loc="best", fontsize=8)
    ax[0].set_title(title)
    ax[1].plot(t, rows["I"], color="C3", label="bed current [A] (left axis)")
    ax[1].set_ylabel("bed current [A]")
    ax1b = ax[1].twinx()
    ax1b.plot(t, rows["P"], color="C2", lw=0.8, label="Joule power in the bed [W] (right axis)")
    ax1b.set_ylabel("Joule power [W]", color="C2")
    # one legend for both axes of the panel (a twin axis has its own lines)
    lines = ax[1].get_lines() + ax1b.get_lines()
    ax[1].legend(lines, [ln.get_label() for ln in lines], loc="best", fontsize=8)
    ax[2].plot(t, rows["T_mean"], label="mean")
    ax[2].plot(t, rows["T_max"], label="max")
    ax[2].set_ylabel("particle temperature [K]")
    ax[2].set_xlabel("time [ms]")
    ax[2].legend(loc="best", fontsize=8)
    for a in ax:
        a.grid(True, alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", default=str(OUT),
                   help="folder of the PNGs (default: examples/cosim/out/, ignored by git)")
    p.add_argument("--h", type=float, default=2.5e-4, help="communication step [s]")
    p.add_argument("--t-end", type=float, default=0.1,
                   help="end of the capacitor discharge [s]; the PWM run lasts half of it")
    a = p.parse_args(argv)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        bed_fmu = testing.build_once(tmp, HERE / "bed.toml")
        src_fmu = build_source(tmp)
        cap = cosimulate(bed_fmu, src_fmu, 0, a.t_end, a.h, C=500.0, V0=0.2, R_series=2e-5)
        plot(cap, "500 F bank at 0.2 V discharging through the bed (20 uOhm series)",
             out / "capacitor_discharge.png")
        pwm = cosimulate(bed_fmu, src_fmu, 1, a.t_end / 2, a.h / 2, V_pwm=0.05, f_pwm=200.0, duty=0.3,
                         R_series=2e-5)
        plot(pwm, "200 Hz PWM source, 50 mV, duty 0.3", out / "pwm_source.png")
    E_bank = 0.5 * 500.0 * (0.2 ** 2 - cap["V_c"][-1] ** 2)
    print(f"capacitor: V_c {cap['V_c'][0]:.3f} -> {cap['V_c'][-1]:.4f} V, I {cap['I'][0]:.0f} -> "
          f"{cap['I'][-1]:.1f} A, bank gave {E_bank:.2f} J, the bed took {cap['E'][-1]:.2f} J, "
          f"T_mean {cap['T_mean'][0]:.2f} -> {cap['T_mean'][-1]:.2f} K")
    print(f"pwm: T_mean {pwm['T_mean'][0]:.2f} -> {pwm['T_mean'][-1]:.2f} K, T_max "
          f"{pwm['T_max'][-1]:.2f} K")
    print(f"wrote {out / 'capacitor_discharge.png'} and {out / 'pwm_source.png'}")
    return cap, pwm


if __name__ == "__main__":
    main()
