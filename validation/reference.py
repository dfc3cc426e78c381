"""High-precision reference solve of a contact network, independent of GranuCond's solver code.

Iterative refinement in extended precision: the correction is solved in double with SciPy's
SuperLU (or CHOLMOD) on the assembled, diagonally scaled matrix, but the potentials are kept and the
Kirchhoff residual is summed edge by edge in numpy.longdouble (x87 80-bit: 64-bit mantissa,
eps = 1.1e-19 on x86-64). The assembled matrix is only a preconditioner: its rounding (the
small conductance beside a huge one keeps ~4 digits at 1e12 contrast) slows the refinement (each
step gains ~-log10(eps kappa) digits) but does not limit the answer, which is accurate to about
1e-19 kappa_edge relative and stored in longdouble, so that the currents G (phi_i - phi_j) across huge
conductances are not lost to the rounding of double potentials.

Potentials of floating nodes (no path to a voltage electrode) are NaN, their currents 0 -- the same
convention as GranuCond.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from granucond_fmu.electrics.system import components_reference

LD = np.longdouble


def solve(net, kinds, values, *, max_steps=60, tol=None, phi_exact=None) -> dict:
    """Reference potentials and currents as a dict: phi (N,), mesh_phi (M,), cur, wcur, im (mesh
    current into the bed), grounded masks, span, imax, imesh_max; longdouble arrays in *_ld;
    converged (False when the refinement stalled or diverged: then there is no reference), steps.

    phi_exact: exact particle-node potentials (longdouble, e.g. the series reduction of a chain;
    all meshes must be voltage electrodes) used instead of the refinement.

    The refinement converges when the assembled matrix is a good enough approximation: its
    contraction is ~ the accumulated relative perturbation of the small conductances (eps kappa per
    node, adding up along series paths). On a 1e5-node chain with conductances over 12 decades it
    diverges (measured): that is detected (|dx| grows) and reported, not returned as a reference."""
    values = np.asarray(values, float)
    N, M = net.n_nodes, net.n_meshes
    is_v = np.array([k == "voltage" for k in kinds], bool)
    eu = np.concatenate([net.ni, net.wn]).astype(np.int64)
    ev = np.concatenate([net.nj, N + net.wm]).astype(np.int64)
    g = np.concatenate([net.G, net.wG]).astype(float)
    lab = components_reference(N + M, eu, ev, g)
    grounded = np.isin(lab, np.unique(lab[N + np.flatnonzero(is_v)]))
    unknown = grounded.copy()
    unknown[N + np.flatnonzero(is_v)] = False
    uidx = np.full(N + M, -1, np.int64)
    uk = np.flatnonzero(unknown)
    uidx[uk] = np.arange(len(uk))
    n = len(uk)
    inj = np.zeros(N + M, LD)  # injected currents at the current meshes
    for m in np.flatnonzero(~is_v):
        inj[N + m] = LD(values[m])
    phi = np.full(N + M, np.nan, LD)
    phi[N + np.flatnonzero(is_v)] = values[is_v].astype(LD)
    phi[uk] = 0.0
    e = grounded[eu] & grounded[ev] & (g > 0) & (eu != ev)
    a, b, ge = eu[e], ev[e], g[e]
    gl = ge.astype(LD)
    vv = values[is_v]
    span = float(np.ptp(vv)) if len(vv) else 0.0
    bound_ng = np.zeros(N + M)
    bound_gc = np.zeros(N + M)
    converged, steps = True, 0
    if n:
        ua, ub = uidx[a], uidx[b]
        both = (ua >= 0) & (ub >= 0)
        rows = np.concatenate([ua[ua >= 0], ub[ub >= 0], ua[both], ub[both]])
        cols = np.concatenate([ua[ua >= 0], ub[ub >= 0], ub[both], ua[both]])
        dat = np.concatenate([ge[ua >= 0], ge[ub >= 0], -ge[both], -ge[both]])
        A = sp.csc_matrix((dat, (rows, cols)), shape=(n, n))
        s = 1.0 / np.sqrt(A.diagonal())
        S = sp.diags(s)
        As = (S @ A @ S).tocsc()
        try:
            from sksparse.cholmod import cholesky

            fac = cholesky(As)
        except Exception:
            fac = spla.splu(As, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                            options=dict(SymmetricMode=True)).solve

        def residual():
            f = gl * (phi[a] - phi[b])
            r = np.zeros(N + M, LD)  # np.add.at keeps longdouble (bincount would not)
            np.add.at(r, b, f)
            np.add.at(r, a, -f)
            r += inj
            return r[uk]
        scale = None
        converged = False
        steps = 0
        last = np.inf
        if phi_exact is not None:
            if not is_v.all():
                raise ValueError("phi_exact needs every mesh to be a voltage electrode")
            phi[:N] = np.asarray(phi_exact, LD)
            converged = True
        else:
            for steps in range(1, max_steps + 1):
                r = residual()
                dx = s * fac(s * r.astype(np.float64))
                size = float(np.max(np.abs(dx)))
                if steps > 2 and size > 0.7 * last:
                    break  # stalled or diverging: the last iterate is kept, flagged not converged
                phi[uk] += dx.astype(LD)
                last = size
                if scale is None:
                    scale = max(span, float(np.max(np.abs(phi[uk]))), 1e-300)
                if size <= (tol or 1e-18) * scale:
                    converged = True
                    break
        if span == 0:
            span = float(np.ptp(phi[grounded].astype(float)))
        # componentwise first-order error bounds (module docstring of validation.compare):
        # stamped matrix (ngspice): |dx| <= eps A^-1 (|A| |x| + |b|)
        # edge-form residual (GranuCond's refinement): |dx| <= eps (A^-1 F + |x|), F = sum |flux|
        x = phi[uk].astype(float)
        ax = np.abs(x)
        absA_x = 2 * A.diagonal() * ax - A @ ax
        fl = np.abs((gl * (phi[a] - phi[b])).astype(float))
        F = np.bincount(a, fl, minlength=N + M) + np.bincount(b, fl, minlength=N + M)
        # |b|: edges to a voltage electrode (g |V|) and injected currents
        gv = np.where(ua < 0, ge * np.abs(np.nan_to_num(phi[a].astype(float))), 0.0)
        gv2 = np.where(ub < 0, ge * np.abs(np.nan_to_num(phi[b].astype(float))), 0.0)
        absb = (np.bincount(b, gv, minlength=N + M) + np.bincount(a, gv2, minlength=N + M)
                + np.abs(inj.astype(float)))[uk]
        eps = np.finfo(float).eps
        w_ng = s * fac(s * (absA_x + absb))
        w_gc = s * fac(s * (F[uk] + np.abs(inj.astype(float))[uk]))
        bound_ng[uk] = eps * w_ng
        bound_gc[uk] = eps * (w_gc + ax)
    span = span if span > 0 else 1.0
    with np.errstate(invalid="ignore"):
        cur = (phi[net.ni] - phi[net.nj]) * net.G.astype(LD)
        wcur = (phi[N + net.wm] - phi[net.wn]) * net.wG.astype(LD)
    cur = np.where(np.isfinite(cur), cur, 0)
    wcur = np.where(np.isfinite(wcur), wcur, 0)
    kirch = np.zeros(M, LD)
    np.add.at(kirch, net.wm, wcur)
    im = np.where(is_v, kirch, values.astype(LD))
    imax = float(np.max(np.abs(np.concatenate([cur, wcur])), initial=0.0))
    gm = grounded[N:]
    return dict(phi=phi[:N].astype(float), mesh_phi=phi[N:].astype(float),
                cur=cur.astype(float), wcur=wcur.astype(float), im=im.astype(float),
                phi_ld=phi, cur_ld=cur, wcur_ld=wcur, im_ld=im,
                grounded=grounded[:N], mesh_grounded=gm, span=span, imax=imax,
                bound_ng=bound_ng, bound_gc=bound_gc, converged=converged, steps=steps,
                imesh_max=float(np.max(np.abs(im[gm]), initial=0.0)))
