"""`granucond bench dem --engine granucond,lammps --ranks 1,2 --chunk 100`: the DEM coupled to the
electrics, engine against engine, on the bench bed of bench/bed.py (the LAMMPS anchor's settled
bed of 10,000 spheres replicated along x to --particles, its contact law and time step).

Each engine advances in chunks of --chunk steps, and after every chunk does what the Simulation
does before a re-solve (a re-solve every chunk: the issue's figure is at 100 steps): gather the
positions (LAMMPS: from all ranks to rank 0, in atom-id order), find the contacts (GranuCond's own
search of the gathered positions, from a Verlet list of candidates, dem/verlet_contacts.py, whose
rebuilds fall into "contacts"; the built-in engine: from its Verlet list), evaluate the re-solve
triggers (list rebuilds, the contact signature, the largest displacement since the last solve) and
build the contact network (conductances). The solve itself is not timed. Reported per chunk, in ms
and as a fraction of the chunk's stepping time: gather, contacts, triggers (their sum is the
coupling overhead of the issue, target < 10 %) and network; and particle-steps per second, of the
stepping alone and of stepping plus coupling.

LAMMPS runs in a child process per rank count: `python -m granucond_fmu.bench.dem_lammps` for one
rank, MPICH's `mpiexec -np k` of it for k (dem/lammps_mpi.py: rank 0 drives, the others follow),
each LAMMPS rank on one thread (OMP_NUM_THREADS=1); the built-in engine runs in this process with
numba's threads. Prints figures and ratios, never asserts.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time

import numpy as np

from granucond_fmu.bench import report
from granucond_fmu.bench.bed import bench_scene

RHO_E = 1.7e-8  # [Ohm m] the spheres' resistivity (copper's), for the network build only


def make_engine(engine: str, rx: int):
    scene, settings, w = bench_scene(rx, resistivity=RHO_E)
    if engine == "lammps":
        from granucond_fmu.dem.lammps_engine import LammpsDEM

        return LammpsDEM(scene, settings), scene  # starts at rest in rotation (w = 0)
    from granucond_fmu.dem.engine import DEM

    dem = DEM(scene, settings)
    dem.w[np.argsort(dem.tag)] = w  # scene order -> internal (sorted) order
    return dem, scene


def measure(engine: str, n_particles: int, steps: int, chunk: int, warm: int) -> dict:
    """Figures of `engine` on the bench bed: `warm` steps first (one chunk's coupling too), then
    steps // chunk chunks, each stepped and coupled as the module docstring says."""
    from granucond_fmu.network.build import build_network

    rx = max(1, round(n_particles / 10_000))
    t = time.perf_counter()
    dem, scene = make_engine(engine, rx)
    setup = time.perf_counter() - t
    skin = scene.skin_distance()
    electrodes = list(scene.conductivity.meshes)
    dem.step(warm)
    pairs, walls = dem.contacts()
    build_network(scene, pairs, walls)  # compiled kernels and caches loaded before timing
    x_solved, builds_solved = dem.positions(), dem.n_builds
    sig_solved = dem.contact_signature(electrodes)
    tm = getattr(dem, "timings", {})
    parts = {"step": 0.0, "run": 0.0, "gather": 0.0, "contacts": 0.0, "triggers": 0.0,
             "network": 0.0}
    n_chunks = max(1, steps // chunk)
    due = 0
    verlet = getattr(dem, "verlet", None)  # LAMMPS: the pair candidates' list (in "contacts")
    lists0 = verlet.builds if verlet is not None else 0
    for _ in range(n_chunks):
        run0, gat0 = tm.get("run", 0.0), tm.get("gather", 0.0)
        t0 = time.perf_counter()
        dem.step(chunk)
        t1 = time.perf_counter()
        x = dem.positions()  # LAMMPS: gathered at the chunk's end (engine's gather timing)
        t2 = time.perf_counter()
        pairs, walls = dem.contacts()
        t3 = time.perf_counter()
        moved = x - x_solved
        fire = (dem.n_builds != builds_solved
                or dem.contact_signature(electrodes) != sig_solved
                or float(np.sqrt((moved * moved).sum(axis=1)).max(initial=0.0)) > skin)
        t4 = time.perf_counter()
        net = build_network(scene, pairs, walls)
        t5 = time.perf_counter()
        due += bool(fire)
        x_solved, builds_solved = x, dem.n_builds  # as after a re-solve (every chunk here)
        sig_solved = dem.contact_signature(electrodes)
        # LAMMPS: the engine's own gathers in step() (positions and velocities, for its blow-up
        # and skin checks) count as gather, not as stepping; positions() then copies its cache
        inner = (tm.get("gather", 0.0) - gat0) if engine == "lammps" else 0.0
        gather = inner + (t2 - t1)
        stepping = t1 - t0 - inner
        parts["step"] += stepping
        parts["run"] += (tm.get("run", 0.0) - run0) if engine == "lammps" else stepping
        parts["gather"] += gather
        parts["contacts"] += t3 - t2
        parts["triggers"] += t4 - t3
        parts["network"] += t5 - t4
    n = int(dem.n)
    done = n_chunks * chunk
    per_chunk = {k: v / n_chunks for k, v in parts.items()}
    coupling = per_chunk["gather"] + per_chunk["contacts"] + per_chunk["triggers"]
    out = {"engine": engine, "particles": n, "steps": done, "chunk": chunk, "chunks": n_chunks,
           "setup_seconds": setup, "seconds_per_chunk": per_chunk,
           "coupling_fraction": coupling / per_chunk["step"],
           "coupling_with_network_fraction": (coupling + per_chunk["network"]) / per_chunk["step"],
           "particle_steps_per_s": n * done / parts["step"],
           "coupled_particle_steps_per_s": n * done / (parts["step"] + n_chunks * coupling
                                                       + parts["network"]),
           "contacts": len(pairs.i), "wall_contacts": len(walls.particle), "edges": len(net.G),
           "triggers_fired": due}
    if verlet is not None:
        out["pair_list_builds"] = verlet.builds - lists0  # in the timed chunks
    if engine == "lammps":
        dem.close()
    else:
        import numba as nb

        out["threads"] = nb.get_num_threads()
    return out


def _child(argv) -> int:
    """The LAMMPS side, one JSON line on rank 0's stdout: `python -m granucond_fmu.bench.dem_lammps
    N STEPS CHUNK WARM` (under mpiexec: LAMMPS on every rank, the rest on rank 0)."""
    from granucond_fmu.dem import lammps_mpi

    n, steps, chunk, warm = (int(a) for a in argv)

    def fn():
        print(json.dumps(measure("lammps", n, steps, chunk, warm)), flush=True)
        return 0

    ranks = lammps_mpi.launched()[0]
    if ranks > 1:
        return lammps_mpi.run_distributed(fn)
    return fn()


def run_lammps(n: int, steps: int, chunk: int, warm: int, ranks: int, log) -> dict:
    """measure("lammps", ...) in a child on `ranks` MPICH ranks; its figures, or the reason."""
    from granucond_fmu.dem import lammps_runtime

    why = lammps_runtime.available()
    if why is not None:
        return {"skipped": why}
    cmd = [sys.executable, "-m", "granucond_fmu.bench.dem_lammps", str(n), str(steps),
           str(chunk), str(warm)]
    if ranks > 1:
        launcher = lammps_runtime.mpiexec()
        if launcher is None:
            return {"skipped": f"no MPICH mpiexec beside {sys.executable}: "
                               f"{lammps_runtime.INSTALL}"}
        cmd = [launcher, "-np", str(ranks)] + cmd
    env = dict(os.environ, OMP_NUM_THREADS="1")
    t = time.perf_counter()
    p = subprocess.run(cmd, capture_output=True, text=True, env=env, check=False)
    lines = [s for s in p.stdout.splitlines() if s.startswith("{")]
    if p.returncode != 0 or not lines:
        tail = (p.stderr or p.stdout).strip().splitlines()[-3:]
        log(f"lammps, {ranks} rank(s): failed (exit {p.returncode}): " + " | ".join(tail))
        return {"failed": p.returncode, "stderr": tail}
    row = json.loads(lines[-1])
    row["ranks"] = ranks
    row["wall_seconds"] = time.perf_counter() - t
    return row


def _line(r: dict) -> str:
    c = r["seconds_per_chunk"]
    who = (f"lammps, {r['ranks']} rank(s)" if r["engine"] == "lammps"
           else f"granucond, {r.get('threads', '?')} threads")
    return (f"  {who:<22} {r['particle_steps_per_s'] / 1e6:7.3f} {r['coupled_particle_steps_per_s'] / 1e6:9.3f}"
            f"   {c['step'] * 1e3:8.2f} {c['gather'] * 1e3:7.2f} {c['contacts'] * 1e3:8.2f} "
            f"{c['triggers'] * 1e3:8.2f} {c['network'] * 1e3:8.2f}   "
            f"{100 * r['coupling_fraction']:6.2f} % {100 * r['coupling_with_network_fraction']:6.2f} %")


def markdown(out: dict) -> str:
    """The figures of the coupled bench as the Markdown of the block `dem-coupling` (bench.report):
    a row per engine and rank count, times per chunk [ms] and the coupling share of the stepping."""
    rows = []
    for r in out["rows"]:
        if "engine" not in r:
            rows.append(["lammps", r.get("skipped") or "failed"] + [""] * 7)
            continue
        ms = {k: f"{v * 1e3:.1f}" for k, v in r["seconds_per_chunk"].items()}
        who = (f"lammps, {r['ranks']} rank(s)" if r["engine"] == "lammps"
               else f"granucond, {r.get('threads', '?')} thread(s)")
        rows.append([who, f"{r['particle_steps_per_s'] / 1e6:.2f}", ms["step"], ms["gather"],
                     ms["contacts"], ms["triggers"], ms["network"],
                     f"{100 * r['coupling_fraction']:.2f} %", r.get("pair_list_builds", "-")])
    good = [r for r in out["rows"] if "engine" in r]
    head = (f"{good[0]['particles']} spheres, {good[0]['steps']} steps in chunks of "
            f"{good[0]['chunk']} (a re-solve after each; the solve not timed).\n\n" if good else "")
    return head + report.table(
        ["engine", "M particle-steps/s", "step ms/chunk", "gather", "contacts", "triggers",
         "network", "coupling share (gather + contacts + triggers) / step",
         "candidate-list builds"], rows)


def main(args) -> int:
    """`granucond bench dem --engine ...`: the engines and rank counts asked for, in one run."""
    engines = [e.strip() for e in args.engine.split(",") if e.strip()]
    bad = [e for e in engines if e not in ("granucond", "lammps")]
    if bad:
        from granucond_fmu.errors import GranuCondError

        raise GranuCondError(f"--engine {args.engine!r}: unknown engine {bad[0]!r} (give "
                             "granucond, lammps or granucond,lammps)")
    ranks = [int(k) for k in str(args.ranks).split(",") if k.strip()]
    chunk = int(args.chunk)
    report.check_writable(getattr(args, "markdown", None), "dem-coupling")
    run_info = report.Run(getattr(args, "command", None))
    log = (lambda s: print(s, file=sys.stderr)) if args.json else print
    warm = chunk
    rows = []
    if "granucond" in engines:
        rows.append(measure("granucond", args.particles, args.steps, chunk, warm))
    if "lammps" in engines:
        for k in ranks:
            rows.append(run_lammps(args.particles, args.steps, chunk, warm, k, log))
    good = [r for r in rows if "engine" in r]
    out = {"rows": rows, "load": os.getloadavg()[0]}
    ref = next((r for r in good if r["engine"] == "granucond"), None)
    if ref is not None:
        out["ratios"] = {f"lammps_{r['ranks']}_over_granucond": {
            "stepping": r["particle_steps_per_s"] / ref["particle_steps_per_s"],
            "coupled": r["coupled_particle_steps_per_s"] / ref["coupled_particle_steps_per_s"]}
            for r in good if r["engine"] == "lammps"}
    report.write_all(getattr(args, "markdown", None), "dem-coupling", run_info, markdown(out),
                     log=lambda s: print(s, file=sys.stderr))
    if args.json:
        print(json.dumps(out))
        return 0
    n = good[0]["particles"] if good else args.particles
    print(f"coupled DEM bench: {n} spheres, {args.steps} steps in chunks of {chunk} (a re-solve "
          "every chunk; the solve not timed)")
    print("  engine                 M p-steps/s         ms per chunk:                          "
          "  coupling / step")
    print("                         stepping  coupled     step  gather contacts triggers  network"
          "   (gather+contacts+triggers, + network)")
    for r in rows:
        if "engine" in r:
            print(_line(r))
        else:
            print(f"  lammps: {r.get('skipped') or 'failed, see above'}")
    for key, v in out.get("ratios", {}).items():
        print(f"  {key}: stepping {v['stepping']:.2f}, coupled {v['coupled']:.2f}")
    print(f"  load average {out['load']:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(_child(sys.argv[1:]))
