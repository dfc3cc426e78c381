"""`python -m validation.report [-o DIR] [--full] [--big]`: the speed-against-error report.

Writes DIR/report.md (markdown tables) and PNG plots:

1. cross-check table (the fast subset, or --full) and the hard cases
2. each solver and tolerance: time against the potential error to the longdouble reference, on a
   settled-like bed, a two-material bed (contrast 1e6) and a 2e4-particle FCC bed
   (solvers_*.png)
3. ngspice scaling: time against nodes per network family, with the fitted exponent (scaling.png)
4. GranuCond against ngspice in time at equal accuracy: for each network of 3., the fastest
   GranuCond solver/tolerance whose error to the reference is at most ngspice's (equal_accuracy.png)
5. DEM-dependent parts (a separate section): skin_distance against the number of solves and the
   mesh-current error over a compaction run, DEM time step and softened Young's modulus with and
   without the area correction against the stiff reference. If it cannot run or raises, the
   section says FAILED and why.
6. ngspice co-simulation (validation/ngspice_cosim.py): GranuCond.fmu inside a capacitor-bank
   pulse and a buck converter, against the monolithic ngspice transient (error against the
   communication step, explicit and implicit coupling, fitted orders), and the energy balance of
   a compacting bed (ngspice_cosim_*.png). FAILED and why when it cannot run.
7. FMI Compliance Checker (validation/fmu_conformance.py): the default and a --scene FMU at
   several communication steps, the checker's summaries and its outputs against fmpy's; skipped
   (saying where to get the checker) when there is none.

Times are wall-clock seconds on this machine (GranuCond: the best of 3 runs of assembly + solver
setup + solve; ngspice: one shared-library run incl. loading the netlist).
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

from granucond_fmu.spice import netlist, ngspice as spice
from granucond_fmu.electrics.system import ElectricSystem
from granucond_fmu.errors import GranuCondError, SolverError
from granucond_fmu.solvers import registry

from . import cases, compare, crosscheck, hard, reference, scaling

SOLVERS = registry.available()  # every registered solver installed here (a new backend too)
TOLS = (1e-4, 1e-6, 1e-8, 1e-10, 1e-12)
MAXITER = 3000  # CG on a 1e5 chain would need ~n iterations: beyond this it counts as not converged


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def gc_point(case, solver, tol, ref, repeats=3):
    """(best time [s], dV/span to the reference, iterations, converged) of one configuration."""
    best, st, ok = np.inf, None, True
    for _ in range(repeats):
        t = time.perf_counter()
        try:
            st = ElectricSystem(case.net, case.kinds, solver=solver, tol=tol,
                                maxiter=MAXITER).solve(case.values)
        except SolverError as e:
            st, ok = e.result, False
        best = min(best, time.perf_counter() - t)
        if best > 1.0:
            break  # slow configurations: one run is precise enough
    g = ref["grounded"]
    dv = float(np.max(np.abs(st.potential[g] - ref["phi"][g]))) / ref["span"]
    return best, dv, st.iterations, ok


def solver_sweep(case, log=print, solvers=SOLVERS):
    exact = (case.analytic or {}).get("phi")
    ref = reference.solve(case.net, case.kinds, case.values, phi_exact=exact)
    rows = []
    for solver in solvers:
        for tol in (TOLS if solver != "direct" else (1e-7, 1e-12)):
            t, dv, it, ok = gc_point(case, solver, tol, ref)
            rows.append(dict(solver=solver, tol=tol, t=t, dv=dv, it=it, ok=ok))
            log(f"    {case.name:<36} {solver:<10} tol {tol:.0e}  {t:.4f} s  dV {dv:.1e}  "
                f"{it} it{'' if ok else ' (not converged)'}")
    return ref, rows


def equal_accuracy(case, log=print):
    """ngspice's error and time on `case`, and the fastest GranuCond configuration at least as
    accurate."""
    # CG on a 1D chain needs ~n iterations (measured: cg_jacobi on 1e5 nodes does not converge in
    # 3000, and takes minutes); the chain family is swept with the direct solver only
    solvers = ("direct",) if case.family == "chain" else SOLVERS
    ref, rows = solver_sweep(case, log=lambda *_: None, solvers=solvers)
    nl = netlist.build_netlist(case.net, case.kinds, case.values)
    res = spice.run(nl.text, "shared")
    phi, mphi, *_ = compare.spice_state(case, nl, res)
    g = ref["grounded"]
    dv_ng = float(np.max(np.abs(phi[g] - ref["phi"][g]))) / ref["span"]
    ok = [r for r in rows if r["dv"] <= max(dv_ng, 1e-15) and r["ok"]]
    best = min(ok, key=lambda r: r["t"]) if ok else min(rows, key=lambda r: r["dv"])
    out = dict(case=case.name, nodes=case.net.n_nodes, t_ng=res.seconds, dv_ng=dv_ng,
               t_gc=best["t"], dv_gc=best["dv"],
               gc=f"{best['solver']} tol {best['tol']:.0e}" + ("" if ok else " (*)"))
    log(f"    {case.name:<36} ngspice {res.seconds:.3f} s dV {dv_ng:.1e} | GranuCond "
        f"{out['gc']} {best['t']:.4f} s dV {best['dv']:.1e}")
    return out


# --------------------------------------------------------------------------------------------------
def _section(module: str, name: str, title: str, outdir, log) -> str:
    """The report section written by validation/<module>.py's run(outdir, log); when it cannot run
    or raises, the section says FAILED and why (the sections before it stay in the report)."""
    import importlib

    try:
        return importlib.import_module(f"{__package__}.{module}").run(outdir, log=log)
    except Exception as e:  # written into the report as a failure instead of losing the report
        msg = f"{type(e).__name__}: {e}"
        log(f"{name} section FAILED: {msg}")
        return f"## {title}\n\nFAILED: `{msg}`\n"


def dem_section(outdir, log=print) -> str:
    """The DEM-dependent experiments (see validation/dem_report.py)."""
    return _section("dem_report", "DEM", "DEM-dependent parts", outdir, log)


def cosim_section(outdir, log=print) -> str:
    """The ngspice co-simulation section (validation/ngspice_cosim.py): FAILED and why when it
    cannot run (no shared library, no FMU build) or raises."""
    return _section("ngspice_cosim", "ngspice co-simulation", "ngspice co-simulation", outdir,
                    log)


def conformance_section(outdir, log=print) -> str:
    """The FMI Compliance Checker section (validation/fmu_conformance.py): skipped without a
    checker, FAILED and why when it raises."""
    return _section("fmu_conformance", "FMI Compliance Checker", "FMI Compliance Checker",
                    outdir, log)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m validation.report", description=__doc__)
    p.add_argument("-o", "--output", default="validation_report", help="output directory")
    p.add_argument("--full", action="store_true", help="the full cross-check suite (minutes)")
    p.add_argument("--big", action="store_true", help="larger ngspice scaling points (FCC 2000)")
    p.add_argument("--no-dem", action="store_true", help="leave out the DEM section")
    p.add_argument("--no-cosim", action="store_true",
                   help="leave out the ngspice co-simulation section")
    p.add_argument("--no-conformance", action="store_true",
                   help="leave out the FMI Compliance Checker section")
    a = p.parse_args(argv)
    out = a.output
    os.makedirs(out, exist_ok=True)
    plt = _plt()
    md = ["# GranuCond validation report", "",
          f"ngspice runner: shared library {spice.shared_library_path()}; "
          f"{os.cpu_count()} cores; all times measured by this run.", ""]
    try:
        print("1. cross-check")
        results, hard_results = crosscheck.run(a.full, "shared")
        md += ["## 1. Cross-check against ngspice and the high-precision reference", "",
               "dV: max potential error / span; dI: max contact-current error / max contact "
               "current; dIm: mesh-current error / max mesh current; P: each tool's power "
               "balance. GC = GranuCond (direct, tolerance 1e-12), ng = ngspice; both against "
               "the longdouble reference (exact series sums on chains). Thresholds: "
               "validation/compare.py.", "", compare.table(results), ""]
        notes = [f"- {r.name}: {r.known}" for r in results if r.known]
        if notes:
            md += ["Known failures:", ""] + notes + [""]
        md += ["### Hard cases", "", hard.table(hard_results), ""]

        print("2. solvers and tolerances")
        md += ["## 2. Each solver and tolerance: time against error", "",
               "Error = max |phi - phi_ref| / span against the longdouble reference; time = "
               "assembly + setup + solve, best of 3.", ""]
        sweep_cases = [cases.settled(2000), cases.settled(2000, contrast=1e6),
                       cases.fcc(20_000, jitter=0.3e-6)]
        for c in sweep_cases:
            ref, rows = solver_sweep(c)
            md += [f"### {c.name} ({c.net.n_nodes} nodes, {c.net.n_edges} contacts)", "",
                   "| solver | tolerance | time [s] | iterations | dV/span | converged |",
                   "|---|---|---|---|---|---|"]
            md += [f"| {r['solver']} | {r['tol']:.0e} | {r['t']:.4f} | {r['it']} | "
                   f"{r['dv']:.1e} | {'yes' if r['ok'] else 'no'} |" for r in rows]
            md.append("")
            fig, ax = plt.subplots(figsize=(5.5, 4))
            for s in SOLVERS:
                rr = [r for r in rows if r["solver"] == s]
                ax.loglog([max(r["dv"], 1e-17) for r in rr], [r["t"] for r in rr], "o-", label=s)
            ax.set_xlabel("max potential error / span")
            ax.set_ylabel("time [s]")
            ax.set_title(c.name)
            ax.legend()
            ax.grid(True, which="both", alpha=0.3)
            fn = "solvers_" + "".join(ch if ch.isalnum() else "_" for ch in c.name) + ".png"
            fig.tight_layout()
            fig.savefig(os.path.join(out, fn), dpi=110)
            plt.close(fig)
            md += [f"![{c.name}]({fn})", ""]

        print("3. ngspice scaling")
        sc = scaling.run(a.big)
        md += ["## 3. ngspice scaling", "",
               "ngspice 39 (Sparse 1.3) against GranuCond's direct solve on the same network; "
               "exponent: least-squares slope of log t_ngspice against log nodes (points >= "
               "0.05 s).", "", scaling.table(sc), ""]
        fig, ax = plt.subplots(figsize=(6, 4.5))
        for fam, d in sc.items():
            n = [q["nodes"] for q in d["points"]]
            l, = ax.loglog(n, [q["t_ng"] for q in d["points"]], "o-",
                           label=f"ngspice {fam} (n^{d['slope']:.1f})" if d["slope"] else fam)
            ax.loglog(n, [q["t_gc"] for q in d["points"]], "x--", color=l.get_color())
        ax.set_xlabel("nodes")
        ax.set_ylabel("time [s] (o ngspice, x GranuCond direct)")
        ax.legend(fontsize=7)
        ax.grid(True, which="both", alpha=0.3)
        fig.tight_layout()
        fig.savefig(os.path.join(out, "scaling.png"), dpi=110)
        plt.close(fig)
        md += ["![scaling](scaling.png)", ""]

        print("4. equal accuracy")
        eq = []
        for fam, builders in scaling.families(False):
            for b in builders[-2:]:
                eq.append(equal_accuracy(b()))
        md += ["## 4. GranuCond against ngspice at equal accuracy", "",
               "For each network: ngspice's error to the reference, and the fastest GranuCond "
               "solver/tolerance whose error is at most that; (*): no configuration was, the most "
               "accurate one is shown (both at rounding level).", "",
               "| network | nodes | ngspice [s] | ngspice dV/span | GranuCond config | "
               "GranuCond [s] | GranuCond dV/span | speed-up |", "|---|---|---|---|---|---|---|---|"]
        md += [f"| {q['case']} | {q['nodes']} | {q['t_ng']:.3f} | {q['dv_ng']:.1e} | {q['gc']} | "
               f"{q['t_gc']:.4f} | {q['dv_gc']:.1e} | {q['t_ng'] / q['t_gc']:.0f} |" for q in eq]
        md.append("")
        fig, ax = plt.subplots(figsize=(5.5, 4))
        ax.loglog([q["nodes"] for q in eq], [q["t_ng"] for q in eq], "o", label="ngspice")
        ax.loglog([q["nodes"] for q in eq], [q["t_gc"] for q in eq], "x",
                  label="GranuCond (at ngspice's accuracy or better)")
        ax.set_xlabel("nodes")
        ax.set_ylabel("time [s]")
        ax.legend(fontsize=8)
        ax.grid(True, which="both", alpha=0.3)
        fig.tight_layout()
        fig.savefig(os.path.join(out, "equal_accuracy.png"), dpi=110)
        plt.close(fig)
        md += ["![equal accuracy](equal_accuracy.png)", ""]

        print("5. DEM-dependent parts")
        md.append(dem_section(out) if not a.no_dem else "## DEM-dependent parts\n\nleft out "
                  "(--no-dem)\n")

        print("6. ngspice co-simulation")
        md.append(cosim_section(out) if not a.no_cosim else "## ngspice co-simulation\n\n"
                  "left out (--no-cosim)\n")

        print("7. FMI Compliance Checker")
        md.append(conformance_section(out) if not a.no_conformance else "## FMI Compliance "
                  "Checker\n\nleft out (--no-conformance)\n")
    except GranuCondError as e:
        print(f"validation.report: error: {e}", file=sys.stderr)
        return 2
    with open(os.path.join(out, "report.md"), "w") as fh:
        fh.write("\n".join(md) + "\n")
    print(f"written {out}/report.md and its PNG plots")
    return 0


if __name__ == "__main__":
    sys.exit(main())
