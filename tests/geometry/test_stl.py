"""STL reading and writing: both formats, format detection, scale, and the errors a user sees."""

import struct

import numpy as np
import pytest

from granucond_fmu.errors import SceneError
from granucond_fmu.geometry.primitives import box, cylinder, plate
from granucond_fmu.geometry.stl import degenerate_mask, facet_normals, read_stl, write_stl
from tests.support import roundings


@pytest.fixture
def tri():
    rng = np.random.default_rng(1)
    return rng.normal(size=(7, 3, 3)) * 0.01


def test_ascii_roundtrip_is_exact(tmp_path, tri):
    p = tmp_path / "a.stl"
    write_stl(p, tri, binary=False, name="part one")
    out, info = read_stl(p, return_info=True)
    assert out.dtype == np.float64 and out.shape == (7, 3, 3)
    assert np.array_equal(out, tri)
    assert info == {"format": "ascii", "name": "part one", "n_triangles": 7, "n_degenerate": 0}


def test_binary_roundtrip_is_float32(tmp_path, tri):
    p = tmp_path / "b.stl"
    write_stl(p, tri)
    assert p.stat().st_size == 84 + 50 * 7
    assert not p.read_bytes().startswith(b"solid")
    out, info = read_stl(p, return_info=True)
    assert info["format"] == "binary" and info["n_triangles"] == 7
    assert np.array_equal(out, tri.astype(np.float32).astype(np.float64))


def test_binary_with_solid_header_is_binary(tmp_path, tri):
    # many exporters write "solid ..." into the binary header: the size decides
    p = tmp_path / "s.stl"
    write_stl(p, tri)
    data = bytearray(p.read_bytes())
    data[:80] = b"solid exported by a CAD tool".ljust(80, b" ")
    p.write_bytes(bytes(data))
    out, info = read_stl(p, return_info=True)
    assert info["format"] == "binary"
    assert np.array_equal(out, tri.astype(np.float32).astype(np.float64))


def test_ascii_tolerant_syntax_and_several_solids(tmp_path):
    text = """  SOLID a
facet normal 0 0 1
  outer loop
    vertex 0 0 0
    vertex 1e-3 0 0
    vertex 0 1E-3 0
  endloop
endfacet
endsolid a

solid b
\tfacet   normal 0 0 0
\t\touter loop
\t\t\tvertex 0 0 1
\t\t\tvertex 1 0 1
\t\t\tvertex 2 0 1
\t\tendloop
\tendfacet
endsolid
"""
    p = tmp_path / "t.stl"
    p.write_text(text)
    out, info = read_stl(p, scale=1000.0, return_info=True)
    assert out.shape == (2, 3, 3)
    # 1e-3 parsed (eps/2) times 1000 (eps/2) at 1: 1e-15 is 9 eps/2
    assert np.allclose(out[0], [[0, 0, 0], [1, 0, 0], [0, 1, 0]], rtol=0, atol=1e-15)
    assert out[1, 2, 0] == 2000.0
    assert info["n_degenerate"] == 1  # the collinear second triangle is returned and counted


def test_scale_mm(tmp_path, tri):
    p = tmp_path / "mm.stl"
    write_stl(p, tri * 1000.0, binary=False)
    # x 1000 written as repr (exact), read and x 0.001: 2 roundings, and 0.001 is itself rounded
    assert np.allclose(read_stl(p, scale=0.001), tri, rtol=roundings(4), atol=0)


def test_missing_file(tmp_path):
    p = tmp_path / "nope.stl"
    with pytest.raises(SceneError, match="not found") as e:
        read_stl(p)
    assert e.value.file == str(p) and e.value.line is None


def test_empty_meshes(tmp_path):
    a = tmp_path / "empty_ascii.stl"
    a.write_text("solid x\nendsolid x\n")
    with pytest.raises(SceneError, match="no triangles"):
        read_stl(a)
    b = tmp_path / "empty_binary.stl"
    b.write_bytes(b"\0" * 80 + struct.pack("<I", 0))
    with pytest.raises(SceneError, match="no triangles"):
        read_stl(b)
    c = tmp_path / "zero.stl"
    c.write_bytes(b"")
    with pytest.raises(SceneError, match="not an STL"):
        read_stl(c)


def test_truncated_binary(tmp_path, tri):
    p = tmp_path / "cut.stl"
    write_stl(p, tri)
    p.write_bytes(p.read_bytes()[:-7])
    with pytest.raises(SceneError, match=r"truncated.*7 triangles = 434 bytes.*427 bytes") as e:
        read_stl(p)
    assert e.value.file == str(p)
    # the same with a "solid" header: still reported as a truncated binary file
    data = bytearray(p.read_bytes())
    data[:80] = b"solid x".ljust(80, b"\0")
    p.write_bytes(bytes(data))
    with pytest.raises(SceneError, match="truncated"):
        read_stl(p)


@pytest.mark.parametrize("bad, line, expected", [
    ("    vertex 0 0\n", 5, "'vertex <x> <y> <z>'"),
    ("    vertex 0 zero 0\n", 5, "three numbers"),
    ("    vertx 0 0 0\n", 5, "'vertex"),
])
def test_malformed_ascii_line(tmp_path, bad, line, expected):
    lines = ["solid s\n", "facet normal 0 0 1\n", " outer loop\n", "  vertex 0 0 0\n",
             "  vertex 1 0 0\n", "  vertex 0 1 0\n", " endloop\n", "endfacet\n", "endsolid s\n"]
    lines[line - 1] = bad
    p = tmp_path / "bad.stl"
    p.write_text("".join(lines))
    with pytest.raises(SceneError, match=expected) as e:
        read_stl(p)
    assert e.value.line == line and e.value.file == str(p)
    assert f"bad.stl:{line}:" in str(e.value)


def test_ascii_missing_endloop_and_eof_inside_facet(tmp_path):
    p = tmp_path / "e.stl"
    p.write_text("solid s\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\nvertex 0 1 0\n"
                 "vertex 1 1 0\nendloop\nendfacet\nendsolid\n")
    with pytest.raises(SceneError, match="expected 'endloop'") as e:
        read_stl(p)
    assert e.value.line == 7
    p.write_text("solid s\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\n")
    with pytest.raises(SceneError, match="ends inside a facet") as e:
        read_stl(p)
    assert e.value.line == 4


@pytest.mark.parametrize("word", ["nan", "inf", "-inf"])
def test_non_finite_ascii(tmp_path, word):
    p = tmp_path / "n.stl"
    p.write_text(f"solid s\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 {word} 0\n"
                 "vertex 0 1 0\nendloop\nendfacet\nendsolid\n")
    with pytest.raises(SceneError, match="non-finite") as e:
        read_stl(p)
    assert e.value.line == 5


def test_non_finite_binary(tmp_path, tri):
    t = tri.copy()
    t[4, 1, 2] = np.nan
    p = tmp_path / "n.stl"
    write_stl(p, t)
    with pytest.raises(SceneError, match="non-finite coordinate in triangle 4"):
        read_stl(p)


def test_binary_with_trailing_bytes_is_an_error(tmp_path, tri):
    p = tmp_path / "long.stl"
    write_stl(p, tri)
    p.write_bytes(p.read_bytes() + b"xx")
    with pytest.raises(SceneError, match=r"size mismatch.*436 bytes"):
        read_stl(p)


def test_ascii_with_bom_crlf_and_nan_normal(tmp_path):
    p = tmp_path / "bom.stl"
    p.write_bytes(b"\xef\xbb\xbfsolid w\r\nfacet normal nan nan nan\r\nouter loop\r\n"
                  b"vertex 0 0 0\r\nvertex 1 0 0\r\nvertex 0 1 0\r\nendloop\r\nendfacet\r\n"
                  b"endsolid w\r\n")
    assert np.array_equal(read_stl(p), [[[0, 0, 0], [1, 0, 0], [0, 1, 0]]])


def test_not_stl(tmp_path):
    p = tmp_path / "x.stl"
    p.write_bytes(b"hello, world " * 20)
    with pytest.raises(SceneError, match="not an STL file"):
        read_stl(p)


def test_degenerate_triangles_are_returned_and_counted(tmp_path):
    t = plate((0, 0, 0), 1.0, 1.0, n=2)
    deg = np.array([[[0, 0, 0], [0, 0, 0], [1, 0, 0]],          # repeated vertex
                    [[0, 0, 0], [0.5, 0, 0], [1, 0, 0]]])       # collinear
    allt = np.concatenate([t, deg])
    p = tmp_path / "d.stl"
    write_stl(p, allt)
    out, info = read_stl(p, return_info=True)
    assert len(out) == 10 and info["n_degenerate"] == 2
    assert degenerate_mask(out).tolist() == [False] * 8 + [True, True]
    assert np.array_equal(facet_normals(deg), np.zeros((2, 3)))


def test_primitive_normals_point_to_particles():
    n = facet_normals(plate((0, 0, 1.0), 2.0, 1.0, n=3))
    assert np.allclose(n, [0, 0, 1])
    assert np.allclose(facet_normals(plate((0, 0, 0), 1.0, 1.0, "x", flip=True)), [-1, 0, 0])
    b = box((0, 0, 0), (1, 2, 3), n=2)
    assert b.shape == (12 * 4, 3, 3)
    centre = np.array([0.5, 1.0, 1.5])
    to_centre = centre - b.mean(axis=1)
    assert (np.einsum("ij,ij->i", facet_normals(b), to_centre) > 0).all()
    assert len(box((0, 0, 0), (1, 1, 1), open_top=True)) == 10
    c = cylinder((0.1, -0.2), 0.5, 0.0, 1.0, segments=12, caps=True, n_z=3)
    assert c.shape == (2 * 12 * 3 + 2 * 12, 3, 3)
    to_axis = np.array([0.1, -0.2, 0.5]) - c.mean(axis=1)
    assert (np.einsum("ij,ij->i", facet_normals(c), to_axis) > 0).all()
    # areas: plate 2 x 1, box surface, inscribed prism
    def area(t):
        return 0.5 * np.linalg.norm(np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]), axis=1).sum()
    # each area ~10 roundings (the coordinates' linspace 2, the cross product 3, the norm 5), and
    # numpy's pairwise sum of 50 adds ~8 + log2(50 / 8): ~20 eps/2 = 2.2e-15; 1e-14 is 4.5x
    assert area(plate((0, 0, 0), 2.0, 1.0, "y", n=5)) == pytest.approx(2.0, rel=1e-14)
    assert area(b) == pytest.approx(2 * (2 + 3 + 6), rel=1e-14)
    side = 12 * 2 * 0.5 * np.sin(np.pi / 12) * 1.0
    caps = 2 * 12 * 0.5 * 0.5 ** 2 * np.sin(2 * np.pi / 12)
    # as above, plus the vertices' cos and sin and the reference's sin: ~30 eps/2; 1e-13 is 30x,
    # and a missing cap triangle is off by 1.4 %
    assert area(c) == pytest.approx(side + caps, rel=1e-13)
