"""An FMU in the layout of the FMI cross-check (github.com/modelica/fmi-cross-check), validated.

    granucond fmu build [--scene FILE] --cross-check DIR
    python fmu_src/cross_check.py validate DIR/fmus/2.0/cs/linux64/GranuCond/<version>/<model>

The cross-check rules (FMI-CROSS-CHECK-RULES.md of that repository, version 4.1, 9.1.4-9.1.5 and
appendix B) want, per exported FMU, the folder
fmus/2.0/cs/linux64/GranuCond/<version>/<model>/ holding

    <model>.fmu        the FMU (at most 10 MB)
    <model>_in.csv     the inputs (the FMU has inputs): the electrode values the scene holds, at
                       StartTime and StopTime (held constant; the rules interpolate linearly)
    <model>_ref.csv    the reference outputs, at most 10 variables, computed by simulating this
                       FMU with fmpy from StartTime to StopTime in steps of StepSize
    <model>_ref.opt    StartTime, StopTime, StepSize, RelTol
    ReadMe.md          what the model is and how the reference was made

every CSV at most 1 MB, comma separated, the header quoted, the first column "time" increasing,
every other name a variable of the FMU. `validate` checks the folder with fmpy's own validator of
vendor repositories (fmpy.cross_check.validate_vendor_repo.validate_test_fmu, which the
repository's CI runs), plus what the repository's validate_repo.py adds (variable names and model
structure checked by read_model_description) and what the rules say that neither checks (the
input file names exactly the inputs, the reference spans StartTime..StopTime, numbers finite).

The reference is simulated in a child process: the FMU embeds a Python interpreter and its
finalizer runs at process exit, so the child writes its result before it exits and the parent
reads the file (a crash at the child's exit is reported, the result kept).
"""

from __future__ import annotations

import csv
import math
import os
import shutil
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

HERE = Path(__file__).resolve().parent
FMI_VERSION, FMI_TYPE, PLATFORM, TOOL = "2.0", "cs", "linux64", "GranuCond"
MAX_REF_VARIABLES = 10  # the rules' recommendation (9.1.4)
MAX_CSV_BYTES = 1_000_000  # appendix B; validate_test_fmu's limit for every file but the FMU
# the reference's variables, first those a user compares (then the other outputs, in order):
# a name with <e> stands for each electrode, <m> for each mesh
PREFERRED = ("electric_resistance", "electric_conductance", "<e>.current", "<e>.voltage",
             "joule_power", "temperature_mean", "temperature_max", "<m>.z", "<m>.fz")
STATIC_STOP, STATIC_STEP = 0.1, 1e-3  # [s] a static scene (no [simulation]): 100 steps of 1 ms


@dataclass(frozen=True)
class Experiment:
    """The reference run: StartTime, StopTime, StepSize [s] and RelTol (the FMU's network solver
    tolerance), with where they came from."""

    start: float
    stop: float
    step: float
    rel_tol: float
    source: str


def experiment(md, scene=None) -> Experiment:
    """The run of the reference: the FMU's DefaultExperiment where it has one; else the scene's
    [simulation] (duration, output_interval; default duration / 100); else (a static scene) 100
    steps of 1 ms. RelTol: the DefaultExperiment's tolerance, else the start value of
    hypre_convergence_tolerance (the network solver's relative tolerance)."""
    tol = next((float(v.start) for v in md.modelVariables
                if v.name == "hypre_convergence_tolerance" and v.start is not None), 1e-7)
    de = md.defaultExperiment
    if de is not None and de.stopTime is not None:
        start = float(de.startTime or 0.0)
        stop = float(de.stopTime)
        step = float(de.stepSize) if de.stepSize else (stop - start) / 100.0
        return Experiment(start, stop, step, float(de.tolerance or tol),
                          "the FMU's DefaultExperiment")
    sim = getattr(scene, "simulation", None)
    if sim:
        stop = float(sim["duration"])
        step = float(sim.get("output_interval") or stop / 100.0)
        return Experiment(0.0, stop, step, tol, "the scene's [simulation] duration and "
                          "output_interval")
    return Experiment(0.0, STATIC_STOP, STATIC_STEP, tol, "a static scene: 100 steps of 1 ms")


def model_folder(root, model: str, version: str) -> Path:
    """root/fmus/2.0/cs/linux64/GranuCond/<version>/<model> (rules 9.1.5)."""
    return Path(root) / "fmus" / FMI_VERSION / FMI_TYPE / PLATFORM / TOOL / version / model


def write_csv(path, names, rows):
    """A CSV of the cross-check rules (appendix B): quoted header, unquoted C float literals
    (repr: 17 significant digits, an exact round trip), comma between elements only."""
    with open(path, "w", newline="") as fh:
        fh.write(",".join(f'"{n}"' for n in names) + "\n")
        for row in rows:
            fh.write(",".join(repr(float(x)) for x in row) + "\n")


def read_csv(path) -> tuple[list, list]:
    """(names, rows of floats) of a CSV written by write_csv or by the compliance checker
    (which writes INF and NAN)."""
    with open(path, newline="") as fh:
        rows = list(csv.reader(fh))
    return rows[0], [[float(x) for x in r] for r in rows[1:] if r]


def input_rows(md, exp: Experiment) -> tuple[list, list]:
    """(names, rows) of <model>_in.csv: every input at its start value (the electrode values the
    FMU's scene holds), at StartTime and StopTime."""
    ins = [v for v in md.modelVariables if v.causality == "input"]
    values = [float(v.start) for v in ins]
    return ["time"] + [v.name for v in ins], [[exp.start] + values, [exp.stop] + values]


def simulate(fmu, exp: Experiment, out_csv, *, in_csv=None, outputs=None,
             timeout: float = 3600.0) -> subprocess.CompletedProcess:
    """Simulate the FMU with fmpy (fmpy.simulate_fmu: communication steps of exp.step [s] from
    exp.start to exp.stop, inputs from in_csv, every output unless `outputs`) in a child process
    that writes out_csv (write_csv layout) before it exits; the completed child is returned
    (returncode < 0: it died of that signal, after or before writing)."""
    cmd = [sys.executable, str(Path(__file__).resolve()), "simulate", str(fmu), str(out_csv),
           repr(exp.start), repr(exp.stop), repr(exp.step), str(in_csv or ""),
           ",".join(outputs or [])]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)


def _simulate_here(fmu, out_csv, start, stop, step, in_csv, outputs):
    """The child of simulate(): fmpy in this process, the result written and flushed."""
    import fmpy
    import numpy as np

    md = fmpy.read_model_description(fmu)
    names = outputs or [v.name for v in md.modelVariables if v.causality == "output"]
    signals = None
    if in_csv:
        head, rows = read_csv(in_csv)
        signals = np.array([tuple(r) for r in rows], dtype=[(n, np.float64) for n in head])
    res = fmpy.simulate_fmu(fmu, start_time=start, stop_time=stop, step_size=step,
                            output_interval=step, input=signals, output=names)
    tmp = Path(f"{out_csv}.part")
    write_csv(tmp, ["time"] + names, [[r[n] for n in ["time"] + names] for r in res])
    os.replace(tmp, out_csv)  # whole or absent, whatever happens at this process's exit


def reference_names(names, rows, electrodes, meshes) -> tuple[list, list]:
    """(picked, dropped): at most MAX_REF_VARIABLES output names for <model>_ref.csv, those of
    PREFERRED first, then the other outputs, each finite at every row (a CSV number is a C
    literal: no inf, no nan); dropped: the PREFERRED outputs left out for not being finite."""
    finite = {n for k, n in enumerate(names) if k and all(math.isfinite(r[k]) for r in rows)}
    preferred = []
    for p in PREFERRED:
        preferred += ([p.replace("<e>", e) for e in electrodes] if "<e>" in p else
                      [p.replace("<m>", m) for m in meshes] if "<m>" in p else [p])
    preferred = [n for n in preferred if n in names]
    picked = []
    for n in preferred + names[1:]:
        if n in finite and n not in picked:
            picked.append(n)
    return picked[:MAX_REF_VARIABLES], [n for n in preferred if n not in finite]


def readme(model, version, md, exp: Experiment, ref_names, dropped, scene_text: str) -> str:
    """ReadMe.md of the model folder."""
    import fmpy

    ins = [v.name for v in md.modelVariables if v.causality == "input"]
    return "\n".join([
        f"# {model}", "",
        f"GranuCond {version}: an FMI {md.fmiVersion} co-simulation FMU "
        f"(model identifier {md.coSimulation.modelIdentifier}): DC current and Joule heating "
        "through the contact network of a granular bed (DEM + Kirchhoff network + heat), "
        f"{scene_text}.", "",
        "## Reference", "",
        f"`{model}_ref.csv`: {', '.join(ref_names)}, simulated by fmpy {fmpy.__version__} "
        f"(`fmpy.simulate_fmu`, communication step {exp.step!r} s) from {exp.start!r} to "
        f"{exp.stop!r} s ({exp.source}), with the inputs of `{model}_in.csv` "
        f"({', '.join(ins)}: the scene's electrode values, held constant).",
        *([f"Outputs left out because they are not finite over the run: {', '.join(dropped)}."]
          if dropped else []), "",
        "Reproduce with the FMI Compliance Checker:", "",
        f"    fmuCheck.linux64 -i {model}_in.csv -h {exp.step!r} -s {exp.stop!r} -n 0 "
        f"-o {model}_out.csv {model}.fmu", "",
        "## Requirements", "",
        "The FMU runs its Python slave (pythonfmu) in an embedded CPython >= 3.10 with numpy, "
        "scipy, numba, pyamg and psutil installed (resources/requirements.txt); it is therefore "
        "not free of additional requirements in the sense of rule 9.1.3.", ""])


def write_layout(fmu, root, *, scene=None, model=None, version=None, log=print) -> Path:
    """Write the FMU at `fmu` into root in the cross-check layout (module docstring) and return
    the model folder. model: the folder and file name (default: the scene file's stem, or
    GranuCond for the built-in default scene); version: GranuCond's version."""
    import fmpy

    import granucond_fmu

    md = fmpy.read_model_description(str(fmu))
    model = model or (Path(scene.file).stem if scene is not None and scene.file
                      and Path(str(scene.file)).suffix == ".toml" else TOOL)
    version = version or granucond_fmu.__version__
    folder = model_folder(root, model, version)
    folder.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(fmu, folder / f"{model}.fmu")
    exp = experiment(md, scene)
    in_names, in_rows = input_rows(md, exp)
    write_csv(folder / f"{model}_in.csv", in_names, in_rows)
    full = folder / f".{model}_all.csv"
    log(f"cross-check: simulating {model}.fmu with fmpy, {exp.start!r}..{exp.stop!r} s in steps "
        f"of {exp.step!r} s ({exp.source})")
    child = simulate(folder / f"{model}.fmu", exp, full, in_csv=folder / f"{model}_in.csv")
    if not full.is_file():
        from granucond_fmu.errors import GranuCondError

        raise GranuCondError(f"cross-check: the fmpy reference run of {fmu} failed (exit status "
                             f"{child.returncode}): {child.stderr.strip()[-1500:]}")
    if child.returncode != 0:
        log(f"cross-check: warning: the reference run wrote its result, then exited with status "
            f"{child.returncode} (signal {-child.returncode} if negative)")
    names, rows = read_csv(full)
    full.unlink()
    electrodes = [v.name[:-len(".current")] for v in md.modelVariables
                  if v.causality == "output" and v.name.endswith(".current")]
    meshes = [v.name[:-len(".z")] for v in md.modelVariables
              if v.causality == "output" and v.name.endswith(".z")]
    ref, dropped = reference_names(names, rows, electrodes, meshes)
    cols = [0] + [names.index(n) for n in ref]
    write_csv(folder / f"{model}_ref.csv", ["time"] + ref, [[r[k] for k in cols] for r in rows])
    (folder / f"{model}_ref.opt").write_text(
        f"StartTime, {exp.start!r}\nStopTime, {exp.stop!r}\nStepSize, {exp.step!r}\n"
        f"RelTol, {exp.rel_tol!r}\n")
    scene_text = (f"built for the scene {Path(str(scene.file)).name}" if model != TOOL
                  and scene is not None and scene.file else "built for the built-in default "
                  "scene (2000 copper spheres compacted in a ceramic die)")
    (folder / "ReadMe.md").write_text(readme(model, version, md, exp, ref, dropped, scene_text))
    return folder


def validate(folder) -> list:
    """The problems of a model folder (module docstring; [] = it passes): fmpy's
    validate_test_fmu, then the repository validate_repo.py's stricter model description check,
    then the rules' input, time span and finite-number requirements."""
    import fmpy
    from fmpy.cross_check.validate_vendor_repo import validate_test_fmu
    from fmpy.util import read_ref_opt_file

    folder = Path(folder)
    problems = list(validate_test_fmu(str(folder)))
    model = folder.name
    fmu = folder / f"{model}.fmu"
    try:
        md = fmpy.read_model_description(str(fmu), validate=True, validate_variable_names=True,
                                         validate_model_structure=True)
    except Exception as e:  # fmpy raises plain Exceptions naming the problem
        return problems + [f"Error in {fmu}. {e}"]
    inputs = sorted(v.name for v in md.modelVariables if v.causality == "input")
    if inputs:
        in_csv = folder / f"{model}_in.csv"
        if not in_csv.is_file():
            problems.append(f"{in_csv} is missing: the FMU has inputs {inputs}")
        elif sorted(read_csv(in_csv)[0][1:]) != inputs:
            problems.append(f"{in_csv} names {read_csv(in_csv)[0][1:]}, the FMU's inputs are "
                            f"{inputs}")
    ref = folder / f"{model}_ref.csv"
    if problems or not ref.is_file():
        return problems
    opt = read_ref_opt_file(str(folder / f"{model}_ref.opt"))
    names, rows = read_csv(ref)
    if names[0] != "time" or len(names) - 1 > MAX_REF_VARIABLES:
        problems.append(f"{ref}: the first column must be time and at most "
                        f"{MAX_REF_VARIABLES} variables follow ({names})")
    if not rows or rows[0][0] > opt["StartTime"] or not (
            rows[-1][0] >= opt["StopTime"] or math.isclose(rows[-1][0], opt["StopTime"])):
        problems.append(f"{ref} does not span StartTime..StopTime ({opt['StartTime']!r}.."
                        f"{opt['StopTime']!r} s)")
    if not all(math.isfinite(x) for r in rows for x in r):
        problems.append(f"{ref} holds a number that is not finite")
    return problems


def main(argv=None) -> int:
    """`python fmu_src/cross_check.py validate FOLDER` (exit status = number of problems) and
    the child of simulate()."""
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ["simulate"]:
        fmu, out, start, stop, step, in_csv, outputs = argv[1:8]
        _simulate_here(fmu, out, float(start), float(stop), float(step), in_csv,
                       [n for n in outputs.split(",") if n])
        return 0
    if argv[:1] == ["validate"] and len(argv) == 2:
        problems = validate(argv[1])
        print(f"{len(problems)} problem(s) in {argv[1]}")
        for p in problems:
            print(p)
        return len(problems)
    print(__doc__.split("\n\n")[1], file=sys.stderr)
    return 2


if __name__ == "__main__":
    sys.exit(main())
