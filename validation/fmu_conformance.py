"""GranuCond.fmu through the FMI Compliance Checker, at several step sizes, against fmpy.

    python -m validation.fmu_conformance [-o DIR] [--runs N] [--markdown FILE]   # ~3 min (+ ~30 s a run)

`--markdown FILE` writes the section (the table, its problems, the crash count) as the figure
block `fmu-conformance` of FILE.

The checker (fmuCheck.linux64 of https://github.com/modelica-tools/FMUComplianceChecker, found at
$GRANUCOND_FMUCHK or on PATH; without it every check is skipped and says where to get it) runs two
FMUs: the default one (the built-in compaction die) and a `--scene` one (the 500-sphere static
bed of fmu_src/testing.static_scene_toml, floor and lid electrodes, heat transfer), each as a
co-simulation (`-k cs`) at communication steps of 1e-3 s, 1e-2 s and the DefaultExperiment's
stepSize when the FMU has one, up to the DefaultExperiment's stopTime (else the scene's duration,
else 0.1 s for a static scene: fmu_src/cross_check.experiment), outputs at every step (`-n 0`).

Per run: the exit status (a negative status is the signal that ended the checker: a crash), the
summary ("FMU check summary": messages the FMU logged at warning or above, the checker's warnings
and errors), whether the simulation finished, and the output CSV compared with fmpy's run of the
same FMU at the same step size (fmu_src/cross_check.simulate, a child process): the electrode
currents, electric_resistance and electric_conductance at every communication point. Both hosts
call doStep with the same points on the same deterministic FMU and the checker prints 17
significant digits, so they agree to rounding; REL_TOL allows for the network's iterative solve
(its relative tolerance, 1e-7 by default, should two runs ever take different iterations).

Environment: each checker run starts with LD_PRELOAD, PYTHONPATH and PYTHONHOME removed (the FMU
must find its interpreter by itself); only when that run does not finish is it repeated with the
fallback (LD_PRELOAD = this interpreter's libpython, PYTHONPATH = its site-packages), and the
table says which was used. `--runs N` also counts the crashes of N fresh checker processes on the
default FMU (1e-3 s steps, the scene's 0.12 s).
"""

from __future__ import annotations

import argparse
import math
import os
import re
import shutil
import subprocess
import sys
import sysconfig
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

from granucond_fmu.errors import GranuCondError

from . import blocks

ROOT = Path(__file__).resolve().parents[1]
CHECKER_ENV = "GRANUCOND_FMUCHK"
CHECKER_NAME = "fmuCheck.linux64"
CHECKER_URL = "https://github.com/modelica-tools/FMUComplianceChecker"
STEPS = (1e-3, 1e-2)  # [s] communication steps of every FMU (plus its DefaultExperiment's)
REL_TOL = 1e-7  # checker against fmpy: the network solver's default relative tolerance
COMPARED = ("electric_resistance", "electric_conductance")  # plus every <electrode>.current
CLEARED = ("LD_PRELOAD", "PYTHONPATH", "PYTHONHOME")


def _testing():
    """fmu_src/testing.py (the FMU's test helpers: build_once, the fmpy drivers)."""
    from fmu_src import testing

    return testing


def _cross_check():
    """fmu_src/cross_check.py: the fmpy child run and the CSV format."""
    from fmu_src import cross_check

    return cross_check


def find_checker() -> Path | None:
    """The compliance checker: $GRANUCOND_FMUCHK, else fmuCheck.linux64 on PATH, else None."""
    p = os.environ.get(CHECKER_ENV) or shutil.which(CHECKER_NAME)
    return Path(p) if p and Path(p).is_file() else None


def missing_checker() -> str:
    """What to do when there is no checker (the skip message of the tests and of the report)."""
    return f"no FMI Compliance Checker: set {CHECKER_ENV} to {CHECKER_NAME} of {CHECKER_URL}"


def clean_env() -> dict:
    """This environment without what would hand the FMU its interpreter (CLEARED)."""
    return {k: v for k, v in os.environ.items() if k not in CLEARED}


def fallback_env() -> dict:
    """clean_env plus LD_PRELOAD of this interpreter's libpython and PYTHONPATH of its
    site-packages: what a host needed while the FMU could not find them itself."""
    lib = Path(sysconfig.get_config_var("LIBDIR")) / sysconfig.get_config_var("INSTSONAME")
    site = os.pathsep.join(p for p in sys.path if p.endswith("site-packages"))
    return dict(clean_env(), LD_PRELOAD=str(lib), PYTHONPATH=site)


@dataclass
class CheckerRun:
    """One checker process on one FMU: exit status, the summary's counts, the CSV it wrote."""

    label: str
    step: float
    stop: float
    returncode: int
    finished: bool  # "Simulation finished successfully" in the log
    fmu_messages: int | None  # "FMU reported: N warning(s) and error(s)"
    warnings: int | None
    errors: int | None
    summary: list
    env: str  # "none" (nothing set) or "fallback"
    seconds: float
    csv: Path
    log: Path
    notes: list = field(default_factory=list)  # the log's first WARNING/ERROR/FATAL lines

    @property
    def crashed(self) -> bool:
        return self.returncode < 0


def parse_log(text: str) -> dict:
    """The checker log's summary: finished, fmu_messages, warnings, errors (None when the
    summary is missing), the summary lines and the first 5 warning/error/fatal lines."""
    def count(pattern):
        m = re.search(pattern, text)
        return int(m.group(1)) if m else None

    i = text.find("FMU check summary:")
    fatal = count(r"(\d+) Fatal error\(s\)") or 0
    errors = count(r"\t(\d+) Error\(s\)")
    return dict(finished="Simulation finished successfully" in text,
                fmu_messages=count(r"FMU reported:\s*(\d+) warning"),
                warnings=count(r"\t(\d+) Warning\(s\)"),
                errors=None if errors is None else max(errors, fatal),
                summary=[s.strip() for s in text[i:].splitlines() if s.strip()] if i >= 0 else [],
                notes=[s for s in text.splitlines()
                       if re.match(r"\[(WARNING|ERROR|FATAL)\]", s)][:5])


def run_checker(checker, fmu, label, step, stop, folder, *, input_csv=None, log_level=4,
                timeout=1800.0) -> CheckerRun:
    """fmuCheck -k cs -h step -s stop -n 0 on fmu, its CSV, log and unpacked FMU in folder (a
    checker killed at exit leaves that behind); with nothing set in the environment first, with
    fallback_env only when that run does not finish."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    out, log = folder / "checker.csv", folder / "checker.log"
    cmd = [str(checker), "-k", "cs", "-h", repr(step), "-s", repr(stop), "-n", "0",
           "-l", str(log_level), "-o", str(out), "-e", str(log), "-t", str(folder)]
    cmd += ["-i", str(input_csv)] if input_csv else []
    why = []
    for env_name, env in (("none", clean_env()), ("fallback", fallback_env())):
        t = time.perf_counter()
        p = subprocess.run(cmd + [str(fmu)], env=env, capture_output=True, text=True,
                           timeout=timeout, cwd=folder)
        seconds = time.perf_counter() - t
        text = log.read_text(errors="replace") if log.is_file() else p.stderr
        info = parse_log(text)
        if info["finished"]:
            break
        # why the run with nothing set failed: its first warning/error line
        why = [f"with no environment set: exit {p.returncode}, "
               + (info["notes"] or [p.stderr.strip()[-200:] or "no message"])[0]]
    return CheckerRun(label, step, stop, p.returncode, info["finished"], info["fmu_messages"],
                      info["warnings"], info["errors"], info["summary"], env_name, seconds, out,
                      log, why + info["notes"])


def compare(checker_csv, fmpy_csv, step) -> dict:
    """{name: max relative difference} over the communication points both runs hold (matched
    by time / step rounded; the checker's last row at a point counts) of the electrode currents
    and COMPARED; equal infinities and NaNs count as equal, a point present in one run only as
    a difference of inf."""
    xc = _cross_check()
    (hc, rc), (hf, rf) = xc.read_csv(checker_csv), xc.read_csv(fmpy_csv)
    names = [n for n in hf[1:] if n in hc and (n in COMPARED or n.endswith(".current"))]
    at_c = {round(r[0] / step): r for r in rc}
    at_f = {round(r[0] / step): r for r in rf}
    out = {}
    for n in names:
        ic, jf = hc.index(n), hf.index(n)
        worst = 0.0 if at_c.keys() == at_f.keys() else math.inf
        for k in at_c.keys() & at_f.keys():
            a, b = at_c[k][ic], at_f[k][jf]
            if a == b or (math.isnan(a) and math.isnan(b)):
                continue
            scale = max(abs(a), abs(b))
            worst = max(worst, abs(a - b) / scale if math.isfinite(scale) and scale else math.inf)
        out[n] = worst
    return out


def check_fmu(checker, fmu, label, folder, *, scene=None, steps=STEPS, log=print) -> list:
    """[(CheckerRun, {name: rel. difference to fmpy})] of fmu at each step size of steps and its
    DefaultExperiment's, up to the stop time of cross_check.experiment."""
    import fmpy

    xc = _cross_check()
    md = fmpy.read_model_description(str(fmu))
    exp, de = xc.experiment(md, scene), md.defaultExperiment
    hs = list(steps) + ([float(de.stepSize)] if de is not None and de.stepSize
                        and float(de.stepSize) not in steps else [])
    rows = []
    for h in hs:
        sub = Path(folder) / label / f"h{h:g}"
        run = run_checker(checker, fmu, label, h, exp.stop, sub)
        log(f"  {label} h {h:g} s: exit {run.returncode}, {run.errors} error(s), {run.warnings} "
            f"warning(s), FMU {run.fmu_messages}, env {run.env}, {run.seconds:.0f} s")
        diff = {}
        if run.finished and run.csv.is_file():
            ref = sub / "fmpy.csv"
            xc.simulate(fmu, xc.Experiment(exp.start, exp.stop, h, exp.rel_tol, ""), ref)
            diff = compare(run.csv, ref, h) if ref.is_file() else {"fmpy run": math.inf}
        rows.append((run, diff))
    return rows


def crash_count(checker, fmu, runs, folder, *, step=1e-3, stop=0.12, log=print) -> dict:
    """{runs, crashed, finished, env}: `runs` fresh checker processes on fmu (steps of `step`
    to `stop` [s]), two at a time; crashed = ended by a signal."""
    out = dict(runs=runs, crashed=0, finished=0, env=set())
    for k in range(0, runs, 2):
        pair = [k, k + 1][:runs - k]
        with ThreadPoolExecutor(2) as pool:
            done = list(pool.map(lambda i: run_checker(checker, fmu, "crash", step, stop,
                                                       Path(folder) / f"run{i}"), pair))
        for r in done:
            out["crashed"] += r.crashed
            out["finished"] += r.finished
            out["env"].add(r.env)
        log(f"  crash count: {min(k + 2, runs)} runs, {out['crashed']} crashed")
    out["env"] = ",".join(sorted(out["env"]))
    return out


def build_fmus(folder, log=print) -> list:
    """[(label, fmu, scene)]: the default FMU and the --scene FMU of the small static bed (its
    scene file in folder), built from this tree."""
    from granucond_fmu.gallery import default_scene
    from granucond_fmu.scene import load_scene

    testing = _testing()
    folder = Path(folder)
    log("  building the default FMU and the --scene FMU (static bed)")
    scene = testing.static_scene_toml(folder / "static_bed.toml", heat=True)
    return [("default", testing.build_once(folder / "default"), default_scene()),
            ("scene", testing.build_once(folder / "scene", str(scene)), load_scene(scene))]


def table(rows) -> list:
    """The markdown table of check_fmu's rows."""
    md = ["| FMU | step [s] | stop [s] | exit | finished | checker errors | checker warnings | "
          "FMU messages | env | time [s] | max rel. diff. to fmpy |",
          "|---|---|---|---|---|---|---|---|---|---|---|"]
    for run, diff in rows:
        d = ", ".join(f"{n} {v:.1e}" for n, v in diff.items()) or "-"
        exit_ = f"{run.returncode}" + (f" (signal {-run.returncode})" if run.crashed else "")
        md.append(f"| {run.label} | {run.step:g} | {run.stop:g} | {exit_} | "
                  f"{'yes' if run.finished else 'no'} | {run.errors} | {run.warnings} | "
                  f"{run.fmu_messages} | {run.env} | {run.seconds:.0f} | {d} |")
    return md


def check(outdir, log=print, *, runs=0) -> tuple[str, list]:
    """(the report section, its problems): the checker's summaries of both FMUs at every step
    size, the comparison with fmpy and (runs > 0) the crash count; skipped (no problem) without
    a checker."""
    title = "## FMI Compliance Checker"
    checker = find_checker()
    if checker is None:
        log(f"  skipped: {missing_checker()}")
        return f"{title}\n\nskipped: {missing_checker()}\n", []
    outdir = Path(outdir) / "fmu_conformance"
    outdir.mkdir(parents=True, exist_ok=True)
    version = subprocess.run([str(checker), "-v"], capture_output=True, text=True).stdout
    fmus = build_fmus(outdir, log)
    rows, problems = [], []
    for label, fmu, scene in fmus:
        rows += check_fmu(checker, fmu, label, outdir, scene=scene, log=log)
    md = [title, "", f"{version.strip().splitlines()[0] if version.strip() else checker}, "
          f"`-k cs -h STEP -s STOP -n 0`: the default FMU (the compaction die) and a --scene "
          "FMU (the 500-sphere static bed). exit: the checker's status (negative: killed by "
          "that signal); env: none = nothing set, fallback = LD_PRELOAD/PYTHONPATH needed; max "
          f"rel. diff.: checker output against fmpy's run at the same steps (tolerance "
          f"{REL_TOL:g}: validation/fmu_conformance.py).", ""] + table(rows) + [""]
    for run_, diff in rows:
        bad = [n for n, v in diff.items() if not v <= REL_TOL]
        if run_.errors != 0 or not run_.finished or bad or run_.crashed:
            what = ([f"killed by signal {-run_.returncode}"
                     + (" after its summary" if run_.summary else "")] if run_.crashed else
                    [f"exit {run_.returncode}"] if run_.returncode else [])
            what += [] if run_.finished else ["the simulation did not finish"]
            what += [f"{run_.errors} checker error(s)"] if run_.errors else []
            what += [f"differs from fmpy: {', '.join(bad)}"] if bad else []
            problems.append(f"{run_.label} h {run_.step:g}: " + "; ".join(
                what + [n for n in run_.notes if not n.startswith("with no environment")][:3]))
    md += (["Problems:", ""] + [f"- {p}" for p in problems] + [""]) if problems else [
        "No problem reported.", ""]
    # the reasons without their folders (each run unpacks into its own)
    fell_back = sorted({re.sub(r"/\S*/", "", r.notes[0]) for r, _ in rows
                        if r.env == "fallback" and r.notes})
    md += ([f"Fallback environment used ({len(fell_back)} distinct reason(s)): "
            + " | ".join(fell_back), ""] if fell_back else [])
    if runs:
        c = crash_count(checker, fmus[0][1], runs, outdir / "crash", log=log)
        md += [f"Crash count: {c['crashed']} of {c['runs']} fresh checker processes on the "
               f"default FMU (-h 1e-3 -s 0.12) ended by a signal; {c['finished']} finished the "
               f"simulation; env {c['env']}.", ""]
        if c["crashed"]:
            problems.append(f"{c['crashed']} of {c['runs']} checker runs crashed")
    return "\n".join(md), problems


def run(outdir, log=print, *, runs=0) -> str:
    """The report section of check() (validation/report.py)."""
    return check(outdir, log, runs=runs)[0]


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m validation.fmu_conformance",
                                description=__doc__.splitlines()[0])
    p.add_argument("-o", "--output", default=None,
                   help="folder for conformance.md, the FMUs and the checker's CSVs and logs "
                        "(default: a temporary folder, conformance.md printed)")
    p.add_argument("--runs", type=int, default=0,
                   help="also count crashes over this many fresh checker runs of the default FMU")
    blocks.add_markdown_option(p)
    a = p.parse_args(argv)
    try:
        run_info = blocks.start("fmu_conformance", argv, a.markdown, ("fmu-conformance",))
    except GranuCondError as e:
        return blocks.refuse(e)
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(a.output or tmp)
        md, problems = check(out, runs=a.runs)
        blocks.write(a.markdown, run_info, {"fmu-conformance": blocks.without_title(md)})
        if a.output:
            (out / "conformance.md").write_text(md)
            print(f"written {out / 'conformance.md'}")
        else:
            print(md)
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
