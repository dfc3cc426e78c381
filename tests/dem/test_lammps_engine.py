"""engine = "lammps": the LAMMPS input of a scene (its text), a sphere dropped on a plate and an
oblique pair collision against the built-in DEM, the network of LAMMPS positions against the
built-in DEM's search, a small die end to end through Simulation and the CLI, a restart that
continues in LAMMPS, the meshes LAMMPS refuses."""

import copy
import csv
import math
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from tests.support import R, floor, dem_scene as scene
from tests.support import SERVO, scene_text
from tests.support import REFINE_FLOOR, roundings

from granucond_fmu.dem import DEM, DEMSettings, MeshMotion, lammps_runtime, lammps_setup
from granucond_fmu.dem.contact_model import build_tables
from granucond_fmu.dem.normal import tsuji_alpha_polynomial
from granucond_fmu.errors import SceneError
from granucond_fmu.geometry.primitives import box, cylinder, plate
from granucond_fmu.network.build import build_network
from granucond_fmu.scene import Mesh, parse_scene
from granucond_fmu.simulation import Simulation

# Every test that runs LAMMPS runs in a child process (python -m pytest on that one test): LAMMPS
# loads MPICH's libmpi and mpi4py into its process, which would meet solver petsc's Open MPI
# (tests/solvers/test_petsc.py) and test_fmu.py's check that the FMU keeps MPI out of its host in this one.
_CHILD = "GRANUCOND_LAMMPS_TEST_CHILD"


@pytest.fixture(scope="session")
def lammps_available():
    """Skip (with the install command) unless LAMMPS loads (in the child process)."""
    why = lammps_runtime.available()
    if why is not None:
        pytest.skip(why)


def needs_lammps(fn):
    """In the child: the test itself, skipped without LAMMPS. Here: a test that runs it in a
    child and reports its outcome (a skip with its reason, a failure with its output)."""
    if os.environ.get(_CHILD):
        return pytest.mark.usefixtures("lammps_available")(fn)

    def in_child():
        node = f"{Path(__file__).resolve()}::{fn.__name__}"
        env = dict(os.environ, **{_CHILD: "1"})
        root = str(Path(__file__).resolve().parents[2])
        env["PYTHONPATH"] = os.pathsep.join([root] + [q for q in [env.get("PYTHONPATH")] if q])
        p = subprocess.run([sys.executable, "-m", "pytest", "-q", "-rs", "-m", "", "-p",
                            "no:cacheprovider", node], capture_output=True, text=True,
                           env=env, cwd=root, timeout=1800, check=False)
        out = p.stdout + p.stderr
        if p.returncode == 0 and " passed" not in out and " skipped" in out:
            why = [ln for ln in out.splitlines() if ln.startswith("SKIPPED")]
            pytest.skip(why[-1].split(": ", 1)[-1] if why else lammps_runtime.INSTALL)
        assert p.returncode == 0 and " passed" in out, out[-6000:]

    in_child.__name__ = fn.__name__
    in_child.__doc__ = fn.__doc__
    in_child.pytestmark = list(getattr(fn, "pytestmark", []))
    return in_child


def lammps_text(text: str, engine: str = "lammps") -> str:
    """A scene file's text with engine = `engine` in its [simulation]."""
    assert "[simulation]\n" in text
    return text.replace("[simulation]\n", f'[simulation]\nengine = "{engine}"\n')


def _parse_words(words: str) -> dict:
    w = words.split()
    return {"E": float(w[1]), "e": float(w[2]), "nu": float(w[3]), "mu": float(w[8]),
            "k_roll": float(w[13]) if "rolling" in w else None,
            "mu_roll": float(w[15]) if "rolling" in w else None}


# --- the input text (no LAMMPS needed) ------------------------------------------------------------
def test_setup_text_reproduces_the_contact_law_of_the_built_in_dem():
    sc = parse_scene(lammps_text(scene_text(lid_motion=SERVO)))
    lines = lammps_setup.setup_lines(sc, data_file="/tmp/x.data", dt=2e-6, skin=9e-5,
                                     gravity=(0, 0, -9.81), periodic=(False, True, False))
    text = "\n".join(lines)
    assert "atom_style sphere" in lines and "boundary m p m" in lines
    assert "timestep 2e-06" in lines and "neighbor 9e-05 bin" in lines
    assert "fix gcg all gravity 9.81 vector 0.0 0.0 -1.0" in lines
    assert "read_data /tmp/x.data" in lines
    # the floor is an open-top box (face 6 = zhi open), the lid a plane facing down, both moved by
    # their displacement variables
    assert any(s.startswith("region gcr0 block") and "side in open 6 move v_gcx0 v_gcy0 v_gcz0"
               in s for s in lines)
    assert any(s.startswith("region gcr1 plane") and " 0.0 0.0 -1.0 side in" in s
               for s in lines)
    assert text.count("wall/gran/region granular hertz/material") == 2
    # the pair coefficients give back the scene's Y*, G*, the exact Tsuji alpha, mu and mu_r
    tab = build_tables(sc, None, "exact")
    pc = [s for s in lines if s.startswith("pair_coeff 1 1 ")]
    assert len(pc) == 1
    c = _parse_words(pc[0].split(None, 3)[3])
    E, nu = c["E"], c["nu"]
    # written as repr (exact); (E, nu) from (Y*, G*) by nu = (1 - 4 r) / (1 - 2 r), r = G* / Y*,
    # whose numerator cancels 6x, and back: ~16 roundings, the cancellation's 6x on 4 of them
    assert E / (2 * (1 - nu * nu)) == pytest.approx(tab.Estar[0, 0], rel=roundings(32))
    assert E / (4 * (2 - nu) * (1 + nu)) == pytest.approx(tab.Gstar[0, 0], rel=roundings(32))
    # brentq stops within xtol = rtol = 1e-15 of e, |d alpha / de| < 10 there; the polynomial's
    # terms (|sum| ~5, alternating) round at 10 eps: ~1e-14 of alpha, 1e-12 keeps 100x
    assert tsuji_alpha_polynomial(c["e"]) == pytest.approx(tab.alpha[0, 0], rel=1e-12)
    assert c["e"] != pytest.approx(0.3, abs=1e-3)  # the exact alpha of e = 0.3 is not LAMMPS's
    assert c["mu"] == 0.4 and c["mu_roll"] == 0.1
    # EPSD2's rolling stiffness at the reference overlap
    Rs = 0.5 * float(np.mean(sc.particles.radius))
    a_ref = math.sqrt(Rs * lammps_setup.ROLL_OVERLAP_FRACTION * Rs)
    assert c["k_roll"] == pytest.approx(4.5 * tab.Estar[0, 0] * 0.1 ** 2 * a_ref, rel=roundings(8))
    # tsuji = "polynomial": LAMMPS gets the scene's restitution itself
    lp = lammps_setup.setup_lines(sc, data_file="d", dt=2e-6, skin=9e-5, gravity=(0, 0, 0),
                                  periodic=(False,) * 3, tsuji="polynomial")
    pc = next(s for s in lp if s.startswith("pair_coeff"))
    assert _parse_words(pc.split(None, 3)[3])["e"] == pytest.approx(0.3, rel=roundings(2))  # repr
    assert not any("gravity" in s for s in lp)


def test_wall_shapes_of_the_generated_meshes():
    sh = lammps_setup.wall_shape(Mesh("p", plate((0, 0, 0.01), 0.02, 0.02, "z", n=3, flip=True),
                                      "m"))
    assert sh.kind == "plane" and sh.args == ((0.0, 0.0, 0.01), (0.0, 0.0, -1.0))
    sh = lammps_setup.wall_shape(Mesh("b", box((-1e-3, -2e-3, 0), (1e-3, 2e-3, 5e-3)), "m"))
    assert sh.kind == "block" and sh.open_faces == ()
    assert sh.args == ((-1e-3, -2e-3, 0.0), (1e-3, 2e-3, 5e-3))
    sh = lammps_setup.wall_shape(Mesh("c", cylinder((1e-3, 0), 5e-3, 0.0, 0.02, segments=48),
                                      "m"))
    # the equal-area radius of the 48-gon, open ends: its area a sum over 48 facets of a few
    # roundings each (the vertices' cos and sin among them), halved by the sqrt; the centre the
    # mean of the vertices (~6e-3 m): 96 eps/2 of them is 6e-17 m
    assert sh.kind == "cylinder" and sh.open_faces == (1, 2)
    assert sh.args[1] == pytest.approx(5e-3 * math.sqrt(48 * math.sin(2 * math.pi / 48)
                                                        / (2 * math.pi)), rel=roundings(4 * 48))
    assert sh.args[0] == pytest.approx((1e-3, 0.0), abs=1e-15)  # the vertices' mean, above
    shc = lammps_setup.wall_shape(Mesh("c", cylinder((0, 0), 5e-3, 0.0, 0.02, caps=True), "m"))
    assert shc.kind == "cylinder" and shc.open_faces == ()
    # a tilted plate is none of them
    t = plate((0, 0, 0), 0.01, 0.01, "z")
    t[:, :, 2] += 0.1 * t[:, :, 0]
    assert lammps_setup.wall_shape(Mesh("t", t, "m")) is None


def test_stl_mesh_is_refused_in_one_line_naming_the_mesh_types(tmp_path):
    from granucond_fmu.geometry.stl import write_stl

    write_stl(tmp_path / "lid.stl", plate((0, 0, 0.0037), 0.0042, 0.0042, "z", flip=True),
              binary=False)
    text = lammps_text(scene_text(lid_motion=SERVO))
    a = text.index('id = "lid"')
    b = text.index("[mesh.motion]") if "[mesh.motion]" in text else text.index("[[insertion]]")
    stl = 'id = "lid"\nfile = "lid.stl"\nmaterial = "cu"\nvoltage = 0.01\n'
    (tmp_path / "s.toml").write_text(text[:a] + stl + text[b:])
    from granucond_fmu.scene import load_scene

    with pytest.raises(SceneError) as e:
        load_scene(tmp_path / "s.toml")
    msg = str(e.value)
    assert "lid.stl" in msg and "plate, box and cylinder" in msg and "\n" not in msg.strip()
    assert e.value.key == "file"
    # the built-in engine takes it
    (tmp_path / "g.toml").write_text((text[:a] + stl + text[b:]).replace(
        'engine = "lammps"', 'engine = "granucond"'))
    load_scene(tmp_path / "g.toml")


def test_rotating_mesh_is_refused_with_engine_lammps():
    """LAMMPS's walls here move by displacement variables (velocity, oscillation, servo): a
    rotating mesh is refused at load, naming the key, and the built-in engine takes it."""
    rot = ('[mesh.motion]\nkind = "rotation"\naxis = [0.0, 0.0, 1.0]\ncenter = [0.0, 0.0, 0.0]\n'
           'angular_velocity = 1.0\n')
    text = lammps_text(scene_text(lid_motion=rot))
    with pytest.raises(SceneError) as e:
        parse_scene(text)
    assert e.value.key == "motion.kind" and "rotates" in str(e.value)
    parse_scene(text.replace('engine = "lammps"', 'engine = "granucond"'))


def test_engine_key_is_checked():
    with pytest.raises(SceneError) as e:
        parse_scene(lammps_text(scene_text(), engine="lamps"))
    assert e.value.key == "engine" and "lammps" in str(e.value)


# --- LAMMPS against the built-in DEM --------------------------------------------------------------
def _trajectories(make, settings, nsteps, every, meshes=None):
    from granucond_fmu.dem.lammps_engine import LammpsDEM

    out = []
    for cls in (DEM, LammpsDEM):
        d = cls(make(), copy.deepcopy(settings))
        rows = []
        for _ in range(nsteps // every):
            d.step(every)
            rows.append(np.concatenate([d.positions().ravel(), d.velocities().ravel(),
                                        d.angular_velocities().ravel()]))
        out.append((d, np.array(rows)))
    return out


@needs_lammps
def test_sphere_dropped_on_a_plate_follows_the_built_in_trajectory():
    # an oblique impact at 0.5 m/s down, 0.3 m/s along x: bounce (restitution), slip and spin
    (a, ta), (b, tb) = _trajectories(
        lambda: scene([[0, 0, R + 2e-4]], e=0.5, mu=0.3, meshes=[floor()]),
        DEMSettings(velocities=np.array([[0.3, 0.0, -0.5]])), 4000, 20)
    assert a.dt == b.dt
    z, vz = slice(2, 3), slice(5, 6)
    # the normal motion: the same rebound to 1e-9 of the radius, 1e-6 m/s
    assert np.abs(ta[:, z] - tb[:, z]).max() < 1e-9 * R
    assert np.abs(ta[:, vz] - tb[:, vz]).max() < 1e-6
    assert tb[-1, 5] == pytest.approx(0.1546, abs=2e-4)  # rebounding, e = 0.5 (gravity on)
    # the tangential motion (Mindlin with slip, spin-up): within 0.5 % of the speeds, 2 % of R
    assert np.abs(ta[:, 3] - tb[:, 3]).max() < 0.005 * 0.3
    assert np.abs(ta[:, 0] - tb[:, 0]).max() < 0.02 * R
    wy = ta[:, 7]
    assert np.abs(wy - tb[:, 7]).max() < 0.005 * np.abs(wy).max()
    # the floor carries nothing once the sphere has left it
    assert np.allclose(b.mesh_force("floor"), 0.0)


@needs_lammps
def test_oblique_pair_collision_follows_the_built_in_trajectory():
    x = [[0.0, 0.0, 0.0], [2 * R + 1e-5, 0.4 * R, 0.0]]
    v = np.array([[0.5, 0.0, 0.0], [-0.5, 0.0, 0.0]])
    (_, ta), (_, tb) = _trajectories(lambda: scene(x, e=0.5, mu=0.3, mur=0.2),
                                     DEMSettings(velocities=v, gravity=(0, 0, 0)), 2000, 10)
    n = 2
    vel = ta[:, 3 * n: 6 * n]
    assert np.abs(vel - tb[:, 3 * n: 6 * n]).max() < 0.01 * 0.5
    assert np.abs(ta[:, : 3 * n] - tb[:, : 3 * n]).max() < 0.01 * R
    # momentum is conserved by both (equal masses): each step adds opposite increments dt F / m,
    # rounded at |v| <= 0.5 m/s, over 2000 steps
    for t in (ta, tb):
        p = t[:, 3 * n: 6 * n].reshape(-1, n, 3).sum(axis=1)
        assert np.abs(p).max() <= roundings(2 * 2000, 0.5)


@pytest.fixture(scope="module")
def settled_lammps(lammps_available):
    """The 64-sphere box die of test_simulation, poured by LAMMPS for 0.01 s under a lid
    pressed by a servo to 0.5 N (the Simulation of engine = "lammps")."""
    sim = Simulation(parse_scene(lammps_text(scene_text(duration=0.01, lid_motion=SERVO))))
    sim.initialize()
    sim.advance(0.01)
    return sim


@needs_lammps
def test_network_of_lammps_positions_is_the_built_in_search_of_them(settled_lammps):
    sim = settled_lammps
    from granucond_fmu.dem.lammps_engine import LammpsDEM

    assert isinstance(sim.dem, LammpsDEM)
    pairs, walls = sim.dem.contacts()
    assert len(pairs.i) >= 40 and len(walls.particle) >= 16
    # the built-in DEM on the same positions, meshes at the same offsets
    sc = parse_scene(scene_text(duration=0.01, lid_motion=SERVO))
    sc.particles.x = sim.dem.positions()
    sc.mesh_by_id("lid").motion = None
    d = DEM(sc, DEMSettings(skin=sim.dem.skin))
    d.meshes.offset[1] = sim.dem.mesh_displacement("lid")
    p2, w2 = d.contacts()
    assert np.array_equal(pairs.i, p2.i) and np.array_equal(pairs.j, p2.j)
    assert np.array_equal(pairs.d, p2.d)
    assert np.array_equal(walls.particle, w2.particle) and np.array_equal(walls.mesh, w2.mesh)
    n1 = build_network(sim.scene, pairs, walls)
    n2 = build_network(sc, p2, w2)
    assert np.array_equal(n1.G, n2.G) and np.array_equal(n1.wG, n2.wG)
    assert len(n1.G) == len(pairs.i)


@needs_lammps
def test_small_die_runs_in_lammps_like_the_built_in_engine(settled_lammps):
    a = settled_lammps
    b = Simulation(parse_scene(scene_text(duration=0.01, lid_motion=SERVO)))
    b.initialize()
    b.advance(0.01)
    ra, rb = a.probe_values(), b.probe_values()
    assert a.dem.steps == b.dem.steps
    # The two engines' beds diverge (their roundings differ, LAMMPS's region walls are not the
    # meshes), so these are averages over different packings of one pour, bounded by their
    # spread over packings, not by rounding: the lid force (the servo on its way to 0.5 N), its
    # height and the heating within 1 %, 0.2 %, 2 % (0.45 %, 0.03 %, 0.1 % seen), against a
    # wrong law (e.g. LAMMPS's Tsuji fit, e 0.62 for 0.5) that changes them by 10 % or more
    assert ra["lid.fz"] == pytest.approx(rb["lid.fz"], rel=0.01) and ra["lid.fz"] > 0.05
    assert ra["lid.z"] == pytest.approx(rb["lid.z"], rel=0.002)
    assert ra["temperature_max"] - 293.15 == pytest.approx(rb["temperature_max"] - 293.15,
                                                           rel=0.02)
    # the bed resistance of the final packing (a fresh network: the last re-solve of each run
    # falls on another step, as their triggers fire on their own displacements), within 1 %
    # (0.15 % seen), the packings' spread as above
    a.build()
    b.build()
    ra_, rb_ = a.solve().electric_resistance, b.solve().electric_resistance
    assert ra_ == pytest.approx(rb_, rel=0.01)  # the packings' spread, as above
    # the bed's weight on the floor and lid: the floor carries weight + lid force, less what the
    # die's walls hold by friction (Janssen, for a bed two spheres high a few %) and the bed's
    # momentum change while the servo moves: 10 %
    W = float(a.dem.m.sum()) * 9.81
    assert -ra["floor.fz"] == pytest.approx(W + ra["lid.fz"], rel=0.1)  # walls' friction, above


@needs_lammps
def test_cli_run_with_engine_lammps_writes_probes_and_continues(tmp_path):
    from granucond_fmu.cli import main as cli_main

    text = lammps_text(scene_text(duration=0.004, lid_motion=SERVO))
    path = tmp_path / "scene.toml"
    path.write_text(text)
    out = tmp_path / "out"
    assert cli_main(["run", str(path), "--out", str(out), "--quiet"]) == 0
    with open(out / "probes.csv") as f:
        rows = list(csv.DictReader(f))
    assert float(rows[-1]["time"]) == pytest.approx(0.004) and len(rows) == 3
    last = rows[-1]
    current = float(last["lid.current"])
    # probes.csv writes repr (exact). Kirchhoff holds to the solve's refinement: potentials within
    # REFINE_FLOOR of the span move each electrode contact's current by G REFINE_FLOOR span,
    # summed over the electrodes' contacts against the bed's current I = G_bed span; their
    # conductance over the bed's is below 1e3 for 64 spheres: 1e3 REFINE_FLOOR = 1.4e-11
    assert current > 0 and float(last["floor.current"]) == pytest.approx(-current,
                                                                         rel=1e3 * REFINE_FLOOR)
    # the span over the current
    assert float(last["electric_resistance"]) == pytest.approx(0.01 / current, rel=roundings(4))
    assert float(last["lid.z"]) < 0.0037  # the servo moved the lid down
    assert sorted((out / "vtk").glob("particles_*.vtp"))
    path.write_text(text.replace("duration = 0.004", "duration = 0.006"))
    assert cli_main(["run", str(path), "--out", str(out), "--quiet", "--restart",
                     str(out / "restart.granucond")]) == 0
    with open(out / "probes.csv") as f:
        rows2 = list(csv.DictReader(f))
    assert float(rows2[-1]["time"]) == pytest.approx(0.006) and rows2[: len(rows)] == rows


@needs_lammps
def test_restart_continues_in_lammps_close_to_the_uninterrupted_run():
    from granucond_fmu.dem.lammps_engine import LammpsDEM

    text = lammps_text(scene_text(duration=0.008, lid_motion=SERVO))
    a = Simulation(parse_scene(text))
    a.advance(0.004)
    blob = a.get_state()
    a.advance(0.008)
    b = Simulation(parse_scene(text))
    b.set_state(blob)
    assert isinstance(b.dem, LammpsDEM) and b.dem.steps == round(0.004 / a.dem.dt)
    b.advance(0.008)
    assert b.dem.steps == a.dem.steps
    # the contact histories come back with LAMMPS's restart data; not bit for bit (the moving
    # lid's wall velocity in the first step, see lammps_engine.py): 6.9e-9 m = 1.5e-5 radii after
    # 170 steps, the lid force 3e-5 relative. Without the histories (a data file of the same
    # spheres) the positions differ by 2.5e-6 m and the lid force by 2.7 %. The divergence a
    # one-step difference seeds in a dense bed is chaotic, bounded by no rounding analysis: the
    # bounds sit between the two, 4.5e-8 m (6.5x the one, 1/55 of the other), 1e-3 of the force
    # (33x, 1/27), and 1e-4 of the conductance, whose overlaps move with the positions.
    ra, rb = a.probe_values(), b.probe_values()
    dx = np.abs(a.dem.positions() - b.dem.positions()).max()
    assert dx < 1e-4 * 0.45e-3  # between the two differences, above
    assert rb["lid.fz"] == pytest.approx(ra["lid.fz"], rel=1e-3)  # likewise
    ga, gb = a.build(), b.build()
    assert np.array_equal(ga.pi, gb.pi) and np.array_equal(ga.wp, gb.wp)
    assert gb.G.sum() == pytest.approx(ga.G.sum(), rel=1e-4)  # likewise, above
    # a damaged LAMMPS part of the state is refused by name, the Simulation left as it was
    from granucond_fmu.io import state_file

    header, arrays = state_file.loads(blob, "s")
    arrays["dem/lammps_restart"] = arrays["dem/lammps_restart"][:1000]
    with pytest.raises(state_file.StateError) as e:
        b.set_state(state_file.dumps(header, arrays))
    assert "LAMMPS" in str(e.value)
    assert b.dem.steps == a.dem.steps
    # a state of the built-in engine is refused by a LAMMPS scene (another scene: its hash)
    g = Simulation(parse_scene(scene_text(duration=0.008, lid_motion=SERVO)))
    g.advance(0.001)
    from granucond_fmu.io.state_file import StateError

    with pytest.raises(StateError):
        b.set_state(g.get_state())


@needs_lammps
def test_velocity_and_oscillation_motions_move_the_lammps_walls():
    from granucond_fmu.dem.lammps_engine import LammpsDEM

    meshes = [floor(), Mesh("lid", plate((0, 0, 0.004), 0.02, 0.02, "z", flip=True), "m")]
    sc = scene([[0, 0, 0.002]], meshes=meshes)
    d = LammpsDEM(sc, DEMSettings(timestep=1e-6, gravity=(0, 0, 0)), motions={
        "floor": MeshMotion("velocity", velocity=(0.0, 0.0, 0.1)),
        "lid": MeshMotion("oscillation", direction=(0, 0, 1), amplitude=1e-4, frequency=50.0)})
    d.step(1000)
    # the clock and the velocity offset are sums of 1000 steps (1000 eps/2 each of t = 1e-3 s,
    # against the test's exact 1e-3), and the sine of 0.31 rad moves by about its argument's error
    assert d.mesh_displacement("floor")[2] == pytest.approx(0.1 * 1e-3, rel=roundings(2016))
    assert d.mesh_displacement("lid")[2] == pytest.approx(1e-4 * math.sin(2 * math.pi * 50 * 1e-3),
                                                          rel=roundings(2016))
    # the floor rising at 0.1 m/s from z = 0 reaches the sphere (bottom at 1.5 mm) at 15 ms and
    # pushes it up
    d.step(16000)
    assert d.velocities()[0, 2] > 0.05


@pytest.mark.slow
@needs_lammps
def test_engines_agree_within_the_seed_scatter_on_the_ci_die():
    # validation/engine_agreement.py's CI die (250 spheres, servo to 40 kPa) without rolling
    # resistance (the one law LAMMPS has otherwise: rolling sds for EPSD2, whose effect the README
    # reports), 5 insertion seeds with both engines (about 1 minute): the bed resistance, the lid
    # force and the packing fraction at the end differ between the engines by at most the larger
    # seed scatter; every LAMMPS packing's network is the built-in DEM's search of the same
    # positions
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
    from validation.engine_agreement import METRICS, study

    res = study("ci", (2026, 2027, 2028, 2029, 2030), None, log=lambda *a: None, rolling=False)
    runs = [r for r in res["runs"] if r["engine"] == "lammps"]
    assert len(runs) >= 4
    assert all(r["network_identical"] is True for r in runs)
    for m in METRICS:
        row = res["summary"][m]
        assert row["agree"], (m, row)
    # and the servo held its 40 kPa in both: by its law mean F / F_t - 1 is the lid's speed over
    # v_max, the bed's creep at the end, 2 % (a servo that did not act is off by 100 %)
    for r in res["runs"]:
        assert r["lid_force"] == pytest.approx(r["target_pressure"] * math.pi * 0.0025 ** 2,
                                               rel=0.02)  # the lid's creep, above


@needs_lammps
def test_fmu_steps_a_lammps_bed_and_rolls_it_back(static_bed_fmu, tmp_path):
    pytest.importorskip("fmpy")
    from tests.support import testing

    fmu = static_bed_fmu  # the FMU of the small static bed: floor and lid, as the DEM bed here
    scene = tmp_path / "dyn.toml"
    scene.write_text(lammps_text(scene_text(duration=0.01, lid_motion=SERVO)))
    bed = testing.Slave(fmu)
    try:
        bed.init(scene_file=str(scene))
        assert bed.errors() == []
        z0, solves0 = bed["lid.z"], bed["solves"]
        h = 5e-4
        bed.step(h)
        s = bed.fmu.getFMUstate()
        t_saved = bed.time
        bed.step(h)
        after = bed.reals()
        assert bed["solves"] > solves0 and after["lid.z"] < z0  # LAMMPS moved the bed and lid
        bed.fmu.setFMUstate(s)
        bed.time = t_saved
        bed.step(h)
        again = bed.reals()
        # rolled back with the contact histories: the same values up to the first step's wall
        # velocity of the moving lid (floor.fz 1.2e-5 relative, the rest equal); as in the
        # restart test the bound sits between that and the histories' loss (2.7 % of the lid
        # force): 1e-4 is 8x the one, 1/270 of the other; abs for the values that are 0
        for k, v in after.items():
            assert again[k] == pytest.approx(v, rel=1e-4, abs=1e-12, nan_ok=True), k  # above
        bed.fmu.freeFMUstate(s)
    finally:
        bed.close()


@needs_lammps
def test_periodic_collision_through_the_image_in_lammps():
    from granucond_fmu.dem.lammps_engine import LammpsDEM

    # as test_dem_walls' periodic bed: a sphere crossing the periodic face hits its neighbour's
    # image (1 um away); LAMMPS's wrapped positions, GranuCond's image contacts, e = 0.5
    x = [[0.2e-3, 1e-3, 1e-3], [5.9e-3 + 0.2e-3 - 2 * R - 1e-6, 1e-3, 1e-3]]
    v = np.array([[-0.2, 0, 0], [0.0, 0, 0]])
    st = DEMSettings(gravity=(0, 0, 0), timestep=5e-8, velocities=v, skin=5e-5,
                     periodic=(True, True, True), box_lo=(0, 0, 0), box_hi=(5.9e-3, 5e-3, 5e-3))
    d = LammpsDEM(scene(x, e=0.5), st)
    d.step(300)
    pairs, _ = d.contacts(mesh_order="scene")
    assert len(pairs.i) == 1 and pairs.shift is not None and abs(pairs.shift[0, 0]) == 5.9e-3
    d.step(5700)
    u = d.velocities()
    # restitution to O(dt / t_c), as test_contact_model.py's head-on collisions
    assert u[1, 0] - u[0, 0] == pytest.approx(-0.5 * 0.2, rel=0.01)
    assert (d.positions()[:, 0] >= 0).all() and (d.positions()[:, 0] < 5.9e-3).all()  # wrapped


@needs_lammps
def test_cached_contacts_equal_a_fresh_full_search_at_every_chunk_of_a_pressed_die():
    from granucond_fmu.dem.lammps_engine import LammpsDEM
    from granucond_fmu.geometry.contacts import pair_contacts, wall_contacts
    from granucond_fmu.geometry.neighbors import sphere_pairs

    # the 64 spheres of the box die falling under the servo lid (pressing to 0.5 N), with pairs
    # at a gap of 1.2-1.8 skin thrown at each other (0.2 m/s each): they close their gap by
    # twice the move of one, the case the skin/2 rule is for (with a rebuild at one skin of
    # move they would touch unseen). In chunks of 5 steps, the engine's Verlet-list contacts
    # against the cell search of the same positions after every chunk
    sc = parse_scene(lammps_text(scene_text(duration=0.02)))
    x0 = np.asarray(sc.particles.x, float)
    r = np.asarray(sc.particles.radius, float)
    skin = sc.skin_distance()
    i, j, d = sphere_pairs(x0, r, 1.8 * skin)
    v = np.zeros_like(x0)
    thrown, used = [], set()
    for a, b, dd in zip(i, j, d):
        if dd - r[a] - r[b] > 1.2 * skin and not {a, b} & used:
            u = (x0[b] - x0[a]) / dd
            v[a], v[b] = 0.2 * u, -0.2 * u
            thrown.append((a, b))
            used |= {a, b}
    assert len(thrown) >= 3
    dem = LammpsDEM(sc, DEMSettings(skin=skin, velocities=v), motions={
        "lid": MeshMotion("servo", target_force=0.5, max_velocity=0.05)})
    b0 = dem.verlet.builds
    touching, met = 0, set()
    for chunk in range(150):
        dem.step(5)
        pairs, walls = dem.contacts(mesh_order="scene")
        x = dem.positions()
        c = pair_contacts(x, dem.r, dem.verlet.box)  # the engine's periodic box (None here)
        o = np.lexsort((c.j, c.i))
        assert np.array_equal(pairs.i, c.i[o]) and np.array_equal(pairs.j, c.j[o]), chunk
        assert np.array_equal(pairs.d, c.d[o]), chunk
        w = wall_contacts(x, dem.r, dem.trimeshes())
        assert np.array_equal(walls.particle, w.particle) and np.array_equal(walls.mesh, w.mesh)
        touching += len(pairs.i)
        met |= set(zip(pairs.i.tolist(), pairs.j.tolist())) & set(thrown)
    # the thrown pairs met (measured 11 of 29), and the list was both rebuilt as the bed moved
    # and reused between builds (measured 18 builds in 150 chunks; a rebuild at one skin of move
    # instead of skin/2 misses a contact at chunk 92)
    builds = dem.verlet.builds - b0
    assert len(met) >= 5 and touching > 150 * 30
    assert 5 <= builds <= 75, builds


@needs_lammps
def test_blow_up_check_reads_the_largest_speed_reduced_by_lammps():
    from granucond_fmu.dem.lammps_engine import BLOWUP_STEP_FRACTION, LammpsDEM
    from granucond_fmu.errors import GranuCondError

    # the check of every step() takes LAMMPS's reduced max of |v|^2 (no gather of the
    # velocities): a free sphere 2 % above the limit speed 0.5 r / dt stops the run naming it
    # and its speed, one 2 % below it steps on
    x = [[0.0, 0.0, 0.0], [5 * R, 0.0, 0.0], [0.0, 5 * R, 0.0]]
    dt = 1e-7
    vmax = BLOWUP_STEP_FRACTION * R / dt
    for f, blows in ((0.98, False), (1.02, True)):
        v = np.zeros((3, 3))
        v[2, 2] = f * vmax
        d = LammpsDEM(scene(x), DEMSettings(gravity=(0, 0, 0), timestep=dt, velocities=v))
        if blows:
            with pytest.raises(GranuCondError, match="blew up .*" + re.escape(
                    f"sphere 2 moves at {f * vmax:.3g} m/s")):
                d.step(1)
        else:
            d.step(3)
            # free flight: 3 drifts of v dt, ~2 roundings each
            assert d.positions()[2, 2] == pytest.approx(3 * dt * f * vmax, rel=roundings(8))
            assert "v" not in d.gathered  # the velocities were not gathered
        d.close()
