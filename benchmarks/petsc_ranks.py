"""Solver petsc on 1 and 2 MPI ranks against cg_amg, through `granucond solve` as a user runs it.

    python benchmarks/petsc_ranks.py [--particles 100000] [--contrast 1e12] [--repeat 2] [--markdown FILE]

Writes the test bed of tests/solvers/test_petsc.py (an FCC bed, 30 % of the spheres at rho_Cu / contrast,
a floating pair beside it) at the size asked, then alternates `granucond solve --solver cg_amg`,
`--solver petsc` and `mpirun -np 2 granucond solve --solver petsc` (Open MPI's mpirun, found by
solvers.petsc_mpi.openmpi_launcher; as root with its two variables) `repeat` times, printing the solver setup and solve times [s] from --json, the
iterations, the error estimate and R, and the ratios to cg_amg of the same round. Needs the `mpi`
extra (README, "PETSc/hypre over MPI").
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "solvers"))

import test_petsc  # the bed writer of the tests (after the path above)

from granucond_fmu.bench import report
from granucond_fmu.solvers.petsc_mpi import OPENMPI_INSTALL, openmpi_launcher


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--particles", type=int, default=100_000,
                    help="spheres of the test bed (default 100000)")
    ap.add_argument("--contrast", type=float, default=1e12,
                    help="resistivity contrast of the second material (default 1e12)")
    ap.add_argument("--tolerance", type=float, default=1e-7,
                    help="relative tolerance of the solvers (default 1e-7)")
    ap.add_argument("--repeat", type=int, default=2, help="rounds of the three commands (default 2)")
    report.markdown_option(ap, "`petsc-ranks`")
    a = ap.parse_args()
    report.check_writable(a.markdown, "petsc-ranks")
    run_info = report.Run()
    rows = []
    # Open MPI's launcher (Debian's PETSc links Open MPI): with the lammps extra the first
    # `mpirun` on PATH is MPICH's hydra, which rejects --oversubscribe
    mpirun = openmpi_launcher()
    if mpirun is None:
        print(f"no Open MPI mpirun: {OPENMPI_INSTALL}", file=sys.stderr)
        return 2
    folder = Path(tempfile.mkdtemp(prefix="granucond_petsc_"))
    scene = test_petsc.write_bed(folder, contrast=a.contrast, n=a.particles, tol=a.tolerance)
    env = dict(os.environ, OMPI_ALLOW_RUN_AS_ROOT="1", OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1")
    solve = [sys.executable, "-m", "granucond_fmu.cli", "solve", str(scene), "--json"]
    runs = {"cg_amg": [*solve, "--solver", "cg_amg"],
            "petsc 1 rank": [*solve, "--solver", "petsc"],
            "petsc 2 ranks": [mpirun, "--oversubscribe", "-np", "2", *solve, "--solver", "petsc"]}
    print(f"bed: {scene}, contrast {a.contrast:g}, tolerance {a.tolerance:g}; load "
          f"{os.getloadavg()[0]:.2f}")
    for k in range(a.repeat):
        base = None
        for label, cmd in runs.items():
            p = subprocess.run(cmd, capture_output=True, text=True, env=env, check=False)
            if p.returncode != 0:
                print(f"{label}: failed: {p.stderr.strip().splitlines()[-1:]}")
                continue
            d = test_petsc._json_of(p.stdout)
            t, s = d["timings"], d["solver"]
            total = t["solver_setup"] + t["solve"]
            base = total if label == "cg_amg" else base
            ratio = f"  {total / base:.2f} x cg_amg" if base else ""
            rows.append([k + 1, label, s["unknowns"], f"{t['solver_setup']:.3f}",
                         f"{t['solve']:.3f}", s["iterations"], f"{s['error_estimate']:.1e}",
                         f"{d['electric_resistance']:.10g}", f"{total / base:.2f}" if base else ""])
            print(f"round {k + 1}  {label:<14} {s['unknowns']} unknowns  setup "
                  f"{t['solver_setup']:.3f} s  solve {t['solve']:.3f} s  {s['iterations']} it  "
                  f"estimate {s['error_estimate']:.1e}  R {d['electric_resistance']:.10g} Ohm"
                  + ratio, flush=True)
    print(f"load {os.getloadavg()[0]:.2f}")
    report.write_all(a.markdown, "petsc-ranks", run_info, report.table(
        ["round", "solver", "unknowns", "setup s", "solve s", "iterations", "error estimate",
         "R Ohm", "time / cg_amg's"], rows))
    return 0


if __name__ == "__main__":
    sys.exit(report.script_main(main))
