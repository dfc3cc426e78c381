"""Neighbour search of spheres by cell binning: the pairs whose surfaces are closer than a cutoff.

The same kernels serve the static contact search of a packing and, with a skin, the Verlet list of the
DEM. Each pair (i < j) is reported once. Cost O(N) for a packing of bounded size ratio.
"""

from __future__ import annotations

import numba as nb
import numpy as np

from granucond_fmu.geometry.builds import by_size, two_builds


@nb.njit(cache=True)
def cell_keys(x, lo, cs, nc):
    """Linear cell index (int64) of each centre x (N, 3) [m] on a grid of cubic cells of edge cs [m]
    from corner lo, nc (3,) cells per axis; centres beyond the last cell count in it."""
    n = x.shape[0]
    keys = np.empty(n, np.int64)
    for p in range(n):
        cx = min(int((x[p, 0] - lo[0]) / cs), nc[0] - 1)
        cy = min(int((x[p, 1] - lo[1]) / cs), nc[1] - 1)
        cz = min(int((x[p, 2] - lo[2]) / cs), nc[2] - 1)
        keys[p] = (cz * nc[1] + cy) * nc[0] + cx
    return keys


@nb.njit(cache=True)
def _bounds(x, r):
    """Corner lo, hi (3,) [m] of the centres' bounding box and the largest radius, in one pass
    (numpy's axis-0 reductions of an (N, 3) array took 0.045 s at 1e6)."""
    lo = x[0].copy()
    hi = x[0].copy()
    rmax = r[0]
    for p in range(1, x.shape[0]):
        for k in range(3):
            lo[k] = min(lo[k], x[p, k])
            hi[k] = max(hi[k], x[p, k])
        rmax = max(rmax, r[p])
    return lo, hi, rmax


@nb.njit(cache=True)
def cell_order(keys, ncells):
    """(order, start): the spheres sorted by cell key by a counting sort (stable: within a cell in
    index order, the order of np.argsort(keys, kind="stable")) and each cell's first slot in it,
    start (ncells + 1,). O(N), where the comparison sort cost 0.08 s at 1e6 spheres."""
    start = np.zeros(ncells + 1, np.int64)
    for k in keys:
        start[k + 1] += 1
    for c in range(ncells):
        start[c + 1] += start[c]
    pos = start[:-1].copy()
    order = np.empty(keys.shape[0], np.int64)
    for p in range(keys.shape[0]):
        k = keys[p]
        order[pos[k]] = p
        pos[k] += 1
    return order, start


def _pair_pass(x, r, xs, rs, cutoff, order, keys, start, nc, counts, offsets, out_i, out_j, out_d,
               fill):
    """Count (fill=False) or write (fill=True) the pairs i<j with |xi-xj| < ri+rj+cutoff. xs, rs:
    x and r in cell order (x[order]), so that a cell's candidates are read from consecutive
    memory (the same numbers: the pairs come out identical)."""
    n = x.shape[0]
    for p in nb.prange(n):
        k = keys[p]
        cx = k % nc[0]
        cy = (k // nc[0]) % nc[1]
        cz = k // (nc[0] * nc[1])
        c = 0
        w = offsets[p] if fill else 0
        for dz in range(-1, 2):
            z = cz + dz
            if z < 0 or z >= nc[2]:
                continue
            for dy in range(-1, 2):
                y = cy + dy
                if y < 0 or y >= nc[1]:
                    continue
                for dx in range(-1, 2):
                    xx = cx + dx
                    if xx < 0 or xx >= nc[0]:
                        continue
                    cell = (z * nc[1] + y) * nc[0] + xx
                    for s in range(start[cell], start[cell + 1]):
                        q = order[s]
                        if q <= p:
                            continue
                        d0 = xs[s, 0] - x[p, 0]
                        d1 = xs[s, 1] - x[p, 1]
                        d2 = xs[s, 2] - x[p, 2]
                        lim = r[p] + rs[s] + cutoff
                        dd = d0 * d0 + d1 * d1 + d2 * d2
                        if dd < lim * lim:
                            if fill:
                                out_i[w] = p
                                out_j[w] = q
                                out_d[w] = np.sqrt(dd)
                                w += 1
                            else:
                                c += 1
        if not fill:
            counts[p] = c


# parallel and serial builds (builds.py): a small packing compiles and runs only the serial one
_pair_pass, _pair_pass_serial = two_builds(_pair_pass)


def sphere_pairs(x: np.ndarray, radius: np.ndarray, cutoff: float = 0.0):
    """Pairs (i, j, d) of spheres with centre distance d < r_i + r_j + cutoff, i < j.

    x: (N, 3) centres [m]; radius: (N,) [m]; cutoff: extra gap [m] (0 = overlapping spheres only,
    a skin for a Verlet list). Returns int64 arrays i, j and float64 d [m], sorted by i.
    """
    x = np.ascontiguousarray(x, dtype=np.float64)
    radius = np.ascontiguousarray(radius, dtype=np.float64)
    n = x.shape[0]
    if n < 2:
        return np.empty(0, np.int64), np.empty(0, np.int64), np.empty(0)
    lo, hi, rmax = _bounds(x, radius)
    extent = hi - lo
    cs = 2.0 * rmax + float(cutoff)
    # a sparse cloud would make a dense grid of empty cells: grow the cell until cells <= 4 N
    while np.prod(np.floor(extent / cs) + 1.0) > 4.0 * n + 64:
        cs *= 1.26
    nc = (np.floor(extent / cs).astype(np.int64) + 1)
    keys = cell_keys(x, lo, cs, nc)
    order, start = cell_order(keys, int(np.prod(nc)))
    counts = np.zeros(n, np.int64)
    empty_i = np.empty(0, np.int64)
    empty_d = np.empty(0)
    pair_pass = by_size(n, _pair_pass, _pair_pass_serial)
    xs, rs = x[order], radius[order]
    pair_pass(x, radius, xs, rs, cutoff, order, keys, start, nc, counts, counts, empty_i, empty_i,
              empty_d, False)
    offsets = np.zeros(n, np.int64)
    np.cumsum(counts[:-1], out=offsets[1:])
    total = int(counts.sum())
    out_i = np.empty(total, np.int64)
    out_j = np.empty(total, np.int64)
    out_d = np.empty(total)
    pair_pass(x, radius, xs, rs, cutoff, order, keys, start, nc, counts, offsets, out_i, out_j,
              out_d, True)
    return out_i, out_j, out_d


def sphere_pairs_reference(x, radius, cutoff=0.0):
    """Slow O(N^2) reference of `sphere_pairs`, for tests."""
    x = np.asarray(x, float)
    n = len(x)
    ii, jj, dd = [], [], []
    for i in range(n):
        for j in range(i + 1, n):
            d = float(np.linalg.norm(x[j] - x[i]))
            if d < radius[i] + radius[j] + cutoff:
                ii.append(i), jj.append(j), dd.append(d)
    return np.array(ii, np.int64), np.array(jj, np.int64), np.array(dd)
