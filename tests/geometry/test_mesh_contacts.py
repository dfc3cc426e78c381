"""Sphere-mesh contacts: welding, closest points against a reference, the count-once rule on
analytic geometries, and the fast search against the brute-force reference."""

import numpy as np
import pytest

from granucond_fmu.geometry.mesh_contacts import (EDGE, FACE, VERTEX, TriMesh, closest_point_triangle_ref, closest_points_on_triangles, sphere_mesh_contacts, sphere_mesh_contacts_ref)
from granucond_fmu.geometry.primitives import box, cylinder, plate

from tests.support import roundings

# distances |c - q| of the scenes below: coordinates <= 1, a closest point of ~10 roundings at
# that scale, distances >= 0.1 of it: ~1e-14 relative; 1e-12 keeps 100x, and a contact counted on
# the wrong feature (another distance) is off by > 1e-2
REL = 1e-12


def kappa(tri):
    """|ab|^2 |ac|^2 / |ab x ac|^2 = 1 / sin^2 of the angle at a, per triangle (n, 3, 3): the
    factor by which the Gram determinant of the face's 2x2 normal equations cancels."""
    ab, ac = tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
    return (ab * ab).sum(1) * (ac * ac).sum(1) / (np.cross(ab, ac) ** 2).sum(1)


def contacts(mesh, c, r, cutoff=0.0):
    return sphere_mesh_contacts(np.atleast_2d(np.asarray(c, float)), np.atleast_1d(r), mesh, cutoff)


def roof(slope, valley=False):
    """Two planes z = -slope |x| (a convex ridge along y), or z = +slope |x| (a concave valley)."""
    s = slope if valley else -slope
    left = plate((-0.5, 0.0, 0.0), 1.0, 2.0, n=2)
    right = plate((0.5, 0.0, 0.0), 1.0, 2.0, n=2)
    left[:, :, 2] = -s * left[:, :, 0]
    right[:, :, 2] = s * right[:, :, 0]
    return TriMesh(np.concatenate([left, right]))


# --- mesh ------------------------------------------------------------------------------------------


def test_weld_counts_plate_box_cylinder():
    m = TriMesh(plate((0, 0, 0), 1.0, 1.0, n=4))
    assert (len(m.vertices), len(m.edges), len(m), m.n_boundary_edges) == (25, 56, 32, 16)
    b = TriMesh(box((0, 0, 0), (1, 2, 3), n=2))
    assert (len(b.vertices), len(b.edges), len(b), b.n_boundary_edges) == (26, 72, 48, 0)
    assert b.n_nonmanifold_edges == 0
    c = TriMesh(cylinder((0, 0), 0.5, 0, 1, segments=48))
    assert (len(c.vertices), c.n_boundary_edges) == (96, 96)
    cc = TriMesh(cylinder((0, 0), 0.5, 0, 1, segments=48, n_z=3, caps=True))
    assert (len(cc.vertices), cc.n_boundary_edges) == (4 * 48 + 2, 0)
    assert np.array_equal(b.bbox_lo, [0, 0, 0]) and np.array_equal(b.bbox_hi, [1, 2, 3])


def test_weld_within_tolerance_and_signed_zero():
    t = plate((0, 0, 0), 1.0, 1.0, n=4)
    rng = np.random.default_rng(3)
    noisy = t + rng.uniform(-1e-11, 1e-11, t.shape)  # < 1e-9 of the diagonal sqrt(2)
    m = TriMesh(noisy)
    assert len(m.vertices) == 25 and m.n_boundary_edges == 16
    assert len(TriMesh(noisy, weld_tol=0.0).vertices) == 32 * 3
    z = np.array([[[0.0, 0, 0], [1, 0, 0], [0, 1, 0]], [[-0.0, 0, 0], [0, -1, 0], [1, 0, 0]]])
    assert len(TriMesh(z, weld_tol=0.0).vertices) == 4
    # shared edges are identified: the interior vertex of an n=2 plate has 6 triangles
    p = TriMesh(plate((0, 0, 0), 1.0, 1.0, n=2))
    v = int(np.flatnonzero(np.all(p.vertices == 0.0, axis=1))[0])
    assert p.vertex_face_start[v + 1] - p.vertex_face_start[v] == 6


# --- closest point kernel --------------------------------------------------------------------------


def test_closest_point_kernel_matches_reference():
    rng = np.random.default_rng(7)
    n = 3000
    tri = rng.normal(size=(n, 3, 3))
    p = rng.normal(size=(n, 3)) * 2.0
    q, reg, k, _, _ = closest_points_on_triangles(p, tri)
    seen = set()
    kap = kappa(tri)
    for i in range(n):
        qr, rr, kr = closest_point_triangle_ref(p[i], *tri[i])
        # both methods solve the face's normal equations (dot products of ~4 roundings at the
        # coordinates' scale), whose determinant cancels by kappa (up to 2e4 here): 2 x 8 roundings
        # times kappa (the worst of 15000 random triangles: 2.5 kappa eps scale)
        scale = max(np.abs(p[i]).max(), np.abs(tri[i]).max())
        assert np.abs(q[i] - qr).max() <= roundings(32, scale) * kap[i]
        assert (reg[i], k[i]) == (rr, kr)
        seen.add((rr, kr))
    # every Voronoi region of the triangle was exercised
    assert seen == {(FACE, 0)} | {(EDGE, j) for j in range(3)} | {(VERTEX, j) for j in range(3)}


def test_closest_point_analytic():
    t = np.array([[[0.0, 0, 0], [2, 0, 0], [0, 2, 0]]] * 4)
    p = np.array([[0.5, 0.5, 3.0], [1.0, -1.0, 0.5], [-1.0, -1.0, 1.0], [2.0, 2.0, 0.0]])
    q, reg, k, sreg, sk = closest_points_on_triangles(p, t)
    assert np.array_equal(q, [[0.5, 0.5, 0], [1, 0, 0], [0, 0, 0], [1, 1, 0]])
    assert reg.tolist() == [FACE, EDGE, VERTEX, EDGE] and k.tolist() == [0, 0, 0, 1]
    # snapping: a face point 1e-13 from edge 0 is on edge 0 with tol 1e-12, not without
    q, reg, k, sreg, sk = closest_points_on_triangles([[1.0, 1e-13, 1.0]], t[:1], snap_tol=1e-12)
    assert (reg[0], sreg[0], sk[0]) == (FACE, EDGE, 0)


# --- the count-once rule on analytic geometries ----------------------------------------------------


@pytest.mark.parametrize("xy, region", [
    ((0.1, 0.05), FACE),          # face interior
    ((0.0, 0.1), EDGE),           # shared axis-parallel edge
    ((0.125, 0.125), EDGE),       # shared diagonal edge
    ((0.0, 0.0), VERTEX),         # interior vertex with 6 triangles
    ((0.25, -0.25), VERTEX),
])
def test_flat_plate_one_contact(xy, region):
    m = TriMesh(plate((0, 0, 0.2), 1.0, 1.0, n=4))
    c = contacts(m, (*xy, 0.5), 0.4)
    assert len(c) == 1
    assert c.region[0] == region
    assert c.distance[0] == pytest.approx(0.3, rel=REL)
    # a few roundings of the closest point at coordinates <= 0.5 (1e-15: 18 eps/2 of 0.5) and of
    # the unit normal (1e-15: 9 eps/2)
    assert np.allclose(c.point[0], (*xy, 0.2), rtol=0, atol=1e-15)
    assert np.allclose(c.normal[0], (0, 0, 1), rtol=0, atol=1e-15)


def test_flat_plate_sweep_every_sphere_exactly_once():
    # centres on a fine lattice: many exactly on edges and vertices, plus a jittered copy
    m = TriMesh(plate((0, 0, 0), 1.0, 1.0, n=4))
    g = np.linspace(-0.45, 0.45, 73)  # step 1/80: hits the lines at multiples of 1/4 and 1/8
    X, Y = np.meshgrid(g, g)
    c = np.column_stack([X.ravel(), Y.ravel(), np.full(X.size, 0.1)])
    rng = np.random.default_rng(0)
    c = np.concatenate([c, c + rng.uniform(-1e-14, 1e-14, c.shape) * [1, 1, 0]])
    out = sphere_mesh_contacts(c, np.full(len(c), 0.15), m)
    assert np.array_equal(out.particle, np.arange(len(c)))
    assert np.allclose(out.distance, 0.1, rtol=REL, atol=0)  # REL: the distances' rounding
    counts = np.bincount(out.region, minlength=3)
    assert counts[EDGE] > 0 and counts[VERTEX] > 0 and counts[FACE] > 0


def test_free_edge_and_free_corner():
    m = TriMesh(plate((0, 0, 0), 1.0, 1.0, n=4))
    c = contacts(m, (0.7, 0.1, 0.1), 0.3)
    assert len(c) == 1 and c.region[0] == EDGE
    assert c.distance[0] == pytest.approx(np.sqrt(0.2 ** 2 + 0.1 ** 2), rel=REL)
    assert np.allclose(c.point[0], (0.5, 0.1, 0.0), rtol=0, atol=1e-15)  # 9 eps/2 at 1
    c = contacts(m, (0.7, 0.6, -0.1), 0.3)
    assert len(c) == 1 and c.region[0] == VERTEX
    assert c.distance[0] == pytest.approx(np.sqrt(0.04 + 0.01 + 0.01), rel=REL)
    # (c - q) / |c - q|: ~5 roundings of a unit vector, and 0.7 - 0.5 etc. are themselves rounded
    # (eps/2 of 0.7 in a difference of 0.2: 2 eps): 1e-15 is 4.5 eps
    assert np.allclose(c.normal[0], np.array([0.2, 0.1, -0.1]) / np.sqrt(0.06), atol=1e-15)


def test_beyond_radius_plus_cutoff():
    m = TriMesh(plate((0, 0, 0), 1.0, 1.0, n=4))
    assert len(contacts(m, (0.1, 0.1, 0.3), 0.25)) == 0
    assert len(contacts(m, (0.1, 0.1, 0.3), 0.25, cutoff=0.049)) == 0
    c = contacts(m, (0.1, 0.1, 0.3), 0.25, cutoff=0.051)
    assert len(c) == 1 and c.distance[0] == pytest.approx(0.3, rel=REL)
    assert len(contacts(m, (5.0, 5.0, 5.0), 0.25)) == 0  # far outside the grid
    assert len(contacts(m, (0.1, 0.1, 0.1), 0.0)) == 0    # zero radius, no cutoff


def test_convex_ridge_one_edge_contact():
    m = roof(1.0)
    c = contacts(m, (0.05, 0.1, 0.3), 0.5)
    assert len(c) == 1 and c.region[0] == EDGE
    assert c.distance[0] == pytest.approx(np.hypot(0.05, 0.3), rel=REL)
    assert np.allclose(c.point[0], (0, 0.1, 0), atol=1e-15)  # 9 eps/2 at coordinates <= 1
    c = contacts(m, (0.0, 0.0, 0.3), 0.5)  # above the ridge at a vertex shared by 6 triangles
    assert len(c) == 1 and c.region[0] == VERTEX
    assert c.distance[0] == pytest.approx(0.3, rel=REL)
    c = contacts(m, (0.5, 0.1, 0.3), 0.7)  # past the ridge's Voronoi region: the right face
    assert len(c) == 1 and c.region[0] == FACE
    assert c.distance[0] == pytest.approx(0.8 / np.sqrt(2), rel=REL)


def test_concave_valley_two_face_contacts():
    m = roof(1.0, valley=True)
    c = contacts(m, (0.0, 0.1, 0.3), 0.25)
    assert len(c) == 2 and (c.region == FACE).all()
    assert np.allclose(c.distance, 0.3 / np.sqrt(2), rtol=REL, atol=0)  # REL: as above
    assert np.allclose(np.sort(c.point[:, 0]), [-0.15, 0.15], atol=1e-15)  # 9 eps/2 at 1


def test_box_concave_corners_and_convex_outside():
    m = TriMesh(box((0, 0, 0), (1, 1, 1), n=2))
    c = contacts(m, (0.1, 0.3, 0.2), 0.25)  # floor and wall x=0
    assert len(c) == 2 and (c.region == FACE).all()
    assert np.allclose(np.sort(c.distance), [0.1, 0.2], rtol=REL, atol=0)  # REL: as above
    c = contacts(m, (0.1, 0.15, 0.2), 0.25)  # box corner: floor and two walls
    assert len(c) == 3 and (c.region == FACE).all()
    assert np.allclose(np.sort(c.distance), [0.1, 0.15, 0.2], rtol=REL, atol=0)  # REL: as above
    c = contacts(m, (0.5, 0.5, 0.3), 0.31)  # above the floor's centre vertex
    assert len(c) == 1 and c.region[0] == VERTEX and c.distance[0] == pytest.approx(0.3, rel=REL)
    c = contacts(m, (-0.1, -0.2, -0.3), 0.5)  # outside, off the corner: one vertex contact
    assert len(c) == 1 and c.region[0] == VERTEX
    assert c.distance[0] == pytest.approx(np.sqrt(0.14), rel=REL)
    c = contacts(m, (-0.1, 0.3, -0.2), 0.5)  # outside, off a box edge: one edge contact
    assert len(c) == 1 and c.region[0] == EDGE
    assert c.distance[0] == pytest.approx(np.sqrt(0.05), rel=REL)
    assert np.allclose(c.point[0], (0, 0.3, 0), atol=1e-15)  # 9 eps/2 at coordinates <= 1


def test_cylinder_wall_inside():
    R, seg = 0.5, 48
    m = TriMesh(cylinder((0.1, 0.2), R, 0.0, 1.0, segments=seg, n_z=2))
    phi = np.pi / seg  # facet middle
    rho = 0.45
    c = contacts(m, (0.1 + rho * np.cos(phi), 0.2 + rho * np.sin(phi), 0.5), 0.1)  # on a ring edge
    assert len(c) == 1 and c.region[0] == EDGE
    # the vertices' cos and sin (an ulp each) and the closest point's ~10 roundings at 0.5, in a
    # distance 10x smaller (0.049): ~1e-14; 1e-11 keeps 1000x, a facet's sagitta is 2e-3 of R
    assert c.distance[0] == pytest.approx(R * np.cos(np.pi / seg) - rho, rel=1e-11)
    c = contacts(m, (0.1 + rho, 0.2, 0.25), 0.1)  # towards a vertical edge, concave: two faces
    assert len(c) == 2 and (c.region == FACE).all()
    d = (R - rho) * np.cos(np.pi / seg)
    assert np.allclose(c.distance, d, rtol=1e-11, atol=0)  # the same rounding as above


def test_centre_on_the_mesh_and_degenerate_triangles():
    t = plate((0, 0, 0), 1.0, 1.0, n=2)
    deg = np.array([[[0.0, 0, 0], [0, 0, 0], [0.5, 0, 0]],                  # repeated vertex
                    [[-0.5, 0, 0], [0.0, 0, 0], [0.5, 0, 0]],               # collinear
                    [[0.1, 0.1, 0.0], [0.1, 0.1, 1e-13], [0.3, 0.1, 0]]])   # welded to a segment
    m0 = TriMesh(t)
    m = TriMesh(np.concatenate([t[:3], deg, t[3:]]))
    assert m.n_degenerate == 3 and m.n_boundary_edges == m0.n_boundary_edges
    rng = np.random.default_rng(5)
    x = np.column_stack([rng.uniform(-0.6, 0.6, (500, 2)), rng.uniform(-0.2, 0.2, 500)])
    x[:3] = [[0.0, 0.0, 0.0], [0.2, 0.0, 0.0], [0.1, 0.1, 0.0]]  # on the mesh, on the slivers
    r = np.full(len(x), 0.15)
    a = sphere_mesh_contacts(x, r, m0)
    b = sphere_mesh_contacts(x, r, m)
    assert len(a) == len(b) > 300
    assert np.isfinite(b.normal).all() and np.isfinite(b.distance).all()
    assert np.array_equal(a.particle, b.particle) and np.array_equal(a.region, b.region)
    assert np.array_equal(a.distance, b.distance)
    assert np.array_equal(b.distance[:3], [0, 0, 0])
    assert np.allclose(np.abs(b.normal[:3, 2]), 1.0)


def test_translated_and_moved():
    m = TriMesh(plate((0, 0, 0), 1.0, 1.0, n=4))
    c0 = contacts(m, (0.1, 0.1, 0.3), 0.35)
    up = m.translated((0.0, 0.0, 0.2))
    c1 = contacts(up, (0.1, 0.1, 0.3), 0.35)
    assert c1.distance[0] == pytest.approx(0.1, rel=REL) and c0.distance[0] == 0.3
    assert np.array_equal(contacts(m, (0.1, 0.1, 0.3), 0.35).distance, c0.distance)
    m.move((0.0, 0.0, -0.1))
    assert len(contacts(m, (0.1, 0.1, 0.3), 0.35)) == 0  # now 0.4 away
    assert contacts(m, (0.1, 0.1, 0.3), 0.45).distance[0] == pytest.approx(0.4, rel=REL)


# --- fast search against the brute-force reference -------------------------------------------------


def _random_ish_mesh():
    rng = np.random.default_rng(11)
    cyl = cylinder((0.0, 0.0), 0.5, 0.0, 1.0, segments=20, caps=True, n_z=4)
    bx = box((-0.2, -0.15, 0.3), (0.2, 0.15, 0.6), n=2)
    # rotate the box about a random axis so that nothing is axis-aligned
    a = rng.normal(size=3)
    a /= np.linalg.norm(a)
    th = 0.7
    K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    Rm = np.eye(3) + np.sin(th) * K + (1 - np.cos(th)) * K @ K
    ctr = np.array([0.0, 0.0, 0.45])
    bx = (bx - ctr) @ Rm.T + ctr
    return TriMesh(np.concatenate([cyl, bx]))


def test_fast_search_matches_reference():
    m = _random_ish_mesh()
    rng = np.random.default_rng(2)
    n = 1500
    x = np.column_stack([rng.uniform(-0.6, 0.6, (n, 2)), rng.uniform(-0.1, 1.1, n)])
    # plus centres near vertices and edge midpoints, where the rule matters
    v = m.vertices[rng.integers(0, len(m.vertices), 300)]
    e = m.vertices[m.edges[rng.integers(0, len(m.edges), 300)]].mean(axis=1)
    x = np.concatenate([x, v + rng.normal(size=v.shape) * 0.03, e + rng.normal(size=e.shape) * 0.03,
                        v + [0.0, 0.0, 0.05]])
    r = rng.uniform(0.02, 0.12, len(x))
    fast = sphere_mesh_contacts(x, r, m, cutoff=0.01)
    ref = sphere_mesh_contacts_ref(x, r, m, cutoff=0.01)
    o = np.lexsort((fast.triangle, fast.particle))
    assert len(fast) == len(ref) > 1000
    assert np.array_equal(fast.particle[o], ref.particle)
    assert np.array_equal(fast.triangle[o], ref.triangle)
    assert np.array_equal(fast.region[o], ref.region)
    # the kernel test's bound on the closest point, 16 kappa eps of the coordinates (<= 1.2), with
    # this mesh's worst kappa; a distance |c - q| moves by no more than q does
    dq = roundings(32, 1.2) * kappa(m.vertices[m.faces]).max()
    assert np.abs(fast.distance[o] - ref.distance).max() <= dq + roundings(8, 1.2)
    assert np.abs(fast.point[o] - ref.point).max() <= dq
    # centres placed on the mesh (h ~ roundoff) have no well-defined direction: compare the rest
    ok = ref.distance > 1e-9
    # (c - q) / |c - q| rounds |n| by a few eps: 1e-14 is 45 eps
    assert (~ok).sum() > 0 and np.allclose(np.linalg.norm(fast.normal, axis=1), 1.0, atol=1e-14)
    # the direction c - q of length h is turned by at most 2 dq / h (the two closest points)
    dn = np.abs(fast.normal[o][ok] - ref.normal[ok]).max(axis=1)
    assert np.all(dn <= 2 * dq / ref.distance[ok] + roundings(16))
    assert set(np.unique(fast.region)) == {FACE, EDGE, VERTEX}
    # every contact is a true distance below radius + cutoff
    assert (fast.distance < r[fast.particle] + 0.01).all()


def test_empty_nan_and_huge_inputs():
    m = TriMesh(plate((0, 0, 0), 1.0, 1.0, n=2))
    assert len(sphere_mesh_contacts(np.empty((0, 3)), np.empty(0), m)) == 0
    c = sphere_mesh_contacts([[np.nan, 0, 0], [0.1, 0.1, 0.1]], 0.2, m)  # scalar radius
    assert c.particle.tolist() == [1] and c.distance[0] == pytest.approx(0.1, rel=REL)
    c = sphere_mesh_contacts([[0.1, 0.2, 0.1]], [1e9], m)  # query box far larger than the grid
    assert len(c) == 1 and c.distance[0] == pytest.approx(0.1, rel=REL)
