"""Build GranuCond.fmu: the granular bed as an FMI 2.0 co-simulation unit (pythonfmu).

    granucond fmu build --scene FILE [-o PATH]            # the FMU of that scene's electrodes
    granucond fmu build [-o PATH]                         # of the built-in default scene
    python -m fmu_src.build [--scene FILE] [-o PATH]      # the same without the CLI
    python fmu_src/build.py [--scene FILE] [-o PATH]      # (in a checkout) the same
    granucond fmu build --fmi 3 [--scene FILE] [-o PATH]  # GranuCond3.fmu, FMI 3.0 (build3.py)

An FMU's variables are fixed at build time, and GranuCond's depend on the scene (one input and one
output per electrode mesh, a k-by-k port conductance matrix): the FMU is built for one scene's
electrodes. Without --scene that is the built-in default scene (`gallery.default_scene()`, the
compaction die of `granucond run`). With --scene the scene and every file it names (through the
schema's path keys: STL meshes, particle files, LAMMPS dumps, contact files) are copied into
resources/scene/ with the paths rewritten to the copies (scene.files.bundle_scene): the FMU is one
file that can be mailed. The parameter `scene_file` starts empty, which means the build scene
(that copy, or the built-in default scene); at initialization the slave checks that the scene it
is given has the same electrodes, of the same kinds.

Steps: (1) `stage`: the variable table of the scene (`variable_table`) is written as JSON beside
the slave; (2) pythonfmu builds the FMU from `granucond_bed_slave.py`, with the package
`granucond_fmu`, the slaves' shared `granucond_bed_core.py`, the table, `requirements.txt` and the
scene's copy as project files; (3) `_finish_archive` rewrites
that archive once: GranuCond's patched pythonfmu binary (fmu_src/wrapper: no heap corruption at
exit, logged errors returned as fmi2Error; `export_library`) in binaries/linux64 as
<model>_pythonfmu.so, and the loader (`loader_library`: <model>.so, no Python symbols) that
starts the Python recorded in resources/granucond_python.txt (`python_record`) when the host has
none, both compiled once per machine (without a C++ compiler the stock binary stays, with a
warning); the other platforms pythonfmu puts in dropped (its stock win64 DLL: the FMU is Linux
x86-64 only); documentation/ added (index.html of the variables, licenses/); and what pythonfmu
cannot write added to modelDescription.xml (`modeldescription.complete_xml`: units and their
definitions, min/max, DefaultExperiment, InitialUnknowns).
"""

from __future__ import annotations

import argparse
import hashlib
import importlib.metadata
import json
import os
import shutil
import subprocess
import sys
import sysconfig
import tempfile
import zipfile
from pathlib import Path

if __name__ == "__main__" and not __package__:
    # `python fmu_src/build.py` in a checkout: import as `python -m fmu_src.build` would, from the
    # folder that holds fmu_src/ and granucond_fmu/ (not from fmu_src/ itself)
    sys.path[0] = str(Path(__file__).resolve().parents[1])

import granucond_fmu  # noqa: E402  (the package the FMU bundles: this tree's or the installed one)
from fmu_src import documentation, modeldescription  # noqa: E402

HERE = Path(__file__).resolve().parent  # fmu_src/: in a checkout or in site-packages
PACKAGE = Path(granucond_fmu.__file__).resolve().parent
SLAVE = HERE / "granucond_bed_slave.py"
CORE = HERE / "granucond_bed_core.py"  # BedCore, shared by the FMI 2.0 and 3.0 slaves
LAYOUT_NAME = "granucond_bed_layout.json"
REQUIREMENTS = ["numpy>=1.26", "scipy>=1.11", "numba>=0.59", "pyamg>=5.0", "psutil>=5.9"]
MODEL_NAME = "GranuCond"
WRAPPER = HERE / "wrapper"  # pythonfmu 0.7.0's C++ export library, patched (wrapper/README.md)
WRAPPER_NOTE = "granucond_wrapper.txt"  # in the FMU resources: which binary linux64 holds

SCENE_FOLDER = "scene"  # resources/scene/: a --scene FMU's copy of its scene and files
PLATFORMS = ("linux64",)  # binaries/ kept: those whose binary is built from fmu_src/wrapper


def granucond_licence() -> Path:
    """GranuCond's LICENSE file: the checkout's (beside the package, with pyproject.toml) or,
    for an installed wheel, the one in the distribution's metadata (pyproject's license-files:
    <dist-info>/licenses/LICENSE, or <dist-info>/LICENSE from older setuptools); a path that does
    not exist when neither is found (the FMU's license.txt then names it missing)."""
    checkout = PACKAGE.parent / "LICENSE"
    if checkout.is_file() and (PACKAGE.parent / "pyproject.toml").is_file():
        return checkout
    try:
        dist = importlib.metadata.distribution("granucond_fmu")
    except importlib.metadata.PackageNotFoundError:
        return checkout
    for f in dist.files or ():
        if f.name == "LICENSE" and any(part.endswith(".dist-info") for part in f.parts):
            return Path(dist.locate_file(f))
    return checkout


# documentation/licenses/<name>: the licence texts of what the FMU holds (absent: named missing)
LICENCES = {"GranuCond-LICENSE.txt": granucond_licence(),
            "pythonfmu-LICENSE.txt": WRAPPER / "LICENSE.PythonFMU"}


def _var(name, vtype, causality, variability, description, *, unit=None, start=None, min=None,
         max=None, initial=None):
    return {k: v for k, v in dict(name=name, type=vtype, causality=causality,
                                  variability=variability, description=description, unit=unit,
                                  start=start, min=min, max=max, initial=initial).items()
            if v is not None}


# What an output shows where the quantity does not exist (documented in each description, in
# documentation/index.html and the README), so that every output is finite and in its range:
R_OPEN = 1e30  # [Ohm] electric_resistance of an open bed (no conducting path, G = 0)
NO_TEMPERATURE = 0.0  # [K] temperature_mean/max without [enable_heat_transfer]
NO_FORCE = 0.0  # [N] <mesh>.fx/fy/fz of a static bed (no DEM) or a mesh the scene lacks


def default_experiment(scene) -> dict:
    """The DefaultExperiment of a scene [s]: startTime 0, and for a scene with [simulation] its
    duration as stopTime and its probes interval (output_interval, default duration / 100) as
    stepSize. No tolerance: a step has no error control of its own to tune (the network solver's
    tolerance is the parameter hypre_convergence_tolerance)."""
    out = {"startTime": 0.0}
    sim = scene.simulation
    if sim is not None:
        out["stopTime"] = float(sim["duration"])
        out["stepSize"] = float(sim.get("output_interval") or sim["duration"] / 100.0)
    return out


def variable_table(scene, scene_file: str = "", bundled_scene: str | None = None) -> dict:
    """The FMU's variables for a scene: parameters, one input and one output per electrode, the
    port conductances Y_a_b, bed probes and mesh forces/positions. Units SI. bundled_scene: the
    scene's copy in the FMU resources (resources/<it>), which an empty scene_file then means."""
    from granucond_fmu.simulation import Simulation

    sim = Simulation(scene)  # no initialize: names and kinds only
    ids = sim.electrode_ids
    kinds = [sim.electrode_kind(m) for m in ids]
    values = sim.electrode_values()
    mat = scene.main_material()
    rho = next(m.specificElectricalResistance for m in scene.materials if m.name == mat)
    c = scene.conductivity
    v = [
        _var("scene_file", "String", "parameter", "fixed",
             "Scene TOML file (as granucond solve/run read it); empty = this FMU's build scene ("
             + (f"its copy bundled in resources/{bundled_scene}, with the files it names"
                if bundled_scene else "the built-in default scene") + "). Its electrode meshes "
             "must be those this FMU was built for", start=scene_file),
        _var("output_folder", "String", "parameter", "fixed",
             "Folder for probes.csv (a row per communication point) and particles.csv (at "
             "terminate); empty = no files", start=""),
        _var("main_material.specificElectricalResistance", "Real", "parameter", "fixed",
             f"Resistivity of the bed's main material ({mat!r} in the build scene; the material "
             "of most particles); applied only when set by the host", unit="Ohm.m",
             start=float(rho) if rho is not None else 1.7e-8, min=0.0, max=1e6),
        _var("hypre_convergence_tolerance", "Real", "parameter", "fixed",
             "Relative tolerance of the iterative network solver (seed name); applied only when "
             "set by the host", unit="1", start=float(c.hypre_convergence_tolerance), min=0.0,
             max=1.0),
    ]
    for mid, kind, val in zip(ids, kinds, values):
        if kind == "voltage":
            v.append(_var(f"{mid}.voltage", "Real", "input", "continuous",
                          f"Voltage of electrode mesh {mid!r} (held over a step)", unit="V",
                          start=float(val), min=-1e6, max=1e6))
        else:
            v.append(_var(f"{mid}.current", "Real", "input", "continuous",
                          f"Current from electrode mesh {mid!r} into the bed (held over a step; "
                          "0 = zero-current electrode)", unit="A", start=float(val),
                          min=-1e9, max=1e9))
    for mid, kind in zip(ids, kinds):
        if kind == "voltage":
            v.append(_var(f"{mid}.current", "Real", "output", "continuous",
                          f"Current from electrode mesh {mid!r} into the bed", unit="A",
                          min=-1e12, max=1e12, initial="calculated"))
        else:
            v.append(_var(f"{mid}.voltage", "Real", "output", "continuous",
                          f"Voltage of current electrode mesh {mid!r}", unit="V", min=-1e12,
                          max=1e12, initial="calculated"))
    for a in ids:
        for b in ids:
            v.append(_var(f"Y_{a}_{b}", "Real", "output", "continuous",
                          f"Port conductance dI({a})/dV({b}) of the electrodes (I = Y V as if all "
                          "were voltage-driven), for implicit coupling", unit="S", min=-1e15,
                          max=1e15, initial="calculated"))
    v += [
        _var("electric_conductance", "Real", "output", "continuous",
             "Bed conductance between the two electrodes, G = I_a/(V_a - V_b) = -Y_a_b of the "
             "network (whatever the drive, 0 V too); 0 when the bed is open (no conducting "
             "path) and unless the scene has exactly two electrodes", unit="S", min=0.0,
             max=1e15, initial="calculated"),
        _var("electric_resistance", "Real", "output", "continuous",
             f"Bed resistance between the two electrodes, 1/electric_conductance (a property of "
             f"the network, defined at 0 V too); {R_OPEN:g} Ohm (the maximum) when the bed is "
             "open or the scene has not exactly two electrodes", unit="Ohm", min=0.0,
             max=R_OPEN, initial="calculated"),
        _var("joule_power", "Real", "output", "continuous",
             "Electric power dissipated in the contacts, sum R I^2", unit="W", min=0.0,
             max=1e15, initial="calculated"),
        _var("temperature_mean", "Real", "output", "continuous",
             f"Mean particle temperature; {NO_TEMPERATURE:g} K without [enable_heat_transfer] "
             "(no temperature is computed)", unit="K", min=0.0, max=1e5, initial="calculated"),
        _var("temperature_max", "Real", "output", "continuous",
             f"Maximum particle temperature; {NO_TEMPERATURE:g} K without "
             "[enable_heat_transfer] (no temperature is computed)", unit="K", min=0.0, max=1e5,
             initial="calculated"),
    ]
    for m in scene.meshes:
        for comp in ("fx", "fy", "fz"):
            v.append(_var(f"{m.id}.{comp}", "Real", "output", "continuous",
                          f"Force {comp[1]} of the particles on mesh {m.id!r} (from the DEM; "
                          f"{NO_FORCE:g} N for a static bed, which has no DEM, and for a scene "
                          "without this mesh)", unit="N", min=-1e12, max=1e12,
                          initial="calculated"))
        v.append(_var(f"{m.id}.z", "Real", "output", "continuous",
                      f"Height of mesh {m.id!r} (mean vertex z; 0 m for a scene without this "
                      "mesh)", unit="m", min=-1e6, max=1e6, initial="calculated"))
    v += [
        _var("residual", "Real", "output", "continuous",
             "Relative residual |b - A x|/|b| of the last network solve (<= 1: x = 0 has 1; 0 "
             "before a solve or for an open bed, b = 0)", unit="1", min=0.0, max=1.0,
             initial="calculated"),
        _var("solves", "Integer", "output", "discrete",
             "Sparse network solves so far (k per port-basis build)", min=0, max=2**31 - 1,
             initial="calculated"),
    ]
    return {"model_name": MODEL_NAME, "electrodes": ids, "kinds": kinds,
            "meshes": [m.id for m in scene.meshes], "main_material": mat,
            "build_scene": str(scene.file) if scene.file else "",
            "bundled_scene": bundled_scene, "default_experiment": default_experiment(scene),
            "variables": v}


def export_library() -> tuple[Path | None, str]:
    """The patched pythonfmu export library (fmu_src/wrapper/) compiled for this machine
    (Linux x86-64, the Python C headers of this interpreter, limited API 3.10, so it serves any
    CPython >= 3.10), cached under $GRANUCOND_FMU_CACHE/wrapper/<hash of sources and flags>
    (default ~/.cache/granucond/fmu); (path, "") or (None, why not)."""
    return compiled_wrapper(WRAPPER, "wrapper", "libpythonfmu-export.so",
                            ["-DPy_LIMITED_API=0x030A0000"])


def compiled_wrapper(root: Path, kind: str, name: str, defines: list) -> tuple[Path | None, str]:
    """The C++ sources under root (a pythonfmu export library) compiled for this machine with
    this interpreter's Python headers and the extra `defines`, cached as compile_cached does
    under <kind>/; (path, "") or (None, why not: not Linux x86-64, no Python.h, no compiler)."""
    if not (sys.platform.startswith("linux") and sys.maxsize > 2**32):
        return None, f"no patched wrapper for platform {sys.platform!r} (Linux x86-64 only)"
    include = sysconfig.get_paths().get("include") or ""
    if not (Path(include) / "Python.h").is_file():
        return None, f"Python.h not found in {include!r} (install the Python headers)"
    cxx = os.environ.get("CXX") or shutil.which("c++") or shutil.which("g++")
    if not cxx:
        return None, "no C++ compiler (c++, g++ or $CXX)"
    sources = sorted(p for p in root.rglob("*") if p.suffix in (".cpp", ".hpp", ".h"))
    flags = ["-std=c++17", "-O2", "-fPIC", "-shared", *defines, f"-I{root}", f"-I{include}"]
    return compile_cached(kind, cxx, flags, sources, root, name)


def compile_cached(kind: str, compiler: str, flags: list, sources: list, root: Path,
                    name: str) -> tuple[Path | None, str]:
    """sources (under root) compiled with flags into $GRANUCOND_FMU_CACHE/<kind>/<hash of
    compiler, flags and sources>/<name> (default cache ~/.cache/granucond/fmu), once per machine;
    (path, "") or (None, why not)."""
    h = hashlib.sha256(" ".join([compiler, *flags]).encode())
    for p in sources:
        h.update(str(p.relative_to(root)).encode())
        h.update(p.read_bytes())
    base = Path(os.environ.get("GRANUCOND_FMU_CACHE")
                or Path.home() / ".cache" / "granucond" / "fmu") / kind
    lib = base / h.hexdigest()[:16] / name
    if lib.is_file():
        return lib, ""
    try:
        lib.parent.mkdir(parents=True, exist_ok=True)
        tmp = lib.with_name(f".{lib.name}.{os.getpid()}")
        cmd = [compiler, *flags, *[str(p) for p in sources if p.suffix in (".c", ".cpp")], "-o",
               str(tmp), *(["-ldl", "-lpthread"] if kind == "loader" else [])]
        out = subprocess.run(cmd, capture_output=True, text=True)
        if out.returncode != 0:
            return None, f"compiling the {kind} failed ({' '.join(cmd)}): {out.stderr[-2000:]}"
        os.replace(tmp, lib)  # atomic: a concurrent build sees the whole file or none
    except OSError as e:
        return None, f"cannot compile the {kind} into {lib.parent}: {e}"
    return lib, ""


PYTHON_RECORD = "granucond_python.txt"  # in the FMU resources: the build's Python (loader)


def loader_library() -> tuple[Path | None, str]:
    """fmu_src/wrapper/loader/granucond_loader.c compiled for this machine (C, no Python symbols:
    the FMU's binaries/linux64/<model>.so, which finds an interpreter and loads the patched
    wrapper beside it; wrapper/README.md), cached as export_library; (path, "") or (None, why)."""
    if not (sys.platform.startswith("linux") and sys.maxsize > 2**32):
        return None, f"no loader for platform {sys.platform!r} (Linux x86-64 only)"
    cc = os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc")
    if not cc:
        return None, "no C compiler (cc, gcc or $CC)"
    flags = ["-std=c11", "-O2", "-fPIC", "-shared", "-Wall", "-Wno-format-truncation",
             f"-I{WRAPPER / 'fmi'}"]
    sources = [WRAPPER / "loader" / "granucond_loader.c", *sorted((WRAPPER / "fmi").glob("*.h"))]
    return compile_cached("loader", cc, flags, sources, WRAPPER, "GranuCond.so")


def python_record() -> str:
    """resources/granucond_python.txt: the Python that runs the FMU in a host without one (the
    loader reads it; environment variables override lines): this interpreter's executable (the
    loader starts Python as it, so a venv's pyvenv.cfg applies), its shared libpython
    (GRANUCOND_PYTHON_LIB), its home, the prefix of its standard library (GRANUCOND_PYTHONHOME,
    used instead of the executable when set), its version X.Y, and the site-packages of this
    (virtual) environment, ':'-separated (GRANUCOND_PYTHON_SITE). A Python built without a shared
    libpython records none: the FMU then needs GRANUCOND_PYTHON_LIB, or a Python host."""
    libdir = Path(sysconfig.get_config_var("LIBDIR") or "")
    names = [sysconfig.get_config_var(k) or "" for k in ("INSTSONAME", "LDLIBRARY")]
    lib = next((libdir / n for n in names if n.endswith(".so") or ".so." in n
                if (libdir / n).is_file()), None)
    paths = sysconfig.get_paths()
    site = list(dict.fromkeys(p for p in (paths.get("purelib"), paths.get("platlib"))
                              if p and Path(p).is_dir()))
    return ("# the Python that runs this FMU when its host has none (fmu_src/build.py, "
            "python_record)\n"
            f"executable={sys.executable}\n"
            f"library={lib or ''}\n"
            f"home={sys.base_prefix}\n"
            f"version={sys.version_info.major}.{sys.version_info.minor}\n"
            f"site={':'.join(site)}\n")


def _binaries(patched: bool = True) -> tuple[Path | None, Path | None, str]:
    """(the patched export library, the loader, what resources/granucond_wrapper.txt says) for
    this machine; patched=False: neither, pythonfmu's stock binary stays (the before/after
    measurement). A warning is printed when the stock binary stays, or the loader is missing."""
    lib, why = export_library() if patched else (None, "asked for (patched=False)")
    loader, why_not = loader_library() if lib is not None else (None, "no patched wrapper")
    note = (f"patched pythonfmu 0.7.0 export library (fmu_src/wrapper, {lib.parent.name})\n"
            if lib else f"stock pythonfmu export library: {why}\n")
    note += (f"loader fmu_src/wrapper/loader ({loader.parent.name}): the FMU finds its Python "
             "(resources/granucond_python.txt)\n" if loader else f"no loader: {why_not}\n")
    if lib is None and patched:
        print(f"build: warning: {why}; the FMU keeps pythonfmu's stock linux64 binary (FMI "
              "errors then come back as fmi2Discard or fmi2OK, logged; see "
              "fmu_src/wrapper/README.md)", file=sys.stderr)
    elif loader is None and patched:
        print(f"build: warning: {why_not}; the FMU runs only in a host with Python "
              "(fmu_src/wrapper/README.md)", file=sys.stderr)
    return lib, loader, note


def _finish_archive(fmu: Path, table: dict, patched: bool = True) -> str:
    """Rewrite the archive pythonfmu wrote, in one pass, into GranuCond.fmu: the patched export
    library (_binaries) in binaries/linux64, as <model>_pythonfmu.so beside the loader <model>.so
    (without the loader: as <model>.so, pythonfmu's name, for a host with Python), with
    resources/granucond_wrapper.txt saying which and resources/granucond_python.txt recording the
    build's Python (python_record); binaries/ only for PLATFORMS (pythonfmu also puts in its stock
    win64 DLL, without GranuCond's fixes); documentation/ (index.html of the variables, the
    licence texts); modelDescription.xml completed (modeldescription.complete_xml: units,
    min/max, DefaultExperiment, InitialUnknowns). Returns the wrapper note."""
    lib, loader, note = _binaries(patched)
    added = {f"resources/{WRAPPER_NOTE}": note.encode(),
             **documentation.documentation_files(table, LICENCES)}
    if loader is not None:
        added[f"resources/{PYTHON_RECORD}"] = python_record().encode()
    member = f"binaries/linux64/{MODEL_NAME}.so"
    new = fmu.with_name(fmu.name + ".tmp")
    with zipfile.ZipFile(fmu) as zin, zipfile.ZipFile(new, "w", zipfile.ZIP_DEFLATED) as zout:
        for item in zin.infolist():
            name = item.filename
            parts = name.split("/")
            if name in added or (parts[0] == "binaries" and len(parts) > 2
                                 and parts[1] not in PLATFORMS):
                continue
            data = zin.read(name)
            if name == "modelDescription.xml":
                data = modeldescription.complete_xml(data, table)
            elif name == member and lib is not None:
                data = (loader or lib).read_bytes()
                if loader is not None:  # the wrapper beside it, with the same mode and date
                    beside = zipfile.ZipInfo(f"binaries/linux64/{MODEL_NAME}_pythonfmu.so",
                                             item.date_time)
                    beside.external_attr = item.external_attr
                    beside.compress_type = item.compress_type
                    zout.writestr(beside, lib.read_bytes())
            zout.writestr(item, data)
        for name, data in added.items():
            zout.writestr(name, data)
    os.replace(new, fmu)
    return note


def build(output=None, scene_path=None, *, patched_wrapper: bool = True,
          cross_check=None, fmi: int = 2) -> Path:
    """Build the FMU for the scene at scene_path (None: the built-in default scene); returns its
    path. A scene file is bundled with every file it names (scene.files.bundle_scene) in
    resources/scene/, and scene_file's start value, empty, means that copy: the FMU needs
    nothing outside itself. patched_wrapper=False keeps pythonfmu's stock binary (to measure
    what it does); cross_check=DIR also writes it into DIR in the FMI cross-check layout and
    validates that (fmu_src/cross_check.py). fmi=3: GranuCond3.fmu, the FMI 3.0 FMU of the
    same scene (fmu_src/build3.py, pythonfmu3)."""
    if fmi == 3:
        from fmu_src import build3

        if cross_check:
            from granucond_fmu.errors import GranuCondError

            raise GranuCondError("--cross-check is for the FMI 2.0 FMU (fmus/2.0/cs/...): "
                                 "build the FMI 3.0 one without it")
        return build3.build3(output, scene_path)
    if fmi != 2:
        from granucond_fmu.errors import GranuCondError

        raise GranuCondError(f"--fmi {fmi!r}: give 2 (FMI 2.0, the default) or 3 (FMI 3.0)")
    from pythonfmu import FmuBuilder

    with tempfile.TemporaryDirectory(prefix="granucond_fmu_build_") as tmp:
        scene, table, project, output = stage(tmp, scene_path, output, MODEL_NAME, SLAVE)
        built = FmuBuilder.build_FMU(
            Path(tmp) / "src" / SLAVE.name, dest=output, project_files=project,
            canGetAndSetFMUstate=True, canSerializeFMUstate=True,
            canHandleVariableCommunicationStepSize=True)
        # pythonfmu imported the slave module to write the description: forget it, or a later
        # build in this process would reuse the old module
        sys.modules.pop(SLAVE.stem, None)
    _finish_archive(Path(built), table, patched_wrapper)
    if cross_check:
        _cross_check(Path(built), cross_check, scene, None if scene_path else MODEL_NAME)
    return Path(built)


def stage(tmp, scene_path, output, model_name: str, slave: Path, extend=None):
    """What both FMUs' builders take, written into the folder tmp: the scene (scene_path, None:
    the built-in default scene; a file is bundled with the files it names into tmp/scene/), its
    variable table (variable_table, then extend(table) if given) as granucond_bed_layout.json,
    the slave script in tmp/src/, the shared BedCore (granucond_bed_core.py), the package and
    requirements.txt. Returns (scene, table, project files, the FMU's output folder or path)."""
    from granucond_fmu.gallery import default_scene
    from granucond_fmu.scene import load_scene
    from granucond_fmu.scene.files import bundle_scene

    scene = load_scene(scene_path) if scene_path else default_scene()
    scene.require_electrodes()  # an FMU's ports are its electrodes (meshes = [] is a cell)
    output = Path(output) if output else Path.cwd() / f"{model_name}.fmu"
    if output.suffix != ".fmu":
        output = output / f"{model_name}.fmu"
    output.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tmp)
    bundled = None
    project = []
    if scene_path:
        copy = bundle_scene(scene_path, tmp / SCENE_FOLDER)
        bundled = f"{SCENE_FOLDER}/{copy.name}"
        project.append(tmp / SCENE_FOLDER)
    table = variable_table(scene, "", bundled)
    if extend is not None:
        table = extend(table)
    src = tmp / "src"
    src.mkdir()
    shutil.copy2(slave, src / slave.name)
    shutil.copy2(CORE, tmp / CORE.name)
    pkg = tmp / "granucond_fmu"
    shutil.copytree(PACKAGE, pkg, ignore=shutil.ignore_patterns("__pycache__", "*.pyc",
                                                                 "*.nbi", "*.nbc"))
    (tmp / LAYOUT_NAME).write_text(json.dumps(table, indent=1))
    (tmp / "requirements.txt").write_text("\n".join(REQUIREMENTS) + "\n")
    project += [pkg, tmp / CORE.name, tmp / LAYOUT_NAME, tmp / "requirements.txt"]
    return scene, table, project, output


def _cross_check(fmu: Path, root, scene, model):
    """fmu_src/cross_check.py: the layout written, then validated (a problem is an error)."""
    from fmu_src import cross_check

    folder = cross_check.write_layout(fmu, root, scene=scene, model=model)
    problems = cross_check.validate(folder)
    if problems:
        from granucond_fmu.errors import GranuCondError

        raise GranuCondError(f"cross-check validation of {folder}: " + "; ".join(problems))
    print(f"wrote {folder} (fmpy cross-check validation: 0 problems)")


def main(args=None):
    """Entry of `granucond fmu build` (args.scene, args.output: the CLI reports the errors) and
    of `python fmu_src/build.py` (parses its own arguments)."""
    if args is None:
        p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
        p.add_argument("--scene", default=None, metavar="SCENE.toml",
                       help="scene whose electrodes the FMU serves (default: the built-in "
                            "default scene)")
        p.add_argument("-o", "--output", default=None, help="FMU path (default ./GranuCond.fmu)")
        p.add_argument("--cross-check", default=None, metavar="DIR",
                       help="also write the FMU into DIR in the FMI cross-check layout")
        p.add_argument("--fmi", type=int, choices=(2, 3), default=2,
                       help="FMI version: 2 (GranuCond.fmu, default) or 3 (GranuCond3.fmu)")
        args = p.parse_args()
    path = build(args.output, args.scene, cross_check=getattr(args, "cross_check", None),
                 fmi=getattr(args, "fmi", 2))
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    from granucond_fmu.errors import GranuCondError

    try:
        sys.exit(main())
    except GranuCondError as e:  # the CLI's one-line error, without a traceback
        print(f"build.py: error: {e}", file=sys.stderr)
        sys.exit(2)
