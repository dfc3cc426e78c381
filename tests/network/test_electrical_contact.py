"""Contact laws (network/electrical_contact.py): Holm's constriction resistance against its closed
form, the wire law's alpha mapped onto it, the film, the shape-factor form R = rho_c s + f and the
fused kernel against the numpy laws.

    Holm   R = (rho_a + rho_b)/(4a) + R_film/(pi a^2)
    wire   R = alpha l_c rho_c / A, rho_c = (rho_a + rho_b)/2; l_c = a gives alpha rho_c/(pi a):
           alpha = pi/2 is Holm's constriction for any pair of materials; l_c = d (central
           distance) gives R_wire/R_holm = 2 alpha d/(pi a)
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from granucond_fmu import gallery
from granucond_fmu.errors import SceneError
from granucond_fmu.network import electrical_contact as law
from granucond_fmu.network.build import build_network, update_resistivity
from granucond_fmu.simulation import Simulation
from tests.support import roundings

R_S, DELTA, DELTA_W = 0.5e-3, 2e-6, 1e-6
# radii() against the network built from positions: the chain's positions (<= 4e-3 m, 3 roundings:
# 1.3e-18 m) are 1.3e-12 of a 1 um wall overlap, so of the wall's a^2, 7e-13 of its a and G; the
# pairs' a^2 = r^2 - d^2/4 (cancels by r^2/a^2 = 250) 1e-12. Measured 5e-14; 1e-11 is the worst
# case with a factor 10, and a law off by a factor or a term is 1e-2 or more
GEOMETRY_RTOL = 1e-11


def radii():
    """Contact radii [m] of the chain's pair (overlap DELTA) and wall (DELTA_W) contacts."""
    d = 2 * R_S - DELTA
    return math.sqrt(R_S * R_S - d * d / 4), math.sqrt(R_S * R_S - (R_S - DELTA_W) ** 2)


def chain(n=4, **kw):
    return gallery.chain(n=n, r=R_S, delta=DELTA, delta_wall=DELTA_W, **kw)[0]


@pytest.mark.parametrize("film", [0.0, 3e-12])
def test_holm_closed_form_of_equal_spheres(film):
    sc = chain(contact_resistance_model="holm")
    for it in sc.interactions:
        it.filmResistance = film
    net = build_network(sc)
    a, aw = radii()
    rho = gallery.RHO_CU
    assert 1 / net.G == pytest.approx(np.full(3, rho / (2 * a) + film / (math.pi * a * a)),
                                      rel=GEOMETRY_RTOL)
    assert 1 / net.wG == pytest.approx(np.full(2, rho / (2 * aw) + film / (math.pi * aw * aw)),
                                       rel=GEOMETRY_RTOL)
    # and the bed: the series sum, solved by a factorisation refined to 64 EPS of the span (R, by
    # Tellegen's sum of 5 terms, second order in it) against the same G's: a few roundings
    # (measured 3e-14, the two wall contacts' G differ by their own rounding)
    R = 2 / net.wG[0] + 3 / net.G[0]
    assert Simulation(sc).solve().electric_resistance == pytest.approx(R, rel=GEOMETRY_RTOL)
    if film:
        assert film / (math.pi * a * a) > 0.1 * rho / (2 * a)  # the film is no rounding


def test_alpha_pi_over_2_maps_the_wire_law_onto_holm_for_any_materials():
    """Two materials (rho 1.7e-8 and 1e-7 Ohm m) alternating along the chain: the wire law with
    alpha = pi/2 and l_c = a equals Holm's (rho_a + rho_b)/(4a) contact by contact; another alpha
    scales it by 2 alpha / pi."""
    mats = [gallery.copper(), gallery.copper("brass", rho=1e-7)]
    kw = {"materials": mats, "material": ["copper", "brass", "copper", "brass"]}
    holm = build_network(chain(contact_resistance_model="holm", **kw))
    a, aw = radii()
    want = (gallery.RHO_CU + 1e-7) / (4 * a)
    assert 1 / holm.G == pytest.approx(np.full(3, want), rel=GEOMETRY_RTOL)
    assert (1 / holm.wG) == pytest.approx([2 * gallery.RHO_CU / (4 * aw),
                                           (1e-7 + gallery.RHO_CU) / (4 * aw)], rel=GEOMETRY_RTOL)
    for alpha in (math.pi / 2, 1.0, 3.0):
        wire = build_network(chain(alpha=alpha, **kw))
        ratio = 2 * alpha / math.pi
        # the same a in both laws: the ratio carries only the laws' own ~10 roundings (measured
        # 1 ulp); 1e-12 = 4500 EPS/2
        assert (1 / wire.G) / (1 / holm.G) == pytest.approx(np.full(3, ratio), rel=1e-12)
        assert (1 / wire.wG) / (1 / holm.wG) == pytest.approx(np.full(2, ratio), rel=1e-12)


def test_where_the_laws_differ_central_distance():
    """Wire length = centre distance d: R_wire/R_holm = 2 alpha d / (pi a), not a constant (~31
    here for alpha = pi/2): the wire's resistance grows as 1/a^2, Holm's as 1/a."""
    a, _ = radii()
    d = 2 * R_S - DELTA
    wire = build_network(chain(alpha=math.pi / 2, use_central_distance=True))
    holm = build_network(chain(contact_resistance_model="holm"))
    # the network's a and d against radii()'s (measured 5e-14)
    assert holm.G / wire.G == pytest.approx(np.full(3, d / a), rel=GEOMETRY_RTOL)


def test_holm_kernel_equals_the_numpy_law_and_shape_factors_rebuild_G():
    rng = np.random.default_rng(5)
    n, k = 40, 300
    r = rng.uniform(0.4e-3, 0.6e-3, n)
    mat = rng.integers(0, 2, n)
    i = rng.integers(0, n, k)
    j = (i + 1 + rng.integers(0, n - 1, k)) % n
    d = (r[i] + r[j]) * rng.uniform(0.95, 1.005, k)
    rho_s = rng.uniform(1e-8, 5e-8, n)
    ratio = np.array([[1.0, 0.8], [0.8, 0.6]])
    film = np.array([[0.0, 1e-12], [1e-12, 4e-12]])
    alpha = np.ones((2, 2))
    for holm, central in ((True, False), (False, False), (False, True)):
        G, s, f = law.pair_laws(i, j, d, r, mat, alpha, law.pair_resistivity_at(i, j, rho_s),
                                ratio, film, False, central, holm)
        a, b = mat[i], mat[j]
        delta = (r[i] + r[j] - d) * ratio[a, b]
        A = np.where(delta > 0, law.overlap_area_pair(r[i], r[j], r[i] + r[j] - delta), 0.0)
        if holm:
            ref = law.holm_conductance(A, rho_s[i], rho_s[j], film[a, b])
        elif central:
            ref = law.conductance(A, d, alpha[a, b], 0.5 * (rho_s[i] + rho_s[j]))
        else:
            ref = law.conductance_contact_radius(A, alpha[a, b], 0.5 * (rho_s[i] + rho_s[j]))
        # the kernel and numpy evaluate the same expressions (measured <= 2 ulp); 1e-12 allows a
        # few roundings amplified by the area's cancellation r^2/a^2 (<= 2e4 here) before it
        # flags a kernel that reorders that difference
        assert np.allclose(G, ref, rtol=1e-12, atol=0) and (G == 0).sum() > 5
        s_ref, f_ref = law.shape_factor(A, d if central else None, alpha[a, b],
                                        "holm" if holm else "wire", film[a, b])
        # as G (np.allclose's default atol, 1e-8, would be 1e-6 of a film's f ~ 1e-2 Ohm)
        assert (np.allclose(s, s_ref, rtol=1e-12, atol=0)
                and np.allclose(f, f_ref, rtol=1e-12, atol=0))
        # the cheap update (numba) and its numpy reference give G back from s and f
        G2 = law.conductance_from_shape(rho_s[i], rho_s[j], s, f)
        # G from its shape factors: a quotient by a sum of two resistivities (3 roundings) against
        # the direct formula's few more; 1e-14 = 45 EPS/2. numba and numpy evaluate the same
        # expression: 2 roundings each way at most (numba may contract to an FMA)
        assert np.allclose(G2, G, rtol=1e-14, atol=0) and (G2[G == 0] == 0).all()
        assert np.allclose(law.conductance_from_shape_reference(rho_s[i], rho_s[j], s, f), G2,
                           rtol=roundings(4), atol=0)


def test_update_resistivity_is_a_new_network_at_the_new_rho():
    sc = chain(contact_resistance_model="holm")
    net = build_network(sc)
    n = len(sc.particles.radius)
    new = update_resistivity(net, np.full(n, 2 * gallery.RHO_CU), np.full(2, 2 * gallery.RHO_CU))
    assert new is not net and net.G[0] != new.G[0]
    # a new rho through the shape factors (a product and a quotient, a sum of two resistivities,
    # each evaluated once more than the first build): a handful of roundings, 1e-14 = 45 EPS/2
    assert new.G == pytest.approx(net.G / 2, rel=1e-14)
    assert new.wG == pytest.approx(net.wG / 2, rel=1e-14)
    same = update_resistivity(net, np.full(n, gallery.RHO_CU), np.full(2, gallery.RHO_CU))
    assert same.G == pytest.approx(net.G, rel=roundings(4))  # the same rho: 2 roundings each way


def test_the_wire_law_through_sphere_resistivities_is_the_pair_table_law_bit_for_bit():
    """Constant rho, wire law: the per-contact (rho_i + rho_j)/2 of build_network gives the same
    bits as the pair table's (rho_a + rho_b)/2 (the seed's route), for two materials."""
    from granucond_fmu.materials import material_indices, pair_table

    mats = [gallery.copper(), gallery.copper("brass", rho=1.1e-7)]
    sc, _ = gallery.cubic_lattice(nx=3, ny=3, nz=3, materials=mats,
                                  material=(["copper", "brass", "brass"] * 9), alpha=1.7)
    net = build_network(sc)
    tab = pair_table(sc)
    mat = material_indices(sc)
    G = law.pair_conductances(net.pi, net.pj, net.pd, sc.particles.radius, mat, tab.alpha, tab.rho,
                              tab.ratio, False, False)
    assert len(set(mat[net.pi] + mat[net.pj])) == 3 and (net.G == G).all()


def test_contact_law_keys_are_checked():
    with pytest.raises(SceneError, match="belongs to the Holm law") as e:
        sc = chain()
        sc.interactions[0].filmResistance = 1e-12
        sc.validate()
    assert e.value.key == "filmResistance"
    with pytest.raises(SceneError, match="no wire length"):
        chain(contact_resistance_model="holm", use_central_distance=True)
    with pytest.raises(SceneError, match="'wire' or 'holm'"):
        chain(contact_resistance_model="Holm")
    # Holm needs no contactResistancePrefactor
    sc = chain(contact_resistance_model="holm")
    for it in sc.interactions:
        it.contactResistancePrefactor = None
    assert build_network(sc).G.min() > 0
