"""Error against the closed form and solves of a heating with rho(T), per resistivity_tolerance
(prints, never asserts; the table of docs/model.md).

    python benchmarks/resistivity_tolerance.py [--tolerances 3e-2,1e-2,3e-3,1e-3] [--markdown FILE]

One copper sphere between two plates under a fixed 60 A (the bed of
tests/network/test_resistivity.py), rho = rho0 (1 + a (T - T0)) with a = 0.004 /K, so that
R(T) = R0 (1 + a dT / 2) and dT(t) = (exp(a I^2 R0 t / (2 C)) - 1) / (a / 2); heated for 0.05 s.
Per tolerance: the relative error of the temperature rise against that closed form and the
electric solves the run made.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # the tests' bed, one definition

from granucond_fmu.bench import report  # noqa: E402
from tests.network import test_resistivity as T  # noqa: E402

CURRENT, DURATION = 60.0, 0.05  # [A], [s]


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--tolerances", default="3e-2,1e-2,3e-3,1e-3",
                   help="resistivity_tolerance values, comma separated (default 3e-2,1e-2,3e-3,1e-3)")
    report.markdown_option(p, "`resistivity-tolerance`")
    a = p.parse_args(argv)
    report.check_writable(a.markdown, "resistivity-tolerance")
    run_info = report.Run()
    tols = [float(t) for t in a.tolerances.split(",") if t.strip()]
    errors, solves = [], []
    for tol in tols:
        sc, R0 = T.one_sphere(0.004, current=CURRENT, tol=tol)
        sim = T.heated(sc, DURATION)
        b, k = 0.002, CURRENT * CURRENT * R0 / sim.heat.C[0]  # b = a / 2
        exact = math.expm1(b * k * DURATION) / b
        errors.append(abs(sim.heat.T[0] - T.T0 - exact) / exact)
        solves.append(sim.solves)
        print(f"tolerance {tol:g}: error {errors[-1]:.2e}, {sim.solves} solves", flush=True)
    body = report.table(["resistivity_tolerance", *[f"{t:g}" for t in tols]],
                        [["relative error of ΔT", *[f"{e:.2g}" for e in errors]],
                         ["error / tolerance", *[f"{e / t:.2f}" for e, t in zip(errors, tols)]],
                         ["solves", *solves]])
    report.write_all(a.markdown, "resistivity-tolerance", run_info, body)
    return 0


if __name__ == "__main__":
    sys.exit(report.script_main(main))
