"""The Joule heat put into the particles is the integral of the heat sources on the Simulation's
(the host's) clock, for communication windows that do not fall on the DEM's grid (windows shorter
than the DEM step once left 1.4-1.6e-3 of the circuit's energy out of the particles, and the
ledger, on the heat's own clock, did not see it).

The host side is computed here from the outputs alone: the joule_power the Simulation reports
after a set_electrodes that changes a value, held until the next such set_electrodes, or until a
re-solve on the DEM's grid changes it (reported to on_step at an intermediate chunk's end). The
solve at a communication point (an advance's end after DEM steps) reports the packing there but
does not heat (resolve.py: so that the heat does not depend on how time is cut): a set_electrodes
of the same values keeps the power in effect.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from granucond_fmu.scene.toml import load_scene
from granucond_fmu.simulation import CHUNK, Simulation

from tests.support import testing


@pytest.fixture(scope="module")
def dem_scene(tmp_path_factory) -> Path:
    """The small copper bed (500 spheres) with DEM and heat transfer, the floor a bath at
    293.15 K, the lid oscillating on the packing; skin_distance 1e-12 m: every chunk of DEM
    steps re-solves the network (new sources in the middle of the run)."""
    p = tmp_path_factory.mktemp("energy") / "dem_heat.toml"
    text = testing.static_scene_toml(p, heat=True).read_text()
    for old, new in (('voltage = 0.01\n', ('voltage = 0.01\n\n[mesh.motion]\nkind = "oscillation"\n'
                                          'direction = [0.0, 0.0, -1.0]\namplitude = 2e-7\n'
                                          'frequency = 200.0\n')),
                     ('enable_electric_heating = "yes"\n',
                      'enable_electric_heating = "yes"\nskin_distance = 1e-12\n')):
        assert old in text
        text = text.replace(old, new, 1)
    text += '\n[simulation]\nduration = 1.0\ntimestep = "auto"\ngravity = [0.0, 0.0, 0.0]\n'
    p.write_text(text)
    return p


def drive(sim: Simulation, h: float, n: int, t0: float = 0.0, v0: float = 0.5,
          ramp: float = 0.5, powers: list | None = None) -> float:
    """n windows of h [s] from t0: the lid's voltage ramps from v0 by `ramp` [V] over them
    (set_electrodes, then advance); returns the host's energy [J]: each joule_power the
    Simulation reports times the time it holds on the host's clock (powers: gets each power
    [W] with the time it took effect [s])."""
    E = 0.0
    t = t0
    in_effect = powers[-1][1] if powers else None  # the power a previous drive left in effect
    for k in range(n):
        u = [0.0, v0 + ramp * k / n]
        changed = not np.array_equal(sim.values, u)
        sim.set_electrodes(u)
        if changed or in_effect is None:
            in_effect = sim.probe_values()["joule_power"]
        pieces = [(t, in_effect)]

        def seen(s, t=t, pieces=pieces):
            if s.time < t + h:  # an intermediate chunk's end: a re-solve's power from then on
                pieces.append((s.time, s.probe_values()["joule_power"]))

        sim.advance(t + h, on_step=seen)
        in_effect = pieces[-1][1]
        ends = [a for a, _ in pieces[1:]] + [t + h]
        E += sum(P * (b - a) for (a, P), b in zip(pieces, ends))
        if powers is not None:
            powers += pieces
        t += h
    return E


@pytest.mark.parametrize("frac, steps", [(1 / 3, 20), (1 / 7.3, 20), (2.7, 70), (13.3, 70)])
def test_heat_is_the_host_integral_of_the_joule_power(dem_scene, frac, steps):
    """Windows of h = frac x the DEM step, not commensurate with it (1/3, 1/7.3: several windows
    per DEM step; 2.7, 13.3: several DEM steps per window, 13.3 across a chunk's re-solve),
    the voltage ramping: stored + baths + owed = the host's sum of P h to the rounding of sum C T
    (below); before, heat steps of dt at the latest sources missed
    1e-3-1e-2 (stored + baths alone, without the owed term, is that far off here too)."""
    sim = Simulation(load_scene(dem_scene))
    sim.initialize()
    dt = sim.dem.dt
    h = frac * dt
    solves0 = sim.solves
    powers = []
    E_host = drive(sim, h, round(steps / frac), powers=powers)
    assert sim.solves - solves0 >= 2  # re-solves in the run (new sources while it runs)
    e = sim.energy_balance()
    assert e["baths"] > 0.0  # the floor bath takes heat: the ledger's bath term is exercised
    # both are sums of <= 150 positive P (b - a), each difference of clocks ~n h rounding by
    # eps n h: <= 2 n eps = 7e-14 relative; 1e-12
    assert e["joule_heat"] == pytest.approx(E_host, rel=1e-12)
    assert e["electric"] == pytest.approx(E_host, rel=1e-12)  # beta = 1
    # Where the bound comes from: stored = sum C T - sum C T0 cancels (C T = 263 J against a
    # heat of ~0.1 J). Each heat step rounds every T by eps/2 |T|, n steps n eps/2 C T; the two
    # pairwise sums of 500 C T round by ~log2(500) eps/2 C T each, 9 eps together; the Joule and
    # bath sums are 1e-3 of C T. So the ledger closes to (n + 12) eps C T, a heat step per DEM
    # step at most (measured 2..4 eps C T; a bound of 1e-10 of the heat is 2x to 4x the worst
    # case here, and fails where the heat is smaller, as after 3 DEM steps below)
    tol = (sim.dem.steps + 12) * np.finfo(float).eps * sim.thermal_energy()
    assert abs(e["stored"] + e["baths"] + e["owed"] - E_host) <= tol
    # only the current partial DEM step is owed: the last power in effect (a re-solve after
    # the last chunk takes effect at the window's end) over sim.time - dem.time < dt
    P = powers[-1][1]
    # sim.time - dem.time is a difference of clocks ~n dt: eps n dt absolute, so P eps n dt ~
    # eps E_host absolute (450 of them); relative 1e-9 where the owed time is not tiny
    assert e["owed"] == pytest.approx(P * (sim.time - sim.dem.time), rel=1e-9, abs=1e-13 * E_host)


def test_owed_is_paid_on_the_next_heat_step(dem_scene):
    """After a window that ends inside a DEM step the owed heat is the sources times the time
    past the DEM's grid point; the next DEM step puts it into the particles (owed then zero on
    the grid) and the balance closes with nothing owed."""
    sim = Simulation(load_scene(dem_scene))
    sim.initialize()
    dt = sim.dem.dt
    powers = []
    E = drive(sim, 2.5 * dt, 1, powers=powers)
    e = sim.energy_balance()
    assert sim.dem.steps == 2 and e["owed"] > 0.0
    # 2.5 dt - 2 dt on the clocks: eps 2.5 dt against 0.5 dt, ~5 eps (measured 1 eps); 1e-9
    # catches the owed time off by a DEM step or the power of another window
    assert e["owed"] == pytest.approx(powers[-1][1] * 0.5 * dt, rel=1e-9)
    # to the grid point 3 dt with the same voltage: the window's power held, then paid in full
    E += drive(sim, 0.5 * dt, 1, t0=2.5 * dt, v0=0.5, ramp=0.0, powers=powers)
    e = sim.energy_balance()
    assert sim.dem.steps == 3
    # the clocks 2.5 dt + 0.5 dt and 3 dt differ by ~eps 3 dt: P eps 3 dt ~ eps E (450 of them)
    assert abs(e["owed"]) <= 1e-13 * E
    # the ledger's bound of the first test, (n + 12) eps C T (1e-10 E was 2.3x the measured here)
    tol = (sim.dem.steps + 12) * np.finfo(float).eps * sim.thermal_energy()
    assert abs(e["stored"] + e["baths"] - E) <= tol
    assert CHUNK > 3  # (no re-solve check in between: the chunk is not over)


def test_static_path_is_exact_durations_bit_for_bit(static_bed_toml):
    """The static bed (no DEM) advances its heat by the exact durations with the sources of each
    window: the Simulation's temperatures equal, bit for bit, a HeatTransfer driven by hand
    with the same sources and durations; nothing is owed and the ledger closes."""
    scene = static_bed_toml
    sim = Simulation(load_scene(scene))
    sim.initialize()
    ref = Simulation(load_scene(scene))
    ref.initialize()
    h = 3.7e-5
    for k in range(12):
        u = [0.0, 0.5 + 0.05 * k]
        sim.set_electrodes(u)
        ref.set_electrodes(u)
        q = ref.result.particle_heat.copy()
        sim.advance((k + 1) * h)
        ref.heat.set_sources(q)
        ref.heat.advance((k + 1) * h - k * h)
    assert np.array_equal(sim.temperatures(), ref.heat.T)
    e = sim.energy_balance()
    assert e["owed"] == 0.0
    # the first test's (n + 12) eps C T, n = 12 heat steps (h < the stable step): 1.4e-12 J
    # against 13.6 J of heat (1e-10 of it is 1e3x that)
    assert abs(e["stored"] + e["baths"] - e["joule_heat"]) <= 1e-10 * e["joule_heat"]


def test_restart_with_owed_heat_continues_bit_for_bit(dem_scene):
    """A state saved with heat owed (the window ends inside a DEM step) continues as the run
    that was not interrupted: temperatures, the ledger and the owed heat to the bit; a state
    without the owed entries (an older GranuCond) reads as nothing owed from the last step."""
    a = Simulation(load_scene(dem_scene))
    a.initialize()
    dt = a.dem.dt
    h = dt / 3.1
    drive(a, h, 7)
    assert a.energy_balance()["owed"] != 0.0
    blob = a.get_state()
    b = Simulation(load_scene(dem_scene))
    b.set_state(blob)
    assert b.energy_balance() == a.energy_balance()
    for s in (a, b):
        drive(s, h, 9, t0=7 * h, v0=0.7, ramp=0.1)
    assert np.array_equal(a.temperatures(), b.temperatures())
    assert a.energy_balance() == b.energy_balance()

    from granucond_fmu.io import state_file

    header, arrays = state_file.loads(a.get_state(), "state")
    del arrays["energy/owed"]
    del header["sim"]["energy"]["owed_clock"]
    c = Simulation(load_scene(dem_scene))
    c.set_state(state_file.dumps(header, arrays))
    k = c.dem.heat.settings.interval
    assert c.ledger.owed_clock == (c.dem.steps - c.dem.steps % k) * c.dem.dt
    assert not c.ledger.owed.any()


def test_solve_then_advance_heats_with_the_solved_sources(dem_scene):
    """solve() of a moving scene, then advance(): the DEM built on the solved packing gets the
    solve's Joule heat (it had none until the first re-solve, while the ledger counted it)."""
    sim = Simulation(load_scene(dem_scene))
    P = sim.solve([0.0, 0.5]).joule_power
    sim.advance(3e-7)  # 3.8 DEM steps of 7.85e-8 s: the re-solve after them counts from 3e-7
    e = sim.energy_balance()
    # one power over clock differences ~3e-7 s: a few eps
    assert e["joule_heat"] == pytest.approx(P * 3e-7, rel=1e-12)
    # the first test's (n + 12) eps C T: 3.6e-3 J of heat against C T = 263 J, where 1e-10 of
    # the heat was 0.6 of what this very run measured (3.7 eps C T)
    tol = (sim.dem.steps + 12) * np.finfo(float).eps * sim.thermal_energy()
    assert abs(e["stored"] + e["baths"] + e["owed"] - e["joule_heat"]) <= tol
