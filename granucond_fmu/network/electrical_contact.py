"""Laws of one electrical contact: contact area, wire length and conductance, each a pure function.

Conductance, not resistance, is the quantity carried through the code: a vanishing contact is a zero
conductance, never an infinite resistance (docs/architecture.md). All functions work elementwise on numpy
arrays (or scalars) in SI units.

    G = A_c / (alpha l_c rho)                  seed, eq. (1), inverted
    overlap area  A = pi a^2,  a^2 = ((ri+rj)^2 - d^2)(d^2 - (ri-rj)^2) / (4 d^2)   (sphere-sphere)
                               a^2 = r^2 - h^2                                        (sphere-wall)
    hertz area    A = pi R* delta,  R* = ri rj / (ri + rj)  (R* = r at a wall)
    area correction (use_heat_conduction_area, LIGGGHTS fix heat/gran/conduction):
                  delta -> delta (Y*/Y*_orig)^(2/3) before the area is taken
    length        l_c = sqrt(A/pi) (contact radius) or, with use_central_distance,
                  |x_i - x_c| + |x_j - x_c| = d (sphere-sphere), h (sphere-wall)

The per-material-pair values (alpha, rho = (rho_a + rho_b)/2, the ratio (Y*/Y*_orig)^(2/3)) come
from `granucond_fmu.materials.pair_table`.

Two contact laws (contact_resistance_model), each written as R = rho_c s + f with rho_c the
contact resistivity [Ohm m], s [1/m] the shape factor of the law and f [Ohm] a film part:

    wire (seed)   R = alpha l_c rho_c / A          s = alpha l_c / A  (= alpha / sqrt(pi A) for
                                                   l_c = a), f = 0
    holm          R = (rho_a + rho_b)/(4 a) + R_film/(pi a^2) = rho_c/(2a) + R_film/A
                                                   s = 1/(2a), f = R_film / A   (a = sqrt(A/pi))

(Holm, Electric Contacts, 1967: the constriction resistance of a circular spot of radius a between
two half-spaces; R_film [Ohm m^2] = filmResistance of the pair's interaction.) With l_c = a the wire
law is alpha rho_c/(pi a): alpha = pi/2 gives Holm's constriction, for equal or unequal materials
alike since rho_c is the mean. A zero area gives s = inf (and f = inf with a film), so G = 0.
Storing s and f per contact lets a temperature change recompute G = 1/(rho_c(T) s + f) without a
new contact search (`conductance_from_shape`).
"""

from __future__ import annotations

import numpy as np


def overlap_area_pair(ri, rj, d):
    """Area [m^2] of the circle in which spheres of radii ri, rj [m] at centre distance d [m]
    intersect; 0 for separated spheres, pi min(ri, rj)^2 for one inside the other."""
    ri, rj, d = np.broadcast_arrays(np.asarray(ri, float), np.asarray(rj, float),
                                    np.asarray(d, float))
    with np.errstate(divide="ignore", invalid="ignore"):
        a2 = ((ri + rj) ** 2 - d * d) * (d * d - (ri - rj) ** 2) / (4.0 * d * d)
    rmin = np.minimum(ri, rj)
    a2 = np.where(d <= np.abs(ri - rj), rmin * rmin, a2)
    return np.pi * np.clip(a2, 0.0, None)


def overlap_area_wall(r, h):
    """Area [m^2] of the circle cut from a sphere of radius r [m] by a plane at distance h [m]."""
    r = np.asarray(r, float)
    h = np.asarray(h, float)
    return np.pi * np.clip(r * r - h * h, 0.0, None)


def hertz_area(R_eff, delta):
    """Hertz contact area pi R* delta [m^2] for effective radius R* [m] and overlap delta [m]."""
    return np.pi * np.asarray(R_eff, float) * np.clip(np.asarray(delta, float), 0.0, None)


def wall_contact_area(r, h, ratio, hertz: bool):
    """Contact area [m^2] of spheres of radius r [m] at distance h [m] from a mesh, the overlap
    r - h scaled by ratio (the area correction): pi r delta (hertz, R* = r at a wall) or the circle
    cut by the plane at r - delta; 0 when apart. The one wall law of the electric and thermal
    networks (the pair law is `pair_contact_area`)."""
    r = np.asarray(r, float)
    delta = (r - np.asarray(h, float)) * ratio
    return hertz_area(r, delta) if hertz else overlap_area_wall(r, r - delta)


def conductance(area, length, alpha, rho):
    """G = A / (alpha l rho) [S] of a contact of area A [m^2], wire length l [m], prefactor alpha [-]
    and resistivity rho [Ohm m]; a zero area gives G = 0."""
    area = np.asarray(area, float)
    length = np.asarray(length, float)
    with np.errstate(divide="ignore", invalid="ignore"):
        g = area / (alpha * length * rho)
    return np.where(area > 0.0, g, 0.0)


def conductance_contact_radius(area, alpha, rho):
    """G [S] with the wire length equal to the contact radius: A/(alpha sqrt(A/pi) rho) =
    sqrt(pi A)/(alpha rho); written so that A -> 0 gives G -> 0 without 0/0."""
    return np.sqrt(np.pi * np.asarray(area, float)) / (alpha * rho)


def holm_conductance(area, rho_a, rho_b, film=0.0):
    """G [S] of Holm's law for a circular contact of area A = pi a^2 [m^2] between materials of
    resistivities rho_a, rho_b [Ohm m] with a film of resistivity film [Ohm m^2]:
    1 / ((rho_a + rho_b)/(4 a) + film/(pi a^2)); 0 for a zero area."""
    area = np.asarray(area, float)
    a = np.sqrt(area / np.pi)
    with np.errstate(divide="ignore", invalid="ignore"):
        R = (np.asarray(rho_a, float) + np.asarray(rho_b, float)) / (4.0 * a) + film / area
        g = 1.0 / R
    return np.where(area > 0.0, g, 0.0)


def shape_factor(area, length, alpha, model: str, film=0.0):
    """(s [1/m], f [Ohm]) of R = rho_c s + f for contacts of area A [m^2] (module docstring):
    wire with wire length `length` [m] (None: the contact radius) and prefactor alpha, or holm with
    film resistivity film [Ohm m^2]. A zero area gives s = inf (Holm: f = inf too), so G = 0."""
    area = np.asarray(area, float)
    with np.errstate(divide="ignore", invalid="ignore"):
        if model == "holm":
            s = 1.0 / (2.0 * np.sqrt(area / np.pi))
            f = np.asarray(film, float) / area
            f = np.where(area > 0.0, np.nan_to_num(f, nan=0.0), np.inf)
        else:
            if length is None:
                s = alpha / np.sqrt(np.pi * area)
            else:
                s = alpha * np.asarray(length, float) / area
            f = np.zeros(np.shape(s))
    s = np.where(area > 0.0, s, np.inf)
    return np.broadcast_to(s, np.broadcast_shapes(np.shape(s), np.shape(f))).copy(), \
        np.broadcast_to(f, np.broadcast_shapes(np.shape(s), np.shape(f))).copy()


def conductance_from_shape_reference(rho_a, rho_b, s, f):
    """G = 1 / ((rho_a + rho_b)/2 s + f) [S] (numpy; 0 where s is inf)."""
    rho_c = 0.5 * (np.asarray(rho_a, float) + np.asarray(rho_b, float))
    with np.errstate(divide="ignore"):
        return 1.0 / (rho_c * np.asarray(s, float) + np.asarray(f, float))


# --- the same laws as one fused kernel over all particle pairs ----------------------------------
# A million-sphere bed has six million contacts: one pass that reads each contact once replaces a
# dozen numpy temporaries (4 s -> 0.1 s). tests/network/test_build.py checks it against the laws above.

import numba as _nb  # noqa: E402

from granucond_fmu.geometry.builds import by_size, two_builds  # noqa: E402


@_nb.njit(cache=True)
def pair_contact_area(ri, rj, d, ratio, hertz):
    """Contact area [m^2] of two spheres (radii ri, rj [m], centre distance d [m]) with the overlap
    scaled by ratio (the area correction): pi R* delta (hertz) or the overlap circle; 0 when apart.
    The one scalar law behind the electric and the thermal contact kernels."""
    delta = (ri + rj - d) * ratio
    if delta <= 0.0:
        return 0.0
    if hertz:
        return np.pi * ri * rj / (ri + rj) * delta
    dc = ri + rj - delta
    if dc <= abs(ri - rj):
        rm = min(ri, rj)
        return np.pi * rm * rm
    a2 = ((ri + rj) ** 2 - dc * dc) * (dc * dc - (ri - rj) ** 2) / (4.0 * dc * dc)
    return np.pi * max(a2, 0.0)


def pair_conductances(i, j, d, r, mat, alpha, rho, ratio, hertz, central):
    """G [S] of sphere pairs (i, j) at centre distance d [m]: per material pair (mat indices) the
    tables alpha [-], rho [Ohm m] and the overlap correction ratio [-]; hertz: area model pi R* delta
    (else the overlap circle); central: wire length d (else the contact radius). Parallel over the
    pairs from PARALLEL_MIN of them on (geometry/builds.py). The wire law of `pair_laws`."""
    i = np.asarray(i, np.int64)
    j = np.asarray(j, np.int64)
    rho_c = np.ascontiguousarray(np.asarray(rho, float)[mat[i], mat[j]])
    return pair_laws(i, j, d, r, mat, alpha, rho_c, ratio, np.zeros_like(alpha), hertz, central,
                     False)[0]


def pair_laws(i, j, d, r, mat, alpha, rho_c, ratio, film, hertz, central, holm,
              per_sphere=False):
    """(G [S], s [1/m], f [Ohm]) of sphere pairs (i, j) at centre distance d [m] (R = rho_c s + f,
    module docstring): rho_c (k,) [Ohm m] the contacts' resistivities, or with per_sphere the
    spheres' resistivities (N,), of which each contact takes the mean (as pair_resistivity_at, in
    the kernel: no (k,) temporary); per material pair the tables alpha [-], ratio [-] and film
    [Ohm m^2]; hertz: area pi R* delta (else the overlap circle); central: wire length d (else the
    contact radius); holm: Holm's law instead of the wire. The wire law's G is the seed's
    A/(alpha l rho) itself, not 1/(rho s)."""
    n = len(i)
    G, S = np.empty(n), np.empty(n)
    # numpy's zeros, not numba's: calloc'd pages stay unmapped until written, and the wire law
    # writes F only at zero-area contacts (0.5 GB of zeros at 1e7 spheres otherwise resident)
    F = np.zeros(n)
    by_size(n, _pair_laws, _pair_laws_serial)(
        i, j, d, r, mat, alpha, rho_c, ratio, film, hertz, central, holm, per_sphere, G, S, F)
    return G, S, F


def _pair_laws(i, j, d, r, mat, alpha, rho, ratio, film, hertz, central, holm, per_sphere, G, S,
               F):
    n = i.shape[0]
    for e in _nb.prange(n):
        a = mat[i[e]]
        b = mat[j[e]]
        rho_e = 0.5 * (rho[i[e]] + rho[j[e]]) if per_sphere else rho[e]
        area = pair_contact_area(r[i[e]], r[j[e]], d[e], ratio[a, b], hertz)
        if area <= 0.0:
            G[e] = 0.0
            S[e] = np.inf
            F[e] = np.inf if holm else 0.0
            continue
        if holm:
            S[e] = 0.5 / np.sqrt(area / np.pi)
            F[e] = film[a, b] / area
            G[e] = 1.0 / (rho_e * S[e] + F[e])
        elif central:
            if d[e] > 0.0:
                G[e] = area / (alpha[a, b] * d[e] * rho_e)
                S[e] = alpha[a, b] * d[e] / area
            else:
                G[e] = 0.0
                S[e] = np.inf
        else:
            G[e] = np.sqrt(np.pi * area) / (alpha[a, b] * rho_e)
            S[e] = alpha[a, b] / np.sqrt(np.pi * area)


_pair_laws, _pair_laws_serial = two_builds(_pair_laws)


def pair_resistivity_at(i, j, rho_sphere):
    """Contact resistivities (rho_i + rho_j)/2 [Ohm m] of pairs (i, j) from the spheres' rho."""
    return 0.5 * (rho_sphere[i] + rho_sphere[j])


@_nb.njit(cache=True)
def conductance_from_shape(rho_a, rho_b, s, f):
    """G = 1 / ((rho_a + rho_b)/2 s + f) [S] of contacts whose sides have resistivities rho_a,
    rho_b [Ohm m] (k,), shape factors s [1/m] and films f [Ohm]: the cheap update after a
    temperature change (0 where s is inf). `conductance_from_shape_reference` is its numpy form."""
    n = s.shape[0]
    G = np.empty(n)
    for e in range(n):
        G[e] = 1.0 / (0.5 * (rho_a[e] + rho_b[e]) * s[e] + f[e])
    return G


def pair_contact_points(i, j, d, x, r):
    """Contact points (k, 3) [m] on the centre lines at r_i - delta/2 from sphere i (parallel over
    the pairs from PARALLEL_MIN of them on)."""
    return by_size(len(i), _pair_contact_points, _pair_contact_points_serial)(i, j, d, x, r)


def _pair_contact_points(i, j, d, x, r):
    n = i.shape[0]
    out = np.empty((n, 3))
    for e in _nb.prange(n):
        ri = r[i[e]]
        delta = ri + r[j[e]] - d[e]
        t = (ri - 0.5 * delta) / d[e] if d[e] > 0.0 else 0.5
        for k in range(3):
            out[e, k] = x[i[e], k] + (x[j[e], k] - x[i[e], k]) * t
    return out


_pair_contact_points, _pair_contact_points_serial = two_builds(_pair_contact_points)
