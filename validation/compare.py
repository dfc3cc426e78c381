"""One cross-check: GranuCond's solve of a network against ngspice and a high-precision reference.

A `Case` is a network (plus electrode kinds and values). `run_case` solves it with GranuCond (the
direct solver unless the case asks otherwise), exports it with granucond_fmu.spice.netlist, runs ngspice,
maps ngspice's operating point back onto the network, and measures, for each of GranuCond and
ngspice against the reference (the high-precision solve of `reference.py`) and against each other:

    dV   max |phi - phi_ref| / span          over the grounded particle and mesh nodes
    dI   max |I_e - I_e,ref| / max |I_ref|    over the contacts (I_e = G_e dphi_e)
    dIm  max |I_m - I_m,ref| / max |I_m,ref|  mesh currents (ngspice: the source branch currents
                                              for voltage meshes, the Kirchhoff sum of the mesh's
                                              contacts for current meshes)
    P    |sum G dphi^2 - sum V_m I_m| / sum G dphi^2   each tool's own power balance

Thresholds (`thresholds`) follow from rounding, not from tuning (validation/README.md). With
A the reduced Kirchhoff matrix, x the reference potentials, b the right-hand side:

    ngspice: its MNA stamps sum into the diagonal exactly like an assembled A, so a node with a 1e6 S
        and a 1e-6 S contact keeps only ~4 digits of the small one; Sparse 1.3 then factors without
        refinement. Componentwise perturbations |dA| <= eps |A|, |db| <= eps |b| move x by at most
        (first order) |dx| <= eps A^-1 (|A| |x| + |b|)   (Skeel; A^-1 >= 0 for this M-matrix).
        At contrast C this is ~eps C of the span: the conditioning is the threshold, not a wish.
    GranuCond: the refinement sums the residual edge by edge, so its rounding is eps F with
        F = sum over a node's contacts of |G dphi| (no huge diagonal term):
        |dx| <= eps (A^-1 F + |x|) + tol span, the last term being the accuracy GranuCond states
        (hypre_convergence_tolerance of the span; GC_TOL = 1e-12 here).
    Both bounds are multiplied by C_SAFE = 4 (the first-order bound has constant 1; stamps add up to
    a row's degree roundings and LU adds its backward error -- measured/bound stayed <= 0.25 on every
    case). Per node bounds d_k give the rest:
    dV <= max d / span;  contact currents G_e (phi_i - phi_j): dI <= max G_e (d_i + d_j) / I_max;
    mesh currents: dIm <= max_m sum_e G_e (d_n + d_m) / I_m,max;  power balance P <= 2 dIm +
    eps (edges + 10) (the power is summed over all contacts); each with a floor of 4 eps.
    kappa = max over nodes of (sum of its conductances) / (its smallest) is reported as the
    digit-loss indicator (eps kappa ~ the ngspice error at high contrast).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from granucond_fmu.spice import netlist, ngspice as spice
from granucond_fmu.electrics.system import ElectricSystem
from granucond_fmu.errors import SolverError

from . import reference

EPS = np.finfo(float).eps
GC_TOL = 1e-12  # hypre_convergence_tolerance asked of GranuCond in the cross-check (of the span)


@dataclass
class Case:
    name: str
    net: object  # ContactNetwork
    kinds: list
    values: np.ndarray
    family: str = ""
    solver: str = "direct"
    rshunt: float | None = None
    analytic: dict | None = None  # e.g. {"R": bed resistance [Ohm]} or {"Vm": {mesh: V}}
    note: str = ""
    size: int = 0  # particles (defaults to the network's nodes)
    known: str = ""  # a known GranuCond/ngspice failure this case demonstrates (the reason)


@dataclass
class CaseResult:
    name: str
    family: str
    nodes: int
    contacts: int
    kappa: float
    gc: dict  # errors of GranuCond vs reference
    ng: dict  # errors of ngspice vs reference
    gc_vs_ng: dict
    thr_gc: dict
    thr_ng: dict
    t_gc: float  # GranuCond assembly + setup + solve [s]
    t_ng: float  # ngspice run [s] (load + op + read)
    t_netlist: float
    t_ref: float
    runner: str
    analytic_error: float | None = None  # GranuCond's R against the series reduction
    geometry_error: float | None = None  # GranuCond's R against the gallery's geometric formula
    passed: bool = True
    failures: list = field(default_factory=list)
    messages: list = field(default_factory=list)
    known: str = ""


def node_kappa(net, grounded_pairs=None) -> float:
    """max over nodes (particle and mesh) of (sum of its conductances) / (its smallest one), over
    the positive conductances: the digit loss of the smallest term in an assembled diagonal."""
    N, M = net.n_nodes, net.n_meshes
    u = np.concatenate([net.ni, net.nj, net.wn, N + net.wm])
    g = np.concatenate([net.G, net.G, net.wG, net.wG])
    m = g > 0
    u, g = u[m], g[m]
    if not len(g):
        return 1.0
    s = np.bincount(u, g, minlength=N + M)
    mn = np.full(N + M, np.inf)
    np.minimum.at(mn, u, g)
    ok = np.isfinite(mn)
    return float(np.max(s[ok] / mn[ok]))


C_SAFE = 4.0  # safety factor on the first-order bounds (ngspice measured/bound <= 0.25, full suite)


def thresholds(net, ref, kappa, kinds, tol) -> tuple[dict, dict]:
    """(GranuCond, ngspice) thresholds for dV, dI, dIm and P of a case, from the componentwise
    first-order error bounds of the reference (module docstring)."""
    span = ref["span"]
    N = net.n_nodes
    imax, imesh = ref["imax"], ref["imesh_max"]
    is_v = np.array([k == "voltage" for k in kinds])
    out = []
    # GranuCond also promises its tolerance: hypre_convergence_tolerance x span (GC_TOL here)
    for key, extra in (("bound_gc", tol * span), ("bound_ng", 0.0)):
        d = C_SAFE * ref[key] + extra  # |error| bound per node [V], particle nodes then meshes
        d[N + np.flatnonzero(is_v)] = 0.0  # voltage electrodes are exact in both tools
        dV = float(d.max()) / span
        de = np.concatenate([net.G * (d[net.ni] + d[net.nj]), net.wG * (d[net.wn] + d[N + net.wm])])
        dI = (float(de.max(initial=0.0)) / imax if imax > 0 else 0.0) + C_SAFE * EPS
        wm_err = np.bincount(net.wm, net.wG * (d[net.wn] + d[N + net.wm]), minlength=net.n_meshes)
        dIm = (float(wm_err.max(initial=0.0)) / imesh if imesh > 0 else 0.0) + C_SAFE * EPS
        out.append(dict(dV=max(dV, C_SAFE * EPS), dI=dI, dIm=dIm,
                        P=2 * dIm + EPS * (net.n_edges + 10)))
    return out[0], out[1]


def _errors(phi, mesh_phi, cur, wcur, im, ref) -> dict:
    """Errors of one tool's potentials/currents against the reference dict."""
    span = ref["span"]
    g = ref["grounded"]
    gm = ref["mesh_grounded"]
    dv = np.concatenate([np.abs(phi[g] - ref["phi"][g]),
                         np.abs(mesh_phi[gm] - ref["mesh_phi"][gm])])
    dV = float(dv.max(initial=0.0)) / span
    imax = ref["imax"]
    dI = float(np.max(np.abs(np.concatenate([cur - ref["cur"], wcur - ref["wcur"]])),
                      initial=0.0)) / imax if imax > 0 else 0.0
    imesh = ref["imesh_max"]
    dIm = float(np.max(np.abs(im[gm] - ref["im"][gm]), initial=0.0)) / imesh if imesh else 0.0
    return dict(dV=dV, dI=dI, dIm=dIm)


def _power_balance(net, phi_all, mesh_phi, im):
    with np.errstate(invalid="ignore"):
        p = float(np.nansum(net.G * (phi_all[net.ni] - phi_all[net.nj]) ** 2)
                  + np.nansum(net.wG * (mesh_phi[net.wm] - phi_all[net.wn]) ** 2))
    q = float(np.nansum(np.nan_to_num(mesh_phi) * im))
    return abs(p - q) / p if p > 0 else 0.0


def spice_state(case: Case, nl: netlist.Netlist, res: spice.SpiceResult):
    """ngspice's potentials (NaN where left out), contact currents, mesh currents into the bed."""
    net = case.net
    v = res.voltages
    phi = np.array([v[n] if n else np.nan for n in nl.node_names])
    mphi = np.array([v[n] if n else np.nan for n in nl.mesh_names])
    with np.errstate(invalid="ignore"):
        cur = np.where(nl.pair_written, (phi[net.ni] - phi[net.nj]) / nl.R, 0.0)
        wcur = np.where(nl.wall_written, (mphi[net.wm] - phi[net.wn]) / nl.RW, 0.0)
    kirch = np.bincount(net.wm, wcur, minlength=net.n_meshes)
    im = kirch.copy()
    for m, name in nl.vsources.items():
        im[m] = -res.currents[name]  # SPICE: i(V) flows from + through the source to -
    return phi, mphi, cur, wcur, im, kirch


def run_case(case: Case, runner: str = "auto", *, with_spice: bool = True,
             timeout: float | None = None) -> CaseResult:
    net = case.net
    # GranuCond
    t = time.perf_counter()
    sysm = ElectricSystem(net, case.kinds, solver=case.solver, tol=GC_TOL)
    refused = None
    try:
        st = sysm.solve(case.values)
    except SolverError as e:  # GranuCond says it missed its tolerance: measured, and reported
        st, refused = e.result, str(e)
    t_gc = time.perf_counter() - t
    # reference
    t = time.perf_counter()
    exact = (case.analytic or {}).get("phi")
    ref = reference.solve(net, case.kinds, case.values, phi_exact=exact)
    t_ref = time.perf_counter() - t
    kappa = node_kappa(net)
    thr_gc, thr_ng = thresholds(net, ref, kappa, case.kinds, GC_TOL)
    gphi = st.potential
    gm = st.mesh_voltage
    gc = _errors(gphi, gm, st.current, st.wall_current, st.mesh_current, ref)
    gc["P"] = st.power_balance
    analytic_error = geometry_error = None
    thr_R = thr_gc["dIm"] + thr_gc["dV"]  # R = V / I_m: the two relative errors add
    if case.analytic:
        m_lid, m_floor = case.net.mesh_ids.index("lid"), case.net.mesh_ids.index("floor")
        R = (st.mesh_voltage[m_lid] - st.mesh_voltage[m_floor]) / st.mesh_current[m_lid]
        if "R" in case.analytic:
            analytic_error = abs(R - case.analytic["R"]) / case.analytic["R"]
        if "R_geometry" in case.analytic:
            geometry_error = abs(R - case.analytic["R_geometry"]) / case.analytic["R_geometry"]
    ng = gvn = {}
    t_ng = t_nl = 0.0
    msgs = []
    used = "none"
    if with_spice:
        t = time.perf_counter()
        nl = netlist.build_netlist(net, case.kinds, case.values, rshunt=case.rshunt)
        t_nl = time.perf_counter() - t
        kw = dict(timeout=timeout) if runner == "batch" else {}
        res = spice.run(nl.text, runner, **kw)
        t_ng, used, msgs = res.seconds, res.runner, res.messages
        phi, mphi, cur, wcur, im, _k = spice_state(case, nl, res)
        ng = _errors(phi, mphi, cur, wcur, im, ref)
        ng["P"] = _power_balance(net, phi, mphi, im)
        # GranuCond against ngspice directly (what a user comparing the two tools sees)
        gref = dict(ref, phi=gphi, mesh_phi=gm, cur=st.current, wcur=st.wall_current,
                    im=st.mesh_current)
        gvn = _errors(phi, mphi, cur, wcur, im, gref)
        if case.rshunt is not None:
            # floating nodes are tied to 0 V through rshunt: ngspice must put them there
            fl = ~ref["grounded"]
            gvn["floating_V"] = float(np.max(np.abs(phi[fl]), initial=0.0)) / ref["span"]
    out = CaseResult(case.name, case.family, case.size or net.n_nodes, net.n_edges, kappa, gc, ng,
                     gvn, thr_gc, thr_ng, t_gc, t_ng, t_nl, t_ref, used, analytic_error,
                     geometry_error, messages=msgs)
    for who, err, thr in (("GranuCond", gc, thr_gc), ("ngspice", ng, thr_ng)):
        for k in ("dV", "dI", "dIm", "P"):
            if k in err and not err[k] <= thr[k]:
                out.failures.append(f"{who} {k} = {err[k]:.2e} > {thr[k]:.2e}")
    if analytic_error is not None and not analytic_error <= thr_R:
        out.failures.append(f"GranuCond bed resistance off the series reduction by "
                            f"{analytic_error:.2e} > {thr_R:.2e}")
    if geometry_error is not None:
        tol = thr_R + case.analytic["tol_geometry"]
        if not geometry_error <= tol:
            out.failures.append(f"GranuCond bed resistance off the geometric formula by "
                                f"{geometry_error:.2e} > {tol:.2e}")
    # a floating cluster has no source: tied to 0 V through rshunt only, Sparse solves it to 0
    # up to rounding against the span (eps-level); 1e-12 of the span is 4500 eps, and a cluster
    # the netlist left joined to the driven nodes sits at O(1) of it
    if gvn.get("floating_V", 0.0) > 1e-12:
        out.failures.append(f"ngspice floating nodes not at 0 V with rshunt: {gvn['floating_V']:.2e}")
    if refused:
        out.failures.insert(0, f"GranuCond refused (SolverError): {refused}")
    if not ref["converged"]:
        out.failures.insert(0, f"no reference: the longdouble refinement stalled after "
                               f"{ref['steps']} steps (the errors above are against its last "
                               "iterate)")
    out.passed = not out.failures
    out.known = case.known
    return out


def table(results, *, markdown=True) -> str:
    """A markdown table of CaseResults (errors of GranuCond / ngspice against the reference)."""
    head = ("| case | nodes | contacts | kappa | dV/span GC | dV/span ng | dI GC | dI ng | dIm GC | "
            "dIm ng | P GC | P ng | thr dV ng | t GC [s] | t ng [s] | pass |")
    lines = [head, "|" + "---|" * (head.count("|") - 1)]
    f = lambda x: "–" if x is None else f"{x:.1e}"  # noqa: E731
    for r in results:
        ng = r.ng or {}
        lines.append(
            f"| {r.name} | {r.nodes} | {r.contacts} | {r.kappa:.1e} | {f(r.gc['dV'])} | "
            f"{f(ng.get('dV'))} | {f(r.gc['dI'])} | {f(ng.get('dI'))} | {f(r.gc['dIm'])} | "
            f"{f(ng.get('dIm'))} | {f(r.gc['P'])} | {f(ng.get('P'))} | {f(r.thr_ng['dV'])} | "
            f"{r.t_gc:.3f} | {r.t_ng:.3f} | "
            f"{'yes' if r.passed else ('NO (known, see notes)' if r.known else 'NO')} |")
    return "\n".join(lines)


def as_dict(r: CaseResult) -> dict:
    """A CaseResult as plain JSON-able numbers."""
    d = dict(r.__dict__)
    return d
