"""Contact laws and the network builder: areas, corrections, wire lengths, pair rules, kernels."""

import math

import numpy as np
import pytest
import scipy.sparse as sp

from granucond_fmu.network import electrical_contact as law
from granucond_fmu import gallery
from granucond_fmu.network.assembly import laplacian, laplacian_reference
from granucond_fmu.errors import SceneError
from granucond_fmu.geometry.neighbors import sphere_pairs, sphere_pairs_reference
from granucond_fmu.network.build import build_network
from tests.support import roundings


def test_overlap_area_of_equal_and_unequal_spheres():
    # equal spheres: a^2 = r^2 - (d/2)^2, which cancels by r^2/a^2 = 10: the squares' 4 roundings
    # either way at r^2, 10 x 4 EPS/2 of a^2 each, and pi's 2: 1e-14 = 45 EPS/2 (measured 0)
    r, d = 1e-3, 1.9e-3
    assert law.overlap_area_pair(r, r, d) == pytest.approx(math.pi * (r * r - d * d / 4),
                                                           rel=1e-14)  # derived above
    # unequal: the radius of the intersection circle from the two right triangles; xi (6
    # roundings) cancels against ri by ri^2/a^2 = 16: ~16 x 16 EPS/2 = 3e-14 (measured 3e-15)
    ri, rj, d = 1e-3, 0.5e-3, 1.4e-3
    xi = (d * d + ri * ri - rj * rj) / (2 * d)
    assert law.overlap_area_pair(ri, rj, d) == pytest.approx(math.pi * (ri * ri - xi * xi),
                                                             rel=1e-12)  # 3e-14 derived above
    assert law.overlap_area_pair(ri, rj, 1.6e-3) == 0.0
    assert law.overlap_area_pair(ri, rj, 0.2e-3) == pytest.approx(math.pi * rj * rj,
                                                                  rel=roundings(4))  # pi rj^2


def test_hertz_area_and_wall_area():
    # pi R delta: two products in either order
    assert law.hertz_area(0.5e-3, 1e-6) == pytest.approx(math.pi * 0.5e-3 * 1e-6, rel=roundings(4))
    # r^2 - h^2 cancels by r^2/a^2 = 500: a square's rounding each way, 500 x 2 x 2 EPS/2 = 2.2e-13
    assert law.overlap_area_wall(1e-3, 0.999e-3) == pytest.approx(
        math.pi * (1e-6 - 0.999e-3 ** 2), rel=1e-12)
    # to first order the geometric intersection pi (r delta - delta^2/4) is twice Hertz's
    # pi R* delta: the second order is delta / (4 r) = 2.5e-7 (measured), the rounding of
    # r^2 - d^2/4 (which cancels by r / delta = 1e6) 1e6 x 4 EPS/2 = 4.4e-10; a Hertz area off by
    # 2 gives 0.5
    r, delta = 1e-3, 1e-9
    pair_overlap = law.overlap_area_pair(r, r, 2 * r - delta)
    assert pair_overlap == pytest.approx(2 * law.hertz_area(r / 2, delta), rel=1e-6)  # 4x 2.5e-7


def test_conductance_vanishes_with_the_area_without_nan():
    g = law.conductance_contact_radius(np.array([0.0, 1e-30, 1e-12]), 1.0, 1.7e-8)
    assert g[0] == 0.0 and np.all(np.isfinite(g)) and g[1] < g[2]
    assert law.conductance(0.0, 0.0, 1.0, 1.0) == 0.0


def _two_spheres(**kw):
    r, delta = 0.5e-3, 4e-6
    x = np.array([[0.0, 0.0, r - 1e-6], [0.0, 0.0, r - 1e-6 + 2 * r - delta]])
    meshes = [gallery.plate_mesh("floor", 0.0, 4 * r, voltage=0.0),
              gallery.plate_mesh("lid", x[1, 2] + r - 1e-6, 4 * r, voltage=1.0)]
    return gallery.make_scene(x, r, meshes=meshes, **kw), r, delta


def test_central_distance_length_is_the_centre_distance():
    scene, r, delta = _two_spheres(use_central_distance=True)
    net = build_network(scene)
    A = law.overlap_area_pair(r, r, 2 * r - delta)
    # the network measures the overlaps from positions of <= 1.5e-3 m (3 roundings, 5e-19 m):
    # 2.5e-13 of a pair's a^2 ~ r delta (delta = 4 um), 5e-13 of a wall's (1 um); measured 0, 1e-13
    assert net.G[0] == pytest.approx(A / (2 * r - delta) / gallery.RHO_CU, rel=1e-12)
    # wall: the distance from the centre to the closest point
    Aw = math.pi * (r * r - (r - 1e-6) ** 2)
    assert np.allclose(net.wG, Aw / (r - 1e-6) / gallery.RHO_CU, rtol=1e-12, atol=0)  # 5e-13
    # the contact point lies on the centre line at r - delta/2 from sphere i (a sum of three:
    # measured 1 ulp)
    assert net.pos[0, 2] == pytest.approx(scene.particles.x[0, 2] + r - delta / 2, rel=1e-12)


def test_contact_radius_length_and_hertz_model():
    scene, r, delta = _two_spheres(contact_area="hertz")
    net = build_network(scene)
    A = law.hertz_area(r / 2, delta)
    # delta from positions (5e-19 m) against 4 um: 1.3e-13 of A (measured 1.2e-14)
    assert net.G[0] == pytest.approx(A / (math.sqrt(A / math.pi)) / gallery.RHO_CU, rel=1e-12)


def test_area_correction_scales_the_overlap_by_modulus_ratio_to_two_thirds():
    soft = gallery.copper(youngsModulusOriginal=1.1e11)
    soft.youngsModulus = 1.1e9  # softened 100x
    scene, r, delta = _two_spheres(materials=[soft], contact_area="hertz")
    net = build_network(scene)
    ratio = (1.1e9 / 1.1e11) ** (2 / 3)
    A = law.hertz_area(r / 2, delta * ratio)
    # as above, and ratio's power (a few roundings)
    assert net.G[0] == pytest.approx(math.sqrt(math.pi * A) / gallery.RHO_CU, rel=1e-12)
    # use_heat_conduction_area = no: the uncorrected overlap
    scene.conductivity.use_heat_conduction_area = False
    net2 = build_network(scene)
    assert net2.G[0] / net.G[0] == pytest.approx(ratio ** -0.5, rel=1e-12)  # as above


def test_two_materials_take_the_mean_resistivity():
    b = gallery.copper("b", rho=5 * gallery.RHO_CU)
    scene, r, delta = _two_spheres(materials=[gallery.copper(), b],
                                   material=np.array(["copper", "b"], object))
    net = build_network(scene)
    G_cu = gallery.contact_conductance_pair(r, delta)
    assert net.G[0] == pytest.approx(G_cu / 3.0, rel=1e-12)  # rho = (1 + 5)/2 rho_cu


def test_missing_interaction_of_touching_materials_is_an_error():
    b = gallery.copper("b")
    scene, _, _ = _two_spheres(materials=[gallery.copper(), b],
                               material=np.array(["copper", "b"], object))
    scene.interactions = [it for it in scene.interactions if set(it.materials) != {"copper", "b"}]
    with pytest.raises(SceneError, match="'copper' and 'b' touch.*material_interaction"):
        build_network(scene)


def test_particle_group_excludes_insulators():
    glass = gallery.copper("glass")
    scene, _, _ = _two_spheres(materials=[gallery.copper(), glass],
                               material=np.array(["copper", "glass"], object),
                               particle_group=["copper"])
    net = build_network(scene)
    assert net.n_nodes == 1 and len(net.G) == 0 and set(net.wp.tolist()) == {0}
    assert net.node_of_particle.tolist() == [0, -1]


def test_cell_binning_pairs_match_the_brute_force_reference():
    rng = np.random.default_rng(7)
    x = rng.random((700, 3)) * 2e-3
    r = rng.uniform(0.5e-4, 1.5e-4, 700)
    for cutoff in (0.0, 3e-5):
        i, j, d = sphere_pairs(x, r, cutoff)
        ir, jr, dr = sphere_pairs_reference(x, r, cutoff)
        got = sorted(zip(i.tolist(), j.tolist()))
        assert got == sorted(zip(ir.tolist(), jr.tolist())) and len(got) > 50
        # |x_j - x_i| in two orders: ~4 roundings each at |x| <= 3.5e-3 m (np.allclose's default
        # atol of 1e-8 m would hide a 1e-4 relative error of these 1e-4 m distances)
        assert np.allclose(np.sort(d), np.sort(dr), rtol=0, atol=roundings(8, 3.5e-3))


def test_fast_laplacian_equals_reference_with_duplicates_and_dirichlet_ends():
    rng = np.random.default_rng(1)
    n = 60
    eu = rng.integers(-1, n, 400)
    ev = rng.integers(0, n, 400)
    ev[:20] = eu[:20] = rng.integers(0, n, 20)  # self loops cancel
    eu[20:40] = 3  # many duplicates in one row
    g = rng.random(400)
    A = laplacian(n, eu, ev, g)
    B = laplacian_reference(n, eu, ev, g)
    # each entry sums <= m edges (m the largest degree; self loops add and cancel) in other
    # orders: m roundings each way at max|B| (measured 0.8 EPS of max|B|; the old bound 1e-12 was
    # 0.02 EPS x 21... absolute: 21 x 4500 EPS/2)
    m = int(np.bincount(np.r_[eu[eu >= 0], ev], minlength=n).max())
    assert abs(A - B).max() <= roundings(2 * m, abs(B).max())
    assert A.has_sorted_indices and (np.diff(A.indptr) > 0).all()
    assert abs(A - A.T).max() <= roundings(2 * m, abs(B).max())  # a_ij, a_ji: as above
    assert isinstance(A, sp.csr_matrix)


@pytest.mark.parametrize("hertz,central", [(False, False), (True, False), (False, True),
                                           (True, True)])
def test_fused_pair_kernel_equals_the_numpy_laws(hertz, central):
    rng = np.random.default_rng(3)
    n, k = 50, 400
    r = rng.uniform(0.4e-3, 0.6e-3, n)
    mat = rng.integers(0, 2, n)
    i = rng.integers(0, n, k)
    j = (i + 1 + rng.integers(0, n - 1, k)) % n
    d = (r[i] + r[j]) * rng.uniform(0.9, 1.01, k)
    alpha = np.array([[1.0, 2.0], [2.0, 0.5]])
    rho = np.array([[1e-8, 3e-8], [3e-8, 5e-8]])
    ratio = np.array([[1.0, 0.7], [0.7, 0.5]])
    G = law.pair_conductances(i, j, d, r, mat, alpha, rho, ratio, hertz, central)
    a, b = mat[i], mat[j]
    delta = (r[i] + r[j] - d) * ratio[a, b]
    if hertz:
        A = law.hertz_area(r[i] * r[j] / (r[i] + r[j]), delta)
    else:
        A = law.overlap_area_pair(r[i], r[j], r[i] + r[j] - delta)
    A = np.where(delta > 0, A, 0.0)
    ref = (law.conductance(A, d, alpha[a, b], rho[a, b]) if central
           else law.conductance_contact_radius(A, alpha[a, b], rho[a, b]))
    # the kernel and numpy evaluate the same expressions (measured <= 2 ulp); 1e-12 allows a few
    # roundings amplified by the area's cancellation r^2/a^2 (<= 4e4 here) before it flags a
    # kernel that reorders that difference
    assert np.allclose(G, ref, rtol=1e-12, atol=0) and (G == 0).sum() > 5 and (G > 0).sum() > 100


@pytest.mark.parametrize("hertz", [False, True])
def test_wall_contact_area_is_the_one_wall_law_of_electrics_and_heat(hertz):
    """A sphere of radius r at h from a plane, overlap scaled by the correction ratio: the area is
    pi r delta (Hertz) or pi (r^2 - (r - delta)^2) (the cut circle), 0 when apart; the heat's
    wall conductance is 2 k sqrt(A / pi) of that same area."""
    from granucond_fmu.thermal.conduction import wall_conductance

    r = np.array([0.5e-3, 0.5e-3, 0.4e-3])
    h = np.array([0.499e-3, 0.501e-3, 0.3999e-3])  # touching, apart, touching
    ratio = 0.3
    delta = (r - h) * ratio
    want = np.where(delta > 0, math.pi * r * delta if hertz else
                    math.pi * (r ** 2 - (r - delta) ** 2), 0.0)
    A = law.wall_contact_area(r, h, ratio, hertz)
    # r^2 - (r - delta)^2 cancels by r / (2 delta) (830 and 6700 for delta = 0.3 um, 0.03 um): two
    # squares' roundings each way, amplified by it, per contact (measured 0: the same expression)
    tol = roundings(4) * np.where(delta > 0, r / (2 * delta), 1.0) * want
    assert np.all(np.abs(A - want) <= tol)
    assert A[1] == 0.0
    k = 400.0
    # sqrt halves the relative error; 2 k sqrt(. / pi): 3 roundings more
    H = wall_conductance(r, h, k, ratio, hertz)
    Hwant = 2 * k * np.sqrt(want / math.pi)
    assert np.all(np.abs(H - Hwant) <= (0.5 * tol / np.where(want > 0, want, 1.0)
                                        + roundings(6)) * Hwant)
