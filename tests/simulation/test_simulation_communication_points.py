"""The outputs at a communication point are those of the packing there, however time was cut.

A circuit host steps an FMU at microseconds, far below one DEM step; a run writes probes rows or
restart files at intervals of its own. Whatever sequence of steps leads to a time, the outputs there
(resistance, electrode currents, port conductances) must be those of a static solve of the packing
the DEM has reached, and the run itself (DEM, heat, the network that drives the Joule heat) must not
depend on the cut (simulation.py `_advance_dem`, resolve.py).
"""

import os

import numpy as np
import pytest

from granucond_fmu import gallery
from granucond_fmu.electrics.ports import port_relation
from granucond_fmu.electrics.system import ElectricSystem
from granucond_fmu.geometry.packings import fcc_block
from granucond_fmu.network.build import build_network
from granucond_fmu.scene import parse_scene
from granucond_fmu.simulation import Simulation

from tests.support import SERVO, scene_text

T_END = 5e-4  # [s]: about 190 DEM steps of the die below, the lid pressing the block


@pytest.fixture(scope="module")
def die_text(tmp_path_factory):
    """108 copper spheres in FCC order in a die, a servo lid pressing them (gravity off): the
    lid's contacts and every overlap change at each DEM step (validation/dem_report.py)."""
    r = 0.5e-3
    x = fcc_block(108, r, 1.0, 0.0)
    lo, hi = x.min(0) - r, x.max(0) + r
    csv = os.fspath(tmp_path_factory.mktemp("die") / "bed.csv")
    np.savetxt(csv, np.c_[x, np.full(len(x), r)], delimiter=",", header="x,y,z,radius",
               comments="")
    return gallery.fcc_die_toml(csv, lo, hi, youngs_modulus=1e8, area_correction="no",
                                force=1.0, max_velocity=0.02, duration=0.03)


def packing_solve(sim):
    """(mesh currents [A], bed resistance [Ohm], port conductances (k, k) [S]) of a fresh static
    solve of the packing the Simulation's DEM holds now, built from its contacts by the public
    network builder and solved by a new Kirchhoff system: the reference."""
    pairs, walls = sim.dem.contacts()
    sim.dem.update_scene()
    net = build_network(sim.scene, pairs, walls)
    kinds = [sim.electrode_kind(m) for m in sim.electrode_ids]
    c = sim.scene.conductivity
    system = ElectricSystem(net, kinds, solver=c.solver, tol=c.hypre_convergence_tolerance)
    state = system.solve(sim.values)
    v, i = state.mesh_voltage, state.mesh_current
    R = (v[0] - v[1]) / i[0] if i[0] != 0 else np.inf
    return i, R, port_relation(system).conductance_matrix()


def assert_outputs_are_the_packings(sim, out):
    """The Simulation's outputs (a StepOutputs with a probes row and Y) against packing_solve.
    Bound: the solver's relative tolerance (hypre_convergence_tolerance, which both solves
    meet; for the direct solver this scene chooses, rounding only), on the currents' scale."""
    i_ref, R_ref, Y_ref = packing_solve(sim)
    tol = sim.scene.conductivity.hypre_convergence_tolerance
    row = out.row
    i = np.array([row[f"{m}.current"] for m in sim.electrode_ids])
    scale = np.abs(i_ref).max()
    assert np.abs(i - i_ref).max() <= tol * scale, (row["time"], i, i_ref)
    if np.isfinite(R_ref):
        assert abs(row["electric_resistance"] - R_ref) <= tol * R_ref, row["time"]
    else:  # the lid not yet touching: no current, an open bed in both
        assert not np.isfinite(row["electric_resistance"]) and not i.any(), row["time"]
    Y = out.Y if out.Y is not None else sim.port_conductances()
    assert np.abs(Y - Y_ref).max() <= tol * np.abs(Y_ref).max(), row["time"]


@pytest.mark.parametrize("h", [T_END, 1e-5, 1e-6, 1e-7])
def test_every_communication_point_shows_the_packing_there(die_text, h):
    """Steps of 1e-7, 1e-6, 1e-5 s (most take no DEM step: dt = 2.6 us) and one of 5e-4 s: at
    every point checked, and at the end, the outputs equal a static solve of the packing; the
    DEM reaches the same state whatever the cut. Before the fix, the end resistance was 13-28 %
    above the packing's (the network of the last triggered re-solve)."""
    sim = Simulation(parse_scene(die_text), want_ports=True)
    sim.initialize()
    n = int(round(T_END / h))
    every = max(1, n // 40)  # 40 points per run checked against a fresh solve, and the last
    for k in range(1, n + 1):
        out = sim.step(k * h, None, True)
        if k % every == 0 or k == n:
            assert_outputs_are_the_packings(sim, out)
    ref = Simulation(parse_scene(die_text), want_ports=True)
    ref.advance(T_END)
    assert np.array_equal(sim.dem.positions(), ref.dem.positions())  # the DEM: bit for bit
    assert sim.dem.steps == ref.dem.steps == int(T_END / sim.dem.dt + 1e-6)


@pytest.mark.parametrize("pieces", [40, 137])
def test_a_run_cut_into_small_advances_heats_as_the_uncut_run(pieces):
    """The poured, heated box under a servo lid (heat steps every 10 DEM steps), advanced in one
    piece and in 40 pieces of 0.1 ms (4 DEM steps, a twelfth of a re-solve chunk of 50) or 137
    pieces (not commensurate with the DEM step: most communication points fall inside one). The
    DEM is the same bit for bit (the mechanics does not see the cut); each piece ends on the
    packing's network (a reported solve); and the heat is the uncut run's to the bit: the
    solves that heat are those of the grid checks, which see the same packings, and take effect
    at the same grid times, so the ledger and the heat transfer run the same floating-point
    operations (a solve that a communication point reports feeds nothing; resolve.py). The
    scene's direct solver makes that exact: an iterative one warm-starts from the last solve,
    reported or not, and would agree to its tolerance instead."""
    text = scene_text(0.004, lid_motion=SERVO)
    a = Simulation(parse_scene(text))
    a.advance(0.004)
    b = Simulation(parse_scene(text))
    for k in range(1, pieces + 1):
        b.advance(0.004 * k / pieces)
        assert b.policy.steps_built == b.dem.steps  # the packing's network at each point
    assert b.solves > a.solves  # the communication points' solves were made, and reported
    assert np.array_equal(a.dem.positions(), b.dem.positions())
    ea, eb = a.energy_balance(), b.energy_balance()
    assert ea["joule_heat"] > 0.0 and (a.temperatures() > 293.15).any()  # it heats
    assert eb == ea  # electric, joule_heat, stored, baths and owed, bit for bit
    assert np.array_equal(a.temperatures(), b.temperatures())
    for sim, e in ((a, ea), (b, eb)):  # and the ledger closes
        # bound: the rounding of sum C T at 293 K, (n + 12) eps C T (test_ledger.py derives
        # it), a heat step per DEM step counted (they come every 10)
        tol = (sim.dem.steps + 12) * np.finfo(float).eps * sim.thermal_energy()
        assert abs(e["stored"] + e["baths"] + e["owed"] - e["joule_heat"]) <= tol
    ra, rb = a.probe_values(), b.probe_values()
    assert rb["electric_resistance"] == ra["electric_resistance"]  # the same packing, solved


def test_the_conductance_drift_re_solves_a_pressed_bed_between_the_other_triggers(die_text):
    """The die's lid pressing the FCC block: overlaps deepen while no contact opens or closes
    and no sphere moves by a skin distance. With conductance_tolerance the chunk checks see the
    drift and re-solve; at its limit (0.5) fewer solves happen (the seed's triggers alone: 30
    against 35 in 4 ms here, the signature re-solving most chunks as the lid's contacts form)."""
    tight = Simulation(parse_scene(die_text), want_ports=True)
    tight.advance(4e-3)
    loose_text = die_text.replace("[enable_electrical_conductivity]\n",
                                  "[enable_electrical_conductivity]\nconductance_tolerance = 0.5\n")
    assert loose_text != die_text
    loose = Simulation(parse_scene(loose_text), want_ports=True)
    loose.advance(4e-3)
    assert tight.solves > loose.solves


def test_a_timestep_longer_than_the_duration_is_refused():
    """0 DEM steps would present the packing at t = 0 as the result of the run."""
    from granucond_fmu.errors import SceneError

    text = scene_text(0.001).replace("[simulation]\n", "[simulation]\ntimestep = 0.01\n", 1)
    with pytest.raises(SceneError, match="timestep = 0.01 s is longer than duration"):
        Simulation(parse_scene(text)).initialize()
