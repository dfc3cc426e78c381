"""VTK XML PolyData / PVD writers: round trips (exact in binary, 17 digits in ASCII, NaN
included), the raw appended layout checked by hand, and VTK's own reader when available."""

import re
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from granucond_fmu.io import vtk as gv


def _particles(n=7, seed=3):
    rng = np.random.default_rng(seed)
    x = rng.uniform(-1e-2, 1e-2, (n, 3))
    phi = rng.uniform(0.0, 100.0, n)
    phi[[1, 4]] = np.nan  # floating particles: no path to an electrode
    data = {
        "id": np.arange(n, dtype=np.int64) + 100,
        "conductivity_potential": phi,
        "electricHeating": rng.uniform(0, 1e-3, n) * np.pi,  # full 53-bit mantissas
        "temperature": 293.15 + rng.uniform(0, 1, n) / 3.0,
        "velocity": rng.normal(0, 1e-3, (n, 3)),
        "radius": np.full(n, 1e-3) * (1 + rng.uniform(0, 0.1, n)),
    }
    return x, data


def _same(a, b):
    a, b = np.asarray(a), np.asarray(b)
    return a.shape == b.shape and a.dtype == b.dtype and np.array_equal(
        a, b, equal_nan=a.dtype.kind == "f")


@pytest.mark.parametrize("binary", [True, False])
def test_particles_round_trip_exact(tmp_path, binary):
    x, data = _particles()
    f = gv.write_particles(tmp_path / "p.vtp", x, data, binary=binary)
    r = gv.read_vtp(f)
    assert _same(r["points"], x)
    assert set(r["point_data"]) == set(data)
    for k, v in data.items():
        assert _same(r["point_data"][k], v), k  # bit-exact; ASCII: %.17g round-trips doubles
    assert np.isnan(r["point_data"]["conductivity_potential"][[1, 4]]).all()
    assert r["point_data"]["velocity"].shape == (7, 3)
    assert np.array_equal(r["verts"]["connectivity"], np.arange(7))
    assert np.array_equal(r["verts"]["offsets"], np.arange(1, 8))  # end offsets, no leading 0
    assert "lines" not in r and "polys" not in r


def test_ascii_keeps_nonfinite_arrays_binary(tmp_path):
    # VTK's ASCII parser (istream >> double) stops at "nan", so that array must not be ASCII
    x, data = _particles()
    text = gv.write_particles(tmp_path / "a.vtp", x, data, binary=False).read_bytes()
    head = text[: text.index(b"<AppendedData")].decode()
    fmt = dict(re.findall(r'Name="([^"]+)" NumberOfComponents="\d+" format="(\w+)"', head))
    assert fmt.pop("conductivity_potential") == "appended"
    assert set(fmt.values()) == {"ascii"}  # everything finite stays readable
    assert "nan" not in head.lower()  # no "nan" token for VTK to choke on
    # an all-finite ASCII file is plain XML, no appended section at all
    data["conductivity_potential"] = np.nan_to_num(data["conductivity_potential"])
    f = gv.write_particles(tmp_path / "b.vtp", x, data, binary=False)
    root = ET.parse(f).getroot()
    assert root.find("AppendedData") is None
    el = root.find(".//PointData/DataArray[@Name='temperature']")
    vals = np.array(el.text.split(), dtype=float)
    assert np.array_equal(vals, data["temperature"])
    assert all(len(s.replace("-", "").replace(".", "").split("e")[0]) <= 17
               for s in el.text.split())


def test_appended_layout_by_hand(tmp_path):
    # Independent of read_vtp: walk the blocks with the offsets the XML announces.
    x, data = _particles(n=5)
    raw = gv.write_particles(tmp_path / "p.vtp", x, {"temperature": data["temperature"],
                                                     "id": data["id"]}).read_bytes()
    assert raw.startswith(b'<?xml version="1.0"?>\n<VTKFile type="PolyData" version="1.0" '
                          b'byte_order="LittleEndian" header_type="UInt64">')
    assert raw.endswith(b"\n  </AppendedData>\n</VTKFile>\n")
    head = raw[: raw.index(b"<AppendedData")].decode()
    start = raw.index(b"_", raw.index(b'encoding="raw">')) + 1
    arrays = re.findall(r'<DataArray type="(\w+)"(?: Name="(\w+)")? NumberOfComponents="(\d)" '
                        r'format="appended" offset="(\d+)"/>', head)
    assert [a[1] for a in arrays] == ["temperature", "id", "Points", "connectivity", "offsets"]
    sizes = {"Float64": 8, "Int64": 8}
    expect_off = 0
    for vtype, name, ncomp, off in arrays:
        assert int(off) == expect_off
        nbytes = int.from_bytes(raw[start + int(off): start + int(off) + 8], "little")
        assert nbytes == 5 * int(ncomp) * sizes[vtype]
        expect_off += 8 + nbytes
    assert start + expect_off == len(raw) - len(b"\n  </AppendedData>\n</VTKFile>\n")
    t_off = int(arrays[0][3])
    got = np.frombuffer(raw, "<f8", 5, start + t_off + 8)
    assert np.array_equal(got, data["temperature"])


@pytest.mark.parametrize("binary", [True, False])
def test_contact_network(tmp_path, binary):
    rng = np.random.default_rng(1)
    k = 6
    pi, pj = rng.uniform(0, 1e-2, (k, 3)), rng.uniform(0, 1e-2, (k, 3))
    ids = np.stack([np.arange(k), np.arange(k) + 10], axis=1).astype(np.int64)
    G = rng.uniform(1e-3, 1.0, k)
    I = np.abs(rng.normal(0, 1e-4, k))
    f = gv.write_contact_network(tmp_path / "n.vtp", pi, pj,
                                 {"ids": ids, "electricConductance": G, "electricCurrent": I},
                                 binary=binary)
    r = gv.read_vtp(f)
    assert _same(r["points"][0::2], pi) and _same(r["points"][1::2], pj)
    conn, off = r["lines"]["connectivity"], r["lines"]["offsets"]
    assert np.array_equal(off, [2, 4, 6, 8, 10, 12])
    # line c runs from pos_i[c] to pos_j[c]
    starts = np.concatenate([[0], off[:-1]])
    assert _same(r["points"][conn[starts]], pi) and _same(r["points"][conn[starts + 1]], pj)
    assert _same(r["cell_data"]["ids"], ids)
    assert _same(r["cell_data"]["electricConductance"], G)
    assert _same(r["cell_data"]["electricCurrent"], I)
    head = f.read_bytes().split(b"<AppendedData")[0].decode()
    assert re.search(r'type="Int64" Name="ids" NumberOfComponents="2"', head)
    assert 'NumberOfLines="6"' in head and 'NumberOfVerts="0"' in head


def test_mesh_and_empty(tmp_path):
    tri = np.array([[[0, 0, 0], [1, 0, 0], [0, 1, 0]],
                    [[1, 0, 0], [1, 1, 0], [0, 1, 0]]], dtype=float) * 0.05
    f = gv.write_mesh(tmp_path / "m.vtp", tri, {"voltage": np.array([100.0, 100.0])})
    r = gv.read_vtp(f)
    assert _same(r["points"], tri.reshape(-1, 3))
    assert np.array_equal(r["polys"]["offsets"], [3, 6])
    assert np.array_equal(r["polys"]["connectivity"], np.arange(6))
    assert _same(r["cell_data"]["voltage"], np.array([100.0, 100.0]))
    gv.write_mesh(tmp_path / "m0.vtp", tri)  # cell_data optional
    # no particles yet (before insertion): still a valid, readable file
    for binary in (True, False):
        r = gv.read_vtp(gv.write_particles(tmp_path / "e.vtp", np.zeros((0, 3)),
                                           {"id": np.zeros(0, np.int64)}, binary=binary))
        assert r["points"].shape == (0, 3) and r["point_data"]["id"].size == 0


def test_input_errors(tmp_path):
    x, data = _particles()
    with pytest.raises(ValueError, match="temperature"):
        gv.write_particles(tmp_path / "p.vtp", x, {"temperature": data["temperature"][:-1]})
    with pytest.raises(ValueError):
        gv.write_contact_network(tmp_path / "n.vtp", x, x[:-1])
    with pytest.raises(TypeError):
        gv.write_particles(tmp_path / "p.vtp", x, {"name": np.array(["a"] * 7)})
    with pytest.raises(ValueError):
        gv.write_mesh(tmp_path / "m.vtp", np.zeros((2, 3)))
    assert not list(tmp_path.glob("*.tmp"))


def test_pvd_series(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    s = gv.PVDSeries(out / "particles.pvd")
    times = [0.0, 1e-4 / 3, 2e-4 / 3]
    for i, t in enumerate(times):
        f = gv.write_particles(out / f"particles_{i:04d}.vtp", np.zeros((1, 3)))
        s.add(t, f)
        # valid after every addition (an interrupted run keeps what was written)
        root = ET.parse(out / "particles.pvd").getroot()
        assert root.get("type") == "Collection"
        ds = root.findall("Collection/DataSet")
        assert len(ds) == i + 1
    assert [float(d.get("timestep")) for d in ds] == times  # repr: exact
    assert [d.get("file") for d in ds] == [f"particles_{i:04d}.vtp" for i in range(3)]
    for d in ds:
        assert (out / d.get("file")).exists()
    # the same time again (a restart) replaces the entry instead of duplicating it
    s.add(times[1], out / "again.vtp")
    ds = ET.parse(out / "particles.pvd").getroot().findall("Collection/DataSet")
    assert [d.get("file") for d in ds] == ["particles_0000.vtp", "again.vtp",
                                           "particles_0002.vtp"]
    # files in a subfolder are named relative to the .pvd
    s2 = gv.PVDSeries(tmp_path / "net.pvd")
    s2.add(0.5, out / "particles_0000.vtp")
    assert ET.parse(tmp_path / "net.pvd").getroot().find(
        "Collection/DataSet").get("file") == "out/particles_0000.vtp"


@pytest.mark.parametrize("binary", [True, False])
def test_vtk_reader_opens_files(tmp_path, binary):
    vtk = pytest.importorskip("vtk")
    from vtk.util.numpy_support import vtk_to_numpy

    # VTK reports problems to its output window, not as exceptions: capture it
    log = vtk.vtkStringOutputWindow()
    vtk.vtkOutputWindow.SetInstance(log)
    x, data = _particles()
    f = gv.write_particles(tmp_path / "p.vtp", x, data, binary=binary)
    rd = vtk.vtkXMLPolyDataReader()
    rd.SetFileName(str(f))
    rd.Update()
    pd = rd.GetOutput()
    assert pd.GetNumberOfPoints() == 7 and pd.GetNumberOfVerts() == 7
    for k, v in data.items():
        assert _same(vtk_to_numpy(pd.GetPointData().GetArray(k)).astype(v.dtype), v), k
    k = 4
    ids = np.stack([np.arange(k), np.arange(k) + 1], 1).astype(np.int64)
    f = gv.write_contact_network(tmp_path / "n.vtp", x[:k], x[1:k + 1],
                                 {"ids": ids, "electricCurrent": np.arange(k) * 1e-3},
                                 binary=binary)
    rd.SetFileName(str(f))
    rd.Update()
    pd = rd.GetOutput()
    assert pd.GetNumberOfLines() == k
    assert np.array_equal(vtk_to_numpy(pd.GetCellData().GetArray("ids")), ids)
    assert log.GetOutput() == ""
