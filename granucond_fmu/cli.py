"""The `granucond` command line: run a scene in time, solve a packing, export its netlist, build
the FMU, run the benchmarks. A thin shell: it parses, loads the scene (`scene_of`), calls the
Simulation's public methods and prints.

Every error a user can cause is reported as one line naming the key, the value and the file; no
traceback reaches the user (set GRANUCOND_DEBUG=1 to see one).
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import sys

from granucond_fmu.errors import LOG, MPI_CONFLICT, GranuCondError, file_problem
from granucond_fmu.scene.schema import SIMULATION


class StderrLines(logging.Handler):
    """Each record of the library's logger "granucond" as one line on stderr, the bare message:
    the notes the library's modules log are what the command printed before they logged."""

    def emit(self, record):
        try:
            # sys.stderr looked up per record: pytest's capsys and redirect_stderr replace it
            print(self.format(record), file=sys.stderr)
        except Exception:  # noqa: BLE001  (logging's contract: a failing handler reports itself)
            self.handleError(record)


def install_log_handler() -> None:
    """Print the library's notes (logger "granucond", INFO and above) on stderr; once per process
    (main may run many times in one, as in the tests)."""
    LOG.setLevel(logging.INFO)
    if not any(isinstance(h, StderrLines) for h in LOG.handlers):
        LOG.addHandler(StderrLines())


def _fmt(v, unit=""):
    if v is None:
        return "n/a"
    return f"{v:.6g} {unit}".rstrip()


def print_summary(scene, result, out=None):
    from granucond_fmu.io.outputs import floating_particles

    out = sys.stdout if out is None else out  # looked up per call: redirect_stdout must work

    st = result.state
    net = result.network
    n = len(scene.particles.radius)
    w = out.write
    w(f"GranuCond solve: {scene.file or '<scene>'}\n")
    w(f"  particles        {n} ({int((net.node_of_particle >= 0).sum())} conducting, "
      f"{net.n_nodes} electric nodes)\n")
    w(f"  floating         {floating_particles(result)} particles in {st.floating_clusters} "
      "clusters without a path to a voltage electrode\n")
    w(f"  contacts         {len(net.G)} particle-particle, {len(net.wG)} particle-mesh\n")
    w(f"  {'mesh':<16} {'voltage [V]':>16} {'current [A]':>16}\n")
    for k, m in enumerate(st.mesh_ids):
        w(f"  {m:<16} {st.mesh_voltage[k]:>16.9g} {st.mesh_current[k]:>16.9g}\n")
    w(f"  electric resistance  {_fmt(result.electric_resistance, 'Ohm')}\n")
    w(f"  joule power          {_fmt(result.joule_power, 'W')}\n")
    if result.heating_power is not None:
        w(f"  electric heating     {_fmt(result.heating_power, 'W')} (beta R I^2)\n")
    for k, v in result.probes.items():
        if isinstance(v, dict):
            for m, x in v.items():
                w(f"  calculate {k}: {m} {_fmt(x, 'V')}\n")
        else:
            w(f"  calculate {k}: {_fmt(v)}\n")
    w(f"  solver           {st.method}, {st.iterations} iterations, {st.n_unknowns} unknowns\n")
    w(f"  checks           node residual {st.residual:.2e}, error estimate "
      f"{st.error_estimate:.2e}, current balance {st.current_balance:.2e}, power balance "
      f"{st.power_balance:.2e} (relative)\n")
    t = result.timings
    w("  time [s]         " + ", ".join(f"{k} {v:.3f}" for k, v in t.items()) + "\n")


def cmd_solve(args):
    # under mpirun (or with --solver petsc) PETSc says how many ranks there are; with more than
    # one, rank 0 runs the command and drives the others (solvers.petsc_mpi); nothing here loads
    # MPI otherwise
    from granucond_fmu.solvers import petsc_mpi

    launched = petsc_mpi.launched_ranks()
    if launched > 1 or args.solver == "petsc":
        size = petsc_mpi.world_size()
        if size > 1:
            return petsc_mpi.run_distributed(lambda: _cmd_solve(args, distributed=True))
        if launched > 1:  # e.g. MPICH's mpiexec (the lammps extra's) for Open MPI's PETSc
            return _wrong_launcher(launched)
    return _cmd_solve(args)


def _wrong_launcher(launched: int) -> int:
    """`granucond solve` started as one of `launched` ranks whose MPI_COMM_WORLD has one rank:
    the launcher is not the MPI that PETSc links; refused (rank 0 says it, every rank exits 2)
    rather than `launched` copies of a serial solve writing the same files."""
    from granucond_fmu.dem import lammps_mpi

    if lammps_mpi.launched()[1] != 0:
        return 2
    raise GranuCondError(
        f"solve under a launcher of {launched} ranks, but PETSc's MPI sees 1: launch it with the "
        "MPI that PETSc is built on (Debian's: Open MPI, `mpirun.openmpi -np N granucond solve "
        "... --solver petsc`; the `mpiexec` of the lammps extra is MPICH's, for `granucond run` "
        "with engine = \"lammps\")")


def _cmd_solve(args, distributed=False):
    from granucond_fmu.io.outputs import summary, write_all
    from granucond_fmu.simulation import Simulation

    scene = scene_of(args.scene)
    note_packing_at_start(scene, "solve")
    if args.solver:
        scene.conductivity.solver = args.solver
    if distributed and scene.conductivity.solver != "petsc":
        raise GranuCondError(f"solve under mpirun: solver = {scene.conductivity.solver!r} runs on "
                             "one process; give --solver petsc (the rows are then distributed "
                             "over the ranks) or run without mpirun")
    sim = Simulation(scene, log=lambda s: print(s, file=sys.stderr))
    if args.effective_conductivity:
        return _solve_effective_conductivity(scene, sim, args)
    refuse_untouched_voltage_electrodes(scene, sim, "solve")
    result = sim.solve()
    if result is None:  # solve_system = no: the network is built, nothing is solved
        net = sim.network
        if args.json:
            print(json.dumps({"solve_system": False,
                              "contacts": {"particle_particle": int(len(net.G)),
                                           "particle_wall": int(len(net.wG))}}))
        else:
            print(f"GranuCond solve: {scene.file or '<scene>'}\n  solve_system = no: the network "
                  f"was built ({len(net.G)} particle-particle, {len(net.wG)} particle-mesh "
                  "contacts) but not solved")
        return 0
    if args.out:
        try:
            write_all(args.out, scene, result)
        except OSError as e:
            raise GranuCondError(f"--out {args.out}: cannot write the output files: "
                                 f"{e.strerror or e} (give a directory that can be created or "
                                 "written)") from None
    if args.json:
        print(json.dumps(summary(result)))
    else:
        print_summary(scene, result)
        if args.out:
            print(f"  written          {args.out}/particles.csv, particle_contact_network.csv, "
                  "wall_contact_network.csv, summary.json")
    return 0


def _solve_effective_conductivity(scene, sim, args):
    """`granucond solve SCENE --effective-conductivity`: sigma_eff of the periodic cell, as a
    summary or one JSON object (io.outputs.effective_conductivity_summary)."""
    from granucond_fmu.io.outputs import effective_conductivity_summary

    d = effective_conductivity_summary(scene, sim.effective_conductivity())
    if args.json:
        print(json.dumps(d))
        return 0
    w = sys.stdout.write
    w(f"GranuCond solve --effective-conductivity: {scene.file or '<scene>'}\n")
    w(f"  cell             {' x '.join(f'{v:.6g}' for v in d['box']['side'])} m, "
      f"{d['particles']} particles, volume fraction {d['volume_fraction']:.4g}\n")
    w(f"  contacts         {d['contacts']}, coordination Z = {d['coordination']:.4g}, "
      f"{100 * d['percolating_fraction']:.1f} % of the conducting spheres in clusters that "
      "wrap around the cell\n")
    w("  sigma_eff [S/m]  " + "\n                   ".join(
        " ".join(f"{v:>14.6g}" for v in row) for row in d["effective_conductivity"]) + "\n")
    w("  eigenvalues      " + " ".join(f"{v:.6g}" for v in d["eigenvalues"]) + " S/m\n")
    w(f"  bulk             {d['bulk_material']}: {d['bulk_conductivity']:.6g} S/m; "
      "sigma_eff/sigma_bulk eigenvalues "
      + " ".join(f"{v:.6g}" for v in d["eigenvalue_ratio"]) + "\n")
    s = d["solver"]
    w(f"  solver           {s['method']}, {s['iterations']} iterations, node residual "
      f"{s['residual']:.2e}, flux/energy mismatch {s['flux_mismatch']:.2e}\n")
    return 0


def cmd_run(args):
    """`granucond run` (see _run_scene), with numba's compilations said on stderr as they start
    (an empty cache: a minute or more of compiling, CompileNote); the note stops listening
    whatever the run's outcome. Under `mpiexec -np N` (N > 1) see _run_ranks."""
    from granucond_fmu.dem import lammps_mpi

    ranks, rank, launcher = lammps_mpi.launched()
    if ranks > 1:
        return _run_ranks(args, ranks, rank, launcher)
    return _run_noted(args)


def _run_noted(args, scene=None):
    from granucond_fmu.io.progress import CompileNote

    compile_note = CompileNote(quiet=args.quiet).start()
    try:
        return _run_scene(args, scene, compiling=compile_note.seconds)
    finally:
        compile_note.stop()


def _run_ranks(args, ranks: int, rank: int, launcher: str) -> int:
    """`mpiexec -np N granucond run SCENE` with `engine = "lammps"`: LAMMPS spans the N ranks,
    rank 0 runs everything else (dem.lammps_mpi). Refused with one line (rank 0 says it, every
    rank exits non-zero): Open MPI's mpirun (this LAMMPS is built on MPICH), the built-in engine
    (one process with numba threads: N copies would each run the whole scene, or N - 1 ranks
    would idle), and solver petsc (refuse_lammps_with_petsc)."""
    from granucond_fmu.dem import lammps_mpi, lammps_runtime

    if launcher == "openmpi":
        if rank == 0:
            raise GranuCondError(
                f"granucond run under Open MPI's mpirun with {ranks} ranks: engine 'lammps' runs "
                "on MPICH (the lammps extra); launch it with MPICH's mpiexec: "
                f"{lammps_runtime.mpiexec() or 'mpiexec'} -np {ranks} granucond run SCENE")
        return 2

    def rank0():
        scene = scene_of(args.scene)
        engine = (scene.simulation or {}).get("engine", SIMULATION["engine"].default)
        where = scene.file or "the scene"
        if engine != "lammps":
            raise GranuCondError(
                f"granucond run under mpiexec with {ranks} ranks: [simulation] engine = "
                f"{engine!r} runs in one process (numba threads); set engine = \"lammps\" in "
                f"{where} to run LAMMPS on the ranks, or run without mpiexec")
        refuse_lammps_with_petsc(scene)
        print(f"granucond run: LAMMPS on {ranks} ranks (MPICH); the electrics, the heat and the "
              "outputs on rank 0", file=sys.stderr)
        return _run_noted(args, scene)

    return lammps_mpi.run_distributed(rank0)


def refuse_lammps_with_petsc(scene) -> None:
    """engine = "lammps" with solver = "petsc": refused in one line (one MPI per process: this
    LAMMPS links MPICH, Debian's PETSc Open MPI)."""
    if ((scene.simulation or {}).get("engine") == "lammps"
            and scene.conductivity.solver == "petsc"):
        raise GranuCondError(f"{scene.file or 'the scene'}: solver = 'petsc' with engine = "
                             f"'lammps': {MPI_CONFLICT}")


def _run_scene(args, scene=None, compiling=None):
    """`granucond run`: exit 0 at the end, 130 after SIGINT (Ctrl-C), 143 after SIGTERM (128 +
    the signal number, as shells report it); the restart file is written in every case.
    compiling() -> seconds spent compiling numba kernels so far (left out of the ETA's rate)."""
    from pathlib import Path

    from granucond_fmu.io.plots import plot_all
    from granucond_fmu.io.progress import Progress
    from granucond_fmu.simulation import Simulation
    from granucond_fmu.simulation.run_folder import run_folder
    from granucond_fmu.simulation.run_loop import resume

    problem = file_problem(args.restart) if args.restart else None
    if problem:  # looked at before any read: a directory or /dev/zero is not "not found"
        raise GranuCondError(f"restart file {problem}: {args.restart}")
    scene = scene_of(args.scene) if scene is None else scene
    refuse_lammps_with_petsc(scene)
    sim = Simulation(scene, log=lambda s: print(s, file=sys.stderr))
    extra = resume(sim, args.restart) if args.restart else None
    # a continued run writes where its restart file is, unless told otherwise
    out = args.out or (str(Path(args.restart).parent) if args.restart else "granucond_out")
    # a static bed (no [simulation]) has no time to show progress over
    progress = (Progress(sim.end_time, quiet=args.quiet, t0=sim.time, paused=compiling)
                if sim.end_time > 0 else None)
    summary = run_folder(sim, out, progress=progress, log=lambda s: print(s, file=sys.stderr),
                         resume=extra)
    if progress is not None:
        progress.close()
    code = 128 + summary.signal if summary.interrupted else 0
    mesh, area = scene.servo_mesh()
    plots = {}
    if summary.rows > 1 and not args.no_plot:
        plots = plot_all(summary.files[0], out, mesh=mesh or "lid", area=area)
    if args.quiet:
        return code
    _print_run_summary(scene, sim, summary, mesh, area, plots)
    return code


def _print_run_summary(scene, sim, summary, mesh, area, plots):
    import math

    w = sys.stdout.write
    w(f"GranuCond run: {scene.file or '<scene>'}\n")
    w(f"  simulated      {summary.time:.6g} s in {summary.seconds:.1f} s wall, "
      f"{'static bed (no DEM steps)' if sim.dem is None else f'{sim.dem.steps} DEM steps'}, "
      f"{summary.solves} electric solves, {sim.superpositions} superpositions\n")
    rows = summary.rows_data
    if mesh is not None and rows:
        w(f"  {'time [s]':>10} {mesh + ' force [N]':>16} "
          f"{'pressure [Pa]' if area else '':>14} {'R_bed [Ohm]':>14}\n")
        step = max(1, len(rows) // 12)
        for r in rows[::step] + ([rows[-1]] if (len(rows) - 1) % step else []):
            f = abs(r.get(f"{mesh}.fz", math.nan))
            p = f"{f / area:14.5g}" if area else " " * 14
            w(f"  {r['time']:>10.4g} {f:>16.5g} {p} {r['electric_resistance']:>14.6g}\n")
    T0, T1 = summary.first.get("temperature_max"), summary.last.get("temperature_max")
    if T0 is not None and not math.isnan(T0):
        w(f"  temperature    mean {summary.last['temperature_mean']:.6g} K, max {T1:.6g} K "
          f"(rise {T1 - T0:.4g} K)\n")
    w(f"  joule power    {summary.last['joule_power']:.6g} W at the end\n")
    for f in summary.files:
        w(f"  written        {f}\n")
    for k in ("run", "compaction"):
        if plots.get(k):
            w(f"  plot           {plots[k]}\n")
    if plots.get("exponent") is not None and not math.isnan(plots["exponent"]):
        from granucond_fmu.io.plots import exponent_text

        # the same text as compaction.png's least-squares legend
        w(f"  compaction     {exponent_text(plots['exponent'])} over "
          f"{plots['fit_points']} distinct loads (Hertz: -1/3)\n")
    if plots.get("compaction_note"):
        w(f"  plot           {plots['compaction_note']}\n")
    if summary.interrupted:
        w("  interrupted: the outputs hold what was computed; continue with --restart\n")


def cmd_bench(args):
    from granucond_fmu.bench.report import command_line

    args.command = command_line()  # the command as run, for the block of --markdown
    if args.what == "dem":
        from granucond_fmu.bench import dem as dem_bench

        return dem_bench.main(args)
    from granucond_fmu.bench import electrics as bench

    return bench.main(args)


def scene_of(path):
    """The scene of every command: the file given, or (None) the built-in default scene,
    granucond_fmu/data/default_scene.toml (the compaction die of the README)."""
    if path is None:
        from granucond_fmu.gallery import default_scene

        return default_scene()
    from granucond_fmu.scene import load_scene

    return load_scene(path)


def note_packing_at_start(scene, command: str) -> None:
    """Say on stderr that `solve` and `netlist` take a moving scene's packing as it starts (t = 0,
    before any DEM step): the default scene's spheres are poured, so nothing touches yet."""
    if not scene.is_static:
        print(f"granucond {command}: {scene.file or '<scene>'} moves ([simulation]): {command} "
              f"takes its {len(scene.particles.radius)} spheres as they start, at t = 0 s; "
              "`granucond run` advances it", file=sys.stderr)


def refuse_untouched_voltage_electrodes(scene, sim, command: str) -> None:
    """A static bed whose voltage electrode touches no sphere carries no current through it
    (R = inf): refused, as a current electrode cut off from every voltage electrode is (both
    named with the file:line of their value). A moving scene at t = 0 is left alone (a poured bed
    touches its lid only later)."""
    from granucond_fmu.electrics.system import untouched_electrodes
    from granucond_fmu.errors import SceneError

    if not scene.is_static:
        return
    sim.build()
    ids = [m.id for m in scene.meshes]
    system = sim.system
    for j, mid in enumerate(system.net.mesh_ids if system is not None else []):
        mesh = scene.mesh_by_id(mid)
        if mesh.kind == "current" and mesh.current != 0.0 and not system.mesh_grounded[j]:
            raise SceneError(f"[[mesh]] {mid!r} current = {mesh.current!r} A: this current "
                             "electrode has no conducting path to a voltage electrode (the bed "
                             "does not join them), so the current cannot flow", key="current",
                             value=mesh.current, file=scene.file,
                             line=scene.line_of("mesh", ids.index(mid), "current"))
    for mid in untouched_electrodes(sim.network):
        mesh = scene.mesh_by_id(mid)
        if mesh.kind != "voltage":
            continue
        k = ids.index(mid)
        raise SceneError(f"[[mesh]] {mid!r} voltage = {mesh.voltage!r} V: this voltage "
                         "electrode touches no particle of the static bed, so no current flows "
                         f"through it (the {command} would report R = inf); move the mesh onto "
                         "the bed or take it out of [enable_electrical_conductivity] meshes",
                         key="voltage",
                         value=mesh.voltage, file=scene.file,
                         line=scene.line_of("mesh", k, "voltage"))


def cmd_fmu(args):
    """`granucond fmu build [--scene SCENE.toml] [-o PATH] [--fmi 2|3] [--cross-check DIR]`, by
    fmu_src/build.py (which loads the scene as scene_of does: it may not import the CLI)."""
    try:
        from fmu_src import build  # shipped beside the package (the wheel, a checkout)
    except ModuleNotFoundError as e:
        if e.name != "fmu_src":
            raise
        raise GranuCondError("the FMU sources (package fmu_src) are not installed beside "
                             "granucond_fmu: reinstall GranuCond from its wheel, or with "
                             "`pip install .` in its checkout") from None
    return build.main(args)


def cmd_netlist(args):
    """`granucond netlist [SCENE] [-o FILE] [--rshunt OHM] [--subckt NAME [--reduced]]`: build the
    scene's network and write it, as a closed DC circuit or as a subcircuit of the bed."""
    from granucond_fmu.simulation import Simulation
    from granucond_fmu.spice.netlist import check_spice_name, write_netlist

    if args.reduced and args.subckt is None:
        raise GranuCondError("--reduced writes the reduced subcircuit: name it with --subckt NAME "
                             "(e.g. --subckt BED --reduced)")
    if args.subckt is not None:
        check_spice_name(args.subckt, "--subckt")
    scene = scene_of(args.scene)
    note_packing_at_start(scene, "netlist")
    sim = Simulation(scene)
    sim.build()
    if args.subckt is not None:
        return write_subckt_of(sim, args)
    refuse_untouched_voltage_electrodes(scene, sim, "netlist")
    if args.output:
        nl = write_netlist(sim, args.output, rshunt=args.rshunt)
        print(f"granucond netlist: {args.output}: {int(nl.pair_written.sum())} + "
              f"{int(nl.wall_written.sum())} resistors, {len(nl.vsources)} voltage and "
              f"{len(nl.isources)} current sources, {nl.floating_clusters} floating clusters "
              + ("tied by rshunt" if args.rshunt is not None else "left out"), file=sys.stderr)
    else:
        write_netlist(sim, sys.stdout, rshunt=args.rshunt)
    return 0


def write_subckt_of(sim, args) -> int:
    """The `--subckt` branch of `granucond netlist`: the subcircuit to -o FILE or stdout. A pin
    that no conducting path joins to another pin is named on stderr (an open terminal, not an
    error: the sources that would make it meaningless are the user's)."""
    from granucond_fmu.spice.netlist import write_subckt

    sc = write_subckt(sim, args.output or sys.stdout, args.subckt, reduced=args.reduced,
                      rshunt=args.rshunt)
    if sc.open_pins:
        print(f"granucond netlist: pins with no conducting path to another pin (open): "
              f"{', '.join(map(repr, sc.open_pins))}", file=sys.stderr)
    if args.output:
        body = (f"{len(sc.pin_R)} resistors between the pins" if sc.reduced else
                f"{int(sc.pair_written.sum())} + {int(sc.wall_written.sum())} resistors, "
                f"{sc.floating_clusters} floating clusters "
                + ("tied by rshunt" if args.rshunt is not None else "left out"))
        print(f"granucond netlist: {args.output}: .subckt {sc.name} {' '.join(sc.pin_nodes)} "
              f"({'reduced' if sc.reduced else 'full'}): {body}", file=sys.stderr)
    return 0


DESCRIPTION = ("GranuCond: DC current and Joule heating through the contact network of a granular "
               "bed. Run a scene in time, solve a static packing, export its contact network as "
               "a SPICE netlist, build the FMI 2.0 co-simulation unit, run the benchmarks.")


def _add_bench_parser(sub) -> None:
    """`granucond bench electrics | dem`: their options."""
    from granucond_fmu.bench import report  # (no numba: the module writes Markdown only)
    from granucond_fmu.solvers.registry import SOLVERS

    b = sub.add_parser("bench", help="benchmarks (print figures, never assert)")
    bsub = b.add_subparsers(dest="what", metavar="WHAT", help="what to time")
    b.set_defaults(helps=b)
    be = bsub.add_parser("electrics", help="network build and solver times on a perturbed FCC bed")
    be.add_argument("--particles", default="100000",
                    help="spheres of the bench bed, or a comma list of sizes run one after the "
                         "other in this process (default 100000)")
    be.add_argument("--solver", "--solvers", dest="solver", default="all",
                    help="solvers to time on the same matrix, comma separated (" + ", ".join(SOLVERS)
                         + ", pyamg = pyamg's smoothed aggregation), or all (default: every "
                         "solver but petsc, and pyamg)")
    be.add_argument("--ranks", default="1",
                    help="rank counts of petsc, comma separated (default 1); k > 1 runs "
                         "`mpirun -np k` after this process has freed its bed")
    be.add_argument("--tol", type=float, default=1e-7,
                    help="relative tolerance of the iterative solvers: error estimate of the "
                         "potentials / voltage span (default 1e-7)")
    be.add_argument("--contrast", type=float, default=1.0,
                    help="conductance contrast of a second material (1 = one material)")
    be.add_argument("--json", action="store_true", help="print the figures as one JSON object")
    report.markdown_option(be, "`electrics`")
    be.set_defaults(func=cmd_bench)
    bd = bsub.add_parser("dem", help="DEM particle-steps per second of a settled bed")
    bd.add_argument("--particles", type=int, default=10_000,
                    help="spheres of the settled bed (default 10000)")
    bd.add_argument("--steps", type=int, default=2000,
                    help="DEM steps timed per run (default 2000)")
    bd.add_argument("--lammps", action="store_true",
                    help="run LAMMPS (lmp) beside it (the default when lmp is installed)")
    bd.add_argument("--no-lammps", action="store_true", help="our figures only")
    bd.add_argument("--repeats", type=int, default=3,
                    help="runs of each engine and thread count, alternating (default 3)")
    bd.add_argument("--threads", default=None,
                    help="thread counts (= LAMMPS ranks), comma separated (default 1,2)")
    bd.add_argument("--engine", default=None,
                    help="the DEM coupled to the electrics (bench/dem_lammps.py): granucond, lammps "
                         "or granucond,lammps in one run, stepped in --chunk steps with the "
                         "coupling's gather, contacts, triggers and network build after each")
    bd.add_argument("--ranks", default="1",
                    help="with --engine lammps: rank counts, comma separated (k > 1: MPICH's "
                         "mpiexec -np k)")
    bd.add_argument("--chunk", type=int, default=100,
                    help="with --engine: steps between two re-solves (default 100)")
    bd.add_argument("--bodies", type=int, default=None,
                    help="time a bed of this many rigid dumbbells instead (body-steps and "
                         "sphere-steps per second, beside the same spheres as single spheres)")
    bd.add_argument("--json", action="store_true", help="print the figures as one JSON object")
    report.markdown_option(bd, "`dem` (with --bodies `dem-bodies`, with --engine `dem-coupling`)")
    bd.set_defaults(func=cmd_bench)


def build_parser():
    from granucond_fmu.solvers.registry import SOLVERS

    from granucond_fmu import __version__

    p = argparse.ArgumentParser(prog="granucond", description=DESCRIPTION, epilog="`granucond COMMAND -h` for the options of a command; GRANUCOND_DEBUG=1 shows the "
               "traceback of an error")
    p.add_argument("--version", action="version", version=f"granucond {__version__}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND", help="what to do")
    p.set_defaults(helps=p)  # what a command without its subcommand prints
    s = sub.add_parser("solve", help="solve the contact network of a static packing")
    s.add_argument("scene", nargs="?", default=None,
                   help="scene file (TOML); without it, the built-in default scene")
    s.add_argument("--json", action="store_true", help="print one JSON object")
    s.add_argument("--out", metavar="DIR", help="write particle and contact-network CSV files")
    s.add_argument("--solver", choices=["auto", *SOLVERS], help="override the scene's solver")
    s.add_argument("--effective-conductivity", action="store_true",
                   help="the 3x3 effective conductivity tensor [S/m] of a periodic cell "
                        "(periodic x, y, z; no electrode meshes needed)")
    s.set_defaults(func=cmd_solve)
    r = sub.add_parser("run", help="advance a scene in time (the main job); without a file, "
                                   "the built-in default scene (a compaction die)")
    r.add_argument("scene", nargs="?", default=None, help="scene file (TOML)")
    r.add_argument("--out", metavar="DIR", help="output folder (default granucond_out)")
    r.add_argument("--quiet", action="store_true", help="no progress bar and no summary")
    r.add_argument("--restart", metavar="FILE",
                   help="continue from a restart file of this scene (into its folder unless "
                        "--out is given)")
    r.add_argument("--no-plot", action="store_true", help="do not write the PNG plots")
    r.set_defaults(func=cmd_run)
    f = sub.add_parser("fmu", help="the FMI 2.0 (or 3.0) co-simulation unit")
    fsub = f.add_subparsers(dest="fmu_command", metavar="COMMAND", help="what to do")
    f.set_defaults(helps=f)
    fb = fsub.add_parser("build",
                         help="build GranuCond.fmu with pythonfmu for a scene's electrodes")
    fb.add_argument("--scene", metavar="SCENE.toml", default=None,
                    help="the scene whose electrodes the FMU serves and which it runs by default "
                         "(default: the built-in default scene)")
    fb.add_argument("-o", "--output", metavar="PATH", default=None,
                    help="where to write the FMU (default ./GranuCond.fmu, with --fmi 3 "
                         "./GranuCond3.fmu)")
    fb.add_argument("--fmi", type=int, choices=(2, 3), default=2,
                    help="FMI version: 2 (GranuCond.fmu, pythonfmu; the default) or 3 "
                         "(GranuCond3.fmu, pythonfmu3: the ports and Y as arrays)")
    fb.add_argument("--cross-check", metavar="DIR", default=None,
                    help="also write the FMU into DIR in the layout of the FMI cross-check "
                         "(fmus/2.0/cs/linux64/GranuCond/<version>/<model>/ with _in.csv, "
                         "_ref.csv simulated by fmpy, _ref.opt, ReadMe.md) and validate it")
    fb.set_defaults(func=cmd_fmu)
    _add_bench_parser(sub)
    n = sub.add_parser("netlist", help="export the solved contact network as a SPICE netlist")
    n.add_argument("scene", nargs="?", default=None,
                   help="scene file (TOML); default: the built-in default scene")
    n.add_argument("-o", "--output", metavar="FILE", help="netlist file (default: stdout)")
    n.add_argument("--rshunt", type=float, default=None,
                   help="tie floating clusters to ground (with --subckt: to the first pin) "
                        "through this resistance [Ohm] instead of leaving them out")
    n.add_argument("--subckt", metavar="NAME", default=None,
                   help="write the bed as `.subckt NAME <one pin per electrode>`, no sources "
                        "(then `.include` it and write `X1 <nodes> NAME`)")
    n.add_argument("--reduced", action="store_true",
                   help="with --subckt: only the k(k-1)/2 resistors of the electrodes' "
                        "conductance matrix (exact at DC, tiny for any bed)")
    n.set_defaults(func=cmd_netlist)
    return p


def main(argv=None) -> int:
    install_log_handler()
    parser = build_parser()
    args = parser.parse_args(argv)
    if getattr(args, "func", None) is None:  # a bare `granucond` (or `granucond fmu`): its help
        args.helps.print_help()
        return 0
    try:
        return args.func(args)
    except GranuCondError as e:
        if os.environ.get("GRANUCOND_DEBUG"):
            raise
        print(f"granucond: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("granucond: interrupted", file=sys.stderr)
        return 130
    except OSError as e:
        # a file that cannot be written or read (a full disk, a read-only folder, --out naming a
        # file): one line naming it; what was written before stays
        if os.environ.get("GRANUCOND_DEBUG"):
            raise
        where = e.filename if e.filename is not None else "a file"
        print(f"granucond: error: {where}: {e.strerror or e}", file=sys.stderr)
        return 2
    except MemoryError:
        if os.environ.get("GRANUCOND_DEBUG"):
            raise
        print("granucond: error: out of memory (the scene is larger than this machine holds)",
              file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
