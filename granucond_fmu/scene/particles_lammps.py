"""Packings from LAMMPS and LIGGGHTS, read as those engines write them: a `dump custom` frame
(atoms, box bounds and periodic flags) and, optionally, the contact list of a `dump local` frame
(`compute pair/local` with `compute property/local patom1 patom2`, or LIGGGHTS's
`compute pair/gran/local id`).

A dump custom frame (LAMMPS src/dump_custom.cpp; LIGGGHTS writes the same, being a fork):

    ITEM: TIMESTEP            (optional before it: ITEM: UNITS <style>, ITEM: TIME <t>)
    2000
    ITEM: NUMBER OF ATOMS
    4
    ITEM: BOX BOUNDS pp pp ff (two letters per axis, p = periodic; f, s, m are not)
    0.0 0.01
    ...                       (three lines lo hi; triclinic adds xy xz yz: refused)
    ITEM: ATOMS id type x y z radius
    1 1 0.0005 0.0005 0.0005 0.0005
    ...

The columns come in any order; the reader takes id, type, a position (x y z; or xu yu zu,
unwrapped; or xs ys zs / xsu ysu zsu, scaled by the box) and radius (or diameter = 2 radius), and
ignores the others (vx, fx, mass, ix, ...); LIGGGHTS's habit of naming a column twice (`id type type
x y z ...`) is accepted when the copies agree. Atoms are sorted by id (LAMMPS writes them in
processor order). Lengths are multiplied by `length_scale` into metres (a `units si` dump: 1; the
header `ITEM: UNITS` is checked against it when present) and radii by `radius_scale` as well.

A dump local frame: ITEM: TIMESTEP, ITEM: NUMBER OF ENTRIES, ITEM: BOX BOUNDS, then ITEM: ENTRIES
<columns> and one row per pair; two named columns hold the atom ids of a pair (and one optionally
its centre distance). `compute pair/local` lists the pairs within the neighbour cutoff, not only
the touching ones: `contact_pairs` keeps those that overlap.
"""

from __future__ import annotations

import gzip
import io
import math
import warnings
import zlib
from dataclasses import dataclass
from fractions import Fraction
from pathlib import Path

import numpy as np

from granucond_fmu.errors import SceneError, file_problem, not_utf8_words
from granucond_fmu.geometry.given_contacts import given_pair_contacts
from granucond_fmu.geometry.periodic import wrap_into_box
from granucond_fmu.scene.model import LENGTH_MAX

DUMP_SUFFIXES = (".dump", ".lammpstrj", ".liggghts", ".lammps", ".lmp")
ENGINE = {"lammps": "LAMMPS", "liggghts": "LIGGGHTS"}
# the units styles of LAMMPS whose lengths are metres
SI_UNITS = ("si",)
# the length unit of the other styles, in metres (LAMMPS doc `units`); lj has none
UNIT_LENGTH = {"cgs": 1e-2, "micro": 1e-6, "nano": 1e-9, "metal": 1e-10, "real": 1e-10,
               "electron": 5.29177210903e-11}
# the position columns, in the order the reader prefers them: (names, scaled)
POSITIONS = ((("x", "y", "z"), False), (("xu", "yu", "zu"), False), (("xs", "ys", "zs"), True),
             (("xsu", "ysu", "zsu"), True))
# id columns of a contact file that need no `contact_columns` (dump_modify colname, or the names
# a user gives by hand)
CONTACT_ID_NAMES = (("patom1", "patom2"), ("id1", "id2"), ("atom1", "atom2"), ("i", "j"))
# 2^53: the integers a float64 holds exactly lie below it
FLOAT_EXACT = float(2 ** 53)
GZIP_MAGIC = b"\x1f\x8b"
# how far looks_like_dump reads for the first non-blank line: lines, and bytes of a line
_LOOK_LINES, _LOOK_BYTES = 100, 4096


def _open_bytes(path: Path):
    """The file as a binary stream, decompressed when it starts with gzip's magic bytes (LAMMPS
    `dump ... x.gz`, whatever its name); SceneError for a path that is no regular file, looked at
    before opening it (a directory, /dev/zero: a reader of it would never end)."""
    problem = file_problem(path)
    if problem:
        raise SceneError(f"the file {problem}", key="particles.file", value=str(path),
                         file=str(path))
    with open(path, "rb") as f:
        magic = f.read(2)
    if magic != GZIP_MAGIC:
        return open(path, "rb")
    # buffered in C: GzipFile.readline, a Python call per line, took a third longer here
    return io.BufferedReader(gzip.GzipFile(path, "rb"), buffer_size=1 << 16)


def looks_like_dump(path: Path) -> bool:
    """True when `path` is a LAMMPS/LIGGGHTS dump: its name ends in one of DUMP_SUFFIXES (before
    .gz), or its first non-blank line starts with "ITEM:"."""
    name = path.name.lower().removesuffix(".gz")
    if any(name.endswith(s) for s in DUMP_SUFFIXES):
        return True
    try:
        with _open_bytes(path) as f:
            # a bounded look: a CSV's first line is its header
            for _ in range(_LOOK_LINES):
                line = f.readline(_LOOK_BYTES)
                if not line:
                    return False
                if line.strip():
                    return line.lstrip().startswith(b"ITEM:")
    except (OSError, EOFError, zlib.error, SceneError):
        # not readable as a dump: the CSV reader, which takes it next, says why
        return False
    return False


@dataclass
class Box:
    """The simulation box of a frame: lo (3,), hi (3,) in the file's length unit, periodic (3,),
    and the header's boundary letters (e.g. "pp pp ff")."""

    lo: np.ndarray
    hi: np.ndarray
    periodic: np.ndarray
    flags: str
    digits: int = 17  # significant digits of its bounds as written (LIGGGHTS: %g, 6)


@dataclass
class Frame:
    """One frame of a dump: timestep, box, column names, rows (as text lines) and the file line of
    each row; units (ITEM: UNITS) when the header had it."""

    timestep: int
    box: Box
    columns: list
    rows: list
    first_line: int  # file line of the first row
    units: str | None
    kind: str  # "ATOMS" or the dump local label (ENTRIES)


class _Lines:
    """Numbered text lines of a binary stream (a dump, decompressed), with one line of look-ahead.
    Each line is decoded by itself, so that a byte UTF-8 refuses, or the end of a truncated gzip
    stream, is reported at its own line (a text stream decodes ahead in blocks)."""

    def __init__(self, f, path):
        self.f, self.path, self.no, self._peek = f, path, 0, None

    def next(self):
        if self._peek is not None:
            line, self._peek = self._peek, None
            self.no += 1
            return line
        try:
            raw = self.f.readline()
        except EOFError:
            self.fail("the gzip stream ends before its end marker (a truncated .gz: was the run "
                      "killed while writing it?)", line=self.no + 1, value=str(self.path))
        except (gzip.BadGzipFile, zlib.error) as e:
            self.fail(f"the gzip data is corrupt ({e})", line=self.no + 1, value=str(self.path))
        if raw == b"":
            return None
        self.no += 1
        try:
            return raw.decode("utf-8").rstrip("\r\n")
        except UnicodeDecodeError as e:
            self.fail(f"not UTF-8 text: {not_utf8_words(raw, e.start)} (a dump is text: a "
                      "corrupt or binary file?)", value=str(self.path))

    def push(self, line):
        self._peek = line
        self.no -= 1

    def fail(self, msg, line=None, key="particles.file", value=None, hint=None):
        raise SceneError(msg, key=key, value=value, file=str(self.path),
                         line=self.no if line is None else line, hint=hint)


def _need(rd: _Lines, what: str) -> str:
    line = rd.next()
    if line is None:
        rd.fail(f"the file ends where {what} should follow (a truncated frame)", line=rd.no)
    return line


def _int_line(rd: _Lines, what: str) -> int:
    line = _need(rd, what)
    try:
        return int(line.split()[0]) if line.split() else int("")
    except ValueError:
        rd.fail(f"{what} must be an integer, got {line.strip()!r}", value=line.strip())


def _read_box(rd: _Lines, header: str) -> Box:
    words = header.split()[3:]  # after "ITEM: BOX BOUNDS"
    if any(w in ("xy", "xz", "yz") for w in words) or "abc" in words:
        rd.fail(f"a triclinic box ({header.strip()!r}) is not supported: GranuCond's periodic box "
                "is orthogonal", value=header.strip(),
                hint="write the packing from an orthogonal box (no tilt factors xy xz yz)")
    if not words:
        # LAMMPS before 2009 wrote no boundary letters: nothing is known to be periodic
        flags = ["ff", "ff", "ff"]
    elif len(words) == 3 and all(len(w) == 2 and set(w) <= set("pfsm") for w in words):
        flags = words
    else:
        rd.fail(f"bad box header {header.strip()!r}: expected ITEM: BOX BOUNDS and three pairs of "
                "boundary letters (p periodic, f fixed, s shrink-wrapped, m: e.g. pp pp ff)",
                value=header.strip())
    for w in flags:
        if (w[0] == "p") != (w[1] == "p"):
            rd.fail(f"bad box header {header.strip()!r}: an axis is periodic on both sides or on "
                    f"neither, got {w!r}", value=header.strip())
    lo, hi = np.zeros(3), np.zeros(3)
    digits = 0
    for a in range(3):
        line = _need(rd, f"the {'xyz'[a]} bounds of the box")
        parts = line.split()
        digits = max([digits] + [_significant(p) for p in parts])
        try:
            if len(parts) != 2:
                raise ValueError
            lo[a], hi[a] = float(parts[0]), float(parts[1])
        except ValueError:
            rd.fail(f"bad box line {line.strip()!r}: the {'xyz'[a]} bounds need two numbers "
                    f"'lo hi'", value=line.strip())
        if not (math.isfinite(lo[a]) and math.isfinite(hi[a]) and hi[a] > lo[a]):
            rd.fail(f"bad box line {line.strip()!r}: the {'xyz'[a]} bounds need finite lo < hi",
                    value=line.strip())
    return Box(lo, hi, np.array([w == "pp" for w in flags]), " ".join(flags), digits)


def _significant(text: str) -> int:
    """Significant digits of a number as written ("0.00123" -> 3, "1.5e-3" -> 2)."""
    m = text.lower().split("e")[0].lstrip("+-").replace(".", "").lstrip("0").rstrip("0")
    return len(m) if m else 1


def iter_frames(path: Path, kind: str = "ATOMS", want=None):
    """The frames of a dump file, in file order (kind "ATOMS": dump custom; "ENTRIES": dump local,
    whose label dump_modify may have renamed). Rows are kept only for frames with `want(timestep)`
    true (others are skipped line by line); every header is checked."""
    count_item = "NUMBER OF ATOMS" if kind == "ATOMS" else "NUMBER OF "
    with _open_bytes(path) as f:
        rd = _Lines(f, path)
        units = None
        while True:
            line = rd.next()
            if line is None:
                return
            s = line.strip()
            if not s:
                continue
            if s.startswith("ITEM: UNITS"):
                units = _need(rd, "the units style").strip()
                if not units or units.startswith("ITEM:"):
                    rd.fail(f"ITEM: UNITS needs the units style on the next line, got "
                            f"{units[:60]!r}", value=units[:60], hint="e.g. ITEM: UNITS, then si")
                continue
            if s.startswith("ITEM: TIME") and not s.startswith("ITEM: TIMESTEP"):
                _need(rd, "the time")
                continue
            if s != "ITEM: TIMESTEP":
                rd.fail(f"expected 'ITEM: TIMESTEP' at the start of a frame, got {s[:60]!r}",
                        value=s[:60], hint="a LAMMPS dump: ITEM: TIMESTEP, ITEM: NUMBER OF "
                        + ("ATOMS" if kind == "ATOMS" else "ENTRIES")
                        + ", ITEM: BOX BOUNDS, ITEM: " + kind)
            step = _int_line(rd, "the timestep")
            h = _need(rd, f"ITEM: {count_item.strip()}").strip()
            if h == "ITEM: LABEL":  # LIGGGHTS's dump_modify label: a name line after the step
                _need(rd, "the label")
                h = _need(rd, f"ITEM: {count_item.strip()}").strip()
            if not h.startswith("ITEM: " + count_item):
                rd.fail(f"expected 'ITEM: {count_item.strip()}' after the timestep, got {h!r}",
                        value=h)
            n = _int_line(rd, "the number of " + ("atoms" if kind == "ATOMS" else "entries"))
            if n < 0:
                rd.fail(f"a negative count {n}", value=n)
            h = _need(rd, "ITEM: BOX BOUNDS").strip()
            if not h.startswith("ITEM: BOX BOUNDS"):
                rd.fail(f"expected 'ITEM: BOX BOUNDS' after the count, got {h!r}", value=h)
            box = _read_box(rd, h)
            h = _need(rd, f"ITEM: {kind} <columns>").strip()
            if kind == "ATOMS":
                if not h.startswith("ITEM: ATOMS"):
                    rd.fail(f"expected 'ITEM: ATOMS <columns>' after the box, got {h!r}", value=h)
                label = "ATOMS"
            else:
                if not h.startswith("ITEM: "):
                    rd.fail(f"expected 'ITEM: ENTRIES <columns>' after the box, got {h!r}",
                            value=h)
                label = h.split()[1] if len(h.split()) > 1 else ""
            columns = h.split()[2:]
            if not columns:
                rd.fail(f"the header {h!r} names no columns", value=h,
                        hint="LAMMPS writes the column names after ITEM: " + kind)
            keep = want is None or want(step)
            first = rd.no + 1
            rows = []
            for k in range(n):
                row = rd.next()
                if row is None or row.lstrip().startswith("ITEM:"):
                    rd.fail(f"truncated frame: timestep {step} declares {n} "
                            f"{'atoms' if kind == 'ATOMS' else 'entries'}, the "
                            f"{'file ends' if row is None else 'next ITEM starts'} after {k}",
                            value=n)
                if keep:
                    rows.append(row)
            yield Frame(step, box, columns, rows if keep else None, first, units, label)
            units = None


def pick_frame(path: Path, kind: str, timestep: int | None):
    """The frame of `path` at `timestep` (None: the last), the list of timesteps in the file."""
    steps = []
    chosen = None

    def want(step):
        return timestep is None or step == timestep

    for fr in iter_frames(path, kind, want):
        steps.append(fr.timestep)
        if fr.rows is not None:
            chosen = fr
            if timestep is not None:
                break
    if not steps:
        raise SceneError("the dump has no frame (no 'ITEM: TIMESTEP')", key="particles.file",
                         value=str(path), file=str(path))
    if chosen is None:
        shown = ", ".join(map(str, steps[:8])) + (", ..." if len(steps) > 8 else "")
        raise SceneError(f"timestep {timestep} is not in the dump (timesteps: {shown})",
                         key="timestep", value=timestep, file=str(path))
    return chosen, steps


def _table(fr: Frame, path: Path, what: str) -> np.ndarray:
    """The rows of a frame as a float array (n, ncol); a row with the wrong width, a field that is
    not a number, or a NaN/inf gets an error naming its line."""
    ncol = len(fr.columns)
    n = len(fr.rows)
    with warnings.catch_warnings():
        # numpy parses the text in C; a field it cannot read ends the array early (and warns):
        # the count then differs and the loop below names the line
        warnings.simplefilter("ignore")
        try:
            a = np.fromstring(" ".join(fr.rows), dtype=float, sep=" ")
        except ValueError:
            a = np.empty(0)
    if a.size == n * ncol and np.isfinite(a).all() and all(
            len(r.split()) == ncol for r in fr.rows):
        return a.reshape(n, ncol)
    for k, row in enumerate(fr.rows):
        parts = row.split()
        line = fr.first_line + k
        if len(parts) != ncol:
            raise SceneError(f"the {what} row has {len(parts)} fields, the header {ncol} "
                             f"({' '.join(fr.columns)})", key="particles.file", value=row.strip(),
                             file=str(path), line=line)
        for c, p in zip(fr.columns, parts):
            try:
                v = float(p)
            except ValueError:
                raise SceneError(f"column {c!r}: {p!r} is not a number", key=c, value=p,
                                 file=str(path), line=line) from None
            if not math.isfinite(v):
                raise SceneError(f"column {c!r}: {p!r} is not a finite number", key=c, value=p,
                                 file=str(path), line=line)
    raise AssertionError("unreachable: a bad row was not found")


def _column(fr: Frame, a: np.ndarray, name: str, path: Path):
    """Column `name` of the table (the first of repeated names, which must agree), or None."""
    idx = [k for k, c in enumerate(fr.columns) if c == name]
    if not idx:
        return None
    for k in idx[1:]:
        bad = np.flatnonzero(a[:, k] != a[:, idx[0]])
        if len(bad):
            raise SceneError(f"column {name!r} appears twice in the header with different values "
                             f"({a[bad[0], idx[0]]!r} and {a[bad[0], k]!r})", key=name,
                             value=name, file=str(path), line=fr.first_line + int(bad[0]))
    return a[:, idx[0]]


def _integers(v: np.ndarray, name: str, fr: Frame, path: Path, order=None) -> np.ndarray:
    """Column `name` (values v, parsed as floats; row k of v is file row order[k], or k) as int64:
    each value an integer >= 1 and below 2^63 (LAMMPS numbers atoms and atom types from 1; its
    tagint is at most 64 bits), else SceneError at its line. A value of 2^53 or more, beyond the
    integers a float holds exactly, is read again exactly from its text."""
    def fail(k, text, why):
        row = k if order is None else int(order[k])
        raise SceneError(f"column {name!r}: {text} {why}", key=name, value=text, file=str(path),
                         line=fr.first_line + row)

    def text_of(k):
        row = k if order is None else int(order[k])
        return fr.rows[row].split()[fr.columns.index(name)]

    bad = np.flatnonzero(v != np.round(v))
    if len(bad):
        fail(int(bad[0]), text_of(int(bad[0])), "is not an integer")
    bad = np.flatnonzero(v < 1)
    if len(bad):
        fail(int(bad[0]), text_of(int(bad[0])), f"is not >= 1 ({name} numbers start at 1 in "
             "LAMMPS and LIGGGHTS)")
    out = np.zeros(len(v), np.int64)
    exact = v < FLOAT_EXACT
    out[exact] = v[exact]
    for k in np.flatnonzero(~exact).tolist():
        t = text_of(k)
        q = Fraction(t)  # exact: the text, not its float
        if q.denominator != 1:
            fail(k, t, "is not an integer")
        if q >= 2 ** 63:
            fail(k, t, "is beyond the 64-bit integers (< 2^63) of a LAMMPS id")
        out[k] = int(q)
    return out


def _digits(fr: Frame, names) -> int:
    """The most significant digits of the position fields in the frame's first 100 rows (LAMMPS
    writes %g, 6 digits, unless dump_modify format says otherwise)."""
    idx = [fr.columns.index(c) for c in names]
    best = 0
    for row in fr.rows[:100]:
        parts = row.split()
        best = max([best] + [_significant(parts[k]) for k in idx])
    return best


@dataclass
class DumpParticles:
    """What a dump frame gives: sorted atom ids (N,), types (N,) or None, centres x (N, 3) [m],
    radius (N,) [m], the file line of each atom (N,), the box in metres, the picked timestep and a
    one-line note of what was read (frame, box, scales)."""

    ids: np.ndarray
    types: np.ndarray | None
    x: np.ndarray
    radius: np.ndarray
    line: np.ndarray
    box: Box
    timestep: int
    note: str


def length_factor(units: str | None, length_scale: float | None, path: Path, engine: str):
    """The factor [m per file unit] for the lengths of a dump, and the words saying why: the
    scene's `length_scale` when given (checked against ITEM: UNITS when the dump has it), else 1
    for `units si` or a dump without ITEM: UNITS (SI assumed, said in the note)."""
    if length_scale is not None:
        if units is not None and units in UNIT_LENGTH and not math.isclose(
                length_scale, UNIT_LENGTH[units], rel_tol=1e-9):
            raise SceneError(f"the dump says 'ITEM: UNITS {units}' (length unit "
                             f"{UNIT_LENGTH[units]:g} m) but [particles] length_scale = "
                             f"{length_scale:g}", key="length_scale", value=length_scale,
                             file=str(path), hint=f"length_scale = {UNIT_LENGTH[units]:g} for "
                             f"units {units}")
        if units in SI_UNITS and length_scale != 1.0:
            raise SceneError(f"the dump says 'ITEM: UNITS si' (metres) but [particles] "
                             f"length_scale = {length_scale:g}", key="length_scale",
                             value=length_scale, file=str(path),
                             hint="drop length_scale for an SI dump")
        return length_scale, f"lengths x {length_scale:g} (length_scale)"
    if units is None:
        return 1.0, (f"lengths taken as metres ({engine} units si; no ITEM: UNITS in the dump, "
                     "set length_scale for another unit)")
    if units in SI_UNITS:
        return 1.0, "lengths in metres (ITEM: UNITS si)"
    if units in UNIT_LENGTH:
        raise SceneError(f"the dump is in LAMMPS 'units {units}' (lengths in "
                         f"{UNIT_LENGTH[units]:g} m): set [particles] length_scale = "
                         f"{UNIT_LENGTH[units]:g} to read it in metres", key="length_scale",
                         value=None, file=str(path))
    raise SceneError(f"the dump is in LAMMPS 'units {units}', whose lengths have no unit in "
                     "metres: set [particles] length_scale = <metres per length unit>",
                     key="length_scale", value=None, file=str(path))


def read_dump(path: Path, *, timestep: int | None = None, length_scale: float | None = None,
              radius_scale: float = 1.0, engine: str = "lammps") -> DumpParticles:
    """Read one frame of a LAMMPS/LIGGGHTS `dump custom` file (see the module docstring): the frame
    at `timestep` (None: the last), lengths times length_scale [m per file unit] (None: SI, or as
    ITEM: UNITS says), radii times radius_scale too; atoms sorted by id."""
    name = ENGINE.get(engine, "LAMMPS")
    fr, steps = pick_frame(path, "ATOMS", timestep)
    if not fr.rows:
        raise SceneError(f"the frame at timestep {fr.timestep} has no atoms",
                         key="particles.file", value=str(path), file=str(path),
                         line=fr.first_line - 1)
    head = fr.first_line - 1
    cols = set(fr.columns)

    def missing(what, hint):
        raise SceneError(f"the ATOMS header misses {what} (columns: {' '.join(fr.columns)})",
                         key="particles.file", value=" ".join(fr.columns), file=str(path),
                         line=head, hint=hint)

    pos = next(((names, scaled) for names, scaled in POSITIONS if set(names) <= cols), None)
    if pos is None:
        missing("a position: x y z (or xu yu zu, xs ys zs, xsu ysu zsu)",
                "dump custom ... id type x y z radius")
    if "radius" not in cols and "diameter" not in cols:
        missing("the column radius (or diameter)",
                "dump custom ... id type x y z radius; LIGGGHTS and LAMMPS both know radius")
    a = _table(fr, path, "atom")
    n = len(a)
    ids_raw = _column(fr, a, "id", path)
    if ids_raw is not None:
        ids = _integers(ids_raw, "id", fr, path)
    else:
        ids = np.arange(1, n + 1, dtype=np.int64)
    order = np.argsort(ids, kind="stable")
    ids = ids[order]
    dup = np.flatnonzero(ids[1:] == ids[:-1])
    if len(dup):
        k = int(order[dup[0] + 1])
        raise SceneError(f"column 'id': atom id {ids[dup[0]]} is given twice in the frame at "
                         f"timestep {fr.timestep}", key="id", value=int(ids[dup[0]]),
                         file=str(path), line=fr.first_line + k)
    typ = _column(fr, a, "type", path)  # in file order: a mismatch of two type columns
    types = _integers(typ, "type", fr, path)[order] if typ is not None else None
    a = a[order]
    line = fr.first_line + order.astype(np.int64)
    box = fr.box
    xyz = np.stack([_column(fr, a, c, path) for c in pos[0]], axis=1)
    if pos[1]:
        xyz = box.lo + xyz * (box.hi - box.lo)
    f, unit_note = length_factor(fr.units, length_scale, path, name)
    # refused as the file has it: moved by whole periods, 1e300 comes out as rounding noise
    # (1.5e284 for 1e300 in a 2.3 mm period) and NaN as "wrapped"
    big = np.flatnonzero(~(np.abs(xyz * f) <= LENGTH_MAX).all(axis=1))
    if len(big):
        k = int(big[0])
        raise SceneError(f"atom {int(ids[k])}: position {xyz[k].tolist()} is not finite or beyond "
                         f"the limit |x| <= {LENGTH_MAX:g} m of a coordinate", key="x",
                         value=xyz[k].tolist(), file=str(path), line=int(line[k]))
    # unwrapped xu, or x a little outside between two re-neighbourings
    xyz, wrapped = wrap_into_box(xyz, box.lo, box.hi, box.periodic)
    if "radius" in cols:
        r = _column(fr, a, "radius", path).copy()
        rname = "radius"
    else:
        r = 0.5 * _column(fr, a, "diameter", path)
        rname = "diameter / 2"
    bad = np.flatnonzero(~(r > 0))
    if len(bad):
        raise SceneError(f"column {rname.split()[0]!r}: {float(r[bad[0]])!r} is not > 0",
                         key="radius",
                         value=float(r[bad[0]]), file=str(path), line=int(line[bad[0]]))
    xyz = xyz * f
    r = r * (f * radius_scale)
    mbox = Box(box.lo * f, box.hi * f, box.periodic, box.flags)
    which = ("the last" if timestep is None else "the asked") + (f" of {len(steps)} frames"
                                                                  if len(steps) > 1 else " frame")
    rs = f", radii x {radius_scale:g} (radius_scale)" if radius_scale != 1.0 else ""
    if wrapped:
        rs += f", {wrapped} atoms wrapped into the periodic box"
    digits = _digits(fr, pos[0])
    if digits < 10:
        rs += (f"; positions written with {digits} significant digits: an overlap is known to "
               f"about 1e-{digits} of a coordinate (write dump_modify format float %.17g)")
    if box.periodic.any() and box.digits < 10:
        rs += (f"; box bounds written with {box.digits} significant digits ({name} writes %g): "
               f"the period, and with it the overlap of a contact across a periodic face, is "
               f"known to about 1e-{box.digits} of the box side")
    note = (f"{path.name}: {name} dump, timestep {fr.timestep} ({which}), {n} atoms, "
            f"{'/'.join(pos[0])} and {rname}, box {box.flags}, {unit_note}{rs}")
    return DumpParticles(ids, types, np.ascontiguousarray(xyz), np.ascontiguousarray(r), line,
                         mbox, fr.timestep, note)


@dataclass
class DumpContacts:
    """The pairs of a dump local frame: atom ids i (k,), j (k,), the centre distance (k,) [m] when
    the file has it (else None) and the file line of each row (k,)."""

    id_i: np.ndarray
    id_j: np.ndarray
    distance: np.ndarray | None
    line: np.ndarray
    timestep: int


def read_contacts(path: Path, *, timestep: int, columns=None,
                  length_scale: float = 1.0) -> DumpContacts:
    """The pairs of the `dump local` frame at `timestep` of `path`: the atom ids from the columns
    `columns` = [id_i, id_j] or [id_i, id_j, distance] (names as in its ITEM: ENTRIES header),
    by default columns named patom1 patom2 (or id1 id2, atom1 atom2; with dist); distances times
    length_scale [m]."""
    fr, _ = pick_frame(path, "ENTRIES", timestep)
    head = fr.first_line - 1
    if columns is None:
        cand = next((c for c in CONTACT_ID_NAMES if set(c) <= set(fr.columns)), None)
        if cand is None:
            raise SceneError(f"which columns of the contact file hold the two atom ids? Its header "
                             f"names {' '.join(fr.columns)}", key="contact_columns",
                             value=" ".join(fr.columns), file=str(path), line=head,
                             hint="set [particles] contact_columns = [\"c_2[1]\", \"c_2[2]\"] "
                                  "(id i, id j[, distance]) with the names of the header")
        columns = list(cand) + (["dist"] if "dist" in fr.columns else [])
    if len(columns) not in (2, 3):
        raise SceneError(f"contact_columns must name 2 or 3 columns (id i, id j[, distance]), got "
                         f"{columns}", key="contact_columns", value=columns, file=str(path))
    for c in columns:
        if c not in fr.columns:
            raise SceneError(f"the contact file has no column {c!r} (header: "
                             f"{' '.join(fr.columns)})", key="contact_columns", value=c,
                             file=str(path), line=head)
    if not fr.rows:
        e = np.empty(0, np.int64)
        return DumpContacts(e, e.copy(), None if len(columns) == 2 else np.empty(0), e.copy(),
                            fr.timestep)
    a = _table(fr, path, "contact")
    i = _integers(_column(fr, a, columns[0], path), columns[0], fr, path)
    j = _integers(_column(fr, a, columns[1], path), columns[1], fr, path)
    dist = _column(fr, a, columns[2], path) * length_scale if len(columns) == 3 else None
    line = fr.first_line + np.arange(len(a), dtype=np.int64)
    return DumpContacts(i, j, dist, line, fr.timestep)


def contact_pairs(ids: np.ndarray, x: np.ndarray, radius: np.ndarray, c: DumpContacts, path: Path,
                  box=None):
    """Sphere index pairs (i < j, unique, sorted) of the contact list `c` (atom ids `ids`, sorted)
    that overlap: d < r_i + r_j, with d to the nearest periodic image of j in `box` (lo, hi,
    periodic; None: no box). A pair listed twice (LAMMPS with newton off, or by two processors) is
    kept once; a pair of an atom with itself or with an id the dump lacks is an error. Returns
    (i, j, listed, dropped): index arrays, and the counts of unique pairs listed and of those
    dropped as not touching. A dumped distance must agree with the positions (to 1e-4 of
    r_i + r_j, six digits of the default dump format): another frame's contacts are refused."""
    n = len(ids)
    pi = np.searchsorted(ids, c.id_i)
    pj = np.searchsorted(ids, c.id_j)
    for p, q, name in ((pi, c.id_i, "i"), (pj, c.id_j, "j")):
        bad = np.flatnonzero((p >= n) | (ids[np.minimum(p, n - 1)] != q))
        if len(bad):
            k = int(bad[0])
            raise SceneError(f"contact {k + 1}: atom id {int(q[k])} ({name}) is not in the "
                             "particle dump", key="contacts", value=int(q[k]), file=str(path),
                             line=int(c.line[k]),
                             hint="the contact file must be of the same run and timestep")
    bad = np.flatnonzero(pi == pj)
    if len(bad):
        k = int(bad[0])
        raise SceneError(f"contact {k + 1}: atom {int(c.id_i[k])} paired with itself",
                         key="contacts", value=int(c.id_i[k]), file=str(path),
                         line=int(c.line[k]))
    lo_, hi_ = np.minimum(pi, pj), np.maximum(pi, pj)
    key = lo_.astype(np.int64) * n + hi_
    key, first = np.unique(key, return_index=True)
    i, j = key // n, key % n
    pc = given_pair_contacts(x, radius, i, j, box, touching=False)
    d = pc.d
    rsum = radius[i] + radius[j]
    if c.distance is not None:
        dd = c.distance[first]
        off = np.flatnonzero(np.abs(dd - d) > 1e-4 * rsum)
        if len(off):
            k = int(off[0])
            raise SceneError(f"contact of atoms {int(ids[i[k]])} and {int(ids[j[k]])}: the file's "
                             f"distance {dd[k]:.6g} m differs from the positions' {d[k]:.6g} m",
                             key="contacts", value=float(dd[k]), file=str(path),
                             line=int(c.line[first[k]]),
                             hint="the contact file must be of the same timestep as the dump")
    touch = d < rsum
    return i[touch], j[touch], len(key), int((~touch).sum())
