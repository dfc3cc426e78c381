"""DEM contact law: Hertz force, Tsuji restitution (pair and wall), energy without damping, the
friction threshold of a sphere on an incline, kernels against their references."""

import math

import numpy as np
import pytest

from granucond_fmu.dem import DEM, DEMSettings
from granucond_fmu.dem.normal import (hertz, hertz_reference, scaled_restitution, tsuji_alpha_exact, tsuji_alpha_polynomial)
from granucond_fmu.dem.contact_model import contact, contact_reference
from granucond_fmu.dem.rolling import epsd2, epsd2_reference
from granucond_fmu.dem.tangential import mindlin, mindlin_reference
from granucond_fmu.errors import SceneError
from granucond_fmu.geometry.primitives import plate
from granucond_fmu.scene import (ConductivitySettings, Material, MaterialInteraction, Mesh, Particles, Scene)

from tests.support import NU, RHO, E, R, floor, dem_scene as scene
from tests.support import roundings

ESTAR_PAIR = E / (2 * (1 - NU ** 2))


def turned(h, n):
    """|h| / |h - (h.n) n|: how much the re-projection of a history h onto the plane normal to n
    (its length kept) magnifies the rounding of the projected part [-]."""
    h = np.asarray(h, float)
    return float(np.linalg.norm(h) / np.linalg.norm(h - (h @ n) * n))


def test_hertz_kernel_matches_textbook_form():
    for Es, Rs, d in [(5.5e7, 2.5e-4, 1e-6), (1e11, 1e-3, 3e-7), (2e9, 1e-5, 1e-9)]:
        f, kn, a = hertz(Es, Rs, d)
        # the kernel's sqrt and 3 products, the reference's sqrt, pow (an ulp, 2) and 3 products:
        # 11 roundings, 16 allowed
        assert f == pytest.approx(hertz_reference(Es, Rs, d), rel=roundings(16))
        assert a == pytest.approx(math.sqrt(Rs * d), rel=roundings(2))  # the same two operations


def test_static_pair_force_is_hertz():
    delta = 2e-6
    r2 = 0.4e-3
    d = DEM(scene([[0, 0, 0], [R + r2 - delta, 0, 0]], r=[R, r2]), DEMSettings(gravity=(0, 0, 0)))
    f = d.forces()
    Rs = R * r2 / (R + r2)
    expect = 4.0 / 3.0 * ESTAR_PAIR * math.sqrt(Rs) * delta ** 1.5
    # the overlap 2 um is a difference of lengths of 0.9 mm: the position's, the distance's and
    # the radius sum's roundings (~6 at 0.9 mm) are 450x larger relative to delta, and x1.5 in
    # delta^1.5; E*, R* and the force's products add ~16 more
    rel = 1.5 * roundings(6, R + r2) / delta + roundings(16)
    assert -f[0, 0] == pytest.approx(expect, rel=rel)
    assert f[1, 0] == pytest.approx(expect, rel=rel)
    assert np.abs(f[:, 1:]).max() == 0.0


@pytest.mark.parametrize("e", [0.3, 0.5, 0.9])
def test_tsuji_alpha_inverts_restitution(e):
    # brentq stops within xtol = rtol = 1e-13 of the root in alpha (|de/dalpha| < 1 there); the
    # DOP853 integration at rtol 1e-12 makes e(alpha) a function with a global error of ~1e-11 over
    # the ~10 time units of the collision: 1e-9 is 100x that, LAMMPS's alpha fit is 0.1 off
    assert scaled_restitution(tsuji_alpha_exact(e)) == pytest.approx(e, abs=1e-9)


def test_lammps_polynomial_is_kept_as_an_option():
    # LAMMPS's fit, with its alpha on the secant stiffness, gives more bounce than asked for
    assert tsuji_alpha_polynomial(0.5) == pytest.approx(0.34074, rel=1e-4)
    assert scaled_restitution(tsuji_alpha_polynomial(0.5)) > 0.6


def collide(e, v0, dt=5e-8, r2=R):
    gap = 1e-6
    x = [[0, 0, 0], [R + r2 + gap, 0, 0]]
    v = np.array([[0.5 * v0, 0, 0], [-0.5 * v0, 0, 0]])
    d = DEM(scene(x, r=[R, r2], e=e), DEMSettings(gravity=(0, 0, 0), timestep=dt, velocities=v))
    d.step(int(3e-4 / dt))
    u = d.velocities()
    assert d.contacts()[0].i.size == 0  # apart again
    return (u[1, 0] - u[0, 0]) / v0


# The discrete collision differs from the scaled ODE that fixes alpha by where the contact starts
# and ends inside a step, O(dt / t_c): dt = 50 ns against a Hertz contact time t_c = 2.87 (m*^2 /
# (R* E*^2 v))^(1/5) of 67 to 110 us here, 1e-3 (5e-5 seen); 1 % keeps 10x, and LAMMPS's alpha fit
# (e = 0.62 for 0.5, test_lammps_polynomial_is_kept_as_an_option) is 20 % off.
@pytest.mark.parametrize("e,v0", [(0.5, 1.0), (0.5, 0.1), (0.8, 0.5)])
def test_head_on_restitution(e, v0):
    assert collide(e, v0) == pytest.approx(e, rel=0.01)  # bound: O(dt / t_c), the comment above


def test_head_on_restitution_unequal_spheres():
    assert collide(0.5, 0.5, r2=0.3e-3) == pytest.approx(0.5, rel=0.01)  # O(dt / t_c), as above


@pytest.mark.parametrize("e", [0.5, 0.7])
def test_wall_restitution(e):
    # impact over a shared edge of the plate's triangles: still one contact
    d = DEM(scene([[0.0, 0.0, R + 1e-6]], e=e, meshes=[floor()]),
            DEMSettings(gravity=(0, 0, 0), timestep=5e-8, velocities=np.array([[0, 0, -0.5]])))
    d.step(4000)
    # O(dt / t_c) as for a pair: m* = m, R* = R, t_c = 87 us at 0.5 m/s
    assert d.velocities()[0, 2] / 0.5 == pytest.approx(e, rel=0.01)
    assert d.velocities()[0, 2] > 0


def test_energy_conserved_without_damping():
    # e = 1, mu = 0: Hertz contacts are conservative; velocity Verlet keeps the energy to O(dt^2)
    x = [[0, 0, 0], [2 * R + 1e-6, 0.3e-3, 0], [4 * R + 3e-6, 0, 0.1e-3]]
    v = np.array([[0.6, 0, 0], [0, 0, 0], [-0.5, 0.05, 0]])
    d = DEM(scene(x, e=1.0, mu=0.0), DEMSettings(gravity=(0, 0, 0), timestep=2e-7, velocities=v))
    e0 = d.kinetic_energy()
    worst = 0.0
    for _ in range(300):
        d.step(10)
        worst = max(worst, abs(d.kinetic_energy() + d.elastic_energy() - e0) / e0)
    # in contact Verlet's energy error is (w dt)^2 / 8 of a spring of the Hertz tangent stiffness
    # 2 E* a at the deepest overlap of 0.6 m/s (a = 62 um, w = 5.4e4 /s): 1.5e-5 (7e-6 seen)
    assert worst < 1e-4
    assert d.elastic_energy() == 0.0  # all apart at the end
    # apart, the energy is Verlet's shadow energy again, up to the steps in which a contact starts
    # or ends (the force is not smooth at delta = 0): each step misses at most the work of one
    # step's overlap v dt, 8/15 E* sqrt(R*) (v dt)^(5/2), at the largest normal speed
    # sqrt(2 e0 / m*); the two collisions here start and end 4 times
    Rs, ms = R / 2, RHO * 4 / 3 * math.pi * R ** 3 / 2
    v_dt = math.sqrt(2 * e0 / ms) * 2e-7
    bound = 4 * 8 / 15 * ESTAR_PAIR * math.sqrt(Rs) * v_dt ** 2.5 / e0  # 4 events' work, / e0
    # 3e-5 (2e-8 seen); LAMMPS's alpha fit at e = 1 (3e-4) would lose 8e-4 of each collision's
    # energy
    assert abs(d.kinetic_energy() - e0) / e0 < bound


def incline(theta, mu, steps=20000):
    g = 9.81
    grav = (g * math.sin(theta), 0.0, -g * math.cos(theta))
    m = RHO * 4 / 3 * math.pi * R ** 3
    Es = E / (2 * (1 - NU ** 2))
    delta = (3 * m * g * math.cos(theta) / (4 * Es * math.sqrt(R))) ** (2 / 3)
    d = DEM(scene([[-0.008, 0.0, R - delta]], mu=mu, meshes=[floor()]),
            DEMSettings(gravity=grav))
    d.step(2000)  # the Mindlin spring settles
    t0, v0 = d.time, d.velocities()[0, 0]
    d.step(steps)
    return (d.velocities()[0, 0] - v0) / (d.time - t0), d


def test_friction_threshold_on_an_incline():
    """A sphere rolls without slipping (a = 5/7 g sin) while tan(theta) < 7/2 mu, and slides
    (a = g (sin - mu cos)) above: the Coulomb limit of the tangential force."""
    mu = 0.1
    crit = math.atan(3.5 * mu)
    g = 9.81
    th = 0.6 * crit
    a, d = incline(th, mu)
    # the rigid 5/7 g sin holds to O(delta / R) (the contact force's lever R - delta; delta / R
    # = 1.8e-4 under m g cos); sliding there (g (sin - mu cos)) would be 28 % lower
    assert a == pytest.approx(5 / 7 * g * math.sin(th), rel=1e-3)
    th = 1.6 * crit
    a, d = incline(th, mu)
    # sliding, the force is mu times a normal force at rest on the Hertz overlap the sphere starts
    # on (exactly the load): a is exact to the rounding of 20000 velocity increments (2e-12 of v)
    assert a == pytest.approx(g * (math.sin(th) - mu * math.cos(th)), rel=1e-9)


def test_rolling_resistance_stops_a_rolling_sphere():
    d0 = DEM(scene([[0.0, 0.0, R - 1e-7]], mu=0.5, mur=0.0, meshes=[floor()]),
             DEMSettings(velocities=np.array([[0.05, 0, 0]])))
    d1 = DEM(scene([[0.0, 0.0, R - 1e-7]], mu=0.5, mur=0.1, meshes=[floor()]),
             DEMSettings(velocities=np.array([[0.05, 0, 0]])))
    d0.step(20000)
    d1.step(30000)
    assert d0.velocities()[0, 0] > 0.03  # rolls on (5/7 of 0.05)
    # the limit torque mur R m g decelerates the rolling sphere by mur g / 1.4: it stops at 0.051 s
    # (30000 steps: 0.077 s); then the EPSD2 spring holds it, swinging with a torque amplitude
    # <= the limit: |v| <= R mlim / sqrt(k_r 7/5 m R^2), k_r = 2.25 (2 E* a) mur^2 R^2 at the
    # Hertz overlap of m g: 4.4e-4 m/s
    m = RHO * 4 / 3 * math.pi * R ** 3
    a = math.sqrt(R * (3 * m * 9.81 / (4 * ESTAR_PAIR * math.sqrt(R))) ** (2 / 3))
    k_r = 2.25 * 2 * ESTAR_PAIR * a * 0.1 ** 2 * R * R
    swing = R * 0.1 * R * m * 9.81 / math.sqrt(k_r * 1.4 * m * R * R)
    assert abs(d1.velocities()[0, 0]) <= 1.5 * swing  # the amplitude's estimate, 1.5x


def test_tangential_kernel_matches_reference():
    rng = np.random.default_rng(3)
    for _ in range(200):
        n = rng.normal(size=3)
        n /= np.linalg.norm(n)
        h = rng.normal(size=3) * 1e-6
        vt = rng.normal(size=3) * 1e-2
        vt -= (vt @ n) * n
        kt, eta, fcrit, dt = 1e3, rng.uniform(0, 1e-3), rng.uniform(0, 2e-3), 1e-6
        out = mindlin(*h, *n, *vt, kt, eta, fcrit, dt)
        f, hh = mindlin_reference(h, n, vt, kt, eta, fcrit, dt)
        # the two evaluations of ~20 operations each differ by <= 32 roundings at the scale of
        # their terms (k_t |h|, eta |v_t|), the re-projection magnifying by turned(h, n) (the
        # worst of 2000 cases: 1.1 eps of the scale); relative bounds per component would not
        # hold, a component can cancel
        amp = turned(h, n)
        s_f = kt * np.linalg.norm(h) + (eta + kt * dt) * np.linalg.norm(vt)
        s_h = s_f / kt
        assert np.abs(out[:3] - f).max() <= roundings(32, s_f) * amp
        assert np.abs(out[3:] - hh).max() <= roundings(32, s_h) * amp
        assert np.linalg.norm(out[:3]) <= fcrit * (1 + 1e-12)  # the limit to a few eps of it


def test_rolling_torque_is_limited_and_opposes_rotation():
    n = (0.0, 0.0, 1.0)
    m = epsd2(0.0, 0.0, 0.0, *n, 10.0, 0.0, 0.0, 2.0, 1.0, 1e-3)
    # -k_r w dt: 2 products
    assert m[0] == pytest.approx(-2.0 * 10.0 * 1e-3, rel=roundings(4)) and m[1] == 0.0
    m = epsd2(0.0, 0.0, 0.0, *n, 1e6, 0.0, 0.0, 2.0, 1e-3, 1e-3)
    assert m[0] == pytest.approx(-1e-3, rel=roundings(8))  # the increment, its norm, the scaling


def test_rolling_kernel_matches_reference():
    rng = np.random.default_rng(4)
    for _ in range(200):
        n = rng.normal(size=3)
        n /= np.linalg.norm(n)
        M = rng.normal(size=3) * 1e-6
        if rng.random() < 0.5:
            M -= (M @ n) * n  # already in the tangent plane: no turn
        w = rng.normal(size=3) * 10.0
        kr, mlim, dt = rng.uniform(0, 1e-3), rng.uniform(0, 2e-6), 1e-6
        out = np.array(epsd2(*M, *n, *w, kr, mlim, dt))
        ref = epsd2_reference(M, n, w, kr, mlim, dt)
        # as for Mindlin: <= 32 roundings at the terms' scale |M| + k_r |w| dt, magnified by the
        # re-projection (the worst of 2000 cases: 0.9 eps of the scale)
        scale = np.linalg.norm(M) + kr * np.linalg.norm(w) * dt
        assert np.abs(out - ref).max() <= roundings(32, scale) * turned(M, n)
        assert np.linalg.norm(out) <= mlim * (1 + 1e-12)  # the limit to a few eps of it


def test_composed_contact_matches_reference():
    """contact() = Hertz + Tsuji + Mindlin + EPSD2 of the textbook forms, history updated in place."""
    rng = np.random.default_rng(5)
    Es, Gs, Rs, ms = 5e8, 2e8, 2.5e-4, 2e-6
    for _ in range(200):
        n = rng.normal(size=3)
        n /= np.linalg.norm(n)
        v = rng.normal(size=3) * 0.1
        w = rng.normal(size=3) * 50.0
        h = rng.normal(size=(1, 3)) * 1e-7
        hr = rng.normal(size=(1, 3)) * 1e-9
        delta, alpha, mu, mur = rng.uniform(1e-8, 1e-6), rng.uniform(0, 1), 0.5, rng.uniform(0, 0.1)
        rolling = bool(rng.random() < 0.8)
        # the scales of the terms: the Hertz force, the damping, the tangential spring (the normal
        # force cancels when v_n < 0, so it is no scale); the Mindlin and EPSD2 bounds above on
        # them, 64 roundings for the longer chain (the worst of 2000 cases: 1.2 eps of the scale)
        a = math.sqrt(Rs * delta)
        eta, kt = alpha * math.sqrt(ms * 4 / 3 * Es * a), 8 * Gs * a
        s_f = 4 / 3 * Es * a * delta + (eta + kt * 1e-7) * np.linalg.norm(v)
        s_f += kt * np.linalg.norm(h)
        s_m = np.linalg.norm(hr) + 4.5 * Es * a * mur ** 2 * Rs ** 2 * np.linalg.norm(w) * 1e-7
        s_m += mur * Rs * s_f
        amp, amp_r = turned(h[0], n), max(turned(h[0], n), turned(hr[0], n))
        f, ft, m, h1, hr1 = contact_reference(delta, n, v, w, Es, Gs, alpha, mu, mur, Rs, ms, h[0],
                                              hr[0], rolling, 1e-7)
        out = contact(delta, *n, *v, *w, Es, Gs, alpha, mu, mur, Rs, ms, h, hr, 0, rolling, 1e-7)
        assert np.abs(out[0:3] - f).max() <= roundings(64, s_f) * amp
        assert np.abs(out[3:6] - ft).max() <= roundings(64, s_f) * amp
        assert np.abs(out[6:9] - m).max() <= roundings(64, s_m) * amp_r
        assert np.abs(h[0] - h1).max() <= roundings(64, s_f / kt) * amp
        assert np.abs(hr[0] - hr1).max() <= roundings(64, s_m) * amp_r


def test_missing_youngs_modulus_is_a_scene_error():
    s = scene([[0, 0, 0]])
    s.materials[0].youngsModulus = None
    with pytest.raises(SceneError) as ei:
        DEM(s)
    assert ei.value.key == "youngsModulus" and "'m'" in str(ei.value)


def test_missing_restitution_is_a_scene_error():
    s = scene([[0, 0, 0]])
    s.interactions[0].coefficientRestitution = None
    with pytest.raises(SceneError) as ei:
        DEM(s)
    assert ei.value.key == "coefficientRestitution"


def test_oblique_collision_matches_lammps():
    """With tsuji = "polynomial" the law is LAMMPS's `pair granular hertz/material ... tangential
    mindlin NULL 1.0 mu damping tsuji`: an oblique impact with spin gives LAMMPS 2022's velocities
    and spins to 9 digits. Reference values from lmp (Debian LAMMPS 2022): two 1 mm spheres at
    (-0.5005, 0, 0) and (0.5005, 0.2, 0.1) mm, velocities (0.5, 0.3, 0) and (-0.5, 0, 0) m/s,
    pair_coeff * * hertz/material 1e8 0.5 0.3 tangential mindlin NULL 1.0 0.5 damping tsuji,
    density 8900, fix nve/sphere, dt = 1e-8 s, 30000 steps."""
    x = [[-0.0005005, 0, 0], [0.0005005, 0.0002, 0.0001]]
    v = np.array([[0.5, 0.3, 0], [-0.5, 0, 0]])
    d = DEM(scene(x, e=0.5), DEMSettings(gravity=(0, 0, 0), timestep=1e-8, tsuji="polynomial",
                                         velocities=v))
    d.step(30000)
    u, w = d.velocities(), d.angular_velocities()
    lammps = {"vx1": -0.3142048424, "vy1": 0.1283634318, "vz1": -0.07240766152,
              "wx1": 18.55782605, "wy1": -61.85942018, "wz1": -62.04499844, "vy2": 0.1716365682}
    ours = {"vx1": u[0, 0], "vy1": u[0, 1], "vz1": u[0, 2], "wx1": w[0, 0], "wy1": w[0, 1],
            "wz1": w[0, 2], "vy2": u[1, 1]}
    # lmp's log prints 10 digits (half a unit of the last <= 5e-10 of the value, 2e-10 seen); the
    # two codes' rounding orders over 30000 steps add ~30000 eps/2 = 3e-12: 1e-8 keeps 20x
    for k, ref in lammps.items():
        assert ours[k] == pytest.approx(ref, rel=1e-8), k  # the printed digits, above
    np.testing.assert_allclose(w[1], w[0], rtol=1e-9)  # equal spheres: equal spins, as LAMMPS


def test_head_on_polynomial_gives_lammps_restitution():
    # LAMMPS 2022 gives 0.61607198 for e = 0.5 (its alpha fit); the exact alpha gives 0.5
    x = [[-0.0005005, 0, 0], [0.0005005, 0, 0]]
    v = np.array([[0.5, 0, 0], [-0.5, 0, 0]])
    d = DEM(scene(x, e=0.5), DEMSettings(gravity=(0, 0, 0), timestep=1e-8, tsuji="polynomial",
                                         velocities=v))
    d.step(30000)
    # printed to 8 digits (half a unit of the last: 1.6e-8 of it, 6e-9 seen): 1e-7 keeps 6x
    assert d.velocities()[1, 0] == pytest.approx(0.30803599, rel=1e-7)
