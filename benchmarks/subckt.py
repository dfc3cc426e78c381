"""Sizes, ngspice times and agreement of the bed's SPICE subcircuit, full and reduced (prints,
never asserts; the subcircuit table of docs/spice.md).

    python benchmarks/subckt.py [--no-static-bed] [--markdown FILE]

* the default scene and the 2048-sphere static bed (gallery.write_static_bed) through
  `granucond netlist SCENE --subckt BED -o FILE [--reduced]`: file bytes, the ngspice `.op` of
  `.include FILE / X1 0 top BED / V1 top 0 DC 1` (wall time), its resistance against
  `granucond solve`'s;
* the cases of tests/spice/test_netlist_subckt.py: 2 electrodes (FCC 300) against the solve, 3 electrodes
  (FCC 300 + a side plate, contrast 1 and 1e12) against Simulation.port_conductances(), and the
  hand-made 1e12-contrast network against exact rational arithmetic.
"""

import argparse
import importlib.util
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from granucond_fmu import gallery
from granucond_fmu.bench import report
from granucond_fmu.scene import load_scene
from granucond_fmu.simulation import Simulation
from granucond_fmu.spice import netlist, ngspice as spice

# the test module's cases and ngspice helpers, one definition
_spec = importlib.util.spec_from_file_location(
    "test_netlist_subckt",
    Path(__file__).resolve().parent.parent / "tests" / "spice" / "test_netlist_subckt.py")
T = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(T)


def cli_file(scene, out, reduced):
    args = ["granucond", "netlist", *([str(scene)] if scene else []), "--subckt", "BED", "-o",
            str(out), *(["--reduced"] if reduced else [])]
    subprocess.run(args, capture_output=True, check=True)
    return out.stat().st_size


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--no-static-bed", action="store_true",
                   help="skip the 2048-sphere bed (its full form takes ngspice tens of seconds)")
    report.markdown_option(p, "`subckt`")
    a = p.parse_args(argv)
    report.check_writable(a.markdown, "subckt")
    run_info = report.Run()
    rows = []  # bed, form, file, ngspice .op, agreement

    def row(*cells):
        rows.append(list(cells))
        print("  ".join(str(c) for c in cells), flush=True)

    print(f"load average before: {os.getloadavg()[0]:.2f}")
    d = Path(tempfile.mkdtemp())
    for reduced in (False, True):
        n = cli_file(None, d / f"default{int(reduced)}.lib", reduced)
        row("default scene (exported at t = 0: no contact yet)", FORM[reduced], f"{n} bytes", "-",
            "both pins open")
    if not a.no_static_bed:
        scene = gallery.write_static_bed(d / "bed")
        R = Simulation(load_scene(scene)).solve().electric_resistance
        for reduced in (False, True):
            out = d / f"static{int(reduced)}.lib"
            n = cli_file(scene, out, reduced)
            t = time.perf_counter()
            I = -spice.run(f"b\n.include {out}\nX1 0 top BED\nV1 top 0 DC 1\n.op\n.end\n"
                           ).currents["v1"]
            row("static bed, 2048 spheres", FORM[reduced], f"{n} bytes",
                f"{time.perf_counter() - t:.2f} s", f"R {abs(1 / I / R - 1):.1e} off the solve")
    sim = Simulation(gallery.fcc_bed(300, jitter=2e-6, seed=2))
    R = sim.solve().electric_resistance
    for reduced in (False, True):
        I = T.pin_currents(netlist.build_subckt(sim, "BED", reduced=reduced), [0.0, 1.0])
        row("FCC 300, 2 pins", FORM[reduced], "", "", f"R {abs(1 / I[1] / R - 1):.1e} off the solve")
    for contrast in (1.0, 1e12):
        sim = Simulation(T.bed_with_side_electrode(300, contrast=contrast))
        Y = sim.port_conductances()
        for reduced in (False, True):
            Ys = T.spice_Y(netlist.build_subckt(sim, "BED", reduced=reduced))
            row(f"FCC 300 + side plate, contrast {contrast:g}", FORM[reduced], "", "",
                f"max abs(Y_ngspice - Y) / max abs(Y) {np.abs(Ys - Y).max() / np.abs(Y).max():.1e}")
    net = T.contrast_network()
    Ye = T.exact_Y(net)
    for reduced in (False, True):
        sc = netlist.build_subckt(net, "N", reduced=reduced)
        e = max(np.abs(T.pin_currents(sc, v) - Ye @ v).max() / np.abs(Ye @ v).max()
                for v in np.eye(3))
        row("hand-made network, contrast 1e12", FORM[reduced], "", "",
            f"pin currents {e:.1e} off exact arithmetic")
    print(f"load average after: {os.getloadavg()[0]:.2f}")
    report.write_all(a.markdown, "subckt", run_info,
                     report.table(["bed", "form", "file", "ngspice `.op`", "agreement"], rows))
    return 0


FORM = {False: "full", True: "reduced"}


if __name__ == "__main__":
    sys.exit(report.script_main(main))
