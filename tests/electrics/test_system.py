"""Electrics against analytic answers, conservation laws and a direct solve (the gallery cases)."""

import math

import numpy as np
import pytest

from granucond_fmu import gallery
from granucond_fmu.electrics import probes
from granucond_fmu.electrics.system import (ElectricSystem, components, components_reference,
                                            grounded_components)
from granucond_fmu.errors import SetupError
from granucond_fmu.network.build import ContactNetwork, build_network
from granucond_fmu.simulation import Simulation
from granucond_fmu.solvers.interface import SolveInfo
from tests.support import EPS, roundings

# A gallery closed form against the network built from positions: the network measures each overlap
# from positions of magnitude <= 1.2e-2 m (3 roundings, 4e-18 m), which is 4e-12 of a 1 um wall
# overlap r - h, so of the wall's a^2 = (r - h)(r + h), and 2e-12 of its G (~ a); the pairs'
# a^2 = r^2 - d^2/4 takes 1.4e-12. Worst case ~2e-12 of R (measured 3e-14 .. 6e-14); 1e-11 is that
# with a factor 5. A wrong law or a missing contact is 1e-2 or more. The solve adds nothing here:
# a factorisation is refined to 64 EPS of the span, and R (Tellegen's sum) is second order in it.
GEOMETRY_RTOL = 1e-11
# the scenes' stop: max|z| <= tol x span (hypre_convergence_tolerance's default)
TOL = 1e-7


def solve(scene, solver="direct"):
    scene.conductivity.solver = solver
    return Simulation(scene).solve()


@pytest.mark.parametrize("solver", ["direct", "cg_jacobi", "cg_amg"])
def test_chain_resistance_matches_series_formula(solver):
    scene, R = gallery.chain(n=12)
    res = solve(scene, solver)
    # iterative: the potentials to TOL of the span (CG's finite termination: 12 steps solve the 12
    # unknowns whatever Jacobi's z says) against a contact's drop of span / 13 give R to 13 TOL at
    # first order (Tellegen's sum is second order: 2e-12); measured 4e-14 for all
    rel = 13 * TOL if solver != "direct" else GEOMETRY_RTOL
    assert res.electric_resistance == pytest.approx(R, rel=rel)
    st = res.state
    # the same current through every contact of a series chain: G (dV) carries two potentials'
    # errors (TOL span each) against its drop span / 13; measured 5e-15 (12 CG steps solve 12
    # unknowns, the refinement goes on to rounding)
    I = st.mesh_current[1]
    assert np.allclose(-st.current, I, rtol=2 * 13 * TOL, atol=0)  # the bound just derived
    assert st.mesh_current[0] == -I  # Tellegen's sum: the plates get +-I by construction


def test_cubic_lattice_is_columns_in_parallel():
    scene, R = gallery.cubic_lattice(nx=4, ny=3, nz=6)
    res = solve(scene)
    assert res.electric_resistance == pytest.approx(R, rel=GEOMETRY_RTOL)
    net, st = res.network, res.state
    # a selection: a lateral contact sits at its sphere's height (0 m off), the others 5e-4 m off
    lateral = np.abs(net.pos[:, 2] - scene.particles.x[net.pi, 2]) < 1e-9
    assert lateral.sum() > 0
    # lateral contacts join equal potentials: no current across them. Every column has the same z
    # values to the bit, so the same G: the lateral drops are the solve's rounding, 2 x 64 EPS of
    # the span, against a column contact's drop span / 7: 2e-13 (measured 3e-15)
    assert np.max(np.abs(st.current[lateral])) < 1e-12 * np.max(np.abs(st.current))


def test_current_electrode_gives_V_equal_IR_and_exact_balance():
    I = 2.5e-3
    scene, R = gallery.chain(n=7, lid_current=I)
    res = solve(scene)
    v_floor, i_floor = res.state.mesh("floor")
    v_lid, i_lid = res.state.mesh("lid")
    assert v_lid == pytest.approx(I * R, rel=GEOMETRY_RTOL)
    assert i_lid == I
    # the Kirchhoff sum of the lid's contacts meets the prescribed current: its row is that
    # balance, solved to 64 EPS of the span per potential, 2 of them across a wall contact whose
    # drop is span / (R G_wall) = span / 8: 2.3e-13 (measured 4e-16); the floor's sum alike
    assert res.state.mesh_current_kirchhoff[1] == pytest.approx(I, rel=1e-12)
    assert i_floor == pytest.approx(-I, rel=1e-12)
    assert probes.electric_resistance(res.state, "lid", "floor") == pytest.approx(
        R, rel=GEOMETRY_RTOL)


def test_zero_current_electrode_bridges_two_spheres():
    scene, R = gallery.zero_current_bridge()
    res = solve(scene)
    st = res.state
    v, i = st.mesh("bridge")
    assert i == 0.0
    # the bridge's balance: two contact currents +-I, each to 2 x 64 EPS of the span against its
    # drop span / 4: 1.1e-13 of I (measured 3e-16)
    assert st.mesh_current_kirchhoff[1] == pytest.approx(0.0, abs=1e-12 * abs(st.mesh_current[2]))
    # symmetric: half the lid voltage, to the contacts' geometric rounding (positions <= 2e-3 m
    # against 1 um overlaps: 3e-13 of each G) and the solve's 64 EPS; measured 4e-16
    assert v == pytest.approx(0.5, rel=1e-12)
    assert probes.electric_resistance(st, "lid", "floor") == pytest.approx(R, rel=GEOMETRY_RTOL)


def test_multisphere_body_is_one_node():
    scene, R = gallery.multisphere_dumbbell()
    res = solve(scene)
    assert res.network.n_nodes == 1
    assert res.electric_resistance == pytest.approx(R, rel=GEOMETRY_RTOL)
    # G_floor / (G_floor + G_lid), two 1 um wall overlaps from positions <= 2.2e-3 m: 3e-13 each
    assert res.particle_potential[0] == res.particle_potential[1] == pytest.approx(0.5, rel=1e-12)


def test_floating_clusters_are_nan_with_zero_current():
    scene, R = gallery.chain(n=5)
    x = scene.particles.x
    r = scene.particles.radius[0]
    # a touching triplet far to the side and a single sphere: two floating clusters
    off = np.array([[10 * r, 0, 3 * r], [10 * r + 1.99 * r, 0, 3 * r], [10 * r + 3.98 * r, 0, 3 * r],
                    [-10 * r, 0, 3 * r]])
    scene = gallery.make_scene(np.vstack([x, off]), r, meshes=scene.meshes)
    res = solve(scene)
    st = res.state
    assert st.floating_nodes == 4 and st.floating_clusters == 2
    assert np.isnan(res.particle_potential[5:]).all()
    assert np.isfinite(res.particle_potential[:5]).all()
    floating_edges = (res.network.pi >= 5)
    assert floating_edges.sum() == 2 and np.all(st.current[floating_edges] == 0.0)
    assert res.electric_resistance == pytest.approx(R, rel=GEOMETRY_RTOL)


def test_unsolvable_current_electrode_is_refused_with_its_name():
    scene, _ = gallery.chain(n=3, lid_current=1e-3)
    scene.particles.x[:, 0] += 1.0  # the chain leaves both plates: nothing touches the lid
    with pytest.raises(SetupError, match="'lid'.*1e-03 A|'lid' \\(0.001 A\\)"):
        solve(scene)


def test_power_balance_and_current_balance_on_a_polydisperse_packing():
    scene = gallery.fcc_bed(1500, polydisperse=0.02, jitter=2e-6, seed=3,
                            enable_electric_heating=True)
    res = solve(scene)
    st = res.state
    R_I2 = float(np.sum(st.current ** 2 / res.network.G) + np.sum(st.wall_current ** 2
                                                                  / res.network.wG))
    VI = float(np.nansum(st.mesh_voltage * st.mesh_current))
    # sum I^2 / G and Tellegen's sum G dV^2 (= V I): n positive terms, the same up to 3 roundings
    # each, summed in other orders: (n + 3) EPS at worst, n = 4024 + 170 contacts (measured 0)
    sums = (len(res.network.G) + len(res.network.wG) + 3) * EPS
    assert R_I2 == pytest.approx(VI, rel=sums)
    # the Kirchhoff sums at the plates: 64 EPS of the span per potential times R sum G_wall (the
    # bed's resistance over its plate contacts', < 100): < 3e-12 (measured 0)
    assert st.current_balance < 1e-10 and st.power_balance < 1e-10
    # beta = 1: heat equals the power, and every watt lands on a particle (the same terms, halved
    # and regrouped by particle)
    assert res.heating_power == pytest.approx(VI, rel=sums)
    assert res.particle_heat.sum() == pytest.approx(res.heating_power, rel=sums)


def test_heating_split_half_to_each_particle_all_to_the_particle_at_a_mesh():
    scene, _ = gallery.chain(n=3, beta=0.7, enable_electric_heating=True)
    res = solve(scene)
    net, st = res.network, res.state
    P_pair = 0.7 * st.current ** 2 / net.G
    P_wall = 0.7 * st.wall_current ** 2 / net.wG
    q = res.particle_heat
    # sphere 0: half of the contact 0-1 and all of the floor contact
    w0 = P_wall[net.wp == 0].sum()
    # 0.7 I^2 / G with I = G dV against the code's beta G dV^2: ~4 roundings each, halved and summed
    # (2 more): positive terms, so relative (measured 0)
    assert q[0] == pytest.approx(0.5 * P_pair[0] + w0, rel=roundings(12))
    assert q[1] == pytest.approx(0.5 * P_pair[0] + 0.5 * P_pair[1], rel=roundings(12))


def test_no_heating_arrays_without_heating():
    scene, _ = gallery.chain(n=3)
    res = solve(scene)
    assert res.particle_heat is None and res.heating_power is None


@pytest.mark.parametrize("contrast", [1e10, 1e12])
def test_high_contrast_packing_auto_and_amg_agree_with_direct(contrast):
    scene = gallery.fcc_bed(2500, contrast=contrast, fraction_b=0.3, seed=5)
    ref = solve(scene, "direct").state.potential
    for method in ("auto", "cg_amg"):
        pot = solve(scene, method).state.potential
        # the stop, TOL of the 1 V span on max|z|, which AMG's z is of the error to 1 / (1 - rho)
        # = 2.5 (test_amg): 2.5e-7 V, 1e-6 V that with a factor 4 for these beds' cycle (measured
        # 7.6e-8 V; auto factors them: 0)
        assert np.nanmax(np.abs(pot - ref)) < 1e-6


def test_high_contrast_blob_weakly_linked_is_solved_to_1e_6():
    """A highly conductive blob in a resistive bed: its uniform shift is the mode that fools the
    relative residual; CG-AMG stopping on its error estimate must still be within 1e-6 V."""
    scene = gallery.fcc_bed(3000, seed=2)
    c = scene.particles.x.mean(axis=0)
    blob = np.linalg.norm(scene.particles.x - c, axis=1) < 4e-3  # a selection: the blob [m]
    scene.materials.append(gallery.copper("b", rho=gallery.RHO_CU / 1e12))
    scene.interactions = []
    scene.particles.material = np.where(blob, "b", "copper").astype(object)
    scene = gallery.make_scene(scene.particles.x, scene.particles.radius, meshes=scene.meshes,
                               materials=scene.materials, material=scene.particles.material)
    ref = solve(scene, "direct").state.potential
    st = solve(scene, "cg_amg").state
    assert np.nanmax(np.abs(st.potential - ref)) < 1e-6  # as in the test above
    # the blob is an equipotential: its own resistance is 1e-12 of the bed's, its drop ~1e-12 V
    assert np.ptp(ref[blob[np.arange(len(blob))]]) < 1e-6


def test_vanishing_contacts_carry_no_current_and_do_not_join_clusters():
    # G = 0 edges (zero area) must not connect; the sphere they hang on stays floating
    net = ContactNetwork.from_edges(3, ["floor", "lid"], ni=[0, 1], nj=[1, 2], G=[1.0, 0.0],
                                    wn=[0, 1], wm=[0, 1], wG=[2.0, 3.0])
    st = ElectricSystem(net, ["voltage", "voltage"]).solve([0.0, 1.0])
    assert st.floating_nodes == 1 and np.isnan(st.potential[2])
    # series 1/2 + 1/1 + 1/3 Ohm: two unknowns refined to 64 EPS of the span against drops >= 0.18 V
    # (8e-14), a 3-term Tellegen sum and the formula's 4 roundings (measured 1 ulp)
    assert st.mesh_current[1] == pytest.approx(1.0 / (0.5 + 1.0 + 1.0 / 3.0), rel=1e-12)


def test_tiny_and_huge_conductances_in_series():
    G = np.array([1e-6, 1e6, 1e-6, 1e6])
    net = ContactNetwork.from_edges(4, ["a", "b"], ni=[0, 1, 2], nj=[1, 2, 3], G=G[1:],
                                    wn=[0, 3], wm=[0, 1], wG=[G[0], 1.0])
    st = ElectricSystem(net, ["voltage", "voltage"]).solve([1.0, 0.0])
    R = 1 / G[0] + 1 / G[1] + 1 / G[2] + 1 / G[3] + 1.0
    # the two 0.5 V drops across the 1e-6 S contacts carry the current (the 1e6 S ones are
    # contracted in Tellegen's sum): 64 EPS of the span against 0.5 V, 3e-14 (measured 0)
    assert st.mesh_current[0] == pytest.approx(1.0 / R, rel=1e-12)


def test_no_voltage_electrode_is_an_error():
    net = ContactNetwork.from_edges(1, ["a", "b"], ni=[], nj=[], G=[], wn=[0, 0], wm=[0, 1],
                                    wG=[1.0, 1.0])
    with pytest.raises(SetupError, match="no voltage electrode"):
        ElectricSystem(net, ["current", "current"])


def test_warm_start_from_previous_solution_takes_fewer_iterations():
    scene = gallery.fcc_bed(2000, seed=4)
    net = build_network(scene)
    system = ElectricSystem(net, ["voltage", "voltage"], solver="cg_amg", tol=1e-9)  # a setting
    first = system.solve([0.0, 1.0])
    again = system.solve([0.0, 1.0])  # warm-started from the first solution
    assert again.iterations < first.iterations
    scaled = system.solve([0.0, 2.0])
    # each solve's error: 2.5 x tol x its span (AMG's z to the error, test_amg): 2 x 2.5e-9 V for
    # the first, doubled, and 5e-9 V for the second (measured 4.7e-10 V)
    assert np.allclose(scaled.potential, 2 * first.potential, rtol=0, atol=2 * 2.5e-9 + 5e-9)


def test_components_kernel_matches_scipy():
    rng = np.random.default_rng(0)
    n = 300
    eu, ev = rng.integers(0, n, 250), rng.integers(0, n, 250)
    g = rng.random(250) * (rng.random(250) > 0.2)
    a = components(n, eu, ev, g)
    b = components_reference(n, eu, ev, g)
    # same partition: the map label_a -> label_b is one-to-one
    pairs = set(zip(a.tolist(), b.tolist()))
    assert len(pairs) == len(set(a.tolist())) == len(set(b.tolist()))


def test_grounded_components_matches_the_reference_partition():
    """Floating clusters and grounded nodes from the kernel equal those of scipy's components on
    a random network with open (G = 0) contacts, a zero-current electrode and an electrode that
    touches nothing (alone in its component: no cluster)."""
    rng = np.random.default_rng(3)
    n, k, kw = 400, 330, 40
    ni, nj = rng.integers(0, n, k), rng.integers(0, n, k)
    G = rng.random(k) * (rng.random(k) > 0.2)
    wn, wm = rng.integers(0, n, kw), rng.integers(0, 2, kw)
    net = ContactNetwork.from_edges(n, ["floor", "lid", "probe", "loose"], ni=ni, nj=nj, G=G,
                                    wn=np.r_[wn, 5], wm=np.r_[wm, 2], wG=np.r_[rng.random(kw), 1.0])
    is_v = np.array([True, True, False, False])
    labels, grounded, n_floating = grounded_components(net, is_v)
    N = n
    ref = components_reference(N + 4, np.r_[net.ni, net.wn], np.r_[net.nj, N + net.wm],
                               np.r_[net.G, net.wG])
    assert len(set(zip(labels.tolist(), ref.tolist()))) == len(set(ref.tolist()))
    grounded_ref = np.isin(ref, ref[N + np.flatnonzero(is_v)])
    assert np.array_equal(grounded, grounded_ref)
    assert n_floating == len(np.unique(ref[:N][~grounded_ref[:N]])) > 0
    assert not grounded[N + 3]  # the loose electrode: floating, but not counted as a cluster
    system = ElectricSystem(net, ["voltage", "voltage", "current", "current"])
    assert system.floating_clusters == n_floating
    assert system.floating_nodes == int((~grounded[:N]).sum())


def test_solve_warm_starts_from_the_public_solution_and_keeps_its_solver():
    scene, R = gallery.chain(n=5)
    system = ElectricSystem(build_network(scene), ["voltage", "voltage"], solver="direct")
    assert system.solver is None and system.solution is None
    st = system.solve([0.0, 1.0])
    assert system.solver.name == "direct" and system.solution.shape == (system.n_unknowns,)
    # state_from on the solution reproduces the solve's own state and checks
    again = system.state_from(system.solution, system.check_values([0.0, 1.0]),
                              SolveInfo("direct", iterations=1), st.span)
    assert np.array_equal(again.potential, st.potential) and again.residual == st.residual
    assert again.power_balance == st.power_balance and again.current_balance == st.current_balance
    with pytest.raises(SetupError, match="not finite"):
        system.check_values([0.0, np.inf])
    assert system.span([0.0, 1.0]) == 1.0


def test_current_driven_span_is_the_drop_of_the_currents():
    """Equal voltages (one voltage electrode): the span is the drop the current causes across
    its own contacts, and after the solve at least the spread of the potentials."""
    I = 2e-3
    scene, R = gallery.chain(n=4, lid_current=I)
    net = build_network(scene)
    system = ElectricSystem(net, ["voltage", "current"])
    g_lid = net.wG[net.wm == 1].sum()
    assert system.span([0.0, I]) == pytest.approx(I / g_lid, rel=roundings(4))  # a sum and I / g
    st = system.solve([0.0, I])
    assert st.span == pytest.approx(I * R, rel=GEOMETRY_RTOL)
    assert system.span([0.0, 0.0]) == 1.0  # nothing driven: 1 V, the scale of an absolute error


def test_electrode_values_change_without_reassembly_linearly():
    scene, R = gallery.chain(n=4)
    sim = Simulation(scene)
    r1 = sim.solve([0.0, 1.0])
    A = sim.system.A
    r2 = sim.solve([0.0, -3.0])
    assert sim.system.A is A
    # two solves by one factorisation, each to 64 EPS of its span per potential, against the
    # contacts' drops span / 5: 2 x 64 x 5 EPS/2 = 7e-14 (measured 4e-16)
    assert r2.state.mesh_current[1] == pytest.approx(-3.0 * r1.state.mesh_current[1], rel=1e-12)
    assert math.isclose(r2.electric_resistance, R, rel_tol=GEOMETRY_RTOL)


def test_verbose_full_output_logs_each_iteration():
    scene = gallery.fcc_bed(800, seed=6, verbose=True, hypre_full_output=True, solver="cg_jacobi")
    lines = []
    Simulation(scene, log=lines.append).solve()
    its = [s for s in lines if s.strip().startswith("iteration")]
    assert lines[0].startswith("electrics: cg_jacobi") and len(its) > 5
    # the logged error estimates fall to the tolerance
    assert float(its[-1].split("=")[-1]) <= scene.conductivity.hypre_convergence_tolerance


@pytest.mark.slow
def test_million_particle_network_auto_solve_certified():
    scene = gallery.fcc_bed(1_000_000, seed=1)
    res = Simulation(scene).solve()
    st = res.state
    assert st.n_unknowns > 990_000 and st.method == "cg_amg"
    # current balance: first order in the potentials' error, TOL x R sum G_wall (the bed's depth,
    # ~100 contacts); power balance: the bookkeeping, pairwise sums over 6e6 contacts (log2(n) EPS)
    # and phi . r at the stop, second order
    assert st.current_balance < 1e-5 and st.power_balance < 1e-9
    # the bed is a near-uniform conductor: potentials rise monotonically with height on average
    z = scene.particles.x[:, 2]
    layers = np.digitize(z, np.linspace(z.min(), z.max(), 11))
    means = [np.nanmean(res.particle_potential[layers == k]) for k in range(1, 11)]
    assert np.all(np.diff(means) > 0)


def test_solve_system_no_builds_the_network_but_solves_nothing():
    scene, _ = gallery.chain(n=3, solve_system=False, enable_electric_heating=True)
    sim = Simulation(scene)
    assert sim.solve() is None
    assert sim.network is not None and len(sim.network.G) == 2 and sim.system.solver is None
    sim.set_solve_system(True)  # switched on (the seed's modify_command): solved
    assert sim.solves == 1 and sim.result.heating_power > 0


@pytest.mark.parametrize("g_small", [1e-6, 1e-30, 1e-300])
def test_near_zero_contact_inside_the_bed_gives_exact_mesh_currents(g_small):
    """floor - 1e4 S - n0 - g_small - n1 - 1e4 S - n2 - 1e4 S - lid: the tiny contact takes the
    whole volt; every mesh contact's drop is below eps V, so Kirchhoff sums at the meshes and the
    power P/dV have no correct digit. Tellegen's sum with rounding-level contacts contracted is
    exact (the validation suite's hard case)."""
    net = ContactNetwork.from_edges(3, ["floor", "lid"], ni=[0, 1], nj=[1, 2],
                                    G=[g_small, 1e4], wn=[0, 2], wm=[0, 1], wG=[1e4, 1e4])
    st = ElectricSystem(net, ["voltage", "voltage"]).solve([0.0, 1.0])
    I = 1.0 / math.fsum([1e-4, 1.0 / g_small, 1e-4, 1e-4])
    # the whole volt across g_small, solved to 64 EPS of the span (1.4e-14), times g_small (1
    # rounding) over the span: 7x that margin (measured 2 ulp)
    assert st.mesh_current[1] == pytest.approx(I, rel=1e-13)
    assert st.mesh_current[0] == pytest.approx(-I, rel=1e-13)


def test_no_path_between_two_electrodes_gives_exactly_zero_current_with_cg():
    """A bed on the floor (1 V) whose lid (0 V) has been lifted off it: an iterative solve leaves
    the bed's potentials ~1e-4 V off 1 V, which must not read as a current through a bed that has
    no path from electrode to electrode."""
    scene = gallery.fcc_bed(800, seed=9)
    scene.meshes[0].voltage, scene.meshes[1].voltage = 1.0, 0.0
    scene.meshes[1].triangles = scene.meshes[1].triangles + np.array([0.0, 0.0, 1e-3])
    scene.conductivity.hypre_convergence_tolerance = 1e-3  # a setting: a loose stop
    res = solve(scene, "cg_jacobi")
    assert np.nanmax(np.abs(res.particle_potential - 1.0)) > 1e-9  # not converged to rounding
    assert np.all(res.state.mesh_current == 0.0)
    assert math.isinf(res.electric_resistance)
