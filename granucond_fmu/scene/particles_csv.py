"""Particles from a CSV file: header x,y,z,radius[,material][,body][,id], one sphere per row [m]."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from granucond_fmu.errors import SceneError, closest, file_problem, not_utf8
from granucond_fmu.scene.model import Particles


_PARTICLE_COLUMNS = ("x", "y", "z", "radius", "material", "body", "id")


def _csv_number(text: str, column: str, path: Path, line: int, integer: bool = False):
    t = text.strip()
    try:
        v = int(t) if integer else float(t)
    except ValueError:
        want = "an integer" if integer else "a number"
        raise SceneError(f"column {column!r}: {t!r} is not {want}", key=column, value=t,
                         file=str(path), line=line,
                         hint="every row needs " + ("an integer " + column if integer else
                                                    "numbers in x, y, z, radius [m]")) from None
    if integer and not -2 ** 63 <= v < 2 ** 63:
        raise SceneError(f"column {column!r}: {t} does not fit a 64-bit integer "
                         f"(|{column}| < 2^63)", key=column, value=t, file=str(path), line=line)
    return v


def read_particles_csv(path: Path, default_material: str | None) -> Particles:
    """Read spheres from a CSV with header x,y,z,radius and optional material, body, id columns.
    Lengths in metres. Blank lines are skipped; every error names the file, line, column and value."""
    text = _csv_text(path)
    # lines end at \n, \r\n or \r only, as an editor counts them (splitlines would also end
    # one at a form feed or U+2028 and shift every line number after it)
    rows = csv.reader(text.replace("\r\n", "\n").replace("\r", "\n").split("\n"))
    try:
        return _read_rows(rows, path, default_material)
    except csv.Error as e:  # a field beyond csv's size limit, a quote left open
        raise SceneError(f"not a readable CSV row: {e}", key="particles.file", value=str(path),
                         file=str(path), line=rows.line_num) from None


def _csv_text(path: Path) -> str:
    """The text of a particle CSV file (UTF-8, an optional byte-order mark dropped); SceneError
    for a path that is no regular file (checked before opening: /dev/zero never ends), a gzip
    file, or a byte that is not UTF-8 (its line and column)."""
    problem = file_problem(path)
    if problem:
        raise SceneError(f"particle file {problem}: {path}", key="particles.file",
                         value=str(path), hint="the path is relative to the scene file"
                         if problem.startswith("not found") else None)
    data = path.read_bytes()
    if data[:2] == b"\x1f\x8b":
        raise SceneError("the particle file is gzip-compressed; the CSV reader reads plain text",
                         key="particles.file", value=str(path), file=str(path),
                         hint="gunzip it, or give format = \"lammps\" for a LAMMPS dump.gz")
    data = data.removeprefix(b"\xef\xbb\xbf")  # a spreadsheet's byte-order mark
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as e:
        line, words = not_utf8(data, e)
        raise SceneError(f"the particle file is not UTF-8 text: {words}", key="particles.file",
                         value=str(path), file=str(path), line=line) from None


def _read_rows(rows, path: Path, default_material: str | None) -> Particles:
    """The Particles of the rows of a csv.reader over the file at `path` (see
    read_particles_csv)."""
    header, header_no = None, None
    for header in rows:
        header_no = rows.line_num
        if any(c.strip() for c in header):
            break
    else:
        header = None
    if header is None:
        raise SceneError("the particle file is empty: it needs the header x,y,z,radius and one "
                         "row per sphere", key="particles.file", value=str(path), file=str(path))
    cols = [c.strip() for c in header]
    for c in cols:
        if c not in _PARTICLE_COLUMNS:
            raise SceneError(f"unknown column {c!r} in the header", key=c or "particles.file",
                             value=c, file=str(path), line=header_no,
                             hint=closest(c, _PARTICLE_COLUMNS)
                             or "columns: x,y,z,radius[,material][,body][,id]")
        if cols.count(c) > 1:
            raise SceneError(f"column {c!r} appears twice in the header", key=c, value=c,
                             file=str(path), line=header_no)
    for c in ("x", "y", "z", "radius"):
        if c not in cols:
            raise SceneError(f"the header misses the column {c!r} (header: {','.join(cols)!r})",
                             key=c, value=",".join(cols), file=str(path), line=header_no,
                             hint="the header must name x,y,z,radius[,material][,body][,id]")
    num = [cols.index(c) for c in ("x", "y", "z", "radius")]
    imat = cols.index("material") if "material" in cols else None
    ibody = cols.index("body") if "body" in cols else None
    iid = cols.index("id") if "id" in cols else None
    data, mats, body, lines = [], [], [], []
    seen_id: dict[int, int] = {}  # id -> line: an id names one sphere
    for row in rows:
        if not any(f.strip() for f in row):
            continue
        n = rows.line_num
        if len(row) != len(cols):
            raise SceneError(f"the row has {len(row)} fields, the header {len(cols)} "
                             f"({','.join(cols)})", key="particles.file", value=",".join(row),
                             file=str(path), line=n)
        data.append([_csv_number(row[k], cols[k], path, n) for k in num])
        if imat is not None:
            m = row[imat].strip()
            if not m:
                raise SceneError("column 'material': empty material name", key="material",
                                 value=m, file=str(path), line=n)
            mats.append(m)
        if ibody is not None:
            body.append(_csv_number(row[ibody], "body", path, n, integer=True))
        if iid is not None:
            pid = _csv_number(row[iid], "id", path, n, integer=True)
            if pid in seen_id:
                raise SceneError(f"column 'id': id {pid} is given twice (lines {seen_id[pid]} and "
                                 f"{n}); each sphere needs its own id", key="id", value=pid,
                                 file=str(path), line=n)
            seen_id[pid] = n
        lines.append(n)
    if not data:
        raise SceneError("the particle file has no rows (only the header)", key="particles.file",
                         value=str(path), file=str(path))
    data = np.asarray(data, dtype=float)
    if imat is None:
        if default_material is None:
            raise SceneError("the particle file has no material column and [particles] sets no "
                             "material", key="particles.material", value=None, file=str(path),
                             hint="add material = \"<name>\" to [particles]")
        mats = np.full(len(data), default_material, dtype=object)
    else:
        mats = np.asarray(mats, dtype=object)
    return Particles(x=np.ascontiguousarray(data[:, :3]), radius=np.ascontiguousarray(data[:, 3]),
                     material=mats, body=np.asarray(body, np.int64) if ibody is not None else None,
                     file=str(path), line=np.asarray(lines, np.int64))
