"""`granucond bench electrics`: network build and solver cost on a perturbed FCC bed between plates.

One run prints, on one matrix: the network build (contact search, conductances, assembly), and for
each solver asked for its setup and solve seconds, iterations, the peak resident memory of its
stage and the largest potential error against a reference, relative to the voltage span (a direct
solve while it is affordable, else CG-AMG run on to 1e-13 with the hierarchy it was timed with);
`petsc` with 1 rank in this process and with k > 1 ranks in Open MPI's `mpirun -np k`
(solvers.petsc_mpi.openmpi_launcher; a child process that builds the same bed and distributes the
rows, solvers.petsc_mpi), after this process has freed its arrays. Then the two ratios of issue 11: network build / (cg_amg setup + solve) and cg_amg /
serial PETSc (setup + solve). A solver whose estimated memory does not fit (the address-space
limit of `prlimit --as`, or the memory available) is skipped with a note, not run into the limit.
Figures only, never assertions.

Peak memory per stage is the kernel's high-water mark of the resident set (VmHWM), reset before
each stage by writing 5 to /proc/self/clear_refs: the figure of a stage includes everything still
held from the stages before it (the scene and network stay alive, as in a solve).
"""

from __future__ import annotations

import json
import os
import resource
import subprocess
import sys
import tempfile
import time

import numpy as np

# bytes per matrix entry (nnz of the reduced Laplacian) that a solver adds to what the build holds,
# measured at 1e6 spheres today (FCC, 12.7 entries per row), with a margin of about 1.3
# (cg_amg 28, petsc 61 B per entry at 1e6)
EXTRA_BYTES_PER_ENTRY = {"cg_amg": 40.0, "petsc": 80.0, "pyamg": 120.0, "cg_jacobi": 12.0,
                         "direct": 400.0}
# bytes per matrix entry of a whole bench child under mpirun (rank 0: bed, network, system and its
# rows of PETSc's matrix; each further rank: its rows and its part of BoomerAMG): 93 and 48 B per
# entry at 1e6 on 2 ranks, with a margin
MPI_BYTES_PER_ENTRY = {"rank0": 120.0, "other": 62.0}


def _status(key: str) -> float:
    """A field of /proc/self/status in bytes (VmHWM, VmRSS, VmSize); 0 where there is no /proc."""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith(key + ":"):
                    return float(line.split()[1]) * 1024.0
    except OSError:
        pass
    return 0.0


def _reset_peak(pid="self") -> None:
    """Reset the resident high-water mark of process `pid` (this one by default) to its current
    resident set (Linux clear_refs 5)."""
    try:
        with open(f"/proc/{pid}/clear_refs", "w") as f:
            f.write("5")
    except OSError:
        pass


def _peak_bytes() -> float:
    """The resident high-water mark since the last reset [B] (ru_maxrss where /proc is missing)."""
    return _status("VmHWM") or resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024.0


def memory_room() -> tuple[float, str]:
    """Bytes this process may still allocate, and what bounds them: the address-space limit
    (RLIMIT_AS, `prlimit --as`) less the address space in use, or the memory available."""
    room, why = np.inf, "no limit"
    soft, _ = resource.getrlimit(resource.RLIMIT_AS)
    if soft != resource.RLIM_INFINITY:
        room, why = soft - _status("VmSize"), f"address-space limit {soft / 1e9:.1f} GB"
    try:
        with open("/proc/meminfo") as f:
            avail = next(float(l.split()[1]) * 1024.0 for l in f if l.startswith("MemAvailable"))
        if avail < room:
            room, why = avail, f"{avail / 1e9:.1f} GB available"
    except (OSError, StopIteration):
        pass
    return room, why


def _gb(b: float) -> float:
    return round(b / 1e9, 3)


def _warm_up() -> float:
    """Build and solve a small bed with the parallel kernels (>= PARALLEL_MIN spheres), so that the
    timed stages measure work, not numba loading its cached machine code. Seconds."""
    from granucond_fmu.electrics.system import ElectricSystem
    from granucond_fmu.gallery import fcc_bed
    from granucond_fmu.network.build import build_network
    from granucond_fmu.solvers import registry as solvers

    t = time.perf_counter()
    system = ElectricSystem(build_network(fcc_bed(30000)), ["voltage", "voltage"])
    s = solvers.make("cg_amg", system.A)
    s.solve(system.rhs(np.array([0.0, 1.0])), None, atol=1e-7, maxiter=100)
    return time.perf_counter() - t


# resident bytes per sphere of the bench at its peak (cg_amg, FCC bed), measured at 1e6 today
PEAK_BYTES_PER_SPHERE = 900.0


def pretouch(nbytes: float) -> float:
    """Allocate and write nbytes [B] once, then free them; seconds taken.

    This VM pages idle guest memory out to its host (DAMON, action pageout); a first touch of such
    a page costs about 3 ms per MB (3.2 GB: 1.0-9.3 s, measured; the same allocation again in the
    same process 0.6 s). The stages would carry that cost at random; after this the kernel hands
    them pages that are resident again. On a machine without it this costs only the zeroing."""
    t = time.perf_counter()
    chunk = 1 << 27  # 128 MB pieces: never one huge array beside the bench's own peak
    held = []
    for _ in range(int(nbytes // chunk)):
        a = np.empty(chunk // 8)
        a.fill(1.0)
        held.append(a)
    del held
    return time.perf_counter() - t


def build_bed(n: int, contrast: float, log=print) -> tuple[dict, object]:
    """The bench bed of about n spheres and its Kirchhoff system, stage by stage: (figures, system)."""
    from granucond_fmu.electrics.system import ElectricSystem
    from granucond_fmu.gallery import fcc_bed
    from granucond_fmu.geometry.contacts import pair_contacts
    from granucond_fmu.network.build import build_network

    t = time.perf_counter()
    scene = fcc_bed(n, contrast=contrast, fraction_b=0.3)
    t_scene = time.perf_counter() - t
    p = scene.particles
    _reset_peak()
    t0 = time.perf_counter()
    pairs = pair_contacts(np.asarray(p.x, float), np.asarray(p.radius, float),
                          scene.periodic_cell())
    t_contacts = time.perf_counter() - t0
    t = time.perf_counter()
    net = build_network(scene, pairs=pairs)
    del pairs
    t_net = time.perf_counter() - t
    t = time.perf_counter()
    system = ElectricSystem(net, ["voltage", "voltage"])
    t_asm = time.perf_counter() - t
    t_build = time.perf_counter() - t0
    # what no solve of the bench reads: the centre distances (contact points) and the shape
    # factors (a resistivity update); 1 GB at 1e7 spheres. A Simulation keeps them.
    net.pd = net.s = net.f = None
    out = {"particles": len(p.radius), "unknowns": int(system.n_unknowns),
           "contacts": int(net.n_edges), "matrix_entries": int(system.A.nnz),
           "contrast": contrast, "scene_seconds": round(t_scene, 4),
           "contacts_seconds": round(t_contacts, 4), "conductances_seconds": round(t_net, 4),
           "assembly_seconds": round(t_asm, 4), "network_build_seconds": round(t_build, 4),
           "peak_gb_build": _gb(_peak_bytes())}
    log(f"bed: {out['particles']} spheres, {out['contacts']} contacts, {system.n_unknowns} "
        f"unknowns, {system.A.nnz} matrix entries (scene {t_scene:.2f} s, not in the build)")
    log(f"network build {t_build:.3f} s: contacts {t_contacts:.3f} s + conductances "
        f"{t_net:.3f} s + assembly {t_asm:.3f} s; peak {out['peak_gb_build']:.2f} GB")
    return out, system


def _pyamg_baseline(A, b, tol, maxiter):
    """pyamg's smoothed aggregation with its CG on the scaled system: (x, setup s, solve s, its)."""
    import pyamg
    import scipy.sparse as sp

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


def solver_names(solver: str, n_unknowns: int | None = None) -> list[str]:
    """The solvers of a comma list (registry.SOLVERS, `pyamg`, and `all` for every solver but
    petsc, plus pyamg), each once, in the order given; `all` leaves out direct above the direct
    limit when n_unknowns is known. Checked before any bed is built."""
    from granucond_fmu.solvers import registry as solvers

    names = []
    for k in (s.strip() for s in solver.split(",") if s.strip()):
        if k == "all":
            every = [j for j in solvers.SOLVERS if j != "petsc"] + ["pyamg"]
            if n_unknowns is not None and n_unknowns > solvers.direct_limit():
                every.remove("direct")
            names += [j for j in every if j not in names]
        elif k in solvers.SOLVERS or k == "pyamg":
            names += [k] if k not in names else []
        else:
            raise SystemExit(f"unknown solver {k!r}: choose from "
                             + ", ".join([*solvers.SOLVERS, "pyamg", "all"]))
    if not names:
        raise SystemExit(f"no solver in {solver!r}: give e.g. --solvers cg_amg,petsc")
    return names


def _fits(name: str, need: float, log) -> str | None:
    """None when `need` bytes fit, else the note of the skip."""
    room, why = memory_room()
    if need <= room:
        return None
    note = f"skipped: needs about {need / 1e9:.1f} GB more, {why} leaves {room / 1e9:.1f} GB"
    log(f"  {name:<18} {note}")
    return note


def _row(log, name, setup, solve, its, err, peak, extra=""):
    log(f"  {name:<18} setup {setup:8.3f} s  solve {solve:8.3f} s  {its:5d} it  error "
        f"{err:.2e} of span  peak {peak / 1e9:6.2f} GB{extra}")


def run(n: int, solver: str = "all", tol: float = 1e-7, contrast: float = 1.0, log=print,
        ranks=(1,), warm_up: bool = True) -> dict:
    """Benchmark figures (dict) for a bed of about n spheres (module docstring); solver: a comma
    list of solver names (registry.SOLVERS, and `pyamg` for pyamg's smoothed aggregation) or
    "all"; ranks: the rank counts of `petsc`."""
    from granucond_fmu.solvers import registry as solvers

    solver_names(solver)  # a bad name is refused before minutes of building
    out = {"tolerance": tol, "load_average": list(os.getloadavg()), "solvers": {}}
    if warm_up:
        out["warm_up_seconds"] = round(_warm_up(), 3)
        room, _ = memory_room()
        touch = min(PEAK_BYTES_PER_SPHERE * n, 0.8 * room)
        if touch > 1e8:
            sec = pretouch(touch)
            out["pretouch"] = {"gb": _gb(touch), "seconds": round(sec, 3)}
            log(f"pre-touched {touch / 1e9:.1f} GB in {sec:.2f} s (this VM pages idle memory out; "
                "see bench.electrics.pretouch)")
    bed, system = build_bed(n, contrast, log)
    out.update(bed)
    A = system.A
    b = system.rhs(np.array([0.0, 1.0]))
    span = 1.0
    nnz = A.nnz
    names = solver_names(solver, system.n_unknowns)
    direct_ok = system.n_unknowns <= solvers.direct_limit()
    ref = None
    if direct_ok:
        ref, _ = solvers.make("direct", A).solve(b, atol=0.0, maxiter=1)
        out["reference"] = f"direct ({solvers.direct_backend()})"
    elif "cg_amg" not in names:
        s = solvers.make("cg_amg", A)
        ref, info = s.solve(b, None, atol=1e-13 * span, maxiter=2000)
        out["reference"] = f"cg_amg to 1e-13 ({info.iterations} iterations)"
        del s
    # cg_amg first: its hierarchy gives the reference when no direct solve is affordable
    order = sorted(names, key=lambda k: k != "cg_amg")
    for name in order:
        if name == "petsc" and 1 not in ranks:
            continue
        if name == "petsc":
            from granucond_fmu.solvers import petsc as petsc_mod

            if not petsc_mod.installed():
                out["solvers"]["petsc"] = {"skipped": f"not installed ({petsc_mod.INSTALL})"}
                log(f"  petsc: not installed ({petsc_mod.INSTALL})")
                continue
            # loaded and initialised before its setup is timed, as the k-rank child has it
            # (petsc_mpi.run_distributed) before its drive: 0.4 s here of import, not of setup
            petsc_mod.import_petsc()
        note = _fits(name, EXTRA_BYTES_PER_ENTRY[name] * nnz, log)
        if note:
            out["solvers"][name] = {"skipped": note}
            continue
        _reset_peak()
        if name == "pyamg":
            x, setup, solve, its = _pyamg_baseline(A, b, tol, 20000)
            converged = True
        else:
            t = time.perf_counter()
            s = solvers.make(name, A)
            setup = time.perf_counter() - t
            t = time.perf_counter()
            x, info = s.solve(b, None, atol=tol * span, maxiter=20000)
            solve = time.perf_counter() - t
            its, converged = int(info.iterations), bool(info.converged)
        peak = _peak_bytes()
        row = {"setup_seconds": round(setup, 4), "solve_seconds": round(solve, 4),
               "iterations": its, "converged": converged, "peak_gb": _gb(peak), "ranks": 1}
        if name == "cg_amg":
            row["levels"] = int(s.amg.n_levels)
            row["operator_complexity"] = round(float(s.amg.operator_complexity), 3)
            if ref is None:
                ref, info = s.solve(b, x, atol=1e-13 * span, maxiter=2000)
                out["reference"] = (f"cg_amg to 1e-13 from its answer, same hierarchy "
                                    f"({info.iterations} more iterations)")
        row["error"] = float(np.max(np.abs(x - ref))) / span
        out["solvers"][name] = row
        label = {"pyamg": "pyamg SA (baseline)", "petsc": "petsc, 1 rank"}.get(name, name)
        _row(log, label, setup, solve, its, row["error"], peak)
        s = x = None
    if "petsc" in names and any(k > 1 for k in ranks):
        # the children build the bed themselves: free this process's copy first
        with tempfile.TemporaryDirectory() as tmp:
            ref_file = os.path.join(tmp, "reference.npy")
            np.save(ref_file, ref)
            del system, A, b, ref
            for k in sorted(set(ranks)):
                if k > 1:
                    out["solvers"][f"petsc_{k}_ranks"] = _run_ranks(k, n, tol, contrast, nnz,
                                                                   ref_file, log)
    _ratios(out, log)
    return out


def _ratios(out: dict, log) -> None:
    """The two ratios issue 11 asks for, when both sides ran."""
    rows = out["solvers"]
    ours = rows.get("cg_amg", {})
    if "setup_seconds" not in ours:
        return
    amg = ours["setup_seconds"] + ours["solve_seconds"]
    r = out["network_build_seconds"] / amg
    out["build_over_cg_amg"] = round(r, 3)
    log(f"network build / cg_amg (setup + solve) = {out['network_build_seconds']:.3f} / "
        f"{amg:.3f} s = {r:.3f} (target <= 0.25)")
    for key, what in (("petsc", "serial PETSc/hypre"), ("pyamg", "pyamg SA")):
        other = rows.get(key, {})
        if "setup_seconds" in other:
            o = other["setup_seconds"] + other["solve_seconds"]
            out[f"cg_amg_over_{key}"] = round(amg / o, 3)
            log(f"cg_amg / {what} (setup + solve) = {amg:.3f} / {o:.3f} s = {amg / o:.3f}"
                + (" (target <= 0.5)" if key == "petsc" else ""))


def _run_ranks(k: int, n: int, tol: float, contrast: float, nnz: int, ref_file: str, log) -> dict:
    """petsc on k ranks: `mpirun -np k` of this module's MPI entry, which builds the same bed on
    rank 0 and distributes the rows; its figures (a dict, or the note of the skip)."""
    from granucond_fmu.solvers import petsc_mpi

    # Open MPI's launcher, the MPI of Debian's PETSc: not the first `mpirun` on PATH, which with
    # the lammps extra is MPICH's hydra (it rejects --allow-run-as-root and --oversubscribe)
    mpirun = petsc_mpi.openmpi_launcher()
    name = f"petsc, {k} ranks"
    if mpirun is None:
        note = f"skipped: no Open MPI mpirun ({petsc_mpi.OPENMPI_INSTALL})"
        log(f"  {name}: {note}")
        return {"skipped": note}
    need = (MPI_BYTES_PER_ENTRY["rank0"] + (k - 1) * MPI_BYTES_PER_ENTRY["other"]) * nnz
    room, why = memory_room()
    # each child has its own address-space limit; what they share is the memory available
    soft, _ = resource.getrlimit(resource.RLIMIT_AS)
    if soft != resource.RLIM_INFINITY:
        room = max(room, soft)
        if MPI_BYTES_PER_ENTRY["rank0"] * nnz > soft:
            room, why = soft, f"address-space limit {soft / 1e9:.1f} GB per rank"
    if need > room:
        note = f"skipped: needs about {need / 1e9:.1f} GB, {why}"
        log(f"  {name:<18} {note}")
        return {"skipped": note}
    env = dict(os.environ, OMP_NUM_THREADS="1", NUMBA_NUM_THREADS="1")
    cmd = [mpirun, "--allow-run-as-root", "--oversubscribe", "-np", str(k), sys.executable, "-m",
           "granucond_fmu.bench.electrics", str(n), str(tol), str(contrast), ref_file]
    t = time.perf_counter()
    p = subprocess.run(cmd, capture_output=True, text=True, env=env, check=False)
    wall = time.perf_counter() - t
    lines = [ln for ln in p.stdout.splitlines() if ln.startswith("{")]
    if p.returncode != 0 or not lines:
        tail = (p.stderr or p.stdout).strip().splitlines()[-3:]
        log(f"  {name}: failed (exit {p.returncode}): " + " | ".join(tail))
        return {"failed": p.returncode, "stderr": tail}
    row = json.loads(lines[-1])
    row["wall_seconds"] = round(wall, 2)
    _row(log, name, row["setup_seconds"], row["solve_seconds"], row["iterations"], row["error"],
         row["peak_gb"] * 1e9,
         f" (rank peaks {', '.join(f'{g:.2f}' for g in row['rank_peaks_gb'])} GB; numba 1 thread)")
    return row


def _mpi_child(n: int, tol: float, contrast: float, ref_file: str) -> int:
    """Rank 0: build the bench bed, set up and solve with `petsc` over the ranks, print its figures
    as one JSON line; the other ranks serve (solvers.petsc_mpi.run_distributed)."""
    # before mpi4py's import: its wheel picks MPICH unless told (the lammps extra's, or inherited
    # MPI4PY_MPIABI=mpich), and under Open MPI's mpirun every rank would then be a world of one
    os.environ["MPI4PY_MPIABI"] = "openmpi"
    from mpi4py import MPI

    from granucond_fmu.solvers import petsc_mpi
    from granucond_fmu.solvers import registry as solvers

    comm = MPI.COMM_WORLD
    pids = comm.gather(os.getpid(), root=0)

    def drive():
        bed, system = build_bed(n, contrast, log=lambda *a: print(*a, file=sys.stderr))
        b = system.rhs(np.array([0.0, 1.0]))
        for pid in ["self", *pids[1:]]:
            _reset_peak(pid)
        t = time.perf_counter()
        s = solvers.make("petsc", system.A)
        setup = time.perf_counter() - t
        t = time.perf_counter()
        x, info = s.solve(b, None, atol=tol, maxiter=20000)
        solve = time.perf_counter() - t
        ref = np.load(ref_file)
        peaks = [_peak_bytes()]
        for pid in pids[1:]:
            with open(f"/proc/{pid}/status") as f:
                peaks += [float(ln.split()[1]) * 1024 for ln in f if ln.startswith("VmHWM")]
        print(json.dumps({"setup_seconds": round(setup, 4), "solve_seconds": round(solve, 4),
                          "iterations": int(info.iterations), "converged": bool(info.converged),
                          "error": float(np.max(np.abs(x - ref))), "ranks": comm.Get_size(),
                          "peak_gb": _gb(sum(peaks)), "rank_peaks_gb": [_gb(p) for p in peaks],
                          "network_build_seconds_rank0": bed["network_build_seconds"]}),
              flush=True)
        return 0

    return petsc_mpi.run_distributed(drive)


def particle_counts(arg) -> list[int]:
    """The bed sizes of `--particles`: one count or a comma list (2e4 and 20000 alike)."""
    try:
        counts = [int(float(k)) for k in str(arg).split(",") if k.strip()]
    except ValueError:
        raise SystemExit(f"--particles {arg!r}: give a count or a comma list, e.g. 20000,200000")
    if not counts or min(counts) < 1:
        raise SystemExit(f"--particles {arg!r}: give a count or a comma list, e.g. 20000,200000")
    return counts


_LABELS = {"pyamg": "pyamg SA (baseline)", "petsc": "petsc, 1 rank"}
_RATIOS = {"build_over_cg_amg": "network build / cg_amg (setup + solve)",
           "cg_amg_over_petsc": "cg_amg / serial PETSc (setup + solve)",
           "cg_amg_over_pyamg": "cg_amg / pyamg SA (setup + solve)"}


def markdown(runs: list[dict]) -> str:
    """The figures of one or more runs as the Markdown of a figure block (bench.report): a row per
    bed and solver, then the ratios and what the error was measured against."""
    rows, notes = [], []
    for out in runs:
        first = True
        for name, r in out["solvers"].items():
            label = _LABELS.get(name, name)
            if name.startswith("petsc_"):
                label = f"petsc, {name.split('_')[1]} ranks"
            head = ([out["particles"], out["contacts"],
                     f"{out['network_build_seconds']:.3f}"] if first else ["", "", ""])
            first = False
            if "setup_seconds" not in r:
                rows.append(head + [label, r.get("skipped", "failed"), "", "", "", ""])
                continue
            peak = f"{r['peak_gb']:.2f} GB"
            if "rank_peaks_gb" in r:
                peak += " (" + " + ".join(f"{g:.2f}" for g in r["rank_peaks_gb"]) + ")"
            rows.append(head + [label, f"{r['setup_seconds']:.3f}", f"{r['solve_seconds']:.3f}",
                                r["iterations"], f"{r['error']:.1e}", peak])
        ratios = [f"{_RATIOS[k]} {v}" for k, v in out.items() if k in _RATIOS]
        notes.append(f"{out['particles']} spheres: build {out['network_build_seconds']:.3f} s "
                     f"= contacts {out['contacts_seconds']:.3f} + conductances "
                     f"{out['conductances_seconds']:.3f} + assembly {out['assembly_seconds']:.3f}"
                     f"; error against {out.get('reference', '-')}"
                     + ("; " + ", ".join(ratios) if ratios else ""))
    from granucond_fmu.bench.report import table

    return (table(["spheres", "contacts", "network build s", "solver", "setup s", "solve s",
                   "iterations", "error / span", "peak RSS"], rows)
            + "\n" + "\n".join(f"* {n}" for n in notes) + "\n")


def main(args) -> int:
    if args.what != "electrics":
        raise SystemExit(f"unknown benchmark {args.what!r}")
    from granucond_fmu.bench import report

    counts = particle_counts(args.particles)
    report.check_writable(getattr(args, "markdown", None), "electrics")
    run_info = report.Run(getattr(args, "command", None))
    log = (lambda *a: print(*a, file=sys.stderr)) if args.json else print
    ranks = tuple(int(k) for k in str(getattr(args, "ranks", "1")).split(","))
    runs = [run(n, args.solver, args.tol, args.contrast, log=log, ranks=ranks) for n in counts]
    if args.json:
        print(json.dumps(runs[0] if len(runs) == 1 else runs))
    for path in getattr(args, "markdown", None) or ():
        report.write(path, "electrics", run_info, markdown(runs))
        log(f"figures written into {path} (block electrics)")
    return 0


if __name__ == "__main__":  # the MPI entry of `_run_ranks`: n tol contrast reference.npy
    sys.exit(_mpi_child(int(sys.argv[1]), float(sys.argv[2]), float(sys.argv[3]), sys.argv[4]))
