"""Temperature-dependent resistivity (materials.ResistivityLaw, network/resistivity.py): the laws,
the re-solve trigger, its convergence as the tolerance shrinks, the energy ledger, thermal runaway.

The analytic case: one copper sphere pressed between two copper plates (gallery.chain(n=1)), all
its Joule heat in the sphere, adiabatic plates at the reference temperature T0. Each wall contact's
resistivity is (rho(T) + rho0)/2, so the bed resistance is R(T) = R0 (1 + b (T - T0)) with b = a/2,
and C dT/dt = P:
    fixed current I:  T - T0 = (exp(b I^2 R0 t / C) - 1) / b
    fixed voltage V:  T - T0 = (sqrt(1 + 2 b V^2 t / (C R0)) - 1) / b
With the plates as heat baths at T0 (conductance H to them), C dT/dt = I^2 R0 (1 + b dT) - H dT:
a steady rise I^2 R0 / (H - b I^2 R0) when b I^2 R0 < H, an exponential runaway when above.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from granucond_fmu import gallery
from granucond_fmu.errors import SceneError, SimulationError
from granucond_fmu.materials import resistivity_law
from granucond_fmu.scene import Material, MaterialInteraction
from granucond_fmu.simulation import Simulation
from tests.support import roundings

T0 = 300.0


# tol: the resistivity_tolerance setting
def one_sphere(coef=0.004, *, current=None, voltage=1.0, tol=1e-3, baths=False, table=None,
               **kw):
    """(scene, R0): one sphere between a floor (0 V) and a lid (voltage or current), heat on."""
    sc, R0 = gallery.chain(n=1, enable_electric_heating=True, lid_current=current,
                           voltage=voltage, resistivity_tolerance=tol, **kw)
    sc.heat_transfer = {"initial_temperature": T0, "interval": 1}
    m = sc.materials[0]
    if table is not None:
        m.specificElectricalResistance = None
        m.resistivityTable = table
    else:
        m.temperatureCoefficientOfResistivity = coef
    m.referenceTemperature = T0
    if baths:
        for mesh in sc.meshes:
            mesh.temperature = T0
    return sc, R0


def heated(sc, t):
    sim = Simulation(sc)
    sim.initialize()
    sim.advance(t)
    return sim


def test_linear_law_and_table():
    m = Material("cu", specificElectricalResistance=1.7e-8,
                 temperatureCoefficientOfResistivity=0.004, referenceTemperature=293.15)
    law = resistivity_law(m)
    T = np.array([200.0, 293.15, 1000.0])
    # rho0 (1 + alpha (T - T0)): 4 operations in two orders; alpha rho0: 1, twice
    assert law.at(T) == pytest.approx(1.7e-8 * (1 + 0.004 * (T - 293.15)), rel=roundings(8))
    assert law.slope(T) == pytest.approx(np.full(3, 1.7e-8 * 0.004), rel=roundings(2))
    assert law.range() == (293.15 - 250.0, math.inf)
    assert np.isnan(law.at(40.0))  # rho(T) <= 0: no resistivity there
    tab = resistivity_law(Material("w", resistivityTable=[[300.0, 5e-8], [1300.0, 3.5e-7],
                                                          [2300.0, 7e-7]]))
    # linear interpolation, rho_0 + (T - T_0) / (T_1 - T_0) (rho_1 - rho_0): 5 roundings at up to
    # 1.4x the result, and the 4 literals' own: 12 (measured 0)
    assert tab.at(np.array([300.0, 800.0, 1800.0, 2300.0])) == pytest.approx(
        [5e-8, 2e-7, 5.25e-7, 7e-7], rel=roundings(12))
    # (rho_1 - rho_0) / (T_1 - T_0): the quotient's rounding, and the 3 literals' at up to 2x the
    # result: 8
    assert tab.slope(np.array([800.0, 1800.0])) == pytest.approx([3e-10, 3.5e-10],
                                                                 rel=roundings(8))
    assert np.isnan(tab.at(np.array([299.0, 2301.0]))).all()  # no extrapolation


@pytest.mark.parametrize("drive", ["current", "voltage"])
def test_coefficient_heats_faster_under_current_slower_under_voltage(drive):
    """Against the closed forms (module docstring), and against a = 0: under a fixed current the
    resistance rising with T feeds more power, under a fixed voltage less."""
    t = 0.05
    kw = {"current": 60.0} if drive == "current" else {"voltage": 0.02}
    rise = {}
    for coef in (0.0, 0.004):
        sc, R0 = one_sphere(coef, **kw)
        sim = heated(sc, t)
        C = sim.heat.C[0]
        b = coef / 2
        if drive == "current":
            k = 60.0 ** 2 * R0 / C
            exact = (math.expm1(b * k * t) / b) if b else k * t
        else:
            k = 0.02 ** 2 / (C * R0)
            exact = (math.sqrt(1 + 2 * b * k * t) - 1) / b if b else k * t
        rise[coef] = sim.heat.T[0] - T0
        # the resistivity a solve uses lags the true one by about the tolerance (1e-3)
        assert rise[coef] == pytest.approx(exact, rel=5e-4 if coef else 1e-12)
        if coef:
            assert sim.solves > 20  # re-solved as rho moved, not once
            # R is made at the last re-solve's rho, which lags the one at T now by < the tolerance
            # 1e-3 (relative): 2e-3 is that lag twice, the rise's own 5e-4 within it
            assert sim.result.electric_resistance == pytest.approx(
                R0 * (1 + b * rise[coef]), rel=2e-3)
    if drive == "current":
        assert rise[0.004] > 1.03 * rise[0.0]  # +3.5 % over 36 K
    else:
        assert rise[0.004] < 0.99 * rise[0.0]


def test_error_shrinks_with_the_tolerance():
    """Fixed current: the error of the temperature rise against the closed form falls in
    proportion to resistivity_tolerance (about 0.3 tol here) and stays below it."""
    t, I = 0.05, 60.0
    errs = []
    for tol in (3e-2, 1e-2, 3e-3, 1e-3):
        sc, R0 = one_sphere(0.004, current=I, tol=tol)
        sim = heated(sc, t)
        b, k = 0.002, I * I * R0 / sim.heat.C[0]
        exact = math.expm1(b * k * t) / b
        errs.append(abs(sim.heat.T[0] - T0 - exact) / exact)
        assert errs[-1] < tol
    rates = [math.log(errs[n] / errs[n + 1]) / math.log(tols) for n, tols in
             enumerate((3.0, 10 / 3, 3.0))]
    assert min(rates) > 0.9, (errs, rates)


def test_table_equal_to_the_linear_law_gives_the_same_run():
    rho0, a = 1.7e-8, 0.004
    table = [[250.0, rho0 * (1 + a * (250.0 - T0))], [500.0, rho0 * (1 + a * (500.0 - T0))]]
    lin = heated(one_sphere(a, current=60.0)[0], 0.03)
    tab = heated(one_sphere(table=table, current=60.0)[0], 0.03)
    # the same resistivities to rounding; where a rounding flips a re-solve the runs differ by
    # the tolerance's worth of lag at most
    assert tab.heat.T[0] - T0 == pytest.approx(lin.heat.T[0] - T0, rel=1e-4)
    assert abs(tab.solves - lin.solves) <= 1
    T = np.linspace(250.0, 500.0, 7)
    # the table's interpolation (5 roundings) of values the linear law's formula made (4) against
    # that formula: 1e-14 = 45 EPS/2 (measured 1 ulp)
    assert tab.resistivity.laws[0].at(T) == pytest.approx(lin.resistivity.laws[0].at(T),
                                                          rel=1e-14)


@pytest.mark.parametrize("drive", ["current", "voltage"])
def test_energy_balance_closes(drive):
    """Electric energy fed in (sum V I integrated) = heat stored + heat into the baths, beta = 1,
    on a chain of five spheres with both plates as baths and re-solves along the way."""
    kw = {"lid_current": 40.0} if drive == "current" else {"voltage": 0.02}
    sc, _ = gallery.chain(n=5, enable_electric_heating=True, resistivity_tolerance=1e-3, **kw)
    sc.heat_transfer = {"initial_temperature": T0, "interval": 1}
    sc.materials[0].temperatureCoefficientOfResistivity = 0.004
    sc.materials[0].referenceTemperature = T0
    for mesh in sc.meshes:
        mesh.temperature = T0
    sim = heated(sc, 0.1)
    e = sim.energy_balance()
    assert sim.solves > 3 and e["baths"] > 0.05 * e["electric"] > 0
    # per solve, sum G dV^2 = V I (Tellegen) over 6 contacts to ~10 roundings, both integrated
    # over the same segments (measured 2e-16)
    assert e["joule_heat"] == pytest.approx(e["electric"], rel=1e-12)
    # ~125 explicit heat steps (a segment per re-solve, 59 at most, each cut under 0.9 x the
    # stable 0.035 s), each adding a few roundings of the energy: 125 x 4 EPS/2 = 6e-14 (measured
    # 8e-15)
    assert e["stored"] + e["baths"] == pytest.approx(e["electric"], rel=1e-12)


def test_steady_state_below_and_runaway_above_the_threshold():
    """Baths at T0: b I^2 R0 = H/2 settles at dT = I^2 R0 / (H/2); b I^2 R0 = 2 H runs away and is
    reported (SimulationError naming the sphere, T, rho, time), not a NaN."""
    a = 0.04
    sc, R0 = one_sphere(a, current=1.0, baths=True, tol=1e-2)  # tol: a setting, as below
    probe = Simulation(sc)
    probe.initialize()
    H = float(probe.heat.wH.sum())
    b = a / 2
    I = math.sqrt(0.5 * H / (b * R0))
    sc, _ = one_sphere(a, current=I, baths=True, tol=1e-2)  # tol: a setting
    sim = heated(sc, 0.6)  # ~ 8 relaxation times C / (H/2)
    # rho lags by up to tol = 1e-2; at b I^2 R0 = H/2 the steady rise responds to the heating
    # power with the gain 1 / (1 - 1/2) = 2: 2 tol; the transient's e^-8 = 3e-4 is within it
    assert sim.heat.T[0] - T0 == pytest.approx(I * I * R0 / (0.5 * H), rel=2e-2)
    sc, _ = one_sphere(a, current=math.sqrt(2 * H / (b * R0)), baths=True, tol=2e-2,  # a setting
                       runaway_temperature=600.0)
    sim = Simulation(sc)
    sim.initialize()
    with pytest.raises(SimulationError, match="thermal runaway") as err:
        sim.advance(10.0)
    e = err.value
    assert e.sphere == 0 and 600.0 < e.temperature < 700.0 and 0.0 < e.time < 1.0
    assert "sphere 0" in str(e) and "runaway_temperature" in str(e)
    assert np.isfinite(sim.heat.T).all() and math.isfinite(sim.result.electric_resistance)


def test_a_temperature_outside_the_table_stops_the_run():
    table = [[250.0, 1.7e-8], [320.0, 2.2e-8]]
    sim = Simulation(one_sphere(table=table, current=60.0)[0])
    sim.initialize()
    with pytest.raises(SimulationError, match="outside its resistivity law.*not extrapolated"):
        sim.advance(1.0)
    assert 319.0 < sim.heat.T[0] < 330.0


def test_restart_continues_bit_for_bit():
    """A state saved between two advances and restored into a new Simulation continues as the
    uninterrupted run with the same advances (the static segments start at each advance)."""
    ref = heated(one_sphere(0.004, current=60.0)[0], 0.02)
    ref.advance(0.04)
    sim = heated(one_sphere(0.004, current=60.0)[0], 0.02)
    blob = sim.get_state()
    again = Simulation(one_sphere(0.004, current=60.0)[0])
    again.set_state(blob)
    again.advance(0.04)
    assert again.heat.T[0] == ref.heat.T[0] and again.solves == ref.solves
    assert again.energy_balance() == ref.energy_balance()


def test_constant_resistivity_runs_as_before():
    """No coefficient: no coupling object, one solve, the network of the seed's law."""
    sc, R0 = one_sphere(0.0, current=60.0)
    sim = heated(sc, 0.05)
    assert sim.resistivity is None and sim.solves == 1
    # the gallery's closed form against the network from positions (<= 1e-3 m, 3 roundings) and a
    # 1 um wall overlap: 1.7e-13 of each G (measured 1 ulp)
    assert sim.result.electric_resistance == pytest.approx(R0, rel=1e-12)


def test_bad_keys_are_refused():
    sc, _ = gallery.chain(n=1)
    sc.materials[0].temperatureCoefficientOfResistivity = 0.004
    with pytest.raises(SceneError, match="needs temperatures") as e:
        Simulation(sc)
    assert e.value.key == "temperatureCoefficientOfResistivity"
    sc, _ = one_sphere(0.004)
    sc.materials[0].resistivityTable = [[300.0, 1e-8], [400.0, 2e-8]]
    with pytest.raises(SceneError, match="give one of them"):
        sc.validate()
    sc, _ = one_sphere(table=[[300.0, 1e-8], [290.0, 2e-8]])
    with pytest.raises(SceneError, match="strictly increasing"):
        sc.validate()
    sc, _ = one_sphere(table=[[310.0, 1e-8], [400.0, 2e-8]])  # 300 K initial: below the table
    with pytest.raises(SceneError, match="initial_temperature 300"):
        sc.validate()
    sc, _ = one_sphere(-0.01)  # rho(300 K) = rho0 (1 - 0.01 * (300 - 300)) fine; at 400 K zero
    sc.heat_transfer["initial_temperature"] = 400.0
    with pytest.raises(SceneError, match="gives no resistivity"):
        sc.validate()


def _moving_bed_text():
    from granucond_fmu.gallery import poured_box_toml, servo_motion_toml

    return poured_box_toml(
        n=64, radius_min=0.45e-3, radius_max=0.45e-3, insert_half_width=0.002,
        insert_height=0.004, die_half_width=0.0021, die_height=0.01, lid_z=0.0037,
        lid_size=0.0042, lid_voltage=0.01, duration=0.01, seed=3, output_interval=0.002,
        vtk_interval=0.004, material="cu", thermal=True, beta=1.0, floor_temperature=293.15,
        heating=True, heat_interval=10, conductivity="resistivity_tolerance = 1e-7",
        lid_motion=servo_motion_toml(target_force=0.5, max_velocity=0.05))


def test_a_moving_bed_follows_rho_T_every_chunk_and_closes_its_energy():
    """The DEM bed of test_simulation (64 spheres, a servo lid, heat every 10 DEM steps): at each
    grid check (every CHUNK DEM steps) the conductances that heat are within the (tiny) tolerance
    of rho(T) then; at the end of the advance (a communication point inside a chunk) the network
    reported is made of rho(T) there; and the energy ledger closes with heat steps between the
    solves."""
    from granucond_fmu.scene import parse_scene
    from granucond_fmu.simulation import CHUNK

    text = _moving_bed_text()
    solves = {}
    for coef in (0.0, 0.004):
        sc = parse_scene(text)
        sc.materials[0].temperatureCoefficientOfResistivity = coef or None
        sim = Simulation(sc)
        sim.initialize()
        checks = []

        def at_grid(s):
            if s.resistivity is not None and s.dem.steps % CHUNK == 0:
                rc = s.resistivity
                checks.append(rc.change(rc.sphere_rho(s.temperatures())))

        sim.advance(0.01, on_step=at_grid)  # 425 DEM steps: 8 grid checks, then 25 steps
        solves[coef] = sim.solves
        e = sim.energy_balance()
        assert e["electric"] > 0 and e["baths"] > 0
        # (the ledger is on the Simulation's clock: the heat of the steps since the last heat
        # step, every 10 DEM steps, is owed)
        assert e["stored"] + e["baths"] + e["owed"] == pytest.approx(e["electric"], rel=1e-9)
    rc = sim.resistivity
    # the re-solve trigger itself: resistivity_tolerance = 1e-7 in _moving_bed_text
    assert len(checks) == 8 and max(checks) <= rc.tolerance
    assert sim.dem.steps % CHUNK != 0  # the end is a communication point inside a chunk:
    assert np.array_equal(sim.policy.rho_built, rc.sphere_rho(sim.temperatures()))  # rho(T) now
    # (here every chunk rebuilds for the moving lid's contacts anyway, at rho(T) then)
    assert solves[0.004] >= solves[0.0] > 5


def _toml(material="", interaction="", conductivity=""):
    from granucond_fmu.gallery import poured_box_toml

    text = poured_box_toml(
        n=8, radius_min=0.45e-3, radius_max=0.45e-3, insert_half_width=0.002,
        insert_height=0.004, die_half_width=0.0021, die_height=0.01, lid_z=0.0037,
        lid_size=0.0042, lid_voltage=0.01, duration=0.01, seed=3, output_interval=0.002,
        vtk_interval=0.004, material="cu", thermal=True, beta=1.0, floor_temperature=293.15,
        heating=True, heat_interval=10, conductivity=conductivity)
    text = text.replace('specificElectricalResistance = 1.7e-8\n', material)
    return text.replace('coefficientRollingFriction = 0.1\n',
                        'coefficientRollingFriction = 0.1\n' + interaction)


def test_scene_file_keys():
    from granucond_fmu.scene import parse_scene

    sc = parse_scene(_toml(material="resistivityTable = [[250, 1.4e-8], [1300, 9e-8]]\n",
                           interaction="filmResistance = 2e-12\n",
                           conductivity='contact_resistance_model = "holm"\n'
                                        'resistivity_tolerance = 1e-2\n'))
    assert sc.materials[0].resistivityTable == [[250.0, 1.4e-8], [1300.0, 9e-8]]
    assert sc.interactions[0].filmResistance == 2e-12
    assert sc.conductivity.contact_resistance_model == "holm"
    assert sc.conductivity.resistivity_tolerance == 1e-2
    sc = parse_scene(_toml(material="specificElectricalResistance = 1.7e-8\n"
                                    "temperatureCoefficientOfResistivity = 0.0039\n"
                                    "referenceTemperature = 293.15\n"))
    assert Simulation(sc).resistivity is not None
    for material, match in (("resistivityTable = [[250, 1e-8]]\n", "at least two"),
                            ("resistivityTable = [250, 1e-8]\n", "at least two"),
                            ('resistivityTable = [[250, "x"], [300, 1e-8]]\n', "pairs of numbers"),
                            ("resistivityTable = [[250, 0.0], [300, 1e-8]]\n", "resistivities")):
        with pytest.raises(SceneError, match=match) as e:
            parse_scene(_toml(material=material))
        assert e.value.key == "resistivityTable" and e.value.line is not None
    with pytest.raises(SceneError, match="resistivity_tolerance"):
        parse_scene(_toml(material="specificElectricalResistance = 1.7e-8\n",
                          conductivity="resistivity_tolerance = 0.9\n"))


def test_a_network_is_never_built_at_a_temperature_outside_the_law():
    """solve_system off while the sphere cools below its table, then on: refused by name, not a
    network of NaN conductances."""
    table = [[295.0, 1.7e-8], [400.0, 2.3e-8]]
    sc, _ = one_sphere(table=table, current=60.0, baths=True)
    for mesh in sc.meshes:
        mesh.temperature = 280.0  # baths below the table: the sphere cools out of it
    with pytest.raises(SceneError, match="electrode 'floor' .* outside its resistivity law"):
        Simulation(sc)  # the copper punches themselves have no rho at 280 K
    sc.meshes[0].material = sc.meshes[1].material = "punch"
    sc.materials.append(gallery.copper("punch"))
    sc.interactions.append(MaterialInteraction(("copper", "punch"), contactResistancePrefactor=1.0,
                                               electricHeatingPrefactor=1.0))
    sim = Simulation(sc)
    sim.set_solve_system(False)
    sim.initialize()
    sim.advance(2.0)
    assert sim.heat.T[0] < 295.0
    with pytest.raises(SimulationError, match="outside its resistivity law"):
        sim.set_solve_system(True)


def test_a_run_stopped_by_a_runaway_keeps_the_moment_it_stopped(tmp_path, capsys):
    """granucond run of a current-driven sphere between bath plates above the runaway threshold:
    exit status 2 with the runaway named, and the rows so far plus the row, VTK frame and restart
    file of the stopping moment."""
    from granucond_fmu.cli import main as cli_main

    r, dw = 0.5e-3, 1e-6
    np.savetxt(tmp_path / "particles.csv", [[0.0, 0.0, r - dw, r]], delimiter=",",
               header="x,y,z,radius", comments="")
    plates = "".join(f"""
[[mesh]]
id = "{name}"
type = "plate"
center = [0.0, 0.0, {z!r}]
size = [0.002, 0.002]
material = "copper"
{bc}
temperature = 300.0
""" for name, z, bc in (("floor", 0.0, "voltage = 0.0"), ("lid", 2 * r - 2 * dw,
                                                            "current = 130.0")))
    (tmp_path / "scene.toml").write_text(f"""
[simulation]
duration = 1.0
output_interval = 0.01
vtk_interval = 0.02

[[material]]
name = "copper"
specificElectricalResistance = 1.7e-8
temperatureCoefficientOfResistivity = 0.04
referenceTemperature = 300.0
density = 8900.0
youngsModulus = 1.1e11
poissonsRatio = 0.34
thermalConductivity = 400.0
thermalCapacity = 385.0

[[material_interaction]]
materials = ["copper", "copper"]
contactResistancePrefactor = 1.0
electricHeatingPrefactor = 1.0
coefficientRestitution = 0.5
coefficientFriction = 0.5
{plates}
[particles]
file = "particles.csv"
material = "copper"
frozen = "yes"

[enable_electrical_conductivity]
meshes = ["floor", "lid"]
enable_electric_heating = "yes"
resistivity_tolerance = 2e-2
runaway_temperature = 800.0

[enable_heat_transfer]
initial_temperature = 300.0
""")
    out = tmp_path / "out"
    assert cli_main(["run", str(tmp_path / "scene.toml"), "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "granucond: error: thermal runaway at t = " in err
    assert "sphere 0 (material 'copper')" in err and "Traceback" not in err
    rows = np.genfromtxt(out / "probes.csv", delimiter=",", names=True)
    t_stop = float(err.split("thermal runaway at t = ")[1].split(" s")[0])
    # the message prints t to 6 significant digits: 5e-6 relative at most
    assert rows["time"][-1] == pytest.approx(t_stop, rel=1e-5) and len(rows) >= 5
    assert rows["temperature_max"][-1] > 800.0 and np.isfinite(rows["temperature_max"]).all()
    assert (out / "restart.granucond").is_file() and len(list((out / "vtk").glob("particles_*.vtp"))) == 4


def test_a_moving_bed_with_rho_T_restarts_bit_for_bit():
    from granucond_fmu.scene import parse_scene

    def sim():
        sc = parse_scene(_moving_bed_text())
        sc.materials[0].temperatureCoefficientOfResistivity = 0.004
        s = Simulation(sc)
        s.initialize()
        return s

    ref = sim()
    ref.advance(0.003)
    blob = ref.get_state()
    ref.advance(0.006)
    sc = parse_scene(_moving_bed_text())
    sc.materials[0].temperatureCoefficientOfResistivity = 0.004
    again = Simulation(sc)
    again.set_state(blob)
    again.advance(0.006)
    assert np.array_equal(again.temperatures(), ref.temperatures())
    assert np.array_equal(again.network.G, ref.network.G) and again.solves == ref.solves
    assert again.energy_balance() == ref.energy_balance()


def test_a_resistivity_set_after_construction_is_used():
    """As the FMU does: Simulation(scene), then the material's resistivity overridden, then
    initialize: the rho(T) law of the override, not of the file."""
    sc, R0 = one_sphere(0.004, current=60.0)
    sim = Simulation(sc)
    sc.override_material("copper", specificElectricalResistance=2 * gallery.RHO_CU)
    sim.initialize()
    assert sim.result.electric_resistance == pytest.approx(2 * R0, rel=1e-12)  # as 1 x R0 above
