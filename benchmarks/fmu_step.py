"""Benchmark of GranuCond.fmu's do_step against a trivial pythonfmu FMU (prints, never asserts).

    python benchmarks/fmu_step.py [--steps 20000] [--dynamic-steps 20] [--json]

1. Microseconds per do_step on an unchanged network, all in one process, the cases measured in
   turn (--repeats rounds of --steps steps each; medians and minima over the rounds, the load
   average before and after), for
   * a trivial pythonfmu FMU (y = x) with pythonfmu's stock binary: the floor of pythonfmu + fmpy
     per call, the baseline of the ratios; and the same FMU with GranuCond's patched binary
     (fmu_src/wrapper), to show what the binary's call path saves;
   * GranuCond.fmu on the static bed (gallery.static_bed as a scene file, gallery.write_static_bed:
     2048 spheres, no heat transfer): do_step alone,
     and set lid.voltage (a new value every step) + do_step + get lid.current;
   * GranuCond.fmu on the small static bed with heat transfer (500 spheres, a step of 0.1 ms):
     the heat advance, and set + do_step + get, where each new voltage gives new heat sources;
   * "before": the same FMU instances with the per-step fast paths off (slave.fast_paths = False:
     the checked generic path, the full superposition for every new input, heat steps one by one
     with the stability bound computed anew, HeatTransfer.kernel = False), in the same run. It
     still has the new binary and the unrolled y = H u, so it is a little faster than the code
     before them was (README, FMU speed: that tree measured alongside).
2. Steps per second when every step moves the particles and re-solves: the small bed with DEM
   (fmu_src/testing.dynamic_scene_toml: skin_distance 1e-12 m) and a communication step of 50 DEM
   steps (one re-solve, k = 2 port solves, per step).
3. First-step latency (instantiate, initialize, first step) of a fresh process, with a cold and
   then a warm numba cache (GRANUCOND_FMU_CACHE in a temporary folder).

    python benchmarks/fmu_step.py --exit-runs 60 [--stock-wrapper]

4. Exit: N fresh processes, two at a time, each a user's fmpy script (simulate_fmu on the small
   bed with heat, 10 steps, nothing done at exit); counts the exit codes. --stock-wrapper builds
   the FMU with pythonfmu's stock binary instead of GranuCond's patched one
   (fmu_src/wrapper/README.md), to measure what the patch changes.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import textwrap
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "fmu_src"))
import testing  # noqa: E402

from granucond_fmu.bench import report  # noqa: E402

TRIVIAL = '''
from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real


class NAME(Fmi2Slave):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.modelName = "Trivial"
        self.x = 0.0
        self.y = 0.0
        self.register_variable(Real("x", causality=Fmi2Causality.input,
                                    variability=Fmi2Variability.continuous))
        self.register_variable(Real("y", causality=Fmi2Causality.output,
                                    variability=Fmi2Variability.continuous))

    def do_step(self, current_time, step_size):
        self.y = self.x
        return True
'''


def trivial_fmu(folder: Path, name: str, patched: bool) -> Path:
    """The trivial FMU (module and class `name`: unique per FMU in one process), with pythonfmu's
    stock binary or with GranuCond's patched one (fmu_src/build.py export_library)."""
    import zipfile

    from pythonfmu import FmuBuilder

    (folder / f"{name}.py").write_text(TRIVIAL.replace("NAME", name))
    fmu = Path(FmuBuilder.build_FMU(folder / f"{name}.py", dest=folder / f"{name}.fmu"))
    if patched:
        lib, why = testing._build_module().export_library()
        if lib is None:
            raise RuntimeError(f"no patched wrapper: {why}")
        member = f"binaries/linux64/{name}.so"
        new = fmu.with_name(fmu.name + ".tmp")
        with zipfile.ZipFile(fmu) as zin, zipfile.ZipFile(new, "w") as zout:
            for item in zin.infolist():
                data = lib.read_bytes() if item.filename == member else zin.read(item.filename)
                zout.writestr(item, data)
        os.replace(new, fmu)
    return fmu


def slave_object(instance_name: str):
    """The Python slave object of the GranuCond FMU instance of that name in this process (the
    FMU runs in this interpreter), to switch its fast paths off for the reference."""
    import gc

    mod = sys.modules["granucond_bed_slave"]
    return next(o for o in gc.get_objects()
                if isinstance(o, mod.GranuCondBedFMU) and o.instance_name == instance_name)


def per_step(slave, n, h, set_name=None, get_name=None, values=(1e-3, 2e-3, 3e-3), cpu=False):
    """Microseconds per step: do_step only, or set + do_step + get; wall-clock time, or with
    cpu=True (wall, CPU) pairs: the process's CPU time, which a loaded machine inflates less
    (the FMU runs in this process, in this thread)."""
    fmu = slave.fmu
    t = slave.time
    if set_name is None:
        c0, t0 = time.process_time(), time.perf_counter()
        for _ in range(n):
            fmu.doStep(t, h)
            t += h
        dt, dc = time.perf_counter() - t0, time.process_time() - c0
    else:
        vs, vg = [slave.vr(set_name)], [slave.vr(get_name)]
        m = len(values)
        c0, t0 = time.process_time(), time.perf_counter()
        for k in range(n):
            fmu.setReal(vs, [values[k % m]])
            fmu.doStep(t, h)
            fmu.getReal(vg)
            t += h
        dt, dc = time.perf_counter() - t0, time.process_time() - c0
    slave.time = t
    return (1e6 * dt / n, 1e6 * dc / n) if cpu else 1e6 * dt / n


CASES = {  # name: (what, FMU, scene, h [s], set name, get name, set values, reference)
    "trivial": ("trivial pythonfmu FMU (stock binary)", "trivial", None, 1e-3, "x", "y",
                (1e-3, 2e-3, 3e-3), False),
    "trivial_patched": ("trivial FMU, GranuCond's binary", "trivial_patched", None, 1e-3, "x",
                        "y", (1e-3, 2e-3, 3e-3), False),
    "bed": ("static bed, 2048 spheres", "bed", "static", 1e-3, "lid.voltage", "lid.current",
            (1e-3, 2e-3, 3e-3), False),
    "bed_before": ("  before (fast paths off)", "bed", "static", 1e-3, "lid.voltage",
                   "lid.current", (1e-3, 2e-3, 3e-3), True),
    "heat": ("static bed + heat, 500 spheres", "bed", "heat", 1e-4, "lid.voltage",
             "lid.current", (0.01, 0.02), False),
    "heat_before": ("  before (fast paths off)", "bed", "heat", 1e-4, "lid.voltage",
                    "lid.current", (0.01, 0.02), True),
}


def unchanged_network(tmp, bed_fmu, static_scene, heat_scene, steps, repeats) -> dict:
    """Section 1: us per do_step and per set + do_step + get, each case measured `repeats`
    times in turn (steps per round; the heat cases a tenth of them), medians and minima."""
    import statistics

    fmus = {"trivial": trivial_fmu(tmp, "GranuCondBenchTrivial", False),
            "trivial_patched": trivial_fmu(tmp, "GranuCondBenchTrivialPatched", True),
            "bed": bed_fmu}
    scenes = {"static": static_scene, "heat": heat_scene}
    slaves = {}
    for name, (_, fmu, scene, *_, ref) in CASES.items():
        sl = testing.Slave(fmus[fmu], name, logging=False)
        sl.init(**({"scene_file": str(scenes[scene])} if scene else {}))
        if ref:
            obj = slave_object(name)
            obj.fast_paths = False
            if obj.sim.heat is not None:
                obj.sim.heat.kernel = False
        slaves[name] = sl
    solves0 = {k: sl["solves"] for k, sl in slaves.items() if CASES[k][2]}
    out = {k: {"step": [], "set_step_get": []} for k in CASES}
    load0 = os.getloadavg()
    for _ in range(repeats):
        for name, (_, fmu, scene, h, sname, gname, values, ref) in CASES.items():
            n = steps // 10 if scene == "heat" else steps
            if ref and scene == "heat":
                n = max(1, n // 10)
            sl = slaves[name]
            out[name]["step"].append(per_step(sl, n, h, cpu=True))
            out[name]["set_step_get"].append(per_step(sl, n, h, sname, gname, values, cpu=True))
    load1 = os.getloadavg()
    res = {"load_average_before": load0, "load_average_after": load1, "repeats": repeats,
           "steps": steps}
    for name, d in out.items():
        for kind, xs in d.items():
            res[f"{name}_{kind}_us"] = statistics.median(x[0] for x in xs)
            res[f"{name}_{kind}_us_min"] = min(x[0] for x in xs)
            res[f"{name}_{kind}_cpu_us"] = statistics.median(x[1] for x in xs)
    res["sparse_solves_during_runs"] = sum(slaves[k]["solves"] - v for k, v in solves0.items())
    for sl in slaves.values():
        sl.close()
    return res


def latency(fmu_path, cache_dir, scene_file) -> dict:
    """instantiate + initialize (scene_file) + first step in a fresh interpreter [s]."""
    code = textwrap.dedent(f"""
        import json, sys, time
        sys.path.insert(0, {str(ROOT / 'fmu_src')!r})
        t0 = time.perf_counter()
        import testing
        bed = testing.Slave({str(fmu_path)!r})
        t1 = time.perf_counter()
        bed.init(scene_file={str(scene_file)!r})
        t2 = time.perf_counter()
        bed.step(1e-3)
        t3 = time.perf_counter()
        bed.close()
        print(json.dumps(dict(instantiate=t1 - t0, initialize=t2 - t1, first_step=t3 - t2)))
    """)
    env = dict(os.environ, GRANUCOND_FMU_CACHE=str(cache_dir))
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                         cwd=tempfile.gettempdir(), check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def exit_runs(n: int, patched: bool) -> dict:
    """Exit codes of n fresh fmpy processes (two at a time) on the small bed with heat."""
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        scene = testing.static_scene_toml(tmp / "heat.toml")
        fmu = testing.build_once(tmp, str(scene), patched_wrapper=patched)
        script = testing.fmpy_script(fmu, scene)
        out = testing.run_pairs([[sys.executable, "-c", script]] * n, tmp)
    codes = {}
    for rc, o, e in out:
        codes[rc] = codes.get(rc, 0) + 1
    outputs = {o.split()[-2] if o.split() else "" for rc, o, e in out}
    res = {"wrapper": "patched" if patched else "stock", "runs": n, "exit_codes": codes,
           "died": n - codes.get(0, 0), "distinct_lid_currents": len(outputs),
           "messages": sorted({e.strip().splitlines()[-1] for rc, o, e in out if rc and e})}
    print(json.dumps(res, indent=1))
    return res


def markdown(res: dict) -> str:
    """The figures as the Markdown of the block `fmu-step` (granucond_fmu.bench.report): wall clock
    and process CPU time per call, each with its ratio to the trivial FMU's."""
    def us(v):
        return f"{v:.3g} us" if v < 1000 else f"{v:.0f} us"

    rows = []
    for name, (what, *_) in CASES.items():
        row = [what.strip()]
        for kind in ("step", "set_step_get"):
            w, w0 = res[f"{name}_{kind}_us"], res[f"trivial_{kind}_us"]
            c, c0 = res[f"{name}_{kind}_cpu_us"], res[f"trivial_{kind}_cpu_us"]
            row += [f"{us(w)} ({w / w0:.3g})", f"{us(c)} ({c / c0:.3g})"]
        rows.append(row)
    text = report.table(["FMU, unchanged network", "do_step, wall (vs trivial)", "CPU (vs trivial)",
                         "set + do_step + get, wall", "CPU"], rows)
    text += (f"\nMedians of {res['repeats']} rounds of {res['steps']} steps (the heat bed a tenth, "
             f"fast paths off a hundredth). A 500-sphere DEM bed re-solving every step (h = "
             f"{res['dynamic_comm_step_s']:.3g} s = 50 DEM steps, "
             f"{res['dynamic_solves_per_step']:.1f} sparse solves a step): "
             f"{res['dynamic_steps_per_s']:.1f} steps/s.")
    for k in ("cold", "warm"):
        if f"latency_{k}_s" in res:
            L = res[f"latency_{k}_s"]
            text += (f" First start with a {k} numba cache: instantiate {L['instantiate']:.2f} s, "
                     f"initialize {L['initialize']:.2f} s, first step {L['first_step']:.3f} s.")
    return text + "\n"


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--steps", type=int, default=10000, help="steps per unchanged-network round")
    p.add_argument("--repeats", type=int, default=11, help="rounds of the unchanged-network runs")
    p.add_argument("--dynamic-steps", type=int, default=20, help="re-solving steps")
    p.add_argument("--no-latency", action="store_true", help="skip the fresh-process latency")
    p.add_argument("--json", action="store_true", help="print the figures as one JSON object")
    report.markdown_option(p, "`fmu-step`")
    p.add_argument("--exit-runs", type=int, default=0, metavar="N",
                   help="only count the exit codes of N fresh fmpy processes")
    p.add_argument("--stock-wrapper", action="store_true",
                   help="with --exit-runs: the FMU with pythonfmu's stock binary")
    a = p.parse_args(argv)
    if a.exit_runs:
        return exit_runs(a.exit_runs, not a.stock_wrapper)
    report.check_writable(a.markdown, "fmu-step")
    run_info = report.Run()
    res = {}
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        bed_fmu = testing.build_once(tmp)
        heat_scene = testing.static_scene_toml(tmp / "heat.toml")
        dyn_scene = testing.dynamic_scene_toml(tmp / "dyn.toml")
        from granucond_fmu.gallery import write_static_bed

        static_scene = write_static_bed(tmp / "static_bed")  # the 2048-sphere bed, no DEM

        if not a.no_latency:  # first, before this process warms anything
            cache = tmp / "numba_cache"
            res["latency_cold_s"] = latency(bed_fmu, cache, static_scene)
            res["latency_warm_s"] = latency(bed_fmu, cache, static_scene)

        res.update(unchanged_network(tmp, bed_fmu, static_scene, heat_scene, a.steps,
                                     a.repeats))

        from granucond_fmu.scene import load_scene
        from granucond_fmu.simulation import Simulation

        probe = Simulation(load_scene(dyn_scene))
        probe.initialize()
        h = 50 * probe.dem.dt
        dyn = testing.Slave(bed_fmu, "dyn", logging=False)
        t0 = time.perf_counter()
        dyn.init(scene_file=str(dyn_scene))
        res["dynamic_init_s"] = time.perf_counter() - t0
        dyn.step(h)  # compile what the first step needs
        s0 = dyn["solves"]
        t0 = time.perf_counter()
        for _ in range(a.dynamic_steps):
            dyn.step(h)
        dt = time.perf_counter() - t0
        res["dynamic_particles"] = 500
        res["dynamic_comm_step_s"] = h
        res["dynamic_steps_per_s"] = a.dynamic_steps / dt
        res["dynamic_solves_per_step"] = (dyn["solves"] - s0) / a.dynamic_steps
        dyn.close()
    report.write_all(a.markdown, "fmu-step", run_info, markdown(res), log=lambda s: print(s, file=sys.stderr))
    if a.json:
        print(json.dumps(res, indent=1))
        return res
    L0, L1 = res["load_average_before"], res["load_average_after"]
    print(f"GranuCond.fmu do_step (fmpy FMU2Slave loop, this machine, now): medians of "
          f"{res['repeats']} rounds of {res['steps']} steps (heat: a tenth; before: a hundredth), "
          f"wall clock [min] and process CPU time; load average {L0[0]:.2f} before, "
          f"{L1[0]:.2f} after")
    print(f"  {'':34s} {'do_step us':>10s} {'[min]':>7s} {'x':>6s} {'CPU us':>8s} {'x':>6s}   "
          f"{'set+step+get':>12s} {'[min]':>7s} {'x':>6s} {'CPU us':>8s} {'x':>6s}")
    for name, (what, *_) in CASES.items():
        cols = []
        for kind in ("step", "set_step_get"):
            w, m, c = (res[f"{name}_{kind}_us"], res[f"{name}_{kind}_us_min"],
                       res[f"{name}_{kind}_cpu_us"])
            w0, c0 = res[f"trivial_{kind}_us"], res[f"trivial_{kind}_cpu_us"]
            cols.append(f"{w:10.2f} {m:7.2f} {w / w0:6.2f} {c:8.2f} {c / c0:6.2f}")
        print(f"  {what:34s} {cols[0]}   {cols[1]:>}")
    print(f"  (sparse solves during the runs: {res['sparse_solves_during_runs']}; the fast paths "
          "give the outputs of the reference: tests/fmu/test_speed.py)")
    print(f"  DEM bed, 500 spheres, re-solve each step: {res['dynamic_steps_per_s']:.2f} steps/s "
          f"(h = {res['dynamic_comm_step_s']:.3g} s = 50 DEM steps, "
          f"{res['dynamic_solves_per_step']:.1f} sparse solves/step)")
    if "latency_cold_s" in res:
        for k in ("cold", "warm"):
            L = res[f"latency_{k}_s"]
            print(f"  first start, {k} numba cache: instantiate {L['instantiate']:.2f} s, "
                  f"initialize {L['initialize']:.2f} s, first step {L['first_step']:.3f} s")
    return res


if __name__ == "__main__":
    sys.exit(report.script_main(main))
