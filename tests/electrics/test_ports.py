"""Port relation: k basis solves give the hybrid matrix H and the port conductances Y."""

import numpy as np
import pytest

from granucond_fmu import gallery
from granucond_fmu.electrics.system import ElectricSystem
from granucond_fmu.network.build import build_network
from granucond_fmu.electrics.ports import port_relation


def _system(scene):
    kinds = ["voltage" if m.kind == "voltage" else "current" for m in scene.electrodes()]
    return ElectricSystem(build_network(scene), kinds, solver="direct")


def test_two_plate_chain_port_matrix_is_one_over_R():
    scene, R = gallery.chain(n=6)
    pr = port_relation(_system(scene))
    assert np.allclose(pr.H, np.array([[1, -1], [-1, 1]]) / R, rtol=1e-12)
    assert np.allclose(pr.conductance_matrix(), pr.H, rtol=1e-12)


def test_bridge_port_conductances_follow_the_circuit():
    scene, R = gallery.zero_current_bridge()
    pr = port_relation(_system(scene))
    g = 2.0 / R  # floor-bridge and bridge-lid: two wall contacts in series each, R = 4/G_wall
    Y = pr.conductance_matrix()
    expect = g * np.array([[1, -1, 0], [-1, 2, -1], [0, -1, 1]])
    assert np.allclose(Y, expect, rtol=1e-10, atol=1e-12 * g)
    assert np.allclose(Y, Y.T, rtol=1e-12) and np.allclose(Y.sum(axis=1), 0, atol=1e-9 * g)
    # hybrid outputs: the bridge voltage for a 3 mA injection, floor 0 V, lid 2 V
    v, i = pr.mesh_values([0.0, 3e-3, 2.0])
    assert v[1] == pytest.approx(1.0 + 3e-3 / (2 * g), rel=1e-10)
    # Kirchhoff: the injection leaves through floor and lid; the sum of two ~1.5 kA currents is
    # exact to their rounding
    assert i[0] + i[2] == pytest.approx(-3e-3, abs=1e-14 * abs(i[0]))


def test_superposition_equals_a_fresh_solve_on_a_packing_with_a_current_electrode():
    """x = X u against a fresh solve at u: equal to 1e-12 of the potential span plus the rounding
    of the sum itself. The floor sits at 0.3 V while the bed spans 1.5e-4 V, so each potential
    carries the rounding of the 0.3 V term: a direct solve refined to rounding leaves a few eps in
    each basis response (SuperLU: 2.2e-15 V = 33 eps x 0.3 V; CHOLMOD: 0), which 1e-12 of the span
    alone (1.5e-16 V, 3 ulp of 0.3 V) cannot hold."""
    scene = gallery.fcc_bed(1200, seed=8, polydisperse=0.02)
    scene.meshes[1].voltage, scene.meshes[1].current = None, 2.0
    system = _system(scene)
    pr = port_relation(system)
    u = np.array([0.3, 5.0])
    st = pr.state(u)
    ref = system.solve(u)
    span = np.nanmax(ref.potential) - np.nanmin(ref.potential)
    rounding = 64 * np.finfo(float).eps * float(np.abs(pr.X).max(axis=0) @ np.abs(u))
    assert rounding < 0.1 * span  # the bound is still sharp against the physics
    dv = 1e-12 * span + rounding
    assert np.nanmax(np.abs(st.potential - ref.potential)) < dv
    # a contact current G (V_i - V_j) inherits G times the potentials' error: 1e-4 A through a
    # 1.5e4 S contact is a 7e-9 V drop on 0.3 V potentials, known to ~1e-8 of itself, not 1e-9
    G = system.net.G
    assert (np.abs(st.current - ref.current)
            <= 1e-9 * np.abs(ref.current) + 1e-12 * np.abs(ref.current).max() + 2 * G * dv).all()
    v, i = pr.mesh_values(u)
    assert v[1] == pytest.approx(ref.mesh_voltage[1], rel=1e-12)
    assert i[0] == pytest.approx(-5.0, rel=1e-10)
    Y = pr.conductance_matrix()
    assert np.allclose(Y, Y.T, rtol=1e-9)
    assert Y[0, 0] == pytest.approx(1.0 / (ref.mesh_voltage[1] - 0.3) * 5.0, rel=1e-9)
