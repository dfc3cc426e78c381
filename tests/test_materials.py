"""The material pair table: closed forms for two materials, its users read it, missing interactions."""

import numpy as np
import pytest

from granucond_fmu.dem import DEM, DEMSettings
from granucond_fmu.errors import SceneError
from granucond_fmu.materials import pair_table
from granucond_fmu.network.build import build_network
from granucond_fmu.scene import (ConductivitySettings, Material, MaterialInteraction, Mesh, Particles,
                                 Scene)
from granucond_fmu.thermal.conduction import HeatTransfer
from granucond_fmu.geometry.primitives import plate
from tests.support import roundings

R = 0.5e-3
A = dict(name="a", specificElectricalResistance=1.7e-8, density=8900.0, youngsModulus=1.1e9,
         youngsModulusOriginal=1.1e11, poissonsRatio=0.34, thermalConductivity=400.0,
         thermalCapacity=385.0)
B = dict(name="b", specificElectricalResistance=9.7e-8, density=7870.0, youngsModulus=2.0e9,
         poissonsRatio=0.29, thermalConductivity=80.0, thermalCapacity=450.0)


def two_materials(interactions=None, heating=False, area=True):
    """Sphere 'a' on a floor of 'b', touching sphere 'b' above it."""
    mats = [Material(**A), Material(**B)]
    its = interactions if interactions is not None else [
        MaterialInteraction(("a", "a"), 1.0, 1.0, 0.5, 0.4, 0.0),
        MaterialInteraction(("a", "b"), 2.0, 0.7, 0.6, 0.3, 0.02),
        MaterialInteraction(("b", "b"), 3.0, 0.9, 0.7, 0.2, None)]
    x = np.array([[0.0, 0.0, R - 1e-6], [0.0, 0.0, 3 * R - 5e-6]])
    floor = Mesh("floor", plate((0, 0, 0), 0.01, 0.01), "b", voltage=0.0)
    return Scene(mats, its, [floor], Particles(x, np.full(2, R), np.array(["a", "b"], object)),
                 ConductivitySettings(meshes=["floor"], enable_electric_heating=heating,
                                      use_heat_conduction_area=area))


def test_pair_table_matches_the_closed_forms():
    t = pair_table(two_materials())
    E = {"a": A["youngsModulus"], "b": B["youngsModulus"]}
    E0 = {"a": A["youngsModulusOriginal"], "b": B["youngsModulus"]}
    nu = {"a": A["poissonsRatio"], "b": B["poissonsRatio"]}
    rho = {"a": A["specificElectricalResistance"], "b": B["specificElectricalResistance"]}
    k = {"a": A["thermalConductivity"], "b": B["thermalConductivity"]}
    assert t.names == ("a", "b")
    for i, p in enumerate("ab"):
        for j, q in enumerate("ab"):
            ys = 1.0 / ((1 - nu[p] ** 2) / E[p] + (1 - nu[q] ** 2) / E[q])
            ys0 = 1.0 / ((1 - nu[p] ** 2) / E0[p] + (1 - nu[q] ** 2) / E0[q])
            gs = 1.0 / (2 * (2 - nu[p]) * (1 + nu[p]) / E[p] + 2 * (2 - nu[q]) * (1 + nu[q]) / E[q])
            assert t.Ystar[i, j] == ys  # the DEM's numbers, bit for bit
            assert t.Gstar[i, j] == gs
            # a quotient and a power (pow is correctly rounded to < 1 ulp), each evaluated twice
            assert t.ratio[i, j] == pytest.approx((ys / ys0) ** (2 / 3), rel=roundings(6))
            assert t.rho[i, j] == 0.5 * (rho[p] + rho[q])
            # the harmonic mean: 4 operations, in two orders
            assert t.k[i, j] == pytest.approx(2 * k[p] * k[q] / (k[p] + k[q]), rel=roundings(8))
    assert t.ratio[1, 1] == 1.0  # 'b' has no softened modulus
    assert 0 < t.ratio[0, 0] < t.ratio[0, 1] < 1.0
    np.testing.assert_array_equal(t.alpha, [[1.0, 2.0], [2.0, 3.0]])
    np.testing.assert_array_equal(t.beta, [[1.0, 0.7], [0.7, 0.9]])
    np.testing.assert_array_equal(t.restitution, [[0.5, 0.6], [0.6, 0.7]])
    np.testing.assert_array_equal(t.friction, [[0.4, 0.3], [0.3, 0.2]])
    np.testing.assert_array_equal(t.rolling_friction, [[0.0, 0.02], [0.02, 0.0]])
    assert t.defined.all()
    with pytest.raises(ValueError):
        t.Ystar[0, 0] = 1.0  # read-only: one table for every user


def test_area_correction_off_gives_ratio_one_and_missing_values_are_nan():
    t = pair_table(two_materials(area=False))
    np.testing.assert_array_equal(t.ratio, np.ones((2, 2)))
    s = two_materials(interactions=[MaterialInteraction(("a", "a"), None, None, 0.5, 0.4)],
                      heating=True)
    t = pair_table(s)
    assert t.defined.tolist() == [[True, False], [False, False]]
    assert np.isnan(t.alpha[0, 0]) and np.isnan(t.beta[0, 0])  # heating on: beta is needed
    assert t.beta[0, 1] == 0.0 and np.isnan(t.alpha[0, 1]) and np.isnan(t.restitution[0, 1])
    assert t.interaction[0, 0] is s.interactions[0] and t.interaction[0, 1] is None


def test_users_read_the_table():
    s = two_materials()
    t = pair_table(s)
    dem = DEM(s, DEMSettings(gravity=(0, 0, 0)))
    np.testing.assert_array_equal(dem.tables.Estar, t.Ystar)
    np.testing.assert_array_equal(dem.tables.Gstar, t.Gstar)
    np.testing.assert_array_equal(dem.tables.mu, t.friction)
    h = HeatTransfer(s)
    np.testing.assert_array_equal(h.k_pair, t.k)
    np.testing.assert_array_equal(h.ratio, t.ratio)
    net = build_network(s)
    assert len(net.G) == 1 and len(net.wG) == 1


def test_missing_interaction_is_the_same_scene_error_as_before():
    its = [MaterialInteraction(("a", "a"), 1.0, 1.0, 0.5, 0.4),
           MaterialInteraction(("b", "b"), 1.0, 1.0, 0.5, 0.4)]
    s = two_materials(interactions=its)
    with pytest.raises(SceneError) as ei:
        build_network(s)
    assert ei.value.key == "material_interaction" and ei.value.value == ["a", "b"]
    assert ("particles of 'a' and 'b' touch, but no [[material_interaction]] has "
            "materials = ['a', 'b']") in str(ei.value)
    with pytest.raises(SceneError) as ei:
        DEM(s)
    assert ei.value.key == "material_interaction" and ei.value.value == ["a", "b"]
    assert "no [[material_interaction]] for materials 'a' and 'b', which the DEM needs" in str(
        ei.value)
