"""Exact volume moments of a sphere, a spherical cap and the lens of two overlapping spheres.

Moments of a solid D about the coordinate origin: V = int_D 1, S1 = int_D p (3,), S2 = int_D p p^T
(3, 3) [m^3, m^4, m^5]; a mass distribution of density rho has mass rho V, centre S1 / V and
inertia rho (tr C I - C) with C = S2 - S1 S1^T / V.

Sphere of radius R at c:  V = 4/3 pi R^3,  S1 = V c,  S2 = V c c^T + V R^2 / 5 I.

Cap of height H (0 <= H <= 2R) of a sphere of radius R: the part u >= R - H, u the coordinate
along the cap's axis from the sphere's centre, v = R - u in [0, H] the depth below the pole, each
slice a disc of radius^2 R^2 - u^2 = v (2R - v):

    V  = int pi v (2R - v) dv           = pi H^2 (3R - H) / 3
    M1 = int_D u                        = pi (H (2R - H))^2 / 4
    M2 = int_D u^2 = pi int v (2R - v)(R - v)^2 dv
                                        = pi (R^3 H^2 - 5/3 R^2 H^3 + R H^4 - H^5 / 5)
    X2 = int_D x^2 = int_D y^2 = pi/4 int (v (2R - v))^2 dv
                                        = pi/4 (4/3 R^2 H^3 - R H^4 + H^5 / 5)

(x, y transverse to the axis; the mixed and transverse first moments vanish by symmetry). The
polynomials in H keep their digits for a thin cap (no R^3 - s^3 differences); a cap beyond the
hemisphere (H > R) is the sphere minus the mirrored cap of height 2R - H, so the alternating sums
never cancel more than one digit.

Lens of spheres (a, c_a) and (b, c_b) at distance d = |c_b - c_a| (|a - b| < d < a + b), axis
e = (c_b - c_a) / d, t the coordinate along e from c_a: the radical plane t = h_a, h_a = (d^2 +
a^2 - b^2) / (2d), cuts it into a cap of A of height H_a = a - h_a = (b - d + a)(b + d - a) / (2d)
and a cap of B of height H_b = b - h_b = (a - d + b)(a + d - b) / (2d) (the factored forms keep
a small H exact). With B's cap coordinate u' = d - t:

    V = V_a + V_b,   T1 = int t = M1_a + d V_b - M1_b,   X2 = X2_a + X2_b,
    T2 = int t^2 = M2_a + d^2 V_b - 2 d M1_b + M2_b,

and in the coordinates of c_a, e:  S1 = V c_a + T1 e,
S2 = V c_a c_a^T + T1 (c_a e^T + e c_a^T) + T2 e e^T + X2 (I - e e^T).
A sphere inside the other (d <= |a - b|) makes the lens that sphere; spheres at d >= a + b have
none. `lens_moments_reference` computes the same by slices (scipy quad), for the tests.
"""

from __future__ import annotations

import math

import numpy as np


def sphere_moments(c, R):
    """(V [m^3], S1 (3,) [m^4], S2 (3, 3) [m^5]) of the ball of radius R [m] at c (3,) [m]."""
    c = np.asarray(c, float)
    V = 4.0 / 3.0 * math.pi * R ** 3
    return V, V * c, V * np.outer(c, c) + np.eye(3) * V * R * R / 5.0


def cap_moments(R, H):
    """(V [m^3], M1 [m^4], M2 [m^5], X2 [m^5]) of the cap of height H (0 <= H <= 2R) [m] of a
    sphere of radius R [m] about the sphere's centre: volume, int u, int u^2 along the cap's axis
    and int x^2 transverse to it (module docstring)."""
    H = min(max(H, 0.0), 2.0 * R)
    if H > R:
        V0, _, M20, X20 = cap_moments(R, 2.0 * R - H)
        full = 4.0 * math.pi * R ** 5 / 15.0
        return (4.0 / 3.0 * math.pi * R ** 3 - V0, math.pi * (H * (2.0 * R - H)) ** 2 / 4.0,
                full - M20, full - X20)
    V = math.pi * H * H * (3.0 * R - H) / 3.0
    M1 = math.pi * (H * (2.0 * R - H)) ** 2 / 4.0
    M2 = math.pi * H * H * (R ** 3 - 5.0 / 3.0 * R * R * H + R * H * H - H ** 3 / 5.0)
    X2 = math.pi / 4.0 * H ** 3 * (4.0 / 3.0 * R * R - R * H + H * H / 5.0)
    return V, M1, M2, X2


def axial_moments(ca, e, V, T1, T2, X2):
    """(V, S1 (3,), S2 (3, 3)) of a solid symmetric about the axis through ca (3,) [m] along the
    unit vector e (3,), given its volume V [m^3], int t, int t^2 along the axis from ca [m^4, m^5]
    and int x^2 across it [m^5]."""
    ca = np.asarray(ca, float)
    e = np.asarray(e, float)
    S1 = V * ca + T1 * e
    S2 = (V * np.outer(ca, ca) + T1 * (np.outer(ca, e) + np.outer(e, ca)) + T2 * np.outer(e, e)
          + X2 * (np.eye(3) - np.outer(e, e)))
    return V, S1, S2


def lens_heights(a, b, d):
    """(H_a, H_b) [m]: the heights of the caps of spheres a and b [m] at distance d [m] whose
    union is their lens (module docstring; |a - b| < d < a + b)."""
    return (b - d + a) * (b + d - a) / (2.0 * d), (a - d + b) * (a + d - b) / (2.0 * d)


def lens_moments(ca, a, cb, b):
    """(V [m^3], S1 (3,) [m^4], S2 (3, 3) [m^5]) of the intersection of the balls (ca (3,), a) and
    (cb, b) [m] about the origin: exact cap sums (module docstring); zeros when they are apart, the
    smaller ball when it lies inside the other."""
    ca = np.asarray(ca, float)
    cb = np.asarray(cb, float)
    d = float(np.linalg.norm(cb - ca))
    if d >= a + b:
        return 0.0, np.zeros(3), np.zeros((3, 3))
    if d <= abs(a - b):
        return sphere_moments(ca, a) if a <= b else sphere_moments(cb, b)
    e = (cb - ca) / d
    Ha, Hb = lens_heights(a, b, d)
    Va, M1a, M2a, X2a = cap_moments(a, Ha)
    Vb, M1b, M2b, X2b = cap_moments(b, Hb)
    T1 = M1a + d * Vb - M1b
    T2 = M2a + d * d * Vb - 2.0 * d * M1b + M2b
    return axial_moments(ca, e, Va + Vb, T1, T2, X2a + X2b)


def lens_moments_reference(ca, a, cb, b):
    """lens_moments by slices across the axis (scipy quad to 1e-13 relative, the radical plane a
    break point): slice radius^2 min(a^2 - t^2, b^2 - (t - d)^2) [m^2]; slow, for tests."""
    from scipy.integrate import quad

    ca = np.asarray(ca, float)
    cb = np.asarray(cb, float)
    d = float(np.linalg.norm(cb - ca))
    if d >= a + b:
        return 0.0, np.zeros(3), np.zeros((3, 3))
    e = (cb - ca) / d if d > 0 else np.array([0.0, 0.0, 1.0])
    lo, hi = max(-a, d - b), min(a, d + b)

    def rho2(t):
        return max(min(a * a - t * t, b * b - (t - d) ** 2), 0.0)

    pts = [t for t in [(d * d + a * a - b * b) / (2 * d) if d > 0 else lo] if lo < t < hi]

    def integral(f):
        return quad(f, lo, hi, points=pts or None, epsabs=0, epsrel=1e-13, limit=200)[0]

    V = integral(lambda t: math.pi * rho2(t))
    T1 = integral(lambda t: math.pi * rho2(t) * t)
    T2 = integral(lambda t: math.pi * rho2(t) * t * t)
    X2 = integral(lambda t: math.pi * rho2(t) ** 2 / 4.0)
    return axial_moments(ca, e, V, T1, T2, X2)
