"""Packings from LAMMPS and LIGGGHTS (scene.particles_lammps): a dump of the gallery's periodic BCC
slab between two plates against its closed-form resistance, the box's periodic flags, the frame and
column variants of dump custom, the contacts of a pair/local dump against the search, and one clear
error (file, line, what) for each kind of malformed dump.

tests/data/lammps/ holds files written by LAMMPS itself (Debian's lammps 20220106, `lmp -in
in.slab`): bed.dump (dump custom id type x y z radius, %.17g) and pairs.local (dump local index
c_cl[1] c_cl[2] c_cp of compute property/local patom1 patom2 and compute pair/local dist) of the
slab of slab.data (= gallery.periodic_bcc_slab(3, 2, 3)); `lmp -in in.slab_run`: bed_run.dump.gz,
steps 0 and 2 of a short run of it (dump custom/gz)."""

from __future__ import annotations

import gzip
import warnings
import json
import re
from pathlib import Path

import numpy as np
import pytest

from granucond_fmu.cli import main
from granucond_fmu.errors import SceneError
from granucond_fmu.gallery import periodic_bcc_slab, plates_scene_toml
from granucond_fmu.geometry.contacts import pair_contacts
from granucond_fmu.geometry.stl import write_stl
from granucond_fmu.network.build import build_network
from granucond_fmu.scene import load_scene
from granucond_fmu.simulation import Simulation

DATA = Path(__file__).resolve().parents[1] / "data" / "lammps"
LAMMPS_DUMP = (DATA / "bed.dump").read_text()
LAMMPS_PAIRS = (DATA / "pairs.local").read_text()


def _slab():
    """The gallery's periodic BCC slab (the packing of the fixtures) and its closed-form R [Ohm]."""
    return periodic_bcc_slab(3, 2, 3)


def write_scene(folder: Path, dump_text: str, *, name="bed.dump", keys="", gz=False) -> Path:
    """A scene file of the slab's plates (ASCII STL, exact) at 0 V and 1 V over the dump
    `dump_text` (written to folder/name, gzipped when gz); `keys`: more [particles] lines."""
    scene, _ = _slab()
    for m in scene.meshes:
        write_stl(folder / f"{m.id}.stl", m.triangles, binary=False)
    if gz:
        with gzip.open(folder / name, "wt") as f:
            f.write(dump_text)
    else:
        (folder / name).write_text(dump_text)
    text = plates_scene_toml(particles=name, lid_voltage=1.0, electrical_only=True)
    text = text.replace(f'file = "{name}"\nmaterial = "copper"\n',
                        f'file = "{name}"\nmaterial = "copper"\n{keys}\n')
    path = folder / "scene.toml"
    path.write_text(text)
    return path


def resistance(path) -> float:
    return Simulation(load_scene(path)).solve().electric_resistance


def dump_text(x, r, lo, hi, flags="pp pp ff", step=0, columns="id type x y z radius",
              ids=None, extra_header=""):
    """A dump custom frame as LAMMPS writes it (%.17g)."""
    ids = np.arange(1, len(x) + 1) if ids is None else ids
    lines = [extra_header + "ITEM: TIMESTEP", str(step), "ITEM: NUMBER OF ATOMS", str(len(x)),
             f"ITEM: BOX BOUNDS {flags}"]
    lines += [f"{lo[a]:.17g} {hi[a]:.17g}" for a in range(3)]
    lines.append(f"ITEM: ATOMS {columns}")
    cols = columns.split()
    for k in range(len(x)):
        val = {"id": str(ids[k]), "type": "1", "x": f"{x[k, 0]:.17g}", "y": f"{x[k, 1]:.17g}",
               "z": f"{x[k, 2]:.17g}", "radius": f"{r[k]:.17g}", "diameter": f"{2 * r[k]:.17g}",
               "vx": "0", "mass": "4.66e-6", "ix": "0", "iy": "0", "iz": "0"}
        sc = (x[k] - lo) / (hi - lo)
        val.update(xs=f"{sc[0]:.17g}", ys=f"{sc[1]:.17g}", zs=f"{sc[2]:.17g}")
        lines.append(" ".join(val.get(c, "0") for c in cols))
    return "\n".join(lines) + "\n"


def local_text(header, rows, box=None, step=0):
    """A dump local frame as LAMMPS writes it: header = [the ENTRIES columns], rows (text lines),
    box lines (default: the fixture's, %.17g)."""
    box = box or LAMMPS_DUMP.splitlines()[5:8]
    return "\n".join(["ITEM: TIMESTEP", str(step), "ITEM: NUMBER OF ENTRIES", str(len(rows)),
                      "ITEM: BOX BOUNDS pp pp ff", *box, "ITEM: ENTRIES " + header[0], *rows]) + "\n"


def test_lammps_dump_of_a_periodic_slab_gives_the_closed_form_resistance(tmp_path):
    """LAMMPS's own dump of the BCC slab (box pp pp ff): the periodic box reaches the static
    network through the header, and R equals R = 2/(n G_w) + (2 nz - 1)/(4 n G_c)."""
    gal, R = _slab()
    path = write_scene(tmp_path, LAMMPS_DUMP)
    scene = load_scene(path)
    assert scene.box["periodic"] == [True, True, False]
    assert scene.box["box_lo"] == gal.box["box_lo"] and scene.box["box_hi"] == gal.box["box_hi"]
    np.testing.assert_array_equal(scene.particles.x, gal.particles.x)  # %.17g round-trips
    # the overlaps are differences of centres (and of periodic images, x + L): eps |x| / delta
    # = 4e-13 relative (|x| <= 4.2 mm, delta = 2 um), half that in a ~ sqrt(R delta), so in G and
    # R; the direct solve adds rounding (~20 eps): ~3e-13, 1e-10 catches a missing wrap contact
    # (R 1.2x, the next test)
    assert Simulation(scene).solve().electric_resistance == pytest.approx(R, rel=1e-10)


def test_non_periodic_flags_lose_the_wrap_contacts_and_raise_the_resistance(tmp_path):
    """The same atoms with boundary ff ff ff: the contacts across the sides are missing, R is the
    open slab's (gallery, periodic=False), more than 1.2 times the periodic one."""
    _, R = _slab()
    open_scene, _ = periodic_bcc_slab(3, 2, 3, periodic=False)
    R_open = Simulation(open_scene).solve().electric_resistance
    text = LAMMPS_DUMP.replace("ITEM: BOX BOUNDS pp pp ff", "ITEM: BOX BOUNDS ff ff ff")
    R_ff = resistance(write_scene(tmp_path, text))
    # the same positions and contacts, no periodic image in either: the same overlaps and the
    # same solve, rounding of the solves' sums only (~20 eps); 1e-12 = 4500 eps
    assert R_ff == pytest.approx(R_open, rel=1e-12)
    assert R_ff > 1.2 * R


def test_multi_frame_dump_picks_the_last_frame_or_the_asked_timestep(tmp_path, notes):
    gal, _ = _slab()
    x, r = gal.particles.x, gal.particles.radius
    lo, hi = np.array(gal.box["box_lo"]), np.array(gal.box["box_hi"])
    text = (dump_text(x + [1e-5, 0, 0], r, lo, hi, step=0) + dump_text(x, r, lo, hi, step=500)
            + dump_text(x + [2e-5, 0, 0], r, lo, hi, step=1000))
    last = load_scene(write_scene(tmp_path, text))
    np.testing.assert_array_equal(last.particles.x, x + [2e-5, 0, 0])
    assert "timestep 1000 (the last of 3 frames)" in notes.read()
    mid = load_scene(write_scene(tmp_path, text, keys="timestep = 500"))
    np.testing.assert_array_equal(mid.particles.x, x)
    with pytest.raises(SceneError, match=r"timestep 7 is not in the dump \(timesteps: 0, 500, "
                                         r"1000\)"):
        load_scene(write_scene(tmp_path, text, keys="timestep = 7"))


def test_lammps_gzipped_run_picks_its_last_frame_or_the_asked_one(tmp_path, notes):
    """LAMMPS's dump custom/gz of two steps of a run of the slab (tests/data/lammps/in.slab_run):
    the last frame (step 2, the spheres have moved) by default, step 0 (the slab as built, its
    closed-form R) when asked; a contact file without the picked step is refused."""
    gal, R = _slab()
    text = gzip.decompress((DATA / "bed_run.dump.gz").read_bytes()).decode()
    last = load_scene(write_scene(tmp_path, text, name="bed_run.dump.gz", gz=True))
    assert "timestep 2 (the last of 2 frames)" in notes.read()
    moved = np.abs(last.particles.x - gal.particles.x).max()
    assert 1e-12 < moved < 1e-6  # 37 nm in two steps of the overlapping spheres
    first = load_scene(write_scene(tmp_path, text, name="bed_run.dump.gz", gz=True,
                                   keys="timestep = 0"))
    np.testing.assert_array_equal(first.particles.x, gal.particles.x)
    # bound: the first test's (the overlaps' rounding, ~3e-13)
    assert Simulation(first).solve().electric_resistance == pytest.approx(R, rel=1e-10)
    (tmp_path / "pairs.local").write_text(LAMMPS_PAIRS)
    with pytest.raises(SceneError, match=r"pairs.local: timestep 2 is not in the dump "
                                         r"\(timesteps: 0\)"):
        load_scene(write_scene(tmp_path, text, name="bed_run.dump.gz", gz=True,
                               keys='contacts = "pairs.local"\n'
                                    'contact_columns = ["c_cl[1]", "c_cl[2]"]'))


def test_scaled_coordinates_diameter_and_any_column_order_give_the_same_bed(tmp_path):
    """xs ys zs (fractions of the box), diameter instead of radius, shuffled columns and atoms in
    processor order (not sorted): the same spheres to rounding, the same R."""
    gal, R = _slab()
    x, r = gal.particles.x, gal.particles.radius
    lo, hi = np.array(gal.box["box_lo"]), np.array(gal.box["box_hi"])
    perm = np.random.default_rng(3).permutation(len(x))
    text = dump_text(x[perm], r[perm], lo, hi, columns="diameter vx zs type ys id xs",
                     ids=perm + 1)
    scene = load_scene(write_scene(tmp_path, text))
    # xs back to x = lo + xs L: a product and a sum, 2 roundings at |x| <= 4.2e-3 m (9.3e-19 m);
    # the diameter halved (exact) after printing; 1e-18 m and 1e-15 (4.5 EPS/2) cover them
    np.testing.assert_allclose(scene.particles.x, x, rtol=0, atol=1e-18)
    np.testing.assert_allclose(scene.particles.radius, r, rtol=1e-15)
    assert Simulation(scene).solve().electric_resistance == pytest.approx(R, rel=1e-9)


def test_unwrapped_coordinates_across_the_periodic_faces(tmp_path, notes):
    """xu yu zu: atoms that crossed the periodic faces sit whole periods outside the box; they
    are wrapped into it (where the plates meet them) and the search and the given contacts give
    the slab's R."""
    gal, R = _slab()
    x, r = gal.particles.x.copy(), gal.particles.radius
    lo, hi = np.array(gal.box["box_lo"]), np.array(gal.box["box_hi"])
    L = hi - lo
    x[::3, 0] += 2 * L[0]
    x[1::4, 1] -= L[1]
    text = dump_text(x, r, lo, hi, columns="id type x y z radius").replace(
        "ITEM: ATOMS id type x y z radius", "ITEM: ATOMS id type xu yu zu radius")
    searched = load_scene(write_scene(tmp_path, text))
    # whole periods added and taken off again: a sum each way at |x| <= 4.2e-3 m, 2 roundings
    # (9.3e-19 m) per period crossing
    np.testing.assert_allclose(searched.particles.x, gal.particles.x, rtol=0, atol=1e-18)
    assert Simulation(searched).solve().electric_resistance == pytest.approx(R, rel=1e-9)
    (tmp_path / "pairs.local").write_text(LAMMPS_PAIRS)
    given = load_scene(write_scene(tmp_path, text, keys='contacts = "pairs.local"\n'
                                   'contact_columns = ["c_cl[1]", "c_cl[2]"]'))
    # bound: the first test's, the unwrapped positions rounding twice more (above)
    assert Simulation(given).solve().electric_resistance == pytest.approx(R, rel=1e-9)
    _compare_given_with_search(given, searched, bitwise=False)
    assert "atoms wrapped into the periodic box" in notes.read()


def test_liggghts_dump_gzipped_in_cgs_units(tmp_path, notes):
    """A LIGGGHTS dump as its tutorials write it (`id type type x y z ix iy iz vx ... radius mass`,
    type named twice), gzipped, in centimetres with length_scale = 0.01: the slab's R."""
    gal, R = _slab()
    x, r = gal.particles.x, gal.particles.radius
    lo, hi = np.array(gal.box["box_lo"]), np.array(gal.box["box_hi"])
    text = dump_text(x * 100, r * 100, lo * 100, hi * 100,
                     columns="id type type x y z ix iy iz vx vy vz radius mass")
    path = write_scene(tmp_path, text, name="dump0.liggghts.gz", gz=True,
                       keys='format = "liggghts"\nlength_scale = 0.01')
    scene = load_scene(path)
    err = notes.read()
    assert "LIGGGHTS dump" in err and "lengths x 0.01 (length_scale)" in err
    assert "box bounds written" not in err  # the test writes them with %.17g
    # bound: the first test's; the x 0.01 scale rounds each coordinate once more (eps |x|)
    assert Simulation(scene).solve().electric_resistance == pytest.approx(R, rel=1e-9)
    # the same file without the scale: a cm dump read as metres is refused by its UNITS item
    cgs = "ITEM: UNITS\ncgs\n" + text
    with pytest.raises(SceneError, match=r"units cgs.*length_scale = 0.01"):
        load_scene(write_scene(tmp_path, cgs, name="cgs.dump"))


def test_liggghts_header_label_and_six_digit_box(tmp_path, notes):
    """LIGGGHTS's header as its dump_custom.cpp writes it: an optional ITEM: LABEL after the
    timestep (dump_modify label) and the box bounds with %g; the note says what the 6 digits of
    the period mean for the contacts across the periodic faces."""
    text = LAMMPS_DUMP.replace("ITEM: NUMBER OF ATOMS", "ITEM: LABEL\nslab\nITEM: NUMBER OF ATOMS")
    lines = text.splitlines()
    for k in (7, 8, 9):
        lines[k] = " ".join(f"{float(v):g}" for v in lines[k].split())
    scene = load_scene(write_scene(tmp_path, "\n".join(lines) + "\n", keys='format = "liggghts"'))
    assert "box bounds written with 6 significant digits (LIGGGHTS writes %g)" in \
        notes.read()
    assert scene.box["box_hi"][0] == 0.00345717 and len(scene.particles.radius) == 36


def test_type_materials_map_atom_types(tmp_path):
    text = LAMMPS_DUMP.split("ITEM: ATOMS")[0] + "ITEM: ATOMS" + re.sub(
        r"(?m)^(\d+) 1 ", lambda m: f"{m.group(1)} {1 + int(m.group(1)) % 2} ",
        LAMMPS_DUMP.split("ITEM: ATOMS")[1])
    path = write_scene(tmp_path, text, keys='type_materials = {1 = "copper", 2 = "bronze"}')
    path.write_text(path.read_text().replace(
        '[[material_interaction]]',
        '[[material]]\nname = "bronze"\nspecificElectricalResistance = 1e-7\n\n'
        '[[material_interaction]]\nmaterials = ["bronze", "bronze"]\n'
        'contactResistancePrefactor = 1.0\n\n[[material_interaction]]\n'
        'materials = ["copper", "bronze"]\ncontactResistancePrefactor = 1.0\n\n'
        '[[material_interaction]]', 1))
    scene = load_scene(path)
    ids = np.arange(1, 37)
    assert scene.particles.material.tolist() == np.where(ids % 2, "bronze", "copper").tolist()
    text3 = text.replace("\n36 1 ", "\n36 3 ")
    bad = write_scene(tmp_path, text3, keys='type_materials = {1 = "copper", 2 = "copper"}')
    bad.write_text(bad.read_text().replace('material = "copper"\ntype_', 'type_'))
    with pytest.raises(SceneError, match=r"bed.dump:\d+: atom type 3 has no material"):
        load_scene(bad)


# --- contacts from pair/local --------------------------------------------------------------------

def test_pair_local_contacts_of_lammps_equal_the_search(tmp_path, notes):
    """LAMMPS's pair/local dump of the slab: the same pairs, d and shifts as the periodic search,
    the same conductances bit for bit, the same R."""
    _, R = _slab()
    searched = load_scene(write_scene(tmp_path, LAMMPS_DUMP))
    (tmp_path / "pairs.local").write_text(LAMMPS_PAIRS)
    given = load_scene(write_scene(tmp_path, LAMMPS_DUMP, keys='contacts = "pairs.local"\n'
                                   'contact_columns = ["c_cl[1]", "c_cl[2]", "c_cp"]'))
    assert "120 contacts used instead of the search" in notes.read()
    assert given.particles.pairs is not None
    _compare_given_with_search(given, searched)
    # bound: the first test's (the same overlaps)
    assert Simulation(given).solve().electric_resistance == pytest.approx(R, rel=1e-10)


def _compare_given_with_search(given, searched, bitwise=True):
    p = searched.particles
    ref = pair_contacts(p.x, p.radius, searched.periodic_cell())
    gi, gj = given.particles.pairs
    order = np.lexsort((ref.j, ref.i))
    np.testing.assert_array_equal(gi, ref.i[order])
    np.testing.assert_array_equal(gj, ref.j[order])
    a, b = build_network(given), build_network(searched)
    ka, kb = np.lexsort((a.pj, a.pi)), np.lexsort((b.pj, b.pi))
    assert len(ka) == len(ref.i)
    if bitwise:
        np.testing.assert_array_equal(a.G[ka], b.G[kb])
    else:  # shifted by whole periods: x_j + shift - x_i rounds differently
        # by eps |x| against delta = 2 um: 4e-13 relative in the overlap, half that in G
        np.testing.assert_allclose(a.G[ka], b.G[kb], rtol=1e-9)


def test_pair_local_with_neighbour_pairs_and_duplicates_gives_the_searched_network(tmp_path,
                                                                                  notes):
    """A pair/local file in LAMMPS's layout holding, besides the 120 contacts, pairs within a
    neighbour cutoff that do not touch and every contact a second time as (j, i) (newton off):
    only the 120 touching pairs are kept, and the network is the searched one."""
    gal, R = _slab()
    searched = load_scene(write_scene(tmp_path, LAMMPS_DUMP))
    x = gal.particles.x
    ref = pair_contacts(x, gal.particles.radius, searched.periodic_cell())
    far = [(1, 3), (1, 5), (2, 6), (7, 12)]  # ids at two layers or more apart: not touching
    rows = ([(int(a) + 1, int(b) + 1) for a, b in zip(ref.i, ref.j)]
            + [(int(b) + 1, int(a) + 1) for a, b in zip(ref.i, ref.j)] + far)
    text = local_text(["index patom1 patom2"], [f"{k + 1} {a} {b}" for k, (a, b) in
                                                enumerate(rows)])
    (tmp_path / "pairs.local").write_text(text)
    given = load_scene(write_scene(tmp_path, LAMMPS_DUMP, keys='contacts = "pairs.local"'))
    err = notes.read()
    assert "124 pairs, 4 of them not touching" in err and "120 contacts used" in err
    _compare_given_with_search(given, searched)
    # bound: the first test's (the same overlaps)
    assert Simulation(given).solve().electric_resistance == pytest.approx(R, rel=1e-10)


def test_the_network_is_built_on_the_given_contacts_not_on_a_search(tmp_path):
    """A pair/local file without the pairs across the periodic faces: the network then has only
    the open slab's contacts (R of gallery periodic=False), although the box is periodic and a
    search would find them."""
    gal, R = _slab()
    open_scene, _ = periodic_bcc_slab(3, 2, 3, periodic=False)
    R_open = Simulation(open_scene).solve().electric_resistance
    inner = pair_contacts(gal.particles.x, gal.particles.radius)  # no box: no wrap pairs
    text = local_text(["index patom1 patom2"], [f"{k + 1} {a + 1} {b + 1}" for k, (a, b) in
                                                enumerate(zip(inner.i, inner.j))])
    (tmp_path / "pairs.local").write_text(text)
    given = load_scene(write_scene(tmp_path, LAMMPS_DUMP, keys='contacts = "pairs.local"'))
    assert given.periodic_cell() is not None
    R_given = Simulation(given).solve().electric_resistance
    # the open slab's contacts, none across a side: the same overlaps as R_open's, rounding of
    # the solves' sums (~20 eps); 1e-12 = 4500 eps
    assert R_given == pytest.approx(R_open, rel=1e-12) and R_given > 1.2 * R


def test_liggghts_pair_gran_local_contacts(tmp_path, notes):
    """LIGGGHTS's `compute cpgl all pair/gran/local pos id force` (dump local c_cpgl[1..12]:
    positions of both spheres, the two ids and a periodic flag, the force): contact_columns names
    the id columns c_cpgl[7], c_cpgl[8]; the network is the searched one."""
    gal, _ = _slab()
    x = gal.particles.x
    searched = load_scene(write_scene(tmp_path, LAMMPS_DUMP))
    ref = pair_contacts(x, gal.particles.radius, searched.periodic_cell())
    cols = " ".join(f"c_cpgl[{k}]" for k in range(1, 13))
    rows = []
    for a, b, sh in zip(ref.i, ref.j, ref.shift):
        flag = int(np.any(sh != 0))
        f = " ".join(f"{v:g}" for v in (*x[a], *x[b], a + 1, b + 1, flag, 0.1, 0.0, -0.2))
        rows.append(f)
    text = local_text([cols + " "], rows,
                      box=["0 0.00345717", "0 0.00230478", "-0.000710902 0.00416808"])
    (tmp_path / "contacts.liggghts").write_text(text)
    given = load_scene(write_scene(tmp_path, LAMMPS_DUMP, keys='format = "liggghts"\n'
                                   'contacts = "contacts.liggghts"\n'
                                   'contact_columns = ["c_cpgl[7]", "c_cpgl[8]"]'))
    assert "120 contacts used instead of the search" in notes.read()
    _compare_given_with_search(given, searched)


def test_fully_periodic_dump_gives_the_effective_conductivity_of_the_lattice(tmp_path):
    """A dump of a BCC cell with box pp pp pp (no electrodes): sigma_eff of its closed form."""
    from granucond_fmu.gallery import periodic_lattice

    cell, s0 = periodic_lattice("bcc", 3)
    lo, hi = np.array(cell.box["box_lo"]), np.array(cell.box["box_hi"])
    (tmp_path / "cell.lammpstrj").write_text(dump_text(cell.particles.x, cell.particles.radius,
                                                       lo, hi, flags="pp pp pp"))
    (tmp_path / "scene.toml").write_text(
        '[[material]]\nname = "copper"\nspecificElectricalResistance = 1.7e-8\n\n'
        '[[material_interaction]]\nmaterials = ["copper", "copper"]\n'
        'contactResistancePrefactor = 1.0\n\n[particles]\nfile = "cell.lammpstrj"\n'
        'material = "copper"\n\n[enable_electrical_conductivity]\nmeshes = []\n')
    e = Simulation(load_scene(tmp_path / "scene.toml")).effective_conductivity()
    # the overlaps' rounding of the first test (~3e-13) and a direct solve of the cell; 1e-10
    # catches a lost wrap contact
    np.testing.assert_allclose(np.diag(e.sigma), s0, rtol=1e-10)


def test_six_digit_positions_are_said(tmp_path, notes):
    """LAMMPS's default %g keeps 6 significant digits: the note says so and how to write more."""
    text = re.sub(r"(?m)^(\d+ 1) (\S+) (\S+) (\S+)",
                  lambda m: m.group(1) + " " + " ".join(f"{float(v):g}" for v in m.groups()[1:]),
                  LAMMPS_DUMP)
    load_scene(write_scene(tmp_path, text))
    assert ("positions written with 6 significant digits" in notes.read())


def test_pair_local_of_another_frame_or_atom_is_refused(tmp_path):
    (tmp_path / "pairs.local").write_text(LAMMPS_PAIRS.replace("1 1 32 0.00099800000000000019",
                                                               "1 1 32 0.00091"))
    keys = 'contacts = "pairs.local"\ncontact_columns = ["c_cl[1]", "c_cl[2]", "c_cp"]'
    with pytest.raises(SceneError, match=r"pairs.local:10: contact of atoms 1 and 32: the file's "
                                         r"distance 0.00091 m differs"):
        load_scene(write_scene(tmp_path, LAMMPS_DUMP, keys=keys))
    (tmp_path / "pairs.local").write_text(LAMMPS_PAIRS.replace("\n2 1 8 ", "\n2 1 99 "))
    with pytest.raises(SceneError, match=r"pairs.local:11: contact 2: atom id 99 \(j\) is not in"):
        load_scene(write_scene(tmp_path, LAMMPS_DUMP, keys=keys))
    (tmp_path / "pairs.local").write_text(LAMMPS_PAIRS)
    with pytest.raises(SceneError, match=r"pairs.local:9: which columns .* hold the two atom ids"):
        load_scene(write_scene(tmp_path, LAMMPS_DUMP, keys='contacts = "pairs.local"'))


# --- malformed dumps: one clear error each (file, line, what) ------------------------------------

@pytest.mark.parametrize("edit, message", [
    (lambda t: t.replace("ITEM: ATOMS id type x y z radius", "ITEM: ATOMS id type x y z"),
     r"bed.dump:9: the ATOMS header misses the column radius"),
    (lambda t: t.replace("ITEM: ATOMS id type x y z radius", "ITEM: ATOMS id type x y radius"),
     r"bed.dump:9: the ATOMS header misses a position"),
    (lambda t: "\n".join(t.splitlines()[:30]) + "\n",
     r"bed.dump:30: truncated frame: timestep 0 declares 36 atoms, the file ends after 21"),
    (lambda t: t.replace("0.0000000000000000e+00 2.3047822746049863e-03", "0.0 abc"),
     r"bed.dump:7: bad box line '0.0 abc'"),
    (lambda t: t.replace("ITEM: BOX BOUNDS pp pp ff", "ITEM: BOX BOUNDS xy xz yz pp pp ff"),
     r"bed.dump:5: a triclinic box .* is not supported"),
    (lambda t: t.replace("ITEM: BOX BOUNDS pp pp ff", "ITEM: BOX BOUNDS pp px ff"),
     r"bed.dump:5: bad box header"),
    (lambda t: t.replace("\n3 1 0.00028809778432562329 0.00028809778432562329 ",
                         "\n3 1 0.00028809778432562329 nan "),
     r"bed.dump:12: column 'y': 'nan' is not a finite number"),
    (lambda t: t.replace("\n5 1 ", "\n5 1 7 "), r"bed.dump:14: the atom row has 7 fields"),
    (lambda t: t.replace("\n5 1 ", "\n4 1 "),
     r"bed.dump:\d+: column 'id': atom id 4 is given twice"),
])
def test_malformed_dump_gives_one_clear_error(tmp_path, edit, message):
    with pytest.raises(SceneError, match=message):
        load_scene(write_scene(tmp_path, edit(LAMMPS_DUMP)))


def test_box_keys_with_a_dump_and_dump_keys_with_a_csv_are_refused(tmp_path):
    with pytest.raises(SceneError, match=r"scene.toml:\d+: \[particles\] periodic: the dump's "
                                         r"header gives the box"):
        load_scene(write_scene(tmp_path, LAMMPS_DUMP, keys="periodic = [true, true, true]"))
    with pytest.raises(SceneError, match=r"timestep applies to a LAMMPS / LIGGGHTS dump"):
        load_scene(write_scene(tmp_path, "x,y,z,radius\n0,0,0,1e-3\n", name="bed.csv",
                               keys="timestep = 3"))


def test_cli_solve_of_a_dump_scene(tmp_path, capsys):
    """`granucond solve scene.toml --json` over LAMMPS's dump: the slab's closed-form R."""
    _, R = _slab()
    path = write_scene(tmp_path, LAMMPS_DUMP)
    assert main(["solve", str(path), "--json"]) == 0
    cap = capsys.readouterr()
    # bound: the first test's (the JSON writes repr, exact)
    assert json.loads(cap.out)["electric_resistance"] == pytest.approx(R, rel=1e-10)
    assert "bed.dump: LAMMPS dump, timestep 0 (the last frame), 36 atoms" in cap.err
    assert "box pp pp ff" in cap.err


# --- dumps that a killed or broken run leaves: one line with file:line each ---------------------

def _bad_bytes_at_row(text: str, row_start: str, bad: bytes) -> bytes:
    """text as bytes with `bad` inserted at the start of the row beginning with row_start."""
    b = text.encode()
    i = b.index(("\n" + row_start).encode()) + 1
    return b[:i] + bad + b[i:]


def test_truncated_gzip_dump_is_refused_at_the_line_where_it_ends(tmp_path):
    """A dump custom/gz cut off mid-stream (a killed run): the gzip stream ends before its end
    marker; the error names the first line the stream does not hold whole, not an EOFError."""
    text = gzip.decompress((DATA / "bed_run.dump.gz").read_bytes()).decode()
    path = write_scene(tmp_path, text, name="run.dump.gz", gz=True)
    whole = (tmp_path / "run.dump.gz").read_bytes()
    (tmp_path / "run.dump.gz").write_bytes(whole[:len(whole) - 20])  # the trailer and a bit
    with pytest.raises(SceneError, match=r"run.dump.gz:(\d+): the gzip stream ends before its "
                                         r"end marker") as e:
        load_scene(path)
    # the line named is one the file's text has (the stream holds the lines before it whole)
    assert 1 <= e.value.line <= len(text.splitlines()) + 1
    # the frame at timestep 0 ends before the cut: asked for, it is read
    first = load_scene(write_scene(tmp_path, text, name="run.dump.gz", gz=True,
                                   keys="timestep = 0"))
    assert len(first.particles.radius) == 36


def test_corrupt_gzip_data_is_refused_with_its_line(tmp_path):
    path = write_scene(tmp_path, LAMMPS_DUMP, name="bed.dump.gz", gz=True)
    whole = bytearray((tmp_path / "bed.dump.gz").read_bytes())
    for k in range(40, 80):  # inside the deflate stream, past the 10-byte header
        whole[k] ^= 0xFF
    (tmp_path / "bed.dump.gz").write_bytes(bytes(whole))
    with pytest.raises(SceneError, match=r"bed.dump.gz:\d+: the gzip (data is corrupt|stream)"):
        load_scene(path)


def test_bytes_that_are_not_utf8_in_a_dump_row_name_the_line_and_column(tmp_path):
    path = write_scene(tmp_path, LAMMPS_DUMP)
    (tmp_path / "bed.dump").write_bytes(_bad_bytes_at_row(LAMMPS_DUMP, "5 1 ", b"\xff\xfe"))
    # row of atom 5: line 9 is the ATOMS header, atoms 1.. follow in file order
    row = LAMMPS_DUMP.splitlines().index(next(r for r in LAMMPS_DUMP.splitlines()
                                              if r.startswith("5 1 "))) + 1
    with pytest.raises(SceneError,
                       match=rf"bed.dump:{row}: not UTF-8 text: byte 0xff at column 1 "):
        load_scene(path)
    # the same in a gzipped dump: the line is the decompressed text's
    gz = write_scene(tmp_path, "", name="bed.dump.gz", gz=True)
    (tmp_path / "bed.dump.gz").write_bytes(gzip.compress(_bad_bytes_at_row(LAMMPS_DUMP, "5 1 ",
                                                                           b"\xff\xfe")))
    with pytest.raises(SceneError,
                       match=rf"bed.dump.gz:{row}: not UTF-8 text: byte 0xff at column 1"):
        load_scene(gz)


@pytest.mark.parametrize("atom_id, why", [
    ("1e19", r"1e19 is beyond the 64-bit integers"),
    ("9223372036854775808", r"9223372036854775808 is beyond the 64-bit integers"),  # 2^63
    ("-3", r"-3 is not >= 1"),
    ("0", r"0 is not >= 1"),
    ("5.5", r"5.5 is not an integer"),
    ("9007199254740993.5", r"9007199254740993.5 is not an integer"),  # beyond 2^53: exact text
])
def test_atom_ids_beyond_int64_negative_or_not_integers_are_refused(tmp_path, atom_id, why):
    """LAMMPS numbers its atoms from 1 in a tagint of at most 64 bits: an id outside 1 .. 2^63 - 1
    or with a fraction is refused at its line (no cast to int64, no numpy warning)."""
    text = LAMMPS_DUMP.replace("\n5 1 ", f"\n{atom_id} 1 ")
    row = text.splitlines().index(next(r for r in text.splitlines()
                                       if r.startswith(f"{atom_id} 1 "))) + 1
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a numpy cast warning would fail here
        with pytest.raises(SceneError, match=rf"bed.dump:{row}: column 'id': {why}"):
            load_scene(write_scene(tmp_path, text))


def test_ids_beyond_2_to_53_are_read_exactly_and_sorted_last(tmp_path):
    """Ids 2^53 and 2^53 + 1 are one float64 apart from nothing (both round to 2^53): read from
    their text they stay two atoms, and sort after the small ids as the documented id order says;
    2^63 - 1, the largest int64, is accepted."""
    big = [2 ** 53, 2 ** 53 + 1, 2 ** 63 - 1]
    text = LAMMPS_DUMP
    for old, new in zip(("\n5 1 ", "\n6 1 ", "\n7 1 "), big):
        text = text.replace(old, f"\n{new} 1 ")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        scene = load_scene(write_scene(tmp_path, text))
    from granucond_fmu.scene.particles_lammps import read_dump

    d = read_dump(tmp_path / "bed.dump")
    assert d.ids.tolist()[-3:] == big and d.ids.tolist()[:4] == [1, 2, 3, 4]
    assert len(scene.particles.radius) == 36


def test_contact_ids_beyond_int64_are_refused_naming_the_column(tmp_path):
    (tmp_path / "pairs.local").write_text(LAMMPS_PAIRS.replace("\n2 1 8 ", "\n2 1 1e19 "))
    keys = 'contacts = "pairs.local"\ncontact_columns = ["c_cl[1]", "c_cl[2]", "c_cp"]'
    with pytest.raises(SceneError, match=r"pairs.local:11: column 'c_cl\[2\]': 1e19 is beyond"):
        load_scene(write_scene(tmp_path, LAMMPS_DUMP, keys=keys))


@pytest.mark.parametrize("where", ["particles", "contacts"])
def test_a_directory_or_device_as_dump_or_contact_file_is_named_as_such(tmp_path, where):
    """A folder or /dev/zero named as the dump or the contact file: "is a directory" / "is not a
    regular file", looked at before reading (a read of /dev/zero would never end)."""
    (tmp_path / "sub").mkdir()
    for target, words in (("sub", "is a directory"), ("/dev/zero", "is not a regular file")):
        if where == "particles":
            path = write_scene(tmp_path, LAMMPS_DUMP)
            path.write_text(path.read_text().replace('file = "bed.dump"', f'file = "{target}"\n'
                                                     'format = "lammps"'))
            label = r"\[particles\] file: particle file"
        else:
            path = write_scene(tmp_path, LAMMPS_DUMP, keys=f'contacts = "{target}"')
            label = r"\[particles\] contacts: contact file"
        with pytest.raises(SceneError, match=rf"scene.toml:\d+: {label} {words}"):
            load_scene(path)
