"""The public methods of `Simulation` that the FMU and the CLI map onto: port_outputs (the port
relation's plain-Python y = H u, checked against numpy's H @ u, a full superposition and the
probes), set_electrodes,
ports_suffice, temperature_stats, resumed; every attribute set in __init__; the scene's
main_material and its checked overrides."""

from __future__ import annotations

import math

import numpy as np
import pytest

from granucond_fmu import gallery
from granucond_fmu.electrics import probes
from granucond_fmu.errors import SceneError
from granucond_fmu.simulation import Simulation

from tests.support import testing  # fmu_src/testing.py: the small static bed as a scene file


def _direct(scene):
    """The scene solved to round-off (the power balance V.I = sum R I^2 then holds to 1e-12)."""
    scene.conductivity.solver = "direct"
    return scene


def _solved(scene):
    sim = Simulation(scene, want_ports=True)
    sim.initialize()
    return sim


@pytest.mark.parametrize("make", [
    lambda: gallery.cubic_lattice(voltage=0.3)[0],  # two voltage electrodes
    lambda: gallery.chain(n=6, lid_current=2.0)[0],  # a current electrode
    lambda: gallery.zero_current_bridge()[0],  # three electrodes, one at zero current
], ids=["voltage", "current", "three"])
def test_port_outputs_match_the_numpy_port_relation_and_the_probes(make):
    sim = _solved(_direct(make()))
    before = (sim.values.copy(), sim.result, sim.solves, sim.superpositions)
    rng = np.random.default_rng(3)
    for _ in range(4):
        u = rng.normal(size=len(sim.values))
        po = sim.port_outputs(u.tolist())
        # the plain-Python y = H u against numpy's matrix product on the same H: k products
        # summed in two orders, each within k eps/2 of |H| |u| (Higham, Thm 3.1; y may cancel,
        # random u, so the bound is on that scale, not relative to y)
        y = sim.ports.H @ u
        k = len(u)
        tol = k * np.finfo(float).eps * (np.abs(sim.ports.H) @ np.abs(u))
        kind = sim.ports.is_voltage
        v, i = np.where(kind, u, y), np.where(kind, y, u)
        assert np.all(np.abs(po.outputs - y) <= tol)
        assert np.all(np.abs(po.voltages - v) <= tol)
        assert np.all(np.abs(po.currents - i) <= tol)
        mv, mi = sim.ports.mesh_values(u)
        assert np.array_equal(mv, po.voltages) and np.array_equal(mi, po.currents)
        # sum V I of k products in two orders (k eps of |v| |i|), and the computed factor of each
        # product (i_m of a voltage electrode, v_m of a current one) within tol_m times |u_m|
        p_tol = k * np.finfo(float).eps * float(np.abs(v) @ np.abs(i)) + float(tol @ np.abs(u))
        assert abs(po.power - float(np.dot(v, i))) <= p_tol
        # the full superposition of the same values: probes and Joule power agree
        ref = Simulation(_direct(make()), want_ports=True)
        ref.initialize()
        ref.set_electrodes(u)
        st = ref.result.state
        if len(u) == 2:
            a, b = st.mesh_ids
            # H u against the full superposed state (direct solves): Tellegen's sums, ~20 eps
            assert po.resistance == pytest.approx(probes.electric_resistance(st, a, b), rel=1e-9)
        else:
            assert math.isnan(po.resistance)
        # sum V I cancels when the electrodes sit at a common offset: compare on its own scale
        assert abs(po.power - ref.result.joule_power) <= 1e-10 * float(np.abs(v) @ np.abs(i))
    # the state is left as it was: port_outputs is a question, not a change
    assert np.array_equal(sim.values, before[0]) and sim.result is before[1]
    assert (sim.solves, sim.superpositions) == before[2:]


def test_port_outputs_of_no_current_is_an_infinite_or_undefined_resistance():
    sim = _solved(gallery.cubic_lattice(voltage=0.3)[0])
    assert math.isnan(sim.port_outputs([0.0, 0.0]).resistance)


def test_set_electrodes_is_one_superposition_and_equals_set_electrode():
    scene = gallery.cubic_lattice(voltage=0.3)[0]
    a = _solved(scene)
    solves, sup = a.solves, a.superpositions
    a.set_electrodes([0.1, -0.2])
    assert a.solves == solves and a.superpositions == sup + 1
    a.set_electrodes([0.1, -0.2])  # unchanged: nothing to do
    assert a.superpositions == sup + 1
    b = _solved(gallery.cubic_lattice(voltage=0.3)[0])
    b.set_electrode("floor", 0.1)
    b.set_electrode("lid", -0.2)
    # the same basis superposed, 2 products; no cancellation here (Y_lf = -Y_ll with u of
    # opposite signs): a few eps relative, 1e-12 = 4500 eps
    np.testing.assert_allclose(a.result.state.mesh_current, b.result.state.mesh_current,
                               rtol=1e-12)
    with pytest.raises(SceneError, match="1 electrode values for the 2 electrodes floor, lid"):
        a.set_electrodes([1.0])
    with pytest.raises(SceneError, match="electrode 'lid': value nan is not finite"):
        a.set_electrodes([0.0, math.nan])


def test_ports_suffice_only_for_a_static_bed_without_heat(static_bed_toml):
    assert _solved(gallery.cubic_lattice()[0]).ports_suffice()
    assert not Simulation(gallery.cubic_lattice()[0], want_ports=True).ports_suffice()  # no basis
    heat = _solved(_load(static_bed_toml))
    assert not heat.ports_suffice()


def _load(path):
    from granucond_fmu.scene import load_scene

    return load_scene(path)


def test_temperature_stats(static_bed_toml):
    assert all(math.isnan(x) for x in _solved(gallery.cubic_lattice()[0]).temperature_stats())
    sim = _solved(_load(static_bed_toml))
    sim.advance(2e-3)
    T = sim.temperatures()
    assert sim.temperature_stats() == (float(T.mean()), float(T.max()))
    row = sim.probe_values()
    assert (row["temperature_mean"], row["temperature_max"]) == sim.temperature_stats()


def test_resumed_after_set_state():
    sim = _solved(gallery.cubic_lattice()[0])
    assert sim.resumed is False
    other = Simulation(gallery.cubic_lattice()[0], want_ports=True)
    other.set_state(sim.get_state())
    assert other.resumed is True


def test_every_attribute_is_set_in_init(static_bed_toml, tmp_path):
    """No method adds an attribute: what __init__ sets is all there is (static, heat, DEM)."""
    for scene in (gallery.cubic_lattice()[0], _load(static_bed_toml),
                  _load(testing.dynamic_scene_toml(tmp_path / "d.toml", duration=1e-4))):
        sim = Simulation(scene, want_ports=True)
        names = set(vars(sim))
        sim.initialize()
        sim.set_electrodes(sim.values * 2)
        sim.port_outputs(sim.values)
        sim.advance(min(sim.end_time, 2e-5) or 1e-4)
        sim.probe_values()
        blob = sim.get_state()
        sim.set_state(blob)
        sim.solve()
        assert set(vars(sim)) == names, set(vars(sim)) ^ names


# --- the scene helpers the FMU parameters use -------------------------------------------------
def test_main_material_is_the_material_of_most_particles():
    scene = gallery.fcc_bed(200, contrast=10.0, fraction_b=0.3, seed=2)
    assert scene.main_material() == "copper"
    scene.particles.material[:] = "b"
    assert scene.main_material() == "b"
    assert gallery.default_scene().main_material() == "copper"  # not the die's "ceramic"


def test_servo_mesh_is_the_press_of_the_default_scene():
    """The compaction summary reports the load on the first servo mesh: the die's lid, on its
    stated area (pi 5 mm^2 = 7.854e-5 m^2); a scene without a servo has none."""
    mesh, area = gallery.default_scene().servo_mesh()
    assert mesh == "lid" and area == pytest.approx(7.854e-5)  # the file's number, read back
    assert gallery.cubic_lattice()[0].servo_mesh() == (None, None)


def test_material_override_is_checked_like_a_scene_file():
    scene = gallery.cubic_lattice()[0]
    scene.override_material("copper", specificElectricalResistance=3.4e-8)
    assert scene.materials[0].specificElectricalResistance == 3.4e-8
    with pytest.raises(SceneError, match=r"specificElectricalResistance: must be > 0, got -1.0"):
        scene.override_material("copper", specificElectricalResistance=-1.0)
    with pytest.raises(SceneError, match="must be a finite number"):
        scene.override_material("copper", specificElectricalResistance=math.inf)
    with pytest.raises(SceneError, match="did you mean 'specificElectricalResistance'"):
        scene.override_material("copper", specificElectricalResistanc=1e-8)
    with pytest.raises(SceneError, match="unknown material 'coper'.*did you mean 'copper'"):
        scene.override_material("coper", specificElectricalResistance=1e-8)
    assert scene.materials[0].specificElectricalResistance == 3.4e-8  # the failures changed nothing


def test_conductivity_override_is_checked_like_a_scene_file():
    scene = gallery.cubic_lattice()[0]
    scene.override_conductivity(hypre_convergence_tolerance=1e-9)
    assert scene.conductivity.hypre_convergence_tolerance == 1e-9
    for bad in (0.0, -1e-3, math.nan):
        with pytest.raises(SceneError, match="hypre_convergence_tolerance"):
            scene.override_conductivity(hypre_convergence_tolerance=bad)
    assert scene.conductivity.hypre_convergence_tolerance == 1e-9
