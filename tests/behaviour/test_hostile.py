"""Hostile and broken input (issue 10, section 5): each case runs the CLI (`solve`, `run`,
`netlist`) in-process on a scene that is malformed, overflows float64 or cannot finish, and
asserts that it is refused: exit code 2, one line on stderr that starts `granucond: error:` and
names the file:line (where the scene is a file), the key and the value; no traceback, no hang (an
alarm stops a case after 120 s), nothing with NaN/inf written, what was written before kept.

The scenes are three copper spheres stacked between two generated plates (the lid touches the top
sphere), so a case costs a scene load and at most a few DEM steps.
"""

from __future__ import annotations

import csv
import errno
import math
import os
import signal
import struct
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from granucond_fmu.cli import main

BASE = """\
[[material]]
name = "copper"
density = 8900.0
youngsModulus = 1.1e9
poissonsRatio = 0.34
specificElectricalResistance = 1.7e-8

[[material_interaction]]
materials = ["copper", "copper"]
contactResistancePrefactor = 1.0
coefficientRestitution = 0.5
coefficientFriction = 0.5

[[mesh]]
id = "floor"
type = "plate"
center = [0.0, 0.0, 0.0]
size = [0.004, 0.004]
material = "copper"
voltage = 0.0

[[mesh]]
id = "lid"
type = "plate"
center = [0.0, 0.0, 0.002996]
size = [0.004, 0.004]
flip = true
material = "copper"
voltage = 1.0

[particles]
file = "particles.csv"
material = "copper"

[enable_electrical_conductivity]
meshes = ["floor", "lid"]
"""
# a run of 1e-4 s: ~130 DEM steps of the auto step, 11 probes rows
DYN = BASE + """
[simulation]
duration = 1e-4
output_interval = 1e-5
vtk = false
"""
CSV = "x,y,z,radius\n0,0,0.000499,0.0005\n0,0,0.001498,0.0005\n0,0,0.002497,0.0005\n"
NO_PARTICLES = BASE.replace('[particles]\nfile = "particles.csv"\nmaterial = "copper"\n', "")
INSERT = """
[[insertion]]
region = "box"
lo = [-0.002, -0.002, 0.0]
hi = [0.002, 0.002, 0.003]
material = "copper"
radius_min = 0.0001
radius_max = 0.0001
"""
MESH_FILE = BASE.replace('type = "plate"\ncenter = [0.0, 0.0, 0.0]\nsize = [0.004, 0.004]',
                         'file = "floor.stl"', 1)
COND = 'meshes = ["floor", "lid"]'


def stl_binary(*triangles, count=None) -> bytes:
    """A binary STL of triangles (each 9 numbers); count: the header's count (default: len)."""
    body = b"".join(struct.pack("<12fH", 0, 0, 1, *t, 0) for t in triangles)
    return b"granucond test".ljust(80) + struct.pack("<I", len(triangles) if count is None
                                                     else count) + body


GOOD_TRI = (-1, -1, 0, 1, -1, 0, 0, 1, 0)
FLAT_TRI = (-1e-3, 0, 0, 0, 0, 0, 1e-3, 0, 0)  # three points on a line: zero area


def sub(text, old, new):
    assert old in text, old
    return text.replace(old, new, 1)


def motion(kind_lines: str) -> str:
    """The dynamic scene with a [mesh.motion] table on the lid."""
    return sub(DYN, "voltage = 1.0\n", "voltage = 1.0\n[mesh.motion]\n" + kind_lines + "\n")


# (id, command, scene text, particles CSV, extra files, words the line must hold, line marker)
# line marker: the expected file:line is the line of the last occurrence of the marker in that file;
# None: no line (a message about the whole file or a command-line value)
CASES = [
    # --- particles that cannot be a packing ---------------------------------------------------
    ("identical_spheres", "solve", BASE, CSV + "0,0,0.001498,0.0005\n", {},
     ["particle 3", "coincides with particle 1", "[0.0, 0.0, 0.001498]", "lines 3 and 5"],
     ("particles.csv", "0,0,0.001498,0.0005")),
    ("sphere_inside_another", "solve", BASE, CSV + "0,0,0.0016,0.0002\n", {},
     ["particle 3", "lies inside particle 1", "r = 0.0002"], ("particles.csv", "0,0,0.0016")),
    ("identical_spheres_dem", "run", DYN, CSV + "0,0,0.001498,0.0005\n", {},
     ["coincides with particle 1"], ("particles.csv", "0,0,0.001498,0.0005")),
    ("concentric_spheres_dem", "run", DYN, CSV + "0,0,0.001498,0.0002\n", {},
     ["lies inside particle 1", "centre distance 0 m"], ("particles.csv", "0,0,0.001498,0.0002")),
    ("identical_spheres_netlist", "netlist", BASE, CSV + "0,0,0.000499,0.0005\n", {},
     ["coincides with particle 0"], ("particles.csv", "0,0,0.000499,0.0005")),
    ("body_beyond_int64", "solve", BASE,
     "x,y,z,radius,body\n0,0,0.000499,0.0005,1\n0,0,0.001498,0.0005,99999999999999999999\n", {},
     ["column 'body'", "99999999999999999999", "64-bit"], ("particles.csv", "0,0,0.001498")),
    ("coordinates_1e10", "solve", BASE,
     "x,y,z,radius\n0,0,499000,0.0005\n0,0,1e10,0.0005\n", {},
     ["particle 1", "1e+06 m", "10000000000.0"], ("particles.csv", "0,0,1e10")),
    ("radius_1e-300", "solve", BASE, CSV.replace("0.001498,0.0005", "0.001498,5e-304"), {},
     ["particle 1", "radius 5e-304", "1e-09"], ("particles.csv", "0,0,0.001498")),
    ("csv_nan", "solve", BASE, CSV.replace("0,0,0.001498", "0,nan,0.001498"), {},
     ["particle 1", "y is nan"], ("particles.csv", "0,nan")),
    ("csv_inf_radius", "solve", BASE, CSV.replace("0.001498,0.0005", "0.001498,inf"), {},
     ["radius is inf"], ("particles.csv", "0,0,0.001498")),
    ("csv_zero_radius", "solve", BASE, CSV.replace("0.001498,0.0005", "0.001498,0"), {},
     ["radius must be > 0", "0.0"], ("particles.csv", "0,0,0.001498")),
    ("csv_missing_column", "solve", BASE, "x,y,radius\n0,0,0.0005\n", {},
     ["misses the column 'z'", "x,y,radius"], ("particles.csv", "x,y,radius")),
    ("csv_text_in_number", "solve", BASE, CSV.replace("0.001498", "abc"), {},
     ["column 'z'", "'abc' is not a number"], ("particles.csv", "0,0,abc")),
    ("csv_duplicate_ids", "solve", BASE,
     "x,y,z,radius,id\n0,0,0.000499,0.0005,1\n0,0,0.001498,0.0005,1\n0,0,0.002497,0.0005,3\n",
     {}, ["column 'id'", "id 1 is given twice", "lines 2 and 3"],
     ("particles.csv", "0,0,0.001498")),
    ("csv_short_row", "solve", BASE, CSV + "0,0\n", {}, ["the row has 2 fields"],
     ("particles.csv", "0,0\n")),
    ("csv_empty", "solve", BASE, "", {}, ["particle file is empty"], None),
    ("csv_unknown_column", "solve", BASE, "x,y,z,radus\n0,0,0,1\n", {},
     ["unknown column 'radus'", "did you mean 'radius'"], ("particles.csv", "x,y,z,radus")),
    ("no_particles", "solve", NO_PARTICLES, CSV, {}, ["the scene has no particles"], None),
    # --- numbers that overflow or are not numbers ---------------------------------------------
    ("voltage_1e300", "solve", sub(BASE, "voltage = 1.0", "voltage = 1e300"), CSV, {},
     ["voltage", "1e+300", "|x| <= 1e+20"], ("scene.toml", "voltage = 1e300")),
    ("voltage_1e300_run", "run", sub(DYN, "voltage = 1.0", "voltage = 1e300"), CSV, {},
     ["voltage", "1e+300"], ("scene.toml", "voltage = 1e300")),
    ("voltage_1e300_netlist", "netlist", sub(BASE, "voltage = 1.0", "voltage = 1e300"), CSV, {},
     ["voltage", "1e+300"], ("scene.toml", "voltage = 1e300")),
    ("current_1e300", "solve", sub(BASE, "voltage = 1.0", "current = 1e300"), CSV, {},
     ["current", "1e+300"], ("scene.toml", "current = 1e300")),
    ("resistivity_1e-300", "solve",
     sub(BASE, "specificElectricalResistance = 1.7e-8", "specificElectricalResistance = 1e-300"),
     CSV, {}, ["specificElectricalResistance", "1e-300", "1e-20"],
     ("scene.toml", "specificElectricalResistance")),
    ("resistivity_1e300", "solve",
     sub(BASE, "specificElectricalResistance = 1.7e-8", "specificElectricalResistance = 1e300"),
     CSV, {}, ["specificElectricalResistance", "1e+300"],
     ("scene.toml", "specificElectricalResistance")),
    ("resistivity_negative", "solve",
     sub(BASE, "specificElectricalResistance = 1.7e-8", "specificElectricalResistance = -1.0"),
     CSV, {}, ["specificElectricalResistance", "must be > 0", "-1.0"],
     ("scene.toml", "specificElectricalResistance")),
    ("resistivity_zero", "solve",
     sub(BASE, "specificElectricalResistance = 1.7e-8", "specificElectricalResistance = 0.0"),
     CSV, {}, ["specificElectricalResistance", "must be > 0"],
     ("scene.toml", "specificElectricalResistance")),
    ("prefactor_1e-300", "solve",
     sub(BASE, "contactResistancePrefactor = 1.0", "contactResistancePrefactor = 1e-300"), CSV,
     {}, ["contactResistancePrefactor", "1e-300"], ("scene.toml", "contactResistancePrefactor")),
    ("plate_1e300", "solve",
     sub(BASE, "size = [0.004, 0.004]\nflip", "size = [1e300, 1e300]\nflip"),
     CSV, {}, ["size", "1e+300"], ("scene.toml", "size = [1e300")),
    ("gravity_1e300", "run", DYN + "gravity = [0.0, 0.0, -1e300]\n", CSV, {},
     ["[simulation] gravity", "-1e+300"], ("scene.toml", "gravity")),
    ("duration_1e300", "run", sub(DYN, "duration = 1e-4", "duration = 1e300"), CSV, {},
     ["duration", "1e+300"], ("scene.toml", "duration")),
    ("servo_max_velocity_1e300", "run",
     motion('kind = "servo"\ntarget_force = 1.0\nmax_velocity = 1e300'), CSV, {},
     ["max_velocity", "1e+300"], ("scene.toml", "max_velocity")),
    ("velocity_1e300", "run", motion('kind = "velocity"\nvelocity = [0.0, 0.0, -1e300]'), CSV, {},
     ["velocity", "-1e+300"], ("scene.toml", "velocity")),
    ("oscillation_1e300", "run",
     motion('kind = "oscillation"\namplitude = 1e300\nfrequency = 10.0'), CSV, {},
     ["amplitude", "1e+300"], ("scene.toml", "amplitude")),
    ("toml_nan_voltage", "solve", sub(BASE, "voltage = 1.0", "voltage = nan"), CSV, {},
     ["voltage", "finite", "nan"], ("scene.toml", "voltage = nan")),
    ("toml_inf_density", "solve", sub(BASE, "density = 8900.0", "density = inf"), CSV, {},
     ["density", "inf"], ("scene.toml", "density")),
    ("toml_nan_poisson", "solve", sub(BASE, "poissonsRatio = 0.34", "poissonsRatio = nan"), CSV,
     {}, ["poissonsRatio", "nan"], ("scene.toml", "poissonsRatio")),
    ("toml_inf_gravity", "run", DYN + "gravity = [0.0, 0.0, -inf]\n", CSV, {},
     ["gravity", "inf"], ("scene.toml", "gravity")),
    ("toml_nan_skin", "solve", sub(BASE, COND, COND + "\nskin_distance = nan"), CSV, {},
     ["skin_distance", "nan"], ("scene.toml", "skin_distance")),
    ("negative_density", "solve", sub(BASE, "density = 8900.0", "density = -1.0"), CSV, {},
     ["density", "must be > 0", "-1.0"], ("scene.toml", "density")),
    ("zero_youngs_modulus", "solve", sub(BASE, "youngsModulus = 1.1e9", "youngsModulus = 0.0"),
     CSV, {}, ["youngsModulus", "must be > 0"], ("scene.toml", "youngsModulus")),
    ("poisson_0.5", "solve", sub(BASE, "poissonsRatio = 0.34", "poissonsRatio = 0.5"), CSV, {},
     ["poissonsRatio", "(-1, 0.5)", "0.5"], ("scene.toml", "poissonsRatio")),
    ("poisson_-1", "solve", sub(BASE, "poissonsRatio = 0.34", "poissonsRatio = -1.0"), CSV, {},
     ["poissonsRatio", "-1.0"], ("scene.toml", "poissonsRatio")),
    ("restitution_0", "run",
     sub(DYN, "coefficientRestitution = 0.5", "coefficientRestitution = 0.0"),
     CSV, {}, ["coefficientRestitution", "must be > 0"], ("scene.toml", "coefficientRestitution")),
    ("restitution_1.5", "run",
     sub(DYN, "coefficientRestitution = 0.5", "coefficientRestitution = 1.5"), CSV, {},
     ["coefficientRestitution", "<= 1", "1.5"], ("scene.toml", "coefficientRestitution")),
    ("restitution_1.5_solve", "solve",
     sub(BASE, "coefficientRestitution = 0.5", "coefficientRestitution = 1.5"), CSV, {},
     ["coefficientRestitution", "1.5"], ("scene.toml", "coefficientRestitution")),
    ("friction_inf", "run", sub(DYN, "coefficientFriction = 0.5", "coefficientFriction = inf"),
     CSV, {}, ["coefficientFriction", "inf"], ("scene.toml", "coefficientFriction")),
    ("seed_beyond_int64", "run", DYN + "seed = 99999999999999999999\n", CSV, {},
     ["seed", "99999999999999999999", "64-bit"], ("scene.toml", "seed")),
    ("plate_subdivisions_1e9", "solve", sub(BASE, "flip = true", "flip = true\nn = 1000000000"),
     CSV, {}, ["n", "<= 1000", "1000000000"], ("scene.toml", "n = 1000000000")),
    # --- meshes ---------------------------------------------------------------------------------
    ("mesh_file_missing", "solve", MESH_FILE, CSV, {}, ["mesh file not found", "floor.stl"],
     ("scene.toml", 'file = "floor.stl"')),
    ("mesh_not_stl", "solve", MESH_FILE, CSV, {"floor.stl": b"hello, not a mesh\n"},
     ["not an STL file", "floor.stl"], None),
    ("mesh_empty_file", "solve", MESH_FILE, CSV, {"floor.stl": b""}, ["not an STL file", "0 bytes"],
     None),
    ("mesh_stl_no_triangles", "solve", MESH_FILE, CSV, {"floor.stl": stl_binary()},
     ["no triangles"], None),
    ("mesh_ascii_nan_vertex", "solve", MESH_FILE, CSV,
     {"floor.stl": b"solid a\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex nan 0 0\n"
                   b"vertex 0 1 0\nendloop\nendfacet\nendsolid a\n"},
     ["non-finite vertex", "floor.stl:5"], None),
    ("mesh_binary_nan_vertex", "solve", MESH_FILE, CSV,
     {"floor.stl": stl_binary((math.nan, -1, 0, 1, -1, 0, 0, 1, 0))},
     ["non-finite coordinate in triangle 0"], None),
    ("mesh_binary_truncated", "solve", MESH_FILE, CSV, {"floor.stl": stl_binary(GOOD_TRI, count=2)},
     ["truncated binary STL", "2 triangles", "134 bytes"], None),
    ("mesh_zero_area_triangles", "solve", MESH_FILE, CSV,
     {"floor.stl": stl_binary(FLAT_TRI, FLAT_TRI)},
     ["mesh 'floor'", "floor.stl", "all 2 triangles have zero area", "triangle 0"],
     ("scene.toml", 'file = "floor.stl"')),
    ("mesh_zero_size_plate", "solve",
     sub(BASE, "size = [0.004, 0.004]\nflip", "size = [0.0, 0.004]\nflip"),
     CSV, {}, ["mesh 'lid'", "zero area"], ("scene.toml", "size = [0.0")),
    ("mesh_scale_nan", "solve",
     sub(MESH_FILE, 'file = "floor.stl"', 'file = "floor.stl"\nscale = nan'),
     CSV, {"floor.stl": stl_binary(GOOD_TRI)}, ["scale", "nan"], ("scene.toml", "scale")),
    ("mesh_scale_1e12", "solve",
     sub(MESH_FILE, 'file = "floor.stl"', 'file = "floor.stl"\nscale = 1e12'),
     CSV, {"floor.stl": stl_binary(GOOD_TRI)}, ["mesh 'floor'", "triangle 0", "1e+06 m"],
     ("scene.toml", 'file = "floor.stl"')),
    # --- electrodes -----------------------------------------------------------------------------
    ("voltage_electrode_touches_nothing", "solve", sub(BASE, "0.002996", "0.01"), CSV, {},
     ["'lid'", "voltage = 1.0 V", "touches no particle"], ("scene.toml", "voltage = 1.0")),
    ("voltage_electrode_touches_nothing_netlist", "netlist", sub(BASE, "0.002996", "0.01"), CSV,
     {}, ["'lid'", "touches no particle"], ("scene.toml", "voltage = 1.0")),
    ("current_electrode_touches_nothing", "solve",
     sub(sub(BASE, "0.002996", "0.01"), "voltage = 1.0", "current = 1.0"), CSV, {},
     ["'lid'", "current = 1.0 A", "no conducting path"], ("scene.toml", "current = 1.0")),
    ("no_electrodes", "solve", sub(BASE, COND, "meshes = []"), CSV, {},
     ["meshes", "at least two", "[]"], ("scene.toml", "meshes")),
    ("no_conductivity_table", "solve", BASE.split("[enable_electrical_conductivity]")[0], CSV, {},
     ["no [enable_electrical_conductivity]"], None),
    ("duplicate_mesh_id", "solve", sub(BASE, 'id = "lid"', 'id = "floor"'), CSV, {},
     ["mesh id 'floor' is defined twice"],
     ("scene.toml", 'id = "floor"\ntype = "plate"\ncenter = [0.0, 0.0, 0.002996]')),
    ("electrode_not_a_mesh", "solve", sub(BASE, COND, 'meshes = ["floor", "lidd"]'), CSV, {},
     ["unknown mesh id 'lidd'", "did you mean 'lid'"], ("scene.toml", "meshes")),
    ("electrode_listed_twice", "solve", sub(BASE, COND, 'meshes = ["floor", "floor"]'), CSV, {},
     ["lists a mesh twice"], ("scene.toml", "meshes")),
    ("voltage_and_current", "solve", sub(BASE, "voltage = 1.0", "voltage = 1.0\ncurrent = 1.0"),
     CSV, {}, ["'lid'", "both voltage", "current"], ("scene.toml", "current = 1.0")),
    ("no_voltage_electrode", "solve",
     sub(sub(BASE, "voltage = 1.0", "current = 1.0"), "voltage = 0.0", "current = -1.0"), CSV, {},
     ["no electrode has a voltage"], ("scene.toml", "meshes")),
    ("probe_unknown_mesh", "solve",
     BASE + '\n[[calculate]]\nid = "R"\ntype = "electric_resistance"\nmeshes = ["floor", "x"]\n',
     CSV, {}, ["'R'", "unknown mesh id 'x'"], ("scene.toml", 'meshes = ["floor", "x"]')),
    # --- keys, types, tables --------------------------------------------------------------------
    ("unknown_key", "solve",
     sub(BASE, "youngsModulus = 1.1e9", "youngsModulus = 1.1e9\nyoungModulus = 1e9"),
     CSV, {}, ["unknown key 'youngModulus'", "did you mean 'youngsModulus'"],
     ("scene.toml", "youngModulus")),
    ("unknown_table", "solve", BASE + "\n[simulaton]\nduration = 1.0\n", CSV, {},
     ["unknown table [simulaton]", "did you mean 'simulation'"], ("scene.toml", "[simulaton]")),
    ("string_for_number", "solve", sub(BASE, "density = 8900.0", 'density = "8900"'), CSV, {},
     ["density", "must be a number", "'8900'"], ("scene.toml", "density")),
    ("number_for_string", "solve", sub(BASE, 'name = "copper"', "name = 5"), CSV, {},
     ["name", "non-empty string", "5"], ("scene.toml", "name = 5")),
    ("duplicated_table", "solve", BASE + '\n[particles]\nfile = "particles.csv"\n', CSV, {},
     ["not valid TOML", "particles", "twice"], ("scene.toml", "[particles]")),
    ("duplicated_key", "solve", sub(BASE, "density = 8900.0", "density = 8900.0\ndensity = 1.0"),
     CSV, {}, ["not valid TOML", "density"], ("scene.toml", "density = 1.0")),
    ("table_as_array", "solve", BASE + "\n[[simulation]]\nduration = 1.0\n", CSV, {},
     ["must be a single table", "[simulation]"], ("scene.toml", "[[simulation]]")),
    ("unknown_material", "solve",
     sub(BASE, 'material = "copper"\nvoltage = 0.0', 'material = "steel"\nvoltage = 0.0'),
     CSV, {}, ["unknown material 'steel'"], ("scene.toml", 'material = "steel"')),
    ("unknown_solver", "solve", sub(BASE, COND, COND + '\nsolver = "magic"'), CSV, {},
     ["solver", "'magic'"], ("scene.toml", "solver")),
    ("hypre_max_iterations_0", "solve", sub(BASE, COND, COND + "\nhypre_max_iterations = 0"), CSV,
     {}, ["hypre_max_iterations", "positive integer", "0"], ("scene.toml", "hypre_max_iterations")),
    ("hypre_max_iterations_negative", "solve",
     sub(BASE, COND, COND + "\nhypre_max_iterations = -5"),
     CSV, {}, ["hypre_max_iterations", "-5"], ("scene.toml", "hypre_max_iterations")),
    ("tolerance_0", "solve", sub(BASE, COND, COND + "\nhypre_convergence_tolerance = 0.0"), CSV,
     {}, ["hypre_convergence_tolerance", "0.0"], ("scene.toml", "hypre_convergence_tolerance")),
    ("tolerance_negative", "solve", sub(BASE, COND, COND + "\nhypre_convergence_tolerance = -1e-7"),
     CSV, {}, ["hypre_convergence_tolerance", "-1e-07"],
     ("scene.toml", "hypre_convergence_tolerance")),
    ("tolerance_1", "solve", sub(BASE, COND, COND + "\nhypre_convergence_tolerance = 1.0"), CSV,
     {}, ["hypre_convergence_tolerance", "(0, 1)", "1.0"],
     ("scene.toml", "hypre_convergence_tolerance")),
    ("tolerance_2", "solve", sub(BASE, COND, COND + "\nhypre_convergence_tolerance = 2.0"), CSV,
     {}, ["hypre_convergence_tolerance", "2.0"], ("scene.toml", "hypre_convergence_tolerance")),
    # --- what cannot finish --------------------------------------------------------------------
    ("insertion_count_1e9", "solve", NO_PARTICLES + INSERT + "count = 1000000000\n", CSV, {},
     ["count = 1000000000", "limit of 2000000 spheres"], ("scene.toml", "count")),
    ("insertion_count_1e20", "solve", NO_PARTICLES + INSERT + "count = 1e20\n", CSV, {},
     ["count", "integer", "1e+20"], ("scene.toml", "count")),
    ("insertion_count_beyond_int64", "solve",
     NO_PARTICLES + INSERT + "count = 100000000000000000000\n", CSV, {},
     ["count", "100000000000000000000", "64-bit"], ("scene.toml", "count")),
    ("insertion_count_int64_max", "solve", NO_PARTICLES + INSERT + "count = 9223372036854775807\n",
     CSV, {}, ["count = 9223372036854775807", "limit"], ("scene.toml", "count")),
    ("insertion_count_does_not_fit", "solve", NO_PARTICLES + INSERT + "count = 100000\n", CSV, {},
     ["count = 100000", "holds at most", "at most 8485 fit"], ("scene.toml", "count")),
    ("insertion_tiny_spheres", "solve",
     NO_PARTICLES + INSERT.replace("0.0001", "1e-9") + "volume_fraction = 0.3\n", CSV, {},
     ["volume_fraction = 0.3", "spheres", "limit of 2000000"], ("scene.toml", "volume_fraction")),
    ("insertion_region_inverted", "solve",
     NO_PARTICLES + INSERT.replace("hi = [0.002", "hi = [-0.003") + "count = 10\n", CSV, {},
     ["has no volume", "lo < hi"], ("scene.toml", "hi = [-0.003")),
    ("timestep_1e-30", "run", DYN + "timestep = 1e-30\n", CSV, {}, ["timestep", "1e-30"],
     ("scene.toml", "timestep")),
    ("timestep_beyond_step_budget", "run", DYN + "timestep = 1e-15\n", CSV, {},
     ["timestep = 1e-15", "1e+11 DEM steps", "budget of 1e+09"], ("scene.toml", "timestep")),
    ("auto_timestep_beyond_step_budget", "run",
     sub(sub(DYN, "duration = 1e-4", "duration = 1e4"), "output_interval = 1e-5",
         "output_interval = 0.1"), CSV, {},
     ["duration = 10000.0", "1.27e+10 DEM steps", "Rayleigh time 7.85e-06 s", "budget of 1e+09"],
     ("scene.toml", "duration")),
    ("output_interval_1e-30", "run", sub(DYN, "output_interval = 1e-5", "output_interval = 1e-30"),
     CSV, {}, ["output_interval", "1e-30"], ("scene.toml", "output_interval")),
    ("output_interval_beyond_row_budget", "run",
     sub(DYN, "output_interval = 1e-5", "output_interval = 1e-12"), CSV, {},
     ["output_interval = 1e-12", "probes rows", "budget of 1e+06"],
     ("scene.toml", "output_interval")),
    ("vtk_interval_beyond_frame_budget", "run",
     sub(DYN, "vtk = false", "vtk = true\nvtk_interval = 1e-12"), CSV, {},
     ["vtk_interval = 1e-12", "VTK frames", "budget of 1e+04"], ("scene.toml", "vtk_interval")),
    ("default_vtk_interval_beyond_frame_budget", "run",
     sub(sub(DYN, "vtk = false", "vtk = true"), "output_interval = 1e-5",
         "output_interval = 5e-10"), CSV, {},
     ["vtk_interval = 5e-09 s (the default", "2e+04 VTK frames"], ("scene.toml", "[simulation]")),
    ("restart_interval_beyond_budget", "run", DYN + "restart_interval = 1e-12\n", CSV, {},
     ["restart_interval = 1e-12", "restart files"], ("scene.toml", "restart_interval")),
    ("modify_at_negative_time", "run", DYN + "\n[[modify]]\ntime = -1.0\nsolve_system = false\n",
     CSV, {}, ["[[modify]] #1 time", "-1.0"], ("scene.toml", "time = -1.0")),
    ("modify_after_duration", "run", DYN + "\n[[modify]]\ntime = 5.0\nsolve_system = false\n",
     CSV, {}, ["[[modify]] #1", "t = 5.0 s", "after the end", "duration = 0.0001 s"],
     ("scene.toml", "time = 5.0")),
    ("modify_unknown_mesh", "run",
     DYN + '\n[[modify]]\ntime = 1e-5\nmesh = "lidd"\nvoltage = 2.0\n',
     CSV, {}, ["unknown mesh id 'lidd'"], ("scene.toml", 'mesh = "lidd"')),
    ("heat_temperature_negative", "run",
     DYN + "\n[enable_heat_transfer]\ninitial_temperature = -5.0\n",
     CSV, {}, ["initial_temperature", "-5.0"], ("scene.toml", "initial_temperature")),
]


def line_of(path: Path, marker: str) -> int:
    text = path.read_text()
    k = text.rindex(marker)
    return text.count("\n", 0, k) + 1


@pytest.fixture
def no_hang():
    """Fail a case that runs past 120 s instead of hanging the suite."""
    def stop(signum, frame):
        raise TimeoutError("the case ran past 120 s: it must be refused, not run")

    old = signal.signal(signal.SIGALRM, stop)
    signal.alarm(120)
    yield
    signal.alarm(0)
    signal.signal(signal.SIGALRM, old)


def write_case(d: Path, scene, particles, files) -> Path:
    (d / "scene.toml").write_text(scene)
    (d / "particles.csv").write_text(particles)
    for name, data in files.items():
        (d / name).write_bytes(data)
    return d / "scene.toml"


def argv_of(command, scene: Path, out: Path):
    if command == "solve":
        return ["solve", str(scene), "--out", str(out)]
    if command == "run":
        return ["run", str(scene), "--out", str(out), "--quiet", "--no-plot"]
    return ["netlist", str(scene), "-o", str(out / "bed.cir")]


def error_line(capsys) -> str:
    """The one line on stderr; asserts the shape of a refusal."""
    cap = capsys.readouterr()
    assert "Traceback" not in cap.err
    lines = cap.err.splitlines()
    assert len(lines) == 1, cap.err
    assert lines[0].startswith("granucond: error: "), lines[0]
    assert "nan" not in cap.out.lower() and "inf" not in cap.out.lower()
    return lines[0]


def nothing_non_finite_written(out: Path):
    for f in (out.rglob("*") if out.exists() else []):
        if f.is_file():
            text = f.read_text(errors="replace").lower()
            assert "nan" not in text and "inf" not in text, f


@pytest.mark.parametrize("name,command,scene,particles,files,words,where", CASES,
                         ids=[c[0] for c in CASES])
def test_hostile_input_is_one_error_line_and_exit_code_2(tmp_path, capsys, no_hang, name, command,
                                                         scene, particles, files, words, where):
    path = write_case(tmp_path, scene, particles, files)
    out = tmp_path / "out"
    assert main(argv_of(command, path, out)) == 2
    line = error_line(capsys)
    for w in words:
        assert w in line, (w, line)
    if where is not None:
        f, marker = where
        prefix = f"granucond: error: {tmp_path / f}:{line_of(tmp_path / f, marker)}: "
        assert line.startswith(prefix), line
    nothing_non_finite_written(out)


@pytest.mark.parametrize("value", ["-1", "0", "nan", "inf"])
def test_netlist_rshunt_that_is_no_resistance(tmp_path, capsys, value):
    path = write_case(tmp_path, BASE, CSV, {})
    assert main(["netlist", str(path), "-o", str(tmp_path / "bed.cir"), "--rshunt", value]) == 2
    line = error_line(capsys)
    assert "rshunt" in line and str(float(value)) in line
    assert not (tmp_path / "bed.cir").exists()


# --- what is normal must keep working ----------------------------------------------------------
def test_a_poured_bed_whose_lid_touches_nothing_at_t0_runs(tmp_path, capsys):
    """`run` of a scene whose lid is away from the bed at t = 0 (a bed still to be poured or
    pressed) is not refused: the resistance is inf until the lid touches."""
    path = write_case(tmp_path, sub(DYN, "0.002996", "0.01"), CSV, {})
    assert main(["run", str(path), "--out", str(tmp_path / "out"), "--quiet", "--no-plot"]) == 0
    with open(tmp_path / "out" / "probes.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 11 and all(float(r["electric_resistance"]) == math.inf for r in rows)


def test_a_static_solve_of_the_bed_still_solves(tmp_path, capsys):
    """The base scene itself is sound: the refusals above come from the one change each makes."""
    path = write_case(tmp_path, BASE, CSV, {})
    assert main(["solve", str(path), "--json"]) == 0
    import json

    out = json.loads(capsys.readouterr().out)
    # a bracket, not a rounding bound: the base bed conducts (R finite), and a copper bed of a few
    # spheres is far below 10 mOhm
    assert 0 < out["electric_resistance"] < 1e-2


def test_spheres_of_one_body_may_overlap(tmp_path, capsys):
    """A multisphere body may hold a sphere inside another (the nested-sphere check is between
    bodies): a body of two spheres at one centre is solved."""
    rows = ("x,y,z,radius,body\n0,0,0.000499,0.0005,0\n0,0,0.000499,0.0003,0\n"
            "0,0,0.001498,0.0005,1\n0,0,0.002497,0.0005,2\n")
    path = write_case(tmp_path, BASE, rows, {})
    assert main(["solve", str(path), "--json"]) == 0


# --- output folders: a file, read-only, a full disk ---------------------------------------------
@pytest.mark.parametrize("command", ["solve", "run"])
def test_out_that_is_an_existing_file(tmp_path, capsys, command):
    path = write_case(tmp_path, DYN if command == "run" else BASE, CSV, {})
    (tmp_path / "taken").write_text("keep me")
    argv = argv_of(command, path, tmp_path / "taken")
    assert main(argv) == 2
    line = error_line(capsys)
    assert "taken" in line and "--out" in line
    assert (tmp_path / "taken").read_text() == "keep me"


@pytest.mark.parametrize("target", ["a_folder", "a_file/below"])
def test_netlist_output_that_cannot_be_a_file(tmp_path, capsys, target):
    """-o naming a folder, or a path below a file: one line naming the path and the reason,
    nothing else touched."""
    path = write_case(tmp_path, BASE, CSV, {})
    (tmp_path / "a_folder").mkdir()
    (tmp_path / "a_file").write_text("keep me")
    assert main(["netlist", str(path), "-o", str(tmp_path / target)]) == 2
    line = error_line(capsys)
    assert f"{tmp_path / target}: " in line
    assert ("Is a directory" if target == "a_folder" else "Not a directory") in line
    assert (tmp_path / "a_file").read_text() == "keep me"


def _deny_writes_under(monkeypatch, folder: Path):
    """Writes below `folder` raise PermissionError, as in a read-only folder: chmod when not root
    (root writes anywhere), else a patched open (io.outputs and the run's writers, io.probes_csv
    and io.files, write through open)."""
    if os.geteuid() != 0:
        folder.chmod(0o555)
        return
    import builtins

    from granucond_fmu.io import files, outputs, probes_csv

    real = builtins.open

    def guarded(file, mode="r", *a, **kw):
        if any(c in mode for c in "wax+") and Path(file).resolve().is_relative_to(folder):
            raise PermissionError(errno.EACCES, "Permission denied", str(file))
        return real(file, mode, *a, **kw)

    monkeypatch.setattr(outputs, "open", guarded, raising=False)
    monkeypatch.setattr(probes_csv, "open", guarded, raising=False)
    monkeypatch.setattr(files, "open", guarded, raising=False)


@pytest.mark.parametrize("command", ["solve", "run"])
def test_read_only_output_folder(tmp_path, capsys, monkeypatch, command):
    path = write_case(tmp_path, DYN if command == "run" else BASE, CSV, {})
    out = tmp_path / "ro"
    out.mkdir()
    (out / "old.txt").write_text("kept")
    _deny_writes_under(monkeypatch, out.resolve())
    try:
        assert main(argv_of(command, path, out)) == 2
        line = error_line(capsys)
        assert str(out) in line and "Permission denied" in line
        assert (out / "old.txt").read_text() == "kept"
    finally:
        out.chmod(0o755)


def test_full_disk_while_writing_probes_keeps_the_rows_written(tmp_path, capsys, monkeypatch):
    """ENOSPC at the 4th probes row: one line naming probes.csv, exit 2, the header and the three
    rows before kept (finite resistances)."""
    from granucond_fmu.io import probes_csv

    real_writer = probes_csv.csv.writer

    class Full:
        def __init__(self, fh, *a, **kw):
            self.w, self.fh, self.n = real_writer(fh, *a, **kw), fh, 0

        def writerow(self, row):
            self.n += 1
            if self.n > 4:  # the header and three rows
                raise OSError(errno.ENOSPC, "No space left on device", self.fh.name)
            return self.w.writerow(row)

    monkeypatch.setattr(probes_csv.csv, "writer", Full)
    path = write_case(tmp_path, DYN, CSV, {})
    out = tmp_path / "out"
    assert main(argv_of("run", path, out)) == 2
    line = error_line(capsys)
    assert "probes.csv" in line and "No space left on device" in line
    with open(out / "probes.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 3
    assert all(math.isfinite(float(r["electric_resistance"])) for r in rows)


def test_an_oserror_anywhere_is_one_line_naming_the_file(tmp_path, capsys, monkeypatch):
    """main() turns any OSError (here from the scene loader) into one line naming its file."""
    from granucond_fmu import cli

    def broken(path):
        raise OSError(errno.EIO, "Input/output error", str(path))

    monkeypatch.setattr(cli, "scene_of", broken)
    assert main(["solve", str(tmp_path / "scene.toml")]) == 2
    line = error_line(capsys)
    assert line == f"granucond: error: {tmp_path / 'scene.toml'}: Input/output error"


def test_a_refused_scene_keeps_the_outputs_of_the_last_solve(tmp_path, capsys):
    """Solved once into --out, then a refused scene into the same folder: nothing is touched."""
    path = write_case(tmp_path, BASE, CSV, {})
    out = tmp_path / "out"
    assert main(["solve", str(path), "--out", str(out)]) == 0
    before = {f.name: f.read_bytes() for f in out.iterdir()}
    assert before
    capsys.readouterr()
    write_case(tmp_path, BASE, CSV + "0,0,0.001498,0.0005\n", {})
    assert main(["solve", str(path), "--out", str(out)]) == 2
    error_line(capsys)
    assert {f.name: f.read_bytes() for f in out.iterdir()} == before


# --- as a user runs it: a fresh process ------------------------------------------------------
@pytest.mark.parametrize("command,scene,particles", [
    ("run", DYN, CSV + "0,0,0.001498,0.0005\n"),  # the DEM's ZeroDivisionError before
    ("solve", NO_PARTICLES + INSERT + "count = 1000000000\n", CSV),  # ran past 60 s before
    ("run", DYN + "timestep = 1e-15\n", CSV),  # ran past 60 s before
])
def test_in_a_fresh_process_no_traceback_no_hang(tmp_path, command, scene, particles):
    path = write_case(tmp_path, scene, particles, {})
    env = {k: v for k, v in os.environ.items() if k != "GRANUCOND_DEBUG"}
    root = str(Path(__file__).resolve().parents[2])
    env["PYTHONPATH"] = root + os.pathsep + env.get("PYTHONPATH", "")
    p = subprocess.run([sys.executable, "-m", "granucond_fmu.cli",
                        *argv_of(command, path, tmp_path / "out")],
                       capture_output=True, text=True, env=env, cwd=tmp_path, timeout=120)
    assert p.returncode == 2, p.stderr
    assert "Traceback" not in p.stderr
    lines = p.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"granucond: error: {tmp_path}"), p.stderr


def test_limits_are_the_ones_stated():
    """The manual's error section (docs/index.md, "Solving a packing") states these limits."""
    from granucond_fmu.geometry import insertion
    from granucond_fmu.scene import model, schema

    assert schema.MAGNITUDE_MAX == 1e20 and schema.POSITIVE_MIN == 1e-20
    assert model.LENGTH_MAX == 1e6 and model.RADIUS_MIN == 1e-9
    assert model.STEP_BUDGET == 1e9 and model.ROW_BUDGET == 1e6 and model.FRAME_BUDGET == 1e4
    assert insertion.MAX_SPHERES == 2_000_000
    readme = (Path(__file__).resolve().parents[2] / "docs" / "index.md").read_text()
    for text in ("1e20", "1e-20", "1e6 m", "1e-9 m", "1e9 DEM steps", "1e6 probes rows",
                 "1e4", "2 000 000"):
        assert text in readme, text
    assert np.isfinite(1e20 * 1e20 * 1e20)  # products of three numbers at the limit stay finite
