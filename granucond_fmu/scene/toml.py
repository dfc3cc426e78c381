"""Reading a scene file (TOML): tables checked against the schema, paths relative to the file, meshes
read or generated, particles read or inserted; the result validated."""

from __future__ import annotations

import logging
import re
import tomllib
from pathlib import Path

import numpy as np

from granucond_fmu.errors import LOG, SceneError, closest, file_problem, not_utf8
from granucond_fmu.geometry import insertion as ins
from granucond_fmu.geometry import primitives as mp
from granucond_fmu.geometry.periodic import wrap_into_box
from granucond_fmu.geometry.stl import read_stl
from granucond_fmu.scene import particles_lammps as pl
from granucond_fmu.scene import schema
from granucond_fmu.scene.model import (ConductivitySettings, Material, MaterialInteraction, Mesh,
                                       Particles, Probe, Scene)
from granucond_fmu.scene.particles_csv import read_particles_csv
from granucond_fmu.scene.particles_lammps import looks_like_dump

_RELATIVE = "the path is relative to the scene file"


def _read_mesh_triangles(path: Path, scale: float, src, index) -> np.ndarray:
    problem = file_problem(path)
    if problem:
        raise SceneError(f"[[mesh]] #{index + 1} file: mesh file {problem}: {path}", key="file",
                         value=str(path), file=src.file, line=src.line_of("mesh", index, "file"),
                         hint=_RELATIVE if problem.startswith("not found") else None)
    return read_stl(path, scale=scale)


class _HeldNotes(logging.Filter):
    """Holds the records of the "granucond" logger back (in .records) instead of printing them."""

    def __init__(self):
        super().__init__()
        self.records = []

    def filter(self, record):
        self.records.append(record)
        return False


def parse_scene(text: str, *, file: str | None = None, base: Path | None = None) -> Scene:
    """Build and validate a Scene from TOML text; relative paths are taken from `base`. The steps
    run in the order of the file's dependencies: the TOML and its table shapes, materials,
    meshes, particles (read or inserted), the remaining tables, the Scene's validation. The notes
    the reading logs (a dump's frame and units, spheres wrapped into the box) are printed once
    the scene is valid: a refused scene answers with its one error line."""
    held = _HeldNotes()
    LOG.addFilter(held)
    try:
        scene = _parse_scene(text, file, base)
    finally:
        LOG.removeFilter(held)
    for record in held.records:
        LOG.handle(record)
    return scene


def _parse_scene(text: str, file: str | None, base: Path | None) -> Scene:
    src = schema.SourceText(text, file)
    base = base or Path(".")
    doc = _SceneTables(_load_toml(text, src), src)
    materials = [Material(**t) for t in doc.array("material")]
    interactions = []
    for t in doc.array("material_interaction"):
        t["materials"] = tuple(t["materials"])
        interactions.append(MaterialInteraction(**t))
    meshes = [_mesh(k, t, src, base) for k, t in enumerate(doc.array("mesh"))]
    sim = doc.table("simulation") if "simulation" in doc else None
    insertions = doc.array("insertion")
    pt = doc.table("particles") if "particles" in doc else None
    particles, dump_box = _particles(doc, pt, insertions, sim, src, base)
    cond = ConductivitySettings(**doc.table("enable_electrical_conductivity"))
    probes = [Probe(**t) for t in doc.array("calculate")]
    heat = doc.table("enable_heat_transfer") if "enable_heat_transfer" in doc else None
    mods = sorted(doc.array("modify"), key=lambda m: m["time"])
    scene = Scene(materials, interactions, meshes, particles, cond, probes, file=file,
                  source_text=src, simulation=sim, heat_transfer=heat, modifications=mods,
                  frozen=bool(pt["frozen"]) if pt is not None else False,
                  box=(dump_box if dump_box is not None else
                       {k: pt[k] for k in ("periodic", "box_lo", "box_hi")}
                       if pt is not None else None))
    _check_dump_in_motion(scene, pt, sim, dump_box, src)
    scene = scene.validate()
    if dump_box is None:
        _wrap_into_static_box(scene)
    return scene


def _load_toml(text: str, src: schema.SourceText) -> dict:
    """The TOML document of a scene file; SceneError at the line TOML refuses, and for an unknown
    table or one written with the wrong brackets ([x] for an array, [[x]] for a table)."""
    file = src.file
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        m = re.search(r"at line (\d+)", str(e))
        line = int(m.group(1)) if m else getattr(e, "lineno", None)
        bad = src.lines[line - 1].strip() if line and 0 < line <= len(src.lines) else None
        raise SceneError(f"not valid TOML: {e}" + (f": {bad!r}" if bad else ""), key=None,
                         value=bad, file=file, line=line,
                         hint="keys are written key = value, strings in quotes, tables as "
                              "[table] or [[table]]") from None
    except RecursionError:
        line = _deepest_line(text)
        raise SceneError("not valid TOML for a scene: arrays or inline tables nested too deep "
                         "for the reader (a scene's values nest a few levels)", key=None,
                         value=None, file=file, line=line) from None
    except ValueError as e:  # an integer of more digits than Python converts (4300)
        m = re.search(r"\d{4301,}", text)
        if m is None:
            raise SceneError(f"not valid TOML for a scene: {e}", key=None, value=None,
                             file=file) from None
        raise SceneError("not valid TOML for a scene: an integer of thousands of digits, more "
                         "than the reader converts (a scene's numbers fit a float64)", key=None,
                         value=None, file=file, line=text.count("\n", 0, m.start()) + 1) from None
    for name, value in doc.items():
        if name not in schema.TABLES:
            raise SceneError(f"unknown table [{name}]", key=name, value=None, file=file,
                             line=src.line_of(name, None, None),
                             hint=closest(name, schema.TABLES)
                             or "tables: " + ", ".join(schema.TABLES))
        shape = schema.TABLES[name][0]
        if shape == "array" and not isinstance(value, list):
            raise SceneError(f"[{name}] must be an array of tables: write [[{name}]]", key=name,
                             value=None, file=file, line=src.line_of(name, None, None))
        if shape == "table" and not isinstance(value, dict):
            raise SceneError(f"[[{name}]] must be a single table: write [{name}]", key=name,
                             value=None, file=file, line=src.line_of(name, 0, None))
    return doc


def _deepest_line(text: str) -> int | None:
    """The first line (1-based) at which arrays and inline tables nest deepest, counting the
    brackets outside strings and comments (closely enough for naming a line)."""
    depth, best, best_line, line, quote = 0, 0, None, 1, None
    k = 0
    while k < len(text):
        ch = text[k]
        if ch == "\n":
            line += 1
        elif quote is not None:
            if ch == "\\" and quote == '"':
                k += 1
            elif ch == quote:
                quote = None
        elif ch in "\"'":
            quote = ch
        elif ch == "#":
            k = text.find("\n", k) - 1 if "\n" in text[k:] else len(text)
        elif ch in "[{":
            depth += 1
            if depth > best:
                best, best_line = depth, line
        elif ch in "]}":
            depth -= 1
        k += 1
    return best_line


class _SceneTables:
    """The tables of a scene's TOML document, each checked against its schema when taken."""

    def __init__(self, doc: dict, src: schema.SourceText):
        self.doc, self.src = doc, src

    def __contains__(self, name: str) -> bool:
        return name in self.doc

    def array(self, name: str) -> list[dict]:
        """The checked tables of [[name]] (none: an empty list)."""
        return [schema.check_table(t, schema.TABLES[name][1], table=name, index=k, src=self.src)
                for k, t in enumerate(self.doc.get(name, []))]

    def table(self, name: str) -> dict:
        """The checked [name]; SceneError when the scene has none."""
        if name not in self.doc:
            raise SceneError(f"the scene has no [{name}] table", key=name, value=None,
                             file=self.src.file)
        return schema.check_table(self.doc[name], schema.TABLES[name][1], table=name,
                                  index=None, src=self.src)


def _mesh(k: int, t: dict, src: schema.SourceText, base: Path) -> Mesh:
    """The Mesh of the checked [[mesh]] #k: its motion checked, its triangles read from the STL
    file (relative to base) or generated."""
    motion = None
    if t["motion"] is not None:
        motion = schema.check_table(t["motion"], schema.MOTION, table="mesh.motion", index=None,
                                    src=src, within=(f"[[mesh]] #{k + 1} {t['id']!r} motion",
                                                     "mesh", k, "motion"))
    if (t["file"] is None) == (t["type"] is None):
        raise SceneError(f"[[mesh]] #{k + 1} {t['id']!r}: give either file = \"x.stl\" or "
                         "type = \"plate\" | \"box\" | \"cylinder\", not both or neither",
                         key="file",
                         value=t["file"], file=src.file, line=src.line_of("mesh", k, "file"))
    if t["file"] is not None:
        path = (base / t["file"]).resolve() if not Path(t["file"]).is_absolute() else Path(
            t["file"])
        tri = _read_mesh_triangles(path, t["scale"], src, k)
        where = str(path)
    else:
        tri = _primitive_triangles(t, src, k)
        where = None
    return Mesh(id=t["id"], triangles=tri, material=t["material"], voltage=t["voltage"],
                current=t["current"], file=where, temperature=t["temperature"], motion=motion)


def _particles(doc: _SceneTables, pt: dict | None, insertions: list[dict], sim: dict | None,
               src: schema.SourceText, base: Path):
    """(Particles, the dump's box or None): the spheres of the [particles] file (a CSV or a dump)
    and of the checked [[insertion]] tables (with their [[template]] bodies), joined."""
    file = src.file
    if pt is None and not insertions:
        raise SceneError("the scene has no particles: give [particles] file = \"bed.csv\" or "
                         "[[insertion]] tables", key="particles", value=None, file=file)
    parts = []
    dump_box = None
    if pt is not None and pt["file"] is not None:
        ppath = Path(pt["file"])
        ppath = ppath if ppath.is_absolute() else (base / ppath)
        problem = file_problem(ppath)
        if problem:
            raise SceneError(f"[particles] file: particle file {problem}: {ppath}", key="file",
                             value=pt["file"], file=file,
                             line=src.line_of("particles", None, "file"),
                             hint=_RELATIVE if problem.startswith("not found") else None)
        fmt = pt["format"]
        if fmt == "auto":
            fmt = "lammps" if looks_like_dump(ppath) else "csv"
        if fmt == "csv":
            for k in _DUMP_KEYS:
                if pt[k] != schema.PARTICLES[k].default:
                    raise SceneError(f"[particles] {k} applies to a LAMMPS / LIGGGHTS dump, but "
                                     f"{ppath.name} is read as CSV", key=k, value=pt[k], file=file,
                                     line=src.line_of("particles", None, k),
                                     hint="set format = \"lammps\" (or \"liggghts\") for a dump")
            parts.append(read_particles_csv(ppath, pt["material"]))
        else:
            dumped, dump_box = _read_dump_particles(ppath, fmt, pt, src, base, bool(insertions))
            parts.append(dumped)
    if not parts and not insertions:
        raise SceneError("[particles] needs file = \"bed.csv\" (or add [[insertion]] tables)",
                         key="file", value=None, file=file,
                         line=src.line_of("particles", None, None))
    seed = sim["seed"] if sim is not None else 0
    templates = _templates(doc.array("template"), src)
    for k, t in enumerate(insertions):
        parts.append(_insert(t, seed + k if t["seed"] is None else t["seed"], src, k, templates))
    return _join_particles(parts), dump_box


def _check_dump_in_motion(scene: Scene, pt: dict | None, sim: dict | None, dump_box,
                          src: schema.SourceText) -> None:
    """A moving scene of a dump: its periodic box is the DEM's ([simulation] periodic must agree
    with the dump's; the static box is dropped), and it finds its own contacts (no `contacts`)."""
    file = src.file
    if dump_box is not None and any(dump_box["periodic"]) and not scene.is_static:
        per = [bool(v) for v in (sim or {}).get("periodic") or (False,) * 3]
        if per != list(dump_box["periodic"]):
            raise SceneError(f"[particles] file: the dump's box is periodic along "
                             f"{_axes(dump_box['periodic'])}, [simulation] periodic = "
                             f"{str(per).lower()}: a moving scene's periodic box is the DEM's",
                             key="periodic", value=per, file=file,
                             line=src.line_of("simulation", None, "periodic"),
                             hint="give [simulation] the dump's periodic, box_lo and box_hi, or "
                                  "frozen = true in [particles] for a static bed")
        scene.box = None
    if pt is not None and pt["contacts"] is not None and not scene.is_static:
        raise SceneError("[particles] contacts: the contacts of a dump serve a static bed; a "
                         "moving scene finds its own", key="contacts", value=pt["contacts"],
                         file=file, line=src.line_of("particles", None, "contacts"),
                         hint="frozen = true in [particles], or drop contacts")


def _wrap_into_static_box(scene: Scene) -> None:
    """A CSV packing in a static periodic box, as a dump: spheres outside it along a periodic
    axis are moved in by whole periods, or the electrode plates would miss their contacts; one
    note (the "granucond" logger) says how many."""
    box = scene.box
    p = scene.particles
    if box is not None and any(box["periodic"]) and len(p.radius):
        p.x, moved = wrap_into_box(p.x, box["box_lo"], box["box_hi"], box["periodic"])
        if moved:
            LOG.info(f"granucond: particles: {moved} spheres moved into the periodic box by "
                     "whole periods")


# the [particles] keys that only a dump reads
_DUMP_KEYS = ("timestep", "length_scale", "radius_scale", "type_materials", "contacts",
              "contact_columns")


def _axes(periodic) -> str:
    return " ".join("xyz"[a] for a in range(3) if periodic[a]) or "no axis"


def _read_dump_particles(path: Path, fmt: str, pt: dict, src, base: Path, inserted: bool):
    """Particles of a LAMMPS / LIGGGHTS dump frame (scene.particles_lammps) with their materials
    from the atom types, the box of the frame as [particles] periodic / box_lo / box_hi, and the
    contacts of a pair/local file when `contacts` is given; prints one line saying what was read
    (frame, box, scales) and one for the contacts."""
    file = src.file

    def err(msg, key, value=None, hint=None):
        return SceneError(f"[particles] {key}: {msg}", key=key, value=value, file=file,
                          line=src.line_of("particles", None, key), hint=hint)

    for k in ("periodic", "box_lo", "box_hi"):
        if pt[k] != schema.PARTICLES[k].default:
            raise err(f"the dump's header gives the box (ITEM: BOX BOUNDS with its periodic "
                      f"flags); {k} is for a CSV packing", k, pt[k], hint=f"remove {k}")
    d = pl.read_dump(path, timestep=pt["timestep"], length_scale=pt["length_scale"],
                     radius_scale=pt["radius_scale"], engine=fmt)
    n = len(d.ids)
    tm = pt["type_materials"]
    if tm is not None:
        names = {}
        for k, v in tm.items():
            try:
                t = int(k)
            except ValueError:
                raise err(f"the keys are atom types (integers), got {k!r}", "type_materials",
                          tm) from None
            if not isinstance(v, str) or not v:
                raise err(f"type {k}: a material name is needed, got {v!r}", "type_materials", tm)
            names[t] = v
        if d.types is None:
            raise SceneError("[particles] type_materials needs the column 'type' in the dump",
                             key="type_materials", value=tm, file=str(path),
                             hint="dump custom ... id type x y z radius")
        missing = sorted(set(np.unique(d.types).tolist()) - set(names))
        if missing and pt["material"] is None:
            k = int(np.flatnonzero(d.types == missing[0])[0])
            raise SceneError(f"atom type {missing[0]} has no material in [particles] "
                             f"type_materials ({tm})", key="type_materials", value=missing[0],
                             file=str(path), line=int(d.line[k]),
                             hint=f"add {missing[0]} = \"<material>\" or a default material")
        mats = np.array([names.get(int(t), pt["material"]) for t in d.types], dtype=object)
    elif pt["material"] is not None:
        mats = np.full(n, pt["material"], dtype=object)
    else:
        raise err("a dump has no material names: give material = \"<name>\" (every atom) or "
                  "type_materials = {1 = \"<name>\", ...} (per atom type)", "material")
    box = {"periodic": [bool(v) for v in d.box.periodic],
           "box_lo": [float(v) for v in d.box.lo], "box_hi": [float(v) for v in d.box.hi]}
    LOG.info(f"granucond: particles: {d.note}")
    pairs = None
    if pt["contacts"] is not None:
        if inserted:
            raise err("the contacts of a dump cannot serve [[insertion]] spheres as well",
                      "contacts", pt["contacts"], hint="drop contacts or the insertions")
        cpath = Path(pt["contacts"])
        cpath = cpath if cpath.is_absolute() else base / cpath
        problem = file_problem(cpath)
        if problem:
            raise err(f"contact file {problem}: {cpath}", "contacts", pt["contacts"],
                      hint=_RELATIVE if problem.startswith("not found") else None)
        c = pl.read_contacts(cpath, timestep=d.timestep, columns=pt["contact_columns"],
                             length_scale=_scale_of(pt))
        cell = ((d.box.lo, d.box.hi, d.box.periodic) if d.box.periodic.any() else None)
        if cell is not None:
            from granucond_fmu.geometry.periodic import check_box

            check_box(d.box.lo, d.box.hi, d.box.periodic, 2.0 * float(d.radius.max()))
        i, j, listed, dropped = pl.contact_pairs(d.ids, d.x, d.radius, c, cpath, cell)
        pairs = (i, j)
        LOG.info(f"granucond: particles: {cpath.name}: {len(c.id_i)} rows at timestep "
                 f"{c.timestep}, {listed} pairs, {dropped} of them not touching (within the "
                 f"neighbour cutoff only) left out: {len(i)} contacts used instead of the search")
    return Particles(x=d.x, radius=d.radius, material=mats, file=str(path), line=d.line,
                     pairs=pairs), box


def _scale_of(pt: dict) -> float:
    """The length factor the dump was read with (the contact file's distances take the same)."""
    return pt["length_scale"] if pt["length_scale"] is not None else 1.0


def _primitive_triangles(t: dict, src, k: int) -> np.ndarray:
    """Triangles (m, 3, 3) [m] of a generated [[mesh]] (type plate | box | cylinder)."""
    def need(key, n=None):
        v = t[key]
        if v is None or (n is not None and len(v) != n):
            what = f"{n} numbers" if n else "a value"
            raise SceneError(f"[[mesh]] #{k + 1} {t['id']!r} of type {t['type']} needs {key} "
                             f"({what})", key=key, value=v, file=src.file,
                             line=src.line_of("mesh", k, key))
        return v

    if t["type"] == "plate":
        size = need("size")
        return mp.plate(need("center", 3), size[0], size[1], t["normal"], n=t["n"], flip=t["flip"])
    if t["type"] == "box":
        lo, hi = need("lo"), need("hi")
        if not all(a < b for a, b in zip(lo, hi)):
            raise SceneError(f"[[mesh]] #{k + 1} {t['id']!r}: box needs lo < hi on every axis, got "
                             f"lo = {lo}, hi = {hi}", key="hi", value=hi, file=src.file,
                             line=src.line_of("mesh", k, "hi"))
        return mp.box(lo, hi, open_top=t["open_top"], n=t["n"])
    c = need("center")
    z0, z1 = need("z0"), need("z1")
    if not z0 < z1:
        raise SceneError(f"[[mesh]] #{k + 1} {t['id']!r}: cylinder needs z0 < z1, got {z0}, {z1}",
                         key="z1", value=z1, file=src.file, line=src.line_of("mesh", k, "z1"))
    return mp.cylinder(c[:2], need("radius"), z0, z1, segments=t["segments"], caps=t["caps"],
                       n_z=t["n"])


def _templates(tables: list, src) -> dict:
    """The [[template]] tables as {name: insertion.BodyTemplate}; a name given twice is an error."""
    out = {}
    for k, t in enumerate(tables):
        if t["name"] in out:
            raise SceneError(f"[[template]] #{k + 1}: name {t['name']!r} is given twice",
                             key="name", value=t["name"], file=src.file,
                             line=src.line_of("template", k, "name"))
        out[t["name"]] = ins.BodyTemplate(t["name"], np.array(t["spheres"]), t["material"])
    return out


_RADIUS_KEYS = ("radius_min", "radius_max", "mean", "std", "median", "sigma", "values", "weights")


def _insert(t: dict, seed: int, src, k: int, templates: dict | None = None) -> Particles:
    """Spheres of one [[insertion]] table (geometry.insertion does the packing), or rigid bodies
    of a [[template]] (its key template)."""
    template = None
    if t["template"] is not None:
        templates = templates or {}
        if t["template"] not in templates:
            raise SceneError(f"[[insertion]] #{k + 1} template: no [[template]] is named "
                             f"{t['template']!r}", key="template", value=t["template"],
                             file=src.file, line=src.line_of("insertion", k, "template"),
                             hint=closest(t["template"], list(templates))
                             or "add [[template]] name = ..., spheres = [[x, y, z, r], ...]")
        template = templates[t["template"]]
        for key in _RADIUS_KEYS:
            if t[key] is not None:
                raise SceneError(f"[[insertion]] #{k + 1} {key}: the radii of a template "
                                 "insertion are its [[template]] spheres'", key=key, value=t[key],
                                 file=src.file, line=src.line_of("insertion", k, key))

    def need(key):
        if t[key] is None:
            raise SceneError(f"[[insertion]] #{k + 1} region {t['region']} needs {key}", key=key,
                             value=None, file=src.file, line=src.line_of("insertion", k, None))
        return t[key]

    if t["region"] == "box":
        region = ins.BoxRegion(tuple(need("lo")), tuple(need("hi")))
    else:
        region = ins.CylinderRegion(tuple(need("center")), need("radius"), need("z0"), need("z1"))
    dist = ins.SizeDistribution(t["distribution"], t["radius_min"], t["radius_max"], t["mean"],
                                t["std"], t["median"], t["sigma"], tuple(t["values"] or ()),
                                tuple(t["weights"] or ()))
    try:
        s = ins.insert(ins.Insertion(region, count=t["count"],
                                     volume_fraction=t["volume_fraction"], distribution=dist,
                                     method=t["method"], material=t["material"], seed=seed,
                                     gap=t["gap"], template=template))
        return Particles(x=s.x, radius=s.radius, material=s.material, body=s.body)
    except SceneError as e:
        raise SceneError(f"[[insertion]] #{k + 1}: {e}", key=e.key, value=e.value, file=src.file,
                         line=src.line_of("insertion", k, e.key if e.key in t else None)) from None


def _join_particles(parts: list) -> Particles:
    """One Particles of several sources (a CSV and insertions), bodies kept apart."""
    if len(parts) == 1:
        return parts[0]
    x = np.concatenate([p.x for p in parts])
    r = np.concatenate([p.radius for p in parts])
    mats = np.concatenate([np.asarray(p.material, dtype=object) for p in parts])
    body = None
    if any(p.body is not None for p in parts):
        bodies, off = [], 0
        for p in parts:
            b = np.arange(len(p.radius)) if p.body is None else np.asarray(p.body, np.int64)
            b = b - (b.min() if len(b) else 0) + off
            bodies.append(b)
            off = int(b.max()) + 1 if len(b) else off
        body = np.concatenate(bodies)
    return Particles(x=x, radius=r, material=mats, body=body,
                     file=next((p.file for p in parts if p.file), None))


def load_scene(path: str | Path) -> Scene:
    """Read and validate a scene file (TOML); paths inside are relative to the file."""
    path = Path(path)
    problem = file_problem(path)
    if problem:
        raise SceneError(f"scene file {problem}: {path}", key="scene", value=str(path))
    data = path.read_bytes()
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as e:
        line, words = not_utf8(data, e)
        raise SceneError(f"the scene file is not UTF-8 text: {words}", key="scene",
                         value=str(path), file=str(path), line=line,
                         hint="a scene file is TOML, UTF-8 text") from None
    # universal newlines, as read_text gives them: TOML takes a lone CR for no line end
    text = text.replace("\r\n", "\n").replace("\r", "\n")
    return parse_scene(text, file=str(path), base=path.parent)
