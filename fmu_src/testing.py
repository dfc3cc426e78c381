"""Helpers shared by the FMU tests, the co-simulation example and the benchmark (not bundled).

    fmu = build_once(folder)                 # GranuCond.fmu, built once per process
    scene = static_scene_toml(path)          # a small static bed (500 spheres) as a scene file
    three = three_electrode_scene_toml(path)  # the same with a third (current) electrode
    bed = Slave(fmu, "bed")                  # a hand-written fmpy FMU2Slave loop with a log
    bed3 = Slave3(fmu3, "bed3")              # the same through FMU3Slave (GranuCond3.fmu)
    bed.init(scene_file=str(scene)); bed.step(0.0, 1e-3); bed["lid.current"]
    host = c_host(folder)                    # fmu_src/c_host/host.c compiled (None: no compiler)
    out = run_c_host(host, unzip_dir, scene, n=10, h=1e-3, lid_voltage=0.01)  # no Python env
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
SEED = ROOT / "examples" / "seed_voltage"
_BUILT: dict = {}


def build_module():
    """fmu_src/build.py as a module: build(), variable_table(), default_experiment(), its
    modeldescription."""
    from fmu_src import build

    return build


_build_module = build_module  # the name benchmarks/fmu_step.py calls


def build_once(folder, scene_path=None, *, patched_wrapper: bool = True) -> Path:
    """GranuCond.fmu for scene_path (None: the default scene, the compaction die) in folder,
    built once per process (patched_wrapper=False: with pythonfmu's stock binary)."""
    key = (str(scene_path), patched_wrapper)
    if key not in _BUILT:
        name = "GranuCond.fmu" if patched_wrapper else "stock/GranuCond.fmu"
        _BUILT[key] = build_module().build(Path(folder) / name, scene_path,
                                            patched_wrapper=patched_wrapper)
    return _BUILT[key]


def fmpy_script(fmu, scene, *, steps: int = 10, h: float = 1e-3, lid_voltage: float = 0.01) -> str:
    """A user's fmpy script: simulate_fmu on the FMU (scene_file, lid.voltage [V]), steps of h
    [s], print the last lid.current [A] and temperature_mean [K]; nothing done at exit."""
    return (f"import fmpy\n"
            f"r = fmpy.simulate_fmu({str(fmu)!r}, start_time=0.0, stop_time={steps * h!r}, "
            f"step_size={h!r}, start_values={{'scene_file': {str(scene)!r}, "
            f"'lid.voltage': {lid_voltage!r}}}, output=['lid.current', 'temperature_mean'])\n"
            f"print(repr(float(r['lid.current'][-1])), "
            f"repr(float(r['temperature_mean'][-1])))\n")


def run_pairs(commands, cwd, env=None, timeout: float = 600.0) -> list:
    """Run the commands (argv lists) two at a time, each in a fresh process; returns
    (returncode, stdout, stderr) of each, in order."""
    out = []
    for k in range(0, len(commands), 2):
        procs = [subprocess.Popen(c, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                  env=env, cwd=cwd) for c in commands[k:k + 2]]
        for p in procs:
            o, e = p.communicate(timeout=timeout)
            out.append((p.returncode, o, e))
    return out


def static_scene_toml(path, *, heat: bool = True, lid_voltage: float = 0.01,
                      floor_temperature: float | None = 293.15) -> Path:
    """Write the small static copper bed (gallery.small_copper_bed_toml: the seed's 500-sphere
    FCC bed of examples/seed_voltage between floor at 0 V and lid at lid_voltage [V], electric
    heating; heat=True: heat transfer, the floor a bath at floor_temperature [K]) to path."""
    # imported here: the benchmark's latency clock starts before `import testing`
    from granucond_fmu.gallery import small_copper_bed_toml

    path = Path(path)
    path.write_text(small_copper_bed_toml(SEED, heat=heat, lid_voltage=lid_voltage,
                                          floor_temperature=floor_temperature))
    return path


def three_electrode_scene_toml(path, *, side_current: float = 1e-3) -> Path:
    """The small static bed of static_scene_toml (floor 0 V, lid 10 mV, heat transfer) with a
    third electrode: the plate "side" (normal x, 8 mm square) touching the spheres of the x = 0
    face by 50 nm, a current electrode of side_current [A]; written to path."""
    path = static_scene_toml(path)
    side = ('[[mesh]]\nid = "side"\ntype = "plate"\nnormal = "x"\n'
            # the seed's spheres of radius 0.5 mm have centres from x = -3e-7 m: the face at
            # -0.49995 mm overlaps those of the x = 0 column
            'center = [-0.00049995, 0.0032, 0.0035]\nsize = [0.008, 0.008]\n'
            f'material = "copper"\ncurrent = {side_current!r}\n\n')
    text = path.read_text().replace("[particles]", side + "[particles]", 1)
    text = text.replace('meshes = ["floor", "lid"]', 'meshes = ["floor", "lid", "side"]', 1)
    path.write_text(text)
    return path


class Slave:
    """One FMU instance driven by hand through fmpy's FMU2Slave, its log kept in .messages
    [(status, message)]; values by name."""

    def __init__(self, fmu_path, instance_name="bed", *, unzip_dir=None, logging=True):
        from fmpy import extract, read_model_description
        from fmpy.fmi2 import (FMU2Slave, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                               fmi2CallbackFunctions, fmi2CallbackLoggerTYPE)
        from fmpy.fmi1 import calloc, free

        self.md = read_model_description(str(fmu_path))
        self.vars = {v.name: v for v in self.md.modelVariables}
        self.unzip_dir = unzip_dir or extract(str(fmu_path))
        self.messages: list = []

        def logger(env, name, status, category, message):
            # the message is a printf format without arguments: undo the slave's '%%'
            text = message.decode("utf-8", "replace").replace("%%", "%")
            self.messages.append((int(status), text))

        cb = fmi2CallbackFunctions()
        cb.logger = fmi2CallbackLoggerTYPE(logger)
        cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        # no fmpy.logging.addLoggerProxy: with it, fmpy 0.3.32 corrupted the heap at exit in about
        # 1 run of 6 here (only with logging on; never without the proxy)
        self._cb = cb
        self.fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=self.unzip_dir,
                             modelIdentifier=self.md.coSimulation.modelIdentifier,
                             instanceName=instance_name)
        self.fmu.instantiate(callbacks=cb, loggingOn=logging)
        self.time = 0.0

    def vr(self, name) -> int:
        return self.vars[name].valueReference

    def set(self, **values):
        self.set_values(values)

    def set_values(self, values: dict):
        for name, x in values.items():
            v = self.vars[name]
            if v.type == "Real":
                self.fmu.setReal([v.valueReference], [float(x)])
            elif v.type == "Integer":
                self.fmu.setInteger([v.valueReference], [int(x)])
            else:
                self.fmu.setString([v.valueReference], [str(x)])

    def __getitem__(self, name):
        v = self.vars[name]
        if v.type == "Real":
            return self.fmu.getReal([v.valueReference])[0]
        if v.type == "Integer":
            return self.fmu.getInteger([v.valueReference])[0]
        return self.fmu.getString([v.valueReference])[0].decode() if isinstance(
            self.fmu.getString([v.valueReference])[0], bytes) else self.fmu.getString(
            [v.valueReference])[0]

    def reals(self, names=None) -> dict:
        names = names or [n for n, v in self.vars.items() if v.type == "Real"]
        return dict(zip(names, self.fmu.getReal([self.vr(n) for n in names])))

    def init(self, start_time=0.0, **values):
        self.fmu.setupExperiment(startTime=start_time)
        self.set_values(values)
        self.fmu.enterInitializationMode()
        self.fmu.exitInitializationMode()
        self.time = start_time

    def step(self, h):
        self.fmu.doStep(currentCommunicationPoint=self.time, communicationStepSize=h)
        self.time += h

    def errors(self):
        return [m for s, m in self.messages if s >= 3]

    def close(self):
        try:
            self.fmu.terminate()
        finally:
            self.fmu.freeInstance()


class Slave3:
    """One FMI 3.0 instance (GranuCond3.fmu) driven by hand through fmpy's FMU3Slave, its log
    kept in .messages [(status, message)]; values by name, an array as a list (row-major)."""

    def __init__(self, fmu_path, instance_name="bed3", *, unzip_dir=None, logging=True):
        from fmpy import extract, read_model_description
        from fmpy.fmi3 import FMU3Slave

        self.md = read_model_description(str(fmu_path))
        self.vars = {v.name: v for v in self.md.modelVariables}
        self.unzip_dir = unzip_dir or extract(str(fmu_path))
        self.messages: list = []

        def logger(env, status, category, message):
            self.messages.append((int(status), message.decode("utf-8", "replace")))

        self.fmu = FMU3Slave(guid=self.md.guid, unzipDirectory=self.unzip_dir,
                             modelIdentifier=self.md.coSimulation.modelIdentifier,
                             instanceName=instance_name)
        self.fmu.instantiate(loggingOn=logging, logMessage=logger)
        self.time = 0.0

    def size(self, name) -> int:
        """The number of elements of a variable (1 for a scalar; an array's from the start
        values of its structural parameters)."""
        n = 1
        for d in self.vars[name].dimensions:
            n *= int(d.start) if d.start is not None else int(
                next(v for v in self.md.modelVariables
                     if v.valueReference == d.valueReference).start)
        return n

    def set_values(self, values: dict):
        for name, x in values.items():
            v = self.vars[name]
            if v.type == "Float64":
                xs = [float(y) for y in (x if isinstance(x, (list, tuple)) else [x])]
                self.fmu.setFloat64([v.valueReference], xs)
            elif v.type == "Int32":
                self.fmu.setInt32([v.valueReference], [int(x)])
            elif v.type == "UInt64":
                self.fmu.setUInt64([v.valueReference], [int(x)])
            else:
                self.fmu.setString([v.valueReference], [str(x)])

    def __getitem__(self, name):
        v = self.vars[name]
        n = self.size(name)
        if v.type == "Float64":
            out = self.fmu.getFloat64([v.valueReference], n)
        elif v.type == "Int32":
            out = self.fmu.getInt32([v.valueReference], n)
        elif v.type == "UInt64":
            out = self.fmu.getUInt64([v.valueReference], n)
        else:
            out = [x.decode() if isinstance(x, bytes) else x
                   for x in self.fmu.getString([v.valueReference], n)]
        return out if v.dimensions else out[0]

    def init(self, **values):
        self.set_values(values)
        self.fmu.enterInitializationMode(startTime=0.0)
        self.fmu.exitInitializationMode()
        self.time = 0.0

    def step(self, h):
        """fmi3DoStep(time, h); returns fmpy's (eventHandlingNeeded, terminateSimulation,
        earlyReturn, lastSuccessfulTime)."""
        out = self.fmu.doStep(currentCommunicationPoint=self.time, communicationStepSize=h)
        self.time += h
        return out

    def errors(self):
        return [m for s, m in self.messages if s >= 3]

    def close(self):
        try:
            self.fmu.terminate()
        finally:
            self.fmu.freeInstance()


def dynamic_scene_toml(path, *, skin_distance: float = 1e-12, amplitude: float = 2e-7,
                       frequency: float = 200.0, duration: float = 1.0) -> Path:
    """The small bed with DEM (no gravity), the lid oscillating (amplitude [m], frequency [Hz])
    on the packing it presses 1 um into; skin_distance [m] tiny so that every DEM chunk (50 steps)
    re-solves the network."""
    path = Path(path)
    text = static_scene_toml(path, heat=False).read_text()
    text = text.replace('voltage = 0.01\n', 'voltage = 0.01\n\n[mesh.motion]\nkind = "oscillation"\n'
                        f'direction = [0.0, 0.0, -1.0]\namplitude = {amplitude!r}\n'
                        f'frequency = {frequency!r}\n', 1)
    text = text.replace('enable_electric_heating = "yes"\n',
                        f'enable_electric_heating = "yes"\nskin_distance = {skin_distance!r}\n')
    text += (f'\n[simulation]\nduration = {duration!r}\ntimestep = "auto"\n'
             'gravity = [0.0, 0.0, 0.0]\n')
    path.write_text(text)
    return path


def c_host(folder) -> Path | None:
    """fmu_src/c_host/host.c (a plain C FMI 2.0 co-simulation master, libdl only: no libpython
    linked, so the FMU has to find its interpreter) compiled into folder; None without a C
    compiler."""
    cc = os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc")
    if not cc:
        return None
    exe = Path(folder) / "granucond_c_host"
    subprocess.run([cc, "-O1", "-Wall", f"-I{HERE / 'wrapper' / 'fmi'}",
                    str(HERE / "c_host" / "host.c"), "-o", str(exe), "-ldl"], check=True,
                   capture_output=True)
    return exe


# environment variables that change the numbers, not whether the FMU runs: OpenBLAS's kernel
# choice (OPENBLAS_CORETYPE) changes the moving bed's outputs by ~0.5 % (the DEM amplifies the
# rounding), so a host compared with an in-process run gets the same ones
NUMERIC_ENV = ("OPENBLAS_", "OMP_", "MKL_", "NUMBA_")


def empty_env(*, numerics: bool = False) -> dict:
    """An empty environment, as `env -i PATH=... HOME=...`: PATH and HOME only (HOME: the numba
    cache of the FMU's package under ~/.cache/granucond); numerics=True adds this process's
    NUMERIC_ENV variables."""
    env = {k: os.environ[k] for k in ("PATH", "HOME") if k in os.environ}
    if numerics:
        env.update({k: v for k, v in os.environ.items() if k.startswith(NUMERIC_ENV)})
    return env


def c_host_command(host, unzip_dir, scene_file, *, n: int = 10, h: float = 1e-3,
                   lid_voltage: float = 0.01, env: dict | None = None,
                   outputs=("lid.current", "temperature_mean")) -> tuple[list, dict]:
    """(argv, environment) of one C host process on the extracted FMU in unzip_dir:
    instantiate, scene_file ("" = the build scene) and lid.voltage [V] set, initialize, n steps
    of h [s], terminate, free, unload, exit; it prints the two Real outputs of the last step
    (default `lid.current temperature_mean`, [A] [K]). The environment (default
    empty_env(numerics=True)) names no Python: the FMU finds its interpreter and packages by
    itself (resources/granucond_python.txt)."""
    from fmpy import read_model_description

    vr = {v.name: v.valueReference for v in read_model_description(str(unzip_dir)).modelVariables}
    return [str(host), str(unzip_dir), str(scene_file), str(vr["scene_file"]),
            str(vr["lid.voltage"]), *[str(vr[o]) for o in outputs], str(n), repr(h),
            repr(lid_voltage)], (empty_env(numerics=True) if env is None else env)


def run_c_host(host, unzip_dir, scene_file, *, timeout: float = 300.0,
               **kw) -> subprocess.CompletedProcess:
    """Run one C host process (c_host_command) and wait for it."""
    cmd, env = c_host_command(host, unzip_dir, scene_file, **kw)
    return subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=timeout)
