"""The bed inside an ngspice circuit: GranuCond.fmu co-simulated with ngspice's shared library.

    python examples/ngspice_cosim/run_ngspice_cosim.py [--out DIR] [--scheme implicit|explicit]
                                                       [--steps-per-tau N]
    (default examples/ngspice_cosim/out/, ignored by git)

Two circuits of validation/ngspice_cosim.py, each with the 500-sphere bed (resistivity 1.6e-5
Ohm m, ~19 mOhm; heat transfer from 293.15 K, no bath) as GranuCond.fmu:

* pulse.png: a 10 mF bank at 50 V discharging through a switch (closing at 0.1 ms) and a 10 uH
  inductor (5 mOhm ESR) into the bed, 2.2 mF at the press terminals: bed current, voltage, the
  energy delivered and the bed's temperature.
* buck.png: a 12 V, 20 kHz buck converter (duty 0.15, L = 10 uH, C = 2.2 mF) feeding the bed,
  communication step T/100 = 0.5 us (it resolves the switching ripple).

Requires ngspice's shared library (apt-get install -y ngspice libngspice0).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
OUT = HERE / "out"
sys.path.insert(0, str(ROOT))
from validation import ngspice_cosim as nc


def run_circuit(fmu, scene, circuit, h, t_end, scheme):
    """(CosimResult, temperatures_mean [K] at the communication points) of one co-simulation."""
    bed = nc.FMUBed(fmu, scene, name=f"bed_{abs(hash(circuit)) % 10000}")
    temps = []
    step = bed.step

    def stepping(t, hh):
        temps.append(bed["temperature_mean"])
        step(t, hh)

    bed.step = stepping
    try:
        r = nc.cosim(circuit, bed, scheme, h, t_end, min(h, nc.pulse_tau() / 3000))
        temps.append(bed["temperature_mean"])
    finally:
        bed.close()
    return r, temps


def plot(r, temps, title, path):
    plt = nc._plt()
    c = r.circuit
    fig, ax = plt.subplots(4, 1, figsize=(7, 9), sharex=True)
    ax[0].plot(1e3 * c.time, c["vsense#branch"], "C0", label="bed current (ngspice)")
    ax[0].set_ylabel("current [A]")
    ax[1].plot(1e3 * c.time, c["bt"], "C1", label="bed voltage (ngspice)")
    ax[1].set_ylabel("voltage [V]")
    ax[2].plot(1e3 * r.t, r.E_circuit, "C0", label="delivered: int V I dt (circuit)")
    ax[2].plot(1e3 * r.t, r.E_bed, "C3--", label="Joule heat: sum P h (GranuCond)")
    ax[2].set_ylabel("energy [J]")
    ax[3].plot(1e3 * r.t[:len(temps)], temps, "C2", label="mean particle temperature")
    ax[3].set_ylabel("temperature [K]")
    ax[3].set_xlabel("time [ms]")
    ax[0].set_title(title)
    for a in ax:
        a.grid(True, alpha=0.3)
        a.legend(fontsize=8, loc="best")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", default=str(OUT), help="folder of the PNGs (default: "
                   "examples/ngspice_cosim/out/, ignored by git)")
    p.add_argument("--scheme", default="implicit", choices=("implicit", "explicit"))
    p.add_argument("--steps-per-tau", type=float, default=100.0,
                   help="communication steps per tau = sqrt(L C) = 316 us of the pulse")
    p.add_argument("--t-end", type=float, default=3e-3, help="end of both runs [s]")
    a = p.parse_args(argv)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    results = {}
    with tempfile.TemporaryDirectory() as tmp:
        fmu, scene = nc.static_bed_fmu(tmp, heat=True)
        h = nc.pulse_tau() / a.steps_per_tau
        r, T = run_circuit(fmu, scene, nc.pulse_circuit(), h, a.t_end, a.scheme)
        plot(r, T, f"10 mF / 50 V pulse into GranuCond.fmu ({a.scheme}, h = {1e6 * h:.2f} us)",
             out / "pulse.png")
        results["pulse"] = (r, T)
        hb = 1.0 / nc.BUCK["f"] / 100
        r, T = run_circuit(fmu, scene, nc.buck_circuit(), hb, a.t_end, a.scheme)
        plot(r, T, f"12 V buck converter into GranuCond.fmu ({a.scheme}, h = {1e6 * hb:.2f} us)",
             out / "buck.png")
        results["buck"] = (r, T)
    for name, (r, T) in results.items():
        print(f"{name}: peak bed current {abs(r.circuit['vsense#branch']).max():.1f} A, energy "
              f"delivered {r.E_circuit[-1]:.4f} J (GranuCond's Joule heat {r.E_bed[-1]:.4f} J), "
              f"mean temperature {T[0]:.2f} -> {T[-1]:.2f} K")
    print(f"wrote {out / 'pulse.png'} and {out / 'buck.png'}")
    return results


if __name__ == "__main__":
    main()
