"""The memory-lean paths of the network build, assembly and AMG setup (issue 11 item 4): the same
numbers as the obvious references, without the copies the large beds cannot afford."""

import numpy as np
import pytest
import scipy.sparse as sp

from granucond_fmu import gallery
from granucond_fmu.electrics.system import ElectricSystem
from granucond_fmu.network import electrical_contact as law
from granucond_fmu.network.assembly import laplacian, laplacian_reference
from granucond_fmu.network.build import build_network
from granucond_fmu.solvers import amg
from granucond_fmu.solvers.scaling import Scaled
from tests.support import EPS, roundings


def product_rounding(A, P):
    """The rounding of R A P (R = P^T) at one entry, evaluated in two orders: sqrt(m) EPS times the
    largest entry of |P|^T |A| |P| (the entries cancel, diagonals against off-diagonals, so a bound
    relative to max |R A P| is none), m the most products summed into one entry, sqrt for rounding
    errors of random sign (Higham & Mary 2019; the worst case is m); as in tests/solvers.
    """
    one = lambda M: abs(M).astype(bool).astype(float)  # noqa: E731
    m = float((one(P).T @ one(A) @ one(P)).max())
    return float(np.sqrt(m)) * EPS * float((abs(P).T @ abs(A) @ abs(P)).max())


@pytest.mark.parametrize("dtype", [np.int32, np.int64])
def test_laplacian_of_edge_groups_equals_the_concatenated_reference(dtype):
    """Pairs and wall edges given as two groups (no concatenated copy) assemble the same matrix as
    one concatenated list through scipy's COO route, duplicates and Dirichlet ends included."""
    rng = np.random.default_rng(3)
    n = 300
    eu = rng.integers(0, n, 2000).astype(dtype)
    ev = ((eu + 1 + rng.integers(0, n - 1, 2000)) % n).astype(dtype)
    g = rng.uniform(0.1, 2.0, 2000)
    wu = rng.integers(0, n, 40)
    wv = np.where(rng.random(40) < 0.5, -1, rng.integers(0, n, 40))
    wv[wv == wu] = -1
    wg = rng.uniform(0.1, 2.0, 40)
    A = laplacian(n, eu, ev, g, more=[(wu, wv, wg)])
    R = laplacian_reference(n, np.r_[eu, wu], np.r_[ev, wv], np.r_[g, wg])
    # each entry sums <= m edges (m the largest degree, duplicates included) of one sign, in other
    # orders: m roundings each way (measured 1.1 EPS of max|R|)
    m = int(np.bincount(np.r_[eu, ev, wu, wv[wv >= 0]], minlength=n).max())
    assert abs(A - R).max() <= roundings(2 * m, abs(R).max())
    # a Laplacian with Dirichlet ends: row sums are the conductances to the Dirichlet nodes; the
    # sum cancels, so its rounding is at the diagonal's scale: 2 m roundings of <= 2 max a_ii
    assert np.allclose(np.asarray(A.sum(axis=1)).ravel(),
                       np.bincount(wu[wv < 0], weights=wg[wv < 0], minlength=n), rtol=0,
                       atol=roundings(2 * m, 2 * A.diagonal().max()))


def test_plain_bed_shares_the_pair_arrays_and_solves_to_kirchhoff():
    """A bed of conducting spheres without bodies: node = sphere, so the network's node arrays
    and the system's edge form are the pair arrays themselves (no copies at 1e7 spheres), and the
    solve still meets Kirchhoff's law at every node and the current balance at the plates."""
    net = build_network(gallery.fcc_bed(3000))
    assert net.ni is net.pi and net.nj is net.pj
    tol = 1e-10  # the stop, max|z| <= tol x the 1 V span
    system = ElectricSystem(net, ["voltage", "voltage"], solver="cg_amg", tol=tol)
    pa, pb, pg = system.edges[0]
    assert pa is net.ni and pb is net.nj and pg is net.G
    st = system.solve([0.0, 1.0])
    x = st.potential[system.unknown_nodes[system.unknown_nodes < net.n_nodes]]
    r = system.rhs([0.0, 1.0]) - system.A @ x
    # r / a_ii = (D^-1 A) e with ||D^-1 A||_inf <= 2 (diagonally dominant), and AMG's z is the
    # error e to 1 / (1 - 0.6) = 2.5 (test_amg): 5 tol (measured 7e-12)
    err = 2.5 * tol
    assert np.max(np.abs(r) / system.A.diagonal()) <= 2 * err
    # the plates' Kirchhoff sums: each wall current G (V_m - V_i) carries err, against the plate
    # current 1 V / R: 2 err R sum G_wall (measured 1e-11)
    R = 1.0 / st.mesh_current[1]
    assert st.current_balance <= 2 * err * R * float(net.wG[net.wm == 1].sum())
    assert st.mesh_current[1] == -st.mesh_current[0]  # Tellegen's sum: +-I by construction


def test_floating_spheres_take_the_copying_path_with_the_same_physics():
    """A sphere far from the bed floats: the system numbers only the grounded nodes (the copying
    path) and gives the same plate current as the bed without it."""
    scene = gallery.fcc_bed(2000)
    # tol: a setting (the solve below is a factorisation, refined to rounding)
    base = ElectricSystem(build_network(scene), ["voltage", "voltage"], tol=1e-11).solve([0, 1])
    p = scene.particles
    far = np.asarray(p.x, float).max(axis=0) + 0.05  # well above the lid, inside no mesh
    x = np.vstack([np.asarray(p.x, float), far, far + [0.0, 0.0, 0.0009]])
    r = np.r_[np.asarray(p.radius, float), 0.5e-3, 0.5e-3]  # two touching floaters
    scene2 = gallery.make_scene(x, r, meshes=scene.electrodes(),
                                materials=scene.materials)
    system = ElectricSystem(build_network(scene2), ["voltage", "voltage"], tol=1e-11)  # a setting
    assert system.floating_nodes == 2 and system.edges[0][0] is not system.net.ni
    st = system.solve([0, 1])
    assert np.isnan(st.potential[-2:]).all()
    # the same grounded system, each factorised and refined to 64 EPS of the span (R second order
    # in that); Tellegen's sums over n contacts in their orders: n EPS at worst (measured 0)
    net = system.net
    assert st.mesh_current[0] == pytest.approx(base.mesh_current[0],
                                               rel=(len(net.G) + len(net.wG)) * EPS)


def test_per_sphere_resistivity_kernel_equals_the_contact_resistivities():
    """The contacts' mean resistivity taken inside the kernel gives the same conductances and
    shape factors, to the last bit, as the (k,) array of pair_resistivity_at."""
    scene = gallery.fcc_bed(3000, contrast=1e3, fraction_b=0.4)
    net = build_network(scene)
    from granucond_fmu.materials import (material_indices, pair_table, resistivity_laws,
                                         sphere_resistivity)

    mat = material_indices(scene)
    rho = sphere_resistivity(resistivity_laws(scene), mat)
    tab = pair_table(scene)
    r = np.asarray(scene.particles.radius, float)
    film = np.zeros_like(tab.alpha)
    G, s, f = law.pair_laws(net.pi, net.pj, net.pd, r, mat, tab.alpha,
                            law.pair_resistivity_at(net.pi, net.pj, rho), tab.ratio, film,
                            False, False, False)
    assert np.array_equal(G, net.G) and np.array_equal(s, net.s)
    assert len(np.unique(np.round(np.log10(G), 1))) > 1  # the two materials are both there


def test_two_pass_prolongation_and_galerkin_equal_scipy():
    """The exact-size (two-pass) smoothed prolongation is (I - omega D_f^-1 A_f) P0 and the
    symbolic + numeric R A P is P^T A P, on a 1e6-contrast bed (weak links dropped)."""
    scene = gallery.fcc_bed(6000, contrast=1e6, fraction_b=0.3)
    sc = Scaled(ElectricSystem(build_network(scene), ["voltage", "voltage"]).A)
    As, w = sc.As, 1.0 / sc.s
    theta, omega = 0.05, 2.0 / 3.0
    for parallel in (True, False):
        P, agg, _ = amg.build_prolongation(As, theta, omega, w, parallel)
        # reference: P0, A_f (strong entries + the lumped diagonal) and the Jacobi step by scipy
        ip, ij, ix = amg.csr_arrays(As)
        d = As.diagonal()
        strong, dfil = amg.strength_serial(ip, ij, ix, d, theta, w)
        p0, _ = amg.fit_candidate(agg, int(agg.max()) + 1, w)
        rows = np.flatnonzero(agg >= 0)
        P0 = sp.csr_matrix((p0[rows], (rows, agg[rows])), shape=P.shape)
        S = sp.csr_matrix((ix * strong, ij, ip), shape=As.shape)
        S.eliminate_zeros()
        Af = S + sp.diags(dfil)
        dinv = np.divide(1.0, dfil, out=np.zeros_like(dfil), where=dfil != 0.0)
        Pref = (sp.identity(As.shape[0]) - omega * sp.diags(dinv) @ Af) @ P0
        Pref.eliminate_zeros()
        # p0_i - omega / d_i sum_j a_ij p0_j: <= k + 2 roundings (k entries a row) either way, at
        # the scale of the absolute terms (|I| + omega |D^-1 A_f|) |P0| (measured 0.65 EPS)
        k = int(np.diff(Af.indptr).max())
        absP = (sp.identity(As.shape[0]) + omega * abs(sp.diags(dinv) @ Af)) @ abs(P0)
        assert abs(P - Pref).max() <= roundings(2 * (k + 2), absP.max()) and P.nnz == Pref.nnz
        C = amg.galerkin(As, P, parallel)
        Cref = (P.T @ As @ P).tocsr()
        assert abs(C - Cref).max() <= product_rounding(As, P)  # measured 0.02 of it


def test_wall_contacts_of_the_spheres_near_a_mesh_equal_the_search_over_all():
    """Searching only the spheres whose box meets a mesh's box finds every contact of the search
    over all spheres, with the same points and distances: the plates of a bed and a tilted
    triangle through it."""
    from granucond_fmu.geometry.contacts import wall_contacts
    from granucond_fmu.geometry.mesh_contacts import TriMesh, sphere_mesh_contacts
    from granucond_fmu.network.build import electrode_trimeshes

    scene = gallery.fcc_bed(5000, polydisperse=0.1)
    x = np.asarray(scene.particles.x, float)
    r = np.asarray(scene.particles.radius, float)
    c = x.mean(axis=0)
    tilt = np.array([[[c[0] - 3e-3, c[1] - 3e-3, c[2] - 1e-3], [c[0] + 3e-3, c[1] - 3e-3, c[2]],
                      [c[0], c[1] + 3e-3, c[2] + 1e-3]]])
    meshes = electrode_trimeshes(scene) + [TriMesh(tilt)]
    w = wall_contacts(x, r, meshes)
    assert np.count_nonzero(w.mesh == 2) > 10  # the tilted triangle cuts through spheres
    for m, mesh in enumerate(meshes):
        ref = sphere_mesh_contacts(x, r, mesh, 0.0)
        k = w.mesh == m
        assert np.array_equal(w.particle[k], ref.particle)
        assert np.array_equal(w.h[k], ref.distance) and np.array_equal(w.point[k], ref.point)


def test_blocked_galerkin_equals_the_whole_product():
    """R A P summed over row blocks of A P equals the product formed at once (and scipy's)."""
    scene = gallery.fcc_bed(8000, contrast=1e6, fraction_b=0.3)
    sc = Scaled(ElectricSystem(build_network(scene), ["voltage", "voltage"]).A)
    P, _, _ = amg.build_prolongation(sc.As, 0.05, 2.0 / 3.0, 1.0 / sc.s, True)
    whole = amg.galerkin(sc.As, P, True)
    ref = amg.galerkin_reference(sc.As, P)
    bound = product_rounding(sc.As, P)  # the blocks sum the same products in another order
    for rows in (1000, 2999, sc.As.shape[0] - 1):
        blocked = amg.galerkin(sc.As, P, True, block_rows=rows)
        assert abs(blocked - whole).max() <= bound  # measured 0.015 of it
        assert abs(blocked - ref).max() <= bound


def test_counting_cell_order_is_the_stable_argsort():
    """The counting sort of the neighbour search orders spheres as a stable argsort of their cell
    keys and gives each cell's first slot."""
    from granucond_fmu.geometry.neighbors import cell_order

    keys = np.random.default_rng(5).integers(0, 97, 5000)
    order, start = cell_order(keys, 100)
    ref = np.argsort(keys, kind="stable")
    assert np.array_equal(order, ref)
    # each cell's first slot: the running count of the keys below it (integers, exact)
    assert np.array_equal(start, np.r_[0, np.cumsum(np.bincount(keys, minlength=100))])
    assert start[-1] == len(keys) and np.all(keys[order][start[3]:start[4]] == 3)


def test_bench_solver_lists_expand_all_and_refuse_a_bad_name_before_building():
    from granucond_fmu.bench import electrics as be
    from granucond_fmu.solvers import registry

    every = [k for k in registry.SOLVERS if k != "petsc"] + ["pyamg"]
    assert be.solver_names("all") == every
    assert be.solver_names("cg_amg,all") == ["cg_amg"] + [k for k in every if k != "cg_amg"]
    assert "direct" not in be.solver_names("all", registry.direct_limit() + 1)
    assert be.solver_names("petsc, cg_amg,petsc") == ["petsc", "cg_amg"]
    with pytest.raises(SystemExit, match="unknown solver 'amg'"):
        be.run(10 ** 9, solver="cg_amg,amg", warm_up=False)  # refused before any bed is built
