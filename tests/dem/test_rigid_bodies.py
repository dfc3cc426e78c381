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
from granucond_fmu.geometry.multisphere import (COLUMNS_PER_RADIUS, bounding_spheres,
                                                 mass_properties, principal_frame)
from granucond_fmu.errors import SceneError
from granucond_fmu.io.state_file import Reader
from granucond_fmu.network.build import build_network
from granucond_fmu.scene.toml import parse_scene
from granucond_fmu.simulation import Simulation

from tests.support import REFINE_FLOOR, roundings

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
    # the analytic sums of two spheres, in another order: a few roundings of each; the central
    # second moment S2 / V - com com^T cancels, so its bound is on the terms' scale m |c|^2
    assert m == pytest.approx(mk.sum(), rel=roundings(8))
    np.testing.assert_allclose(com, com_ref, rtol=0, atol=roundings(8, c))
    scale = mk.sum() * (np.abs(c).max() ** 2 + r.max() ** 2)
    np.testing.assert_allclose(inertia, ref, rtol=0, atol=roundings(32, scale))  # as above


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


def _lens(ra, rb, d):
    """(volume [m^3], rim radius [m]) of the lens two spheres of radii ra, rb [m] at centre
    distance d [m] share (0 when apart)."""
    if d >= ra + rb:
        return 0.0, 0.0
    v = (np.pi * (ra + rb - d) ** 2 * (d * d + 2 * d * rb - 3 * rb * rb + 2 * d * ra + 6 * ra * rb
                                       - 3 * ra * ra) / (12 * d))
    a = math.sqrt(max(4 * d * d * ra * ra - (d * d - rb * rb + ra * ra) ** 2, 0.0)) / (2 * d)
    return v, a


def _lens_quadrature_bound(c, r):
    """Bound [m^3] on the error of mass_properties' union volume: only the lenses are integrated
    numerically, in columns of side h = min r / COLUMNS_PER_RADIUS (exact chords in z, the midpoint
    rule in x and y). The midpoint rule is exact to O(h^2) where a lens's chord is smooth; the
    cells its outline cuts, a ring of area ~2 pi a h about a rim of radius a, carry an error of
    the chord there, O(sqrt(h / a)) of the lens's thickness: |dV| <= 2 (h / a)^1.5 V_lens per lens,
    no cancellation between cells assumed (their errors alternate in sign: the worst of the two-
    sphere cases below is 2.3 % of the bound)."""
    h = float(np.min(r)) / COLUMNS_PER_RADIUS
    total = 0.0
    for i in range(len(r)):
        for j in range(i + 1, len(r)):
            v, a = _lens(r[i], r[j], float(np.linalg.norm(np.subtract(c[i], c[j]))))
            if v > 0.0:
                total += 2 * (h / a) ** 1.5 * v
    return total


def test_two_sphere_union_reference_is_the_lens():
    for d in (0.3 * R0, R0, 1.5 * R0):
        lens = np.pi * (4 * R0 + d) * (2 * R0 - d) ** 2 / 12
        vol = _union_of_two_reference(R0, d)[0]
        # the slices are quadratics in z on each side of d / 2, where quad splits: Gauss-Kronrod is
        # exact on them, so only rounding is left (~1e-15); epsrel = 1e-13 is what quad was asked
        assert abs(vol / (2 * 4 / 3 * np.pi * R0 ** 3 - lens) - 1) < 1e-12
        assert _lens(R0, R0, d)[0] == pytest.approx(lens, rel=roundings(32))  # the general formula


@pytest.mark.parametrize("d", [0.3 * R0, R0, 1.5 * R0, 1.9 * R0])
@pytest.mark.parametrize("axis", [(0, 0, 1), (1, 0, 0), (0.3, 0.4, math.sqrt(0.75))])
def test_mass_properties_of_overlapping_spheres_count_the_lens_once(d, axis):
    """Two spheres r at distance d along an axis against the exact slices, within the bound of
    _lens_quadrature_bound (6e-4 of the volume at d = 0.3 r to 1e-5 at 1.9 r); without counting
    the lens once the mass would be off by the lens (0.64 to 1.8e-3 of the union: 170x the
    bound at least). The centre moves by at most r dV / V (the lens lies within r of it), a
    moment by at most lever^2 dV, the lever r about the axis and r + d/2 across it."""
    c = np.array([[0.0, 0.0, 0.0], np.array(axis) * d]) + 1e-3
    m, com, inertia = mass_properties(c, [R0, R0], RHO)
    vol, zc, axial, trans = _union_of_two_reference(R0, d)
    dV = _lens_quadrature_bound(c, [R0, R0])
    assert abs(m / RHO / vol - 1) <= dV / vol
    # r dV / V, the docstring
    np.testing.assert_allclose(com, 1e-3 + np.array(axis) * zc, rtol=0, atol=R0 * dV / vol)
    ev, R = principal_frame(inertia)
    assert abs(ev[0] / RHO - axial) <= R0 ** 2 * dV
    assert max(abs(ev[1] / RHO - trans), abs(ev[2] / RHO - trans)) <= (R0 + d / 2) ** 2 * dV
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
    # two integrations of one body, each within _lens_quadrature_bound (the lenses are within
    # the lever of the centre); plus the turn's rounding at the copy's 4 mm offset
    dV = _lens_quadrature_bound(c2, rad)
    lever = np.linalg.norm(c2 - com, axis=1).max() + rad.max()
    assert abs(dem.rb.M[1] / m - 1) <= 2 * RHO * dV / m + roundings(16)
    # the lever times dV / V, twice
    np.testing.assert_allclose(dem.rb.X[1], com, rtol=0,
                               atol=2 * lever * RHO * dV / m + roundings(32, c2))
    ev = principal_frame(inertia)[0]
    # the lever^2 times dV, twice
    np.testing.assert_allclose(dem.rb.Ip[1], ev, rtol=0,
                               atol=2 * lever ** 2 * RHO * dV + roundings(64, ev))


def test_bounding_spheres_exact_cases():
    # two unequal spheres; a triangle and a tetrahedron of equal spheres (centre at the centroid)
    a, r = 1.2e-3, 0.4e-3
    tri = np.array([[0, 0, 0], [a, 0, 0], [a / 2, a * math.sqrt(3) / 2, 0]])
    tet = a / math.sqrt(8) * np.array([[1, 1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1]])
    x = np.vstack([[[0, 0, 0], [1e-3, 0, 0]], tri + 5e-3, tet - 5e-3])
    rad = np.r_[0.5e-3, 0.2e-3, np.full(3, r), np.full(4, r)]
    body = np.r_[0, 0, 1, 1, 1, 2, 2, 2, 2]
    C, R = bounding_spheres(x, rad, body)
    # two members: the closed form, ~8 roundings at 1 mm
    np.testing.assert_allclose(C[0], [(1e-3 + 0.2e-3 - 0.5e-3) / 2, 0, 0], atol=roundings(8, 1e-3))
    assert R[0] == pytest.approx((1e-3 + 0.2e-3 + 0.5e-3) / 2, rel=roundings(8))
    # more: SLSQP, whose accuracy bounding_spheres states: the radius to 1e-10, the centre to 1e-7
    # of the radius (ftol 1e-14 on the scaled radius, and the radius is flat to first order in the
    # direction normal to the triangle: sqrt(1e-14)); the tetrahedron sits 5 mm off the origin
    np.testing.assert_allclose(C[1], tri.mean(0) + 5e-3, atol=1e-7 * R[1])
    assert R[1] == pytest.approx(a / math.sqrt(3) + r, rel=1e-9)
    np.testing.assert_allclose(C[2], -5e-3 * np.ones(3), atol=1e-7 * R[2])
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
    # two SLSQP solves (of the first body and of the copy), each within the stated 1e-7 of the
    # radius and 1e-10 of it; the Kabsch turn adds roundings at the copy's 7 mm offset
    np.testing.assert_allclose(C[1], C1[0], rtol=0, atol=2e-7 * R1[0] + roundings(32, copy))
    assert abs(R[1] / R1[0] - 1) < 2e-10
    # the turned ball still holds the copy: the turn's rounding at 7 mm is 1e-15 of R
    assert np.all(np.linalg.norm(copy - C[1], axis=1) + rad <= R[1] * (1 + 1e-9))


# --- motion ---------------------------------------------------------------------------------------

def _tumbler():
    """An asymmetric body of three unequal overlapping spheres, no gravity, no contacts."""
    x = np.array([[0, 0, 0], [1.3e-3, 0, 0], [0.2e-3, 0.9e-3, 0.1e-3]])
    rad = np.array([R0, 0.7 * R0, 0.4 * R0])
    return _dem(_scene(x, rad, [3, 3, 3]), timestep=2e-6, gravity=(0, 0, 0))


def test_free_body_conserves_energy_and_angular_momentum():
    """1e4 NO_SQUISH steps of a tumbling asymmetric body (about 3 turns): energy to 1e-6,
    angular momentum to round-off, member distances rigid.

    Where the bounds come from: NO_SQUISH is a symplectic splitting into exact free rotations, so
    the energy error stays bounded, of order (w dt)^2 / 4 = 1e-6 (|w| = 990 rad/s, dt = 2 us;
    4e-8 seen); Euler's integration would drift by w dt = 2e-3 per turn. Each sub-rotation keeps
    the space-frame angular momentum exactly, so L carries only rounding: ~10 roundings per step
    at |L|, of random sign over 1e4 steps, sqrt(1e4) 10 eps/2 = 1.1e-13 (Higham and Mary's
    probabilistic bound; 2.4e-14 seen). The members are X + R(q) b with q normalised: their
    distances to a few roundings of the coordinates (1.5 mm) over the distances (~1 mm)."""
    dem = _tumbler()
    dem.set_body_velocities([[0.01, 0.0, 0.0]], [[300.0, 500.0, -800.0]])
    x0 = dem.positions()
    E0, L0 = dem.kinetic_energy(), dem.rb.angular_momentum()
    dem.step(10000)
    E1, L1 = dem.kinetic_energy(), dem.rb.angular_momentum()
    assert abs(E1 / E0 - 1) < 1e-6  # bound: the docstring's (w dt)^2 / 4
    assert np.abs(L1 - L0).max() < 1e-12 * np.linalg.norm(L0)  # the docstring's 1.1e-13, 9x
    x1 = dem.positions()
    for a, b in ((0, 1), (0, 2), (1, 2)):
        assert np.linalg.norm(x1[a] - x1[b]) == pytest.approx(np.linalg.norm(x0[a] - x0[b]),
                                                              rel=roundings(32))
    assert np.linalg.norm(x1[0] - x0[0]) > 1e-3 * R0  # it did turn and move


def test_free_body_follows_eulers_equations():
    """The orientation after 2000 steps against Euler's equations and q' = q (x) (0, w_b) / 2
    integrated by RK45 at rtol 1e-11: the body's principal axes agree to 1e-5 rad.

    Where the bound comes from: NO_SQUISH is second order, its global error in the orientation
    c (w dt)^2 w T over the w T = 3.96 rad turned, 1.5e-5 c with c ~ 1/12 for a symmetric
    splitting (3.9e-7 seen); RK45's error at rtol 1e-11 is below 1e-9. A first-order error (a
    kick or a turn off by half a step) gives (w dt) w T = 8e-3."""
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
    # a setting: the reference's error is far below the bound (the docstring)
    sol = solve_ivp(rhs, (0, n * dt), np.r_[q0, wb0], rtol=1e-11, atol=1e-13, method="RK45")
    Rref = rotation_matrix(*(sol.y[:4, -1] / np.linalg.norm(sol.y[:4, -1])))
    Rdem = rotation_matrix(*dem.rb.q[0])
    angle = np.arccos(np.clip((np.trace(Rref.T @ Rdem) - 1) / 2, -1, 1))
    turned = np.arccos(np.clip((np.trace(rotation_matrix(*q0).T @ Rdem) - 1) / 2, -1, 1))
    assert turned > 0.5
    assert angle < 1e-5  # bound: the docstring's c (w dt)^2 w T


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
    # the sums of at most 2 members and the weight, the torques (x - X) x f plus t: ~8 roundings
    # in each order at the terms' scale (the random forces cancel in their sums)
    sF = float(np.abs(s.fbuf).sum(0).max() + b.M.max() * np.abs(dem.g).max())
    sT = float(np.abs(s.x).max() * 2 * np.abs(s.fbuf).sum(0).max() + np.abs(s.tbuf).sum(0).max())
    body_forces(b, s)
    F, T = body_forces_reference(b.sb, s.x, fsum, tsum, b.X, b.M, dem.g)
    assert not s.fbuf.any() and not s.tbuf.any()  # read and zeroed, as the pair kernels expect
    assert np.abs(b.F - F).max() <= roundings(16, sF)
    assert np.abs(b.T - T).max() <= roundings(16, sT)


def test_spheres_of_one_body_do_not_interact():
    """Overlapping members (d = 1.2 r): no pair in the list, and at rest without gravity the body
    stays at rest (a sphere pair overlapping so much would fly apart)."""
    x = np.array([[0, 0, 0], [1.2 * R0, 0, 0], [3.4 * R0, 0, 0]])
    dem = _dem(_scene(x, R0, [0, 0, 1]), gravity=(0, 0, 0))
    assert len(dem.pi) == 1 and dem.sb[dem.pi[0]] != dem.sb[dem.pj[0]]  # only the two bodies
    dem.step(200)
    assert dem.kinetic_energy() == 0.0
    # X + R(q) b of the body frame found at the start: ~12 roundings at the coordinates
    np.testing.assert_allclose(dem.positions(), x, rtol=0, atol=roundings(16, x))


def test_dumbbell_settles_with_its_weight_on_the_plate():
    """A dumbbell of two overlapping spheres (d = 1.51 r) dropped tilted onto a plate comes to rest
    on both spheres: the plate carries M g (M with the lens counted once), and each sphere's
    overlap is Hertz's for M g / 2.

    Where the bounds come from: M within _lens_quadrature_bound of the union (8e-5). At rest the
    plate's force is M g minus M a, a the acceleration of what motion is left: its kinetic energy
    Ek bounds the speed sqrt(2 Ek / M), the contact springs' frequency (2 sqrt(2 k / M) at most,
    k = 2 E* a_c the Hertz tangent at the overlap) turns it into a; friction along the body's axis
    has no moment about the centre, so the two loads are equal to the same M a."""
    r = R0
    x = np.array([[0, 0, r + 0.05e-3], [1.5 * r, 0, r + 0.15e-3]])
    meshes = [gallery.plate_mesh("floor", 0.0, 10 * r, voltage=0.0),
              gallery.plate_mesh("lid", 20 * r, 10 * r, voltage=1.0)]
    dem = _dem(_scene(x, r, [0, 0], meshes=meshes))
    dem.step(400000)
    d = np.linalg.norm(x[1] - x[0])
    M = RHO * (2 * 4 / 3 * np.pi * r ** 3 - np.pi * (4 * r + d) * (2 * r - d) ** 2 / 12)
    assert dem.rb.M[0] == pytest.approx(M, rel=RHO * _lens_quadrature_bound(x, [r, r]) / M)
    g = 9.81
    # settled: 12 decades below the drop's energy M g 0.15 mm = 1.3e-8 J
    assert dem.kinetic_energy() < 1e-20
    cu = gallery.copper()
    Es = cu.youngsModulus / (2 * (1 - cu.poissonsRatio ** 2))
    delta = (3 * dem.rb.M[0] * g / 2 / (4 * Es * math.sqrt(r))) ** (2 / 3)
    omega = 2 * math.sqrt(2 * 2 * Es * math.sqrt(r * delta) / M)
    rest = omega * math.sqrt(2 * dem.kinetic_energy() / M) / g  # M a / (M g), the docstring
    F = dem.mesh_force("floor")
    assert F[2] == pytest.approx(-dem.rb.M[0] * g, rel=rest + roundings(16))
    assert np.abs(F[:2]).max() <= (rest + roundings(16)) * M * g
    # the loads to rest, 2/3 of it in the overlap (delta ~ F^(2/3)); the overlap 8e-10 m is r - z
    # of 5e-4 m: a few roundings of r over delta (3e-9 seen)
    rtol = 2 / 3 * rest + roundings(32, r) / delta + roundings(16)
    np.testing.assert_allclose(r - dem.positions()[:, 2], delta, rtol=rtol)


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
    # two members: the closed form, ~8 roundings at 1.2 mm
    np.testing.assert_allclose(net.node_pos[0], (d + r2 - r1) / 2 * u, rtol=0,
                               atol=roundings(8, d))
    box_centre = 0.5 * (np.minimum(x[0] - r1, x[1] - r2) + np.maximum(x[0] + r1, x[1] + r2))
    assert np.linalg.norm(box_centre - net.node_pos[0]) > 0.05 * R0
    # SLSQP's centre to 1e-7 of the ball's radius (bounding_spheres), the ball here 1.2 mm
    np.testing.assert_allclose(net.node_pos[1], tri.mean(0), rtol=0,
                               atol=1e-7 * (a / math.sqrt(3) + R0))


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
                               scene.particles.x[::2, 2] + r + gap / 2, rtol=roundings(8))
    # the overlaps (1 um) are differences of heights up to 8.3 mm: ~16 roundings of those over
    # delta in an area, a wire and G (1.5e-11), and the solve refined to REFINE_FLOOR; the other
    # wire rule is a factor 20 off
    zmax = float(np.abs(scene.particles.x).max())
    rel = roundings(16, zmax) / delta + REFINE_FLOOR
    assert res.electric_resistance == pytest.approx(R_ref, rel=rel)
    dem = _dem(scene, gravity=(0, 0, 0))
    pairs, walls = dem.contacts()
    net = build_network(scene, pairs, walls)
    G = Simulation(scene).solve().network.G
    np.testing.assert_allclose(np.sort(net.G), np.sort(G), rtol=roundings(16, zmax) / delta)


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
    # members at centre + R offset: ~16 roundings at the coordinates (5 mm) over 0.8 mm
    for k in range(12):
        m = np.flatnonzero(b == k)
        assert np.linalg.norm(x[m[0]] - x[m[1]]) == pytest.approx(0.8e-3,  # as above
                                                                 rel=roundings(16, x) / 0.8e-3)
    # spheres of different bodies do not overlap (the insertion's distances and these round
    # differently, a few eps of the 5 mm coordinates: 1e-15 m allowed); orientations differ
    # (random, from the seed: the axes' z spread ~0.8 of their 0.8 mm, 0 for one orientation)
    d = np.linalg.norm(x[:, None] - x[None], axis=2)
    other = b[:, None] != b[None]
    assert (d[other] >= 1e-3 * (1 - 1e-12)).all()  # 1e-15 m: the rounding above
    axes = x[1::2] - x[::2]
    assert np.ptp(axes[:, 2]) > 1e-4  # random orientations, above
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
    # counts over the same seconds: a product and a quotient each way
    assert d["sphere_steps_per_s"] == pytest.approx(2 * d["body_steps_per_s"], rel=roundings(8))
    assert d["body_steps_per_s"] == pytest.approx(40 * 200 / d["seconds"], rel=roundings(8))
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
