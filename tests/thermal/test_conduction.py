"""Heat transfer: two spheres reach their common temperature with the energy conserved, the kernel
against its reference, the stability limit, baths and overwritten sources, and the DEM coupling."""

import math

import numpy as np
import pytest

from granucond_fmu.geometry.contacts import PairContacts, WallContacts
from granucond_fmu.errors import SceneError
from granucond_fmu.thermal.conduction import (HeatSettings, HeatTransfer, heat_rates,
                                              heat_rates_reference)
from granucond_fmu.geometry.primitives import plate
from granucond_fmu.scene import (ConductivitySettings, Material, MaterialInteraction, Mesh, Particles, Scene)

from tests.support import EPS, roundings

R = 0.5e-3


def two_spheres(delta=1e-6, k=(400.0, 50.0), c=(385.0, 450.0), meshes=()):
    mats = [Material("a", density=8900.0, youngsModulus=1e8, poissonsRatio=0.3,
                     thermalConductivity=k[0], thermalCapacity=c[0]),
            Material("b", density=7800.0, youngsModulus=1e8, poissonsRatio=0.3,
                     thermalConductivity=k[1], thermalCapacity=c[1])]
    it = [MaterialInteraction((p, q), coefficientRestitution=0.5, coefficientFriction=0.5)
          for p, q in (("a", "a"), ("a", "b"), ("b", "b"))]
    x = np.array([[0, 0, 0], [2 * R - delta, 0, 0]])
    return Scene(mats, it, list(meshes), Particles(x, np.full(2, R), np.array(["a", "b"], object)),
                 ConductivitySettings(meshes=[m.id for m in meshes]))


def test_conductance_is_2_k_a():
    s = two_spheres()
    h = HeatTransfer(s, HeatSettings(use_heat_conduction_area=False))
    h.set_contacts(PairContacts(np.array([0]), np.array([1]), np.array([2 * R - 1e-6])),
                   WallContacts.empty())
    d = 2 * R - 1e-6
    a = math.sqrt((4 * R * R - d * d) / 4)
    k = 2 * 400 * 50 / 450
    # a^2 = R^2 - d^2/4 cancels 500-fold (d = 2R - 1 um): ~8 roundings at (2R)^2 in the code's
    # and the test's a^2 make 500 * 8 eps/2 / 2 = 2.2e-13 in a (the sqrt halves it); 1e-12 is 4x
    assert h.H[0] == pytest.approx(2 * k * a, rel=1e-12)
    hz = HeatTransfer(s, HeatSettings(contact_area="hertz", use_heat_conduction_area=False))
    hz.set_contacts(PairContacts(np.array([0]), np.array([1]), np.array([d])),
                    WallContacts.empty())
    # the code's delta = 2R - d carries d's rounding at 1e-3, 500 eps/2 of 1e-6, halved by the sqrt
    assert hz.H[0] == pytest.approx(2 * k * math.sqrt(R / 2 * 1e-6), rel=1e-12)


def test_two_spheres_reach_common_temperature_energy_conserved():
    s = two_spheres()
    h = HeatTransfer(s, HeatSettings(initial_temperature=np.array([400.0, 300.0])))
    h.set_contacts(PairContacts(np.array([0]), np.array([1]), np.array([2 * R - 1e-6])),
                   WallContacts.empty())
    e0 = h.thermal_energy()
    C = h.C
    tau = C[0] * C[1] / (C.sum() * h.H[0])
    n = h.advance(200 * tau, safety=0.3)
    assert n > 1
    # the pair flow enters rate[i] and rate[j] with opposite signs exactly, so sum C T changes by
    # rounding only: T + dt rate / C rounds at T (eps/2 of C T) and the increment (eps of C dT,
    # below C T) per sphere and step, and sum C T itself twice
    assert abs(h.thermal_energy() - e0) / e0 <= roundings(2 * n + 4)
    Tc = (C @ np.array([400.0, 300.0])) / C.sum()
    # Euler's error decays by |1 - dt/tau| <= 0.7 per step (dt/tau = 0.3 (C0 + C1) / max C) to
    # 0.7^n = 1e-52 (n = 338); left are the energy's rounding above (7.5e-14, spread over
    # C.sum() / C.min() = 2) and increments below half an ulp of T that round away (a few ulps)
    np.testing.assert_allclose(h.T, Tc, rtol=1e-10)


def test_rates_kernel_matches_reference():
    rng = np.random.default_rng(0)
    n, k, kw = 50, 200, 20
    T = rng.uniform(280, 320, n)
    pi = rng.integers(0, n, k)
    pj = rng.integers(0, n, k)
    H = rng.uniform(0, 1e-2, k)
    wp = rng.integers(0, n, kw)
    wH = rng.uniform(0, 1e-2, kw)
    wT = rng.uniform(250, 350, kw)
    q = rng.uniform(0, 1e-3, n)
    a, ba = heat_rates(T, pi, pj, H, wp, wH, wT, q)
    b, bb = heat_rates_reference(T, pi, pj, H, wp, wH, wT, q)
    # the flows H (T_j - T_i) are the same products in both; the sums per sphere differ in order
    # (the kernel edge by edge, np.add.at all i first), each within (terms - 1) eps/2 of the sum of
    # |terms| (Higham, Thm 4.1 for recursive sums): a bound on the terms' scale, since the random
    # flows cancel in the rates
    flow = np.abs(H * (T[pj] - T[pi]))
    wflow = np.abs(wH * (wT - T[wp]))
    scale = q + np.bincount(pi, flow, n) + np.bincount(pj, flow, n) + np.bincount(wp, wflow, n)
    terms = (1 + np.bincount(pi, minlength=n) + np.bincount(pj, minlength=n)
             + np.bincount(wp, minlength=n))
    assert np.all(np.abs(a - b) <= EPS * terms * scale)
    assert abs(ba - bb) <= EPS * kw * wflow.sum()  # the kernel's sum and numpy's pairwise sum


def test_step_above_stability_limit_raises():
    s = two_spheres()
    h = HeatTransfer(s)
    h.set_contacts(PairContacts(np.array([0]), np.array([1]), np.array([2 * R - 1e-6])),
                   WallContacts.empty())
    with pytest.raises(SceneError) as ei:
        h.step(2 * h.stable_step())
    assert ei.value.key == "dt" and "stability limit" in str(ei.value)


def test_bath_and_sources():
    floor = Mesh("floor", plate((0, 0, -R + 1e-6), 0.01, 0.01), "a")
    s = two_spheres(meshes=[floor])
    h = HeatTransfer(s, HeatSettings(initial_temperature=300.0, mesh_temperature={"floor": 350.0}))
    walls = WallContacts(np.array([0]), np.array([0]), np.zeros((1, 3)), np.array([R - 1e-6]))
    pairs = PairContacts(np.array([0]), np.array([1]), np.array([2 * R - 1e-6]))
    h.set_contacts(pairs, walls)
    h.set_sources([1e-3, 0.0])
    h.set_sources([0.0, 2e-3])  # overwritten, not added
    e0 = h.thermal_energy()
    dt = 0.5 * h.stable_step()
    for _ in range(100):
        h.step(dt)
    # energy balance: gained = sources + what came out of the bath
    gained = h.thermal_energy() - e0
    bound = roundings(2 * 100 + 4, e0)
    # gained (0.18 J) is a difference of energies of 1.1 J: the bound is on their scale, the
    # rounding of sum C T at each of the 100 steps (2 per sphere, as in the two-sphere test) and of
    # the two energies; a bath that were not counted would miss its whole heat
    assert gained == pytest.approx(2e-3 * 100 * dt - h.heat_to_baths, abs=bound)
    assert h.T[0] > 300.0
    with pytest.raises(SceneError):
        HeatTransfer(s, HeatSettings(mesh_temperature={"flor": 1.0}))


def test_missing_capacity_names_the_key():
    s = two_spheres()
    s.materials[1].thermalCapacity = None
    with pytest.raises(SceneError) as ei:
        HeatTransfer(s)
    assert ei.value.key == "thermalCapacity"


def test_dem_conducts_between_touching_spheres():
    from granucond_fmu.dem import DEM, DEMSettings

    s = two_spheres(delta=2e-6)
    d = DEM(s, DEMSettings(gravity=(0, 0, 0)),
            heat=HeatSettings(initial_temperature=np.array([400.0, 300.0]), interval=10))
    e0 = d.thermal_energy()
    d.step(2000)
    T = d.temperatures()
    assert T[0] < 400.0 and T[1] > 300.0
    # 200 heat steps (one per interval of 10): the rounding of sum C T, 2 eps/2 per step, and of e0
    assert abs(d.thermal_energy() - e0) / e0 <= roundings(2 * 200 + 4)
    d.set_joule_heat([1e-3, 1e-3])
    d.step(1000)
    bound = roundings(2 * 300 + 8, e0)
    # 2e-3 W over 1000 steps is 4e-6 of e0: the bound is at e0's scale, 300 heat steps' rounding
    assert d.thermal_energy() - e0 == pytest.approx(2e-3 * 1000 * d.dt, abs=bound)
