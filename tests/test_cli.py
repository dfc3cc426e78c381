"""`granucond solve`: summary, --json and --out checked against the analytic chain of spheres, the
seed's two examples (linearity of voltage and current driving), and errors without traceback."""

from __future__ import annotations

import csv
import filecmp
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from granucond_fmu.cli import main
from granucond_fmu.gallery import (contact_conductance_pair, contact_conductance_wall,
                                   plates_scene_toml)
from granucond_fmu.geometry.primitives import plate
from granucond_fmu.geometry.stl import write_stl

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"

R = 0.5e-3  # sphere radius [m]
N = 5  # spheres in the chain
DELTA = 2e-6  # sphere-sphere overlap [m]
DW = 1e-6  # floor overlap [m]
V_LID = 100.0

# copper (resistivity only) spheres of particles.csv between floor.stl (0 V) and lid.stl (100 V)
SCENE = plates_scene_toml(lid_voltage=V_LID, electrical_only=True)


def chain(d: Path, text: str = SCENE):
    """A chain of N spheres stacked along z plus one isolated sphere, between a floor at z = 0 and
    a lid at a float32-exact height. Writes the files; returns (scene path, expected) with the
    analytic G_floor, G_lid, G_pair [S], R [Ohm] of R = 1/G_floor + 1/G_lid + (N-1)/G_pair."""
    z = R - DW + np.arange(N) * (2 * R - DELTA)
    x = np.zeros((N + 1, 3))
    x[:N, 2] = z
    x[N] = (6e-3, 0.0, 1e-3)  # isolated: floating
    z_lid = float(np.float32(z[-1] + R - DW))
    write_stl(d / "floor.stl", plate((0, 0, 0.0), 4 * R, 4 * R, "z"))
    write_stl(d / "lid.stl", plate((0, 0, z_lid), 4 * R, 4 * R, "z", flip=True), binary=False)
    np.savetxt(d / "particles.csv", np.column_stack([x, np.full(N + 1, R)]), delimiter=",",
               header="x,y,z,radius", comments="", fmt="%.17g")
    (d / "scene.toml").write_text(text)
    gf = contact_conductance_wall(R, DW)
    gl = contact_conductance_wall(R, z[-1] + R - z_lid)
    gp = contact_conductance_pair(R, DELTA)
    return d / "scene.toml", dict(gf=gf, gl=gl, gp=gp, R=1 / gf + 1 / gl + (N - 1) / gp)


def run_json(capsys, *args):
    assert main(["solve", *map(str, args), "--json"]) == 0
    out = capsys.readouterr().out
    return json.loads(out)


def test_json_matches_the_analytic_chain(tmp_path, capsys):
    path, ex = chain(tmp_path)
    s = run_json(capsys, path)
    assert set(s) >= {"meshes", "electric_resistance", "joule_power", "floating_particles",
                      "solver"}
    assert set(s["meshes"]) == {"floor", "lid"}
    assert set(s["meshes"]["lid"]) == {"voltage", "current"}
    assert set(s["solver"]) >= {"method", "iterations", "residual", "power_balance"}
    I = V_LID / ex["R"]
    assert s["meshes"]["lid"]["voltage"] == V_LID and s["meshes"]["floor"]["voltage"] == 0.0
    # R is the closed form of the intended overlaps: the centres' rounding moves each overlap by
    # eps |z| / delta <= 5e-13 (z <= 4.5 mm, delta = 2 um), G by half that, and the lid's float32
    # plate is in ex["gl"] itself; the direct solve and the JSON (repr) add rounding: ~3e-13 in
    # all, 1e-9 catches a lost contact or a wrong area law
    assert s["meshes"]["lid"]["current"] == pytest.approx(I, rel=1e-9)
    assert s["meshes"]["floor"]["current"] == pytest.approx(-I, rel=1e-9)
    assert s["electric_resistance"] == pytest.approx(ex["R"], rel=1e-9)
    assert s["joule_power"] == pytest.approx(V_LID * I, rel=1e-9)
    assert s["floating_particles"] == 1
    assert isinstance(s["solver"]["method"], str) and s["solver"]["iterations"] >= 1
    # a refined direct solve's checks are rounding-level (residual: 64 eps of the span at most,
    # power balance: sums of a few positive terms); 1e-10 is far above both and far below the
    # 1e-7 an iterative solve stopped at its tolerance would show
    assert s["solver"]["residual"] < 1e-10 and abs(s["solver"]["power_balance"]) < 1e-10


@pytest.mark.parametrize("solver", ["cg_jacobi", "cg_amg"])
def test_solver_override_agrees(tmp_path, capsys, solver):
    path, ex = chain(tmp_path)
    s = run_json(capsys, path, "--solver", solver)
    assert s["solver"]["method"] == solver
    # CG stops when its error estimate is below 1e-7 of the span (hypre_convergence_tolerance);
    # on a 5-sphere chain the true error is within a small factor of it: 1e-6
    assert s["electric_resistance"] == pytest.approx(ex["R"], rel=1e-6)


def test_summary_prints_meshes_and_resistance(tmp_path, capsys):
    path, ex = chain(tmp_path)
    assert main(["solve", str(path)]) == 0
    out = capsys.readouterr().out
    assert f"electric resistance  {ex['R']:.6g} Ohm" in out
    lid = next(line for line in out.splitlines() if line.strip().startswith("lid"))
    v, i = map(float, lid.split()[1:3])
    # the summary prints 9 significant digits (cli: .9g): <= 5e-9 relative, twice that
    assert v == V_LID and i == pytest.approx(V_LID / ex["R"], rel=1e-8)
    assert "floating         1 particles" in out


def read_csv(path):
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def test_out_dir_writes_consistent_networks(tmp_path, capsys):
    path, ex = chain(tmp_path)
    out = tmp_path / "out"
    assert main(["solve", str(path), "--out", str(out)]) == 0
    assert "written" in capsys.readouterr().out
    I = V_LID / ex["R"]

    parts = read_csv(out / "particles.csv")
    assert len(parts) == N + 1
    pot = np.array([float(p["conductivity_potential"]) for p in parts])
    assert np.isnan(pot[N])  # the isolated sphere
    chain_pot = pot[:N]
    assert np.all((chain_pot >= 0.0) & (chain_pot <= V_LID))
    # V_k = I (1/G_floor + k/G_pair): the potential rises linearly up the chain
    expect = I * (1 / ex["gf"] + np.arange(N) / ex["gp"])
    # the closed form's overlap rounding (first test, ~3e-13) and the solve's 64 eps of the
    # 100 V span against potentials >= 16 V; 1e-9
    np.testing.assert_allclose(chain_pot, expect, rtol=1e-9)
    # the same expression the CSV's %.17g carried in and the output writes back: 4.5 eps slack
    np.testing.assert_allclose([float(p["z"]) for p in parts[:N]],
                               R - DW + np.arange(N) * (2 * R - DELTA), rtol=1e-15)

    pairs = read_csv(out / "particle_contact_network.csv")
    assert len(pairs) == N - 1
    assert sorted((int(p["id_i"]), int(p["id_j"])) for p in pairs) == [
        (k, k + 1) for k in range(N - 1)]
    for p in pairs:
        # G of the overlap from centre differences: <= 2.5e-13 relative (first test); 1e-12
        assert float(p["electricConductance"]) == pytest.approx(ex["gp"], rel=1e-12)
        # the current: as the first test's, 1e-9
        assert float(p["electricCurrent"]) == pytest.approx(I, rel=1e-9)
        i, j = int(p["id_i"]), int(p["id_j"])
        # signed current from i to j is G (V_i - V_j)
        assert float(p["signed_current"]) == pytest.approx(
            ex["gp"] * (chain_pot[i] - chain_pot[j]), rel=1e-9)

    walls = read_csv(out / "wall_contact_network.csv")
    by_mesh = {}
    for w in walls:
        by_mesh.setdefault(w["id_mesh"], []).append(w)
    assert {m: [int(w["id_particle"]) for w in ws] for m, ws in by_mesh.items()} == {
        "floor": [0], "lid": [N - 1]}
    summary = json.loads((out / "summary.json").read_text())
    for m, g in (("floor", ex["gf"]), ("lid", ex["gl"])):
        total = sum(float(w["signed_current"]) for w in by_mesh[m])
        # one contact per mesh: its Kirchhoff current against Tellegen's, the potentials' 64 eps
        # of the 100 V span over a drop >= 16 V, <= 1e-13; 1e-12, and G as above
        assert total == pytest.approx(summary["meshes"][m]["current"], rel=1e-12)
        assert float(by_mesh[m][0]["electricConductance"]) == pytest.approx(g, rel=1e-12)
    lid_total = sum(float(w["signed_current"]) for w in by_mesh["lid"])
    assert lid_total == pytest.approx(I, rel=1e-9)  # the first test's bound
    # the wall current into sphere N-1 is G_lid (V_lid - V_{N-1})
    assert lid_total == pytest.approx(ex["gl"] * (V_LID - chain_pot[-1]), rel=1e-9)


def test_bad_scene_is_one_error_line_and_exit_code_2(tmp_path, capsys):
    path, _ = chain(tmp_path, SCENE.replace('meshes = ["floor", "lid"]',
                                            'meshes = ["floor", "lid"]\nskin_distanse = 1e-4'))
    assert main(["solve", str(path)]) == 2
    cap = capsys.readouterr()
    assert cap.out == ""
    (line,) = cap.err.splitlines()
    assert line.startswith(f"granucond: error: {path}:29: unknown key 'skin_distanse'")
    assert "did you mean 'skin_distance'" in line


def test_subprocess_bad_file_no_traceback(tmp_path):
    path, _ = chain(tmp_path, SCENE.replace("voltage = 100.0", "voltage = 100.0\ncurrent = 1e-5"))
    env = {k: v for k, v in os.environ.items() if k != "GRANUCOND_DEBUG"}
    for args in ([str(path)], [str(tmp_path / "missing.toml"), "--json"]):
        p = subprocess.run([sys.executable, "-m", "granucond_fmu.cli", "solve", *args],
                           capture_output=True, text=True, env=env, cwd=tmp_path, timeout=60)
        assert p.returncode == 2, p.stderr
        assert p.stdout == ""
        assert "Traceback" not in p.stderr
        lines = p.stderr.splitlines()
        assert len(lines) == 1 and lines[0].startswith("granucond: error: "), p.stderr
    assert "scene file not found" in lines[0] and "missing.toml" in lines[0]


def test_out_that_is_a_file_is_an_error_line(tmp_path, capsys):
    path, _ = chain(tmp_path)
    (tmp_path / "taken").write_text("x")
    assert main(["solve", str(path), "--out", str(tmp_path / "taken")]) == 2
    (line,) = capsys.readouterr().err.splitlines()
    assert line.startswith("granucond: error: --out ") and "taken" in line


def test_missing_interaction_reported_by_the_cli(tmp_path, capsys):
    """Raised while the network is built, still one error line."""
    path, _ = chain(tmp_path)
    rows = (tmp_path / "particles.csv").read_text().splitlines()
    mats = ["copper", "copper", "brass", "copper", "copper", "copper"]
    (tmp_path / "particles.csv").write_text(
        "\n".join([rows[0] + ",material"] + [r + "," + m for r, m in zip(rows[1:], mats)]) + "\n")
    text = SCENE.replace('[[material_interaction]]',
                         '[[material]]\nname = "brass"\nspecificElectricalResistance = 7e-8\n\n'
                         '[[material_interaction]]')
    (tmp_path / "scene.toml").write_text(text)
    assert main(["solve", str(path)]) == 2
    (line,) = capsys.readouterr().err.splitlines()
    assert line.startswith("granucond: error:") and "brass" in line and "material_interaction" in line


# --- the seed's examples ---------------------------------------------------------------------

def test_seed_examples_are_what_make_examples_writes(tmp_path):
    subprocess.run([sys.executable, str(EXAMPLES / "make_examples.py"), str(tmp_path)], check=True,
                   capture_output=True, timeout=60)
    for name in ("seed_voltage", "seed_current"):
        for f in ("floor.stl", "lid.stl", "particles.csv", "scene.toml"):
            assert filecmp.cmp(tmp_path / name / f, EXAMPLES / name / f, shallow=False), (name, f)


def test_seed_examples_current_and_voltage_driving_are_linear(capsys):
    sv = run_json(capsys, EXAMPLES / "seed_voltage" / "scene.toml")
    sc = run_json(capsys, EXAMPLES / "seed_current" / "scene.toml")
    # seed_voltage: floor 0 V, lid 100 V
    assert sv["meshes"]["floor"]["voltage"] == 0.0 and sv["meshes"]["lid"]["voltage"] == 100.0
    i_v = sv["meshes"]["lid"]["current"]
    # Tellegen's two-electrode currents are (I, -I) by construction
    assert i_v > 0 and sv["meshes"]["floor"]["current"] == pytest.approx(-i_v, rel=1e-9)
    r_bed = sv["electric_resistance"]
    # R is dV / I, P = V I of the same sums: a rounding or two each (1e-12 = 4500 eps); 1e-9
    # for the power catches a heat taken from another state
    assert r_bed == pytest.approx(100.0 / i_v, rel=1e-12)
    assert sv["probes"]["R_bed"] == pytest.approx(r_bed, rel=1e-12)
    assert sv["joule_power"] == pytest.approx(100.0 * i_v, rel=1e-9)
    assert sv["floating_particles"] == 0
    # 5 x 5 FCC cells: 10 layers of 50 spheres, each touching <= 4 of the next layer. Shorting
    # every layer gives a strict lower bound (wall overlaps <= 1 um, pair overlaps <= 1 um + the
    # jitter, < 2.1 um); the same with nominal 1 um pair overlaps is ~15 % below the bed (edge
    # spheres have fewer contacts), so twice it is a loose upper bound.
    g_w = contact_conductance_wall(R, 1e-6)
    r_lower = 2 / (50 * g_w) + 9 / (200 * contact_conductance_pair(R, 2.1e-6))
    r_nominal = 2 / (50 * g_w) + 9 / (200 * contact_conductance_pair(R, 1e-6))
    assert r_lower < r_bed < 2 * r_nominal
    # seed_current: floor 0 V, lid current 1e-5 A
    i_c = sc["meshes"]["lid"]["current"]
    # the prescribed value itself; the floor's is the Kirchhoff sum over its 50 contacts of a
    # solve whose current row is met to the refinement floor (64 eps of the span): ~1e-13
    assert i_c == pytest.approx(1e-5, rel=1e-12)
    assert sc["meshes"]["floor"]["current"] == pytest.approx(-1e-5, rel=1e-9)
    assert sc["meshes"]["floor"]["voltage"] == 0.0
    # linearity: V_lid = I R with R from the voltage example (two direct solves of one network,
    # each refined to 64 eps of its span: ~1e-13 apart; 1e-9)
    assert sc["meshes"]["lid"]["voltage"] == pytest.approx(1e-5 * r_bed, rel=1e-9)
    assert sc["electric_resistance"] == pytest.approx(r_bed, rel=1e-9)
    assert sc["joule_power"] == pytest.approx(1e-10 * r_bed, rel=1e-9)
    for s in (sv, sc):
        # rounding-level checks of refined direct solves, as in the chain's test
        assert s["solver"]["residual"] < 1e-9 and abs(s["solver"]["power_balance"]) < 1e-9
        assert not any(math.isnan(v) for v in (s["electric_resistance"], s["joule_power"]))


# --- the default scene, `fmu build` and `netlist` ---------------------------------------------
def test_every_command_without_a_scene_loads_the_one_default_scene(monkeypatch, capsys):
    """solve, run, netlist and fmu build all take their scene from one place: cli.scene_of(None)
    is gallery.default_scene() (data/default_scene.toml, the compaction die of the README)."""
    from granucond_fmu import cli, gallery
    from granucond_fmu.errors import GranuCondError

    default = cli.scene_of(None)
    ref = gallery.default_scene()
    assert default.file == ref.file and Path(default.file).name == "default_scene.toml"
    assert [m.id for m in default.meshes] == [m.id for m in ref.meshes] == ["floor", "die", "lid"]
    np.testing.assert_array_equal(default.particles.x, ref.particles.x)  # seeded insertion
    asked = []

    def scene_of(path):
        asked.append(path)
        raise GranuCondError("stop here")

    monkeypatch.setattr(cli, "scene_of", scene_of)
    for argv in (["solve"], ["run", "--quiet"], ["netlist"]):
        assert main(argv) == 2
    assert asked == [None, None, None]
    assert capsys.readouterr().err.count("granucond: error: stop here") == 3


def test_solve_and_netlist_of_a_moving_scene_say_they_take_it_at_t0(tmp_path, capsys):
    """The default scene pours its spheres: `solve` and `netlist` without a scene solve them as
    inserted (no contact yet: all 2000 floating, R = inf, null in JSON) and say so on stderr."""
    assert main(["solve", "--json"]) == 0
    cap = capsys.readouterr()
    out = json.loads(cap.out)
    assert out["floating_particles"] == 2000 and out["electric_resistance"] is None  # inf in JSON
    assert "moves ([simulation]): solve takes its 2000 spheres as they start, at t = 0 s" in cap.err
    assert main(["netlist", "-o", str(tmp_path / "die.cir")]) == 0
    assert "netlist takes its 2000 spheres as they start" in capsys.readouterr().err
    # a static scene gets no such note
    path, _ = chain(tmp_path, SCENE)
    assert main(["solve", str(path)]) == 0
    assert "t = 0 s" not in capsys.readouterr().err


def test_fmu_build_with_scene_names_its_electrodes(tmp_path, capsys):
    """`granucond fmu build --scene SCENE.toml -o PATH`: the FMU of that scene's electrodes."""
    pytest.importorskip("pythonfmu")
    fmpy = pytest.importorskip("fmpy")
    text = SCENE.replace('"floor"', '"anode"').replace('"lid"', '"cathode"')
    path, _ = chain(tmp_path, text)
    out = tmp_path / "fmu" / "Anode.fmu"
    assert main(["fmu", "build", "--scene", str(path), "-o", str(out)]) == 0
    assert f"wrote {out}" in capsys.readouterr().out
    v = {x.name: x for x in fmpy.read_model_description(str(out)).modelVariables}
    for name, causality in (("anode.voltage", "input"), ("cathode.voltage", "input"),
                            ("anode.current", "output"), ("cathode.current", "output"),
                            ("Y_anode_cathode", "output")):
        assert v[name].causality == causality, name
    assert not any(n.startswith(("floor.", "lid.")) for n in v)
    assert (v["scene_file"].start or "") == ""  # the scene bundled in resources/scene/


def test_fmu_build_cross_check_writes_a_valid_layout_of_the_chain(tmp_path, capsys):
    """`granucond fmu build --scene SCENE --cross-check DIR`: the FMU and the cross-check files
    under DIR/fmus/2.0/cs/linux64/GranuCond/<version>/scene/, which fmpy's validator passes; the
    reference holds the chain's analytic resistance (rel. 1e-9, as `solve --json` above)."""
    pytest.importorskip("pythonfmu")
    pytest.importorskip("fmpy")
    from fmpy.cross_check.validate_vendor_repo import validate_repo

    import granucond_fmu

    path, ex = chain(tmp_path)
    out, xc = tmp_path / "GranuCond.fmu", tmp_path / "xc"
    assert main(["fmu", "build", "--scene", str(path), "-o", str(out), "--cross-check",
                 str(xc)]) == 0
    folder = xc / "fmus/2.0/cs/linux64/GranuCond" / granucond_fmu.__version__ / "scene"
    assert f"wrote {folder} (fmpy cross-check validation: 0 problems)" in capsys.readouterr().out
    assert validate_repo(str(xc)) == (1, 0, [])
    head, *rows = (ln.split(",") for ln in (folder / "scene_ref.csv").read_text().splitlines())
    k = head.index('"electric_resistance"')
    # the closed form's bound of the first test (the reference CSV writes repr)
    assert [float(r[k]) for r in rows] == pytest.approx([ex["R"]] * len(rows), rel=1e-9)


def test_fmu_build_of_a_missing_scene_is_one_error_line_and_exit_code_2(tmp_path, capsys):
    pytest.importorskip("pythonfmu")
    out = tmp_path / "GranuCond.fmu"
    missing = tmp_path / "missing.toml"
    assert main(["fmu", "build", "--scene", str(missing), "-o", str(out)]) == 2
    cap = capsys.readouterr()
    (line,) = cap.err.splitlines()
    assert line == f"granucond: error: scene file not found: {missing}"
    assert not out.exists()
    # the script form says the same in one line
    env = {k: v for k, v in os.environ.items() if k != "GRANUCOND_DEBUG"}
    p = subprocess.run([sys.executable, str(ROOT / "fmu_src" / "build.py"), "--scene",
                        str(missing), "-o", str(out)], capture_output=True, text=True, env=env,
                       cwd=tmp_path, timeout=120)
    assert p.returncode == 2 and "Traceback" not in p.stderr
    assert p.stderr.splitlines() == [f"build.py: error: scene file not found: {missing}"]


def test_netlist_of_a_scene_file(tmp_path, capsys):
    """`granucond netlist SCENE -o FILE`: the chain's N + 1 resistors (N - 1 pairs, floor, lid)."""
    path, _ = chain(tmp_path)
    out = tmp_path / "chain.cir"
    assert main(["netlist", str(path), "-o", str(out)]) == 0
    assert sum(1 for ln in out.read_text().splitlines() if ln.startswith("R")) == N + 1
    assert "resistors" in capsys.readouterr().err


# --- the command line as people expect it -------------------------------------------------------
def _parsers(parser):
    """Every parser under `parser` (itself included), by its prog."""
    import argparse

    out = [parser]
    for action in parser._actions:  # argparse has no public walk (THIRD_PARTY_PRIVATE)
        if isinstance(action, argparse._SubParsersAction):
            for sub in action.choices.values():
                out += _parsers(sub)
    return out


def test_every_option_of_every_command_has_help_text():
    """A user reads `granucond bench electrics -h`: no option without a line of help (before,
    bench's --particles, --steps, --tol and --json had none)."""
    from granucond_fmu.cli import build_parser

    missing = [f"{p.prog} {'/'.join(a.option_strings) or a.dest}"
               for p in _parsers(build_parser()) for a in p._actions
               if a.help in (None, "") and a.dest != "help"]
    assert not missing, missing


def test_version_bare_command_and_description(capsys):
    """`granucond --version` prints the package version; bare `granucond` (and `granucond fmu`,
    `granucond bench`) print their help and exit 0; the description is whole sentences."""
    from granucond_fmu import __version__
    from granucond_fmu.cli import DESCRIPTION

    with pytest.raises(SystemExit) as e:
        main(["--version"])
    assert e.value.code == 0 and capsys.readouterr().out.strip() == f"granucond {__version__}"
    assert main([]) == 0
    out = capsys.readouterr().out
    assert out.startswith("usage: granucond") and "netlist" in out and "run" in out
    assert DESCRIPTION.endswith(".") and " ".join(DESCRIPTION.split()) in " ".join(out.split())
    for cmd, sub in (("fmu", "build"), ("bench", "electrics")):
        assert main([cmd]) == 0
        assert f"usage: granucond {cmd}" in capsys.readouterr().out
