"""Assembly of the weighted graph Laplacian of the grounded unknowns, as a canonical CSR matrix.

Kirchhoff's current law at unknown node u: sum_v G_uv (x_u - x_v) + sum_D G_uD (x_u - V_D) = I_u.
Edges to Dirichlet (voltage electrode) nodes only add to the diagonal and to the right-hand side.
A numba kernel writes rows directly (count, fill, sort and merge duplicates): scipy's COO route costs
several times more at a million nodes.
"""

from __future__ import annotations

import numba as nb
import numpy as np
import scipy.sparse as sp

from granucond_fmu.geometry.builds import by_size, two_builds


@nb.njit(cache=True)
def _count(deg, eu, ev):
    """deg[u] += 1 for each end u >= 0 of the edges (eu, ev) that joins two unknowns."""
    for e in range(eu.shape[0]):
        u, v = eu[e], ev[e]
        if u >= 0 and v >= 0:
            deg[u] += 1
            deg[v] += 1


def _fill_diagonal(n, diag_extra, indptr, indices, data, w):
    """Each row's diagonal first (diag_extra) and the write position w of each row after it; in
    parallel: these writes are the first touch of the matrix's fresh pages."""
    for u in nb.prange(n):
        indices[indptr[u]] = u
        data[indptr[u]] = diag_extra[u]
        w[u] = indptr[u] + 1


_fill_diagonal, _fill_diagonal_serial = two_builds(_fill_diagonal)


@nb.njit(cache=True)
def _fill(eu, ev, g, indptr, indices, data, w):
    """Write the edges (eu, ev, g) into the rows: g on both diagonals, -g off the diagonal."""
    for e in range(eu.shape[0]):
        u, v, ge = eu[e], ev[e], g[e]
        if u >= 0:
            data[indptr[u]] += ge
        if v >= 0:
            data[indptr[v]] += ge
        if u >= 0 and v >= 0:
            indices[w[u]] = v
            data[w[u]] = -ge
            w[u] += 1
            indices[w[v]] = u
            data[w[v]] = -ge
            w[v] += 1


def _sort_merge(n, indptr, indices, data, counts):
    for u in nb.prange(n):
        a, b = indptr[u], indptr[u + 1]
        # insertion sort: rows hold ~13 entries
        for k in range(a + 1, b):
            ck, dk = indices[k], data[k]
            m = k - 1
            while m >= a and indices[m] > ck:
                indices[m + 1] = indices[m]
                data[m + 1] = data[m]
                m -= 1
            indices[m + 1] = ck
            data[m + 1] = dk
        w = a
        for k in range(a + 1, b):
            if indices[k] == indices[w]:
                data[w] += data[k]
            else:
                w += 1
                indices[w] = indices[k]
                data[w] = data[k]
        counts[u] = w - a + 1 if b > a else 0


# parallel and serial builds (geometry/builds.py): a small network compiles only the serial one
_sort_merge, _sort_merge_serial = two_builds(_sort_merge)


@nb.njit(cache=True)
def _compact(n, indptr, indices, data, counts):
    newptr = np.zeros(n + 1, np.int64)
    for u in range(n):
        newptr[u + 1] = newptr[u] + counts[u]
    ni = np.empty(newptr[n], np.int32)
    nd = np.empty(newptr[n])
    for u in range(n):
        a = indptr[u]
        for k in range(counts[u]):
            ni[newptr[u] + k] = indices[a + k]
            nd[newptr[u] + k] = data[a + k]
    return newptr, ni, nd


def _index(a):
    """a as a contiguous int32 or int64 array (copied only when it is neither or not contiguous)."""
    a = np.asarray(a)
    return np.ascontiguousarray(a) if a.dtype in (np.int32, np.int64) else a.astype(np.int64)


def laplacian(n: int, eu, ev, g, diag_extra=None, more=()) -> sp.csr_matrix:
    """CSR matrix (n x n) [S] of sum_e g_e (e_u - e_v)(e_u - e_v)^T plus diag(diag_extra).

    eu, ev: (k,) unknown indices of the edge ends (int64 or int32), -1 for an end that is not an
    unknown (a Dirichlet node: the edge then adds g to the diagonal of the other end only);
    g: (k,) [S]. more: further edge groups (eu, ev, g) of the same matrix (the wall contacts beside
    the pairs), assembled without concatenating them (at 1e7 spheres a copy of the pair arrays
    costs 1.4 GB)."""
    groups = [(eu, ev, g), *more]
    groups = [(_index(a), _index(b), np.ascontiguousarray(c, np.float64)) for a, b, c in groups]
    extra = np.zeros(n) if diag_extra is None else np.ascontiguousarray(diag_extra, np.float64)
    deg = np.ones(n, np.int64)  # the diagonal
    for a, b, _ in groups:
        _count(deg, a, b)
    indptr = np.zeros(n + 1, np.int64)
    np.cumsum(deg, out=indptr[1:])
    if indptr[-1] >= 2**31 - 1:
        raise ValueError(f"the network has {indptr[-1]} matrix entries: more than 32-bit CSR "
                         "indices hold")
    indices = np.empty(indptr[-1], np.int32)  # nnz < 2^31, checked above
    data = np.empty(indptr[-1])
    w = np.empty(n, np.int64)
    by_size(n, _fill_diagonal, _fill_diagonal_serial)(n, extra, indptr, indices, data, w)
    for a, b, c in groups:
        _fill(a, b, c, indptr, indices, data, w)
    del w
    counts = np.zeros(n, np.int64)
    by_size(n, _sort_merge, _sort_merge_serial)(n, indptr, indices, data, counts)
    if np.array_equal(counts, deg):
        # no duplicate edges (the usual case): the rows are already compact
        newptr, ni, nd = indptr.astype(np.int32), indices, data
    else:
        newptr, ni, nd = _compact(n, indptr, indices, data, counts)
        newptr = newptr.astype(np.int32)
    A = sp.csr_matrix((nd, ni, newptr), shape=(n, n))
    A.has_sorted_indices = True
    A.has_canonical_format = True
    return A


def laplacian_reference(n, eu, ev, g, diag_extra=None) -> sp.csr_matrix:
    """Slow obvious reference of `laplacian` via scipy COO (duplicates summed)."""
    rows, cols, vals = [], [], []
    for u, v, ge in zip(eu, ev, g):
        if u >= 0:
            rows.append(u), cols.append(u), vals.append(ge)
        if v >= 0:
            rows.append(v), cols.append(v), vals.append(ge)
        if u >= 0 and v >= 0:
            rows += [u, v]
            cols += [v, u]
            vals += [-ge, -ge]
    A = sp.coo_matrix((vals, (rows, cols)), shape=(n, n)).tocsr()
    if diag_extra is not None:
        A = A + sp.diags(diag_extra)
    A.sum_duplicates()
    return A.tocsr()
