"""Mass properties of a union of spheres (geometry/multisphere.py with geometry/sphere_overlaps.py
and geometry/triple_overlaps.py): closed forms for one sphere, spheres apart, caps and lenses
(against slices and Monte Carlo), triple and higher overlaps against exact slices of collinear
clumps and the symmetry of symmetric clumps, a tiny member at any size ratio in milliseconds, and
the column integration's answers on the templates of the tests and examples."""

import math
import time

import numpy as np
import pytest
from scipy.integrate import quad
from scipy.spatial.transform import Rotation

from granucond_fmu.geometry.multisphere import (mass_properties, mass_properties_columns,
                                                principal_frame)
from granucond_fmu.geometry.sphere_overlaps import (cap_moments, lens_moments,
                                                    lens_moments_reference, sphere_moments)
from granucond_fmu.geometry.triple_overlaps import higher_overlap_moments

R0 = 0.5e-3
RHO = 8900.0
SKEW = np.array([0.3, 0.4, math.sqrt(0.75)])  # a unit axis along none of the integration axes


def _inertia_of_spheres(c, r, rho):
    """Mass, centre and inertia of separate spheres: sums and the parallel-axis theorem."""
    mk = rho * 4 / 3 * np.pi * r ** 3
    com = (mk @ c) / mk.sum()
    ref = np.zeros((3, 3))
    for k in range(len(r)):
        a = c[k] - com
        ref += 0.4 * mk[k] * r[k] ** 2 * np.eye(3) + mk[k] * (a @ a * np.eye(3) - np.outer(a, a))
    return mk.sum(), com, ref


def _collinear_reference(z, r):
    """Volume, centre along the axis, axial and transverse moments per unit density of spheres
    of radii r centred at z on one axis: every slice is one disc, of radius^2 max_s(r_s^2 - (t -
    z_s)^2), integrated with quad (1e-13 relative) split where two slices' radii are equal."""
    def rho2(t):
        return max(max(rs * rs - (t - zs) ** 2 for zs, rs in zip(z, r)), 0.0)

    lo = min(zs - rs for zs, rs in zip(z, r))
    hi = max(zs + rs for zs, rs in zip(z, r))
    pts = [zs + s * rs for zs, rs in zip(z, r) for s in (-1, 1)]
    pts += [(r[i] ** 2 - r[j] ** 2 + z[j] ** 2 - z[i] ** 2) / (2 * (z[j] - z[i]))
            for i in range(len(z)) for j in range(i + 1, len(z)) if z[i] != z[j]]
    pts = sorted(p for p in pts if lo < p < hi)

    def integral(f):
        return quad(f, lo, hi, points=pts, epsabs=0, epsrel=1e-13, limit=500)[0]

    vol = integral(lambda t: math.pi * rho2(t))
    zc = integral(lambda t: math.pi * rho2(t) * t) / vol
    axial = integral(lambda t: 0.5 * math.pi * rho2(t) ** 2)
    trans = integral(lambda t: math.pi * rho2(t) * (t - zc) ** 2 + 0.25 * math.pi * rho2(t) ** 2)
    return vol, zc, axial, trans


# --- closed forms ---------------------------------------------------------------------------------

def test_one_sphere_is_exact():
    c, r = np.array([[1e-3, -2e-3, 3e-3]]), np.array([R0])
    m, com, inertia = mass_properties(c, r, RHO)
    m_ref = RHO * 4 / 3 * math.pi * R0 ** 3
    assert m == pytest.approx(m_ref, rel=1e-15)  # rounding of a few products
    np.testing.assert_allclose(com, c[0], rtol=0, atol=1e-18)  # S1 / V: a few eps of |c| ~ 4e-3
    # the moments are taken about the member mean (here the centre): no cancellation
    np.testing.assert_allclose(inertia, 0.4 * m_ref * R0 ** 2 * np.eye(3), rtol=1e-14,
                               atol=1e-14 * 0.4 * m_ref * R0 ** 2)


def test_spheres_apart_are_the_parallel_axis_theorem():
    c = np.array([[0.0, 0.0, 0.0], [2.0e-3, 0.5e-3, -0.3e-3], [-1e-3, 1.5e-3, 0.7e-3]])
    r = np.array([0.5e-3, 0.3e-3, 1e-6])
    m, com, inertia = mass_properties(c, r, RHO)
    m_ref, com_ref, ref = _inertia_of_spheres(c, r, RHO)
    # rounding: a sum of 3 sphere terms, each a few products (~10 eps)
    assert m == pytest.approx(m_ref, rel=1e-14)
    np.testing.assert_allclose(com, com_ref, rtol=0, atol=1e-15 * 2e-3)  # ~5 eps of |c| <= 2 mm
    # S2 / V - com com^T loses the digits of |c|^2 / (radius of gyration)^2 ~ 10: 1e-14
    np.testing.assert_allclose(inertia, ref, rtol=0, atol=1e-13 * np.abs(ref).max())


def test_cap_moments_of_a_hemisphere_and_a_sphere():
    R = 2.0
    V, M1, M2, X2 = cap_moments(R, R)
    # rounding: each closed form is a handful of products and one sum of same-sign terms (< 5 eps)
    assert V == pytest.approx(2 / 3 * math.pi * R ** 3, rel=1e-15)
    assert M1 / V == pytest.approx(3 * R / 8, rel=1e-15)  # the hemisphere's centroid
    assert M2 == pytest.approx(2 * math.pi * R ** 5 / 15, rel=1e-15)
    assert X2 == pytest.approx(2 * math.pi * R ** 5 / 15, rel=1e-15)
    V, M1, M2, X2 = cap_moments(R, 2 * R)
    # rounding, as above
    assert (V, M1) == (pytest.approx(4 / 3 * math.pi * R ** 3, rel=1e-15), 0.0)
    assert M2 == pytest.approx(4 * math.pi * R ** 5 / 15, rel=1e-15)
    assert X2 == pytest.approx(4 * math.pi * R ** 5 / 15, rel=1e-15)


@pytest.mark.filterwarnings("ignore::scipy.integrate.IntegrationWarning")  # quad on 1 um slices
@pytest.mark.parametrize("a, b, d", [(1.0, 1.0, 0.3), (1.0, 1.0, 1.0), (1.0, 1.0, 1.9),
                                     (1.0, 0.3, 0.9), (1.0, 0.3, 1.25), (1e-3, 1e-6, 1e-3),
                                     (1e-3, 1e-6, 1e-3 + 0.9e-6)])
def test_lens_closed_form_matches_slices(a, b, d):
    """The cap sums against slices integrated by quad (its 1e-13 relative tolerance; the thin
    caps of a 1 um sphere on a 1 mm one lose a further few digits in quad's t^2 terms)."""
    rng = np.random.default_rng(7)
    ca = rng.normal(size=3) * a
    e = rng.normal(size=3)
    cb = ca + d * e / np.linalg.norm(e)
    V, S1, S2 = lens_moments(ca, a, cb, b)
    Vr, S1r, S2r = lens_moments_reference(ca, a, cb, b)
    L = max(a, np.abs(ca).max(), np.abs(cb).max())
    # bound: quad's 1e-13 relative per slice integral, x100 for the thin caps' t^2 terms (docstring)
    assert V == pytest.approx(Vr, rel=1e-11)
    np.testing.assert_allclose(S1, S1r, rtol=0, atol=1e-11 * Vr * L)
    np.testing.assert_allclose(S2, S2r, rtol=0, atol=1e-11 * Vr * L * L)


def test_lens_closed_form_matches_monte_carlo():
    """Spheres 1.0 and 0.7 at 1.1 apart (skew axis): 2e6 uniform points in the box of the lens
    estimate V, S1, S2 with standard errors sigma from the samples' spread; each moment within
    5 sigma (a fixed seed: the draw is reproducible, 5 sigma leaves room for 13 components)."""
    a, b = 1.0, 0.7
    ca, cb = np.array([0.2, -0.1, 0.3]), np.array([0.2, -0.1, 0.3]) + 1.1 * SKEW
    lo = np.maximum(ca - a, cb - b)
    hi = np.minimum(ca + a, cb + b)
    box = float(np.prod(hi - lo))
    rng = np.random.default_rng(11)
    p = lo + (hi - lo) * rng.random((2_000_000, 3))
    inside = ((np.sum((p - ca) ** 2, 1) < a * a) & (np.sum((p - cb) ** 2, 1) < b * b)) * 1.0
    f = [inside] + [inside * p[:, i] for i in range(3)]
    f += [inside * p[:, i] * p[:, j] for i in range(3) for j in range(i, 3)]
    est = np.array([box * g.mean() for g in f])
    sig = np.array([box * g.std() / math.sqrt(len(g)) for g in f])
    V, S1, S2 = lens_moments(ca, a, cb, b)
    exact = np.r_[V, S1, [S2[i, j] for i in range(3) for j in range(i, 3)]]
    assert np.all(np.abs(exact - est) < 5 * sig), (exact - est) / sig


def test_nested_and_coincident_members_are_exact():
    """A sphere inside another adds nothing; three equal spheres at one centre are one sphere
    (the pair and triple terms cancel exactly: 3 - 3 + 1)."""
    for c, r in [(np.array([[0, 0, 0], [0.1e-3, 0, 0]]), np.array([R0, 0.3e-3])),
                 (np.zeros((3, 3)), np.full(3, R0)),
                 (np.zeros((3, 3)), np.array([R0, 0.3e-3, 0.2e-3]))]:
        m, com, inertia = mass_properties(c + 1e-3, r, RHO)
        m_ref = RHO * 4 / 3 * math.pi * R0 ** 3
        # rounding: the pair and triple terms cancel the extra spheres exactly up to ~10 sums of
        # terms of the sphere's size, ~1e-14; the inertia about the mean carries ~10x more
        assert m == pytest.approx(m_ref, rel=1e-13)
        np.testing.assert_allclose(com, 1e-3, rtol=0, atol=1e-13 * R0)
        np.testing.assert_allclose(inertia, 0.4 * m_ref * R0 ** 2 * np.eye(3), rtol=0,
                                   atol=1e-12 * m_ref * R0 ** 2)


@pytest.mark.parametrize("small", [1e-4, 1e-5, 1e-6])
def test_a_1um_satellite_on_a_1mm_sphere_is_exact_and_quick(small):
    """A dumbbell of a 1 mm sphere and a satellite of 0.1 mm - 1 um straddling its surface: the
    lens formula, no quadrature; well under a second (the column integration's work grew as
    (r_max / r_min)^2: 38 s at 10 um)."""
    R = 1e-3
    c = np.array([[0.0, 0.0, 0.0], (R + 0.3 * small) * SKEW])
    r = np.array([R, small])
    t = time.perf_counter()
    m, com, inertia = mass_properties(c, r, RHO)
    assert time.perf_counter() - t < 0.1  # measured under 1 ms; no kernel is compiled here
    (Va, S1a, _), (Vb, S1b, _) = sphere_moments(c[0], R), sphere_moments(c[1], small)
    Vl, S1l, _ = lens_moments(c[0], R, c[1], small)
    V = Va + Vb - Vl
    # rounding: the same three closed-form terms summed (a few eps of Va)
    assert m == pytest.approx(RHO * V, rel=1e-14)
    np.testing.assert_allclose(com, (S1a + S1b - S1l) / V, rtol=0, atol=1e-14 * R)
    # the satellite's share outside the big sphere (about 0.8 of it here), against slices
    lens_v = lens_moments_reference(c[0], R, c[1], small)[0]
    assert m / RHO - Va == pytest.approx(Vb - lens_v, rel=1e-6)  # quad's 1e-13 of Vl / Vb ~ 10
    m_big, _, inertia_big = mass_properties(c[:1], r[:1], RHO)
    assert np.all(np.abs(np.diag(inertia) - np.diag(inertia_big)) > 0)  # the satellite counts


# --- three and more members overlapping -----------------------------------------------------------

@pytest.mark.filterwarnings("ignore::scipy.integrate.IntegrationWarning")  # quad on 1 um slices
@pytest.mark.parametrize("z, r", [
    ([0.0, 0.6e-3, 1.0e-3], [R0, 0.4e-3, R0]),                       # a triple overlap
    ([0.0, 0.3e-3, 0.5e-3, 0.9e-3], [R0, 0.4e-3, 0.45e-3, 0.3e-3]),  # up to four deep
    ([0.0, 0.9e-3, 1e-3], [1e-3, 0.2e-3, 1e-6]),                     # a 1 um third member
])
def test_collinear_clumps_match_exact_slices(z, r):
    """Spheres centred on one skew axis: the union is a solid of revolution whose slices are
    single discs (exact reference to quad's 1e-13). The quadrature's own error estimate bounds the
    difference (units of the largest radius: volume est L^3); measured 4e-15 of the mass."""
    c = np.outer(z, SKEW) + 1e-3
    r = np.asarray(r)
    t = time.perf_counter()
    m, com, inertia = mass_properties(c, r, 1.0)
    elapsed = time.perf_counter() - t
    vol, zc, axial, trans = _collinear_reference(z, r)
    L = r.max()
    est = higher_overlap_moments(c, r)[3]
    assert est < 1e-8  # the stated tolerance 1e-10 per unit area over boxes of area <= 4 L^2
    bound = est * L ** 3 / vol + 1e-12  # + the reference's and the closed forms' rounding
    assert abs(m / vol - 1) < bound
    np.testing.assert_allclose(com, 1e-3 + SKEW * zc, rtol=0, atol=bound * L)  # bound: above
    ev, R = principal_frame(inertia)
    assert abs(ev[0] / axial - 1) < 5 * bound  # moments carry L^5 / (V r_g^2) ~ 5 times more
    assert abs(ev[1] / trans - 1) < 5 * bound and abs(ev[2] / trans - 1) < 5 * bound
    # the axis of a solid of revolution whose two other moments differ by O(1): eigh's
    # eigenvector error is eps / gap ~ 1e-15; 1e-9 catches a wrong axis (cos < 1 - 1e-3)
    assert abs(abs(R[:, 0] @ SKEW) - 1) < 1e-9
    assert elapsed < 5.0  # measured 0.01-0.5 s once the kernels are compiled


def _triangle(a, r):
    return np.array([[0, 0, 0], [a, 0, 0], [a / 2, a * math.sqrt(3) / 2, 0]]), np.full(3, r)


def test_symmetric_clumps_have_the_symmetric_inertia():
    """An equilateral triangle of equal spheres whose three overlap (circumradius 0.35 mm < r)
    is axisymmetric in inertia about its normal; a regular tetrahedron whose four overlap at its
    centre (centre to vertex 0.43 mm < r) is isotropic. Turned by a random rotation the tensor
    turns with it. Each to 1e-12 of the largest moment (the quadrature's error measured 1e-15;
    the closed forms' rounding ~1e-14 over a sum of 10 terms)."""
    tri, rt = _triangle(0.6e-3, R0)
    tet = 0.25e-3 * np.array([[1, 1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1]])
    rot = Rotation.from_rotvec([0.4, -1.1, 0.7]).as_matrix()
    for c, r, kind in [(tri, rt, "axisymmetric"), (tet, np.full(4, R0), "isotropic")]:
        assert higher_overlap_moments(c, r)[0] > 0  # the test is about higher overlaps
        m, com, inertia = mass_properties(c, r, RHO)
        scale = np.abs(inertia).max()
        # bound: the docstring's (closed forms ~1e-14 over 10 terms, quadrature 1e-15)
        np.testing.assert_allclose(com, c.mean(0), rtol=0, atol=1e-13 * R0)
        ev, R = principal_frame(inertia)
        if kind == "isotropic":
            # bound: the docstring's
            np.testing.assert_allclose(inertia, ev.mean() * np.eye(3), rtol=0, atol=1e-12 * scale)
        else:
            assert abs(ev[1] - ev[0]) < 1e-12 * scale  # the in-plane pair; the normal is largest
            assert abs(abs(R[:, 2] @ [0, 0, 1]) - 1) < 1e-9  # eps / gap, as in the test above
        m2, com2, inertia2 = mass_properties(c @ rot.T + 1e-3, r, RHO)
        # bound: the docstring's, the rotated centres adding a few eps of R0
        assert m2 == pytest.approx(m, rel=1e-12)
        np.testing.assert_allclose(com2, com @ rot.T + 1e-3, rtol=0, atol=1e-13 * R0)
        np.testing.assert_allclose(inertia2, rot @ inertia @ rot.T, rtol=0, atol=1e-12 * scale)


def test_triple_overlap_matches_monte_carlo():
    """The triangle's triple term alone ((n - 1)(n - 2)/2 = 1 where all three overlap) against
    4e6 uniform points in its box: volume and centre within 5 sigma of the sampling error."""
    c, r = _triangle(0.6e-3, R0)
    V, S1, S2, est, _ = higher_overlap_moments(c, r)
    lo = np.max(c - R0, axis=0)
    hi = np.min(c + R0, axis=0)
    box = float(np.prod(hi - lo))
    rng = np.random.default_rng(5)
    p = lo + (hi - lo) * rng.random((4_000_000, 3))
    inside = np.all(np.sum((p[:, None] - c[None]) ** 2, axis=2) < R0 * R0, axis=1) * 1.0
    for g, exact in [(inside, V), (inside * p[:, 0], S1[0]), (inside * p[:, 1], S1[1]),
                     (inside * p[:, 2] ** 2, S2[2, 2])]:
        assert abs(box * g.mean() - exact) < 5 * box * g.std() / math.sqrt(len(g))


def test_a_tiny_member_in_a_triple_costs_what_a_large_one_does():
    """Two 1 mm spheres and a third of 0.1 mm - 1 um on their intersection circle: the triple
    region shrinks with the third, the work does not grow (columns evaluated; the column
    integration's grew as (r_max / r_min)^2), and each takes well under a second."""
    R = 1e-3
    th = Rotation.from_rotvec([0.4, 0.0, 0.0]).as_matrix()
    cols = []
    higher_overlap_moments(np.array([[0, 0, 0], [0, 0, R], [0, R, 0]]), np.full(3, R))  # compiled
    for small in (1e-1, 1e-2, 1e-4, 1e-6):
        c = np.array([[0, 0, 0], [0.1, 0.2, 1.2], [0.8 * math.cos(0.3), 0.8 * math.sin(0.3), 0.6]])
        c = R * c @ th.T
        r = np.array([R, R, small * R])
        t = time.perf_counter()
        V, _, _, est, n = higher_overlap_moments(c, r)
        assert time.perf_counter() - t < 1.0  # measured 2-30 ms
        # a small sphere centred on the circle: about half of it inside both big ones
        assert 0.4 < V / (4 / 3 * math.pi * (small * R) ** 3) < 0.5
        cols.append(n)
    assert max(cols[1:]) <= cols[0]


# --- the column integration's answers -------------------------------------------------------------

TEMPLATES = {
    # examples/clumps_die/scene.toml
    "clumps_die dumbbell": ([[0, 0, -0.198e-3], [0, 0, 0.198e-3]], [0.33e-3, 0.33e-3]),
    # tests/dem/test_rigid_bodies.py (the [[template]] and the asymmetric body)
    "rigid_bodies template": ([[0, 0, 0], [0, 0, 0.8e-3]], [R0, R0]),
    "rigid_bodies asymmetric": ([[0, 0, 0], [0.7e-3, 0, 0], [0.2e-3, 0.6e-3, 0.1e-3]],
                                [R0, 0.7 * R0, 0.4 * R0]),
    # tests/behaviour/test_hostile.py: a sphere inside another
    "nested": ([[0, 0, 0.499e-3], [0, 0, 0.499e-3]], [R0, 0.3e-3]),
    "triangle": (_triangle(0.6e-3, R0)[0], [R0] * 3),
}


@pytest.mark.parametrize("name", TEMPLATES)
def test_templates_agree_with_the_column_integration(name):
    """The column integration's stated error (mass 6e-6, principal moments 2e-5, asserted in
    tests/dem/test_rigid_bodies.py as 1e-5 and 3e-5) bounds the difference."""
    c, r = np.asarray(TEMPLATES[name][0], float), np.asarray(TEMPLATES[name][1], float)
    m, com, inertia = mass_properties(c, r, RHO)
    m0, com0, inertia0 = mass_properties_columns(c, r, RHO)
    # bound: the column integration's stated error (the docstring's), the new rule's far below
    assert abs(m / m0 - 1) < 1e-5
    np.testing.assert_allclose(com, com0, rtol=0, atol=1e-5 * r.max())
    np.testing.assert_allclose(principal_frame(inertia)[0], principal_frame(inertia0)[0],
                               rtol=3e-5)


def _dense_clump(k=30, seed=5):
    """k spheres of 0.3-0.7 mm with centres in a 2 mm cube: 181 overlapping triples for k = 30."""
    rng = np.random.default_rng(seed)
    return rng.uniform(-1e-3, 1e-3, (k, 3)), rng.uniform(0.3e-3, 0.7e-3, k)


def test_a_dense_clump_is_integrated_in_seconds():
    """30 spheres, 181 overlapping triples: past the adaptive budget the weight is integrated on
    columns (measured 1 s; the adaptive rows took 10 s); the union agrees with the column
    integration of the whole union to that one's stated error (mass 1e-5, moments 3e-5)."""
    c, r = _dense_clump()
    t = time.perf_counter()
    m, com, inertia = mass_properties(c, r, RHO)
    assert time.perf_counter() - t < 15.0  # 1 s measured at load 7 on 2 cores
    m0, com0, inertia0 = mass_properties_columns(c, r, RHO)
    # bound: the column integration's stated error (the docstring's), the new rule's far below
    assert abs(m / m0 - 1) < 1e-5
    np.testing.assert_allclose(com, com0, rtol=0, atol=1e-5 * r.max())
    np.testing.assert_allclose(principal_frame(inertia)[0], principal_frame(inertia0)[0],
                               rtol=3e-5)


def test_a_dense_clump_with_a_1um_member_is_integrated_in_seconds():
    """The dense clump and a 1 um member where three of its spheres overlap: the grid takes the
    30, the rows the member's share (the adaptive rows alone took 18 s, a grid at 1 um / 160
    would need 1e14 columns). The member lies inside the union, so the body is unchanged: the
    same grid for the 30, and the member's sphere, lens and triple terms cancel to rounding."""
    c, r = _dense_clump()
    inside = np.sum((c[None] - c[:, None]) ** 2, axis=2) < (r[None] ** 2)  # [i, s]: c_i in s
    p = c[np.flatnonzero(inside.sum(1) >= 3)[0]]  # a centre that three spheres cover
    t = time.perf_counter()
    m1, _, _ = mass_properties(np.vstack([c, p]), np.r_[r, 1e-6], RHO)
    assert time.perf_counter() - t < 15.0  # 1 s measured at load 7
    m0, _, _ = mass_properties(c, r, RHO)
    # the member's terms (1e-18 m^3) against a union of 1e-8 m^3: rounding of the union's sums
    assert abs(m1 / m0 - 1) < 1e-14


@pytest.mark.slow
def test_the_grid_of_a_dense_clump_agrees_with_the_adaptive_rule(monkeypatch):
    """The grid's weight moments against the adaptive rule's (forced; 10 s) on the dense clump:
    within GRID_ERROR of the weight's moments (measured 4e-6)."""
    from granucond_fmu.geometry import triple_overlaps

    c, r = _dense_clump()
    V, S1, S2, est, _ = higher_overlap_moments(c, r)
    assert est == pytest.approx(triple_overlaps.GRID_ERROR * V / r.max() ** 3)  # the grid's
    monkeypatch.setattr(triple_overlaps, "ADAPTIVE_BUDGET", math.inf)
    Va, S1a, S2a, esta, _ = higher_overlap_moments(c, r)
    assert esta < 1e-7  # the adaptive rule's own estimate, in units of r_max^3
    # bound: the grid's stated error GRID_ERROR (the docstring's)
    assert abs(V / Va - 1) < triple_overlaps.GRID_ERROR
    np.testing.assert_allclose(S2, S2a, rtol=0, atol=triple_overlaps.GRID_ERROR * np.abs(S2a).max())


def test_a_small_member_of_a_dense_clump_keeps_the_adaptive_rule(monkeypatch):
    """Forced onto the grid (budget 0), the triangle's three spheres go on the grid and a member
    of 0.05 r at the centre of their triple region stays with the adaptive rows: its share, W(4)
    - W(3) = 2 times its volume, over the grid's result for the three alone (the same grid: the
    same boxes), to the rows' tolerance; the whole within the grid's error (measured 7e-5 of the
    triple term) of the adaptive rule's."""
    from granucond_fmu.geometry import triple_overlaps

    tri, rt = _triangle(0.6e-3, R0)
    c = np.vstack([tri, tri.mean(0)])
    r = np.r_[rt, 0.05 * R0]
    share = 2 * 4 / 3 * math.pi * (0.05 * R0) ** 3
    Va, S1a, S2a, _, _ = higher_overlap_moments(c, r)
    V3 = higher_overlap_moments(tri, rt)[0]
    assert Va - V3 == pytest.approx(share, rel=1e-9)  # tol 1e-10 R0^3 over a share of 1e-3 R0^3
    monkeypatch.setattr(triple_overlaps, "ADAPTIVE_BUDGET", 0.0)
    V, S1, S2, est, _ = higher_overlap_moments(c, r)
    Vg3 = higher_overlap_moments(tri, rt)[0]
    assert V - Vg3 == pytest.approx(share, rel=1e-9)  # the rows' tolerance, as above
    # bound: the grid's stated error GRID_ERROR (the docstring's)
    assert abs(V - Va) < triple_overlaps.GRID_ERROR * V3
    np.testing.assert_allclose(S2, S2a, rtol=0, atol=triple_overlaps.GRID_ERROR * np.abs(S2a).max())
