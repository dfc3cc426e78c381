"""Typed keys of the scene file: each table is a dict of `Key`s; checking a table names the bad key,
its value and the line it stands on.

The key names follow the seed (Aspherix `enable_electrical_conductivity`, `material_properties`,
`material_interaction_properties`) verbatim, so that a scene reads like an Aspherix input.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from typing import Any, Callable

from granucond_fmu.errors import SceneError, closest

_MISSING = object()

# Limits of every number in a scene: float64 products of a few values inside them stay finite
# (a voltage of 1e300 times a conductance overflows to inf and reads as a 0 Ohm bed; a resistivity
# of 1e-300 gives conductances that overflow the solver).
MAGNITUDE_MAX = 1e20  # |number| <= 1e20 in SI units
POSITIVE_MIN = 1e-20  # a quantity that must be > 0 is >= 1e-20 in SI units
INT_MAX = 2 ** 63 - 1  # integers fit int64
REFERENCE_TEMPERATURE = 293.15  # [K]: referenceTemperature of a rho(T) law when not given


@dataclass(frozen=True)
class Key:
    """One key of a table: its kind, default (`_MISSING` = required) and a one-line meaning with unit."""

    kind: str  # float | positive | nonnegative | int | posint | bool | str | strlist | strpair | value
    default: Any = _MISSING
    doc: str = ""
    choices: tuple = ()
    limit: float | None = None  # largest value allowed (what a run can hold or finish), None: any
    path: bool = False  # a file path, relative to the scene file (scene.files finds and copies it)

    @property
    def required(self) -> bool:
        return self.default is _MISSING


def required(kind: str, doc: str = "", choices: tuple = ()) -> Key:
    return Key(kind, _MISSING, doc, choices)


class SourceText:
    """The text of a scene file, for finding the line of a key of the n-th [[table]] or of a [table]."""

    _header = re.compile(r"^\s*(\[\[?)\s*([A-Za-z0-9_.\-]+)\s*\]\]?")

    def __init__(self, text: str | None, file: str | None):
        self.lines = text.splitlines() if text else []
        self.file = file

    def line_of(self, table: str, index: int | None, key: str | None) -> int | None:
        """1-based line of `key` inside occurrence `index` of table `table` (None: a plain [table]);
        the table's header line when the key is absent; None when the text is unknown."""
        if not self.lines:
            return None
        seen = -1
        inside = False
        header_line = None
        key_re = re.compile(r"^\s*[\"']?" + re.escape(key) + r"[\"']?\s*=") if key else None
        for n, line in enumerate(self.lines, start=1):
            m = self._header.match(line)
            if m:
                if inside:
                    break
                if m.group(2) == table:
                    seen += 1
                    if index is None or seen == index:
                        inside, header_line = True, n
                continue
            if inside and key_re is not None and key_re.match(line):
                return n
        return header_line


class _Nested(SourceText):
    """The source of a table nested in key `sub` of occurrence `index` of [table] / [[table]]:
    a key's line in its own [table.sub] header table when written so (the header when the key
    is absent), else the line of `sub` (an inline table `sub = {...}` has no lines of its own),
    else the parent's header."""

    def __init__(self, src: SourceText, table: str, index: int | None, sub: str):
        super().__init__(None, src.file)
        self.lines, self.parent = src.lines, (table, index, sub)

    def line_of(self, table: str, index: int | None, key: str | None) -> int | None:
        parent, pindex, sub = self.parent
        fallback = SourceText.line_of(self, parent, pindex, sub)
        if not self.lines or key is None:
            return fallback
        key_re = re.compile(r"^\s*[\"']?" + re.escape(key) + r"[\"']?\s*=")
        seen, state, header = -1, None, None  # state: None before the parent, "parent", "sub"
        for n, line in enumerate(self.lines, start=1):
            m = self._header.match(line)
            if m:
                if m.group(2) == parent:
                    if state is not None:
                        break
                    seen += 1
                    state = "parent" if pindex is None or seen == pindex else None
                elif state is not None:
                    if m.group(2) != f"{parent}.{sub}":
                        break
                    state, header = "sub", n
                continue
            if state == "sub" and key_re.match(line):
                return n
        return header or fallback  # a key it lacks: the [table.sub] header, or the parent's


def nested_line_of(src: SourceText, table: str, index: int | None, sub: str,
                   key: str) -> int | None:
    """The line of `key` of the table nested in key `sub` of [table] / [[table]] #index+1 (its
    [table.sub] header table, or the line of `sub = {...}`); None without the text."""
    return _Nested(src, table, index, sub).line_of(table, index, key)


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _in_range(v: float, say, kind: str) -> float:
    """v unless it lies beyond the scene's number limits (MAGNITUDE_MAX, POSITIVE_MIN)."""
    if abs(v) > MAGNITUDE_MAX:
        raise say(f"{v!r} is beyond the limit |x| <= {MAGNITUDE_MAX:g} of a number in a scene "
                  "(SI units; larger values overflow float64 products)")
    if kind == "positive" and v < POSITIVE_MIN:
        raise say(f"{v!r} is below the limit {POSITIVE_MIN:g} of a positive quantity in a scene "
                  "(SI units; smaller values overflow float64 quotients)")
    return v


def _coerce(kind: str, v, say: Callable[[str], SceneError], choices: tuple,
            limit: float | None = None):
    if kind in ("float", "positive", "nonnegative"):
        if not _is_number(v):
            fix = "; write the number without quotes" if isinstance(v, str) else ""
            raise say(f"must be a number, got {type(v).__name__} {v!r}{fix}")
        if isinstance(v, int) and abs(v) > INT_MAX:
            raise say(f"{v!r} is beyond the limit |x| <= {MAGNITUDE_MAX:g} of a number in a scene")
        v = float(v)
        if not math.isfinite(v):
            raise say(f"must be a finite number, got {v!r}")
        if kind == "positive" and not v > 0.0:
            raise say(f"must be > 0, got {v!r}")
        if kind == "nonnegative" and v < 0.0:
            raise say(f"must be >= 0, got {v!r}")
        if limit is not None and v > limit:
            raise say(f"must be <= {limit:g}, got {v!r}")
        return _in_range(v, say, kind)
    if kind in ("int", "posint"):
        if isinstance(v, bool) or not isinstance(v, int):
            raise say(f"must be an integer, got {v!r}")
        if kind == "posint" and v <= 0:
            raise say(f"must be a positive integer, got {v!r}")
        if abs(v) > INT_MAX:
            raise say(f"{v!r} does not fit a 64-bit integer (|n| <= {INT_MAX})")
        if limit is not None and v > limit:
            raise say(f"must be <= {limit:g}, got {v!r} (the limit of what a run can hold)")
        return v
    if kind == "bool":
        # the seed writes yes/no; TOML writes true/false: both are accepted
        if isinstance(v, bool):
            return v
        if isinstance(v, str) and v.lower() in ("yes", "no"):
            return v.lower() == "yes"
        raise say(f"must be yes/no or true/false, got {v!r}")
    if kind == "str":
        if not isinstance(v, str) or not v:
            raise say(f"must be a non-empty string, got {v!r}")
        if choices and v not in choices:
            hint = closest(v, choices)
            raise say(f"must be one of {', '.join(map(repr, choices))}, got {v!r}"
                      + (f"; {hint}" if hint else ""))
        return v
    if kind == "strlist":
        if isinstance(v, str):
            v = [v]
        if not isinstance(v, list) or not all(isinstance(s, str) and s for s in v):
            raise say(f"must be a list of names, got {v!r}")
        return list(v)
    if kind in ("vec3", "vec2", "numlist"):
        want = {"vec3": 3, "vec2": 2}.get(kind)
        if not (isinstance(v, list) and all(_is_number(a) for a in v)
                and (want is None or len(v) == want) and len(v) > 0):
            what = f"a list of {want} numbers" if want else "a list of numbers"
            raise say(f"must be {what}, got {v!r}")
        if not all(math.isfinite(float(a)) for a in v):
            raise say(f"must hold finite numbers, got {v!r}")
        for a in v:
            _in_range(float(a), say, "float")
        return [float(a) for a in v]
    if kind == "numpairs":
        if not (isinstance(v, list) and len(v) >= 2 and all(
                isinstance(row, list) and len(row) == 2 and all(_is_number(a) for a in row)
                for row in v)):
            raise say(f"must be a list of at least two [x, y] pairs of numbers, got {v!r}")
        rows = [[float(a), float(b)] for a, b in v]
        for row in rows:
            for a in row:
                if not math.isfinite(a):
                    raise say(f"must hold finite numbers, got {v!r}")
                _in_range(a, say, "float")
        return rows
    if kind == "spheres":
        if not (isinstance(v, list) and len(v) >= 1 and all(
                isinstance(row, list) and len(row) == 4 and all(_is_number(a) for a in row)
                for row in v)):
            raise say(f"must be a list of [x, y, z, r] rows of numbers [m], got {v!r}")
        rows = [[float(a) for a in row] for row in v]
        for row in rows:
            for a in row:
                if not math.isfinite(a):
                    raise say(f"must hold finite numbers, got {v!r}")
                _in_range(a, say, "float")
            if not row[3] >= POSITIVE_MIN:
                raise say(f"a sphere radius must be > 0 [m], got {row[3]!r} in {row!r}")
        return rows
    if kind == "bool3":
        if not (isinstance(v, list) and len(v) == 3 and all(isinstance(a, bool) for a in v)):
            raise say(f"must be a list of three booleans, got {v!r}")
        return list(v)
    if kind == "auto_positive":
        if v == "auto":
            return None
        if not _is_number(v) or not math.isfinite(float(v)) or not float(v) > 0:
            raise say(f"must be \"auto\" or a number > 0, got {v!r}")
        return _in_range(float(v), say, "positive")
    if kind == "table":
        if not isinstance(v, dict):
            raise say(f"must be a table, got {v!r}")
        return v
    if kind == "strpair":
        if not (isinstance(v, list) and len(v) == 2 and all(isinstance(s, str) for s in v)):
            raise say(f"must be a list of two names, got {v!r}")
        return list(v)
    raise AssertionError(kind)


def check_table(raw: dict, keys: dict[str, Key], *, table: str, index: int | None,
                src: SourceText, within: tuple | None = None) -> dict:
    """Check one table against its keys: unknown keys (with the closest known name), missing required
    keys, types and ranges. Returns the table with defaults filled in. within: for a table that is
    the value of a key of another one (a mesh's motion), (label, parent table, its index, the
    key), e.g. ("[[mesh]] #2 'lid' motion", "mesh", 1, "motion"): errors name it and the line of
    the key in [mesh.motion] below [[mesh]] #2, or of `motion = {...}` (_Nested)."""
    label = f"[[{table}]] #{index + 1}" if index is not None else f"[{table}]"
    if within is not None:
        label = within[0]
        src = _Nested(src, *within[1:])
    if not isinstance(raw, dict):
        raise SceneError(f"{label} must be a table, got {raw!r}", key=table, value=raw,
                         file=src.file, line=src.line_of(table, index, None))
    out = {}
    for k, v in raw.items():
        if k not in keys:
            hint = closest(k, keys)
            raise SceneError(f"unknown key {k!r} (= {v!r}) in {label}", key=k, value=v,
                             file=src.file,
                             line=src.line_of(table, index, k),
                             hint=hint or "known keys: " + ", ".join(keys))
    for k, spec in keys.items():
        line = src.line_of(table, index, k)

        def say(msg, k=k, line=line):
            return SceneError(f"{label} {k}: {msg}", key=k, value=raw.get(k), file=src.file,
                              line=line)

        if k not in raw:
            if spec.required:
                raise SceneError(f"{label} misses the required key {k!r}"
                                 + (f" ({spec.doc})" if spec.doc else ""), key=k, value=None,
                                 file=src.file, line=src.line_of(table, index, None))
            out[k] = spec.default
            continue
        if spec.kind == "value":
            out[k] = raw[k]
            continue
        out[k] = _coerce(spec.kind, raw[k], say, spec.choices, spec.limit)
    return out


# --- the tables of the scene file ------------------------------------------------------------------

MATERIAL = {
    "name": required("str", "material name"),
    "density": Key("positive", None, "density [kg m^-3] (the DEM and heat transfer need it)"),
    "youngsModulus": Key("positive", None, "Young's modulus [Pa]"),
    "youngsModulusOriginal": Key("positive", None,
                                 "unsoftened Young's modulus [Pa], for the area correction"),
    "poissonsRatio": Key("float", None, "Poisson's ratio [-]"),
    "specificElectricalResistance": Key("positive", None, "rho [Ohm m]"),
    "thermalConductivity": Key("positive", None, "k [W m^-1 K^-1]"),
    "thermalCapacity": Key("positive", None, "specific heat capacity c_p [J kg^-1 K^-1]"),
    "temperatureCoefficientOfResistivity": Key(
        "float", None, "a [K^-1]: rho(T) = rho (1 + a (T - referenceTemperature))"),
    "referenceTemperature": Key("positive", None,
                                "T0 [K] at which specificElectricalResistance holds (293.15)"),
    "resistivityTable": Key("numpairs", None,
                            "[[T, rho], ...] [K, Ohm m], T increasing, interpolated linearly"),
}

MATERIAL_INTERACTION = {
    "materials": required("strpair", "the two material names"),
    "contactResistancePrefactor": Key("positive", None, "alpha [-]"),
    "electricHeatingPrefactor": Key("nonnegative", None, "beta [-]"),
    "coefficientRestitution": Key("positive", None, "e [-], in (0, 1]", limit=1.0),
    "coefficientFriction": Key("nonnegative", None, "mu [-]"),
    "coefficientRollingFriction": Key("nonnegative", None, "rolling resistance mu_r [-]"),
    "filmResistance": Key("nonnegative", None,
                          "film resistivity [Ohm m^2] of the Holm law: R_film = film / (pi a^2)"),
}

MESH = {
    "id": required("str", "mesh id"),
    "file": Key("str", None, "STL file, relative to the scene file (or give type)", path=True),
    "type": Key("str", None, "generated primitive instead of a file", ("plate", "box", "cylinder")),
    "material": required("str", "material name"),
    "center": Key("numlist", None, "plate: centre (3) [m]; cylinder: axis (x, y) [m]"),
    "size": Key("vec2", None, "plate: edge lengths [m]"),
    "normal": Key("str", "z", "plate: normal axis", ("x", "y", "z")),
    "n": Key("posint", 1, "subdivisions per side [-] (cylinder: along its height)",
             limit=1000),
    "flip": Key("bool", False, "plate: normal towards -normal"),
    "lo": Key("vec3", None, "box: lower corner [m]"),
    "hi": Key("vec3", None, "box: upper corner [m]"),
    "open_top": Key("bool", False, "box without lid"),
    "radius": Key("positive", None, "cylinder radius [m]"),
    "z0": Key("float", None, "cylinder bottom [m]"),
    "z1": Key("float", None, "cylinder top [m]"),
    "segments": Key("posint", 48, "cylinder facets around its axis [-]", limit=4096),
    "caps": Key("bool", False, "cylinder with end caps"),
    "temperature": Key("positive", None, "heat bath temperature [K] (enable_heat_transfer)"),
    "motion": Key("table", None, "[mesh.motion]: how the mesh moves"),
    "voltage": Key("float", None, "voltage electrode [V]"),
    "current": Key("float", None, "current electrode, current into the bed [A]"),
    "scale": Key("positive", 1.0, "factor applied to the STL coordinates [m per file unit] "
                  "(0.001 for mm)"),
}

PARTICLES = {
    "file": Key("str", None, "CSV with header x,y,z,radius[,material][,body], or a LAMMPS / "
                "LIGGGHTS dump custom file (.dump, .lammpstrj, .gz) (or [[insertion]])",
                path=True),
    "format": Key("str", "auto", "file format: auto (a dump by its name or first line 'ITEM:'), "
                  "csv, lammps, liggghts", ("auto", "csv", "lammps", "liggghts")),
    "timestep": Key("int", None, "dump: the frame at this timestep [DEM steps of the dump]; "
                     "default the last frame"),
    "length_scale": Key("positive", None, "dump: metres per length unit of the file [m] (0.01 "
                        "for units cgs, 1e-6 micro); default 1 (units si)"),
    "radius_scale": Key("positive", 1.0, "dump: a further factor on the radii [-]"),
    "type_materials": Key("table", None, "dump: material of each atom type, {1 = \"copper\", "
                          "2 = \"glass\"}; default: material for every type"),
    "contacts": Key("str", None, "dump: a LAMMPS dump local file of the pairs (compute "
                    "pair/local + property/local patom1 patom2), used instead of the search",
                    path=True),
    "contact_columns": Key("strlist", None, "contacts: the columns holding id i, id j [and the "
                           "distance]; default patom1 patom2 (dump_modify colname)"),
    "material": Key("str", None, "default material of rows without a material column"),
    "frozen": Key("bool", False, "particles do not move: a static bed even with [simulation]"),
    "periodic": Key("bool3", [False, False, False],
                    "periodic axes of a static packing's box (a moving scene: [simulation])"),
    "box_lo": Key("vec3", None, "periodic box lower corner [m] of a static packing"),
    "box_hi": Key("vec3", None, "periodic box upper corner [m] of a static packing"),
}

MOTION = {
    "kind": required("str", "fixed | velocity | oscillation | servo | rotation",
                     ("fixed", "velocity", "oscillation", "servo", "rotation")),
    "velocity": Key("vec3", [0.0, 0.0, 0.0], "velocity [m/s] (rotation: of its centre)"),
    "direction": Key("vec3", [0.0, 0.0, -1.0], "oscillation axis / servo pressing direction [-] "
                     "(normalised)"),
    "amplitude": Key("nonnegative", 0.0, "oscillation amplitude [m]"),
    "frequency": Key("nonnegative", 0.0, "oscillation frequency [Hz]"),
    "phase": Key("float", 0.0, "oscillation phase [rad]"),
    "target_force": Key("positive", None, "servo target force [N]"),
    "target_pressure": Key("positive", None, "servo target pressure [Pa]"),
    "area": Key("positive", None, "servo area [m^2] (default: projected mesh area)"),
    "max_velocity": Key("positive", 0.01, "servo speed far from the target [m/s]"),
    "gain": Key("positive", 1.0, "servo gain [-]"),
    "axis": Key("vec3", [0.0, 0.0, 1.0], "rotation axis [-] (normalised; right-handed)"),
    "center": Key("vec3", None, "rotation: a point of the axis at the motion's start [m]"),
    "angular_velocity": Key("float", 0.0, "rotation: angular velocity about axis [rad/s]"),
    "start": Key("nonnegative", 0.0, "time [s] at which the motion starts"),
}

SIMULATION = {
    "duration": required("positive", "simulated time [s]"),
    "timestep": Key("auto_positive", None, "DEM time step [s] or \"auto\" (the default): "
                    "timestep_fraction x the smallest Rayleigh time, within the stable limit"),
    "timestep_fraction": Key("positive", 0.1, "auto step as a fraction of the Rayleigh time [-]"),
    "gravity": Key("vec3", [0.0, 0.0, -9.81], "[m s^-2]"),
    "seed": Key("int", 0, "random seed of insertions [-]"),
    "skin": Key("positive", None, "Verlet skin of the DEM [m]; default 0.2 of the mean radius"),
    "output_interval": Key("positive", None, "probes.csv interval [s]; default duration/100"),
    "vtk": Key("bool", True, "write VTK files for ParaView"),
    "vtk_interval": Key("positive", None, "VTK interval [s]; default 10 output intervals"),
    "restart_interval": Key("positive", None, "restart file interval [s]; default at the end"),
    "periodic": Key("bool3", [False, False, False], "periodic axes"),
    "box_lo": Key("vec3", None, "periodic box lower corner [m]"),
    "box_hi": Key("vec3", None, "periodic box upper corner [m]"),
    "tsuji": Key("str", "exact", "damping: exact restitution or LAMMPS's polynomial",
                 ("exact", "polynomial")),
    "engine": Key("str", "granucond", "DEM engine: GranuCond's own or LAMMPS (GRANULAR, through "
                  "its Python module; plate, box and cylinder meshes)", ("granucond", "lammps")),
}

INSERTION = {
    "region": required("str", "box | cylinder", ("box", "cylinder")),
    "lo": Key("vec3", None, "box lower corner [m]"),
    "hi": Key("vec3", None, "box upper corner [m]"),
    "center": Key("vec2", None, "cylinder axis (x, y) [m]"),
    "radius": Key("positive", None, "cylinder radius [m]"),
    "z0": Key("float", None, "cylinder bottom [m]"),
    "z1": Key("float", None, "cylinder top [m]"),
    "count": Key("posint", None, "number of spheres [-] (of bodies with template)"),
    "volume_fraction": Key("positive", None, "solid fraction of the region [-]"),
    "method": Key("str", "random", "random | lattice", ("random", "lattice")),
    "material": required("str", "material of the spheres"),
    "template": Key("str", None, "name of a [[template]]: insert rigid bodies of its spheres "
                    "(count and volume_fraction count bodies; random orientations; no radius "
                    "keys)"),
    "seed": Key("int", None, "default: [simulation] seed + index"),
    "gap": Key("nonnegative", 0.0, "lattice gap between spheres [m]"),
    "distribution": Key("str", "uniform", "radius distribution",
                        ("uniform", "normal", "lognormal", "discrete")),
    "radius_min": Key("positive", None, "[m]"),
    "radius_max": Key("positive", None, "[m]"),
    "mean": Key("positive", None, "normal: mean radius [m]"),
    "std": Key("nonnegative", None, "normal: standard deviation [m]"),
    "median": Key("positive", None, "lognormal: median radius [m]"),
    "sigma": Key("nonnegative", None, "lognormal: sigma of ln r [-]"),
    "values": Key("numlist", None, "discrete: radii [m]"),
    "weights": Key("numlist", None, "discrete: weights [-]"),
}

TEMPLATE = {
    "name": required("str", "template name, for [[insertion]] template"),
    "spheres": required("spheres", "member spheres [[x, y, z, r], ...] [m]: positions relative "
                        "to any origin, radii; one rigid body"),
    "material": Key("str", None, "material of the spheres; default the [[insertion]]'s"),
}

HEAT_TRANSFER = {
    "initial_temperature": Key("positive", 293.15, "[K]"),
    "interval": Key("posint", 1, "DEM steps per heat step [-] (explicit, stability-checked)"),
}

MODIFY = {
    "time": required("nonnegative", "when [s]"),
    "solve_system": Key("bool", None, "switch the electric solve on or off"),
    "mesh": Key("str", None, "mesh whose voltage / current / motion changes"),
    "voltage": Key("float", None, "new voltage [V]"),
    "current": Key("float", None, "new current [A]"),
    "motion": Key("table", None, "new motion of the mesh (keys of [mesh.motion])"),
}

# The vocabulary of the `solver` key: "auto" and the solvers of solvers.registry.SOLVERS, in its
# order. The scene is read before anything is solved, so it declares the names (the registry may
# not import the scene); tests/solvers/test_registry.py holds the two lists equal.
SOLVERS = ("auto", "direct", "cg_jacobi", "cg_amg", "petsc")

ELECTRICAL_CONDUCTIVITY = {
    "id": Key("str", "conductivity", "command id"),
    "meshes": required("strlist", "electrode meshes"),
    "particle_group": Key("value", "all", "'all' or a list of conducting material names"),
    "enable_electric_heating": Key("bool", False, "Joule heat of the contacts [W] (needs "
                                   "electricHeatingPrefactor of every conducting pair)"),
    "use_heat_conduction_area": Key("bool", True, "contact areas [m^2] of the overlap corrected "
                                    "by (Y*/Y*_orig)^(2/3) (youngsModulusOriginal), as LIGGGHTS"),
    "use_central_distance": Key("bool", False, "wire length l_c [m] of the wire law: the centre "
                                "distance (yes) or the contact radius (no)"),
    "solve_system": Key("bool", True, "solve the network for potentials [V] and currents [A] "
                        "(a [[modify]] switches it)"),
    "skin_distance": Key("positive", None, "a run re-solves the network when a sphere has moved "
                         "this far [m] since the last solve; default half of the smallest "
                         "radius"),
    "conductance_tolerance": Key("positive", 1e-3, "a moving bed re-solves the network when a "
                                 "contact's conductance has changed by this much (relative) "
                                 "since the last solve, checked every 50 DEM steps [-]",
                                 limit=0.5),
    "verbose": Key("bool", False, "a line per solve on stderr: method, iterations, residual, "
                   "error estimate, current balance, time [s]"),
    "hypre_max_iterations": Key("posint", 10000, "iteration limit of the iterative solvers [-]"),
    "hypre_convergence_tolerance": Key("positive", 1e-7,
                                       "error estimate of the potentials / voltage span [-], in "
                                       "(0, 1)"),
    "hypre_full_output": Key("bool", False, "with verbose: every iteration's max|z| / voltage "
                             "span [-]"),
    "contact_area": Key("str", "overlap", "contact area [m^2]: the overlap circle, or Hertz "
                        "pi R* delta", ("overlap", "hertz")),
    "solver": Key("str", "auto", "solver of the network: auto (direct while cheap, cg_amg "
                  "beyond), direct, CG with Jacobi or AMG, petsc (the `mpi` extra)", SOLVERS),
    "contact_resistance_model": Key("str", "wire", "wire: alpha l_c rho / A; holm: constriction "
                                    "rho/(2a) + film/(pi a^2)", ("wire", "holm")),
    "resistivity_tolerance": Key("positive", 1e-3, "relative change of a sphere's rho(T) that "
                                 "re-solves the network [-]", limit=0.5),
    "runaway_temperature": Key("positive", 1e4, "a sphere temperature [K] beyond which a run "
                               "with rho(T) stops as a thermal runaway"),
}

CALCULATE = {
    "id": required("str", "probe name: its key among the results' probes"),
    "type": required("str", "voltage [V] of probes against ground, electric_current [A] from "
                     "mesh into the bed, electric_resistance [Ohm] between two meshes",
                     ("voltage", "electric_current", "electric_resistance")),
    "probes": Key("strlist", None, "meshes whose voltage is measured (type voltage)"),
    "ground": Key("str", None, "reference mesh (type voltage)"),
    "mesh": Key("str", None, "mesh (type electric_current)"),
    "meshes": Key("strlist", None, "two meshes (type electric_resistance)"),
}

TABLES = {
    "material": ("array", MATERIAL),
    "material_interaction": ("array", MATERIAL_INTERACTION),
    "mesh": ("array", MESH),
    "particles": ("table", PARTICLES),
    "enable_electrical_conductivity": ("table", ELECTRICAL_CONDUCTIVITY),
    "calculate": ("array", CALCULATE),
    "simulation": ("table", SIMULATION),
    "insertion": ("array", INSERTION),
    "template": ("array", TEMPLATE),
    "enable_heat_transfer": ("table", HEAT_TRANSFER),
    "modify": ("array", MODIFY),
}
