"""VTK XML PolyData (.vtp) and ParaView collection (.pvd) writers, numpy only.

Datasets written here (SI units throughout: positions in m, potentials in V, heat in W,
conductance in S, current in A, temperature in K):

    write_particles        one VTK_VERTEX per particle, point data per particle
    write_contact_network  one line cell per contact (centre i -> centre j, or the contact
                           point for a wall contact), cell data per contact
    write_mesh             STL triangles at their current position, optional cell data
    PVDSeries              a time series (.pvd) of any of the above, rewritten on every addition;
                           read back to continue it

Formats
-------
Binary (the default) is "appended raw": every DataArray is a block in <AppendedData
encoding="raw"> made of a UInt64 byte count and the little-endian values, with
header_type="UInt64" so blocks larger than 4 GiB are representable. No base64 and no
compression: the files are the fastest to write and read, and NaN/inf are stored bit-exactly.

ASCII (binary=False) writes values with 17 significant digits (9 for Float32), which
round-trips float64 exactly. Non-finite values are the exception: VTK 9.7 reads "nan" in XML
ASCII data, but older VTK/ParaView releases parse ASCII numbers with ``istream >> double``,
which stops at "nan"/"inf" (libstdc++, MSVC), so the array comes back truncated and the file
is refused (reported as ParaView issue 19042, and by OpenGeoSys for .vtu). An ASCII file
therefore stores any array that contains NaN or inf (floating particles have a NaN
potential) as an appended raw block instead; the format is chosen per DataArray in VTK XML,
so the file stays valid for old and new readers and every finite array stays readable text.

Cell arrays use the XML "offsets" convention of file version 1.0: the end offset of each
cell, without a leading zero.

`read_vtp` parses both formats back (for tests and post-processing without VTK).
"""

from __future__ import annotations

import os
import xml.etree.ElementTree as ET
from pathlib import Path
from xml.sax.saxutils import quoteattr

import numpy as np

__all__ = ["write_particles", "write_contact_network", "write_mesh", "write_polydata",
           "read_vtp", "PVDSeries"]

# numpy dtype kind+itemsize -> VTK XML type name
_VTK_TYPES = {
    ("f", 4): "Float32", ("f", 8): "Float64",
    ("i", 1): "Int8", ("i", 2): "Int16", ("i", 4): "Int32", ("i", 8): "Int64",
    ("u", 1): "UInt8", ("u", 2): "UInt16", ("u", 4): "UInt32", ("u", 8): "UInt64",
}
_NP_TYPES = {v: np.dtype(k[0] + str(k[1])).newbyteorder("<") for k, v in _VTK_TYPES.items()}
_HEADER = np.dtype("<u8")  # header_type="UInt64": byte count in front of each appended block


def _as_vtk_array(name, values, n):
    """values as a little-endian (n,) or (n, c) array of a VTK-representable dtype."""
    a = np.asarray(values)
    if a.dtype == bool:
        a = a.astype(np.uint8)  # VTK has a bit array, but UInt8 is what every filter accepts
    if (a.dtype.kind, a.dtype.itemsize) not in _VTK_TYPES:
        raise TypeError(f"array {name!r}: dtype {a.dtype} has no VTK type")
    if a.ndim not in (1, 2) or a.shape[0] != n:
        raise ValueError(f"array {name!r}: shape {a.shape}, expected ({n},) or ({n}, c)")
    if a.ndim == 2 and a.shape[1] < 1:
        raise ValueError(f"array {name!r}: zero components")
    return np.ascontiguousarray(a, dtype=a.dtype.newbyteorder("<"))


class _Writer:
    """Collects DataArray elements; appended blocks get their offsets as they are added."""

    def __init__(self, binary: bool):
        self.binary = binary
        self.blocks: list[bytes] = []
        self.offset = 0

    def data_array(self, a, name=None, indent="        "):
        a = np.asarray(a)
        vtype = _VTK_TYPES[(a.dtype.kind, a.dtype.itemsize)]
        ncomp = 1 if a.ndim == 1 else a.shape[1]
        attrs = f'type="{vtype}"'
        if name is not None:
            attrs += f" Name={quoteattr(name)}"
        attrs += f' NumberOfComponents="{ncomp}"'
        nonfinite = a.dtype.kind == "f" and not np.isfinite(a).all()
        if self.binary or nonfinite:
            raw = a.astype(a.dtype.newbyteorder("<"), copy=False).tobytes()
            block = np.array([len(raw)], dtype=_HEADER).tobytes() + raw
            s = f'{indent}<DataArray {attrs} format="appended" offset="{self.offset}"/>\n'
            self.blocks.append(block)
            self.offset += len(block)
            return s
        if a.dtype.kind == "f":
            fmt = "%.9g" if a.dtype.itemsize == 4 else "%.17g"
        else:
            fmt = "%d"
        flat = a.reshape(a.shape[0], -1) if a.size else a.reshape(0, ncomp)
        lines = "\n".join(" ".join(fmt % v for v in row) for row in flat.tolist())
        return (f'{indent}<DataArray {attrs} format="ascii">\n{lines}\n'
                f"{indent}</DataArray>\n")


def _atomic_write(path: Path, payload: bytes):
    # Write next to the target and rename, so a run interrupted mid-write (or ParaView
    # re-reading a series while it grows) never sees a half-written file.
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "wb") as fh:
        fh.write(payload)
    os.replace(tmp, path)


def write_polydata(path, points, *, verts=None, lines=None, polys=None,
                   point_data=None, cell_data=None, binary=True):
    """Write a VTK XML PolyData file.

    points: (n, 3) coordinates [m]. verts / lines / polys: at most one of them, as
    (connectivity, offsets) with offsets the end index of each cell in connectivity.
    point_data: {name: (n,) or (n, c)}; cell_data: {name: (ncells,) or (ncells, c)}.
    binary: appended raw binary (default) or ASCII (non-finite arrays stay binary, see
    the module docstring). Returns the path written.
    """
    path = Path(path)
    pts = np.asarray(points, dtype="<f8")
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise ValueError(f"points: shape {pts.shape}, expected (n, 3)")
    n = pts.shape[0]
    cells = {"Verts": verts, "Lines": lines, "Polys": polys}
    given = [k for k, v in cells.items() if v is not None]
    if len(given) > 1:
        # PolyData orders cell data verts, lines, strips, polys; one kind per file keeps the
        # cell_data rows unambiguous.
        raise ValueError(f"one cell kind per file, got {given}")
    ncells = {k: 0 for k in cells}
    conn_off = {}
    for k in given:
        conn = np.ascontiguousarray(cells[k][0], dtype="<i8")
        off = np.ascontiguousarray(cells[k][1], dtype="<i8")
        if conn.size and (conn.min() < 0 or conn.max() >= n):
            raise ValueError(f"{k}: connectivity refers to points outside 0..{n - 1}")
        if off.size and off[-1] != conn.size:
            raise ValueError(f"{k}: last offset {off[-1]} != connectivity length {conn.size}")
        ncells[k] = off.size
        conn_off[k] = (conn, off)
    nc = sum(ncells.values())
    pdata = {k: _as_vtk_array(k, v, n) for k, v in (point_data or {}).items()}
    cdata = {k: _as_vtk_array(k, v, nc) for k, v in (cell_data or {}).items()}

    w = _Writer(binary)
    body = [f'    <Piece NumberOfPoints="{n}" NumberOfVerts="{ncells["Verts"]}" '
            f'NumberOfLines="{ncells["Lines"]}" NumberOfStrips="0" '
            f'NumberOfPolys="{ncells["Polys"]}">\n']
    for tag, data in (("PointData", pdata), ("CellData", cdata)):
        body.append(f"      <{tag}>\n")
        body += [w.data_array(a, name) for name, a in data.items()]
        body.append(f"      </{tag}>\n")
    body.append("      <Points>\n")
    body.append(w.data_array(pts, "Points"))
    body.append("      </Points>\n")
    for k, (conn, off) in conn_off.items():
        body.append(f"      <{k}>\n")
        body.append(w.data_array(conn, "connectivity"))
        body.append(w.data_array(off, "offsets"))
        body.append(f"      </{k}>\n")
    body.append("    </Piece>\n")

    head = ('<?xml version="1.0"?>\n'
            '<VTKFile type="PolyData" version="1.0" byte_order="LittleEndian" '
            'header_type="UInt64">\n  <PolyData>\n')
    xml = head + "".join(body) + "  </PolyData>\n"
    if w.blocks:
        payload = (xml.encode() + b'  <AppendedData encoding="raw">\n   _'
                   + b"".join(w.blocks) + b"\n  </AppendedData>\n</VTKFile>\n")
    else:
        payload = (xml + "</VTKFile>\n").encode()
    _atomic_write(path, payload)
    return path


def write_particles(path, x, point_data=None, *, binary=True):
    """Particles as vertices: x (N, 3) centres [m], point_data {name: (N,) or (N, 3)}.

    Typical arrays: id, radius [m], conductivity_potential [V] (NaN for floating particles),
    electricHeating [W], temperature [K], velocity (N, 3) [m/s].
    """
    x = np.asarray(x, dtype=float)
    n = x.shape[0] if x.ndim == 2 else -1
    idx = np.arange(max(n, 0), dtype=np.int64)
    return write_polydata(path, x, verts=(idx, idx + 1), point_data=point_data,
                          binary=binary)


def write_contact_network(path, pos_i, pos_j, cell_data=None, *, binary=True):
    """Contact network as line cells from pos_i[c] to pos_j[c] [m] (pos_j is the contact
    point for a wall contact). cell_data {name: (k,) or (k, c)}, e.g. electricConductance [S],
    electricCurrent [A], ids (k, 2) int (sphere ids i, j).

    The two end points of each line are separate points (2k points, no sharing): the
    network's lines then need no particle index and a wall contact point is just another
    end point.
    """
    a = np.asarray(pos_i, dtype=float)
    b = np.asarray(pos_j, dtype=float)
    if a.shape != b.shape or a.ndim != 2 or a.shape[1] != 3:
        raise ValueError(f"pos_i {a.shape} and pos_j {b.shape} must both be (k, 3)")
    k = a.shape[0]
    pts = np.empty((2 * k, 3))
    pts[0::2] = a
    pts[1::2] = b
    conn = np.arange(2 * k, dtype=np.int64)
    return write_polydata(path, pts, lines=(conn, 2 * np.arange(1, k + 1, dtype=np.int64)),
                          cell_data=cell_data, binary=binary)


def write_mesh(path, triangles, cell_data=None, *, binary=True):
    """Triangle mesh at its current position: triangles (m, 3, 3) vertex coordinates [m],
    cell_data {name: (m,) or (m, c)} per triangle (e.g. the mesh voltage [V])."""
    t = np.asarray(triangles, dtype=float)
    if t.ndim != 3 or t.shape[1:] != (3, 3):
        raise ValueError(f"triangles: shape {t.shape}, expected (m, 3, 3)")
    m = t.shape[0]
    conn = np.arange(3 * m, dtype=np.int64)
    return write_polydata(path, t.reshape(-1, 3),
                          polys=(conn, 3 * np.arange(1, m + 1, dtype=np.int64)),
                          cell_data=cell_data, binary=binary)


def _read_array(el, raw, appended_start):
    vtype = el.get("type")
    dt = _NP_TYPES[vtype]
    ncomp = int(el.get("NumberOfComponents", "1"))
    fmt = el.get("format")
    if fmt == "appended":
        if raw is None:
            raise ValueError("appended DataArray but no <AppendedData>")
        o = appended_start + int(el.get("offset"))
        nbytes = int(np.frombuffer(raw, dtype=_HEADER, count=1, offset=o)[0])
        a = np.frombuffer(raw, dtype=dt, count=nbytes // dt.itemsize, offset=o + 8).copy()
    elif fmt == "ascii":
        text = (el.text or "").split()
        if dt.kind == "f":
            a = np.array([float(s) for s in text], dtype=dt)
        else:
            a = np.array([int(s) for s in text], dtype=dt)
    else:
        raise ValueError(f"DataArray format {fmt!r} not supported")
    a = a.astype(a.dtype.newbyteorder("="))
    return a.reshape(-1, ncomp) if ncomp > 1 else a


def read_vtp(path) -> dict:
    """Read a .vtp written by this module (ASCII and/or appended raw, UInt64 headers).

    Returns {"points": (n, 3), "point_data": {name: array}, "cell_data": {name: array},
    "verts" / "lines" / "polys": {"connectivity", "offsets"} (present when non-empty)}.
    Multi-component arrays come back as (n, c).
    """
    data = Path(path).read_bytes()
    raw, start = None, 0
    pos = data.find(b"<AppendedData")
    if pos >= 0:
        # Raw appended bytes are not XML: parse the header alone, then index into the bytes.
        tag_end = data.index(b">", pos)
        start = data.index(b"_", tag_end) + 1
        raw = data
        xml = data[:pos] + b"</VTKFile>"
    else:
        xml = data
    root = ET.fromstring(xml)
    if root.get("type") != "PolyData":
        raise ValueError(f"{path}: not a PolyData file")
    if raw is not None and root.get("header_type", "UInt32") != "UInt64":
        raise ValueError(f"{path}: only header_type UInt64 is supported")
    piece = root.find("PolyData/Piece")
    out = {"point_data": {}, "cell_data": {}}
    for tag, key in (("PointData", "point_data"), ("CellData", "cell_data")):
        sect = piece.find(tag)
        if sect is not None:
            for el in sect.findall("DataArray"):
                out[key][el.get("Name")] = _read_array(el, raw, start)
    out["points"] = _read_array(piece.find("Points/DataArray"), raw, start).reshape(-1, 3)
    for tag in ("Verts", "Lines", "Polys"):
        sect = piece.find(tag)
        if sect is not None:
            arrs = {el.get("Name"): _read_array(el, raw, start)
                    for el in sect.findall("DataArray")}
            out[tag.lower()] = arrs
    return out


class PVDSeries:
    """A ParaView collection (.pvd) of one dataset over time.

    series = PVDSeries("out/particles.pvd"); series.add(t, "out/particles_000010.vtp")

    File names are stored relative to the .pvd's directory so the output folder can be moved;
    a relative `file` argument is taken relative to the current directory, like any path.
    The .pvd is rewritten (atomically) after every add, so an interrupted run leaves a valid
    series of the files written so far. Adding a time that is already in the series (same
    part) replaces that entry, e.g. when a step is written again after a restart. A continued
    run `read()`s the series it continues and adds to it (nothing written before is lost).
    """

    def __init__(self, path):
        self.path = Path(path)
        self.entries: list[tuple[float, int, str]] = []  # (time [s], part, relative file)

    def read(self) -> list:
        """Load the entries of the .pvd at self.path (none when it does not exist or is not a
        collection written here) and return them."""
        self.entries = []
        try:
            root = ET.fromstring(self.path.read_bytes())
        except (OSError, ET.ParseError):
            return self.entries
        for el in root.iter("DataSet"):
            try:
                self.entries.append((float(el.get("timestep")), int(el.get("part", "0")),
                                     str(el.get("file"))))
            except (TypeError, ValueError):
                continue
        self.entries.sort(key=lambda e: (e[0], e[1]))
        return self.entries

    def add(self, time: float, file, part: int = 0):
        rel = os.path.relpath(os.path.abspath(file),
                              os.path.abspath(self.path.parent)).replace(os.sep, "/")
        t = float(time)
        self.entries = [e for e in self.entries if not (e[0] == t and e[1] == part)]
        self.entries.append((t, int(part), rel))
        self.entries.sort(key=lambda e: (e[0], e[1]))
        self.write()

    def write(self):
        lines = ['<?xml version="1.0"?>\n',
                 '<VTKFile type="Collection" version="0.1" byte_order="LittleEndian">\n',
                 "  <Collection>\n"]
        for t, part, rel in self.entries:
            # repr: the shortest string that reads back as the same float
            lines.append(f'    <DataSet timestep="{t!r}" group="" part="{part}" '
                         f"file={quoteattr(rel)}/>\n")
        lines += ["  </Collection>\n", "</VTKFile>\n"]
        _atomic_write(self.path, "".join(lines).encode())
        return self.path
