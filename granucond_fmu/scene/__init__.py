"""The scene: materials, their interactions, electrode meshes, particles and the conductivity settings.

A scene is read from a TOML file (`load_scene`) or built in Python (`Scene(...)`, as the gallery does).
Either way `Scene.validate()` checks it, and every problem is a `SceneError` that names the key, the
value and, for a file, the line.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from granucond_fmu.scene import schema
from granucond_fmu.errors import SceneError, closest


@dataclass
class Material:
    """Material properties in SI units (key names as in Aspherix's material_properties)."""

    name: str
    specificElectricalResistance: float | None = None  # rho [Ohm m]
    density: float | None = None  # [kg m^-3]
    youngsModulus: float | None = None  # [Pa]
    youngsModulusOriginal: float | None = None  # [Pa]
    poissonsRatio: float | None = None  # [-]
    thermalConductivity: float | None = None  # [W m^-1 K^-1]
    thermalCapacity: float | None = None  # [J kg^-1 K^-1]


@dataclass
class MaterialInteraction:
    """Properties of a pair of materials (Aspherix's material_interaction_properties)."""

    materials: tuple[str, str]
    contactResistancePrefactor: float | None = None  # alpha [-]
    electricHeatingPrefactor: float | None = None  # beta [-]
    coefficientRestitution: float | None = None
    coefficientFriction: float | None = None
    coefficientRollingFriction: float | None = None


@dataclass
class Mesh:
    """An electrode (or plain) mesh: triangles (m, 3, 3) [m] and its boundary condition.

    voltage [V] set: a voltage electrode; current [A] set: a current electrode with that current
    flowing from the mesh into the bed; neither: a zero-current electrode (a floating conductor)."""

    id: str
    triangles: np.ndarray
    material: str
    voltage: float | None = None
    current: float | None = None
    file: str | None = None
    temperature: float | None = None  # [K] heat bath (enable_heat_transfer); None = adiabatic
    motion: dict | None = None  # the checked keys of [mesh.motion] (schema.MOTION); None = fixed

    @property
    def kind(self) -> str:
        if self.voltage is not None:
            return "voltage"
        return "current" if self.current is not None else "zero_current"


@dataclass
class Particles:
    """Spheres: centres x (N, 3) [m], radius (N,) [m], material names per sphere and the rigid body
    (multisphere) id of each sphere (spheres of one body are one electric node)."""

    x: np.ndarray
    radius: np.ndarray
    material: np.ndarray  # (N,) object array of material names
    body: np.ndarray | None = None  # (N,) int64, None = every sphere its own body
    file: str | None = None
    line: np.ndarray | None = None  # (N,) line of each sphere in `file` (for error messages)

    def line_of(self, k: int) -> int | None:
        """The line of sphere k in the particle file, None when not read from a file."""
        if self.file is None:
            return None
        if self.line is not None and len(self.line) > k:
            return int(self.line[k])
        return k + 2


@dataclass
class Probe:
    """A `calculate` probe of the seed: voltage (probes vs ground), electric_current, resistance."""

    id: str
    type: str
    probes: list[str] | None = None
    ground: str | None = None
    mesh: str | None = None
    meshes: list[str] | None = None


@dataclass
class ConductivitySettings:
    """The keywords of `enable_electrical_conductivity`, under their seed names and defaults."""

    meshes: list[str]
    id: str = "conductivity"
    particle_group: str | list[str] = "all"
    enable_electric_heating: bool = False
    use_heat_conduction_area: bool = True
    use_central_distance: bool = False
    solve_system: bool = True
    skin_distance: float | None = None  # [m]; None = half of the smallest radius
    verbose: bool = False
    hypre_max_iterations: int = 10000
    hypre_convergence_tolerance: float = 1e-7
    hypre_full_output: bool = False
    contact_area: str = "overlap"  # overlap | hertz
    solver: str = "auto"  # auto | direct | cg_jacobi | cg_amg


@dataclass
class Scene:
    """Everything a solve needs; `validate()` before use (load_scene does it)."""

    materials: list[Material]
    interactions: list[MaterialInteraction]
    meshes: list[Mesh]
    particles: Particles
    conductivity: ConductivitySettings
    calculate: list[Probe] = field(default_factory=list)
    file: str | None = None
    _src: schema.SourceText = field(default_factory=lambda: schema.SourceText(None, None),
                                    repr=False)
    # --- the dynamic part (all optional: a scene without [simulation] is a static bed) ---------
    simulation: dict | None = None  # checked keys of [simulation] (schema.SIMULATION)
    heat_transfer: dict | None = None  # [enable_heat_transfer]; None = no heat transfer
    modifications: list = field(default_factory=list)  # [[modify]], sorted by time
    frozen: bool = False  # [particles] frozen: no DEM steps even with [simulation]

    @property
    def is_static(self) -> bool:
        """True when nothing moves: no [simulation], or frozen particles (model only what the scene
        needs: no DEM steps then)."""
        return self.simulation is None or self.frozen

    # --- lookups --------------------------------------------------------------------------------
    def material_index(self) -> dict[str, int]:
        return {m.name: k for k, m in enumerate(self.materials)}

    def mesh_by_id(self, mesh_id: str) -> Mesh:
        for m in self.meshes:
            if m.id == mesh_id:
                return m
        raise SceneError(f"unknown mesh id {mesh_id!r}", key="mesh", value=mesh_id, file=self.file,
                         hint=closest(mesh_id, [m.id for m in self.meshes]))

    def electrodes(self) -> list[Mesh]:
        """The meshes of enable_electrical_conductivity.meshes, in that order."""
        return [self.mesh_by_id(i) for i in self.conductivity.meshes]

    def conducting_materials(self) -> set[str]:
        g = self.conductivity.particle_group
        if g == "all":
            # every material the particles are made of (a die or punch material is not a grain)
            return set(np.asarray(self.particles.material, dtype=object).tolist())
        return set(g)

    def interaction(self, a: str, b: str) -> MaterialInteraction | None:
        for it in self.interactions:
            if set(it.materials) == {a, b} and (a != b or it.materials[0] == it.materials[1]):
                return it
        return None

    def skin_distance(self) -> float:
        """skin_distance [m]: the set value, or half of the smallest radius (the seed's default)."""
        s = self.conductivity.skin_distance
        if s is not None:
            return s
        r = self.particles.radius
        return 0.5 * float(r.min()) if len(r) else 0.0

    # --- checks ---------------------------------------------------------------------------------
    def _err(self, msg, *, table, index, key, value, hint=None):
        return SceneError(msg, key=key, value=value, file=self.file,
                          line=self._src.line_of(table, index, key), hint=hint)

    def validate(self) -> "Scene":
        """Check cross references and values; raise SceneError naming the key and value."""
        names = [m.name for m in self.materials]
        if not names:
            raise SceneError("the scene has no [[material]]", key="material", value=None,
                             file=self.file)
        for k, name in enumerate(names):
            if names.index(name) != k:
                raise self._err(f"material {name!r} is defined twice", table="material", index=k,
                                key="name", value=name)
        known = set(names)

        def need_material(name, table, index, key):
            if name not in known:
                label = f"[[{table}]] #{index + 1}" if index is not None else f"[{table}]"
                raise self._err(f"{label} {key}: unknown material {name!r}", table=table,
                                index=index, key=key, value=name,
                                hint=closest(name, names) or "materials: " + ", ".join(names))

        for k, it in enumerate(self.interactions):
            for name in it.materials:
                need_material(name, "material_interaction", k, "materials")
        ids = [m.id for m in self.meshes]
        for k, m in enumerate(self.meshes):
            if ids.index(m.id) != k:
                raise self._err(f"mesh id {m.id!r} is defined twice", table="mesh", index=k,
                                key="id", value=m.id)
            need_material(m.material, "mesh", k, "material")
            if m.voltage is not None and m.current is not None:
                raise self._err(f"mesh {m.id!r} sets both voltage ({m.voltage} V) and current "
                                f"({m.current} A); an electrode takes one of them: remove the other",
                                table="mesh", index=k, key="current", value=m.current)
            tri = np.asarray(m.triangles, float)
            if tri.ndim != 3 or tri.shape[1:] != (3, 3) or len(tri) == 0:
                raise self._err(f"mesh {m.id!r} has no triangles", table="mesh", index=k,
                                key="file", value=m.file)
            if not np.isfinite(tri).all():
                raise self._err(f"mesh {m.id!r} has non-finite coordinates", table="mesh",
                                index=k, key="file", value=m.file)
        c = self.conductivity
        tab = "enable_electrical_conductivity"
        for mid in c.meshes:
            if mid not in ids:
                raise self._err(f"[{tab}] meshes: unknown mesh id {mid!r}", table=tab, index=None,
                                key="meshes", value=mid,
                                hint=closest(mid, ids) or "meshes: " + ", ".join(ids))
        if len(set(c.meshes)) != len(c.meshes):
            raise self._err(f"[{tab}] meshes lists a mesh twice: {c.meshes}", table=tab,
                            index=None, key="meshes", value=c.meshes)
        if len(c.meshes) < 2:
            raise self._err(f"[{tab}] meshes: at least two electrode meshes are needed, got "
                            f"{c.meshes}", table=tab, index=None, key="meshes", value=c.meshes)
        electrodes = self.electrodes()
        if not any(m.kind == "voltage" for m in electrodes):
            raise self._err(
                f"[{tab}] meshes {c.meshes}: no electrode has a voltage; the potentials have no "
                "reference. Give at least one mesh `voltage = ...` (e.g. the floor at 0 V)",
                table=tab, index=None, key="meshes", value=c.meshes)
        if c.particle_group != "all":
            if isinstance(c.particle_group, str):
                c.particle_group = [c.particle_group]
            if not (isinstance(c.particle_group, list)
                    and all(isinstance(s, str) for s in c.particle_group)):
                raise self._err(f"[{tab}] particle_group must be 'all' or a list of material "
                                f"names, got {c.particle_group!r}", table=tab, index=None,
                                key="particle_group", value=c.particle_group)
            for name in c.particle_group:
                need_material(name, tab, None, "particle_group")
        if c.contact_area not in ("overlap", "hertz"):
            raise self._err(f"[{tab}] contact_area must be 'overlap' or 'hertz', got "
                            f"{c.contact_area!r}", table=tab, index=None, key="contact_area",
                            value=c.contact_area)
        if c.enable_electric_heating:
            # only pairs that can carry current need beta: conducting particles with each other or
            # with an electrode (a pair with an insulator, or of two meshes, makes no heat)
            grains = self.conducting_materials()
            electrode_mats = {m.material for m in electrodes}

            def can_heat(a, b):
                return ((a in grains and (b in grains or b in electrode_mats))
                        or (b in grains and a in electrode_mats))

            for k, it in enumerate(self.interactions):
                if it.electricHeatingPrefactor is None and can_heat(*it.materials):
                    raise self._err(
                        f"[[material_interaction]] #{k + 1} materials = {list(it.materials)} has no "
                        "electricHeatingPrefactor, which enable_electric_heating = yes needs",
                        table="material_interaction", index=k, key="electricHeatingPrefactor",
                        value=None, hint="add electricHeatingPrefactor = 1.0 (beta) to the table, "
                        "or set enable_electric_heating = no")
        self._validate_particles(known, names)
        conducting = self.conducting_materials() | {m.material for m in electrodes}
        for k, m in enumerate(self.materials):
            if m.name in conducting and m.specificElectricalResistance is None:
                raise self._err(f"material {m.name!r} conducts but has no "
                                "specificElectricalResistance [Ohm m]", table="material", index=k,
                                key="specificElectricalResistance", value=None)
            for key in ("specificElectricalResistance", "youngsModulus", "youngsModulusOriginal",
                        "density", "thermalConductivity", "thermalCapacity"):
                v = getattr(m, key)
                if v is not None and not (math.isfinite(v) and v > 0):
                    raise self._err(f"material {m.name!r} {key} must be a finite number > 0, got "
                                    f"{v!r}", table="material", index=k, key=key, value=v)
            if m.youngsModulusOriginal is not None and (m.youngsModulus is None
                                                        or m.poissonsRatio is None):
                raise self._err(f"material {m.name!r} sets youngsModulusOriginal but not "
                                "youngsModulus and poissonsRatio, which the area correction "
                                "needs", table="material", index=k, key="youngsModulus",
                                value=m.youngsModulus)
            if m.poissonsRatio is not None and not (-1.0 < m.poissonsRatio < 0.5):
                raise self._err(f"material {m.name!r} poissonsRatio must lie in (-1, 0.5), got "
                                f"{m.poissonsRatio!r}", table="material", index=k,
                                key="poissonsRatio", value=m.poissonsRatio)
        for k, p in enumerate(self.calculate):
            self._validate_probe(k, p, ids)
        for k, m in enumerate(self.modifications):
            self._validate_modify(k, m, ids)
        return self

    def _validate_modify(self, k, m, ids):
        """A [[modify]] (the seed's modify_command): its mesh exists and keeps its electrode kind."""
        def err(msg, key):
            return self._err(f"[[modify]] #{k + 1} at t = {m['time']} s: {msg}", table="modify",
                             index=k, key=key, value=m.get(key))

        changes = [key for key in ("voltage", "current", "motion") if m.get(key) is not None]
        if changes and m.get("mesh") is None:
            raise err(f"{changes[0]} needs mesh = ...", "mesh")
        if m.get("mesh") is not None:
            if m["mesh"] not in ids:
                raise self._err(f"[[modify]] #{k + 1}: unknown mesh id {m['mesh']!r}",
                                table="modify", index=k, key="mesh", value=m["mesh"],
                                hint=closest(m["mesh"], ids))
            mesh = self.mesh_by_id(m["mesh"])
            if m.get("voltage") is not None and m.get("current") is not None:
                raise err("sets both voltage and current", "current")
            if m.get("voltage") is not None and mesh.kind != "voltage":
                raise err(f"mesh {mesh.id!r} is a {mesh.kind.replace('_', '-')} electrode; a "
                          "voltage cannot be set on it (the electrode kind is fixed)", "voltage")
            if m.get("current") is not None and mesh.kind == "voltage":
                raise err(f"mesh {mesh.id!r} is a voltage electrode; a current cannot be set on "
                          "it (the electrode kind is fixed)", "current")
            if m.get("motion") is not None:
                m["motion"] = schema.check_table(m["motion"], schema.MOTION, table="modify.motion",
                                                 index=None, src=self._src)
        if not changes and m.get("solve_system") is None:
            raise err("changes nothing: give solve_system, or mesh with voltage, current or "
                      "motion", "time")

    def _validate_particles(self, known, names):
        p = self.particles
        x = np.asarray(p.x, float)
        r = np.asarray(p.radius, float)
        where = p.file or self.file
        if x.ndim != 2 or x.shape[1] != 3 or r.shape != (len(x),):
            raise SceneError(f"particles: x must be (N, 3) and radius (N,), got {x.shape} and "
                             f"{r.shape}", key="particles", value=None, file=where)
        for name, arr in (("x", x[:, 0]), ("y", x[:, 1]), ("z", x[:, 2]), ("radius", r)):
            bad = np.flatnonzero(~np.isfinite(arr))
            if len(bad):
                raise SceneError(f"particle {bad[0]}: {name} is {float(arr[bad[0]])!r}; every "
                                 "value must be a finite number", key=name,
                                 value=float(arr[bad[0]]), file=where,
                                 line=p.line_of(int(bad[0])))
        bad = np.flatnonzero(~(r > 0))
        if len(bad):
            raise SceneError(f"particle {bad[0]}: radius must be > 0 [m], got "
                             f"{float(r[bad[0]])!r}", key="radius", value=float(r[bad[0]]),
                             file=where, line=p.line_of(int(bad[0])))
        mats = np.asarray(p.material, dtype=object)
        if mats.shape != (len(x),):
            raise SceneError("particles: one material per particle is needed", key="material",
                             value=None, file=where)
        for name in set(mats.tolist()):
            if name not in known:
                row = int(np.flatnonzero(mats == name)[0])
                raise SceneError(f"particle {row}: unknown material {name!r}", key="material",
                                 value=name, file=where, line=p.line_of(row),
                                 hint=closest(str(name), names) or "materials: " + ", ".join(names))
        if p.body is not None and np.asarray(p.body).shape != (len(x),):
            raise SceneError("particles: one body id per particle is needed", key="body",
                             value=None, file=where)

    def _validate_probe(self, k, p: Probe, ids):
        def need(mid, key):
            if mid not in ids:
                raise self._err(f"[[calculate]] {p.id!r} {key}: unknown mesh id {mid!r}",
                                table="calculate", index=k, key=key, value=mid,
                                hint=closest(mid, ids))

        if p.type == "voltage":
            if not p.probes or p.ground is None:
                raise self._err(f"[[calculate]] {p.id!r} of type voltage needs probes = [...] and "
                                "ground = mesh", table="calculate", index=k, key="probes",
                                value=p.probes)
            for mid in p.probes:
                need(mid, "probes")
            need(p.ground, "ground")
        elif p.type == "electric_current":
            if p.mesh is None:
                raise self._err(f"[[calculate]] {p.id!r} of type electric_current needs mesh = ...",
                                table="calculate", index=k, key="mesh", value=None)
            need(p.mesh, "mesh")
        elif p.type == "electric_resistance":
            if not p.meshes or len(p.meshes) != 2:
                raise self._err(f"[[calculate]] {p.id!r} of type electric_resistance needs "
                                "meshes = [a, b]", table="calculate", index=k, key="meshes",
                                value=p.meshes)
            for mid in p.meshes:
                need(mid, "meshes")


# --- reading ------------------------------------------------------------------------------------

_PARTICLE_COLUMNS = ("x", "y", "z", "radius", "material", "body", "id")


def _csv_number(text: str, column: str, path: Path, line: int, integer: bool = False):
    t = text.strip()
    try:
        return int(t) if integer else float(t)
    except ValueError:
        want = "an integer" if integer else "a number"
        raise SceneError(f"column {column!r}: {t!r} is not {want}", key=column, value=t,
                         file=str(path), line=line,
                         hint="every row needs " + ("an integer body id" if integer else
                                                    "numbers in x, y, z, radius [m]")) from None


def read_particles_csv(path: Path, default_material: str | None) -> Particles:
    """Read spheres from a CSV with header x,y,z,radius and optional material, body, id columns.
    Lengths in metres. Blank lines are skipped; every error names the file, line, column and value."""
    import csv

    if not path.is_file():
        raise SceneError(f"particle file not found: {path}", key="particles.file", value=str(path),
                         hint="the path is relative to the scene file")
    try:
        text = path.read_text(encoding="utf-8-sig")
    except UnicodeDecodeError as e:
        raise SceneError(f"particle file is not UTF-8 text: {e}", key="particles.file",
                         value=str(path), file=str(path)) from None
    rows = csv.reader(text.splitlines())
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
    data, mats, body, lines = [], [], [], []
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


def _read_mesh_triangles(path: Path, scale: float, src, index) -> np.ndarray:
    from granucond_fmu.geometry.stl import read_stl

    if not path.is_file():
        raise SceneError(f"[[mesh]] #{index + 1} file: mesh file not found: {path}", key="file",
                         value=str(path), file=src.file, line=src.line_of("mesh", index, "file"),
                         hint="the path is relative to the scene file")
    return read_stl(path, scale=scale)


def parse_scene(text: str, *, file: str | None = None, base: Path | None = None) -> Scene:
    """Build and validate a Scene from TOML text; relative paths are taken from `base`."""
    src = schema.SourceText(text, file)
    base = base or Path(".")
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        import re

        m = re.search(r"at line (\d+)", str(e))
        line = int(m.group(1)) if m else getattr(e, "lineno", None)
        bad = src.lines[line - 1].strip() if line and 0 < line <= len(src.lines) else None
        raise SceneError(f"not valid TOML: {e}" + (f": {bad!r}" if bad else ""), key=None,
                         value=bad, file=file, line=line,
                         hint="keys are written key = value, strings in quotes, tables as "
                              "[table] or [[table]]") from None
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

    def array(name):
        return [schema.check_table(t, schema.TABLES[name][1], table=name, index=k, src=src)
                for k, t in enumerate(doc.get(name, []))]

    def table(name):
        if name not in doc:
            raise SceneError(f"the scene has no [{name}] table", key=name, value=None, file=file)
        return schema.check_table(doc[name], schema.TABLES[name][1], table=name, index=None,
                                  src=src)

    materials = [Material(**t) for t in array("material")]
    interactions = []
    for t in array("material_interaction"):
        t["materials"] = tuple(t["materials"])
        interactions.append(MaterialInteraction(**t))
    meshes = []
    for k, t in enumerate(array("mesh")):
        motion = None
        if t["motion"] is not None:
            motion = schema.check_table(t["motion"], schema.MOTION, table="mesh.motion", index=None,
                                        src=src)
        if (t["file"] is None) == (t["type"] is None):
            raise SceneError(f"[[mesh]] #{k + 1} {t['id']!r}: give either file = \"x.stl\" or "
                             "type = \"plate\" | \"box\" | \"cylinder\", not both or neither",
                             key="file",
                             value=t["file"], file=file, line=src.line_of("mesh", k, "file"))
        if t["file"] is not None:
            path = (base / t["file"]).resolve() if not Path(t["file"]).is_absolute() else Path(
                t["file"])
            tri = _read_mesh_triangles(path, t["scale"], src, k)
            where = str(path)
        else:
            tri = _primitive_triangles(t, src, k)
            where = None
        meshes.append(Mesh(id=t["id"], triangles=tri, material=t["material"], voltage=t["voltage"],
                           current=t["current"], file=where, temperature=t["temperature"],
                           motion=motion))
    sim = table("simulation") if "simulation" in doc else None
    insertions = array("insertion")
    pt = table("particles") if "particles" in doc else None
    if pt is None and not insertions:
        raise SceneError("the scene has no particles: give [particles] file = \"bed.csv\" or "
                         "[[insertion]] tables", key="particles", value=None, file=file)
    parts = []
    if pt is not None and pt["file"] is not None:
        ppath = Path(pt["file"])
        ppath = ppath if ppath.is_absolute() else (base / ppath)
        if not ppath.is_file():
            raise SceneError(f"[particles] file: particle file not found: {ppath}", key="file",
                             value=pt["file"], file=file,
                             line=src.line_of("particles", None, "file"),
                             hint="the path is relative to the scene file")
        parts.append(read_particles_csv(ppath, pt["material"]))
    if not parts and not insertions:
        raise SceneError("[particles] needs file = \"bed.csv\" (or add [[insertion]] tables)",
                         key="file", value=None, file=file,
                         line=src.line_of("particles", None, None))
    seed = sim["seed"] if sim is not None else 0
    for k, t in enumerate(insertions):
        parts.append(_insert(t, seed + k if t["seed"] is None else t["seed"], src, k))
    particles = _join_particles(parts)
    cond = ConductivitySettings(**table("enable_electrical_conductivity"))
    probes = [Probe(**t) for t in array("calculate")]
    heat = table("enable_heat_transfer") if "enable_heat_transfer" in doc else None
    mods = sorted(array("modify"), key=lambda m: m["time"])
    scene = Scene(materials, interactions, meshes, particles, cond, probes, file=file, _src=src,
                  simulation=sim, heat_transfer=heat, modifications=mods,
                  frozen=bool(pt["frozen"]) if pt is not None else False)
    return scene.validate()


def _primitive_triangles(t: dict, src, k: int) -> np.ndarray:
    """Triangles (m, 3, 3) [m] of a generated [[mesh]] (type plate | box | cylinder)."""
    from granucond_fmu.geometry import primitives as mp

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


def _insert(t: dict, seed: int, src, k: int) -> Particles:
    """Spheres of one [[insertion]] table (dem.insertion does the packing)."""
    from granucond_fmu.geometry import insertion as ins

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
                                     gap=t["gap"]))
        return Particles(x=s.x, radius=s.radius, material=s.material)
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
    if not path.is_file():
        raise SceneError(f"scene file not found: {path}", key="scene", value=str(path))
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError as e:
        raise SceneError(f"scene file is not UTF-8 text: {e}", key="scene", value=str(path),
                         file=str(path)) from None
    return parse_scene(text, file=str(path), base=path.parent)
