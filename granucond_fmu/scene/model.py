"""The scene's model: materials, their interactions, meshes, particles, probes and the conductivity
settings as dataclasses in SI units, and `Scene.validate()`, which checks cross references and
values and raises a `SceneError` naming the key, the value and, for a file, the line.
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass, field

import numpy as np

from granucond_fmu.errors import SceneError, closest
from granucond_fmu.geometry.stl import degenerate_mask
from granucond_fmu.scene import schema
from granucond_fmu.scene.settings import settings_of

# What a scene may hold (the README's error section lists them). Lengths: float64 products of
# coordinates, radii and overlaps stay finite and a contact area of a 1e-300 m sphere does not
# underflow to 0 (R = inf silently). Budgets: what a run can finish and a disk can hold.
LENGTH_MAX = 1e6  # |coordinate| and radius of spheres and mesh vertices [m]
RADIUS_MIN = 1e-9  # smallest sphere radius [m]
STEP_BUDGET = 1e9  # DEM steps of one run (duration / timestep)
ROW_BUDGET = 1e6  # probes.csv rows of one run (duration / output_interval)
FRAME_BUDGET = 1e4  # VTK frames and restart files of one run (duration / interval)

# [simulation] keys a hand-built Scene.simulation may leave out take the schema's defaults
_SIM = schema.SIMULATION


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
    temperatureCoefficientOfResistivity: float | None = None  # a [1/K] of rho(T) (materials.py)
    referenceTemperature: float | None = None  # T0 [K] of specificElectricalResistance
    resistivityTable: list | None = None  # [[T [K], rho [Ohm m]], ...], T increasing


@dataclass
class MaterialInteraction:
    """Properties of a pair of materials (Aspherix's material_interaction_properties)."""

    materials: tuple[str, str]
    contactResistancePrefactor: float | None = None  # alpha [-]
    electricHeatingPrefactor: float | None = None  # beta [-]
    coefficientRestitution: float | None = None
    coefficientFriction: float | None = None
    coefficientRollingFriction: float | None = None
    filmResistance: float | None = None  # [Ohm m^2], Holm law: R_film = film / (pi a^2)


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
    # (i, j) sphere index arrays (i < j) of the contacts another DEM engine gave (a LAMMPS
    # pair/local dump, scene.particles_lammps): used instead of the contact search; None: search
    pairs: tuple | None = None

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


@settings_of(schema.ELECTRICAL_CONDUCTIVITY)
class ConductivitySettings:
    """The keys of [enable_electrical_conductivity] under their seed names: one field per Key of
    schema.ELECTRICAL_CONDUCTIVITY, with its default and meaning (meshes first, it has none)."""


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
    source_text: schema.SourceText = field(default_factory=lambda: schema.SourceText(None, None),
                                    repr=False)
    # --- the dynamic part (all optional: a scene without [simulation] is a static bed) ---------
    simulation: dict | None = None  # checked keys of [simulation] (schema.SIMULATION)
    heat_transfer: dict | None = None  # [enable_heat_transfer]; None = no heat transfer
    modifications: list = field(default_factory=list)  # [[modify]], sorted by time
    frozen: bool = False  # [particles] frozen: no DEM steps even with [simulation]
    # [particles] periodic, box_lo, box_hi: the periodic box of a static packing; None = no box
    box: dict | None = None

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

    def periodic_cell(self):
        """(lo (3,) [m], hi (3,) [m], periodic (3,) bool) of the scene's periodic box: the
        [particles] box of a static packing or the DEM's [simulation] box; None without a
        periodic axis."""
        for t in (self.box, self.simulation):
            if t is not None and any(t.get("periodic") or ()):
                return (np.asarray(t["box_lo"], float), np.asarray(t["box_hi"], float),
                        np.asarray(t["periodic"], bool))
        return None

    def require_electrodes(self) -> None:
        """SceneError unless the scene has electrodes: `meshes = []` serves only the effective
        conductivity of a periodic cell (`granucond solve --effective-conductivity`)."""
        c = self.conductivity
        if len(c.meshes) < 2:
            raise self._err(f"[enable_electrical_conductivity] meshes: at least two electrode "
                            f"meshes are needed, got {c.meshes} (meshes = [] serves only the "
                            "effective conductivity of a periodic cell: granucond solve "
                            "--effective-conductivity)", table="enable_electrical_conductivity",
                            index=None, key="meshes", value=c.meshes)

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

    def servo_mesh(self) -> tuple[str | None, float | None]:
        """(mesh id, area [m^2] or None for the projected mesh area) of the first mesh whose
        [mesh.motion] is a servo: the press whose load a compaction summary reports."""
        for m in self.meshes:
            if m.motion is not None and m.motion.get("kind") == "servo":
                return m.id, m.motion.get("area")
        return None, None

    def main_material(self) -> str:
        """The material most particles are made of (a tie: the one met first in particle order;
        no particles: the first [[material]])."""
        counts = Counter(str(m) for m in self.particles.material)
        return counts.most_common(1)[0][0] if counts else self.materials[0].name

    def override_material(self, name: str, **props) -> Material:
        """Set properties of material `name` (keys of [[material]], SI units), each checked as in
        a scene file (an unknown key names the closest one); returns the material."""
        k = next((k for k, m in enumerate(self.materials) if m.name == name), None)
        if k is None:
            raise SceneError(f"unknown material {name!r}", key="material", value=name,
                             file=self.file, hint=closest(name, [m.name for m in self.materials]))
        checked = schema.check_table({"name": name, **props}, schema.MATERIAL, table="material",
                                     index=k, src=schema.SourceText(None, None))
        for key in props:
            setattr(self.materials[k], key, checked[key])
        return self.materials[k]

    def override_conductivity(self, **settings) -> ConductivitySettings:
        """Set keys of [enable_electrical_conductivity] (as the scene file names them), each
        checked as in a scene file; returns the settings."""
        c = self.conductivity
        checked = schema.check_table({"meshes": list(c.meshes), **settings},
                                     schema.ELECTRICAL_CONDUCTIVITY,
                                     table="enable_electrical_conductivity", index=None,
                                     src=schema.SourceText(None, None))
        for key in settings:
            setattr(c, key, checked[key])
        return c

    def skin_distance(self) -> float:
        """skin_distance [m]: the set value, or half of the smallest radius (the seed's default)."""
        s = self.conductivity.skin_distance
        if s is not None:
            return s
        r = self.particles.radius
        return 0.5 * float(r.min()) if len(r) else 0.0

    def line_of(self, table: str, index: int | None, key: str | None) -> int | None:
        """The line of `key` in occurrence `index` of [table] / [[table]] of the scene file (the
        table's header when the key is absent), None for a scene not read from a file."""
        return self.source_text.line_of(table, index, key)

    # --- checks ---------------------------------------------------------------------------------
    def _err(self, msg, *, table, index, key, value, hint=None):
        return SceneError(msg, key=key, value=value, file=self.file,
                          line=self.source_text.line_of(table, index, key), hint=hint)

    def validate(self) -> "Scene":
        """Check cross references and values; raise SceneError naming the key and value. The
        steps run in this order, each on what the ones before it have checked."""
        names = self._validate_material_names()
        self._validate_interaction_pairs(names)
        ids = self._validate_meshes(names)
        electrodes = self._validate_electrodes(ids)
        self._validate_conductivity_keys(names)
        grains = self.conducting_materials()  # a set over every sphere: made once here
        self._validate_heating_prefactors(grains, electrodes)
        self._validate_particles(set(names), names)
        self._validate_box()
        self._validate_dem_box()
        conducting = grains | {m.material for m in electrodes}
        self._validate_resistivity_laws(conducting, electrodes, grains)
        self._validate_material_values(conducting)
        self._validate_restitution()
        for k, p in enumerate(self.calculate):
            self._validate_probe(k, p, ids)
        for k, m in enumerate(self.modifications):
            self._validate_modify(k, m, ids)
        if self.simulation is not None:
            self._validate_budget()
            if self.simulation.get("engine", _SIM["engine"].default) == "lammps":
                from granucond_fmu.scene.lammps_meshes import check_scene

                check_scene(self)  # an STL mesh, a mesh LAMMPS has no wall for: refused now
        return self

    def _validate_material_names(self) -> list[str]:
        """The [[material]] names: at least one, none twice."""
        names = [m.name for m in self.materials]
        if not names:
            raise SceneError("the scene has no [[material]]", key="material", value=None,
                             file=self.file)
        for k, name in enumerate(names):
            if names.index(name) != k:
                raise self._err(f"material {name!r} is defined twice", table="material", index=k,
                                key="name", value=name)
        return names

    def _need_material(self, name, names, table, index, key):
        """SceneError unless `name` is one of the material `names`."""
        if name not in names:
            label = f"[[{table}]] #{index + 1}" if index is not None else f"[{table}]"
            raise self._err(f"{label} {key}: unknown material {name!r}", table=table,
                            index=index, key=key, value=name,
                            hint=closest(name, names) or "materials: " + ", ".join(names))

    def _validate_interaction_pairs(self, names):
        """Each [[material_interaction]] names known materials, and each pair has one table."""
        pairs = []
        for k, it in enumerate(self.interactions):
            for name in it.materials:
                self._need_material(name, names, "material_interaction", k, "materials")
            pair = tuple(sorted(it.materials))
            if pair in pairs:
                # two tables for one pair: which one a law reads would depend on its loop order
                raise self._err(f"[[material_interaction]] #{k + 1} materials = "
                                f"{list(it.materials)}: this pair already has table "
                                f"#{pairs.index(pair) + 1}; give each pair of materials one table",
                                table="material_interaction", index=k, key="materials",
                                value=list(it.materials))
            pairs.append(pair)

    def _validate_meshes(self, names) -> list[str]:
        """Each [[mesh]]: a new id, a known material, one of voltage and current, triangles of
        finite coordinates within LENGTH_MAX and of nonzero area, voltage and current within the
        scene's number limits. Returns the mesh ids."""
        ids = [m.id for m in self.meshes]
        for k, m in enumerate(self.meshes):
            if ids.index(m.id) != k:
                raise self._err(f"mesh id {m.id!r} is defined twice", table="mesh", index=k,
                                key="id", value=m.id)
            self._need_material(m.material, names, "mesh", k, "material")
            if m.voltage is not None and m.current is not None:
                raise self._err(f"mesh {m.id!r} sets both voltage ({m.voltage} V) and current "
                                f"({m.current} A); an electrode takes one of them: remove the other",
                                table="mesh", index=k, key="current", value=m.current)
            self._validate_mesh_triangles(k, m)
            if m.motion is not None:
                self._validate_motion(m.motion, m, f"[[mesh]] #{k + 1} {m.id!r}", "mesh", k)
            for key in ("voltage", "current"):
                v = getattr(m, key)
                if v is not None and not (math.isfinite(v) and abs(v) <= schema.MAGNITUDE_MAX):
                    raise self._err(f"mesh {m.id!r} {key} = {v!r} is beyond the limit |x| <= "
                                    f"{schema.MAGNITUDE_MAX:g} of a number in a scene",
                                    table="mesh", index=k, key=key, value=v)
        return ids

    def _validate_mesh_triangles(self, k, m):
        """Mesh k's triangles: (m, 3, 3), finite, within LENGTH_MAX [m], not all of zero area."""
        tri = np.asarray(m.triangles, float)
        if tri.ndim != 3 or tri.shape[1:] != (3, 3) or len(tri) == 0:
            raise self._err(f"mesh {m.id!r} has no triangles", table="mesh", index=k,
                            key="file", value=m.file)
        if not np.isfinite(tri).all():
            raise self._err(f"mesh {m.id!r} has non-finite coordinates", table="mesh",
                            index=k, key="file", value=m.file)
        big = np.flatnonzero(np.abs(tri).max(axis=(1, 2)) > LENGTH_MAX)
        if len(big):
            raise self._err(f"mesh {m.id!r} triangle {int(big[0])}: a vertex coordinate "
                            f"{float(np.abs(tri[big[0]]).max()):.6g} m is beyond the limit "
                            f"|x| <= {LENGTH_MAX:g} m (check scale / the file's unit)",
                            table="mesh", index=k, key="file" if m.file else "center",
                            value=m.file)
        degenerate = degenerate_mask(tri)
        if degenerate.all():
            # a mesh of zero area touches nothing: its electrode would give R = inf silently
            raise self._err(f"mesh {m.id!r}{' (' + m.file + ')' if m.file else ''}: all "
                            f"{len(tri)} triangles have zero area (triangle 0: "
                            f"{tri[0].tolist()}); a mesh needs triangles of nonzero area",
                            table="mesh", index=k, key="file" if m.file else "size",
                            value=m.file)

    def _validate_motion(self, motion: dict, mesh: Mesh, label: str, table: str, index: int):
        """The checked keys of a mesh's motion (schema.MOTION) that the DEM could only refuse
        without a file and line: a rotation's axis (finite, nonzero) and center (given), an
        oscillation's or servo's direction (nonzero), a servo's one target and, for a pressure
        without `area`, a mesh whose area projected along the direction is > 0 [m^2]."""
        kind = motion.get("kind")

        def refuse(key, msg):
            return SceneError(f"{label} motion.{key}: {msg}", key=key, value=motion.get(key),
                              file=self.file, line=schema.nested_line_of(
                                  self.source_text, table, index, "motion", key))

        def nonzero(key):
            v = np.asarray(motion.get(key), float)
            if not (np.isfinite(v).all() and np.linalg.norm(v) > 0):
                raise refuse(key, f"the {kind} needs a nonzero {key} vector, got "
                                  f"{motion.get(key)!r}")
            return v / np.linalg.norm(v)

        if kind == "rotation":
            nonzero("axis")
            if motion.get("center") is None:
                raise refuse("center", "a rotation needs center = [x, y, z] [m], a point of its "
                                       "axis")
        if kind in ("oscillation", "servo"):
            d = nonzero("direction")
        if kind != "servo":
            return
        if (motion.get("target_force") is None) == (motion.get("target_pressure") is None):
            raise refuse("target_force", "a servo needs exactly one of target_force [N] and "
                                         "target_pressure [Pa]")
        if motion.get("target_pressure") is not None and motion.get("area") is None:
            t = np.asarray(mesh.triangles, float)
            c = np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0])
            if not 0.5 * float(np.abs(c @ d).sum()) > 0:
                raise refuse("area", f"mesh {mesh.id!r} has no area across the direction "
                                     f"{motion.get('direction')}: target_pressure needs area = "
                                     "... [m^2]")

    def _validate_electrodes(self, ids) -> list[Mesh]:
        """[enable_electrical_conductivity] meshes: known ids, none twice, not just one, at least
        one voltage electrode among them. Returns the electrode meshes."""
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
        if len(c.meshes) == 1:  # none: an effective-conductivity cell (require_electrodes)
            self.require_electrodes()
        electrodes = self.electrodes()
        if electrodes and not any(m.kind == "voltage" for m in electrodes):
            raise self._err(
                f"[{tab}] meshes {c.meshes}: no electrode has a voltage; the potentials have no "
                "reference. Give at least one mesh `voltage = ...` (e.g. the floor at 0 V)",
                table=tab, index=None, key="meshes", value=c.meshes)
        return electrodes

    def _validate_conductivity_keys(self, names):
        """particle_group ('all' or known materials; one name becomes a list),
        hypre_convergence_tolerance in (0, 1), contact_area overlap | hertz."""
        c = self.conductivity
        tab = "enable_electrical_conductivity"
        if c.particle_group != "all":
            if isinstance(c.particle_group, str):
                c.particle_group = [c.particle_group]
            if not (isinstance(c.particle_group, list)
                    and all(isinstance(s, str) for s in c.particle_group)):
                raise self._err(f"[{tab}] particle_group must be 'all' or a list of material "
                                f"names, got {c.particle_group!r}", table=tab, index=None,
                                key="particle_group", value=c.particle_group)
            if not c.particle_group:
                # no sphere would conduct: the first electrode would then be blamed for
                # touching none
                raise self._err(f"[{tab}] particle_group = []: no material conducts, so no "
                                "current can flow; name the conducting materials or give 'all'",
                                table=tab, index=None, key="particle_group", value=[])
            for name in c.particle_group:
                self._need_material(name, names, tab, None, "particle_group")
            # (a group no sphere is made of is a bed that does not conduct, as a mixture sweep's
            # phi = 0 is: an open bed, not an error)
        if not 0.0 < c.hypre_convergence_tolerance < 1.0:
            raise self._err(f"[{tab}] hypre_convergence_tolerance must lie in (0, 1) (an error "
                            f"estimate relative to the voltage span), got "
                            f"{c.hypre_convergence_tolerance!r}", table=tab, index=None,
                            key="hypre_convergence_tolerance",
                            value=c.hypre_convergence_tolerance)
        if c.contact_area not in ("overlap", "hertz"):
            raise self._err(f"[{tab}] contact_area must be 'overlap' or 'hertz', got "
                            f"{c.contact_area!r}", table=tab, index=None, key="contact_area",
                            value=c.contact_area)

    def _validate_heating_prefactors(self, grains, electrodes):
        """With enable_electric_heating: electricHeatingPrefactor (beta) on every pair that can
        carry current."""
        if not self.conductivity.enable_electric_heating:
            return
        # only pairs that can carry current need beta: conducting particles with each other or
        # with an electrode (a pair with an insulator, or of two meshes, makes no heat)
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

    def _validate_material_values(self, conducting):
        """Each [[material]]: a resistivity when it conducts, positive quantities in the scene's
        range, youngsModulusOriginal with what the area correction needs, poissonsRatio in
        (-1, 0.5)."""
        for k, m in enumerate(self.materials):
            if (m.name in conducting and m.specificElectricalResistance is None
                    and m.resistivityTable is None):
                raise self._err(f"material {m.name!r} conducts but has no "
                                "specificElectricalResistance [Ohm m]", table="material", index=k,
                                key="specificElectricalResistance", value=None)
            for key in ("specificElectricalResistance", "youngsModulus", "youngsModulusOriginal",
                        "density", "thermalConductivity", "thermalCapacity"):
                v = getattr(m, key)
                if v is not None and not (math.isfinite(v) and v > 0):
                    raise self._err(f"material {m.name!r} {key} must be a finite number > 0, got "
                                    f"{v!r}", table="material", index=k, key=key, value=v)
                if v is not None and not schema.POSITIVE_MIN <= v <= schema.MAGNITUDE_MAX:
                    raise self._err(f"material {m.name!r} {key} = {v!r} lies outside "
                                    f"{schema.POSITIVE_MIN:g} .. {schema.MAGNITUDE_MAX:g}, the "
                                    "range of a positive quantity in a scene (SI units)",
                                    table="material", index=k, key=key, value=v)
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

    def _validate_restitution(self):
        """coefficientRestitution of each [[material_interaction]] in (0, 1]."""
        for k, it in enumerate(self.interactions):
            e = it.coefficientRestitution
            if e is not None and not 0.0 < e <= 1.0:
                raise self._err(f"[[material_interaction]] #{k + 1} coefficientRestitution must "
                                f"lie in (0, 1], got {e!r}", table="material_interaction",
                                index=k, key="coefficientRestitution", value=e)

    def _validate_resistivity_laws(self, conducting, electrodes, grains):
        """rho(T) keys (materials.py) of the `conducting` materials (grains: those of the
        conducting spheres, electrodes' besides): a coefficient with specificElectricalResistance,
        a table instead of it (strictly increasing T > 0, rho in the positive range), rho(T) > 0 at the
        initial and bath temperatures; filmResistance and the contact law (Holm has no wire
        length); resistivity_tolerance in (0, 0.5]."""
        c = self.conductivity
        tab = "enable_electrical_conductivity"
        if c.contact_resistance_model not in ("wire", "holm"):
            raise self._err(f"[{tab}] contact_resistance_model must be 'wire' or 'holm', got "
                            f"{c.contact_resistance_model!r}", table=tab, index=None,
                            key="contact_resistance_model", value=c.contact_resistance_model,
                            hint=closest(str(c.contact_resistance_model), ["wire", "holm"]))
        if c.contact_resistance_model == "holm" and c.use_central_distance:
            raise self._err(f"[{tab}] use_central_distance = yes sets the wire length of the "
                            "wire law; the Holm law has no wire length (R = rho/(2a)): set "
                            "use_central_distance = no or contact_resistance_model = 'wire'",
                            table=tab, index=None, key="use_central_distance", value=True)
        tol = c.resistivity_tolerance
        if not (isinstance(tol, (int, float)) and 0.0 < tol <= 0.5):
            raise self._err(f"[{tab}] resistivity_tolerance must lie in (0, 0.5], got {tol!r}",
                            table=tab, index=None, key="resistivity_tolerance", value=tol)
        if not (isinstance(c.runaway_temperature, (int, float)) and c.runaway_temperature > 0):
            raise self._err(f"[{tab}] runaway_temperature must be > 0 [K], got "
                            f"{c.runaway_temperature!r}", table=tab, index=None,
                            key="runaway_temperature", value=c.runaway_temperature)
        for k, it in enumerate(self.interactions):
            f = it.filmResistance
            if f is None:
                continue
            if not (math.isfinite(f) and 0.0 <= f <= schema.MAGNITUDE_MAX):
                raise self._err(f"[[material_interaction]] #{k + 1} filmResistance must be a "
                                f"finite number >= 0 [Ohm m^2], got {f!r}",
                                table="material_interaction", index=k, key="filmResistance",
                                value=f)
            if c.contact_resistance_model != "holm" and f > 0.0:
                raise self._err(f"[[material_interaction]] #{k + 1} filmResistance = {f!r} Ohm "
                                "m^2 belongs to the Holm law, but contact_resistance_model is "
                                f"{c.contact_resistance_model!r}", table="material_interaction",
                                index=k, key="filmResistance", value=f,
                                hint="set contact_resistance_model = 'holm' in "
                                f"[{tab}], or remove filmResistance")
        T_init = (self.heat_transfer or {}).get("initial_temperature")
        for k, m in enumerate(self.materials):
            def err(msg, key, m=m, k=k):
                return self._err(f"material {m.name!r} {key}: {msg}", table="material", index=k,
                                 key=key, value=getattr(m, key))

            a = m.temperatureCoefficientOfResistivity
            if a is not None and not (math.isfinite(a) and abs(a) <= 1.0):
                raise err(f"must be a finite number in [-1, 1] [1/K], got {a!r}",
                          "temperatureCoefficientOfResistivity")
            T0 = m.referenceTemperature
            if T0 is not None and not (math.isfinite(T0) and 0.0 < T0 <= schema.MAGNITUDE_MAX):
                raise err(f"must be a finite temperature > 0 [K], got {T0!r}",
                          "referenceTemperature")
            table = m.resistivityTable
            if table is not None:
                if m.specificElectricalResistance is not None or a is not None:
                    other = ("specificElectricalResistance" if m.specificElectricalResistance
                             is not None else "temperatureCoefficientOfResistivity")
                    raise err(f"gives the resistivity, and so does {other}: give one of them "
                              "(the table holds rho at every temperature)", "resistivityTable")
                t = np.asarray(table, float)
                if t.ndim != 2 or t.shape[1] != 2 or len(t) < 2:
                    raise err("must be a list of at least two [T, rho] pairs",
                              "resistivityTable")
                if not (np.isfinite(t).all() and (t[:, 0] > 0).all()
                        and (np.diff(t[:, 0]) > 0).all()):
                    raise err(f"temperatures must be finite, > 0 K and strictly increasing, got "
                              f"{t[:, 0].tolist()}", "resistivityTable")
                if not ((t[:, 1] >= schema.POSITIVE_MIN) & (t[:, 1] <= schema.MAGNITUDE_MAX)
                        ).all():
                    raise err(f"resistivities must lie in {schema.POSITIVE_MIN:g} .. "
                              f"{schema.MAGNITUDE_MAX:g} Ohm m, got {t[:, 1].tolist()}",
                              "resistivityTable")
            if m.name not in conducting:
                continue
            if table is None and not a:
                continue
            # the range on which rho(T) > 0 (materials.ResistivityLaw.range, which scene/ may not
            # import): a table's ends, a linear law's zero T0 - 1/a
            T_ref = T0 if T0 is not None else schema.REFERENCE_TEMPERATURE
            if table is not None:
                lo, hi = float(table[0][0]), float(table[-1][0])
            else:
                lo, hi = (T_ref - 1.0 / a, math.inf) if a > 0 else (-math.inf, T_ref - 1.0 / a)
            key = "resistivityTable" if table is not None else \
                "temperatureCoefficientOfResistivity"
            temps = []
            if T_init is not None and m.name in grains:
                temps.append(("initial_temperature", float(T_init)))
            for mesh in electrodes:
                if mesh.material == m.name and mesh.temperature is not None:
                    temps.append((f"mesh {mesh.id!r} temperature", float(mesh.temperature)))
            if table is not None and not any(mesh.material == m.name and mesh.temperature
                                             is not None for mesh in electrodes) \
                    and any(mesh.material == m.name for mesh in electrodes):
                temps.append(("referenceTemperature", T_ref))
            for what, T in temps:
                if not (lo <= T <= hi if table is not None else lo < T < hi):
                    raise err(f"gives no resistivity at the {what} {T!r} K (rho(T) > 0 holds on "
                              f"{lo:.6g} .. {hi:.6g} K)", key)

    def _validate_budget(self):
        """Refuse a run that cannot finish or whose outputs no disk holds: more DEM steps than
        STEP_BUDGET, more probes rows than ROW_BUDGET, more VTK frames or restart files than
        FRAME_BUDGET."""
        s = self.simulation
        end = s["duration"]

        def refuse(key, value, n, what, budget):
            default = {"output_interval": " (the default: duration / 100)",
                       "vtk_interval": " (the default: 10 output intervals)"}.get(key, "")
            if s.get(key) is not None:
                default = ""
            return self._err(f"[simulation] {key} = {value!r} s{default}: duration = {end!r} s "
                             f"needs {n:.3g} {what}, beyond the budget of {budget:.3g}; raise {key} "
                             "or shorten duration", table="simulation", index=None, key=key,
                             value=value)

        # the intervals as the run loop schedules them (simulation.run_loop.schedule_of):
        # output_interval default duration / 100, vtk_interval default 10 output intervals
        dt_out = s.get("output_interval") or end / 100.0
        vtk = s.get("vtk_interval") or 10.0 * dt_out
        for key, v, what, budget, on in (
                ("output_interval", dt_out, "probes rows", ROW_BUDGET, True),
                ("vtk_interval", vtk, "VTK frames", FRAME_BUDGET,
                 s.get("vtk", _SIM["vtk"].default)),
                ("restart_interval", s.get("restart_interval"), "restart files", FRAME_BUDGET,
                 True)):
            if on and v is not None and end / v > budget:
                raise refuse(key, v, end / v, what, budget)
        if self.frozen or not len(self.particles.radius):
            return
        dt = s.get("timestep")
        if dt is not None:
            if end > 0 and dt > end:  # no DEM step at all: a frozen bed presented as a result
                raise self._err(f"[simulation] timestep = {dt!r} s is longer than duration = "
                                f"{end!r} s: the bed would take no DEM step; use a timestep "
                                "below the duration, or \"auto\"", table="simulation",
                                index=None, key="timestep", value=dt)
            if end / dt > STEP_BUDGET:
                raise refuse("timestep", dt, end / dt, "DEM steps", STEP_BUDGET)
            return
        # "auto": dt <= timestep_fraction x the smallest Rayleigh time (dem.timestep), so this
        # count is a lower bound of the steps the run takes
        tr = self._rayleigh_time_min()
        frac = s.get("timestep_fraction") or _SIM["timestep_fraction"].default
        if tr is not None and end / (frac * tr) > STEP_BUDGET:
            n = end / (frac * tr)
            raise self._err(f"[simulation] duration = {end!r} s needs at least {n:.3g} DEM steps "
                            f"(timestep = \"auto\": {frac:g} x the Rayleigh "
                            f"time {tr:.3g} s), beyond the budget of {STEP_BUDGET:.3g}; shorten "
                            "duration", table="simulation", index=None, key="duration", value=end)

    def _rayleigh_time_min(self) -> float | None:
        """Smallest Rayleigh time [s] of the spheres (the formula of dem.timestep), None when a
        material lacks density, youngsModulus or poissonsRatio (the DEM reports that)."""
        r = np.asarray(self.particles.radius, float)
        mats = np.asarray(self.particles.material, dtype=object)
        best = None
        for m in self.materials:
            if m.density is None or m.youngsModulus is None or m.poissonsRatio is None:
                continue
            sel = mats == m.name
            if not sel.any():
                continue
            G = m.youngsModulus / (2.0 * (1.0 + m.poissonsRatio))
            t = math.pi * float(r[sel].min()) * math.sqrt(m.density / G) / (
                0.1631 * m.poissonsRatio + 0.8766)
            best = t if best is None else min(best, t)
        return best

    def _validate_modify(self, k, m, ids):
        """A [[modify]] (the seed's modify_command): its mesh exists and keeps its electrode kind."""
        def err(msg, key):
            return self._err(f"[[modify]] #{k + 1} at t = {m['time']} s: {msg}", table="modify",
                             index=k, key=key, value=m.get(key))

        end = self.simulation["duration"] if self.simulation is not None else None
        if end is not None and m["time"] > end:
            raise err(f"time is after the end of the run (duration = {end!r} s): it would never "
                      "apply", "time")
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
                m["motion"] = schema.check_table(
                    m["motion"], schema.MOTION, table="modify.motion", index=None,
                    src=self.source_text, within=(f"[[modify]] #{k + 1} motion", "modify", k,
                                                  "motion"))
                self._validate_motion(m["motion"], mesh, f"[[modify]] #{k + 1} at t = "
                                      f"{m['time']} s", "modify", k)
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
        bad = np.flatnonzero((r < RADIUS_MIN) | (r > LENGTH_MAX))
        if len(bad):
            raise SceneError(f"particle {bad[0]}: radius {float(r[bad[0]])!r} m lies outside "
                             f"{RADIUS_MIN:g} .. {LENGTH_MAX:g} m, the range of a sphere radius",
                             key="radius", value=float(r[bad[0]]), file=where,
                             line=p.line_of(int(bad[0])))
        bad = np.flatnonzero(np.abs(x).max(axis=1) > LENGTH_MAX) if len(x) else []
        if len(bad):
            k = int(bad[0])
            raise SceneError(f"particle {k}: position {x[k].tolist()} m is beyond the limit "
                             f"|x| <= {LENGTH_MAX:g} m of a coordinate", key="x",
                             value=x[k].tolist(), file=where, line=p.line_of(k))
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
        self._validate_nested(x, r, where)

    def _validate_box(self):
        """[particles] periodic, box_lo, box_hi: both corners for a periodic axis, hi > lo and
        sides of at least two sphere diameters (geometry.periodic.check_box); a moving scene
        gives its box in [simulation], where the DEM reads it."""
        b = self.box
        if b is None or not any(b["periodic"]):
            return
        for key in ("box_lo", "box_hi"):
            if b.get(key) is None:
                raise self._err(f"[particles] periodic = {list(b['periodic'])} needs box_lo and "
                                f"box_hi [m], the corners of the periodic box", table="particles",
                                index=None, key=key, value=None)
        if not self.is_static:
            raise self._err("[particles] periodic: a moving scene's periodic box is the DEM's: "
                            "give periodic, box_lo and box_hi in [simulation]",
                            table="particles", index=None, key="periodic",
                            value=list(b["periodic"]))
        from granucond_fmu.geometry.periodic import check_box

        r = np.asarray(self.particles.radius, float)
        try:
            check_box(b["box_lo"], b["box_hi"], b["periodic"], 2.0 * float(r.max()) if len(r)
                      else 0.0)
        except SceneError as e:
            raise self._err(f"[particles] {e.args[0] if e.args else e}", table="particles",
                            index=None, key="box_hi", value=list(b["box_hi"])) from None

    def _validate_dem_box(self):
        """[simulation] periodic, box_lo, box_hi of a moving scene: both corners for a periodic
        axis, hi > lo, and each periodic side at least twice the DEM's pair reach 2 r_max + skin
        (the built-in engine's Verlet list meets no two images of a sphere; skin: the setting, or
        0.2 of the mean radius, its default), refused here at the key rather than by the DEM
        without a place."""
        s = self.simulation
        if s is None or self.is_static or not any(s.get("periodic") or ()):
            return
        per = [bool(v) for v in s["periodic"]]
        for key in ("box_lo", "box_hi"):
            if s.get(key) is None:
                raise self._err(f"[simulation] periodic = {str(per).lower()} needs box_lo and "
                                "box_hi [m], the corners of the periodic box", table="simulation",
                                index=None, key=key if s.get("box_lo") is not None else "periodic",
                                value=None)
        lo, hi = np.asarray(s["box_lo"], float), np.asarray(s["box_hi"], float)
        bad = np.flatnonzero(~(hi > lo))
        if len(bad):
            a = int(bad[0])
            raise self._err(f"[simulation] box_hi must exceed box_lo on every axis: along "
                            f"{'xyz'[a]} box_lo = {float(lo[a])!r}, box_hi = {float(hi[a])!r} m",
                            table="simulation", index=None, key="box_hi", value=hi.tolist())
        r = np.asarray(self.particles.radius, float)
        if not len(r) or s.get("engine", _SIM["engine"].default) != "granucond":
            return  # LAMMPS keeps ghost images of its own: its box is its to check
        skin = s.get("skin") or 0.2 * float(r.mean())
        reach = 2.0 * float(r.max()) + skin
        side = hi - lo
        short = np.flatnonzero(np.asarray(per) & ~(side >= 2.0 * reach))
        if len(short):
            a = int(short[0])
            raise self._err(f"[simulation] box: the periodic side along {'xyz'[a]} is "
                            f"{side[a]:.6g} m, less than twice the DEM's pair reach 2 r_max + "
                            f"skin = {reach:.6g} m (no pair may meet two images of a sphere); "
                            "widen the box", table="simulation", index=None, key="box_hi",
                            value=hi.tolist())

    def _validate_nested(self, x, r, where):
        """Refuse two spheres of different bodies of which one lies inside the other (or that
        coincide): d <= |r_i - r_j|, or d <= 1e-6 (r_i + r_j). The contact laws have no normal
        (d = 0 divides by zero in the DEM) and no contact area for them; it is a fault of the
        packing (a row given twice, a sphere placed inside another), not a contact."""
        if len(r) < 2:
            return
        from scipy.spatial import cKDTree

        reach = max(float(r.max() - r.min()), 2e-6 * float(r.max()))
        pairs = cKDTree(x).query_pairs(reach, output_type="ndarray")
        if not len(pairs):
            return
        i, j = pairs[:, 0], pairs[:, 1]
        d = np.linalg.norm(x[i] - x[j], axis=1)
        bad = (d <= np.abs(r[i] - r[j])) | (d <= 1e-6 * (r[i] + r[j]))
        if self.particles.body is not None:
            b = np.asarray(self.particles.body)
            bad &= b[i] != b[j]  # spheres of one rigid body may overlap at will
        if not bad.any():
            return
        k = np.flatnonzero(bad)
        k = k[np.lexsort((j[k], i[k]))][0]
        a, c = int(i[k]), int(j[k])
        if r[c] > r[a]:
            a, c = c, a
        line = self.particles.line_of(c)
        lines = (f" (lines {self.particles.line_of(a)} and {line})" if line is not None
                 else "")
        what = ("coincides with" if d[k] <= 1e-6 * (r[a] + r[c]) and r[a] == r[c]
                else "lies inside")
        raise SceneError(f"particle {c} at {x[c].tolist()} m, r = {float(r[c])!r} m {what} "
                         f"particle {a} at {x[a].tolist()} m, r = {float(r[a])!r} m{lines} (centre "
                         f"distance "
                         f"{d[k]:.3g} m): a packing cannot hold one sphere inside another; "
                         "remove one of them", key="x", value=x[c].tolist(), file=where, line=line)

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
