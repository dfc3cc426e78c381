"""`python -m validation.crosscheck [--full] [--runner shared|batch|auto] [-o FILE.md] [--json FILE]
[--markdown FILE]`

Runs the cross-check cases (validation.cases: the fast CI subset, or with --full the whole suite)
against ngspice and the high-precision reference, prints the markdown table and exits 1 if any
case misses its threshold. Thresholds and their reasons: validation/compare.py, README.md.
`--markdown FILE` writes the figure blocks `crosscheck` (the cases) and `hard-cases` into FILE.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

from granucond_fmu.spice import ngspice as spice
from granucond_fmu.errors import GranuCondError

from . import blocks, cases, compare, hard


def run(full=False, runner="auto", log=print, with_hard=True):
    todo = cases.full_cases() if full else cases.fast_cases()
    results = []
    for c in todo:
        t = time.perf_counter()
        r = compare.run_case(c, runner)
        results.append(r)
        log(f"  {r.name:<44} {'ok  ' if r.passed else 'FAIL'} GranuCond {r.t_gc:.3f} s, "
            f"ngspice {r.t_ng:.3f} s ({r.runner}), total {time.perf_counter() - t:.1f} s"
            + ("" if r.passed else "  " + "; ".join(r.failures)))
    hard_results = hard.run(full=full, runner=runner, log=log) if with_hard else []
    return results, hard_results


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m validation.crosscheck", description=__doc__)
    p.add_argument("--full", action="store_true", help="the whole suite (minutes), not the CI subset")
    p.add_argument("--runner", default="auto", choices=["auto", "shared", "batch"])
    p.add_argument("-o", "--output", help="write the markdown table to this file")
    p.add_argument("--json", help="write all figures as JSON to this file")
    blocks.add_markdown_option(p)
    a = p.parse_args(argv)
    try:
        run_info = blocks.start("crosscheck", argv, a.markdown, ("crosscheck", "hard-cases"))
    except GranuCondError as e:
        return blocks.refuse(e)
    try:
        spice.ngspice_binary() if a.runner == "batch" else None
        if not spice.available():
            raise spice.SpiceNotInstalled(f"ngspice is not installed; {spice.INSTALL_HINT}")
        print(f"cross-check ({'full suite' if a.full else 'fast subset'}), runner {a.runner}")
        results, hard_results = run(a.full, a.runner)
    except GranuCondError as e:
        print(f"validation: error: {e}", file=sys.stderr)
        return 2
    notes = "".join(f"- {r.name}: {r.known}\n" for r in results if r.known)
    cases_md = compare.table(results) + "\n\n" + (f"Notes (known failures):\n\n{notes}\n"
                                                   if notes else "")
    text = ("## Cross-check against ngspice and the high-precision reference\n\n" + cases_md
            + "## Hard cases\n\n" + hard.table(hard_results) + "\n")
    print(text)
    blocks.write(a.markdown, run_info, {"crosscheck": cases_md,
                                        "hard-cases": hard.table(hard_results) + "\n"})
    if a.output:
        with open(a.output, "w") as fh:
            fh.write(text)
    if a.json:
        with open(a.json, "w") as fh:
            json.dump({"cases": [compare.as_dict(r) for r in results],
                       "hard": [h.__dict__ for h in hard_results]}, fh, indent=1, default=float)
    known = [r for r in results if not r.passed and r.known]
    if known:
        print("Known failures (each demonstrates an issue, with its reason):")
        for r in known:
            print(f"  {r.name}: {r.known}")
    failed = [r.name for r in results if not r.passed] + [h.name for h in hard_results
                                                           if not h.passed]
    if failed:
        print("FAILED: " + ", ".join(failed))
        return 1
    print(f"all {len(results)} cross-check cases and {len(hard_results)} hard cases passed")
    return 0


if __name__ == "__main__":
    sys.exit(main())
