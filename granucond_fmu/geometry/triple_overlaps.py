"""Volume moments of the region where three or more of a set of spheres overlap, weighted by
(n - 1)(n - 2) / 2 where n spheres cover a point: the term that inclusion-exclusion to pairs
leaves over. The indicator of a union of balls is

    1[n >= 1] = sum_i 1_i - sum_{i<j} 1_i 1_j + (n - 1)(n - 2) / 2

(at a point in n balls: n - n(n - 1)/2 + (n - 1)(n - 2)/2 = 1 for n >= 1; zero for n = 0), so the
union's moments are the spheres' minus the lenses' (both exact, geometry/sphere_overlaps.py) plus
this weight's, which vanishes where fewer than three spheres overlap.

The weight's moments are an iterated integral, each level with the break points of its integrand
exactly known, so that each piece integrated is smooth:
- along z, exact: in a column (x, y) each sphere covers one chord, the weight is constant between
  the sorted chord ends, and int w (1, z, z^2) dz is summed in closed form;
- along x at one y, adaptive Gauss-Legendre (10 and 2 x 10 points compared, halves split until
  they agree to tol per unit length) on the pieces between the x where the column's chords change
  order or appear: the spheres' outlines (x = c_x +- sqrt(r^2 - (y - c_y)^2)) and the points where
  the row crosses a pair's intersection circle; each piece mapped by t -> 3 t^2 - 2 t^3, which
  makes the square-root ends of a chord (a sphere's outline) smooth;
- along y, scipy's adaptive Gauss-Kronrod for vector integrands (quad_vec, error norm max,
  absolute tolerance tol) with break points at the spheres' y extents, the y extents of the
  pairs' intersection circles, the triple points (where three surfaces meet), the crossings of
  the outlines of two overlapping spheres.
Between two breaks of a row the chords present and the order of their ends do not change, so a
piece whose midpoint no three chords cover is skipped, exactly.
Only the triples of pairwise overlapping spheres and the boxes of their intersections are visited
(a point in three balls lies in the intersection of their bounding boxes), in coordinates centred
on those boxes and scaled by the largest radius, so the work depends on the arrangement and on
tol, not on the radii's ratio: a triple region a thousand times smaller than the body costs what a
large one does, and is integrated to the same absolute tolerance in units of the largest radius.

The breaks grow with the overlapping pairs and triples, and the rows' work with their product: a
clump so dense that this estimate passes ADAPTIVE_BUDGET columns (tens of spheres, hundreds of
triples) is integrated on a grid of columns instead when that is cheaper (grid_moments: exact in
z, the midpoint rule in x and y at step r_min/160 over the triple boxes; 2e-6 - 4e-6 of the
weight's volume and moments on random clumps of 30 and 60 spheres against the adaptive rule, 7e-5
on the small triple region of three spheres). Members smaller than GRID_SMALLEST of the largest
stay with the adaptive rows there: the grid takes W(n_big), n_big counting the larger members
only, and the rows take W(n) - W(n_big) inside the small members' own boxes, so a tiny member
costs what it costs alone.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

# Gauss-Legendre nodes and weights on [0, 1] of the row integration
_GL_N = 10
_GL_T, _GL_W = np.polynomial.legendre.leggauss(_GL_N)
GL_T = 0.5 * (_GL_T + 1.0)
GL_W = 0.5 * _GL_W
# the grid alternative (grid_moments), for clumps so dense that the adaptive rule's work, estimated
# as ADAPTIVE_COLUMNS_PER_BREAK columns per y break and per sphere or pair (15 rows of
# Gauss-Kronrod, 30 columns a piece), exceeds ADAPTIVE_BUDGET columns (a few seconds) and the
# grid's: column step r_min / GRID_COLUMNS_PER_RADIUS; GRID_ERROR bounds its relative error on the
# weight's moments (measured 2e-6 - 4e-6 on clumps of 30 and 60 spheres, 7e-5 on the small triple
# region of three spheres, tests/geometry/test_multisphere.py)
GRID_COLUMNS_PER_RADIUS = 160
ADAPTIVE_COLUMNS_PER_BREAK = 450
ADAPTIVE_BUDGET = 2e7
# members smaller than this fraction of the largest stay with the adaptive rows in a dense clump
GRID_SMALLEST = 0.1
GRID_ERROR = 1e-3
# a row piece is split at most this deep (2^-40 of it: far below any tolerance in use)
MAX_DEPTH = 40


@nb.njit(cache=True)
def column_weight(px, py, c, r, big, ev, sg):
    """(int w dz, int w z dz, int w z^2 dz) along the column (px, py) through the spheres c (k, 3),
    r (k,) (units of the caller), w = W(n) - W(n_big), W(n) = (n - 1)(n - 2) / 2 for n >= 3 and 0
    below, where n chords cover z, n_big of them of spheres with big = 1 (k,) (all big = 0: the
    weight W(n) itself); ev, sg (2k,) are scratch arrays."""
    m = 0
    for s in range(c.shape[0]):
        q = r[s] * r[s] - (px - c[s, 0]) ** 2 - (py - c[s, 1]) ** 2
        if q > 0.0:
            half = math.sqrt(q)
            ev[m] = c[s, 2] - half
            sg[m] = 1.0 + big[s]  # |sg| = 2: a big sphere's chord
            ev[m + 1] = c[s, 2] + half
            sg[m + 1] = -1.0 - big[s]
            m += 2
    if m < 6:
        return 0.0, 0.0, 0.0
    for i in range(1, m):  # insertion sort of the chord ends (a handful)
        e, g = ev[i], sg[i]
        j = i - 1
        while j >= 0 and ev[j] > e:
            ev[j + 1] = ev[j]
            sg[j + 1] = sg[j]
            j -= 1
        ev[j + 1] = e
        sg[j + 1] = g
    n = 0.0
    nb_ = 0.0
    L0 = 0.0
    L1 = 0.0
    L2 = 0.0
    for i in range(m - 1):
        n += 1.0 if sg[i] > 0 else -1.0
        if abs(sg[i]) == 2.0:
            nb_ += 1.0 if sg[i] > 0 else -1.0
        if n >= 3.0:
            w = 0.5 * (n - 1.0) * (n - 2.0)
            if nb_ >= 3.0:
                w -= 0.5 * (nb_ - 1.0) * (nb_ - 2.0)
            z0 = ev[i]
            z1 = ev[i + 1]
            dz = z1 - z0
            L0 += w * dz
            L1 += w * dz * (z1 + z0) / 2.0
            L2 += w * dz * (z1 * z1 + z1 * z0 + z0 * z0) / 3.0
    return L0, L1, L2


@nb.njit(cache=True)
def _piece_sum(x0, x1, t0, t1, py, c, r, big, ev, sg, out):
    """Adds the 10-point Gauss-Legendre sums over t in [t0, t1] of the row moments (int L0, x L0,
    x^2 L0, L1, x L1, L2 dx) on the piece [x0, x1] mapped by x = x0 + (x1 - x0)(3t^2 - 2t^3)."""
    for i in range(out.shape[0]):
        out[i] = 0.0
    for q in range(GL_T.shape[0]):
        t = t0 + (t1 - t0) * GL_T[q]
        x = x0 + (x1 - x0) * t * t * (3.0 - 2.0 * t)
        w = (t1 - t0) * GL_W[q] * (x1 - x0) * 6.0 * t * (1.0 - t)
        L0, L1, L2 = column_weight(x, py, c, r, big, ev, sg)
        out[0] += w * L0
        out[1] += w * x * L0
        out[2] += w * x * x * L0
        out[3] += w * L1
        out[4] += w * x * L1
        out[5] += w * L2


@nb.njit(cache=True)
def _piece(x0, x1, py, c, r, big, tol, ev, sg, acc):
    """Adds the row moments over [x0, x1] to acc (6,), adaptive: a t-interval is accepted when its
    10-point sum and the sum of its halves agree to tol * (its x length); returns the number of
    columns evaluated."""
    st0 = np.empty(MAX_DEPTH + 2)
    st1 = np.empty(MAX_DEPTH + 2)
    sd = np.empty(MAX_DEPTH + 2, np.int64)
    sw = np.empty((MAX_DEPTH + 2, 6))  # the interval's own 10-point sum, from its parent
    left = np.empty(6)
    right = np.empty(6)
    st0[0], st1[0], sd[0] = 0.0, 1.0, 0
    _piece_sum(x0, x1, 0.0, 1.0, py, c, r, big, ev, sg, sw[0])
    top = 1
    cols = GL_T.shape[0]
    while top > 0:
        top -= 1
        t0, t1, depth = st0[top], st1[top], sd[top]
        tm = 0.5 * (t0 + t1)
        _piece_sum(x0, x1, t0, tm, py, c, r, big, ev, sg, left)
        _piece_sum(x0, x1, tm, t1, py, c, r, big, ev, sg, right)
        cols += 2 * GL_T.shape[0]
        span = (x1 - x0) * (t1 * t1 * (3.0 - 2.0 * t1) - t0 * t0 * (3.0 - 2.0 * t0))
        err = 0.0
        for i in range(6):
            err = max(err, abs(left[i] + right[i] - sw[top, i]))
        if err <= tol * span or depth >= MAX_DEPTH:
            for i in range(6):
                acc[i] += left[i] + right[i]
            continue
        st0[top], st1[top], sd[top] = tm, t1, depth + 1
        sw[top] = right
        st0[top + 1], st1[top + 1], sd[top + 1] = t0, tm, depth + 1
        sw[top + 1] = left
        top += 2
    return cols


@nb.njit(cache=True)
def _row_ranges(py, boxes):
    """The x ranges (m, 2) of the triple boxes (B, 2, 3: lo, hi) that the row y = py crosses,
    merged into disjoint ranges in increasing x."""
    lo = np.empty(boxes.shape[0])
    hi = np.empty(boxes.shape[0])
    m = 0
    for q in range(boxes.shape[0]):
        if boxes[q, 0, 1] < py < boxes[q, 1, 1]:
            lo[m] = boxes[q, 0, 0]
            hi[m] = boxes[q, 1, 0]
            m += 1
    o = np.argsort(lo[:m])
    out = np.empty((m, 2))
    n = 0
    for i in o:
        if n > 0 and lo[i] <= out[n - 1, 1]:
            out[n - 1, 1] = max(out[n - 1, 1], hi[i])
        else:
            out[n, 0] = lo[i]
            out[n, 1] = hi[i]
            n += 1
    return out[:n]


@nb.njit(cache=True)
def _row_breaks(py, c, r, pa, pb, ranges):
    """Sorted x where the column integrals along the row y = py may be non-smooth: the ends of the
    ranges, the spheres' outlines and the row's crossings of the pairs' (pa, pb) intersection
    circles (the pairs' radical plane cut with a sphere and the row)."""
    bp = np.empty(2 * ranges.shape[0] + 2 * c.shape[0] + 2 * pa.shape[0])
    m = 0
    for i in range(ranges.shape[0]):
        bp[m] = ranges[i, 0]
        bp[m + 1] = ranges[i, 1]
        m += 2
    for s in range(c.shape[0]):
        q = r[s] * r[s] - (py - c[s, 1]) ** 2
        if q > 0.0:
            bp[m] = c[s, 0] - math.sqrt(q)
            bp[m + 1] = c[s, 0] + math.sqrt(q)
            m += 2
    for p in range(pa.shape[0]):
        s, u = pa[p], pb[p]
        nx, ny, nz = c[u, 0] - c[s, 0], c[u, 1] - c[s, 1], c[u, 2] - c[s, 2]
        eta = py - c[s, 1]
        rho2 = r[s] * r[s] - eta * eta
        N2 = nx * nx + nz * nz
        if rho2 <= 0.0 or N2 == 0.0:
            continue
        beta = 0.5 * (r[s] * r[s] - r[u] * r[u] + nx * nx + ny * ny + nz * nz) - ny * eta
        q = rho2 - beta * beta / N2
        if q < 0.0:
            continue
        off = nz * math.sqrt(q / N2)
        bp[m] = c[s, 0] + nx * beta / N2 - off
        bp[m + 1] = c[s, 0] + nx * beta / N2 + off
        m += 2
    return np.sort(bp[:m])


@nb.njit(cache=True)
def row_moments(py, c, r, big, pa, pb, boxes, tol):
    """(6,) row moments int (L0, x L0, x^2 L0, L1, x L1, L2) dx at y = py of the weight's column
    integrals (column_weight), over the x ranges of the triple boxes (B, 2, 3: lo, hi) that the row
    crosses, split at _row_breaks, on the pieces that three chords cover; and the number of
    columns evaluated."""
    acc = np.zeros(6)
    ranges = _row_ranges(py, boxes)
    # the spheres the row crosses (the others cover none of its columns)
    act = np.flatnonzero(np.abs(c[:, 1] - py) < r)
    if ranges.shape[0] == 0 or act.shape[0] < 3:
        return acc, 0
    ca = c[act]
    ra = r[act]
    ba = big[act]
    ev = np.empty(2 * act.shape[0])
    sg = np.empty(2 * act.shape[0])
    pts = _row_breaks(py, c, r, pa, pb, ranges)
    cols = 0
    j = 0
    for i in range(pts.shape[0] - 1):
        x0, x1 = pts[i], pts[i + 1]
        xm = 0.5 * (x0 + x1)
        while j < ranges.shape[0] and ranges[j, 1] < xm:
            j += 1
        if not (x1 > x0 and j < ranges.shape[0] and ranges[j, 0] <= xm):
            continue
        # between two breaks the chords present and the order of their ends are fixed, so
        # the weight's pattern along z is too: no triple cover at the midpoint, none on the piece
        cols += 1
        if column_weight(xm, py, ca, ra, ba, ev, sg)[0] > 0.0:
            cols += _piece(x0, x1, py, ca, ra, ba, tol, ev, sg, acc)
    return acc, cols


@nb.njit(cache=True)
def grid_moments(c, r, big, lo, n, h):
    """The 10 moments (V, Sx, Sy, Sz, Sxx, Syy, Szz, Sxy, Sxz, Syz) of the weight over columns of
    section h x h centred on lo (2,) + (i + 1/2) h, n (2,) columns: exact in z (column_weight),
    the midpoint rule in x and y (plus the h^2/12 of a column's spread in x and y), and the
    number of columns."""
    k = c.shape[0]
    ev = np.empty(2 * k)
    sg = np.empty(2 * k)
    out = np.zeros(10)
    a2 = h * h
    for a in range(n[0]):
        px = lo[0] + (a + 0.5) * h
        for b in range(n[1]):
            py = lo[1] + (b + 0.5) * h
            L0, L1, L2 = column_weight(px, py, c, r, big, ev, sg)
            if L0 == 0.0:
                continue
            out[0] += a2 * L0
            out[1] += a2 * px * L0
            out[2] += a2 * py * L0
            out[3] += a2 * L1
            out[4] += a2 * (px * px + a2 / 12.0) * L0
            out[5] += a2 * (py * py + a2 / 12.0) * L0
            out[6] += a2 * L2
            out[7] += a2 * px * py * L0
            out[8] += a2 * px * L1
            out[9] += a2 * py * L1
    return out, n[0] * n[1]


def overlap_structure(c, r):
    """The pairwise overlapping pairs (pa, pb) and the triples of a set of spheres c (k, 3), r (k,)
    [m] with the boxes (B, 2, 3) [m] of their triple intersections (lo, hi), and the indices of the
    spheres in some triple (those alone can cover a point three times)."""
    k = len(r)
    d = np.linalg.norm(c[:, None] - c[None], axis=2)
    over = (d < r[:, None] + r[None]) & ~np.eye(k, dtype=bool)
    lo_s, hi_s = c - r[:, None], c + r[:, None]
    triples, boxes = [], []
    for a in range(k):
        for b in np.flatnonzero(over[a, a + 1:]) + a + 1:
            for t in np.flatnonzero(over[a, b + 1:] & over[b, b + 1:]) + b + 1:
                lo = np.maximum(np.maximum(lo_s[a], lo_s[b]), lo_s[t])
                hi = np.minimum(np.minimum(hi_s[a], hi_s[b]), hi_s[t])
                if np.all(hi > lo):
                    triples.append((a, b, t))
                    boxes.append((lo, hi))
    keep = np.unique(np.array(triples, np.int64).reshape(-1))
    return triples, np.array(boxes, float).reshape(-1, 2, 3), keep, over


def _y_breaks(c, r, triples, over):
    """y values where the row integral's integrand may be non-smooth (module docstring)."""
    ys = [c[:, 1] - r, c[:, 1] + r]
    k = len(r)
    for a in range(k):
        for b in range(a + 1, k):
            dxy = c[b, :2] - c[a, :2]
            e2 = dxy @ dxy
            if not over[a, b]:
                continue
            # the outlines cross (of overlapping spheres: those of spheres apart cross where
            # their chords are apart in z, and the weight there is a sum of smooth terms)
            if 0 < e2 < (r[a] + r[b]) ** 2 and e2 > (r[a] - r[b]) ** 2:
                h = (e2 + r[a] ** 2 - r[b] ** 2) / (2 * e2)
                w = math.sqrt(max(r[a] ** 2 / e2 - h * h, 0.0))
                ys.append([c[a, 1] + h * dxy[1] + w * dxy[0], c[a, 1] + h * dxy[1] - w * dxy[0]])
            n = c[b] - c[a]
            d = math.sqrt(n @ n)
            if d == 0:
                continue
            h = (d * d + r[a] ** 2 - r[b] ** 2) / (2 * d)
            rad2 = r[a] ** 2 - h * h
            if rad2 > 0:  # the intersection circle's y extent
                m = c[a, 1] + h * n[1] / d
                w = math.sqrt(rad2 * max(1.0 - (n[1] / d) ** 2, 0.0))
                ys.append([m - w, m + w])
    for a, b, t in triples:  # the two points where three surfaces meet
        n1, n2 = c[b] - c[a], c[t] - c[a]
        k1 = 0.5 * (r[a] ** 2 - r[b] ** 2 + n1 @ n1)
        k2 = 0.5 * (r[a] ** 2 - r[t] ** 2 + n2 @ n2)
        u = np.cross(n1, n2)
        uu = u @ u
        if uu <= 1e-24 * (n1 @ n1) * (n2 @ n2):
            continue
        q0 = (k1 * np.cross(n2, u) + k2 * np.cross(u, n1)) / uu
        tau2 = r[a] ** 2 - q0 @ q0
        if tau2 >= 0:
            tau = math.sqrt(tau2 / uu)
            ys.append([c[a, 1] + q0[1] + tau * u[1], c[a, 1] + q0[1] - tau * u[1]])
    return np.concatenate([np.ravel(y) for y in ys])


def higher_overlap_moments(c, r, tol=1e-10, limit=4000):
    """(V [m^3], S1 (3,) [m^4], S2 (3, 3) [m^5], error estimate, columns evaluated) of the weight
    (n - 1)(n - 2) / 2 over the spheres c (k, 3), r (k,) [m] (module docstring); the error estimate
    is in units of L^3, L^4, L^5 (L the largest radius): quad_vec's estimate plus the rows'
    tolerance times the boxes' area (tol per unit length and area in those units), plus on the
    grid of a dense clump GRID_ERROR of its volume."""
    c = np.asarray(c, float).reshape(-1, 3)
    r = np.asarray(r, float).reshape(-1)
    triples, boxes, keep, _ = overlap_structure(c, r)
    if not triples:
        return 0.0, np.zeros(3), np.zeros((3, 3)), 0.0, 0
    L = float(r.max())
    x0 = 0.5 * (boxes[:, 0].min(0) + boxes[:, 1].max(0))
    cs = (c[keep] - x0) / L
    rs = r[keep] / L
    where = {s: i for i, s in enumerate(keep)}
    tri = [(where[a], where[b], where[t]) for a, b, t in triples]
    bx = (boxes - x0) / L
    _, _, _, over = overlap_structure(cs, rs)
    pa, pb = np.nonzero(np.triu(over, 1))
    pa, pb = pa.astype(np.int64), pb.astype(np.int64)
    ylo, yhi = float(bx[:, 0, 1].min()), float(bx[:, 1, 1].max())
    ys = _y_breaks(cs, rs, tri, over)
    ys = np.unique(ys[(ys > ylo) & (ys < yhi)])
    res, err, cols = _dense(cs, rs, pa, pb, bx, tri, ys, tol, limit)
    if res is None:
        area = float(np.prod(bx[:, 1, :2] - bx[:, 0, :2], axis=1).sum())
        res, err, cols = _adaptive(cs, rs, np.zeros(len(rs)), pa, pb, bx, ys, tol, limit)
        err += tol * area
    V = res[0] * L ** 3
    s1 = res[1:4] * L ** 4
    s2 = np.array([[res[4], res[7], res[8]], [res[7], res[5], res[9]], [res[8], res[9], res[6]]])
    s2 = s2 * L ** 5
    # back to the caller's origin: p = x0 + L p'
    S1 = s1 + V * x0
    S2 = s2 + np.outer(x0, s1) + np.outer(s1, x0) + V * np.outer(x0, x0)
    return V, S1, S2, float(err), cols


def _dense(cs, rs, pa, pb, bx, tri, ys, tol, limit):
    """(10 moments, error estimate, columns) of a clump so dense that the adaptive rows' work
    would pass ADAPTIVE_BUDGET, when a grid is cheaper: the spheres of radius >= GRID_SMALLEST
    times the largest on a grid (grid_moments, step r_min / GRID_COLUMNS_PER_RADIUS among them),
    the smaller ones' share W(n) - W(n_big) by the adaptive rows within their own boxes (so a
    tiny member costs what it costs alone); (None, None, None) when the adaptive rule is taken."""
    adaptive = ADAPTIVE_COLUMNS_PER_BREAK * len(ys) * (len(rs) + len(pa))  # its work, estimated
    bigm = rs >= GRID_SMALLEST * rs.max()
    tb = np.array([bigm[list(t)].all() for t in tri])
    if adaptive <= ADAPTIVE_BUDGET or not tb.any():
        return None, None, None
    h = float(rs[bigm].min()) / GRID_COLUMNS_PER_RADIUS
    lo, span = bx[tb, 0, :2].min(0), bx[tb, 1, :2].max(0) - bx[tb, 0, :2].min(0)
    if np.prod(span) / h ** 2 >= adaptive:
        return None, None, None
    res, cols = grid_moments(cs[bigm], rs[bigm], np.zeros(int(bigm.sum())), lo,
                             np.ceil(span / h).astype(np.int64), h)
    err = GRID_ERROR * abs(res[0])
    small = np.flatnonzero(~bigm)
    if len(small):
        sb = np.stack([cs[small] - rs[small, None], cs[small] + rs[small, None]], axis=1)
        ins = np.any((ys[:, None] > sb[None, :, 0, 1]) & (ys[:, None] < sb[None, :, 1, 1]), axis=1)
        res2, err2, cols2 = _adaptive(cs, rs, bigm * 1.0, pa, pb, sb, ys[ins], tol, limit)
        res = res + res2
        err += err2 + tol * float(np.prod(sb[:, 1, :2] - sb[:, 0, :2], axis=1).sum())
        cols += cols2
    return res, err, cols


def _adaptive(cs, rs, big, pa, pb, bx, ys, tol, limit):
    """The 10 moments of the weight (column_weight with big) by rows (row_moments) over the boxes
    bx, integrated over y by quad_vec with the break points ys; its error estimate and the number
    of columns."""
    from scipy.integrate import quad_vec

    columns = [0]

    def f(y):
        m, cols = row_moments(y, cs, rs, big, pa, pb, bx, tol)
        columns[0] += cols
        # V, Sx, Sy, Sz, Sxx, Syy, Szz, Sxy, Sxz, Syz
        return np.array([m[0], m[1], y * m[0], m[3], m[2], y * y * m[0], m[5], y * m[1], m[4],
                         y * m[3]])

    res, err = quad_vec(f, float(bx[:, 0, 1].min()), float(bx[:, 1, 1].max()), epsabs=tol,
                        epsrel=0.0, norm="max", limit=limit, quadrature="gk15",
                        points=list(ys) or None)
    return res, err, columns[0]
