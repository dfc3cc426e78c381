"""ngspice (Sparse 1.3) and GranuCond time against network size, per network family.

`python -m validation.scaling [--big] [--markdown FILE]` prints the table (and writes it as the
figure block `scaling` into FILE); the report (validation.report) plots it.
Every point is one run of each tool on the same network (GranuCond: direct solve incl. assembly
and factorisation; ngspice: the shared-library run incl. loading the netlist), with the largest
potential difference between the two, so that the time is known at the accuracy it bought.
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from granucond_fmu.spice import netlist, ngspice as spice
from granucond_fmu.electrics.system import ElectricSystem

from granucond_fmu.errors import GranuCondError

from . import blocks, cases, compare


def families(big=False):
    """(family, [builders]) with sizes that keep each ngspice run under about a minute."""
    fam = [
        ("chain", [lambda n=n: cases.random_chain(n, 6) for n in (1000, 10_000, 100_000)]),
        ("2D network", [lambda s=s: cases.grid2d(s, s) for s in (30, 50, 70, 100)]
         + ([lambda: cases.grid2d(140, 140)] if big else [])),
        ("cubic lattice", [lambda s=s: cases.lattice(s, s, s) for s in (6, 8, 10, 12)]),
        ("FCC lattice bed", [lambda n=n: cases.fcc(n) for n in (300, 500, 1000)]
         + ([lambda: cases.fcc(2000)] if big else [])),
        ("settled-like bed", [lambda n=n: cases.settled(n) for n in (500, 1000, 2000, 4000)]),
    ]
    return fam


def point(case, runner="shared"):
    net = case.net
    t = time.perf_counter()
    # tol: the solver's setting (a factorisation is refined to rounding whatever it is)
    st = ElectricSystem(net, case.kinds, solver="direct", tol=1e-12).solve(case.values)
    t_gc = time.perf_counter() - t
    nl = netlist.build_netlist(net, case.kinds, case.values)
    res = spice.run(nl.text, runner)
    phi, mphi, *_ = compare.spice_state(case, nl, res)
    g = np.isfinite(st.potential)
    dv = float(np.max(np.abs(phi[g] - st.potential[g]))) / st.span
    return dict(case=case.name, nodes=net.n_nodes, contacts=net.n_edges, t_gc=t_gc,
                t_ng=res.seconds, dv=dv)


def slopes(points):
    """log-log slope of ngspice time against nodes, over the points with t >= 0.05 s (below,
    start-up dominates)."""
    p = [q for q in points if q["t_ng"] >= 0.05]
    if len(p) < 2:
        return None
    x = np.log([q["nodes"] for q in p])
    y = np.log([q["t_ng"] for q in p])
    return float(np.polyfit(x, y, 1)[0])


def run(big=False, log=print, runner="shared"):
    out = {}
    for fam, builders in families(big):
        pts = []
        for b in builders:
            c = b()
            q = point(c, runner)
            pts.append(q)
            log(f"  {fam:<18} {q['nodes']:>7} nodes {q['contacts']:>7} contacts  ngspice "
                f"{q['t_ng']:8.3f} s  GranuCond {q['t_gc']:7.4f} s  |dV|/span {q['dv']:.1e}")
        out[fam] = dict(points=pts, slope=slopes(pts))
    return out


def table(res) -> str:
    lines = ["| family | nodes | contacts | ngspice [s] | GranuCond direct [s] | ratio | "
             "max dV/span between them | ngspice exponent |", "|---|---|---|---|---|---|---|---|"]
    for fam, d in res.items():
        s = d["slope"]
        for k, q in enumerate(d["points"]):
            lines.append(f"| {fam} | {q['nodes']} | {q['contacts']} | {q['t_ng']:.3f} | "
                         f"{q['t_gc']:.4f} | {q['t_ng'] / q['t_gc']:.0f} | {q['dv']:.1e} | "
                         + (f"{s:.2f}" if (k == 0 and s is not None) else "") + " |")
    return "\n".join(lines)


def main(argv=None):
    p = argparse.ArgumentParser(prog="python -m validation.scaling", description=__doc__)
    p.add_argument("--big", action="store_true", help="add FCC 2000 (~1 min) and a 2D 140x140")
    blocks.add_markdown_option(p)
    a = p.parse_args(argv)
    try:
        run_info = blocks.start("scaling", argv, a.markdown, ("scaling",))
    except GranuCondError as e:
        return blocks.refuse(e)
    res = run(a.big)
    print(table(res))
    blocks.write(a.markdown, run_info, {"scaling": table(res) + "\n"})
    return 0


if __name__ == "__main__":
    sys.exit(main())
