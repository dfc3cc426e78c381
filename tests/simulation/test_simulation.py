"""The time-stepping Simulation: re-solve triggers, solve_system, timed changes, static beds and
the restart round trip (the end-to-end `granucond run` with its outputs read back is in
tests/behaviour/test_run.py)."""

import math

import numpy as np
import pytest

from granucond_fmu import gallery
from granucond_fmu.gallery import poured_box_toml, servo_motion_toml
from granucond_fmu.errors import SceneError
from granucond_fmu.scene import parse_scene
from granucond_fmu.simulation import Simulation

from tests.support import SERVO, scene_text


def scene(duration=0.01, lid_z=0.0037, lid_motion="", conductivity="", extra=""):
    return parse_scene(scene_text(duration, lid_z, lid_motion, conductivity, extra))




def test_resolves_follow_the_neighbour_list_and_the_skin_distance():
    sc = scene(duration=0.01, lid_motion=SERVO)
    sim = Simulation(sc)
    sim.initialize()
    assert sim.dem is not None and sim.solves == 1
    builds, solves = [], []
    for k in range(1, 11):
        sim.advance(0.001 * k)
        builds.append(sim.dem.n_builds)
        solves.append(sim.solves)
    # a solve after each neighbour-list rebuild (checked every chunk of steps), never without cause
    assert solves[-1] >= 1 + (builds[-1] - builds[0]) // 2 and solves[-1] > 1
    assert solves[-1] <= builds[-1] + 20 * 10
    # at a solve the network matches the particles: no particle moved more than skin_distance
    moved = np.linalg.norm(sim.dem.positions() - sim.policy.x_solved, axis=1).max()
    assert moved <= sc.skin_distance() + 1e-12 or sim.dem.n_builds == sim.policy.builds_solved
    r = sim.probe_values()
    # Tellegen's two-electrode current is (I, -I) by construction (electrics/system.py); 1e-9
    # holds for the Kirchhoff sums too, at this bed's contrast
    assert r["lid.current"] > 0 and math.isclose(r["lid.current"], -r["floor.current"],
                                                 rel_tol=1e-9)


def test_static_bed_takes_no_dem_step_and_changes_values_by_superposition():
    sc, R = gallery.chain(n=6)
    sim = Simulation(sc)
    sim.initialize()
    assert sim.dem is None and sim.solves == 1
    sim.advance(1.0)  # nothing moves, no heat transfer: nothing to do
    assert sim.solves == 1
    sim.set_electrode("lid", 3.0)
    assert sim.superpositions == 1
    # R is the closed form of the intended overlaps; the centres' rounding moves each overlap by
    # eps |z| / delta <= 6.6e-13 (z <= 5.5 mm, delta = 2 um), G by half that: <= 3.3e-13 with
    # the superposition's roundings (measured 136 eps = 3e-14); 1e-12
    assert sim.probe_values()["lid.current"] == pytest.approx(3.0 / R, rel=1e-12)
    solves = sim.solves
    sim.set_electrode("lid", -2.0)  # the port basis exists: no solve at all
    # bound: as above
    assert sim.solves == solves and sim.probe_values()["lid.current"] == pytest.approx(-2.0 / R,
                                                                                       rel=1e-12)


def test_static_bed_heats_up_by_its_joule_power():
    sc, R = gallery.chain(n=4, enable_electric_heating=True, voltage=0.01)
    sc.heat_transfer = {"initial_temperature": 300.0, "interval": 1}
    sim = Simulation(sc)
    sim.initialize()
    E0 = sim.thermal_energy()
    sim.advance(0.5)
    P = sim.result.heating_power
    # the overlaps' rounding as above (<= 3.3e-13) twice over V^2 / R; 1e-10 (measured 1 eps)
    assert P == pytest.approx(0.01 ** 2 / R, rel=1e-10)
    # adiabatic meshes: the energy rises by P t exactly, to the ledger's rounding (n + 12) eps
    # C T (tests/simulation/test_ledger.py): n = 15 heat steps, C T = 37 P t: 2.2e-13 of P t
    assert sim.thermal_energy() - E0 == pytest.approx(P * 0.5, rel=1e-9)


def test_solve_system_switch_by_a_timed_change():
    mods = """
[[modify]]
time = 0.004
solve_system = "yes"

[[modify]]
time = 0.006
mesh = "lid"
voltage = 0.02
"""
    sc = scene(duration=0.008, lid_z=0.0037, conductivity='solve_system = "no"',
               lid_motion=SERVO, extra=mods)
    sim = Simulation(sc)
    sim.initialize()
    assert sim.solves == 0 and sim.result is None
    sim.advance(0.003)
    assert sim.solves == 0
    assert np.all(sim.dem.heat.source == 0.0)  # no heat without solve_system
    sim.advance(0.005)
    assert sim.solves >= 1 and sim.result is not None
    sim.advance(0.006)  # the voltage change at 0.006 s: on the same network, a superposition
    assert sim.superpositions == 1
    r = sim.probe_values()
    assert r["lid.voltage"] == 0.02
    fresh = sim.system.solve(sim.values)
    # superposition against a direct solve refined to 64 eps of the span: Tellegen's sums over
    # the bed's contacts, ~20 eps; 1e-9 catches a superposition of the old voltage
    assert r["lid.current"] == pytest.approx(fresh.mesh_current[1], rel=1e-9)


def test_modify_cannot_change_an_electrode_kind():
    with pytest.raises(SceneError, match="voltage electrode; a current cannot be set"):
        scene(extra='[[modify]]\ntime = 0.001\nmesh = "lid"\ncurrent = 1.0\n')


def test_restart_continues_exactly_like_an_uninterrupted_run(tmp_path):
    a = Simulation(scene(duration=0.006, lid_motion=SERVO))
    a.advance(0.003)
    blob = a.get_state()
    a.advance(0.006)
    b = Simulation(scene(duration=0.006, lid_motion=SERVO))
    b.set_state(blob)
    assert b.time == pytest.approx(0.003, abs=a.dem.dt)  # the DEM advances in whole steps
    b.advance(0.006)
    ra, rb = a.probe_values(), b.probe_values()
    for k in ra:
        assert ra[k] == rb[k] or (math.isnan(ra[k]) and math.isnan(rb[k])), k
    assert np.array_equal(a.dem.positions(), b.dem.positions())
    assert np.array_equal(a.temperatures(), b.temperatures())
    assert np.array_equal(a.result.particle_potential, b.result.particle_potential,
                          equal_nan=True)


def test_lid_contacts_formed_within_microns_trigger_a_solve():
    """An FCC block in a die under a lid servo: the lid's contacts form while no sphere moves by
    skin_distance and the neighbour list is not rebuilt; the contact count triggers the solve."""
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
    from validation.dem_report import fcc_die_resistance

    # a slow lid: it moves ~10 um, less than skin/2, so the list is never rebuilt
    R, F, contacts = fcc_die_resistance(1e8, True, n=500, duration=0.01, solve_at_end=False,
                                        vmax=0.002)
    assert F > 0.01 and math.isfinite(R) and R > 0
