"""`granucond bench electrics`: network build and solver cost on a perturbed FCC bed between plates.

Prints, for each solver, setup and solve seconds, iterations and the largest potential error against
a reference (a direct solve while it is affordable, else CG-AMG at 1e-13), relative to the voltage
span; the network build (contacts, conductances, assembly); the peak resident memory; and, as the
baseline run in the same process, pyamg's smoothed aggregation with CG at the same tolerance.
Figures only, never assertions.
"""

from __future__ import annotations

import json
import resource
import sys
import time

import numpy as np


def _peak_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def _pyamg_baseline(system, b, tol, maxiter, span):
    import pyamg
    import scipy.sparse as sp

    A = system.A
    s = 1.0 / np.sqrt(A.diagonal())
    t = time.perf_counter()
    As = (sp.diags(s) @ A @ sp.diags(s)).tocsr()
    ml = pyamg.smoothed_aggregation_solver(As, max_coarse=500)
    setup = time.perf_counter() - t
    res = []
    t = time.perf_counter()
    # pyamg's own stopping rule: ||r|| / ||b|| of the scaled system
    y = ml.solve(s * b, tol=tol, accel="cg", maxiter=maxiter, residuals=res)
    solve = time.perf_counter() - t
    return s * y, setup, solve, len(res) - 1


def run(n: int, solver: str = "all", tol: float = 1e-7, contrast: float = 1.0, log=print) -> dict:
    """Benchmark figures (dict) for a bed of about n spheres."""
    from granucond_fmu.solvers import registry as solvers
    from granucond_fmu.electrics.system import ElectricSystem
    from granucond_fmu.gallery import fcc_bed
    from granucond_fmu.network.build import build_network

    t = time.perf_counter()
    scene = fcc_bed(n, contrast=contrast, fraction_b=0.3)
    t_scene = time.perf_counter() - t
    t0 = time.perf_counter()
    net = build_network(scene)
    t_net = time.perf_counter() - t0
    system = ElectricSystem(net, ["voltage", "voltage"], tol=tol)
    t_build = time.perf_counter() - t0
    values = np.array([0.0, 1.0])
    b = system.rhs(values)
    span = 1.0
    out = {"particles": int(len(scene.particles.radius)), "unknowns": int(system.n_unknowns),
           "contacts": int(net.n_edges), "contrast": contrast, "tolerance": tol,
           "scene_seconds": round(t_scene, 4), "network_seconds": round(t_net, 4),
           "assembly_seconds": round(system.assembly_seconds, 4),
           "network_build_seconds": round(t_build, 4), "peak_rss_mb_after_build": round(_peak_mb()),
           "direct_backend": solvers.direct_backend(), "solvers": {}}
    log(f"bed: {out['particles']} spheres, {out['contacts']} contacts, {system.n_unknowns} "
        f"unknowns; network {t_net:.3f} s + assembly {system.assembly_seconds:.3f} s")
    names = list(solvers.SOLVERS) if solver == "all" else [solver]
    direct_ok = system.n_unknowns <= solvers.direct_limit()
    if not direct_ok and "direct" in names and solver == "all":
        names.remove("direct")
    # reference potentials
    if direct_ok:
        ref_solver = solvers.make("direct", system.A)
        ref, _ = ref_solver.solve(b, atol=0.0, maxiter=1)
        out["reference"] = f"direct ({solvers.direct_backend()})"
    else:
        ref_s = solvers.make("cg_amg", system.A)
        ref, info = ref_s.solve(b, None, atol=1e-13 * span, maxiter=2000)
        out["reference"] = f"cg_amg to 1e-13 ({info.iterations} iterations)"
    for name in names:
        t = time.perf_counter()
        s = solvers.make(name, system.A)
        setup = time.perf_counter() - t
        t = time.perf_counter()
        x, info = s.solve(b, None, atol=tol * span, maxiter=20000)
        solve = time.perf_counter() - t
        err = float(np.max(np.abs(x - ref))) / span
        row = {"setup_seconds": round(setup, 4), "solve_seconds": round(solve, 4),
               "iterations": int(info.iterations), "converged": bool(info.converged),
               "error": err, "peak_rss_mb": round(_peak_mb()),
               "build_plus_solve_seconds": round(t_build + setup + solve, 4)}
        if name == "cg_amg":
            row["levels"] = int(s.amg.n_levels)
            row["operator_complexity"] = round(float(s.amg.operator_complexity), 3)
        out["solvers"][name] = row
        log(f"  {name:<10} setup {setup:8.3f} s  solve {solve:8.3f} s  {info.iterations:6d} it  "
            f"error {err:.2e} of span  peak {row['peak_rss_mb']} MB")
        del s
    x, setup, solve, its = _pyamg_baseline(system, b, tol, 20000, span)
    err = float(np.max(np.abs(x - ref))) / span
    out["baseline_pyamg_sa"] = {"setup_seconds": round(setup, 4), "solve_seconds": round(solve, 4),
                                "iterations": its, "error": err}
    log(f"  {'pyamg SA':<10} setup {setup:8.3f} s  solve {solve:8.3f} s  {its:6d} it  "
        f"error {err:.2e} of span  (baseline, same process)")
    if "cg_amg" in out["solvers"]:
        ours = out["solvers"]["cg_amg"]
        ratio = (setup + solve) / (ours["setup_seconds"] + ours["solve_seconds"])
        out["speedup_cg_amg_vs_pyamg_sa"] = round(ratio, 3)
        log(f"  cg_amg is {ratio:.2f}x pyamg SA (setup + solve); network build + cg_amg = "
            f"{ours['build_plus_solve_seconds']:.3f} s")
    out["peak_rss_mb"] = round(_peak_mb())
    return out


def main(args) -> int:
    if args.what != "electrics":
        raise SystemExit(f"unknown benchmark {args.what!r}")
    log = (lambda *a: print(*a, file=sys.stderr)) if args.json else print
    out = run(args.particles, args.solver, args.tol, args.contrast, log=log)
    if args.json:
        print(json.dumps(out))
    return 0
