"""Reading and writing STL triangle meshes (ASCII and binary), the electrode geometry of a scene.

Triangles are returned as a float64 array (m, 3, 3) [m]: triangle, vertex, coordinate. The facet
normals stored in a file are ignored (contacts only need the geometry; orientation is the vertex order).
"""

from __future__ import annotations

import os
import struct
from pathlib import Path

import numpy as np

from granucond_fmu.errors import SceneError, file_problem

_BINARY_RECORD = np.dtype([("normal", "<f4", (3,)), ("v", "<f4", (3, 3)), ("attr", "<u2")])
assert _BINARY_RECORD.itemsize == 50


def degenerate_mask(triangles: np.ndarray, rel_tol: float = 1e-12) -> np.ndarray:
    """Boolean (m,): the triangles of (near) zero area, |ab x ac| <= rel_tol * (longest edge)^2.

    Such triangles are kept by `read_stl` (they are common in exported meshes) and skipped by the
    contact search, which cannot define a face normal for them.
    """
    t = np.asarray(triangles, dtype=np.float64)
    ab = t[:, 1] - t[:, 0]
    ac = t[:, 2] - t[:, 0]
    bc = t[:, 2] - t[:, 1]
    twice_area = np.linalg.norm(np.cross(ab, ac), axis=1)
    lmax2 = np.max(np.stack([np.einsum("ij,ij->i", e, e) for e in (ab, ac, bc)]), axis=0)
    return twice_area <= rel_tol * lmax2


def read_stl(path, scale: float = 1.0, *, return_info: bool = False):
    """Triangles (m, 3, 3) float64 [m] of an ASCII or binary STL file, multiplied by `scale`.

    scale converts the file's unit to metres (0.001 for a file in mm). The format is decided by the
    size: a file of exactly 84 + 50 m bytes, m the count at byte 80, is binary even when its header
    starts with "solid" (many exporters write that); otherwise a file starting with "solid" is ASCII.
    Degenerate (zero-area) triangles are returned, and counted in the info.

    return_info=True returns (triangles, info) with info a dict: "format" ("ascii" | "binary"),
    "name" (solid name or header text), "n_triangles", "n_degenerate".

    Raises SceneError (with file and, for ASCII, line) for a missing or unreadable file, an empty
    mesh, a truncated binary file (or one longer than its count), a malformed ASCII line and
    non-finite vertex coordinates. The stored facet normals are ignored, even when malformed.
    """
    path = Path(path)
    fname = str(path)
    problem = file_problem(path)
    if problem:  # looked at before opening: /dev/zero would never end
        raise SceneError(f"STL file {problem}", key="stl", value=fname, file=fname)
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise SceneError(f"cannot read STL file: {exc.strerror or exc}", key="stl", value=fname,
                         file=fname) from None
    size = len(data)
    if data.startswith(b"\xef\xbb\xbf"):  # a UTF-8 byte-order mark before "solid"
        data = data[3:]
        size -= 3
    is_solid = data.lstrip()[:5].lower() == b"solid"
    binary = False
    if size >= 84:
        (m_bin,) = struct.unpack_from("<I", data, 80)
        if size == 84 + 50 * m_bin:
            binary = True
    if not binary and not is_solid:
        if size < 84:
            raise SceneError(f"not an STL file: {size} bytes, shorter than the 84-byte binary header "
                             "and not starting with 'solid'", key="stl", value=fname, file=fname)
        what = "truncated" if size < 84 + 50 * m_bin else "corrupt (size mismatch)"
        raise SceneError(f"{what} binary STL, or not an STL file (it does not start with 'solid'): "
                         f"header announces {m_bin} triangles = "
                         f"{84 + 50 * m_bin} bytes, the file has {size} bytes", key="stl",
                         value=fname, file=fname)
    if not binary and b"\x00" in data[:84] and size >= 84:
        # "solid" header but NUL bytes: a binary file whose size does not match its count
        what = "truncated" if size < 84 + 50 * m_bin else "corrupt (size mismatch)"
        raise SceneError(f"{what} binary STL (its header starts with 'solid'): header announces "
                         f"{m_bin} triangles = {84 + 50 * m_bin} bytes, the file has {size} bytes",
                         key="stl", value=fname, file=fname)

    if binary:
        rec = np.frombuffer(data, dtype=_BINARY_RECORD, count=m_bin, offset=84)
        tri = rec["v"].astype(np.float64)
        name = data[:80].split(b"\x00", 1)[0].decode("ascii", "replace").strip()
        fmt = "binary"
        bad = ~np.isfinite(tri).all(axis=(1, 2))
        if bad.any():
            k = int(np.flatnonzero(bad)[0])
            raise SceneError(f"non-finite coordinate in triangle {k} (of {m_bin}) of binary STL",
                             key="stl", value=tri[k].tolist(), file=fname)
    else:
        tri, name = _parse_ascii(data, fname)
        fmt = "ascii"
    if tri.shape[0] == 0:
        raise SceneError("STL file contains no triangles (empty mesh)", key="stl", value=fname,
                         file=fname)
    if scale != 1.0:
        tri = tri * float(scale)
    if not return_info:
        return tri
    info = {"format": fmt, "name": name, "n_triangles": int(tri.shape[0]),
            "n_degenerate": int(degenerate_mask(tri).sum())}
    return tri, info


def _parse_ascii(data: bytes, fname: str):
    """Triangles and solid name of ASCII STL text; SceneError names the line and what was expected."""
    try:
        text = data.decode("ascii")
    except UnicodeDecodeError as exc:
        line = data[:exc.start].count(b"\n") + 1
        raise SceneError("non-ASCII byte in ASCII STL (a corrupt binary file?)", key="stl",
                         value=fname, file=fname, line=line) from None
    coords: list[float] = []
    name = ""
    # states: expect 'solid' | 'facet'/'endsolid' | 'outer loop' | 'vertex' x3 | 'endloop' | 'endfacet'
    state = "solid"
    nvert = 0
    lineno = 0
    vertex_lines: list[int] = []

    def fail(expected: str, got: str):
        raise SceneError(f"malformed ASCII STL line: expected {expected}, got {got!r}", key="stl",
                         value=got, file=fname, line=lineno)

    for lineno, raw in enumerate(text.splitlines(), start=1):
        tok = raw.split()
        if not tok:
            continue
        kw = tok[0].lower()
        if state == "solid":
            if kw != "solid":
                fail("'solid <name>'", raw.strip())
            name = " ".join(tok[1:]) if not name else name
            state = "facet"
        elif state == "facet":
            if kw == "endsolid":
                state = "solid"  # several solids in one file are concatenated
            elif kw == "facet":
                # the normal's numbers are not used (nor checked: some writers put NaN there)
                if len(tok) != 5 or tok[1].lower() != "normal":
                    fail("'facet normal <nx> <ny> <nz>'", raw.strip())
                state = "outer"
            else:
                fail("'facet normal ...' or 'endsolid'", raw.strip())
        elif state == "outer":
            if kw != "outer" or len(tok) != 2 or tok[1].lower() != "loop":
                fail("'outer loop'", raw.strip())
            state, nvert = "vertex", 0
        elif state == "vertex":
            if kw != "vertex" or len(tok) != 4:
                fail(f"'vertex <x> <y> <z>' (vertex {nvert + 1} of 3)", raw.strip())
            try:
                xyz = [float(s) for s in tok[1:]]
            except ValueError:
                fail("'vertex <x> <y> <z>' with three numbers", raw.strip())
            if not all(np.isfinite(xyz)):
                raise SceneError("non-finite vertex coordinate in ASCII STL", key="stl",
                                 value=raw.strip(), file=fname, line=lineno)
            coords.extend(xyz)
            vertex_lines.append(lineno)
            nvert += 1
            if nvert == 3:
                state = "endloop"
        elif state == "endloop":
            if kw != "endloop" or len(tok) != 1:
                fail("'endloop' after 3 vertices", raw.strip())
            state = "endfacet"
        elif state == "endfacet":
            if kw != "endfacet" or len(tok) != 1:
                fail("'endfacet'", raw.strip())
            state = "facet"
    if state not in ("solid", "facet"):
        raise SceneError(f"ASCII STL ends inside a facet (expected {_EXPECT[state]})", key="stl",
                         value=fname, file=fname, line=lineno)
    tri = np.array(coords, dtype=np.float64).reshape(-1, 3, 3)
    return tri, name


_EXPECT = {"outer": "'outer loop'", "vertex": "'vertex'", "endloop": "'endloop'",
           "endfacet": "'endfacet'"}


def facet_normals(triangles: np.ndarray) -> np.ndarray:
    """Unit normals (m, 3) by the right-hand rule of the vertex order; 0 for degenerate triangles."""
    t = np.asarray(triangles, dtype=np.float64)
    n = np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0])
    ln = np.linalg.norm(n, axis=1)
    out = np.zeros_like(n)
    ok = ln > 0
    out[ok] = n[ok] / ln[ok, None]
    return out


def write_stl(path, triangles, *, binary: bool = True, name: str = "granucond") -> None:
    """Write triangles (m, 3, 3) [m] as STL; binary (float32, lossy) or ASCII (17 digits, exact).

    The facet normals are computed by the right-hand rule of the vertex order. The binary header
    does not start with "solid", so that naive readers do not take it for ASCII.
    """
    t = np.asarray(triangles, dtype=np.float64)
    if t.ndim != 3 or t.shape[1:] != (3, 3):
        raise ValueError(f"triangles must have shape (m, 3, 3), got {t.shape}")
    nrm = facet_normals(t)
    path = os.fspath(path)
    if binary:
        header = f"granucond binary STL: {name}".encode("ascii", "replace")[:80].ljust(80, b" ")
        rec = np.zeros(t.shape[0], dtype=_BINARY_RECORD)
        rec["normal"] = nrm
        rec["v"] = t
        with open(path, "wb") as f:
            f.write(header)
            f.write(struct.pack("<I", t.shape[0]))
            f.write(rec.tobytes())
        return
    lines = [f"solid {name}"]
    for k in range(t.shape[0]):
        lines.append("  facet normal {:.17g} {:.17g} {:.17g}".format(*nrm[k]))
        lines.append("    outer loop")
        for v in t[k]:
            lines.append("      vertex {:.17g} {:.17g} {:.17g}".format(*v))
        lines.append("    endloop")
        lines.append("  endfacet")
    lines.append(f"endsolid {name}")
    with open(path, "w", encoding="ascii") as f:
        f.write("\n".join(lines) + "\n")
