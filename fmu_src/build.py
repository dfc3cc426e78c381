"""Build GranuCond.fmu: the granular bed as an FMI 2.0 co-simulation unit (pythonfmu).

    granucond fmu build --scene FILE [-o PATH]            # the FMU of that scene's electrodes
    granucond fmu build [-o PATH]                         # of the built-in default scene
    python fmu_src/build.py [--scene FILE] [-o PATH]      # the same without the CLI

An FMU's variables are fixed at build time, and GranuCond's depend on the scene (one input and one
output per electrode mesh, a k-by-k port conductance matrix): the FMU is built for one scene's
electrodes. Without --scene that is the built-in default scene (`gallery.default_scene()`, the
compaction die of `granucond run`). At initialization the slave checks that the scene it is given
(parameter `scene_file`, whose start value is the build scene's file) has the same electrodes, of
the same kinds.

Steps: (1) the variable table of the scene (`variable_table`) is written as JSON beside the slave;
(2) pythonfmu builds the FMU from `granucond_bed_slave.py`, with the package `granucond_fmu`, the
table and `requirements.txt` as project files; (3) `modeldescription.complete` adds what pythonfmu
cannot write (units and their definitions, min/max, InitialUnknowns) to modelDescription.xml.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
PACKAGE = ROOT / "granucond_fmu"
SLAVE = HERE / "granucond_bed_slave.py"
LAYOUT_NAME = "granucond_bed_layout.json"
REQUIREMENTS = ["numpy>=1.26", "scipy>=1.11", "numba>=0.59", "pyamg>=5.0", "psutil>=5.9"]
MODEL_NAME = "GranuCond"

sys.path.insert(0, str(HERE))
import modeldescription  # noqa: E402  (fmu_src/modeldescription.py)

sys.path.remove(str(HERE))


def _var(name, vtype, causality, variability, description, *, unit=None, start=None, min=None,
         max=None, initial=None):
    return {k: v for k, v in dict(name=name, type=vtype, causality=causality,
                                  variability=variability, description=description, unit=unit,
                                  start=start, min=min, max=max, initial=initial).items()
            if v is not None}


def variable_table(scene, scene_file: str = "") -> dict:
    """The FMU's variables for a scene: parameters, one input and one output per electrode, the
    port conductances Y_a_b, bed probes and mesh forces/positions. Units SI."""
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
             "Scene TOML file (as granucond solve/run read it); empty = the built-in default "
             "scene. Its electrode meshes must be those this FMU was built for", start=scene_file),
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
        _var("electric_resistance", "Real", "output", "continuous",
             "Bed resistance between the two electrodes (V_a - V_b)/I_a; NaN unless the scene has "
             "two electrodes", unit="Ohm", min=0.0, max=1e300, initial="calculated"),
        _var("joule_power", "Real", "output", "continuous",
             "Electric power dissipated in the contacts, sum R I^2", unit="W", min=0.0,
             max=1e15, initial="calculated"),
        _var("temperature_mean", "Real", "output", "continuous",
             "Mean particle temperature (NaN without [enable_heat_transfer])", unit="K", min=0.0,
             max=1e5, initial="calculated"),
        _var("temperature_max", "Real", "output", "continuous",
             "Maximum particle temperature (NaN without [enable_heat_transfer])", unit="K",
             min=0.0, max=1e5, initial="calculated"),
    ]
    for m in scene.meshes:
        for comp in ("fx", "fy", "fz"):
            v.append(_var(f"{m.id}.{comp}", "Real", "output", "continuous",
                          f"Force {comp[1]} of the particles on mesh {m.id!r} (NaN for a static "
                          "bed: no DEM)", unit="N", min=-1e12, max=1e12, initial="calculated"))
        v.append(_var(f"{m.id}.z", "Real", "output", "continuous",
                      f"Height of mesh {m.id!r} (mean vertex z)", unit="m", min=-1e6, max=1e6,
                      initial="calculated"))
    v += [
        _var("residual", "Real", "output", "continuous",
             "Relative residual of the last network solve", unit="1", min=0.0, max=1e300,
             initial="calculated"),
        _var("solves", "Integer", "output", "discrete",
             "Sparse network solves so far (k per port-basis build)", min=0, max=2**31 - 1,
             initial="calculated"),
    ]
    return {"model_name": MODEL_NAME, "electrodes": ids, "kinds": kinds,
            "meshes": [m.id for m in scene.meshes], "main_material": mat,
            "build_scene": str(scene.file) if scene.file else "", "variables": v}


def build(output=None, scene_path=None) -> Path:
    """Build the FMU for the scene at scene_path (None: the built-in default scene); returns its
    path."""
    from pythonfmu import FmuBuilder

    from granucond_fmu.gallery import default_scene
    from granucond_fmu.scene import load_scene

    scene = load_scene(scene_path) if scene_path else default_scene()
    scene_file = str(Path(scene_path).resolve()) if scene_path else ""
    table = variable_table(scene, scene_file)
    output = Path(output) if output else Path.cwd() / f"{MODEL_NAME}.fmu"
    if output.suffix != ".fmu":
        output = output / f"{MODEL_NAME}.fmu"
    output.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="granucond_fmu_build_") as tmp:
        tmp = Path(tmp)
        src = tmp / "src"
        src.mkdir()
        shutil.copy2(SLAVE, src / SLAVE.name)
        pkg = tmp / "granucond_fmu"
        shutil.copytree(PACKAGE, pkg, ignore=shutil.ignore_patterns("__pycache__", "*.pyc",
                                                                     "*.nbi", "*.nbc"))
        (tmp / LAYOUT_NAME).write_text(json.dumps(table, indent=1))
        (tmp / "requirements.txt").write_text("\n".join(REQUIREMENTS) + "\n")
        built = FmuBuilder.build_FMU(
            src / SLAVE.name, dest=output, project_files=[pkg, tmp / LAYOUT_NAME,
                                                          tmp / "requirements.txt"],
            canGetAndSetFMUstate=True, canSerializeFMUstate=True,
            canHandleVariableCommunicationStepSize=True)
        # pythonfmu imported the slave module to write the description: forget it, or a later
        # build in this process would reuse the old module
        sys.modules.pop(SLAVE.stem, None)
    modeldescription.complete(built, table)
    return Path(built)


def main(args=None):
    """Entry of `granucond fmu build` (args.scene, args.output: the CLI reports the errors) and
    of `python fmu_src/build.py` (parses its own arguments)."""
    if args is None:
        p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
        p.add_argument("--scene", default=None, metavar="SCENE.toml",
                       help="scene whose electrodes the FMU serves (default: the built-in "
                            "default scene)")
        p.add_argument("-o", "--output", default=None, help="FMU path (default ./GranuCond.fmu)")
        args = p.parse_args()
    path = build(args.output, args.scene)
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.path.insert(0, str(ROOT))
    from granucond_fmu.errors import GranuCondError

    try:
        sys.exit(main())
    except GranuCondError as e:  # the CLI's one-line error, without a traceback
        print(f"build.py: error: {e}", file=sys.stderr)
        sys.exit(2)
