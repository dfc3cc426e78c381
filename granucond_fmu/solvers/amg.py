"""Smoothed-aggregation AMG preconditioner and preconditioned CG, with numba kernels.

Built for the reduced conductance Laplacian of a granular bed (symmetric M-matrix, Dirichlet plates
folded into the diagonal), already scaled symmetrically to (about) unit diagonal by the caller.

Design
------
* Strength of connection, symmetric and scale invariant: j is a strong neighbour of i when
  ``|a_ij| >= theta * sqrt(a_ii a_jj)``. On the unit-diagonal scaled system this is ``|a_ij| >= theta``;
  an edge between a 1e12-conductance cluster and ordinary material scales to ~1e-6 and is weak, so
  aggregates never straddle the two materials. The same test on every coarse Galerkin matrix (with its
  own diagonal) makes a highly conductive cluster, once contracted, strongly coupled to its
  surroundings, so its "uniform shift" mode is represented and corrected by the coarser levels.
* Greedy standard aggregation (Vanek's three passes) on the strength graph.
* Prolongation: tentative piecewise-constant P0 smoothed by one damped Jacobi step on the *filtered*
  matrix (weak entries dropped and lumped into the diagonal, so the row sums are kept):
  ``P = (I - omega D_f^-1 A_f) P0``; the smoothing never leaks across weak (material) interfaces.
* Galerkin coarse operator ``R A P`` with ``R = P^T`` by two parallel Gustavson sparse products.
* Smoother: hybrid Gauss-Seidel (Gauss-Seidel inside fixed row blocks, Jacobi between blocks, which
  runs the blocks in parallel). Pre-smoothing sweeps forward, post-smoothing backward (the adjoint),
  so the V-cycle is a symmetric positive definite operator, a valid CG preconditioner. The block
  partition is fixed per level (not per thread count), so results do not depend on the thread count.
* Coarsest level: dense Cholesky of the diagonally scaled coarse matrix.

Every kernel is ``@numba.njit(cache=True)``. Kernels that pay on several cores exist in a parallel and a
serial build of the same source (small levels use the serial one: thread start-up costs more than the
work there). Slow obvious references (scipy) sit beside the fast kernels for the tests.
"""

from __future__ import annotations

import time
import types

import numba as nb
import numpy as np
import scipy.linalg
import scipy.sparse as sp

_PAR_MIN_ROWS = 20000  # below this a level uses the serial kernels


def _both(f):
    """Compile `f` twice: parallel (prange) and serial (prange acts as range). The serial build gets
    its own qualified name: numba's on-disk cache is keyed by it, and the two builds must not share
    (or overwrite) each other's cache entries."""
    g = types.FunctionType(f.__code__, f.__globals__, f.__name__ + "_serial", f.__defaults__, f.__closure__)
    g.__qualname__ = f.__qualname__ + "_serial"
    return nb.njit(cache=True, parallel=True)(f), nb.njit(cache=True)(g)


# --------------------------------------------------------------------------------------------------
# setup kernels
# --------------------------------------------------------------------------------------------------
def _diag_src(indptr, indices, data):
    n = indptr.shape[0] - 1
    d = np.zeros(n)
    for i in nb.prange(n):
        for k in range(indptr[i], indptr[i + 1]):
            if indices[k] == i:
                d[i] += data[k]
    return d


_diag_par, _diag_ser = _both(_diag_src)


def _strength_src(indptr, indices, data, diag, theta, w):
    """Mask of strong off-diagonal entries and the filtered, lumped diagonal
    d_f,i = a_ii + sum_{weak j} a_ij w_j / w_i (so that A_f w = A w for the near-null candidate w)."""
    n = indptr.shape[0] - 1
    strong = np.zeros(indices.shape[0], np.uint8)
    dfil = np.empty(n)
    for i in nb.prange(n):
        di = diag[i]
        acc = di
        ssum = 0.0
        for k in range(indptr[i], indptr[i + 1]):
            j = indices[k]
            if j == i:
                continue
            a = data[k]
            if abs(a) >= theta * np.sqrt(abs(di * diag[j])) and a != 0.0:
                strong[k] = 1
                ssum += abs(a) * w[j] / w[i]
            else:
                acc += a * w[j] / w[i]
        # never below the strong w-weighted row sum: keeps rho(D_f^-1 A_f) <= 2 for any candidate
        dfil[i] = max(acc, ssum)
    return strong, dfil


# public: a step of build_prolongation that a reference of the smoothed prolongator rebuilds on
strength_parallel, strength_serial = _both(_strength_src)


@nb.njit(cache=True)
def _components(indptr, indices, strong):
    """Connected components of the strength graph: labels (n,) and sizes."""
    n = indptr.shape[0] - 1
    label = np.full(n, -1, np.int64)
    stack = np.empty(n, np.int64)
    sizes = np.zeros(n, np.int64)
    nc = 0
    for s0 in range(n):
        if label[s0] >= 0:
            continue
        label[s0] = nc
        top = 0
        stack[0] = s0
        m = 1
        while top >= 0:
            i = stack[top]
            top -= 1
            for k in range(indptr[i], indptr[i + 1]):
                if strong[k]:
                    j = indices[k]
                    if label[j] < 0:
                        label[j] = nc
                        top += 1
                        stack[top] = j
                        m += 1
        sizes[nc] = m
        nc += 1
    return label, sizes[:nc]


def auto_near_null(A, theta, max_component=20000):
    """Near-null candidate for a diagonally scaled Laplacian, computed from the matrix alone.

    The strength graph splits a multi-material network into strongly coupled components joined by
    weak links. A component that hangs on weak links (e.g. a cluster of 1e12-conductance spheres) has
    a near-null mode ("uniform shift" of the unscaled potentials = D^1/2 1 in the scaled ones) that
    the constant candidate misses; on such a component the mode is the lowest eigenvector of the
    principal submatrix A_CC, taken by one step of inverse iteration, w_C = A_CC^-1 1 (positive for an
    M-matrix; one sparse LU over the union of these components). The largest component and any of
    more than `max_component` nodes keep the constant candidate. Returns (w, number of components
    treated)."""
    ip, ij, ix = csr_arrays(A)
    n = A.shape[0]
    d = _diag_par(ip, ij, ix)
    strong, _ = strength_parallel(ip, ij, ix, d, theta, np.ones(n))
    label, sizes = _components(ip, ij, strong)
    w = np.ones(n)
    if sizes.shape[0] <= 1:
        return w, 0
    big = int(np.argmax(sizes))
    pick = (sizes >= 2) & (sizes <= max_component)
    pick[big] = False
    if not pick.any():
        return w, 0
    U = np.flatnonzero(pick[label])
    sub = A[U][:, U].tocoo()
    lu_ = label[U]
    keep = lu_[sub.row] == lu_[sub.col]
    sub = sp.csc_matrix((sub.data[keep], (sub.row[keep], sub.col[keep])), shape=(U.size, U.size))
    import scipy.sparse.linalg as spla
    wu = spla.splu(sub, permc_spec="MMD_AT_PLUS_A").solve(np.ones(U.size))
    wu = np.abs(wu)
    cmax = np.zeros(sizes.shape[0])
    np.maximum.at(cmax, lu_, wu)
    wu = wu / cmax[lu_]
    w[U] = np.maximum(wu, 1e-300)
    return w, int(pick.sum())


@nb.njit(cache=True)
def _aggregate(indptr, indices, data, strong, keep_isolated):
    """Standard (Vanek) greedy aggregation on the strength graph. Returns agg (n,) with -1 for
    isolated nodes (no strong neighbour: left to the smoother) and the number of aggregates."""
    n = indptr.shape[0] - 1
    agg = np.full(n, -1, np.int64)
    nagg = 0
    # pass 1: a node whose strong neighbours are all free seeds an aggregate with them
    for i in range(n):
        if agg[i] >= 0:
            continue
        has_nb = False
        free = True
        for k in range(indptr[i], indptr[i + 1]):
            if strong[k]:
                has_nb = True
                if agg[indices[k]] >= 0:
                    free = False
                    break
        if not has_nb:
            if keep_isolated[i]:  # a weakly hung, not grounded node: its own aggregate
                agg[i] = nagg
                nagg += 1
            else:
                agg[i] = -2  # isolated, diagonally dominant: left to the smoother
            continue
        if free:
            agg[i] = nagg
            for k in range(indptr[i], indptr[i + 1]):
                if strong[k]:
                    agg[indices[k]] = nagg
            nagg += 1
    # pass 2: free nodes join the aggregate of their strongest pass-1 neighbour
    agg1 = agg.copy()
    for i in range(n):
        if agg1[i] != -1:
            continue
        best = -1
        bestv = 0.0
        for k in range(indptr[i], indptr[i + 1]):
            if strong[k]:
                a = agg1[indices[k]]
                if a >= 0 and abs(data[k]) > bestv:
                    bestv = abs(data[k])
                    best = a
        if best >= 0:
            agg[i] = best
    # pass 3: still free nodes form new aggregates with their free strong neighbours
    for i in range(n):
        if agg[i] != -1:
            continue
        agg[i] = nagg
        for k in range(indptr[i], indptr[i + 1]):
            if strong[k] and agg[indices[k]] == -1:
                agg[indices[k]] = nagg
        nagg += 1
    for i in range(n):
        if agg[i] == -2:
            agg[i] = -1
    return agg, nagg


def _smooth_p_count_src(indptr, indices, strong, agg, rowlen):
    """rowlen[i] = entries of row i of P = (I - omega D_f^-1 A_f) P0: the distinct aggregates of
    i and of its strong neighbours (rows hold ~13 entries: a scan of the row beats a marker)."""
    n = indptr.shape[0] - 1
    for i in nb.prange(n):
        m = 1 if agg[i] >= 0 else 0
        for k in range(indptr[i], indptr[i + 1]):
            if not strong[k]:
                continue
            a = agg[indices[k]]
            if a < 0 or a == agg[i]:
                continue
            seen = False
            for k2 in range(indptr[i], k):
                if strong[k2] and agg[indices[k2]] == a:
                    seen = True
                    break
            if not seen:
                m += 1
        rowlen[i] = m


def _smooth_p_src(indptr, indices, data, strong, dfil, agg, omega, p0, pp, pj, px):
    """P = (I - omega D_f^-1 A_f) P0 with P0[i, agg[i]] = p0[i] (the candidate, normalised per
    aggregate), written into the exact CSR arrays (pp from `_smooth_p_count_src`). A_f: strong
    entries plus the lumped diagonal dfil."""
    n = indptr.shape[0] - 1
    for i in nb.prange(n):
        s = pp[i]
        m = 0
        w = omega / dfil[i] if dfil[i] != 0.0 else 0.0
        if agg[i] >= 0:
            pj[s] = agg[i]
            px[s] = (1.0 - omega) * p0[i]  # the diagonal of D_f^-1 A_f is 1
            m = 1
        for k in range(indptr[i], indptr[i + 1]):
            if not strong[k]:
                continue
            a = agg[indices[k]]
            if a < 0:
                continue
            v = -w * data[k] * p0[indices[k]]
            found = False
            for t in range(s, s + m):
                if pj[t] == a:
                    px[t] += v
                    found = True
                    break
            if not found:
                pj[s + m] = a
                px[s + m] = v
                m += 1


_smooth_p_count_par, _smooth_p_count_ser = _both(_smooth_p_count_src)
_smooth_p_par, _smooth_p_ser = _both(_smooth_p_src)


@nb.njit(cache=True)
def _transpose(indptr, indices, data, ncols):
    n = indptr.shape[0] - 1
    tp = np.zeros(ncols + 1, np.int64)
    for k in range(indptr[n]):
        tp[indices[k] + 1] += 1
    for c in range(ncols):
        tp[c + 1] += tp[c]
    pos = tp[:-1].copy()
    tj = np.empty(indptr[n], np.int32)
    tx = np.empty(indptr[n])
    for i in range(n):
        for k in range(indptr[i], indptr[i + 1]):
            c = indices[k]
            tj[pos[c]] = i
            tx[pos[c]] = data[k]
            pos[c] += 1
    return tp, tj, tx


def _spgemm_count_src(ap, aj, bp, bj, ncols, nchunks, rowcnt):
    """Symbolic Gustavson pass: rowcnt[i] = the number of distinct columns of row i of A @ B."""
    n = ap.shape[0] - 1
    for c in nb.prange(nchunks):
        lo = n * c // nchunks
        hi = n * (c + 1) // nchunks
        mark = np.full(ncols, -1, np.int64)
        for i in range(lo, hi):
            m = 0
            for k in range(ap[i], ap[i + 1]):
                j = aj[k]
                for t in range(bp[j], bp[j + 1]):
                    col = bj[t]
                    if mark[col] != i:
                        mark[col] = i
                        m += 1
            rowcnt[i] = m


def _spgemm_fill_src(ap, aj, ax, bp, bj, bx, ncols, nchunks, cp, cj, cx):
    """Numeric Gustavson pass into the exact CSR arrays of A @ B (row pointer cp from the
    symbolic pass): each row's columns in the order of first appearance."""
    n = ap.shape[0] - 1
    for c in nb.prange(nchunks):
        lo = n * c // nchunks
        hi = n * (c + 1) // nchunks
        mark = np.full(ncols, -1, np.int64)
        for i in range(lo, hi):
            s = cp[i]
            m = s
            for k in range(ap[i], ap[i + 1]):
                j = aj[k]
                a = ax[k]
                for t in range(bp[j], bp[j + 1]):
                    col = bj[t]
                    q = mark[col]
                    if q < s:
                        mark[col] = m
                        cj[m] = col
                        cx[m] = a * bx[t]
                        m += 1
                    else:
                        cx[q] += a * bx[t]


_spgemm_count_par, _spgemm_count_ser = _both(_spgemm_count_src)
_spgemm_fill_par, _spgemm_fill_ser = _both(_spgemm_fill_src)


def spgemm(a, b, ncols, parallel=True, nchunks=16):
    """C = A @ B for CSR triplets a=(indptr, indices, data), b likewise; returns a CSR triplet
    (column indices unsorted). A symbolic pass counts each row's entries, the numeric pass writes
    them into the exact arrays: no scratch sized by the multiply count (at 1e7 spheres that
    scratch reserved 6 GB of address space, which `prlimit --as` counts)."""
    n = a[0].shape[0] - 1
    if not parallel:
        nchunks = 1
    count_k, fill_k = ((_spgemm_count_par, _spgemm_fill_par) if parallel
                       else (_spgemm_count_ser, _spgemm_fill_ser))
    rowcnt = np.empty(n + 1, np.int64)
    rowcnt[0] = 0
    count_k(a[0], a[1], b[0], b[1], ncols, nchunks, rowcnt[1:])
    cp = np.cumsum(rowcnt)
    del rowcnt
    cj = np.empty(cp[-1], np.int32)
    cx = np.empty(cp[-1])
    fill_k(a[0], a[1], a[2], b[0], b[1], b[2], ncols, nchunks, cp, cj, cx)
    return cp, cj, cx


# a fine level of more rows than this forms R A P block by block (GALERKIN_BLOCK_ROWS rows of A P
# at a time): the whole A P would be 1.5 GB at 1e7 spheres. Smaller levels (every test) form it at
# once, so their digits do not depend on the blocking.
GALERKIN_BLOCKED_ABOVE = 2_500_000
GALERKIN_BLOCK_ROWS = 2_000_000


def galerkin(A_csr, P_csr, parallel=True, block_rows=None):
    """Fast R A P with R = P^T (numba); returns a scipy csr_matrix (column indices unsorted, sorted
    when blocked). Above GALERKIN_BLOCKED_ABOVE rows (or with block_rows given) it is the sum over
    row blocks b of P_b^T (A_b P): only one block of A P exists at a time."""
    a = (np.asarray(A_csr.indptr, np.int64), A_csr.indices, A_csr.data)
    p = (np.asarray(P_csr.indptr, np.int64), P_csr.indices, P_csr.data)
    nc = P_csr.shape[1]
    n = A_csr.shape[0]
    if block_rows is None:
        block_rows = GALERKIN_BLOCK_ROWS if n > GALERKIN_BLOCKED_ABOVE else n
    C = None
    for lo in range(0, n, max(int(block_rows), 1)):
        hi = min(n, lo + int(block_rows))
        ab = (a[0][lo:hi + 1] - a[0][lo], a[1][a[0][lo]:a[0][hi]], a[2][a[0][lo]:a[0][hi]])
        pb = (p[0][lo:hi + 1] - p[0][lo], p[1][p[0][lo]:p[0][hi]], p[2][p[0][lo]:p[0][hi]])
        r = _transpose(pb[0], pb[1], pb[2], nc)
        ap_ = spgemm(ab, p, nc, parallel)
        c = spgemm(r, ap_, nc, parallel)
        del r, ap_
        Cb = sp.csr_matrix((c[2], c[1], c[0]), shape=(nc, nc))
        C = Cb if C is None else C + Cb
    return C


def galerkin_reference(A_csr, P_csr):
    """Slow obvious reference for `galerkin`."""
    return (P_csr.T @ A_csr @ P_csr).tocsr()


# --------------------------------------------------------------------------------------------------
# solve-phase kernels
# --------------------------------------------------------------------------------------------------
def _gs_src(indptr, indices, data, dinv, b, x, xold, nblocks, forward, zero_init):
    """One hybrid Gauss-Seidel sweep, in place on x. Inside each of `nblocks` contiguous row blocks a
    true Gauss-Seidel sweep (forward or backward); columns outside the block read xold (the iterate
    before the sweep). zero_init: x is taken as 0 on entry (xold unused, x need not be initialised)."""
    n = indptr.shape[0] - 1
    for c in nb.prange(nblocks):
        lo = n * c // nblocks
        hi = n * (c + 1) // nblocks
        if zero_init:
            for i in range(lo, hi):
                x[i] = 0.0
        for t in range(lo, hi):
            i = t if forward else lo + hi - 1 - t
            s = b[i]
            for k in range(indptr[i], indptr[i + 1]):
                j = indices[k]
                if j >= lo and j < hi:
                    s -= data[k] * x[j]
                elif not zero_init:
                    s -= data[k] * xold[j]
            x[i] += s * dinv[i]


_gs_par, _gs_ser = _both(_gs_src)


def _residual_src(indptr, indices, data, b, x, r):
    n = indptr.shape[0] - 1
    for i in nb.prange(n):
        s = b[i]
        for k in range(indptr[i], indptr[i + 1]):
            s -= data[k] * x[indices[k]]
        r[i] = s


_residual_par, _residual_ser = _both(_residual_src)


def _spmv_src(indptr, indices, data, x, y):
    n = indptr.shape[0] - 1
    for i in nb.prange(n):
        s = 0.0
        for k in range(indptr[i], indptr[i + 1]):
            s += data[k] * x[indices[k]]
        y[i] = s


_spmv_par, _spmv_ser = _both(_spmv_src)


def _spmv_add_src(indptr, indices, data, x, y):
    n = indptr.shape[0] - 1
    for i in nb.prange(n):
        s = 0.0
        for k in range(indptr[i], indptr[i + 1]):
            s += data[k] * x[indices[k]]
        y[i] += s


_spmv_add_par, _spmv_add_ser = _both(_spmv_add_src)


def _spmv_dot_src(indptr, indices, data, p, q):
    """q = A p; returns p.q"""
    n = indptr.shape[0] - 1
    acc = 0.0
    for i in nb.prange(n):
        s = 0.0
        for k in range(indptr[i], indptr[i + 1]):
            s += data[k] * p[indices[k]]
        q[i] = s
        acc += s * p[i]
    return acc


def _axpy2_src(x, r, p, q, alpha):
    """x += alpha p; r -= alpha q"""
    for i in nb.prange(x.shape[0]):
        x[i] += alpha * p[i]
        r[i] -= alpha * q[i]


def _dot_max_src(r, z, w, weighted):
    """returns (r.z, max|z|) or, weighted, (r.z, max|w z|)"""
    acc = 0.0
    m = 0.0
    for i in nb.prange(r.shape[0]):
        acc += r[i] * z[i]
        if weighted:
            m = max(m, abs(w[i] * z[i]))
        else:
            m = max(m, abs(z[i]))
    return acc, m


def _xpby_src(z, beta, p):
    """p = z + beta p"""
    for i in nb.prange(z.shape[0]):
        p[i] = z[i] + beta * p[i]


_spmv_dot_par, _spmv_dot_ser = _both(_spmv_dot_src)
_axpy2_par, _axpy2_ser = _both(_axpy2_src)
_dot_max_par, _dot_max_ser = _both(_dot_max_src)
_xpby_par, _xpby_ser = _both(_xpby_src)


# --------------------------------------------------------------------------------------------------
# hierarchy
# --------------------------------------------------------------------------------------------------
class _Level:
    __slots__ = ("n", "A", "ip", "ij", "ix", "dinv", "P", "R", "par", "blocks", "x", "b", "r")


def csr_arrays(M):
    """(indptr int64, indices int32, data float64) of the CSR matrix M: the dtypes every kernel
    here is compiled for (no copy where M has them already)."""
    return np.asarray(M.indptr, np.int64), np.asarray(M.indices, np.int32), np.asarray(M.data, np.float64)


@nb.njit(cache=True)
def fit_candidate(agg, nagg, w):
    """Tentative prolongator values p0 = w / ||w_aggregate|| and the coarse candidate ||w_agg||."""
    wc = np.zeros(nagg)
    for i in range(agg.shape[0]):
        if agg[i] >= 0:
            wc[agg[i]] += w[i] * w[i]
    wc = np.sqrt(wc)
    p0 = np.zeros(agg.shape[0])
    for i in range(agg.shape[0]):
        if agg[i] >= 0:
            p0[i] = w[i] / wc[agg[i]]
    return p0, wc


def _offdiag_ratio_src(indptr, indices, data, diag, w):
    """sum_j |a_ij| w_j / (a_ii w_i): ~1 for a node that is not grounded (A w ~ 0 there)."""
    n = indptr.shape[0] - 1
    out = np.empty(n)
    for i in nb.prange(n):
        acc = 0.0
        for k in range(indptr[i], indptr[i + 1]):
            if indices[k] != i:
                acc += abs(data[k]) * w[indices[k]]
        out[i] = acc / (diag[i] * w[i])
    return out


_offdiag_ratio_par, _offdiag_ratio_ser = _both(_offdiag_ratio_src)


def build_prolongation(A, theta, omega, w=None, parallel=True, keep_isolated=False):
    """Aggregation + candidate-fitted tentative prolongator + filtered Jacobi smoothing.
    w: near-null candidate (default ones). Returns (P csr, agg, coarse candidate)."""
    ip, ij, ix = csr_arrays(A)
    if w is None:
        w = np.ones(A.shape[0])
    d = (_diag_par if parallel else _diag_ser)(ip, ij, ix)
    strong, dfil = (strength_parallel if parallel else strength_serial)(ip, ij, ix, d, theta, w)
    if keep_isolated:
        keep = (_offdiag_ratio_par if parallel else _offdiag_ratio_ser)(ip, ij, ix, d, w) > 0.5
    else:
        keep = np.zeros(A.shape[0], np.bool_)
    agg, nagg = _aggregate(ip, ij, ix, strong, keep)
    p0, wc = fit_candidate(agg, nagg, w)
    # two passes into the exact arrays: a scratch of A's size would be 1.5 GB at 1e7 spheres
    rowlen = np.empty(A.shape[0], np.int64)
    (_smooth_p_count_par if parallel else _smooth_p_count_ser)(ip, ij, strong, agg, rowlen)
    pp = np.zeros(A.shape[0] + 1, np.int64)
    np.cumsum(rowlen, out=pp[1:])
    del rowlen
    pj = np.empty(pp[-1], np.int32)
    px = np.empty(pp[-1])
    (_smooth_p_par if parallel else _smooth_p_ser)(ip, ij, ix, strong, dfil, agg, omega, p0, pp, pj,
                                                   px)
    return sp.csr_matrix((px, pj, pp), shape=(A.shape[0], nagg)), agg, wc


class AMGPreconditioner:
    """Aggregation AMG V-cycle for a symmetric M-matrix. Built on the matrix as given (the caller has
    already scaled it to unit diagonal, but do not rely on exactly 1.0).

    Smoothed aggregation (see the module docstring). Tuning keywords:
    near_null: "auto" (default: constant, plus the lowest mode of every weakly hung strong component
    of up to max_component=20000 nodes, see auto_near_null), None (constant), or a positive vector;
    for A = S A0 S with S = diag(A0)^-1/2 the exact candidate is 1/S = sqrt(diag(A0)) (free if the
    caller has it). omega (prolongation smoothing weight on D_f^-1 A_f, default 2/3 = (4/3)/2, 2
    bounding its spectral radius; 0.75-0.8 saves an iteration on uniform beds but doubles the
    iterations on two-material beds), sweeps / coarse_sweeps (hybrid Gauss-Seidel sweeps on the finest /
    coarser levels, default 1 / 1; forward before, backward after), blocks (row blocks of the hybrid
    Gauss-Seidel on levels of >= 20000 rows, default 8), max_levels (default 25), keep_isolated
    (give isolated but not grounded nodes their own aggregate; default False, measured no effect).
    Attributes: n_levels, operator_complexity, setup_seconds, n_clusters (components given their own
    candidate), n_isolated (nodes left out of the aggregates, per coarsened level).
    """

    def __init__(self, A, *, strength_theta: float = 0.05, max_coarse: int = 400, **tuning):
        t0 = time.perf_counter()
        omega = float(tuning.pop("omega", 2.0 / 3.0))
        self.sweeps = int(tuning.pop("sweeps", 1))
        self.coarse_sweeps = int(tuning.pop("coarse_sweeps", 1))
        self.keep_isolated = bool(tuning.pop("keep_isolated", False))
        self.n_isolated = []
        blocks = int(tuning.pop("blocks", 8))
        max_levels = int(tuning.pop("max_levels", 25))
        w = tuning.pop("near_null", "auto")
        max_component = int(tuning.pop("max_component", 20000))
        if tuning:
            raise TypeError(f"unknown tuning keywords {sorted(tuning)}")
        A = sp.csr_matrix(A)
        if A.shape[0] != A.shape[1]:
            raise ValueError("A must be square")
        self.n_clusters = 0
        if isinstance(w, str) and w == "auto":
            w, self.n_clusters = auto_near_null(A, strength_theta, max_component)
        elif w is None:
            w = np.ones(A.shape[0])
        else:
            w = np.asarray(w, np.float64)
            if w.shape != (A.shape[0],) or not np.all(w > 0):
                raise ValueError("near_null must be a positive vector of length n")
        self.levels = []
        nnz_total = 0
        while True:
            L = _Level()
            L.n = A.shape[0]
            L.A = A
            L.ip, L.ij, L.ix = csr_arrays(A)
            L.par = L.n >= _PAR_MIN_ROWS
            L.blocks = blocks if L.par else 1
            d = (_diag_par if L.par else _diag_ser)(L.ip, L.ij, L.ix)
            if np.any(d <= 0.0):
                raise ValueError("AMGPreconditioner needs a positive diagonal")
            L.dinv = 1.0 / d
            L.x = np.zeros(L.n)
            L.b = np.zeros(L.n)
            L.r = np.zeros(L.n)
            nnz_total += A.nnz
            self.levels.append(L)
            if L.n <= max_coarse or len(self.levels) >= max_levels:
                break
            P, agg, w = build_prolongation(A, strength_theta, omega, w, L.par, self.keep_isolated)
            self.n_isolated.append(int((agg < 0).sum()))
            if P.shape[1] == 0 or P.shape[1] >= L.n * 0.95:  # no coarsening progress
                break
            Ac = galerkin(A, P, L.par)
            L.P = csr_arrays(P)
            L.R = _transpose(L.P[0], L.P[1], L.P[2], P.shape[1])
            A = Ac
        # coarsest: dense Cholesky of the diagonally scaled matrix
        C = self.levels[-1]
        Ad = C.A.toarray()
        s = 1.0 / np.sqrt(np.diag(Ad))
        self._cs = s
        self._chol = scipy.linalg.cho_factor(Ad * s[:, None] * s[None, :], lower=True)
        self.n_levels = len(self.levels)
        self.operator_complexity = nnz_total / self.levels[0].A.nnz
        self.setup_seconds = time.perf_counter() - t0

    # V-cycle -------------------------------------------------------------------------------------
    def _cycle(self, lev, b, x):
        """x <- V-cycle approximation of A_lev^-1 b (x overwritten, x initial value ignored)."""
        L = self.levels[lev]
        if lev == len(self.levels) - 1:
            x[:] = self._cs * scipy.linalg.cho_solve(self._chol, self._cs * b)
            return
        gs = _gs_par if L.par else _gs_ser
        res = _residual_par if L.par else _residual_ser
        spmv = _spmv_par if L.par else _spmv_ser
        spmv_add = _spmv_add_par if L.par else _spmv_add_ser
        xold = L.r  # scratch
        nsw = self.sweeps if lev == 0 else self.coarse_sweeps
        for s in range(nsw):  # pre: forward sweeps
            if s > 0:
                xold[:] = x
            gs(L.ip, L.ij, L.ix, L.dinv, b, x, xold, L.blocks, True, s == 0)
        res(L.ip, L.ij, L.ix, b, x, L.r)
        C = self.levels[lev + 1]
        spmv(L.R[0], L.R[1], L.R[2], L.r, C.b)
        self._cycle(lev + 1, C.b, C.x)
        spmv_add(L.P[0], L.P[1], L.P[2], C.x, x)
        for s in range(nsw):  # post: backward sweeps (adjoint of the pre-smoother)
            xold[:] = x
            gs(L.ip, L.ij, L.ix, L.dinv, b, x, xold, L.blocks, False, False)

    def apply(self, r, out):
        r = np.ascontiguousarray(r, dtype=np.float64)
        self._cycle(0, r, out)
        return out

    def __call__(self, r: np.ndarray) -> np.ndarray:
        return self.apply(r, np.empty(self.levels[0].n))


# --------------------------------------------------------------------------------------------------
# preconditioned CG
# --------------------------------------------------------------------------------------------------
def pcg(A, b, x0, precond, *, atol_z: float, maxiter: int, z_weights=None):
    """Preconditioned CG. Stops when max_i |z_i| <= atol_z, where z = M^-1 r is the preconditioned
    residual (with a good AMG it estimates the error of x, in the units of x), or after maxiter.
    Optional z_weights (n,): test max_i |z_weights_i z_i| instead; for the scaled system
    As y = bs, x = s y, passing s makes the test in the units of x (volts), which matters at high
    contrast where s varies by orders of magnitude.
    precond is any callable r -> z (AMGPreconditioner, or a Jacobi lambda), or None for plain CG.
    Returns x and info = {"iterations", "converged", "z_inf", "residual_norm" (||b - A x||_2 of the
    returned x, recomputed), "history": z_inf after 0, 1, ... iterations}.
    b = 0 returns the exact solution 0 at once. maxiter reached: converged False, last x (the CG
    iterate of least A-norm error) returned."""
    A = sp.csr_matrix(A)
    ip, ij, ix = csr_arrays(A)
    b = np.ascontiguousarray(b, dtype=np.float64)
    n = b.shape[0]
    if not np.any(b):
        return np.zeros(n), {"iterations": 0, "converged": True, "z_inf": 0.0, "residual_norm": 0.0,
                             "history": [0.0]}
    x = np.zeros(n) if x0 is None else np.array(x0, dtype=np.float64)
    r = np.empty(n)
    par = n >= _PAR_MIN_ROWS
    _residual = _residual_par if par else _residual_ser
    _spmv_dot = _spmv_dot_par if par else _spmv_dot_ser
    _axpy2 = _axpy2_par if par else _axpy2_ser
    _dot_max = _dot_max_par if par else _dot_max_ser
    _xpby = _xpby_par if par else _xpby_ser
    _residual(ip, ij, ix, b, x, r)
    amg = precond if isinstance(precond, AMGPreconditioner) else None
    zbuf = np.empty(n)

    def M(v):
        if precond is None:
            return v
        if amg is not None:
            return amg.apply(v, zbuf)
        return np.ascontiguousarray(precond(v), dtype=np.float64)

    weighted = z_weights is not None
    zw = np.ascontiguousarray(z_weights, dtype=np.float64) if weighted else np.empty(0)
    if weighted and zw.shape != (n,):
        raise ValueError("z_weights must have the length of b")
    z = M(r)
    rz, zinf = _dot_max(r, z, zw, weighted)
    hist = [float(zinf)]
    it = 0
    converged = zinf <= atol_z
    if not converged:
        p = z.copy()
        q = np.empty(n)
        while it < maxiter:
            pq = _spmv_dot(ip, ij, ix, p, q)
            if not pq > 0.0:
                break  # breakdown (exact solution reached or operator not SPD)
            _axpy2(x, r, p, q, rz / pq)
            it += 1
            z = M(r)
            rz_new, zinf = _dot_max(r, z, zw, weighted)
            hist.append(float(zinf))
            if zinf <= atol_z:
                converged = True
                break
            _xpby(z, rz_new / rz, p)
            rz = rz_new
    _residual(ip, ij, ix, b, x, r)
    return x, {"iterations": it, "converged": bool(converged), "z_inf": float(zinf),
               "residual_norm": float(np.linalg.norm(r)), "history": hist}
