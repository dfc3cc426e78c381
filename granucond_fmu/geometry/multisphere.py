"""Geometry of multisphere clumps (rigid bodies made of spheres): the mass properties of the union
of the spheres, its principal frame, and the smallest sphere enclosing them.

Mass properties of the union (overlaps counted once), by inclusion-exclusion:

    union = sum of the spheres - sum of the pairs' lenses + (n - 1)(n - 2)/2 where n >= 3 overlap

The spheres' and lenses' moments are closed forms (geometry/sphere_overlaps.py: caps cut by the
radical plane), exact to rounding; a body whose members overlap at most in pairs (a dumbbell, any
size ratio) takes no quadrature at all. The last term lives only where three or more spheres
overlap and is integrated there (geometry/triple_overlaps.py: exact in z, adaptive Gauss-Legendre
in x and Gauss-Kronrod in y, split at the outlines, intersection circles and triple points), to an
absolute tolerance TOLERANCE per unit area in units of the largest radius: measured against
exact slices of collinear clumps of three and four spheres to 4e-15 of the mass and the moments.
The work depends on how many triples overlap, not on the radii's ratio; a clump so dense that the
adaptive rows would take more than a few seconds is integrated on a grid of columns instead
(triple_overlaps.grid_moments, 2e-6 - 7e-5 of the triple term), its small members still by
the adaptive rows.
`mass_properties_columns`, an independent reference for the tests, integrates the multiply
covered volume in columns along z of section h x h, h = r_min / COLUMNS_PER_RADIUS = r_min/160,
exact chords in z, the midpoint rule in x and y: mass within 6e-6, principal moments within 2e-5
on two spheres 0.3 r - 1.9 r apart; work ~ (r_max / r_min)^2.

The bounding sphere places a body's electric node (network/build.py, as the seed) and sizes its
insertion (geometry/insertion.py).
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from granucond_fmu.geometry.sphere_overlaps import lens_moments, sphere_moments
from granucond_fmu.geometry.triple_overlaps import higher_overlap_moments

# absolute tolerance of the triple-overlap quadrature, per unit length and area in units of the
# largest radius (triple_overlaps.higher_overlap_moments)
TOLERANCE = 1e-10
# column step of the reference column integration: h = smallest member radius / COLUMNS_PER_RADIUS
COLUMNS_PER_RADIUS = 160


@nb.njit(cache=True)
def _overlap_moments(c, r, lo, n, h):
    """Moments of the multiply covered volume of the spheres (c (k, 3), r (k,)) [m]: columns along
    z of section h x h [m^2] centred on the grid lo (2,) + (i + 1/2) h, n (2,) columns; in each
    column the chords of the spheres are exact intervals, and where c of them cover z the weight
    (c - 1) is integrated exactly in z (1, z, z^2). Returns (volume [m^3], first moments (3,)
    [m^4], second moments (3, 3) [m^5]) of that weight (x, y at the column centre, plus the
    h^2/12 of a column's spread in x and y)."""
    k = c.shape[0]
    w0 = 0.0
    w1 = np.zeros(3)
    w2 = np.zeros((3, 3))
    ev = np.empty(2 * k)
    sg = np.empty(2 * k)
    a2 = h * h
    for a in range(n[0]):
        px = lo[0] + (a + 0.5) * h
        for b in range(n[1]):
            py = lo[1] + (b + 0.5) * h
            m = 0
            for s in range(k):
                rho2 = (px - c[s, 0]) ** 2 + (py - c[s, 1]) ** 2
                if rho2 < r[s] * r[s]:
                    half = math.sqrt(r[s] * r[s] - rho2)
                    ev[m] = c[s, 2] - half
                    sg[m] = 1.0
                    ev[m + 1] = c[s, 2] + half
                    sg[m + 1] = -1.0
                    m += 2
            if m < 4:
                continue
            o = np.argsort(ev[:m])
            cnt = 0.0
            L0 = 0.0
            L1 = 0.0
            L2 = 0.0
            for e in range(m):
                if e > 0 and cnt >= 2.0:
                    z0 = ev[o[e - 1]]
                    z1 = ev[o[e]]
                    w = cnt - 1.0
                    L0 += w * (z1 - z0)
                    L1 += w * (z1 * z1 - z0 * z0) / 2.0
                    L2 += w * (z1 * z1 * z1 - z0 * z0 * z0) / 3.0
                cnt += sg[o[e]]
            w0 += a2 * L0
            w1[0] += a2 * px * L0
            w1[1] += a2 * py * L0
            w1[2] += a2 * L1
            w2[0, 0] += a2 * (px * px + a2 / 12.0) * L0
            w2[1, 1] += a2 * (py * py + a2 / 12.0) * L0
            w2[0, 1] += a2 * px * py * L0
            w2[0, 2] += a2 * px * L1
            w2[1, 2] += a2 * py * L1
            w2[2, 2] += a2 * L2
    w2[1, 0] = w2[0, 1]
    w2[2, 0] = w2[0, 2]
    w2[2, 1] = w2[1, 2]
    return w0, w1, w2


def mass_properties(c, r, density, tol=TOLERANCE):
    """(mass [kg], centre of mass (3,) [m], inertia tensor (3, 3) [kg m^2] about it) of the union
    of the spheres c (k, 3) [m], r (k,) [m] at one density [kg/m^3]: the spheres' moments minus
    their lenses' (exact) plus the triple-overlap weight's (adaptive, absolute tolerance tol in
    units of the largest radius; module docstring)."""
    c = np.ascontiguousarray(c, float).reshape(-1, 3)
    r = np.ascontiguousarray(r, float).reshape(-1)
    x0 = c.mean(0)  # moments about the members' mean: no digits lost to a far origin
    V, S1, S2 = union_moments(c - x0, r, tol)
    return _mass_of_moments(V, S1, S2, density, x0)


def union_moments(c, r, tol=TOLERANCE):
    """(V [m^3], S1 (3,) [m^4], S2 (3, 3) [m^5]) of the union of the balls c (k, 3), r (k,) [m]
    about the origin: inclusion-exclusion to pairs, exact (sphere_overlaps), plus the weight
    (n - 1)(n - 2)/2 where n >= 3 balls overlap (triple_overlaps.higher_overlap_moments)."""
    V = 0.0
    S1 = np.zeros(3)
    S2 = np.zeros((3, 3))
    for ck, rk in zip(c, r):
        v, s1, s2 = sphere_moments(ck, rk)
        V, S1, S2 = V + v, S1 + s1, S2 + s2
    k = len(r)
    for a in range(k):
        for b in range(a + 1, k):
            if np.sum((c[a] - c[b]) ** 2) < (r[a] + r[b]) ** 2:
                v, s1, s2 = lens_moments(c[a], r[a], c[b], r[b])
                V, S1, S2 = V - v, S1 - s1, S2 - s2
    v, s1, s2, _, _ = higher_overlap_moments(c, r, tol)
    return V + v, S1 + s1, S2 + s2


def _mass_of_moments(V, S1, S2, density, x0):
    """(mass, centre, inertia about the centre) of volume moments V, S1, S2 taken about x0."""
    com = S1 / V
    C = S2 / V - np.outer(com, com)  # second central moment per unit volume [m^2]
    mass = density * V
    inertia = mass * (np.trace(C) * np.eye(3) - C)
    return float(mass), com + x0, inertia


def mass_properties_columns(c, r, density, columns_per_radius=COLUMNS_PER_RADIUS):
    """mass_properties by the column integration of the multiply covered volume (module
    docstring, the slow reference: columns of section (r_min / columns_per_radius)^2 over the box
    of all pairwise overlaps, work ~ (r_max / r_min)^2)."""
    c = np.ascontiguousarray(c, float).reshape(-1, 3)
    r = np.ascontiguousarray(r, float).reshape(-1)
    vol = 4.0 / 3.0 * np.pi * r ** 3
    V = vol.sum()
    S1 = vol @ c
    S2 = np.einsum("k,ki,kj->ij", vol, c, c) + np.eye(3) * (vol * r * r).sum() / 5.0
    # the box of all pairwise overlaps: union of the intersections of the pairs' bounding boxes
    lo = np.full(3, np.inf)
    hi = np.full(3, -np.inf)
    k = len(r)
    for a in range(k):
        for b in range(a + 1, k):
            if np.linalg.norm(c[a] - c[b]) < r[a] + r[b]:
                lo = np.minimum(lo, np.maximum(c[a] - r[a], c[b] - r[b]))
                hi = np.maximum(hi, np.minimum(c[a] + r[a], c[b] + r[b]))
    if np.all(hi > lo):
        h = float(r.min()) / columns_per_radius
        n = np.ceil((hi[:2] - lo[:2]) / h).astype(np.int64)
        o0, o1, o2 = _overlap_moments(c, r, lo[:2].copy(), n, h)
        V, S1, S2 = V - o0, S1 - o1, S2 - o2
    return _mass_of_moments(V, S1, S2, density, np.zeros(3))


def principal_frame(inertia):
    """(principal moments (3,) [kg m^2], rotation R (3, 3), right-handed, columns the principal
    axes in the space frame) of a symmetric inertia tensor."""
    ev, R = np.linalg.eigh(inertia)
    if np.linalg.det(R) < 0:
        R[:, 2] = -R[:, 2]
    return ev, R


def shape_key(c, r, *extra) -> tuple:
    """A key of the spheres (c (k, 3), r (k,)) [m] up to a rigid motion: their count, radii and
    distances in member order, to 1e-9 of the largest radius (plus `extra` values)."""
    scale = float(np.max(r))
    dist = np.linalg.norm(c[:, None] - c[None], axis=2)[np.triu_indices(len(r), 1)]
    return (len(r), *extra, tuple(np.round(np.asarray(r) / scale * 1e9).astype(np.int64)),
            tuple(np.round(dist / scale * 1e9).astype(np.int64)))


def kabsch(c0, c):
    """The rotation R (3, 3) with c - mean(c) = R (c0 - mean(c0)) for c (k, 3) a rigid copy of
    c0 (members in the same order; Kabsch's SVD, a proper rotation also for collinear or coplanar
    centres, where the spheres' symmetry makes any of the fitting rotations right)."""
    U, _, Vt = np.linalg.svd((c - c.mean(0)).T @ (c0 - c0.mean(0)))
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt)) or 1.0])
    return U @ D @ Vt


def bounding_spheres(x, r, body):
    """Centres (B, 3) [m] and radii (B,) [m] of the smallest sphere enclosing the member spheres of
    each body (bodies: np.unique(body) order): exact for one or two members and for a member that
    holds all others; otherwise the minimum of max_s(|c - x_s| + r_s), a convex problem, solved by
    SLSQP from the best two-member ball (scipy; the radius to 1e-10, the centre to 1e-7 of the
    radius: the radius is flat to first order where the ball's support leaves a direction free,
    e.g. normal to three coplanar centres). A body that is a rigid copy of one already solved
    (shape_key) takes its ball, turned by the Kabsch rotation (a bed of one template: one SLSQP)."""
    x = np.asarray(x, float).reshape(-1, 3)
    r = np.asarray(r, float).reshape(-1)
    ids, inv = np.unique(np.asarray(body), return_inverse=True)
    B = len(ids)
    order = np.argsort(inv, kind="stable")
    counts = np.bincount(inv, minlength=B)
    start = np.concatenate([[0], np.cumsum(counts)])
    C = np.zeros((B, 3))
    R = np.zeros(B)
    one = counts == 1
    C[one] = x[order[start[:-1][one]]]
    R[one] = r[order[start[:-1][one]]]
    two = np.flatnonzero(counts == 2)
    if len(two):
        a, b = order[start[two]], order[start[two] + 1]
        C[two], R[two] = _two_ball(x[a], r[a], x[b], r[b])
    solved = {}
    for k in np.flatnonzero(counts > 2):
        m = order[start[k]:start[k + 1]]
        key = shape_key(x[m], r[m])
        if key not in solved:
            C[k], R[k] = _many_ball(x[m], r[m])
            solved[key] = (x[m], C[k] - x[m].mean(0), R[k])
            continue
        c0, off, R[k] = solved[key]
        C[k] = x[m].mean(0) + kabsch(c0, x[m]) @ off
    return C, R


def _two_ball(xa, ra, xb, rb):
    """Smallest ball enclosing two balls each (vectorised over rows)."""
    d = np.linalg.norm(xb - xa, axis=-1)
    R = 0.5 * (d + ra + rb)
    inside_a = d + rb <= ra
    inside_b = d + ra <= rb
    with np.errstate(invalid="ignore", divide="ignore"):
        t = np.where(d > 0, (R - ra) / np.where(d > 0, d, 1.0), 0.0)
    C = xa + (xb - xa) * t[..., None]
    C = np.where(inside_a[..., None], xa, np.where(inside_b[..., None], xb, C))
    R = np.where(inside_a, ra, np.where(inside_b, rb, R))
    return C, R


def _many_ball(x, r):
    from scipy.optimize import minimize

    k = len(r)
    best = None
    for a in range(k):
        for b in range(a + 1, k):
            c, R = _two_ball(x[a], r[a], x[b], r[b])
            if best is None or R > best[1]:
                best = (c, R)
    c0, R0 = best
    if np.all(np.linalg.norm(x - c0, axis=1) + r <= R0 * (1 + 1e-12)):
        return c0, float(R0)
    scale = float(R0)
    y0 = np.concatenate([(c0 - x.mean(0)) / scale, [np.max(np.linalg.norm(x - c0, axis=1) + r)
                                                     / scale]])
    xs = (x - x.mean(0)) / scale
    rs = r / scale
    res = minimize(lambda y: y[3], y0, method="SLSQP", tol=1e-14,
                   constraints={"type": "ineq",
                                "fun": lambda y: y[3] - np.linalg.norm(xs - y[:3], axis=1) - rs},
                   options={"maxiter": 500, "ftol": 1e-14})
    c = res.x[:3] * scale + x.mean(0)
    return c, float(np.max(np.linalg.norm(x - c, axis=1) + r))
