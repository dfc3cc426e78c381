"""The default scene's `granucond run`, cold and warm: wall time, numba's compiling, and what the
run shows (prints, never asserts; the figures of README.md, docs/index.md and docs/running.md).

    python benchmarks/default_run.py [--runs cold,warm] [--markdown FILE ...]

Each run is a fresh process, `granucond run --out DIR` of the built-in default scene (the
compaction die, granucond_fmu/data/default_scene.toml), as a user starts it (plots included: the
compaction exponent comes from the compaction plot's fit). `cold` runs with an
empty numba cache (GRANUCOND_NUMBA_CACHE pointing at a new folder), so it compiles every kernel the
scene needs; `warm` runs again on the cache the cold run filled (without a cold run before it: on
the machine's own cache). Per run: the wall time of the process, the seconds and kernels that
numba compiled (from the run's `compiled ...` lines on stderr), the simulated time, the DEM steps
and the electric solves (its summary on stdout). From the last run's probes.csv: when the bed
starts to conduct and its resistance then, the resistance, lid current and lid force at the end,
the hottest sphere's rise; and the compaction exponent the run summary reports.
"""

from __future__ import annotations

import argparse
import csv
import math
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from granucond_fmu.bench import report

OPEN = 1e29  # [Ohm] the resistance of a bed with no conducting path is reported as 1e30


def run_once(out: Path, cache: Path | None) -> dict:
    """One `granucond run` of the default scene in a fresh process; its figures."""
    env = dict(os.environ)
    if cache is not None:
        env["GRANUCOND_NUMBA_CACHE"] = str(cache)
        env.pop("NUMBA_CACHE_DIR", None)  # a NUMBA_CACHE_DIR set would be used as it is
    cmd = [sys.executable, "-m", "granucond_fmu.cli", "run", "--out", str(out)]
    t = time.perf_counter()
    p = subprocess.run(cmd, capture_output=True, text=True, env=env, check=False)
    wall = time.perf_counter() - t
    if p.returncode != 0:
        raise SystemExit(f"granucond run failed (exit {p.returncode}): "
                         + " | ".join(p.stderr.strip().splitlines()[-3:]))
    compiled = [float(s) for s in re.findall(r"compiled \S+ in ([0-9.]+) s", p.stderr)]
    m = re.search(r"simulated\s+(\S+) s in (\S+) s wall, (\d+) DEM steps, (\d+) electric solves",
                  p.stdout)
    e = re.search(r"compaction\s+(.+?) over (\d+) distinct loads", p.stdout)
    return {"wall_s": wall, "compile_s": sum(compiled), "kernels": len(compiled),
            "simulated_s": float(m.group(1)) if m else math.nan,
            "run_wall_s": float(m.group(2)) if m else math.nan,
            "dem_steps": int(m.group(3)) if m else 0, "solves": int(m.group(4)) if m else 0,
            "exponent": e.group(1) if e else "-", "fit_points": int(e.group(2)) if e else 0}


def probe_figures(probes: Path) -> dict:
    """First touch, the end values and the temperature rise from a run's probes.csv."""
    with open(probes, newline="") as f:
        rows = [{k: float(v) for k, v in r.items() if v not in ("", None)}
                for r in csv.DictReader(f)]
    touch = next((r for r in rows if r["electric_resistance"] < OPEN), None)
    last = rows[-1]
    return {"rows": len(rows), "t_touch": touch["time"] if touch else math.nan,
            "R_touch": touch["electric_resistance"] if touch else math.nan,
            "t_end": last["time"], "R_end": last["electric_resistance"],
            "I_end": abs(last.get("lid.current", math.nan)), "F_end": abs(last.get("lid.fz", math.nan)),
            "dT_max": last.get("temperature_max", math.nan) - rows[0].get("temperature_max", math.nan)}


def markdown(runs: dict, fig: dict, last: dict) -> str:
    """The block `default-run`: a row per run, then the figures of the run."""
    text = report.table(
        ["run", "wall s (process)", "of it numba compiling", "simulated s", "DEM steps",
         "electric solves"],
        [[k, f"{r['wall_s']:.1f}", f"{r['compile_s']:.1f} s ({r['kernels']} kernels)",
          f"{r['simulated_s']:.3g}", r["dem_steps"], r["solves"]] for k, r in runs.items()])
    text += "\n" + report.table(["the run's figures (probes.csv, run summary)", "value"], [
        ["the bed conducts from (first row below 1e30 Ohm)", f"{fig['t_touch']:.4g} s"],
        ["R_bed at first touch", f"{fig['R_touch'] * 1e3:.4g} mOhm"],
        [f"R_bed at the end ({fig['t_end']:.3g} s)", f"{fig['R_end'] * 1e6:.4g} uOhm"],
        ["lid current at the end", f"{fig['I_end']:.4g} A"],
        ["lid force at the end", f"{fig['F_end']:.4g} N"],
        ["hottest sphere's rise", f"{fig['dT_max']:.4g} K"],
        ["compaction exponent (run summary)",
         f"{last['exponent']} over {last['fit_points']} distinct loads"]])
    return text


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--runs", default="cold,warm",
                   help="the runs, in order: cold (an empty numba cache), warm (the cache "
                        "filled); comma separated (default cold,warm)")
    report.markdown_option(p, "`default-run`")
    a = p.parse_args(argv)
    kinds = [k.strip() for k in a.runs.split(",") if k.strip()]
    bad = [k for k in kinds if k not in ("cold", "warm")]
    if bad or not kinds:
        raise SystemExit(f"--runs {a.runs!r}: give cold, warm or cold,warm")
    report.check_writable(a.markdown, "default-run")
    run_info = report.Run()
    runs = {}
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        cache = tmp / "numba" if "cold" in kinds else None
        for k in kinds:
            out = tmp / f"out_{k}"
            runs[k] = run_once(out, cache)
            r = runs[k]
            print(f"{k}: {r['wall_s']:.1f} s wall, {r['compile_s']:.1f} s compiling "
                  f"({r['kernels']} kernels), {r['dem_steps']} DEM steps, {r['solves']} solves",
                  flush=True)
        fig = probe_figures(out / "probes.csv")
    print(f"bed conducts from {fig['t_touch']:.4g} s ({fig['R_touch']:.4g} Ohm); at "
          f"{fig['t_end']:.3g} s R {fig['R_end']:.6g} Ohm, lid current {fig['I_end']:.6g} A, "
          f"hottest sphere +{fig['dT_max']:.4g} K; {runs[kinds[-1]]['exponent']}")
    report.write_all(a.markdown, "default-run", run_info, markdown(runs, fig, runs[kinds[-1]]))
    return 0


if __name__ == "__main__":
    sys.exit(report.script_main(main))
