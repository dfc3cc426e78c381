"""Periodic boxes: the 27 image shifts of a box, ghost copies of the spheres near its periodic faces,
and the sphere pairs of a packing in a periodic box (LAMMPS's way, shared by the DEM's Verlet list and
the static contact search).

Spheres within the cutoff of a periodic face are copied, shifted by the period; the cell binning of
`neighbors.sphere_pairs` runs on owners plus ghosts, and a pair of an owner i with a ghost of j becomes
the entry (i, j, image) with j displaced by shifts[image] [m]. A pair seen twice through images (i with
a ghost of j and j with a ghost of i) is kept once (i < j). Each pair is found once as long as every
periodic side is at least twice the cutoff (`check_box`).
"""

from __future__ import annotations

import itertools

import numpy as np

from granucond_fmu.errors import SceneError
from granucond_fmu.geometry.neighbors import sphere_pairs


def wrap_into_box(x, lo, hi, periodic):
    """(x (N, 3) [m] moved by whole periods into [lo, hi) along the periodic axes, the number of
    spheres moved). The same periodic packing; the electrode meshes, which meet no periodic images,
    then see every sphere where its wall contacts are. A sphere inside is unchanged (bit for bit)."""
    x = np.asarray(x, float)
    per = np.asarray(periodic, bool)
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    k = np.zeros_like(x)
    k[:, per] = np.floor((x[:, per] - lo[per]) / (hi - lo)[per])
    moved = k.any(axis=1)
    if not moved.any():
        return x, 0
    return x - k * (hi - lo), int(np.count_nonzero(moved))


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


def check_box(lo, hi, periodic, reach, key="box_hi"):
    """SceneError unless hi > lo and every periodic side is at least twice `reach` [m] (the
    largest centre distance of a pair, 2 r_max plus any skin): then no pair meets two images of
    one sphere and `build_pairs` finds each pair once."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    per = np.asarray(periodic, bool)
    side = hi - lo
    bad = np.flatnonzero(per & ~(side >= 2.0 * reach))
    if len(bad):
        a = int(bad[0])
        raise SceneError(f"a periodic box side must be at least twice the interaction range "
                         f"2 x {reach:.6g} m (two sphere diameters): axis {'xyz'[a]} has "
                         f"box_hi - box_lo = {side[a]:.6g} m", key=key, value=hi.tolist())


def periodic_pairs(x, r, lo, hi, periodic):
    """Overlapping sphere pairs of a packing in a box with periodic axes: (i, j, d, shift), i < j,
    sorted by i, with d the centre distance [m] to the nearest image of j and shift (k, 3) [m] the
    image shift in the packing's own coordinates: j's image touching i sits at x_j + shift (a
    lattice vector of the box, integer multiples of its sides, exact; spheres outside the box are
    wrapped into it for the search and the shift says where their image is)."""
    x = np.asarray(x, float)
    r = np.asarray(r, float)
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    per = np.asarray(periodic, bool)
    side = np.where(per, hi - lo, 0.0)
    check_box(lo, hi, per, 2.0 * float(r.max()) if len(r) else 0.0)
    # the wrap of each sphere in whole periods, so that the shifts refer to the unwrapped x
    wrap = np.zeros(x.shape)
    wrap[:, per] = np.floor((x[:, per] - lo[per]) / side[per])
    xw = x - wrap * side
    i, j, im, _ = build_pairs(xw, r, 0.0, lo, hi, per)
    i, j = i.astype(np.int64), j.astype(np.int64)
    cells = np.array(list(itertools.product((-1, 0, 1), repeat=3)), float)
    # x_j + shift - x_i = xw_j + cells[im] side - xw_i
    shift = (cells[im] + wrap[i] - wrap[j]) * side
    b = x[j] + shift - x[i]
    d = np.sqrt((b * b).sum(axis=1))
    touch = d < r[i] + r[j]
    # the search's own pairs are overlapping up to the rounding of its distances: keep the exact set
    return i[touch], j[touch], d[touch], shift[touch]
