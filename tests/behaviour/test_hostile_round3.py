"""Hostile input, round 3, as a user meets it on the command line: dumps that a killed LAMMPS run
leaves (a truncated .dump.gz, bytes that are not UTF-8, an atom id beyond int64), a SPICE
subcircuit named gnd, and refusals that must name the real cause (particle_group = [], a
directory or /dev/zero given as a file, a rotation without axis or centre, TOML the parser cannot
take). Each case runs `granucond solve` / `run` / `netlist` in-process and asserts the contract:
exit code 2, one line on stderr starting `granucond: error:` that names the file:line (or the key)
and the value, no traceback, no hang (an alarm stops a case after 60 s), and the files of an
earlier run in the output folder kept byte for byte.

The scene is three copper spheres stacked between two generated plates (the lid touches the top
sphere), as in test_hostile.py, read from a CSV or from a LAMMPS dump of the same spheres.
"""

from __future__ import annotations

import gzip
import os
import subprocess
import sys
from pathlib import Path

import pytest

from granucond_fmu.cli import main

# the scene, its particles and the case helpers of the earlier hostile rounds
from tests.behaviour.test_hostile import (  # noqa: F401
    BASE, CSV, DYN, argv_of, line_of, no_hang, sub)

# the same three spheres as LAMMPS writes them (dump custom id type x y z radius), in processor
# order; line 10 is atom 2's row, line 11 atom 1's
DUMP = """\
ITEM: TIMESTEP
0
ITEM: NUMBER OF ATOMS
3
ITEM: BOX BOUNDS ff ff ff
-0.002 0.002
-0.002 0.002
0 0.003
ITEM: ATOMS id type x y z radius
2 1 0 0 0.001498 0.0005
1 1 0 0 0.000499 0.0005
3 1 0 0 0.002497 0.0005
"""
ON_DUMP = BASE.replace('file = "particles.csv"', 'file = "bed.dump.gz"')


def truncated_gz(text: str) -> bytes:
    """text gzipped and cut 12 bytes before its end: the deflate stream's end and the trailer
    (CRC and size, 8 bytes) are missing, as when a run is killed while writing."""
    data = gzip.compress(text.encode())
    return data[:-12]


def row_bytes(text: str, row: str, bad: bytes) -> bytes:
    b = text.encode()
    k = b.index(("\n" + row).encode()) + 1
    return b[:k] + bad + b[k:]


def rotation(keys: str) -> str:
    return sub(DYN, "voltage = 1.0\n", "voltage = 1.0\n[mesh.motion]\nkind = \"rotation\"\n"
               + keys + "\nangular_velocity = 1.0\n")


# (id, command, scene text, extra files {name: bytes}, words the line must hold,
#  (file, marker): the line must start with that file and the line of the marker's last
#  occurrence; None: the file names no line)
CASES = [
    ("dump_gz_truncated", "solve", ON_DUMP, {"bed.dump.gz": truncated_gz(DUMP)},
     ["bed.dump.gz:", "the gzip stream ends before its end marker"], None),
    ("dump_bytes_ff_fe", "solve", ON_DUMP,
     {"bed.dump.gz": gzip.compress(row_bytes(DUMP, "1 1 ", b"\xff\xfe"))},
     ["bed.dump.gz:11:", "not UTF-8 text: byte 0xff at column 1"], None),
    ("dump_id_1e19", "solve", ON_DUMP,
     {"bed.dump.gz": gzip.compress(DUMP.replace("\n3 1 ", "\n1e19 1 ").encode())},
     ["bed.dump.gz:12:", "column 'id': 1e19 is beyond the 64-bit integers"], None),
    ("dump_id_negative", "solve", ON_DUMP,
     {"bed.dump.gz": gzip.compress(DUMP.replace("\n3 1 ", "\n-3 1 ").encode())},
     ["bed.dump.gz:12:", "column 'id': -3 is not >= 1"], None),
    ("dump_is_a_directory", "solve", sub(BASE, '"particles.csv"', '"sub"'), {"sub/": b""},
     ["particle file is a directory", "sub"], ("scene.toml", 'file = "sub"')),
    ("particles_dev_zero", "solve", sub(BASE, '"particles.csv"', '"/dev/zero"'), {},
     ["particle file is not a regular file (a character device)", "/dev/zero"],
     ("scene.toml", "/dev/zero")),
    ("stl_dev_zero", "solve",
     sub(BASE, 'type = "plate"\ncenter = [0.0, 0.0, 0.0]\nsize = [0.004, 0.004]',
         'file = "/dev/zero"'), {},
     ["mesh file is not a regular file (a character device)", "/dev/zero"],
     ("scene.toml", "/dev/zero")),
    ("csv_bytes_ff_fe", "solve", BASE,
     {"particles.csv": row_bytes(CSV, "0,0,0.001498", b"\xff\xfe")},
     ["particles.csv:3:", "not UTF-8 text: byte 0xff at column 1"], None),
    ("particle_group_empty", "solve", sub(BASE, 'meshes = ["floor", "lid"]',
                                          'meshes = ["floor", "lid"]\nparticle_group = []'), {},
     ["particle_group = []: no material conducts"], ("scene.toml", "particle_group")),
    ("rotation_axis_zero", "run", rotation("center = [0.0, 0.0, 0.0]\naxis = [0.0, 0.0, 0.0]"),
     {}, ["motion.axis", "nonzero axis", "[0.0, 0.0, 0.0]"], ("scene.toml", "axis = ")),
    ("rotation_without_centre", "run", rotation("axis = [0.0, 0.0, 1.0]"), {},
     ["motion.center", "a rotation needs center"], ("scene.toml", "[mesh.motion]")),
    ("dem_periodic_without_box", "run",
     sub(DYN, "vtk = false", "vtk = false\nperiodic = [true, false, false]"), {},
     ["[simulation] periodic = [true, false, false] needs box_lo and box_hi"],
     ("scene.toml", "periodic = ")),
    ("dem_box_inverted", "run",
     sub(DYN, "vtk = false", "vtk = false\nperiodic = [true, false, false]\n"
         "box_lo = [0.01, -1.0, -1.0]\nbox_hi = [-0.01, 1.0, 1.0]"), {},
     ["box_hi must exceed box_lo", "along x box_lo = 0.01, box_hi = -0.01"],
     ("scene.toml", "box_hi = ")),
    # 2 r_max + skin = 1e-3 + 1e-4 m (skin: 0.2 of the mean radius 5e-4 m): a 2e-3 m side is short
    ("dem_box_short", "run",
     sub(DYN, "vtk = false", "vtk = false\nperiodic = [true, false, false]\n"
         "box_lo = [-0.001, -1.0, -1.0]\nbox_hi = [0.001, 1.0, 1.0]"), {},
     ["periodic side along x is 0.002 m, less than twice", "= 0.0011 m"],
     ("scene.toml", "box_hi = ")),
    ("toml_nested_deep", "solve", sub(BASE, "voltage = 1.0", "voltage = " + "[" * 3000
                                      + "]" * 3000), {},
     ["nested too deep"], ("scene.toml", "voltage = [[")),
    ("toml_integer_5000_digits", "solve", sub(BASE, "voltage = 1.0", "voltage = 1"
                                              + "0" * 5000), {},
     ["an integer of thousands of digits"], ("scene.toml", "voltage = 10")),
]


def write_case(d: Path, scene: str, files: dict) -> Path:
    (d / "scene.toml").write_text(scene)
    (d / "particles.csv").write_text(CSV)
    for name, data in files.items():
        if name.endswith("/"):
            (d / name).mkdir()
        else:
            (d / name).write_bytes(data)
    return d / "scene.toml"


def earlier_output(out: Path) -> dict:
    """An output folder holding the files of an earlier run; returns their bytes by name."""
    out.mkdir()
    files = {"probes.csv": b"time,R\n0.0,1.5\n", "particles.csv": b"x,y,z,radius\n"}
    for name, data in files.items():
        (out / name).write_bytes(data)
    return files


def error_line(capsys) -> str:
    """The one line on stderr; asserts the shape of a refusal."""
    cap = capsys.readouterr()
    assert "Traceback" not in cap.err and "Warning" not in cap.err, cap.err
    lines = cap.err.splitlines()
    assert len(lines) == 1, cap.err
    assert lines[0].startswith("granucond: error: "), lines[0]
    return lines[0]


@pytest.mark.parametrize("name,command,scene,files,words,where", CASES, ids=[c[0] for c in CASES])
def test_round3_input_is_one_error_line_and_exit_code_2(tmp_path, capsys, no_hang, name, command,
                                                        scene, files, words, where):
    path = write_case(tmp_path, scene, files)
    out = tmp_path / "out"
    before = earlier_output(out)
    assert main(argv_of(command, path, out)) == 2
    line = error_line(capsys)
    for w in words:
        assert w in line, (w, line)
    if where is not None:
        f, marker = where
        prefix = f"granucond: error: {tmp_path / f}:{line_of(tmp_path / f, marker)}: "
        assert line.startswith(prefix), line
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before


def test_netlist_subckt_named_gnd_is_one_line_and_writes_nothing(tmp_path, capsys):
    path = write_case(tmp_path, BASE, {})
    lib = tmp_path / "bed.lib"
    lib.write_bytes(b"* an earlier export\n")
    for name in ("gnd", "GND", "temper"):
        assert main(["netlist", str(path), "--subckt", name, "-o", str(lib)]) == 2
        line = error_line(capsys)
        assert line.startswith(f"granucond: error: --subckt {name!r} cannot name a subcircuit: "
                               "ngspice"), line
        assert lib.read_bytes() == b"* an earlier export\n"


@pytest.mark.parametrize("name", ["dump_gz_truncated", "dump_id_1e19", "particles_dev_zero"])
def test_in_a_fresh_process_no_traceback_no_warning(tmp_path, name):
    """As a user runs it: no numpy warning or traceback on stderr, only the one line."""
    _, command, scene, files, words, _ = next(c for c in CASES if c[0] == name)
    path = write_case(tmp_path, scene, files)
    env = {k: v for k, v in os.environ.items() if k != "GRANUCOND_DEBUG"}
    root = str(Path(__file__).resolve().parents[2])
    env["PYTHONPATH"] = root + os.pathsep + env.get("PYTHONPATH", "")
    p = subprocess.run([sys.executable, "-m", "granucond_fmu.cli",
                        *argv_of(command, path, tmp_path / "out")],
                       capture_output=True, text=True, env=env, cwd=tmp_path, timeout=120)
    assert p.returncode == 2, p.stderr
    lines = p.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("granucond: error: "), p.stderr
    assert all(w in lines[0] for w in words), lines[0]


@pytest.mark.parametrize("target, words", [
    ("sub", "restart file is a directory, not a file"),
    ("/dev/zero", "restart file is not a regular file (a character device)"),
])
def test_restart_that_is_a_directory_or_device_is_named_as_such(tmp_path, capsys, no_hang,
                                                                 target, words):
    path = write_case(tmp_path, DYN, {"sub/": b""})
    restart = tmp_path / target if target == "sub" else Path(target)
    out = tmp_path / "out"
    before = earlier_output(out)
    assert main(["run", str(path), "--out", str(out), "--quiet", "--no-plot", "--restart",
                 str(restart)]) == 2
    assert error_line(capsys) == f"granucond: error: {words}: {restart}"
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
