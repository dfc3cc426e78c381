"""Port relation: k basis solves give the hybrid matrix H and the port conductances Y."""

import numpy as np
import pytest

from granucond_fmu import gallery
from granucond_fmu.electrics.system import ElectricSystem
from granucond_fmu.network.build import build_network
from granucond_fmu.electrics.ports import port_relation

# a gallery closed form against the network built from positions: 2e-12 of a G at worst (1 um
# overlaps measured from positions of <= 1.2e-2 m; see tests/electrics/test_system.py): 1e-11
GEOMETRY_RTOL = 1e-11


def _system(scene):
    kinds = ["voltage" if m.kind == "voltage" else "current" for m in scene.electrodes()]
    return ElectricSystem(build_network(scene), kinds, solver="direct")


def test_two_plate_chain_port_matrix_is_one_over_R():
    scene, R = gallery.chain(n=6)
    pr = port_relation(_system(scene))
    # the geometric rounding of R's contacts (GEOMETRY_RTOL above)
    assert np.allclose(pr.H, np.array([[1, -1], [-1, 1]]) / R, rtol=GEOMETRY_RTOL, atol=0)
    # no current electrode: Y is H reduced onto nothing, a few roundings of H's entries (measured 0)
    assert np.allclose(pr.conductance_matrix(), pr.H, rtol=1e-12, atol=0)


def test_bridge_port_conductances_follow_the_circuit():
    scene, R = gallery.zero_current_bridge()
    pr = port_relation(_system(scene))
    g = 2.0 / R  # floor-bridge and bridge-lid: two wall contacts in series each, R = 4/G_wall
    Y = pr.conductance_matrix()
    expect = g * np.array([[1, -1, 0], [-1, 2, -1], [0, -1, 1]])
    # the zeros: entries of size <= 2 g that cancel, and each basis current to 2 x 64 EPS of the
    # span against a contact drop span / 4 (1.1e-13 g); measured 4 EPS g
    zero = 1e-12 * g
    assert np.allclose(Y, expect, rtol=GEOMETRY_RTOL, atol=zero)
    # the Schur complement of the symmetric H, and the row sums of a Laplacian: as the zeros above
    assert np.allclose(Y, Y.T, rtol=0, atol=zero) and np.allclose(Y.sum(axis=1), 0, atol=zero)
    # hybrid outputs: the bridge voltage for a 3 mA injection, floor 0 V, lid 2 V (the contacts'
    # geometric rounding, 3e-13 of each G, moves it off 1 V by as much; measured 4e-16)
    v, i = pr.mesh_values([0.0, 3e-3, 2.0])
    assert v[1] == pytest.approx(1.0 + 3e-3 / (2 * g), rel=GEOMETRY_RTOL)  # as said above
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
    # (the bound: 2 G dv from the potentials, the rest the relative and absolute rounding of the
    # products G dV)
    assert (np.abs(st.current - ref.current)
            <= 1e-9 * np.abs(ref.current) + 1e-12 * np.abs(ref.current).max() + 2 * G * dv).all()
    v, i = pr.mesh_values(u)
    assert v[1] == pytest.approx(ref.mesh_voltage[1], rel=1e-12)  # dv against 0.3 V: 2.4e-14
    # the floor's current is a sum of G (V_i - V_floor) over its contacts, each V within dv:
    # 2 dv sum G_floor of 5 A (4.3e-11 here, dv = 4.4e-15 V; measured 3e-12; it was 1e-10)
    gw = float(system.net.wG[system.net.wm == 0].sum())
    assert i[0] == pytest.approx(-5.0, rel=2 * dv * gw / 5.0)  # the bound just derived
    Y = pr.conductance_matrix()
    # each Y entry: a plate's Kirchhoff sum in a unit basis solve, 2 x 64 EPS per potential times
    # R sum G_wall (~17): 5e-13 (measured 3e-16)
    assert np.allclose(Y, Y.T, rtol=1e-11, atol=0)
    # Y_00 against 5 A over V_lid - 0.3 V = 1.5e-4 V: a difference of potentials that carry dv each
    drop = ref.mesh_voltage[1] - 0.3
    assert Y[0, 0] == pytest.approx(5.0 / drop, rel=2 * dv / drop + 1e-11)  # + Y's own, above
