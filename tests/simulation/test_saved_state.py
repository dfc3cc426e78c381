"""A saved state is checked by value, not only by shape (simulation/saved_state.py and the parts'
import_state): a real restart file of a small fast run (64 spheres poured under the servo lid,
2 ms), one field at a time made unphysical or inconsistent with the others, is refused naming the
field and its value, through the Simulation API (the Simulation untouched) and through
`granucond run --restart` (exit 2, one line, the run folder's earlier rows kept). Before: a NaN
DEM clock, a time of 1e300, a next row at 1e15 s, temperatures of -50 K and a step count of -5
were accepted (rows lost, a row at 1e300, probes at -48.6 K), a NaN position was reported as a
blown-up DEM. The honest state continues bit for bit, also after a refused one."""

from __future__ import annotations

import math
import shutil

import numpy as np
import pytest

from granucond_fmu import gallery
from granucond_fmu.cli import main as cli_main
from granucond_fmu.io import state_file
from granucond_fmu.scene import parse_scene
from granucond_fmu.simulation import Simulation
from granucond_fmu.simulation.run_folder import run_folder
from granucond_fmu.simulation.run_loop import resume

from tests import support
from tests.support import deep, redump

DURATION = 0.002  # [s] of the saved run; its continuation runs to CONTINUED
CONTINUED = 0.003
NEXT_AT_1E15 = int(1e15 / 0.0005)  # the next row's index that puts it at t = 1e15 s


def scene_text(duration):
    """The Simulation tests' bed (tests.support.scene_text) under the servo lid, rows every
    0.5 ms, frames every 1 ms."""
    return support.scene_text(duration, lid_motion=support.SERVO, output_interval=0.0005,
                              vtk_interval=0.001)


@pytest.fixture(scope="module")
def saved(tmp_path_factory):
    """(folder of the 2 ms run: scene.toml, out/; the restart file's bytes at 2 ms; the scene
    continued to 3 ms)."""
    d = tmp_path_factory.mktemp("saved")
    (d / "scene.toml").write_text(scene_text(DURATION))
    sim = Simulation(parse_scene(scene_text(DURATION)))
    run_folder(sim, d / "out", log=lambda s: None)
    longer = d / "longer.toml"
    longer.write_text(scene_text(CONTINUED))
    return d, (d / "out" / "restart.granucond").read_bytes(), longer


def put(entry, at, value):
    """An arrays edit: entry[at] = value."""
    def edit(a):
        x = a[entry].copy()
        x[at] = value
        a[entry] = x
    return edit


# (case id, edit of the restart file's bytes, what the refusal says: field = value: why)
CASES = [
    ("time NaN", lambda b: redump(b, lambda h: h["sim"].update(time=math.nan)),
     "sim.time = nan: the Simulation's time [s] is not a finite number >= 0"),
    ("time negative", lambda b: redump(b, lambda h: h["sim"].update(time=-1e-3)),
     "sim.time = -0.001: the Simulation's time [s] is not a finite number >= 0"),
    ("time 1e300", lambda b: redump(b, lambda h: h["sim"].update(time=1e300)),
     "sim.time = 1e+300: not the time of the DEM's clock"),
    ("next row at 1e15 s", lambda b: redump(b, lambda h: h["extra"]["run"].update(
        next_out=NEXT_AT_1E15)), f"extra.run.next_out = {NEXT_AT_1E15}: its grid point"),
    ("next frame behind", lambda b: redump(b, lambda h: h["extra"]["run"].update(
        next_vtk=1, frames=1)), "extra.run.next_vtk = 1: its grid point 1 x 0.001 s"),
    ("row interval 0", lambda b: redump(b, lambda h: h["extra"]["run"].update(dt_out=0.0)),
     "extra.run.dt_out = 0.0: not an interval [s] > 0"),
    ("rows -1", lambda b: redump(b, lambda h: h["extra"]["run"].update(rows=-1)),
     "extra.run.rows = -1: not an integer >= 0"),
    ("temperatures -50 K", lambda b: redump(b, arrays=put("heat/T", slice(None), -50.0)),
     "heat/T[0] = -50.0: not a temperature [K] > 0.0"),
    ("a temperature NaN", lambda b: redump(b, arrays=put("heat/T", 5, math.nan)),
     "heat/T[5] = nan: not a temperature [K] > 0.0"),
    ("bath at 0 K", lambda b: redump(b, arrays=put("heat/wT", 0, 0.0)),
     "heat/wT[0] = 0.0: not a bath temperature [K] > 0.0"),
    ("thermal conductance < 0", lambda b: redump(b, arrays=put("heat/H", 0, -1.0)),
     "heat/H[0] = -1.0: not a thermal conductance [W/K] >= 0.0"),
    ("heat source inf", lambda b: redump(b, arrays=put("heat/source", 2, math.inf)),
     "heat/source[2] = inf: not a finite power [W]"),
    ("heat clock off its step", lambda b: redump(b, lambda h: h["sim"]["heat"].update(time=0.0)),
     "sim.heat.time = 0.0: the heat transfer's clock [s] is not the time of its last step"),
    ("DEM steps -5", lambda b: redump(b, lambda h: h["sim"]["dem"].update(steps=-5)),
     "sim.dem.steps = -5: the DEM's step count is not an integer >= 0"),
    ("DEM one step ahead", lambda b: redump(b, lambda h: h["sim"]["dem"].update(
        steps=h["sim"]["dem"]["steps"] + 1,
        time=(h["sim"]["dem"]["steps"] + 1) * h["sim"]["dem"]["dt"])),
     "sim.time = 0.002: not the time of the DEM's clock"),
    ("DEM steps 10**400", lambda b: redump(b, lambda h: h["sim"]["dem"].update(steps=10 ** 400)),
     "sim.dem.steps = 1000000000"),
    ("next row 10**400", lambda b: redump(b, lambda h: h["extra"]["run"].update(
        next_out=10 ** 400)), "extra.run.next_out = 1000000000"),
    ("DEM clock NaN", lambda b: redump(b, lambda h: h["sim"]["dem"].update(time=math.nan)),
     "sim.dem.time = nan: the DEM's clock [s] is not its"),
    ("DEM builds -1", lambda b: redump(b, lambda h: h["sim"]["dem"].update(n_builds=-1)),
     "sim.dem.n_builds = -1: the DEM's neighbour-list build count is not an integer >= 0"),
    ("position NaN", lambda b: redump(b, arrays=put("dem/x", (3, 2), math.nan)),
     "dem/x[3, 2] = nan: not a finite number"),
    ("velocity inf", lambda b: redump(b, arrays=put("dem/v", (0, 0), -math.inf)),
     "dem/v[0, 0] = -inf: not a finite number"),
    ("angular velocity NaN", lambda b: redump(b, arrays=put("dem/w", (7, 1), math.nan)),
     "dem/w[7, 1] = nan: not a finite number"),
    ("contact history NaN", lambda b: redump(b, arrays=put("dem/h", (0, 0), math.nan)),
     "dem/h[0, 0] = nan: not a finite number"),
    ("mesh offset NaN", lambda b: redump(b, arrays=put("dem/mesh_offset", (1, 2), math.nan)),
     "dem/mesh_offset[1, 2] = nan: not a finite number"),
    ("conductance < 0", lambda b: redump(b, arrays=put("net/G", 0, -1.0)),
     "net/G[0] = -1.0: not a conductance [S] >= 0.0"),
    ("radius 0", lambda b: redump(b, arrays=put("net/r", 4, 0.0)),
     "net/r[4] = 0.0: not a radius [m] > 0.0"),
    ("solution NaN", lambda b: redump(b, arrays=put("system/x", 0, math.nan)),
     "system/x[0] = nan: not a finite potential [V]"),
    ("Joule heat < 0", lambda b: redump(b, arrays=put("result/particle_heat", 0, -1.0)),
     "result/particle_heat[0] = -1.0: not a Joule heat [W] >= 0.0"),
    ("scene positions inf", lambda b: redump(b, arrays=put("scene_x", (0, 0), math.inf)),
     "scene_x[0, 0] = inf: not a finite position [m]"),
    ("electrode value NaN", lambda b: redump(b, lambda h: h["sim"]["values"].__setitem__(
        0, math.nan)), "sim.values[0] = nan: the value of electrode 'floor' is not a finite"),
    ("solves -1", lambda b: redump(b, lambda h: h["sim"].update(solves=-1)),
     "sim.solves = -1: not a count >= 0"),
    ("ledger clock ahead", lambda b: redump(b, lambda h: h["sim"]["energy"].update(clock=1.0)),
     "sim.energy.clock = 1.0: the energy ledger's clock [s] is not in [0, t = 0.002 s]"),
    ("electric energy NaN", lambda b: redump(b, lambda h: h["sim"]["energy"].update(
        electric=math.nan)), "sim.energy.electric = nan: the energy [J] is not a finite number"),
    ("builds solved ahead", lambda b: redump(b, lambda h: h["sim"].update(builds_solved=99)),
     "sim.builds_solved = 99: not a count >= 0 of the DEM's neighbour-list builds"),
    ("steps solved ahead", lambda b: redump(b, lambda h: h["sim"].update(steps_solved=10 ** 6)),
     "sim.steps_solved = 1000000: not a count >= 0 of the DEM's steps"),
    ("timing NaN", lambda b: redump(b, lambda h: h["sim"]["timings"].update(dem=math.nan)),
     "sim.timings.dem = nan: not a duration [s] >= 0"),
    ("Joule power < 0", lambda b: redump(b, lambda h: h["sim"]["result"].update(
        joule_power=-1.0)), "sim.result.joule_power = -1.0: not a power [W] >= 0"),
    ("contact signature count < 0", lambda b: redump(b, lambda h: h["sim"].update(
        signature_solved={"tuple": [-1, 32, 5]})),
     "sim.signature_solved = (-1, 32, 5): not a contact signature"),
    ("pending motion at NaN", lambda b: redump(b, lambda h: h["sim"].update(
        pending_motions=[[math.nan, "lid", {}]])),
     "sim.pending_motions[0][0] = nan: the start time [s] of a motion is not a finite"),
    ("pending motion of no mesh", lambda b: redump(b, lambda h: h["sim"].update(
        pending_motions=[[0.0025, "nowhere", {}]])),
     "sim.pending_motions[0][1] = 'nowhere': not a mesh of the scene"),
    ("header 100 000 deep", deep, "__header__ nesting depth = 100001: deeper than the 64"),
]


@pytest.mark.parametrize("edit,what", [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_one_bad_field_is_refused_naming_it_and_the_folder_keeps_its_rows(saved, tmp_path,
                                                                          capsys, edit, what):
    folder, blob, longer = saved
    bad = edit(blob)
    # the Simulation API: refused by set_state, the Simulation as it was; the run schedule (the
    # run's, not the Simulation's) by run_loop.resume, which restores the state first
    f = tmp_path / "bad.granucond"
    f.write_bytes(bad)
    sim = Simulation(parse_scene(longer.read_text()))
    schedule = what.startswith("extra.run.")
    with pytest.raises(state_file.StateError) as e:
        resume(sim, f) if schedule else sim.set_state(bad, source=str(f))
    assert str(e.value).startswith(f"{f}: ") and what in str(e.value), str(e.value)
    assert schedule or (sim.time == 0.0 and not sim.resumed and sim.dem is None)
    # the command line: exit 2, one line naming the file, the folder's earlier files as they were
    out = tmp_path / "out"
    shutil.copytree(folder / "out", out)
    before = {p: p.read_bytes() for p in out.rglob("*") if p.is_file()}
    (out / "restart.granucond").write_bytes(bad)
    before[out / "restart.granucond"] = bad
    code = cli_main(["run", str(longer), "--restart", str(out / "restart.granucond"),
                     "--quiet", "--no-plot"])
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert code == 2 and len(lines) == 1, err
    assert lines[0].startswith(f"granucond: error: {out / 'restart.granucond'}: "), err
    assert what in lines[0], err
    assert {p: p.read_bytes() for p in out.rglob("*") if p.is_file()} == before


def test_a_time_after_the_scenes_end_is_refused(saved, tmp_path, capsys):
    """A restart file of 2 ms continued by a scene of 1 ms (duration shortened): refused before
    anything is written. Before: a row after the end."""
    folder, blob, _ = saved
    shorter = tmp_path / "shorter.toml"
    shorter.write_text(scene_text(0.001))
    out = tmp_path / "out"
    shutil.copytree(folder / "out", out)
    rows = (out / "probes.csv").read_bytes()
    code = cli_main(["run", str(shorter), "--restart", str(out / "restart.granucond"),
                     "--quiet", "--no-plot"])
    err = capsys.readouterr().err
    assert code == 2 and len(err.strip().splitlines()) == 1, err
    assert "sim.time = 0.002: after the end of the run, duration = 0.001 s" in err, err
    assert (out / "probes.csv").read_bytes() == rows


def test_the_honest_state_continues_bit_for_bit_also_after_a_refused_one(saved):
    """The restart file as written restores and continues to 3 ms; a Simulation that first
    refused a bad state (one field perturbed) and then restored the honest one continues to
    the same bits: the refusal left nothing behind."""
    _, blob, longer = saved
    text = longer.read_text()
    a = Simulation(parse_scene(text))
    a.set_state(blob, source="good")
    a.advance(CONTINUED)
    b = Simulation(parse_scene(text))
    b.set_state(blob, source="good")
    with pytest.raises(state_file.StateError, match="heat/T"):
        b.set_state(redump(blob, arrays=put("heat/T", 0, -50.0)), source="bad")
    with pytest.raises(state_file.StateError, match="sim.dem.steps"):
        b.set_state(redump(blob, lambda h: h["sim"]["dem"].update(steps=-5)), source="bad")
    b.advance(CONTINUED)
    assert a.time == b.time == CONTINUED
    assert np.array_equal(a.dem.positions(), b.dem.positions())
    assert np.array_equal(a.temperatures(), b.temperatures())
    assert a.probe_values() == b.probe_values() or all(
        x == y or (x != x and y != y) for x, y in zip(a.probe_values().values(),
                                                     b.probe_values().values()))
    assert a.dem.steps == b.dem.steps > 0 and np.isfinite(a.temperatures()).all()


# --- rigid bodies: orientations are unit quaternions ---------------------------------------------
DUMBBELL = """
[[template]]
name = "dumbbell"
spheres = [[0.0, 0.0, 0.0, 0.5e-3], [0.0, 0.0, 0.8e-3, 0.5e-3]]
"""


def dumbbells_text():
    """6 dumbbells (two 0.5 mm spheres 0.8 mm apart, one rigid body each) poured into a die."""
    text = gallery.poured_box_toml(
        n=6, radius_min=0.5e-3, radius_max=0.5e-3, insert_half_width=2.5e-3,
        insert_height=8e-3, die_half_width=3e-3, die_height=10e-3, lid_z=9.5e-3, lid_size=6e-3,
        lid_voltage=1.0, duration=0.001, seed=5)
    for radii in ("radius_min = 0.0005\nradius_max = 0.0005\n",
                  "radius_min = 5e-4\nradius_max = 5e-4\n"):
        text = text.replace(f'distribution = "uniform"\n{radii}', 'template = "dumbbell"\n')
    assert 'template = "dumbbell"' in text
    return text + DUMBBELL


def test_body_orientations_that_are_not_unit_quaternions_are_refused():
    text = dumbbells_text()
    a = Simulation(parse_scene(text))
    a.advance(0.0005)
    assert a.dem.rb is not None
    blob = a.get_state()
    q = state_file.loads(blob)[1]["dem/body_q"]
    # a unit quaternion scaled by 1 + 1e-12: 2e-12 off in |q|^2, far beyond the 10 eps bound of
    # a renormalized one (and a NaN); the honest one restores
    for scale, says in ((1.0 + 1e-12, "q.granucond: dem/body_q[2] = ["),
                        (math.nan, "q.granucond: dem/body_q[2, 0] = nan: not a finite number")):
        bad = redump(blob, arrays=put("dem/body_q", 2, q[2] * scale))
        with pytest.raises(state_file.StateError) as e:
            Simulation(parse_scene(text)).set_state(bad, source="q.granucond")
        assert str(e.value).startswith(says), str(e.value)
        assert math.isnan(scale) or str(e.value).endswith(
            ": not a unit quaternion (|q|^2 - 1 = 2e-12)"), str(e.value)
    b = Simulation(parse_scene(text))
    b.set_state(blob, source="good")
    assert np.array_equal(b.dem.rb.q, a.dem.rb.q)
