"""No silent wrong physics in dynamic scenes (issue 10, section 2): a DEM that blows up stops
with the step and its stable limit; every mesh with a temperature is a heat bath; motions start
from where the mesh is; the re-solve trigger sees the contact set, not its counts; solve() then
advance() moves the bed; the FMU's fast path and the full state report one set of electrode
values at 1e12 conductance contrast."""

from __future__ import annotations

import math

import numpy as np
import pytest

from granucond_fmu import gallery
from granucond_fmu.dem import DEM, DEMSettings
from granucond_fmu.dem.walls import MeshMotion
from granucond_fmu.errors import GranuCondError
from granucond_fmu.geometry.primitives import plate
from granucond_fmu.scene import Mesh, parse_scene
from granucond_fmu.scene.schema import MOTION, SIMULATION
from granucond_fmu.simulation import Simulation
from granucond_fmu.thermal.conduction import HeatSettings

R = 0.5e-3


def dynamic(scene, **keys):
    """The scene with a [simulation] table of the schema's defaults and `keys`."""
    sim = {k: v.default for k, v in SIMULATION.items()}
    sim.update(keys)
    scene.simulation = sim
    return scene


def motion(**keys) -> dict:
    """A [mesh.motion] table of the schema's defaults and `keys`."""
    m = {k: v.default for k, v in MOTION.items()}
    m.update(keys)
    return m


def box_text(lid_motion="", extra="", duration=0.004, lid_z=0.0037):
    """64 softened copper spheres poured into a box die under a lid (tests/simulation/test_simulation.py)."""
    return gallery.poured_box_toml(
        n=64, radius_min=0.45e-3, radius_max=0.45e-3, insert_half_width=0.002,
        insert_height=0.004, die_half_width=0.0021, die_height=0.01, lid_z=lid_z,
        lid_size=0.0042, lid_voltage=0.01, lid_motion=lid_motion, duration=duration, seed=3,
        material="cu", extra=extra)


# --- 1. blow-up -------------------------------------------------------------------------------
def test_a_step_7x_the_stable_limit_stops_with_the_step_and_the_limit():
    """The default scene at timestep = 1e-4 s (7 x the stable limit 1.42e-5 s) ran to its end
    with the bed exploded (24 m/s, spheres 8 cm away) and exit 0; it now stops within 0.02 s
    naming the time, the step and the limit."""
    sc = gallery.default_scene()
    sc.simulation["timestep"] = 1e-4
    sc.simulation["duration"] = 0.02
    sim = Simulation(sc)
    with pytest.raises(GranuCondError) as ei:
        sim.advance(0.02)
    msg = str(ei.value)
    lim = sim.dem.dt_limit
    # a bracket of +-7 % about the default scene's 1.42e-5 s (the Hertz collision time of its
    # stiffest pair over its safety factor), not a rounding bound: a factor 2 or sqrt(2) in the
    # limit falls outside
    assert 1.3e-5 < lim < 1.5e-5
    assert "blew up at t = " in msg and "timestep 0.0001 s" in msg
    assert f"dt_limit) {lim:.4g} s" in msg and 'timestep = "auto"' in msg
    assert sim.dem.time < 0.02


def test_an_unstable_step_is_said_once_in_the_users_log_then_stops():
    """Three stacked spheres at 500 x the stable step, with a user's log (as `granucond run`
    gives): one warning line in the log at the start and no Python UserWarning beside it (its
    source line printed next to the log's own line), then the blow-up as a GranuCondError."""
    import warnings

    sc, _ = gallery.chain(n=3)
    dynamic(sc, timestep=1e-3, duration=0.05)
    lines = []
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        sim = Simulation(sc, log=lines.append)
        sim.initialize()
    assert [str(w.message) for w in caught] == []
    assert len(lines) == 1 and lines[0].startswith("granucond: warning: DEM time step dt = 0.001")
    assert "stable limit" in lines[0]
    with pytest.raises(GranuCondError, match="blew up at t = "):
        sim.advance(0.05)


def test_a_servo_at_1e3_m_per_s_is_stopped_naming_the_mesh():
    """The lid driven through the bed by a servo's max_velocity of 1e300 m/s (refused by the
    scene's number limit now) or 1e3 m/s ran to exit 0."""
    servo = gallery.servo_motion_toml(target_force=0.5, max_velocity=1e3)
    sim = Simulation(parse_scene(box_text(lid_motion=servo)))
    with pytest.raises(GranuCondError) as ei:
        sim.advance(0.004)
    assert "mesh 'lid' moves at 1e+03 m/s" in str(ei.value)
    assert "max_velocity" in str(ei.value)


def test_nan_velocity_is_a_blowup():
    sc, _ = gallery.chain(n=2)
    d = DEM(dynamic(sc, gravity=[0.0, 0.0, 0.0]), DEMSettings(gravity=(0.0, 0.0, 0.0)))
    d.v[0, 0] = np.nan
    with pytest.raises(GranuCondError, match="not finite"):
        d.step(3)


def test_the_box_scene_stays_far_below_the_blowup_limit():
    """A pour with a servo lid, checked at every chunk: at most 2 % of the smallest radius per
    step against the limit of 50 %."""
    from granucond_fmu.dem.engine import BLOWUP_STEP_FRACTION

    sim = Simulation(parse_scene(box_text(
        lid_motion=gallery.servo_motion_toml(target_force=0.5, max_velocity=0.05),
        duration=0.01)))
    worst = []

    def watch(s):
        v = np.sqrt((s.dem.velocities() ** 2).sum(axis=1)).max()
        worst.append(v * s.dem.dt / s.dem.r.min())

    sim.advance(0.01, on_step=watch)
    assert 0 < max(worst) < 0.04 * BLOWUP_STEP_FRACTION


# --- 2. heat baths ----------------------------------------------------------------------------
def chain_beside_a_hot_wall(T_wall=400.0):
    """A 4-sphere chain between floor (0 V) and lid (1 mV), both adiabatic electrodes, beside a
    vertical copper wall at x = r - 1 um that touches every sphere: a heat bath at T_wall [K]
    that is no electrode (a heated die wall)."""
    sc, _ = gallery.chain(n=4, voltage=0.001, enable_electric_heating=True)
    zmid = float(sc.particles.x[:, 2].mean())
    wall = Mesh("wall", plate((R - 1e-6, 0.0, zmid), 6 * R, 10 * R, "x", flip=True), "copper",
                temperature=T_wall)
    sc = gallery.make_scene(sc.particles.x, R, meshes=sc.meshes + [wall],
                            enable_electric_heating=True)
    sc.conductivity.meshes = ["floor", "lid"]
    sc.heat_transfer = {"initial_temperature": 300.0, "interval": 1}
    return sc


def test_a_hot_die_wall_that_is_no_electrode_heats_a_static_bed():
    sc = chain_beside_a_hot_wall()
    sim = Simulation(sc)
    sim.initialize()
    assert sim.electrode_ids == ["floor", "lid"]
    E0 = sim.thermal_energy()
    t = 0.05
    sim.advance(t)
    P = sim.result.heating_power
    into_bath = sim.heat.heat_to_baths  # [J], negative: the bath heats the bed
    # energy balance: stored heat = Joule heat + heat out of the bath
    assert sim.thermal_energy() - E0 == pytest.approx(P * t - into_bath, rel=1e-9, abs=0)
    # the bath, not the Joule heat, warms the bed: far more than P t alone would
    assert -into_bath > 100 * P * t
    assert sim.temperature_stats()[0] > 300.0 + 1.0


def test_a_hot_die_wall_that_is_no_electrode_heats_the_dem_bed():
    sc = dynamic(chain_beside_a_hot_wall(), gravity=[0.0, 0.0, 0.0])
    d = DEM(sc, DEMSettings(gravity=(0.0, 0.0, 0.0)),
            heat=HeatSettings(initial_temperature=300.0, mesh_temperature={"wall": 400.0},
                              interval=10))
    e0 = d.thermal_energy()
    d.set_joule_heat([1e-3, 0.0, 0.0, 2e-3])
    d.step(2000)
    t = 2000 * d.dt
    T = d.temperatures()
    assert np.all(T > 300.0 + 1e-3)  # every sphere touches the hot wall
    # stored heat = sources + heat out of the bath, to rounding
    assert d.thermal_energy() - e0 == pytest.approx(3e-3 * t - d.heat.heat_to_baths, rel=1e-9,
                                                    abs=0)
    assert -d.heat.heat_to_baths > 0


# --- 3. continuous motions --------------------------------------------------------------------
def oscillation_offset(A, f, phase, d, tau):
    """A d [sin(2 pi f tau + phase) - sin(phase)] [m]: the oscillation tau [s] after its start."""
    return A * np.asarray(d, float) * (math.sin(2 * math.pi * f * tau + phase) - math.sin(phase))


def test_a_late_oscillation_and_a_switch_by_modify_start_where_the_mesh_is():
    """The lid moves down at 0.1 m/s from start = 0.001 s; a [[modify]] at 0.002 s makes it
    oscillate (0.05 mm, 300 Hz, phase 0.4). Both used to jump: the oscillation was set to
    A sin(2 pi f t + phase) - A sin(phase) of the absolute time."""
    A, f, ph = 5e-5, 300.0, 0.4
    lid_motion = ('[mesh.motion]\nkind = "velocity"\nvelocity = [0.0, 0.0, -0.1]\n'
                  'start = 0.001\n')
    mod = (f'\n[[modify]]\ntime = 0.002\nmesh = "lid"\nmotion = {{ kind = "oscillation", '
           f'direction = [0.0, 0.0, 1.0], amplitude = {A!r}, frequency = {f!r}, '
           f'phase = {ph!r} }}\n')
    sim = Simulation(parse_scene(box_text(lid_motion=lid_motion, extra=mod, lid_z=0.009)))
    sim.initialize()
    dem = sim.dem
    z0 = float(dem.mesh_position("lid")[2])
    sim.advance(0.001)
    t1 = dem.time
    assert float(dem.mesh_position("lid")[2]) == z0  # not moved before its start
    sim.advance(0.002)
    # the velocity motion from t1 on: z = z0 - 0.1 (t - t1), continuous at t1
    t2 = dem.time
    off2 = dem.mesh_displacement("lid")
    # the clock and the offset are running sums of n ~ 100 steps: <= n eps relative each
    # (2e-14); 1e-9 still catches a start a step early or late (1e-2 relative)
    assert off2[2] == pytest.approx(-0.1 * (t2 - t1), rel=1e-9, abs=0)
    assert np.all(dem.mesh_velocity("lid") == [0.0, 0.0, -0.1])
    # the switch: position continuous to the last bit, then the oscillation about it
    sim.advance(0.002 + dem.dt)
    tau = dem.time - t2
    expect = off2 + oscillation_offset(A, f, ph, (0, 0, 1), tau)
    # offset + A sin(w tau + ph): a handful of roundings at |offset| ~ 1e-4 m (ulp 1.4e-20 m);
    # 1e-18 m is ~70 of them, 1e-17 m after the longer run (tau's own rounding times A w)
    np.testing.assert_allclose(dem.mesh_displacement("lid"), expect, rtol=0, atol=1e-18)
    sim.advance(0.004)
    tau = dem.time - t2
    # bound: the comment above (1e-17 m after the longer run)
    np.testing.assert_allclose(dem.mesh_displacement("lid"),
                               off2 + oscillation_offset(A, f, ph, (0, 0, 1), tau), rtol=0,
                               atol=1e-17)
    w = 2 * math.pi * f
    # tau carries the clock's n eps t (~1e-17 s), w tau a few eps: the phase is 4.2 rad
    # (|tan| = 1.7), so the cosine is right to ~1e-13 relative; 1e-9 catches a velocity of the
    # absolute time's phase
    assert dem.mesh_velocity("lid")[2] == pytest.approx(A * w * math.cos(w * tau + ph),
                                                        rel=1e-9, abs=0)


def test_set_motion_keeps_the_offset_and_fixed_stops_the_mesh():
    sc, _ = gallery.chain(n=1)
    sc.particles.x[:, 0] += 0.01  # the sphere is far from the plates: nothing touches them
    d = DEM(dynamic(sc), DEMSettings(gravity=(0.0, 0.0, 0.0)),
            motions={"lid": MeshMotion("velocity", velocity=(0.0, 0.0, 0.2))})
    d.step(40)
    before = d.mesh_displacement("lid")
    d.set_motion("lid", MeshMotion("oscillation", direction=(1.0, 0.0, 0.0), amplitude=1e-4,
                                   frequency=1e3, phase=1.0))
    assert np.array_equal(d.mesh_displacement("lid"), before)
    t_s = d.time
    d.step(1)
    # offset + A (sin(w tau + ph) - sin ph): a handful of roundings of eps A = 2e-20 m and of
    # the offset's ulp; 1e-18 m is ~50 of them, a jump of the offset would be 1e-4 m
    np.testing.assert_allclose(d.mesh_displacement("lid"), before + oscillation_offset(
        1e-4, 1e3, 1.0, (1, 0, 0), d.time - t_s), rtol=0, atol=1e-18)
    d.set_motion("lid", MeshMotion("fixed"))
    here = d.mesh_displacement("lid")
    d.step(5)
    assert np.array_equal(d.mesh_displacement("lid"), here)
    assert np.all(d.mesh_velocity("lid") == 0.0)


# --- 4. the re-solve trigger sees the contact set ---------------------------------------------
def swap_scene():
    """floor (0 V) - sphere 0 - sphere 1 - lid (1 V), and beside them two free pairs: spheres 2
    and 3 overlap by 0.1 um and fly apart, spheres 4 and 5 are 0.1 um apart and close in on each
    other (no gravity): one contact opens while another closes."""
    # the column in equilibrium: equal Hertz forces at the walls (R* = r, 1 um) and between the
    # spheres (R* = r/2, 2^(1/3) um), so that its contacts hold still
    s = 2 * R - 2 ** (1 / 3) * 1e-6
    x = np.array([[0, 0, R - 1e-6], [0, 0, R - 1e-6 + s],
                  [5 * R, 0, 3 * R], [5 * R, 0, 3 * R + 2 * R - 1e-7],
                  [-5 * R, 0, 3 * R], [-5 * R, 0, 3 * R + 2 * R + 1e-7]])
    top = x[1, 2] + R - 1e-6
    meshes = [gallery.plate_mesh("floor", 0.0, 4 * R, voltage=0.0),
              gallery.plate_mesh("lid", top, 4 * R, voltage=1.0)]
    return dynamic(gallery.make_scene(x, R, meshes=meshes), gravity=[0.0, 0.0, 0.0],
                   duration=1.0)


def test_a_contact_opening_while_another_closes_re_solves():
    sim = Simulation(swap_scene())
    sim.initialize()
    dem = sim.dem
    assert sim.solves == 1
    n = 50  # one chunk of DEM steps
    # the free pairs: 2 and 3 apart, 4 and 5 together, each by 0.2 um over the chunk
    v = 0.2e-6 / (n * dem.dt) / 2
    tag = np.argsort(dem.tag)  # internal index of each scene particle
    dem.v[tag[2], 2], dem.v[tag[3], 2] = -v, v
    dem.v[tag[4], 2], dem.v[tag[5], 2] = v, -v
    counts, sig = dem.contact_counts(), sim.policy.signature(sim.dem)
    builds = dem.n_builds
    sim.advance((n + 0.5) * dem.dt)
    assert dem.n_builds == builds  # no list rebuild, no skin-distance move: only the set
    i, j, dd = dem.pair_geometry()
    touching = {tuple(sorted((int(dem.tag[a]), int(dem.tag[b]))))
                for a, b, e in zip(i, j, dd) if e < dem.r[a] + dem.r[b]}
    assert (2, 3) not in touching and (4, 5) in touching
    assert dem.contact_counts() == counts  # the counts cannot see it
    assert sim.policy.signature(sim.dem) != sig
    assert sim.solves == 2  # ... the set does: the network was solved again
    assert all(isinstance(a, int) for a in sim.policy.signature(sim.dem))


def test_the_contact_signature_does_not_depend_on_the_internal_order():
    sc = gallery.fcc_bed(300, seed=2)
    a = DEM(dynamic(sc), DEMSettings(gravity=(0.0, 0.0, 0.0)))
    b = DEM(dynamic(sc), DEMSettings(gravity=(0.0, 0.0, 0.0), sort=False))
    assert not np.array_equal(a.tag, b.tag)
    assert a.contact_signature() == b.contact_signature()
    assert a.contact_signature()[:2] == a.contact_counts()


# --- 5. solve() then advance() ----------------------------------------------------------------
def test_solve_then_advance_moves_the_bed():
    """solve() on a moving scene used to mark it initialized without a DEM: the bed never moved
    and the time jumped to the end."""
    sc = parse_scene(box_text(lid_motion=gallery.servo_motion_toml(target_force=0.5,
                                                                   max_velocity=0.05)))
    x0 = sc.particles.x.copy()
    sim = Simulation(sc)
    res = sim.solve()
    assert sim.dem is None and res is not None
    sim.advance(0.004)
    assert sim.dem is not None and sim.dem.steps > 100
    assert np.abs(sim.dem.positions() - x0).max() > 1e-5  # the bed has fallen
    assert sim.dem.mesh_displacement("lid")[2] < 0  # the servo has moved the lid
    # the same as an initialize()d run
    ref = Simulation(parse_scene(box_text(lid_motion=gallery.servo_motion_toml(
        target_force=0.5, max_velocity=0.05))))
    ref.advance(0.004)
    # the same steps from the same state: the same arithmetic (measured equal to the bit); 1e-12 m
    # is rounding of the 3 mm positions (~1e4 ulps), a bed that never moved is off by > 1e-5 m
    np.testing.assert_allclose(sim.dem.positions(), ref.dem.positions(), rtol=0, atol=1e-12)


# --- 6. one set of electrode values at 1e12 contrast --------------------------------------------
def contrast_chain():
    """floor - A - B - A - A - lid with B of 1e12 x copper's resistivity: the two B contacts
    (1.2e-8 S) carry the whole volt, the others (5.8e3 S, 5e11 x more) drops of 1e-12 V, where a
    Kirchhoff sum at a mesh keeps 4 digits."""
    sc, _ = gallery.chain(n=4)
    mats = [gallery.copper(), gallery.copper("b", rho=gallery.RHO_CU * 1e12)]
    return gallery.make_scene(sc.particles.x, R, meshes=sc.meshes, materials=mats,
                              material=["copper", "b", "copper", "copper"])


@pytest.mark.parametrize("want_ports", [True, False])
def test_port_outputs_conductances_and_probes_agree_at_1e12_contrast(want_ports):
    """Port outputs, Y and probe_values used to differ by 2.2e-5 (Y's rows did not sum to 0):
    the port relation took Kirchhoff sums, the state Tellegen's. Stated: agree to 1e-13."""
    sim = Simulation(contrast_chain(), want_ports=want_ports)
    sim.initialize()
    net = sim.network
    g = 1.0 / math.fsum(list(1.0 / net.G) + list(1.0 / net.wG))
    assert net.G.max() / net.G.min() > 1e11  # the contrast this test is about (contrast_chain)
    u = [0.0, 1.0]
    po = sim.port_outputs(u)
    row = sim.probe_values()
    Y = sim.port_conductances()
    # Tellegen's current I = sum G dV dpsi / V is stationary in the potentials (the solve's error
    # enters squared); left is the rounding of the drops that carry digits (eps of 1 V against
    # the B contacts' 0.5 V), of 6 positive products and their sum, ~16 eps, and g's fsum of the
    # rounded 1/G, ~6 eps: 1e-13 = 450 eps (measured <= 1 eps). The Kirchhoff sums gave 2.2e-5
    tol = 1e-13
    # abs=0 / atol=0 throughout: relative bounds only, none of these values is near 0
    np.testing.assert_allclose(Y, [[g, -g], [-g, g]], rtol=tol, atol=0)
    for k, m in enumerate(("floor", "lid")):
        # tol: above
        assert po.currents[k] == pytest.approx(row[f"{m}.current"], rel=tol, abs=0)
        assert po.currents[k] == pytest.approx((-g, g)[k], rel=tol, abs=0)
    # tol: above
    assert po.power == pytest.approx(row["joule_power"], rel=tol, abs=0)
    assert po.power == pytest.approx(g, rel=tol, abs=0)
    assert po.resistance == pytest.approx(row["electric_resistance"], rel=tol, abs=0)
    # another value on the same network: port outputs against the full superposed state
    po = sim.port_outputs([0.0, 0.3])
    sim.set_electrodes([0.0, 0.3])
    row = sim.probe_values()
    # tol: above (the superposed state is Tellegen's sum again)
    assert po.currents[1] == pytest.approx(row["lid.current"], rel=tol, abs=0)
    assert po.power == pytest.approx(row["joule_power"], rel=tol, abs=0)


def contrast_chain_toml(folder):
    """contrast_chain as a scene file (particles.csv beside it) for the FMU's scene_file."""
    sc = contrast_chain()
    rows = "\n".join(f"{x!r},{y!r},{z!r},{R!r},{m}" for (x, y, z), m in
                     zip(sc.particles.x.tolist(), sc.particles.material))
    (folder / "chain.csv").write_text("x,y,z,radius,material\n" + rows + "\n")
    top = float(np.asarray(sc.mesh_by_id("lid").triangles)[:, :, 2].mean())
    mats = "".join(f"""
[[material]]
name = "{name}"
density = 8900.0
youngsModulus = 1.1e11
poissonsRatio = 0.34
specificElectricalResistance = {rho!r}
""" for name, rho in (("copper", gallery.RHO_CU), ("b", gallery.RHO_CU * 1e12)))
    inter = "".join(f"""
[[material_interaction]]
materials = ["{a}", "{b}"]
contactResistancePrefactor = 1.0
""" for a, b in (("copper", "copper"), ("copper", "b"), ("b", "b")))
    plates = "".join(f"""
[[mesh]]
id = "{mid}"
type = "plate"
center = [0.0, 0.0, {z!r}]
size = [{4 * R!r}, {4 * R!r}]
material = "copper"
voltage = {v!r}
{flip}""" for mid, z, v, flip in (("floor", 0.0, 0.0, ""), ("lid", top, 1.0, "flip = true\n")))
    path = folder / "chain.toml"
    path.write_text(mats + inter + plates + f"""
[particles]
file = "{folder / 'chain.csv'}"

[enable_electrical_conductivity]
meshes = ["floor", "lid"]
""")
    return path


def test_the_fmu_reports_the_full_state_at_1e12_contrast(tmp_path):
    """Through the built FMU (fmpy): the outputs after initialization (the full state) and after
    a changed input (the fast path, port_outputs), and Y_a_b, against 1/R of the network."""
    pytest.importorskip("pythonfmu")
    pytest.importorskip("fmpy")
    from granucond_fmu.scene import load_scene

    from tests.support import testing

    scene = contrast_chain_toml(tmp_path)
    sim = Simulation(load_scene(scene), want_ports=True)
    sim.initialize()
    net = sim.network
    g = 1.0 / math.fsum(list(1.0 / net.G) + list(1.0 / net.wG))
    assert net.G.max() / net.G.min() > 1e11  # the contrast this test is about (contrast_chain)
    bed = testing.Slave(testing.build_once(tmp_path, None))
    # bound: as in the test above (Tellegen's current, ~22 eps), and H u, a rounding more
    tol = 1e-13
    try:
        bed.init(scene_file=str(scene), **{"floor.voltage": 0.0, "lid.voltage": 1.0})
        # tol: the bound above, for the full state and for the fast path below
        assert bed["lid.current"] == pytest.approx(g, rel=tol, abs=0)
        assert bed["floor.current"] == pytest.approx(-g, rel=tol, abs=0)
        assert bed["Y_lid_lid"] == pytest.approx(g, rel=tol, abs=0)
        assert bed["Y_floor_floor"] == pytest.approx(g, rel=tol, abs=0)
        assert bed["Y_floor_lid"] == pytest.approx(-g, rel=tol, abs=0)
        bed.set(**{"lid.voltage": 0.3})
        bed.step(1e-3)
        # tol: as above (0.3 and 0.09 add a rounding each)
        assert bed["lid.current"] == pytest.approx(0.3 * g, rel=tol, abs=0)
        assert bed["joule_power"] == pytest.approx(0.09 * g, rel=tol, abs=0)
        assert bed["electric_resistance"] == pytest.approx(1.0 / g, rel=tol, abs=0)
        assert bed.errors() == []
    finally:
        bed.close()
