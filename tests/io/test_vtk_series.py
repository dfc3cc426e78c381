"""The VTK series as a run-loop observer (io/vtk_series.py), given plain Snapshots: the four .vtp
files of a frame read back (positions, point data, contact lines, meshes), the .pvd series, the
arrays a snapshot leaves out, a series continued in its folder and one started in another."""

from __future__ import annotations

import numpy as np
import pytest

from granucond_fmu.errors import GranuCondError
from granucond_fmu.io.snapshot import ContactLines, Snapshot
from granucond_fmu.io.vtk import PVDSeries, read_vtp
from granucond_fmu.io.vtk_series import SERIES, VTKSeries

X = np.array([[0.0, 0.0, 0.5e-3], [1e-3, 0.0, 0.5e-3], [2e-3, 0.0, 0.5e-3]])
TRI = np.array([[[0.0, 0.0, 0.0], [1e-3, 0.0, 0.0], [0.0, 1e-3, 0.0]],
                [[1e-3, 0.0, 0.0], [1e-3, 1e-3, 0.0], [0.0, 1e-3, 0.0]]])


def snapshot(t=0.0, solved=True, heat=True, temperature=True):
    """Three spheres in a row on a floor of two triangles, a lid of one: sphere-sphere contacts
    0-1 and 1-2, one wall contact of sphere 0 with electrode 0 at its foot."""
    pairs = walls = None
    if solved:
        pairs = ContactLines(X[[0, 1]], X[[1, 2]], np.array([[0, 1], [1, 2]], np.int64),
                             np.array([2.0, 3.0]), np.array([-0.5, 0.5]))
        walls = ContactLines(X[[0]], np.array([[0.0, 0.0, 0.0]]), np.array([[0, 0]], np.int64),
                             np.array([4.0]), np.array([-0.25]))
    return Snapshot(time=t, positions=X + t, velocities=np.full((3, 3), 0.1),
                    radius=np.full(3, 0.5e-3), potential_name="conductivity_potential",
                    potential=np.array([0.0, np.nan, 0.01]) if solved else np.full(3, np.nan),
                    heat=np.array([1.0, 2.0, 3.0]) if heat else None,
                    temperature=np.full(3, 300.0) if temperature else None,
                    particle_contacts=pairs, wall_contacts=walls, meshes=[TRI, TRI[:1] + 1e-3])


def series_times(out, name):
    return [e[0] for e in PVDSeries(out / f"{name}.pvd").read()]


def test_a_frame_is_four_vtp_files_that_read_back_as_the_snapshot(tmp_path):
    w = VTKSeries(tmp_path)
    assert w.files == [tmp_path / f"{n}.pvd" for n in SERIES]
    w.on_start(0.0, 0, 0, False)
    s = snapshot()
    w.on_frame(0.0, s)
    p = read_vtp(tmp_path / "vtk" / "particles_00000.vtp")
    assert np.array_equal(p["points"], s.positions)
    assert list(p["point_data"]) == ["id", "radius", "conductivity_potential", "electricHeating",
                                     "temperature", "velocity"]
    pd = p["point_data"]
    assert np.array_equal(pd["id"], [0, 1, 2]) and np.array_equal(pd["velocity"], s.velocities)
    assert np.array_equal(pd["conductivity_potential"], s.potential, equal_nan=True)
    assert np.array_equal(pd["electricHeating"], s.heat)
    c = read_vtp(tmp_path / "vtk" / "particle_contacts_00000.vtp")
    assert np.array_equal(c["points"][0::2], s.particle_contacts.a)
    assert np.array_equal(c["points"][1::2], s.particle_contacts.b)
    assert np.array_equal(c["cell_data"]["ids"], [[0, 1], [1, 2]])
    assert np.array_equal(c["cell_data"]["electricConductance"], [2.0, 3.0])
    assert np.array_equal(c["cell_data"]["electricCurrent"], [0.5, 0.5])  # |I|, as the seed
    wc = read_vtp(tmp_path / "vtk" / "wall_contacts_00000.vtp")
    assert np.array_equal(wc["points"], [X[0], [0.0, 0.0, 0.0]])
    assert np.array_equal(wc["cell_data"]["electricCurrent"], [0.25])
    m = read_vtp(tmp_path / "vtk" / "meshes_00000.vtp")
    assert np.array_equal(m["points"], np.concatenate([TRI, TRI[:1] + 1e-3]).reshape(-1, 3))
    assert np.array_equal(m["cell_data"]["mesh"], [0, 0, 1])
    for name in SERIES:
        assert series_times(tmp_path, name) == [0.0]


def test_a_snapshot_before_the_first_solve_without_heating_or_heat_transfer(tmp_path):
    """No contact networks yet: only particles and meshes are written; no electricHeating and no
    temperature arrays."""
    w = VTKSeries(tmp_path)
    w.on_start(0.0, 0, 0, False)
    w.on_frame(0.0, snapshot(solved=False, heat=False, temperature=False))
    assert sorted(p.name for p in (tmp_path / "vtk").iterdir()) == ["meshes_00000.vtp",
                                                                    "particles_00000.vtp"]
    pd = read_vtp(tmp_path / "vtk" / "particles_00000.vtp")["point_data"]
    assert list(pd) == ["id", "radius", "conductivity_potential", "velocity"]
    assert np.isnan(pd["conductivity_potential"]).all()
    assert series_times(tmp_path, "particle_contacts") == []


def frames(out, times, start=(0, 0, False)):
    w = VTKSeries(out)
    w.on_start(times[0] if times else 0.0, *start)
    for t in times:
        w.on_frame(t, snapshot(t))
    return w


def test_a_series_continued_in_its_folder_keeps_the_frames_below_the_count(tmp_path):
    """Three frames (the third an interruption's), continued with 2 kept: the third and its files
    go and the numbers go on from 00002, each file as a fresh run writes it."""
    frames(tmp_path, [0.0, 0.004, 0.0067])
    w = frames(tmp_path, [0.008], start=(3, 2, True))
    assert w.frames == 3
    assert series_times(tmp_path, "particles") == [0.0, 0.004, 0.008]
    assert sorted(p.name for p in (tmp_path / "vtk").glob("particles_*")) == [
        "particles_00000.vtp", "particles_00001.vtp", "particles_00002.vtp"]
    ref = tmp_path / "ref"
    frames(ref, [0.0, 0.004, 0.008])
    for name in SERIES:
        assert (tmp_path / f"{name}.pvd").read_bytes() == \
            (ref / f"{name}.pvd").read_bytes()
        assert (tmp_path / "vtk" / f"{name}_00002.vtp").read_bytes() == \
            (ref / "vtk" / f"{name}_00002.vtp").read_bytes()


def test_a_series_started_in_another_folder_is_numbered_from_the_grid(tmp_path):
    frames(tmp_path, [0.008], start=(0, 2, False))
    assert [e[2] for e in PVDSeries(tmp_path / "particles.pvd").read()] == [
        "vtk/particles_00002.vtp"]


def test_a_frame_that_cannot_be_written_is_one_line_naming_the_folder_frame_and_time(tmp_path):
    w = VTKSeries(tmp_path)
    w.on_start(0.0, 0, 0, False)
    (tmp_path / "vtk" / "particles_00000.vtp.tmp").mkdir()  # the write's temporary file
    with pytest.raises(GranuCondError) as e:
        w.on_frame(0.002, snapshot(0.002))
    assert str(e.value).startswith(f"{tmp_path}: cannot write the VTK frame 0 at t = 0.002 s: ")
    assert w.frames == 0
