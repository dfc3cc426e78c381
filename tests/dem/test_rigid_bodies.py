"""Rigid multisphere bodies in the built-in DEM (dem/rigid_bodies.py): mass properties against
analytic cases, a free body's conserved quantities and its motion against Euler's equations, a
dumbbell's weight on a plate, the electric node of a body, template insertion and a restart."""

import math
import warnings

import numpy as np
import pytest
from scipy.integrate import quad, solve_ivp

from granucond_fmu import gallery
from granucond_fmu.dem.engine import DEM, DEMSettings
from granucond_fmu.dem.rigid_bodies import body_forces_reference, rotation_matrix
from granucond_fmu.geometry.multisphere import bounding_spheres, mass_properties, principal_frame
from granucond_fmu.errors import SceneError
from granucond_fmu.io.state_file import Reader
from granucond_fmu.network.build import build_network
from granucond_fmu.scene.toml import parse_scene
from granucond_fmu.simulation import Simulation

R0 = 0.5e-3
RHO = 8900.0


def _scene(x, r, body, meshes=None, **kw):
    meshes = meshes or [gallery.plate_mesh("floor", -20 * R0, 40 * R0, voltage=0.0),
                        gallery.plate_mesh("lid", 20 * R0, 40 * R0, voltage=1.0)]
    return gallery.make_scene(np.asarray(x, float), r, meshes=meshes, body=np.asarray(body), **kw)


def _dem(scene, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # a free body may step above the contacts' stable limit
        return DEM(scene, DEMSettings(**kw))


# --- mass properties ----------------------------------------------------------------------------

def test_mass_properties_of_separate_spheres_are_exact():
    c = np.array([[0.0, 0.0, 0.0], [2.0e-3, 0.5e-3, -0.3e-3]])
    r = np.array([0.5e-3, 0.3e-3])
    m, com, inertia = mass_properties(c, r, RHO)
    mk = RHO * 4 / 3 * np.pi * r ** 3
    com_ref = (mk @ c) / mk.sum()
    ref = np.zeros((3, 3))
    for k in range(2):
        a = c[k] - com_ref
        ref += 0.4 * mk[k] * r[k] ** 2 * np.eye(3) + mk[k] * (a @ a * np.eye(3) - np.outer(a, a))
    assert m == pytest.approx(mk.sum(), rel=1e-14)
    np.testing.assert_allclose(com, com_ref, rtol=0, atol=1e-18)
    np.testing.assert_allclose(inertia, ref, rtol=0, atol=1e-12 * np.abs(ref).max())


def _union_of_two_reference(r, d):
    """Volume, centre (on the axis) and axial / transverse moments per unit density of two spheres
    of radius r at (0, 0, 0) and (0, 0, d), by exact slices dz of radius rho(z) (quad)."""
    def rho2(z):
        return max(r * r - z * z, r * r - (z - d) ** 2, 0.0)

    pts = [0.5 * d]
    vol = quad(lambda z: np.pi * rho2(z), -r, d + r, points=pts, epsabs=0, epsrel=1e-13)[0]
    zc = quad(lambda z: np.pi * rho2(z) * z, -r, d + r, points=pts, epsabs=0,
              epsrel=1e-13)[0] / vol
    axial = quad(lambda z: 0.5 * np.pi * rho2(z) ** 2, -r, d + r, points=pts, epsabs=0,
                 epsrel=1e-13)[0]
    trans = quad(lambda z: np.pi * rho2(z) * (z - zc) ** 2 + 0.25 * np.pi * rho2(z) ** 2, -r,
                 d + r, points=pts, epsabs=0, epsrel=1e-13)[0]
    return vol, zc, axial, trans


def test_two_sphere_union_reference_is_the_lens():
    for d in (0.3 * R0, R0, 1.5 * R0):
        lens = np.pi * (4 * R0 + d) * (2 * R0 - d) ** 2 / 12
        vol = _union_of_two_reference(R0, d)[0]
        assert abs(vol / (2 * 4 / 3 * np.pi * R0 ** 3 - lens) - 1) < 1e-12


@pytest.mark.parametrize("d", [0.3 * R0, R0, 1.5 * R0, 1.9 * R0])
@pytest.mark.parametrize("axis", [(0, 0, 1), (1, 0, 0), (0.3, 0.4, math.sqrt(0.75))])
def test_mass_properties_of_overlapping_spheres_count_the_lens_once(d, axis):
    """Two spheres r at distance d along an axis: mass within 1e-5 and principal moments within
    3e-5 of the exact slices (measured at most 6e-6 and 1.8e-5); without counting the lens once
    the mass would be off by the lens (2e-2 to 0.7)."""
    c = np.array([[0.0, 0.0, 0.0], np.array(axis) * d]) + 1e-3
    m, com, inertia = mass_properties(c, [R0, R0], RHO)
    vol, zc, axial, trans = _union_of_two_reference(R0, d)
    assert abs(m / RHO / vol - 1) < 1e-5
    np.testing.assert_allclose(com, 1e-3 + np.array(axis) * zc, rtol=0, atol=1e-5 * R0)
    ev, R = principal_frame(inertia)
    assert abs(ev[0] / RHO / axial - 1) < 3e-5
    assert abs(ev[1] / RHO / trans - 1) < 3e-5 and abs(ev[2] / RHO / trans - 1) < 3e-5
    assert abs(abs(R[:, 0] @ np.array(axis)) - 1) < 1e-9  # the axis of symmetry is principal


def test_rigid_copies_reuse_their_mass_properties():
    """Two turned copies of one asymmetric body: the second takes the first's properties turned
    (Kabsch); they agree with its own integration to the quadrature error (the first copy's
    error is in both)."""
    c = np.array([[0, 0, 0], [0.7e-3, 0, 0], [0.2e-3, 0.6e-3, 0.1e-3]])
    rad = np.array([R0, 0.7 * R0, 0.4 * R0])
    th = 0.7
    Rz = np.array([[math.cos(th), -math.sin(th), 0], [math.sin(th), math.cos(th), 0], [0, 0, 1]])
    c2 = c @ Rz.T + 4e-3
    dem = _dem(_scene(np.vstack([c, c2]), np.r_[rad, rad], [0, 0, 0, 1, 1, 1]))
    m, com, inertia = mass_properties(c2, rad, RHO)
    assert dem.rb.M[1] == dem.rb.M[0]
    assert abs(dem.rb.M[1] / m - 1) < 1e-5
    np.testing.assert_allclose(dem.rb.X[1], com, atol=1e-5 * R0)
    np.testing.assert_allclose(dem.rb.Ip[1], principal_frame(inertia)[0], rtol=3e-5)


def test_bounding_spheres_exact_cases():
    # two unequal spheres; a triangle and a tetrahedron of equal spheres (centre at the centroid)
    a, r = 1.2e-3, 0.4e-3
    tri = np.array([[0, 0, 0], [a, 0, 0], [a / 2, a * math.sqrt(3) / 2, 0]])
    tet = a / math.sqrt(8) * np.array([[1, 1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1]])
    x = np.vstack([[[0, 0, 0], [1e-3, 0, 0]], tri + 5e-3, tet - 5e-3])
    rad = np.r_[0.5e-3, 0.2e-3, np.full(3, r), np.full(4, r)]
    body = np.r_[0, 0, 1, 1, 1, 2, 2, 2, 2]
    C, R = bounding_spheres(x, rad, body)
    np.testing.assert_allclose(C[0], [(1e-3 + 0.2e-3 - 0.5e-3) / 2, 0, 0], atol=1e-15)
    assert R[0] == pytest.approx((1e-3 + 0.2e-3 + 0.5e-3) / 2, rel=1e-14)
    np.testing.assert_allclose(C[1], tri.mean(0) + 5e-3, atol=1e-7 * r)
    assert R[1] == pytest.approx(a / math.sqrt(3) + r, rel=1e-9)
    np.testing.assert_allclose(C[2], -5e-3 * np.ones(3), atol=1e-7 * r)
    assert R[2] == pytest.approx(a * math.sqrt(3 / 8) + r, rel=1e-9)


def test_bounding_spheres_of_rigid_copies_agree_with_their_own_solve():
    """A turned and moved copy of a tetrahedral clump takes the first one's ball turned (Kabsch):
    the same centre as its own SLSQP solve to 1e-7 of the radius, the same radius to 1e-10."""
    a, r = 1.0e-3, 0.4e-3
    tet = a / math.sqrt(8) * np.array([[1, 1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1.3]])
    rad = np.array([r, 0.8 * r, r, 0.6 * r])
    th = 1.1
    rot = np.array([[1, 0, 0], [0, math.cos(th), -math.sin(th)], [0, math.sin(th), math.cos(th)]])
    copy = tet @ rot.T + 7e-3
    C, R = bounding_spheres(np.vstack([tet, copy]), np.r_[rad, rad], np.repeat([0, 1], 4))
    C1, R1 = bounding_spheres(copy, rad, np.zeros(4, np.int64))
    np.testing.assert_allclose(C[1], C1[0], rtol=0, atol=1e-7 * R1[0])
    assert abs(R[1] / R1[0] - 1) < 1e-10
    assert np.all(np.linalg.norm(copy - C[1], axis=1) + rad <= R[1] * (1 + 1e-9))


# --- motion ---------------------------------------------------------------------------------------

def _tumbler():
    """An asymmetric body of three unequal overlapping spheres, no gravity, no contacts."""
    x = np.array([[0, 0, 0], [1.3e-3, 0, 0], [0.2e-3, 0.9e-3, 0.1e-3]])
    rad = np.array([R0, 0.7 * R0, 0.4 * R0])
    return _dem(_scene(x, rad, [3, 3, 3]), timestep=2e-6, gravity=(0, 0, 0))


def test_free_body_conserves_energy_and_angular_momentum():
    """1e4 NO_SQUISH steps of a tumbling asymmetric body (about 3 turns): energy to 1e-6 (it
    holds to 7e-10), angular momentum to round-off, member distances rigid."""
    dem = _tumbler()
    dem.set_body_velocities([[0.01, 0.0, 0.0]], [[300.0, 500.0, -800.0]])
    x0 = dem.positions()
    E0, L0 = dem.kinetic_energy(), dem.rb.angular_momentum()
    dem.step(10000)
    E1, L1 = dem.kinetic_energy(), dem.rb.angular_momentum()
    assert abs(E1 / E0 - 1) < 1e-6
    assert np.abs(L1 - L0).max() < 1e-12 * np.linalg.norm(L0)
    x1 = dem.positions()
    for a, b in ((0, 1), (0, 2), (1, 2)):
        assert np.linalg.norm(x1[a] - x1[b]) == pytest.approx(np.linalg.norm(x0[a] - x0[b]),
                                                              rel=1e-12)
    assert np.linalg.norm(x1[0] - x0[0]) > 1e-3 * R0  # it did turn and move


def test_free_body_follows_eulers_equations():
    """The orientation after 2000 steps against Euler's equations and q' = q (x) (0, w_b) / 2
    integrated by RK45 at rtol 1e-11: the body's principal axes agree to 1e-5 rad."""
    dem = _tumbler()
    W0 = np.array([300.0, 500.0, -800.0])
    dem.set_body_velocities([[0.0, 0.0, 0.0]], [W0])
    q0 = dem.rb.q[0].copy()
    Ip = dem.rb.Ip[0].copy()
    n, dt = 2000, dem.dt
    dem.step(n)

    def rhs(t, y):
        q, w = y[:4], y[4:]
        dq = 0.5 * np.array([-q[1] * w[0] - q[2] * w[1] - q[3] * w[2],
                             q[0] * w[0] + q[2] * w[2] - q[3] * w[1],
                             q[0] * w[1] + q[3] * w[0] - q[1] * w[2],
                             q[0] * w[2] + q[1] * w[1] - q[2] * w[0]])
        dw = np.array([(Ip[1] - Ip[2]) * w[1] * w[2] / Ip[0], (Ip[2] - Ip[0]) * w[2] * w[0] / Ip[1],
                       (Ip[0] - Ip[1]) * w[0] * w[1] / Ip[2]])
        return np.r_[dq, dw]

    wb0 = rotation_matrix(*q0).T @ W0
    sol = solve_ivp(rhs, (0, n * dt), np.r_[q0, wb0], rtol=1e-11, atol=1e-13, method="RK45")
    Rref = rotation_matrix(*(sol.y[:4, -1] / np.linalg.norm(sol.y[:4, -1])))
    Rdem = rotation_matrix(*dem.rb.q[0])
    angle = np.arccos(np.clip((np.trace(Rref.T @ Rdem) - 1) / 2, -1, 1))
    turned = np.arccos(np.clip((np.trace(rotation_matrix(*q0).T @ Rdem) - 1) / 2, -1, 1))
    assert turned > 0.5
    assert angle < 1e-5


def test_body_force_reduction_matches_reference():
    """The kernel's sums of member forces and torques onto bodies against the numpy reference."""
    rng = np.random.default_rng(3)
    x = np.array([[0, 0, 0], [0.8e-3, 0, 0], [5e-3, 0, 0], [5e-3, 0.7e-3, 0.2e-3], [-5e-3, 0, 0]])
    dem = _dem(_scene(x, R0, [0, 0, 1, 1, 2]), gravity=(0.3, -2.0, -9.81))
    _, _, s, *_ = dem.kernel_arguments()
    b = dem.rb.arrays(dem.sb, dem.dref)  # the Bodies tuple the step loop takes
    s.fbuf[:] = rng.normal(size=s.fbuf.shape)
    s.tbuf[:] = rng.normal(size=s.tbuf.shape) * 1e-3
    from granucond_fmu.dem.rigid_bodies import body_forces

    fsum, tsum = s.fbuf.sum(0), s.tbuf.sum(0)
    body_forces(b, s)
    F, T = body_forces_reference(b.sb, s.x, fsum, tsum, b.X, b.M, dem.g)
    assert not s.fbuf.any() and not s.tbuf.any()  # read and zeroed, as the pair kernels expect
    np.testing.assert_allclose(b.F, F, rtol=1e-13, atol=1e-15)
    np.testing.assert_allclose(b.T, T, rtol=1e-13, atol=1e-18)


def test_spheres_of_one_body_do_not_interact():
    """Overlapping members (d = 1.2 r): no pair in the list, and at rest without gravity the body
    stays at rest (a sphere pair overlapping so much would fly apart)."""
    x = np.array([[0, 0, 0], [1.2 * R0, 0, 0], [3.4 * R0, 0, 0]])
    dem = _dem(_scene(x, R0, [0, 0, 1]), gravity=(0, 0, 0))
    assert len(dem.pi) == 1 and dem.sb[dem.pi[0]] != dem.sb[dem.pj[0]]  # only the two bodies
    dem.step(200)
    assert dem.kinetic_energy() == 0.0
    np.testing.assert_allclose(dem.positions(), x, rtol=0, atol=1e-15 * R0)


def test_dumbbell_settles_with_its_weight_on_the_plate():
    """A dumbbell of two overlapping spheres (d = 1.51 r) dropped tilted onto a plate comes to rest
    on both spheres: the plate carries M g (M with the lens counted once) to 1e-6, and each
    sphere's overlap is Hertz's for M g / 2."""
    r = R0
    x = np.array([[0, 0, r + 0.05e-3], [1.5 * r, 0, r + 0.15e-3]])
    meshes = [gallery.plate_mesh("floor", 0.0, 10 * r, voltage=0.0),
              gallery.plate_mesh("lid", 20 * r, 10 * r, voltage=1.0)]
    dem = _dem(_scene(x, r, [0, 0], meshes=meshes))
    dem.step(400000)
    d = np.linalg.norm(x[1] - x[0])
    M = RHO * (2 * 4 / 3 * np.pi * r ** 3 - np.pi * (4 * r + d) * (2 * r - d) ** 2 / 12)
    assert dem.rb.M[0] == pytest.approx(M, rel=1e-5)
    g = 9.81
    assert dem.kinetic_energy() < 1e-20
    F = dem.mesh_force("floor")
    assert F[2] == pytest.approx(-dem.rb.M[0] * g, rel=1e-6)
    assert abs(F[0]) < 1e-9 * M * g and abs(F[1]) < 1e-9 * M * g
    cu = gallery.copper()
    Es = cu.youngsModulus / (2 * (1 - cu.poissonsRatio ** 2))
    delta = (3 * dem.rb.M[0] * g / 2 / (4 * Es * math.sqrt(r))) ** (2 / 3)
    np.testing.assert_allclose(r - dem.positions()[:, 2], delta, rtol=1e-3)


# --- electrics ----------------------------------------------------------------------------------

def _dumbbell_chain(k, r=R0, gap=0.2e-3, delta=1e-6, **kw):
    """k vertical dumbbells (two spheres r, a gap between them) stacked into a column: each body
    touches the next sphere to sphere with overlap delta, the floor and the lid likewise."""
    z, zs = r - delta, []
    for b in range(k):
        zs += [z, z + 2 * r + gap]
        z += 4 * r + gap - delta
    x = np.column_stack([np.zeros(2 * k), np.zeros(2 * k), zs])
    meshes = [gallery.plate_mesh("floor", 0.0, 4 * r, voltage=0.0),
              gallery.plate_mesh("lid", zs[-1] + r - delta, 4 * r, voltage=1.0)]
    return _scene(x, r, np.repeat(np.arange(k), 2), meshes=meshes, **kw)


def test_body_node_is_the_bounding_sphere_centre():
    """The electric node of a body sits at the centre of its bounding sphere (the seed): for two
    unequal spheres on a diagonal it lies on their axis at (d + r2 - r1)/2 from the first centre,
    where the centre of their bounding box does not; for three equal spheres at the centroid."""
    r1, r2, d = R0, 0.4 * R0, 1.2e-3
    u = np.array([1.0, 1.0, 0.0]) / math.sqrt(2)
    a = 1.2e-3
    tri = np.array([[0, 0, 0], [a, 0, 0], [a / 2, a * math.sqrt(3) / 2, 0]]) + [5e-3, 0, 0]
    x = np.vstack([[0, 0, 0], d * u, tri])
    scene = _scene(x, np.r_[r1, r2, R0, R0, R0], [4, 4, 9, 9, 9])
    net = build_network(scene)
    np.testing.assert_allclose(net.node_pos[0], (d + r2 - r1) / 2 * u, rtol=0, atol=1e-15)
    box_centre = 0.5 * (np.minimum(x[0] - r1, x[1] - r2) + np.maximum(x[0] + r1, x[1] + r2))
    assert np.linalg.norm(box_centre - net.node_pos[0]) > 0.05 * R0
    np.testing.assert_allclose(net.node_pos[1], tri.mean(0), rtol=0, atol=1e-7 * R0)


@pytest.mark.parametrize("central", [False, True])
def test_chain_of_dumbbells_conducts_through_the_bodies(central):
    """Spheres of one body do not touch, yet the body is one node at its bounding-sphere centre:
    R = 2 / G_wall + (k - 1) / G_pair. With use_central_distance the wire of a contact runs from
    the body nodes to the contact point (the seed): l = 2 (2r + g/2 - delta/2) for a pair,
    2r + g/2 - delta for a wall (alpha = 1, rho of copper). The DEM's own contacts give the same
    network as the static search."""
    k, r, gap, delta = 4, R0, 0.2e-3, 1e-6
    scene = _dumbbell_chain(k, r, gap, delta, use_central_distance=central)
    rho = gallery.RHO_CU
    a_pair = np.pi * (r * r - (r - delta / 2) ** 2)  # overlap circle of two equal spheres
    a_wall = np.pi * (r * r - (r - delta) ** 2)
    if central:
        l_pair, l_wall = 2 * (2 * r + gap / 2 - delta / 2), 2 * r + gap / 2 - delta
    else:
        l_pair, l_wall = math.sqrt(a_pair / np.pi), math.sqrt(a_wall / np.pi)
    R_ref = 2 * l_wall * rho / a_wall + (k - 1) * l_pair * rho / a_pair
    res = Simulation(scene).solve()
    assert res.network.n_nodes == k
    np.testing.assert_allclose(res.network.node_pos[:, 2],
                               scene.particles.x[::2, 2] + r + gap / 2, rtol=1e-14)
    assert res.electric_resistance == pytest.approx(R_ref, rel=1e-6)
    dem = _dem(scene, gravity=(0, 0, 0))
    pairs, walls = dem.contacts()
    net = build_network(scene, pairs, walls)
    G = Simulation(scene).solve().network.G
    np.testing.assert_allclose(np.sort(net.G), np.sort(G), rtol=1e-12)


# --- scene: [[template]] and [[insertion]] template ---------------------------------------------

TEMPLATE = """
[[template]]
name = "dumbbell"
spheres = [[0.0, 0.0, 0.0, 0.5e-3], [0.0, 0.0, 0.8e-3, 0.5e-3]]
"""


def _poured(n=12, duration=0.002, template="dumbbell", extra=""):
    text = gallery.poured_box_toml(
        n=n, radius_min=0.5e-3, radius_max=0.5e-3, insert_half_width=2.5e-3,
        insert_height=8e-3, die_half_width=3e-3, die_height=10e-3, lid_z=9.5e-3, lid_size=6e-3,
        lid_voltage=1.0, duration=duration, seed=5)
    text = text.replace("distribution = \"uniform\"\nradius_min = 0.0005\nradius_max = 0.0005\n",
                        f"template = \"{template}\"\n").replace(
        "distribution = \"uniform\"\nradius_min = 5e-4\nradius_max = 5e-4\n",
        f"template = \"{template}\"\n")
    assert f'template = "{template}"' in text
    return text + TEMPLATE + extra


def test_template_insertion_makes_rigid_bodies():
    scene = parse_scene(_poured())
    p = scene.particles
    assert len(p.radius) == 24
    b = np.asarray(p.body)
    np.testing.assert_array_equal(np.bincount(b), np.full(12, 2))
    x = np.asarray(p.x)
    for k in range(12):
        m = np.flatnonzero(b == k)
        assert np.linalg.norm(x[m[0]] - x[m[1]]) == pytest.approx(0.8e-3, rel=1e-12)
    # spheres of different bodies do not overlap; orientations differ (random, from the seed)
    d = np.linalg.norm(x[:, None] - x[None], axis=2)
    other = b[:, None] != b[None]
    assert (d[other] >= 1e-3 * (1 - 1e-12)).all()
    axes = x[1::2] - x[::2]
    assert np.ptp(axes[:, 2]) > 1e-4
    np.testing.assert_array_equal(parse_scene(_poured()).particles.x, x)  # reproducible


def test_template_errors_name_the_key():
    with pytest.raises(SceneError) as e:
        parse_scene(_poured(template="dumbell"))
    assert e.value.key == "template" and e.value.value == "dumbell" and "dumbbell" in str(e.value)
    bad = _poured().replace("[0.0, 0.0, 0.8e-3, 0.5e-3]", "[0.0, 0.0, 0.8e-3, -0.5e-3]")
    with pytest.raises(SceneError) as e:
        parse_scene(bad)
    assert e.value.key == "spheres"
    twice = _poured(extra=TEMPLATE)
    with pytest.raises(SceneError) as e:
        parse_scene(twice)
    assert e.value.key == "name"


def test_poured_bodies_restart_continues_bit_for_bit():
    """Dumbbells poured into the die: a Simulation saved at 1 ms and continued gives the same
    sphere positions at 2 ms as the run without a stop."""
    text = _poured(duration=0.002)
    a = Simulation(parse_scene(text))
    a.initialize()
    e0 = a.dem.potential_energy()
    a.advance(0.001)
    blob = a.get_state()
    a.advance(0.002)
    b = Simulation(parse_scene(text))
    b.set_state(blob)
    b.advance(0.002)
    assert a.dem.rb is not None
    np.testing.assert_array_equal(a.dem.positions(), b.dem.positions())
    np.testing.assert_array_equal(a.dem.rb.q, b.dem.rb.q)
    assert a.dem.potential_energy() < e0  # the bodies fell


def test_dem_state_round_trip_restores_the_bodies():
    x = np.array([[0, 0, 0], [1.1 * R0, 0, 0], [0, 3 * R0, 0]])
    scene = _scene(x, R0, [0, 0, 1])
    a = _dem(scene, gravity=(0, 0, 0))
    a.set_body_velocities([[0.01, 0, 0], [0, -0.01, 0]], [[10.0, 0, 0], [0, 0, 50.0]])
    a.step(500)
    plain, arrays = a.export_state()
    b = _dem(scene, gravity=(0, 0, 0))
    b.import_state(plain, Reader(arrays, "test"))
    a.step(500)
    b.step(500)
    np.testing.assert_array_equal(a.positions(), b.positions())
    np.testing.assert_array_equal(a.rb.pq, b.rb.pq)
    bad = dict(arrays)
    bad["body_q"] = arrays["body_q"][:, :3]
    with pytest.raises(Exception) as e:
        _dem(scene, gravity=(0, 0, 0)).import_state(plain, Reader(bad, "test"))
    assert "body_q" in str(e.value)


def test_bodies_refuse_a_periodic_box():
    x = np.array([[0, 0, 0], [1.1 * R0, 0, 0]])
    with pytest.raises(SceneError) as e:
        _dem(_scene(x, R0, [0, 0]), periodic=(True, False, False), box_lo=(-5e-3, -5e-3, -5e-3),
             box_hi=(5e-3, 5e-3, 5e-3))
    assert e.value.key == "periodic"


def test_bench_of_bodies_reports_body_and_sphere_steps():
    """bench.dem_bodies.run_bodies on a small bed of dumbbells: two spheres per body, so twice as
    many sphere-steps as body-steps; the singles' figure of the same spheres beside it."""
    from granucond_fmu.bench.dem_bodies import run_bodies

    d = run_bodies(40, 200, warm=50)
    assert (d["bodies"], d["spheres"], d["steps"]) == (40, 80, 200)
    assert d["sphere_steps_per_s"] == pytest.approx(2 * d["body_steps_per_s"], rel=1e-12)
    assert d["body_steps_per_s"] == pytest.approx(40 * 200 / d["seconds"], rel=1e-12)
    assert math.isfinite(d["bodies_over_singles"]) and d["bodies_over_singles"] > 0


def test_template_volume_fraction_counts_the_union_volume():
    """volume_fraction of a template insertion fills that fraction of the region with the
    bodies' union volume (the lens of the overlapping dumbbell once): ceil(phi V / V_body)."""
    from granucond_fmu.geometry import insertion as ins

    tpl = ins.BodyTemplate("d", [[0, 0, 0, R0], [0, 0, R0, R0]], material="glass")
    region = ins.BoxRegion((0, 0, 0), (6e-3, 6e-3, 6e-3))
    s = ins.insert(ins.Insertion(region, volume_fraction=0.05, material="copper", seed=2,
                                 template=tpl))
    v_body = 2 * 4 / 3 * np.pi * R0 ** 3 - np.pi * (5 * R0) * R0 ** 2 / 12
    n = math.ceil(0.05 * 6e-3 ** 3 / v_body)
    assert len(np.unique(s.body)) == n and len(s.radius) == 2 * n
    assert set(s.material) == {"glass"}  # the template's material before the insertion's
