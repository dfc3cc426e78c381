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

ESTAR_PAIR = E / (2 * (1 - NU ** 2))


def test_hertz_kernel_matches_textbook_form():
    for Es, Rs, d in [(5.5e7, 2.5e-4, 1e-6), (1e11, 1e-3, 3e-7), (2e9, 1e-5, 1e-9)]:
        f, kn, a = hertz(Es, Rs, d)
        assert f == pytest.approx(hertz_reference(Es, Rs, d), rel=1e-12)
        assert a == pytest.approx(math.sqrt(Rs * d), rel=1e-14)


def test_static_pair_force_is_hertz():
    delta = 2e-6
    r2 = 0.4e-3
    d = DEM(scene([[0, 0, 0], [R + r2 - delta, 0, 0]], r=[R, r2]), DEMSettings(gravity=(0, 0, 0)))
    f = d.forces()
    Rs = R * r2 / (R + r2)
    expect = 4.0 / 3.0 * ESTAR_PAIR * math.sqrt(Rs) * delta ** 1.5
    assert -f[0, 0] == pytest.approx(expect, rel=1e-12)
    assert f[1, 0] == pytest.approx(expect, rel=1e-12)
    assert np.abs(f[:, 1:]).max() == 0.0


@pytest.mark.parametrize("e", [0.3, 0.5, 0.9])
def test_tsuji_alpha_inverts_restitution(e):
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


@pytest.mark.parametrize("e,v0", [(0.5, 1.0), (0.5, 0.1), (0.8, 0.5)])
def test_head_on_restitution(e, v0):
    assert collide(e, v0) == pytest.approx(e, rel=0.01)


def test_head_on_restitution_unequal_spheres():
    assert collide(0.5, 0.5, r2=0.3e-3) == pytest.approx(0.5, rel=0.01)


@pytest.mark.parametrize("e", [0.5, 0.7])
def test_wall_restitution(e):
    # impact over a shared edge of the plate's triangles: still one contact
    d = DEM(scene([[0.0, 0.0, R + 1e-6]], e=e, meshes=[floor()]),
            DEMSettings(gravity=(0, 0, 0), timestep=5e-8, velocities=np.array([[0, 0, -0.5]])))
    d.step(4000)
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
    assert worst < 1e-4
    assert d.elastic_energy() == 0.0  # all apart at the end
    assert abs(d.kinetic_energy() - e0) / e0 < 1e-6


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
    assert a == pytest.approx(5 / 7 * g * math.sin(th), rel=0.01)
    th = 1.6 * crit
    a, d = incline(th, mu)
    assert a == pytest.approx(g * (math.sin(th) - mu * math.cos(th)), rel=0.01)


def test_rolling_resistance_stops_a_rolling_sphere():
    d0 = DEM(scene([[0.0, 0.0, R - 1e-7]], mu=0.5, mur=0.0, meshes=[floor()]),
             DEMSettings(velocities=np.array([[0.05, 0, 0]])))
    d1 = DEM(scene([[0.0, 0.0, R - 1e-7]], mu=0.5, mur=0.1, meshes=[floor()]),
             DEMSettings(velocities=np.array([[0.05, 0, 0]])))
    d0.step(20000)
    d1.step(20000)
    assert d0.velocities()[0, 0] > 0.03  # rolls on (5/7 of 0.05)
    assert abs(d1.velocities()[0, 0]) < 1e-3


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
        np.testing.assert_allclose(out[:3], f, rtol=1e-12, atol=1e-20)
        np.testing.assert_allclose(out[3:], hh, rtol=1e-12, atol=1e-20)
        assert np.linalg.norm(out[:3]) <= fcrit * (1 + 1e-12)


def test_rolling_torque_is_limited_and_opposes_rotation():
    n = (0.0, 0.0, 1.0)
    m = epsd2(0.0, 0.0, 0.0, *n, 10.0, 0.0, 0.0, 2.0, 1.0, 1e-3)
    assert m[0] == pytest.approx(-2.0 * 10.0 * 1e-3) and m[1] == 0.0
    m = epsd2(0.0, 0.0, 0.0, *n, 1e6, 0.0, 0.0, 2.0, 1e-3, 1e-3)
    assert m[0] == pytest.approx(-1e-3, rel=1e-12)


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
        np.testing.assert_allclose(out, ref, rtol=1e-12, atol=1e-24)
        assert np.linalg.norm(out) <= mlim * (1 + 1e-12)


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
        f, ft, m, h1, hr1 = contact_reference(delta, n, v, w, Es, Gs, alpha, mu, mur, Rs, ms, h[0],
                                              hr[0], rolling, 1e-7)
        out = contact(delta, *n, *v, *w, Es, Gs, alpha, mu, mur, Rs, ms, h, hr, 0, rolling, 1e-7)
        np.testing.assert_allclose(out[0:3], f, rtol=1e-11, atol=1e-18)
        np.testing.assert_allclose(out[3:6], ft, rtol=1e-11, atol=1e-18)
        np.testing.assert_allclose(out[6:9], m, rtol=1e-11, atol=1e-24)
        np.testing.assert_allclose(h[0], h1, rtol=1e-11, atol=1e-22)
        np.testing.assert_allclose(hr[0], hr1, rtol=1e-11, atol=1e-24)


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
    for k, ref in lammps.items():
        assert ours[k] == pytest.approx(ref, rel=1e-8), k
    np.testing.assert_allclose(w[1], w[0], rtol=1e-9)  # equal spheres: equal spins, as LAMMPS


def test_head_on_polynomial_gives_lammps_restitution():
    # LAMMPS 2022 gives 0.61607198 for e = 0.5 (its alpha fit); the exact alpha gives 0.5
    x = [[-0.0005005, 0, 0], [0.0005005, 0, 0]]
    v = np.array([[0.5, 0, 0], [-0.5, 0, 0]])
    d = DEM(scene(x, e=0.5), DEMSettings(gravity=(0, 0, 0), timestep=1e-8, tsuji="polynomial",
                                         velocities=v))
    d.step(30000)
    assert d.velocities()[1, 0] == pytest.approx(0.30803599, rel=1e-7)
