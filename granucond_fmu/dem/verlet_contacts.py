"""The touching sphere pairs of a moving bed from a Verlet list of candidates, for an engine whose
own neighbour lists GranuCond cannot read (LAMMPS: lammps_engine.LammpsDEM).

    vc = VerletContacts(radius, skin, box)      # box: None or (lo, hi, periodic)
    pairs = vc.contacts(x)                      # = geometry.contacts.pair_contacts(x, radius, box)

The candidates are the pairs within r_i + r_j + skin [m] at the list's build (the cell search of
geometry/neighbors, with the periodic images of geometry/periodic.build_pairs, as the built-in
DEM's list); the list is rebuilt when a sphere has moved more than skin/2 since that build (the
built-in DEM's rule: two spheres approaching each other close the gap by at most the skin, so no
pair touching now was farther than the cutoff at the build). Between builds only the distance test
over the candidates runs, with the arithmetic of the full search, so the result equals
pair_contacts of the same positions to the last bit: the same pairs, in the same order (by i, then
j), the same distances and image shifts.
"""

from __future__ import annotations

import numba as nb
import numpy as np

from granucond_fmu.errors import SceneError
from granucond_fmu.geometry.contacts import PairContacts, pair_contacts
from granucond_fmu.geometry.neighbors import sphere_pairs
from granucond_fmu.geometry.periodic import build_pairs, check_box


# serial kernels: one pass over the candidates costs less than numba's thread start-up and the
# boolean compaction of numpy's masks (measured: 7 ms + 14 ms for 371k candidates on this machine)
@nb.njit(cache=True)
def _touching_open(x, r, ci, cj, oi, oj, od):
    """Writes the touching candidates (ci, cj) without periodic axes into oi, oj, od (their centre
    distance [m]), in candidate order, and returns their number: |x_j - x_i|^2 < (r_i + r_j)^2,
    computed as neighbors._pair_pass computes it (the same rounding, the same pairs)."""
    w = 0
    for c in range(ci.shape[0]):
        i = ci[c]
        j = cj[c]
        d0 = x[j, 0] - x[i, 0]
        d1 = x[j, 1] - x[i, 1]
        d2 = x[j, 2] - x[i, 2]
        lim = r[i] + r[j] + 0.0
        dd = d0 * d0 + d1 * d1 + d2 * d2
        if dd < lim * lim:
            oi[w] = i
            oj[w] = j
            od[w] = np.sqrt(dd)
            w += 1
    return w


@nb.njit(cache=True)
def _touching_periodic(x, r, ci, cj, side, per, oi, oj, od, osh):
    """As _touching_open in a box of sides `side` [m] on the axes `per`: the nearest image of j
    (shift = -round((x_j - x_i) / side) side [m], into osh), its centre distance from i and
    whether it is < r_i + r_j, computed as periodic.periodic_pairs computes them
    (b = x_j + shift - x_i)."""
    w = 0
    sh = np.zeros(3)
    for c in range(ci.shape[0]):
        i = ci[c]
        j = cj[c]
        for a in range(3):
            k = 0.0
            if per[a]:
                k = -np.round((x[j, a] - x[i, a]) / side[a])
            sh[a] = k * side[a]
        b0 = x[j, 0] + sh[0] - x[i, 0]
        b1 = x[j, 1] + sh[1] - x[i, 1]
        b2 = x[j, 2] + sh[2] - x[i, 2]
        d = np.sqrt(b0 * b0 + b1 * b1 + b2 * b2)
        if d < r[i] + r[j]:
            oi[w] = i
            oj[w] = j
            od[w] = d
            osh[w, 0] = sh[0]
            osh[w, 1] = sh[1]
            osh[w, 2] = sh[2]
            w += 1
    return w


@nb.njit(cache=True)
def largest_move2(x, xref, side, per):
    """The largest squared displacement [m^2] of a sphere from xref, a whole number of box sides
    taken off on the periodic axes (a wrapped sphere has not moved a box side)."""
    m = 0.0
    for p in range(x.shape[0]):
        s = 0.0
        for a in range(3):
            u = x[p, a] - xref[p, a]
            if per[a]:
                u -= np.round(u / side[a]) * side[a]
            s += u * u
        if s > m:
            m = s
    return m


def largest_move_reference(x, xref, box=None) -> float:
    """Slow reference of largest_move2 (numpy): the largest displacement [m] from xref."""
    d = np.asarray(x, float) - np.asarray(xref, float)
    if box is not None and np.any(box[2]):
        side = np.where(box[2], np.asarray(box[1], float) - np.asarray(box[0], float), 1.0)
        d = d - np.where(box[2], np.round(d / side) * side, 0.0)
    return float(np.sqrt((d * d).sum(axis=1).max(initial=0.0)))


class VerletContacts:
    """Touching pairs of spheres of radii `radius` [m] from a Verlet list of skin `skin` [m]
    (module docstring); box: None or (lo (3,) [m], hi (3,) [m], periodic (3,) bool)."""

    def __init__(self, radius, skin: float, box=None):
        self.r = np.ascontiguousarray(radius, float)
        self.skin = float(skin)
        if not self.skin > 0:
            raise SceneError(f"skin must be > 0 [m], got {skin!r}", key="skin", value=skin)
        self.box = box
        self.per = np.zeros(3, np.bool_)
        self.side = np.zeros(3)
        self.fallback = False  # a periodic box too small for the skin: the full search each time
        if box is not None and np.any(box[2]):
            self.per = np.asarray(box[2], np.bool_).copy()
            self.lo, self.hi = np.asarray(box[0], float), np.asarray(box[1], float)
            self.side = np.where(self.per, self.hi - self.lo, 0.0)
            try:
                check_box(self.lo, self.hi, self.per, 2.0 * float(self.r.max()) + self.skin)
            except SceneError:
                self.fallback = True
        self.builds = 0  # candidate lists built so far
        self.ci = self.cj = None
        self.xref = None

    def due(self, x) -> bool:
        """True when the list must be rebuilt for positions x [m]: none yet, or a sphere has
        moved more than skin/2 since its build."""
        if self.xref is None:
            return True
        return largest_move2(x, self.xref, self.side, self.per) > (0.5 * self.skin) ** 2

    def build(self, x) -> None:
        """The candidate list of positions x (N, 3) [m]: pairs (i < j, by i then j) whose centre
        distance (to the nearest image) is < r_i + r_j + skin."""
        if self.per.any():
            # the search on positions wrapped into the box, as periodic.periodic_pairs does
            wrap = np.zeros(x.shape)
            wrap[:, self.per] = np.floor((x[:, self.per] - self.lo[self.per])
                                         / self.side[self.per])
            xw = x - wrap * self.side
            i, j, _, _ = build_pairs(xw, self.r, self.skin, self.lo, self.hi, self.per)
            i, j = i.astype(np.int64), j.astype(np.int64)
        else:
            i, j, _ = sphere_pairs(x, self.r, self.skin)
        key = np.unique(i * len(x) + j)  # by i then j; one entry per pair
        self.ci = np.ascontiguousarray(key // len(x))
        self.cj = np.ascontiguousarray(key % len(x))
        self.xref = x.copy()
        self.builds += 1

    def contacts(self, x) -> PairContacts:
        """The touching pairs at positions x (N, 3) [m], equal to pair_contacts(x, radius, box)
        sorted by i, then j (the list rebuilt first if due)."""
        x = np.ascontiguousarray(x, float)
        if self.fallback:
            c = pair_contacts(x, self.r, self.box)
            o = np.lexsort((c.j, c.i))
            return PairContacts(c.i[o], c.j[o], c.d[o], None if c.shift is None else c.shift[o])
        if self.due(x):
            self.build(x)
        m = len(self.ci)
        oi = np.empty(m, np.int64)
        oj = np.empty(m, np.int64)
        od = np.empty(m)
        if self.per.any():
            osh = np.empty((m, 3))
            w = _touching_periodic(x, self.r, self.ci, self.cj, self.side, self.per, oi, oj, od,
                                   osh)
            return PairContacts(oi[:w].copy(), oj[:w].copy(), od[:w].copy(), osh[:w].copy())
        w = _touching_open(x, self.r, self.ci, self.cj, oi, oj, od)
        return PairContacts(oi[:w].copy(), oj[:w].copy(), od[:w].copy())

    def memory_bytes(self) -> int:
        """Bytes held by the candidate list and its reference positions."""
        return sum(a.nbytes for a in (self.ci, self.cj, self.xref) if a is not None)
