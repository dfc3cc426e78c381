"""Verlet list with a skin on top of neighbors.py's cell binning, periodic images, history carried.

The list holds every pair (i < j) whose surfaces are closer than `skin` [m] at the build; it stays
valid until some sphere has moved more than skin/2 (two spheres approaching each other close at most
the skin). Periodic axes are handled by ghost copies (LAMMPS's way): spheres within the cutoff of a
periodic boundary are copied, shifted by the period, the binning runs on owners plus ghosts, and a pair
of an owner i with a ghost of j becomes the entry (i, j, image) with j displaced by shifts[image] [m].
A pair seen twice through images (i with a ghost of j and j with a ghost of i) is kept once (i < j).

Per-entry contact history (tangential displacement, rolling torque) is matched to the new list by the
particle tags (the scene's particle indices, which the spatial sort permutes), its sign flipped when the
order of the two tags changed.
"""

from __future__ import annotations

import itertools

import numba as nb
import numpy as np

from granucond_fmu.geometry.neighbors import cell_keys, sphere_pairs


def spatial_order(x, cell):
    """Permutation sorting spheres by cell (size `cell` [m], z-major) for cache locality."""
    lo = x.min(axis=0)
    nc = np.floor((x.max(axis=0) - lo) / cell).astype(np.int64) + 1
    return np.argsort(cell_keys(x, lo, float(cell), nc), kind="stable")


def make_shifts(period):
    """The 27 image shifts (27, 3) [m] for periods (3,) [m] (0 on non-periodic axes); index 13 = 0."""
    s = np.array(list(itertools.product((-1, 0, 1), repeat=3)), float)
    return np.ascontiguousarray(s * np.asarray(period, float)[None, :])


def ghosts(x, lo, hi, periodic, cutoff):
    """Ghost sources and images: spheres within `cutoff` [m] of a periodic face, copied to the other
    side (and corner images for two or three periodic axes). Returns (src (g,), img (g,)) with img an
    index into make_shifts."""
    n = len(x)
    near_lo = np.zeros((n, 3), bool)
    near_hi = np.zeros((n, 3), bool)
    for a in range(3):
        if periodic[a]:
            near_lo[:, a] = x[:, a] < lo[a] + cutoff
            near_hi[:, a] = x[:, a] > hi[a] - cutoff
    src, img = [], []
    for code, (sx, sy, sz) in enumerate(itertools.product((-1, 0, 1), repeat=3)):
        if code == 13:
            continue
        ok = np.ones(n, bool)
        for a, s in enumerate((sx, sy, sz)):
            if s == 0:
                continue
            if not periodic[a]:
                ok[:] = False
                break
            # a shift of +1 period serves the spheres near the low face (they reappear above hi)
            ok &= near_lo[:, a] if s > 0 else near_hi[:, a]
        idx = np.flatnonzero(ok)
        src.append(idx)
        img.append(np.full(len(idx), code, np.int64))
    if not src:
        return np.empty(0, np.int64), np.empty(0, np.int64)
    return np.concatenate(src), np.concatenate(img)


def build_pairs(x, r, skin, lo=None, hi=None, periodic=(False, False, False)):
    """The half Verlet list: (i, j, image) int32 arrays, pairs with |x_i - x_j - shift| < r_i + r_j +
    skin, sorted by i; plus the shift table (27, 3) [m]."""
    periodic = np.asarray(periodic, bool)
    n = len(x)
    shifts = make_shifts(np.where(periodic, np.asarray(hi, float) - np.asarray(lo, float), 0.0)
                         if periodic.any() else np.zeros(3))
    if periodic.any():
        cutoff = 2.0 * float(r.max()) + skin
        src, img = ghosts(x, lo, hi, periodic, cutoff)
        xe = np.concatenate([x, x[src] + shifts[img]])
        re = np.concatenate([r, r[src]])
    else:
        src = img = np.empty(0, np.int64)
        xe, re = x, r
    i, j, _ = sphere_pairs(xe, re, skin)
    own = j < n
    gj = np.flatnonzero(~own)
    keep = own.copy()
    owner = src[j[gj] - n]
    # i < owner(j): drops ghost-ghost pairs (i >= n never happens: i < j and ghosts come last only
    # when both are ghosts, then i >= n), self-images and the mirror of a pair seen through images
    keep[gj] = (i[gj] < owner)
    jj = j.copy()
    jj[gj] = owner
    im = np.full(len(i), 13, np.int64)
    # the entry displaces j by the shift of the ghost: x_ghost = x_owner + shifts[img]
    im[gj] = img[j[gj] - n]
    sel = keep & (i < n)
    order = np.argsort(i[sel], kind="stable")
    return (np.ascontiguousarray(i[sel][order], np.int32), np.ascontiguousarray(jj[sel][order], np.int32),
            np.ascontiguousarray(im[sel][order], np.int32), shifts)


def carry_history(old_keys, old_hist, new_keys, new_sign):
    """History rows for the new entries: those of the old entries with the same key (tag pair), times
    new_sign (-1 where the tag order of the pair is reversed against the stored orientation); 0 for new
    contacts. old_keys must be sorted; old_hist (k, c) already in the stored (tag-ordered) orientation.
    """
    c = old_hist.shape[1]
    out = np.zeros((len(new_keys), c))
    if len(old_keys) == 0 or len(new_keys) == 0:
        return out
    pos = np.searchsorted(old_keys, new_keys)
    pos = np.minimum(pos, len(old_keys) - 1)
    hit = old_keys[pos] == new_keys
    out[hit] = old_hist[pos[hit]] * new_sign[hit, None]
    return out


def pair_keys(tag, i, j, ntag):
    """Keys (int64) of pairs by tags (lower tag first) and the sign (+1 if tag[i] < tag[j])."""
    ti = tag[i].astype(np.int64)
    tj = tag[j].astype(np.int64)
    lo = np.minimum(ti, tj)
    hi = np.maximum(ti, tj)
    return lo * ntag + hi, np.where(ti < tj, 1.0, -1.0)


@nb.njit(cache=True, parallel=True)
def moved_beyond(x, xref, limit):
    """Number of spheres displaced by more than `limit` [m] since xref."""
    c = 0
    lim2 = limit * limit
    for p in nb.prange(x.shape[0]):
        d0 = x[p, 0] - xref[p, 0]
        d1 = x[p, 1] - xref[p, 1]
        d2 = x[p, 2] - xref[p, 2]
        if d0 * d0 + d1 * d1 + d2 * d2 > lim2:
            c += 1
    return c

