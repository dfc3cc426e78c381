"""Scene files: every bad input is a SceneError naming key, value, file and line; a valid file
round-trips into the dataclasses with the seed's defaults and solves to the analytic resistance.

The scene is a chain of 4 copper spheres between a floor (0 V) and a lid, plus one isolated smaller
sphere (floating); STL via write_stl, CSV via numpy, the TOML text from the gallery
(plates_scene_toml) so that each test can change exactly one line and compute that line's number
independently of the loader.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest

from granucond_fmu.errors import SceneError
from granucond_fmu.gallery import (RHO_CU, contact_conductance_pair, contact_conductance_wall,
                                   plates_scene_toml)
from granucond_fmu.geometry.primitives import plate
from granucond_fmu.scene import ConductivitySettings, load_scene, parse_scene
from granucond_fmu.simulation import Simulation
from granucond_fmu.geometry.stl import read_stl, write_stl

R = 0.5e-3  # sphere radius [m]
N = 4  # spheres in the chain
DELTA = 2e-6  # sphere-sphere overlap [m]
DW = 1e-6  # floor overlap [m]
R_FLOAT = 0.3e-3  # radius of the isolated sphere [m]

# the chain's scene file: copper spheres of particles.csv between floor.stl (0 V) and lid.stl
# (100 V), beta = 0.5, friction 0.3; the tests edit it line by line
SCENE = plates_scene_toml(beta=0.5, friction=0.3,
                          header="# chain of copper spheres between two plates\n")


def chain_geometry():
    """Centres (N+1, 3), radii, the lid height (float32-exact, as the STL stores it) and the
    analytic resistance R = 1/G_floor + 1/G_lid + (N-1)/G_pair of the chain (overlap area, wire
    length = contact radius, alpha = 1: G = pi a / rho)."""
    z = R - DW + np.arange(N) * (2 * R - DELTA)
    x = np.zeros((N + 1, 3))
    x[:N, 2] = z
    x[N] = (5e-3, 0.0, 2e-3)  # far from the chain and outside the plates: floating
    radius = np.full(N + 1, R)
    radius[N] = R_FLOAT
    z_lid = float(np.float32(z[-1] + R - DW))
    dw_lid = z[-1] + R - z_lid
    r_an = (1 / contact_conductance_wall(R, DW) + 1 / contact_conductance_wall(R, dw_lid)
            + (N - 1) / contact_conductance_pair(R, DELTA))
    return x, radius, z_lid, r_an


def write_files(d: Path, text: str = SCENE, csv: str | None = None) -> Path:
    """STL plates, particles.csv and scene.toml in d; returns the scene path."""
    x, radius, z_lid, _ = chain_geometry()
    write_stl(d / "floor.stl", plate((0, 0, 0.0), 4 * R, 4 * R, "z"))
    write_stl(d / "lid.stl", plate((0, 0, z_lid), 4 * R, 4 * R, "z", flip=True))
    if csv is None:
        np.savetxt(d / "particles.csv", np.column_stack([x, radius]), delimiter=",",
                   header="x,y,z,radius", comments="", fmt="%.17g")
    else:
        (d / "particles.csv").write_text(csv)
    path = d / "scene.toml"
    path.write_text(text)
    return path


def edit(old: str, new: str, text: str = SCENE) -> str:
    assert text.count(old) == 1, old
    return text.replace(old, new)


def line_no(text: str, fragment: str) -> int:
    """1-based line of the first line containing fragment (computed from the text, not the loader)."""
    for n, line in enumerate(text.splitlines(), start=1):
        if fragment in line:
            return n
    raise AssertionError(fragment)


def raises_at(path: Path, *parts: str, line: int | None):
    """Load path; the SceneError message must contain each part (escaped) and `file:line:`."""
    with pytest.raises(SceneError) as info:
        load_scene(path)
    msg = str(info.value)
    for p in parts:
        assert re.search(re.escape(p), msg), f"{p!r} not in {msg!r}"
    if line is not None:
        assert re.match(re.escape(f"{path}:{line}:"), msg) or f":{line}:" in msg, msg
        assert info.value.line == line, msg
    return info.value


def csv_text(rows=None, header="x,y,z,radius"):
    x, radius, _, _ = chain_geometry()
    if rows is None:
        rows = [",".join(f"{v:.17g}" for v in (*x[k], radius[k])) for k in range(len(x))]
    return header + "\n" + "\n".join(rows) + "\n"


# --- the round trip -------------------------------------------------------------------------------

def test_valid_scene_round_trips_with_seed_defaults_and_solves_to_analytic_resistance(tmp_path):
    path = write_files(tmp_path)
    scene = load_scene(path)
    x, radius, z_lid, r_an = chain_geometry()
    (m,) = scene.materials
    assert (m.name, m.specificElectricalResistance, m.density, m.youngsModulus) == (
        "copper", 1.7e-8, 8900.0, 1.1e11)
    assert (m.poissonsRatio, m.thermalConductivity, m.thermalCapacity) == (0.34, 400.0, 385.0)
    assert m.youngsModulusOriginal is None
    (it,) = scene.interactions
    assert it.materials == ("copper", "copper")
    assert (it.contactResistancePrefactor, it.electricHeatingPrefactor) == (1.0, 0.5)
    assert (it.coefficientRestitution, it.coefficientFriction) == (0.5, 0.3)
    floor, lid = scene.meshes
    assert (floor.id, floor.kind, floor.voltage, floor.current) == ("floor", "voltage", 0.0, None)
    assert (lid.id, lid.kind, lid.voltage) == ("lid", "voltage", 100.0)
    assert floor.triangles.shape == (2, 3, 3) and np.all(lid.triangles[:, :, 2] == z_lid)
    assert Path(floor.file) == (tmp_path / "floor.stl").resolve()
    np.testing.assert_array_equal(scene.particles.x, x)
    np.testing.assert_array_equal(scene.particles.radius, radius)
    assert list(scene.particles.material) == ["copper"] * (N + 1)
    assert scene.particles.body is None
    c = scene.conductivity
    assert c.meshes == ["floor", "lid"] and c.id == "conductivity"
    # the seed's defaults
    assert c.hypre_max_iterations == 10000
    assert c.hypre_convergence_tolerance == 1e-7
    assert c.use_heat_conduction_area is True
    assert c.use_central_distance is False
    assert c.solve_system is True
    assert c.enable_electric_heating is False
    assert c.verbose is False and c.hypre_full_output is False
    assert c.particle_group == "all" and c.contact_area == "overlap" and c.solver == "auto"
    assert c.skin_distance is None
    assert scene.skin_distance() == 0.5 * R_FLOAT  # half the smallest radius
    # the dataclass defaults agree with the file defaults
    d = ConductivitySettings(meshes=["a", "b"])
    assert (d.hypre_max_iterations, d.hypre_convergence_tolerance, d.use_heat_conduction_area,
            d.use_central_distance, d.solve_system, d.enable_electric_heating) == (
        10000, 1e-7, True, False, True, False)

    res = Simulation(scene).solve()
    # the overlaps are differences of centres: eps |z| / delta = 4e-13 relative (z <= 3.5 mm,
    # delta = 2 um), half that in a ~ sqrt(R delta) and so in G; the series solve adds rounding
    # only: ~1e-12 in all, 1e-9 catches a wrong area law (a factor) or a contact lost
    assert res.electric_resistance == pytest.approx(r_an, rel=1e-9)
    i_lid = res.state.mesh_current[res.state.mesh_ids.index("lid")]
    assert i_lid == pytest.approx(100.0 / r_an, rel=1e-9)  # as R above
    assert np.isnan(res.particle_potential[N])  # the isolated sphere floats
    assert res.heating_power is None  # heating off by default


def test_yes_no_strings_are_bools_and_heating_uses_beta(tmp_path):
    text = SCENE + ('enable_electric_heating = "yes"\nuse_central_distance = "No"\n'
                    'solve_system = "YES"\nuse_heat_conduction_area = false\n'
                    "skin_distance = 1e-4\nhypre_max_iterations = 50\n")
    scene = load_scene(write_files(tmp_path, text))
    c = scene.conductivity
    assert c.enable_electric_heating is True and c.use_central_distance is False
    assert c.solve_system is True and c.use_heat_conduction_area is False
    assert scene.skin_distance() == 1e-4 and c.hypre_max_iterations == 50
    res = Simulation(scene).solve()
    # one beta = 0.5 on every contact: the same 5 positive terms scaled, a few eps; 1e-12
    assert res.heating_power == pytest.approx(0.5 * res.joule_power, rel=1e-12)
    _, _, _, r_an = chain_geometry()
    # the overlaps' rounding as in the first solve above, ~1e-12; twice for V^2 / R: 1e-9
    assert res.joule_power == pytest.approx(100.0 ** 2 / r_an, rel=1e-9)


def test_scale_and_particle_csv_columns_material_body_id(tmp_path):
    """scale = 0.001 reads an STL written in mm; the CSV's material/body/id columns land in arrays."""
    x, radius, z_lid, r_an = chain_geometry()
    rows = [f"{k},{x[k, 0]:.17g},{x[k, 1]:.17g},{x[k, 2]:.17g},{radius[k]:.17g}, copper ,{10 + k}"
            for k in range(len(x))]
    text = edit('file = "lid.stl"\n', 'file = "lid_mm.stl"\nscale = 0.001\n')
    text = edit('material = "copper"\n\n[enable', "\n[enable", text)
    path = write_files(tmp_path, text, csv_text(rows, "id,x,y,z,radius,material,body"))
    write_stl(tmp_path / "lid_mm.stl", plate((0, 0, 1e3 * z_lid), 4, 4, "z", flip=True))
    scene = load_scene(path)
    np.testing.assert_array_equal(scene.particles.body, 10 + np.arange(N + 1))
    assert list(scene.particles.material) == ["copper"] * (N + 1)
    lid_z = scene.meshes[1].triangles[:, :, 2]
    # the STL's float32 in mm (2^-24 = 6e-8 relative), times 0.001: 1e-6 is 17x that, and a
    # missing scale is 1e3 off
    assert np.allclose(lid_z, z_lid, rtol=1e-6)
    res = Simulation(scene).solve()
    # the mm lid sits within float32 rounding of z_lid: its overlap differs by < 1e-9 m
    assert res.electric_resistance == pytest.approx(r_an, rel=2e-3)


# --- TOML errors -------------------------------------------------------------------------------

def test_misspelt_key_suggests_the_right_one(tmp_path):
    text = SCENE + "skin_distanse = 1e-4\n"
    path = write_files(tmp_path, text)
    e = raises_at(path, "skin_distanse", "0.0001", "did you mean 'skin_distance'",
                  line=line_no(text, "skin_distanse"))
    assert e.key == "skin_distanse" and e.value == 1e-4


def test_unknown_key_in_material(tmp_path):
    text = edit("density = 8900.0", "densty = 8900.0")
    raises_at(write_files(tmp_path, text), "densty", "8900", "did you mean 'density'",
              line=line_no(text, "densty"))


def test_unknown_table(tmp_path):
    text = edit("[particles]", "[particle]")
    raises_at(write_files(tmp_path, text), "unknown table [particle]", "did you mean 'particles'",
              line=line_no(text, "[particle]"))


def test_unknown_table_without_close_match_lists_the_tables(tmp_path):
    text = SCENE + "\n[thermal]\nk = 1\n"
    raises_at(write_files(tmp_path, text), "[thermal]", "enable_electrical_conductivity",
              line=line_no(text, "[thermal]"))


def test_string_where_a_number_is_expected(tmp_path):
    text = edit("specificElectricalResistance = 1.7e-8", 'specificElectricalResistance = "1.7e-8"')
    e = raises_at(write_files(tmp_path, text), "specificElectricalResistance", "'1.7e-8'",
                  "must be a number", "without quotes",
                  line=line_no(text, "specificElectricalResistance"))
    assert e.key == "specificElectricalResistance"


def test_number_for_a_bool(tmp_path):
    text = SCENE + "enable_electric_heating = 1\n"
    raises_at(write_files(tmp_path, text), "enable_electric_heating", "got 1", "yes/no",
              line=line_no(text, "enable_electric_heating"))


def test_bad_bool_string(tmp_path):
    text = SCENE + 'verbose = "maybe"\n'
    raises_at(write_files(tmp_path, text), "verbose", "'maybe'", "yes/no",
              line=line_no(text, "verbose"))


def test_float_for_an_integer(tmp_path):
    text = SCENE + "hypre_max_iterations = 1e4\n"
    raises_at(write_files(tmp_path, text), "hypre_max_iterations", "10000.0", "integer",
              line=line_no(text, "hypre_max_iterations"))


def test_unknown_choice_suggests(tmp_path):
    text = SCENE + 'contact_area = "hertzz"\n'
    raises_at(write_files(tmp_path, text), "contact_area", "'hertzz'", "did you mean 'hertz'",
              line=line_no(text, "contact_area"))


@pytest.mark.parametrize("table,anchor,message", [
    ("mesh", 'file = "floor.stl"\n', "give either file"),
    ("particles", 'file = "particles.csv"\n', "needs file"),
])
def test_missing_geometry_source_points_at_its_table(tmp_path, table, anchor, message):
    text = edit(anchor, "")
    header = f"[[{table}]]" if table == "mesh" else f"[{table}]"
    raises_at(write_files(tmp_path, text), message, line=line_no(text, header))


@pytest.mark.parametrize("table,key,anchor", [
    ("mesh", "material", 'material = "copper"\nvoltage = 0.0\n'),
    ("material", "name", 'name = "copper"\n'),
    ("enable_electrical_conductivity", "meshes", 'meshes = ["floor", "lid"]\n'),
])
def test_missing_required_key_points_at_its_table(tmp_path, table, key, anchor):
    keep = "voltage = 0.0\n" if anchor.endswith("voltage = 0.0\n") else ""
    text = edit(anchor, keep)
    header = f"[[{table}]]" if table in ("mesh", "material") else f"[{table}]"
    raises_at(write_files(tmp_path, text), f"misses the required key '{key}'",
              line=line_no(text, header))


def test_missing_table(tmp_path):
    text = SCENE.split("[enable_electrical_conductivity]")[0]
    raises_at(write_files(tmp_path, text), "no [enable_electrical_conductivity] table", line=None)


def test_invalid_toml_syntax_has_the_line(tmp_path):
    text = edit("poissonsRatio = 0.34", "poissonsRatio = = 0.34")
    raises_at(write_files(tmp_path, text), "not valid TOML", "poissonsRatio = = 0.34",
              line=line_no(text, "poissonsRatio"))


def test_invalid_toml_unclosed_string(tmp_path):
    text = edit('id = "lid"', 'id = "lid')
    raises_at(write_files(tmp_path, text), "not valid TOML", line=line_no(text, 'id = "lid'))


def test_missing_stl_file(tmp_path):
    text = edit('file = "lid.stl"', 'file = "meshes/lid.stl"')
    raises_at(write_files(tmp_path, text), "mesh file not found", "meshes/lid.stl",
              "relative to the scene file", line=line_no(text, "meshes/lid.stl"))


def test_missing_particle_csv(tmp_path):
    text = edit('file = "particles.csv"', 'file = "bed.csv"')
    raises_at(write_files(tmp_path, text), "particle file not found", "bed.csv",
              line=line_no(text, "bed.csv"))


def test_missing_scene_file(tmp_path):
    with pytest.raises(SceneError, match="scene file not found.*nothere.toml"):
        load_scene(tmp_path / "nothere.toml")


def test_unknown_mesh_id_in_meshes_suggests_the_closest(tmp_path):
    text = edit('meshes = ["floor", "lid"]', 'meshes = ["flor", "lid"]')
    e = raises_at(write_files(tmp_path, text), "unknown mesh id 'flor'", "did you mean 'floor'",
                  line=line_no(text, "meshes ="))
    assert e.key == "meshes" and e.value == "flor"


def test_unknown_mesh_id_in_calculate(tmp_path):
    text = SCENE + '\n[[calculate]]\nid = "R"\ntype = "electric_resistance"\nmeshes = ["floor", "lidd"]\n'
    raises_at(write_files(tmp_path, text), "unknown mesh id 'lidd'", "did you mean 'lid'",
              line=line_no(text, 'meshes = ["floor", "lidd"]'))


def test_unknown_material_of_a_mesh(tmp_path):
    text = edit('material = "copper"\nvoltage = 100.0', 'material = "coper"\nvoltage = 100.0')
    raises_at(write_files(tmp_path, text), "[[mesh]] #2 material", "unknown material 'coper'",
              "did you mean 'copper'", line=line_no(text, '"coper"'))


def test_unknown_material_in_an_interaction(tmp_path):
    text = edit('materials = ["copper", "copper"]', 'materials = ["copper", "brass"]')
    raises_at(write_files(tmp_path, text), "unknown material 'brass'",
              line=line_no(text, "materials ="))


def test_unknown_default_particle_material(tmp_path):
    text = edit('file = "particles.csv"\nmaterial = "copper"',
                'file = "particles.csv"\nmaterial = "Copper"')
    raises_at(write_files(tmp_path, text), "unknown material 'Copper'", "did you mean 'copper'",
              line=None)


@pytest.mark.parametrize("value", ["0.0", "-1.7e-8"])
def test_zero_or_negative_resistivity(tmp_path, value):
    text = edit("specificElectricalResistance = 1.7e-8", f"specificElectricalResistance = {value}")
    raises_at(write_files(tmp_path, text), "specificElectricalResistance", "must be > 0",
              f"got {float(value)!r}", line=line_no(text, "specificElectricalResistance"))


@pytest.mark.parametrize("old,new", [
    ("specificElectricalResistance = 1.7e-8", "specificElectricalResistance = nan"),
    ("voltage = 100.0", "voltage = nan"),
    ("voltage = 100.0", "current = -nan"),
    ("contactResistancePrefactor = 1.0", "contactResistancePrefactor = nan"),
    ("density = 8900.0", "density = inf"),
    ('meshes = ["floor", "lid"]', 'meshes = ["floor", "lid"]\nskin_distance = nan'),
    ('meshes = ["floor", "lid"]', 'meshes = ["floor", "lid"]\nhypre_convergence_tolerance = nan'),
    ('file = "lid.stl"', 'file = "lid.stl"\nscale = nan'),
])
def test_nan_in_the_toml(tmp_path, old, new):
    text = edit(old, new)
    key = new.splitlines()[-1].split(" =")[0]
    e = raises_at(write_files(tmp_path, text), key, "finite",
                  line=line_no(text, new.splitlines()[-1]))
    assert e.key == key and not math.isfinite(e.value)


def test_voltage_and_current_on_one_mesh(tmp_path):
    text = edit("voltage = 100.0", "voltage = 100.0\ncurrent = 1e-5")
    raises_at(write_files(tmp_path, text), "mesh 'lid'", "both voltage (100.0 V)",
              "current (1e-05 A)", line=line_no(text, "current = 1e-5"))


def test_no_voltage_electrode(tmp_path):
    text = edit("voltage = 0.0", "current = -1e-5")
    text = edit("voltage = 100.0", "current = 1e-5", text)
    raises_at(write_files(tmp_path, text), "no electrode has a voltage", "voltage = ...",
              line=line_no(text, "meshes ="))


def test_fewer_than_two_meshes(tmp_path):
    text = edit('meshes = ["floor", "lid"]', 'meshes = ["lid"]')
    raises_at(write_files(tmp_path, text), "at least two", "['lid']",
              line=line_no(text, "meshes ="))


def test_mesh_listed_twice(tmp_path):
    text = edit('meshes = ["floor", "lid"]', 'meshes = ["floor", "floor"]')
    raises_at(write_files(tmp_path, text), "twice", line=line_no(text, "meshes ="))


def test_duplicate_material_name(tmp_path):
    text = edit("[[material_interaction]]",
                '[[material]]\nname = "copper"\nspecificElectricalResistance = 2e-8\n\n'
                "[[material_interaction]]")
    second = [n for n, l in enumerate(text.splitlines(), 1) if l == 'name = "copper"'][1]
    raises_at(write_files(tmp_path, text), "material 'copper' is defined twice", line=second)


def test_duplicate_material_interaction(tmp_path):
    """One pair, two tables (also in the other order): refused at the second, which names the
    first, since the network, the heat and the DEM must read the same alpha, beta and friction."""
    second = ('[[material_interaction]]\nmaterials = ["copper", "copper"]\n'
              "contactResistancePrefactor = 2.0\n\n")
    text = SCENE.rstrip("\n") + "\n\n" + second
    line = [n for n, l in enumerate(text.splitlines(), 1) if l.startswith("materials =")][1]
    e = raises_at(write_files(tmp_path, text), "[[material_interaction]] #2",
                  "already has table #1", line=line)
    assert e.key == "materials" and e.value == ["copper", "copper"]


def test_duplicate_mesh_id(tmp_path):
    text = edit('id = "lid"', 'id = "floor"')
    second = [n for n, l in enumerate(text.splitlines(), 1) if l == 'id = "floor"'][1]
    raises_at(write_files(tmp_path, text), "mesh id 'floor' is defined twice", line=second)


def test_heating_without_electric_heating_prefactor(tmp_path):
    text = edit("electricHeatingPrefactor = 0.5\n", "") + "enable_electric_heating = yes\n"
    # `yes` bare is not TOML; the quoted form is the one users write
    text = text.replace("= yes\n", '= "yes"\n')
    raises_at(write_files(tmp_path, text), "electricHeatingPrefactor",
              "enable_electric_heating = no", line=line_no(text, "[[material_interaction]]"))
    # without heating the same scene is valid
    load_scene(write_files(tmp_path, edit("electricHeatingPrefactor = 0.5\n", "")))


def test_heating_prefactor_checked_again_when_the_network_is_built():
    """A Python-built scene that bypasses validate still fails at the network, naming the pair."""
    from granucond_fmu import gallery

    scene, _ = gallery.chain(n=3, enable_electric_heating=True)
    scene.interactions[0].electricHeatingPrefactor = None
    with pytest.raises(SceneError, match=r"materials = \['copper', 'copper'\].*electricHeating"):
        Simulation(scene).solve()


def test_materials_in_contact_without_interaction(tmp_path):
    x, radius, _, _ = chain_geometry()
    mats = ["copper", "copper", "brass", "copper", "copper"]
    rows = [",".join(f"{v:.17g}" for v in (*x[k], radius[k])) + f",{mats[k]}"
            for k in range(len(x))]
    text = edit("[[material_interaction]]",
                '[[material]]\nname = "brass"\nspecificElectricalResistance = 7e-8\n\n'
                "[[material_interaction]]")
    path = write_files(tmp_path, text, csv_text(rows, "x,y,z,radius,material"))
    scene = load_scene(path)  # valid: the missing pair only matters where spheres touch
    assert list(scene.particles.material) == mats
    with pytest.raises(SceneError, match=r"'brass'.*'copper'|'copper'.*'brass'") as info:
        Simulation(scene).solve()
    assert "[[material_interaction]]" in str(info.value)
    assert info.value.key == "material_interaction"
    assert sorted(info.value.value) == ["brass", "copper"]


# --- particle CSV errors ------------------------------------------------------------------------

def test_malformed_csv_row_names_its_line_column_and_value(tmp_path):
    rows = csv_text().splitlines()[1:]
    rows[2] = rows[2].split(",", 1)[0] + ",zero," + rows[2].split(",", 2)[2]
    text = csv_text(rows)
    path = write_files(tmp_path, csv=text)
    e = raises_at(path, "column 'y'", "'zero'", "not a number", line=line_no(text, "zero"))
    assert e.file == str(tmp_path / "particles.csv") and e.line == 4


def test_malformed_csv_line_counts_blank_lines(tmp_path):
    rows = csv_text().splitlines()[1:]
    rows.insert(1, "")
    rows[3] = rows[3].replace(",", ";")
    text = csv_text(rows)
    raises_at(write_files(tmp_path, csv=text), "fields", line=line_no(text, ";"))


def test_csv_row_with_too_many_fields(tmp_path):
    rows = csv_text().splitlines()[1:]
    rows[1] += ",7"
    text = csv_text(rows)
    raises_at(write_files(tmp_path, csv=text), "5 fields", "header 4", line=3)


def test_unknown_csv_column(tmp_path):
    rows = [r + ",1" for r in csv_text().splitlines()[1:]]
    raises_at(write_files(tmp_path, csv=csv_text(rows, "x,y,z,radius,bdy")),
              "unknown column 'bdy'", "did you mean 'body'", line=1)


def test_csv_missing_column(tmp_path):
    rows = [",".join(r.split(",")[:3]) for r in csv_text().splitlines()[1:]]
    raises_at(write_files(tmp_path, csv=csv_text(rows, "x,y,z")), "misses the column 'radius'",
              line=1)


def test_empty_csv(tmp_path):
    raises_at(write_files(tmp_path, csv=""), "empty", "x,y,z,radius", line=None)
    raises_at(write_files(tmp_path, csv="x,y,z,radius\n"), "no rows", line=None)


@pytest.mark.parametrize("value", ["0", "-5e-4"])
def test_zero_or_negative_radius(tmp_path, value):
    rows = csv_text().splitlines()[1:]
    rows[3] = ",".join(rows[3].split(",")[:3] + [value])
    text = csv_text(rows)
    e = raises_at(write_files(tmp_path, csv=text), "radius must be > 0", f"got {float(value)!r}",
                  line=5)
    assert e.key == "radius"


@pytest.mark.parametrize("col,value", [(0, "nan"), (2, "NaN"), (3, "nan"), (1, "inf")])
def test_nan_in_the_csv(tmp_path, col, value):
    rows = csv_text().splitlines()[1:]
    fields = rows[1].split(",")
    fields[col] = value
    rows[1] = ",".join(fields)
    text = csv_text(rows)
    name = ["x", "y", "z", "radius"][col]
    e = raises_at(write_files(tmp_path, csv=text), f"{name} is", "finite", line=3)
    assert e.key == name


def test_unknown_material_in_the_csv(tmp_path):
    x, radius, _, _ = chain_geometry()
    rows = [",".join(f"{v:.17g}" for v in (*x[k], radius[k])) + (",copper" if k != 3 else ",copr")
            for k in range(len(x))]
    raises_at(write_files(tmp_path, csv=csv_text(rows, "x,y,z,radius,material")),
              "unknown material 'copr'", "did you mean 'copper'", line=5)


def test_non_integer_body(tmp_path):
    rows = [r + (",1" if k != 2 else ",1.5") for k, r in enumerate(csv_text().splitlines()[1:])]
    raises_at(write_files(tmp_path, csv=csv_text(rows, "x,y,z,radius,body")), "column 'body'",
              "'1.5'", "integer", line=4)


def test_parse_scene_from_text_uses_base(tmp_path):
    write_files(tmp_path)
    scene = parse_scene(SCENE, base=tmp_path)
    assert len(scene.particles.radius) == N + 1
    with pytest.raises(SceneError, match="mesh file not found.*elsewhere/floor.stl"):
        parse_scene(SCENE, base=tmp_path / "elsewhere")


def test_stl_round_trip_keeps_the_plate(tmp_path):
    write_files(tmp_path)
    _, _, z_lid, _ = chain_geometry()
    tri = read_stl(tmp_path / "lid.stl")
    assert tri.shape == (2, 3, 3) and np.all(tri[:, :, 2] == z_lid)
    assert RHO_CU == 1.7e-8


# --- messages that name the real cause ----------------------------------------------------------

def test_empty_particle_group_is_refused_at_its_key_not_blamed_on_an_electrode(tmp_path):
    """particle_group = [] makes no sphere conduct: refused at its own line, before any electrode
    could be reported as touching nothing."""
    text = edit('meshes = ["floor", "lid"]', 'meshes = ["floor", "lid"]\nparticle_group = []')
    e = raises_at(write_files(tmp_path, text), "particle_group = []: no material conducts",
                  line=line_no(text, "particle_group"))
    assert "floor" not in str(e) and e.key == "particle_group"


def test_particle_group_of_materials_no_sphere_is_made_of_is_an_insulating_bed(tmp_path):
    """Not an error: a mixture sweep at phi = 0 has no sphere of the conducting material
    (examples/percolation); the scene loads and its bed is open."""
    text = edit('meshes = ["floor", "lid"]', 'meshes = ["floor", "lid"]\nparticle_group = '
                '["brass"]') + '\n[[material]]\nname = "brass"\nspecificElectricalResistance = ' \
                               '7e-8\n'
    sc = load_scene(write_files(tmp_path, text))
    assert sc.conductivity.particle_group == ["brass"]


@pytest.mark.parametrize("kind, where", [("directory", "is a directory"),
                                         ("device", "is not a regular file (a character device)")])
@pytest.mark.parametrize("key", ["mesh", "particles"])
def test_a_directory_or_device_is_named_as_such_not_as_missing(tmp_path, kind, where, key):
    """A folder or /dev/zero given as the STL or the particle file: the message says what the
    path is (looked at before opening it: a read of /dev/zero would never end)."""
    (tmp_path / "sub").mkdir()
    target = "sub" if kind == "directory" else "/dev/zero"
    old = 'file = "lid.stl"' if key == "mesh" else 'file = "particles.csv"'
    text = edit(old, f'file = "{target}"')
    e = raises_at(write_files(tmp_path, text), where, line=line_no(text, f'"{target}"'))
    assert "not found" not in str(e) and "relative to the scene file" not in str(e)


def test_a_directory_or_device_as_the_scene_file_is_named_as_such(tmp_path):
    with pytest.raises(SceneError, match=r"scene file is a directory, not a file: "):
        load_scene(tmp_path)
    with pytest.raises(SceneError, match=r"scene file is not a regular file \(a character "
                                         r"device\): /dev/zero"):
        load_scene("/dev/zero")


def test_bytes_that_are_not_utf8_in_the_scene_or_the_csv_name_line_and_column(tmp_path):
    path = write_files(tmp_path)
    data = path.read_bytes()
    at = data.index(b'id = "lid"')
    path.write_bytes(data[:at + 6] + b"\xff\xfe" + data[at + 6:])
    raises_at(path, "the scene file is not UTF-8 text: byte 0xff at column 7",
              line=line_no(SCENE, 'id = "lid"'))
    path.write_bytes(data)
    csv = csv_text().encode()
    second = csv.index(b"\n", csv.index(b"\n") + 1) + 1  # the start of line 3
    (tmp_path / "particles.csv").write_bytes(b"\xef\xbb\xbf" + csv[:second] + b"0\xff"
                                             + csv[second + 1:])
    with pytest.raises(SceneError, match=r"particles.csv:3: the particle file is not UTF-8 "
                                         r"text: byte 0xff at column 2"):
        load_scene(path)


def test_a_gzipped_csv_and_an_oversized_csv_field_are_one_line(tmp_path):
    import gzip

    path = write_files(tmp_path)
    (tmp_path / "particles.csv").write_bytes(gzip.compress(csv_text().encode()))
    with pytest.raises(SceneError, match=r"particles.csv: the particle file is gzip-compressed"):
        load_scene(path)
    rows = csv_text().splitlines()
    (tmp_path / "particles.csv").write_text("\n".join(rows[:2] + ['"' + "1" * 200_000 + '",0,0,1']
                                                      + rows[2:]) + "\n")
    with pytest.raises(SceneError, match=r"particles.csv:3: not a readable CSV row: field larger"):
        load_scene(path)


MOTION_BASE = ('[simulation]\nduration = 1e-3\n\n', 'voltage = 100.0\n')


@pytest.mark.parametrize("motion, words", [
    ('{kind = "rotation", axis = [0.0, 0.0, 0.0], center = [0.0, 0.0, 0.0]}',
     "motion.axis: the rotation needs a nonzero axis vector, got [0.0, 0.0, 0.0]"),
    ('{kind = "rotation", axis = [0.0, 0.0, 1.0]}',
     "motion.center: a rotation needs center = [x, y, z] [m]"),
    ('{kind = "oscillation", direction = [0.0, 0.0, 0.0], amplitude = 1e-4, frequency = 10.0}',
     "motion.direction: the oscillation needs a nonzero direction vector"),
    ('{kind = "servo", target_force = 1.0, target_pressure = 1e3}',
     "motion.target_force: a servo needs exactly one of target_force [N] and target_pressure"),
    ('{kind = "servo", target_pressure = 1e3, direction = [1.0, 0.0, 0.0]}',
     "motion.area: mesh 'lid' has no area across the direction [1.0, 0.0, 0.0]"),
    ('{kind = "rotation", axis = [nan, 0.0, 1.0], center = [0.0, 0.0, 0.0]}',
     "[[mesh]] #2 'lid' motion axis: must hold finite numbers"),
])
def test_mesh_motion_refusals_name_the_file_and_line(tmp_path, motion, words):
    """What the DEM could only refuse without a place (a rotation about a zero axis or without a
    centre, ...) is refused when the scene is read, at the line of the mesh's motion."""
    text = MOTION_BASE[0] + edit(MOTION_BASE[1], MOTION_BASE[1] + f"motion = {motion}\n")
    raises_at(write_files(tmp_path, text), words, line=line_no(text, "motion = "))


def test_modify_motion_refusal_names_the_file_and_line(tmp_path):
    text = (MOTION_BASE[0] + SCENE + '\n[[modify]]\ntime = 5e-4\nmesh = "lid"\nmotion = '
            '{kind = "rotation", axis = [0.0, 0.0, 0.0], center = [0.0, 0.0, 0.0]}\n')
    raises_at(write_files(tmp_path, text), "[[modify]] #1 at t = 0.0005 s motion.axis",
              line=line_no(text, "motion = "))


@pytest.mark.parametrize("value, words", [
    ("[" * 5000 + "]" * 5000, "nested too deep"),
    ("1" + "0" * 5000, "an integer of thousands of digits"),
])
def test_toml_the_parser_cannot_take_is_one_line_with_its_line(tmp_path, value, words):
    text = edit("voltage = 100.0", f"voltage = {value}")
    raises_at(write_files(tmp_path, text), "not valid TOML for a scene", words,
              line=line_no(text, "voltage = " + value[:5]))


def test_motion_written_as_a_subtable_of_the_second_mesh_is_named_at_its_key(tmp_path):
    """[mesh.motion] under [[mesh]] #2 (not the first table of that name in the file): the
    refusal names the line of its axis key."""
    text = MOTION_BASE[0] + edit(MOTION_BASE[1], MOTION_BASE[1] + '\n[mesh.motion]\nkind = '
                                 '"rotation"\ncenter = [0.0, 0.0, 0.0]\naxis = [0.0, 0.0, 0.0]\n')
    raises_at(write_files(tmp_path, text), "[[mesh]] #2 'lid' motion.axis",
              line=line_no(text, "axis = "))


def test_csv_line_numbers_count_only_line_ends(tmp_path):
    """A form feed inside a row neither splits it nor shifts the line named for a later row."""
    rows = csv_text().splitlines()
    rows[1] = rows[1].replace(",", ",\x0c", 1)  # float() takes the form feed for a blank
    rows[3] = rows[3].replace(rows[3].split(",")[0], "abc", 1)
    path = write_files(tmp_path, csv="\n".join(rows) + "\n")
    with pytest.raises(SceneError, match=r"particles.csv:4: column 'x': 'abc' is not a number"):
        load_scene(path)
