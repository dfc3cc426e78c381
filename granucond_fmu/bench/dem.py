"""`granucond bench dem`: particle-steps per second of a settled bed, beside LAMMPS on the same bed.

The bed is the anchor's settled bed (anchors/lammps/bed10k.data: 10,000 spheres, d = 0.9-1.1 mm,
periodic in x and y, on a floor at z = 0), replicated along x (as LAMMPS's `replicate rx 1 1`) to
reach --particles; the contact law and step are the anchor's (in.settings: Hertz/material E = 1e8 Pa,
nu = 0.3, Tsuji e = 0.5 with LAMMPS's polynomial, Mindlin mu = 0.5, skin 0.1 mm, dt = t_R(d_min)/20).
Like LAMMPS's in.bench: 1000 warm-up steps, then --steps timed steps. `compare` runs both engines
alternating over --repeats, on 1 thread against 1 rank and 2 against 2, and gives the ratios
granucond/LAMMPS of each pair of runs with their median and spread. Prints figures, never asserts.
"""

from __future__ import annotations

import json
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numba as nb
import numpy as np

from granucond_fmu.bench import dem_lammps, report
from granucond_fmu.bench.bed import anchor_dir, bench_scene


def make_dem(rx: int):
    """The built-in DEM on the bench bed, with the anchor's angular velocities."""
    from granucond_fmu.dem.engine import DEM

    scene, settings, w = bench_scene(rx)
    dem = DEM(scene, settings)
    dem.w[np.argsort(dem.tag)] = w  # scene order -> internal (sorted) order
    return dem


def parts(dem, steps: int) -> dict:
    """Seconds per step of each part, from the kernels called one by one (the fused loop cannot be
    timed inside)."""
    from granucond_fmu.dem.contact_model import pair_forces, pair_forces_serial
    from granucond_fmu.dem.integrate import (kick_drift, kick_drift_serial, reduce_kick,
                                             reduce_kick_serial)
    from granucond_fmu.dem.walls import wall_forces

    kd, pf, rk = ((kick_drift, pair_forces, reduce_kick) if dem.parallel
                  else (kick_drift_serial, pair_forces_serial, reduce_kick_serial))
    dt, hs, s, p, law, wc, ms = dem.kernel_arguments()
    t = dict(integrate=0.0, pair_forces=0.0, wall_forces=0.0)
    for _ in range(steps):
        t0 = time.perf_counter()
        kd(s, dt, hs)
        t1 = time.perf_counter()
        pf(s, p, law, dt)
        t2 = time.perf_counter()
        wall_forces(s, wc, ms, law, dt)
        t3 = time.perf_counter()
        rk(s, dt)
        t4 = time.perf_counter()
        t["integrate"] += (t1 - t0) + (t4 - t3)
        t["pair_forces"] += t2 - t1
        t["wall_forces"] += t3 - t2
    return {k: sec / steps for k, sec in t.items()}


def lammps_commands():
    """(lmp, launcher) of the anchor's LAMMPS, each lmp with the launcher of its own MPI (never
    simply the first `mpirun` on PATH): Debian's /usr/bin/lmp, built on Open MPI, with Open MPI's
    mpirun (solvers.petsc_mpi.openmpi_launcher); else the lmp PATH finds (PyPI's LAMMPS wheel of
    the lammps extra, on MPICH) with MPICH's mpiexec beside this Python (lammps_runtime.mpiexec);
    (None, None) without lmp. The launcher is None when that MPI's is missing."""
    from granucond_fmu.dem.lammps_runtime import mpiexec
    from granucond_fmu.solvers.petsc_mpi import openmpi_launcher

    if os.access("/usr/bin/lmp", os.X_OK):
        return "/usr/bin/lmp", openmpi_launcher()
    lmp = shutil.which("lmp")
    return (None, None) if lmp is None else (lmp, mpiexec())


class Ours:
    """The built-in DEM on the bench bed, warmed once (1000 steps like in.bench's warm-up run); each
    `run(steps, threads)` times the next steps on that many numba threads."""

    def __init__(self, n_particles: int, warm: int = 1000):
        rx = max(1, int(round(n_particles / 10_000)))
        make_dem(1).step(2)  # load the compiled kernels first: their memory is not the bed's
        rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
        self.dem = make_dem(rx)
        self.dem.step(warm)
        rss1 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
        self.peak_bytes = max(rss1 - rss0, 0) * 1024 / self.dem.n

    def run(self, steps: int, threads: int) -> dict:
        dem = self.dem
        nb.set_num_threads(threads)
        dem.step(1)  # the buffers for this thread count
        b0, t0 = dem.n_builds, dem.timings["build"]
        t = time.perf_counter()
        c = time.process_time()
        dem.step(steps)
        wall = time.perf_counter() - t
        cpu = time.process_time() - c
        n = dem.n
        return dict(engine="granucond", particles=n, steps=steps, threads=threads,
                    seconds=wall, particle_steps_per_s=n * steps / wall, cpu_seconds=cpu,
                    particle_steps_per_cpu_s=n * steps / cpu, builds=dem.n_builds - b0,
                    build_seconds=dem.timings["build"] - t0, pairs=int(len(dem.pi)),
                    load=os.getloadavg()[0])

    def profile(self, steps: int, threads: int) -> dict:
        nb.set_num_threads(threads)
        self.dem.step(1)
        return parts(self.dem, steps)


def run_lammps(n_particles: int, steps: int, ranks: int = 1) -> dict | None:
    """One LAMMPS run of in.bench (1000 warm-up steps, then `steps` timed by its Loop time) on
    `ranks` MPI ranks, or None without lmp; 'version' is the first line of its log."""
    lmp, mpirun = lammps_commands()
    if lmp is None:
        return None
    rx = max(1, int(round(n_particles / 10_000)))
    with tempfile.TemporaryDirectory() as tmp:
        for f in ("in.bench", "in.settings", "bed10k.data"):
            shutil.copy(anchor_dir() / f, tmp)
        cmd = [lmp, "-in", "in.bench", "-var", "data", "bed10k.data", "-var", "rx", str(rx),
               "-var", "nrun", str(steps), "-log", "log.b", "-screen", "none"]
        if ranks > 1:
            from granucond_fmu.dem.lammps_runtime import INSTALL
            from granucond_fmu.solvers.petsc_mpi import OPENMPI_INSTALL, is_openmpi_launcher

            if mpirun is None:
                raise FileNotFoundError(f"LAMMPS ({lmp}) on several ranks needs the launcher of "
                                        f"its MPI: {OPENMPI_INSTALL} for /usr/bin/lmp, else "
                                        f"{INSTALL}")
            # Open MPI refuses root without this flag; MPICH's hydra rejects the flag
            root = ["--allow-run-as-root"] if is_openmpi_launcher(mpirun) else []
            cmd = [mpirun, *root, "-np", str(ranks)] + cmd
        env = dict(os.environ, OMP_NUM_THREADS="1")
        done = subprocess.run(cmd, cwd=tmp, env=env, capture_output=True, text=True)
        logp = Path(tmp) / "log.b"
        log = logp.read_text() if logp.is_file() else ""
        if done.returncode != 0:
            raise RuntimeError(f"{' '.join(cmd)} failed ({done.returncode}): "
                               f"{(done.stderr or log)[-600:]}")
    loop = [s for s in log.splitlines() if s.startswith("Loop time")][-1].split()
    sec, st, n = float(loop[3]), int(loop[8]), int(loop[-2])
    # "94.1% CPU use with 1 MPI tasks": the loop's CPU time per rank, for a load-independent figure
    cpu_pct = [float(s.split("%")[0]) for s in log.splitlines() if "% CPU use" in s][-1]
    cpu = sec * cpu_pct / 100.0 * ranks
    return dict(engine="lammps", particles=n, steps=st, ranks=ranks, seconds=sec,
                particle_steps_per_s=n * st / sec, cpu_seconds=cpu,
                particle_steps_per_cpu_s=n * st / cpu, version=log.splitlines()[0].strip(),
                lmp=lmp, mpirun=mpirun if ranks > 1 else None, load=os.getloadavg()[0])


def _spread(values) -> dict:
    a = np.asarray(values, float)
    return dict(median=float(np.median(a)), min=float(a.min()), max=float(a.max()),
                values=[float(v) for v in a])


def compare(n_particles: int, steps: int, repeats: int, threads: list, lammps: bool = True,
            profile_steps: int = 200) -> dict:
    """The side-by-side measurement: for each repeat and each thread count k, one run of ours on
    k threads and (lammps and lmp installed) one LAMMPS run on k ranks, alternating, so both
    engines see the same load. Per k: the medians, the ratios granucond/LAMMPS of each pair of
    runs with their median and min-max (wall clock and per CPU second)."""
    o = Ours(n_particles)
    lmp, _ = lammps_commands()
    use_lammps = lammps and lmp is not None
    runs = {k: {"granucond": [], "lammps": []} for k in threads}
    for _ in range(repeats):
        for k in threads:
            runs[k]["granucond"].append(o.run(steps, k))
            if use_lammps:
                runs[k]["lammps"].append(run_lammps(n_particles, steps, k))
    out = dict(particles=o.dem.n, steps=steps, repeats=repeats,
               threading_layer=nb.threading_layer(),
               omp_wait_policy=os.environ.get("OMP_WAIT_POLICY", "default"),
               gomp_spincount=os.environ.get("GOMP_SPINCOUNT", "default"),
               peak_memory_bytes_per_particle=o.peak_bytes,
               array_bytes_per_particle=o.dem.memory_bytes() / o.dem.n, cases=[])
    if not use_lammps:
        out["lammps_note"] = ("lmp not installed (apt-get install -y lammps): LAMMPS skipped"
                              if lammps else "LAMMPS not run (--no-lammps)")
    for k in threads:
        g, lm = runs[k]["granucond"], runs[k]["lammps"]
        case = dict(threads=k, granucond=g, lammps=lm or None,
                    granucond_psteps=_spread([r["particle_steps_per_s"] for r in g]),
                    granucond_psteps_cpu=_spread([r["particle_steps_per_cpu_s"] for r in g]))
        if lm:
            case["lammps_psteps"] = _spread([r["particle_steps_per_s"] for r in lm])
            case["lammps_psteps_cpu"] = _spread([r["particle_steps_per_cpu_s"] for r in lm])
            case["ratio"] = _spread([a["particle_steps_per_s"] / b["particle_steps_per_s"]
                                     for a, b in zip(g, lm)])
            case["ratio_cpu"] = _spread([a["particle_steps_per_cpu_s"]
                                         / b["particle_steps_per_cpu_s"] for a, b in zip(g, lm)])
            out["lammps_version"] = lm[0]["version"]
            out["lmp"] = lm[0]["lmp"]
        out["cases"].append(case)
    if profile_steps:
        out["seconds_per_step"] = o.profile(profile_steps, max(threads))
        out["profile_threads"] = max(threads)
    out["load_end"] = os.getloadavg()[0]
    return out


def _thread_counts(arg) -> list:
    top = nb.config.NUMBA_NUM_THREADS
    if arg:
        ks = [int(a) for a in str(arg).split(",")]
    else:
        ks = [1, 2] if top >= 2 else [1]
    for k in ks:
        if not 1 <= k <= top:
            raise ValueError(f"--threads {k}: numba has 1..{top} threads (NUMBA_NUM_THREADS)")
    return ks


def markdown(out: dict) -> str:
    """The figures of `compare` as the Markdown of the block `dem` (bench.report)."""
    rows = []
    for c in out["cases"]:
        g = c["granucond_psteps"]
        row = [c["threads"], f"{g['median'] / 1e6:.2f} M/s ({g['min'] / 1e6:.2f}-"
                             f"{g['max'] / 1e6:.2f})"]
        if c.get("lammps"):
            lm, ra = c["lammps_psteps"], c["ratio"]
            row += [f"{lm['median'] / 1e6:.2f} M/s", f"**{ra['median']:.2f}** ("
                    + ", ".join(f"{v:.2f}" for v in ra["values"]) + ")"]
        else:
            row += ["-", "-"]
        rows.append(row)
    text = report.table(["threads (= LAMMPS ranks)", "GranuCond particle-steps/s, median (min-max)",
                         "LAMMPS", "ratio, median (per run)"], rows)
    lammps = (f"{out['lammps_version']} ({out['lmp']})" if "lammps_version" in out
              else out.get("lammps_note", ""))
    text += (f"\n{out['particles']} spheres, {out['steps']} timed steps after 1000 warm-up, "
             f"{out['repeats']} round(s) alternating the engines; {lammps}; numba threading layer "
             f"{out['threading_layer']}, OMP_WAIT_POLICY {out['omp_wait_policy']}.")
    if "seconds_per_step" in out:
        text += (f" Parts of a step on {out['profile_threads']} thread(s): "
                 + ", ".join(f"{k} {s * 1e3:.3f} ms" for k, s in out["seconds_per_step"].items())
                 + ".")
    text += (f" Memory: {out['peak_memory_bytes_per_particle']:.0f} B per particle (RSS growth; "
             f"arrays {out['array_bytes_per_particle']:.0f} B).\n")
    return text


def markdown_bodies(r: dict) -> str:
    """The figures of `--bodies` as the Markdown of the block `dem-bodies` (bench.report)."""
    return report.table(
        ["dumbbells (spheres)", "steps", "threads", "body-steps/s", "sphere-steps/s",
         "as single spheres", "bodies / singles"],
        [[f"{r['bodies']} ({r['spheres']})", r["steps"],
          f"{r['threads']}{' (parallel build)' if r['parallel'] else ' (serial build)'}",
          f"{r['body_steps_per_s'] / 1e6:.3f} M", f"{r['sphere_steps_per_s'] / 1e6:.3f} M",
          f"{r['single_sphere_steps_per_s'] / 1e6:.3f} M", f"{r['bodies_over_singles']:.2f}"]])


def main(args) -> int:
    if getattr(args, "engine", None):  # the coupled bench, engine against engine
        return dem_lammps.main(args)
    if getattr(args, "bodies", None):  # a bed of rigid dumbbells: its own figure
        return _main_bodies(args)
    threads = _thread_counts(getattr(args, "threads", None))
    report.check_writable(getattr(args, "markdown", None), "dem")
    run_info = report.Run(getattr(args, "command", None))
    out = compare(args.particles, args.steps, args.repeats, threads,
                  lammps=not getattr(args, "no_lammps", False))
    report.write_all(getattr(args, "markdown", None), "dem", run_info, markdown(out),
                     log=lambda s: print(s, file=sys.stderr))
    if args.json:
        print(json.dumps(out))
        return 0
    print(f"DEM bench: {out['particles']} spheres, {out['steps']} timed steps after 1000 warm-up, "
          f"{out['repeats']} repeats alternating the engines")
    if "lammps_version" in out:
        print(f"LAMMPS: {out['lammps_version']} ({out['lmp']})")
    else:
        print("LAMMPS: " + out["lammps_note"])
    for c in out["cases"]:
        k = c["threads"]
        g = c["granucond_psteps"]
        line = (f"{k} thread(s): granucond {g['median'] / 1e6:.2f} M particle-steps/s "
                f"({g['min'] / 1e6:.2f}-{g['max'] / 1e6:.2f})")
        if c.get("lammps"):
            lm, ra, rc = c["lammps_psteps"], c["ratio"], c["ratio_cpu"]
            line += (f"; LAMMPS {k} rank(s) {lm['median'] / 1e6:.2f} M ({lm['min'] / 1e6:.2f}-"
                     f"{lm['max'] / 1e6:.2f}); ratio {ra['median']:.2f} ({ra['min']:.2f}-"
                     f"{ra['max']:.2f}; per run " + " ".join(f"{v:.2f}" for v in ra["values"])
                     + f"), per CPU second {rc['median']:.2f} ({rc['min']:.2f}-{rc['max']:.2f})")
        print(line)
        gr = c["granucond"][-1]
        print(f"  list: {gr['pairs']} pairs, {sum(r['builds'] for r in c['granucond'])} builds "
              "in the timed runs")
    if "seconds_per_step" in out:
        print(f"parts on {out['profile_threads']} thread(s) (kernels called one by one):")
        for k, s in out["seconds_per_step"].items():
            print(f"  {k:15s} {s * 1e3:8.3f} ms/step")
    print(f"  peak memory    {out['peak_memory_bytes_per_particle']:8.0f} B/particle (RSS growth; "
          f"arrays {out['array_bytes_per_particle']:.0f} B/particle)")
    print(f"load average {out['load_end']:.2f} at the end on {os.cpu_count()} cores; numba "
          f"threading layer {out['threading_layer']}, OMP_WAIT_POLICY {out['omp_wait_policy']}, "
          f"GOMP_SPINCOUNT {out['gomp_spincount']} (the threads meet at two barriers a step: "
          "on cores shared with other processes the several-thread figures follow the load; "
          "OMP_WAIT_POLICY=PASSIVE trades speed on idle cores for less loss under load)")
    return 0


def _main_bodies(args) -> int:
    """`bench dem --bodies N`: body-steps and sphere-steps per second of a bed of N rigid dumbbells
    (bench/dem_bodies.py), beside the same spheres stepped as single spheres in the same run."""
    from granucond_fmu.bench.dem_bodies import run_bodies

    report.check_writable(getattr(args, "markdown", None), "dem-bodies")
    run_info = report.Run(getattr(args, "command", None))
    r = run_bodies(args.bodies, args.steps)
    r.pop("dem", None)
    r["load"] = os.getloadavg()[0]
    report.write_all(getattr(args, "markdown", None), "dem-bodies", run_info,
                     markdown_bodies(r), log=lambda s: print(s, file=sys.stderr))
    if args.json:
        print(json.dumps(r))
        return 0
    print(f"DEM bench, rigid bodies: {r['bodies']} dumbbells ({r['spheres']} spheres), "
          f"{r['steps']} timed steps after {r['warm']}, {r['threads']} thread(s)"
          f"{' (parallel build)' if r['parallel'] else ''}")
    print(f"  {r['body_steps_per_s'] / 1e6:.3f} M body-steps/s, {r['sphere_steps_per_s'] / 1e6:.3f} M "
          f"sphere-steps/s ({r['sphere_steps_per_cpu_s'] / 1e6:.3f} M per CPU second), "
          f"{r['builds']} list builds")
    print(f"  the same spheres as single spheres: {r['single_sphere_steps_per_s'] / 1e6:.3f} M "
          f"sphere-steps/s; bodies / singles = {r['bodies_over_singles']:.2f}")
    print(f"load average {r['load']:.2f}")
    return 0
